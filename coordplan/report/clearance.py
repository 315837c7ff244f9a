"""The report's own clearance check: how high the arm's bodies are above the sheet, at every sample.

Computed from the plan file alone with numpy (no planner code, no Pinocchio, no coal): the DH
table (standard DH, ``A = Rz(q + offset) Tz(d) Tx(a) Rx(alpha)``), ``base_in_world``, ``tool``
(flange -> tool frame), the collision bodies (capsules and cylinders on the frames 0 = base,
1..6 = after joint k, 7 = tool), the sheet's outline and its polynomial top surface.

The measure is the **vertical gap** of a body above the sheet's top surface: the smallest
``z - s(x, y)`` over the body's points, ``s`` being the surface height. With ``g = grad s`` at the
body's end and ``n = (-g_x, -g_y, 1)`` (the surface's upward normal, not normalised), the gap of a
capsule of radius ``r`` is ``min over its two ends (z_e - s(x_e, y_e)) - r |n|``, and of a cylinder
with unit axis ``u`` ``min over its two end discs (z_e - s(x_e, y_e)) - r sqrt(|n|^2 - (n.u)^2)``.
On a flat sheet (``n = (0, 0, 1)``) these are the familiar ``min(end z) - r`` and
``min(end z) - r sqrt(1 - u_z^2)``; on a plane they are exact, on a curved sheet first order (the
tangent plane at the end). A point's height above a plane is its distance along the normal divided
by the cosine of the slope, so the gap is never below coal's distance, and where the closest
points lie inside the outline it is that distance / cos(slope) (x 1.0008 at M3's 2.3 deg).

Cost: the kinematics and the lowest points are a few numpy operations per body over all samples;
the edge search runs only where a body's lowest point is beside the sheet and no other body is
already lower over it (M3 fast, 21 188 samples: 0.3 s for the whole curve).

Two curves, both over every trajectory sample:

- ``over_sheet``: the gap above the sheet itself, counting only body points over its outline (a
  body whose lowest point is beside the sheet but which reaches over its edge gets the smallest
  gap along the outline's edges: the vertical line through each edge point is cast against the
  capsule or cylinder, exactly, and the smallest gap along an edge found by a grid and a
  golden-section search, the gap being convex along a line for a plane). This is the quantity to
  compare with the validator's distances.
- ``anywhere``: the gap above the surface *extended beyond the outline*, every body counted
  wherever it is: the planner's rule ("the arm stays above the sheet's top surface plus the
  clearance everywhere", docs/collision.md).

Only the arm's moving, non-cutting bodies count (frames 1..7 except the bit), as in the validator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely

from coordplan.planfile.surface import monomials, polynomial_height

if TYPE_CHECKING:
    from coordplan.planfile.model import PlanFile, RobotInfo, SheetInfo, Surface

#: Samples per chunk of the vectorised kinematics (memory: 8 frames x 16 doubles a sample) [-].
CHUNK = 50_000
#: Grid points per outline edge that bracket a body's smallest gap along it [-], then
#: golden-section steps (the bracket of two grid cells shrinks by 0.618 a step: 40 steps take
#: 2 x 1120 mm / 23 to 1e-6 mm) [-].
EDGE_GRID = 24
EDGE_GOLDEN_STEPS = 40
#: Frame number of the tool frame (after the six DH frames).
TOOL_FRAME = 7


@dataclass(frozen=True)
class Body:
    """One collision body: a capsule or cylinder whose axis runs from ``a`` to ``b`` in its frame [mm]."""

    name: str
    frame: int
    cylinder: bool
    a: np.ndarray
    b: np.ndarray
    radius: float
    cutting: bool


def bodies(robot: RobotInfo) -> list[Body]:
    """The plan's collision bodies (``robot.bodies``), in file order."""
    return [Body(b.name, b.frame, b.shape == "cylinder", np.asarray(b.a_mm, dtype=float),
                 np.asarray(b.b_mm, dtype=float), b.radius_mm, b.cutting) for b in robot.bodies or []]


def arm_bodies(robot: RobotInfo) -> list[Body]:
    """The bodies the clearance is about: moving (frame >= 1) and not cutting (not the bit)."""
    return [b for b in bodies(robot) if b.frame >= 1 and not b.cutting]


# --- kinematics ---------------------------------------------------------------------------------

def samples(robot: RobotInfo) -> tuple[np.ndarray, np.ndarray]:
    """The trajectory's sample times t (n,) [s] and joint angles q (n, 6) [rad], held in memory
    (``SampledTrajectory``) or inline (``InlineTrajectory``).

    Raises:
        ValueError: the trajectory is only a reference to its file (``load_plan`` reads the samples).
    """
    from coordplan.planfile.model import TrajectoryRef

    tr = robot.trajectory
    if isinstance(tr, TrajectoryRef):
        raise ValueError(f"robot.trajectory: the samples are in {tr.file}, not loaded (load_plan reads them)")
    t = np.asarray(tr.t, dtype=float)
    return t, np.asarray(tr.q, dtype=float).reshape(len(t), 6)


def frames(robot: RobotInfo, Q: np.ndarray) -> np.ndarray:
    """(n, 8, 4, 4) world transforms for samples Q (n, 6): base, the six DH frames, the tool frame."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    n = len(Q)
    base = np.asarray(robot.base_in_world, dtype=float)
    tool = np.asarray(robot.tool, dtype=float)
    F = np.empty((n, 8, 4, 4))
    F[:, 0] = base
    T = np.broadcast_to(base, (n, 4, 4))
    for k, row in enumerate(robot.dh):
        th = Q[:, k] + row.theta_offset_rad
        d, a, al = row.d_mm, row.a_mm, row.alpha_rad
        ct, st, ca, sa = np.cos(th), np.sin(th), math.cos(al), math.sin(al)
        A = np.zeros((n, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, a * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, a * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, d
        A[:, 3, 3] = 1.0
        T = T @ A
        F[:, k + 1] = T
    F[:, TOOL_FRAME] = T @ tool
    return F


def ends(F: np.ndarray, body: Body) -> tuple[np.ndarray, np.ndarray]:
    """World ends of a body's axis, (n, 3) each."""
    M = F[:, body.frame]
    return M[:, :3, :3] @ body.a + M[:, :3, 3], M[:, :3, :3] @ body.b + M[:, :3, 3]


# --- the sheet ----------------------------------------------------------------------------------

def _uv(surf: Surface, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The polynomial's variables at (x, y): ``u = (x - x0)/scale``, ``v = (y - y0)/scale`` [-], and the scale [mm]."""
    assert surf.centre_mm is not None and surf.scale_mm is not None  # the planner writes both
    (x0, y0), sc = surf.centre_mm, surf.scale_mm
    return (x - x0) / sc, (y - y0) / sc, sc


def surface_height(sheet: SheetInfo, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The sheet's top z at (x, y) [mm] (coordplan.planfile.surface: the format's definition)."""
    surf = sheet.surface
    assert surf.centre_mm is not None and surf.scale_mm is not None  # the planner writes both
    return polynomial_height(surf.centre_mm, surf.scale_mm, surf.degree, surf.coefficients_mm, x, y)


def surface_gradient(sheet: SheetInfo, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ds/dx, ds/dy) of the top surface at (x, y) [-], analytic."""
    u, v, sc = _uv(sheet.surface, np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    shape = np.broadcast(u, v).shape
    gx, gy = np.zeros(shape), np.zeros(shape)
    for c, (i, j) in zip(sheet.surface.coefficients_mm, monomials(sheet.surface.degree)):
        if i:
            gx = gx + c * i * u ** (i - 1) * v**j / sc
        if j:
            gy = gy + c * j * u**i * v ** (j - 1) / sc
    return gx, gy


def max_slope_rad(sheet: SheetInfo, n: int = 41) -> float:
    """The sheet's steepest slope over its outline's bounding box [rad] (sampled on an n x n grid)."""
    out = np.asarray(sheet.outline, dtype=float)
    X, Y = np.meshgrid(np.linspace(out[:, 0].min(), out[:, 0].max(), n), np.linspace(out[:, 1].min(), out[:, 1].max(), n))
    gx, gy = surface_gradient(sheet, X, Y)
    return float(np.arctan(np.sqrt(gx**2 + gy**2).max()))


def inside(outline: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """True where (x, y) lies inside the polygon ``outline`` (shapely; any simple shape)."""
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    return np.asarray(shapely.contains_xy(shapely.Polygon(np.asarray(outline, dtype=float)), x, y), dtype=bool)


# --- gaps ---------------------------------------------------------------------------------------

def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    L = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(L > 0, L, 1.0), L[..., 0]


def _tangent_lowest(sheet: SheetInfo, body: Body, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The body's smallest ``z - s`` with the tangent plane at each end: (gap (n,), point (n, 3))."""
    u, _ = _unit(B - A)
    best_gap = np.full(len(A), np.inf)
    best_pt = np.zeros_like(A)
    for E in (A, B):
        gx, gy = surface_gradient(sheet, E[:, 0], E[:, 1])
        n = np.column_stack([-gx, -gy, np.ones(len(E))])
        if body.cylinder:
            w = n - np.einsum("ij,ij->i", n, u)[:, None] * u  # n's part across the axis
        else:
            w = n
        wu, wl = _unit(w)
        gap = E[:, 2] - surface_height(sheet, E[:, 0], E[:, 1]) - body.radius * wl
        pt = E - body.radius * wu
        better = gap < best_gap
        best_gap = np.where(better, gap, best_gap)
        best_pt = np.where(better[:, None], pt, best_pt)
    return best_gap, best_pt


def lowest_z_on_vertical(body: Body, A: np.ndarray, B: np.ndarray, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """z where the vertical line through (X, Y) first enters the body from below (inf: it misses).

    A, B: (n, 3) axis ends; X, Y: (n, m) query points; returns (n, m). Exact: the candidates are
    the side's lower intersection within the axis' extent and, for a capsule, the two end spheres,
    for a cylinder, the two end discs; the entry is the lowest candidate.
    """
    r = body.radius
    D = B - A
    u, L = _unit(D)
    ux, uy, uz = (u[:, k][:, None] for k in range(3))
    mx, my, mz = X - A[:, 0][:, None], Y - A[:, 1][:, None], -A[:, 2][:, None]  # ray origin (X, Y, 0) - A
    z = np.full(X.shape, np.inf)
    # Side: |m_perp + z w_perp|^2 = r^2 with w = (0, 0, 1).
    mu = mx * ux + my * uy + mz * uz
    px, py, pz = mx - mu * ux, my - mu * uy, mz - mu * uz
    wx, wy, wz = -uz * ux, -uz * uy, 1.0 - uz * uz
    a = wx * wx + wy * wy + wz * wz  # = 1 - uz^2
    b = px * wx + py * wy + pz * wz
    c = px * px + py * py + pz * pz - r * r
    disc = b * b - a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        zs = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    s = mu + zs * uz  # axial coordinate of the hit
    ok = (a > 1e-12) & (disc >= 0.0) & (s >= 0.0) & (s <= L[:, None])
    z = np.where(ok, zs, z)
    for E in (A, B):
        ex, ey, ez = E[:, 0][:, None], E[:, 1][:, None], E[:, 2][:, None]
        if not body.cylinder:
            rho2 = (X - ex) ** 2 + (Y - ey) ** 2
            zc = ez - np.sqrt(np.maximum(r * r - rho2, 0.0))
            z = np.where(rho2 <= r * r, np.minimum(z, zc), z)
        else:
            # Disc: the plane through E normal to u, within r of E.
            with np.errstate(divide="ignore", invalid="ignore"):
                zc = ez - ((X - ex) * ux + (Y - ey) * uy) / uz
            rad2 = (X - ex) ** 2 + (Y - ey) ** 2 + (zc - ez) ** 2
            okc = (np.abs(uz) > 1e-12) & (rad2 <= r * r)
            z = np.where(okc, np.minimum(z, zc), z)
    return z


def _edge_minimum(sheet: SheetInfo, body: Body, A: np.ndarray, B: np.ndarray, outline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The body's smallest gap above the surface along the outline's edges: (gap (n,), point (n, 3))."""
    n = len(A)
    r = body.radius
    best = np.full(n, np.inf)
    best_pt = np.zeros((n, 3))
    for i in range(len(outline)):
        P0, P1 = outline[i], outline[(i + 1) % len(outline)]
        e = P1 - P0
        Le = float(np.linalg.norm(e))
        if Le <= 0:
            continue
        t = e / Le
        nrm = np.array([-t[1], t[0]])
        mu_a, mu_b = (A[:, :2] - P0) @ t, (B[:, :2] - P0) @ t
        da, db = (A[:, :2] - P0) @ nrm, (B[:, :2] - P0) @ nrm
        reach = ~(((da > r) & (db > r)) | ((da < -r) & (db < -r)))
        lo = np.clip(np.minimum(mu_a, mu_b) - r, 0.0, Le)
        hi = np.clip(np.maximum(mu_a, mu_b) + r, 0.0, Le)
        sel = np.where(reach & (hi > lo))[0]
        if not len(sel):
            continue
        As, Bs, lo, hi = A[sel], B[sel], lo[sel], hi[sel]

        def f(mu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            # Called only within this iteration (its loop variables are the ones meant).
            X, Y = P0[0] + mu * t[0], P0[1] + mu * t[1]  # noqa: B023
            zb = lowest_z_on_vertical(body, As, Bs, X, Y)  # noqa: B023
            return zb - surface_height(sheet, X, Y), X, Y

        grid = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, EDGE_GRID)[None, :]
        g, _, _ = f(grid)
        k = np.argmin(g, axis=1)
        step = (hi - lo) / (EDGE_GRID - 1)
        a_ = np.maximum(grid[np.arange(len(sel)), k] - step, lo)
        b_ = np.minimum(grid[np.arange(len(sel)), k] + step, hi)
        phi = (math.sqrt(5.0) - 1.0) / 2.0
        c_, d_ = b_ - phi * (b_ - a_), a_ + phi * (b_ - a_)
        fc, fd = f(c_[:, None])[0][:, 0], f(d_[:, None])[0][:, 0]
        for _ in range(EDGE_GOLDEN_STEPS):
            left = fc <= fd  # the minimum lies in [a, d]: d <- c; else in [c, b]: c <- d
            a_, b_ = np.where(left, a_, c_), np.where(left, d_, b_)
            c_new, d_new = np.where(left, b_ - phi * (b_ - a_), d_), np.where(left, c_, a_ + phi * (b_ - a_))
            probe = np.where(left, c_new, d_new)
            fp = f(probe[:, None])[0][:, 0]
            fc, fd = np.where(left, fp, fd), np.where(left, fc, fp)
            c_, d_ = c_new, d_new
        rows = np.arange(len(sel))
        mu_gold = np.where(fc <= fd, c_, d_)
        g_gold = np.minimum(fc, fd)
        use_grid = g[rows, k] < g_gold  # the grid's best stays a candidate
        mu = np.where(use_grid, grid[rows, k], mu_gold)
        gmin = np.where(use_grid, g[rows, k], g_gold)
        better = gmin < best[sel]
        idx = sel[better]
        best[idx] = gmin[better]
        xs, ys = P0[0] + mu[better] * t[0], P0[1] + mu[better] * t[1]
        best_pt[idx] = np.column_stack([xs, ys, gmin[better] + surface_height(sheet, xs, ys)])
    return best, best_pt


def body_gaps(sheet: SheetInfo, body: Body, A: np.ndarray, B: np.ndarray,
              only_below: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """One body's gaps at each sample: ``anywhere`` (above the extended surface) and ``over_sheet``
    (inf where no point of the body is over the sheet), with the points that realise them.

    ``only_below`` (n,): skip the edge search where the body's ``anywhere`` gap (a lower bound of
    its gap over the sheet) is already at least this (another body is lower there); ``over_sheet``
    is then left inf at those samples.
    """
    outline = np.asarray(sheet.outline, dtype=float)
    g_any, p_any = _tangent_lowest(sheet, body, A, B)
    ins = inside(outline, p_any[:, 0], p_any[:, 1])
    g_over, p_over = np.where(ins, g_any, np.inf), np.where(ins[:, None], p_any, 0.0)
    # Beside the sheet: the smallest gap is on the outline, if the body reaches over it.
    todo = ~ins if only_below is None else ~ins & (g_any < only_below)
    out = np.where(todo)[0]
    if len(out):
        lo, hi = outline.min(axis=0), outline.max(axis=0)
        bx0 = np.minimum(A[out, :2], B[out, :2]) - body.radius
        bx1 = np.maximum(A[out, :2], B[out, :2]) + body.radius
        near = out[np.all((bx1 >= lo) & (bx0 <= hi), axis=1)]
        if len(near):
            g_e, p_e = _edge_minimum(sheet, body, A[near], B[near], outline)
            g_over[near], p_over[near] = g_e, p_e
    return {"anywhere": g_any, "anywhere_point": p_any, "over_sheet": g_over, "over_sheet_point": p_over}


@dataclass
class ClearanceCurve:
    """Clearance against time, from the plan's own DH table.

    Attributes:
        t: Sample times (n,) [s].
        over_sheet, anywhere: Smallest gap of any arm body per sample (n,) [mm] (inf: none over
            the sheet).
        over_body, any_body: Index into ``names`` of the body that realises it (-1: none).
        names: The arm bodies' names.
        slope_rad: The sheet's steepest slope [rad].
    """

    t: np.ndarray
    over_sheet: np.ndarray
    anywhere: np.ndarray
    over_body: np.ndarray
    any_body: np.ndarray
    names: list[str]
    slope_rad: float

    def minimum(self, which: str = "over_sheet") -> tuple[float, float, str]:
        """(smallest gap [mm], when [s], which body) of ``over_sheet`` or ``anywhere``."""
        g = self.over_sheet if which == "over_sheet" else self.anywhere
        who = self.over_body if which == "over_sheet" else self.any_body
        if not len(g) or not np.isfinite(g).any():
            return math.inf, 0.0, ""
        k = int(np.argmin(g))
        return float(g[k]), float(self.t[k]), self.names[int(who[k])]


def clearance_curve(plan: PlanFile, chunk: int = CHUNK) -> ClearanceCurve:
    """Every trajectory sample's smallest gap of the arm's bodies above the sheet (vectorised)."""
    robot, sheet = plan.robot, plan.sheet
    assert sheet is not None  # has_bodies(plan)
    arm = arm_bodies(robot)
    t, Q = samples(robot)
    over, anyw = np.full(len(t), np.inf), np.full(len(t), np.inf)
    ob, ab = np.full(len(t), -1), np.full(len(t), -1)
    for lo in range(0, len(t), chunk):
        sl = slice(lo, min(len(t), lo + chunk))
        F = frames(robot, Q[sl])
        E = [ends(F, b) for b in arm]
        # Pass 1 (cheap): every body's lowest point; where it lies over the sheet that is its gap
        # there, and the smallest such gap bounds the rest.
        low = [_tangent_lowest(sheet, b, *e) for b, e in zip(arm, E)]
        outline = np.asarray(sheet.outline, dtype=float)
        bound = np.full(sl.stop - sl.start, np.inf)
        for g, p in low:
            bound = np.minimum(bound, np.where(inside(outline, p[:, 0], p[:, 1]), g, np.inf))
        # Pass 2: the gaps over the sheet, the edge search only where a body could be the lowest.
        for j, (body, e) in enumerate(zip(arm, E)):
            gg = body_gaps(sheet, body, *e, only_below=bound)
            for cur, who, val in ((over, ob, gg["over_sheet"]), (anyw, ab, gg["anywhere"])):
                better = val < cur[sl]
                cur[sl] = np.where(better, val, cur[sl])
                who[sl] = np.where(better, j, who[sl])
            bound = np.minimum(bound, gg["over_sheet"])
    return ClearanceCurve(t, over, anyw, ob, ab, [b.name for b in arm], max_slope_rad(sheet))


def decimate_min(y: np.ndarray, max_points: int) -> np.ndarray:
    """Indices of at most ~max_points samples: each window of consecutive samples keeps its
    smallest y, so every minimum survives the thinning (inf where a window has no finite y)."""
    n = len(y)
    w = max(1, math.ceil(n / max_points))
    if w == 1:
        return np.arange(n)
    m = (n // w) * w
    idx = np.argmin(y[:m].reshape(-1, w), axis=1) + np.arange(0, m, w)
    if m < n:
        idx = np.r_[idx, m + int(np.argmin(y[m:]))]
    return idx


#: Relative slack when comparing the vertical gap with coal's distance [-]: the gap is at least the
#: distance and at most distance / cos(slope) where the closest points are inside the outline
#: (1/cos(2.3 deg) - 1 = 8.0e-4 on M3); 1e-3 covers sheets up to 2.56 deg.
GAP_VS_DISTANCE_REL = 1e-3
#: Absolute slack [mm]: the file's joint angles carry 1e-9 rad (1e-6 mm at 1 m).
GAP_VS_DISTANCE_MM = 1e-6


def required_clearance_mm(plan: PlanFile) -> float:
    """The clearance the arm keeps above the sheet [mm]: ``collision.clearance_mm``, else ``process.clearance_mm``."""
    return (plan.process if plan.collision is None else plan.collision).clearance_mm


def least_clearance(plan: PlanFile, curve: ClearanceCurve) -> dict[str, Any]:
    """The moment to show: the validator's record (``plan.clearance``) unless the independent
    curve proves a smaller distance (a vertical gap is never below the distance, so a gap below
    the record means the record is not the minimum); then the curve's minimum. The result's
    ``record`` is that ClearanceSummary (None without one)."""
    rec = plan.clearance
    g, tg, bg = curve.minimum("over_sheet")
    out: dict[str, Any] = {"independent": {"min_mm": g, "time_s": tg, "body": bg, "obstacle": "sheet"}, "record": rec}
    if rec is not None and not g < rec.min_mm * (1.0 - GAP_VS_DISTANCE_REL) - GAP_VS_DISTANCE_MM:
        out.update({"source": "validator", "time_s": rec.time_s, "min_mm": rec.min_mm, "body": rec.body,
                    "obstacle": rec.obstacle, "measure": "distance (coal)"})
    else:
        out.update({"source": "independent", "time_s": tg, "min_mm": g, "body": bg, "obstacle": "sheet",
                    "measure": "height above the sheet"})
    return out


# --- the pose at one moment ----------------------------------------------------------------------

def sample_at(plan: PlanFile, time: float) -> int:
    """Index of the trajectory sample nearest ``time``."""
    t, _ = samples(plan.robot)
    return int(np.argmin(np.abs(t - float(time))))


def pose(plan: PlanFile, time: float) -> dict[str, Any]:
    """Every body's world axis ends at the sample nearest ``time``, the TCP, and each arm body's
    gaps (over the sheet, anywhere) with the points that realise them."""
    robot, sheet = plan.robot, plan.sheet
    k = sample_at(plan, time)
    t, Q = samples(robot)
    q = Q[k]
    F = frames(robot, q[None])
    out = []
    for b in bodies(robot):
        A, B = ends(F, b)
        item = {"body": b, "a": A[0], "b": B[0]}
        if b.frame >= 1 and not b.cutting:
            assert sheet is not None  # has_bodies(plan)
            g = body_gaps(sheet, b, A, B)
            item.update({kk: (float(v[0]) if v.ndim == 1 else v[0]) for kk, v in g.items()})
        out.append(item)
    return {"index": k, "t": float(t[k]), "q": q, "bodies": out,
            "tcp": F[0, TOOL_FRAME, :3, 3], "base": F[0, 0, :3, 3], "drill_axis": F[0, TOOL_FRAME, :3, 2]}


# --- outlines in projection ----------------------------------------------------------------------

def hull(P: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points (Andrew's monotone chain), counter-clockwise."""
    P = np.unique(np.round(P, 9), axis=0)
    if len(P) < 3:
        return P

    def half(pts: np.ndarray) -> list[np.ndarray]:
        h: list[np.ndarray] = []
        for p in pts:
            while len(h) >= 2 and ((h[-1][0] - h[-2][0]) * (p[1] - h[-2][1]) - (h[-1][1] - h[-2][1]) * (p[0] - h[-2][0])) <= 0:
                h.pop()
            h.append(p)
        return h

    lower, upper = half(P), half(P[::-1])
    return np.array(lower[:-1] + upper[:-1])


def projected_outline(body: Body, A: np.ndarray, B: np.ndarray, axes: np.ndarray, n: int = 72) -> np.ndarray:
    """The body's outline in an orthographic projection onto the plane of the two orthonormal
    rows of ``axes`` (2, 3): a stadium for a capsule (its spheres project to circles of its radius),
    the hull of the two end discs' projections for a cylinder (a rectangle when the axis lies in
    the plane). Returns a closed polygon (m, 2)."""
    phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    if body.cylinder:
        u, _ = _unit((B - A)[None])
        u = u[0]
        helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(u, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        ring = body.radius * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
        pts = np.vstack([A + ring, B + ring]) @ axes.T
    else:
        circ = body.radius * np.column_stack([np.cos(phi), np.sin(phi)])
        pts = np.vstack([axes @ A + circ, axes @ B + circ])
    return hull(pts)


def summary(plan: PlanFile, curve: ClearanceCurve | None) -> dict[str, Any] | None:
    """For the page and report.md: the validator's record, the independent minimum (over the sheet
    and anywhere), the required clearance, and whether the two agree. ``record`` is
    ``plan.clearance`` (a ClearanceSummary, None without one)."""
    if curve is None:
        return None
    rec = plan.clearance
    need = required_clearance_mm(plan)
    g, tg, bg = curve.minimum("over_sheet")
    ga, ta, ba = curve.minimum("anywhere")
    out: dict[str, Any] = {"required_mm": need, "record": rec, "slope_deg": math.degrees(curve.slope_rad),
                           "over_sheet": {"min_mm": g, "time_s": tg, "body": bg},
                           "anywhere": {"min_mm": ga, "time_s": ta, "body": ba}, "samples": len(curve.t)}
    if rec is not None:
        out["record_overstates"] = bool(g < rec.min_mm * (1.0 - GAP_VS_DISTANCE_REL) - GAP_VS_DISTANCE_MM)
    out["below_required"] = bool(min(g, ga) < need - GAP_VS_DISTANCE_MM)
    return out


__all__ = ["Body", "ClearanceCurve", "arm_bodies", "bodies", "body_gaps", "clearance_curve", "decimate_min", "ends",
           "frames", "inside", "least_clearance", "lowest_z_on_vertical", "max_slope_rad", "pose", "projected_outline",
           "hull", "required_clearance_mm", "sample_at", "samples", "summary", "surface_gradient", "surface_height"]
