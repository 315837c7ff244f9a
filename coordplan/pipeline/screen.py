"""Quick feasibility screening of a problem, hole by hole (what ``coordplan check`` runs).

For every hole: the approach and bottom points reachable with the drill normal to the sheet and
every arm body clear of it (pose solves, stopping at the first solution), and some head position
that supports it; then the way to them: each hole's pose joined to home, or to a pose joined
before it, by a clear joint-space motion (a straight joint line, else OMPL's RRTConnect), and a
hole none reaches tried as ``plan`` does before it is refused (:mod:`coordplan.manipulator.reach`).
The planners find the same refusals, with more context; screening names them without planning.
"""

from __future__ import annotations

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.fixture import FixtureSettings, lattice_for
from coordplan.fixture.placement import unsupported_holes
from coordplan.manipulator.ik import Floor, IKTarget, WaypointIK, worst_body
from coordplan.manipulator.path import path_floor
from coordplan.manipulator.pose import PoseSolver
from coordplan.manipulator.settings import PathSettings
from coordplan.problem.job import Problem

#: Random starts per point before a hole is declared out of reach [-] (the pose solver finds a
#: clear pose from about one start in four).
SCREEN_STARTS = 40


def screen(problem: Problem, settings: FixtureSettings = FixtureSettings(),
           path_settings: PathSettings = PathSettings()) -> None:
    """Raise InfeasibleError for a hole that cannot be drilled or supported (every hole is screened;
    of those the arm cannot reach, the one the planner would name, see below).

    A hole's approach and bottom points must each have a pose with the drill along the hole's
    normal and every arm body clear of the sheet (the planner's floor: the clearance plus its
    margin) and every joint within its limits less the planner's margin: first a warm start from
    the previous point (damped least squares with the clearance residual), then the pose solver
    from seeded random starts. Failing that, the message says why:
    no collision-free pose (naming the body that stays too low), the drill cannot be normal, or
    out of reach.
    """
    wc = problem.workcell
    proc = wc.process
    floor = path_floor(problem, path_settings)
    # The planner's own joint limits, its margin included (a pose at a joint's very limit, which
    # the planner keeps clear of by PathSettings.limit_margin, would pass here and fail there).
    ik = WaypointIK(wc.robot, floor, path_settings.limit_margin)
    failing: list[tuple[int, str, np.ndarray]] = []
    poses = PoseSolver(wc.robot, floor, path_settings.limit_margin)
    q_prev: np.ndarray | None = None
    approach: list[np.ndarray] = []  # each hole's pose at its approach point [rad]
    for i, h in enumerate(problem.job.holes):
        surface = np.array([h.x, h.y, problem.hole_z(h)])
        n = problem.hole_normal(h)
        for what, p in (("approach", surface + proc.clearance * n), ("bottom", surface - proc.drill_depth * n)):
            target = IKTarget(p, -n, 0.0)
            q_new: np.ndarray | None = None
            if q_prev is not None:  # warm start from the previous point: one solve for most holes
                warm = ik.solve(target, q_prev)
                if warm.converged:
                    q_new = warm.q
            if q_new is None:
                found = poses.multistart(target, SCREEN_STARTS, i, stop_after=1)
                if not found:
                    failing.append((i, what, p))
                    break
                q_new = found[0].q
            q_prev = q_new
            if what == "approach":
                approach.append(q_new)
    if failing:
        # Issue 28, item 5: the plan's own test of these holes (the ladder graph's candidates,
        # manipulator/ladder.py), so a hole the planner refuses for want of a configuration is
        # refused here in the same line; the screen's own line where the ladder finds one.
        from coordplan.manipulator.ladder import hole_refusals, ladder_rungs

        hole_refusals(problem, ladder_rungs(problem, ik, path_settings, only={i for i, _, _ in failing}), ik,
                      path_settings)
        i, what, p = failing[0]
        raise _refusal(problem, i, what, p, ik, poses, floor)
    bad = unsupported_holes(problem, lattice_for(wc.bench), settings)
    if bad:
        raise bad[0]
    _reach(problem, approach, ik, path_settings, floor)


def _reach(problem: Problem, approach: list[np.ndarray], ik: WaypointIK, path_settings: PathSettings,
           floor: Floor) -> None:
    """Raise ``plan``'s refusal of a hole walled off from home (issue 28, item 5): the holes' poses
    ``approach`` walked in the table's order (:func:`~coordplan.manipulator.reach.walled_off`,
    about a second on a 25-hole job of the default cell), and each hole not reached, by hole id,
    tried as ``plan`` tries it (every distinct arm of its ladder rung from home,
    :func:`~coordplan.manipulator.reach.refuse_unreachable`); the first one refused is named,
    with the others the walk did not reach."""
    from coordplan.manipulator.ladder import ladder_rungs, natural_key
    from coordplan.manipulator.reach import Reach, refuse_unreachable, walled_off

    reach = Reach(problem, path_settings, floor)
    holes = problem.job.holes
    missed = sorted(walled_off(reach, approach, list(range(len(approach)))), key=lambda k: natural_key(holes[k].id))
    for n, k in enumerate(missed):
        rung = ladder_rungs(problem, ik, path_settings, only={k})[0]
        try:
            refuse_unreachable(reach, rung)
        except InfeasibleError as exc:
            rest = [holes[m].id for m in missed[n + 1:]]
            if not rest:
                raise
            raise InfeasibleError(f"{exc.one_line()} (and {len(rest)} more not reached from home in the walk: "
                                  f"{', '.join(rest)})", culprits=[holes[k].id, *rest], constraint=exc.constraint,
                                  details=exc.details) from None


def _refusal(problem: Problem, i: int, what: str, p: np.ndarray, ik: WaypointIK, poses: PoseSolver,
             floor: Floor) -> InfeasibleError:
    """The screen's own line for hole ``i``'s ``what`` point ``p`` [mm], which no start reached
    (only where the ladder's test finds a pose for every failing hole on its own)."""
    h = problem.job.holes[i]
    target = IKTarget(p, -problem.hole_normal(h), 0.0)
    best = poses.best_effort(target, SCREEN_STARTS, i + 1)
    if best is not None:
        reason = f"no collision-free pose: {worst_body(ik, best.q, floor)}"
        constraint = "clearance"
    elif WaypointIK(problem.workcell.robot).multistart(IKTarget(p), SCREEN_STARTS, i, 1):
        reason = constraint = "drill cannot be normal to the sheet there"
    else:
        reason = constraint = "out of the robot's reach"
    return InfeasibleError(f"hole {h.id}: {reason} ({what} point {np.round(p, 3).tolist()} mm)",
                           culprits=[h.id], constraint=constraint)
