"""Transfer-time matrices between holes, with the robot's home as node 0 (the depot).

Two estimates of the robot's own transfer time between the approach points of two holes:

* :func:`distance_costs` (paper mode): the straight-line distance between the approach points over
  the tool feed, paper Eq. 12; from and to home, the distance in x, y (Eq. 12 takes the TCP home in
  x, y for the first hole).
* :func:`joint_time_costs` (fast mode): per joint the time-optimal rest-to-rest move under the
  joint's speed and acceleration limits (a trapezoid, or a triangle for short moves), the largest
  over the six joints.

Both take plain arrays, so this module needs neither the robot model nor the kinematics.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from coordplan.errors import ProblemError

#: Relative tolerance of the symmetry test on a cost matrix [-] (float round-off of equal sums).
SYMMETRY_RTOL = 1e-12

#: Joints of the NS16 [-] (paper Table 1).
JOINTS = 6


@dataclass(frozen=True)
class CostMatrix:
    """Transfer times between every pair of nodes; node 0 is home, node k + 1 is hole k.

    Attributes:
        times: (n + 1) x (n + 1) array [s]; ``times[a, b]`` is the time to move from node a to
            node b. Read-only; the diagonal is zero.
        kind: ``distance`` (paper mode, Eq. 12) or ``joint`` (fast mode, joint trapezoids).
        description: What the entries mean, with their units, for reports.
        build_time: Wall time spent building the matrix [s].
    """

    times: np.ndarray
    kind: str
    description: str
    build_time: float = 0.0

    def __post_init__(self) -> None:
        t = np.array(self.times, dtype=float)
        if t.ndim != 2 or t.shape[0] != t.shape[1] or t.shape[0] < 1:
            raise ProblemError("costs.times", getattr(t, "shape", None),
                               "must be a square (n+1) x (n+1) array")
        if not np.all(np.isfinite(t)) or np.any(t < 0):
            raise ProblemError("costs.times", "...", "every transfer time must be finite and >= 0 s")
        np.fill_diagonal(t, 0.0)
        t.setflags(write=False)
        object.__setattr__(self, "times", t)

    @property
    def n_holes(self) -> int:
        """Number of holes (nodes less the depot)."""
        return self.times.shape[0] - 1

    @property
    def symmetric(self) -> bool:
        """True when ``times[a, b] == times[b, a]`` to round-off."""
        t = self.times
        return bool(np.allclose(t, t.T, rtol=SYMMETRY_RTOL, atol=0.0))

    def tour_cost(self, order: tuple[int, ...] | list[int] | np.ndarray) -> float:
        """Time of the closed tour home -> holes in ``order`` -> home [s].

        Args:
            order: Hole indices (0-based, depot excluded), each hole once.
        """
        return tour_cost(self.times, order)


def tour_cost(times: np.ndarray, order: tuple[int, ...] | list[int] | np.ndarray) -> float:
    """Time of the closed tour home -> holes in ``order`` -> home on a matrix with depot 0 [s]."""
    nodes = np.concatenate(([0], np.asarray(order, dtype=int) + 1, [0]))
    return float(times[nodes[:-1], nodes[1:]].sum())


def _points(name: str, a: np.ndarray | list[Any], cols: int) -> np.ndarray:
    x = np.asarray(a, dtype=float)
    if x.ndim != 2 or x.shape[1] != cols or x.shape[0] < 1:
        raise ProblemError(name, getattr(x, "shape", None), f"must be an (n, {cols}) array with n >= 1")
    if not np.all(np.isfinite(x)):
        raise ProblemError(name, "...", "must be finite")
    return x


def _vector(name: str, a: np.ndarray | list[float] | tuple[float, ...], size: int, positive: bool = False) -> np.ndarray:
    x = np.asarray(a, dtype=float).reshape(-1)
    if x.shape != (size,) or not np.all(np.isfinite(x)):
        raise ProblemError(name, a, f"must be {size} finite numbers")
    if positive and np.any(x <= 0):
        raise ProblemError(name, a, "must be > 0")
    return x


def distance_costs(points_xyz: np.ndarray, home_xyz: np.ndarray, feed_mm_s: float,
                   home_legs_xy: np.ndarray | None = None) -> CostMatrix:
    """Paper-mode transfer times: distance between approach points over the tool feed (Eq. 12).

    Between two holes: the 3-D straight-line distance between their approach points. Between home
    and a hole (both ways): the distance in x, y, as Eq. 12 takes it for the first hole (the paper
    is silent on the move home; the same rule is used, so the matrix is symmetric).

    Args:
        points_xyz: (n, 3) approach points of the holes in the world [mm].
        home_xyz: (3,) TCP home position in the world [mm] (only x, y are used).
        feed_mm_s: Tool feed, the paper's transfer speed [mm/s] (paper, MRROC: 5 mm/s).
        home_legs_xy: (n, 2) the points the home legs are measured to [mm]: the holes themselves,
            as the planner times Eq. 12 (timing/robot.py); default the approach points. (On a
            tilted surface the two differ, and an approach-point leg can be longer than the
            planner's, which would make the tour bound exceed the makespan.)

    Returns:
        The (n + 1) x (n + 1) matrix [s], node 0 = home.

    Raises:
        ProblemError: on a bad shape, a non-finite value or a feed <= 0.
    """
    t0 = time.perf_counter()
    p = _points("points_xyz", points_xyz, 3)
    h = _vector("home_xyz", home_xyz, 3)
    if not (isinstance(feed_mm_s, (int, float)) and math.isfinite(feed_mm_s) and feed_mm_s > 0):
        raise ProblemError("feed_mm_s", feed_mm_s, "must be > 0")
    n = len(p)
    d = np.empty((n + 1, n + 1))
    diff = p[:, None, :] - p[None, :, :]
    d[1:, 1:] = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    legs = p[:, :2] if home_legs_xy is None else _points("home_legs_xy", home_legs_xy, 2)
    if len(legs) != n:
        raise ProblemError("home_legs_xy", len(legs), f"must have one row per point ({n})")
    home = np.hypot(legs[:, 0] - h[0], legs[:, 1] - h[1])
    d[0, 1:] = home
    d[1:, 0] = home
    d[0, 0] = 0.0
    return CostMatrix(d / float(feed_mm_s), "distance",
                      f"straight-line distance between approach points / tool feed {feed_mm_s:g} mm/s "
                      "(home: x, y distance; paper Eq. 12) [s]", time.perf_counter() - t0)


def joint_move_time(dq: np.ndarray, vmax: float, amax: float) -> np.ndarray:
    """Time-optimal rest-to-rest move of one joint over |dq| under speed and acceleration limits.

    A trapezoid when ``|dq| >= vmax^2 / amax`` (accelerate to vmax, cruise, brake):
    ``|dq| / vmax + vmax / amax``; else a triangle: ``2 sqrt(|dq| / amax)``.

    Args:
        dq: Joint displacements, any shape [rad].
        vmax: Joint speed limit [rad/s].
        amax: Joint acceleration limit [rad/s^2].

    Returns:
        Move times, the shape of ``dq`` [s].
    """
    d = np.abs(dq)
    full = d >= vmax * vmax / amax
    with np.errstate(invalid="ignore"):
        return np.where(full, d / vmax + vmax / amax, 2.0 * np.sqrt(d / amax))


def joint_time_costs(q: np.ndarray, q_home: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> CostMatrix:
    """Fast-mode transfer-time estimate: the slowest joint's time-optimal rest-to-rest move.

    For every pair of nodes and every joint, :func:`joint_move_time` of the joint's displacement;
    the entry is the largest over the joints. This is a valid lower bound of the jerk-limited,
    synchronised Ruckig transfer between the same two configurations (Ruckig adds a jerk limit and
    makes all joints arrive together, both of which can only lengthen the move), and it equals the
    Ruckig time as the jerk limit grows. The path the robot takes between holes in the plan may be
    longer (retract, approach), by a similar amount for every pair.

    Args:
        q: (n, 6) joint configuration at each hole's approach point [rad].
        q_home: (6,) home configuration [rad].
        vmax: (6,) joint speed limits [rad/s].
        amax: (6,) joint acceleration limits [rad/s^2].

    Returns:
        The (n + 1) x (n + 1) matrix [s], node 0 = home. O(n^2) memory and time, vectorised.

    Raises:
        ProblemError: on a bad shape, a non-finite value or a limit <= 0.
    """
    t0 = time.perf_counter()
    qq = _points("q", q, JOINTS)
    qh = _vector("q_home", q_home, JOINTS)
    v = _vector("vmax", vmax, JOINTS, positive=True)
    a = _vector("amax", amax, JOINTS, positive=True)
    nodes = np.vstack([qh[None, :], qq])
    out = np.zeros((len(nodes), len(nodes)))
    for k in range(JOINTS):
        col = nodes[:, k]
        np.maximum(out, joint_move_time(col[:, None] - col[None, :], v[k], a[k]), out=out)
    return CostMatrix(out, "joint",
                      "slowest joint's time-optimal rest-to-rest move (speed and acceleration limits; "
                      "a lower bound of the jerk-limited Ruckig transfer) [s]", time.perf_counter() - t0)


def tcp_time_costs(points_xyz: np.ndarray, home_xyz: np.ndarray, speed_mm_s: float, accel_mm_s2: float
                   ) -> CostMatrix:
    """Fast-mode estimate from the TCP alone: a rest-to-rest move over the straight-line distance
    at ``speed_mm_s`` with ``accel_mm_s2`` (a trapezoid, or a triangle for short moves); from and to
    home, the distance in x, y. An estimate, not a bound: the joint configurations are not known
    before the path is planned (the speed and acceleration are fitted to the planner's own fast
    transfers, see docs/sequence.md)."""
    t0 = time.perf_counter()
    P = _points("points_xyz", points_xyz, 3)
    h = _vector("home_xyz", home_xyz, 3)
    v, a = float(speed_mm_s), float(accel_mm_s2)
    if not (v > 0 and a > 0 and math.isfinite(v) and math.isfinite(a)):
        raise ProblemError("speed_mm_s/accel_mm_s2", (speed_mm_s, accel_mm_s2), "must be > 0")
    n = len(P)
    D = np.zeros((n + 1, n + 1))
    D[1:, 1:] = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)
    d_home = np.linalg.norm(P[:, :2] - h[None, :2], axis=1)
    D[0, 1:] = d_home
    D[1:, 0] = d_home
    T = joint_move_time(D, v, a)
    return CostMatrix(T, "tcp", f"TCP rest-to-rest move at {v:g} mm/s and {a:g} mm/s^2 between approach points "
                                 "(home: x, y distance) [s]", time.perf_counter() - t0)
