"""One waypoint's pose as a small IPOPT problem: the TCP target, the drill-axis rule and every body
clear of the sheet, nearest a reference configuration.

The damped-least-squares IK (:mod:`coordplan.manipulator.ik`) is the fast warm-started step along
the path; this solver is the robust one, for cold starts (the path's first waypoint, probing a
hole on its own) and where the warm step fails. It uses the whole-path NLP's own per-waypoint
constraint function, plus an exact penalty: the clearance rows hold up to a slack ``s >= 0``
that costs ``SLACK_WEIGHT`` per mm, so an infeasible point still returns the best clearance it
can reach (``s`` is how far it falls short) instead of failing.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from coordplan.kinematics.dh import beyond_reach
from coordplan.manipulator.ik import Floor, IKTarget
from coordplan.manipulator.nlp import (
    POSE_ROWS,
    SurfaceKey,
    _tangent_basis,
    rows_per_waypoint,
    surface_key,
    waypoint_constraint,
)
from coordplan.problem.surface import monomials
from coordplan.problem.workcell import Robot

#: Cost of one mm of clearance slack against one rad^2 of distance from the reference [1/mm].
SLACK_WEIGHT = 1e3
#: A pose counts as clear when its slack is below this [mm].
SLACK_TOL_MM = 1e-6
#: TCP and axis residuals a solved pose may keep [mm, -].
POSE_TOL = 1e-6


@dataclass(frozen=True)
class PoseResult:
    """Outcome of one pose solve.

    Attributes:
        q: Joint angles [rad].
        slack: How far the clearance falls short [mm] (0: clear).
        solved: The TCP and axis rows hold (to POSE_TOL) and IPOPT succeeded.
    """

    q: np.ndarray
    slack: float
    solved: bool

    @property
    def clear(self) -> bool:
        """Solved with every body clear."""
        return self.solved and self.slack <= SLACK_TOL_MM


@functools.lru_cache(maxsize=8)
def pose_solver(robot: Robot, skey: SurfaceKey) -> ca.Function:
    """The pose NLP (built once per robot and surface shape)."""
    rows = rows_per_waypoint(robot)
    nc = len(monomials(skey[0]))
    q = ca.SX.sym("q", 6)
    s = ca.SX.sym("s")
    t, u, v, n = (ca.SX.sym(k, 3) for k in "tuvn")
    c = ca.SX.sym("c", nc)
    q_ref = ca.SX.sym("q_ref", 6)
    g = waypoint_constraint(robot, skey)(q, t, u, v, n, c)
    g = ca.vertcat(g[:POSE_ROWS], g[POSE_ROWS:rows] + s)
    f = SLACK_WEIGHT * s + ca.sumsqr(q - q_ref)
    nlp = {"x": ca.vertcat(q, s), "p": ca.vertcat(t, u, v, n, c, q_ref), "f": f, "g": g}
    opts: dict[str, Any] = {"print_time": False, "expand": True, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": 200,
            "ipopt.tol": 1e-9, "ipopt.constr_viol_tol": 1e-9, "ipopt.mu_strategy": "adaptive"}
    return ca.nlpsol("ns16_pose", "ipopt", nlp, opts)


class PoseSolver:
    """Solve single poses for one robot and floor (re-using one built IPOPT problem)."""

    def __init__(self, robot: Robot, floor: Floor, limit_margin: float = 0.0) -> None:
        self.robot = robot
        self.floor = floor
        self.skey = surface_key(floor.surface)
        self.solver = pose_solver(robot, self.skey)
        self.rows = rows_per_waypoint(robot)
        self.lower, self.upper = floor.joint_bounds(robot, limit_margin)
        # Random starts need one turn of a wrapping joint only (the rest repeats it).
        self.start_lower = self.lower.copy()
        self.start_upper = self.upper.copy()
        for k in robot.wrapping_joints:
            self.start_lower[k], self.start_upper[k] = max(self.lower[k], -np.pi), min(self.upper[k], np.pi)

    def solve(self, target: IKTarget, q0: np.ndarray, q_ref: np.ndarray | None = None) -> PoseResult:
        """The pose for ``target`` nearest ``q_ref`` (default ``q0``), started at ``q0``; unsolved at
        ``q0``, without a solve, for a point beyond the arm's reach (no pose exists)."""
        q0 = np.clip(np.asarray(q0, dtype=float), self.lower, self.upper)
        if beyond_reach(self.robot.chain, target.position) > 0.0:
            return PoseResult(q0, float("inf"), False)
        q_ref = q0 if q_ref is None else np.asarray(q_ref, dtype=float)
        lbg = np.zeros(self.rows)
        ubg = np.zeros(self.rows)
        lbg[POSE_ROWS:], ubg[POSE_ROWS:] = self.floor.offset, np.inf
        if target.axis is None:
            n = np.array([0.0, 0.0, 1.0])
            lbg[3:6], ubg[3:6] = -np.inf, np.inf
        else:
            n = -np.asarray(target.axis, dtype=float)
            if target.cone == 0.0:
                lbg[5], ubg[5] = -np.inf, 0.0
            else:
                lbg[3:5], ubg[3:5] = -np.inf, np.inf
                lbg[5], ubg[5] = -np.inf, -np.cos(target.cone)
        u, v = _tangent_basis(n)
        p = np.concatenate([target.position, u, v, n, self.floor.surface.coefficients, q_ref])
        sol = self.solver(x0=np.r_[q0, 0.0], p=p, lbx=np.r_[self.lower, 0.0], ubx=np.r_[self.upper, np.inf],
                          lbg=lbg, ubg=ubg)
        x = np.asarray(sol["x"]).ravel()
        g = np.asarray(sol["g"]).ravel()
        viol = np.maximum(np.maximum(lbg[:POSE_ROWS] - g[:POSE_ROWS], g[:POSE_ROWS] - ubg[:POSE_ROWS]), 0.0)
        ok = bool(self.solver.stats().get("success", False)) and float(viol.max()) <= POSE_TOL
        return PoseResult(x[:6], float(x[6]), ok)

    def search(self, target: IKTarget, starts: int, seed: int, q_ref: np.ndarray | None = None,
               stop_after: int | None = None) -> tuple[list[PoseResult], PoseResult | None]:
        """Clear poses from ``starts`` seeded random starts within the limits (nearest ``q_ref``,
        else nearest each start), stopping once ``stop_after`` are found, and the solved pose with
        the least clearance slack among all of them (None when the TCP and axis rows never held);
        neither for a point beyond the arm's reach, which :meth:`solve` answers without IPOPT."""
        rng = np.random.default_rng(seed)
        out: list[PoseResult] = []
        best: PoseResult | None = None
        for _ in range(starts):
            q0 = rng.uniform(self.start_lower, self.start_upper)
            r = self.solve(target, q0, q_ref)
            if r.solved and (best is None or r.slack < best.slack):
                best = r
            if r.clear:
                out.append(r)
                if stop_after is not None and len(out) >= stop_after:
                    break
        return out, best

    def multistart(self, target: IKTarget, starts: int, seed: int, q_ref: np.ndarray | None = None,
                   stop_after: int | None = None) -> list[PoseResult]:
        """The clear poses of :meth:`search`."""
        return self.search(target, starts, seed, q_ref, stop_after)[0]

    def best_effort(self, target: IKTarget, starts: int, seed: int) -> PoseResult | None:
        """The solved pose with the least clearance slack over ``starts`` random starts, stopping at
        the first clear one (None when the TCP and axis rows never hold)."""
        return self.search(target, starts, seed, stop_after=1)[1]


__all__ = ["PoseResult", "PoseSolver", "pose_solver"]
