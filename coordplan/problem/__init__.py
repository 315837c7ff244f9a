"""Problem definition: the workcell and the job, as frozen, validated dataclasses."""

from coordplan.kinematics.chain import DHRow
from coordplan.problem.job import Hole, Job, Order, Problem
from coordplan.problem.loading import load_holes_csv, load_job, load_problem, load_workcell
from coordplan.problem.workcell import (
    Bench,
    Fixture,
    LocomotionTiming,
    Process,
    Robot,
    Sheet,
    Workcell,
)

__all__ = [
    "Bench", "DHRow", "Fixture", "Hole", "Job", "LocomotionTiming", "Order", "Problem", "Process", "Robot",
    "Sheet", "Workcell", "load_holes_csv", "load_job", "load_problem", "load_workcell",
]
