"""The job and workcell TOML files' typed model (pydantic v2): what each table holds, key by key.

This is the file format for people: keys carry their unit (``_mm``, ``_deg``, ``_s``), defaults
are the workcell dataclasses' own (coordplan.problem.workcell, sourced there), and every table
refuses keys it does not list. Types only are checked here (a number, finite, an integer, a list
of n numbers); ranges are the dataclasses' checks, which hold for the Python API as well.
``coordplan.problem.loading`` turns a validated file into the dataclasses (degrees to rad, mesh
files read relative to the file) and a pydantic error into the one-line ``ProblemError`` naming
the field (``robot.dh[2].d_mm``, ``holes[H3].x_mm``).

The JSON Schema of both files (for an editor's completion) is ``job_schema()``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from annotated_types import Len
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from coordplan.errors import MISSING, ProblemError
from coordplan.problem.job import Order
from coordplan.problem.physics import PhysicsSettings
from coordplan.problem.workcell import Bench, Collision, Fixture, LocomotionTiming, Process

_PS = PhysicsSettings()  # the physics table's defaults
Num = float  # strict mode: an int or a float, never a bool or a string; finite (allow_inf_nan=False)
Vec2 = Annotated[list[Num], Len(2, 2)]
Vec3 = Annotated[list[Num], Len(3, 3)]
Vec6 = Annotated[list[Num], Len(6, 6)]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class DHRowT(_Table):
    theta_offset_deg: Num
    d_mm: Num
    a_mm: Num
    alpha_deg: Num


class ToolT(_Table):
    xyz_mm: Vec3
    rpy_deg: Vec3
    spindle_radius_mm: Num
    spindle_length_mm: Num
    bit_radius_mm: Num
    bit_stickout_mm: Num


class BodyT(_Table):
    name: str
    frame: int
    shape: Literal["capsule", "cylinder"] = "capsule"
    a_mm: Vec3
    b_mm: Vec3
    radius_mm: Num


class RobotT(_Table):
    name: str = "robot"
    dh: list[DHRowT]
    tool: ToolT
    bodies: list[BodyT]
    base_position_mm: Vec3
    base_rpy_deg: Vec3
    lower_limits_deg: Vec6
    upper_limits_deg: Vec6
    velocity_limits_deg_s: Vec6
    acceleration_limits_deg_s2: Vec6
    jerk_limits_deg_s3: Vec6
    home_deg: Vec6
    q1_nonnegative: bool = True


class BenchT(_Table):
    pitch_mm: Num
    rows: int
    cols: int
    origin_mm: Vec2 = Field(default_factory=lambda: list(Bench.origin))
    pin_z_mm: Num = Bench.pin_z
    plate_margin_mm: Num = Bench.plate_margin
    plate_thickness_mm: Num = Bench.plate_thickness
    pin_radius_mm: Num = Bench.pin_radius
    pin_height_mm: Num = Bench.pin_height


class SheetT(_Table):
    """A flat sheet (outline, height, thickness), or a mesh file of its top surface (``mesh``,
    relative to the file; outline and height then optional: the mesh's boundary and mean height)."""

    mesh: str | None = None
    outline_mm: list[Vec2] | None = None
    height_mm: Num | None = None
    thickness_mm: Num


class LocomotionTimingT(_Table):
    sad_fixed_s: Num = LocomotionTiming.sad_fixed
    sad_per_60deg_s: Num = LocomotionTiming.sad_per_60deg
    pkm_rotation_fixed_s: Num = LocomotionTiming.pkm_rotation_fixed
    pkm_rotation_per_rad_s: Num = LocomotionTiming.pkm_rotation_per_rad
    release_s: Num = LocomotionTiming.release
    to_park_s: Num = LocomotionTiming.to_park
    to_approach_s: Num = LocomotionTiming.to_approach
    engage_s: Num = LocomotionTiming.engage


class FixtureT(_Table):
    agents: int
    base_side_mm: Num
    reach_min_mm: Num
    reach_max_mm: Num
    head_z_min_mm: Num
    head_z_max_mm: Num
    head_side_mm: Num = Fixture.head_side
    max_steps: int = Fixture.max_steps
    timing: LocomotionTimingT = Field(default_factory=LocomotionTimingT)
    base_height_mm: Num = Fixture.base_height
    pkm_radius_mm: Num = Fixture.pkm_radius
    head_height_mm: Num = Fixture.head_height


class ProcessT(_Table):
    tool_feed_mm_s: Num = Process.tool_feed
    clearance_mm: Num = Process.clearance
    drill_depth_mm: Num = Process.drill_depth
    dwell_s: Num = Process.dwell
    safe_d_mm: Num = Process.safe_d
    max_support_d_mm: Num = Process.max_support_d
    edge_margin_mm: Num = Process.edge_margin
    hole_diameter_mm: Num = Process.hole_diameter
    min_hole_spacing_mm: Num = Process.min_hole_spacing
    position_tolerance_mm: Num = Process.position_tolerance
    axis_tolerance_deg: Num = math.degrees(Process.axis_tolerance)
    normal_agreement_deg: Num = math.degrees(Process.normal_agreement)


class CollisionT(_Table):
    clearance_mm: Num = Collision.clearance
    bit_clearance_mm: Num = Collision.bit_clearance
    self_clearance_mm: Num = Collision.self_clearance


class MaterialT(_Table):
    name: str = _PS.material.name
    youngs_modulus_mpa: Num = _PS.material.youngs_modulus
    poisson: Num = _PS.material.poisson
    density_kg_m3: Num = _PS.material.density * 1e12
    kc1_mpa: Num = _PS.material.kc1
    mc: Num = _PS.material.mc


class DrillT(_Table):
    point_angle_deg: Num = math.degrees(_PS.drill.point_angle)
    spindle_speed_rpm: Num = _PS.drill.spindle_speed * 60.0
    diameter_mm: Num | None = None


class CupT(_Table):
    vacuum_kpa: Num = _PS.cup.vacuum * 1e3
    safety_factor: Num = _PS.cup.safety_factor
    friction: Num = _PS.cup.friction


class ArmT(_Table):
    joint_stiffness_nm_rad: Vec6 = Field(default_factory=lambda: [k * 1e-3 for k in _PS.arm.joint_stiffness])


class PhysicsTolerancesT(_Table):
    sheet_deflection_mm: Num = _PS.tolerances.sheet_deflection
    normality_deg: Num | None = None if _PS.tolerances.normality is None else math.degrees(_PS.tolerances.normality)
    arm_lateral_mm: Num | None = _PS.tolerances.arm_lateral


class PhysicsT(_Table):
    """``[physics]``: the process physics at every hole (docs/physics.md); every key optional."""

    enabled: bool = _PS.enabled
    edge: Literal["free", "simply_supported", "clamped"] = _PS.edge.value
    thrust_n: Num | None = None
    mesh_size_mm: Num = _PS.mesh_size
    material: MaterialT = Field(default_factory=MaterialT)
    drill: DrillT = Field(default_factory=DrillT)
    cup: CupT = Field(default_factory=CupT)
    arm: ArmT = Field(default_factory=ArmT)
    tolerances: PhysicsTolerancesT = Field(default_factory=PhysicsTolerancesT)


class WorkcellFile(_Table):
    """A workcell TOML file (problems/workcell_default.toml)."""

    name: str = "workcell"
    robot: RobotT
    bench: BenchT
    sheet: SheetT
    fixture: FixtureT
    process: ProcessT = Field(default_factory=ProcessT)
    collision: CollisionT = Field(default_factory=CollisionT)
    physics: PhysicsT = Field(default_factory=PhysicsT)


class HoleT(_Table):
    id: str | int
    x_mm: Num
    y_mm: Num
    z_mm: Num | None = None
    diameter_mm: Num | None = None
    normal: Vec3 | None = None


class JobFile(_Table):
    """A job TOML file (problems/*.toml): its holes inline or in a CSV beside it, its workcell."""

    name: str
    description: str = ""
    workcell: str = ""
    sheet: SheetT | None = None
    holes: list[HoleT] = Field(default_factory=list)
    holes_csv: str = ""
    order: Literal["keep", "optimize"] = Order.OPTIMIZE.value


def job_schema() -> dict[str, Any]:
    """The JSON Schemas of the two files, ``{"job": ..., "workcell": ...}``."""
    return {"job": JobFile.model_json_schema(), "workcell": WorkcellFile.model_json_schema()}


#: pydantic error types and the loader's reasons for them (the rest: pydantic's message).
_REASONS = {
    "missing": "missing required field",
    "extra_forbidden": "unknown field",
    "float_type": "expected a number",
    "float_parsing": "expected a number",
    "finite_number": "must be finite (not NaN or infinite)",
    "int_type": "expected an integer",
    "bool_type": "expected true or false",
    "string_type": "expected a string",
    "model_type": "expected a table",
    "dict_type": "expected a table",
}


def _field(loc: tuple[int | str, ...], data: Any) -> str:
    """``('robot', 'dh', 2, 'd_mm')`` as ``robot.dh[2].d_mm``; a hole by its id: ``holes[H3].x_mm``."""
    out = ""
    node = data
    for i, part in enumerate(loc):
        if isinstance(part, int):
            label: Any = part
            if i == 1 and loc[0] == "holes" and isinstance(node, list) and part < len(node):
                hid = node[part].get("id") if isinstance(node[part], dict) else None
                if isinstance(hid, (str, int)) and not isinstance(hid, bool):
                    label = hid
            out += f"[{label}]"
        else:
            out += f".{part}" if out else str(part)
        node = _child(node, part)
    return out or "<root>"


def _child(node: Any, part: int | str) -> Any:
    if isinstance(node, dict):
        return node.get(part)
    if isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
        return node[part]
    return None


#: The tags pydantic appends to an error's location inside a union (``id: str | int``).
UNION_TAGS = ("str", "int")


def problem_error(exc: ValidationError, data: Any) -> ProblemError:
    """The first error of a file's validation as one line naming the field, the value and why.

    Several errors of one field (a union's alternatives) are told as one; lists of the wrong
    length say how many numbers they need.
    """
    err = exc.errors(include_url=False)[0]
    kind = err["type"]
    loc = tuple(err["loc"])
    if kind != "extra_forbidden" and loc and loc[-1] in UNION_TAGS:  # a hole id's str | int: the field itself
        loc = loc[:-1]
    value = MISSING if kind == "missing" else err.get("input", MISSING)
    ctx = err.get("ctx") or {}
    n = ctx.get("min_length", ctx.get("max_length"))
    if kind in ("too_short", "too_long") and n is not None:
        reason = f"expected a list of {n} numbers"
    elif kind == "list_type":
        reason = "expected a list"
    elif kind == "literal_error":
        reason = "must be " + str(ctx.get("expected", err["msg"]))
    else:
        reason = _REASONS.get(kind, err["msg"])
    return ProblemError(_field(loc, data), value, reason)


__all__ = ["JobFile", "WorkcellFile", "job_schema", "problem_error"]
