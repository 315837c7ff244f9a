"""The global time plan joining the robot's segments and the fixture's actions; the paper's Eq. 12-13."""

from coordplan.schedule.timeplan import RobotSeg, Schedule, paper_engagement_times, plan_time

__all__ = ["RobotSeg", "Schedule", "paper_engagement_times", "plan_time"]
