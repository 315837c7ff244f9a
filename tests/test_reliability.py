"""Reliability: every bad input refused with its exact one-line message, random jobs never give an
invalid plan, the same input gives the same bytes, and solver failures become clean refusals."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import plans
import pytest
from conftest import PROBLEMS, WORKCELL, ci_examples, main_cli, run_cli
from hypothesis import event, given
from hypothesis import strategies as st

from coordplan.cli import main
from coordplan.errors import CoordplanError, InfeasibleError, SolverError
from coordplan.pipeline import PlanSettings, make_plan
from coordplan.planfile import write_plan
from coordplan.planfile.io import split_timings
from coordplan.problem import Hole, Job, Problem, load_workcell
from coordplan.timing import Mode, TimingSettings
from coordplan.validator import validate_plan

#: The refusal tests run the command line in this process (``main_cli``: the same ``main`` the
#: console script runs, its output captured); the first case of each table runs it in a fresh
#: process too (``run_cli``), so the exit code and the one line are checked across the process
#: boundary as well (docs/testing.md).
_cli = main_cli


def _both(first: bool):  # noqa: ANN202
    """``run_cli`` for the first case of a table, else ``main_cli``."""
    return run_cli if first else main_cli


def _refused(r: subprocess.CompletedProcess[str], command: str) -> str:
    assert r.returncode == 2, (r.stdout, r.stderr)
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    prefix = f"coordplan {command}: error: "
    assert line.startswith(prefix)
    return line[len(prefix):]


WORKCELL_CASES = [
    ("malformed TOML", "pitch_mm = 340.0", "pitch_mm = = 3", "toml: malformed TOML: Invalid value (at line 154, column 12)"),
    ("missing field", "pitch_mm = 340.0\n", "", "bench.pitch_mm: missing required field"),
    ("unknown field", "rows = 8", "rows = 8\nrowz = 8", "bench.rowz = 8: unknown field"),
    ("wrong type", "pitch_mm = 340.0", 'pitch_mm = "wide"', "bench.pitch_mm = 'wide': expected a number"),
    ("NaN", "pitch_mm = 340.0", "pitch_mm = nan", "bench.pitch_mm = nan: must be finite (not NaN or infinite)"),
    ("infinite", "tool_feed_mm_s = 5.0", "tool_feed_mm_s = inf",
     "process.tool_feed_mm_s = inf: must be finite (not NaN or infinite)"),
    ("negative size", "pitch_mm = 340.0", "pitch_mm = -340.0", "bench.pitch_mm = -340.0: must be > 0"),
    ("zero speed", "tool_feed_mm_s = 5.0", "tool_feed_mm_s = 0.0", "process.tool_feed_mm_s = 0.0: must be > 0"),
    ("zero time", "release_s = 0.686", "release_s = 0.0", "fixture.timing.release_s = 0.0: must be > 0"),
    ("agents do not fit", "rows = 8\ncols = 8", "rows = 2\ncols = 3",
     "fixture.agents = 2: cannot fit on the 2x3 bench: at most 1 pin-disjoint bases"),
]


@pytest.mark.parametrize(("name", "old", "new", "message"), WORKCELL_CASES, ids=[c[0] for c in WORKCELL_CASES])
def test_bad_workcell_refused(tmp_path: Path, name: str, old: str, new: str, message: str) -> None:
    _cli = _both(name == WORKCELL_CASES[0][0])
    text = WORKCELL.read_text()
    assert old in text
    wc = tmp_path / "wc.toml"
    wc.write_text(text.replace(old, new, 1))
    assert _refused(_cli("check", str(wc)), "check") == f"{wc}: {message}"
    csv = tmp_path / "h.csv"
    csv.write_text("id,x_mm,y_mm\nA,1200,1100\n")
    out = tmp_path / "out"
    assert _refused(_cli("plan", "--workcell", str(wc), "--holes", str(csv), "--out", str(out)), "plan") == f"{wc}: {message}"
    assert not out.exists()  # nothing written for a bad input


HOLE_CASES = [
    ("malformed CSV", "id,x_mm,y_mm\nA,1200,1100\nB,1250\n", "line 3 = 'B,1250': expected 3 columns"),
    ("non-numeric", "id,x_mm,y_mm\nA,1200,1100\nB,12o0,1100\n", "holes[B].x_mm = '12o0': expected a number"),
    ("NaN coordinate", "id,x_mm,y_mm\nA,1200,1100\nB,nan,1100\n", "holes[B].x_mm = nan: must be finite (not NaN or infinite)"),
    ("missing column", "id,x_mm\nA,1200\n", "header.y_mm: missing required column"),
    ("unknown column", "id,x_mm,y_mm,w_mm\nA,1200,1100,3\n",
     "header.w_mm = 'w_mm': unknown column (allowed: id, x_mm, y_mm, z_mm, diameter_mm, nx, ny, nz)"),
    ("duplicate id", "id,x_mm,y_mm\nA,1200,1100\nA,1250,1100\n", "holes[A].id = 'A': duplicate hole id"),
    ("too close", "id,x_mm,y_mm\nA,1200,1100\nB,1203,1100\n",
     "holes[B] = (1203.0, 1100.0): is 3.00 mm from hole A, closer than process.min_hole_spacing_mm (10)"),
    ("off the sheet", "id,x_mm,y_mm\nA,1200,1100\nOFF,3000,1100\n", "holes[OFF] = (3000.0, 1100.0): lies off the sheet outline"),
    ("empty", "id,x_mm,y_mm\n", "holes = []: the hole list is empty"),
]


@pytest.mark.parametrize(("name", "text", "message"), HOLE_CASES, ids=[c[0] for c in HOLE_CASES])
def test_bad_hole_table_refused(tmp_path: Path, name: str, text: str, message: str) -> None:
    _cli = _both(name == HOLE_CASES[0][0])
    csv = tmp_path / "h.csv"
    csv.write_text(text)
    assert _refused(_cli("check", "--workcell", str(WORKCELL), "--holes", str(csv)), "check") == f"{csv}: {message}"


def _job(tmp_path: Path, outline: str, x: float, y: float, hid: str) -> Path:
    job = tmp_path / "job.toml"
    job.write_text(f'name = "j"\nworkcell = "{WORKCELL}"\n[sheet]\noutline_mm = {outline}\nheight_mm = 1570.0\n'
                   f'thickness_mm = 1.6\n[[holes]]\nid = "{hid}"\nx_mm = {x}\ny_mm = {y}\n')
    return job


BIG = "[[0.0, 0.0], [2700.0, 0.0], [2700.0, 2400.0], [0.0, 2400.0]]"
STRIP = "[[800.0, 1150.0], [1600.0, 1150.0], [1600.0, 1250.0], [800.0, 1250.0]]"
PLAN_CASES = [
    ("too near the edge", STRIP, 1200.0, 1200.0, "EDGE",
     "hole EDGE: too near the sheet edge to be supported (no head position 40-90 mm from it lies 60 mm inside the edge)"),
    ("out of reach", BIG, 2500.0, 2250.0, "FAR",
     "hole FAR: out of the robot's reach (approach point [2500.0, 2250.0, 1575.0] mm)"),
    ("drill cannot be normal", BIG, 2400.0, 900.0, "TILT",
     "hole TILT: drill cannot be normal to the sheet there (approach point [2400.0, 900.0, 1575.0] mm)"),
    ("no collision-free pose", BIG, 2300.0, 1100.0, "LOW",
     "hole LOW: no collision-free pose: the elbow would be 338 mm below the sheet (clearance 23 mm) "
     "(approach point [2300.0, 1100.0, 1575.0] mm)"),
]


@pytest.mark.parametrize(("name", "outline", "x", "y", "hid", "message"), PLAN_CASES, ids=[c[0] for c in PLAN_CASES])
def test_unplannable_hole_refused_by_check_and_plan(tmp_path: Path, name, outline, x, y, hid, message) -> None:
    job = _job(tmp_path, outline, x, y, hid)
    assert _refused(_cli("check", str(job)), "check") == f"{job}: {message}"
    out = tmp_path / "out"
    got = _refused(_cli("plan", str(job), "--out", str(out)), "plan")
    assert got.startswith(f"{job}: hole {hid}: ")
    assert (out / "diagnostics.json").exists() and not (out / "plan.json").exists()
    assert json.loads((out / "diagnostics.json").read_text())["culprits"] == [hid]


@pytest.fixture(scope="module")
def good_plan(tmp_path_factory) -> Path:
    return plans.written("paper_close_even")  # = `coordplan plan ... --mode fast`'s files, shared (tests/plans.py)


def test_truncated_plan_refused_by_validate_and_report(tmp_path: Path, good_plan: Path) -> None:
    cut = tmp_path / "plan.json"
    text = good_plan.read_text()
    cut.write_text(text[: len(text) // 3])
    for cmd in ("validate", "report"):
        msg = _refused(_cli(cmd, str(cut)), cmd)
        assert msg.startswith(f"{cut}: not valid JSON (truncated or edited?): ")
    assert not (tmp_path / "report.html").exists()


def test_hand_edited_plan_refused(tmp_path: Path, good_plan: Path) -> None:
    plan = json.loads(good_plan.read_text())
    plan["holes"][0]["position"] = [1.0, 2.0]
    bad = tmp_path / "plan.json"
    shutil.copy(good_plan.with_name("trajectory.npz"), tmp_path / "trajectory.npz")
    bad.write_text(json.dumps(plan))
    assert _refused(_cli("validate", str(bad)), "validate") == (f"{bad}: holes.0.position: List should have at least 3 items "
                                                             "after validation, not 2 (got [1.0, 2.0])")
    plan = json.loads(good_plan.read_text())
    plan["supports"][0]["released_s"] = plan["supports"][0]["engaged_s"] - 1.0
    bad.write_text(json.dumps(plan))
    r = _cli("validate", str(bad))
    assert r.returncode == 1
    assert "support 1: released before it is engaged" in r.stdout
    missing = tmp_path / "none.json"
    assert _refused(_cli("validate", str(missing)), "validate") == f"{missing}: not found"


# -- property-based: random valid jobs -------------------------------------------------------

SHEET_REGION = ((700.0, 1750.0), (820.0, 1560.0))  # inside the default sheet, less its 60 mm edge margin at the far edge


@st.composite
def random_jobs(draw) -> tuple[Hole, ...]:
    n = draw(st.integers(min_value=1, max_value=8))
    (x0, x1), (y0, y1) = SHEET_REGION
    x = draw(st.floats(x0, x1))
    y = draw(st.floats(y0, y1))
    holes = [Hole("R1", x, y)]
    for i in range(2, n + 1):
        step = draw(st.floats(10.5, 300.0))
        ang = draw(st.floats(0.0, 2 * math.pi))
        x = min(max(x + step * math.cos(ang), x0), x1)
        y = min(max(y + step * math.sin(ang), y0), y1)
        holes.append(Hole(f"R{i}", round(x, 3), round(y, 3)))
    return tuple(holes)


#: CI: 4 jobs (issue 27: the suite under 5 minutes; the agreement test below plans whole-sheet jobs in both
#: modes), --slow: the slow profile's 1000.
@given(random_jobs())
@ci_examples(4)
def test_random_jobs_plan_validly_or_refuse_cleanly(holes) -> None:
    wc = load_workcell(WORKCELL)
    try:
        problem = Problem(wc, Job("random", holes))
        bundle = make_plan(problem, PlanSettings(timing=TimingSettings(mode=Mode.FAST, period=0.008)))
    except CoordplanError as exc:
        msg = exc.one_line()
        assert "\n" not in msg
        ids = {h.id for h in holes}
        named = set(getattr(exc, "culprits", [])) | {i for i in ids if f"holes[{i}]" in msg or f"hole {i}" in msg}
        assert named & ids, msg  # the refusal names a hole of the job
        event(f"refused: {getattr(exc, 'constraint', '') or type(exc).__name__}")
        return
    plan, _ = split_timings(bundle.plan)
    assert validate_plan(plan) == []
    event("planned")


#: CI: 5 jobs (issue 27's suite budget; 8 before: 43 s of one worker), --slow: the slow profile's 1000.
@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.sampled_from([Mode.FAST, Mode.PAPER]))
@ci_examples(5)
def test_random_jobs_over_the_whole_sheet_plan_where_check_accepts_them(seed: int, n: int, mode: Mode) -> None:
    """Issue 28, items 5 and 6: a job as a user brings it (benchmarks/random_jobs.py's tables: 1-6
    holes uniform over the whole default sheet less its edge margin, 40 mm or more apart, in the
    order drawn) that ``coordplan check`` accepts is planned, in either mode, and the plan passes
    the independent validator; a job check refuses is refused by plan too, naming a hole check
    names. (In the default cell check accepts every such job: docs/conventions.md, the reach
    study; so this asserts that they plan.)"""
    from coordplan.bench.cases import RANDOM_MIN_SPACING_MM, random_holes
    from coordplan.pipeline.screen import screen

    wc = load_workcell(WORKCELL)
    holes = tuple(random_holes(seed, n, wc.sheet.outline, RANDOM_MIN_SPACING_MM, wc.process.edge_margin))
    problem = Problem(wc, Job("random", holes))
    settings = PlanSettings(timing=TimingSettings(mode=mode, period=0.008))
    try:
        screen(problem)
    except CoordplanError as exc:
        named = set(getattr(exc, "culprits", []))
        with pytest.raises(CoordplanError) as refused:
            make_plan(problem, settings)
        assert named & set(getattr(refused.value, "culprits", [])), (exc.one_line(), refused.value.one_line())
        event("check refused it, and plan")
        return
    plan, _ = split_timings(make_plan(problem, settings).plan)  # any refusal fails the test
    assert validate_plan(plan) == []
    event(f"planned ({mode.value})")


# -- determinism -----------------------------------------------------------------------------

def test_same_input_same_bytes(tmp_path: Path) -> None:
    """`coordplan plan` in a fresh process and the run's shared plan of the same job (made by
    make_plan in another process of this run, its hash seed and its caches warm from the other
    tests: tests/plans.py) write the same bytes. (Two fresh processes of an ``optimize`` job:
    tests/test_order.py.)"""
    d = tmp_path / "o0"
    r = run_cli("plan", str(PROBLEMS / "mrroc_m3.toml"), "--out", str(d), "--mode", "fast", "--quiet")
    assert r.returncode == 0, r.stderr
    write_plan(tmp_path / "o2", plans.model("mrroc_m3", plans.settings("fast")))
    assert (tmp_path / "o2" / "plan.json").read_bytes() == (d / "plan.json").read_bytes()
    assert (tmp_path / "o2" / "trajectory.npz").read_bytes() == (d / "trajectory.npz").read_bytes()


# -- solver failures become clean refusals ---------------------------------------------------

def _plan_in_process(tmp_path: Path, capsys, *extra: str) -> tuple[int, str, Path]:
    out = tmp_path / "out"
    code = main(["plan", str(PROBLEMS / "paper_close_uneven.toml"), "--out", str(out), "--mode", "fast", "--quiet", *extra])
    err = capsys.readouterr().err.strip()
    return code, err, out


def test_ipopt_iteration_limit_is_a_clean_refusal(tmp_path: Path, capsys, monkeypatch) -> None:
    import dataclasses

    import coordplan.pipeline.assemble as asm
    from coordplan.manipulator import solve_path as real

    # No restart from further chained starts (each fails the same way at one iteration; the
    # restarts have their own test, tests/test_manipulator.py): the refusal is the same line.
    monkeypatch.setattr(asm, "solve_path", lambda pr, s, **kw: real(pr, dataclasses.replace(s, max_iter=1, nlp_restarts=0),
                                                                   **kw))
    code, err, out = _plan_in_process(tmp_path, capsys)
    assert code == 2
    assert "whole-path NLP failed (Maximum_Iterations_Exceeded)" in err
    assert "\n" not in err
    assert (out / "diagnostics.json").exists() and not (out / "plan.json").exists()


@pytest.mark.parametrize("where", ["toppra", "ruckig", "time plan", "time plan limit"])
def test_timing_and_time_plan_failures_are_clean_refusals(tmp_path: Path, capsys, monkeypatch, where: str) -> None:
    import coordplan.schedule.timeplan as tp
    import coordplan.timing.robot as rb
    from coordplan.status import Status

    def fail(*_a, **_k):
        raise SolverError("TOPP-RA" if where == "toppra" else "Ruckig", "injected failure")

    if where == "toppra":
        monkeypatch.setattr(rb, "toppra_move", fail)
    elif where == "ruckig":
        monkeypatch.setattr(rb, "ruckig_move", fail)
    else:
        # The solver's own status is replaced: the refusal names the status it was given (evidence
        # of infeasibility: InfeasibleError; a limit: SolverError, naming HiGHS).
        st = Status.INFEASIBLE if where == "time plan" else Status.TIME_LIMIT
        monkeypatch.setattr(tp, "from_cvxpy", lambda _s: st)
    code, err, out = _plan_in_process(tmp_path, capsys)
    assert code == 2 and "\n" not in err and "Traceback" not in err
    expected = {"toppra": "TOPP-RA: injected failure", "ruckig": "Ruckig: injected failure",
                "time plan": "time plan: the LP is infeasible (cvxpy: optimal)",
                "time plan limit": "HiGHS: time plan: the LP is time_limit (cvxpy: optimal)"}[where]
    assert expected in err
    assert (out / "diagnostics.json").exists() and not (out / "plan.json").exists()
    _ = InfeasibleError


def test_too_long_sampling_period_refused(tmp_path: Path) -> None:
    out = tmp_path / "o"
    msg = _refused(_cli("plan", str(PROBLEMS / "paper_sparse.toml"), "--out", str(out), "--period", "0.02"), "plan")
    assert msg == (f"{PROBLEMS / 'paper_sparse.toml'}: --period = 0.02: must be <= 0.0091 s: at the fastest joint's "
                   "9.60 rad/s a longer period moves it more than eta between samples")


def test_progress_only_on_a_terminal(tmp_path: Path) -> None:
    """`coordplan plan` shows live progress on a terminal, and prints nothing to a pipe's stderr."""
    import os
    import pty

    # paper_close_even: the job a fast plan takes least time on (~4 s, against ~10-15 s for
    # paper_sparse); every stage runs and reports its progress the same way.
    job = ["plan", str(PROBLEMS / "paper_close_even.toml"), "--mode", "fast"]
    r = subprocess.run([sys.executable, "-m", "coordplan", *job, "--out", str(tmp_path / "a")],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == ""
    # On the terminal, the spinner from the first stage on: by default it waits for a run's first
    # second, which a fast machine plans this job in nearly whole (CI's once showed one stage only).
    # rich redraws at its own rate and once more when stopped, so the last stage is the line that is
    # always drawn: the process physics.
    shown_at_once = "import coordplan.cli as c; c._Status.AFTER_S = 0.0; c.run()"  # the command's own exit
    master, slave = pty.openpty()
    p = subprocess.Popen([sys.executable, "-c", shown_at_once, *job, "--out", str(tmp_path / "b")],
                         stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    assert p.wait() == 0
    os.close(master)
    assert re.search(rb"\d+\.\d s  process physics \.\.\.", seen), seen[-500:]
