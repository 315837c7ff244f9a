"""The time plan's MILP: which agent takes which support (cvxpy, HiGHS).

Variables: x[m, a] (agent a holds support m), p[i, m] (support i is the previous support of the
agent that holds m), the robot segments' start times, and per support its engage end E[m] and
release start R[m]. Constraints: one agent per support; agent m holds support m for m < n (the n
agents start at the first n supports, placed before the job); every later support has one
predecessor i < m of the same agent, every support at most one successor; E[m] >= R[i] + D[i, m]
when p[i, m] (big-M), D[i, m] the relocation time from support i to m (five-step actions plus the
base move between the supports' nearest qualifying poses on an empty bench, Dijkstra by duration,
or a PKM rotation when one pose reaches both); strokes inside [E, R] of their support; robot
segments in order. Objective: the makespan.

The MILP ignores the other agents' pins (pin conflicts depend on the times it chooses), so its
assignment is then planned exactly: the fixture planner re-plans the moves for that assignment and
the LP (``plan_time``) times them with every constraint;
:func:`coordplan.pipeline.global_schedule.plan_with_assignment` keeps the better of that plan and the
turn-by-turn one (orchestration lives in ``plan/``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from coordplan.fixture import FixturePlan, lattice_for
from coordplan.fixture.goals import qualifying
from coordplan.fixture.moves import legal_table, shortest, transitions
from coordplan.fixture.pkm import turn_between
from coordplan.highs import quiet_highs
from coordplan.manipulator.waypoints import SegmentKind
from coordplan.problem.job import Problem
from coordplan.schedule.timeplan import RobotSeg
from coordplan.status import from_cvxpy

#: HiGHS time limit of the assignment MILP [s].
MILP_TIME_LIMIT_S = 30.0


@dataclass(frozen=True)
class AssignmentResult:
    """What the MILP chose and how the exact re-plan compared."""

    assignment: list[int]
    milp_status: str
    milp_makespan: float
    solve_time: float
    used: str  # "milp" or "round-robin"


def relocation_times(problem: Problem, fixture: FixturePlan) -> np.ndarray:
    """D[i, m]: relocation time from support i to support m for one agent [s] (inf if unreachable)."""
    wc = problem.workcell
    fx, tim = wc.fixture, wc.fixture.timing
    lat = lattice_for(wc.bench)
    tr = transitions(lat, fx.max_steps, tim)
    table = legal_table(tr, frozenset())
    sups = fixture.supports
    fixed = tim.release + tim.to_park + tim.to_approach + tim.engage
    poses = []
    for s in sups:
        q = qualifying(lat, fx, s.head[:2], [])
        poses.append(q)
    M = len(sups)
    D = np.full((M, M), math.inf)
    for i in range(M):
        for m in range(i + 1, M):
            common = set(poses[i]) & set(poses[m])
            if common:
                d = turn_between(lat, lat.triangles[next(iter(common))], sups[i].head, sups[m].head)
                D[i, m] = fixed + tim.pkm_rotation(d)
            elif poses[i] and poses[m]:
                opt = shortest(tr, table, poses[i][0], poses[m][0])
                if opt is not None:
                    D[i, m] = fixed + opt.duration
    return D


def choose_assignment(problem: Problem, robot: list[RobotSeg], fixture: FixturePlan) -> AssignmentResult:
    """Solve the assignment MILP (see the module docstring)."""
    n = problem.workcell.fixture.agents
    sups = fixture.supports
    M = len(sups)
    if M <= n:
        return AssignmentResult(list(range(M)), "trivial", math.nan, 0.0, "round-robin")
    D = relocation_times(problem, fixture)
    big = sum(s.duration for s in robot) + float(np.nanmax(np.where(np.isfinite(D), D, 0.0))) * M + 1.0
    x = cp.Variable((M, n), boolean=True)
    pairs = [(i, m) for m in range(n, M) for i in range(m) if np.isfinite(D[i, m])]
    p = cp.Variable(len(pairs), boolean=True)
    E, R = cp.Variable(M), cp.Variable(M)
    S = cp.Variable(len(robot))
    cons = [cp.sum(x, axis=1) == 1, S >= 0]
    for m in range(n):
        cons.append(x[m, m] == 1)
    by_m: dict[int, list[int]] = {}
    by_i: dict[int, list[int]] = {}
    for k, (i, m) in enumerate(pairs):
        by_m.setdefault(m, []).append(k)
        by_i.setdefault(i, []).append(k)
        cons += [x[m, :] - x[i, :] <= 1 - p[k], x[i, :] - x[m, :] <= 1 - p[k],
                 E[m] >= R[i] + D[i, m] - big * (1 - p[k])]
    for m in range(n, M):
        if m not in by_m:
            return AssignmentResult([s.agent for s in sups], "no feasible predecessor", math.nan, 0.0, "round-robin")
        cons.append(cp.sum(p[by_m[m]]) == 1)
    for ks in by_i.values():
        cons.append(cp.sum(p[ks]) <= 1)
    tim = problem.workcell.fixture.timing
    for m in range(n):
        cons.append(E[m] >= tim.to_approach + tim.engage)
    stroke_of = {s.hole: k for k, s in enumerate(robot) if s.kind == SegmentKind.STROKE}
    for s in sups:
        cons.append(R[s.index] >= E[s.index])
        for h in s.holes:
            k = stroke_of[h]
            cons += [S[k] >= E[s.index], S[k] + robot[k].duration <= R[s.index]]
    for k in range(1, len(robot)):
        cons.append(S[k] >= S[k - 1] + robot[k - 1].duration)
    T = S[len(robot) - 1] + robot[-1].duration
    prob = cp.Problem(cp.Minimize(T), cons)
    quiet_highs()
    t0 = time.perf_counter()
    prob.solve(solver=cp.HIGHS, time_limit=MILP_TIME_LIMIT_S)
    dt = time.perf_counter() - t0
    if not from_cvxpy(prob.status).ok or x.value is None:
        return AssignmentResult([s.agent for s in sups], str(prob.status), math.nan, dt, "round-robin")
    assign = [int(np.argmax(x.value[m])) for m in range(M)]
    return AssignmentResult(assign, str(prob.status), float(T.value), dt, "milp")
