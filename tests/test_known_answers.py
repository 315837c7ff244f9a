"""Tiny problems whose answers are worked out by hand or by brute force: the time plan's LP, the
support placement's MILP, the assignment MILP."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import tolerances as tol
from conftest import PROBLEMS

from coordplan.fixture import FixtureSettings, lattice_for, plan_fixture
from coordplan.fixture.placement import SUPPORT_DISTANCE_MARGIN_MM, _ring, _valid_mask, place_program, relocation_time
from coordplan.fixture.result import ActionKind
from coordplan.manipulator.waypoints import SegmentKind
from coordplan.problem import Hole, Problem, load_problem
from coordplan.schedule.timeplan import RobotSeg, plan_time

#: The synthetic robot's segment durations [s].
HOME_S, TRANSFER_S, STROKE_S = 6.0, 2.5, 4.0


def _problem(holes: list[tuple[str, float, float]], agents: int | None = None) -> Problem:
    base = load_problem(PROBLEMS / "paper_sparse.toml")
    wc = base.workcell
    if agents is not None:
        wc = dataclasses.replace(wc, fixture=dataclasses.replace(wc.fixture, agents=agents))
    return dataclasses.replace(base, workcell=wc, job=dataclasses.replace(
        base.job, name="known", holes=tuple(Hole(i, x, y) for i, x, y in holes)))


def _robot(n: int) -> list[RobotSeg]:
    segs = [RobotSeg(SegmentKind.HOME_MOVE, -1, HOME_S)]
    for i in range(n):
        segs += [RobotSeg(SegmentKind.TRANSFER, i, TRANSFER_S), RobotSeg(SegmentKind.STROKE, i, STROKE_S)]
    return segs + [RobotSeg(SegmentKind.HOME_MOVE, n - 1, HOME_S)]


def test_two_hole_lp_by_hand() -> None:
    """One agent, two holes 500 mm apart (one support each). By hand: the head engages at
    approach + engage, before the first stroke (home + transfer); the agent releases when that
    stroke ends and its move (release, park, steps, approach, engage: the fixture plan's own
    actions) engages the second support; the second stroke starts at the later of that and the
    robot's own arrival; the makespan adds the stroke and the way home."""
    pr = _problem([("A", 900.0, 950.0), ("B", 1400.0, 930.0)], agents=1)
    fx = plan_fixture(pr)
    assert len(fx.supports) == 2 and fx.supports[1].agent == 0
    first, move = fx.moves
    engaged0 = sum(a.duration for a in first.actions)
    assert [a.name for a in first.actions] == [ActionKind.APPROACH, ActionKind.ENGAGE]
    stroke0 = HOME_S + TRANSFER_S
    assert engaged0 <= stroke0
    released0 = stroke0 + STROKE_S
    engaged1 = released0 + move.duration
    stroke1 = max(released0 + TRANSFER_S, engaged1)
    expected = stroke1 + STROKE_S + HOME_S
    sched = plan_time(pr, _robot(2), fx)
    assert sched.makespan == pytest.approx(expected, abs=tol.SCHEDULE_LP_S)
    assert sched.robot_idle == pytest.approx(stroke1 - (released0 + TRANSFER_S), abs=tol.SCHEDULE_LP_S)
    assert sched.engaged[1][0] == pytest.approx(engaged1, abs=tol.SCHEDULE_LP_S)
    assert move.duration > TRANSFER_S  # the robot does wait: the case is not trivial
    # The binding constraints are read from the solution's duals, by family.
    assert any("support 2 engages" in c for c in sched.critical)


def _block_cost(pr: Problem, cands: np.ndarray, block: tuple[int, ...], settings: FixtureSettings) -> float | None:
    """The placement objective's cost of one block, by brute force over every candidate."""
    p = pr.workcell.process
    H = np.array([[h.x, h.y] for h in pr.job.holes])[list(block)]
    d = np.linalg.norm(cands[:, None, :] - H[None, :, :], axis=2)  # a flat sheet: surface = plane
    ok = np.all((d <= p.max_support_d - SUPPORT_DISTANCE_MARGIN_MM) & (d >= p.safe_d - 1e-9), axis=1)
    if not ok.any():
        return None
    best = float(d[ok].sum(axis=1).min())
    return (settings.w_relocation + settings.w_locomotion * relocation_time(pr)
            + settings.w_distance * best / len(block) / p.max_support_d)


def test_three_hole_placement_against_brute_force() -> None:
    """Three holes 70 mm apart in a row: the MILP's objective and blocks equal the best of the four
    partitions into consecutive blocks, each costed by brute force over every candidate head."""
    pr = _problem([("A", 1200.0, 1100.0), ("B", 1270.0, 1100.0), ("C", 1340.0, 1100.0)])
    settings = FixtureSettings()
    lat = lattice_for(pr.workcell.bench)
    p = pr.workcell.process
    H = np.array([[h.x, h.y] for h in pr.job.holes])
    cands = _ring(H, p.safe_d, p.max_support_d, settings)
    inside, reach = _valid_mask(pr, lat, cands)
    cands = cands[inside & reach]
    best: tuple[float, list[tuple[int, ...]]] | None = None
    for cuts in itertools.product((False, True), repeat=2):  # cut after hole 0, after hole 1
        blocks, cur = [], [0]
        for i, cut in zip((1, 2), cuts):
            if cut:
                blocks.append(tuple(cur))
                cur = []
            cur.append(i)
        blocks.append(tuple(cur))
        costs = [_block_cost(pr, cands, b, settings) for b in blocks]
        if any(c is None for c in costs):
            continue
        total = float(sum(c for c in costs if c is not None))
        if best is None or total < best[0]:
            best = (total, blocks)
    assert best is not None
    res = place_program(pr, lat, settings)
    assert res.objective == pytest.approx(best[0], abs=tol.PLACEMENT_OBJECTIVE)
    assert [s.holes for s in res.supports] == best[1]
    assert len(best[1]) < 3  # one head supports more than one hole: the MILP has a choice to make


def _chain_makespan(robot: list[RobotSeg], fx, assign: list[int], D: np.ndarray, first_engage: float) -> float:
    """The assignment MILP's makespan for a fixed assignment, by its longest path: each agent takes
    its supports in index order; a support engages after its agent's previous support is released
    and the relocation D; a stroke starts after the robot's previous segment and its support's
    engage; a support is released when its last stroke ends."""
    sup_of = {h: s.index for s in fx.supports for h in s.holes}
    prev: dict[int, int] = {}
    last: dict[int, int] = {}
    for s in fx.supports:
        if assign[s.index] in last:
            prev[s.index] = last[assign[s.index]]
        last[assign[s.index]] = s.index
    engaged: dict[int, float] = {}
    released: dict[int, float] = {}
    t = 0.0
    for seg in robot:
        if seg.kind == SegmentKind.STROKE:
            m = sup_of[seg.hole]
            if m not in engaged:
                engaged[m] = first_engage if m not in prev else released[prev[m]] + D[prev[m], m]
            t = max(t, engaged[m])
            released[m] = t + seg.duration
        t += seg.duration
    return t


def test_assignment_milp_against_brute_force() -> None:
    """Five supports, two agents (the first two supports fixed to agents 0 and 1): the MILP's
    makespan equals the best of the 2^3 assignments of the other three, each timed by its longest
    path, and the assignment it returns has that makespan."""
    from coordplan.schedule.assignment import choose_assignment, relocation_times

    pr = _problem([("A", 800.0, 1000.0), ("B", 1050.0, 1000.0), ("C", 1300.0, 1000.0), ("D", 1550.0, 1000.0),
                   ("E", 1750.0, 1000.0)], agents=2)
    fx = plan_fixture(pr)
    M, n = len(fx.supports), pr.workcell.fixture.agents
    assert M == 5
    robot = _robot(len(pr.job.holes))
    D = relocation_times(pr, fx)
    tim = pr.workcell.fixture.timing
    first = tim.to_approach + tim.engage
    best = np.inf
    for rest in itertools.product(range(n), repeat=M - n):
        assign = [*range(n), *rest]
        best = min(best, _chain_makespan(robot, fx, assign, D, first))
    assert np.isfinite(best)
    res = choose_assignment(pr, robot, fx)
    assert res.used == "milp"
    assert res.milp_makespan == pytest.approx(best, rel=tol.ASSIGNMENT_MILP_REL)
    assert _chain_makespan(robot, fx, res.assignment, D, first) == pytest.approx(best, rel=tol.ASSIGNMENT_MILP_REL)
    # Not trivial: taking the supports in turn is worse than the best assignment.
    assert _chain_makespan(robot, fx, [m % n for m in range(M)], D, first) > best + 1.0
