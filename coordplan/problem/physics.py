"""The process-physics settings: the sheet's material, the drill, the edge support, the cup's
vacuum, the arm's joint stiffnesses, the plate mesh and the tolerances (frozen dataclasses).

Units: mm, s, rad, N, and so (the consistent mechanical set) moduli in N/mm^2 = MPa, densities in
t/mm^3 (1 t/mm^3 = 1e12 kg/m^3: rho g is then N/mm^3 with g in mm/s^2), stiffnesses in N mm/rad. Every default names its source or says ASSUMPTION; docs/physics.md lists them.
The workcell's optional ``[physics]`` table overrides them (coordplan.problem.files).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from coordplan.errors import ProblemError

#: Standard gravity [mm/s^2] (CGPM 1901: 9.80665 m/s^2).
GRAVITY_MM_S2 = 9806.65


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise ProblemError(name, value, "must be a finite number > 0")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
        raise ProblemError(name, value, "must be a finite number >= 0")


class EdgeSupport(str, enum.Enum):
    """How the sheet's outline is held (by the frame the sheet is clamped in)."""

    FREE = "free"
    SIMPLY_SUPPORTED = "simply_supported"
    CLAMPED = "clamped"


@dataclass(frozen=True)
class Material:
    """The sheet's material (isotropic, linear elastic).

    Default: aluminium 2024-T3, E = 73.1 GPa, nu = 0.33, 2780 kg/m^3 (ASM Aerospace Specification
    Metals, "Aluminum 2024-T3" data sheet). Specific cutting force kc1 = 700 N/mm^2 at 1 mm chip
    thickness, mc = 0.25 (ASSUMPTION: the order of the cutting-tool makers' figures for wrought,
    age-hardened aluminium, ISO group N, e.g. Sandvik Coromant's material tables; not measured on
    2024-T3).

    Attributes:
        name: Display name.
        youngs_modulus: E [N/mm^2].
        poisson: nu [-].
        density: rho [t/mm^3] (2780 kg/m^3 = 2.78e-9 t/mm^3).
        kc1: Specific cutting force at 1 mm chip thickness [N/mm^2].
        mc: Chip-thickness exponent of the specific cutting force [-].
    """

    name: str = "aluminium 2024-T3"
    youngs_modulus: float = 73_100.0
    poisson: float = 0.33
    density: float = 2.78e-9
    kc1: float = 700.0
    mc: float = 0.25

    def __post_init__(self) -> None:
        _positive("physics.material.youngs_modulus_mpa", self.youngs_modulus)
        if not (isinstance(self.poisson, (int, float)) and 0.0 <= self.poisson < 0.5):
            raise ProblemError("physics.material.poisson", self.poisson, "must be in [0, 0.5)")
        _positive("physics.material.density_kg_m3", self.density)
        _positive("physics.material.kc1_mpa", self.kc1)
        if not (isinstance(self.mc, (int, float)) and 0.0 <= self.mc < 1.0):
            raise ProblemError("physics.material.mc", self.mc, "must be in [0, 1)")

    def flexural_rigidity(self, thickness: float) -> float:
        """Plate bending stiffness D = E t^3 / (12 (1 - nu^2)) [N mm] for a thickness [mm]."""
        return self.youngs_modulus * thickness**3 / (12.0 * (1.0 - self.poisson**2))


@dataclass(frozen=True)
class Drill:
    """The drill (twist drill) and its spindle speed; the feed per second is the plan's tool feed.

    Attributes:
        point_angle: Included point angle [rad] (118 deg: the standard twist drill's, DIN 1412 A).
        spindle_speed: Spindle speed [rev/s] (ASSUMPTION: 6000 rpm = 100 rev/s, a pneumatic or
            electric drilling spindle's usual speed for 4.8 mm holes in aluminium).
        diameter: Drill diameter [mm]; None: the process's hole diameter.
    """

    point_angle: float = math.radians(118.0)
    spindle_speed: float = 100.0
    diameter: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.point_angle, (int, float)) and 0.0 < self.point_angle < math.pi):
            raise ProblemError("physics.drill.point_angle_deg", math.degrees(self.point_angle), "must be in (0, 180)")
        _positive("physics.drill.spindle_speed_rpm", self.spindle_speed)
        if self.diameter is not None:
            _positive("physics.drill.diameter_mm", self.diameter)


@dataclass(frozen=True)
class Cup:
    """The head's vacuum cup.

    Attributes:
        vacuum: Pressure difference the cup holds [N/mm^2] (ASSUMPTION: 0.06 MPa = 60 kPa below
            ambient, a vacuum ejector's usual working level; SwarmItFIX's is not documented).
        safety_factor: Required ratio of holding force to demand [-] (ASSUMPTION: 2.0, the factor
            vacuum-gripper makers (Schmalz, Piab) recommend for vertical loads).
        friction: Friction coefficient of the cup's lip on aluminium [-] (ASSUMPTION: 0.5, rubber on
            dry metal; for the drilling torque).
    """

    vacuum: float = 0.06
    safety_factor: float = 2.0
    friction: float = 0.5

    def __post_init__(self) -> None:
        _positive("physics.cup.vacuum_kpa", self.vacuum)
        if not (isinstance(self.safety_factor, (int, float)) and math.isfinite(self.safety_factor)
                and self.safety_factor >= 1.0):
            raise ProblemError("physics.cup.safety_factor", self.safety_factor, "must be >= 1")
        _positive("physics.cup.friction", self.friction)


#: Joint stiffnesses of a 16 kg class six-axis arm [N mm/rad] (ASSUMPTION: the order of the
#: identified stiffnesses published for arms of this class (ABB IRB 2400/16, KUKA KR 16), e.g.
#: Dumas, Caro, Garnier, Furet, "Joint stiffness identification of six-revolute industrial serial
#: robots", Robotics and Computer-Integrated Manufacturing 27 (2011), and Abele, Weigold, Rothenbuecher
#: (2007); 0.3-0.5 MN m/rad for the main axes, 20-50 kN m/rad for the wrist; not the NS16's own).
JOINT_STIFFNESS_N_MM_RAD: tuple[float, ...] = (4.0e8, 5.0e8, 3.0e8, 5.0e7, 4.0e7, 2.5e7)


@dataclass(frozen=True)
class Arm:
    """The arm's compliance model: a stiffness per joint, the links rigid.

    Attributes:
        joint_stiffness: K_q diagonal, joints 1..6 [N mm/rad].
    """

    joint_stiffness: tuple[float, ...] = JOINT_STIFFNESS_N_MM_RAD

    def __post_init__(self) -> None:
        if len(self.joint_stiffness) != 6:
            raise ProblemError("physics.arm.joint_stiffness_nm_rad", list(self.joint_stiffness), "expected 6 numbers")
        for k, v in enumerate(self.joint_stiffness):
            _positive(f"physics.arm.joint_stiffness_nm_rad[{k}]", v)


#: The tighter budgets of aerospace drilling (docs/physics.md: what they would refuse): the sheet
#: within 0.2 mm under the drill, the hole normal within 0.5 deg (countersunk fasteners).
AEROSPACE_DEFLECTION_MM = 0.2
AEROSPACE_NORMALITY_RAD = math.radians(0.5)


@dataclass(frozen=True)
class Tolerances:
    """What a hole may not exceed while it is drilled (a hole beyond them is refused).

    The defaults are gross-failure limits, not aerospace budgets (docs/physics.md: with the paper's
    40-90 mm support rule and one head engaged at a time, the reference jobs' sheets give up to
    1.7 mm and tilt up to 1.4 deg under a ~94 N thrust; 0.2 mm and 0.5 deg would refuse nearly
    every hole, and only a physics-aware support placement, not built yet, would meet them).

    Attributes:
        sheet_deflection: Largest deflection of the sheet at the hole under the thrust [mm]
            (ASSUMPTION: 2.0 mm, a gross limit: a sheet that gives more than the drill's point
            length, 1.4 mm for a 4.8 mm 118 deg drill, plus a margin, snaps back at breakthrough).
        normality: Largest normality error of the hole [rad]: the sheet's slope at the hole under
            the thrust plus the arm's tilt (ASSUMPTION: 2 deg, the perpendicularity usually asked
            of protruding-head rivet holes; countersunk holes need 0.5 deg).
        arm_lateral: Largest sideways deflection of the TCP under the thrust [mm] (None: not
            checked, the default: the arm's static give under a known thrust is predictable and
            compensated offline, the paper's ref. 17; it is reported per hole).
    """

    sheet_deflection: float = 2.0
    normality: float | None = math.radians(2.0)
    arm_lateral: float | None = None

    def __post_init__(self) -> None:
        _positive("physics.tolerances.sheet_deflection_mm", self.sheet_deflection)
        if self.normality is not None:
            _positive("physics.tolerances.normality_deg", self.normality)
        if self.arm_lateral is not None:
            _positive("physics.tolerances.arm_lateral_mm", self.arm_lateral)


@dataclass(frozen=True)
class PhysicsSettings:
    """Process physics at every hole (docs/physics.md).

    Attributes:
        enabled: Compute the figures and refuse a hole outside the tolerances (False: neither).
        material: The sheet's material.
        drill: The drill and its spindle speed.
        edge: How the sheet's outline is held (ASSUMPTION: simply supported: the sheet lies in a
            frame along its outline that holds it in height but not in slope; ``free`` leaves the
            sheet to the heads alone, which is a mechanism with fewer than three heads).
        cup: The heads' vacuum cups.
        arm: The arm's joint stiffnesses.
        tolerances: The limits a hole is refused beyond.
        thrust: A drilling thrust given in the workcell [N] (None: from the cutting model).
        mesh_size: Target edge length of the plate's triangles [mm] (ASSUMPTION: 20 mm; the known
            answers within 1 % on meshes of this size, docs/physics.md).
        gravity: Standard gravity [mm/s^2].
    """

    enabled: bool = True
    material: Material = field(default_factory=Material)
    drill: Drill = field(default_factory=Drill)
    edge: EdgeSupport = EdgeSupport.SIMPLY_SUPPORTED
    cup: Cup = field(default_factory=Cup)
    arm: Arm = field(default_factory=Arm)
    tolerances: Tolerances = field(default_factory=Tolerances)
    thrust: float | None = None
    mesh_size: float = 20.0
    gravity: float = GRAVITY_MM_S2

    def __post_init__(self) -> None:
        if self.thrust is not None:
            _non_negative("physics.thrust_n", self.thrust)
        _positive("physics.mesh_size_mm", self.mesh_size)
        _positive("physics.gravity_mm_s2", self.gravity)
        if not isinstance(self.edge, EdgeSupport):
            raise ProblemError("physics.edge", self.edge, "must be free, simply_supported or clamped")


__all__ = ["AEROSPACE_DEFLECTION_MM", "AEROSPACE_NORMALITY_RAD", "GRAVITY_MM_S2", "JOINT_STIFFNESS_N_MM_RAD", "Arm", "Cup", "Drill", "EdgeSupport", "Material",
           "PhysicsSettings", "Tolerances"]
