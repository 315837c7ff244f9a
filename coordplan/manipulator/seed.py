"""A start for the whole-path NLP that does not depend on luck: chained per-waypoint IK.

1. Multi-start IK at the first approach point (seeded random starts, drill axis normal).
2. Chain through every drill and transfer waypoint, each warm-started from the one before, the
   +-360 deg joints unwrapped towards the previous configuration.
Candidates from step 1 are tried in order of how quickly the robot reaches them from home (the
largest joint change over its speed limit) until one chains through every waypoint.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from coordplan.manipulator.ik import IKResult, IKTarget, WaypointIK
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


#: Candidates closer than this fraction of a joint's range to a limit are tried last.
LIMIT_MARGIN_FRACTION = 0.05


def _chain(ik: WaypointIK, wps: Waypoints, settings: PathSettings, q_first: np.ndarray, stop_at_failure: bool
           ) -> tuple[np.ndarray, list[int]]:
    Q = np.zeros((wps.count, 6))
    Q[0] = q_first
    failed: list[int] = []
    for w in range(1, wps.count):
        q_prev = Q[wps.prev[w]]
        res = ik.solve(target_for(wps, w, settings, seeding=True), q_prev)
        if not res.converged and wps.kinds[w] == Kind.TRANSFER:
            # Exact axis out of reach here (e.g. Eq. 3's 0 <= q1 bound): use the transfer cone.
            res = ik.solve(target_for(wps, w, settings), res.q)
        Q[w] = ik.unwrap_near(res.q, q_prev)
        if not res.converged:
            failed.append(w)
            if stop_at_failure:
                break
    return Q, failed


def _order_key(ik: WaypointIK, r: IKResult) -> tuple[bool, float]:
    """Candidates well inside the limits first, then by time from home (largest joint change
    over its speed limit)."""
    home = np.array(ik.robot.home)
    span = ik.upper - ik.lower
    margin = float(np.min(np.minimum(r.q - ik.lower, ik.upper - r.q) / span))
    return (margin < LIMIT_MARGIN_FRACTION, float(np.max(np.abs(r.q - home) / np.array(ik.robot.velocity))))


def chained_seed(wps: Waypoints, ik: WaypointIK, settings: PathSettings) -> Seed:
    """Build the start (see the module docstring)."""
    t0 = time.perf_counter()
    cands = ik.multistart(target_for(wps, 0, settings, seeding=True), settings.seed_starts, settings.seed)
    cands = [IKResult(ik.unwrap_near(c.q, np.array(ik.robot.home)), c.position_error, c.axis_error, True)
             for c in cands]
    cands.sort(key=lambda r: _order_key(ik, r))
    reached: list[tuple[int, np.ndarray]] = []
    tried = 0
    result: tuple[np.ndarray, list[int]] | None = None
    for cand in cands:
        tried += 1
        Q, failed = _chain(ik, wps, settings, cand.q, stop_at_failure=True)
        if not failed:
            result = (Q, failed)
            break
        reached.append((failed[0], cand.q))
    if result is None:  # no candidate chains: best effort from the one that got furthest
        q_first = (max(reached, key=lambda t: t[0])[1] if reached else
                   ik.solve(target_for(wps, 0, settings, seeding=True), np.array(ik.robot.home)).q)
        result = _chain(ik, wps, settings, q_first, stop_at_failure=False)
    Q, failed = result
    method = (f"chained IK: multi-start at {wps.label(0)} ({settings.seed_starts} starts, seed "
              f"{settings.seed}, {len(cands)} converged, candidate {tried} chained"
              f"{'' if not failed else f', {len(failed)} waypoints unconverged'}), "
              "warm-started waypoint to waypoint")
    return Seed(Q, method, tuple(failed), time.perf_counter() - t0)
