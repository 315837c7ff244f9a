"""The arm's compliance at a hole: how far the TCP gives under the thrust's reaction.

Joint stiffness model (links rigid): the Cartesian compliance at the TCP is
C_x = J K_q^-1 J^T (J the 6x6 Jacobian of the tool frame at the hole's configuration, linear rows
first, in the world frame at the TCP: Pinocchio's LOCAL_WORLD_ALIGNED; K_q the diagonal of joint
stiffnesses). A wrench w = (f, m) at the TCP moves it by dx = C_x w: a translation [mm] and a small
rotation [rad]. The drill pushes the sheet along its axis z_t with the thrust F, so the sheet pushes
the tool back with f = -F z_t, m = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from coordplan.kinematics.chain import Chain
from coordplan.kinematics.pinocchio_model import TOOL_FRAME, build_model


@dataclass(frozen=True)
class ArmGive:
    """The TCP's deflection under the thrust's reaction at one hole.

    Attributes:
        axial: Along the drill axis, positive back out of the hole [mm].
        lateral: Across the drill axis (its length) [mm].
        tilt: Rotation of the drill axis [rad].
        displacement: The translation in the world frame [mm].
    """

    axial: float
    lateral: float
    tilt: float
    displacement: tuple[float, float, float]


def compliance_matrix(jacobian: np.ndarray, joint_stiffness: np.ndarray) -> np.ndarray:
    """C_x = J K_q^-1 J^T (6x6; mm/N in the force block, rad/(N mm) in the moment block)."""
    J = np.asarray(jacobian, dtype=float)
    return (J / np.asarray(joint_stiffness, dtype=float)[None, :]) @ J.T


def tool_jacobian(chain: Chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tool frame's 6x6 Jacobian (linear [mm/rad] then angular [-], world-aligned at the TCP)
    and its rotation (3x3) at configuration q [rad], from Pinocchio."""
    model = build_model(chain)
    data = model.createData()
    q = np.asarray(q, dtype=float)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    fid = model.getFrameId(TOOL_FRAME)
    J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return np.array(J), np.array(data.oMf[fid].rotation)


def arm_give(chain: Chain, q: np.ndarray, joint_stiffness: tuple[float, ...], thrust: float) -> ArmGive:
    """The TCP's give at configuration q [rad] under a thrust [N] along the drill axis."""
    J, R = tool_jacobian(chain, q)
    axis = R[:, 2]
    wrench = np.concatenate([-thrust * axis, np.zeros(3)])
    dx = compliance_matrix(J, np.asarray(joint_stiffness)) @ wrench
    t, r = dx[:3], dx[3:]
    axial = -float(t @ axis)
    lateral = float(np.linalg.norm(t - (t @ axis) * axis))
    tilt = float(np.linalg.norm(np.cross(r, axis)))
    return ArmGive(axial, lateral, tilt, (float(t[0]), float(t[1]), float(t[2])))


__all__ = ["ArmGive", "arm_give", "compliance_matrix", "tool_jacobian"]
