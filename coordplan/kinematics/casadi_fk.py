"""The NS16 chain as CasADi SX functions, built once per robot and reused."""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from coordplan.kinematics.dh import dh_matrix_symbolic
from coordplan.problem.workcell import Robot


@functools.lru_cache(maxsize=16)
def fk_function(robot: Robot) -> ca.Function:
    """``fk(q) -> (p, R)``: tool position [mm] and rotation in the world frame.

    The drill axis is ``R[:, 2]`` (the tool frame's z axis). Built once per robot (cached).
    """
    q = ca.SX.sym("q", 6)
    T = ca.SX(robot.base_in_world)
    for k, row in enumerate(robot.dh):
        T = ca.mtimes(T, dh_matrix_symbolic(q[k] + row.theta_offset, row.d, row.a, row.alpha))
    T = ca.mtimes(T, ca.SX(robot.tool_in_flange))
    p = T[:3, 3]
    R = T[:3, :3]
    return ca.Function("ns16_fk", [q], [p, R], ["q"], ["p", "R"])


@functools.lru_cache(maxsize=16)
def tcp_velocity_function(robot: Robot) -> ca.Function:
    """``v(q, qd) -> Jp(q) qd``: TCP velocity in the world frame [mm/s] (SX, built once)."""
    q = ca.SX.sym("q", 6)
    qd = ca.SX.sym("qd", 6)
    p, _ = fk_function(robot)(q)
    return ca.Function("ns16_tcp_vel", [q, qd], [ca.jtimes(p, q, qd)], ["q", "qd"], ["v"])


@functools.lru_cache(maxsize=16)
def fk_jacobian_function(robot: Robot) -> ca.Function:
    """``jac(q) -> (Jp, Jw)``: position Jacobian [mm/rad] and angular (world-frame) Jacobian."""
    q = ca.SX.sym("q", 6)
    p, R = fk_function(robot)(q)
    Jp = ca.jacobian(p, q)
    # Angular velocity in the world frame: [w]x = dR/dt R^T; column k from dR/dq_k R^T.
    cols = []
    for k in range(6):
        dR = ca.jacobian(ca.vec(R), q[k])
        dR = ca.reshape(dR, 3, 3)
        W = ca.mtimes(dR, R.T)
        cols.append(ca.vertcat(W[2, 1], W[0, 2], W[1, 0]))
    Jw = ca.horzcat(*cols)
    return ca.Function("ns16_jac", [q], [Jp, Jw], ["q"], ["Jp", "Jw"])


def tool_pose(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Numeric tool position [mm] and rotation for one configuration [rad]."""
    p, R = fk_function(robot)(np.asarray(q, dtype=float))
    return np.asarray(p).ravel(), np.asarray(R)
