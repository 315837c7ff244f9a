"""A global choice of arm configuration before the whole-path NLP: the ladder graph (issue 28, item 2).

The idea of ROS-Industrial's Descartes planner: one layer ("rung") per hole, holding that hole's
candidate configurations at its approach point: every closed-form IK branch of the NS16
(:mod:`coordplan.manipulator.branches`) at ``LadderSettings.rolls`` samples of the free roll about
the drill axis, screened for the joint limits (with the planner's margin and Eq. 3), the wrist-bend
limit and every arm body's clearance above the sheet. An edge joins each candidate of one hole to
each of the next, weighted by the time a joint move between them takes at the joints' speed limits
(the slowest joint's ``|dq| / v_max``); an edge whose largest joint change the transfer's waypoints
cannot take within eta (``LadderSettings.step_fraction`` of eta per step, the rest left to the
NLP) costs ``INFEASIBLE_EDGE_S`` more. The first rung's candidates cost their move from home, the
last's their move home. The shortest path through this DAG is a dynamic program over the rungs.

The chosen configurations start the NLP: each waypoint is solved (damped least squares) from the
chosen configuration of its hole, transfers from the straight joint-space blend of their ends'.

A hole with no candidate is checked once more by the pose solver's random starts (the roll samples
may miss a narrow window of clear poses); when that finds none either, the hole is refused, in the
same line by ``coordplan check`` and ``coordplan plan`` (:func:`hole_refusals`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.manipulator.branches import branch_solutions
from coordplan.manipulator.ik import IKTarget, WaypointIK, worst_body
from coordplan.manipulator.nlp import _tangent_basis
from coordplan.manipulator.pose import PoseResult, PoseSolver
from coordplan.manipulator.seed import SEED_JUMP_ETA, Seed, target_for
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import Kind, SegmentKind, Waypoints, segment_waypoints

if TYPE_CHECKING:
    from coordplan.problem.job import Problem

#: Cost added to an edge whose joint change the transfer's waypoints cannot take within eta [s]
#: (assumption: far above any real move, so such an edge is taken only where no other exists).
INFEASIBLE_EDGE_S = 1e3
#: Too-low candidates of an empty rung the pose solver repairs, the least low first [-]
#: (assumption: measured on a moved cell's hole 340 mm from the base axis, 88 too low: the 16
#: least low gave 12 clear poses in 0.2 s, on two shoulder branches).
REPAIR_CANDIDATES = 16
#: Two repaired candidates closer than this (largest joint) count as one [rad] (assumption: 1 deg).
REPAIR_DISTINCT_RAD = math.radians(1.0)
#: Random starts of the pose solver at a hole the roll samples left without a candidate [-] (as
#: ``coordplan check``'s screen: the pose solver finds a clear pose from about one start in four).
FALLBACK_STARTS = 40


@dataclass(frozen=True)
class LadderSettings:
    """The ladder graph's sampling.

    Attributes:
        rolls: Samples of the free roll about the drill axis per hole [-] (assumption: 24, every
            15 deg; the NLP refines the roll it starts from).
        step_fraction: Share of eta a transfer's seed may use per waypoint step [-] (as the
            chained seed's ``SEED_STEP_FRACTION``: the NLP needs the rest to adjust).
    """

    rolls: int = 24
    step_fraction: float = 0.8


@dataclass(frozen=True)
class Rung:
    """One hole's candidates and what the screen threw out.

    Attributes:
        hole: Hole index (in the planned order).
        q: (n, 6) candidate configurations at the approach point [rad].
        solutions: IK solutions found over every roll sample (before screening).
        out_of_limits: Of those, outside the joint limits (with margin, Eq. 3).
        wrist_bend: Outside the wrist-bend limit.
        too_low: A body below the clearance (``lowest``: the worst of these, its body and height).
        fallback: The candidates came from the pose solver (repairing the too-low samples, else
            from random starts), not the roll samples.
        searched: The pose solver's random starts ran at the approach point (the roll samples left
            the rung empty); ``best``: their solved pose with the least clearance slack (None:
            none solved), which :func:`hole_refusals` names the hole by without searching again.
        low: (m, 6) the too-low candidates, the least deficit first [rad] (the pose solver's
            starts when the rung is left empty).
    """

    hole: int
    q: np.ndarray
    solutions: int
    out_of_limits: int
    wrist_bend: int
    too_low: int
    lowest: tuple[str, float] | None = None
    fallback: bool = False
    searched: bool = False
    best: PoseResult | None = None
    low: np.ndarray = dataclasses.field(default_factory=lambda: np.empty((0, 6)))


def _tool_pose(p: np.ndarray, normal: np.ndarray, roll: float) -> np.ndarray:
    """The tool frame at ``p`` with its z (the drill axis) along -normal, rolled by ``roll`` [rad]."""
    z = -np.asarray(normal, dtype=float)
    u, v = _tangent_basis(-z)
    x = math.cos(roll) * u + math.sin(roll) * v
    x -= (x @ z) * z
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, p
    return T


def rung(ik: WaypointIK, hole: int, p: np.ndarray, normal: np.ndarray, settings: LadderSettings,
         depth: float = 0.0, lift: float = 0.0) -> Rung:
    """The screened candidates of one hole whose approach point is ``p`` [mm]; with ``depth`` [mm]
    (from the approach point to the stroke's bottom), a candidate's branch at the bottom must pass
    the same screen (its arm comes ``depth`` lower there); with ``lift`` [mm] (the first and last
    holes' lift points above the approach point), its branch there too."""
    robot = ik.robot
    lo_j, hi_j = np.array(robot.lower_effective) + ik.limit_margin, np.array(robot.upper) - ik.limit_margin
    wrist = ik.floor.wrist_bend if ik.floor is not None else math.inf
    kept: list[np.ndarray] = []
    low: list[tuple[float, np.ndarray]] = []
    n_sol = n_lim = n_wrist = n_low = 0
    lowest: tuple[str, float] | None = None
    for k in range(settings.rolls):
        roll = 2.0 * math.pi * k / settings.rolls
        others = [branch_solutions(robot.chain, _tool_pose(p - off * normal, normal, roll), np.array(robot.lower),
                                   np.array(robot.upper)) for off in (depth, -lift) if off != 0.0]
        for q in branch_solutions(robot.chain, _tool_pose(p, normal, roll), np.array(robot.lower), np.array(robot.upper)):
            n_sol += 1
            ends = [q]
            for sols in others:  # the same branch at the bottom (and the lift point): the solution nearest q
                near = min(sols, key=lambda b: float(np.abs(b - q).max()), default=None)
                ends.append(near if near is not None else np.full(6, np.inf))
            if any((e < lo_j - 1e-12).any() or (e > hi_j + 1e-12).any() for e in ends):
                n_lim += 1
                continue
            if any(abs(e[4]) > wrist for e in ends):
                n_wrist += 1
                continue
            d = np.max([ik.deficits(e) for e in ends], axis=0)
            if d.max() > 0.0:
                n_low += 1
                low.append((float(d.max()), q))
                j = int(np.argmax(d))
                above = (ik.floor.offset if ik.floor is not None else 0.0) - float(d[j])
                if lowest is None or above < lowest[1]:
                    lowest = (ik.points[j].body.replace("_", " "), above)
                continue
            kept.append(q)
    Q = np.array(kept).reshape(-1, 6)
    L = np.array([q for _, q in sorted(low, key=lambda t: t[0])]).reshape(-1, 6)
    return Rung(hole, Q, n_sol, n_lim, n_wrist, n_low, lowest, low=L)


def whole_turns(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, wrapping: tuple[int, ...]) -> list[np.ndarray]:
    """``q`` and every copy of it with its wrapping joints a whole turn round, within the bounds."""
    q = np.asarray(q, dtype=float)
    out = [q]
    for j in wrapping:
        out += [c + k * 2.0 * math.pi * np.eye(6)[j] for c in out for k in (-1, 1)]
    return [q] + [c for c in out[1:] if (c >= lower).all() and (c <= upper).all()]


def _repaired(poses: PoseSolver, rung_: Rung, p: np.ndarray, n: np.ndarray, depth: float, lift: float,
              count: int) -> list[np.ndarray]:
    """Clear candidates near the ``count`` least-low candidates of an empty rung: the pose solver
    from each (nearest it), at the approach point, then the stroke's bottom and (first and last
    holes) the lift point from there, every one clear; distinct ones, with their whole-turn copies."""
    found: list[np.ndarray] = []
    for q in rung_.low[:count]:
        r = poses.solve(IKTarget(p, -n, 0.0), q)
        if not r.clear:
            continue
        if not all(poses.solve(IKTarget(p - off * n, -n, 0.0), r.q).clear for off in (depth, -lift) if off != 0.0):
            continue
        if all(float(np.abs(r.q - f).max()) > REPAIR_DISTINCT_RAD for f in found):
            found.append(r.q)
    wrapping = tuple(poses.robot.wrapping_joints)
    return [c for f in found for c in whole_turns(f, poses.lower, poses.upper, wrapping)]


def natural_key(hole_id: str) -> tuple[object, ...]:
    """Sort key of a hole id: its digit runs as numbers (R2 before R10)."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", hole_id))


def stroke_depth(problem: Problem) -> float:
    """From a hole's approach point down to its stroke's bottom [mm]."""
    return problem.workcell.process.clearance + problem.workcell.process.drill_depth


def approach_points(problem: Problem) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each hole's approach point [mm] (the clearance above it along its normal) and its normal."""
    proc = problem.workcell.process
    out = []
    for h in problem.job.holes:
        n = problem.hole_normal(h)
        out.append((np.array([h.x, h.y, problem.hole_z(h)]) + proc.clearance * n, n))
    return out


def point_reason(ik: WaypointIK, p: np.ndarray, normal: np.ndarray, seed: int, searched: bool = False,
                 best: PoseResult | None = None) -> tuple[str, str] | None:
    """Why no pose puts the drill at ``p`` [mm] along -``normal`` with every body clear (None: one
    does): the pose solver's best effort names the body that stays too low; failing any solved pose,
    whether the point is reachable with some other axis. ``(reason, constraint)``. ``searched``:
    the random starts ran at ``p`` already and ``best`` is their best effort (no new search)."""
    assert ik.floor is not None
    if not searched:
        poses = PoseSolver(ik.robot, ik.floor, ik.limit_margin)
        best = poses.best_effort(IKTarget(p, -normal, 0.0), FALLBACK_STARTS, seed + 1)
    if best is not None and best.clear:
        return None
    if best is not None:
        return f"no collision-free pose: {worst_body(ik, best.q, ik.floor)}", "clearance"
    if WaypointIK(ik.robot).multistart(IKTarget(p), FALLBACK_STARTS, seed, 1):
        return "drill cannot be normal to the sheet there", "drill cannot be normal to the sheet there"
    return "out of the robot's reach", "out of the robot's reach"


def ladder_rungs(problem: Problem, ik: WaypointIK, path_settings: PathSettings,
                 settings: LadderSettings = LadderSettings(), only: set[int] | None = None) -> list[Rung]:
    """Every hole's rung (in the problem's order; ``only``: those holes' alone); a rung left empty by
    the roll samples gets the pose solver's clear pose when its random starts find one."""
    poses = PoseSolver(ik.robot, ik.floor, ik.limit_margin) if ik.floor is not None else None
    out = []
    for i, (p, n) in enumerate(approach_points(problem)):
        if only is not None and i not in only:
            continue
        ends = i == 0 or i == len(problem.job.holes) - 1
        r = rung(ik, i, p, n, settings, stroke_depth(problem), path_settings.waypoints.lift if ends else 0.0)
        if len(r.q) == 0 and poses is not None:
            lift = path_settings.waypoints.lift if ends else 0.0
            repaired = _repaired(poses, r, p, n, stroke_depth(problem), lift, REPAIR_CANDIDATES)
            if repaired:
                out.append(dataclasses.replace(r, q=np.array(repaired), fallback=True))
                continue
            found, best = poses.search(IKTarget(p, -n, 0.0), FALLBACK_STARTS, hole_seed(problem, i, path_settings),
                                       stop_after=1)
            # The stroke's bottom must be clear from that pose too (as the sampled candidates' is).
            found = [f for f in found if poses.solve(IKTarget(p - stroke_depth(problem) * n, -n, 0.0), f.q).clear]
            r = dataclasses.replace(r, searched=True, best=best)
            if found:
                turns = whole_turns(found[0].q, poses.lower, poses.upper, tuple(poses.robot.wrapping_joints))
                r = dataclasses.replace(r, q=np.array(turns), fallback=True)
        out.append(r)
    return out


def hole_seed(problem: Problem, i: int, path_settings: PathSettings) -> int:
    """The random starts' seed of hole ``i``: from its id, not its place in the order, so ``check``
    (the table's order) and ``plan`` (the planned order) draw the same starts."""
    return path_settings.seed + zlib.crc32(problem.job.holes[i].id.encode())


def hole_refusals(problem: Problem, rungs: list[Rung], ik: WaypointIK, path_settings: PathSettings) -> None:
    """Raise InfeasibleError for the holes with no candidate: the first by hole id (natural order,
    whatever the planned order, so ``check`` and ``plan`` name the same one) in the line ``check``
    has always printed (:func:`point_reason` at its approach point, else its bottom), the others
    counted."""
    empty = sorted((r for r in rungs if len(r.q) == 0), key=lambda r: natural_key(problem.job.holes[r.hole].id))
    if not empty:
        return
    depth = stroke_depth(problem)
    for r in empty:
        p, n = approach_points(problem)[r.hole]
        seed = hole_seed(problem, r.hole, path_settings)
        for what, point in (("approach", p), ("bottom", p - depth * n)):
            searched = what == "approach" and r.searched
            why = point_reason(ik, point, n, seed, searched, r.best if searched else None)
            if why is None:
                continue
            ids = [problem.job.holes[x.hole].id for x in empty]
            more = f" (and {len(ids) - 1} more: {', '.join(ids[1:6])})" if len(ids) > 1 else ""
            hid = problem.job.holes[r.hole].id
            raise InfeasibleError(f"hole {hid}: {why[0]} ({what} point {np.round(point, 3).tolist()} mm){more}",
                                  culprits=ids, constraint=why[1])
    # Every empty rung's points have a clear pose on their own: the screen's candidates missed them
    # (a branch change between the approach and the bottom): no refusal here; the NLP decides.


def shortest_path(rungs: list[Rung], home: np.ndarray, v_max: np.ndarray, step_limits: list[float]
                  ) -> tuple[list[int], float, int]:
    """The dynamic program over the rungs: the candidate index per hole, the path's cost [s] and
    how many of its edges exceed what their transfer can take (``step_limits[i]``: the largest joint
    change from hole i to i+1 [rad])."""
    cost = (np.abs(rungs[0].q - home) / v_max).max(axis=1)
    back: list[np.ndarray] = []
    for i in range(1, len(rungs)):
        A, B = rungs[i - 1].q, rungs[i].q
        D = np.abs(A[:, None, :] - B[None, :, :])
        w = (D / v_max).max(axis=2) + np.where(D.max(axis=2) > step_limits[i - 1], INFEASIBLE_EDGE_S, 0.0)
        total = cost[:, None] + w
        arg = np.argmin(total, axis=0)
        back.append(arg)
        cost = total[arg, np.arange(len(B))]
    cost = cost + (np.abs(rungs[-1].q - home) / v_max).max(axis=1)
    k = int(np.argmin(cost))
    picks = [k]
    for arg in reversed(back):
        picks.append(int(arg[picks[-1]]))
    picks.reverse()
    bad = sum(1 for i in range(1, len(rungs))
              if np.abs(rungs[i - 1].q[picks[i - 1]] - rungs[i].q[picks[i]]).max() > step_limits[i - 1])
    return picks, float(cost[k]), bad


def seed_cost(Q: np.ndarray, wps: Waypoints, home: np.ndarray, v_max: np.ndarray) -> float:
    """A start's joint travel as time at the speed limits [s]: the sum over waypoint steps of the
    slowest joint's ``|dq| / v_max``, plus the moves from and to home (how the ladder's start and
    the chained one are compared)."""
    prev = np.array(wps.prev)
    has = prev >= 0
    steps = (np.abs(Q[has] - Q[prev[has]]) / v_max).max(axis=1).sum()
    ends = (np.abs(Q[0] - home) / v_max).max() + (np.abs(Q[-1] - home) / v_max).max()
    return float(steps + ends)


class JobRungs:
    """The rungs of one job, made the first time they are asked for (by the chained start before
    its best-effort chain, whose cost a refused hole would waste, then by the ladder's start),
    the job's hole refusals (:func:`hole_refusals`) raised then, both asks answered alike."""

    def __init__(self, problem: Problem, ik: WaypointIK, path_settings: PathSettings,
                 settings: LadderSettings = LadderSettings()) -> None:
        self.problem, self.ik, self.path_settings, self.settings = problem, ik, path_settings, settings
        self._rungs: list[Rung] | None = None
        self._refusal: InfeasibleError | None = None

    def __call__(self) -> list[Rung]:
        """The rungs (raises InfeasibleError for a hole with no candidate: the same refusal at every
        ask, made once; until stop 41 a refused job's rungs were made again at the second ask, the
        pose solver's random starts of a hole with no pose, ~2 s, twice)."""
        if self._refusal is not None:  # a later ask: the same refusal, a fresh exception
            raise InfeasibleError(str(self._refusal), self._refusal.culprits, self._refusal.constraint,
                                  dict(self._refusal.details))
        if self._rungs is None:
            rungs = ladder_rungs(self.problem, self.ik, self.path_settings, self.settings)
            try:
                hole_refusals(self.problem, rungs, self.ik, self.path_settings)
            except InfeasibleError as exc:
                self._refusal = exc
                raise
            self._rungs = rungs  # kept only once checked (any other error: made again at the next ask)
        return self._rungs


def choose(problem: Problem, wps: Waypoints, ik: WaypointIK, path_settings: PathSettings,
           settings: LadderSettings = LadderSettings(), free: bool = False, rungs: JobRungs | None = None
           ) -> tuple[list[np.ndarray], list[Rung], float, int]:
    """The ladder's configuration per hole (the DP's shortest path), the rungs, the path's cost [s]
    and its edges beyond eta; ``free``: the transfers' waypoints follow the joint distance
    (:mod:`coordplan.manipulator.transfers`), so no edge is beyond them.

    Raises:
        InfeasibleError: a hole with no candidate (:func:`hole_refusals`), or one whose rung the
            screen left empty while its points each have a clear pose alone
            (``details["empty_rung"]``: no ladder start; the chained start may still do).
    """
    rung_list = (rungs or JobRungs(problem, ik, path_settings, settings))()
    empty = [r for r in rung_list if len(r.q) == 0]
    if empty:  # its points each have a clear pose alone (hole_refusals), on no one screened branch
        hid = problem.job.holes[empty[0].hole].id
        raise InfeasibleError(
            f"hole {hid}: no configuration keeps every body clear at its approach point and the stroke's bottom "
            "on one IK branch (each has a clear pose alone); the ladder graph has no candidate for it",
            culprits=[problem.job.holes[r.hole].id for r in empty], constraint="clearance",
            details={"empty_rung": hid})
    robot = ik.robot
    home, v_max = np.array(robot.home), np.array(robot.velocity)
    transfers = [s for s in wps.segments if s.kind == SegmentKind.TRANSFER and 0 <= s.hole < len(rung_list) - 1]
    steps = {s.hole: len(segment_waypoints(wps, s)) - 1 for s in transfers}
    limits = [math.inf if free else settings.step_fraction * path_settings.eta * steps.get(i, 1)
              for i in range(len(rung_list) - 1)]
    picks, cost, bad = shortest_path(rung_list, home, v_max, limits)
    return [r.q[k] for r, k in zip(rung_list, picks)], rung_list, cost, bad


def solve_from(wps: Waypoints, ik: WaypointIK, path_settings: PathSettings, chosen: list[np.ndarray],
               free: frozenset[int] = frozenset()) -> tuple[np.ndarray, list[int]]:
    """Every waypoint's configuration from the chosen ones (damped least squares from its hole's
    choice; a transfer's from the straight joint-space blend of its ends'); a ``free`` waypoint
    (no TCP target) is the blend itself. Returns Q and the unconverged waypoints."""
    n = len(chosen)
    guess = np.zeros((wps.count, 6))
    for w in range(wps.count):
        guess[w] = chosen[max(int(wps.holes[w]), 0)]
    for s in wps.segments:
        if s.kind != SegmentKind.TRANSFER or not (0 <= s.hole < n - 1):
            continue
        idx = segment_waypoints(wps, s)
        for k, w in enumerate(idx):
            f = k / (len(idx) - 1)
            guess[w] = (1.0 - f) * chosen[s.hole] + f * chosen[s.hole + 1]
    Q = np.zeros((wps.count, 6))
    failed: list[int] = []
    for w in range(wps.count):
        if w in free:
            Q[w] = guess[w]
            continue
        target = target_for(wps, w, path_settings, seeding=True)
        q_prev = Q[wps.prev[w]] if wps.prev[w] >= 0 else guess[w]
        tries = [ik.solve(target, guess[w])]
        if wps.prev[w] >= 0 and wps.prev[w] not in free:
            tries.append(ik.solve(target, q_prev))
        if wps.kinds[w] == Kind.TRANSFER:
            tries += [ik.solve(target_for(wps, w, path_settings), t.q) for t in tries if not t.converged]
        good = [t for t in tries if t.converged]
        best = min(good or tries, key=lambda t: float(np.abs(ik.unwrap_near(t.q, q_prev) - q_prev).max()))
        Q[w] = ik.unwrap_near(best.q, q_prev)
        jump = wps.prev[w] >= 0 and wps.prev[w] not in free and \
            float(np.abs(Q[w] - q_prev).max()) > SEED_JUMP_ETA * path_settings.eta
        if not best.converged or jump:
            failed.append(w)
    return Q, failed


def ladder_seed(problem: Problem, wps: Waypoints, ik: WaypointIK, path_settings: PathSettings,
                settings: LadderSettings = LadderSettings(), rungs: JobRungs | None = None) -> tuple[Seed, list[Rung]]:
    """The ladder's start for the NLP (module docstring).

    Raises:
        InfeasibleError: a hole with no candidate (:func:`hole_refusals`).
    """
    t0 = time.perf_counter()
    chosen, made, cost, bad = choose(problem, wps, ik, path_settings, settings, rungs=rungs)
    Q, failed = solve_from(wps, ik, path_settings, chosen)
    return Seed(Q, describe(made, settings, cost, bad, failed), tuple(failed), time.perf_counter() - t0), made


def describe(rungs: list[Rung], settings: LadderSettings, cost: float, bad: int, failed: list[int]) -> str:
    """The start's method line for the report."""
    n_cand = sum(len(r.q) for r in rungs)
    fallback = sum(1 for r in rungs if r.fallback)
    return (f"ladder graph: {n_cand} screened configurations over {len(rungs)} holes ({settings.rolls} rolls "
            f"about the drill axis x every IK branch{f', {fallback} from random pose starts' if fallback else ''}), "
            f"shortest path {cost:.2f} s at the speed limits"
            f"{f', {bad} edges beyond eta' if bad else ''}"
            f"{f', {len(failed)} waypoints unconverged' if failed else ''}, waypoints solved from it")


def pick_start(problem: Problem, wps: Waypoints, ik: WaypointIK, path_settings: PathSettings,
               chained: Iterator[Seed], settings: LadderSettings = LadderSettings(), rungs: JobRungs | None = None
               ) -> tuple[Seed, Iterator[Seed]]:
    """The NLP's first start and the ones after it. Today's chained start stays first where it
    chains through (measured: a start the ladder's travel measure calls better gave paper_sparse a
    0.15 s longer makespan, so the measure does not decide between two good starts); the ladder's
    start replaces it where it does not (fewer unconverged waypoints), and is the next start when
    the NLP fails from the chained one.

    ``rungs``: the job's rungs, shared with ``chained`` (which asks for them before its
    best-effort chain, so a hole with no candidate is refused before that chain is made).

    Raises:
        InfeasibleError: the chained start fails and a hole has no candidate (:func:`hole_refusals`).
    """
    rungs = rungs or JobRungs(problem, ik, path_settings, settings)
    first = next(chained)
    if not first.failed:
        def ladder_next() -> Iterator[Seed]:
            try:
                lad, _ = ladder_seed(problem, wps, ik, path_settings, settings, rungs)
            except InfeasibleError as exc:
                if "empty_rung" not in exc.details:
                    raise
                return  # no ladder start: the chained ones go on
            if not lad.failed:
                yield dataclasses.replace(lad, method=lad.method + " (after the chained start's NLP failed)")
        return first, itertools.chain(ladder_next(), chained)
    try:
        lad, _ = ladder_seed(problem, wps, ik, path_settings, settings, rungs)
    except InfeasibleError as exc:
        if "empty_rung" not in exc.details:
            raise
        return first, chained  # no ladder start: the chained one, as it is
    if len(lad.failed) < len(first.failed):
        note = f"; the chained start left {len(first.failed)} waypoints unconverged"
        return dataclasses.replace(lad, method=lad.method + note), chained
    return first, chained


__all__ = ["approach_points", "natural_key", "stroke_depth", "whole_turns", "JobRungs", "LadderSettings", "pick_start", "Rung", "hole_refusals", "ladder_rungs", "ladder_seed", "seed_cost", "shortest_path"]
