"""A lower bound on the tour: the Held-Karp 1-tree bound with subgradient ascent.

For node weights pi, every tour costs at least ``w_pi(1-tree) - 2 sum(pi)``, where w_pi are the
arc costs plus pi at both ends and a 1-tree is a spanning tree of the nodes other than home plus
the two cheapest edges from home (Held & Karp 1970, 1971). Any pi gives a valid bound; the ascent
raises pi where a node has more than two 1-tree edges and lowers it where it has one (subgradient
``degree - 2``), with Polyak steps ``lam * (upper - L) / |g|^2`` and lam halved after ``patience``
iterations without a better bound (Held, Wolfe & Crowder 1974). The iteration count is fixed, so
the bound is deterministic; it stops early when the 1-tree is a tour (then it is the optimum).

Directed costs are symmetrised with ``min(c_ab, c_ba)``: a directed tour costs at least the same
tour on the symmetrised costs, so the bound stays valid.

The minimum spanning tree is Prim's algorithm on the dense matrix, vectorised (O(N^2) per tree);
``scipy.sparse.csgraph.minimum_spanning_tree`` gives the same tree weight but sorts all N^2 edges
(measured 0.14 s against 0.009 s for N = 1001), and the ascent builds a tree per iteration.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np

from coordplan.errors import ProblemError

#: Initial step factor of the Polyak step [-] (Held, Wolfe & Crowder 1974).
LAMBDA_START = 2.0

#: Iterations without a better bound before the step factor is halved [-] (measured: with 10,
#: 200 iterations come within 0.04 % of the converged bound on random 100-1000-hole jobs; with 20
#: or 50 they stop 0.5-2.5 % short).
PATIENCE = 10

#: Smallest step factor; the ascent stops below it [-] (assumption: steps then change nothing).
LAMBDA_MIN = 1e-6

#: Largest job solved exactly by enumerating every order instead [-] (2! orders).
EXACT_MAX_HOLES = 2


@dataclass(frozen=True)
class BoundResult:
    """A lower bound on the time of every tour home -> all holes -> home.

    Attributes:
        bound: The bound [s].
        method: How it was computed.
        iterations: Subgradient iterations run.
        tour_found: True when the best 1-tree was itself a tour (the bound is then the optimum).
        time: Wall time spent [s].
    """

    bound: float
    method: str
    iterations: int
    tour_found: bool
    time: float


def minimum_spanning_tree_dense(W: np.ndarray) -> tuple[float, np.ndarray]:
    """Prim's algorithm on a dense symmetric matrix.

    Args:
        W: (m, m) symmetric edge weights (any sign; the diagonal is ignored).

    Returns:
        The tree's weight and each node's degree in it.
    """
    m = W.shape[0]
    deg = np.zeros(m, dtype=int)
    if m <= 1:
        return 0.0, deg
    out = np.ones(m, dtype=bool)  # not yet in the tree
    out[0] = False
    best = W[0].astype(float).copy()  # cheapest edge into the tree; inf once a node is in it
    parent = np.zeros(m, dtype=int)
    best[0] = np.inf
    total = 0.0
    upd = np.empty(m, dtype=bool)
    for _ in range(m - 1):
        j = int(best.argmin())
        total += float(best[j])
        out[j] = False
        best[j] = np.inf
        deg[j] += 1
        deg[parent[j]] += 1
        Wj = W[j]
        np.less(Wj, best, out=upd)
        upd &= out
        # (copyto with a mask, not boolean indexing: the same values, a quarter less time on
        # scale_1000's 1000-node trees, issue 27)
        np.copyto(best, Wj, where=upd)
        np.copyto(parent, j, where=upd)
    return total, deg


def one_tree(S: np.ndarray, pi: np.ndarray) -> tuple[float, np.ndarray]:
    """The minimum 1-tree under costs ``S + pi_a + pi_b``: its value ``w - 2 sum(pi)`` (a lower
    bound on every tour) and each node's degree (home: node 0, its two cheapest edges)."""
    W = S + pi[:, None] + pi[None, :]
    w_tree, deg_rest = minimum_spanning_tree_dense(W[1:, 1:])
    row = W[0, 1:]
    two = np.argsort(row, kind="stable")[:2]
    deg = np.concatenate(([2], deg_rest))
    deg[two + 1] += 1
    value = w_tree + float(row[two].sum()) - 2.0 * float(pi.sum())
    return value, deg


def _exact(C: np.ndarray) -> float:
    n = C.shape[0] - 1
    best = np.inf
    for perm in itertools.permutations(range(1, n + 1)):
        nodes = (0, *perm, 0)
        best = min(best, float(sum(C[a, b] for a, b in zip(nodes[:-1], nodes[1:]))))
    return 0.0 if n == 0 else best


def held_karp_bound(times: np.ndarray, iterations: int = 200, upper: float | None = None) -> BoundResult:
    """Held-Karp 1-tree lower bound on the tour home -> every hole -> home.

    Args:
        times: (n + 1) x (n + 1) transfer times [s], node 0 = home; may be asymmetric.
        iterations: Subgradient iterations (>= 0; 0: the plain 1-tree bound).
        upper: Cost of a known tour [s], for the Polyak step; None: the nearest-neighbour tour's.

    Returns:
        The best bound over the iterations.

    Raises:
        ProblemError: on a bad matrix or iteration count.
    """
    t0 = time.perf_counter()
    C = np.asarray(times, dtype=float)
    if C.ndim != 2 or C.shape[0] != C.shape[1] or C.shape[0] < 1 or not np.all(np.isfinite(C)):
        raise ProblemError("costs.times", getattr(C, "shape", None), "must be a finite square array")
    if not (isinstance(iterations, int) and iterations >= 0):
        raise ProblemError("settings.bound_iterations", iterations, "must be an integer >= 0")
    n = C.shape[0] - 1
    if n <= EXACT_MAX_HOLES:
        return BoundResult(_exact(C), f"exact (every order of {n} holes)", 0, True, time.perf_counter() - t0)
    S = np.minimum(C, C.T)
    if upper is None:
        from coordplan.sequence.tsp import nearest_neighbour

        t = nearest_neighbour(S)
        upper = float(S[t[:-1], t[1:]].sum())
    pi = np.zeros(n + 1)
    best, deg = one_tree(S, pi)
    tour_found = bool(np.all(deg == 2))
    lam = LAMBDA_START
    since = 0
    done = 0
    for _ in range(iterations):
        if tour_found or lam < LAMBDA_MIN:
            break
        g = (deg - 2).astype(float)
        gg = float(g @ g)
        value_gap = max(upper - best, 0.0)
        if value_gap <= 0:
            break
        pi = pi + lam * value_gap / gg * g
        value, deg = one_tree(S, pi)
        done += 1
        if np.all(deg == 2):  # the 1-tree is a tour: its value is that tour's cost, the optimum
            best = max(best, value)
            tour_found = True
            break
        if value > best + 1e-12 * max(1.0, abs(best)):
            best = value
            since = 0
        else:
            since += 1
            if since >= PATIENCE:
                lam /= 2.0
                since = 0
    method = (f"Held-Karp 1-tree, subgradient ascent ({done} iterations, Polyak steps, "
              "home as the special node; costs symmetrised by min)")
    return BoundResult(float(best), method, done, tour_found, time.perf_counter() - t0)


def gap(tour_cost: float, bound: float) -> float:
    """Relative gap ``(tour - bound) / tour`` [-]; 0 for a zero-cost tour."""
    return 0.0 if tour_cost <= 0 else max(0.0, (tour_cost - bound) / tour_cost)
