"""coordplan: plan a ceiling-mounted COMAU NS16 drilling robot and a SwarmItFIX mobile fixture together.

Units everywhere in the code: mm, s, rad. World frame: origin at the bench's front-right corner, z up.
"""

import logging

from coordplan.errors import CoordplanError, InfeasibleError, ProblemError, SolverError
from coordplan.problem import Hole, Job, Problem, Workcell, load_problem, load_workcell
from coordplan.status import Status

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "CoordplanError", "Hole", "InfeasibleError", "Job", "Problem", "ProblemError", "SolverError",
    "Status", "Workcell", "load_problem", "load_workcell", "__version__",
]
