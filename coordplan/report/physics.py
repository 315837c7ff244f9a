"""The report's process physics: a per-hole table and the sheet's deflection map at the worst hole.

The map is computed again from plan.json alone (the plate's material, thickness, edge and mesh size
are in its ``physics.model``; the heads, holes and thrusts in the plan), with the same plate model
the planner used (coordplan.physics.plate).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402

from coordplan.physics.evaluate import engaged_patches  # noqa: E402
from coordplan.physics.plate import Plate  # noqa: E402
from coordplan.planfile.model import PlanFile  # noqa: E402
from coordplan.problem.physics import GRAVITY_MM_S2, EdgeSupport, Material  # noqa: E402

#: The figure's file name and its caption.
FIGURE = ("fig_physics.png", "the sheet's deflection at the worst hole (under the thrust and its weight), with the "
                             "engaged heads' cups and the hole; the colour scale in mm, down positive")
HEAD = ("hole", "thrust [N]", "sheet deflection [mm]", "sheet slope [deg]", "sag [mm]", "arm axial [mm]",
        "arm lateral [mm]", "normality [deg]", "heads (force N, cup margin)", "ok")


def physics_rows(plan: PlanFile) -> list[tuple[Any, ...]]:
    """One row per hole (degrees for people)."""
    ph = plan.physics
    if ph is None:
        return []
    rows = []
    for h in ph.holes:
        heads = ", ".join(f"{c.support}: {c.reaction_n:.0f} N, " + ("-" if c.margin is None else f"{c.margin:.1f}")
                          for c in h.heads) or "-"
        rows.append((h.id, f"{h.thrust_n:.1f}", f"{h.sheet_deflection_mm:.3f}", f"{math.degrees(h.sheet_slope_rad):.3f}",
                     f"{h.gravity_sag_mm:.3f}", f"{h.arm_axial_mm:.3f}", f"{h.arm_lateral_mm:.3f}",
                     f"{math.degrees(h.normality_error_rad):.3f}", heads, "yes" if h.ok else "NO"))
    return rows


def physics_lines(plan: PlanFile) -> list[str]:
    """The worst figures in a few lines."""
    ph = plan.physics
    if ph is None:
        return []
    w, t = ph.worst, ph.tolerances
    norm = "not checked" if t.normality_rad is None else f"{math.degrees(t.normality_rad):g} deg"
    lines = [f"sheet deflection under the thrust: at most {w.sheet_deflection_mm:.3f} mm ({w.sheet_deflection_hole}); "
             f"tolerance {t.sheet_deflection_mm:g} mm",
             f"normality error (sheet slope + arm tilt): at most {math.degrees(w.normality_error_rad):.3f} deg "
             f"({w.normality_error_hole}); tolerance {norm}",
             f"arm's give across the drill axis: at most {w.arm_lateral_mm:.3f} mm ({w.arm_lateral_hole})",
             f"gravity sag at a hole: at most {w.gravity_sag_mm:.3f} mm ({w.gravity_sag_hole})",
             "cups: " + ("none had to pull" if w.cup_margin is None else
                         f"smallest margin {w.cup_margin:.2f} ({w.cup_margin_hole})"),
             f"model: {ph.model.plate}; {ph.model.unknowns} unknowns, {ph.model.support_sets} support sets; "
             f"limits: {ph.model.limits}"]
    return lines


def deflection_map(plan: PlanFile, out: Path) -> None:
    """Draw the sheet's deflection at the worst hole (thrust and weight) to ``out`` (PNG)."""
    ph = plan.physics
    assert ph is not None and plan.sheet is not None, "the map needs the plan's physics and sheet blocks"
    m = ph.model
    plate = Plate([tuple(p) for p in plan.sheet.outline], m.thickness_mm,  # type: ignore[misc]
                  Material(youngs_modulus=m.youngs_modulus_mpa, poisson=m.poisson, density=m.density_kg_m3 * 1e-12),
                  EdgeSupport(m.edge), m.mesh_size_mm, GRAVITY_MM_S2)
    hid = ph.worst.sheet_deflection_hole
    hole = next(h for h in plan.holes if h.id == hid)
    figures = next(h for h in ph.holes if h.id == hid)
    patches = engaged_patches(plan, hole, plan.fixture.head_side_mm)
    solver = plate.solver(patches)
    xy = (float(hole.position[0]), float(hole.position[1]))
    w = solver.point_field(xy, figures.thrust_n) + solver.gravity_field()
    mesh = plate.mesh
    fig, ax = plt.subplots(figsize=(8.0, 6.0))
    tri = Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
    pc = ax.tripcolor(tri, w, shading="gouraud", cmap="viridis")
    fig.colorbar(pc, ax=ax, label="deflection [mm], down positive")
    ax.tricontour(tri, w, levels=10, colors="white", linewidths=0.4)
    from coordplan.fixture.cup import corners

    for p in patches:
        c = corners(np.asarray(p.centre), p.side, p.yaw)
        ax.fill(c[:, 0], c[:, 1], facecolor="none", edgecolor="red", linewidth=1.5)
        ax.annotate(f"head {p.support}", p.centre, color="red", fontsize=8, ha="center")
    others = np.array([h.position[:2] for h in plan.holes])
    ax.plot(others[:, 0], others[:, 1], ".", color="0.8", markersize=2)
    ax.plot(*xy, "x", color="red", markersize=9)
    ax.set_title(f"{plan.problem.name}: {hid}, {figures.sheet_deflection_mm:.3f} mm under {figures.thrust_n:.0f} N "
                 f"(+ {figures.gravity_sag_mm:.3f} mm sag); edge {m.edge}", fontsize=9)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    fig.tight_layout()
    fig.savefig(out, dpi=110, format="png")
    plt.close(fig)


__all__ = ["FIGURE", "HEAD", "deflection_map", "physics_lines", "physics_rows"]
