"""The global fixture schedule: every support's head and base pose chosen together with the time
plan, for the makespan (CP-SAT, OR-Tools).

The turn-by-turn planner (fixture/planner.py) picks each support's base pose when its turn comes,
looking one support ahead; the LP then times what it picked. Here one model sees them all:

Decisions, per support m (the placement program's supports, in the hole order): which candidate it
is held from, a candidate being one of the placement's head positions for that block of holes
(its best and its kept alternatives) with one base pose that reaches it (the program's reading of
Eq. 6-8 on an empty bench, docs/fixture.md). Agents take the supports in turn (support m: agent m
mod n), so the supports held around the same time are the n - 1 before and after.

Times (integer milliseconds, every duration rounded down, so the model is a relaxation of the
plan the LP times): the robot's strokes in order with its own transfer times between them; a
support engaged before its first stroke and released after its last; an agent's move from its
previous support: release, park, the base's steps (the exact shortest path on an empty bench,
Dijkstra by duration) or, on the same pose, the PKM's turn (the smaller angle), approach, engage;
base steps of different agents one after the other in support order (as the LP orders them);
poses of supports held around the same time share no pin; two such supports whose heads are closer
than the head separation, or whose bodies would meet (fixture/bodies.py), held one after the
other; a head never under a hole while it is drilled. Objective: the makespan, then the total
base-step time at that makespan.

What it leaves to the exact re-check (fixture planner with these goals, SARSA and Dijkstra with the
other agents' pins blocked, then the LP with every constraint): paths longer because a pin is
taken, a PKM turn the long way round. The re-checked plan is kept only when it is shorter than the
turn-by-turn one (plan/assemble.py).

Scale: up to ``JointSettings.exact_supports`` supports one model over all of them; above, windows
of ``window`` supports slide over the sequence (``overlap`` re-decided in the next window), each
window a model with the supports before it fixed (a rolling horizon). CP-SAT runs on one worker
with a deterministic time limit and a fixed seed, so the same input gives the same plan.

The bound: CP-SAT's best bound of the one-model case is a valid lower bound on the makespan of any
plan in this hole order, from these supports' candidates, with agents in turn (every duration and
constraint of the model is a relaxation of the plan's). Windows give no bound.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.sparse.csgraph import dijkstra

from coordplan.fixture.bodies import Pose, hold_pose, meets
from coordplan.fixture.cup import corners, cup_yaw, distance_to_triangle
from coordplan.fixture.goals import qualifying
from coordplan.fixture.lattice import Lattice, lattice_for
from coordplan.fixture.moves import Transitions, legal_table, step_graph, transitions
from coordplan.fixture.pkm import turn_between
from coordplan.fixture.settings import FixtureSettings
from coordplan.manipulator.waypoints import SegmentKind
from coordplan.problem.job import Problem
from coordplan.schedule.timeplan import RobotSeg
from coordplan.status import Status

if TYPE_CHECKING:
    from coordplan.fixture.placement import PlacementResult

#: The model's time unit [s] (durations are rounded down to it, so the model stays a relaxation).
TIME_UNIT_S = 1e-3


@dataclass(frozen=True)
class JointSettings:
    """Settings of the global fixture schedule.

    Attributes:
        candidates: Most candidates (head position, base pose) kept per support, the placement's
            best head's poses first, nearest the head first [-] (assumption: 80 on the reference
            problems when all are kept; 40 keeps the tables small).
        exact_supports: Up to this many supports, one model over all of them (with a bound) [-].
        window: Supports per window above that [-].
        overlap: Supports of a window re-decided by the next one [-].
        deterministic_time: CP-SAT's deterministic time limit of the one model [CP-SAT's
            deterministic seconds] (assumption: measured about 0.4 wall s each on this machine;
            paper_sparse's 8 supports need ~6 to prove optimality).
        window_deterministic_time: The same, per window [deterministic s] (measured on
            scale_1000's 13 windows: 2 gives 3381.7 s, 5 gives 3275.5 s in 33 s of CP-SAT).
        seed: CP-SAT's random seed.
        presolve: CP-SAT's presolve (measured: off, a 12-support window of scale_100 solves to
            optimality in 0.6 s; on, its presolve alone spends 2 deterministic seconds on the
            tables).
    """

    candidates: int = 40
    exact_supports: int = 40
    window: int = 12
    overlap: int = 4
    deterministic_time: float = 30.0
    window_deterministic_time: float = 5.0
    seed: int = 0
    presolve: bool = False


@dataclass(frozen=True)
class Candidate:
    """One way to hold a support: head position [mm], base pose index, cup yaw [rad]."""

    head: np.ndarray
    pose: int
    yaw: float


@dataclass(frozen=True)
class JointData:
    """The model's data (durations in TIME_UNIT_S units, integers).

    Attributes:
        agents: Number of agents.
        cands: cands[m]: support m's candidates.
        strokes: strokes[m]: support m's strokes in order, as (lead, duration): lead the robot's
            time from the end of the stroke before (the previous support's last, or the start) to
            this one's start.
        tail: From the last stroke's end to the end of the robot's motion.
        move: move[m]: (K_pred, K_m) full relocation times from support m - n (m >= n).
        steps: steps[m]: (K_pred, K_m) base-step times of that move (0 on the same pose).
        pins: pins[(s, t)]: boolean (K_s, K_t), True where the two poses share a pin (t - s < n).
        meet: meet[(s, t)]: boolean (K_s, K_t), True where the heads are too close or the bodies meet.
        under_before: under_before[m][k]: for candidate k, the strokes (support s < m, stroke i)
            that must end before m's approach.
        under_after: under_after[m][k]: the strokes (support t > m, stroke i) that start only
            after m's release and park.
        first: Time of an agent's first support: approach and engage.
        free: Release plus park; approach plus engage (for the one-at-a-time rule).
    """

    agents: int
    cands: list[list[Candidate]]
    strokes: list[list[tuple[int, int]]]
    tail: int
    move: dict[int, np.ndarray]
    steps: dict[int, np.ndarray]
    pins: dict[tuple[int, int], np.ndarray]
    meet: dict[tuple[int, int], np.ndarray]
    under_before: list[list[list[tuple[int, int]]]]
    under_after: list[list[list[tuple[int, int]]]]
    first: int
    free: tuple[int, int]


@dataclass(frozen=True)
class JointResult:
    """What the global schedule chose.

    Attributes:
        status: OPTIMAL (the one model proved optimal), FEASIBLE (a solution; windows or limit),
            INFEASIBLE (no candidate choice keeps the pins apart), or ERROR.
        goals: Per support: (head position [mm], base pose index, cup yaw [rad]), or empty.
        model_makespan_s: The model's makespan [s] (a relaxation of the LP's for these goals).
        bound_s: A valid lower bound (one model only), else None [s].
        method: How it was solved (for the plan's diagnostics).
        windows: Number of models solved.
        solve_time_s: Seconds in CP-SAT; build_time_s: seconds building the data and models.
    """

    status: Status
    goals: list[tuple[np.ndarray, int, float]]
    model_makespan_s: float
    bound_s: float | None
    method: str
    windows: int
    solve_time_s: float
    build_time_s: float
    candidates: list[int] = field(default_factory=list)


def _floor(x: float) -> int:
    return int(math.floor(x / TIME_UNIT_S + 1e-9))


def _pose_distances(tr: Transitions) -> np.ndarray:
    """All-pairs shortest base-step time between poses on an empty bench [s] (inf: unreachable)."""
    G, _ = step_graph(tr, legal_table(tr, frozenset()))
    return np.asarray(dijkstra(G), dtype=float)


def joint_data(problem: Problem, robot: list[RobotSeg], placement: PlacementResult, settings: FixtureSettings,
               js: JointSettings = JointSettings(), agents: int | None = None) -> JointData:
    """The model's data for ``placement``'s supports and the robot's segments; ``agents``: how
    many agents take the supports in turn (default all of the fixture's; the others stay unused)."""
    wc = problem.workcell
    fx, tim = wc.fixture, wc.fixture.timing
    lat: Lattice = lattice_for(wc.bench)
    tr = transitions(lat, fx.max_steps, tim)
    dist = _pose_distances(tr)
    holes = problem.job.holes
    hole_xy = np.array([[h.x, h.y] for h in holes])
    cup_need = wc.cup_need
    sups = placement.supports
    n = fx.agents if agents is None else agents
    cands: list[list[Candidate]] = []
    for spec in sups:
        cs: list[Candidate] = []
        for head in (spec.head, *spec.alternatives):
            if len(cs) >= js.candidates:
                break
            h = np.asarray(head, dtype=float)
            cup = cup_yaw(h[:2], fx.head_side, hole_xy[list(spec.holes)], hole_xy, cup_need)
            if cup is None:
                continue
            for q in qualifying(lat, fx, h[:2], [], settings.base_clearance):
                cs.append(Candidate(h, q, cup[0]))
        cands.append(cs[:js.candidates])
    # The robot: strokes in order; support m's strokes are consecutive.
    starts = np.concatenate([[0.0], np.cumsum([s.duration for s in robot])])
    stroke_k = {s.hole: k for k, s in enumerate(robot) if s.kind == SegmentKind.STROKE}
    strokes: list[list[tuple[int, int]]] = []
    where: dict[int, tuple[int, int]] = {}  # hole -> (support, stroke)
    prev_end = 0.0
    for m, spec in enumerate(sups):
        row = []
        for i, hole in enumerate(spec.holes):
            k = stroke_k[hole]
            row.append((_floor(starts[k] - prev_end), _floor(robot[k].duration)))
            prev_end = float(starts[k + 1])
            where[hole] = (m, i)
        strokes.append(row)
    tail = _floor(starts[-1] - prev_end)
    fixed = tim.release + tim.to_park + tim.to_approach + tim.engage
    move: dict[int, np.ndarray] = {}
    steps: dict[int, np.ndarray] = {}
    for m in range(n, len(sups)):
        a, b = cands[m - n], cands[m]
        M = np.zeros((len(a), len(b)), dtype=np.int64)
        S = np.zeros((len(a), len(b)), dtype=np.int64)
        for i, ca in enumerate(a):
            for j, cb in enumerate(b):
                if ca.pose == cb.pose:
                    d = turn_between(lat, lat.triangles[ca.pose], ca.head, cb.head)
                    M[i, j] = _floor(fixed + (tim.pkm_rotation(d) if d > 1e-9 else 0.0))
                else:
                    dd = dist[ca.pose, cb.pose]
                    if not np.isfinite(dd):
                        M[i, j] = -1
                        continue
                    S[i, j] = _floor(dd)
                    M[i, j] = _floor(fixed + dd)
        move[m], steps[m] = M, S
    sep = fx.head_separation(settings.head_separation)
    bodies: list[list[Pose]] = [[hold_pose(fx, wc.bench, np.array([lat.xy[p] for p in lat.triangles[c.pose]]),
                                           c.head, c.yaw) for c in cs] for cs in cands]
    pins: dict[tuple[int, int], np.ndarray] = {}
    meet: dict[tuple[int, int], np.ndarray] = {}
    pin_of = {p: i for i, p in enumerate(lat.pins)}
    inc = np.zeros((len(lat.triangles), len(lat.pins)), dtype=np.int32)  # pose x pin incidence
    for i, tri in enumerate(lat.triangles):
        inc[i, [pin_of[p] for p in tri]] = 1
    pose_of = [np.array([c.pose for c in cs], dtype=int) for cs in cands]
    heads = [np.array([c.head[:2] for c in cs]).reshape(-1, 2) for cs in cands]
    boxes = [np.array([b.box for b in bs]).reshape(-1, 4) for bs in bodies]
    for s in range(len(sups)):
        for t in range(s + 1, min(len(sups), s + n)):
            P = (inc[pose_of[s]] @ inc[pose_of[t]].T) > 0
            if settings.base_clearance > 0:
                dc = np.linalg.norm(lat.centres[pose_of[s]][:, None] - lat.centres[pose_of[t]][None], axis=2)
                P |= dc < settings.base_clearance - 1e-9
            F = np.linalg.norm(heads[s][:, None] - heads[t][None], axis=2) < sep
            ba, bb = boxes[s][:, None, :], boxes[t][None, :, :]
            box_gap = np.maximum.reduce([ba[..., 0] - bb[..., 2], bb[..., 0] - ba[..., 2], ba[..., 1] - bb[..., 3],
                                         bb[..., 1] - ba[..., 3]])
            for i, j in zip(*np.nonzero(~P & ~F & (box_gap < settings.body_clearance))):
                F[i, j] = meets(bodies[s][i], bodies[t][j], settings.body_clearance)
            pins[(s, t)], meet[(s, t)] = P, F & ~P
    # A head never under a hole being drilled (as the LP: within safe_d, or under the cup).
    under_before: list[list[list[tuple[int, int]]]] = []
    under_after: list[list[list[tuple[int, int]]]] = []
    for m, spec in enumerate(sups):
        ub, ua = [], []
        for c in cands[m]:
            d = np.linalg.norm(hole_xy - c.head[:2], axis=1)
            under = distance_to_triangle(hole_xy, corners(c.head[:2], fx.head_side, c.yaw)) < cup_need
            near = [where[int(h)] for h in np.where((d < wc.process.safe_d) | under)[0] if int(h) not in spec.holes]
            ub.append([w for w in near if w[0] < m])
            ua.append([w for w in near if w[0] > m])
        under_before.append(ub)
        under_after.append(ua)
    return JointData(n, cands, strokes, tail, move, steps, pins, meet, under_before, under_after,
                     _floor(tim.to_approach + tim.engage),
                     (_floor(tim.release + tim.to_park), _floor(tim.to_approach + tim.engage)))


@dataclass
class _State:
    """Earliest times after the first ``upto`` supports of a choice (a forward pass): releases R,
    stroke ends, the robot's last stroke end, the base steps' chain; per support its engage E,
    stroke starts S, step start ss and chain after it (CP-SAT's complete hint)."""

    R: list[int]
    end: dict[tuple[int, int], int]
    robot_end: int
    chain: int
    E: list[int] = field(default_factory=list)
    S: list[list[int]] = field(default_factory=list)
    ss: list[int] = field(default_factory=list)
    chains: list[int] = field(default_factory=list)


def _forward(data: JointData, choice: list[int], upto: int) -> _State:
    n = data.agents
    rp, ae = data.free
    gate: dict[tuple[int, int], list[int]] = {}
    for s in range(upto):
        for w in data.under_after[s][choice[s]]:
            gate.setdefault(w, []).append(s)
    out = _State([0] * upto, {}, 0, 0)
    R, end = out.R, out.end
    robot_end = 0
    chain = 0  # end of the base steps so far (support order)
    for m in range(upto):
        k = choice[m]
        e = data.first
        ss = 0
        if m >= n:
            p = choice[m - n]
            e = R[m - n] + int(data.move[m][p, k])
            st = int(data.steps[m][p, k])
            ss = R[m - n] + rp
            if st > 0:
                ss = max(ss, chain)
                chain = ss + st
                e = max(e, ss + st + ae)
        for s in range(max(0, m - n + 1), m):
            if data.meet[(s, m)][choice[s], k]:
                e = max(e, R[s] + rp + ae)
        for w in data.under_before[m][k]:
            e = max(e, end[w] + ae)
        t = robot_end
        starts = []
        for i, (lead, dur) in enumerate(data.strokes[m]):
            start = t + lead
            if i == 0:
                start = max(start, e)
            for s in gate.get((m, i), ()):
                start = max(start, R[s] + rp)
            starts.append(start)
            t = end[(m, i)] = start + dur
        R[m] = robot_end = t
        out.E.append(e)
        out.S.append(starts)
        out.ss.append(ss)
        out.chains.append(chain)
    out.robot_end, out.chain = robot_end, chain
    return out


def _legal(data: JointData, choice: list[int], upto: int) -> bool:
    """Whether the first ``upto`` supports of ``choice`` keep the pin rules and every move exists."""
    for (s, t), P in data.pins.items():
        if t < upto and P[choice[s], choice[t]]:
            return False
    return all(data.move[m][choice[m - data.agents], choice[m]] >= 0 for m in range(data.agents, upto))


def evaluate(data: JointData, choice: list[int]) -> int | None:
    """The model's makespan for one candidate per support (earliest times, a forward pass), or None
    when the choice breaks a pin rule. Independent of the CP-SAT model (the tests compare them)."""
    M = len(data.cands)
    if not _legal(data, choice, M):
        return None
    return _forward(data, choice, M).robot_end + data.tail


def _build(data: JointData, lo: int, hi: int, prefix: list[int], hint: list[int] | None,
           objective_bound: int | None = None) -> tuple[Any, list[Any], Any, Any]:  # (model, P vars, T, locomotion)
    """The CP-SAT model over supports [lo, hi); the supports before ``lo`` take ``prefix``'s
    candidates and enter as constants (their earliest times, :func:`_forward`)."""
    from ortools.sat.python import cp_model

    n = data.agents
    rp, ae = data.free
    md = cp_model.CpModel()
    pre = _forward(data, prefix, lo)
    horizon = pre.robot_end + sum(lead + dur for row in data.strokes[lo:hi] for lead, dur in row) + data.tail
    horizon += sum(int(data.move[m].max()) if m in data.move else 0 for m in range(lo, hi))
    horizon += (hi - lo) * 2 * (rp + ae) + data.first + pre.chain + 1
    # Every time's upper bound. Too small would cut feasible schedules (and make the bound wrong),
    # so twice the sum of every wait a support can add: loose bounds cost CP-SAT little.
    horizon *= 2
    P: dict[int, Any] = {m: prefix[m] for m in range(lo)}
    R: dict[int, Any] = {m: pre.R[m] for m in range(lo)}
    for m in range(lo, hi):
        P[m] = md.new_int_var(0, len(data.cands[m]) - 1, f"P{m}")
        R[m] = md.new_int_var(0, horizon, f"R{m}")
    E = {m: md.new_int_var(0, horizon, f"E{m}") for m in range(lo, hi)}
    S = {m: [md.new_int_var(0, horizon, f"S{m}_{i}") for i in range(len(data.strokes[m]))] for m in range(lo, hi)}

    def end(w: tuple[int, int]) -> Any:
        return pre.end[w] if w[0] < lo else S[w[0]][w[1]] + data.strokes[w[0]][w[1]][1]

    def table(vars_: list[Any], tuples: list[tuple[int, ...]]) -> None:
        """Allowed tuples over ``vars_``, constants (prefix candidates) filtered out."""
        keep = [i for i, v in enumerate(vars_) if not isinstance(v, int)]
        rows = sorted({tuple(t[i] for i in keep) for t in tuples
                       if all(t[i] == v for i, v in enumerate(vars_) if isinstance(v, int))})
        md.add_allowed_assignments([vars_[i] for i in keep], rows)

    def chose(m: int, k: int) -> Any:
        """True when support m takes candidate k (a literal; constant for the prefix)."""
        b = md.new_bool_var(f"c{m}_{k}")
        md.add(P[m] == k).only_enforce_if(b)
        md.add(P[m] != k).only_enforce_if(b.negated())
        return b

    hints: list[tuple[Any, int]] = []
    full_choice = list(prefix[:lo]) + list(hint[lo:hi]) if hint is not None else []
    full = _forward(data, full_choice, hi) if hint is not None and _legal(data, full_choice, hi) else None
    loco = []
    chain_prev: Any = pre.chain if lo > 0 else None
    prev_end: Any = pre.robot_end
    for m in range(lo, hi):
        for i, (lead, dur) in enumerate(data.strokes[m]):
            md.add(S[m][i] >= prev_end + lead)
            prev_end = S[m][i] + dur
        md.add(S[m][0] >= E[m])
        md.add(R[m] >= S[m][-1] + data.strokes[m][-1][1])
        if full is not None:
            hints += [(P[m], full_choice[m]), (E[m], full.E[m]), (R[m], full.R[m])]
            hints += list(zip(S[m], full.S[m]))
        if m < n:
            md.add(E[m] >= data.first)
            continue
        Ka, Kb = data.move[m].shape
        mv = md.new_int_var(0, int(data.move[m].max()), f"mv{m}")
        st = md.new_int_var(0, int(data.steps[m].max()), f"st{m}")
        moving = md.new_bool_var(f"moving{m}")
        table([P[m - n], P[m], mv, st, moving],
              [(i, j, int(data.move[m][i, j]), int(data.steps[m][i, j]), int(data.steps[m][i, j] > 0))
               for i in range(Ka) for j in range(Kb) if data.move[m][i, j] >= 0])
        md.add(E[m] >= R[m - n] + mv)
        ss = md.new_int_var(0, horizon, f"ss{m}")
        md.add(ss >= R[m - n] + rp)
        md.add(E[m] >= ss + st + ae)
        chain = md.new_int_var(0, horizon, f"chain{m}")
        if chain_prev is not None:
            md.add(ss >= chain_prev).only_enforce_if(moving)
            md.add(chain >= chain_prev)
        md.add(chain >= ss + st).only_enforce_if(moving)
        chain_prev = chain
        loco.append(st)
        if full is not None:
            i0, j0 = full_choice[m - n], full_choice[m]
            hints += [(mv, int(data.move[m][i0, j0])), (st, int(data.steps[m][i0, j0])),
                      (moving, int(data.steps[m][i0, j0] > 0)), (ss, full.ss[m]), (chain, full.chains[m])]
    for (s, t), Pn in data.pins.items():
        if t < lo or t >= hi:
            continue
        Fm = data.meet[(s, t)]
        f = md.new_bool_var(f"f{s}_{t}")
        table([P[s], P[t], f], [(i, j, int(Fm[i, j])) for i in range(Pn.shape[0]) for j in range(Pn.shape[1])
                                if not Pn[i, j]])
        md.add(E[t] >= R[s] + rp + ae).only_enforce_if(f)
        if full is not None:
            hints.append((f, int(Fm[full_choice[s], full_choice[t]])))
    for s in range(lo):  # a prefix head under a hole of the window: its strokes wait
        for t, i in data.under_after[s][prefix[s]]:
            if lo <= t < hi:
                md.add(S[t][i] >= pre.R[s] + rp)
    for m in range(lo, hi):
        for k in range(len(data.cands[m])):
            ub = data.under_before[m][k]
            ua = [w for w in data.under_after[m][k] if w[0] < hi]
            if not ub and not ua:
                continue
            b = chose(m, k)
            if full is not None:
                hints.append((b, int(full_choice[m] == k)))
            for w in ub:
                md.add(E[m] >= end(w) + ae).only_enforce_if(b)
            for t, i in ua:
                md.add(S[t][i] >= R[m] + rp).only_enforce_if(b)
    T = md.new_int_var(0, horizon, "T")
    md.add(T >= R[hi - 1] + (data.tail if hi == len(data.cands) else 0))
    if full is not None:
        hints.append((T, full.R[hi - 1] + (data.tail if hi == len(data.cands) else 0)))
        for var, val in hints:
            md.add_hint(var, val)
    elif hint is not None:
        for m in range(lo, hi):
            md.add_hint(P[m], hint[m])
    if objective_bound is not None:
        md.add(T <= objective_bound)
    return md, [P[m] for m in range(lo, hi)], T, loco


def _solve(md: Any, js: JointSettings, limit: float) -> tuple[Any, Any]:  # (CpSolver, its status)
    from ortools.sat.python import cp_model

    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    solver.parameters.random_seed = js.seed
    solver.parameters.max_deterministic_time = limit
    solver.parameters.cp_model_presolve = js.presolve
    status = solver.solve(md)
    return solver, status


#: A hinted head position is the candidate's when they agree within this [mm] (both come from the
#: placement's candidate list, written to 1e-9 mm).
HEAD_MATCH_MM = 1e-6


def candidate_index(cands: Sequence[Candidate], head: Any, pose: int) -> int | None:
    """The index of the candidate with base pose ``pose`` and head position ``head`` (x, y [mm]),
    or None."""
    xy = np.asarray(head, dtype=float)[:2]
    return next((k for k, c in enumerate(cands) if c.pose == pose and np.allclose(c.head[:2], xy, atol=HEAD_MATCH_MM)),
                None)


def start_choice(data: JointData, prefer: list[int] | None, width: int) -> list[int] | None:
    """A legal candidate per support (pins apart, every move possible), or None when the search
    finds none: a beam search over the supports in order keeping the ``width`` prefixes whose
    robot ends earliest (:func:`_forward`), the ``prefer``'d candidate first among equals
    (``prefer[m]`` -1: none for support m)."""
    n = data.agents
    nodes: list[list[int]] = [[]]
    for m in range(len(data.cands)):
        ext: list[tuple[int, int, int, list[int]]] = []
        for pre in nodes:
            for k in range(len(data.cands[m])):
                if m >= n and data.move[m][pre[m - n], k] < 0:
                    continue
                if any(data.pins[(s, m)][pre[s], k] for s in range(max(0, m - n + 1), m)):
                    continue
                ch = [*pre, k]
                st = _forward(data, ch, m + 1)
                ext.append((st.robot_end, int(prefer is None or prefer[m] != k), st.chain, ch))
        if not ext:
            return None
        ext.sort()
        nodes = [e[3] for e in ext[:width]]
    return nodes[0]


def solve_makespan(data: JointData, prefer: list[int] | None, js: JointSettings, deterministic_time: float,
                   width: int) -> tuple[Status, list[int], float | None, float | None]:
    """One CP-SAT model over every support of ``data``, the makespan only (no base-step objective,
    no windows): the fixture-aware order search's estimate of an order (plan/fixture_order.py).

    CP-SAT starts from ``prefer`` when that choice is legal, else from :func:`start_choice`'s; when
    it finds nothing better within the limit, the start's forward pass is the answer.

    Args:
        data: The model's data (:func:`joint_data`).
        prefer: One candidate index per support, the preferred start (or None).
        js: Seed and presolve of the solve.
        deterministic_time: CP-SAT's deterministic time limit [deterministic s].
        width: Prefixes kept by :func:`start_choice` [-].

    Returns:
        Status (OPTIMAL, FEASIBLE, INFEASIBLE or ERROR), the choice (empty when none), the model's
        makespan [s] and CP-SAT's bound on it [s] (None when not solved, or no bound).
    """
    from ortools.sat.python import cp_model

    M = len(data.cands)
    if M == 0 or min(len(c) for c in data.cands) == 0:
        return Status.INFEASIBLE, [], None, None
    start = (prefer if prefer is not None and min(prefer) >= 0 and evaluate(data, prefer) is not None
             else start_choice(data, prefer, width))
    md, P, T, _loco = _build(data, 0, M, [], start)
    md.minimize(T)
    solver, st = _solve(md, js, deterministic_time)
    if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        choice = [int(solver.value(p)) for p in P]
        return (Status.OPTIMAL if st == cp_model.OPTIMAL else Status.FEASIBLE, choice,
                int(solver.value(T)) * TIME_UNIT_S, int(math.floor(solver.best_objective_bound)) * TIME_UNIT_S)
    if start is not None and st != cp_model.INFEASIBLE:
        value = evaluate(data, start)
        if value is not None:
            return Status.FEASIBLE, list(start), value * TIME_UNIT_S, None
    return (Status.INFEASIBLE if st == cp_model.INFEASIBLE else Status.ERROR), [], None, None


def solve_joint(problem: Problem, robot: list[RobotSeg], placement: PlacementResult, settings: FixtureSettings,
                hint: list[tuple[np.ndarray, int]] | None = None,
                js: JointSettings = JointSettings(), agents: int | None = None) -> JointResult:
    """Choose every support's head and base pose together with the time plan (module docstring).

    ``hint``: the turn-by-turn plan's (head, pose) per support, CP-SAT's first solution when it is
    among the candidates (and its agents took the supports in turn); ``agents``: how many agents
    take the supports in turn (default all).
    """
    from ortools.sat.python import cp_model

    t0 = time.perf_counter()
    data = joint_data(problem, robot, placement, settings, js, agents)
    M = len(data.cands)
    build = time.perf_counter() - t0
    counts = [len(c) for c in data.cands]
    if M == 0 or min(counts) == 0:
        return JointResult(Status.INFEASIBLE, [], math.nan, None, "no candidates", 0, 0.0, build, counts)
    h0: list[int] | None = None
    if hint is not None:
        h0 = []
        for m, (head, pose) in enumerate(hint):
            k = candidate_index(data.cands[m], head, pose)
            h0.append(0 if k is None else k)
    solve_t = 0.0
    windows = 0
    if M <= js.exact_supports:
        md, P, T, loco = _build(data, 0, M, [], h0)
        md.minimize(T)
        tb = time.perf_counter()
        solver, st = _solve(md, js, js.deterministic_time)
        windows = 1
        if st not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            solve_t += time.perf_counter() - tb
            return JointResult(Status.INFEASIBLE if st == cp_model.INFEASIBLE else Status.ERROR, [], math.nan, None,
                               f"CP-SAT {solver.status_name(st)}", windows, solve_t, build, counts)
        T1 = int(solver.value(T))
        bound = int(math.floor(solver.best_objective_bound))
        optimal = st == cp_model.OPTIMAL
        choice = [int(solver.value(p)) for p in P]
        # Then the least base stepping at that makespan.
        md2, P2, T2, loco2 = _build(data, 0, M, [], choice, objective_bound=T1)
        if loco2:
            md2.minimize(sum(loco2))
            solver2, st2 = _solve(md2, js, js.deterministic_time / 2)
            windows += 1
            if st2 in (cp_model.OPTIMAL, cp_model.FEASIBLE):
                choice = [int(solver2.value(p)) for p in P2]
        solve_t += time.perf_counter() - tb
        method = (f"CP-SAT, one model over {M} supports (agents in turn; 1 worker, seed {js.seed}, "
                  f"deterministic limit {js.deterministic_time:g})")
        status = Status.OPTIMAL if optimal else Status.FEASIBLE
        bound_s: float | None = bound * TIME_UNIT_S
    else:
        choice = list(h0) if h0 is not None else [0] * M
        legal = evaluate(data, choice) is not None
        if not legal:
            choice = [0] * M
        kept = 0
        lo = 0
        tb = time.perf_counter()
        while lo < M:
            hi = min(M, lo + js.window)
            md, P, T, loco = _build(data, lo, hi, choice[:lo], choice)
            md.minimize(T)  # the window's end (measured on scale_1000: a locomotion term cost 3 % makespan in the limit)
            solver, st = _solve(md, js, js.window_deterministic_time)
            windows += 1
            if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
                for m in range(lo, hi):
                    choice[m] = int(solver.value(P[m - lo]))
            elif st == cp_model.UNKNOWN and legal:
                kept += 1  # no solution within the limit: the window keeps its start (turn by turn's goals)
            else:
                solve_t += time.perf_counter() - tb
                return JointResult(Status.INFEASIBLE if st == cp_model.INFEASIBLE else Status.ERROR, [], math.nan,
                                   None, f"CP-SAT {solver.status_name(st)} in the window of supports {lo + 1}-{hi}",
                                   windows, solve_t, build, counts)
            if hi == M:
                break
            lo = hi - js.overlap
        solve_t += time.perf_counter() - tb
        method = (f"CP-SAT, rolling horizon: windows of {js.window} supports, {js.overlap} re-decided "
                  f"(agents in turn; 1 worker, seed {js.seed}, deterministic limit {js.window_deterministic_time:g} each)"
                  + (f"; {kept} of {windows} windows found nothing better than their start in that limit" if kept else ""))
        status = Status.FEASIBLE
        bound_s = None
    value = evaluate(data, choice)
    goals = [(data.cands[m][k].head, data.cands[m][k].pose, data.cands[m][k].yaw) for m, k in enumerate(choice)]
    return JointResult(status, goals, math.nan if value is None else value * TIME_UNIT_S, bound_s, method, windows,
                       solve_t, build, counts)


__all__ = ["JointData", "JointResult", "JointSettings", "evaluate", "joint_data", "solve_joint", "solve_makespan",
           "start_choice"]
