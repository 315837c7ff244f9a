"""Robot timing: constant-feed strokes checked with TOPP-RA, Ruckig or TOPP-RA transfers, the dense trajectory."""

from coordplan.timing.lazy_pyplot import defer_pyplot

defer_pyplot()  # before TOPP-RA is imported (coordplan/timing/lazy_pyplot.py)

# ruff: noqa: E402
from coordplan.timing.checks import TrajectoryChecks, check_trajectory
from coordplan.timing.robot import RobotSegment, RobotTiming, time_robot
from coordplan.timing.settings import Mode, TimingSettings
from coordplan.timing.trajectory import SegmentRow, Trajectory, sample_trajectory

__all__ = ["Mode", "RobotSegment", "RobotTiming", "SegmentRow", "TimingSettings", "Trajectory",
           "TrajectoryChecks", "check_trajectory", "sample_trajectory", "time_robot"]
