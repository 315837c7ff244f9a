"""The global time plan: one LP joins the robot's segments and the fixture's actions.

Decision variables: the start time of every robot segment and of every fixture action. Every
constraint is a difference ``x_j - x_i >= c``:

* robot segments in order, each after the previous one ends (waits allowed between segments,
  never inside one: a stroke, down-dwell-up, is one segment);
* each agent's actions in order (release, park, base steps or PKM rotation, approach, engage);
* a hole's stroke starts after its support's engage ends and ends before that support's
  release starts (so no agent moves while its head is engaged);
* base steps of different agents never overlap: the moves' base phases follow the support
  order, which is the order the fixture planner chose the base poses in (each pose avoids the
  other agents' pins as they stand then);
* two heads closer than the head separation, or two supports whose agents' bodies would meet
  (``FixturePlan.conflicts``), are never held together: the later one's approach starts after
  the earlier one's park ends (every pair of supports of different agents, not only neighbours);
* a head is never under a hole being drilled: it approaches after the stroke of an earlier
  hole within safe_d of it, and parks before the stroke of a later one.

Objective: the makespan (end of the robot's last motion home). A second LP keeps that makespan
and minimises the total holding time (engage to release), so heads engage just in time, and
then the robot's start times (as early as possible).
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sps

from coordplan.fixture.cup import corners, distance_to_triangle
from coordplan.fixture.result import ActionKind, FixturePlan
from coordplan.highs import quiet_highs
from coordplan.manipulator.waypoints import SegmentKind
from coordplan.problem.job import Problem
from coordplan.status import Status, failure, from_cvxpy

#: Makespan slack allowed to the second (holding-time) LP [s].
MAKESPAN_SLACK_S = 1e-7


@dataclass(frozen=True)
class RobotSeg:
    """What the time plan needs of a robot segment: kind (a string of one is turned into it), hole
    index (-1: none), duration [s]."""

    kind: SegmentKind
    hole: int
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", SegmentKind(self.kind))


@dataclass(frozen=True)
class Schedule:
    """The solved time plan.

    Attributes:
        status: coordplan status of the LP.
        problem_kind: ``LP`` (assignment fixed) or ``MILP``.
        makespan: End of the robot's last segment [s].
        robot_starts: Start of every robot segment [s].
        action_starts: action_starts[move][action] [s].
        final_release: For each agent's last support: (support index, release start [s]).
        engaged: Per support: (engaged at [s], released at [s]).
        robot_idle: Total robot waiting between segments [s].
        critical: Human-readable binding constraints on the critical path.
        solve_time: Seconds in the LP solver(s).
        waits: Per robot segment, the wait before it [s].
    """

    status: Status
    problem_kind: str
    makespan: float
    robot_starts: list[float]
    action_starts: list[list[float]]
    final_release: dict[int, float]
    engaged: list[tuple[float, float]]
    robot_idle: float
    critical: list[str]
    solve_time: float
    waits: list[float] = field(default_factory=list)


class Family(str, enum.Enum):
    """The time plan's constraint families (one builder each, as toppra has one class per constraint)."""

    ORIGIN = "origin"
    ROBOT_ORDER = "robot order"
    AGENT_ORDER = "agent order"
    HOLD = "hold"
    BASE_PHASES = "base phases"
    ONE_AT_A_TIME = "one at a time"
    HEAD_UNDER_HOLE = "head under hole"


@dataclass(frozen=True)
class Row:
    """One constraint ``x[j] - x[i] >= c`` [s], its family and its reading for people."""

    i: int
    j: int
    c: float
    family: Family
    label: str


class _Builder:
    def __init__(self) -> None:
        self.n = 0
        self.rows: list[Row] = []

    def var(self) -> int:
        self.n += 1
        return self.n - 1

    def after(self, j: int, i: int, c: float, family: Family, label: str) -> None:
        self.rows.append(Row(i, j, c, family, label))


@dataclass(frozen=True)
class _Vars:
    """The LP's variables: robot segment starts, each move's action starts, the origin, and each
    agent's last release (supports no move leaves)."""

    robot: list[int]
    actions: list[list[int]]
    zero: int
    final: dict[int, int]
    move_to: dict[int, int]
    move_from: dict[int, int]

    def engage_end(self, fixture: FixturePlan, m: int) -> tuple[int, float]:
        mi = self.move_to[m]
        return self.actions[mi][-1], fixture.moves[mi].actions[-1].duration

    def release_start(self, m: int) -> int:
        return self.actions[self.move_from[m]][0] if m in self.move_from else self.final[m]

    def action(self, fixture: FixturePlan, mi: int, kind: ActionKind) -> int:
        """The variable of move ``mi``'s first action of ``kind``."""
        return self.actions[mi][next(j for j, a in enumerate(fixture.moves[mi].actions) if a.name == kind)]


def _variables(b: _Builder, robot: list[RobotSeg], fixture: FixturePlan) -> _Vars:
    moves = fixture.moves
    r_var = [b.var() for _ in robot]
    a_var = [[b.var() for _ in mv.actions] for mv in moves]
    zero = b.var()
    move_to = {mv.to_support: mi for mi, mv in enumerate(moves)}
    move_from = {mv.from_support: mi for mi, mv in enumerate(moves) if mv.from_support is not None}
    final = {s.index: b.var() for s in fixture.supports if s.index not in move_from}
    return _Vars(r_var, a_var, zero, final, move_to, move_from)


def _robot_order(b: _Builder, v: _Vars, robot: list[RobotSeg]) -> None:
    """Robot segments in order, each after the previous one ends."""
    for k in range(1, len(robot)):
        b.after(v.robot[k], v.robot[k - 1], robot[k - 1].duration, Family.ROBOT_ORDER,
                f"robot segment {k} follows segment {k - 1}")


def _agent_order(b: _Builder, v: _Vars, fixture: FixturePlan) -> None:
    """Each move's actions in order."""
    for mi, mv in enumerate(fixture.moves):
        vs = v.actions[mi]
        for j in range(1, len(vs)):
            b.after(vs[j], vs[j - 1], mv.actions[j - 1].duration, Family.AGENT_ORDER,
                    f"agent {mv.agent + 1}: {mv.actions[j].name} after {mv.actions[j - 1].name}")


def _origin(b: _Builder, v: _Vars, fixture: FixturePlan) -> None:
    """The robot and every agent start at t >= 0."""
    b.after(v.robot[0], v.zero, 0.0, Family.ORIGIN, "robot starts at t >= 0")
    for mi, mv in enumerate(fixture.moves):
        b.after(v.actions[mi][0], v.zero, 0.0, Family.ORIGIN, f"agent {mv.agent + 1} starts at t >= 0")


def _holds(b: _Builder, v: _Vars, problem: Problem, robot: list[RobotSeg], fixture: FixturePlan) -> None:
    """A hole's stroke inside its support's hold: after the engage ends, before the release starts."""
    stroke_of = {s.hole: k for k, s in enumerate(robot) if s.kind == SegmentKind.STROKE}
    for s in fixture.supports:
        e_var, e_dur = v.engage_end(fixture, s.index)
        rel = v.release_start(s.index)
        b.after(rel, e_var, e_dur, Family.HOLD, f"support {s.index + 1} holds at least from engage to release")
        for h in s.holes:
            k = stroke_of[h]
            hid = problem.job.holes[h].id
            b.after(v.robot[k], e_var, e_dur, Family.HOLD, f"stroke of hole {hid} starts after support {s.index + 1} engages")
            b.after(rel, v.robot[k], robot[k].duration, Family.HOLD,
                    f"support {s.index + 1} releases after the stroke of hole {hid}")


def _base_phases(b: _Builder, v: _Vars, fixture: FixturePlan) -> None:
    """Base steps of different agents never overlap: their phases follow the support order."""
    phases = []
    for mi, mv in enumerate(fixture.moves):
        idx = [j for j, a in enumerate(mv.actions) if a.name == ActionKind.SAD_STEP]
        if idx:
            phases.append((mv.to_support, v.actions[mi][idx[0]], v.actions[mi][idx[-1]],
                           mv.actions[idx[-1]].duration, mv.agent))
    phases.sort()
    for (m1, _s1, e1, d1, ag1), (m2, s2, _e2, _d2, ag2) in zip(phases, phases[1:]):
        if ag1 != ag2:
            b.after(s2, e1, d1, Family.BASE_PHASES,
                    f"base steps to support {m2 + 1} after the base steps to support {m1 + 1}")


def _one_at_a_time(b: _Builder, v: _Vars, fixture: FixturePlan, sep: float, release_park: float) -> None:
    """Two heads closer than ``sep`` [mm], or two supports whose bodies would meet, never held
    together: the later one's approach after the earlier one's park (``release_park`` [s] after an
    agent's last release)."""
    sup = fixture.supports
    conflicts = set(fixture.conflicts)
    for s in sup:
        for t in sup[s.index + 1:]:
            if t.agent == s.agent:
                continue
            close = float(np.linalg.norm(s.head[:2] - t.head[:2])) < sep
            if not (close or (s.index, t.index) in conflicts):
                continue
            why = "too close" if close else "bodies would meet"
            appr = v.action(fixture, v.move_to[t.index], ActionKind.APPROACH)
            label = f"supports {s.index + 1} and {t.index + 1} {why}: one at a time"
            if s.index in v.move_from:
                mi = v.move_from[s.index]
                park = v.action(fixture, mi, ActionKind.PARK)
                dur = next(a.duration for a in fixture.moves[mi].actions if a.name == ActionKind.PARK)
                b.after(appr, park, dur, Family.ONE_AT_A_TIME, label)
            else:
                b.after(appr, v.final[s.index], release_park, Family.ONE_AT_A_TIME, label)


def _heads_under_holes(b: _Builder, v: _Vars, problem: Problem, robot: list[RobotSeg], fixture: FixturePlan) -> None:
    """A head never under a hole being drilled (within safe_d, or under its cup): it approaches
    after the stroke of an earlier such hole, and leaves before the stroke of a later one."""
    wc = problem.workcell
    proc, fx = wc.process, wc.fixture
    stroke_of = {s.hole: k for k, s in enumerate(robot) if s.kind == SegmentKind.STROKE}
    H = np.array([[h.x, h.y] for h in problem.job.holes])
    need = wc.cup_need
    for s in fixture.supports:
        d = np.linalg.norm(H - s.head[:2], axis=1)
        under = distance_to_triangle(H, corners(s.head[:2], fx.head_side, s.head_yaw)) < need
        appr = v.action(fixture, v.move_to[s.index], ActionKind.APPROACH)
        for h in np.where((d < proc.safe_d) | under)[0]:
            h = int(h)
            if h in s.holes:
                continue  # impossible by placement; the validator would catch it
            k = stroke_of[h]
            hid = problem.job.holes[h].id
            if h < s.holes[0]:
                b.after(appr, v.robot[k], robot[k].duration, Family.HEAD_UNDER_HOLE,
                        f"head of support {s.index + 1} comes under hole {hid} only after it is drilled")
            else:
                b.after(v.robot[k], v.release_start(s.index), fx.timing.release + fx.timing.to_park,
                        Family.HEAD_UNDER_HOLE, f"head of support {s.index + 1} leaves from under hole {hid} before it is drilled")


def plan_time(problem: Problem, robot: list[RobotSeg], fixture: FixturePlan,
              head_separation: float | None = None) -> Schedule:
    """Solve the time plan (see the module docstring).

    Raises:
        InfeasibleError: when HiGHS proves the LP infeasible.
        SolverError: when it fails otherwise.
    """
    fx = problem.workcell.fixture
    sep = fx.head_separation(head_separation)
    b = _Builder()
    v = _variables(b, robot, fixture)
    _robot_order(b, v, robot)
    _agent_order(b, v, fixture)
    _origin(b, v, fixture)
    _holds(b, v, problem, robot, fixture)
    _base_phases(b, v, fixture)
    _one_at_a_time(b, v, fixture, sep, fx.timing.release + fx.timing.to_park)
    _heads_under_holes(b, v, problem, robot, fixture)
    sup = fixture.supports
    r_var, a_var, zero, final = v.robot, v.actions, v.zero, v.final

    def engage_end(m: int) -> tuple[int, float]:
        return v.engage_end(fixture, m)

    def release_start(m: int) -> int:
        return v.release_start(m)

    # Solve: min makespan; then hold it and minimise holding time, then robot start times.
    n = b.n
    rows = b.rows
    A = sps.lil_matrix((len(rows), n))
    c = np.zeros(len(rows))
    for r, row in enumerate(rows):
        A[r, row.j] += 1.0
        A[r, row.i] -= 1.0
        c[r] = row.c
    A = A.tocsr()
    x = cp.Variable(n)
    last = r_var[-1]
    T = x[last] + robot[-1].duration
    cons = [A @ x >= c, x[zero] == 0.0]
    quiet_highs()
    t0 = time.perf_counter()
    p1 = cp.Problem(cp.Minimize(T), cons)
    p1.solve(solver=cp.HIGHS)
    st = from_cvxpy(p1.status)
    if not st.ok:
        raise failure(st, "HiGHS", f"time plan: the LP is {st.value} (cvxpy: {p1.status})", constraint="time plan")
    T_star = float(T.value)
    duals = cons[0].dual_value
    hold = []
    for s in sup:
        e_var, e_dur = engage_end(s.index)
        hold.append(x[release_start(s.index)] - x[e_var] - e_dur)
    hold_sum = cp.sum(cp.hstack(hold)) if hold else 0
    robot_sum = cp.sum(x[r_var]) / max(1, len(r_var))
    p2 = cp.Problem(cp.Minimize(hold_sum + 1e-3 * robot_sum), cons + [T <= T_star + MAKESPAN_SLACK_S])
    p2.solve(solver=cp.HIGHS)
    st2 = from_cvxpy(p2.status)
    if not st2.ok:
        raise failure(st2, "HiGHS", f"time plan: the second LP is {st2.value} (cvxpy: {p2.status})",
                      constraint="time plan")
    solve_time = time.perf_counter() - t0
    X = np.asarray(x.value, dtype=float)
    X = np.round(X, 9)  # the solver's 1e-10 noise would make plan files differ byte-wise
    robot_starts = [float(X[k]) for k in r_var]
    waits = [robot_starts[0]] + [robot_starts[k] - robot_starts[k - 1] - robot[k - 1].duration
                                 for k in range(1, len(robot))]
    engaged = []
    for s in sup:
        e_var, e_dur = engage_end(s.index)
        engaged.append((float(X[e_var] + e_dur), float(X[release_start(s.index)])))
    critical = []
    if duals is not None:
        # Binding constraints (positive duals), the robot's own order left out: what the robot waits for.
        critical = [row.label for r, row in enumerate(rows) if duals[r] > 1e-9 and row.family != Family.ROBOT_ORDER]
    return Schedule(
        status=st, problem_kind="LP", makespan=T_star, robot_starts=robot_starts,
        action_starts=[[float(X[k]) for k in vs] for vs in a_var],
        final_release={m: float(X[k]) for m, k in final.items()}, engaged=engaged,
        robot_idle=float(sum(max(0.0, w) for w in waits)), critical=critical, solve_time=solve_time,
        waits=[max(0.0, w) for w in waits],
    )


def paper_engagement_times(problem: Problem, home_xy: tuple[float, float],
                           supports: list[tuple[int, ...]]) -> list[float]:
    """The paper's Eq. 12-13 time plan, computed by hand for the given supports.

    The TCP moves at tool_feed and each hole takes ``time_per_hole``; support m engages when the TCP
    reaches its first hole and releases when its last hole is drilled:
    ``eng_m = rel_(m-1) + d(drill_m, prev) / tool_feed`` with prev = the TCP home (in x, y) for the
    first support and the last hole of support m-1 otherwise, rel_(-1) = 0, and
    ``rel_m = eng_m + D_m``, D_m the support's drilling time (its strokes and the transfers between
    them). With one hole per support, D_m is the paper's constant support duration. Transfers are
    measured between approach points, like the robot moves (3D; x, y only for a flat sheet).
    """
    proc = problem.workcell.process
    v = proc.tool_feed
    holes = problem.job.holes
    pts = [np.array([h.x, h.y, problem.hole_z(h)]) for h in holes]
    out = []
    rel = 0.0
    prev: np.ndarray | None = None
    for sup in supports:
        first = sup[0]
        d = (math.hypot(pts[first][0] - home_xy[0], pts[first][1] - home_xy[1]) if prev is None
             else float(np.linalg.norm(pts[first] - prev)))
        eng = rel + d / v
        out.append(eng)
        inner = sum(float(np.linalg.norm(pts[b] - pts[a])) for a, b in zip(sup, sup[1:]))
        rel = eng + len(sup) * proc.time_per_hole + inner / v
        prev = pts[sup[-1]]
    return out
