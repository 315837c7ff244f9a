"""Hole sequencing (issue 15): the drilling order, with the holes one support can serve together.

Pipeline: a cost matrix (:mod:`~coordplan.sequence.costs`: paper-mode distances over the feed, or
fast-mode joint move times), optional support clusters (:mod:`~coordplan.sequence.clusters`), a
tour (:mod:`~coordplan.sequence.tsp`: file order, nearest neighbour + 2-opt, or OR-Tools routing),
and a lower bound with the gap (:mod:`~coordplan.sequence.bounds`). Light: numpy and scipy at
import time; OR-Tools is imported when it is used. See docs/sequence.md.

Example::

    costs = distance_costs(approach_xyz, home_xyz, feed_mm_s=5.0)
    clusters = support_clusters(approach_xyz[:, :2], 40.0, 90.0, outline=sheet_outline, edge_margin=60.0)
    result = sequence_holes(costs, SequenceSettings(method=SequenceMethod.ORTOOLS_CLUSTERED), clusters)
    result.order, result.cost, result.bound, result.gap
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from coordplan.errors import ProblemError
from coordplan.sequence.bounds import BoundResult, gap, held_karp_bound
from coordplan.sequence.clusters import SupportClusters, support_clusters
from coordplan.sequence.costs import CostMatrix, distance_costs, joint_time_costs, tour_cost
from coordplan.sequence.settings import SequenceMethod, SequenceSettings, default_solution_limit
from coordplan.sequence.tsp import (
    TourResult,
    clusters_contiguous,
    solve_keep,
    solve_nearest_2opt,
    solve_ortools,
)
from coordplan.status import Status

__all__ = [
    "BoundResult", "CostMatrix", "SequenceMethod", "SequenceResult", "SequenceSettings", "SupportClusters",
    "TourResult", "clusters_contiguous", "default_solution_limit", "distance_costs", "gap", "held_karp_bound",
    "joint_time_costs", "sequence_holes", "support_clusters", "tour_cost",
]


@dataclass(frozen=True)
class SequenceResult:
    """The drilling order and its evidence.

    Attributes:
        order: Hole indices (0-based, into the job's hole list) in drilling order.
        cost: Robot transfer time of home -> holes in order -> home on the cost matrix [s].
        keep_cost: The same for the file order [s].
        bound: Lower bound on every order's cost [s] (the 1-tree bound; KEEP: still computed).
        gap: (cost - bound) / cost [-].
        method: The sequencer, as a sentence for reports.
        status: FEASIBLE (a heuristic order; OPTIMAL when the bound proves it).
        solutions: OR-Tools solutions found, or local-search moves applied.
        cost_kind: What the costs are (CostMatrix.kind).
        clusters: The support clusters used (ORTOOLS_CLUSTERED), else None.
        contiguous: True when every cluster's holes are consecutive in ``order`` (None: no clusters).
        tour_time: Time spent finding the order [s].
        bound_time: Time spent on the bound [s].
        total_time: Time spent in sequence_holes [s] (cost matrix and clusters not included).
        tour: The tour search's own result.
        bound_result: The bound's own result.
    """

    order: tuple[int, ...]
    cost: float
    keep_cost: float
    bound: float
    gap: float
    method: str
    status: Status
    solutions: int
    cost_kind: str
    clusters: SupportClusters | None
    contiguous: bool | None
    tour_time: float
    bound_time: float
    total_time: float
    tour: TourResult
    bound_result: BoundResult


#: Relative slack under which a tour is taken as matching the bound (proved optimal) [-]
#: (round-off of sums of up to ~1e3 float times).
OPTIMAL_RTOL = 1e-9


def sequence_holes(costs: CostMatrix, settings: SequenceSettings | None = None,
                   clusters: SupportClusters | None = None) -> SequenceResult:
    """Order the holes: tour search on ``costs``, then the 1-tree bound and the gap.

    Args:
        costs: Transfer times with home as node 0.
        settings: The sequencer's settings (default: SequenceSettings()).
        clusters: Support clusters; required for ORTOOLS_CLUSTERED, reported for the others.

    Returns:
        The order, its cost, the bound and the gap.

    Raises:
        ProblemError: ORTOOLS_CLUSTERED without clusters, or clusters of the wrong size.
        SolverError: when OR-Tools fails.
    """
    t0 = time.perf_counter()
    s = settings if settings is not None else SequenceSettings()
    if not isinstance(costs, CostMatrix):
        raise ProblemError("costs", type(costs).__name__, "must be a CostMatrix")
    n = costs.n_holes
    if clusters is not None and clusters.labels.shape != (n,):
        raise ProblemError("clusters.labels", clusters.labels.shape, f"must give one cluster per hole ({n})")
    C = costs.times
    m = s.method
    if m is SequenceMethod.KEEP:
        tour = solve_keep(C)
    elif m is SequenceMethod.NEAREST_2OPT:
        tour = solve_nearest_2opt(C)
    else:
        if m is SequenceMethod.ORTOOLS_CLUSTERED and clusters is None:
            raise ProblemError("settings.method", m.value, "needs support clusters (pass clusters=...)")
        limit = s.solution_limit if s.solution_limit is not None else default_solution_limit(n)
        labels = clusters.labels if m is SequenceMethod.ORTOOLS_CLUSTERED and clusters is not None else None
        tour = solve_ortools(C, solution_limit=limit, labels=labels, seed=s.seed, warm_start=s.warm_start,
                             cost_unit_s=s.cost_unit_s)
    b = held_karp_bound(C, s.bound_iterations, upper=tour.cost)
    g = gap(tour.cost, b.bound)
    status = Status.OPTIMAL if tour.cost <= b.bound * (1 + OPTIMAL_RTOL) else tour.status
    used = clusters if m is SequenceMethod.ORTOOLS_CLUSTERED else None
    contiguous = clusters_contiguous(tour.order, clusters.labels) if clusters is not None else None
    return SequenceResult(tour.order, tour.cost, tour_cost(C, list(range(n))), b.bound, g, tour.method, status,
                          tour.solutions, costs.kind, used, contiguous, tour.time, b.time,
                          time.perf_counter() - t0, tour, b)
