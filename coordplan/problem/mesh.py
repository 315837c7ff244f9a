"""A sheet's top surface from a triangulated mesh file (STL, OBJ or PLY, in mm), read with trimesh.

The mesh is the sheet's top surface as CAD exports it: a height field over the sheet (every
triangle faces up once oriented; no two triangles over the same point). The sheet's thickness
comes from the job file, its outline from the mesh's boundary seen from above (or the job file).

The mesh is the truth for the heights of the holes (a hole without ``z_mm`` lies on it) and for
the validator's collision pass. The planners need a smooth surface (the NLP's clearance rows and
the IK differentiate it), so :func:`load_mesh` also fits the polynomial surface of lowest degree
(up to MAX_MESH_FIT_DEGREE) whose heights are within the fit tolerance of every vertex; the
surface normals at the holes come from that fit (a facet's normal is off the CAD surface's by up
to half the angle between neighbouring facets; the fit is not).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from coordplan.errors import ProblemError
from coordplan.problem.surface import SurfaceFit, fit_surface

if TYPE_CHECKING:
    import matplotlib.tri as mtri

#: Highest polynomial degree fitted to a mesh [-] (a cylinder of radius 3 m over +-0.5 m needs 4:
#: the y^4 / (8 R^3) term is 0.3 mm; degree 6 leaves 0.01 mm).
MAX_MESH_FIT_DEGREE = 6
#: The smooth fit's largest residual against the mesh's vertices [mm] (assumption: a fifth of the
#: aerospace position tolerance, so the fit adds little to a hole's error budget).
MESH_FIT_TOLERANCE_MM = 0.02
#: A facet seen from above must have at least this area [mm^2] (smaller: degenerate, skipped).
MIN_FACET_AREA_MM2 = 1e-9


@dataclass(frozen=True, eq=False)
class MeshSurface:
    """A triangulated top surface.

    Attributes:
        vertices: (n, 3) world x, y, z [mm].
        faces: (m, 3) vertex indices, counter-clockwise seen from above [-].
        source: The file it was read from ("" when built in code).
        fit: The smooth polynomial surface fitted to the vertices, with its residual.
    """

    vertices: np.ndarray
    faces: np.ndarray
    source: str
    fit: SurfaceFit

    @functools.cached_property
    def _tri(self) -> mtri.Triangulation:
        import matplotlib.tri as mtri

        return mtri.Triangulation(self.vertices[:, 0], self.vertices[:, 1], self.faces)

    @functools.cached_property
    def _interp(self) -> mtri.LinearTriInterpolator:
        import matplotlib.tri as mtri

        return mtri.LinearTriInterpolator(self._tri, self.vertices[:, 2])

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """The mesh's height over (x, y) [mm] (linear on each facet, matplotlib.tri); NaN off it."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        z = self._interp(x.ravel(), y.ravel())
        return np.ma.filled(z.astype(float), np.nan).reshape(x.shape)

    def facet_normal(self, x: float, y: float) -> np.ndarray:
        """Upward unit normal of the facet over (x, y) [-] (NaN off the mesh)."""
        f = int(np.asarray(self._tri.get_trifinder()(np.array([float(x)]), np.array([float(y)])))[0])
        if f < 0:
            return np.full(3, np.nan)
        p, q, r = self.vertices[self.faces[f]]
        n = np.cross(q - p, r - p)
        return n / np.linalg.norm(n)

    def outline(self) -> tuple[tuple[float, float], ...]:
        """The mesh's boundary seen from above, counter-clockwise [mm]."""
        E = np.sort(np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]]), axis=1)
        uniq, count = np.unique(E, axis=0, return_counts=True)
        edges = uniq[count == 1]
        nxt: dict[int, list[int]] = {}
        for i, j in edges:
            nxt.setdefault(int(i), []).append(int(j))
            nxt.setdefault(int(j), []).append(int(i))
        if any(len(v) != 2 for v in nxt.values()):
            raise ProblemError("sheet.mesh", self.source, "its boundary is not one simple loop")
        start = int(edges[0][0])
        loop, prev, cur = [start], -1, start
        while True:
            a, b = nxt[cur]
            step = a if a != prev else b
            if step == start:
                break
            loop.append(step)
            prev, cur = cur, step
        if len(loop) != len(nxt):
            raise ProblemError("sheet.mesh", self.source, "its boundary has more than one loop (holes or pieces)")
        P = self.vertices[loop, :2]
        # Drop vertices on straight runs of the boundary (a grid mesh has many).
        keep = []
        for k in range(len(P)):
            u, v = P[k] - P[k - 1], P[(k + 1) % len(P)] - P[k]
            if abs(u[0] * v[1] - u[1] * v[0]) > 1e-9 * (np.linalg.norm(u) * np.linalg.norm(v) + 1e-30):
                keep.append(k)
        P = P[keep]
        area = 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])
        if area < 0:
            P = P[::-1]
        return tuple((float(x), float(y)) for x, y in P)


def mesh_from_arrays(vertices: np.ndarray, faces: np.ndarray, tolerance: float, source: str = "") -> MeshSurface:
    """A MeshSurface from vertex and face arrays: faces turned to face up, checked to be a height
    field, and the smooth surface fitted within ``tolerance`` [mm].

    Raises:
        ProblemError: naming the mesh when a facet faces sideways or overlaps another seen from
            above, or when no polynomial of degree <= MAX_MESH_FIT_DEGREE is within ``tolerance``.
    """
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=int).copy()
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise ProblemError("sheet.mesh", source, "needs triangles (vertices (n, 3), faces (m, 3))")
    if not np.all(np.isfinite(V)):
        raise ProblemError("sheet.mesh", source, "has non-finite vertices")
    T = V[F]
    n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    area_xy = 0.5 * n[:, 2]
    flip = area_xy < 0
    F[flip] = F[flip][:, ::-1]
    area_xy = np.abs(area_xy)
    keep = area_xy > MIN_FACET_AREA_MM2
    if not np.all(keep):
        bad = int(np.where(~keep)[0][0])
        raise ProblemError("sheet.mesh", source, f"facet {bad} stands on its edge seen from above: the mesh must be "
                           "the sheet's top surface, a height field")
    # A height field: the facets' areas seen from above add up to the area of the outline.
    mesh = MeshSurface(V, F, source, dataclasses.replace(fit_surface(V, tolerance, MAX_MESH_FIT_DEGREE), of="mesh vertices"))
    outline = np.asarray(mesh.outline())
    out_area = 0.5 * abs(np.sum(outline[:, 0] * np.roll(outline[:, 1], -1) - np.roll(outline[:, 0], -1) * outline[:, 1]))
    if abs(area_xy.sum() - out_area) > 1e-6 * out_area:
        raise ProblemError("sheet.mesh", source, f"facets overlap seen from above ({area_xy.sum():.0f} mm^2 of facets "
                           f"over {out_area:.0f} mm^2): the mesh must be the sheet's top surface, a height field")
    if mesh.fit.max_residual > tolerance:
        worst = int(np.argmax(np.abs(mesh.fit.surface.height(V[:, 0], V[:, 1]) - V[:, 2])))
        raise ProblemError("sheet.mesh", source,
                           f"no smooth surface of degree <= {MAX_MESH_FIT_DEGREE} lies within {tolerance:g} mm of it "
                           f"(best: {mesh.fit.describe()}; worst at ({V[worst, 0]:.1f}, {V[worst, 1]:.1f}) mm)")
    return mesh


def load_mesh(path: str | Path, tolerance: float = MESH_FIT_TOLERANCE_MM) -> MeshSurface:
    """Read an STL, OBJ or PLY mesh of the sheet's top surface [mm] with trimesh.

    Args:
        path: The mesh file.
        tolerance: Largest residual of the smooth fit [mm] (the process position tolerance).

    Raises:
        ProblemError: naming the file, when it cannot be read or is not a height field.
    """
    import trimesh

    path = Path(path)
    if not path.exists():
        raise ProblemError("sheet.mesh", str(path), "not found")
    if path.suffix.lower() not in (".stl", ".obj", ".ply"):
        raise ProblemError("sheet.mesh", str(path), "must be an STL, OBJ or PLY file")
    try:
        m = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # trimesh raises many kinds  # noqa: BLE001
        raise ProblemError("sheet.mesh", str(path), f"cannot be read: {exc}") from None
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise ProblemError("sheet.mesh", str(path), "holds no triangles")
    return mesh_from_arrays(np.asarray(m.vertices), np.asarray(m.faces), tolerance, str(path))


__all__ = ["MAX_MESH_FIT_DEGREE", "MESH_FIT_TOLERANCE_MM", "MeshSurface", "load_mesh", "mesh_from_arrays"]
