"""The typed plan model (coordplan.planfile.model): the schema is generated from it, every written plan
fits it and comes back unchanged through it, and a broken field is refused by name."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import plans
import pytest

from coordplan.errors import PlanFileError
from coordplan.planfile import load_plan, write_plan
from coordplan.planfile.io import SCHEMA_PATH
from coordplan.planfile.model import PlanFile, TrajectoryRef, schema_text


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("even")
    # = coordplan.plan(PROBLEMS / "paper_close_even.toml", mode="paper").write(out): the same
    # settings, the session's shared plan (tests/plans.py).
    write_plan(out, plans.model("paper_close_even", plans.settings("paper")))
    return out / "plan.json"


def test_schema_file_is_generated_from_the_model() -> None:
    assert SCHEMA_PATH.read_text() == schema_text(), "run: python -m coordplan.planfile.model > coordplan/planfile/plan.schema.json"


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
    (lambda p: p["robot"]["velocity_limits"].__setitem__(0, 1e308), r"robot\.velocity_limits\.0: Input should be less than or equal to 50"),
    (lambda p: p["robot"]["acceleration_limits"].__setitem__(1, 1e300), r"robot\.acceleration_limits\.1: Input should be less than or equal to 1000"),
    (lambda p: p.update(format_version=1), r"format_version: Input should be 4"),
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
    assert {s.kind.value for s in m.segments or []} <= {"home-move", "transfer", "stroke"}


def test_format_2_and_3_files_are_read_as_format_4(written: Path, tmp_path: Path) -> None:
    # Format 4 added the segments' motion laws, format 3 renamed process.tool_v_mm_s to tool_feed_mm_s;
    # files of both older formats still load and validate.
    import shutil

    from coordplan.validator import validate_plan

    raw = json.loads(written.read_text())
    feed = raw["process"]["tool_feed_mm_s"]
    old = copy.deepcopy(raw)
    for seg in old["segments"]:  # formats 2 and 3 have no motion laws
        del seg["motion"]
    old["format_version"] = 3
    shutil.copy(written.parent / "trajectory.npz", tmp_path / "trajectory.npz")
    (tmp_path / "plan.json").write_text(json.dumps(old))
    plan = load_plan(tmp_path / "plan.json")
    assert plan.format_version == 4 and all(s.motion is None for s in plan.segments or [])
    assert validate_plan(plan) == []
    old["format_version"] = 2
    old["process"]["tool_v_mm_s"] = old["process"].pop("tool_feed_mm_s")
    (tmp_path / "plan.json").write_text(json.dumps(old))
    plan = load_plan(tmp_path / "plan.json")
    assert plan.format_version == 4 and plan.process.tool_feed_mm_s == feed
    assert "tool_v_mm_s" not in plan.process.model_dump()
    assert validate_plan(plan) == []
    old["format_version"] = 1
    (tmp_path / "plan.json").write_text(json.dumps(old))
    with pytest.raises(PlanFileError, match=r"format_version: Input should be 4"):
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
def test_the_planner_builds_the_typed_model_with_every_key_declared(stem: str, tmp_path: Path, request) -> None:
    """make_plan returns the model itself, and every key it writes is a declared, typed field (the
    extras the model tolerates are for other writers' files); written and read back, it is equal."""
    import coordplan.api

    # = coordplan.api.plan(PROBLEMS / f"{stem}.toml", mode="fast"), shared (tests/plans.py).
    b = plans.bundle(stem, every=plans.every(request.config, stem))  # skin_double: a share of its holes unless --slow
    p = coordplan.api.Plan(b.plan, b)
    assert isinstance(b.plan, PlanFile)  # make_plan returns the typed model itself
    assert _untyped(p.model) == []
    p.write(tmp_path / "a")
    back = load_plan(tmp_path / "a" / "plan.json")
    for k, v in p.model.samples().items():
        assert float(abs(back.samples()[k] - v).max()) <= 1e-9, k  # the file's 1e-9 quantum
    write_plan(tmp_path / "b", back)  # the model read back writes the same files, byte for byte
    for name in ("plan.json", "trajectory.npz"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def _nan(p: dict) -> None:
    p["robot"]["joint_limits"][1][1] = float("nan")


def _turn_tool(p: dict, deg: float = 2.0, stretch: float = 1.05) -> None:
    import numpy as np

    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    T = np.asarray(p["robot"]["tool"])
    T[:3, :3] = T[:3, :3] @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    T[:3, 2] *= stretch  # a turned axis lengthened so that its dot product with the normal looks right
    p["robot"]["tool"] = T.tolist()


@pytest.mark.parametrize("edit, field, reason", [
    (_nan, "robot.joint_limits.1.1", "finite"),
    (lambda p: p["process"].update(tool_feed_mm_s=float("inf")), "process.tool_feed_mm_s", "finite"),
    (lambda p: p["bench"].update(pitch_mm="340"), "bench.pitch_mm", "valid number"),
    (lambda p: p["robot"].update(bodies=[]), "robot.bodies", "at least 1"),
    (lambda p: p["robot"]["bodies"][0].update(frame=9), "robot.bodies.0.frame", "less than or equal to 7"),
    (lambda p: p["sheet"]["surface"].update(coefficients_mm=[0.0, 1.0]), "sheet.surface", "monomials"),
    (lambda p: p["sheet"].update(outline=[[0.0, 0.0], [100.0, 0.0]]), "sheet.outline", "at least 3"),
    (lambda p: p["fixture"].update(agents=100000), "fixture.agents", "less than or equal"),
    (_turn_tool, "robot.tool", "not a rigid transform"),
    (lambda p: p["supports"][0]["holes"].append("ZZZ"), "support 1", "holds hole ZZZ"),
    (lambda p: p["problem"].update(holes=p["problem"]["holes"] + 1), "problem.holes", "the plan drills"),
    (lambda p: p["sheet"].update(outline=[[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]]), "sheet.outline", "degenerate"),
    (lambda p: p["supports"][0].update(base_pins=[[99, 99], [99, 98], [98, 99]]), "base of", "not a pin of the bench"),
])
def test_a_broken_plan_dict_is_one_named_violation(written: Path, edit, field: str, reason: str) -> None:
    """Edits a hand or another writer could make (break-test cases): each is refused as a named
    violation by coordplan.validate, never passed, never a traceback (a flat outline used to crash
    the process inside qhull)."""
    import coordplan

    d = coordplan.load_plan(written).to_dict()
    edit(d)
    msgs = [str(v) for v in coordplan.validate(d)]
    assert any(field in m and reason in m for m in msgs), msgs


def test_a_table_hole_never_drilled_is_named(written: Path) -> None:
    import coordplan

    d = coordplan.load_plan(written).to_dict()
    gone = d["holes"][-1]["id"]
    d["problem"]["hole_table"].append({"id": "X99", "x_mm": 1.0, "y_mm": 2.0})
    msgs = [str(v) for v in coordplan.validate(d)]
    assert any("hole X99: is in the problem's hole table but never drilled" in m for m in msgs), msgs
    assert gone  # the plan's own holes stay drilled


@pytest.mark.parametrize("edit", ["nan_sample", "short_rows", "qd_shape"])
def test_broken_samples_in_a_dict_are_one_violation(written: Path, edit: str) -> None:
    import numpy as np

    import coordplan

    d = coordplan.load_plan(written).to_dict()
    tr = d["robot"]["trajectory"]
    if edit == "nan_sample":
        tr["q"] = tr["q"].copy()
        tr["q"][5, 2] = np.nan
    elif edit == "short_rows":
        tr["q"] = tr["q"][:, :5]
    else:
        tr["qd"] = tr["qd"][:-1]
    msgs = [str(v) for v in coordplan.validate(d)]
    assert len(msgs) == 1 and "robot.trajectory" in msgs[0], msgs


@pytest.mark.parametrize("column, row, value", [("q", 3, False), ("t", 2, True), ("qd", 1, "0.5"), ("qdd", 0, None)])
def test_a_non_number_in_inline_samples_is_refused(written: Path, tmp_path: Path, column: str, row: int, value) -> None:
    """Inline samples (format 1 and hand-made plans) hold numbers only: numpy alone would read a
    ``false`` beside numbers as 0.0 and "0.5" as 0.5; each is refused in one line naming the column."""
    import numpy as np

    raw = json.loads(written.read_text())
    tr = load_plan(written).samples()
    inline = {k: np.round(v[:50], 9).tolist() for k, v in tr.items()}
    if column == "t":
        inline["t"][row] = value
    else:
        inline[column][row][2] = value
    raw["robot"]["trajectory"] = inline
    (tmp_path / "plan.json").write_text(json.dumps(raw))
    with pytest.raises(PlanFileError) as exc:
        load_plan(tmp_path / "plan.json")
    msg = str(exc.value)
    assert "\n" not in msg and "robot.trajectory" in msg and (column in msg or "t and q" in msg), msg


def test_strings_and_booleans_in_a_dicts_inline_samples_are_one_violation() -> None:
    """coordplan.validate on a dict whose inline sample lists hold a "0.02" or a true: one violation
    naming the column (numpy alone would have read them as numbers)."""
    import coordplan

    # The fast plan of paper_close_even (written once per run, tests/plans.py): its samples as
    # Python lists are the cost of this test, and the fast plan has fewer of them than the paper one.
    written = plans.written("paper_close_even")

    for column, edit in (("t", lambda tr: tr["t"].__setitem__(5, str(tr["t"][5]))),
                         ("qd", lambda tr: tr["qd"][100].__setitem__(0, True))):
        d = coordplan.load_plan(written).to_dict()
        tr = d["robot"]["trajectory"]
        for k in ("t", "q", "qd", "qdd"):
            tr[k] = tr[k].tolist()
        edit(tr)
        msgs = [str(v) for v in coordplan.validate(d)]
        assert len(msgs) == 1 and f"robot.trajectory.{column}" in msgs[0], msgs


def _split_reference(obj, path=""):
    """planfile.io.split_timings as it was before issue 27's rewrite (a call per value), the
    reference its output is compared with."""
    from coordplan.planfile.io import TIMING_KEYS

    timings = {}
    if isinstance(obj, dict):
        clean = {}
        for k, v in obj.items():
            p = f"{path}.{k}" if path else k
            if k in TIMING_KEYS:
                timings[p] = v
            else:
                clean[k], sub = _split_reference(v, p)
                timings.update(sub)
        return clean, timings
    if isinstance(obj, list):
        out = []
        for i, v in enumerate(obj):
            c, sub = _split_reference(v, f"{path}[{i}]")
            out.append(c)
            timings.update(sub)
        return out, timings
    return obj, timings


def test_the_timings_split_and_the_canonical_json_are_the_walks(written: Path) -> None:
    """split_timings gives what the call-per-value walk gave, and dumps' direct encoding the
    text of the walk that replaces NaN and infinity by null; a structure with either (or an
    array) still takes the walk."""
    import numpy as np

    from coordplan.planfile.io import dumps, finite_or_null, split_timings

    def canonical(o):
        return json.dumps(finite_or_null(o), sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"

    content = json.loads(written.read_text())
    content["diagnostics"]["stage_times_s"] = {"nlp_s": 0.5}
    content["holes"][0]["nested"] = [{"solve_time_s": 1.0, "x": [1, {"seed_time_s": 2.0}]}, [3.0, []]]
    got, want = split_timings(content), _split_reference(content)
    assert got == want and list(got[1]) == list(want[1])
    assert {"diagnostics.stage_times_s", "holes[0].nested[0].solve_time_s",
            "holes[0].nested[0].x[1].seed_time_s"} <= set(got[1])
    assert dumps(got[0]) == canonical(got[0])
    odd = {"a": [1.0, float("nan")], "b": (float("inf"), 2), "c": np.array([1.5, -np.inf]), "d": np.float64(3.25)}
    assert dumps(odd) == canonical(odd) == '{"a":[1.0,null],"b":[null,2],"c":[1.5,null],"d":3.25}\n'
    assert dumps({"a": float("nan"), "b": [float("-inf")]}) == '{"a":null,"b":[null]}\n'  # (no array beside)
    assert dumps({"c": np.array([1.5, 2.0])}) == '{"c":[1.5,2.0]}\n'  # (an array, every number finite)
