"""TCP waypoints from the holes: lift point, approach, drill stroke, transfers.

The drill path visits, in order: lift point L_1 (``lift`` above A_1) -> straight down to the
approach A_1 -> down the stroke to the bottom B_1 -> back up the
same stroke to A_1 -> (straight line at approach height) -> A_2 -> ... -> B_N -> A_N. The way back
up a stroke re-uses the configurations of the way down, so it is not a separate set of waypoints:
``prev[w]`` names the waypoint the robot comes from when it reaches ``w`` (the first transfer
waypoint after hole i comes from A_i, not from B_i).

The moves from home to the first lift point and from the last lift point back home are
joint-space moves, not TCP lines (the home pose points the arm away from the bench, so a straight
TCP line from home to a hole passes under the base axis, where J1 would have to turn by 180 deg
within a few millimetres); :mod:`coordplan.manipulator.home` makes them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from coordplan.errors import ProblemError
from coordplan.problem.job import Problem

if TYPE_CHECKING:
    from coordplan.problem.surface import PolySurface


class Kind(enum.IntEnum):
    """What a waypoint is for; decides which constraints hold there."""

    APPROACH = 2
    """Approach point above a hole (drill axis normal to the sheet)."""
    STROKE = 3
    """Inside a drill stroke (drill axis normal to the sheet)."""
    BOTTOM = 4
    """Bottom of a stroke, drill depth below the surface (drill axis normal to the sheet)."""
    TRANSFER = 5
    """Between two approach points at approach height (drill axis within the transfer cone)."""


#: Kinds where the drill axis must be normal to the sheet.
DRILL_KINDS = frozenset({Kind.APPROACH, Kind.STROKE, Kind.BOTTOM})


class SegmentKind(str, enum.Enum):
    """What a stretch of the robot's motion is (a str, so it reads and writes as its value)."""

    HOME_MOVE = "home-move"
    TRANSFER = "transfer"
    STROKE = "stroke"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class WaypointSettings:
    """How the TCP path is sampled.

    Attributes:
        spacing: Largest distance between consecutive waypoints on transfers [mm].
        stroke_spacing: Largest distance between waypoints along a stroke [mm].
        lift: Height of the lift points above the first and last approach points [mm]
            (assumption: 50 mm keeps the joint-space home moves clear of the sheet).
    """

    spacing: float = 10.0
    stroke_spacing: float = 2.5
    lift: float = 50.0

    def __post_init__(self) -> None:
        for name in ("spacing", "stroke_spacing", "lift"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ProblemError(f"settings.{name}_mm", v, "must be > 0")


@dataclass(frozen=True)
class Segment:
    """A stretch of the motion between two waypoints (inclusive).

    Attributes:
        kind: Stroke or transfer (the straight descent from L_1 and ascent to L_N are transfers);
            home moves are joint-space moves outside the waypoints.
        start: First waypoint index.
        end: Last waypoint index.
        hole: Index of the hole (stroke), or of the hole the transfer leaves (-1 for the descent).
        length: TCP path length [mm] (a stroke: one way down).
    """

    kind: SegmentKind
    start: int
    end: int
    hole: int
    length: float


@dataclass(frozen=True)
class Waypoints:
    """Every waypoint of the TCP path.

    Attributes:
        positions: (W, 3) TCP targets in the world frame [mm].
        normals: (W, 3) sheet outward normal at each waypoint (drill axis = -normal).
        kinds: Kind of each waypoint.
        holes: Hole index of each waypoint (-1 where none).
        prev: Waypoint the robot comes from (-1 for the first).
        segments: The segment table in motion order.
        hole_ids: The holes' ids, by hole index.
    """

    positions: np.ndarray
    normals: np.ndarray
    kinds: tuple[Kind, ...]
    holes: np.ndarray
    prev: tuple[int, ...]
    segments: tuple[Segment, ...]
    hole_ids: tuple[str, ...]

    @property
    def count(self) -> int:
        """Number of waypoints W."""
        return len(self.kinds)

    def label(self, w: int) -> str:
        """Human name of waypoint ``w``, e.g. ``waypoint 17 (stroke of hole H3)``."""
        k = self.kinds[w]
        h = int(self.holes[w])
        what = {Kind.APPROACH: "approach", Kind.STROKE: "stroke", Kind.BOTTOM: "bottom",
                Kind.TRANSFER: "transfer"}[k]
        if h >= 0:
            rel = "after hole" if k == Kind.TRANSFER else "of hole"
            return f"waypoint {w} ({what} {rel} {self.hole_ids[h]})"
        return f"waypoint {w} (lift point above hole {self.hole_ids[0]})"


def _line(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    """Interior points of the segment a-b, at most ``spacing`` apart (a and b excluded)."""
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
    return np.array([a + (b - a) * (i / n) for i in range(1, n)]).reshape(-1, 3)


def _over_surface(points: np.ndarray, a: np.ndarray, b: np.ndarray, surface: PolySurface) -> np.ndarray:
    """Transfer points a-b kept as high above a curved surface as their ends: each point's height
    above the surface is interpolated between the ends' (never below the straight line; a flat
    sheet: the straight line itself). Over a crowned skin the chord between two approach points
    dips towards the surface (500 mm apart on a 3 m radius: 10 mm), this lifts it back."""
    if len(points) == 0:
        return points
    ha = float(a[2] - surface.height(a[0], a[1]))
    hb = float(b[2] - surface.height(b[0], b[1]))
    L2 = float((b - a) @ (b - a))
    f = np.clip((points - a) @ (b - a) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(points))
    want = np.asarray(surface.height(points[:, 0], points[:, 1]), dtype=float) + (1 - f) * ha + f * hb
    out = points.copy()
    out[:, 2] = np.maximum(points[:, 2], want)
    return out


def build_waypoints(problem: Problem, settings: WaypointSettings = WaypointSettings(),
                    min_points: dict[int, int] | None = None) -> Waypoints:
    """Sample the drill path of ``problem`` (see the module docstring); ``min_points``: at least
    that many interior points on the transfer to hole i (a joint-space transfer's waypoints follow
    its joint distance, manipulator/transfers.py)."""
    proc = problem.workcell.process
    sheet = problem.sheet
    pos: list[np.ndarray] = []
    kinds: list[Kind] = []
    holes: list[int] = []
    prev: list[int] = []
    segments: list[Segment] = []

    def add(p: np.ndarray, kind: Kind, hole: int, came_from: int) -> int:
        pos.append(np.asarray(p, dtype=float))
        kinds.append(kind)
        holes.append(hole)
        prev.append(came_from)
        return len(pos) - 1

    first = problem.job.holes[0]
    n0 = problem.hole_normal(first)
    a0 = np.array([first.x, first.y, problem.hole_z(first)]) + proc.clearance * n0
    last = add(a0 + settings.lift * n0, Kind.TRANSFER, -1, -1)
    from_p: np.ndarray = a0 + settings.lift * n0
    normal = n0
    for i, h in enumerate(problem.job.holes):
        surface = np.array([h.x, h.y, problem.hole_z(h)])
        normal = problem.hole_normal(h)
        a = surface + proc.clearance * normal
        bottom = surface - proc.drill_depth * normal
        seg_start = last
        spacing = settings.spacing
        if min_points and min_points.get(i, 0) > 0:
            spacing = min(spacing, float(np.linalg.norm(a - from_p)) / (min_points[i] + 1) * (1 - 1e-9))
        for p in _over_surface(_line(from_p, a, spacing), from_p, a, sheet.surface):
            last = add(p, Kind.TRANSFER, i - 1, last)
        w_a = add(a, Kind.APPROACH, i, last)
        segments.append(Segment(SegmentKind.TRANSFER, seg_start, w_a, i - 1, float(np.linalg.norm(a - from_p))))
        last = w_a
        for p in _line(a, bottom, settings.stroke_spacing):
            last = add(p, Kind.STROKE, i, last)
        w_b = add(bottom, Kind.BOTTOM, i, last)
        segments.append(Segment(SegmentKind.STROKE, w_a, w_b, i, float(np.linalg.norm(bottom - a))))
        last, from_p = w_a, a  # back up the same stroke
    seg_start = last
    lift_end = from_p + settings.lift * normal
    for p in _line(from_p, lift_end, settings.spacing):
        last = add(p, Kind.TRANSFER, len(problem.job.holes) - 1, last)
    n_holes = len(problem.job.holes)
    w_l = add(lift_end, Kind.TRANSFER, n_holes - 1, last)
    segments.append(Segment(SegmentKind.TRANSFER, seg_start, w_l, n_holes - 1, settings.lift))
    P = np.array(pos)
    # Drill waypoints use their hole's normal; transfers the surface's normal under them.
    normals = np.array([sheet.normal_at(p[0], p[1]) for p in P])
    for w, (k, hi) in enumerate(zip(kinds, holes)):
        if k in DRILL_KINDS:
            normals[w] = problem.hole_normal(problem.job.holes[hi])
    return Waypoints(
        positions=P,
        normals=normals,
        kinds=tuple(kinds),
        holes=np.array(holes, dtype=int),
        prev=tuple(prev),
        segments=tuple(segments),
        hole_ids=tuple(h.id for h in problem.job.holes),
    )


def segment_waypoints(wps: Waypoints, seg: Segment) -> list[int]:
    """Waypoint indices along a segment, in motion order (start and end included)."""
    chain = [seg.end]
    while chain[-1] != seg.start:
        chain.append(wps.prev[chain[-1]])
        if chain[-1] < 0:  # pragma: no cover - structure error
            raise RuntimeError("segment end does not lead back to its start")
    return chain[::-1]
