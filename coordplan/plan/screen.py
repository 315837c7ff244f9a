"""Quick feasibility screening of a problem, hole by hole (what ``coordplan check`` runs).

For every hole: the approach and bottom points reachable with the drill normal to the sheet
(multi-start IK, stopping at the first solution), and some head position that supports it.
The planners find the same refusals, with more context; screening names them without planning.
"""

from __future__ import annotations

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.fixture import FixtureSettings, lattice_for
from coordplan.fixture.placement import unsupported_holes
from coordplan.manipulator.ik import IKTarget, WaypointIK
from coordplan.problem.job import Problem

#: Random starts per point before a hole is declared out of reach [-].
SCREEN_STARTS = 24


def screen(problem: Problem, settings: FixtureSettings = FixtureSettings()) -> None:
    """Raise InfeasibleError for the first hole that cannot be drilled or supported."""
    wc = problem.workcell
    proc = wc.process
    ik = WaypointIK(wc.robot)
    n = np.array(problem.sheet.normal, dtype=float)
    q_prev: np.ndarray | None = None
    for i, h in enumerate(problem.job.holes):
        surface = np.array([h.x, h.y, problem.hole_z(h)])
        for what, p in (("approach", surface + proc.clearance * n), ("bottom", surface - proc.drill_depth * n)):
            target = IKTarget(p, -n, 0.0)
            if q_prev is not None:  # warm start from the previous point: one solve for most holes
                warm = ik.solve(target, q_prev)
                if warm.converged:
                    q_prev = warm.q
                    continue
            found = ik.multistart(target, SCREEN_STARTS, i, stop_after=1)
            if found:
                q_prev = found[0].q
                continue
            reason = ("drill cannot be normal to the sheet there" if ik.multistart(IKTarget(p), SCREEN_STARTS, i, 1)
                      else "out of the robot's reach")
            raise InfeasibleError(f"hole {h.id}: {reason} ({what} point {np.round(p, 3).tolist()} mm)",
                                  culprits=[h.id], constraint=reason)
    bad = unsupported_holes(problem, lattice_for(wc.bench), settings)
    if bad:
        raise bad[0]
