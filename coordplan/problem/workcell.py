"""The workcell: NS16 robot, SwarmItFIX bench, sheet, fixture agents and process constants.

Every value is in mm, s or rad. Each dataclass is frozen and validates itself when built, so a
bad value fails at construction with a one-line :class:`~coordplan.errors.ProblemError` naming
the field. Where each default comes from is documented in ``docs/conventions.md`` and in the
comments of ``problems/workcell_default.toml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from coordplan.errors import ProblemError
from coordplan.problem import checks


@dataclass(frozen=True)
class DHRow:
    """One standard (distal) Denavit-Hartenberg row: link k, frame k to k+1.

    Attributes:
        theta_offset: Added to the joint angle [rad] (the tool row: the fixed angle).
        d: Offset along the previous z [mm].
        a: Length along the new x [mm].
        alpha: Twist about the new x [rad].
    """

    theta_offset: float
    d: float
    a: float
    alpha: float

    def __post_init__(self) -> None:
        for name in ("theta_offset", "d", "a", "alpha"):
            checks.finite(name, getattr(self, name))


def _rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """Rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll) from roll, pitch, yaw [rad]."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass(frozen=True)
class Robot:
    """The drilling robot (COMAU NS16, ceiling-mounted).

    Attributes:
        name: Display name.
        dh: Six DH rows (paper Table 1), joint k's angle added to ``dh[k].theta_offset``.
        tool: The fixed tool row of the DH table (paper: d = 0, a = -120 mm).
        base_position: Robot base frame origin in the world frame [mm].
        base_rpy: Base frame orientation, roll-pitch-yaw in the world frame [rad].
        lower: Joint lower limits [rad].
        upper: Joint upper limits [rad].
        velocity: Joint speed limits [rad/s].
        acceleration: Joint acceleration limits [rad/s^2].
        jerk: Joint jerk limits [rad/s^3].
        home: Home configuration [rad].
        q1_nonnegative: Enforce the paper's Eq. 3 (0 <= q1, the second joint).
    """

    name: str
    dh: tuple[DHRow, ...]
    tool: DHRow
    base_position: tuple[float, float, float]
    base_rpy: tuple[float, float, float]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    jerk: tuple[float, ...]
    home: tuple[float, ...]
    q1_nonnegative: bool = True

    def __post_init__(self) -> None:
        if len(self.dh) != 6:
            raise ProblemError("robot.dh", len(self.dh), "expected 6 DH rows")
        checks.vector("robot.base_position_mm", self.base_position, 3)
        checks.vector("robot.base_rpy_deg", self.base_rpy, 3)
        for name in ("lower", "upper", "velocity", "acceleration", "jerk", "home"):
            checks.vector(f"robot.{name}", getattr(self, name), 6)
        for k in range(6):
            if not self.lower[k] < self.upper[k]:
                raise ProblemError(
                    f"robot.limits_deg[{k + 1}]",
                    [math.degrees(self.lower[k]), math.degrees(self.upper[k])],
                    "lower limit must be below upper limit",
                )
            for name, unit in (("velocity", "deg/s"), ("acceleration", "deg/s^2"), ("jerk", "deg/s^3")):
                v = getattr(self, name)[k]
                if v <= 0:
                    raise ProblemError(f"robot.{name}_limits_{unit.replace('/', '_').replace('^', '')}[{k + 1}]",
                                       math.degrees(v), "must be > 0")
            lo = self.lower_effective[k]
            if not lo - 1e-12 <= self.home[k] <= self.upper[k] + 1e-12:
                raise ProblemError(
                    f"robot.home_deg[{k + 1}]",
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
        T[:3, :3] = _rpy_matrix(self.base_rpy)
        T[:3, 3] = self.base_position
        return T

    @property
    def tool_in_flange(self) -> np.ndarray:
        """4x4 transform of the tool row (flange frame 6 to tool frame) [mm]."""
        from coordplan.kinematics.dh import dh_matrix

        t = self.tool
        return dh_matrix(t.theta_offset, t.d, t.a, t.alpha)

    @property
    def wrapping_joints(self) -> tuple[int, ...]:
        """0-based joints whose range exceeds one turn (their angle may wrap by 2 pi)."""
        return tuple(k for k in range(6) if self.upper[k] - self.lower[k] > 2 * math.pi + 1e-9)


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
    """

    pitch: float
    rows: int
    cols: int
    origin: tuple[float, float] = (0.0, 0.0)
    pin_z: float = 0.0

    def __post_init__(self) -> None:
        checks.positive("bench.pitch_mm", self.pitch)
        checks.positive_int("bench.rows", self.rows, 2, 100)
        checks.positive_int("bench.cols", self.cols, 2, 100)
        checks.vector("bench.origin_mm", self.origin, 2)
        checks.finite("bench.pin_z_mm", self.pin_z)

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


@dataclass(frozen=True)
class Sheet:
    """The flat sheet being drilled.

    Attributes:
        outline: Polygon vertices (x, y) in the world frame [mm], counter-clockwise or clockwise.
        height: World z of the sheet's top surface [mm].
        thickness: Sheet thickness [mm].
    """

    outline: tuple[tuple[float, float], ...]
    height: float
    thickness: float

    def __post_init__(self) -> None:
        if len(self.outline) < 3:
            raise ProblemError("sheet.outline_mm", len(self.outline), "needs at least 3 vertices")
        for i, p in enumerate(self.outline):
            checks.vector(f"sheet.outline_mm[{i}]", p, 2)
        if abs(self.signed_area) < 1e-6:
            raise ProblemError("sheet.outline_mm", "...", "polygon has zero area")
        checks.finite("sheet.height_mm", self.height)
        checks.positive("sheet.thickness_mm", self.thickness)

    @property
    def signed_area(self) -> float:
        """Shoelace area [mm^2]; positive when counter-clockwise."""
        pts = self.outline
        return 0.5 * sum(
            pts[i][0] * pts[(i + 1) % len(pts)][1] - pts[(i + 1) % len(pts)][0] * pts[i][1]
            for i in range(len(pts))
        )

    @property
    def normal(self) -> tuple[float, float, float]:
        """Outward (upward) unit normal of the top surface; flat sheet: +z."""
        return (0.0, 0.0, 1.0)

    def contains(self, x: float, y: float) -> bool:
        """True when (x, y) lies inside the outline (ray casting)."""
        inside = False
        pts = self.outline
        n = len(pts)
        for i in range(n):
            x1, y1 = pts[i]
            x2, y2 = pts[(i + 1) % n]
            if (y1 > y) != (y2 > y):
                xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
                if xc > x:
                    inside = not inside
        return inside

    def edge_distance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest outline edge [mm]."""
        best = math.inf
        pts = self.outline
        n = len(pts)
        for i in range(n):
            ax, ay = pts[i]
            bx, by = pts[(i + 1) % n]
            dx, dy = bx - ax, by - ay
            L2 = dx * dx + dy * dy
            t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / L2))
            best = min(best, math.hypot(x - (ax + t * dx), y - (ay + t * dy)))
        return best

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

    @property
    def head_inradius(self) -> float:
        """Inradius of the triangular head [mm]: the head covers at least this disc."""
        return self.head_side / (2.0 * math.sqrt(3.0))

    @property
    def head_circumradius(self) -> float:
        """Circumradius of the triangular head [mm]: the head lies within this disc."""
        return self.head_side / math.sqrt(3.0)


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

    @property
    def stroke_length(self) -> float:
        """One-way stroke length, approach point to the bottom [mm]."""
        return self.clearance + self.drill_depth

    @property
    def time_per_hole(self) -> float:
        """Down and up at tool_feed plus the dwell [s]."""
        return 2.0 * self.stroke_length / self.tool_feed + self.dwell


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
    """

    name: str
    robot: Robot
    bench: Bench
    sheet: Sheet
    fixture: Fixture
    process: Process

    def __post_init__(self) -> None:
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
