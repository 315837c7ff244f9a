"""The arm's frames from the plan file alone: its DH chain, base pose and tool (numpy).

The page computes the same chain in JavaScript (viewer.js, ``fk``) to pose the bodies at every
frame; this one places the TCP path's checks and the tests' comparison. Standard DH (the plan's
convention, docs/plan_format.md): A_k = Rz(q_k + theta_offset) Tz(d) Tx(a) Rx(alpha).
"""

from __future__ import annotations

import numpy as np

from coordplan.planfile.model import RobotInfo

#: Frames posed: 0 the base, 1..6 after each joint, 7 the tool (the bodies' ``frame`` numbers).
FRAMES = 8


def dh_matrix(theta: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    """(n, 4, 4) standard DH transforms for joint angles ``theta`` (n,) [rad], d and a [mm]."""
    n = len(theta)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = float(np.cos(alpha)), float(np.sin(alpha))
    A = np.zeros((n, 4, 4))
    A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, a * ct
    A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, a * st
    A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, d
    A[:, 3, 3] = 1.0
    return A


def frames(robot: RobotInfo, q: np.ndarray) -> np.ndarray:
    """(n, 8, 4, 4) world poses [mm] of the base, the six DH frames and the tool for joint
    angles ``q`` (n, 6) [rad]."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = len(q)
    out = np.empty((n, FRAMES, 4, 4))
    T = np.broadcast_to(np.asarray(robot.base_in_world, dtype=float), (n, 4, 4)).copy()
    out[:, 0] = T
    for k, row in enumerate(robot.dh):
        T = T @ dh_matrix(q[:, k] + row.theta_offset_rad, row.d_mm, row.a_mm, row.alpha_rad)
        out[:, k + 1] = T
    out[:, 7] = T @ np.asarray(robot.tool, dtype=float)
    return out


def tcp(robot: RobotInfo, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The TCP's position (n, 3) [mm] and drill axis (the tool's z axis, (n, 3) unit) in the world."""
    F = frames(robot, q)[:, 7]
    return F[:, :3, 3], F[:, :3, 2]
