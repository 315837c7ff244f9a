"""Drill strokes at constant feed, checked with TOPP-RA against the joint limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.problem.workcell import Robot
from coordplan.timing.paths import JointPath
from coordplan.timing.pieces import toppra_instance


#: TOPP-RA's cap on the squared path velocity of its feasible sets (toppra's internal INFTY).
TOPPRA_CAP = 1e4


@dataclass(frozen=True)
class FeedLimit:
    """The fastest constant feed a stroke's joint path allows.

    Attributes:
        v_max: Fastest feasible constant TCP feed [mm/s].
        v_toppra: TOPP-RA's bound (sqrt of the smallest upper end of the feasible sets) [mm/s].
        joint: 0-based joint that limits it.
        limit: ``velocity`` or ``acceleration``.
    """

    v_max: float
    v_toppra: float
    joint: int
    limit: str


def feed_limit(robot: Robot, path: JointPath, gridpoints_per_waypoint: int) -> FeedLimit:
    """Fastest constant feed along ``path``: TOPP-RA's feasible sets, and at constant feed
    (path acceleration zero) |q'(s)| v <= qd_max and |q''(s)| v^2 <= qdd_max per joint."""
    inst = toppra_instance(robot, path, gridpoints_per_waypoint)
    X = inst.compute_feasible_sets()
    if X is None:
        v_topp = 0.0
    else:
        # Feasible sets bound u_dot^2 with u = s / length: the TCP feed is length * u_dot. TOPP-RA
        # caps the sets at TOPPRA_CAP (read as unbounded) and may leave NaN at the last point.
        hi = np.asarray(X)[:, 1]
        hi = hi[np.isfinite(hi)]
        hi = np.where(hi >= TOPPRA_CAP, np.inf, hi)
        v_topp = path.length * float(np.sqrt(max(0.0, float(hi.min())))) if len(hi) else 0.0
    ss = np.linspace(0.0, path.length, max(20, 4 * len(path.s)))
    d1 = np.abs(path.spline(ss, 1))
    d2 = np.abs(path.spline(ss, 2))
    vmax = np.array(robot.velocity)
    amax = np.array(robot.acceleration)
    with np.errstate(divide="ignore"):
        by_vel = np.where(d1 > 0, vmax / d1, np.inf).min(axis=0)
        by_acc = np.where(d2 > 0, np.sqrt(amax / d2), np.inf).min(axis=0)
    jv, ja = int(np.argmin(by_vel)), int(np.argmin(by_acc))
    if by_vel[jv] <= by_acc[ja]:
        v_cf, joint, what = float(by_vel[jv]), jv, "velocity"
    else:
        v_cf, joint, what = float(by_acc[ja]), ja, "acceleration"
    return FeedLimit(min(v_cf, v_topp) if X is not None else v_cf, v_topp, joint, what)


def check_feed(robot: Robot, path: JointPath, v: float, hole_id: str, gridpoints_per_waypoint: int) -> FeedLimit:
    """Raise InfeasibleError naming the stroke and joint when feed ``v`` is too fast."""
    lim = feed_limit(robot, path, gridpoints_per_waypoint)
    if v > lim.v_max:
        raise InfeasibleError(
            f"stroke of hole {hole_id}: feed {v:g} mm/s exceeds the fastest feasible {lim.v_max:.1f} mm/s; "
            f"joint J{lim.joint + 1} reaches its {lim.limit} limit",
            culprits=[hole_id], constraint=f"J{lim.joint + 1} {lim.limit}",
            details={"v_max_mm_s": lim.v_max, "v_toppra_mm_s": lim.v_toppra},
        )
    return lim
