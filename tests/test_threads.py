"""One thread or two per plan (PlanSettings.threads, issue 30): a batch worker plans on one thread,
and its plan is the one a single `coordplan plan` makes on two."""

from __future__ import annotations

from pathlib import Path

import pytest

from coordplan.errors import ProblemError
from coordplan.pipeline import PlanSettings, make_plan
from coordplan.planfile import write_plan
from coordplan.problem import load_problem

ROOT = Path(__file__).resolve().parent.parent


def _job(folder: Path) -> Path:
    """A 3-hole job in the middle of the default sheet, in the table's order."""
    wc = ROOT / "problems" / "workcell_default.toml"
    holes = [(1100.0, 1000.0), (1250.0, 1080.0), (1400.0, 990.0)]
    lines = ['name = "threads"', f'workcell = "{wc}"', 'order = "keep"', ""]
    for i, (x, y) in enumerate(holes):
        lines += ["[[holes]]", f'id = "T{i + 1}"', f"x_mm = {x}", f"y_mm = {y}", ""]
    path = folder / "threads.toml"
    path.write_text("\n".join(lines))
    return path


def test_one_thread_plans_the_same_trajectory_as_two(tmp_path: Path) -> None:
    """The trajectory file is byte-identical, and the plan's figures equal (timings aside)."""
    problem = load_problem(_job(tmp_path))
    out = {}
    for threads in (1, 2):
        bundle = make_plan(problem, PlanSettings(threads=threads))
        folder = tmp_path / f"t{threads}"
        write_plan(folder, bundle.plan, {}, packed=bundle.packed)
        out[threads] = (bundle.plan, (folder / "trajectory.npz").read_bytes())
    (p1, b1), (p2, b2) = out[1], out[2]
    assert b1 == b2
    assert p1.makespan_s == p2.makespan_s and p1.robot_idle_s == p2.robot_idle_s
    assert [s.model_dump() for s in p1.supports] == [s.model_dump() for s in p2.supports]


@pytest.mark.parametrize("threads", [0, 3])
def test_a_thread_count_other_than_one_or_two_is_refused(threads: int) -> None:
    with pytest.raises(ProblemError, match="threads"):
        PlanSettings(threads=threads)


def test_a_large_plans_forked_stages_plan_what_one_thread_plans(tmp_path: Path, monkeypatch) -> None:
    """A large job's fixture stage beside the NLP, the second half of its pieces' first checks
    beside the first half, the second half of its strokes' and transfers' timing beside the first
    half, its physics beside the checks, and its order's evidence (the robot-alone bound) beside
    the sampling, each in a worker forked for it (the thresholds lowered to this 3-hole job): the
    plan one thread makes, bit for bit, and the five did run in other processes (the first halves
    of the checks and of the timing here)."""
    import os

    from coordplan.physics import evaluate
    from coordplan.pipeline import assemble, checked
    from coordplan.pipeline.side_by_side import can_fork
    from coordplan.timing import retime
    from coordplan.timing import robot as timing_robot

    if not can_fork():
        pytest.skip("no worker may be forked here")
    problem = load_problem(_job(tmp_path))
    # Every transfer a joint-space one (Ruckig moves, which pickle as their inputs) and a note on
    # every stroke, in both plans: so that both cross from the timing's second half.
    from coordplan.manipulator import solve_path

    def free(problem, *a, **k):
        import dataclasses

        p = solve_path(problem, *a, **k)
        return dataclasses.replace(p, free_transfers=tuple(range(-1, len(problem.job.holes))))

    monkeypatch.setattr(assemble, "solve_path", free)
    monkeypatch.setattr(timing_robot, "FEED_ERROR_SHARE", 0.0)
    one = make_plan(problem, PlanSettings(threads=1))
    assert sum(s.method == "ruckig (joint-space transfer)" for s in one.timing.segments) >= 2
    assert len(one.timing.notes) >= len(problem.job.holes)
    pids = tmp_path / "pids"
    fixture_stage, verdict, check_piece = assemble._fixture_stage, evaluate.verdict, retime.check_piece
    from coordplan.pipeline.order_block import order_block
    from coordplan.timing.paths import joint_path

    def spied(fn, name):
        def call(*args, **kwargs):
            with pids.open("a") as f:
                f.write(f"{name} {os.getpid()}\n")
            return fn(*args, **kwargs)
        return call

    monkeypatch.setattr(assemble, "FIXTURE_BESIDE_HOLES", 1)
    monkeypatch.setattr(assemble, "ORDER_BLOCK_BESIDE_HOLES", 1)
    monkeypatch.setattr(assemble, "order_block", spied(order_block, "order"))
    monkeypatch.setattr(timing_robot, "SPLIT_TIMING_SEGMENTS", 2)
    monkeypatch.setattr(timing_robot, "joint_path", spied(joint_path, "timing"))
    monkeypatch.setattr(checked, "PACK_DURING_VALIDATION_SAMPLES", 0)
    monkeypatch.setattr(assemble, "NLP_KEPT_WAYPOINTS", 0)
    monkeypatch.setattr(assemble, "_fixture_stage", spied(fixture_stage, "fixture"))
    monkeypatch.setattr(evaluate, "verdict", spied(verdict, "physics"))
    monkeypatch.setattr(retime, "SPLIT_CHECKS_SEGMENTS", 2)
    monkeypatch.setattr(retime, "check_piece", spied(check_piece, "check"))
    two = make_plan(problem, PlanSettings(threads=2))
    ran: dict[str, set[int]] = {}
    for line in pids.read_text().splitlines():
        name, pid = line.split()
        ran.setdefault(name, set()).add(int(pid))
    assert set(ran) == {"fixture", "physics", "check", "order", "timing"}, ran
    assert os.getpid() in ran["timing"] and len(ran["timing"]) >= 2, ran  # (the first half here, the second away)
    assert os.getpid() not in ran["fixture"] | ran["physics"] | ran["order"], ran
    assert os.getpid() in ran["check"] and len(ran["check"]) >= 2, ran  # (the first half here, the second away)
    for bundle, name in ((one, "one"), (two, "two")):
        write_plan(tmp_path / name, bundle.plan, {}, packed=bundle.packed)
    for f in ("plan.json", "trajectory.npz"):
        assert (tmp_path / "one" / f).read_bytes() == (tmp_path / "two" / f).read_bytes(), f
    assert two.plan.physics is not None and two.plan.physics == one.plan.physics
    assert two.timing.notes == one.timing.notes
    # The verdict as the worker sends it: a refusal is raised, a block joins the plan.
    from coordplan.errors import InfeasibleError

    with pytest.raises(InfeasibleError, match="hole T1: stand-in"):
        evaluate.with_physics(problem, two.plan, (None, InfeasibleError("hole T1: stand-in")))
    bare = two.plan.model_copy(update={"physics": None})
    assert evaluate.with_physics(problem, bare, (two.plan.physics, None)).physics == two.plan.physics


@pytest.mark.parametrize("large", [False, True])
@pytest.mark.parametrize("threads", [1, 2])
def test_the_checks_refusal_comes_before_the_physics_error(tmp_path: Path, monkeypatch, large: bool,
                                                            threads: int) -> None:
    """A plan the validator refuses is refused for that, whatever the physics beside it raised (in
    a thread, in a forked worker or after the checks)."""
    from coordplan import validator
    from coordplan.errors import ValidationError
    from coordplan.physics import evaluate
    from coordplan.pipeline import checked

    problem = load_problem(_job(tmp_path))
    if large:
        monkeypatch.setattr(checked, "PACK_DURING_VALIDATION_SAMPLES", 0)

    def broken(*_a, **_k):
        raise RuntimeError("the physics broke")

    monkeypatch.setattr(evaluate, "evaluate_plan", broken)
    monkeypatch.setattr(validator, "validate_plan_report", lambda plan: (["hole T2: hand-broken"], None))
    with pytest.raises(ValidationError, match="hole T2: hand-broken"):
        make_plan(problem, PlanSettings(threads=threads))
    monkeypatch.setattr(validator, "validate_plan_report", lambda plan: ([], None))
    with pytest.raises(RuntimeError, match="the physics broke"):  # (and once the checks pass, its own error)
        make_plan(problem, PlanSettings(threads=threads))


def test_a_refusal_does_not_wait_for_the_physics_beside_it(tmp_path: Path, monkeypatch) -> None:
    """A large plan's checks refuse it while its physics runs in the worker forked beside them: the
    worker is killed and the refusal raised at once (stop 48 noticed the refusal waiting for the
    physics to end). The physics stand-in would sleep PHYSICS_SLEEP_S and then leave a file; with
    the refusal raised, the file is never written and its process is gone."""
    import os
    import time

    from coordplan import validator
    from coordplan.errors import ValidationError
    from coordplan.physics import evaluate
    from coordplan.pipeline import checked
    from coordplan.pipeline.side_by_side import can_fork

    if not can_fork():
        pytest.skip("no worker may be forked here")
    problem = load_problem(_job(tmp_path))
    monkeypatch.setattr(checked, "PACK_DURING_VALIDATION_SAMPLES", 0)
    started, finished = tmp_path / "physics_pid", tmp_path / "physics_finished"
    physics_sleep_s = 300.0  # (a refusal that waited would take this long, then fail below)

    def slow(*_a, **_k):
        started.write_text(str(os.getpid()))
        time.sleep(physics_sleep_s)
        finished.write_text("done")

    monkeypatch.setattr(evaluate, "verdict", slow)

    def refused(plan):
        give_up = time.monotonic() + physics_sleep_s / 2  # (no worker: fail, not wait forever)
        while not started.exists():  # (the worker is under way before the refusal)
            assert time.monotonic() < give_up, "the physics did not start beside the checks"
            time.sleep(0.01)
        return ["hole T2: hand-broken"], None

    monkeypatch.setattr(validator, "validate_plan_report", refused)
    with pytest.raises(ValidationError, match="hole T2: hand-broken"):
        make_plan(problem, PlanSettings(threads=2))
    pid = int(started.read_text())
    assert pid != os.getpid() and not finished.exists()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_the_first_checks_are_each_pieces_own_wherever_they_run(tmp_path: Path, monkeypatch) -> None:
    """retime.first_checks in two halves (one in a forked worker) gives each segment its own
    check, in order, and retime_segments hands each segment's check to that segment's retime."""
    from coordplan.pipeline.side_by_side import beside
    from coordplan.timing import retime

    class Seg:
        def __init__(self, k: int) -> None:
            self.piece, self.hole_id, self.kind, self.duration = k, f"H{k}", "transfer", 1.0

    segs = [Seg(k) for k in range(9)]
    robot = load_problem(_job(tmp_path)).workcell.robot
    monkeypatch.setattr(retime, "SPLIT_CHECKS_SEGMENTS", 2)
    monkeypatch.setattr(retime, "check_piece", lambda robot, piece, *a: retime.PieceCheck(None, ratio=float(piece)))
    want = [float(k) for k in range(9)]
    assert [c.ratio for c in retime.first_checks(robot, segs, 0.004, 1.0, side=beside)] == want
    assert [c.ratio for c in retime.first_checks(robot, segs, 0.004, 1.0)] == want
    handed = []

    def fake_retime(robot, piece, *args):
        handed.append((piece, args[-1].ratio))
        return retime.Retimed(piece, 0, args[-1])

    monkeypatch.setattr(retime, "retime", fake_retime)
    retime.retime_segments(robot, segs, 0.004, 1.0, 4, 1.0, side=beside)
    assert handed == [(k, float(k)) for k in range(9)]


def test_the_first_plans_cost_counts_the_stages_side_by_side_once(tmp_path: Path, monkeypatch) -> None:
    """The order search's budget takes the first plan's cost as its stages' sum, the order's left
    out; where the fixture ran beside the NLP and the timing, the longer of the two."""
    from coordplan.pipeline import assemble
    from coordplan.pipeline.side_by_side import can_fork

    problem = load_problem(_job(tmp_path))
    times = {"order_s": 5.0, "nlp_s": 3.0, "timing_s": 1.0, "fixture_s": 2.5, "global_schedule_s": 0.5}
    assert assemble._plan_cost(problem, PlanSettings(), times) == pytest.approx(7.0)
    monkeypatch.setattr(assemble, "FIXTURE_BESIDE_HOLES", 1)
    beside_cost = 4.5 if can_fork() else 7.0
    assert assemble._plan_cost(problem, PlanSettings(), times) == pytest.approx(beside_cost)
    assert assemble._plan_cost(problem, PlanSettings(threads=1), times) == pytest.approx(7.0)
