"""A start for the whole-path NLP that does not depend on luck: chained per-waypoint IK.

1. Multi-start pose solves (IPOPT, :mod:`coordplan.manipulator.pose`) at the first waypoint,
   drill axis normal, every body clear of the sheet.
2. Chain through every drill and transfer waypoint, each warm-started from the one before by the
   damped-least-squares IK with the clearance residual (the pose solver, kept near the previous
   configuration, where that step fails), the +-360 deg joints unwrapped towards the previous
   configuration.
Candidates from step 1 are tried in order (well inside the limits first, then how quickly the
robot reaches them from home: the largest joint change over its speed limit) until one chains
through every waypoint.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from coordplan.manipulator.ik import IKResult, IKTarget, WaypointIK
from coordplan.manipulator.pose import PoseSolver
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import DRILL_KINDS, Kind, Waypoints


def target_for(wps: Waypoints, w: int, settings: PathSettings, seeding: bool = False) -> IKTarget:
    """The IK target of waypoint ``w``: position plus the axis rule of its kind.

    When ``seeding``, transfers hold the drill axis exactly too: a chain that may tilt drifts
    between configurations, and the NLP uses the cone's freedom anyway.
    """
    k = wps.kinds[w]
    axis = -wps.normals[w]
    if k in DRILL_KINDS:
        return IKTarget(wps.positions[w], axis, 0.0 if seeding else settings.axis_cone)
    if k == Kind.TRANSFER:
        return IKTarget(wps.positions[w], axis, 0.0 if seeding else settings.transfer_cone)
    return IKTarget(wps.positions[w], None, 0.0)  # pragma: no cover - every kind has an axis rule


@dataclass(frozen=True)
class Seed:
    """The NLP's start.

    Attributes:
        q: (W, 6) joint angles [rad].
        method: How it was obtained (for the report).
        failed: Waypoints whose IK did not converge (their seed is the best effort).
        time: Seconds spent.
    """

    q: np.ndarray
    method: str
    failed: tuple[int, ...]
    time: float


#: A seed step that keeps the comfort room is taken only when no joint moves more than this
#: fraction of eta (assumption; the NLP needs the rest of eta to adjust) [-].
SEED_STEP_FRACTION = 0.8
#: Damped-Newton iterations spent on a step that keeps the comfort room (a preference: when it
#: does not converge quickly the plain step is taken) [-].
COMFORT_ITERATIONS = 12
#: A seed step longer than this many eta is a jump between IK branches (a failed chain) [-]
#: (assumption; a slightly long step the NLP mends: measured 1.1 eta on skin_cylinder).
SEED_JUMP_ETA = 2.0
#: Arm clearance above which candidates count as equally roomy [mm] (assumption).
ORDER_MARGIN_CAP_MM = 50.0


def _chain(ik: WaypointIK, poses: PoseSolver | None, wps: Waypoints, settings: PathSettings, q_first: np.ndarray,
           stop_at_failure: bool) -> tuple[np.ndarray, list[int]]:
    Q = np.zeros((wps.count, 6))
    Q[0] = q_first
    failed: list[int] = []
    for w in range(1, wps.count):
        q_prev = Q[wps.prev[w]]
        target = target_for(wps, w, settings, seeding=True)
        res = ik.solve(target, q_prev, comfort=settings.seed_comfort, iterations=COMFORT_ITERATIONS)
        if not res.converged or np.abs(res.q - q_prev).max() > SEED_STEP_FRACTION * settings.eta:
            # The room to spare costs a jump here: take the plain step from the previous pose.
            res = ik.solve(target, q_prev)
        q, ok = res.q, res.converged
        if not ok and wps.kinds[w] == Kind.TRANSFER:
            # Exact axis out of reach here (e.g. Eq. 3's 0 <= q1 bound): use the transfer cone.
            res = ik.solve(target_for(wps, w, settings), res.q)
            q, ok = res.q, res.converged
        if not ok and poses is not None:
            for tg in (target, target_for(wps, w, settings)):
                pr = poses.solve(tg, q_prev, q_prev)
                if pr.clear:
                    q, ok = pr.q, True
                    break
        Q[w] = ik.unwrap_near(q, q_prev)
        # A step of several eta is a jump to another IK branch: the NLP cannot mend it (measured:
        # it stalls infeasible), so the chain from this candidate counts as failed here.
        ok = ok and float(np.abs(Q[w] - q_prev).max()) <= SEED_JUMP_ETA * settings.eta
        if not ok:
            failed.append(w)
            if stop_at_failure:
                break
    return Q, failed


def _order_key(ik: WaypointIK, r: IKResult) -> tuple[float, float]:
    """Candidates whose arm bodies clear the floor by more come first (up to ORDER_MARGIN_CAP_MM:
    measured, a candidate that starts near the floor fails to chain within a few waypoints, one
    with room chains through), then by time from home (largest joint change over its speed
    limit)."""
    home = np.array(ik.robot.home)
    room = -ik.deficits(r.q)
    arm = float(room[ik.arm_points > 0].min()) if (ik.arm_points > 0).any() else ORDER_MARGIN_CAP_MM
    return (-min(arm, ORDER_MARGIN_CAP_MM), float(np.max(np.abs(r.q - home) / np.array(ik.robot.velocity))))


#: Random starts per batch of first-waypoint candidates; batches continue (up to
#: ``PathSettings.seed_starts``) until a candidate chains through every waypoint.
BATCH_STARTS = 8


def _candidates(ik: WaypointIK, poses: PoseSolver | None, target: IKTarget, starts: int, seed: int
                ) -> list[IKResult]:
    home = np.array(ik.robot.home)
    if poses is not None:
        return [IKResult(ik.unwrap_near(r.q, home), 0.0, 0.0, True) for r in poses.multistart(target, starts, seed)]
    return [IKResult(ik.unwrap_near(c.q, home), c.position_error, c.axis_error, True)
            for c in ik.multistart(target, starts, seed)]


def chained_seed(wps: Waypoints, ik: WaypointIK, settings: PathSettings) -> Seed:
    """Build the start (see the module docstring): the first of :func:`chained_seeds`."""
    return next(chained_seeds(wps, ik, settings))


def chained_seeds(wps: Waypoints, ik: WaypointIK, settings: PathSettings,
                  before_best_effort: Callable[[], object] | None = None) -> Iterator[Seed]:
    """The starts in turn: each first-waypoint candidate (best room first, batch after batch up to
    ``settings.seed_starts``) that chains through every waypoint; when none does, one best-effort
    start from the candidate that got furthest (``before_best_effort`` called first: a refusal it
    raises spares that chain). The first is :func:`chained_seed`'s; the next ones are computed
    only when asked (the whole-path NLP asks when it fails from the one before)."""
    t0 = time.perf_counter()
    poses = PoseSolver(ik.robot, ik.floor, ik.limit_margin) if ik.floor is not None else None
    first = target_for(wps, 0, settings, seeding=True)
    reached: list[tuple[int, np.ndarray]] = []
    tried = converged = started = 0
    found = False
    batch = 0

    def seed(Q: np.ndarray, failed: list[int]) -> Seed:
        method = (f"chained IK: multi-start pose solves at {wps.label(0)} ({started} starts in batches of "
                  f"{BATCH_STARTS}, seed {settings.seed}, {converged} clear, candidate {tried} chained"
                  f"{'' if not failed else f', {len(failed)} waypoints unconverged'}), "
                  "warm-started waypoint to waypoint")
        return Seed(Q, method, tuple(failed), time.perf_counter() - t0)

    while started < settings.seed_starts:
        n = min(BATCH_STARTS, settings.seed_starts - started)
        cands = _candidates(ik, poses, first, n, settings.seed + 7919 * batch)
        started += n
        batch += 1
        converged += len(cands)
        cands.sort(key=lambda r: _order_key(ik, r))
        for cand in cands:
            tried += 1
            Q, failed = _chain(ik, poses, wps, settings, cand.q, stop_at_failure=True)
            if not failed:
                found = True
                yield seed(Q, failed)
                t0 = time.perf_counter()
                continue
            reached.append((failed[0], cand.q))
    if not found:  # no candidate chains: best effort from the one that got furthest
        if before_best_effort is not None:
            before_best_effort()
        q_first = (max(reached, key=lambda t: t[0])[1] if reached else
                   ik.solve(first, np.array(ik.robot.home)).q)
        yield seed(*_chain(ik, poses, wps, settings, q_first, stop_at_failure=False))
