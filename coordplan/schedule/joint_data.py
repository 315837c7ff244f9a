"""The global fixture schedule's data (schedule/joint.py builds and solves the CP-SAT model on it):
per support, the candidate heads and base poses with their durations, and a candidate choice
evaluated forward in time (the warm start and the exact check of a choice).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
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
        deterministic_time: CP-SAT's deterministic time limit of the one model's solve with
            CP-SAT's own probing and in-processing, where neither the first solve nor the retry
            proved the optimum [CP-SAT's deterministic seconds] (assumption: measured about 0.4
            wall s each on this machine; paper_sparse's 8 supports need ~6 to prove optimality).
        fast_deterministic_time: The first solve's limit, with ``probing_level`` and
            ``inprocessing`` (stop 39: every reference job's model proves optimal in 0.003-0.11;
            one deterministic second lasts 3-4 wall s on a model far from its optimum; a review's
            random 25-30-support models were not proved in 5 and planned up to 8 % longer than
            with probing: hence a second solve with the longer limit) [deterministic s].
        window_deterministic_time: The second solve's limit per window [deterministic s]
            (measured on scale_1000's 13 windows: 2 gives 3381.7 s, 5 gives 3275.5 s in 33 s of
            CP-SAT).
        window_fast_deterministic_time: The first solve's per window [deterministic s] (stop
            39: scale_1000's 8 windows each prove optimal in 0.003-0.006, 0.4-0.5 wall s each).
        seed: CP-SAT's random seed.
        presolve: CP-SAT's presolve (measured: off, a 12-support window of scale_100 solves to
            optimality in 0.6 s; on, its presolve alone spends 2 deterministic seconds on the
            tables).
        probing_level: CP-SAT's ``cp_model_probing_level`` (measured, stop 39: at its default 2
            the one model of random_25_s1-s3 proves optimal in 1.7-2.1 wall s, nearly all of it
            probing and in-processing before the first improvement; at 0 with ``inprocessing``
            off, in 0.22-0.30 s, the same optimum).
        inprocessing: CP-SAT's ``use_sat_inprocessing`` (the same measurement).
        retry_deterministic_time: The one model's second solve, with ``probing_level`` and
            ``inprocessing`` again (and ``retry_linearization_level``), where the first proved no
            optimum; where this one proves none either, the solve with CP-SAT's own probing
            (``deterministic_time``) runs as before stop 41, the shorter answer kept; 0: no
            retry [deterministic s] (measured, stop 41: of seven such models of random
            24-30-hole jobs, the four the probed solve proved were proved with these settings
            in 0.16-3.6 deterministic s (0.7-3.7 wall s, against 2.0-67.4 s with probing); the
            three unproved ones, in 30, gave the probed objective on two and 1.4 % more on one:
            hence a short retry, then the probed solve; measured at CP-SAT's default
            linearization level 1).
        ties: Most of the one model's other choices planned exactly beside its answer [-] (the
            model is a relaxation: it does not see, e.g., a PKM turned the long way round its
            range, so choices it ties differ when planned). Where the optimum is proved, the first
            is the answer of the solve with CP-SAT's own probing (the schedule before stop 39;
            since stop 41 its least-stepping step runs with the quick settings); assumption: 3,
            measured on paper_sparse (51.686 s answer, 51.488 s that one) and mrroc_m3 (69.620 s,
            ties 69.576-69.612 s), each exact plan ~0.3 s.
        probed_tie_deterministic_time: The limit of the ties' probed answer, which stops at the
            optimum the quick solve proved (schedule/joint.py, ``_probed_answers``); short of it,
            its best is planned only where the model puts it before the answer's exact makespan
            [deterministic s] (measured, stop 50: it reaches that
            optimum in 3.15 on paper_sparse and 2.21 on mrroc_m3, whose plans are the same as with
            30; on r534, r601 and r675 of the 1000-job run, 15-30 holes and three of its five
            slowest fast-mode jobs, in 9.7-17.4, 55-154 wall s beside another run; r675's tie
            was 0.019 s shorter than its answer).
        linearization_level: CP-SAT's ``linearization_level`` in every solve but the one model's
            retry (its default, 1: the LP relaxation of the linear constraints).
        retry_linearization_level: CP-SAT's ``linearization_level`` in the one model's retry, the
            solve where the quick one proved no optimum (measured, stop 51, on the 70 models of
            nine jobs' fast plans: at 0, without the LP, the one model's solves reach the same
            status and optimum as at 1, or prove where 1 does not. r469 of the 1000-job run: its
            retry proves in 0.54 deterministic s, 7-11 wall s, where 1 took 3.47, 78 wall s in
            its plan; r077's in 0.24, 1-2 wall s, where 1 took 2.26, 27 s. The LP's work is
            barely counted in CP-SAT's deterministic time: 12-35 wall s per deterministic s in
            those solves, against 1-4 in the others. The quick solve keeps 1, so a plan none of
            whose one-model solves reaches the retry is the same as before: with the quick solve
            at 0 too, another of its equal optima was taken, and 3 of 28 jobs planned shorter
            and 3 longer, by up to 3.9 s. The windows and the probed solves keep 1 too, where 0
            found worse answers within their limits on some of the models).
        tie_gap_s: The ties are planned only when the answer's exact makespan lies more than this
            above the model's bound [s] (assumption: the model's times are floored to 1 ms per
            duration; random_25_s1-s3 plan within 0.013 s of it, where no tie can be shorter).
    """

    candidates: int = 40
    exact_supports: int = 40
    window: int = 12
    overlap: int = 4
    deterministic_time: float = 30.0
    fast_deterministic_time: float = 1.0
    window_deterministic_time: float = 5.0
    window_fast_deterministic_time: float = 0.5
    seed: int = 0
    presolve: bool = False
    probing_level: int = 0
    inprocessing: bool = False
    retry_deterministic_time: float = 5.0
    ties: int = 3
    probed_tie_deterministic_time: float = 4.0
    tie_gap_s: float = 0.05
    linearization_level: int = 1
    retry_linearization_level: int = 0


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


#: Round-off allowed below a whole time unit before a duration is floored [units] (assumption:
#: far above float error, far below one unit).
FLOOR_SLACK = 1e-9


def _floor(x: float) -> int:
    return int(math.floor(x / TIME_UNIT_S + FLOOR_SLACK))


def _floor_all(x: np.ndarray) -> np.ndarray:
    """:func:`_floor` element by element (the same arithmetic)."""
    return np.floor(x / TIME_UNIT_S + FLOOR_SLACK).astype(np.int64)


def _pose_distances(tr: Transitions) -> np.ndarray:
    """All-pairs shortest base-step time between poses on an empty bench [s] (inf: unreachable)."""
    G, _ = step_graph(tr, legal_table(tr, frozenset()))
    return np.asarray(dijkstra(G), dtype=float)


@dataclass
class JointMemo:
    """What joint_data computes per support and candidate, kept between calls on the same job and
    fixture settings (the fixture-aware order search scores many orders whose supports recur;
    issue 27). Pure functions of their keys, so a memo changes no result.

    Attributes:
        cups: (head x, head y, the support's holes' xy sorted) -> cup_yaw's answer.
        poses: (head x, head y) -> the qualifying base poses.
        bodies: (pose, head x, y, z, yaw) -> the agent's solids.
        meets: (the two bodies' identities in ``bodies``, the clearance) -> whether they meet.
        under: (head x, head y, cup yaw) -> the ids of the job's holes within safe_d of the head
            or under its cup.
        distances: The bench's all-pairs base-step times (:func:`_pose_distances`), once.
    """

    cups: dict[tuple[Any, ...], tuple[float, float] | None] = field(default_factory=dict)
    poses: dict[tuple[float, float], list[int]] = field(default_factory=dict)
    bodies: dict[tuple[Any, ...], Pose] = field(default_factory=dict)
    meets: dict[tuple[int, int, float], bool] = field(default_factory=dict)
    under: dict[tuple[float, float, float], tuple[str, ...]] = field(default_factory=dict)
    distances: np.ndarray | None = None

    def clear(self) -> None:
        """Forget every entry (the memory back; a later call computes them again)."""
        for f in fields(self):
            setattr(self, f.name, {} if isinstance(getattr(self, f.name), dict) else None)


def joint_data(problem: Problem, robot: list[RobotSeg], placement: PlacementResult, settings: FixtureSettings,
               js: JointSettings = JointSettings(), agents: int | None = None, memo: JointMemo | None = None
               ) -> JointData:
    """The model's data for ``placement``'s supports and the robot's segments; ``agents``: how
    many agents take the supports in turn (default all of the fixture's; the others stay unused);
    ``memo``: per-candidate results kept from earlier calls on the same job and settings."""
    memo = memo if memo is not None else JointMemo()
    wc = problem.workcell
    fx, tim = wc.fixture, wc.fixture.timing
    lat: Lattice = lattice_for(wc.bench)
    tr = transitions(lat, fx.max_steps, tim)
    if memo.distances is None:
        memo.distances = _pose_distances(tr)
    dist = memo.distances
    holes = problem.job.holes
    hole_xy = np.array([[h.x, h.y] for h in holes])
    cup_need = wc.cup_need
    sups = placement.supports
    n = fx.agents if agents is None else agents
    cands: list[list[Candidate]] = []
    for spec in sups:
        cs: list[Candidate] = []
        own = hole_xy[list(spec.holes)]
        own_key = tuple(sorted(map(tuple, own.tolist())))  # (the same for every head of the support)
        for head in (spec.head, *spec.alternatives):
            if len(cs) >= js.candidates:
                break
            h = np.asarray(head, dtype=float)
            ck = (float(h[0]), float(h[1]), own_key)
            if ck not in memo.cups:
                memo.cups[ck] = cup_yaw(h[:2], fx.head_side, own, hole_xy, cup_need)
            cup = memo.cups[ck]
            if cup is None:
                continue
            qk = (float(h[0]), float(h[1]))
            if qk not in memo.poses:
                memo.poses[qk] = list(qualifying(lat, fx, h[:2], [], settings.base_clearance))
            for q in memo.poses[qk]:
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
        pa = np.array([c.pose for c in a], dtype=int)
        pb = np.array([c.pose for c in b], dtype=int)
        dd = dist[pa[:, None], pb[None, :]] if len(a) and len(b) else np.zeros((len(a), len(b)))
        reach = np.isfinite(dd)
        d0 = np.where(reach, dd, 0.0)
        S = np.where(reach, _floor_all(d0), 0)
        M = np.where(reach, _floor_all(fixed + d0), -1)
        for i, j in zip(*np.nonzero(pa[:, None] == pb[None, :])):  # the same pose: the PKM turns
            ca, cb = a[i], b[j]
            d = turn_between(lat, lat.triangles[ca.pose], ca.head, cb.head)
            M[i, j] = _floor(fixed + (tim.pkm_rotation(d) if d > 1e-9 else 0.0))
            S[i, j] = 0
        move[m], steps[m] = M, S
    sep = fx.head_separation(settings.head_separation)
    def body(c: Candidate) -> Pose:
        key = (c.pose, *map(float, c.head), float(c.yaw))
        got = memo.bodies.get(key)
        if got is None:  # (setdefault: two threads making the same body keep one)
            got = memo.bodies.setdefault(key, hold_pose(fx, wc.bench, np.array([lat.xy[p] for p in lat.triangles[c.pose]]),
                                                        c.head, c.yaw))
        return got

    bodies: list[list[Pose]] = [[body(c) for c in cs] for cs in cands]
    # A meeting's key: the two bodies' identities (the memo keeps every body alive, so each is one
    # body's; an int pair hashes faster than two tuples of floats, issue 27).
    body_keys = [[id(b) for b in bs] for bs in bodies]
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
                mk = (body_keys[s][i], body_keys[t][j], settings.body_clearance)
                if mk not in memo.meets:
                    memo.meets[mk] = meets(bodies[s][i], bodies[t][j], settings.body_clearance)
                F[i, j] = memo.meets[mk]
            pins[(s, t)], meet[(s, t)] = P, F & ~P
    # A head never under a hole being drilled (as the LP: within safe_d, or under the cup).
    under_before: list[list[list[tuple[int, int]]]] = []
    under_after: list[list[list[tuple[int, int]]]] = []
    index_of = {h.id: i for i, h in enumerate(holes)}
    for m, spec in enumerate(sups):
        ub, ua = [], []
        for c in cands[m]:
            uk = (float(c.head[0]), float(c.head[1]), float(c.yaw))
            if uk not in memo.under:
                d = np.linalg.norm(hole_xy - c.head[:2], axis=1)
                under = distance_to_triangle(hole_xy, corners(c.head[:2], fx.head_side, c.yaw)) < cup_need
                memo.under[uk] = tuple(holes[int(h)].id for h in np.where((d < wc.process.safe_d) | under)[0])
            near_idx = sorted(index_of[i] for i in memo.under[uk])
            near = [where[h] for h in near_idx if h not in spec.holes]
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


def _advance(data: JointData, choice: list[int], m: int, R: list[int], end: dict[tuple[int, int], int],
             chain: int, robot_end: int, gate: dict[int, list[int]]) -> tuple[int, list[int], int, int]:
    """Support ``m``'s earliest times given those of the supports before it (``R`` and ``end``,
    which it extends in place with support m's release and stroke ends; ``gate``: stroke index
    -> the earlier supports whose heads lie under it). Returns its engage, stroke starts, step
    start and the base steps' chain after it."""
    n = data.agents
    rp, ae = data.free
    k = choice[m]
    e = data.first
    ss = 0
    if m >= n:
        p = choice[m - n]
        e = R[m - n] + int(data.move[m][p, k])
        steps = int(data.steps[m][p, k])
        ss = R[m - n] + rp
        if steps > 0:
            ss = max(ss, chain)
            chain = ss + steps
            e = max(e, ss + steps + ae)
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
        for s in gate.get(i, ()):
            start = max(start, R[s] + rp)
        starts.append(start)
        t = end[(m, i)] = start + dur
    R[m] = t
    return e, starts, ss, chain


def forward_state(data: JointData, choice: list[int], upto: int) -> _State:
    gate: dict[int, dict[int, list[int]]] = {}
    for s in range(upto):
        for w in data.under_after[s][choice[s]]:
            gate.setdefault(w[0], {}).setdefault(w[1], []).append(s)
    out = _State([0] * upto, {}, 0, 0)
    for m in range(upto):
        e, starts, ss, out.chain = _advance(data, choice, m, out.R, out.end, out.chain, out.robot_end,
                                            gate.get(m, {}))
        out.robot_end = out.R[m]
        out.E.append(e)
        out.S.append(starts)
        out.ss.append(ss)
        out.chains.append(out.chain)
    return out


def extend_state(data: JointData, st: _State, choice: list[int], m: int) -> _State:
    """The forward pass one support further: the state after support ``m`` (candidate
    ``choice[m]``) from ``st``, the state after the first ``m`` supports of ``choice``
    (:func:`forward_state`'s own step, :func:`_advance`, so ``forward_state(data, choice, m + 1)``
    to the integer; ``st`` is not changed). The beam search of :func:`start_choice` extends its
    prefixes by it instead of passing over each one again (issue 27)."""
    gate: dict[int, list[int]] = {}
    for s in range(m):
        for w in data.under_after[s][choice[s]]:
            if w[0] == m:
                gate.setdefault(w[1], []).append(s)
    R, end = [*st.R, 0], dict(st.end)
    e, starts, ss, chain = _advance(data, choice, m, R, end, st.chain, st.robot_end, gate)
    return _State(R, end, R[m], chain, [*st.E, e], [*st.S, starts], [*st.ss, ss], [*st.chains, chain])


def relaxed_bound(data: JointData) -> int | None:
    """A lower bound on the model's makespan over every choice of candidates [time units], or
    None when some agent has no possible move at all: the forward pass with each support's move
    from the agent's support before at its least over the candidate pairs that have one, and no
    base-step chain, pin, meeting or head-under-hole wait (each of those only delays). Every
    legal choice's earliest times are at or above these, support by support, and CP-SAT's model
    holds the same move, stroke and release constraints (schedule/joint.py), so its optimum is
    too. The fixture-aware order search skips CP-SAT on an order this rules out (issue 27)."""
    n = data.agents
    R: list[int] = []
    robot_end = 0
    for m, row in enumerate(data.strokes):
        e = data.first
        if m >= n:
            mv = data.move[m]
            legal = mv[mv >= 0]
            if legal.size == 0:
                return None
            e = R[m - n] + int(legal.min())
        t = robot_end
        for i, (lead, dur) in enumerate(row):
            start = t + lead
            if i == 0:
                start = max(start, e)
            t = start + dur
        R.append(t)
        robot_end = t
    return robot_end + data.tail


def choice_is_legal(data: JointData, choice: list[int], upto: int) -> bool:
    """Whether the first ``upto`` supports of ``choice`` keep the pin rules and every move exists."""
    for (s, t), P in data.pins.items():
        if t < upto and P[choice[s], choice[t]]:
            return False
    return all(data.move[m][choice[m - data.agents], choice[m]] >= 0 for m in range(data.agents, upto))


def evaluate(data: JointData, choice: list[int]) -> int | None:
    """The model's makespan for one candidate per support (earliest times, a forward pass), or None
    when the choice breaks a pin rule. Independent of the CP-SAT model (the tests compare them)."""
    M = len(data.cands)
    if not choice_is_legal(data, choice, M):
        return None
    return forward_state(data, choice, M).robot_end + data.tail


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
    robot ends earliest (:func:`forward_state`), the ``prefer``'d candidate first among equals
    (``prefer[m]`` -1: none for support m)."""
    n = data.agents
    nodes: list[tuple[list[int], _State]] = [([], _State([], {}, 0, 0))]
    for m in range(len(data.cands)):
        ext: list[tuple[int, int, int, list[int], _State]] = []  # (the sort key, ..., its state)
        for pre, pst in nodes:
            for k in range(len(data.cands[m])):
                if m >= n and data.move[m][pre[m - n], k] < 0:
                    continue
                if any(data.pins[(s, m)][pre[s], k] for s in range(max(0, m - n + 1), m)):
                    continue
                ch = [*pre, k]
                st = extend_state(data, pst, ch, m)
                ext.append((st.robot_end, int(prefer is None or prefer[m] != k), st.chain, ch, st))
        if not ext:
            return None
        ext.sort(key=lambda e: (e[0], e[1], e[2], e[3]))
        nodes = [(e[3], e[4]) for e in ext[:width]]
    return nodes[0][0]
