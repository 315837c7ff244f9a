"""The order's evidence in plan.json and the robot-alone lower bound on the makespan (issue 27,
item 6: the problem-wide bound beside the order's own).

``order_block`` reads the chosen order, its timing and its path only, so a large plan computes it
in a worker beside the sampling of its trajectory (pipeline/assemble.py: its 1-tree bound is
~1.5 s at 1000 holes)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from coordplan.manipulator.waypoints import Kind
from coordplan.pipeline.digits import rounded as _r
from coordplan.pipeline.order import Ordering, tour_bound
from coordplan.problem.job import Order
from coordplan.sequence import joint_time_costs

if TYPE_CHECKING:
    from coordplan.manipulator.result import PathResult
    from coordplan.pipeline.settings import PlanSettings
    from coordplan.problem.workcell import Robot
    from coordplan.timing import RobotTiming


def order_block(ordering: Ordering, timing: RobotTiming, path: PathResult, settings: PlanSettings,
                 robot: Robot, asked: Order = Order.KEEP) -> dict[str, Any]:
    """The order's evidence and a lower bound on the makespan: the robot alone, every stroke plus a
    bound on any order's transfers. Paper mode: the 1-tree bound on the exact transfer times
    (distance over the feed). Fast mode: the 1-tree bound on the per-joint time-optimal moves
    between the plan's own approach configurations and home (no joint moves faster than its speed
    and acceleration limits allow), valid for any order of the holes in those configurations."""
    strokes = sum(s.duration for s in timing.segments if s.kind == "stroke")
    res = ordering.result
    iters = settings.ordering.sequence.bound_iterations
    cost = res.cost if res is not None else ordering.file_cost
    exact = ordering.costs.kind == "distance"
    if exact:
        bound = res.bound if res is not None else tour_bound(ordering.costs, iters)
        how = "the 1-tree bound of the exact transfer times (paper mode: distance over the tool feed)"
    else:
        wps = path.waypoints
        q = np.array([path.q[next(w for w in range(wps.count) if wps.kinds[w] == Kind.APPROACH and wps.holes[w] == i)]
                      for i in range(len(wps.hole_ids))])
        jc = joint_time_costs(q, np.array(robot.home), np.array(robot.velocity), np.array(robot.acceleration))
        bound = tour_bound(jc, iters)
        how = ("the 1-tree bound of per-joint time-optimal moves between the plan's approach configurations and "
               "home (speed and acceleration limits)")
    block: dict[str, Any] = {
        "order": "keep" if res is None and asked != Order.OPTIMIZE else "optimize",
        "method": ("the hole table's order" + (" (planned shorter than the sequenced tour)" if asked == Order.OPTIMIZE
                                               else "")) if res is None else res.method,
        "cost_kind": ordering.costs.kind, "costs": ordering.costs.description,
        "tour_s": _r(cost), "file_order_tour_s": _r(ordering.file_cost), "transfer_bound_s": _r(bound),
        "sequencer_bound_s": _r(res.bound) if res is not None else None,
        "sequencer_gap": _r(res.gap) if res is not None else None,
        "strokes_s": _r(strokes), "robot_alone_bound_s": _r(strokes + bound),
        "bound_method": f"robot alone: every stroke plus {how}",
        "drilled_order": [ordering.problem.job.holes[k].id for k in range(len(ordering.order))],
        "sequencing_time_s": ordering.time,
    }
    if res is not None and res.clusters is not None:
        block["clusters"] = int(len(set(res.clusters.labels)))
        block["clusters_contiguous"] = bool(res.contiguous)
    return block


def order_name(ordering: Ordering) -> str:
    """How ``ordering`` was found, as the plan's diagnostics and refusals name it."""
    return "the hole table's order" if ordering.result is None else ordering.result.method


__all__ = ["order_block", "order_name"]
