"""The validator's collision pass: every robot body against the sheet, the bench, the pins, the
fixture's agents and the robot's own other bodies, at every trajectory sample, with coal.

Like the rest of the validator it reads only the plan file, through its typed model
(coordplan/plan/model.py): the DH table, base and tool transforms, the collision bodies (capsules
and cylinders on the DH frames), the sheet's outline, surface and thickness, the bench plate and
pins, and the agents' poses and body sizes. Its forward kinematics is its own (numpy, vectorised
over the samples); none of the planner's code is used.

Cost: coal's exact distance costs ~1-3 us a call plus Python overhead, too much for every body at
each of the ~2 million samples of a long paper-mode plan. So every (body, obstacle) pair first gets
a vectorised lower bound at every sample (how far the body's lowest point is above the obstacle's
top, and how far it is outside the obstacle's outline seen from above; for pairs of robot bodies,
the distance between the axes of their capsule hulls minus the radii). Coal then computes exact
distances in order of increasing bound and stops once the next bound is no smaller than the
smallest exact distance found (less a tolerance: REPORT_TOL_MM, or REPORT_TOL_MARGIN of the
pair's margin over its clearance): that smallest distance is the pair's minimum over every sample
(branch and bound), so a clearance breach anywhere is found, and the reported minimum is coal's,
not a bound. Pairs that never come within ``REPORT_RANGE_MM`` are not computed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, TypeVar

import coal
import numpy as np

from coordplan.plan.model import Mesh, PlanFile, RobotInfo, SheetInfo, Surface

#: Samples per chunk of the vectorised kinematics (memory: 8 frames x 16 doubles a sample).
CHUNK = 50_000
#: Slack on clearances [mm]: the file's joint angles carry 1e-9 rad (1e-6 mm at 1 m).
CLEARANCE_SLACK_MM = 1e-6
#: Slack on an obstacle's time window (times are written to 1e-9 s) [s].
WINDOW_SLACK_S = 1e-6
#: Lowest frame difference of two robot bodies that are checked against each other [-]: links
#: one or two joints apart are kept apart by the joint ranges (docs/collision.md).
SELF_FRAME_GAP = 3
#: Pairs closer than this are reported with their exact smallest distance [mm] (assumption: a
#: clearance report needs the near pairs; a pair never this close is left out of ``pairs``).
REPORT_RANGE_MM = 100.0
#: Tolerance of the reported minimum [mm]: the exact search stops once every remaining sample's
#: lower bound is within this of the smallest distance found ...
REPORT_TOL_MM = 1e-3
#: ... or within this share of the pair's margin over its required clearance [-] (assumption: a
#: pair 60 mm clear of a 20 mm clearance is reported to -10 mm; a pair near its clearance, one in
#: breach and the headline minimum over the arm and the sheet exactly).
REPORT_TOL_MARGIN = 0.25
#: The tool frame's number in the plan's bodies (after the six DH frames).
TOOL_FRAME = 7

_T = TypeVar("_T")


class MissingField(ValueError):
    """A plan leaves out a field that the model leaves optional (a hand-made or older file) and a
    check needs, or gives one the checks cannot use (a degenerate outline, a pin not on the
    bench); the validator's entry points report it as a violation naming the field."""

    def __init__(self, field: str, reason: str = "missing: the validator needs it") -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {self.reason}")


def require(value: _T | None, name: str) -> _T:
    """``value``, a field the model leaves optional but a check needs (dotted ``name``).

    Raises:
        MissingField: the plan leaves it out.
    """
    if value is None:
        raise MissingField(name)
    return value


@dataclass
class PairMinimum:
    """The smallest distance found for one body against one obstacle [mm] and when [s]."""

    distance: float = math.inf
    time: float = 0.0


@dataclass
class CollisionReport:
    """What the collision pass measured.

    Attributes:
        minimum: Smallest distance of an arm or spindle body to the sheet [mm], ``time`` [s],
            ``body`` and ``obstacle`` (the cell's tightest spot outside the bit's strokes).
        pairs: Per (body, obstacle) the smallest distance and when.
        coal_calls: Exact distance queries made.
        samples: Trajectory samples checked.
    """

    minimum: float = math.inf
    time: float = 0.0
    body: str = ""
    obstacle: str = ""
    pairs: dict[tuple[str, str], PairMinimum] = field(default_factory=dict)
    coal_calls: int = 0
    samples: int = 0

    def summary(self) -> dict[str, Any]:
        """JSON-ready: the minimum over everything but the bit, and per obstacle kind."""
        per: dict[str, dict[str, Any]] = {}
        for (body, obs), m in self.pairs.items():
            kind = obs.split(" ")[0]
            if body == "bit":
                kind = "bit-" + kind
            cur = per.get(kind)
            if cur is None or m.distance < cur["min_mm"]:
                per[kind] = {"min_mm": m.distance, "time_s": m.time, "body": body, "obstacle": obs}
        return {"min_mm": self.minimum, "time_s": self.time, "body": self.body, "obstacle": self.obstacle,
                "by_obstacle": per, "coal_calls": self.coal_calls, "samples": self.samples,
                "pairs_within_mm": REPORT_RANGE_MM, "checked_by": "coal (validator)"}


# --- kinematics of the file ------------------------------------------------------------------

def _frames(robot: RobotInfo, Q: np.ndarray) -> np.ndarray:
    """(8, 4, 3, n): for the base frame, the six DH frames and the tool frame, the three axes and
    the origin (each a (3, n) block, contiguous over the samples) for samples Q (n, 6)."""
    n = len(Q)
    base = np.asarray(robot.base_in_world)
    tool = np.asarray(robot.tool)
    F = np.empty((8, 4, 3, n))
    for j in range(4):
        F[0, j] = base[:3, j][:, None]
    for k, row in enumerate(robot.dh):
        th = Q[:, k] + row.theta_offset_rad
        d, a, al = row.d_mm, row.a_mm, row.alpha_rad
        ct, st, ca_, sa = np.cos(th), np.sin(th), math.cos(al), math.sin(al)
        # A = Rz(th) Tz(d) Tx(a) Rx(al), columns: x = (ct, st, 0), y = (-st ca, ct ca, sa),
        # z = (st sa, -ct sa, ca), origin (a ct, a st, d); T_{k+1} = T_k A, column by column.
        X, Y, Z, P = F[k]
        F[k + 1, 0] = X * ct + Y * st
        F[k + 1, 1] = (Y * ct - X * st) * ca_ + Z * sa
        F[k + 1, 2] = (X * st - Y * ct) * sa + Z * ca_
        F[k + 1, 3] = P + X * (a * ct) + Y * (a * st) + Z * d
    X, Y, Z, P = F[6]
    for j in range(4):
        F[7, j] = X * tool[0, j] + Y * tool[1, j] + Z * tool[2, j] + (P if j == 3 else 0.0)
    return F


@dataclass(frozen=True)
class _Body:
    name: str
    frame: int
    cylinder: bool
    a: np.ndarray
    b: np.ndarray
    radius: float
    cutting: bool

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.b - self.a))


def _bodies(robot: RobotInfo) -> list[_Body]:
    return [_Body(b.name, b.frame, b.shape == "cylinder", np.asarray(b.a_mm), np.asarray(b.b_mm), b.radius_mm, b.cutting)
            for b in require(robot.bodies, "robot.bodies")]


def _ends(F: np.ndarray, body: _Body) -> tuple[np.ndarray, np.ndarray]:
    """World ends of a body's axis (n, 3) each."""
    X, Y, Z, P = F[body.frame]

    def point(p: np.ndarray) -> np.ndarray:
        return (X * p[0] + Y * p[1] + Z * p[2] + P).T

    return point(body.a), point(body.b)


def _lowest(body: _Body, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact z of the body's lowest point at each sample."""
    if not body.cylinder:
        return np.minimum(a[:, 2], b[:, 2]) - body.radius
    u = b - a
    L = np.linalg.norm(u, axis=1, keepdims=True)
    u = u / np.where(L > 0, L, 1.0)
    drop = body.radius * np.sqrt(np.clip(1.0 - u[:, 2] ** 2, 0.0, 1.0))
    return np.minimum(a[:, 2], b[:, 2]) - drop


def _shape(body: _Body) -> coal.ShapeBase:
    L = body.length
    return coal.Cylinder(body.radius, L) if body.cylinder else coal.Capsule(body.radius, L)


def _placement(a: np.ndarray, b: np.ndarray) -> coal.Transform3s:
    """coal's frame of a shape whose local z axis runs from a to b, centred between them.

    Plain float arithmetic: called once per exact distance (tens of thousands of times a plan),
    where numpy's cross product on 3-vectors cost more than coal's distance itself (measured).
    """
    ax, ay, az = float(a[0]), float(a[1]), float(a[2])
    zx, zy, zz = float(b[0]) - ax, float(b[1]) - ay, float(b[2]) - az
    L = math.sqrt(zx * zx + zy * zy + zz * zz)
    if L > 0:
        zx, zy, zz = zx / L, zy / L, zz / L
    else:
        zx, zy, zz = 0.0, 0.0, 1.0
    if abs(zx) < 0.9:  # x = (1, 0, 0) x z
        xx, xy, xz = 0.0, -zz, zy
    else:  # x = (0, 1, 0) x z
        xx, xy, xz = zz, 0.0, -zx
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / n, xy / n, xz / n
    yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx  # y = z x x
    R = np.array([[xx, yx, zx], [xy, yy, zy], [xz, yz, zz]])
    return coal.Transform3s(R, np.array([(ax + float(b[0])) / 2.0, (ay + float(b[1])) / 2.0, (az + float(b[2])) / 2.0]))


# --- the cell's other bodies -------------------------------------------------------------------

@dataclass
class _Obstacle:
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


#: A solid whose vertices' smallest spread (singular value about their centroid) is below this
#: fraction of the largest is flat: qhull, inside coal, crashes the process on one [-].
FLAT_SOLID_RATIO = 1e-9


def convex(points: np.ndarray, what: str = "a solid") -> coal.ConvexBase:
    """coal's convex hull of ``points`` (n, 3), refused in Python (MissingField naming ``what``)
    when they are not finite or span no volume (a degenerate outline, base or cup): qhull crashes
    the process on those."""
    points = np.asarray(points, dtype=float)
    if not np.all(np.isfinite(points)):
        raise MissingField(what, "has non-finite vertices")
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False) if len(points) >= 4 else np.zeros(1)
    if len(spread) < 3 or spread[-1] <= FLAT_SOLID_RATIO * max(float(spread[0]), 1.0):
        raise MissingField(what, "is degenerate: its vertices span no volume (fewer than three points not on one "
                                 "line, or no thickness)")
    v = coal.StdVec_Vec3s()
    for p in points:
        v.append(np.asarray(p, dtype=float))
    return coal.Convex.convexHull(v, False, "")


def prism(outline: np.ndarray, z0: float, z1: float, what: str = "a solid") -> coal.ConvexBase:
    """The prism over a convex outline (n, 2) from z0 to z1 [mm] (see :func:`convex`)."""
    pts = [np.array([x, y, z]) for x, y in outline for z in (z0, z1)]
    return convex(np.array(pts), what)


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _is_convex(poly: np.ndarray) -> bool:
    n = len(poly)
    cross = [_cross2(poly[(i + 1) % n] - poly[i], poly[(i + 2) % n] - poly[(i + 1) % n]) for i in range(n)]
    return all(c >= -1e-9 for c in cross) or all(c <= 1e-9 for c in cross)


#: Side of the tiles a curved sheet's surface is cut into for the lower bounds [mm].
SHEET_TILE_MM = 100.0
#: Cell size of the triangulated top surface of a curved sheet [mm] (a 5 m radius sags 0.06 mm
#: over 25 mm, far inside every tolerance).
SURFACE_CELL_MM = 25.0


def _poly_height(surf: Surface, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The polynomial in the file: sum c_ij u^i v^j over i + j <= degree (by total degree, then i
    descending), u = (x - x0)/scale, v = (y - y0)/scale [mm]."""
    x0, y0 = require(surf.centre_mm, "sheet.surface.centre_mm")
    sc = require(surf.scale_mm, "sheet.surface.scale_mm")
    u, v = (np.asarray(x, dtype=float) - x0) / sc, (np.asarray(y, dtype=float) - y0) / sc
    out = np.zeros(np.broadcast(u, v).shape)
    k = 0
    for d in range(surf.degree + 1):
        for i in range(d, -1, -1):
            out = out + surf.coefficients_mm[k] * u**i * v ** (d - i)
            k += 1
    return out


def _mesh_arrays(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(mesh.vertices_mm, dtype=float), np.asarray(mesh.faces, dtype=int)


_MESHES: dict[int, tuple[Mesh, Any, Any, np.ndarray, np.ndarray]] = {}


def _mesh_lookup(mesh: Mesh) -> tuple[Any, Any, np.ndarray, np.ndarray]:
    """The file's mesh as a matplotlib triangulation with its linear interpolator of z (point
    location by trapezoid map), its faces and vertices; cached for the mesh being validated."""
    import matplotlib.tri as mtri

    hit = _MESHES.get(id(mesh))
    if hit is None or hit[0] is not mesh:
        V, F = _mesh_arrays(mesh)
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


def _is_flat(sheet: SheetInfo) -> bool:
    return sheet.mesh is None and all(c == 0.0 for c in sheet.surface.coefficients_mm[1:])


def _inside(outline: np.ndarray, pts: np.ndarray) -> np.ndarray:
    inside = np.zeros(len(pts), dtype=bool)
    for i in range(len(outline)):
        (x1, y1), (x2, y2) = outline[i], outline[(i + 1) % len(outline)]
        crosses = (y1 > pts[:, 1]) != (y2 > pts[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x1 + (pts[:, 1] - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (xc > pts[:, 0])
    return inside


def _tiles(V: np.ndarray, T: np.ndarray) -> list[_Obstacle]:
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
        out.append(_Obstacle("sheet", mesh, coal.Transform3s(), float(P[:, 2].max()), poly=hull,
                             xy=(float(mid[0]), float(mid[1]), float(np.linalg.norm(hull - mid, axis=1).max())),
                             plane=(n, float((P @ n).max())), group="sheet"))
    return out


def _curved_sheet(sh: SheetInfo) -> list[_Obstacle]:
    """A curved sheet's top surface as tiles of a triangle mesh: the file's own mesh, else a grid
    of SURFACE_CELL_MM cells on its polynomial (the triangles whose centre lies inside the
    outline)."""
    outline = np.asarray(sh.outline)
    if sh.mesh is not None:  # the file's own mesh
        return _tiles(*_mesh_arrays(sh.mesh))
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


def _hull_xy(points: np.ndarray) -> np.ndarray:
    """Convex hull of points in x, y (monotone chain), counter-clockwise."""
    P = sorted(set(map(tuple, np.round(points, 9))))
    if len(P) < 3:
        return np.asarray(P, dtype=float)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        h: list[tuple[float, float]] = []
        for p in seq:
            while len(h) >= 2 and _cross2(np.subtract(h[-1], h[-2]), np.subtract(p, h[-2])) <= 0:
                h.pop()
            h.append(p)
        return h

    lower, upper = half(P), half(P[::-1])
    return np.asarray(lower[:-1] + upper[:-1], dtype=float)


def _sheet_obstacles(plan: PlanFile) -> list[_Obstacle]:
    """The sheet: flat, as convex prisms (the outline split into triangles when it is not convex);
    curved, as its triangulated top surface."""
    sh = require(plan.sheet, "sheet")
    if not _is_flat(sh):
        return _curved_sheet(sh)
    outline = np.asarray(sh.outline)
    top = float(surface_height(sh, outline[:1, 0], outline[:1, 1])[0])
    bottom = top - sh.thickness_mm
    I = coal.Transform3s()
    if _is_convex(outline):
        return [_Obstacle("sheet", prism(outline, bottom, top, "sheet.outline"), I, top, poly=outline, group="sheet")]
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
            out.append(_Obstacle("sheet", prism(tri, bottom, top, "sheet.outline"), I, top, poly=tri, group="sheet"))
            idx.pop(k)
            break
    out.append(_Obstacle("sheet", prism(outline[idx], bottom, top, "sheet.outline"), I, top, poly=outline[idx], group="sheet"))
    return out


def _in_triangle(p: np.ndarray, tri: np.ndarray) -> bool:
    s = [_cross2(tri[(i + 1) % 3] - tri[i], p - tri[i]) for i in range(3)]
    return all(v >= 0 for v in s) or all(v <= 0 for v in s)


def _bench_obstacles(plan: PlanFile) -> list[_Obstacle]:
    bench = plan.bench
    pin_z = require(bench.pin_z_mm, "bench.pin_z_mm")
    x0, y0, x1, y1 = require(bench.plate_mm, "bench.plate_mm")
    th = require(bench.plate_thickness_mm, "bench.plate_thickness_mm")
    plate = coal.Box(np.array([x1 - x0, y1 - y0, th]))
    out = [_Obstacle("bench plate", plate, coal.Transform3s(np.eye(3), np.array([(x0 + x1) / 2, (y0 + y1) / 2,
                                                                                pin_z - th / 2])), pin_z, group="bench")]
    r, h = require(bench.pin_radius_mm, "bench.pin_radius_mm"), require(bench.pin_height_mm, "bench.pin_height_mm")
    for p in bench.pins:
        out.append(_Obstacle(f"pin {p.row},{p.col}", coal.Cylinder(r, h),
                             coal.Transform3s(np.eye(3), np.array([p.xy[0], p.xy[1], pin_z + h / 2])), pin_z + h,
                             xy=(p.xy[0], p.xy[1], r), group="bench"))
    return out


def cup_corners(head: np.ndarray, side: float, yaw: float) -> np.ndarray:
    """(3, 2) corners of a triangular cup: the first at ``yaw`` from its centre [mm]."""
    R = side / math.sqrt(3.0)
    return np.array([[head[0] + R * math.cos(yaw + k * 2 * math.pi / 3), head[1] + R * math.sin(yaw + k * 2 * math.pi / 3)]
                     for k in range(3)])


def agent_solids(plan: PlanFile, base_pins: Sequence[Sequence[int]], head: np.ndarray | None, label: str,
                 yaw: float = 0.0) -> list[_Obstacle]:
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
    out = [_Obstacle(f"agent-base {label}", prism(tri, pin_z, top, f"base of {label}"), I, top, xy=(float(c_tri[0]), float(c_tri[1]), r_tri),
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
        out.append(_Obstacle(f"agent-pkm {label}", coal.Capsule(r, L), _placement(a, b), max(a[2], b[2]) + r,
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
        out.append(_Obstacle(f"agent-head {label}", convex(np.array(pts), f"head of {label}"), I, top,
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


def _fixture_obstacles(plan: PlanFile) -> list[_Obstacle]:
    """The agents: each support's base, PKM and head while they stand at it (from the approach to
    the park), and the base of every pose an agent's moves pass through (at all times: a base is
    low under the sheet, so a superset costs nothing)."""
    out: list[_Obstacle] = []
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


# --- the checks --------------------------------------------------------------------------------

def _segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distance between segments p1-q1 and p2-q2 at each sample (n, 3 each), vectorised
    (Ericson, Real-Time Collision Detection, 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        s = np.where(a > 1e-12, s, 0.0)
        t = np.where(e > 1e-12, (b * s + f) / e, 0.0)
        s = np.where(t < 0.0, np.where(a > 1e-12, np.clip(-c / a, 0.0, 1.0), 0.0), s)
        s = np.where(t > 1.0, np.where(a > 1e-12, np.clip((b - c) / a, 0.0, 1.0), 0.0), s)
    t = np.clip(t, 0.0, 1.0)
    c1 = p1 + d1 * s[:, None]
    c2 = p2 + d2 * t[:, None]
    return np.linalg.norm(c1 - c2, axis=1)


def _point_segment_xy(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in x, y from point ``c`` to the segments a-b (n, 2 each)."""
    ex, ey = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    wx, wy = c[0] - a[:, 0], c[1] - a[:, 1]
    L2 = ex * ex + ey * ey
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(L2 > 0, np.clip((wx * ex + wy * ey) / L2, 0.0, 1.0), 0.0)
    return np.hypot(wx - ex * t, wy - ey * t)


def _points_segment_xy(P: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance in x, y from points P (n, 2) to the one segment p-q."""
    e = q - p
    L2 = float(e @ e)
    t = np.clip((P - p) @ e / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(P))
    return np.hypot(P[:, 0] - p[0] - e[0] * t, P[:, 1] - p[1] - e[1] * t)


def _segment_polygon_xy(poly: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in x, y from the segments a-b (n, 2 each) to a convex polygon (0 when they meet).

    Two segments that do not cross are nearest at an end of one of them, so per edge the distance
    is the smallest of four point-segment distances, or 0 where the segments cross; a segment
    inside the polygon (its end a inside) is at 0.
    """
    poly = np.asarray(poly, dtype=float)
    area = _cross2(poly[1] - poly[0], poly[2] - poly[0])
    edges = [(poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly))]
    inside = np.ones(len(a), dtype=bool)
    for p, q in edges:
        e = q - p
        inside &= np.sign(e[0] * (a[:, 1] - p[1]) - e[1] * (a[:, 0] - p[0])) == np.sign(area)
    out = np.zeros(len(a))
    rest = np.where(~inside)[0]  # the distances of the segments whose end a is inside are 0: not computed
    if not len(rest):
        return out
    a, b = a[rest], b[rest]
    d = np.full(len(a), np.inf)
    ab = b - a
    for p, q in edges:
        e = q - p
        d = np.minimum(d, _points_segment_xy(a, p, q))
        d = np.minimum(d, _points_segment_xy(b, p, q))
        d = np.minimum(d, _point_segment_xy(p, a, b))
        d = np.minimum(d, _point_segment_xy(q, a, b))
        # Proper crossing: p, q on opposite sides of a-b and a, b on opposite sides of p-q.
        sa = e[0] * (a[:, 1] - p[1]) - e[1] * (a[:, 0] - p[0])
        sb = e[0] * (b[:, 1] - p[1]) - e[1] * (b[:, 0] - p[0])
        sp = ab[:, 0] * (p[1] - a[:, 1]) - ab[:, 1] * (p[0] - a[:, 0])
        sq = ab[:, 0] * (q[1] - a[:, 1]) - ab[:, 1] * (q[0] - a[:, 0])
        d = np.where((sa * sb < 0) & (sp * sq < 0), 0.0, d)
    out[rest] = d
    return out


def stroke_mask(plan: PlanFile, t: np.ndarray) -> np.ndarray:
    """True at samples inside any hole's stroke (the bit may be in the sheet there)."""
    m = np.zeros(len(t), dtype=bool)
    for h in plan.holes:
        i0 = int(np.searchsorted(t, h.drill_start_s - 1e-6, side="left"))
        i1 = int(np.searchsorted(t, h.drill_end_s + 1e-6, side="right"))
        m[i0:i1] = True
    return m


def _lower_bound(body: _Body, obs: _Obstacle, a: np.ndarray, b: np.ndarray, low: np.ndarray,
                 thr: float = math.inf) -> np.ndarray:
    """A lower bound on the distance of ``body`` (axis ends a, b; lowest point height ``low``) to
    ``obs`` at each sample [mm]; samples whose cheaper bounds already reach ``thr`` are not refined
    by the outline.

    The body lies inside its capsule hull (axis a-b, its radius r). For a point p of the axis, the
    distance to a prism under its top is at least sqrt(h(p)^2 + max(0, z(p) - top)^2), h being
    p's distance from the outline seen from above; h(p) is at least the axis' distance h from the
    outline and z(p) at least the axis' lowest z, so sqrt(h^2 + max(0, z_min - top)^2) - r bounds
    the body's distance (a circle around the obstacle serves as its outline). For a capsule
    obstacle the capsule-capsule distance itself is the bound; for a tile of a curved surface lying
    in the half-space n.x <= c, the axis' lowest end's height over that plane minus r. Every bound
    is also at least the vertical one, low - top.
    """
    bound = low - obs.top
    v = np.maximum(np.minimum(a[:, 2], b[:, 2]) - obs.top, 0.0)
    if obs.xy is not None:
        h = np.maximum(_point_segment_xy(np.array(obs.xy[:2]), a[:, :2], b[:, :2]) - obs.xy[2], 0.0)
        bound = np.maximum(bound, np.hypot(h, v) - body.radius)
    if obs.poly is not None:  # the outline: tighter than its circle, dearer; only where it may count
        sel = np.where(bound < thr)[0]
        if len(sel):
            h = _segment_polygon_xy(obs.poly, a[sel, :2], b[sel, :2])
            bound[sel] = np.maximum(bound[sel], np.hypot(h, v[sel]) - body.radius)
    if obs.plane is not None:  # the body's lowest point towards the plane the obstacle lies under
        nrm, c = obs.plane
        reach = body.radius
        if body.cylinder:  # a cylinder reaches r sqrt(1 - (u.n)^2) past its lower end's centre
            u = b - a
            un = (u @ nrm) / np.maximum(np.linalg.norm(u, axis=1), 1e-12)
            reach = body.radius * np.sqrt(np.maximum(0.0, 1.0 - un * un))
        bound = np.maximum(bound, np.minimum(a @ nrm, b @ nrm) - c - reach)
    if obs.axis is not None:
        p, q, r = obs.axis
        n = len(a)
        d = _segment_distance(a, b, np.broadcast_to(p, (n, 3)).copy(), np.broadcast_to(q, (n, 3)).copy())
        bound = np.maximum(bound, d - r - body.radius)
    return bound


def _stop(best: float, need: float, headline: float = -math.inf) -> float:
    """The bound at which the exact search of a pair stops: within REPORT_TOL_MARGIN of the pair's
    margin over its clearance (at least REPORT_TOL_MM) of its best distance so far; for a pair
    that counts towards the headline minimum (an arm body and the sheet), never below the
    headline so far (less REPORT_TOL_MM), so the headline is exact. A skipped sample's bound is at
    least the stop, so its distance is too: the headline, once lower, stays right."""
    if not math.isfinite(best):
        return REPORT_RANGE_MM
    loose = best - max(REPORT_TOL_MM, REPORT_TOL_MARGIN * (best - need))
    return min(best - REPORT_TOL_MM, max(loose, headline - REPORT_TOL_MM), REPORT_RANGE_MM)


def _ascending_below(bound: np.ndarray, best: float) -> np.ndarray:
    """Indices of ``bound`` below ``min(best, REPORT_RANGE_MM)``, smallest bound first."""
    cand = np.where(bound < min(best, REPORT_RANGE_MM))[0]
    return cand[np.argsort(bound[cand], kind="stable")]


def check_collisions(plan: PlanFile, t: np.ndarray, Q: np.ndarray, violation: Any) -> tuple[list[Any], CollisionReport]:
    """Every clearance rule at every sample; ``violation(time, what, reason)`` builds a violation."""
    robot = plan.robot
    col = require(plan.collision, "collision")
    clearance, bit_clear, self_clear = col.clearance_mm, col.bit_clearance_mm, col.self_clearance_mm
    bodies = _bodies(robot)
    moving = [b for b in bodies if b.frame >= 1]
    obstacles = _sheet_obstacles(plan) + _bench_obstacles(plan) + _fixture_obstacles(plan)
    groups: list[tuple[str, list[_Obstacle]]] = []
    for ob in obstacles:
        for g in groups:
            if g[0] == ob.group:
                g[1].append(ob)
                break
        else:
            groups.append((ob.group, [ob]))
    in_stroke = stroke_mask(plan, t)
    report = CollisionReport(samples=len(t))
    out: list[Any] = []
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    shapes = {b.name: _shape(b) for b in bodies}
    worst_bad: dict[tuple[str, str], tuple[float, float]] = {}

    placed: dict[tuple[str, int], coal.Transform3s] = {}  # this chunk's body frames, by (body, sample)

    def exact(body: _Body, k: int, a: np.ndarray, b: np.ndarray, obs: _Obstacle) -> float:
        res.clear()
        report.coal_calls += 1
        tf = placed.get((body.name, k))
        if tf is None:  # a body near several tiles or obstacles at one sample is placed once
            tf = placed[(body.name, k)] = _placement(a[k], b[k])
        return float(coal.distance(shapes[body.name], tf, obs.shape, obs.placement, req, res))

    # Self pairs: frames at least SELF_FRAME_GAP apart and apart at the home pose (the
    # allowed-collision rule: bodies that overlap by design, e.g. the spindle on the flange, are
    # not a pair).
    F0 = _frames(robot, np.asarray(robot.home)[None])
    pairs = []
    for i, bi in enumerate(moving):
        for bj in moving[i + 1:]:
            if abs(bi.frame - bj.frame) < SELF_FRAME_GAP:
                continue
            ai, ei = _ends(F0, bi)
            aj, ej = _ends(F0, bj)
            d = float(_segment_distance(ai, ei, aj, ej)[0]) - bi.radius - bj.radius
            if d > 0.0:
                pairs.append((bi, bj))

    def _check_chunk(lo: int, ends: dict[str, tuple[np.ndarray, np.ndarray]], lows: dict[str, np.ndarray]) -> None:
        """Every rule over the chunk of samples starting at lo (bodies' ends and lowest points given)."""
        tt = t[lo:lo + CHUNK]
        placed.clear()
        stroke = in_stroke[lo:lo + CHUNK]
        for body in moving:
            a, b = ends[body.name]
            low = lows[body.name]
            for gname, members in groups:
                w0, w1 = members[0].window
                i0 = int(np.searchsorted(tt, w0 - WINDOW_SLACK_S, side="left"))
                i1 = int(np.searchsorted(tt, w1 + WINDOW_SLACK_S, side="right"))
                if i1 <= i0:
                    continue
                idx = np.arange(i0, i1)
                need = clearance
                if body.cutting and gname == "sheet":
                    need = bit_clear
                    idx = idx[~stroke[idx]]  # the bit is in the sheet during its own strokes
                elif body.cutting and gname.startswith("agent "):
                    need = bit_clear  # the bit breaks through beside the cup that holds the sheet
                if len(idx) == 0:
                    continue
                top = max(m.top for m in members)
                vb = low[idx] - top  # a lower bound on the distance to every member of the group
                best = max(report.pairs.get((body.name, m.name), PairMinimum()).distance for m in members)
                if vb.min() >= min(best, REPORT_RANGE_MM):
                    continue
                for obs in members:
                    key = (body.name, obs.name)
                    head = report.minimum if gname == "sheet" and not body.cutting else -math.inf
                    thr = _stop(report.pairs.get(key, PairMinimum()).distance, need, head)
                    near = idx[low[idx] - obs.top < thr]  # the vertical bound first: it is cheap
                    if len(near) == 0:
                        continue
                    bound = _lower_bound(body, obs, a[near], b[near], low[near], thr)
                    for k in _ascending_below(bound, report.pairs.get(key, PairMinimum()).distance):
                        if bound[k] >= _stop(report.pairs.get(key, PairMinimum()).distance, need, head):
                            break
                        d = exact(body, int(near[k]), a, b, obs)
                        pm = report.pairs.setdefault(key, PairMinimum())
                        if d < pm.distance:
                            pm.distance, pm.time = d, float(tt[near[k]])
                        if head > -math.inf and d < report.minimum:
                            report.minimum, report.time, report.body, report.obstacle = d, pm.time, body.name, obs.name
                            head = d
                        if d < need - CLEARANCE_SLACK_MM:
                            prev = worst_bad.get(key)
                            if prev is None or d < prev[0]:
                                worst_bad[key] = (d, float(tt[near[k]]))
        # Twice each body's axis midpoint: the centre of the sphere around its capsule hull.
        mids = {name: a + b for name, (a, b) in ends.items()} if pairs else {}
        for bi, bj in pairs:
            ai, ei = ends[bi.name]
            aj, ej = ends[bj.name]
            key = (bi.name, bj.name)
            # First the spheres around each capsule hull (cheap; a rigid body's axis keeps its
            # length), then the axes' distance.
            thr = _stop(report.pairs.get(key, PairMinimum()).distance, self_clear)
            reach = 0.5 * (bi.length + bj.length) + bi.radius + bj.radius
            gap = mids[bi.name] - mids[bj.name]
            near = np.where(np.sqrt(np.einsum("ij,ij->i", gap, gap)) * 0.5 - reach < thr)[0]
            if len(near) == 0:
                continue
            bound = _segment_distance(ai[near], ei[near], aj[near], ej[near]) - bi.radius - bj.radius
            for kk in _ascending_below(bound, report.pairs.get(key, PairMinimum()).distance):
                if bound[kk] >= _stop(report.pairs.get(key, PairMinimum()).distance, self_clear):
                    break
                k = int(near[kk])
                res.clear()
                report.coal_calls += 1
                d = float(coal.distance(shapes[bi.name], _placement(ai[k], ei[k]), shapes[bj.name],
                                        _placement(aj[k], ej[k]), req, res))
                pm = report.pairs.setdefault(key, PairMinimum())
                if d < pm.distance:
                    pm.distance, pm.time = d, float(tt[k])
                if d < self_clear - CLEARANCE_SLACK_MM:
                    prev = worst_bad.get(key)
                    if prev is None or d < prev[0]:
                        worst_bad[key] = (d, float(tt[k]))

    def bodies_at(lo: int) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, np.ndarray]]:
        """Every moving body's axis ends and lowest point over the chunk starting at sample lo."""
        F = _frames(robot, Q[lo:lo + CHUNK])
        ends = {b.name: _ends(F, b) for b in moving}
        return ends, {b.name: _lowest(b, *ends[b.name]) for b in moving}

    # The next chunk's kinematics (numpy, which frees the GIL) are computed on a second thread
    # while this chunk's bounds and coal calls run: the same numbers, in less wall time.
    with ThreadPoolExecutor(max_workers=1) as pool:
        ahead = pool.submit(bodies_at, 0)
        for lo in range(0, len(t), CHUNK):
            ends, lows = ahead.result()
            if lo + CHUNK < len(t):
                ahead = pool.submit(bodies_at, lo + CHUNK)
            _check_chunk(lo, ends, lows)
    for (body_name, obs_name), pm in report.pairs.items():
        if body_name != "bit" and obs_name == "sheet" and pm.distance < report.minimum:
            report.minimum, report.time, report.body, report.obstacle = pm.distance, pm.time, body_name, obs_name
    for (name, other), (d, tm) in sorted(worst_bad.items(), key=lambda kv: kv[1][1]):
        body = next(b for b in bodies if b.name == name)
        is_self = any(b.name == other for b in bodies)
        need = self_clear if is_self else (bit_clear if body.cutting and (other == "sheet" or other.startswith("agent-head"))
                                           else clearance)
        where = "into" if d <= 0 else f"{d:.1f} mm from"
        what = f"the {other.replace('_', ' ')}" if is_self or other == "sheet" else other
        out.append(violation(tm, f"robot body {name}", f"{'reaches' if d <= 0 else 'comes'} {where} {what} "
                             f"(clearance {need:g} mm)"))
    return out, report


__all__ = ["CollisionReport", "MissingField", "agent_solids", "check_collisions", "require", "stroke_mask",
           "surface_height", "surface_normal"]
