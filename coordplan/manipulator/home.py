"""The joint-space moves between the home pose and the drill path's ends (the lift points).

Each home move is planned as a small NLP of its own (CasADi/IPOPT, built once per robot and
surface shape and re-solved with the two end configurations as parameters): ``HOME_MOVE_POINTS``
free configurations between the fixed ends, every one with its arm and spindle bodies at least the
floor's offset above the sheet (the same smooth-minimum clearance row as the whole-path NLP), the
arm's bodies apart from each other by the self clearance (enclosing spheres of every pair that
does not touch by design, one smooth-minimum row) and below the base's underside (the ceiling
row), no joint moving more than eta between neighbours, and the sum of squared joint steps
minimised (the shortest smooth path in joint space). It starts from a path that is clear by construction
where it can be: J1 turns first with the arm in its home shape (a turn about the vertical J1 axis
moves no body up or down), then the other joints go to the lift point's configuration.

The move back home is the same, walked backwards. Both are checked again, sample by sample, once
they are timed (``coordplan.timing``) and by the validator.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.kinematics.casadi_fk import MAP_THREADS, evaluate, frames_symbolic
from coordplan.kinematics.clearance import ceiling, highest_points_symbolic, self_gaps_symbolic, upper_points
from coordplan.manipulator.ik import Floor, WaypointIK
from coordplan.manipulator.nlp import (
    POSE_ROWS,
    SOFTMIN_BETA_PER_MM,
    SurfaceKey,
    _block_diagonal,
    _surface,
    surface_key,
    waypoint_constraint,
)
from coordplan.manipulator.sampling import ClearTest, plan_joint_move
from coordplan.manipulator.settings import PathSettings
from coordplan.problem.surface import monomials
from coordplan.problem.workcell import Robot

#: Free configurations of every home move [-]: 5 deg steps over a full J1 turn need 72; 80 leave
#: a little room for the path to bend round the sheet (one built NLP serves every home move).
HOME_MOVE_POINTS = 80
#: When no start gives a clear move with HOME_MOVE_POINTS configurations, the NLP is solved again
#: with this many times as many (a long J1 turn followed by a long arm move can need nearly all
#: of the first's eta budget, leaving IPOPT no room to bend the path) [-].
HOME_MOVE_RETRY_FACTOR = 2
#: A home move counts as clear when no configuration is more than this below the floor [mm].
HOME_CLEARANCE_TOL_MM = 1e-6
#: ``JointMove.status`` of a move that is the straight joint line (clear there: no NLP solved).
STRAIGHT_LINE_STATUS = "straight joint line clear"
#: ``JointMove.status`` of a move that is OMPL's path itself (the NLP did not settle from it).
SAMPLED_STATUS = "OMPL RRTConnect path (clear)"


@dataclass(frozen=True)
class JointMove:
    """A home move.

    Attributes:
        q: (n, 6) configurations from its start to its end, both included [rad].
        name: ``in`` (home to the first lift point) or ``out`` (the last lift point to home).
        iterations: IPOPT iterations its NLP took.
        status: IPOPT's return status.
    """

    q: np.ndarray
    name: str
    iterations: int = 0
    status: str = ""

    @property
    def start(self) -> np.ndarray:
        """First configuration [rad]."""
        return self.q[0]

    @property
    def end(self) -> np.ndarray:
        """Last configuration [rad]."""
        return self.q[-1]


#: Rows per free configuration: the sheet, the arm's own bodies, the ceiling, the bit.
HOME_ROWS = 4
#: Smoothing of the bit's rim height, sqrt(1 - u_z^2 + eps) [-] (lowers the rim by < r 1e-3).
RIM_SMOOTHING = 1e-6


@functools.lru_cache(maxsize=8)
def home_row_function(robot: Robot, skey: SurfaceKey) -> ca.Function:
    """``rows(q, c) -> [sheet clearance; self clearance; room below the ceiling; bit height]`` [mm]
    for one configuration (smooth minima, each never above the true minimum; the bit: the lowest
    point of its tip face's rim above the surface under the tip; over a crowned skin a home move
    can otherwise sweep the tip through the crown)."""
    q = ca.SX.sym("q", 6)
    c = ca.SX.sym("c", len(monomials(skey[0])))
    zero = ca.SX.zeros(3)
    chain = robot.chain
    frames = frames_symbolic(chain, q)
    sheet = waypoint_constraint(robot, skey)(q, zero, zero, zero, zero, c)[POSE_ROWS]
    beta = SOFTMIN_BETA_PER_MM
    gaps = self_gaps_symbolic(chain, q, frames)
    own = -ca.logsumexp(-beta * gaps) / beta if gaps.numel() else ca.SX(1e6)
    room = ceiling(chain) - highest_points_symbolic(chain, q, upper_points(chain), frames)
    top = -ca.logsumexp(-beta * room) / beta if room.numel() and np.isfinite(ceiling(chain)) else ca.SX(1e6)
    T = frames[-1]
    tip, u = T[:3, 3], T[:3, 2]
    rim = robot.tool.bit_radius * ca.sqrt(1.0 - u[2] ** 2 + RIM_SMOOTHING)
    bit = tip[2] - rim - _surface(skey).symbolic(tip[0], tip[1], c)
    return ca.Function("home_rows", [q, c], [ca.cse(ca.vertcat(sheet, own, top, bit))])


@functools.lru_cache(maxsize=8)
def home_row_hessian(robot: Robot, skey: SurfaceKey) -> ca.Function:
    """``h(q, lam, c) -> d2(lam_0 * sheet row)/dq2`` (6 x 6, dense) for one configuration (SX).

    The self and ceiling rows' second derivatives are left out: they cost 30 times the rest to
    evaluate, and they count only where those rows bind (then IPOPT's step is a Gauss-Newton one
    for them; measured: the same iterations on the reference problems).
    """
    q = ca.SX.sym("q", 6)
    lam = ca.SX.sym("lam", HOME_ROWS)
    c = ca.SX.sym("c", len(monomials(skey[0])))
    H, _ = ca.hessian(lam[0] * home_row_function(robot, skey)(q, c)[0], q)
    return ca.Function("home_rows_hess", [q, lam, c], [ca.cse(ca.densify(H))])


def _home_hessian(robot: Robot, skey: SurfaceKey, nc: int, K: int) -> ca.Function:
    """The Lagrangian's Hessian of the home-move NLP: mapped per-configuration SX blocks plus the
    objective's constant block-tridiagonal pattern (sum of squared steps, both ends fixed)."""
    import scipy.sparse as sps

    x = ca.MX.sym("x", 6 * K)
    p = ca.MX.sym("p", 12 + nc)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", HOME_ROWS * K + 6 * (K + 1))
    X = ca.reshape(x, 6, K)
    L = ca.reshape(lam_g[: HOME_ROWS * K], HOME_ROWS, K)
    Hm = home_row_hessian(robot, skey).map(K, "thread", MAP_THREADS)(X, L, p[12:])
    H_rows = ca.MX(_block_diagonal(K, 6), ca.vec(Hm))
    main = sps.diags([np.full(6 * K, 4.0), np.full(6 * K - 6, -2.0), np.full(6 * K - 6, -2.0)], [0, 6, -6]).tocsc()
    A = ca.DM(ca.Sparsity(6 * K, 6 * K, main.indptr.tolist(), main.indices.tolist()), main.data)
    H = H_rows + lam_f * A
    return ca.Function("home_hess_l", [x, p, lam_f, lam_g], [ca.triu(H)], ["x", "p", "lam_f", "lam_g"],
                       ["triu_hess_gamma_x_x"])


@functools.lru_cache(maxsize=8)
def home_move_solver(robot: Robot, skey: SurfaceKey, eta: float, K: int = HOME_MOVE_POINTS) -> ca.Function:
    """The home-move NLP: x = the K free configurations (6 x K), p = [q_start; q_end; surface
    coefficients]; g = HOME_ROWS rows per configuration and eta rows (6 (K + 1))."""
    nc = len(monomials(skey[0]))
    X = ca.MX.sym("X", 6, K)
    qa, qb = ca.MX.sym("qa", 6), ca.MX.sym("qb", 6)
    c = ca.MX.sym("c", nc)
    rows = home_row_function(robot, skey).map(K, "thread", MAP_THREADS)(X, c)  # one SX function, mapped on threads
    Q = ca.horzcat(qa, X, qb)
    D = Q[:, 1:] - Q[:, :-1]
    nlp: dict[str, Any] = {"x": ca.vec(X), "p": ca.vertcat(qa, qb, c), "f": ca.sumsqr(D),
                           "g": ca.vertcat(ca.vec(rows), ca.vec(D))}
    opts: dict[str, Any] = {"print_time": False, "expand": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": 500,
            "ipopt.tol": 1e-8, "ipopt.constr_viol_tol": 1e-8, "ipopt.mu_strategy": "adaptive",
            "ipopt.bound_relax_factor": 0.0, "hess_lag": _home_hessian(robot, skey, nc, K)}
    return ca.nlpsol("ns16_home_move", "ipopt", nlp, opts)


#: The orders the seeds move the joints in (0-based joint groups, one group after the other): J1
#: first with the arm in its home shape (a turn about the vertical J1 axis moves no body up or
#: down), then the rest; when IPOPT finds no clear move from that start, the arm first (J2, J3),
#: then the wrist; then the wrist first, then the arm [-].
SEED_ORDERS: tuple[tuple[tuple[int, ...], ...], ...] = (
    ((0,), (1, 2, 3, 4, 5)),
    ((0,), (1, 2), (3, 4, 5)),
    ((0,), (3, 4, 5), (1, 2)),
)


def _seed(home: np.ndarray, q_path: np.ndarray, order: tuple[tuple[int, ...], ...] = SEED_ORDERS[0],
          K: int = HOME_MOVE_POINTS) -> np.ndarray:
    """K configurations from just after ``home`` to just before ``q_path``, the joint groups of
    ``order`` moving one after the other (each group along a straight line in joint space)."""
    corners = [home.copy()]
    for group in order:
        c = corners[-1].copy()
        c[list(group)] = q_path[list(group)]
        corners.append(c)
    legs = [float(np.max(np.abs(b - a))) for a, b in zip(corners[:-1], corners[1:])]
    total = sum(legs) if sum(legs) > 0 else 1.0
    ends = np.cumsum([0.0] + legs)
    out = []
    for k in range(1, K + 1):
        s = k / (K + 1) * total
        i = min(int(np.searchsorted(ends, s, side="right")) - 1, len(legs) - 1)
        while i > 0 and legs[i] == 0.0:
            i -= 1
        f = (s - ends[i]) / legs[i] if legs[i] > 0 else 1.0
        out.append(corners[i] + (corners[i + 1] - corners[i]) * min(max(f, 0.0), 1.0))
    return np.array(out)


def _sampled_seed(robot: Robot, floor: Floor, home: np.ndarray, q_path: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  settings: PathSettings, self_clearance: float, bit_clearance: float) -> np.ndarray | None:
    """The free configurations (HOME_MOVE_POINTS, or its retry multiple when the path is longer)
    of OMPL's clear path from ``home`` to ``q_path``, evenly along it; None when OMPL finds none."""
    rows = home_row_function(robot, surface_key(floor.surface))
    test = ClearTest(robot, floor, rows, lo, hi, self_clearance, bit_clearance, settings.clearance_margin,
                     (home, q_path))
    P = plan_joint_move(test, home, q_path, settings.home_step_fraction * settings.eta)
    if P is None:
        return None
    length = float(np.abs(np.diff(P, axis=0)).max(axis=1).sum())
    K = next((K for K in (HOME_MOVE_POINTS, HOME_MOVE_RETRY_FACTOR * HOME_MOVE_POINTS)
              if length <= (K + 1) * settings.eta), None)
    if K is None:
        return None
    seg = np.abs(np.diff(P, axis=0)).max(axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    u = np.linspace(0.0, s[-1], K + 2)[1:-1]
    return np.column_stack([np.interp(u, s, P[:, j]) for j in range(6)])


def plan_home_move(robot: Robot, floor: Floor, home: np.ndarray, q_path: np.ndarray, settings: PathSettings,
                   name: str, towards: str, self_clearance: float, bit_clearance: float) -> JointMove:
    """The move from ``home`` to ``q_path`` (``name`` ``in``) or back (``out``, walked backwards).

    Raises:
        InfeasibleError: when no clear move is found, naming ``towards`` (e.g. ``hole H1``) and the
            body that stays too low.
    """
    lo, hi = floor.joint_bounds(robot, settings.limit_margin)
    need = float(np.max(np.abs(q_path - home)))  # the straight line in joint space
    if need > (HOME_MOVE_POINTS + 1) * settings.eta:
        raise InfeasibleError(f"home move to {towards}: needs {math.degrees(need):.0f} deg of joint travel, more than "
                              f"{HOME_MOVE_POINTS + 1} steps of eta", culprits=[towards], constraint="eta")
    margin = settings.clearance_margin
    ik = WaypointIK(robot, floor)
    why = ""
    # The self row is a bound (enclosing spheres, never above coal's distance): where it is already
    # below the self clearance at an end of the move, the move may come no closer than that end
    # does; the validator's exact (coal) self pass then has the last word on the timed samples.
    ends = np.asarray(home_row_function(robot, surface_key(floor.surface))(np.column_stack([home, q_path]),
                                                                          floor.surface.coefficients))
    own_floor = min(self_clearance, float(ends[1].min()) - margin)
    rows_f = home_row_function(robot, surface_key(floor.surface)).map(HOME_MOVE_POINTS)

    def shortfalls(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float, float, float]:
        """The move through the free configurations ``X`` (K x 6): its configurations, each one's
        worst clearance deficit [mm], the least self, ceiling and bit margins [mm] (negative: short)
        and its largest joint step [rad]."""
        Q = np.vstack([home, X, q_path])
        d = np.array([ik.deficits(q).max() for q in Q])
        f = rows_f if len(X) == HOME_MOVE_POINTS else home_row_function(robot, surface_key(floor.surface)).map(len(X))
        rows = evaluate(f, X.T, floor.surface.coefficients)[0]
        return (Q, d, float(rows[1].min()) - own_floor, float(rows[2].min()) - self_clearance,
                float(rows[3].min()) - bit_clearance, float(np.abs(np.diff(Q, axis=0)).max()))

    def clear(d: np.ndarray, own: float, top: float, bit: float, steps: float) -> bool:
        return not (d.max() > HOME_CLEARANCE_TOL_MM or own < -HOME_CLEARANCE_TOL_MM or top < -HOME_CLEARANCE_TOL_MM
                    or bit < -HOME_CLEARANCE_TOL_MM or steps > settings.eta * (1 + 1e-6))

    # The NLP's objective (the sum of squared joint steps, both ends fixed) is least on the straight
    # joint line in equal steps; where every configuration there is within the bounds and clear, that
    # line is the NLP's solution and no solve is needed (measured: where it is clear IPOPT returns it
    # to 1e-4 rad; paper_close_even and paper_sparse, both moves).
    line = home + np.outer(np.arange(1, HOME_MOVE_POINTS + 1) / (HOME_MOVE_POINTS + 1), q_path - home)
    if ((line >= lo).all() and (line <= hi).all()):
        Q, d, own, top, bit, steps = shortfalls(line)
        if clear(d, own, top, bit, steps):
            return JointMove(Q[::-1].copy() if name == "out" else Q, name, 0, STRAIGHT_LINE_STATUS)
    attempts: list[tuple[int, tuple[tuple[int, ...], ...] | None]] = [
        (K, order) for K in (HOME_MOVE_POINTS, HOME_MOVE_RETRY_FACTOR * HOME_MOVE_POINTS) for order in SEED_ORDERS]
    # After the first start: OMPL's RRTConnect (coordplan.manipulator.sampling) finds a clear way
    # round where the hand-made starts lie in the wrong homotopy class (under the sheet).
    attempts.insert(1, (0, None))
    for K, order in attempts:
        if order is None:
            sampled = _sampled_seed(robot, floor, home, q_path, lo, hi, settings, self_clearance, bit_clearance)
            if sampled is None:
                continue
            x0 = np.clip(sampled, lo, hi)  # the bounds held the ends (home's J1 is at its limit, past the margin)
            K = len(x0)
        else:
            x0 = _seed(home, q_path, order, K)
        solver = home_move_solver(robot, surface_key(floor.surface), settings.eta, K)
        lb_rows = np.tile([floor.offset, own_floor + margin, self_clearance + margin, bit_clearance + margin], K)
        sol = solver(x0=np.clip(x0, lo, hi).ravel(), p=np.concatenate([home, q_path, floor.surface.coefficients]),
                     lbx=np.tile(lo, K), ubx=np.tile(hi, K),
                     lbg=np.concatenate([lb_rows, np.full(6 * (K + 1), -settings.eta)]),
                     ubg=np.concatenate([np.full(HOME_ROWS * K, np.inf), np.full(6 * (K + 1), settings.eta)]))
        stats = solver.stats()
        Q, d, own, top, bit, steps = shortfalls(np.asarray(sol["x"]).reshape(K, 6))
        if clear(d, own, top, bit, steps):
            break
        if order is None:  # the NLP did not settle from the sampled path: the path itself, when it passes
            Q, d, own, top, bit, steps = shortfalls(x0)
            if clear(d, own, top, bit, steps):
                stats = {"iter_count": 0, "return_status": SAMPLED_STATUS}
                break
        if not why:  # the first (default) start's reason is the one reported
            k = int(np.argmax(d))
            body = ik.points[int(np.argmax(ik.deficits(Q[k])))].body.replace("_", " ")
            why = (f"the {body} stays {float(d[k]):.1f} mm short of the clearance" if d.max() > HOME_CLEARANCE_TOL_MM
                   else f"two of the arm's bodies come {own + own_floor:.1f} mm apart"
                   if own < -HOME_CLEARANCE_TOL_MM
                   else f"the arm rises to {-top:.1f} mm past the base's underside" if top < -HOME_CLEARANCE_TOL_MM
                   else f"the drill bit comes {bit + bit_clearance:.1f} mm from the sheet"
                   if bit < -HOME_CLEARANCE_TOL_MM
                   else f"a joint steps {math.degrees(steps):.1f} deg, more than eta")
            why += f"; IPOPT {stats.get('return_status', '?')}"
    else:
        raise InfeasibleError(f"home move to {towards}: no collision-free joint-space move found from any of "
                              f"{len(attempts)} starts ({why})", culprits=[towards], constraint="clearance")
    if name == "out":
        Q = Q[::-1].copy()
    return JointMove(Q, name, int(stats.get("iter_count", 0)), str(stats.get("return_status", "")))


__all__ = ["HOME_MOVE_POINTS", "JointMove", "home_move_solver", "plan_home_move"]
