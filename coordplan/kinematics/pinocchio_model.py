"""The same NS16 chain as a Pinocchio model: the independent check of the CasADi chain.

Lengths stay in mm (kinematics only; no inertias are used).
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from coordplan.problem.workcell import Robot

TOOL_FRAME = "tool"


def _rz(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _link_after_joint(d: float, a: float, alpha: float) -> pin.SE3:
    """Tz(d) Tx(a) Rx(alpha): the part of a DH row after the joint rotation."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    R = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    return pin.SE3(R, np.array([a, 0.0, d]))


def _rot_offset(theta: float) -> pin.SE3:
    return pin.SE3(_rz(theta), np.zeros(3))


@functools.lru_cache(maxsize=16)
def build_model(robot: Robot) -> pin.Model:
    """A Pinocchio model of the DH chain with a ``tool`` frame at the TCP (world frame = universe)."""
    model = pin.Model()
    model.name = robot.name.replace(" ", "_")
    B = pin.SE3(robot.base_in_world[:3, :3], robot.base_in_world[:3, 3])
    parent = 0
    placement = B * _rot_offset(robot.dh[0].theta_offset)
    for k, row in enumerate(robot.dh):
        jid = model.addJoint(
            parent,
            pin.JointModelRZ(),
            placement,
            f"joint{k + 1}",
            max_effort=np.array([1e3]),
            max_velocity=np.array([robot.velocity[k]]),
            min_config=np.array([robot.lower[k]]),
            max_config=np.array([robot.upper[k]]),
        )
        model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
        after = _link_after_joint(row.d, row.a, row.alpha)
        if k + 1 < 6:
            placement = after * _rot_offset(robot.dh[k + 1].theta_offset)
        else:
            t = robot.tool
            tool = _rot_offset(t.theta_offset) * _link_after_joint(t.d, t.a, t.alpha)
            model.addFrame(pin.Frame(TOOL_FRAME, jid, 0, after * tool, pin.FrameType.OP_FRAME))
        parent = jid
    return model


def tool_pose(robot: Robot, q: np.ndarray) -> pin.SE3:
    """Tool pose in the world frame by Pinocchio [mm]."""
    model = build_model(robot)
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    return data.oMf[model.getFrameId(TOOL_FRAME)]


def tool_jacobian(robot: Robot, q: np.ndarray) -> np.ndarray:
    """6x6 Jacobian of the tool frame, world-aligned (rows: v [mm/rad], w)."""
    model = build_model(robot)
    data = model.createData()
    q = np.asarray(q, dtype=float)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    return pin.getFrameJacobian(model, data, model.getFrameId(TOOL_FRAME), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
