"""Orchestration of the global fixture schedule: solve the joint model, re-plan its goals exactly,
keep the shorter of that plan and the turn-by-turn one (schedule/joint.py, docs/fixture.md)."""

from __future__ import annotations

import math
import time
from typing import Any

from coordplan.errors import CoordplanError
from coordplan.fixture import FixturePlan, FixtureSettings, lattice_for, plan_fixture
from coordplan.fixture.settings import GoalRule
from coordplan.problem.job import Problem
from coordplan.schedule.joint import JointSettings, solve_joint
from coordplan.schedule.timeplan import RobotSeg, Schedule, plan_time

#: The global plan replaces the turn-by-turn one only when shorter by more than this [s].
MIN_GAIN_S = 1e-6


def _r(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), 9)


def global_schedule(problem: Problem, robot: list[RobotSeg], settings: FixtureSettings, placement,  # noqa: ANN001
                    base: FixturePlan | None, base_sched: Schedule | None, js: JointSettings = JointSettings()
                    ) -> tuple[FixturePlan | None, Schedule | None, dict[str, Any]]:
    """``placement``'s supports scheduled by the joint model; the shorter of that plan and the
    turn-by-turn one (``base``, ``base_sched``; None when turn by turn refused) wins.

    Returns:
        The fixture plan and time plan kept (None, None when neither plans), and the
        ``fixture_schedule`` diagnostics block (what was solved, the bound, both makespans, which
        one is used and why).
    """
    t0 = time.perf_counter()
    info: dict[str, Any] = {"turn_by_turn_makespan_s": None if base_sched is None else _r(base_sched.makespan),
                            "used": "turn-by-turn"}

    def done(why: str) -> tuple[FixturePlan | None, Schedule | None, dict[str, Any]]:
        info["why"] = why
        info["schedule_time_s"] = _r(time.perf_counter() - t0)
        return base, base_sched, info

    if settings.goal_rule == GoalRule.PAPER:
        return done("goal rule 'paper': Eq. 6-8 as written choose every pose")
    hint = None
    if base is not None:
        lat = lattice_for(problem.workcell.bench)
        hint = [(s.head, lat.index[s.base]) for s in base.supports]
    res = solve_joint(problem, robot, placement, settings, hint, js)
    info.update({"method": res.method, "status": res.status.value, "model_makespan_s": _r(res.model_makespan_s),
                 "bound_s": _r(res.bound_s), "models_solved": res.windows, "solve_time_s": _r(res.solve_time_s),
                 "build_time_s": _r(res.build_time_s), "seed": js.seed,
                 "deterministic_time": js.deterministic_time if res.bound_s is not None else js.window_deterministic_time,
                 "candidates_per_support": [min(res.candidates, default=0), max(res.candidates, default=0)]})
    if res.bound_s is not None:
        info["bound_scope"] = ("this hole order, these supports' candidates (head positions of the placement, "
                               f"up to {js.candidates} base poses each), agents in turn")
    if not res.goals:
        return done(f"the joint model found no schedule ({res.method})")
    n = problem.workcell.fixture.agents
    try:
        alt = plan_fixture(problem, settings, assignment=[m % n for m in range(len(res.goals))], placement=placement,
                           goals=[(g[0], g[1]) for g in res.goals])
        alt_sched = plan_time(problem, robot, alt, settings.head_separation)
    except CoordplanError as exc:
        return done(f"its goals could not be planned exactly: {exc.one_line()}")
    info["global_makespan_s"] = _r(alt_sched.makespan)
    if base_sched is None or alt_sched.makespan < base_sched.makespan - MIN_GAIN_S:
        info["used"] = "global"
        info["why"] = "turn by turn refused this order" if base_sched is None else "shorter than turn by turn"
        info["schedule_time_s"] = _r(time.perf_counter() - t0)
        alt_sched.problem_kind = "CP-SAT goals + LP"
        return alt, alt_sched, info
    return done("not shorter than turn by turn when planned exactly")


__all__ = ["MIN_GAIN_S", "global_schedule"]
