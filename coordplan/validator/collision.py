"""The collision pass: every arm body against the sheet, the bench and the agents at every sample
(coal distances behind cheap lower bounds), the arm's own bodies against each other, and what
was measured (the least clearances) for the report."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import coal
import numpy as np

from coordplan.planfile.model import PlanFile, RobotInfo
from coordplan.validator.chain import dh_frames
from coordplan.validator.common import require
from coordplan.validator.geometry import point_segment_xy, segment_distance, segment_placement, segment_polygon_xy
from coordplan.validator.obstacles import Obstacle, bench_obstacles, fixture_obstacles, sheet_obstacles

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


def stroke_mask(plan: PlanFile, t: np.ndarray) -> np.ndarray:
    """True at samples inside any hole's stroke (the bit may be in the sheet there)."""
    m = np.zeros(len(t), dtype=bool)
    for h in plan.holes:
        i0 = int(np.searchsorted(t, h.drill_start_s - 1e-6, side="left"))
        i1 = int(np.searchsorted(t, h.drill_end_s + 1e-6, side="right"))
        m[i0:i1] = True
    return m


def _lower_bound(body: _Body, obs: Obstacle, a: np.ndarray, b: np.ndarray, low: np.ndarray,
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
        h = np.maximum(point_segment_xy(np.array(obs.xy[:2]), a[:, :2], b[:, :2]) - obs.xy[2], 0.0)
        bound = np.maximum(bound, np.hypot(h, v) - body.radius)
    if obs.poly is not None:  # the outline: tighter than its circle, dearer; only where it may count
        sel = np.where(bound < thr)[0]
        if len(sel):
            h = segment_polygon_xy(obs.poly, a[sel, :2], b[sel, :2])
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
        d = segment_distance(a, b, np.broadcast_to(p, (n, 3)).copy(), np.broadcast_to(q, (n, 3)).copy())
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
    obstacles = sheet_obstacles(plan) + bench_obstacles(plan) + fixture_obstacles(plan)
    groups: list[tuple[str, list[Obstacle]]] = []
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

    def exact(body: _Body, k: int, a: np.ndarray, b: np.ndarray, obs: Obstacle) -> float:
        res.clear()
        report.coal_calls += 1
        tf = placed.get((body.name, k))
        if tf is None:  # a body near several tiles or obstacles at one sample is placed once
            tf = placed[(body.name, k)] = segment_placement(a[k], b[k])
        return float(coal.distance(shapes[body.name], tf, obs.shape, obs.placement, req, res))

    # Self pairs: frames at least SELF_FRAME_GAP apart and apart at the home pose (the
    # allowed-collision rule: bodies that overlap by design, e.g. the spindle on the flange, are
    # not a pair).
    F0 = dh_frames(robot, np.asarray(robot.home)[None])
    pairs = []
    for i, bi in enumerate(moving):
        for bj in moving[i + 1:]:
            if abs(bi.frame - bj.frame) < SELF_FRAME_GAP:
                continue
            ai, ei = _ends(F0, bi)
            aj, ej = _ends(F0, bj)
            d = float(segment_distance(ai, ei, aj, ej)[0]) - bi.radius - bj.radius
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
            bound = segment_distance(ai[near], ei[near], aj[near], ej[near]) - bi.radius - bj.radius
            for kk in _ascending_below(bound, report.pairs.get(key, PairMinimum()).distance):
                if bound[kk] >= _stop(report.pairs.get(key, PairMinimum()).distance, self_clear):
                    break
                k = int(near[kk])
                res.clear()
                report.coal_calls += 1
                d = float(coal.distance(shapes[bi.name], segment_placement(ai[k], ei[k]), shapes[bj.name],
                                        segment_placement(aj[k], ej[k]), req, res))
                pm = report.pairs.setdefault(key, PairMinimum())
                if d < pm.distance:
                    pm.distance, pm.time = d, float(tt[k])
                if d < self_clear - CLEARANCE_SLACK_MM:
                    prev = worst_bad.get(key)
                    if prev is None or d < prev[0]:
                        worst_bad[key] = (d, float(tt[k]))

    def bodies_at(lo: int) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, np.ndarray]]:
        """Every moving body's axis ends and lowest point over the chunk starting at sample lo."""
        F = dh_frames(robot, Q[lo:lo + CHUNK])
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
