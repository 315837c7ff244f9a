"""The plan file's format: its typed model (model.py, pydantic; plan.schema.json is generated from
it), plan.json and timings.json (io.py), and the samples in trajectory.npz (trajectory_file.py).

It imports no planning stage and no validator: the planner writes this format, and the validator,
the exports, the report and the viewer read it.
"""

from coordplan.planfile.io import load_plan, write_diagnostics, write_plan
from coordplan.planfile.model import FORMAT_VERSION, PlanFile

__all__ = ["FORMAT_VERSION", "PlanFile", "load_plan", "write_diagnostics", "write_plan"]
