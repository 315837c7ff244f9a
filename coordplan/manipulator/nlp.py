"""The whole NS16 drill path as one CasADi/IPOPT NLP over all waypoints.

Decision variables: the six joint angles at every waypoint, Q (6 x W). Constraints:

* TCP position at every waypoint equal to its target (3 rows per waypoint);
* the drill axis z: on drill waypoints ``z.u = z.v = 0`` and ``z.n <= 0`` (exact; u, v span the
  sheet's tangent plane, n its outward normal) or ``z.n <= -cos(cone)`` (cone); on transfers
  ``z.n <= -cos(transfer_cone)``;
* joint limits (paper Eq. 2) and 0 <= q1 (Eq. 3) as variable bounds;
* ``|q_w - q_prev(w)| <= eta`` for every joint (Eq. 4), linear rows.

Objective: ``w_smooth * sum |q_w - q_prev(w)|^2 + w_limits * sum ((q - mid) / half_range)^2``.

The per-waypoint constraint is one SX function (the CasADi chain), mapped over the W waypoints,
so the NLP is built once per structure (robot, W, predecessor list) and re-solved with new
targets, normals, weights and bounds as parameters.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coordplan.kinematics.casadi_fk import fk_function
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import DRILL_KINDS, Waypoints
from coordplan.problem.workcell import Robot

ROWS_PER_WAYPOINT = 6
PARAMS_PER_WAYPOINT = 12


@functools.lru_cache(maxsize=16)
def waypoint_constraint(robot: Robot) -> ca.Function:
    """``g(q, t, u, v, n) -> [p - t; z.u; z.v; z.n]`` for one waypoint (SX)."""
    q = ca.SX.sym("q", 6)
    t, u, v, n = (ca.SX.sym(s, 3) for s in "tuvn")
    p, R = fk_function(robot)(q)
    z = R[:, 2]
    g = ca.vertcat(p - t, ca.dot(z, u), ca.dot(z, v), ca.dot(z, n))
    return ca.Function("wp_con", [q, t, u, v, n], [g])


@functools.lru_cache(maxsize=16)
def waypoint_hessian(robot: Robot) -> ca.Function:
    """``h(q, lam, t, u, v, n) -> d2(lam . g)/dq2`` (6 x 6, dense) for one waypoint (SX)."""
    q = ca.SX.sym("q", 6)
    lam = ca.SX.sym("lam", ROWS_PER_WAYPOINT)
    t, u, v, n = (ca.SX.sym(s, 3) for s in "tuvn")
    g = waypoint_constraint(robot)(q, t, u, v, n)
    H, _ = ca.hessian(ca.dot(lam, g), q)
    return ca.Function("wp_hess", [q, lam, t, u, v, n], [ca.densify(H)])


def _block_diagonal(W: int, b: int) -> ca.Sparsity:
    """Sparsity of a block-diagonal (W blocks of b x b): its nonzeros in column-major order are
    exactly ``vec`` of the b x (b W) matrix of blocks side by side."""
    colind = list(range(0, b * b * W + 1, b))
    row = [b * (j // b) + r for j in range(b * W) for r in range(b)]
    return ca.Sparsity(b * W, b * W, colind, row)


def _hessian_function(robot: Robot, W: int, ws: list[int], ps: list[int]) -> ca.Function:
    """The Lagrangian's Hessian, assembled from mapped per-waypoint SX Hessians.

    CasADi's automatic Hessian of the mapped MX graph costs ~35 us per waypoint and call; the
    mapped SX blocks cost a few, and the objective's part is a constant pattern times the weights.
    """
    x = ca.MX.sym("x", 6 * W)
    p = ca.MX.sym("p", PARAMS_PER_WAYPOINT * W + 2)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", ROWS_PER_WAYPOINT * W + 6 * len(ws))
    Q = ca.reshape(x, 6, W)
    P = ca.reshape(p[: PARAMS_PER_WAYPOINT * W], PARAMS_PER_WAYPOINT, W)
    L = ca.reshape(lam_g[: ROWS_PER_WAYPOINT * W], ROWS_PER_WAYPOINT, W)
    Hm = waypoint_hessian(robot).map(W)(Q, L, P[0:3, :], P[3:6, :], P[6:9, :], P[9:12, :])
    H_fk = ca.MX(_block_diagonal(W, 6), ca.vec(Hm))
    # Objective: w_s * sum |q_w - q_p|^2 + w_l * sum ((q - mid)/half)^2 -> constant patterns.
    import scipy.sparse as sps

    rows, cols, vals = [], [], []
    for w, pw in zip(ws, ps):
        for a, b_, v in ((w, w, 2.0), (pw, pw, 2.0), (w, pw, -2.0), (pw, w, -2.0)):
            for k in range(6):
                rows.append(6 * a + k)
                cols.append(6 * b_ + k)
                vals.append(v)
    A = sps.csc_matrix((vals, (rows, cols)), shape=(6 * W, 6 * W))
    A.sum_duplicates()
    lo = np.array(robot.lower_effective)
    hi = np.array(robot.upper)
    half = (hi - lo) / 2.0
    B = sps.diags(np.tile(2.0 / half**2, W)).tocsc()
    A_dm = ca.DM(ca.Sparsity(6 * W, 6 * W, A.indptr.tolist(), A.indices.tolist()), A.data)
    B_dm = ca.DM(ca.Sparsity(6 * W, 6 * W, B.indptr.tolist(), B.indices.tolist()), B.data)
    weights = p[PARAMS_PER_WAYPOINT * W:]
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


def _ipopt_options(settings: PathSettings) -> dict:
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


@functools.lru_cache(maxsize=8)
def build_nlp(robot: Robot, W: int, prev: tuple[int, ...], options_key: tuple) -> BuiltNLP:
    """Build (once per structure) the whole-path NLP solver."""
    t0 = time.perf_counter()
    settings = PathSettings(**dict(options_key)) if options_key else PathSettings()
    Q = ca.MX.sym("Q", 6, W)
    P = ca.MX.sym("P", PARAMS_PER_WAYPOINT, W)
    weights = ca.MX.sym("weights", 2)
    g_map = waypoint_constraint(robot).map(W)
    G = g_map(Q, P[0:3, :], P[3:6, :], P[6:9, :], P[9:12, :])
    ws = [w for w in range(W) if prev[w] >= 0]
    ps = [prev[w] for w in ws]
    D = Q[:, ws] - Q[:, ps]
    lo = np.array(robot.lower_effective)
    hi = np.array(robot.upper)
    mid = ca.DM((lo + hi) / 2.0)
    half = ca.DM((hi - lo) / 2.0)
    Z = (Q - ca.repmat(mid, 1, W)) / ca.repmat(half, 1, W)
    f = weights[0] * ca.sumsqr(D) + weights[1] * ca.sumsqr(Z)
    nlp = {"x": ca.vec(Q), "p": ca.vertcat(ca.vec(P), weights), "f": f, "g": ca.vertcat(ca.vec(G), ca.vec(D))}
    opts = _ipopt_options(settings)
    opts["hess_lag"] = _hessian_function(robot, W, ws, ps)
    solver = ca.nlpsol("ns16_path", "ipopt", nlp, opts)
    return BuiltNLP(solver, W, len(ws), time.perf_counter() - t0)


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def nlp_arguments(robot: Robot, wps: Waypoints, settings: PathSettings, q0: np.ndarray) -> dict:
    """Parameters, bounds and start of one solve."""
    W = wps.count
    P = np.zeros((PARAMS_PER_WAYPOINT, W))
    lbg = np.zeros((ROWS_PER_WAYPOINT, W))
    ubg = np.zeros((ROWS_PER_WAYPOINT, W))
    for w in range(W):
        n = wps.normals[w]
        u, v = _tangent_basis(n)
        P[:, w] = np.concatenate([wps.positions[w], u, v, n])
        k = wps.kinds[w]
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
    lbx = np.tile(np.array(robot.lower_effective), (W, 1))
    ubx = np.tile(np.array(robot.upper), (W, 1))
    return {
        "x0": np.clip(q0, lbx, ubx).ravel(),
        "p": np.concatenate([P.T.ravel(), [settings.w_smooth, settings.w_limits]]),
        "lbx": lbx.ravel(),
        "ubx": ubx.ravel(),
        "lbg": np.concatenate([lbg.T.ravel(), lbd]),
        "ubg": np.concatenate([ubg.T.ravel(), ubd]),
    }


def options_key(settings: PathSettings) -> tuple:
    """The settings that change the built solver (IPOPT options), as a hashable key."""
    return tuple(sorted({
        "max_iter": settings.max_iter, "max_wall_time": settings.max_wall_time, "tol": settings.tol,
        "constr_viol_tol": settings.constr_viol_tol,
    }.items()))
