"""Timing modes and settings (every constant with its unit and source)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from coordplan.errors import ProblemError


class Mode(enum.Enum):
    """How everything but the strokes is timed."""

    PAPER = "paper"
    """The TCP moves at constant tool feed along the lines between holes (paper Eq. 12)."""
    FAST = "fast"
    """Time-optimal, jerk-limited transfers (Ruckig), or TOPP-RA along the NLP path."""


@dataclass(frozen=True)
class TimingSettings:
    """Parameters of the trajectory generator.

    Attributes:
        mode: Paper or fast.
        period: Controller sampling period [s] (default 4 ms).
        tube: In fast mode, the largest distance of the TCP from the straight transfer line that a
            Ruckig joint-space transfer may take [mm]; beyond it the transfer follows the NLP
            path with TOPP-RA (assumption: 1 mm, a fifth of the 5 mm clearance).
        toppra_gridpoints_per_waypoint: TOPP-RA grid density along a path [-].
        toppra_gridpoints_per_home_waypoint: The same along a home move, whose configurations are
            up to eta apart (assumption: 16; 4 let the acceleration between grid points exceed the
            limits by 2 %, measured).
        feed_tolerance: Allowed relative TCP speed error during strokes (issue: 1 %).
        velocity_step_periods: A velocity jump at a rest point (the paper's instant start at
            constant feed) is accepted when the joint limits' acceleration reaches it within this
            many controller periods [-] (assumption: 2, i.e. 8 ms at the default period).
        toppra_limit_fraction: TOPP-RA plans against this fraction of the joint velocity and
            acceleration limits [-]: its piecewise-constant-acceleration output may overshoot
            the limits slightly between grid points (assumption: 0.98).
        clearance_check_periods: The planner's own clearance checks (while timing, and of the
            sampled trajectory before it is written) take the samples no farther apart in any
            joint than that joint's speed limit moves it in this many periods [-]: a slow move
            (paper mode's 5 mm/s) is checked as densely in joint space as the fastest move the
            limits allow, not sample by sample (assumption: 0.5; the validator checks every
            sample).
    """

    mode: Mode = Mode.FAST
    period: float = 0.004
    tube: float = 1.0
    toppra_gridpoints_per_waypoint: int = 4
    toppra_gridpoints_per_home_waypoint: int = 16
    feed_tolerance: float = 0.01
    velocity_step_periods: float = 2.0
    toppra_limit_fraction: float = 0.98
    clearance_check_periods: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.mode, Mode):
            raise ProblemError("settings.mode", self.mode, "must be 'paper' or 'fast'")
        if not 0.0 < self.toppra_limit_fraction <= 1.0:
            raise ProblemError("settings.toppra_limit_fraction", self.toppra_limit_fraction, "must be in (0, 1]")
        for name in ("period", "tube", "feed_tolerance", "velocity_step_periods", "clearance_check_periods"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ProblemError(f"settings.{name}", v, "must be > 0")
