"""The manipulator path result: joints per waypoint, status, timings and every check's figure."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coordplan.manipulator.home import JointMove
from coordplan.manipulator.waypoints import Waypoints
from coordplan.status import Status


@dataclass(frozen=True)
class PathChecks:
    """Figures of the checks run on a path (computed from the joints, not from the solver).

    Attributes:
        max_position_residual: Largest TCP position error over all waypoints [mm].
        max_axis_error: Largest drill-axis error beyond the allowed cone on drill waypoints [rad].
        max_step_over_eta: Largest |q_w - q_prev(w)| / eta over all joints and pairs [-].
        min_limit_margin: Smallest distance to a joint limit, per joint [rad].
        joint_travel: Sum of |q_w - q_prev(w)| over all joints and pairs [rad].
        max_step: Largest |q_w - q_prev(w)| [rad].
        worst_position_waypoint: Where the largest position error is.
        worst_axis_waypoint: Where the largest axis error is.
        worst_step_pair: (prev, w) with the largest step.
        min_clearance: Smallest height of a body's lowest point above the sheet, over all
            waypoints, minus the required offset [mm] (negative: a waypoint is not clear).
        worst_clearance_waypoint: Where it is.
        worst_clearance_body: Which body it is.
    """

    max_position_residual: float
    max_axis_error: float
    max_step_over_eta: float
    min_limit_margin: tuple[float, ...]
    joint_travel: float
    max_step: float
    worst_position_waypoint: int
    worst_axis_waypoint: int
    worst_step_pair: tuple[int, int]
    min_clearance: float = float("inf")
    worst_clearance_waypoint: int = -1
    worst_clearance_body: str = ""
    residuals: tuple[float, ...] = ()
    axis_errors: tuple[float, ...] = ()
    margins: tuple[float, ...] = ()
    eta_usage: tuple[float, ...] = ()
    clearances: tuple[float, ...] = ()


@dataclass(frozen=True)
class PathResult:
    """Outcome of a manipulator path planner (the whole-path NLP or the per-waypoint baseline).

    Attributes:
        method: ``whole-path NLP`` or ``per-waypoint IK (paper)``.
        status: coordplan status.
        solver_status: The backend's own status string.
        q: (W, 6) joint angles [rad].
        waypoints: The waypoints solved for.
        checks: Figures of the post-solve checks.
        iterations: Solver iterations (summed over waypoints for the baseline).
        build_time: Seconds building the solver (0 when it was re-used).
        seed_time: Seconds computing the start.
        solve_time: Seconds in the solver.
        objective: Final objective value.
        seed_method: How the start was obtained.
        history: IPOPT's per-iteration ``inf_pr``, ``inf_du``, ``obj`` (for the report).
        messages: Human-readable notes (checks that failed, culprits).
        clearance_offset: The height above the sheet every body's lowest point keeps at the
            waypoints [mm] (the workcell's clearance plus the planner's margin).
        home_in: The joint-space move from home to the first lift point.
        home_out: The joint-space move from the last lift point home.
        transfer_cone: The drill-axis tilt the path allows on transfers [rad] (timing keeps it).
    """

    method: str
    status: Status
    solver_status: str
    q: np.ndarray
    waypoints: Waypoints
    checks: PathChecks
    iterations: int
    build_time: float
    seed_time: float
    solve_time: float
    objective: float
    seed_method: str = ""
    history: dict[str, list[float]] = field(default_factory=dict)
    messages: tuple[str, ...] = ()
    clearance_offset: float = 0.0
    home_in: tuple[JointMove, ...] = ()
    home_out: tuple[JointMove, ...] = ()
    transfer_cone: float = 0.0
    #: Holes whose transfer to the next hole is a joint-space move (no TCP line; issue 28, item 3).
    free_transfers: tuple[int, ...] = ()

    @property
    def total_time(self) -> float:
        """Build + seed + solve [s]."""
        return self.build_time + self.seed_time + self.solve_time

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary (mm, rad, s)."""
        c = self.checks
        return {
            "method": self.method,
            "status": self.status.value,
            "solver_status": self.solver_status,
            "waypoints": self.waypoints.count,
            "iterations": self.iterations,
            "build_time_s": self.build_time,
            "seed_time_s": self.seed_time,
            "solve_time_s": self.solve_time,
            "objective": self.objective,
            "max_position_residual_mm": c.max_position_residual,
            "max_axis_error_rad": c.max_axis_error,
            "max_step_over_eta": c.max_step_over_eta,
            "min_limit_margin_rad": list(c.min_limit_margin),
            "joint_travel_rad": c.joint_travel,
            "max_step_rad": c.max_step,
            "min_clearance_over_offset_mm": c.min_clearance,
            "clearance_offset_mm": self.clearance_offset,
            "worst_clearance_body": c.worst_clearance_body,
            "seed_method": self.seed_method,
            "free_transfers": len(self.free_transfers),
            "messages": list(self.messages),
            "per_waypoint": {
                "residual_mm": list(c.residuals), "axis_error_rad": list(c.axis_errors),
                "limit_margin_rad": list(c.margins), "eta_usage": list(c.eta_usage),
                "clearance_over_offset_mm": list(c.clearances),
            },
        }
