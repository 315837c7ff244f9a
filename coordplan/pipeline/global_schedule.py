"""Orchestration of the fixture schedule's alternatives to turn by turn: the global schedule (solve
the joint model, re-plan its goals exactly, keep the shorter of that plan and the turn-by-turn one;
schedule/joint.py, docs/fixture.md) and the assignment MILP's re-plan (schedule/assignment.py)."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING, Any

from coordplan.errors import CoordplanError
from coordplan.fixture import FixturePlan, FixtureSettings, lattice_for, plan_fixture
from coordplan.fixture.settings import GoalRule
from coordplan.problem.job import Problem
from coordplan.schedule.assignment import AssignmentResult, choose_assignment
from coordplan.schedule.joint import JointSettings, solve_joint
from coordplan.schedule.joint_data import JointMemo
from coordplan.schedule.timeplan import RobotSeg, Schedule, plan_time

if TYPE_CHECKING:
    from coordplan.fixture.placement import PlacementResult

#: The global plan replaces the turn-by-turn one only when shorter by more than this [s].
MIN_GAIN_S = 1e-6


def _r(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), 9)


def global_schedule(problem: Problem, robot: list[RobotSeg], settings: FixtureSettings, placement: PlacementResult,
                    base: FixturePlan | None, base_sched: Schedule | None, js: JointSettings = JointSettings(),
                    memo: JointMemo | None = None) -> tuple[FixturePlan | None, Schedule | None, dict[str, Any]]:
    """``placement``'s supports scheduled by the joint model; the shorter of that plan and the
    turn-by-turn one (``base``, ``base_sched``; None when turn by turn refused) wins. ``memo``: the
    joint model's per-candidate data, shared by every model of the same job and fixture settings
    (the plan's other orders and its order search: schedule/joint_data.py).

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
    if base_sched is not None and base_sched.robot_idle <= MIN_GAIN_S:
        # The robot never waits: the makespan is its own motion in this order, which no fixture
        # schedule can shorten; that is the bound too (paper mode's slow travel, close holes).
        info["bound_s"] = _r(base_sched.makespan)
        info["bound_method"] = "the robot's own motion"
        info["bound_scope"] = "this hole order and robot path: the robot never waits, so no schedule is shorter"
        return done("turn by turn never makes the robot wait")
    hint = None
    if base is not None:
        lat = lattice_for(problem.workcell.bench)
        hint = [(s.head, lat.index[s.base]) for s in base.supports]
    n = problem.workcell.fixture.agents
    M = len(placement.supports)
    # With more than two agents, fewer of them in turn can be shorter (each agent in turn takes
    # every n-th support); the unused ones stay off the bench. Tried for the one-model sizes.
    counts = [n] + (list(range(n - 1, 1, -1)) if M <= js.exact_supports else [])
    tried: list[dict[str, Any]] = []
    best: tuple[FixturePlan, Schedule, int] | None = None
    bounds: list[float | None] = []
    first = None
    for k in counts:
        res = solve_joint(problem, robot, placement, settings, hint if k == n else None, js, agents=k, memo=memo)
        first = first or res
        bounds.append(res.bound_s)
        row: dict[str, Any] = {"agents_in_turn": k, "status": res.status.value, "model_makespan_s": _r(res.model_makespan_s),
                               "bound_s": _r(res.bound_s), "solve_time_s": _r(res.solve_time_s)}
        tried.append(row)
        if not res.goals:
            row["why"] = f"no schedule ({res.method})"
            continue
        # The answer, then (when its exact plan lies above the model's bound by more than
        # tie_gap_s: the model is a relaxation) the model's ties, each planned exactly.
        exact: list[float | None] = []
        queue = [res.goals]
        while queue:
            goals = queue.pop(0)
            try:
                alt = plan_fixture(problem, settings, assignment=[m % k for m in range(len(goals))],
                                   placement=placement, goals=[(g[0], g[1]) for g in goals])
                alt_sched = plan_time(problem, robot, alt, settings.head_separation)
            except CoordplanError as exc:
                exact.append(None)
                if goals is res.goals:
                    row["why"] = f"its goals could not be planned exactly: {exc.one_line()}"
                continue
            exact.append(_r(alt_sched.makespan))
            if best is None or alt_sched.makespan < best[1].makespan - MIN_GAIN_S:
                best = (alt, alt_sched, k)
            if (goals is res.goals and res.find_ties is not None and res.bound_s is not None
                    and alt_sched.makespan > res.bound_s + js.tie_gap_s):
                queue = res.find_ties(alt_sched.makespan)
        planned = [v for v in exact if v is not None]
        if planned:
            row["exact_makespan_s"] = min(planned)
        if len(exact) > 1:
            row["ties_exact_makespans_s"] = exact
    assert first is not None
    info.update({"method": first.method, "status": first.status.value, "model_makespan_s": _r(first.model_makespan_s),
                 "models_solved": first.windows, "solve_time_s": _r(first.solve_time_s),
                 "build_time_s": _r(first.build_time_s), "seed": js.seed,
                 "deterministic_time": js.deterministic_time if first.bound_s is not None else js.window_deterministic_time,
                 "candidates_per_support": [min(first.candidates, default=0), max(first.candidates, default=0)],
                 "tried": tried})
    # A bound over every count tried is the smallest of theirs (valid only when each has one).
    bound = None if any(v is None for v in bounds) else min(v for v in bounds if v is not None)
    info["bound_s"] = _r(bound)
    if bound is not None:
        who = f"any {counts[-1]}-{n} of the {n} agents in turn" if len(counts) > 1 else "agents in turn"
        info["bound_method"] = "the global fixture model's CP-SAT bound"
        info["bound_scope"] = ("this hole order, these supports' candidates (head positions of the placement, "
                               f"up to {js.candidates} base poses each), {who}")
    if best is None:
        return done("the joint model's goals did not plan: " + "; ".join(r.get("why", "") for r in tried))
    alt, alt_sched, k = best
    info["global_makespan_s"] = _r(alt_sched.makespan)
    info["agents_in_turn"] = k
    if base_sched is None or alt_sched.makespan < base_sched.makespan - MIN_GAIN_S:
        info["used"] = "global"
        info["why"] = "turn by turn refused this order" if base_sched is None else "shorter than turn by turn"
        info["schedule_time_s"] = _r(time.perf_counter() - t0)
        return alt, dataclasses.replace(alt_sched, problem_kind="CP-SAT goals + LP"), info
    return done("not shorter than turn by turn when planned exactly")


def plan_with_assignment(problem: Problem, robot: list[RobotSeg], settings: FixtureSettings,
                         head_separation: float | None = None) -> tuple[FixturePlan, Schedule, AssignmentResult]:
    """Turn-by-turn plan and LP, the MILP's assignment re-planned exactly; the shorter one wins."""
    base = plan_fixture(problem, settings)
    base_sched = plan_time(problem, robot, base, head_separation)
    choice = choose_assignment(problem, robot, base)
    rr = dataclasses.replace(choice, used="round-robin")
    if choice.used != "milp" or choice.assignment == [s.agent for s in base.supports]:
        return base, dataclasses.replace(base_sched, problem_kind=f"MILP ({choice.milp_status}; same assignment) + LP"), rr
    try:
        alt = plan_fixture(problem, settings, assignment=choice.assignment, placement=base.placement_result)
        alt_sched = plan_time(problem, robot, alt, head_separation)
    except CoordplanError:
        return base, dataclasses.replace(
            base_sched, problem_kind=f"MILP ({choice.milp_status}; its assignment could not be planned) + LP"), rr
    if alt_sched.makespan < base_sched.makespan - MIN_GAIN_S:
        return alt, dataclasses.replace(alt_sched, problem_kind=f"MILP ({choice.milp_status}) + LP"), choice
    return base, dataclasses.replace(
        base_sched, problem_kind=f"MILP ({choice.milp_status}; not shorter when planned exactly) + LP"), rr


__all__ = ["MIN_GAIN_S", "global_schedule", "plan_with_assignment"]
