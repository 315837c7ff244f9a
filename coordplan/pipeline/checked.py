"""The plan's checks: the planner's own checks of the samples, the independent validator and the
process physics, side by side where the plan's size and the machine allow, their refusals in that
order (issue 27; split out of pipeline/assemble.py, whose one data flow it ends).

The planner's own checks of the samples and the independent validator run side by side (the
validator reads nothing of the planner's checks; their results join the plan as evidence after
both pass); so does packing a small plan's trajectory file (numpy, CasADi and zlib free the GIL):
its bytes do not depend on the verdicts, and are written only when both pass. A large plan packs
after, so its buffers and the validator's do not add up. The process physics reads the supports,
holes and samples alone, which the checks' results do not change: it runs beside them too (a large
plan's in a worker forked for it), and its answer is asked for only once they pass.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from coordplan.errors import ValidationError
from coordplan.manipulator import PathResult
from coordplan.physics import evaluate as physics
from coordplan.pipeline.settings import PlanSettings
from coordplan.pipeline.side_by_side import beside
from coordplan.planfile import model as M
from coordplan.planfile.trajectory_file import TrajectoryFile, pack_trajectory
from coordplan.problem.job import Problem
from coordplan.timing import RobotTiming, Trajectory, TrajectoryChecks, check_trajectory

#: Plans with fewer samples have their trajectory checked and packed while the validator runs [-]
#: (assumption: paper_close_even's 200 000 samples save ~0.1 s; for the 1000-hole paper plan's 2
#: million, the checks' and the packing's buffers would add to the validator's peak memory).
PACK_DURING_VALIDATION_SAMPLES = 500_000


def timed(fn: Callable[..., Any], *args: Any) -> tuple[Any, float]:
    """``fn(*args)`` and its wall time [s]."""
    t0 = time.perf_counter()
    return fn(*args), time.perf_counter() - t0


def checked_plan(problem: Problem, settings: PlanSettings, path: PathResult, timing: RobotTiming, traj: Trajectory,
                 plan: M.PlanFile, times: dict[str, float], t5: float
                 ) -> tuple[TrajectoryChecks, Any, TrajectoryFile | None, physics.PhysicsResult | physics.Verdict | None]:
    """The checks of ``plan`` (module docstring): (the planner's checks, the validator's collision
    report, the packed trajectory or None, the physics' answer or None); ``times`` gets the
    checks' time added to ``trajectory_s``, and ``validation_s`` (from ``t5``) and ``physics_s``.

    Raises:
        ValidationError: the planner's checks, else the validator, refuse the plan (before any
            error of the physics).
    """
    from coordplan.validator import validate_plan_report

    # The planner's own checks of the samples and the independent validator run side by side
    # (the validator reads nothing of the planner's checks; their results join the plan as
    # evidence after both pass); so does packing a small plan's trajectory file (numpy, CasADi
    # and zlib free the GIL): its bytes do not depend on the verdicts, and are written only when
    # both pass. A large plan packs after, so its buffers and the validator's do not add up.
    # The process physics reads the supports, holes and samples alone, which the checks' results
    # do not change: it runs beside them too, and joins the plan only once they pass.
    small = len(traj.t) < PACK_DURING_VALIDATION_SAMPLES
    # The physics' answer, asked for only once the checks pass (their refusal comes first).
    physics_later: Callable[[], tuple[physics.PhysicsResult | physics.Verdict, float]] | None = None
    if settings.threads > 1 and small:
        with ThreadPoolExecutor(max_workers=3) as pool:
            checking = pool.submit(timed, check_trajectory, problem, path, timing, traj, settings.timing)
            packing = pool.submit(pack_trajectory, plan.samples())
            physics_run = (pool.submit(timed, physics.evaluate_plan, problem, plan)
                           if problem.workcell.physics.enabled else None)
            violations, report = validate_plan_report(plan)
            tchecks, check_s = checking.result()
            packed: TrajectoryFile | None = packing.result()
            checked_s = time.perf_counter() - t5
            if physics_run is not None:
                physics_later = physics_run.result  # (the pool's end waits for it; its error is kept in it)
    else:
        # A large plan: one pass over the samples at a time in this process (peak memory); the
        # physics (mostly sparse factorisations, which hold the GIL) in a worker forked for it,
        # beside the checks (issue 27: scale_1000's 4.5-7.4 s of physics were after the
        # validation, one core idle).
        def checked() -> tuple[Any, float, list[Any], Any, float]:
            """The checks, then the validator; a refusal raised here, so that the physics' worker
            beside them is killed rather than waited for (``beside``)."""
            tc, cs = timed(check_trajectory, problem, path, timing, traj, settings.timing)
            out = (tc, cs, *validate_plan_report(plan), time.perf_counter() - t5)
            _refuse(tc, out[2])
            return out

        packed = None
        if settings.threads > 1 and problem.workcell.physics.enabled:
            (tchecks, check_s, violations, report, checked_s), later = beside(
                checked, lambda: timed(physics.verdict, problem, plan))
            physics_later = later.get
        else:
            tchecks, check_s, violations, report, checked_s = checked()
    times["trajectory_s"] += check_s
    times["validation_s"] = checked_s
    _refuse(tchecks, violations)
    physics_done: physics.PhysicsResult | physics.Verdict | None = None
    if physics_later is not None:
        physics_done, times["physics_s"] = physics_later()
    elif problem.workcell.physics.enabled:  # (one thread: after the checks)
        physics_done, times["physics_s"] = timed(physics.verdict, problem, plan)
    return tchecks, report, packed, physics_done


def _refuse(tchecks: TrajectoryChecks, violations: list[Any]) -> None:
    """The plan's refusal, if any: the planner's own checks' first, then the validator's.

    Raises:
        ValidationError: either refuses the plan.
    """
    if not tchecks.ok:
        raise ValidationError(tchecks.violations)
    if violations:
        raise ValidationError(violations)


__all__ = ["PACK_DURING_VALIDATION_SAMPLES", "checked_plan", "timed"]
