"""What ``coordplan check`` foresees of the process physics before any plan: the thrust, and the
sheet's deflection at the holes with the support the geometric rule allows at its worst.

Without a plan the heads are not known. The plans engage one head per hole at a time, anywhere
safe_d..max_support_d from it; the foresight puts one head at max_support_d, on the line from the
hole to the sheet's centroid, on either side, and keeps the larger deflection. It does so for the
holes farthest from the outline (where the edge helps least), at most ``FORESEE_HOLES`` of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coordplan.physics.evaluate import sheet_plate
from coordplan.physics.plate import Patch
from coordplan.physics.thrust import drilling_thrust
from coordplan.problem.job import Hole, Problem

#: Holes the foresight evaluates, the farthest from the outline first [-] (assumption: keeps
#: ``coordplan check`` within seconds on the 1000-hole job).
FORESEE_HOLES = 6


@dataclass(frozen=True)
class Foresight:
    """The thrust and the foreseen worst deflection.

    Attributes:
        thrust: Drilling thrust [N] (the largest over the holes' diameters).
        deflection: Largest foreseen deflection under it [mm].
        slope: The sheet's slope there [rad].
        hole: Where.
        holes: How many holes were looked at.
    """

    thrust: float
    deflection: float
    slope: float
    hole: str
    holes: int


def foresee(problem: Problem) -> Foresight:
    """The foresight of ``problem`` (its holes, sheet and workcell)."""
    wc = problem.workcell
    ps = wc.physics
    sheet = problem.sheet
    thrust = max(drilling_thrust(ps.drill, ps.material, h.diameter or wc.process.hole_diameter,
                                 wc.process.tool_feed, ps.thrust).force for h in problem.job.holes)
    centre = np.asarray(sheet.polygon.centroid.coords[0])
    holes = sorted(problem.job.holes, key=lambda h: (-sheet.edge_distance(h.x, h.y), h.id))[:FORESEE_HOLES]
    r = wc.process.max_support_d
    cases: list[tuple[Hole, Patch]] = []
    for h in holes:
        xy = np.array([h.x, h.y])
        d = centre - xy
        u = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-9 else np.array([1.0, 0.0])
        for sign in (1.0, -1.0):
            c = xy + sign * r * u
            if sheet.contains(float(c[0]), float(c[1])):
                cases.append((h, Patch(len(cases), (float(c[0]), float(c[1])), wc.fixture.head_side, 0.0)))
    plate = sheet_plate(problem, ps, [p for _, p in cases])
    worst = (-math.inf, 0.0, "")
    for h, patch in cases:
        resp = plate.solver((patch,)).point((h.x, h.y), thrust)
        if resp.deflection > worst[0]:
            worst = (resp.deflection, resp.slope, h.id)
    return Foresight(thrust, max(worst[0], 0.0), worst[1], worst[2], len(holes))


def foresight_lines(problem: Problem) -> list[str]:
    """``coordplan check``'s physics lines."""
    ps = problem.workcell.physics
    f = foresee(problem)
    tol = ps.tolerances
    beyond = " (beyond the tolerance: a plan would need closer heads)" if f.deflection > tol.sheet_deflection else ""
    source = "given" if ps.thrust is not None else f"{ps.drill.spindle_speed * 60:g} rpm, {ps.material.name}"
    return [f"physics   thrust {f.thrust:.1f} N ({source}); foreseen worst deflection {f.deflection:.3f} mm, slope "
            f"{math.degrees(f.slope):.2f} deg at {f.hole} (one head {problem.workcell.process.max_support_d:g} mm "
            f"away, {f.holes} holes looked at; tolerance {tol.sheet_deflection:g} mm){beyond}"]


__all__ = ["FORESEE_HOLES", "Foresight", "foresee", "foresight_lines"]
