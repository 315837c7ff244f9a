"""The sheet's surface as the plan file gives it (flat, a polynomial, or a triangle mesh): its
height and normal at a point."""

from __future__ import annotations

from typing import Any

import numpy as np

from coordplan.planfile.model import Mesh, SheetInfo, Surface
from coordplan.planfile.surface import polynomial_height
from coordplan.validator.common import require

#: Cell size of the triangulated top surface of a curved sheet [mm] (a 5 m radius sags 0.06 mm
#: over 25 mm, far inside every tolerance).
SURFACE_CELL_MM = 25.0


def _poly_height(surf: Surface, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The polynomial in the file (coordplan.planfile.surface: the format's definition) [mm]."""
    return polynomial_height(require(surf.centre_mm, "sheet.surface.centre_mm"),
                             require(surf.scale_mm, "sheet.surface.scale_mm"), surf.degree, surf.coefficients_mm, x, y)


def mesh_arrays(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(mesh.vertices_mm, dtype=float), np.asarray(mesh.faces, dtype=int)


_MESHES: dict[int, tuple[Mesh, Any, Any, np.ndarray, np.ndarray]] = {}


def _mesh_lookup(mesh: Mesh) -> tuple[Any, Any, np.ndarray, np.ndarray]:
    """The file's mesh as a matplotlib triangulation with its linear interpolator of z (point
    location by trapezoid map), its faces and vertices; cached for the mesh being validated."""
    import matplotlib.tri as mtri

    hit = _MESHES.get(id(mesh))
    if hit is None or hit[0] is not mesh:
        V, F = mesh_arrays(mesh)
        tri = mtri.Triangulation(V[:, 0], V[:, 1], F)
        _MESHES.clear()
        hit = _MESHES[id(mesh)] = (mesh, tri, mtri.LinearTriInterpolator(tri, V[:, 2]), F, V)
    return hit[1:]


def surface_height(sheet: SheetInfo, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
    """The sheet's top z at (x, y) [mm]: the mesh's where the file has one (NaN off it), else the
    polynomial's."""
    if sheet.mesh is not None:
        _, interp, _, _ = _mesh_lookup(sheet.mesh)
        xs, ys = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        z = interp(xs.ravel(), ys.ravel())
        return np.ma.filled(z.astype(float), np.nan).reshape(xs.shape)
    return _poly_height(sheet.surface, np.asarray(x, dtype=float), np.asarray(y, dtype=float))


def surface_normal(sheet: SheetInfo, x: float, y: float, h: float = 1e-3) -> np.ndarray:
    """Outward unit normal of the sheet's top at (x, y).

    A mesh: the area-weighted mean of the normals of the facet over (x, y) and of every facet
    sharing a vertex with it (a facet's own normal is off the surface's by up to half the angle
    between neighbours; the ring around it averages that out). Else by central differences of the
    polynomial (step ``h`` mm).
    """
    if sheet.mesh is not None:
        tri, _, F, V = _mesh_lookup(sheet.mesh)
        f = int(tri.get_trifinder()(np.array([float(x)]), np.array([float(y)]))[0])
        if f < 0:
            return np.full(3, np.nan)
        ring = np.where(np.isin(F, F[f]).any(axis=1))[0]
        T = V[F[ring]]
        n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])  # length = twice the area
        n = np.where(n[:, 2:3] < 0, -n, n).sum(axis=0)
        return n / np.linalg.norm(n)
    gx = float(surface_height(sheet, x + h, y) - surface_height(sheet, x - h, y)) / (2 * h)
    gy = float(surface_height(sheet, x, y + h) - surface_height(sheet, x, y - h)) / (2 * h)
    n = np.array([-gx, -gy, 1.0])
    return n / np.linalg.norm(n)


def is_flat(sheet: SheetInfo) -> bool:
    return sheet.mesh is None and all(c == 0.0 for c in sheet.surface.coefficients_mm[1:])
