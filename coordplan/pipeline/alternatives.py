"""Plan once (issue 27): which other hole orders of an ``optimize`` job are planned exactly.

The first plan drills the sequencer's tour. Two other orders may be shorter where the fixture sets
the cycle: the hole table's own order, and the fixture-aware search's best order
(pipeline/fixture_order.py). Each exact plan costs as much as the first one, so an order is
planned only when it can still win:

* its **robot-alone bound**, every stroke of the first plan plus that order's transfers on the
  per-joint time-optimal moves between the first plan's approach configurations (speed and
  acceleration limits; the bound the plan file gives for any order), must be below the best exact
  makespan so far: an order whose robot alone needs longer cannot be shorter. (A bound for that
  order's plan where it drills each hole in the first plan's configurations and strokes; its own
  NLP may choose others, so it is a bound on this evidence, not a proof);
* its **estimate**, the joint fixture model's makespan of that order (the search's; where the
  search did not run, the table's order is estimated by the model solved by CP-SAT), scaled
  by the first plan's exact / estimated makespan ratio, must be at least
  ``OrderSettings.min_plan_gain`` (1 %) below the best exact makespan so far: an exact plan costs
  as much as the first one, and a smaller predicted gain is within the estimate's own error
  (issue 27; before, orders estimated up to 2 % *longer* were planned too: on two seeded 25-hole
  jobs that cost a second exact plan each, for -0.26 % and +0.40 %);
* what is left of the time limit covers one more plan (the first plan's stage time).

The orders are taken cheapest estimate first; the plan keeps the shortest exact plan, and
``diagnostics.order.compared`` records each order, planned (its exact makespan) or not (why, its
estimate and bound).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.pipeline.order import Ordering
from coordplan.schedule import RobotSeg

if TYPE_CHECKING:
    from coordplan.fixture import FixturePlan
    from coordplan.manipulator import PathResult
    from coordplan.pipeline.budget import Budget
    from coordplan.pipeline.fixture_order import Estimate, FixtureSearch
    from coordplan.pipeline.settings import PlanSettings
    from coordplan.problem.job import Problem
    from coordplan.problem.workcell import Robot
    from coordplan.schedule import Schedule
    from coordplan.schedule.joint_data import JointMemo
    from coordplan.sequence import CostMatrix
    from coordplan.timing import RobotTiming

#: Makespans closer than this are equal (the LP's round-off, as pipeline/assemble.py) [s].
ROUND_OFF_S = 1e-6


@dataclass(frozen=True)
class Planned:
    """One exact plan of one order: every stage's result."""

    ordering: Ordering
    path: PathResult
    timing: RobotTiming
    fixture: FixturePlan
    sched: Schedule
    joint_info: dict[str, Any] | None


@dataclass(frozen=True)
class Candidate:
    """An order that might beat the first plan.

    Attributes:
        name: How the plan file names it.
        ordering: The order.
        estimate_s: The joint model's estimate, calibrated to the first plan [s] (None: not
            estimated).
        bound_s: The robot-alone bound of that order [s].
        model_bound_s: A lower bound on the joint fixture model of that order (CP-SAT's, or the
            model's relaxed bound where that ruled CP-SAT out), calibrated like the estimate [s]
            (None: not solved): a lower bound on its plans from these supports' candidates with
            agents in turn, on the estimated robot times.
    """

    name: str
    ordering: Ordering
    estimate_s: float | None
    bound_s: float
    model_bound_s: float | None = None


def joint_bound_costs(path: PathResult, robot: Robot) -> CostMatrix:
    """Per-joint time-optimal moves between the plan's approach configurations and home, in the
    table's indexing (node 0 home, k + 1 the k-th hole of ``path``'s order)."""
    from coordplan.manipulator.waypoints import Kind
    from coordplan.sequence import joint_time_costs

    wps = path.waypoints
    q = np.array([path.q[next(w for w in range(wps.count) if wps.kinds[w] == Kind.APPROACH and wps.holes[w] == i)]
                  for i in range(len(wps.hole_ids))])
    return joint_time_costs(q, np.array(robot.home), np.array(robot.velocity), np.array(robot.acceleration))


def robot_alone_bound(first: Planned, robot: Robot, order: tuple[int, ...]) -> float:
    """Every stroke of ``first`` plus ``order``'s transfers (indices into the table's holes) on
    the per-joint time-optimal moves between ``first``'s approach configurations [s]."""
    jc = joint_bound_costs(first.path, robot)
    pos = {h: k for k, h in enumerate(first.ordering.order)}  # table index -> index in first's order
    nodes = [0, *(pos[h] + 1 for h in order), 0]
    transfers = float(sum(jc.times[a, b] for a, b in zip(nodes, nodes[1:])))
    strokes = sum(s.duration for s in first.timing.segments if s.kind == "stroke")
    return strokes + transfers


def _r(x: float) -> float:
    return round(float(x), 9)


def plan_alternatives(first: Planned, first_name: str, candidates: list[Candidate],
                      plan_stages: Callable[[Ordering], Planned], budget: Budget, plan_cost_s: float,
                      say: Callable[[str], None], min_gain: float = 0.01) -> tuple[Planned, list[dict[str, Any]]]:
    """Plan exactly those ``candidates`` that can still win (module docstring).

    Args:
        min_gain: An order with an estimate is planned only when it is at least this share below
            the best exact makespan [-] (OrderSettings.min_plan_gain).
        first: The first order's plan.
        first_name: How the plan file names its order.
        candidates: The other orders, with estimates and bounds.
        plan_stages: Plans one order exactly (raises InfeasibleError when it cannot).
        budget: The plan's time budget.
        plan_cost_s: Expected wall time of one exact plan [s].
        say: Progress.

    Returns:
        The shortest plan, and the ``compared`` rows (the first order first).
    """
    best = first
    rows: list[dict[str, Any]] = [{"order": first_name, "makespan_s": _r(first.sched.makespan),
                                   "planned": True}]
    for c in sorted(candidates, key=lambda c: (c.estimate_s if c.estimate_s is not None else c.bound_s, c.name)):
        row: dict[str, Any] = {"order": c.name, "planned": False, "bound_s": _r(c.bound_s),
                               "estimate_s": None if c.estimate_s is None else _r(c.estimate_s)}
        rows.append(row)
        incumbent = best.sched.makespan
        if c.bound_s >= incumbent - ROUND_OFF_S:
            row["why"] = (f"cannot be shorter: the robot alone needs {c.bound_s:.2f} s in this order (on the first "
                          f"plan's approach configurations and strokes), the best plan {incumbent:.2f} s")
            continue
        if c.model_bound_s is not None and c.model_bound_s >= incumbent - ROUND_OFF_S:
            row["model_bound_s"] = _r(c.model_bound_s)
            row["why"] = (f"cannot be shorter: the joint fixture model of this order needs at least "
                          f"{c.model_bound_s:.2f} s (its lower bound), the best plan {incumbent:.2f} s")
            continue
        if c.estimate_s is not None and c.estimate_s > incumbent * (1 - min_gain):
            row["why"] = (f"estimated {c.estimate_s:.2f} s, not {min_gain:.0%} shorter than the best plan's "
                          f"{incumbent:.2f} s")
            continue
        if not budget.allows(plan_cost_s):
            row["why"] = "the time limit: what is left does not cover one more plan"
            budget.skip(f"exact plan of {c.name}")
            continue
        say("the table's order, for comparison" if c.ordering.result is None else "the fixture-aware order, for comparison")
        t0 = time.perf_counter()
        try:
            alt = plan_stages(c.ordering)
        except InfeasibleError as exc:
            row.update(planned=True, refused=exc.one_line())
            continue
        finally:
            budget.charge("exact plans of other orders", time.perf_counter() - t0)
        row.update(planned=True, makespan_s=_r(alt.sched.makespan))
        if alt.sched.makespan < best.sched.makespan - ROUND_OFF_S:
            best = alt
    return best, rows


def fixture_search(problem: Problem, settings: PlanSettings, first: Planned, budget: Budget, plan_cost_s: float,
                   say: Callable[[str], None], times: dict[str, float], memo: JointMemo
                   ) -> tuple[dict[str, Any] | None, Ordering | None, FixtureSearch | None]:
    """The fixture-aware order search from the planned tour (pipeline/fixture_order.py), within
    what the budget leaves after one more exact plan: its diagnostics block (None when the job is
    outside its scope), the order it found as an Ordering to plan (None: nothing better than the
    tour) and the search itself (its estimates; None when it did not run)."""
    from coordplan.pipeline.fixture_order import plan_goals, search_order, start_from_plan
    from coordplan.pipeline.order import in_order
    from coordplan.sequence import OPTIMAL_RTOL, clusters_contiguous, gap
    from coordplan.status import Status

    ordering, sched = first.ordering, first.sched
    fs = settings.ordering.fixture_search
    n_holes = len(problem.job.holes)
    if n_holes > fs.max_holes or settings.schedule != "global" or settings.assignment != "round-robin":
        return None, None, None
    if sched.robot_idle < fs.min_idle_share * sched.makespan:
        return {"skipped": (f"the robot waits {sched.robot_idle:.2f} s of the {sched.makespan:.2f} s makespan, under "
                            f"{fs.min_idle_share:.0%}: the robot's tour sets the cycle")}, None, None
    if not budget.allows(plan_cost_s):
        budget.skip("the fixture-aware order search")
        return {"skipped": "the time limit: what is left does not cover the search and one more plan"}, None, None
    say("fixture-aware order search")
    t0 = time.perf_counter()
    segs = [RobotSeg(s.kind, s.hole, s.duration) for s in first.timing.segments]
    hint = plan_goals(ordering.problem, first.fixture)
    found = search_order(problem, ordering.order, segs, ordering.costs, settings.fixture, fs, hint=hint,
                         deadline=budget.deadline() - plan_cost_s, threads=settings.threads,
                         start=start_from_plan(ordering.order, first.joint_info, problem.workcell.fixture.agents,
                                               hint), memo=memo)
    times["fixture_order_s"] = time.perf_counter() - t0
    budget.charge("fixture-aware order search", times["fixture_order_s"])
    if found.stopped == "time limit":
        budget.skip(f"the order search's estimates after the {found.scored}th")
    info = found.summary([h.id for h in problem.job.holes], fs)
    best = found.best.order
    if best == ordering.order:
        return info, None, found
    res = ordering.result
    assert res is not None
    cost = float(ordering.costs.tour_cost(best))
    method = f"{res.method}; then the fixture-aware order search ({found.scored} orders scored by the joint fixture model)"
    status = Status.OPTIMAL if cost <= res.bound * (1 + OPTIMAL_RTOL) else Status.FEASIBLE
    result = dataclasses.replace(res, order=best, cost=cost, gap=gap(cost, res.bound), method=method, status=status,
                                 contiguous=(clusters_contiguous(best, res.clusters.labels) if res.clusters is not None
                                             else res.contiguous))
    return info, Ordering(in_order(problem, best), best, result, ordering.costs, ordering.file_cost, ordering.time), found


def estimate_table(problem: Problem, settings: PlanSettings, first: Planned, candidates: list[Candidate],
                   memo: JointMemo) -> None:
    """Where the order search did not estimate the hole table's order: its estimate by the joint
    model solved by CP-SAT (pipeline/fixture_order.py; or the model's relaxed bound alone where
    that rules it out), calibrated by the first order's on the
    first plan's own supports, set on its candidate in ``candidates`` (when its bound lets it win
    at all; about two CP-SAT seconds against one more exact plan). Not the forward pass alone: the
    table's supports hold other holes than the tour's, so the start is a beam search's, and on
    a 4-hole random job that start put the table's order at 31.0 s where its plan is 18.6 s."""
    from coordplan.pipeline.fixture_order import estimate, plan_goals, robot_times, start_from_plan
    from coordplan.schedule.joint import JointSettings

    table = tuple(range(len(problem.job.holes)))
    k = next((k for k, c in enumerate(candidates) if c.ordering.order == table and c.estimate_s is None), None)
    if k is None or candidates[k].bound_s >= first.sched.makespan - ROUND_OFF_S:
        return
    ordering = first.ordering
    segs = [RobotSeg(s.kind, s.hole, s.duration) for s in first.timing.segments]
    fs, js = settings.ordering.fixture_search, JointSettings()
    stroke, arcs = robot_times(ordering.order, segs, ordering.costs)
    # (estimate() answers a refused placement or model with an estimate that has no makespan.)
    # The first order's from its own global schedule where it has one (no CP-SAT), and the
    # table's only where the model's relaxed bound leaves it a chance (issue 27).
    goals = plan_goals(ordering.problem, first.fixture)
    e0 = (start_from_plan(ordering.order, first.joint_info, problem.workcell.fixture.agents, goals)
          or estimate(problem, ordering.order, stroke, arcs, settings.fixture, fs, js, goals, memo))
    et = estimate(problem, table, stroke, arcs, settings.fixture, fs, js, e0.goals, memo, above=e0.makespan_s)
    if e0.makespan_s:
        ratio = first.sched.makespan / e0.makespan_s
        candidates[k] = dataclasses.replace(
            candidates[k], estimate_s=None if et.makespan_s is None else et.makespan_s * ratio,
            model_bound_s=None if et.bound_s is None else et.bound_s * ratio)


def other_orders(problem: Problem, settings: PlanSettings, first: Planned, first_name: str, budget: Budget,
                 say: Callable[[str], None], times: dict[str, float], plan_stages: Callable[[Ordering], Planned],
                 memo: JointMemo, plan_cost_s: float | None = None
                 ) -> tuple[Planned, list[dict[str, Any]] | None, dict[str, Any] | None]:
    """For an ``optimize`` job: the fixture-aware search, then the exact plans of the orders that
    can still win (module docstring). ``memo``: the joint model's per-candidate data of the plans
    made so far (schedule/joint_data.py), which the search's and the table's estimates reuse.
    ``plan_cost_s``: the first plan's wall time [s] (None: the sum of its stage times, which
    overstates it where stages ran side by side).

    Returns:
        The plan kept, the ``compared`` rows (None when no other order was considered) and the
        ``fixture_search`` block (None when the job is outside its scope).
    """
    from coordplan.pipeline.budget import FINISH_SHARE
    from coordplan.pipeline.order import order_problem
    from coordplan.problem.job import Order

    ordering = first.ordering
    if problem.job.order != Order.OPTIMIZE or ordering.result is None:
        return first, None, None
    plan_cost = plan_cost_s if plan_cost_s is not None else sum(v for k, v in times.items() if k != "order_s")
    budget.reserve_s = FINISH_SHARE * plan_cost
    robot = problem.workcell.robot
    search_info, searched, found = fixture_search(problem, settings, first, budget, plan_cost, say, times, memo)
    ratio = 1.0
    if found is not None and found.start.makespan_s:
        ratio = first.sched.makespan / found.start.makespan_s

    def found_estimate(order: tuple[int, ...]) -> Estimate | None:
        if found is None:
            return None
        return found.best if found.best.order == order else found.table if found.table is not None and \
            found.table.order == order else None

    def calibrated(order: tuple[int, ...]) -> float | None:
        e = found_estimate(order)
        return None if e is None or e.makespan_s is None else e.makespan_s * ratio

    def calibrated_bound(order: tuple[int, ...]) -> float | None:
        e = found_estimate(order)
        return None if e is None or e.bound_s is None else e.bound_s * ratio

    candidates: list[Candidate] = []
    if searched is not None:
        candidates.append(Candidate("the fixture-aware order", searched, calibrated(searched.order),
                                    robot_alone_bound(first, robot, searched.order), calibrated_bound(searched.order)))
    n_holes = len(problem.job.holes)
    table = tuple(range(n_holes))
    if n_holes <= settings.ordering.compare_table_order_holes and table != ordering.order and (
            searched is None or searched.order != table):
        # "optimize" is never worse than the table's own order where that order can win.
        keep = order_problem(dataclasses.replace(problem, job=dataclasses.replace(problem.job, order=Order.KEEP)),
                             settings.mode, settings.ordering)
        candidates.append(Candidate("the hole table's order", keep, calibrated(table),
                                    robot_alone_bound(first, robot, table), calibrated_bound(table)))
    if search_info is not None and found is not None:
        search_info["calibration"] = {"first_plan_makespan_s": _r(first.sched.makespan),
                                      "first_plan_estimate_s": None if found.start.makespan_s is None
                                      else _r(found.start.makespan_s), "ratio": _r(ratio)}
    if not candidates:
        return first, None, search_info
    if (found is None or found.table is None) and budget.allows(plan_cost):  # (no plan fits: no estimate needed)
        estimate_table(problem, settings, first, candidates, memo)
    best, rows = plan_alternatives(first, first_name, candidates, plan_stages, budget, plan_cost, say,
                                   settings.ordering.min_plan_gain)
    if search_info is not None and searched is not None:
        search_info["kept"] = best.ordering.order == searched.order
    for row in rows:
        row["kept"] = row["order"] == (first_name if best is first else
                                       next(c.name for c in candidates if c.ordering is best.ordering))
    return best, rows, search_info


__all__ = ["Candidate", "Planned", "fixture_search", "joint_bound_costs", "other_orders",
           "estimate_table", "plan_alternatives", "robot_alone_bound"]
