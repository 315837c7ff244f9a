"""The workcell: NS16 robot, SwarmItFIX bench, sheet, fixture agents and process constants.

Every value is in mm, s or rad. Each dataclass is frozen and validates itself when built, so a
bad value fails at construction with a one-line :class:`~coordplan.errors.ProblemError` naming
the field. Where each default comes from is documented in ``docs/conventions.md`` and in the
comments of ``problems/workcell_default.toml``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from coordplan.errors import ProblemError
from coordplan.problem import checks
from coordplan.problem.mesh import MeshSurface
from coordplan.problem.physics import PhysicsSettings
from coordplan.problem.robot import Robot, Tool
from coordplan.problem.surface import PolySurface


@dataclass(frozen=True)
class Bench:
    """The SwarmItFIX bench: docking pins on a triangular lattice.

    Pin (row, col), both 1-based, sits at
    ``x = origin_x + pitch*(col-1) + pitch/2*[row even]``, ``y = origin_y + pitch*sin60*(row-1)``,
    ``z = pin_z``.

    Attributes:
        pitch: Distance between neighbouring pins [mm] (MRROC: 340 mm).
        rows: Number of pin rows (MRROC: 8).
        cols: Number of pins per row (MRROC: 8).
        origin: World x, y of pin (1, 1) [mm].
        pin_z: World z of the pins' docking plane [mm].
        plate_margin: How far the bench plate reaches beyond the outer pins [mm] (assumption:
            half a pitch, so the world origin is the plate's front-right corner).
        plate_thickness: Thickness of the bench plate below the docking plane [mm] (assumption).
        pin_radius: Radius of a docking pin's socket [mm] (assumption).
        pin_height: Height of a docking pin above the docking plane [mm] (assumption).
    """

    pitch: float
    rows: int
    cols: int
    origin: tuple[float, float] = (0.0, 0.0)
    pin_z: float = 0.0
    plate_margin: float = 170.0
    plate_thickness: float = 40.0
    pin_radius: float = 20.0
    pin_height: float = 20.0

    def __post_init__(self) -> None:
        checks.positive("bench.pitch_mm", self.pitch)
        checks.positive_int("bench.rows", self.rows, 2, 100)
        checks.positive_int("bench.cols", self.cols, 2, 100)
        checks.vector("bench.origin_mm", self.origin, 2)
        checks.finite("bench.pin_z_mm", self.pin_z)
        checks.non_negative("bench.plate_margin_mm", self.plate_margin)
        for name in ("plate_thickness", "pin_radius", "pin_height"):
            checks.positive(f"bench.{name}_mm", getattr(self, name))

    @property
    def row_spacing(self) -> float:
        """Distance between pin rows [mm]: pitch * sin 60 deg."""
        return self.pitch * math.sqrt(3.0) / 2.0

    def pin_xy(self, row: int, col: int) -> tuple[float, float]:
        """World x, y of pin (row, col) [mm]."""
        x = self.origin[0] + self.pitch * (col - 1) + (self.pitch / 2.0 if row % 2 == 0 else 0.0)
        y = self.origin[1] + self.row_spacing * (row - 1)
        return (x, y)

    def pins(self) -> list[tuple[int, int]]:
        """All pins as (row, col), row-major."""
        return [(r, c) for r in range(1, self.rows + 1) for c in range(1, self.cols + 1)]

    def disjoint_bases(self) -> int:
        """How many bases (triangles of mutually adjacent pins) fit on the bench without sharing a
        pin: rows pair up; in a pair of rows the triangles alternate up and down, so every three
        pins of the pair hold one base."""
        pairs = self.rows // 2
        return pairs * ((2 * self.cols - 1) // 3)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """Bounding box of the pins (xmin, ymin, xmax, ymax) [mm]."""
        xs = [self.pin_xy(r, c)[0] for r, c in self.pins()]
        ys = [self.pin_xy(r, c)[1] for r, c in self.pins()]
        return (min(xs), min(ys), max(xs), max(ys))

    @property
    def plate(self) -> tuple[float, float, float, float]:
        """The bench plate's outline (xmin, ymin, xmax, ymax) [mm]: the pins plus the margin."""
        x0, y0, x1, y1 = self.extent
        m = self.plate_margin
        return (x0 - m, y0 - m, x1 + m, y1 + m)


@dataclass(frozen=True)
class Sheet:
    """The sheet being drilled.

    Attributes:
        outline: Polygon vertices (x, y) in the world frame [mm], counter-clockwise or clockwise.
        height: World z of the sheet's top surface [mm] (a curved sheet: its nominal height).
        thickness: Sheet thickness [mm].
        shape: The top surface when it is not the plane z = height (e.g. fitted to the holes);
            None: flat.
        shape_note: How ``shape`` was made (for the plan and the report).
        mesh: The top surface as a triangulated mesh (the truth for hole heights and the
            validator); ``shape`` is then its smooth fit. None: no mesh.
    """

    outline: tuple[tuple[float, float], ...]
    height: float
    thickness: float
    shape: PolySurface | None = None
    shape_note: str = ""
    mesh: MeshSurface | None = None

    def __post_init__(self) -> None:
        if len(self.outline) < 3:
            raise ProblemError("sheet.outline_mm", [list(p) for p in self.outline], "needs at least 3 vertices")
        for i, p in enumerate(self.outline):
            checks.vector(f"sheet.outline_mm[{i}]", p, 2)
        if abs(self.signed_area) < 1e-6:
            raise ProblemError("sheet.outline_mm", [list(p) for p in self.outline], "polygon has zero area")
        if not self.polygon.is_valid:
            raise ProblemError("sheet.outline_mm", [list(p) for p in self.outline],
                               f"not a simple polygon: {shapely.is_valid_reason(self.polygon)}")
        checks.finite("sheet.height_mm", self.height)
        checks.positive("sheet.thickness_mm", self.thickness)

    @property
    def signed_area(self) -> float:
        """Shoelace area [mm^2]; positive when counter-clockwise."""
        area = float(self.polygon.area)
        return area if self.polygon.exterior.is_ccw else -area

    @functools.cached_property
    def polygon(self) -> shapely.Polygon:
        """The outline as a shapely polygon (containment and edge distances) [mm]."""
        return shapely.Polygon(self.outline)

    @property
    def surface(self) -> PolySurface:
        """The top surface as a height field (flat: the plane z = height)."""
        return self.shape if self.shape is not None else PolySurface.flat(self.height)

    def normal_at(self, x: float, y: float) -> np.ndarray:
        """Outward (upward) unit normal of the top surface at (x, y) [-] (a mesh: its smooth fit's)."""
        return self.surface.normal(x, y)

    def top_height(self, x: float, y: float) -> float:
        """World z of the top surface at (x, y) [mm]: the mesh's where there is one, else the
        smooth surface's."""
        if self.mesh is not None:
            z = float(self.mesh.height(x, y))
            if math.isfinite(z):
                return z
        return float(self.surface.height(x, y))

    def contains(self, x: float, y: float) -> bool:
        """True when (x, y) lies strictly inside the outline."""
        return bool(shapely.contains_xy(self.polygon, x, y))

    def edge_distance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest outline edge [mm]."""
        return float(shapely.distance(self.polygon.exterior, shapely.Point(x, y)))

    def inset_distance(self, x: float, y: float) -> float:
        """Signed distance to the outline: positive inside, negative outside [mm]."""
        d = self.edge_distance(x, y)
        return d if self.contains(x, y) else -d


@dataclass(frozen=True)
class LocomotionTiming:
    """Durations of the SwarmItFIX agent's actions [s] (MRROC plans, see DOMAIN.md).

    Attributes:
        sad_fixed: Swing-and-dock step, legs up/down and ramps (3.3 s).
        sad_per_60deg: Swing-and-dock step, per 60 deg of base rotation (4.1667 s).
        pkm_rotation_fixed: PKM rotation alone, fixed part (0.3 s).
        pkm_rotation_per_rad: PKM rotation alone, per rad (1.5915 s/rad).
        release: Release the head and lower it (0.686 s, 0.5 s of it vacuum release).
        to_park: PKM to its parking (neutral) pose (0.22 s).
        to_approach: PKM to the approach pose below the next support (0.22 s).
        engage: Raise the head and engage the vacuum (0.686 s).
    """

    sad_fixed: float = 3.3
    sad_per_60deg: float = 4.1667
    pkm_rotation_fixed: float = 0.3
    pkm_rotation_per_rad: float = 1.5915
    release: float = 0.686
    to_park: float = 0.22
    to_approach: float = 0.22
    engage: float = 0.686

    def __post_init__(self) -> None:
        for name in ("sad_fixed", "sad_per_60deg", "pkm_rotation_per_rad", "release", "to_park",
                     "to_approach", "engage"):
            checks.positive(f"fixture.timing.{name}_s", getattr(self, name))
        checks.non_negative("fixture.timing.pkm_rotation_fixed_s", self.pkm_rotation_fixed)

    def sad_step(self, k: int) -> float:
        """Duration of one swing-and-dock step of k * 60 deg [s]."""
        return self.sad_fixed + self.sad_per_60deg * abs(k)

    def pkm_rotation(self, dtheta: float) -> float:
        """Duration of a PKM rotation alone by ``dtheta`` [rad] -> [s]; zero for no rotation."""
        return 0.0 if abs(dtheta) < 1e-12 else self.pkm_rotation_fixed + self.pkm_rotation_per_rad * abs(dtheta)


@dataclass(frozen=True)
class Fixture:
    """The SwarmItFIX mobile agents (all alike).

    Attributes:
        agents: Number of agents (MRROC: 2).
        base_side: Side of the base's leg triangle [mm]; must equal the bench pitch.
        reach_min: Smallest horizontal distance head centre to base centre [mm].
        reach_max: Largest horizontal distance head centre to base centre [mm].
        head_z_min: Lowest world z the head can support [mm].
        head_z_max: Highest world z the head can support [mm].
        head_side: Side of the head's triangular vacuum cup [mm] (assumption: 100 mm).
        max_steps: Largest |k| of a swing-and-dock step (5).
        timing: Action durations.
        base_height: Height of the base body above the docking plane, up to the PKM's base plane
            [mm] (MRROC: baseToPkmDz = 931 mm).
        pkm_radius: Radius of the PKM's envelope, a capsule from the base top to the head's
            wrist [mm] (assumption).
        head_height: Height of the head (vacuum cup and wrist) below the sheet [mm] (assumption).
    """

    agents: int
    base_side: float
    reach_min: float
    reach_max: float
    head_z_min: float
    head_z_max: float
    head_side: float = 100.0
    max_steps: int = 5
    timing: LocomotionTiming = field(default_factory=LocomotionTiming)
    base_height: float = 931.0
    pkm_radius: float = 80.0
    head_height: float = 60.0

    def __post_init__(self) -> None:
        checks.positive_int("fixture.agents", self.agents, 1, 8)
        checks.positive("fixture.base_side_mm", self.base_side)
        checks.non_negative("fixture.reach_min_mm", self.reach_min)
        checks.positive("fixture.reach_max_mm", self.reach_max)
        if self.reach_max <= self.reach_min:
            raise ProblemError("fixture.reach_max_mm", self.reach_max,
                               f"must be > fixture.reach_min_mm ({self.reach_min:g})")
        checks.finite("fixture.head_z_min_mm", self.head_z_min)
        checks.finite("fixture.head_z_max_mm", self.head_z_max)
        if self.head_z_max < self.head_z_min:
            raise ProblemError("fixture.head_z_max_mm", self.head_z_max,
                               f"must be >= fixture.head_z_min_mm ({self.head_z_min:g})")
        checks.positive("fixture.head_side_mm", self.head_side)
        checks.positive_int("fixture.max_steps", self.max_steps, 1, 5)
        for name in ("base_height", "pkm_radius", "head_height"):
            checks.positive(f"fixture.{name}_mm", getattr(self, name))

    @property
    def head_inradius(self) -> float:
        """Inradius of the triangular head [mm]: the head covers at least this disc."""
        return self.head_side / (2.0 * math.sqrt(3.0))

    @property
    def head_circumradius(self) -> float:
        """Circumradius of the triangular head [mm]: the head lies within this disc."""
        return self.head_side / math.sqrt(3.0)

    def head_separation(self, given: float | None = None) -> float:
        """Least distance between two engaged heads' centres [mm]: ``given``, else two
        circumradii (their discs never overlap, whatever their yaw)."""
        return given if given is not None else 2.0 * self.head_circumradius


@dataclass(frozen=True)
class Process:
    """Drilling process constants.

    Attributes:
        tool_feed: TCP speed during strokes (and paper-mode travel) [mm/s] (paper: 5).
        clearance: Height of the approach point above the sheet [mm].
        drill_depth: Depth of the stroke end below the top surface [mm].
        dwell: Pause at the bottom of each stroke [s].
        safe_d: Smallest head-centre-to-hole distance [mm].
        max_support_d: Largest head-centre-to-hole distance that still supports the hole [mm].
        edge_margin: Smallest distance of a head centre from the sheet edge [mm].
        hole_diameter: Default hole diameter [mm].
        min_hole_spacing: Two holes closer than this cannot be told apart [mm].
        position_tolerance: Allowed TCP position error at a hole [mm] (aerospace: 0.1).
        axis_tolerance: Allowed drill-axis error to the sheet normal [rad] (aerospace: 0.5 deg).
        normal_agreement: Largest angle between a hole table's normal and the sheet surface's
            normal at the hole [rad] (assumption: 2 deg; more means the table and the surface
            describe different parts).
    """

    tool_feed: float = 5.0
    clearance: float = 5.0
    drill_depth: float = 2.5
    dwell: float = 0.0
    safe_d: float = 40.0
    max_support_d: float = 90.0
    edge_margin: float = 60.0
    hole_diameter: float = 4.8
    min_hole_spacing: float = 10.0
    position_tolerance: float = 0.1
    axis_tolerance: float = math.radians(0.5)
    normal_agreement: float = math.radians(2.0)

    def __post_init__(self) -> None:
        checks.positive("process.tool_feed_mm_s", self.tool_feed)
        checks.positive("process.clearance_mm", self.clearance)
        checks.positive("process.drill_depth_mm", self.drill_depth)
        checks.non_negative("process.dwell_s", self.dwell)
        checks.positive("process.safe_d_mm", self.safe_d)
        checks.positive("process.max_support_d_mm", self.max_support_d)
        if self.max_support_d <= self.safe_d:
            raise ProblemError("process.max_support_d_mm", self.max_support_d,
                               f"must be > process.safe_d_mm ({self.safe_d:g})")
        checks.non_negative("process.edge_margin_mm", self.edge_margin)
        checks.positive("process.hole_diameter_mm", self.hole_diameter)
        checks.positive("process.min_hole_spacing_mm", self.min_hole_spacing)
        checks.positive("process.position_tolerance_mm", self.position_tolerance)
        checks.positive("process.axis_tolerance_deg", self.axis_tolerance)
        checks.positive("process.normal_agreement_deg", self.normal_agreement)

    @property
    def stroke_length(self) -> float:
        """One-way stroke length, approach point to the bottom [mm]."""
        return self.clearance + self.drill_depth

    @property
    def time_per_hole(self) -> float:
        """Down and up at tool_feed plus the dwell [s]."""
        return 2.0 * self.stroke_length / self.tool_feed + self.dwell


@dataclass(frozen=True)
class Collision:
    """How far the robot's bodies keep from everything else.

    Attributes:
        clearance: Smallest distance between any arm or spindle body and the sheet, the bench,
            the pins and the fixture's bodies, at every moment [mm] (assumption: 20 mm, the
            issue's example; a cell engineer's usual margin for an arm over a part).
        bit_clearance: Smallest distance between the drill bit and the sheet outside its strokes
            [mm] (assumption: 2 mm; transfers run with the tip at the approach height).
        self_clearance: Smallest distance between two arm bodies that are not neighbours in the
            chain [mm] (assumption).
    """

    clearance: float = 20.0
    bit_clearance: float = 2.0
    self_clearance: float = 5.0

    def __post_init__(self) -> None:
        checks.positive("collision.clearance_mm", self.clearance)
        checks.non_negative("collision.bit_clearance_mm", self.bit_clearance)
        checks.non_negative("collision.self_clearance_mm", self.self_clearance)


@dataclass(frozen=True)
class Workcell:
    """Everything fixed about the cell.

    Attributes:
        name: Workcell name.
        robot: The NS16.
        bench: The pin lattice.
        sheet: Default sheet (a job may bring its own).
        fixture: The SwarmItFIX agents.
        process: Drilling constants.
        collision: Clearances of the robot's bodies.
        physics: The process physics at every hole (material, drill, edge, cups, arm, tolerances;
            coordplan.problem.physics, docs/physics.md).
    """

    name: str
    robot: Robot
    bench: Bench
    sheet: Sheet
    fixture: Fixture
    process: Process
    collision: Collision = field(default_factory=Collision)
    physics: PhysicsSettings = field(default_factory=PhysicsSettings)

    @property
    def cup_need(self) -> float:
        """How far a head's vacuum cup must keep from a hole's centre [mm]: the hole's radius
        plus the bit clearance."""
        return self.process.hole_diameter / 2.0 + self.collision.bit_clearance

    def __post_init__(self) -> None:
        if self.process.clearance <= self.collision.bit_clearance:
            raise ProblemError("process.clearance_mm", self.process.clearance,
                               f"the approach height must exceed collision.bit_clearance_mm "
                               f"({self.collision.bit_clearance:g})")
        if self.robot.tool.bit_stickout - self.process.drill_depth < self.collision.clearance:
            raise ProblemError(
                "robot.tool.bit_stickout_mm", self.robot.tool.bit_stickout,
                f"leaves the spindle {self.robot.tool.bit_stickout - self.process.drill_depth:g} mm above the sheet "
                f"at the bottom of a stroke, less than collision.clearance_mm ({self.collision.clearance:g}); "
                f"needs >= {self.collision.clearance + self.process.drill_depth:g}")
        if abs(self.fixture.base_side - self.bench.pitch) > 1e-6:
            raise ProblemError("fixture.base_side_mm", self.fixture.base_side,
                               f"must equal bench.pitch_mm ({self.bench.pitch:g}): legs dock on adjacent pins")
        if self.process.safe_d < self.fixture.head_inradius + self.process.hole_diameter / 2.0:
            raise ProblemError(
                "process.safe_d_mm", self.process.safe_d,
                f"must be >= head inradius + hole radius ({self.fixture.head_inradius + self.process.hole_diameter / 2:.1f} mm)"
                " or the head sits under the drill",
            )
        # Every agent needs a base of its own: pin-disjoint triangles of adjacent pins.
        fit = self.bench.disjoint_bases()
        if self.fixture.agents > fit:
            raise ProblemError("fixture.agents", self.fixture.agents,
                               f"cannot fit on the {self.bench.rows}x{self.bench.cols} bench: at most {fit} "
                               "pin-disjoint bases")


#: The workcell and its parts (the robot's in robot.py).
__all__ = ["Bench", "Collision", "Fixture", "LocomotionTiming", "Process", "Robot", "Sheet", "Tool", "Workcell"]
