"""coordplan: plan a ceiling-mounted COMAU NS16 drilling robot and a SwarmItFIX mobile fixture together.

Units everywhere in the code: mm, s, rad. World frame: origin at the bench's front-right corner, z up.
"""

import logging
from typing import Any

from coordplan.errors import CoordplanError, InfeasibleError, ProblemError, SolverError
from coordplan.problem import Hole, Job, Problem, Workcell, load_problem, load_workcell
from coordplan.status import Status

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

#: The one-call API (coordplan/api.py), loaded on first use so that ``import coordplan`` stays light.
_API = {"Plan", "load_plan", "validate", "study"}


def __getattr__(name: str) -> Any:  # module attribute
    if name in _API:
        from coordplan import api

        return getattr(api, name)
    if name == "plan":  # the subpackage, callable: coordplan.plan(job, mode=..., order=...)
        import importlib

        return importlib.import_module("coordplan.plan")
    if name == "batch":  # the subpackage, callable: coordplan.batch(jobs, out, ...) (coordplan.api.batch)
        import importlib

        return importlib.import_module("coordplan.batch")
    raise AttributeError(f"module 'coordplan' has no attribute {name!r}")


__all__ = [
    "CoordplanError", "Hole", "InfeasibleError", "Job", "Plan", "Problem", "ProblemError", "SolverError",
    "Status", "Workcell", "batch", "load_plan", "load_problem", "load_workcell", "plan", "study", "validate",
    "__version__",
]
