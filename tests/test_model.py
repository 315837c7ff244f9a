"""The typed plan model (coordplan.plan.model): the schema is generated from it, every written plan
fits it and comes back unchanged through it, and a broken field is refused by name."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import pytest
from conftest import PROBLEMS

from coordplan.errors import PlanFileError
from coordplan.plan import load_plan, write_plan
from coordplan.plan.io import SCHEMA_PATH
from coordplan.plan.model import PlanFile, TrajectoryRef, schema_text


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> Path:
    import coordplan.api

    out = tmp_path_factory.mktemp("even")
    coordplan.api.plan(PROBLEMS / "paper_close_even.toml", mode="paper").write(out)  # = coordplan.plan(...)
    return out / "plan.json"


def test_schema_file_is_generated_from_the_model() -> None:
    assert SCHEMA_PATH.read_text() == schema_text(), "run: python -m coordplan.plan.model > coordplan/plan/plan.schema.json"


def test_a_written_plan_fits_the_model_and_the_schema(written: Path) -> None:
    raw = json.loads(written.read_text())
    model = PlanFile.model_validate(raw)
    assert isinstance(model.robot.trajectory, TrajectoryRef) and model.robot.trajectory.file == "trajectory.npz"
    assert len(model.holes) == len(raw["holes"]) and model.mode.value == raw["mode"]
    # Nothing is lost or changed going through the model (extra keys are kept as they are).
    assert model.model_dump(mode="json", exclude_unset=True) == raw
    jsonschema.validate(raw, json.loads(SCHEMA_PATH.read_text()))


@pytest.mark.parametrize("edit, message", [
    (lambda p: p["holes"][0].update(position=[1.0, 2.0]), r"holes\.0\.position: List should have at least 3 items"),
    (lambda p: p["supports"][0].pop("engaged_s"), r"supports\.0\.engaged_s: Field required"),
    (lambda p: p.update(mode="slow"), r"mode: Input should be 'paper' or 'fast'"),
    (lambda p: p["segments"][0].update(kind="hover"), r"segments\.0\.kind: Input should be 'home-move', 'transfer' or 'stroke'"),
    (lambda p: p["robot"]["velocity_limits"].__setitem__(2, -1.0), r"robot\.velocity_limits\.2: Input should be greater than 0"),
    (lambda p: p.update(format_version=1), r"format_version: Input should be 3"),
])
def test_a_broken_field_is_refused_by_name(written: Path, tmp_path: Path, edit, message: str) -> None:
    raw = json.loads(written.read_text())
    bad = copy.deepcopy(raw)
    edit(bad)
    (tmp_path / "plan.json").write_text(json.dumps(bad))
    (tmp_path / "trajectory.npz").write_bytes(written.with_name("trajectory.npz").read_bytes())
    with pytest.raises(PlanFileError, match=message) as exc:
        load_plan(tmp_path / "plan.json")
    assert "\n" not in str(exc.value) and str(exc.value).startswith(str(tmp_path / "plan.json"))


def test_typed_access_from_the_api(written: Path) -> None:
    import coordplan

    p = coordplan.load_plan(written)
    m = p.model
    assert m.makespan_s == p.makespan_s and len(m.robot.joint_limits) == 6
    assert {s.kind.value for s in m.segments} <= {"home-move", "transfer", "stroke"}


def test_a_format_2_file_is_read_as_format_3(written: Path, tmp_path: Path) -> None:
    # Format 3 renamed process.tool_v_mm_s to tool_feed_mm_s; a format-2 file still loads and validates.
    import shutil

    from coordplan.plan import validate_plan

    raw = json.loads(written.read_text())
    feed = raw["process"]["tool_feed_mm_s"]
    old = copy.deepcopy(raw)
    old["format_version"] = 2
    old["process"]["tool_v_mm_s"] = old["process"].pop("tool_feed_mm_s")
    shutil.copy(written.parent / "trajectory.npz", tmp_path / "trajectory.npz")
    (tmp_path / "plan.json").write_text(json.dumps(old))
    plan = load_plan(tmp_path / "plan.json")
    assert plan.format_version == 3 and plan.process.tool_feed_mm_s == feed
    assert "tool_v_mm_s" not in plan.process.model_dump()
    assert validate_plan(plan) == []
    old["format_version"] = 1
    (tmp_path / "plan.json").write_text(json.dumps(old))
    with pytest.raises(PlanFileError, match=r"format_version: Input should be 3"):
        load_plan(tmp_path / "plan.json")


def _untyped(obj: object, path: str = "plan") -> list[str]:
    """Dotted paths of keys a model holds as extras (not declared fields), through every block."""
    from pydantic import BaseModel

    out: list[str] = []
    if isinstance(obj, BaseModel):
        out += [f"{path}.{k}" for k in (obj.model_extra or {})]
        for k in type(obj).model_fields:
            out += _untyped(getattr(obj, k), f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _untyped(v, f"{path}[{i}]")
    return out


@pytest.mark.parametrize("stem", ["paper_close_uneven", "skin_double"])
def test_the_planner_builds_the_typed_model_with_every_key_declared(stem: str, tmp_path: Path) -> None:
    """make_plan returns the model itself, and every key it writes is a declared, typed field (the
    extras the model tolerates are for other writers' files); written and read back, it is equal."""
    import coordplan.api

    p = coordplan.api.plan(PROBLEMS / f"{stem}.toml", mode="fast")
    assert isinstance(p.model, PlanFile) and p.bundle is not None and p.bundle.plan is p.model
    assert _untyped(p.model) == []
    p.write(tmp_path / "a")
    back = load_plan(tmp_path / "a" / "plan.json")
    for k, v in p.model.samples().items():
        assert float(abs(back.samples()[k] - v).max()) <= 1e-9, k  # the file's 1e-9 quantum
    write_plan(tmp_path / "b", back)  # the model read back writes the same files, byte for byte
    for name in ("plan.json", "trajectory.npz"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
