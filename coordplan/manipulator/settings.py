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
        w_stroke: Relative weight of the joint increments along the strokes [-] (default 1; more
            keeps the joints slower while drilling; measured on the reference problems: 30 did not
            keep M3's strokes, near the inner edge of the reach, within what an instant reversal
            allows, and tripled paper_sparse's iterations; where the joints cannot take the
            paper's instant start or reversal the stroke ramps instead, see timing/stroke.py).
        w_limits: Weight keeping joints near mid-range, on (q - mid)/half-range squared
            (assumption: 1e-4, small against w_smooth).
        max_iter: IPOPT iteration limit.
        max_wall_time: IPOPT wall-clock limit [s].
        tol: IPOPT convergence tolerance.
        constr_viol_tol: IPOPT constraint violation tolerance [mm for positions].
        seed_starts: Random starts of the multi-start IK at the first approach point.
        seed: Seed of the random starts.
        nlp_restarts: When the whole-path NLP fails from the chained start, it is solved again
            from up to this many further chained starts (the next first-waypoint candidates that
            chain through; a local solver's basin depends on its start: measured on mrroc_m3, a
            last-bit change of the tool frame picks another first candidate, whose basin is
            locally infeasible) [-] (assumption: 2).
        position_check: Largest TCP residual accepted after the solve [mm] (issue target 1e-6 mm).
        axis_check: Largest drill-axis error accepted beyond the cone after the solve [rad].
        clearance_margin: Added to the workcell's clearance at the NLP's waypoints [mm], so that
            the motion between waypoints (splines, Ruckig moves) stays clear too (assumption: 3 mm;
            a point 1.5 m from a joint axis sags 1.4 mm off its chord over a 5 deg step).
        clearance_check: Largest clearance deficit accepted after the solve [mm].
        home_step_fraction: The home moves' FREE waypoints are seeded this fraction of eta apart
            (the rest is room for the NLP to bend the move round the sheet) [-].
        limit_margin: The NLPs keep every joint this far inside its limits [rad], so the splines
            that time the motion between waypoints cannot overshoot a limit (assumption: 0.5 deg).
        seed_comfort: The chained seed keeps the arm's bodies (not the tool's) this much above the
            NLP's floor where it can [mm] (assumption: 15 mm; a chain that rides the floor ends
            in configurations that cannot go on without a wrist flip).
    """

    waypoints: WaypointSettings = field(default_factory=WaypointSettings)
    eta: float = math.radians(5.0)
    axis_cone: float = 0.0
    transfer_cone: float = math.radians(20.0)
    w_smooth: float = 1.0
    w_stroke: float = 1.0
    w_limits: float = 1e-4
    max_iter: int = 500
    max_wall_time: float = 120.0
    tol: float = 1e-8
    constr_viol_tol: float = 1e-8
    seed_starts: int = 24
    seed: int = 0
    nlp_restarts: int = 2
    position_check: float = 1e-6
    axis_check: float = 1e-7
    clearance_margin: float = 3.0
    clearance_check: float = 1e-6
    home_step_fraction: float = 0.5
    seed_comfort: float = 15.0
    limit_margin: float = math.radians(0.5)

    def __post_init__(self) -> None:
        for name in ("eta", "max_wall_time", "tol", "constr_viol_tol", "position_check", "axis_check",
                     "clearance_check"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ProblemError(f"settings.{name}", v, "must be > 0")
        if not 0.0 < self.home_step_fraction <= 1.0:
            raise ProblemError("settings.home_step_fraction", self.home_step_fraction, "must be in (0, 1]")
        for name in ("axis_cone", "transfer_cone", "w_smooth", "w_stroke", "w_limits", "clearance_margin", "seed_comfort",
                     "limit_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ProblemError(f"settings.{name}", v, "must be >= 0")
        if self.axis_cone >= math.pi / 2 or self.transfer_cone >= math.pi / 2:
            raise ProblemError("settings.axis_cone", self.axis_cone, "must be < 90 deg")
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ProblemError("settings.max_iter", self.max_iter, "must be an integer >= 1")
