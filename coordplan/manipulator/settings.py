"""Settings of the whole-path NLP and its start (every constant with its unit and source)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from coordplan.errors import ProblemError
from coordplan.manipulator.waypoints import WaypointSettings


@dataclass(frozen=True)
class PathSettings:
    """Parameters of the NS16 path planner.

    Attributes:
        waypoints: How the TCP path is sampled.
        eta: Largest change of any joint between consecutive waypoints [rad] (paper Eq. 4; the
            paper gives no value; assumption: 5 deg).
        axis_cone: Allowed drill-axis deviation from the sheet normal on drill waypoints [rad];
            0 holds it exact (default), aerospace practice allows 0.5 deg.
        transfer_cone: Allowed drill-axis tilt on transfers at approach height [rad]
            (assumption: 20 deg; the drill tip is the TCP, so a tilt keeps it at the clearance).
        w_smooth: Weight of the sum of squared joint increments [1/rad^2].
        w_limits: Weight keeping joints near mid-range, on (q - mid)/half-range squared
            (assumption: 1e-4, small against w_smooth).
        max_iter: IPOPT iteration limit.
        max_wall_time: IPOPT wall-clock limit [s].
        tol: IPOPT convergence tolerance.
        constr_viol_tol: IPOPT constraint violation tolerance [mm for positions].
        seed_starts: Random starts of the multi-start IK at the first approach point.
        seed: Seed of the random starts.
        position_check: Largest TCP residual accepted after the solve [mm] (issue target 1e-6 mm).
        axis_check: Largest drill-axis error accepted beyond the cone after the solve [rad].
    """

    waypoints: WaypointSettings = field(default_factory=WaypointSettings)
    eta: float = math.radians(5.0)
    axis_cone: float = 0.0
    transfer_cone: float = math.radians(20.0)
    w_smooth: float = 1.0
    w_limits: float = 1e-4
    max_iter: int = 500
    max_wall_time: float = 120.0
    tol: float = 1e-8
    constr_viol_tol: float = 1e-8
    seed_starts: int = 24
    seed: int = 0
    position_check: float = 1e-6
    axis_check: float = 1e-7

    def __post_init__(self) -> None:
        for name in ("eta", "max_wall_time", "tol", "constr_viol_tol", "position_check", "axis_check"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ProblemError(f"settings.{name}", v, "must be > 0")
        for name in ("axis_cone", "transfer_cone", "w_smooth", "w_limits"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ProblemError(f"settings.{name}", v, "must be >= 0")
        if self.axis_cone >= math.pi / 2 or self.transfer_cone >= math.pi / 2:
            raise ProblemError("settings.axis_cone", self.axis_cone, "must be < 90 deg")
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ProblemError("settings.max_iter", self.max_iter, "must be an integer >= 1")
