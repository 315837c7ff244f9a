"""The whole NS16 drill path as one CasADi/IPOPT NLP over all waypoints.

Decision variables: the six joint angles at every waypoint, Q (6 x W). Constraints:

* TCP position at every waypoint equal to its target (3 rows per waypoint);
* the drill axis z: on drill waypoints ``z.u = z.v = 0`` and ``z.n <= 0`` (exact; u, v span the
  sheet's tangent plane, n its outward normal) or ``z.n <= -cos(cone)`` (cone); on transfers
  ``z.n <= -cos(transfer_cone)``;
* clearance: every check disc of the arm's bodies (the spindle included, the bit not) with its
  lowest point at least ``offset`` above the sheet's surface under it: one row per waypoint,
  the smooth minimum ``-log(sum_k exp(-beta (z_low_k - h(x_k, y_k)))) / beta >= offset`` (h is the
  surface polynomial, whose coefficients are parameters). The smooth minimum is never above the
  true minimum, so the row is conservative (by at most log(P)/beta, when P discs are equally low;
  by ~0 when one disc binds), and one row instead of P keeps IPOPT's linear algebra small;
* joint limits (paper Eq. 2) and 0 <= q1 (Eq. 3) as variable bounds;
* ``|q_w - q_prev(w)| <= eta`` for every joint (Eq. 4), linear rows.

Objective: ``w_smooth * sum |q_w - q_prev(w)|^2 + w_limits * sum ((q - mid) / half_range)^2``.

The per-waypoint constraint is one SX function (the CasADi chain), mapped over the W waypoints,
so the NLP is built once per structure (robot, W, predecessor list) and re-solved with new
targets, normals, weights and bounds as parameters.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from coordplan.kinematics.casadi_fk import MAP_THREADS, frames_symbolic
from coordplan.kinematics.clearance import lowest_points_symbolic
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import DRILL_KINDS, Waypoints
from coordplan.problem.surface import PolySurface
from coordplan.problem.workcell import Robot

if TYPE_CHECKING:
    from coordplan.kinematics.clearance import CheckPoint

#: Rows of the TCP and drill-axis part of the per-waypoint constraint.
POSE_ROWS = 6
#: Rows of the clearance part: one smooth minimum over the check discs.
CLEARANCE_ROWS = 1
#: Sharpness of the clearance's smooth minimum [1/mm] (assumption: 0.3; conservative by at most
#: log(11)/0.3 = 8 mm when all eleven discs are equally low, by under 0.01 mm when the
#: second-lowest disc is 30 mm higher than the lowest).
SOFTMIN_BETA_PER_MM = 0.3
PARAMS_PER_WAYPOINT = 12

#: The surface's shape without its coefficients (degree, centre, scale): what the built NLP
#: depends on; the coefficients are parameters.
SurfaceKey = tuple[int, tuple[float, float], float]


def surface_key(surface: PolySurface) -> SurfaceKey:
    """The part of ``surface`` a built NLP depends on."""
    return (surface.degree, surface.centre, surface.scale)


def _surface(key: SurfaceKey) -> PolySurface:
    degree, centre, scale = key
    from coordplan.problem.surface import monomials

    return PolySurface(degree, (0.0,) * len(monomials(degree)), centre, scale)


@functools.lru_cache(maxsize=16)
def waypoint_constraint(robot: Robot, skey: SurfaceKey) -> ca.Function:
    """``g(q, t, u, v, n, c) -> [p - t; z.u; z.v; z.n; z_low - h(x, y)]`` for one waypoint (SX);
    ``c``: the surface's coefficients."""
    surf = _surface(skey)
    q = ca.SX.sym("q", 6)
    t, u, v, n = (ca.SX.sym(s, 3) for s in "tuvn")
    c = ca.SX.sym("c", len(surf.coefficients))
    frames = frames_symbolic(robot.chain, q)
    p, z = frames[-1][:3, 3], frames[-1][:3, 2]
    low = lowest_points_symbolic(robot.chain, q, clearance_points(robot), frames)
    heights = ca.vertcat(*[low[2, k] - surf.symbolic(low[0, k], low[1, k], c) for k in range(low.shape[1])])
    beta = SOFTMIN_BETA_PER_MM
    clear = -ca.logsumexp(-beta * heights) / beta
    g = ca.cse(ca.vertcat(p - t, ca.dot(z, u), ca.dot(z, v), ca.dot(z, n), clear))
    return ca.Function("wp_con", [q, t, u, v, n, c], [g])


def clearance_points(robot: Robot) -> tuple[CheckPoint, ...]:
    """The check discs the NLP keeps above the sheet (both ends of every body but the bit)."""
    from coordplan.kinematics.clearance import lowest_points_function

    return lowest_points_function(robot.chain)[1]


def rows_per_waypoint(robot: Robot) -> int:
    """Constraint rows per waypoint: TCP, axis, the clearance."""
    return POSE_ROWS + CLEARANCE_ROWS


@functools.lru_cache(maxsize=16)
def waypoint_hessian(robot: Robot, skey: SurfaceKey) -> ca.Function:
    """``h(q, lam, t, u, v, n, c) -> d2(lam . g)/dq2`` (6 x 6, dense) for one waypoint (SX)."""
    q = ca.SX.sym("q", 6)
    lam = ca.SX.sym("lam", rows_per_waypoint(robot))
    t, u, v, n = (ca.SX.sym(s, 3) for s in "tuvn")
    c = ca.SX.sym("c", len(_surface(skey).coefficients))
    g = waypoint_constraint(robot, skey)(q, t, u, v, n, c)
    H, _ = ca.hessian(ca.dot(lam, g), q)
    return ca.Function("wp_hess", [q, lam, t, u, v, n, c], [ca.cse(ca.densify(H))])


def _block_diagonal(W: int, b: int) -> ca.Sparsity:
    """Sparsity of a block-diagonal (W blocks of b x b): its nonzeros in column-major order are
    exactly ``vec`` of the b x (b W) matrix of blocks side by side."""
    colind = list(range(0, b * b * W + 1, b))
    row = [b * (j // b) + r for j in range(b * W) for r in range(b)]
    return ca.Sparsity(b * W, b * W, colind, row)


def _hessian_function(robot: Robot, skey: SurfaceKey, W: int, ws: list[int], ps: list[int],
                      pair_weights: tuple[float, ...]) -> ca.Function:
    """The Lagrangian's Hessian, assembled from mapped per-waypoint SX Hessians.

    CasADi's automatic Hessian of the mapped MX graph costs ~35 us per waypoint and call; the
    mapped SX blocks cost a few, and the objective's part is a constant pattern times the weights.
    """
    rows = rows_per_waypoint(robot)
    nc = len(_surface(skey).coefficients)
    x = ca.MX.sym("x", 6 * W)
    p = ca.MX.sym("p", PARAMS_PER_WAYPOINT * W + 2 + nc)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", rows * W + 6 * len(ws))
    Q = ca.reshape(x, 6, W)
    P = ca.reshape(p[: PARAMS_PER_WAYPOINT * W], PARAMS_PER_WAYPOINT, W)
    C = p[PARAMS_PER_WAYPOINT * W + 2:]
    L = ca.reshape(lam_g[: rows * W], rows, W)
    Hm = waypoint_hessian(robot, skey).map(W, "thread", MAP_THREADS)(Q, L, P[0:3, :], P[3:6, :], P[6:9, :], P[9:12, :], C)
    H_fk = ca.MX(_block_diagonal(W, 6), ca.vec(Hm))
    # Objective: w_s * sum |q_w - q_p|^2 + w_l * sum ((q - mid)/half)^2 -> constant patterns.
    import scipy.sparse as sps

    r_idx: list[int] = []
    c_idx: list[int] = []
    vals: list[float] = []
    for w, pw, c in zip(ws, ps, pair_weights):
        for a, b_, v in ((w, w, 2.0 * c), (pw, pw, 2.0 * c), (w, pw, -2.0 * c), (pw, w, -2.0 * c)):
            for k in range(6):
                r_idx.append(6 * a + k)
                c_idx.append(6 * b_ + k)
                vals.append(v)
    A = sps.csc_matrix((vals, (r_idx, c_idx)), shape=(6 * W, 6 * W))
    A.sum_duplicates()
    lo = np.array(robot.lower_effective)
    hi = np.array(robot.upper)
    half = (hi - lo) / 2.0
    B = sps.diags(np.tile(2.0 / half**2, W)).tocsc()
    A_dm = ca.DM(ca.Sparsity(6 * W, 6 * W, A.indptr.tolist(), A.indices.tolist()), A.data)
    B_dm = ca.DM(ca.Sparsity(6 * W, 6 * W, B.indptr.tolist(), B.indices.tolist()), B.data)
    weights = p[PARAMS_PER_WAYPOINT * W:PARAMS_PER_WAYPOINT * W + 2]
    H = H_fk + lam_f * (weights[0] * A_dm + weights[1] * B_dm)
    return ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(H)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


@dataclass
class BuiltNLP:
    """A built solver and what it was built for."""

    solver: ca.Function
    W: int
    n_pairs: int
    build_time: float


def _ipopt_options(settings: PathSettings) -> dict[str, Any]:
    return {
        "print_time": False,
        "expand": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": settings.max_iter,
        "ipopt.max_wall_time": settings.max_wall_time,
        "ipopt.tol": settings.tol,
        "ipopt.constr_viol_tol": settings.constr_viol_tol,
        "ipopt.acceptable_tol": 1e-6,
        "ipopt.linear_solver": "mumps",
        "ipopt.mu_strategy": "adaptive",
        "ipopt.bound_relax_factor": 0.0,
        "ipopt.nlp_scaling_method": "gradient-based",
    }


@dataclass(frozen=True)
class PathFormulation:
    """The whole-path NLP as a formulation, apart from any solver (as rockit and pink keep them).

    Attributes:
        nlp: CasADi's problem dict: ``x`` (the 6 W joint values, waypoint after waypoint), ``p``
            (the waypoints' targets and frames, the weights, the surface's coefficients), ``f``,
            ``g`` (the pose and clearance rows of every waypoint, then the joint changes of every
            (waypoint, predecessor) pair).
        hess_lag: The Lagrangian's Hessian (upper triangle), built by hand from mapped SX blocks
            (tests/test_manipulator.py checks it against finite differences of the gradient).
        W: Number of waypoints.
        n_pairs: Number of (waypoint, predecessor) pairs.
    """

    nlp: dict[str, Any]
    hess_lag: ca.Function
    W: int
    n_pairs: int


def path_formulation(robot: Robot, skey: SurfaceKey, W: int, prev: tuple[int, ...],
                     pair_weights: tuple[float, ...] | None = None) -> PathFormulation:
    """The whole-path NLP's formulation; ``pair_weights``: the smoothness weight of each
    (waypoint, predecessor) pair in waypoint order (default 1 each)."""
    nc = len(_surface(skey).coefficients)
    Q = ca.MX.sym("Q", 6, W)
    P = ca.MX.sym("P", PARAMS_PER_WAYPOINT, W)
    weights = ca.MX.sym("weights", 2)
    C = ca.MX.sym("C", nc)
    g_map = waypoint_constraint(robot, skey).map(W, "thread", MAP_THREADS)
    G = g_map(Q, P[0:3, :], P[3:6, :], P[6:9, :], P[9:12, :], C)
    ws = [w for w in range(W) if prev[w] >= 0]
    ps = [prev[w] for w in ws]
    pw = pair_weights if pair_weights is not None else (1.0,) * len(ws)
    D = Q[:, ws] - Q[:, ps]
    lo = np.array(robot.lower_effective)
    hi = np.array(robot.upper)
    mid = ca.DM((lo + hi) / 2.0)
    half = ca.DM((hi - lo) / 2.0)
    Z = (Q - ca.repmat(mid, 1, W)) / ca.repmat(half, 1, W)
    scale = ca.repmat(ca.DM(np.sqrt(np.asarray(pw, dtype=float))).T, 6, 1)
    f = weights[0] * ca.sumsqr(D * scale) + weights[1] * ca.sumsqr(Z)
    nlp = {"x": ca.vec(Q), "p": ca.vertcat(ca.vec(P), weights, C), "f": f, "g": ca.vertcat(ca.vec(G), ca.vec(D))}
    return PathFormulation(nlp, _hessian_function(robot, skey, W, ws, ps, tuple(pw)), W, len(ws))


@functools.lru_cache(maxsize=8)
def build_nlp(robot: Robot, skey: SurfaceKey, W: int, prev: tuple[int, ...], options_key: tuple[Any, ...],
              pair_weights: tuple[float, ...] | None = None) -> BuiltNLP:
    """Build (once per structure) the whole-path NLP solver: IPOPT on :func:`path_formulation`."""
    t0 = time.perf_counter()
    settings = PathSettings(**dict(options_key)) if options_key else PathSettings()
    form = path_formulation(robot, skey, W, prev, pair_weights)
    opts = _ipopt_options(settings)
    opts["hess_lag"] = form.hess_lag
    solver = ca.nlpsol("ns16_path", "ipopt", form.nlp, opts)
    return BuiltNLP(solver, W, form.n_pairs, time.perf_counter() - t0)


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def nlp_arguments(robot: Robot, wps: Waypoints, settings: PathSettings, q0: np.ndarray, surface: PolySurface,
                  offset: float, wrist_bend: float = math.inf) -> dict[str, Any]:
    """Parameters, bounds and start of one solve; ``offset``: the clearance rows' lower bound [mm];
    ``wrist_bend``: the largest |J5| [rad] (``Floor.wrist_bend``)."""
    W = wps.count
    rows = rows_per_waypoint(robot)
    P = np.zeros((PARAMS_PER_WAYPOINT, W))
    lbg = np.zeros((rows, W))
    ubg = np.zeros((rows, W))
    lbg[POSE_ROWS:, :], ubg[POSE_ROWS:, :] = offset, np.inf
    for w in range(W):
        k = wps.kinds[w]
        n = wps.normals[w]
        u, v = _tangent_basis(n)
        P[:, w] = np.concatenate([wps.positions[w], u, v, n])
        if k in DRILL_KINDS:
            if settings.axis_cone == 0.0:
                lbg[3:5, w], ubg[3:5, w] = 0.0, 0.0
                lbg[5, w], ubg[5, w] = -np.inf, 0.0
            else:
                lbg[3:5, w], ubg[3:5, w] = -np.inf, np.inf
                lbg[5, w], ubg[5, w] = -np.inf, -np.cos(settings.axis_cone)
        else:  # transfer
            lbg[3:5, w], ubg[3:5, w] = -np.inf, np.inf
            lbg[5, w], ubg[5, w] = -np.inf, -np.cos(settings.transfer_cone)
    n_pairs = sum(1 for p in wps.prev if p >= 0)
    lbd = np.full(6 * n_pairs, -settings.eta)
    ubd = np.full(6 * n_pairs, settings.eta)
    lo, hi = np.array(robot.lower_effective) + settings.limit_margin, np.array(robot.upper) - settings.limit_margin
    lo[4], hi[4] = max(lo[4], -wrist_bend), min(hi[4], wrist_bend)
    lbx, ubx = np.tile(lo, (W, 1)), np.tile(hi, (W, 1))
    return {
        "x0": np.clip(q0, lbx, ubx).ravel(),
        "p": np.concatenate([P.T.ravel(), [settings.w_smooth, settings.w_limits], surface.coefficients]),
        "lbx": lbx.ravel(),
        "ubx": ubx.ravel(),
        "lbg": np.concatenate([lbg.T.ravel(), lbd]),
        "ubg": np.concatenate([ubg.T.ravel(), ubd]),
    }


def options_key(settings: PathSettings) -> tuple[Any, ...]:
    """The settings that change the built solver (IPOPT options), as a hashable key."""
    return tuple(sorted({
        "max_iter": settings.max_iter, "max_wall_time": settings.max_wall_time, "tol": settings.tol,
        "constr_viol_tol": settings.constr_viol_tol,
    }.items()))


def pair_weights(wps: Waypoints, settings: PathSettings) -> tuple[float, ...]:
    """The smoothness weight of every (waypoint, predecessor) pair: ``w_stroke`` along the strokes
    (the way down; the way up re-uses its configurations), 1 elsewhere."""
    from coordplan.manipulator.waypoints import Kind

    down = (Kind.STROKE, Kind.BOTTOM)
    return tuple(settings.w_stroke if wps.kinds[w] in down else 1.0 for w in range(wps.count) if wps.prev[w] >= 0)
