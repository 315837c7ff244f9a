"""Joint paths through the NLP's waypoints, parametrised by TCP arc length s [mm], and through the
home moves' configurations, parametrised by joint-space arc length [rad]."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import toppra as ta

from coordplan.manipulator.waypoints import Segment, Waypoints, segment_waypoints


def spline_end_condition(points: int) -> str:
    """scipy's end condition for a cubic spline through ``points`` points: not-a-knot needs 4; with
    2 or 3 the natural spline is the line or parabola through them."""
    return "not-a-knot" if points > 3 else "natural"


@dataclass(frozen=True)
class JointPath:
    """q(s) through waypoint configurations, s the TCP arc length from the segment start [mm] (or,
    for a home move, the joint-space arc length [rad]).

    Attributes:
        s: Arc length at each waypoint [mm or rad].
        q: (n, 6) configurations [rad].
        spline: TOPP-RA cubic spline interpolator q(s).
        waypoints: The waypoint indices, in order.
        waypoint_s: Arc length at each of those waypoints, where the path has points between them
            (a stroke made straight, :mod:`coordplan.timing.straight`); None: ``s`` itself.
    """

    s: np.ndarray
    q: np.ndarray
    spline: ta.SplineInterpolator
    waypoints: tuple[int, ...]
    waypoint_s: np.ndarray | None = None

    def at_waypoints(self) -> np.ndarray:
        """Arc length at each NLP waypoint of the path [mm]."""
        return self.s if self.waypoint_s is None else self.waypoint_s

    @property
    def length(self) -> float:
        """Path length [mm]."""
        return float(self.s[-1])

    def unit_spline(self) -> ta.SplineInterpolator:
        """The same path over u = s / length in [0, 1]: TOPP-RA is numerically happy with path
        speeds of order one (its internal caps assume so), not with mm/s over 100 mm paths. Fitted
        once per path (a TOPP-RA piece's instance, its retries and its sampler each asked for it:
        stop 45)."""
        made = self.__dict__.get("_unit_spline")
        if made is None:
            made = ta.SplineInterpolator(self.s / self.length, self.q, bc_type=spline_end_condition(len(self.s)))
            object.__setattr__(self, "_unit_spline", made)  # a cache beside the frozen fields (not one of them)
        return made


def joint_path(wps: Waypoints, Q: np.ndarray, seg: Segment, reverse: bool = False) -> JointPath:
    """The joint path of ``seg`` (optionally walked backwards, e.g. a stroke's way up)."""
    idx = segment_waypoints(wps, seg)
    if reverse:
        idx = idx[::-1]
    pts = wps.positions[idx]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    q = Q[idx]
    return JointPath(s, q, ta.SplineInterpolator(s, q, bc_type=spline_end_condition(len(idx))), tuple(idx))


def configuration_path(Q: np.ndarray) -> JointPath:
    """A path through configurations Q (n, 6) [rad], parametrised by joint-space arc length [rad]
    (for the home moves, which have no TCP line)."""
    Q = np.asarray(Q, dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    return JointPath(s, Q, ta.SplineInterpolator(s, Q, bc_type=spline_end_condition(len(Q))), ())
