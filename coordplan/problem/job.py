"""The job (holes to drill, in order) and the Problem = workcell + job."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from coordplan.errors import ProblemError
from coordplan.problem import checks
from coordplan.problem.workcell import Sheet, Workcell

#: How far from 1 a hole table's normal may be [-] (CAD tables print 4-6 decimals).
UNIT_NORMAL_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Hole:
    """One hole to drill.

    Attributes:
        id: Unique name of the hole.
        x: World x [mm].
        y: World y [mm].
        z: World z of the sheet surface at the hole [mm]; None: the sheet's height.
        diameter: Hole diameter [mm]; None: the process default.
        normal: Outward unit normal of the sheet at the hole, as CAD exports it (i, j, k) [-];
            None: the sheet surface's normal. Stored exactly unit.
    """

    id: str
    x: float
    y: float
    z: float | None = None
    diameter: float | None = None
    normal: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id.strip():
            raise ProblemError("holes[].id", self.id, "must be a non-empty string")
        checks.finite(f"holes[{self.id}].x_mm", self.x)
        checks.finite(f"holes[{self.id}].y_mm", self.y)
        if self.z is not None:
            checks.finite(f"holes[{self.id}].z_mm", self.z)
        if self.diameter is not None:
            checks.positive(f"holes[{self.id}].diameter_mm", self.diameter)
        if self.normal is not None:
            n = checks.vector(f"holes[{self.id}].normal", self.normal, 3)
            length = math.sqrt(sum(c * c for c in n))
            if abs(length - 1.0) > UNIT_NORMAL_TOLERANCE:
                raise ProblemError(f"holes[{self.id}].normal", list(n),
                                   f"is not a unit vector (length {length:.6f}; allowed 1 +- {UNIT_NORMAL_TOLERANCE:g})")
            if n[2] <= 0.0:
                raise ProblemError(f"holes[{self.id}].normal", list(n),
                                   "points down or sideways: the outward normal of a sheet drilled from above has k > 0")
            object.__setattr__(self, "normal", tuple(float(c) / length for c in n))


class Order(enum.Enum):
    """Who decides the drilling order."""

    KEEP = "keep"
    """The order of the hole table (the paper's and the real plans' jobs say so)."""
    OPTIMIZE = "optimize"
    """coordplan sequences the holes (coordplan.sequence; the default)."""


@dataclass(frozen=True)
class Job:
    """What to drill.

    Attributes:
        name: Job name.
        holes: Holes in the hole table's order.
        sheet: The job's sheet; None: the workcell's default sheet.
        description: Free text (how the problem was made).
        order: Keep the table's order, or let coordplan sequence the holes (default).
    """

    name: str
    holes: tuple[Hole, ...]
    sheet: Sheet | None = None
    description: str = ""
    order: Order = Order.OPTIMIZE

    def __post_init__(self) -> None:
        if not self.holes:
            raise ProblemError("holes", [], "the hole list is empty")
        if not isinstance(self.order, Order):
            raise ProblemError("order", self.order, "must be 'keep' or 'optimize'")
        seen: set[str] = set()
        for h in self.holes:
            if h.id in seen:
                raise ProblemError(f"holes[{h.id}].id", h.id, "duplicate hole id")
            seen.add(h.id)


@dataclass(frozen=True)
class Problem:
    """A workcell and a job: everything a planner needs.

    Attributes:
        workcell: The cell.
        job: The holes.
        source: Path of the file the job came from ("" when built in code).
    """

    workcell: Workcell
    job: Job
    source: str = ""

    def __post_init__(self) -> None:
        p = self.workcell.process
        sheet = self.sheet
        if p.drill_depth <= sheet.thickness + p.position_tolerance:
            # A stroke ends drill_depth below the top surface, within the position tolerance: not
            # past the underside, the hole is blind (stop 39: a 4 mm sheet with the default 2.5 mm
            # depth was planned and validated).
            where = "the job's" if self.job.sheet is not None else "the workcell's"
            raise ProblemError("process.drill_depth_mm", p.drill_depth,
                               f"does not drill through the sheet: {where} sheet.thickness_mm is "
                               f"{sheet.thickness:g} mm; the stroke must end more than "
                               f"process.position_tolerance_mm ({p.position_tolerance:g}) below the underside")
        for h in self.job.holes:
            if not sheet.contains(h.x, h.y):
                raise ProblemError(f"holes[{h.id}]", (h.x, h.y), "lies off the sheet outline")
            d = sheet.edge_distance(h.x, h.y)
            # A supporting head lies within max_support_d of the hole and edge_margin inside the edge.
            need = p.edge_margin - p.max_support_d
            if d < max(need, p.hole_diameter / 2.0):
                raise ProblemError(
                    f"holes[{h.id}]", (h.x, h.y),
                    f"is {d:.1f} mm from the sheet edge; a head cannot be placed within "
                    f"{p.max_support_d:g} mm of it at {p.edge_margin:g} mm from the edge",
                )
        for h in self.job.holes:
            if h.z is not None and (sheet.mesh is not None or sheet.shape is not None):
                off = h.z - sheet.top_height(h.x, h.y)
                if abs(off) > p.position_tolerance:
                    raise ProblemError(f"holes[{h.id}].z_mm", h.z,
                                       f"lies {off:+.3f} mm off the sheet's top surface (tolerance {p.position_tolerance:g} mm)")
            if h.normal is not None:
                ang = math.acos(min(1.0, float(np.dot(h.normal, sheet.normal_at(h.x, h.y)))))
                if ang > p.normal_agreement:
                    raise ProblemError(f"holes[{h.id}].normal", list(h.normal),
                                       f"is {math.degrees(ang):.2f} deg from the sheet surface's normal there "
                                       f"(process.normal_agreement_deg = {math.degrees(p.normal_agreement):g})")
        # Two holes closer than min_hole_spacing cannot be told apart by the drill (scipy's k-d
        # tree finds the pairs; the first in the table's order is named: the later hole, from the
        # earlier one).
        from scipy.spatial import cKDTree

        holes = self.job.holes
        xy = np.array([[h.x, h.y] for h in holes], dtype=float).reshape(-1, 2)
        close = [(j, i) for i, j in cKDTree(xy).query_pairs(p.min_hole_spacing, output_type="ndarray").tolist()
                 if math.hypot(*(xy[j] - xy[i])) < p.min_hole_spacing]
        if close:
            j, i = min(close)
            raise ProblemError(
                f"holes[{holes[j].id}]", (holes[j].x, holes[j].y),
                f"is {math.hypot(*(xy[j] - xy[i])):.2f} mm from hole {holes[i].id}, closer than "
                f"process.min_hole_spacing_mm ({p.min_hole_spacing:g})",
            )

    @property
    def sheet(self) -> Sheet:
        """The sheet in use: the job's own, else the workcell's."""
        return self.job.sheet if self.job.sheet is not None else self.workcell.sheet

    @property
    def name(self) -> str:
        """The job's name."""
        return self.job.name

    def hole_z(self, hole: Hole) -> float:
        """World z of the sheet's top surface at ``hole`` [mm]: the table's, else the surface's
        (a mesh sheet: the mesh's)."""
        return self.sheet.top_height(hole.x, hole.y) if hole.z is None else hole.z

    def hole_normal(self, hole: Hole) -> np.ndarray:
        """Outward unit normal at ``hole`` [-] (the drill axis is its opposite): the hole table's,
        else the sheet surface's."""
        if hole.normal is not None:
            return np.asarray(hole.normal, dtype=float)
        return self.sheet.normal_at(hole.x, hole.y)
