"""The time plan, the plan file and the independent validator, on every reference problem."""

from __future__ import annotations

import copy
import io
import json
import zipfile
from pathlib import Path

import numpy as np
import plans
import pytest
import tolerances
from conftest import JOBS, PROBLEMS, Lazy, main_cli, run_cli

from coordplan.errors import PlanFileError
from coordplan.kinematics import tool_pose
from coordplan.pipeline import PlanSettings, make_plan
from coordplan.planfile import load_plan, write_plan
from coordplan.planfile.io import SCHEMA_PATH, TIMING_KEYS, check_schema, dumps, plan_json, split_timings
from coordplan.schedule import paper_engagement_times
from coordplan.timing import Mode, TimingSettings
from coordplan.validator import validate_plan

#: Planned in both modes by make test: the paper's and the real system's jobs. The 100-hole job
#: and the curved skins (which tests/test_surface.py plans on its own) only with --slow.
SLOW_STEMS = ("scale_100", "skin_cylinder", "skin_double")
FAST_JOBS = [p for p in JOBS if p.stem != "scale_1000"]
PLAN_JOBS = [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW_STEMS else p for p in FAST_JOBS]
#: Eq. 12-13 reproduction (issue: 1e-6 s).
EQ12_TOL_S = 1e-6


def _settings(mode: Mode, problem_name: str) -> PlanSettings:
    # The 100-hole paper-mode plan lasts ~30 min: sample it at 8 ms (the longest period that keeps
    # every joint within eta between samples is 9 ms) to keep the test light.
    period = 0.008 if problem_name.startswith("scale_") else 0.004
    return PlanSettings(timing=TimingSettings(mode=mode, period=period))


class _Plans(dict):
    """(job stem, mode) -> (problem, bundle), each planned the first time a test of the session asks
    for it (tests/plans.py shares them with the other files)."""

    def __missing__(self, key):
        stem, mode = key
        self[key] = (plans.problem(stem), plans.bundle(stem, _settings(mode, stem)))
        return self[key]


@pytest.fixture(scope="module")
def bundles():
    return _Plans()


@pytest.fixture(scope="module")
def models():
    """(job stem, mode) -> (problem, typed plan): the plan alone, shared by the run's workers
    (tests/plans.py), for the tests that read nothing but the plan (a bundle is made once per
    worker: only test_assignment_milp needs the stages' results)."""
    return Lazy(lambda key: (plans.problem(key[0]), plans.model(key[0], _settings(key[1], key[0]))))


@pytest.mark.parametrize("mode", [Mode.PAPER, Mode.FAST], ids=lambda m: m.value)
@pytest.mark.parametrize("path", PLAN_JOBS, ids=lambda p: p.stem)
def test_every_problem_plans_and_validates(path: Path, mode: Mode) -> None:
    pr = plans.problem(path.stem)
    plan, _ = split_timings(plans.model(path.stem, _settings(mode, path.stem)))  # the plan alone: shared across workers
    assert validate_plan(plan) == []
    check_schema(plan)  # the typed model (coordplan/planfile/model.py) on the whole plan, samples included
    assert plan["mode"] == mode.value
    assert len(plan["holes"]) == len(pr.job.holes)
    assert plan["makespan_s"] == pytest.approx(plan["robot"]["trajectory"]["t"][-1])
    # Every hole drilled while a head supports it (the real plans leave the first and last unsupported).
    for h in plan["holes"]:
        assert any(s["engaged_s"] <= h["drill_start_s"] and s["released_s"] >= h["drill_end_s"] and h["id"] in s["holes"]
                   for s in plan["supports"])


@pytest.mark.parametrize("name", ["paper_close_even", "paper_close_uneven", "paper_sparse"])
def test_paper_mode_reproduces_eq12_13(name: str, models) -> None:
    pr, m = models[(name, Mode.PAPER)]
    home = tool_pose(pr.workcell.robot.chain, np.array(pr.workcell.robot.home))[0]
    index = {h.id: i for i, h in enumerate(pr.job.holes)}  # the plan's supports name their holes
    expected = paper_engagement_times(pr, (home[0], home[1]), [tuple(index[h] for h in s.holes) for s in m.supports])
    got = [s.engaged_s for s in m.supports]
    assert m.robot_idle_s == 0.0
    assert np.max(np.abs(np.array(got) - np.array(expected))) < EQ12_TOL_S


def test_fast_mode_at_least_twice_as_fast_as_the_real_planner(models) -> None:
    # The real SwarmItFIX planner: 221.9 s (M3) and 361.4 s (50x100), first drill start to last drill end.
    for name, real in (("mrroc_m3", 221.915), ("mrroc_50x100", 361.425)):
        _, m = models[(name, Mode.FAST)]
        assert m.drilling_span_s <= real / 2


def test_paper_mode_matches_the_real_planners_span(models) -> None:
    # Same travel speed and 3 s per hole, every hole supported, no waits: the span is path / v + 3 s
    # per hole. 50x100 is flat: at most the real 361.425 s; M3 rises 8 mm along its path, which the
    # real planner's clock (x, y run length) ignores: within 0.05 s. The real figure is rounded
    # to the millisecond: 1 ms slack. A stroke whose instant reversal at the bottom no joint could
    # follow is timed again with ramps (timing/retime.py): the real planner's clock has no such
    # limit, so each one the plan reports may add RAMPED_STROKE_EXTRA_S.
    _, m = models[("mrroc_50x100", Mode.PAPER)]
    ramped = sum(1 for r in m.diagnostics.timing.retimed_pieces or [] if r.startswith("stroke"))
    assert m.drilling_span_s <= 361.425 + 0.001 + ramped * tolerances.RAMPED_STROKE_EXTRA_S
    _, m = models[("mrroc_m3", Mode.PAPER)]
    assert m.drilling_span_s <= 221.915 + 0.05


@pytest.fixture(scope="module")
def m3_fast_plan(models) -> dict:
    plan, _ = split_timings(models[("mrroc_m3", Mode.FAST)][1])
    assert plan["base_moves"], "the M3 fast plan needs base moves for the broken-step test"
    return plan


def test_head_released_early_is_caught(m3_fast_plan) -> None:
    plan = copy.deepcopy(m3_fast_plan)
    s = plan["supports"][1]
    first = next(h for h in plan["holes"] if h["id"] == s["holes"][0])
    s["released_s"] = first["drill_start_s"] + 0.5
    msgs = [str(v) for v in validate_plan(plan)]
    assert any(f"hole {first['id']}: no head engaged" in m for m in msgs), msgs


def test_joint_past_its_limit_is_caught(m3_fast_plan) -> None:
    plan = copy.deepcopy(m3_fast_plan)
    q = plan["robot"]["trajectory"]["q"]
    i = len(q) // 2
    q[i][2] = plan["robot"]["joint_limits"][2][1] + 0.1
    msgs = [str(v) for v in validate_plan(plan)]
    assert any("joint J3: at" in m and "outside its limits" in m for m in msgs), msgs


def test_base_step_of_70_degrees_is_caught(m3_fast_plan) -> None:
    plan = copy.deepcopy(m3_fast_plan)
    step = plan["base_moves"][0]["steps"][0]
    step["angle_deg"] = 70
    msgs = [str(v) for v in validate_plan(plan)]
    assert any("rotates 70 deg: a swing-and-dock step turns by k x 60 deg" in m for m in msgs), msgs


def test_shared_pins_are_caught(m3_fast_plan) -> None:
    plan = copy.deepcopy(m3_fast_plan)
    a = next(s for s in plan["supports"] if s["agent"] == 0)
    b = next(s for s in plan["supports"] if s["agent"] == 1)
    b["base_pins"] = a["base_pins"]
    msgs = [str(v) for v in validate_plan(plan)]
    assert any("start on shared pins" in m for m in msgs), msgs


#: The command line in this process (conftest.main_cli: the console script's ``main``); the valid
#: plan is validated in a fresh process too (``run_cli``), as a user runs it.
_cli = main_cli


def test_cli_plan_validate_and_refusals(tmp_path: Path, m3_fast_plan) -> None:
    out = tmp_path / "out"
    r = _cli("plan", str(PROBLEMS / "paper_close_uneven.toml"), "--out", str(out), "--mode", "fast", "--quiet",
             "--csv")
    assert r.returncode == 0, r.stderr
    assert all((out / f).exists() for f in ("plan.json", "trajectory.npz", "trajectory.csv", "timings.json"))
    r = run_cli("validate", str(out / "plan.json"))
    assert r.returncode == 0 and "valid" in r.stdout
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t_s,q1_rad,q2_rad,q3_rad,q4_rad,q5_rad,q6_rad"
    # A hand-edited plan: violations printed, exit 1.
    bad = copy.deepcopy(m3_fast_plan)
    bad["base_moves"][0]["steps"][0]["angle_deg"] = 70
    (tmp_path / "bad.json").write_text(dumps(bad))  # samples inline
    r = _cli("validate", str(tmp_path / "bad.json"))
    assert r.returncode == 1 and "rotates 70 deg" in r.stdout
    # A truncated plan: exit 2, one line.
    text = (out / "plan.json").read_text()
    (tmp_path / "cut.json").write_text(text[: len(text) // 2])
    r = _cli("validate", str(tmp_path / "cut.json"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().startswith(f"coordplan validate: error: {tmp_path / 'cut.json'}: not valid JSON")


def test_infeasible_problem_gives_one_line_and_diagnostics() -> None:
    # A hole out of reach beside one in reach, on a 2700 x 2400 mm sheet: `coordplan plan` run once
    # per run and shared with tests/test_report.py (tests/plans.py).
    r, out = plans.far_run()
    assert r.returncode == 2
    assert r.stderr.strip() == r.stderr.strip().splitlines()[0]
    assert "hole FAR: out of the robot's reach" in r.stderr  # check's line (issue 28)
    assert (out / "diagnostics.json").exists() and not (out / "plan.json").exists()
    diag = json.loads((out / "diagnostics.json").read_text())
    assert diag["culprits"] == ["FAR"]


def test_load_plan_refuses_a_schema_break(tmp_path: Path, m3_fast_plan) -> None:
    bad = copy.deepcopy(m3_fast_plan)
    del bad["supports"][0]["engaged_s"]
    (tmp_path / "p.json").write_text(dumps(bad))
    with pytest.raises(PlanFileError, match=r"supports\.0\.engaged_s: Field required"):
        load_plan(tmp_path / "p.json")


def test_written_plan_round_trips(tmp_path: Path, models) -> None:
    _, m = models[("paper_close_even", Mode.FAST)]
    files = write_plan(tmp_path, m)
    plan = load_plan(files[0])
    assert validate_plan(plan) == []
    text = (tmp_path / "plan.json").read_text()
    assert not any(f'"{k}"' in text for k in TIMING_KEYS)  # wall-clock figures live in timings.json
    assert (tmp_path / "timings.json").exists()


def test_full_schema_on_a_small_plan(models) -> None:
    import jsonschema

    model = models[("paper_close_uneven", Mode.FAST)][1]
    plan, _ = split_timings(model)
    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.validate(json.loads(dumps(plan)), schema)  # samples inline
    written, data = plan_json(model)
    jsonschema.validate(json.loads(dumps(split_timings(written)[0])), schema)  # as written: a reference to trajectory.npz
    assert data is not None and written["robot"]["trajectory"]["file"] == "trajectory.npz"


@pytest.mark.parametrize("name", ["paper_sparse", "mrroc_m3"])
def test_assignment_milp(name: str, bundles) -> None:
    from coordplan.schedule.assignment import choose_assignment

    pr, rr = bundles[(name, Mode.FAST)]
    b = make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST), assignment="milp"))
    plan, _ = split_timings(b.plan)
    assert validate_plan(plan) == []
    assert plan["diagnostics"]["time_plan"]["solved"].startswith("MILP (optimal")
    fs = rr.plan.diagnostics.time_plan.fixture_schedule
    assert fs is not None and fs.turn_by_turn_makespan_s is not None
    turn = fs.turn_by_turn_makespan_s
    assert plan["makespan_s"] <= turn + 1e-6  # never worse than turn by turn
    # The MILP itself: one agent per support, the first n supports on agents 0..n-1, and its
    # (optimistic, pin-free) makespan no longer than the exact turn-by-turn plan's.
    from coordplan.pipeline.assemble import robot_segments

    segs = robot_segments(rr.timing)
    choice = choose_assignment(pr, segs, rr.fixture)
    n = pr.workcell.fixture.agents
    assert choice.assignment[:n] == list(range(n))
    assert choice.milp_makespan <= turn + 1e-6


def test_trajectory_file_is_lossless_and_checked(tmp_path: Path, models) -> None:
    """plan.json names trajectory.npz; reading it back gives every sample exactly as planned (the
    plan's 1e-9 resolution), and an edited, swapped or missing file is refused by name."""
    from coordplan.planfile.trajectory_file import (
        DEFLATE_LEVEL,
        QUANTUM,
        decode_column,
        encode_column,
        trajectory_bytes,
    )

    _, m = models[("paper_close_even", Mode.FAST)]
    planned = m.robot.trajectory  # the planner's sampled arrays themselves (pipeline/assemble.py)
    write_plan(tmp_path, m)
    ref = json.loads((tmp_path / "plan.json").read_text())["robot"]["trajectory"]
    assert ref["file"] == "trajectory.npz" and ref["samples"] == len(planned.t)
    plan = load_plan(tmp_path / "plan.json")
    tr = plan.samples()
    for k in ("t", "q", "qd", "qdd"):
        want = np.round(np.asarray(getattr(planned, k)), 9)
        assert np.abs(tr[k] - want).max() <= QUANTUM * 1e-3, k  # integers in 1e-9 units: exact
    x = np.random.default_rng(7).normal(scale=3.0, size=(250_001, 6)).round(9)  # 3 encoding chunks
    assert np.array_equal(decode_column(encode_column(x)), x)  # the same doubles, bit for bit
    # 25029427139 x 1e-9 is 25.029427139000003: read back by dividing, as np.round divides (a
    # plan's end_s once wrote 25.029427139 and its re-written copy 25.029427139000003).
    assert decode_column(encode_column(np.array([25.029427139])))[0] == 25.029427139
    # Members are streamed into the zip a chunk at a time: the same bytes as whole arrays written
    # with numpy's own npy writer (int32 for smooth motion, int64 for the noise's steps, too large for it).
    t = np.arange(len(x)) * 0.004
    cols = {"t": t, "q": np.round(np.sin(np.outer(t, np.arange(1, 7)) * 0.1), 9), "qd": x}
    whole = io.BytesIO()
    with zipfile.ZipFile(whole, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=DEFLATE_LEVEL) as zf:
        for name, col in cols.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, encode_column(col), allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), member.getvalue(),
                        compress_type=zipfile.ZIP_DEFLATED, compresslevel=DEFLATE_LEVEL)
    assert encode_column(cols["q"]).dtype == np.int32 and encode_column(x).dtype == np.int64
    assert trajectory_bytes(cols) == whole.getvalue()
    npz = tmp_path / "trajectory.npz"
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0xFF
    npz.write_bytes(bytes(data))
    with pytest.raises(PlanFileError, match=r"robot\.trajectory\.file: trajectory\.npz does not match robot\.trajectory\.sha256"):
        load_plan(tmp_path / "plan.json")
    npz.unlink()
    with pytest.raises(PlanFileError, match=r"robot\.trajectory\.file: cannot read"):
        load_plan(tmp_path / "plan.json")


@pytest.mark.parametrize("k", [999, 1000, 1001])
def test_validator_step_check_sees_across_its_chunks(k: int, models, monkeypatch) -> None:
    """The validator checks steps and speeds in chunks of samples; a jump at a chunk's edge is caught."""
    import coordplan.validator.motion as V

    monkeypatch.setattr(V, "VALIDATE_CHUNK_SAMPLES", 1000)
    _, m = models[("paper_close_even", Mode.FAST)]
    plan, _ = split_timings(m)
    tr = plan["robot"]["trajectory"]
    q = np.array(tr["q"])
    q[k, 3] += 0.2  # J4 jumps by more than eta between k-1 and k
    bad = {**plan, "robot": {**plan["robot"], "trajectory": {**tr, "q": q}}}
    found = [str(v) for v in validate_plan(bad) if "between samples" in str(v)]
    assert found and "joint J4" in found[0]
