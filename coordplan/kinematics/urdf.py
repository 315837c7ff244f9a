"""Write the NS16 DH chain as a URDF (metres, as URDF expects) for other tools."""

from __future__ import annotations

import pinocchio as pin

from coordplan.kinematics.pinocchio_model import TOOL_FRAME, build_model
from coordplan.problem.workcell import Robot

MM_PER_M = 1000.0


def _origin(M: pin.SE3) -> str:
    xyz = " ".join(f"{v / MM_PER_M:.9g}" for v in M.translation)
    rpy = " ".join(f"{v:.12g}" for v in pin.rpy.matrixToRpy(M.rotation))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def to_urdf(robot: Robot) -> str:
    """The robot (base placed in the world, with a fixed ``tool`` link at the TCP) as URDF text."""
    model = build_model(robot)
    lines = ['<?xml version="1.0"?>', f'<robot name="{model.name}">', '  <link name="world"/>']
    parent = "world"
    for k in range(1, model.njoints):
        link = f"link{k}"
        lines.append(f'  <link name="{link}"/>')
        lines.append(f'  <joint name="{model.names[k]}" type="revolute">')
        lines.append(f'    <parent link="{parent}"/><child link="{link}"/>')
        lines.append(f"    {_origin(model.jointPlacements[k])}")
        lines.append('    <axis xyz="0 0 1"/>')
        lines.append(
            f'    <limit lower="{robot.lower[k - 1]:.12g}" upper="{robot.upper[k - 1]:.12g}" '
            f'effort="1000" velocity="{robot.velocity[k - 1]:.12g}"/>'
        )
        lines.append("  </joint>")
        parent = link
    f = model.frames[model.getFrameId(TOOL_FRAME)]
    lines.append(f'  <link name="{TOOL_FRAME}"/>')
    lines.append(f'  <joint name="{TOOL_FRAME}_joint" type="fixed">')
    lines.append(f'    <parent link="{parent}"/><child link="{TOOL_FRAME}"/>')
    lines.append(f"    {_origin(f.placement)}")
    lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def model_from_urdf(text: str) -> pin.Model:
    """Load URDF text with Pinocchio (lengths in metres)."""
    return pin.buildModelFromXML(text)


__all__ = ["to_urdf", "model_from_urdf"]
