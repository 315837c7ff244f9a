"""The workcell's robot: the NS16's DH chain, limits, home, tool and collision bodies (mm, s, rad),
frozen and checked when built (a bad value is a one-line ProblemError naming the field).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from coordplan.errors import ProblemError
from coordplan.kinematics.chain import TOOL_FRAME_INDEX, Body, Chain, DHRow, Shape, pose_matrix, rpy_matrix
from coordplan.problem import checks

#: Largest frame number a body may be attached to (7: the tool frame).
MAX_FRAME = TOOL_FRAME_INDEX


def check_dh_row(field: str, row: DHRow) -> None:
    """Refuse a DH row with a non-finite entry."""
    for name in ("theta_offset", "d", "a", "alpha"):
        checks.finite(f"{field}.{name}", getattr(row, name))


@dataclass(frozen=True)
class Tool:
    """The drilling tool on the flange: where the TCP is, which way it drills, and its bodies.

    The tool frame's z axis is the drill axis (pointing into the sheet while drilling); the TCP is
    the drill tip. Default (``problems/workcell_default.toml``, documented in
    docs/conventions.md): a right-angle spindle that keeps the paper's TCP (Table 1, row 6:
    a = -120 mm from the J6 axis): the bit runs from the flange centre along the flange's -x axis
    to the TCP, so the flange is 120 mm above the surface while drilling.

    Attributes:
        xyz: Flange-to-TCP translation, in the flange frame (DH frame 6) [mm].
        rpy: Flange-to-tool rotation, roll-pitch-yaw as URDF has it [rad].
        spindle_radius: Radius of the spindle body, a cylinder on the drill axis [mm].
        spindle_length: Length of the spindle body along the drill axis [mm].
        bit_radius: Radius of the drill bit [mm].
        bit_stickout: Length of bit between the spindle body and the tip [mm].
    """

    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    spindle_radius: float
    spindle_length: float
    bit_radius: float
    bit_stickout: float

    def __post_init__(self) -> None:
        checks.vector("robot.tool.xyz_mm", self.xyz, 3)
        checks.vector("robot.tool.rpy_deg", self.rpy, 3)
        for name in ("spindle_radius", "spindle_length", "bit_radius", "bit_stickout"):
            checks.positive(f"robot.tool.{name}_mm", getattr(self, name))
        if self.bit_radius >= self.spindle_radius:
            raise ProblemError("robot.tool.bit_radius_mm", self.bit_radius,
                               f"must be below robot.tool.spindle_radius_mm ({self.spindle_radius:g})")

    @property
    def tool_in_flange(self) -> np.ndarray:
        """4x4 transform from the flange frame (DH frame 6) to the tool frame [mm]."""
        return pose_matrix(self.xyz, self.rpy)

    @property
    def bodies(self) -> tuple[Body, Body]:
        """The spindle body and the bit, cylinders on the drill axis in the tool frame (TCP at the
        origin, z into the sheet)."""
        top = -(self.bit_stickout + self.spindle_length)
        spindle = Body("spindle", TOOL_FRAME_INDEX, Shape.CYLINDER, (0.0, 0.0, top), (0.0, 0.0, -self.bit_stickout),
                       self.spindle_radius)
        bit = Body("bit", TOOL_FRAME_INDEX, Shape.CYLINDER, (0.0, 0.0, -self.bit_stickout), (0.0, 0.0, 0.0),
                   self.bit_radius, cutting=True)
        return spindle, bit


def check_bodies(bodies: tuple[Body, ...]) -> None:
    """Refuse bodies with duplicate names, unknown frames, bad radii or zero-length cylinders."""
    seen: set[str] = set()
    for i, b in enumerate(bodies):
        where = f"robot.bodies[{i}]"
        if not isinstance(b.name, str) or not b.name.strip():
            raise ProblemError(f"{where}.name", b.name, "must be a non-empty string")
        if b.name in seen or b.name in ("spindle", "bit"):
            raise ProblemError(f"{where}.name", b.name, "duplicate body name (spindle and bit are the tool's)")
        seen.add(b.name)
        if isinstance(b.frame, bool) or not isinstance(b.frame, int) or not 0 <= b.frame <= 6:
            raise ProblemError(f"{where}.frame", b.frame, "must be an integer 0..6 (0: base, k: moves with joint k)")
        checks.vector(f"{where}.a_mm", b.a, 3)
        checks.vector(f"{where}.b_mm", b.b, 3)
        checks.positive(f"{where}.radius_mm", b.radius)
        if b.shape == Shape.CYLINDER and b.length == 0.0:
            raise ProblemError(f"{where}.b_mm", list(b.b), "a cylinder's axis must have a nonzero length")


@dataclass(frozen=True)
class Robot:
    """The drilling robot (COMAU NS16, ceiling-mounted).

    Attributes:
        name: Display name.
        dh: Six DH rows (paper Table 1), joint k's angle added to ``dh[k].theta_offset``.
        tool: The drilling tool (flange-to-TCP pose, spindle and bit).
        base_position: Robot base frame origin in the world frame [mm].
        base_rpy: Base frame orientation, roll-pitch-yaw in the world frame [rad].
        lower: Joint lower limits [rad].
        upper: Joint upper limits [rad].
        velocity: Joint speed limits [rad/s].
        acceleration: Joint acceleration limits [rad/s^2].
        jerk: Joint jerk limits [rad/s^3].
        home: Home configuration [rad].
        q1_nonnegative: Enforce the paper's Eq. 3 (0 <= q1, the second joint).
        bodies: Collision bodies of the arm (capsules or cylinders in its DH frames); the tool's
            spindle and bit come from ``tool``.
    """

    name: str
    dh: tuple[DHRow, ...]
    tool: Tool
    base_position: tuple[float, float, float]
    base_rpy: tuple[float, float, float]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    jerk: tuple[float, ...]
    home: tuple[float, ...]
    q1_nonnegative: bool = True
    bodies: tuple[Body, ...] = ()

    def __post_init__(self) -> None:
        if len(self.dh) != 6:
            raise ProblemError("robot.dh", f"{len(self.dh)} rows", "expected 6 DH rows")
        for k, row in enumerate(self.dh):
            check_dh_row(f"robot.dh[{k}]", row)
        if not isinstance(self.tool, Tool):
            raise ProblemError("robot.tool", self.tool, "expected a Tool (flange-to-TCP pose and bodies)")
        check_bodies(self.bodies)
        checks.vector("robot.base_position_mm", self.base_position, 3)
        checks.vector("robot.base_rpy_deg", self.base_rpy, 3)
        for name in ("lower", "upper", "velocity", "acceleration", "jerk", "home"):
            checks.vector(f"robot.{name}", getattr(self, name), 6)
        for k in range(6):
            if not self.lower[k] < self.upper[k]:
                raise ProblemError(
                    f"robot.lower_limits_deg[{k}]",
                    math.degrees(self.lower[k]),
                    f"must be below the upper limit upper_limits_deg[{k}] = {math.degrees(self.upper[k]):g}",
                )
            for name, unit in (("velocity", "deg/s"), ("acceleration", "deg/s^2"), ("jerk", "deg/s^3")):
                v = getattr(self, name)[k]
                if v <= 0:
                    raise ProblemError(f"robot.{name}_limits_{unit.replace('/', '_').replace('^', '')}[{k}]",
                                       math.degrees(v), "must be > 0")
            lo = self.lower_effective[k]
            if not lo - 1e-12 <= self.home[k] <= self.upper[k] + 1e-12:
                raise ProblemError(
                    f"robot.home_deg[{k}]",
                    math.degrees(self.home[k]),
                    f"must be within the joint limits [{math.degrees(lo):g}, {math.degrees(self.upper[k]):g}] deg",
                )

    @property
    def lower_effective(self) -> tuple[float, ...]:
        """Lower limits with Eq. 3 (0 <= q1) applied when the workcell asks for it [rad]."""
        lo = list(self.lower)
        if self.q1_nonnegative:
            lo[1] = max(lo[1], 0.0)
        return tuple(lo)

    @property
    def base_in_world(self) -> np.ndarray:
        """4x4 homogeneous transform from the robot base frame to the world frame [mm]."""
        T = np.eye(4)
        T[:3, :3] = rpy_matrix(self.base_rpy)
        T[:3, 3] = self.base_position
        return T

    @property
    def tool_in_flange(self) -> np.ndarray:
        """4x4 transform from the flange (DH frame 6) to the tool frame [mm]."""
        return self.tool.tool_in_flange

    @property
    def all_bodies(self) -> tuple[Body, ...]:
        """The arm's bodies, then the tool's spindle and bit."""
        return (*self.bodies, *self.tool.bodies)

    @functools.cached_property
    def chain(self) -> Chain:
        """The plain kinematic chain the kinematics package works on (built once per robot)."""
        return Chain.build(self.name, self.dh, self.base_in_world, self.tool_in_flange, self.lower_effective,
                           self.upper, self.velocity, self.all_bodies)

    @property
    def wrapping_joints(self) -> tuple[int, ...]:
        """0-based joints whose range exceeds one turn (their angle may wrap by 2 pi)."""
        return tuple(k for k in range(6) if self.upper[k] - self.lower[k] > 2 * math.pi + 1e-9)
