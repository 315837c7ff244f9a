"""The plan: assemble every stage, its file format and schema, and the independent validator."""

from coordplan.plan.assemble import PlanBundle, make_plan
from coordplan.plan.io import load_plan, write_diagnostics, write_plan
from coordplan.plan.settings import PlanSettings
from coordplan.plan.validate import Violation, validate_plan

__all__ = ["PlanBundle", "PlanSettings", "Violation", "load_plan", "make_plan", "validate_plan",
           "write_diagnostics", "write_plan"]
