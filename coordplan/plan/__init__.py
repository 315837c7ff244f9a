"""The plan: assemble every stage, its file format and schema, and the independent validator.

The package is also the one-call API's entry point: ``coordplan.plan(job, mode=..., order=...)``
calls ``coordplan.api.plan`` (this module is callable), while ``coordplan.plan.make_plan`` and
the submodules stay where they are.
"""

import sys
import types
from typing import Any

from coordplan.plan.assemble import PlanBundle, make_plan
from coordplan.plan.io import load_plan, write_diagnostics, write_plan
from coordplan.plan.settings import PlanSettings
from coordplan.plan.validate import validate_plan
from coordplan.violation import Violation


class _CallablePlanModule(types.ModuleType):
    """``coordplan.plan(...)``: the one-call API (coordplan.api.plan); its docstring says how."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:  # forwards to coordplan.api.plan
        from coordplan.api import plan

        return plan(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePlanModule

__all__ = ["PlanBundle", "PlanSettings", "Violation", "load_plan", "make_plan", "validate_plan",
           "write_diagnostics", "write_plan"]
