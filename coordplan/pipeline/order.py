"""The drilling order: the job's own (``order = "keep"``) or sequenced by coordplan (``optimize``).

Orchestration of :mod:`coordplan.sequence` for a problem: the robot's transfer times between the
holes' approach points in the chosen mode (paper: distance over the feed, Eq. 12, exact; fast: a
rest-to-rest TCP move fitted to the planner's own fast transfers), the support clusters (the holes
one head can serve together: the same ring candidates as the placement program, kept where a base
can reach them), the tour, and the 1-tree lower bound. The result reorders the job's holes; the
rest of the pipeline plans that order as given.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from coordplan.errors import InfeasibleError, ProblemError
from coordplan.kinematics.casadi_fk import tool_pose
from coordplan.problem import checks
from coordplan.problem.job import Order, Problem
from coordplan.sequence import (
    CostMatrix,
    SequenceMethod,
    SequenceResult,
    SequenceSettings,
    distance_costs,
    held_karp_bound,
    sequence_holes,
    support_clusters,
)
from coordplan.sequence.costs import tcp_time_costs
from coordplan.timing.settings import Mode

if TYPE_CHECKING:
    from coordplan.sequence.clusters import SupportClusters

#: Fast-mode transfer model: TCP speed and acceleration of a rest-to-rest move [mm/s, mm/s^2]
#: (assumption: least-squares fit to the planner's own fast transfers on the reference jobs,
#: 165 transfers of 20-300 mm, rms 0.065 s; docs/sequence.md).
FAST_TCP_SPEED_MM_S = 900.0
FAST_TCP_ACCEL_MM_S2 = 2700.0


@dataclass(frozen=True)
class FixtureSearchSettings:
    """Bounds of the fixture-aware order search (pipeline/fixture_order.py, docs/sequence.md).

    Attributes:
        max_holes: Jobs of up to this many holes are searched; larger ones keep the tour [-]
            (assumption: every estimate is one joint model, at most JointSettings.exact_supports
            = 40 supports; the 2-opt neighbourhood grows as n^2).
        max_estimates: Most orders estimated per plan [-] (measured on paper_sparse's shuffled
            copy: 0.7 s each, 21 s in all, its best order the 24th estimated; 0.5-0.9 s each on
            the 37- and 40-hole mrroc_50x100 and skin_cylinder).
        deterministic_time: CP-SAT's deterministic limit per estimate [CP-SAT deterministic s]
            (measured on paper_sparse's shuffled copy, 30 estimates: 0.5 finds an order
            estimated 49.8 s, 1.0 one of 44.9 s (planned: 48.0 s); 2.0 with 20 estimates, 49.4 s.
            An estimate is CP-SAT's best schedule in that limit, an upper bound of the model's.
            Stop 39 turned CP-SAT's probing and in-processing off (JointSettings): a
            deterministic second then lasts 3-4 wall s on a model far from its optimum (random_25_s2's
            table order) where it lasted ~0.5, and a near-optimal order's model proves optimal in
            0.01; so 0.15, about the old limit's wall time).
        min_gain_s: An order replaces the incumbent only when its estimate is this much shorter
            [s] (assumption: 50 times the joint model's 1 ms time unit, above its rounding).
        max_run: Longest run of consecutive holes an Or-opt move relocates [-] (as the sequencer's
            own local search, docs/sequence.md).
        start_width: Prefixes kept by the beam search that finds CP-SAT a legal start when the
            incumbent's poses break a pin rule in the new order [-] (assumption: 8; measured
            0.04 s on paper_sparse).
        min_idle_share: The search runs only when the robot waits for the fixture at least this
            share of the planned makespan [-] (assumption: where the robot sets the cycle, the
            tour already minimises it; measured robot idle: paper_sparse 36-42 %, the other
            reference jobs of the order benchmark 1.3-6.6 %).
        finalists: Orders CP-SAT solves after each local search on forward passes, those whose
            forward pass is closest to the best estimate [-] (issue 27; measured: on a 25-hole
            random job CP-SAT returned its start on all 30 orders in 1 deterministic second, on
            paper_sparse's shuffled copy it lowered 1 of 30, 50.0 -> 44.9 s, the order the search
            kept, whose forward pass equalled the incumbent's; 4 is an assumption).
        finalist_share: An order is a finalist when its forward pass is at most this share above
            the best estimate [-] (assumption: 1 %, the spread of the 25-hole job's close orders).
    """

    max_holes: int = 40
    max_estimates: int = 30
    deterministic_time: float = 0.15
    min_gain_s: float = 0.05
    max_run: int = 3
    start_width: int = 8
    min_idle_share: float = 0.1
    finalists: int = 4
    finalist_share: float = 0.01

    def __post_init__(self) -> None:
        for name, least in (("max_holes", 0), ("max_estimates", 0), ("max_run", 0), ("start_width", 1),
                            ("finalists", 0)):
            checks.positive_int(f"fixture_search.{name}", getattr(self, name), least)
        for name in ("deterministic_time", "min_gain_s", "min_idle_share", "finalist_share"):
            checks.non_negative(f"fixture_search.{name}", getattr(self, name))


@dataclass(frozen=True)
class OrderSettings:
    """How coordplan orders the holes of an ``optimize`` job.

    Attributes:
        sequence: The sequencer's own settings (method, solution limit, seed).
        clusters: Keep the holes one support can serve together (the clustered tour) [-].
        compare_table_order_holes: Up to this many holes, an ``optimize`` job is also planned in
            the hole table's order, and the shorter plan is kept: the sequencer minimises the
            robot's own tour, and where the fixture sets the cycle the table's order can be
            shorter (measured: paper_sparse 51.5 s in its table's order, 58.1 s in the tour).
            Costs one more plan [-] (assumption: 200 keeps it to small and medium jobs).
        fixture_search: The fixture-aware order search's bounds (pipeline/fixture_order.py): for
            small jobs where the robot waits for the fixture, orders near the tour are scored by
            the joint fixture model and the best one is planned too.
        min_plan_gain: Another order (the search's, the table's) is planned exactly only when its
            calibrated estimate is at least this share shorter than the best exact plan so far
            [-] (pipeline/alternatives.py; assumption: 1 %, the accuracy of the calibrated
            estimates, docs/speed.md; a negative value plans orders estimated longer too, as
            -0.02 did before issue 27's second pass).
    """

    sequence: SequenceSettings = dataclasses.field(default_factory=SequenceSettings)
    clusters: bool = True
    compare_table_order_holes: int = 200
    fixture_search: FixtureSearchSettings = dataclasses.field(default_factory=FixtureSearchSettings)
    min_plan_gain: float = 0.01

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_plan_gain) and -1.0 < self.min_plan_gain < 1.0):
            raise ProblemError("ordering.min_plan_gain", self.min_plan_gain, "must be a share between -1 and 1")


@dataclass(frozen=True)
class Ordering:
    """The order a plan drills in.

    Attributes:
        problem: The problem with its holes in that order (its job's order is ``keep``).
        order: Indices into the original hole table, in drilling order.
        result: The sequencer's result (None for a ``keep`` job).
        costs: The transfer-time matrix in the original table's indexing (home is node 0).
        file_cost: The robot's transfer time of the table's order on ``costs`` [s].
        time: Seconds spent [s].
    """

    problem: Problem
    order: tuple[int, ...]
    result: SequenceResult | None
    costs: CostMatrix
    file_cost: float
    time: float


def approach_points(problem: Problem) -> np.ndarray:
    """(n, 3) approach points of the holes [mm]: the surface plus the approach height along the normal."""
    c = problem.workcell.process.clearance
    return np.array([[h.x, h.y, problem.hole_z(h)] + c * problem.hole_normal(h) for h in problem.job.holes])


def transfer_costs(problem: Problem, mode: Mode) -> CostMatrix:
    """The robot's transfer times between the holes in ``mode`` (see the module docstring)."""
    robot = problem.workcell.robot
    home = tool_pose(robot.chain, np.array(robot.home))[0]
    pts = approach_points(problem)
    if mode == Mode.PAPER:
        holes_xy = np.array([[h.x, h.y] for h in problem.job.holes], dtype=float).reshape(-1, 2)
        return distance_costs(pts, home, problem.workcell.process.tool_feed, holes_xy)
    return tcp_time_costs(pts, home, FAST_TCP_SPEED_MM_S, FAST_TCP_ACCEL_MM_S2)


def _clusters(problem: Problem) -> SupportClusters:
    from coordplan.fixture.lattice import lattice_for
    from coordplan.fixture.placement import explain_unsupported, valid_heads
    from coordplan.fixture.settings import FixtureSettings

    wc = problem.workcell
    p = wc.process
    lat = lattice_for(wc.bench)
    xy = np.array([[h.x, h.y] for h in problem.job.holes])
    ids = [h.id for h in problem.job.holes]
    try:
        return support_clusters(xy, p.safe_d, p.max_support_d, outline=np.asarray(problem.sheet.outline, dtype=float),
                                edge_margin=p.edge_margin, valid=lambda pts: valid_heads(problem, lat, pts), ids=ids)
    except InfeasibleError as exc:  # say why, as the fixture planner would: edge, height range or reach
        name = exc.culprits[0] if exc.culprits else None
        if name not in ids:
            raise
        raise explain_unsupported(problem, lat, ids.index(name), FixtureSettings()) from None


def order_problem(problem: Problem, mode: Mode, settings: OrderSettings = OrderSettings()) -> Ordering:
    """The problem's holes in the order they will be drilled (see the module docstring)."""
    t0 = time.perf_counter()
    costs = transfer_costs(problem, mode)
    n = len(problem.job.holes)
    file_order = tuple(range(n))
    file_cost = float(costs.tour_cost(file_order))
    if problem.job.order == Order.KEEP:
        return Ordering(problem, file_order, None, costs, file_cost, time.perf_counter() - t0)
    seq = settings.sequence
    clusters = None
    if settings.clusters and seq.method in (SequenceMethod.ORTOOLS, SequenceMethod.ORTOOLS_CLUSTERED):
        clusters = _clusters(problem)
        seq = dataclasses.replace(seq, method=SequenceMethod.ORTOOLS_CLUSTERED)
    result = sequence_holes(costs, seq, clusters)
    order = tuple(int(i) for i in result.order)
    return Ordering(in_order(problem, order), order, result, costs, file_cost, time.perf_counter() - t0)


def in_order(problem: Problem, order: Sequence[int]) -> Problem:
    """``problem`` with its table's holes in ``order`` (its job's order ``keep``)."""
    job = dataclasses.replace(problem.job, holes=tuple(problem.job.holes[i] for i in order), order=Order.KEEP)
    return dataclasses.replace(problem, job=job)


def tour_bound(costs: CostMatrix, iterations: int) -> float:
    """A lower bound on every order's transfer time on ``costs`` [s] (Held-Karp 1-tree)."""
    return float(held_karp_bound(costs.times, iterations=iterations).bound)


__all__ = ["FAST_TCP_ACCEL_MM_S2", "FAST_TCP_SPEED_MM_S", "FixtureSearchSettings", "OrderSettings", "Ordering", "approach_points",
           "order_problem", "tour_bound", "transfer_costs"]
