"""The plan file's typed model (pydantic v2): what plan.json holds, field by field.

``PlanFile`` is the format: ``load_plan`` checks every plan file with it (one line naming the
field when it does not fit), ``make_plan`` checks every plan it builds with it before writing,
``coordplan.Plan.model`` gives typed access (``plan.model.robot.joint_limits``), and
``plan.schema.json`` is generated from it (``python -m coordplan.planfile.model > plan.schema.json``;
a test keeps the file in step). Units in the field names (mm, s, rad), as in the file.

Blocks accept keys the model does not list (``extra="allow"``): diagnostics grow with the solvers,
and a reader of an older or newer minor variant should not fail on them; everything the
validator relies on is typed here, and required but for the blocks and sizes a hand-made file may
leave out (the sheet, the robot's bodies, the collision block, the bench's plate and pins, the
surface's centre and scale), which the validator names when it needs them.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Final, Literal

import numpy as np
from annotated_types import Len
from pydantic import BaseModel, ConfigDict, Field, InstanceOf, ValidationError, model_validator
from pydantic.json_schema import SkipJsonSchema

from coordplan.planfile.blocks import (
    MAX_JOINT_ACCELERATION_RAD_S2,
    MAX_JOINT_JERK_RAD_S3,
    MAX_JOINT_SPEED_RAD_S,
    Acceleration,
    Block,
    Evidence,
    Jerk,
    Joint6,
    Mat4,
    Mode,
    NonNeg,
    Pin,
    Pins3,
    Pos,
    Range,
    Row4,
    SegmentKind,
    Speed,
    Vec2,
    Vec3,
)
from coordplan.planfile.diagnostics import (
    Diagnostics,
    FixtureDiagnostics,
    FixtureSchedule,
    NlpDiagnostics,
    OrderDiagnostics,
    PlacementDiagnostics,
    SarsaMove,
    TimePlanDiagnostics,
    TimingChecks,
    TimingDiagnostics,
    Wait,
)
from coordplan.planfile.laws import (
    MAX_LAW_ANGLE_RAD,
    MAX_LAW_ARC_LENGTH,
    MAX_LAW_DURATION_S,
    MAX_LAW_FEED_MM_S,
    MAX_LAW_PATH_SPEED_PER_S,
    MAX_LAW_RAMP_MM_S2,
    MIN_LAW_STRETCHED_S,
    ChainLaw,
    FeedLaw,
    HoldLaw,
    JointPathLaw,
    LawAngle,
    LawDuration,
    LawJoints,
    MotionLaw,
    RuckigLaw,
    StretchedLaw,
    ToppraLaw,
)
from coordplan.planfile.physics import PhysicsBlock

#: Most agents a plan may have (assumption: a bench holds a few dozen bases at most; the bound keeps
#: the validator's pairwise agent checks short on a hand-edited count).
MAX_AGENTS = 100


#: plan.json's format_version written and read by this coordplan.
FORMAT_VERSION: Final = 4


class Units(Block):
    length: Literal["mm"]
    time: Literal["s"]
    angle: Literal["rad"]
    frame: str | None = None


class HoleRow(Block):
    """A hole as the user's table gave it (the validator checks the drilling against these)."""

    id: str
    x_mm: float
    y_mm: float
    z_mm: float | None = None
    normal: Vec3 | None = None


class ProblemInfo(Block):
    name: str
    path: str
    holes: int | None = None
    hole_table: list[HoleRow] | None = None


class Surface(Block):
    """The sheet's top surface z(x, y) [mm]: a polynomial in ((x, y) - centre_mm) / scale_mm."""

    kind: Literal["polynomial"]
    degree: Annotated[int, Field(ge=0)]
    coefficients_mm: Annotated[list[float], Field(description="one per monomial of the degree, (d + 1)(d + 2) / 2")]
    centre_mm: Annotated[Vec2 | None, Field(description="x0, y0 of the polynomial's variables u = (x - x0)/scale, "
                                                        "v = (y - y0)/scale [mm]")] = None
    scale_mm: Annotated[Pos | None, Field(description="the scale of u and v [mm]")] = None
    note: str | None = None

    @model_validator(mode="after")
    def _one_coefficient_per_monomial(self) -> Surface:
        need = (self.degree + 1) * (self.degree + 2) // 2
        if len(self.coefficients_mm) != need:
            raise ValueError(f"coefficients_mm: {len(self.coefficients_mm)} coefficients for degree {self.degree}, "
                             f"which has {need} monomials")
        return self


class Mesh(Block):
    vertices_mm: list[Vec3]
    faces: list[Annotated[list[int], Len(3, 3)]]
    source: str | None = None
    fit_max_residual_mm: float | None = None


class SheetInfo(Block):
    outline: Annotated[list[Vec2], Len(3)]
    height_mm: float
    thickness_mm: float
    surface: Surface
    mesh: Mesh | None = None


class DHRow(Block):
    theta_offset_rad: float
    d_mm: float
    a_mm: float
    alpha_rad: float


class Body(Block):
    """A collision body: a capsule or cylinder along a_mm -> b_mm in DH frame ``frame``."""

    name: str
    frame: Annotated[int, Field(ge=0, le=7, description="0 the base, 1-6 after each joint, 7 the tool")]
    shape: Literal["capsule", "cylinder"]
    a_mm: Vec3
    b_mm: Vec3
    radius_mm: NonNeg
    cutting: bool = False


class TrajectoryRef(Block):
    """plan.json's pointer to the samples (trajectory.npz, docs/plan_format.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    file: Annotated[str, Field(min_length=1)]
    samples: Annotated[int, Field(ge=2)]
    sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    encoding: str
    columns: dict[str, str]
    start_s: float | None = None
    end_s: float | None = None


class InlineTrajectory(Block):
    """Samples inline (hand-made or hand-edited plans): t [s], q [rad] (qd, qdd optional)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    t: Annotated[list[float], Len(2)]
    q: Annotated[list[Joint6], Len(2)]
    qd: list[Joint6] | None = None
    qdd: list[Joint6] | None = None


class SampledTrajectory(BaseModel):
    """The samples in memory (a plan from make_plan or load_plan): numpy arrays t (N,) [s], q, qd,
    qdd (N, 6) [rad, rad/s, rad/s^2]. Not part of the file format (left out of the schema)."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)
    t: InstanceOf[np.ndarray]
    q: InstanceOf[np.ndarray]
    qd: InstanceOf[np.ndarray] | None = None
    qdd: InstanceOf[np.ndarray] | None = None


class ToolPose(Block):
    """The tool frame in the flange frame as the workcell gives it: xyz [mm], roll-pitch-yaw [rad]."""

    xyz_mm: Vec3
    rpy_rad: Vec3


class RobotInfo(Block):
    dh: Annotated[list[DHRow], Len(6, 6)]
    tool: Mat4
    base_in_world: Mat4
    joint_limits: Annotated[list[Range], Len(6, 6)]
    velocity_limits: Annotated[list[Speed], Len(6, 6)]
    acceleration_limits: Annotated[list[Acceleration], Len(6, 6)] | None = None
    jerk_limits: Annotated[list[Jerk], Len(6, 6)] | None = None
    eta: Pos
    home: Joint6
    trajectory: Annotated[SkipJsonSchema[SampledTrajectory] | TrajectoryRef | InlineTrajectory,
                          Field(union_mode="left_to_right")]
    name: str | None = None
    bodies: Annotated[list[Body], Len(1)] | None = None
    tool_pose: ToolPose | None = None


class Ramps(Block):
    start: NonNeg
    bottom: NonNeg
    end: NonNeg


class HoleResult(Block):
    id: str
    position: Vec3
    normal: Vec3
    drill_start_s: float
    drill_end_s: float
    ramps_s: Ramps | None = None


class ProcessInfo(Block):
    tool_feed_mm_s: Pos
    safe_d_mm: Pos
    max_support_d_mm: Pos
    clearance_mm: float
    drill_depth_mm: float
    position_tolerance_mm: Pos
    axis_tolerance_rad: Pos
    edge_margin_mm: Annotated[float, Field(ge=0, description="smallest distance of a head centre from the sheet edge")]
    hole_diameter_mm: Pos
    dwell_s: NonNeg = 0.0
    feed_tolerance: NonNeg | None = None


class BenchPin(Block):
    row: int
    col: int
    xy: Vec2


class BenchInfo(Block):
    pitch_mm: Pos
    pins: list[BenchPin]
    rows: Annotated[int, Field(ge=1)] | None = None
    cols: Annotated[int, Field(ge=1)] | None = None
    pin_z_mm: Annotated[float | None, Field(description="z of the plate's top, where the pins and bases stand [mm]")] = None
    plate_mm: Annotated[Annotated[list[float], Len(4, 4)] | None,
                        Field(description="the plate seen from above: xmin, ymin, xmax, ymax [mm]")] = None
    plate_thickness_mm: Annotated[NonNeg | None, Field(description="the plate's thickness below pin_z_mm [mm]")] = None
    pin_radius_mm: Annotated[NonNeg | None, Field(description="a pin's radius [mm]")] = None
    pin_height_mm: Annotated[NonNeg | None, Field(description="a pin's height above pin_z_mm [mm]")] = None


class CollisionInfo(Block):
    """The clearances the collision pass checks [mm]."""

    clearance_mm: Annotated[NonNeg, Field(description="of every robot body from the sheet, the bench and the agents")]
    bit_clearance_mm: Annotated[NonNeg, Field(description="of the bit from the sheet outside its strokes and from the "
                                                          "heads; also a hole edge's from an engaged cup")]
    self_clearance_mm: Annotated[NonNeg, Field(description="of two robot bodies from each other")]


class Clearance(Block):
    """The closest approach the validator's collision pass measured (one obstacle, or overall)."""

    min_mm: float
    time_s: float | None
    body: str
    obstacle: str


class ClearanceSummary(Clearance):
    checked_by: str
    by_obstacle: dict[str, Clearance]


class FixtureAction(Block):
    """One action of an agent's move: release, park, sad-step, pkm-rotation, approach or engage."""

    name: str
    start_s: float
    end_s: float


class FixtureActions(Block):
    """One agent's actions between two supports (release, park, SAD steps, approach, engage...)."""

    agent: Annotated[int, Field(ge=0)]
    to_support: Annotated[int, Field(ge=0)]
    from_support: Annotated[Annotated[int, Field(ge=0)] | None, Field(description="the support it leaves; none for "
                                                                                  "the agent's first")]
    actions: list[FixtureAction]


class FixtureInfo(Block):
    agents: Annotated[int, Field(ge=1, le=MAX_AGENTS)]
    head_side_mm: Pos
    reach_mm: Range
    head_z_mm: Range
    pkm_range_rad: Range
    head_separation_mm: Annotated[float, Field(ge=0, description="smallest distance of two engaged heads' centres")]
    sad_fixed_s: float
    sad_per_60deg_s: float
    max_steps: int
    pkm_rotation_fixed_s: NonNeg
    pkm_rotation_per_rad_s: NonNeg
    release_s: NonNeg
    to_park_s: NonNeg
    to_approach_s: NonNeg
    engage_s: NonNeg
    base_height_mm: NonNeg
    pkm_radius_mm: NonNeg
    head_height_mm: NonNeg


class Segment(Block):
    kind: Annotated[SegmentKind, Field(strict=False)]
    hole: str
    start_s: float
    end_s: float
    method: str
    motion: Annotated[MotionLaw | None, Field(description="what timed it, enough to compute every sample again "
                                                          "(format 4; docs/plan_format.md)")] = None


class Support(Block):
    index: Annotated[int, Field(ge=0)]
    agent: Annotated[int, Field(ge=0)]
    head_position: Vec3
    base_pins: Pins3
    pkm_theta_rad: Annotated[float, Field(description="world direction of the head from the base's centre")]
    pkm_rotation_rad: Annotated[float, Field(description="the PKM's rotation on its base, from the base's heading")]
    head_yaw_rad: Annotated[float, Field(description="direction of the cup's first corner from its centre")]
    engaged_s: float
    released_s: float
    holes: list[str]


class BaseStep(Block):
    pivot: Pin
    k: int
    start_s: float
    end_s: float
    from_pins: Pins3
    to_pins: Pins3
    angle_deg: Annotated[int | None, Field(description="the swing angle, 60 k")] = None


class BaseMove(Block):
    agent: int
    start_s: float
    end_s: float
    from_pins: Pins3
    to_pins: Pins3
    steps: Annotated[list[BaseStep], Len(1)]
    to_support: Annotated[int, Field(ge=0)] | None = None
    planned_by: Annotated[str | None, Field(description="sarsa, or dijkstra when SARSA's path was not used")] = None


class PlanFile(Block):
    """plan.json, format version 4 (docs/plan_format.md)."""

    format: Literal["coordplan-plan"]
    format_version: Literal[4]
    coordplan_version: str | None = None
    units: Units
    mode: Annotated[Mode, Field(strict=False)]
    makespan_s: NonNeg
    drilling_span_s: NonNeg | None = None
    robot_idle_s: NonNeg | None = None
    problem: ProblemInfo
    sheet: SheetInfo | None = None
    robot: RobotInfo
    holes: list[HoleResult]
    process: ProcessInfo
    bench: BenchInfo
    fixture: FixtureInfo
    segments: list[Segment] | None = None
    supports: list[Support]
    base_moves: list[BaseMove]
    diagnostics: Diagnostics
    collision: Annotated[CollisionInfo | None, Field(description="the collision pass's clearances")] = None
    fixture_actions: Annotated[list[FixtureActions] | None, Field(description="every agent's moves with their "
                                                                              "actions' times")] = None
    clearance: Annotated[ClearanceSummary | None, Field(description="the closest approach the validator measured")] = None
    physics: Annotated[PhysicsBlock | None, Field(description="process physics at every hole (docs/physics.md); "
                                                              "absent in plans written before it")] = None

    def to_dict(self) -> dict[str, Any]:
        """The plan as a plain dict in plan.json's shape (a deep copy to edit; the samples stay numpy
        arrays when in memory). Keys the plan never had are left out, as in the file."""
        return self.model_dump(exclude_unset=True)

    def file_dict(self) -> dict[str, Any]:
        """JSON-ready content of plan.json without ``robot.trajectory`` (the writer adds the
        reference to the samples' file, or the inline lists)."""
        return self.model_dump(mode="json", exclude_unset=True, exclude={"robot": {"trajectory"}})

    def samples(self) -> dict[str, np.ndarray]:
        """The sampled trajectory as arrays (t [s]; q, qd, qdd [rad, rad/s, rad/s^2]; the ones the
        plan has).

        Raises:
            ValueError: the plan holds only a reference to a trajectory file that was not read.
        """
        tr = self.robot.trajectory
        if isinstance(tr, TrajectoryRef):
            raise ValueError(f"robot.trajectory: the samples in {tr.file} were not read")
        return {k: np.asarray(v, dtype=float) for k, v in (("t", tr.t), ("q", tr.q), ("qd", tr.qd), ("qdd", tr.qdd))
                if v is not None}


def plain_numbers(x: Any) -> bool:
    """True when ``x`` (a list of numbers or of rows of numbers, or a numeric array) holds plain
    numbers only: numpy would read ``false`` as 0.0 and "0.5" as 0.5 beside other numbers (the
    file reader and the validator both ask this of inline samples)."""
    if isinstance(x, np.ndarray):
        return x.dtype.kind in "fiu" or (x.dtype.kind == "O" and plain_numbers(x.tolist()))
    if not isinstance(x, (list, tuple)):
        return False
    return all(plain_numbers(v) if isinstance(v, (list, tuple, np.ndarray))
               else isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
               for v in x)


def json_schema() -> dict[str, Any]:
    """The JSON Schema of plan.json (draft 2020-12), generated from PlanFile."""
    schema = PlanFile.model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": "https://coordplan.example/plan.schema.json",
            "title": f"coordplan plan file (format version {FORMAT_VERSION})",
            "description": "A validated drilling plan: mm, rad and s, world frame (origin at the bench's front-right "
                           "corner, z up). Generated from coordplan.planfile.model.PlanFile; see docs/plan_format.md.",
            **{k: v for k, v in schema.items() if k != "title" and k != "description"}}


def schema_text() -> str:
    """plan.schema.json's content."""
    return json.dumps(json_schema(), indent=1, sort_keys=True) + "\n"


def first_error(exc: ValidationError) -> str:
    """The first error of a pydantic ValidationError on one line: ``dotted.field: message``."""
    e = exc.errors(include_url=False)[0]
    loc = [str(p) for p in e["loc"]]
    # Drop the union member names pydantic adds to the path (robot.trajectory.TrajectoryRef...).
    loc = [p for p in loc if p not in {"TrajectoryRef", "InlineTrajectory", "SampledTrajectory"}]
    where = ".".join(loc) or "<root>"
    got = e.get("input")
    shown = "" if isinstance(got, dict) else f" (got {json.dumps(got)[:60]})" if _jsonable(got) else ""
    return f"{where}: {e['msg']}{shown}"


def _jsonable(x: Any) -> bool:
    try:
        json.dumps(x)
    except (TypeError, ValueError):
        return False
    return True


if __name__ == "__main__":  # pragma: no cover - regenerates plan.schema.json
    import sys

    sys.stdout.write(schema_text())


#: The whole model: this module's blocks and those of blocks.py, laws.py and diagnostics.py.
__all__ = ["Acceleration", "BaseMove", "BaseStep", "BenchInfo", "BenchPin", "Block", "Body", "ChainLaw", "Clearance", "ClearanceSummary", "CollisionInfo", "DHRow", "Diagnostics", "Evidence", "FORMAT_VERSION", "FeedLaw", "FixtureAction", "FixtureActions", "FixtureDiagnostics", "FixtureInfo", "FixtureSchedule", "HoldLaw", "HoleResult", "HoleRow", "InlineTrajectory", "Jerk", "Joint6", "JointPathLaw", "LawAngle", "LawDuration", "LawJoints", "MAX_AGENTS", "MAX_JOINT_ACCELERATION_RAD_S2", "MAX_JOINT_JERK_RAD_S3", "MAX_JOINT_SPEED_RAD_S", "MAX_LAW_ANGLE_RAD", "MAX_LAW_ARC_LENGTH", "MAX_LAW_DURATION_S", "MAX_LAW_FEED_MM_S", "MAX_LAW_PATH_SPEED_PER_S", "MAX_LAW_RAMP_MM_S2", "MIN_LAW_STRETCHED_S", "Mat4", "Mesh", "Mode", "MotionLaw", "NlpDiagnostics", "NonNeg", "OrderDiagnostics", "Pin", "Pins3", "PlacementDiagnostics", "PlanFile", "Pos", "ProblemInfo", "ProcessInfo", "Ramps", "Range", "RobotInfo", "Row4", "RuckigLaw", "SampledTrajectory", "SarsaMove", "Segment", "SegmentKind", "SheetInfo", "Speed", "StretchedLaw", "Support", "Surface", "TimePlanDiagnostics", "TimingChecks", "TimingDiagnostics", "ToolPose", "ToppraLaw", "TrajectoryRef", "Units", "Vec2", "Vec3", "Wait", "first_error", "json_schema", "plain_numbers", "schema_text"]
