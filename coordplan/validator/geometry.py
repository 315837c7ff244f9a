"""The validator's own plane and solid geometry (hand-written on purpose: it shares no code with the
planner's shapely answers): convex solids for coal, polygons, segment distances, cup squares."""

from __future__ import annotations

import math

import coal
import numpy as np

from coordplan.validator.common import MissingField


def segment_placement(a: np.ndarray, b: np.ndarray) -> coal.Transform3s:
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


def _inside(outline: np.ndarray, pts: np.ndarray) -> np.ndarray:
    inside = np.zeros(len(pts), dtype=bool)
    for i in range(len(outline)):
        (x1, y1), (x2, y2) = outline[i], outline[(i + 1) % len(outline)]
        crosses = (y1 > pts[:, 1]) != (y2 > pts[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x1 + (pts[:, 1] - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (xc > pts[:, 0])
    return inside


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


def _in_triangle(p: np.ndarray, tri: np.ndarray) -> bool:
    s = [_cross2(tri[(i + 1) % 3] - tri[i], p - tri[i]) for i in range(3)]
    return all(v >= 0 for v in s) or all(v <= 0 for v in s)


def cup_corners(head: np.ndarray, side: float, yaw: float) -> np.ndarray:
    """(3, 2) corners of a triangular cup: the first at ``yaw`` from its centre [mm]."""
    R = side / math.sqrt(3.0)
    return np.array([[head[0] + R * math.cos(yaw + k * 2 * math.pi / 3), head[1] + R * math.sin(yaw + k * 2 * math.pi / 3)]
                     for k in range(3)])


def segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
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


def point_segment_xy(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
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


def segment_polygon_xy(poly: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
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
        d = np.minimum(d, point_segment_xy(p, a, b))
        d = np.minimum(d, point_segment_xy(q, a, b))
        # Proper crossing: p, q on opposite sides of a-b and a, b on opposite sides of p-q.
        sa = e[0] * (a[:, 1] - p[1]) - e[1] * (a[:, 0] - p[0])
        sb = e[0] * (b[:, 1] - p[1]) - e[1] * (b[:, 0] - p[0])
        sp = ab[:, 0] * (p[1] - a[:, 1]) - ab[:, 1] * (p[0] - a[:, 0])
        sq = ab[:, 0] * (q[1] - a[:, 1]) - ab[:, 1] * (q[0] - a[:, 0])
        d = np.where((sa * sb < 0) & (sp * sq < 0), 0.0, d)
    out[rest] = d
    return out


def point_in_polygon(poly: np.ndarray, x: float, y: float) -> bool:
    inside = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x1 + (y - y1) * (x2 - x1) / (y2 - y1) > x:
            inside = not inside
    return inside


def edge_distance(poly: np.ndarray, x: float, y: float) -> float:
    best = math.inf
    p = np.array([x, y])
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ab = b - a
        L2 = float(ab @ ab)
        t = 0.0 if L2 == 0 else min(1.0, max(0.0, float((p - a) @ ab) / L2))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best


def triangle_distance(p: np.ndarray, tri: np.ndarray) -> float:
    """Distance of point ``p`` to the triangle ``tri`` (0 inside) [mm]."""
    def cross(u: np.ndarray, v: np.ndarray) -> float:
        return float(u[0] * v[1] - u[1] * v[0])
    signs = [cross(tri[(i + 1) % 3] - tri[i], p - tri[i]) for i in range(3)]
    if all(s >= 0 for s in signs) or all(s <= 0 for s in signs):
        return 0.0
    best = math.inf
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        ab = b - a
        t = min(1.0, max(0.0, float((p - a) @ ab) / float(ab @ ab)))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best
