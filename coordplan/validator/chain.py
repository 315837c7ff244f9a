"""The validator's own kinematics of the arm, from the DH table, base and tool written in the plan
file: a Pinocchio model (tool positions and drill axes) and every frame in numpy (the collision
bodies, the strokes' samples); the stroke check holds the two to each other at every stroke's
ends and middle. It shares no code with the planner's chain (coordplan/kinematics)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from coordplan.planfile.model import RobotInfo


def _rz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _after_joint(d: float, a: float, alpha: float) -> pin.SE3:
    ca, sa = math.cos(alpha), math.sin(alpha)
    return pin.SE3(np.array([[1.0, 0, 0], [0, ca, -sa], [0, sa, ca]]), np.array([a, 0.0, d]))


def model_from_plan(robot: RobotInfo) -> tuple[pin.Model, int]:
    """A Pinocchio model of the DH chain in the file, with the tool frame; (model, tool frame id)."""
    base = np.array(robot.base_in_world, dtype=float)
    tool = np.array(robot.tool, dtype=float)
    dh = robot.dh
    model = pin.Model()
    parent = 0
    placement = pin.SE3(base[:3, :3], base[:3, 3]) * pin.SE3(_rz(dh[0].theta_offset_rad), np.zeros(3))
    jid = 0
    for k, row in enumerate(dh):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{k + 1}")
        after = _after_joint(row.d_mm, row.a_mm, row.alpha_rad)
        if k + 1 < len(dh):
            placement = after * pin.SE3(_rz(dh[k + 1].theta_offset_rad), np.zeros(3))
        parent = jid
    fid = model.addFrame(pin.Frame("tool", jid, 0, after * pin.SE3(tool[:3, :3], tool[:3, 3]), pin.FrameType.OP_FRAME))
    return model, fid


def tool_positions(model: pin.Model, fid: int, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (N, 3) [mm] and drill axes (N, 3) of the plan's model at joint rows Q (N, 6) (Pinocchio)."""
    data = model.createData()
    P = np.zeros((len(Q), 3))
    Z = np.zeros((len(Q), 3))
    for i, q in enumerate(Q):
        pin.framesForwardKinematics(model, data, q)
        M = data.oMf[fid]
        P[i] = M.translation
        Z[i] = M.rotation[:, 2]
    return P, Z


#: The tool frame's number in the plan's bodies (after the six DH frames).
TOOL_FRAME = 7


def tool_frames(robot: RobotInfo, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (N, 3) [mm] and drill axes (N, 3) at joint rows Q (N, 6), from
    :func:`dh_frames` (numpy, every row at once; :func:`tool_positions` is Pinocchio's answer,
    one row at a time)."""
    F = dh_frames(robot, np.asarray(Q, dtype=float).reshape(-1, 6))
    return F[TOOL_FRAME, 3].T.copy(), F[TOOL_FRAME, 2].T.copy()


def dh_frames(robot: RobotInfo, Q: np.ndarray) -> np.ndarray:
    """(8, 4, 3, n): for the base frame, the six DH frames and the tool frame, the three axes and
    the origin (each a (3, n) block, contiguous over the samples) for samples Q (n, 6)."""
    n = len(Q)
    base = np.asarray(robot.base_in_world)
    tool = np.asarray(robot.tool)
    F = np.empty((8, 4, 3, n))
    for j in range(4):
        F[0, j] = base[:3, j][:, None]
    for k, row in enumerate(robot.dh):
        th = Q[:, k] + row.theta_offset_rad
        d, a, al = row.d_mm, row.a_mm, row.alpha_rad
        ct, st, ca_, sa = np.cos(th), np.sin(th), math.cos(al), math.sin(al)
        # A = Rz(th) Tz(d) Tx(a) Rx(al), columns: x = (ct, st, 0), y = (-st ca, ct ca, sa),
        # z = (st sa, -ct sa, ca), origin (a ct, a st, d); T_{k+1} = T_k A, column by column.
        X, Y, Z, P = F[k]
        F[k + 1, 0] = X * ct + Y * st
        F[k + 1, 1] = (Y * ct - X * st) * ca_ + Z * sa
        F[k + 1, 2] = (X * st - Y * ct) * sa + Z * ca_
        F[k + 1, 3] = P + X * (a * ct) + Y * (a * st) + Z * d
    X, Y, Z, P = F[6]
    for j in range(4):
        F[7, j] = X * tool[0, j] + Y * tool[1, j] + Z * tool[2, j] + (P if j == 3 else 0.0)
    return F
