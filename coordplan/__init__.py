"""coordplan: plan a ceiling-mounted COMAU NS16 drilling robot and a SwarmItFIX mobile fixture together.

Units everywhere in the code: mm, s, rad. World frame: origin at the bench's front-right corner, z up.

The one-call API (coordplan/api.py: ``plan``, ``validate``, ``load_plan``, ``Plan``, ``batch``,
``study``) is imported here; it loads its stages on first call, so ``import coordplan`` stays light.
"""

import logging

from coordplan.api import Plan, batch, load_plan, plan, study, validate
from coordplan.errors import CoordplanError, InfeasibleError, ProblemError, SolverError
from coordplan.problem import Hole, Job, Problem, Workcell, load_problem, load_workcell
from coordplan.status import Status
from coordplan.version import __version__

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "CoordplanError", "Hole", "InfeasibleError", "Job", "Plan", "Problem", "ProblemError", "SolverError",
    "Status", "Workcell", "batch", "load_plan", "load_problem", "load_workcell", "plan", "study", "validate",
    "__version__",
]
