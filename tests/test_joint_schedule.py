"""The global fixture schedule (schedule/joint.py): a relaxation of the LP, optimal against brute
force on a small instance, its goals planned exactly, and better than turn by turn where the
fixture makes the robot wait."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import plans
import pytest
import tolerances as tol
from conftest import PROBLEMS

from coordplan.errors import InfeasibleError
from coordplan.fixture import FixtureSettings, lattice_for, plan_fixture
from coordplan.fixture.planner import place_supports
from coordplan.manipulator.waypoints import SegmentKind
from coordplan.problem import load_problem
from coordplan.schedule.joint import TIME_UNIT_S, JointSettings, evaluate, joint_data, solve_joint
from coordplan.schedule.timeplan import RobotSeg, plan_time
from coordplan.status import Status

#: Synthetic robot: every hole a transfer then a stroke, and a move home at the end [s].
TRANSFER_S, STROKE_S, HOME_S = 2.5, 4.0, 6.0


def _robot(problem) -> list[RobotSeg]:  # noqa: ANN001
    segs = [RobotSeg(SegmentKind.HOME_MOVE, -1, HOME_S)]
    for i in range(len(problem.job.holes)):
        segs += [RobotSeg(SegmentKind.TRANSFER, i, TRANSFER_S), RobotSeg(SegmentKind.STROKE, i, STROKE_S)]
    return segs + [RobotSeg(SegmentKind.HOME_MOVE, len(problem.job.holes) - 1, HOME_S)]


@pytest.fixture(scope="module")
def m3():
    pr = load_problem(PROBLEMS / "mrroc_m3.toml")
    robot = _robot(pr)
    placement = place_supports(pr)
    base = plan_fixture(pr, placement=placement)
    return pr, robot, base, plan_time(pr, robot, base), placement


def _hint(pr, base) -> list[tuple[np.ndarray, int]]:  # noqa: ANN001
    lat = lattice_for(pr.workcell.bench)
    return [(s.head, lat.index[s.base]) for s in base.supports]


def _choice(data, hint) -> list[int]:  # noqa: ANN001
    return [next(k for k, c in enumerate(data.cands[m]) if c.pose == pose and np.allclose(c.head[:2], head[:2]))
            for m, (head, pose) in enumerate(hint)]


@pytest.mark.parametrize("stem", ["mrroc_m3", "paper_sparse", "paper_close_uneven"])
def test_model_never_above_the_lp_for_the_same_goals(stem: str) -> None:
    """For the turn-by-turn plan's own goals the model's makespan is at most the LP's: every model
    duration and constraint is a relaxation of the plan's (the bound's premise)."""
    pr = load_problem(PROBLEMS / f"{stem}.toml")
    robot = _robot(pr)
    placement = place_supports(pr)
    base = plan_fixture(pr, placement=placement)
    assert not base.notes  # agents in turn, as the model assumes
    lp = plan_time(pr, robot, base).makespan
    data = joint_data(pr, robot, placement, FixtureSettings(), JointSettings(candidates=200))
    value = evaluate(data, _choice(data, _hint(pr, base)))
    assert value is not None
    assert value * TIME_UNIT_S <= lp + tol.SCHEDULE_MODEL_S


def test_cp_sat_optimum_equals_brute_force(m3) -> None:  # noqa: ANN001
    """Five supports, five candidates each: CP-SAT's proved optimum equals the best of all 3125
    choices scored by the independent forward pass."""
    pr, robot, base, _, placement = m3
    js = JointSettings(candidates=5)
    data = joint_data(pr, robot, placement, FixtureSettings(), js)
    values = [evaluate(data, list(c)) for c in itertools.product(*(range(len(c)) for c in data.cands))]
    legal = [v for v in values if v is not None]
    assert legal and len(legal) < len(values)  # some choices share pins: the rule is exercised
    res = solve_joint(pr, robot, placement, FixtureSettings(), js=js)
    assert res.status == Status.OPTIMAL
    assert res.bound_s == pytest.approx(min(legal) * TIME_UNIT_S, abs=tol.SCHEDULE_MODEL_S)
    assert res.model_makespan_s == pytest.approx(min(legal) * TIME_UNIT_S, abs=tol.SCHEDULE_MODEL_S)


def test_ties_are_distinct_legal_and_as_short(m3) -> None:  # noqa: ANN001
    """The model's ties (planned exactly beside its answer by the global schedule) are each a
    legal choice, distinct from the answer and from one another, with the answer's model
    makespan, none with less base stepping than the answer; and CP-SAT's probing settings do not
    change the optimum."""
    pr, robot, base, _, placement = m3
    js = JointSettings(candidates=5, ties=4)
    data = joint_data(pr, robot, placement, FixtureSettings(), js)
    res = solve_joint(pr, robot, placement, FixtureSettings(), js=js)
    assert res.status == Status.OPTIMAL and res.find_ties is not None
    ties = res.find_ties(math.inf)
    assert len(ties) >= 1

    def index(goals) -> list[int]:  # noqa: ANN001
        return [next(k for k, c in enumerate(data.cands[m]) if c.pose == g[1] and np.allclose(c.head, g[0]))
                for m, g in enumerate(goals)]

    answer = index(res.goals)
    choices = [index(t) for t in ties]
    assert len({tuple(c) for c in [answer, *choices]}) == 1 + len(choices)
    n = data.agents

    def steps(c: list[int]) -> int:
        return sum(int(data.steps[m][c[m - n], c[m]]) for m in range(n, len(c)))

    for c in choices:  # each at the answer's model makespan (the optimum); some step more
        value = evaluate(data, c)
        assert value is not None
        assert value * TIME_UNIT_S <= res.model_makespan_s + tol.SCHEDULE_MODEL_S
    assert steps(answer) == min(steps(c) for c in [answer, *choices])
    probed = solve_joint(pr, robot, placement, FixtureSettings(),
                         js=JointSettings(candidates=5, probing_level=2, inprocessing=True))
    assert probed.status == Status.OPTIMAL
    assert probed.model_makespan_s == pytest.approx(res.model_makespan_s, abs=tol.SCHEDULE_MODEL_S)


def test_the_retry_reaches_the_probed_optimum(m3, monkeypatch) -> None:  # noqa: ANN001
    """Where the first, quick solve proves no optimum (its limit cut to nothing here), the retry
    with the quick settings (but CP-SAT's LP, stop 51) and a longer limit (stop 41) proves the optimum that the solve with
    CP-SAT's own probing (stop 39's, run alone with ``retry_deterministic_time=0``) proves, and
    the probed solve is then not run; the method says what ran."""
    from coordplan.schedule import cpsat, joint

    pr, robot, _base, _sched, placement = m3
    limits: list[tuple[float, bool]] = []
    levels: list[int] = []  # every CP-SAT solve's probing level (the least stepping's too)
    solve_end, solve = joint._solve_end, cpsat.solve

    def record(data, lo, hi, prefix, hint, js, limit, probing=False, **kw):  # noqa: ANN001, ANN003, ANN202
        limits.append((limit, probing))
        return solve_end(data, lo, hi, prefix, hint, js, limit, probing, **kw)

    def record_solve(md, js, limit, callback=None):  # noqa: ANN001, ANN202
        levels.append(js.probing_level)
        return solve(md, js, limit, callback)

    monkeypatch.setattr(joint, "_solve_end", record)
    monkeypatch.setattr(cpsat, "solve", record_solve)
    cut = JointSettings(candidates=5, fast_deterministic_time=1e-6, retry_deterministic_time=2.0, deterministic_time=5.0)
    quick = solve_joint(pr, robot, placement, FixtureSettings(), js=cut)
    assert limits == [(1e-6, False), (2.0, False)]  # the retry ran, proved it, and nothing after it
    assert levels and set(levels) == {0}
    levels.clear()
    probed = solve_joint(pr, robot, placement, FixtureSettings(), js=dataclasses.replace(cut, retry_deterministic_time=0.0))
    assert limits[2:] == [(1e-6, False), (5.0, True)]
    assert 2 in levels
    assert quick.status == Status.OPTIMAL and probed.status == Status.OPTIMAL
    assert quick.model_makespan_s == pytest.approx(probed.model_makespan_s, abs=tol.SCHEDULE_MODEL_S)
    assert "then 2 at linearization level 0 (it ran), then 5 with it on" in quick.method and "then 2" not in probed.method


def _model_and_start(stem: str, js: JointSettings):  # noqa: ANN202
    """The joint model's data of ``stem`` on the synthetic robot and turn by turn's choice in it."""
    pr = load_problem(PROBLEMS / f"{stem}.toml")
    robot, placement = _robot(pr), place_supports(pr)
    base = plan_fixture(pr, placement=placement)
    data = joint_data(pr, robot, placement, FixtureSettings(), js)
    return data, _choice(data, _hint(pr, base))


@pytest.mark.parametrize("stem", ["mrroc_50x100", "paper_sparse"])
def test_a_search_stopped_at_the_proved_optimum_gives_the_whole_searchs_answer(stem: str, monkeypatch) -> None:  # noqa: ANN001
    """The ties' probed answer stops at the first solution that reaches the optimum the quick
    solve proved (stop 50): its choice is the one the whole limit gives. On mrroc_50x100's model
    the start is already optimal and the whole search goes on for 1.3 deterministic s to prove
    it, so the stopped one does less work; on paper_sparse's the optimum comes several solutions
    after the start (a search stopped at its first solution would not reach it)."""
    from ortools.sat.python import cp_model

    from coordplan.schedule import cpsat, joint

    js = JointSettings()
    data, h0 = _model_and_start(stem, js)
    M = len(data.cands)
    st, _c, T1, _b = joint._solve_end(data, 0, M, [], h0, js, js.fast_deterministic_time)
    assert st == cp_model.OPTIMAL and T1 is not None
    work: list[float] = []
    solve = cpsat.solve

    def record(md, js_, limit, callback=None):  # noqa: ANN001, ANN202
        solver, status = solve(md, js_, limit, callback)
        work.append(solver.deterministic_time)
        return solver, status

    monkeypatch.setattr(cpsat, "solve", record)
    whole = joint._solve_end(data, 0, M, [], h0, js, js.deterministic_time, probing=True)
    stopped = joint._solve_end(data, 0, M, [], h0, js, js.deterministic_time, probing=True, optimum=T1)
    assert whole[1] == stopped[1] and whole[2] == stopped[2] == T1
    if stem == "mrroc_50x100":
        assert work[1] < work[0]
    else:
        start = evaluate(data, h0)
        assert start is not None and start > T1  # the start is not the answer


def test_the_ties_probed_answer_has_its_own_limit(m3, monkeypatch) -> None:  # noqa: ANN001
    """``find_ties`` runs the probed answer (CP-SAT's own probing) with
    ``probed_tie_deterministic_time``, not the one model's ``deterministic_time``, and stops it at
    the proved optimum."""
    from coordplan.schedule import cpsat

    pr, robot, _base, _sched, placement = m3
    calls: list[tuple[float, int, bool]] = []
    solve = cpsat.solve

    def record(md, js_, limit, callback=None):  # noqa: ANN001, ANN202
        calls.append((limit, js_.probing_level, callback is not None))
        return solve(md, js_, limit, callback)

    stops: list[int] = []
    stop_at = cpsat.StopAt

    def record_stop(T, value):  # noqa: ANN001, ANN202
        stops.append(value)
        return stop_at(T, value)

    monkeypatch.setattr(cpsat, "solve", record)
    monkeypatch.setattr(cpsat, "StopAt", record_stop)
    js = JointSettings(candidates=5, ties=4, probed_tie_deterministic_time=0.75)
    res = solve_joint(pr, robot, placement, FixtureSettings(), js=js)
    assert res.status == Status.OPTIMAL and res.find_ties is not None
    calls.clear()
    res.find_ties(math.inf)
    assert calls[0] == (0.75, 2, True)
    assert all(limit < js.deterministic_time for limit, _lvl, _cb in calls)
    assert stops == [round(res.model_makespan_s / TIME_UNIT_S)]  # the quick solve's proved optimum


def test_a_probed_answer_is_kept_only_if_the_model_puts_it_before_the_answers_exact_plan(m3, monkeypatch) -> None:  # noqa: ANN001
    """The probed answer is a candidate only while its model makespan, by the forward pass, lies
    before the answer's exact makespan (the model is a relaxation: at or after it, the choice
    cannot plan shorter). That is the choice's forward pass, not CP-SAT's objective variable,
    which a search stopped at its limit may leave slack above it (stop 50: r712's stood at twice
    its choice's makespan)."""
    from coordplan.schedule import joint

    pr, robot, _base, _sched, placement = m3
    js = JointSettings(candidates=5, ties=4)
    data = joint_data(pr, robot, placement, FixtureSettings(), js)
    res = solve_joint(pr, robot, placement, FixtureSettings(), js=js)
    assert res.status == Status.OPTIMAL
    optimum = round(res.model_makespan_s / TIME_UNIT_S)
    start = joint.first_choice(data, None, 4)
    assert start is not None and evaluate(data, start) == optimum  # this small model's start is optimal
    # The probed solve stood in for: the start, with its objective at the optimum or slack above it.
    cases = [(optimum, math.inf, True), (2 * optimum, math.inf, True), (2 * optimum, (optimum + 1) * TIME_UNIT_S, True),
             (optimum, optimum * TIME_UNIT_S, False), (2 * optimum, (optimum - 1) * TIME_UNIT_S, False)]
    for end, exact_s, kept in cases:
        monkeypatch.setattr(joint, "_solve_end", lambda *a, end=end, **kw: (None, list(start), end, 0.0))
        got = joint._probed_answers(data, None, js, optimum, exact_s)
        assert bool(got) == kept, (end, exact_s)
        assert all((v := evaluate(data, c)) is not None and v * TIME_UNIT_S < exact_s for c in got)


def test_a_probed_answers_least_stepping_keeps_its_choices_makespan_and_tries_the_slack_bound(monkeypatch) -> None:  # noqa: ANN001
    """Short of the optimum, the probed answer's least base stepping is bounded first by its
    choice's model makespan: bounded only by CP-SAT's objective, which a search stopped at its
    limit may leave slack, paper_sparse's optimal choice (65.8 s) became one at 69.7 s that steps
    less, and was dropped where 65.8 s passes (a review's finding, stop 50). The one at the slack
    bound is a second candidate where it too lies before the answer's exact makespan (r601's
    shortest plan came from it)."""
    from coordplan.schedule import joint

    js = JointSettings()
    data, h0 = _model_and_start("paper_sparse", js)
    M = len(data.cands)
    _st, best, T1, _b = joint._solve_end(data, 0, M, [], h0, js, js.fast_deterministic_time)
    assert best is not None and T1 is not None and evaluate(data, best) == T1
    monkeypatch.setattr(joint, "_solve_end", lambda *a, **kw: (None, list(best), 2 * T1, 0.0))  # slack objective
    values = {}
    for exact_s in ((T1 + 1200) * TIME_UNIT_S, (T1 + 4200) * TIME_UNIT_S):
        got = joint._probed_answers(data, h0, js, T1, exact_s)
        values[exact_s] = [evaluate(data, c) for c in got]
    tight, loose = values.values()
    assert len(tight) == 1 and tight[0] is not None and tight[0] <= T1
    assert len(loose) == 2 and loose[0] == tight[0] and loose[1] is not None and T1 < loose[1] < T1 + 4200


def test_global_goals_plan_exactly_and_bound_holds(m3) -> None:  # noqa: ANN001
    """The chosen goals re-plan through the fixture planner (SARSA, pins blocked) and the LP; the
    model's makespan and its bound lie at or below that exact makespan and below turn by turn's."""
    pr, robot, base, sched, placement = m3
    res = solve_joint(pr, robot, placement, FixtureSettings(), _hint(pr, base))
    assert res.status == Status.OPTIMAL and res.bound_s is not None
    n = pr.workcell.fixture.agents
    alt = plan_fixture(pr, assignment=[m % n for m in range(len(res.goals))], placement=placement,
                       goals=[(g[0], g[1]) for g in res.goals])
    lat = lattice_for(pr.workcell.bench)
    assert [lat.index[s.base] for s in alt.supports] == [g[1] for g in res.goals]
    exact = plan_time(pr, robot, alt).makespan
    assert res.bound_s <= res.model_makespan_s + tol.SCHEDULE_MODEL_S
    assert res.model_makespan_s <= exact + tol.SCHEDULE_MODEL_S
    assert res.bound_s <= sched.makespan + tol.SCHEDULE_MODEL_S
    assert exact < sched.makespan  # the synthetic robot waits for the turn-by-turn fixture


def test_rolling_horizon_gives_legal_goals(m3) -> None:  # noqa: ANN001
    """Windows (forced on five supports) give a legal choice, no bound, and the same choice twice."""
    pr, robot, base, _, placement = m3
    js = JointSettings(exact_supports=2, window=3, overlap=1)
    a = solve_joint(pr, robot, placement, FixtureSettings(), _hint(pr, base), js)
    b = solve_joint(pr, robot, placement, FixtureSettings(), _hint(pr, base), js)
    assert a.status == Status.FEASIBLE and a.bound_s is None and a.windows >= 2
    assert np.isfinite(a.model_makespan_s)
    assert [g[1] for g in a.goals] == [g[1] for g in b.goals]


def test_a_goal_on_a_taken_pin_is_refused_by_name(m3) -> None:  # noqa: ANN001
    """A goal sharing a pin with the other agent's base, as the bench stands then, is refused naming
    the support's holes and the constraint."""
    pr, _robot_segs, base, _, placement = m3
    lat = lattice_for(pr.workcell.bench)
    goals = _hint(pr, base)
    taken = set(base.supports[0].base)
    clash = next(i for i, t in enumerate(lat.triangles) if taken & set(t) and t != base.supports[0].base)
    goals[1] = (goals[1][0], clash)
    with pytest.raises(InfeasibleError) as err:
        plan_fixture(pr, assignment=[m % 2 for m in range(len(goals))], placement=placement, goals=goals)
    line = err.value.one_line()
    assert "given base goal" in line and pr.job.holes[base.supports[1].holes[0]].id in line


def test_global_schedule_at_least_halves_the_wait_on_m3() -> None:
    """The real M3 job in fast mode (planned, validated): the robot's wait for the fixture at least
    halved against turn by turn (measured 22.7 s -> 4.4 s), the makespan shorter, and the lower
    bound below the makespan."""
    from coordplan.api import Plan

    # = coordplan.plan(PROBLEMS / "mrroc_m3.toml", mode="fast"[, schedule="turn"]): the same
    # settings, the session's shared plans (tests/plans.py).
    turn = Plan(plans.model("mrroc_m3", plans.settings(schedule="turn")))
    glob = Plan(plans.model("mrroc_m3"))
    fs = glob.model.diagnostics.time_plan.fixture_schedule
    assert fs is not None and fs.used == "global"
    assert glob.robot_idle_s <= turn.robot_idle_s / 2
    assert glob.makespan_s < turn.makespan_s
    assert fs.turn_by_turn_makespan_s == pytest.approx(turn.makespan_s, abs=1e-6)
    assert glob.lower_bound_s <= glob.makespan_s
    assert glob.validate() == []


def test_a_turn_by_turn_refusal_is_planned_globally(monkeypatch) -> None:  # noqa: ANN001
    """When turn by turn refuses the order (injected), the global schedule plans that same order
    alone; the plan is valid and records the refusal it replaced."""
    from coordplan.api import plan
    from coordplan.pipeline import assemble

    def refuse(problem, settings, **kw):  # noqa: ANN001, ANN003, ANN202
        raise InfeasibleError(f"support for hole {problem.job.holes[0].id}: injected", culprits=["P1"])

    monkeypatch.setattr(assemble, "plan_fixture", refuse)
    p = plan(PROBLEMS / "paper_sparse.toml", mode="fast")
    fs = p.model.diagnostics.time_plan.fixture_schedule
    assert fs is not None and fs.used == "global" and "injected" in (fs.turn_by_turn_refusal or "")
    assert fs.turn_by_turn_makespan_s is None
    assert "refused_orders" not in (p.model.diagnostics.order or {})
    assert p.validate() == []


def test_more_agents_never_lengthen_the_global_plan() -> None:
    """A third agent on paper_close_uneven: the global schedule also tries two agents in turn (the
    third unused), so the plan is no longer than with two agents; both validated."""
    import dataclasses

    from coordplan.api import Plan, plan

    pr = plans.problem("paper_close_uneven")
    wc = pr.workcell
    three = dataclasses.replace(pr, workcell=dataclasses.replace(wc, fixture=dataclasses.replace(wc.fixture, agents=3)))
    p2, p3 = Plan(plans.model("paper_close_uneven")), plan(three, mode="fast")  # p2 shared (tests/plans.py)
    fs = p3.model.diagnostics.time_plan.fixture_schedule
    assert fs is not None and fs.tried is not None
    tried = fs.tried
    assert [t["agents_in_turn"] for t in tried] == [3, 2]
    assert p3.makespan_s <= p2.makespan_s + 1e-6
    assert p3.lower_bound_s <= p3.makespan_s
    assert p2.validate() == [] and p3.validate() == []


def test_no_global_schedule_when_the_robot_never_waits() -> None:
    # Turn by turn with no robot wait: the makespan is the robot's own motion, so the joint model
    # is not solved; that makespan is the bound for this order and path.
    from coordplan.pipeline.global_schedule import global_schedule

    pr = load_problem(PROBLEMS / "paper_close_even.toml")
    robot = [RobotSeg(SegmentKind.HOME_MOVE, -1, HOME_S)]
    for i in range(len(pr.job.holes)):  # slow travel (paper mode): the fixture always keeps up
        robot += [RobotSeg(SegmentKind.TRANSFER, i, 60.0), RobotSeg(SegmentKind.STROKE, i, STROKE_S)]
    robot.append(RobotSeg(SegmentKind.HOME_MOVE, len(pr.job.holes) - 1, HOME_S))
    placement = place_supports(pr)
    base = plan_fixture(pr, placement=placement)
    sched = plan_time(pr, robot, base)
    assert sched.robot_idle == pytest.approx(0.0, abs=tol.SCHEDULE_LP_S)
    fx, got, info = global_schedule(pr, robot, FixtureSettings(), placement, base, sched)
    assert fx is base and got is sched and info["used"] == "turn-by-turn"
    assert "tried" not in info and info["why"] == "turn by turn never makes the robot wait"
    assert info["bound_s"] == pytest.approx(sched.makespan, abs=1e-9)
    assert sched.makespan == pytest.approx(sum(s.duration for s in robot), abs=tol.SCHEDULE_LP_S)


def test_solve_makespan_matches_brute_force_and_its_start_is_legal(m3) -> None:  # noqa: ANN001
    """The fixture-aware order search's estimate (solve_makespan, makespan only): on the brute-forced
    instance it reaches the same optimum; its beam-search start is a legal choice, whose forward
    pass is at or above that optimum; an illegal preference is repaired, not used."""
    from coordplan.schedule.joint import solve_makespan, start_choice

    pr, robot, _base, _, placement = m3
    js = JointSettings(candidates=5)
    data = joint_data(pr, robot, placement, FixtureSettings(), js)
    values = [evaluate(data, list(c)) for c in itertools.product(*(range(len(c)) for c in data.cands))]
    best = min(v for v in values if v is not None)
    start = start_choice(data, None, 4)
    assert start is not None
    start_value = evaluate(data, start)
    assert start_value is not None and start_value >= best
    status, choice, value, bound = solve_makespan(data, [-1] * len(data.cands), js, 10.0, 4)
    assert status == Status.OPTIMAL and value is not None and bound is not None
    assert value == pytest.approx(best * TIME_UNIT_S, abs=tol.SCHEDULE_MODEL_S)
    assert evaluate(data, choice) == best


#: mrroc_m3 and paper_sparse: pin-sharing and meeting heads; paper_close_uneven: heads under other
#: supports' holes (the gates before and after a stroke: 93 and 98 entries).
@pytest.mark.parametrize("stem", ["mrroc_m3", "paper_sparse", "paper_close_uneven"])
def test_extended_forward_pass_equals_the_whole_pass(stem: str) -> None:
    """The beam search's one-support extension (extend_state, issue 27) gives every prefix's
    forward pass to the integer: releases, stroke ends, engages, stroke starts, step chain, on
    200 seeded random choices (legal or not: the arithmetic is the same) of the job's own model."""
    from dataclasses import astuple

    from coordplan.schedule.joint_data import _State, extend_state, forward_state

    pr = load_problem(PROBLEMS / f"{stem}.toml")
    placement = place_supports(pr)
    # The synthetic robot, and one whose transfers (0.1 s) are shorter than a head's release and
    # whose strokes (20 s) outlast an agent's relocation, so that a stroke waits for the head
    # before it to leave from under its hole.
    quick = [RobotSeg(s.kind, s.hole, {SegmentKind.TRANSFER: 0.1, SegmentKind.STROKE: 20.0}.get(s.kind, s.duration))
             for s in _robot(pr)]
    for robot in (_robot(pr), quick):
        data = joint_data(pr, robot, placement, FixtureSettings(), JointSettings())
        rng = np.random.default_rng(27)
        M = len(data.cands)
        assert M >= 4
        for _ in range(200):
            choice = [int(rng.integers(len(c))) for c in data.cands]
            st = _State([], {}, 0, 0)
            for m in range(M):
                st = extend_state(data, st, choice, m)
                assert astuple(st) == astuple(forward_state(data, choice, m + 1))


def test_relaxed_bound_is_below_every_choice(m3) -> None:  # noqa: ANN001
    """The model's relaxed bound (the order search skips CP-SAT on an order it rules out, issue 27)
    is at or below the forward pass of every legal choice of the brute-forced instance (3125
    choices), so at or below the optimum; with a robot quicker than the agents (1 s strokes,
    0.1 s transfers) it is above the robot's own time (the bound is not the trivial one)."""
    from coordplan.schedule.joint_data import relaxed_bound

    pr, robot, _base, _, placement = m3
    quick = [RobotSeg(s.kind, s.hole, {SegmentKind.TRANSFER: 0.1, SegmentKind.STROKE: 1.0}.get(s.kind, s.duration))
             for s in robot]
    for segs in (robot, quick):
        data = joint_data(pr, segs, placement, FixtureSettings(), JointSettings(candidates=5))
        low = relaxed_bound(data)
        values = [evaluate(data, list(c)) for c in itertools.product(*(range(len(c)) for c in data.cands))]
        legal = [v for v in values if v is not None]
        assert low is not None and legal
        assert low <= min(legal)
        if segs is quick:
            assert low > sum(lead + dur for row in data.strokes for lead, dur in row) + data.tail


def test_the_one_models_retry_runs_without_the_lp_and_the_rest_with_it(m3, monkeypatch) -> None:  # noqa: ANN001
    """The one model's retry, where the quick solve proved no optimum, runs at
    ``retry_linearization_level`` (0: no LP relaxation, stop 51), every other solve at
    ``linearization_level`` (CP-SAT's default 1), and CP-SAT is given the level it is asked for.
    A quick limit too short to prove m3's optimum brings the retry in; the optimum is the same
    at both levels."""
    from coordplan.schedule import cpsat

    pr, robot, _base, _, placement = m3
    calls: list[tuple[float, int, int]] = []  # (limit, level asked, level CP-SAT ran with)
    solve = cpsat.solve

    def record(md, js_, limit, callback=None):  # noqa: ANN001, ANN202
        solver, status = solve(md, js_, limit, callback)
        calls.append((limit, js_.linearization_level, solver.parameters.linearization_level))
        return solver, status

    monkeypatch.setattr(cpsat, "solve", record)
    # A quick limit of 1e-4 deterministic s proves nothing on m3: the retry runs (asserted below).
    cut = JointSettings(candidates=5, fast_deterministic_time=1e-4)
    res = solve_joint(pr, robot, placement, FixtureSettings(), js=cut)
    assert res.status == Status.OPTIMAL
    assert all(asked == ran for _, asked, ran in calls)
    assert calls[0][:2] == (cut.fast_deterministic_time, 1)  # the quick solve, with the LP
    assert calls[1][:2] == (cut.retry_deterministic_time, 0)  # the retry, without it
    assert {asked for _, asked, _ in calls[2:]} == {1}
    assert "at linearization level 0 (it ran)" in res.method
    calls.clear()
    with_lp = solve_joint(pr, robot, placement, FixtureSettings(),
                          js=dataclasses.replace(cut, retry_linearization_level=1))
    assert calls[1][:2] == (cut.retry_deterministic_time, 1)
    assert with_lp.model_makespan_s == pytest.approx(res.model_makespan_s, abs=tol.SCHEDULE_MODEL_S)
