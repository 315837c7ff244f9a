"""What the arm must clear, built from the plan file: the sheet (tiles of a flat outline, a curved
sheet's mesh), the bench, and each agent's solids over its engaged windows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np

from coordplan.planfile.model import PlanFile, SheetInfo
from coordplan.validator.common import MissingField, require
from coordplan.validator.geometry import (
    _cross2,
    _hull_xy,
    _in_triangle,
    _inside,
    _is_convex,
    convex,
    cup_corners,
    prism,
    segment_placement,
)
from coordplan.validator.surface import SURFACE_CELL_MM, is_flat, mesh_arrays, surface_height, surface_normal


@dataclass
class Obstacle:
    name: str
    shape: coal.ShapeBase
    placement: coal.Transform3s
    top: float  # highest z of the obstacle [mm]
    window: tuple[float, float] = (-math.inf, math.inf)  # when it is there [s]
    xy: tuple[float, float, float] | None = None  # a circle (x, y, radius) holding it from above [mm]
    poly: np.ndarray | None = None  # or its outline from above (a prism's), (n, 2) [mm]
    axis: tuple[np.ndarray, np.ndarray, float] | None = None  # a capsule's axis ends and radius [mm]
    plane: tuple[np.ndarray, float] | None = None  # (n, c): the obstacle lies in n.x <= c [-, mm]
    group: str = ""  # obstacles checked together (same kind and window)


#: Side of the tiles a curved sheet's surface is cut into for the lower bounds [mm].
SHEET_TILE_MM = 100.0


def _tiles(V: np.ndarray, T: np.ndarray) -> list[Obstacle]:
    """A triangulated top surface as obstacles of SHEET_TILE_MM square tiles (by facet centre),
    each a coal BVH with its own top and outline from above, so the lower bounds see the local
    height of a curved sheet (one tile over a 7 deg slope spans 12 mm of height, the whole
    panel 30 mm or more). All are named ``sheet``: their minima are the sheet's."""
    C = V[T].mean(axis=1)
    key = np.floor((C[:, :2] - V[:, :2].min(axis=0)) / SHEET_TILE_MM).astype(int)
    out = []
    for k in np.unique(key, axis=0):
        tri = T[(key == k).all(axis=1)]
        used = np.unique(tri)
        remap = -np.ones(len(V), dtype=int)
        remap[used] = np.arange(len(used))
        mesh = coal.BVHModelOBBRSS()
        mesh.beginModel(len(tri), len(used))
        mesh.addVertices(V[used])
        mesh.addTriangles(remap[tri])
        mesh.endModel()
        # The tile lies under its least-squares plane raised by its largest vertex above it.
        P = V[used]
        A = np.column_stack([P[:, 0], P[:, 1], np.ones(len(P))])
        (gx, gy, z0), *_ = np.linalg.lstsq(A, P[:, 2], rcond=None)
        n = np.array([-gx, -gy, 1.0]) / math.sqrt(gx * gx + gy * gy + 1.0)
        hull = _hull_xy(P[:, :2])
        mid = hull.mean(axis=0)
        out.append(Obstacle("sheet", mesh, coal.Transform3s(), float(P[:, 2].max()), poly=hull,
                             xy=(float(mid[0]), float(mid[1]), float(np.linalg.norm(hull - mid, axis=1).max())),
                             plane=(n, float((P @ n).max())), group="sheet"))
    return out


def _curved_sheet(sh: SheetInfo) -> list[Obstacle]:
    """A curved sheet's top surface as tiles of a triangle mesh: the file's own mesh, else a grid
    of SURFACE_CELL_MM cells on its polynomial (the triangles whose centre lies inside the
    outline)."""
    outline = np.asarray(sh.outline)
    if sh.mesh is not None:  # the file's own mesh
        return _tiles(*mesh_arrays(sh.mesh))
    x0, y0 = outline.min(axis=0)
    x1, y1 = outline.max(axis=0)
    nx = max(2, int(math.ceil((x1 - x0) / SURFACE_CELL_MM)) + 1)
    ny = max(2, int(math.ceil((y1 - y0) / SURFACE_CELL_MM)) + 1)
    X, Y = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny), indexing="ij")
    Z = surface_height(sh, X, Y)
    V = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    tris = []
    for i in range(nx - 1):
        for j in range(ny - 1):
            a, b, c, d = i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1
            tris += [(a, b, c), (a, c, d)]
    T = np.array(tris)
    keep = _inside(outline, V[T].mean(axis=1)[:, :2])
    return _tiles(V, T[keep])


def sheet_obstacles(plan: PlanFile) -> list[Obstacle]:
    """The sheet: flat, as convex prisms (the outline split into triangles when it is not convex);
    curved, as its triangulated top surface."""
    sh = require(plan.sheet, "sheet")
    if not is_flat(sh):
        return _curved_sheet(sh)
    outline = np.asarray(sh.outline)
    top = float(surface_height(sh, outline[:1, 0], outline[:1, 1])[0])
    bottom = top - sh.thickness_mm
    I = coal.Transform3s()
    if _is_convex(outline):
        return [Obstacle("sheet", prism(outline, bottom, top, "sheet.outline"), I, top, poly=outline, group="sheet")]
    # Ear clipping into triangles, each a convex prism.
    idx = list(range(len(outline)))
    area = 0.5 * sum(_cross2(outline[i], outline[(i + 1) % len(outline)]) for i in range(len(outline)))
    sign = 1.0 if area > 0 else -1.0
    out = []
    guard = 0
    while len(idx) > 3 and guard < 10_000:
        guard += 1
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            p0, p1, p2 = outline[i0], outline[i1], outline[i2]
            if sign * _cross2(p1 - p0, p2 - p1) <= 0:
                continue
            tri = np.array([p0, p1, p2])
            if any(_in_triangle(outline[j], tri) for j in idx if j not in (i0, i1, i2)):
                continue
            out.append(Obstacle("sheet", prism(tri, bottom, top, "sheet.outline"), I, top, poly=tri, group="sheet"))
            idx.pop(k)
            break
    out.append(Obstacle("sheet", prism(outline[idx], bottom, top, "sheet.outline"), I, top, poly=outline[idx], group="sheet"))
    return out


def bench_obstacles(plan: PlanFile) -> list[Obstacle]:
    bench = plan.bench
    pin_z = require(bench.pin_z_mm, "bench.pin_z_mm")
    x0, y0, x1, y1 = require(bench.plate_mm, "bench.plate_mm")
    th = require(bench.plate_thickness_mm, "bench.plate_thickness_mm")
    plate = coal.Box(np.array([x1 - x0, y1 - y0, th]))
    out = [Obstacle("bench plate", plate, coal.Transform3s(np.eye(3), np.array([(x0 + x1) / 2, (y0 + y1) / 2,
                                                                                pin_z - th / 2])), pin_z, group="bench")]
    r, h = require(bench.pin_radius_mm, "bench.pin_radius_mm"), require(bench.pin_height_mm, "bench.pin_height_mm")
    for p in bench.pins:
        out.append(Obstacle(f"pin {p.row},{p.col}", coal.Cylinder(r, h),
                             coal.Transform3s(np.eye(3), np.array([p.xy[0], p.xy[1], pin_z + h / 2])), pin_z + h,
                             xy=(p.xy[0], p.xy[1], r), group="bench"))
    return out


def agent_solids(plan: PlanFile, base_pins: Sequence[Sequence[int]], head: np.ndarray | None, label: str,
                 yaw: float = 0.0) -> list[Obstacle]:
    """An agent's base (prism over its three pins, up to the PKM's base plane), and with a head
    position its PKM (capsule from the base's top centre to under the head, its rounded end below
    the head) and head (a triangular prism, the cup's outline turned by ``yaw``, its top at the
    head position)."""
    fx = plan.fixture
    bench = plan.bench
    xy = {(p.row, p.col): np.asarray(p.xy) for p in bench.pins}
    pin_z = require(bench.pin_z_mm, "bench.pin_z_mm")
    off = [list(p) for p in base_pins if (p[0], p[1]) not in xy]
    if off:
        raise MissingField(f"base of {label}", f"pin {off[0]} is not a pin of the bench")
    tri = np.array([xy[(p[0], p[1])] for p in base_pins])
    top = pin_z + fx.base_height_mm
    I = coal.Transform3s()
    c_tri = tri.mean(axis=0)
    r_tri = float(np.linalg.norm(tri - c_tri, axis=1).max())
    out = [Obstacle(f"agent-base {label}", prism(tri, pin_z, top, f"base of {label}"), I, top, xy=(float(c_tri[0]), float(c_tri[1]), r_tri),
                     poly=tri, group="agent bases")]
    if head is not None:
        hz = float(head[2])
        hh = fx.head_height_mm
        rc = fx.head_side_mm / math.sqrt(3.0)
        centre = tri.mean(axis=0)
        r = fx.pkm_radius_mm
        a = np.array([centre[0], centre[1], top])
        b = np.array([head[0], head[1], hz - hh - r])
        L = float(np.linalg.norm(b - a))
        mid = (a[:2] + b[:2]) / 2.0
        out.append(Obstacle(f"agent-pkm {label}", coal.Capsule(r, L), segment_placement(a, b), max(a[2], b[2]) + r,
                             xy=(float(mid[0]), float(mid[1]), float(np.linalg.norm(b[:2] - a[:2])) / 2 + r),
                             axis=(a, b, r), group=f"agent {label}"))
        cup = cup_corners(head, fx.head_side_mm, yaw)
        # The head sits on a spherical joint and holds the sheet flat against its cup: its top
        # face lies in the underside's tangent plane at the head (on a curved or tilted sheet a
        # level head would stand through the sheet on its downhill side).
        n = surface_normal(require(plan.sheet, "sheet"), float(head[0]), float(head[1]))
        if not np.all(np.isfinite(n)) or n[2] <= 0.0:  # a head off the sheet's mesh: level (the
            n = np.array([0.0, 0.0, 1.0])             # fixture rules refuse it by name)
        rise = -(n[0] * (cup[:, 0] - head[0]) + n[1] * (cup[:, 1] - head[1])) / n[2]
        n_top = n * (hh / float(n[2]))  # the head's height along its axis, hh measured vertically
        pts = [np.array([x, y, hz + dz]) for (x, y), dz in zip(cup, rise)]
        pts += [p - n_top for p in pts]
        top = float(max(p[2] for p in pts))
        out.append(Obstacle(f"agent-head {label}", convex(np.array(pts), f"head of {label}"), I, top,
                             xy=(float(head[0]), float(head[1]), rc + float(np.linalg.norm(n_top[:2]))),
                             poly=cup if abs(float(n[2]) - 1.0) < 1e-12 else None, group=f"agent {label}"))
    return out


def _support_windows(plan: PlanFile) -> dict[int, tuple[float, float]]:
    """When each support's PKM and head stand at it [s]: from the start of the approach that brings
    the head under it to the end of the park that takes it away (for an agent's last support: its
    release plus the release and park times)."""
    fx = plan.fixture
    after = fx.release_s + fx.to_park_s
    win: dict[int, list[float]] = {s.index: [-math.inf, s.released_s + after] for s in plan.supports}
    for mv in plan.fixture_actions or []:
        acts = {a.name: a for a in mv.actions}
        if mv.to_support in win and "approach" in acts:
            win[mv.to_support][0] = acts["approach"].start_s
        if mv.from_support is not None and mv.from_support in win and "park" in acts:
            win[mv.from_support][1] = acts["park"].end_s
    return {k: (v[0], v[1]) for k, v in win.items()}


def fixture_obstacles(plan: PlanFile) -> list[Obstacle]:
    """The agents: each support's base, PKM and head while they stand at it (from the approach to
    the park), and the base of every pose an agent's moves pass through (at all times: a base is
    low under the sheet, so a superset costs nothing)."""
    out: list[Obstacle] = []
    seen: set[tuple[Any, ...]] = set()
    windows = _support_windows(plan)
    for s in plan.supports:
        solids = agent_solids(plan, s.base_pins, np.asarray(s.head_position), f"{s.agent + 1} at support {s.index + 1}",
                              s.head_yaw_rad)
        for ob in solids:
            if not ob.name.startswith("agent-base"):
                ob.window = windows[s.index]
        out += solids
        seen.add(tuple(sorted(tuple(p) for p in s.base_pins)))
    for mv in plan.base_moves:
        for st in mv.steps:
            for pins in (st.from_pins, st.to_pins):
                key = tuple(sorted(tuple(p) for p in pins))
                if key not in seen:
                    seen.add(key)
                    out += agent_solids(plan, key, None, f"{mv.agent + 1} moving")
    return out
