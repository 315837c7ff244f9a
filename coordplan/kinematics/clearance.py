"""The lowest points of the arm's collision bodies, as smooth CasADi functions (for the NLP and the
planner's own sample checks).

Each body is covered by *check discs*: points on its axis, each standing for the cross-section
there. A capsule's cross-section is a sphere of its radius, so the lowest point of a check point
is ``z - r``. A cylinder's cross-section is a disc perpendicular to the axis u, whose lowest point
is ``z - r sqrt(u_x^2 + u_y^2)``; the square root is smoothed as ``sqrt(u_x^2 + u_y^2 + eps^2)``,
which only lowers the point (by at most ``r * eps``), so the constraint stays conservative.

Above a flat, horizontal surface the body's lowest point is the lowest of its two end points, so
the ends are enough; ``spacing`` adds points along the axis for curved surfaces, where the
height under each point is looked up separately.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from coordplan.kinematics.casadi_fk import frames_symbolic
from coordplan.kinematics.chain import BASE_FRAME, Body, Chain, Shape

#: Smoothing of |u_xy| in a cylinder's lowest point [-]: lowers the point by at most r * 1e-3.
RIM_SMOOTHING = 1e-3


@dataclass(frozen=True)
class CheckPoint:
    """One check disc of a body.

    Attributes:
        body: Name of the body.
        frame: Frame the body is attached to.
        point: Centre of the disc in that frame [mm].
        axis: Unit axis of the body in that frame (cylinders) or None (capsules: a sphere).
        radius: Radius [mm].
    """

    body: str
    frame: int
    point: tuple[float, float, float]
    axis: tuple[float, float, float] | None
    radius: float


def check_points(bodies: tuple[Body, ...], spacing: float | None = None) -> tuple[CheckPoint, ...]:
    """Check discs of ``bodies``: both ends of every axis, and with ``spacing`` [mm] interior
    points at most that far apart."""
    out: list[CheckPoint] = []
    for b in bodies:
        a, e = np.array(b.a, dtype=float), np.array(b.b, dtype=float)
        L = float(np.linalg.norm(e - a))
        n = 1 if spacing is None or L == 0.0 else max(1, math.ceil(L / spacing))
        axis = None
        if b.shape == Shape.CYLINDER:
            if L == 0.0:
                raise ValueError(f"body {b.name}: a cylinder needs an axis of nonzero length")
            d = (e - a) / L
            axis = (float(d[0]), float(d[1]), float(d[2]))
        for i in range(n + 1):
            p = a + (e - a) * (i / n)
            out.append(CheckPoint(b.name, b.frame, (float(p[0]), float(p[1]), float(p[2])), axis, float(b.radius)))
    return tuple(out)


def lowest_points_symbolic(chain: Chain, q: ca.SX, points: tuple[CheckPoint, ...],
                           frames: list[ca.SX] | None = None) -> ca.SX:
    """3 x P: for each check disc, the world x, y of its centre and the z of its lowest point [mm]
    (``frames``: the chain's frames at ``q`` when the caller has them already)."""
    frames = frames if frames is not None else frames_symbolic(chain, q)
    cols = []
    for cp in points:
        T = frames[cp.frame]
        c = ca.mtimes(T, ca.SX([cp.point[0], cp.point[1], cp.point[2], 1.0]))[:3]
        drop: Any
        if cp.axis is None:
            drop = cp.radius
        else:
            u = ca.mtimes(T[:3, :3], ca.SX(cp.axis))
            drop = cp.radius * ca.sqrt(u[0] ** 2 + u[1] ** 2 + RIM_SMOOTHING**2)
        cols.append(ca.vertcat(c[0], c[1], c[2] - drop))
    return ca.horzcat(*cols) if cols else ca.SX(3, 0)


def clearance_bodies(chain: Chain) -> tuple[Body, ...]:
    """The bodies that must keep their clearance from the sheet: every moving body except the
    drill bit, which may pass the surface during its stroke."""
    return tuple(b for b in chain.bodies if b.frame != BASE_FRAME and not b.cutting)


#: Configurations sampled to find check discs that never move vertically or coincide [-].
PRUNE_SAMPLES = 64
#: Two check discs closer than this at every sample are the same point [mm].
SAME_POINT_MM = 1e-6


def _prune(chain: Chain, pts: tuple[CheckPoint, ...]) -> tuple[CheckPoint, ...]:
    """Drop check discs that cannot decide the clearance: those whose lowest point's height does
    not change with the joints (on the column: fixed by the mounting; kept apart and checked once
    by :func:`fixed_points`), and those at the same point as another disc of larger radius."""
    q = ca.SX.sym("q", 6)
    f = ca.Function("low_all", [q], [lowest_points_symbolic(chain, q, pts)])
    rng = np.random.default_rng(0)
    Q = rng.uniform(np.array(chain.lower), np.array(chain.upper), size=(PRUNE_SAMPLES, 6))
    L = np.stack([np.asarray(f(qi)) for qi in Q])  # S x 3 x P
    moving = np.ptp(L[:, 2, :], axis=0) > SAME_POINT_MM
    keep = []
    for k, cp in enumerate(pts):
        if not moving[k]:
            continue
        centre = L[:, :2, k]
        dominated = False
        for j, _other in enumerate(pts):
            if j == k or not moving[j]:
                continue
            same_xy = np.abs(L[:, :2, j] - centre).max() <= SAME_POINT_MM
            never_higher = np.all(L[:, 2, j] <= L[:, 2, k] + SAME_POINT_MM)
            strictly_lower = bool((L[:, 2, j] < L[:, 2, k] - SAME_POINT_MM).any())
            # j stands for k: the same point, never higher (a tie keeps the first of the two).
            if same_xy and never_higher and (strictly_lower or j < k):
                dominated = True
                break
        if not dominated:
            keep.append(cp)
    return tuple(keep)


def fixed_points(chain: Chain) -> tuple[CheckPoint, ...]:
    """The check discs whose height never changes (checked once, e.g. against the home pose)."""
    pts = check_points(clearance_bodies(chain))
    kept = set(_prune(chain, pts))
    return tuple(cp for cp in pts if cp not in kept)


@functools.lru_cache(maxsize=16)
def lowest_points_function(chain: Chain, spacing: float | None = None, prune: bool = True
                           ) -> tuple[ca.Function, tuple[CheckPoint, ...]]:
    """``low(q) -> 3 x P`` (x, y, lowest z of every check disc) for the clearance bodies, and the
    check discs (built once per chain and spacing); ``prune`` drops the discs that cannot decide
    the clearance (:func:`_prune`)."""
    pts = check_points(clearance_bodies(chain), spacing)
    if prune:
        pts = _prune(chain, pts)
    q = ca.SX.sym("q", 6)
    return ca.Function("ns16_low", [q], [lowest_points_symbolic(chain, q, pts)], ["q"], ["low"]), pts


def lowest_points(chain: Chain, Q: np.ndarray, spacing: float | None = None, prune: bool = True
                  ) -> tuple[np.ndarray, tuple[CheckPoint, ...]]:
    """(K, 3, P) lowest points for configurations Q (K, 6), evaluated in one mapped call."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    f, pts = lowest_points_function(chain, spacing, prune)
    from coordplan.kinematics.casadi_fk import evaluate, mapped

    out = evaluate(mapped(f, Q.shape[0]), Q.T)[0]  # 3 x (P K)
    P = len(pts)
    return out.reshape(3, Q.shape[0], P).transpose(1, 0, 2), pts


__all__ = ["CheckPoint", "check_points", "clearance_bodies", "fixed_points", "lowest_points",
           "lowest_points_function", "lowest_points_symbolic"]


# --- the arm against itself ------------------------------------------------------------------

#: Lowest frame difference of two bodies checked against each other [-]: bodies one or two frames
#: apart are links joined by one or two joints, kept apart by the joint ranges (the envelopes are
#: too coarse to judge them: the column's and the elbow's touch at J2's own limit); pairs that
#: overlap in every one of ALWAYS_SAMPLES seeded random configurations are not checked either
#: (they touch by design: the allowed-collision rule, as an SRDF's "always" pairs).
SELF_FRAME_GAP = 3
#: Random configurations that decide which pairs always touch [-].
ALWAYS_SAMPLES = 200


@dataclass(frozen=True)
class Sphere:
    """A sphere enclosing part of a body: centre in the body's frame [mm], radius [mm]."""

    body: str
    frame: int
    centre: tuple[float, float, float]
    radius: float


#: Smallest spacing of a body's enclosing spheres [mm] (assumption: a thin body, the bit, gets
#: spheres 20 mm apart rather than one radius, 9 mm in radius instead of 2.4: conservative by 7 mm).
MIN_SPHERE_SPACING_MM = 20.0


def enclosing_spheres(body: Body) -> tuple[Sphere, ...]:
    """Spheres along the body's axis, at most max(radius, MIN_SPHERE_SPACING_MM) apart, each of
    radius sqrt(r^2 + (s/2)^2) (s: their spacing), so that together they enclose the capsule (or
    the cylinder) of radius r."""
    a, e = np.array(body.a, dtype=float), np.array(body.b, dtype=float)
    L = float(np.linalg.norm(e - a))
    n = max(1, math.ceil(L / max(body.radius, MIN_SPHERE_SPACING_MM))) if L > 0 else 0
    s = L / n if n else 0.0
    r = math.sqrt(body.radius**2 + (s / 2.0) ** 2)
    pts = [a + (e - a) * (i / n) for i in range(n + 1)] if n else [a]
    return tuple(Sphere(body.name, body.frame, (float(p[0]), float(p[1]), float(p[2])), r) for p in pts)


def _capsule_gap(chain: Chain, q: np.ndarray, b1: Body, b2: Body) -> float:
    """Distance between two bodies' capsule hulls at ``q`` [mm] (numpy, for choosing pairs)."""
    from coordplan.kinematics.dh import frames_numpy

    F = frames_numpy(chain, q)

    def ends(b: Body) -> tuple[np.ndarray, np.ndarray]:
        M = F[b.frame]
        return M[:3, :3] @ np.array(b.a) + M[:3, 3], M[:3, :3] @ np.array(b.b) + M[:3, 3]

    (p1, q1), (p2, q2) = ends(b1), ends(b2)
    # Sampled closest approach of the two axes (fine enough to tell touching from apart).
    s = np.linspace(0.0, 1.0, 41)
    A = p1 + (q1 - p1) * s[:, None]
    B = p2 + (q2 - p2) * s[:, None]
    d = np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2).min()
    return float(d) - b1.radius - b2.radius


@functools.lru_cache(maxsize=16)
def self_pairs(chain: Chain) -> tuple[tuple[Body, Body], ...]:
    """Pairs of moving bodies that must keep apart: frames at least SELF_FRAME_GAP apart, and not
    touching in every one of ALWAYS_SAMPLES seeded random configurations. (The base is kept clear
    by the ceiling rule instead: every body of the arm below the base's underside.)"""
    bodies = [b for b in chain.bodies if b.frame != BASE_FRAME]  # the base: see highest_points_symbolic
    rng = np.random.default_rng(0)
    Q = rng.uniform(np.array(chain.lower), np.array(chain.upper), size=(ALWAYS_SAMPLES, 6))
    out = []
    for i, b1 in enumerate(bodies):
        for b2 in bodies[i + 1:]:
            if abs(b1.frame - b2.frame) < SELF_FRAME_GAP:
                continue
            if any(_capsule_gap(chain, q, b1, b2) > 0.0 for q in Q):
                out.append((b1, b2))
    return tuple(out)


def self_gaps_symbolic(chain: Chain, q: ca.SX, frames: list[ca.SX] | None = None) -> ca.SX:
    """Column of the gaps between the enclosing spheres of every self pair at ``q`` [mm]
    (centre distance minus both radii: a lower bound of the bodies' distance)."""
    frames = frames if frames is not None else frames_symbolic(chain, q)
    cache: dict[str, list[tuple[ca.SX, float]]] = {}

    def world(b: Body) -> list[tuple[ca.SX, float]]:
        if b.name not in cache:
            T = frames[b.frame]
            cache[b.name] = [(ca.mtimes(T, ca.SX([*sp.centre, 1.0]))[:3], sp.radius) for sp in enclosing_spheres(b)]
        return cache[b.name]

    gaps = []
    for b1, b2 in self_pairs(chain):
        for c1, r1 in world(b1):
            for c2, r2 in world(b2):
                gaps.append(ca.norm_2(c1 - c2) - r1 - r2)
    return ca.vertcat(*gaps) if gaps else ca.SX(0, 1)


def ceiling(chain: Chain) -> float:
    """World z of the underside of the base's bodies (frame 0) [mm]: the arm stays below it."""
    base = [b for b in chain.bodies if b.frame == BASE_FRAME]
    if not base:
        return math.inf
    T = chain.base_in_world
    zs = [float((T[:3, :3] @ np.array(p) + T[:3, 3])[2]) - (b.radius if b.shape == Shape.CAPSULE else 0.0)
          for b in base for p in (b.a, b.b)]
    return min(zs)


def highest_points_symbolic(chain: Chain, q: ca.SX, points: tuple[CheckPoint, ...],
                            frames: list[ca.SX] | None = None) -> ca.SX:
    """Column: for each check disc, the z of its highest point [mm] (as lowest_points_symbolic,
    mirrored)."""
    frames = frames if frames is not None else frames_symbolic(chain, q)
    out = []
    for cp in points:
        T = frames[cp.frame]
        c = ca.mtimes(T, ca.SX([cp.point[0], cp.point[1], cp.point[2], 1.0]))[:3]
        rise: Any
        if cp.axis is None:
            rise = cp.radius
        else:
            u = ca.mtimes(T[:3, :3], ca.SX(cp.axis))
            rise = cp.radius * ca.sqrt(u[0] ** 2 + u[1] ** 2 + RIM_SMOOTHING**2)
        out.append(c[2] + rise)
    return ca.vertcat(*out) if out else ca.SX(0, 1)


def upper_points(chain: Chain) -> tuple[CheckPoint, ...]:
    """Check discs of the bodies that could reach the base: frames 2 and beyond (the column,
    frame 1, hangs from the base by design)."""
    return check_points(tuple(b for b in chain.bodies if b.frame >= 2))


#: The wrist-bend search: J5 in steps of this [rad] (1 deg), J4 and J6 over a full turn in
#: WRIST_SCAN_STEPS steps each.
WRIST_BEND_STEP_RAD = math.radians(1.0)
WRIST_SCAN_STEPS = 24
#: Frames of the wrist side of the arm: the forearm's (3) and on (J4..J6 alone move them apart).
WRIST_SIDE_FRAME = 3


@functools.lru_cache(maxsize=8)
def wrist_bend_limit(chain: Chain, clearance: float) -> float:
    """The largest |J5| [rad] at which every self pair on the wrist side (forearm to bit) keeps
    ``clearance`` [mm] between its enclosing spheres for every J4 and J6 (scanned over full turns;
    J1..J3 do not move these bodies relative to each other). With the NS16's right-angle tool,
    bending the wrist further swings the flange and spindle into the forearm, which the whole-path
    NLP has no self row for: the planner keeps J5 inside this bend instead (one box bound).
    """
    pairs = wrist_pairs(chain)
    hi = float(chain.upper[4])
    if not pairs:
        return hi
    f = wrist_gaps_function(chain, pairs)
    j5s = np.arange(0.0, min(hi, -float(chain.lower[4])) + 1e-12, WRIST_BEND_STEP_RAD)
    return wrist_scan(f, j5s, clearance, wrist_lever(chain, pairs))


def wrist_pairs(chain: Chain) -> list[tuple[Body, Body]]:
    """The self pairs on the wrist side (both bodies on the forearm's frame or beyond)."""
    return [(b1, b2) for b1, b2 in self_pairs(chain) if min(b1.frame, b2.frame) >= WRIST_SIDE_FRAME]


def wrist_gaps_function(chain: Chain, pairs: list[tuple[Body, Body]]) -> ca.Function:
    """``(J4, J5, J6) -> `` the least gap between the pairs' enclosing spheres [mm]."""
    # J1..J3 fixed at 0 in the expression itself (they do not move these bodies relative to each
    # other), and common subexpressions shared: the scan below evaluates it 140 000 times.
    wrist = ca.SX.sym("wrist", 3)
    frames = frames_symbolic(chain, ca.vertcat(0.0, 0.0, 0.0, wrist))
    gaps = []
    for b1, b2 in pairs:
        for s1 in enclosing_spheres(b1):
            for s2 in enclosing_spheres(b2):
                c1 = ca.mtimes(frames[b1.frame], ca.SX([*s1.centre, 1.0]))[:3]
                c2 = ca.mtimes(frames[b2.frame], ca.SX([*s2.centre, 1.0]))[:3]
                gaps.append(ca.norm_2(c1 - c2) - s1.radius - s2.radius)
    return ca.Function("wrist_gaps", [wrist], [ca.mmin(ca.vertcat(*gaps))], {"cse": True})


def wrist_lever(chain: Chain, pairs: list[tuple[Body, Body]]) -> float:
    """An upper bound on how far any sphere centre beyond J5 lies from J5's axis [mm]: turning
    J5 by d rad moves it at most this times d, so no wrist-side gap shrinks faster.

    Frame 4's origin lies on J5's axis; a centre c in frame k >= 5 is at most |c| plus the DH
    offsets sqrt(d^2 + a^2) of frames 5..k (and the tool's offset for frame 7) from it.
    """
    hops = [math.hypot(r.d, r.a) for r in chain.dh]
    tool = float(np.linalg.norm(np.asarray(chain.tool)[:3, 3]))
    lever = 0.0
    for b in {b for pair in pairs for b in pair if b.frame >= 5}:
        reach = sum(hops[4:min(b.frame, 6)]) + (tool if b.frame >= 7 else 0.0)
        for s in enclosing_spheres(b):
            lever = max(lever, reach + float(np.linalg.norm(s.centre)))
    return lever


def wrist_scan(f: ca.Function, j5s: np.ndarray, clearance: float, lever: float) -> float:
    """The last J5 step of ``j5s`` [rad] before the first at which ``f`` (the least wrist-side
    gap [mm] of (J4, J5, J6)) drops below ``clearance`` for some J4, J6 on the grid, either sign.

    The steps a gap's lead over the clearance cannot lose at ``lever`` [mm/rad] are passed over
    without evaluating them (the same answer as evaluating every step; ``lever = inf``: every
    step is evaluated).
    """
    turn = np.linspace(-math.pi, math.pi, WRIST_SCAN_STEPS, endpoint=False)
    j4, j6 = np.meshgrid(turn, turn)
    n = j4.size
    fm = f.map(2 * n)
    Q = np.zeros((3, 2 * n))
    Q[0], Q[2] = np.tile(j4.ravel(), 2), np.tile(j6.ravel(), 2)
    sign = np.repeat([1.0, -1.0], n)
    best, i = 0.0, 0
    while i < len(j5s):
        Q[1] = sign * j5s[i]
        least = float(np.min(np.asarray(fm(Q))))
        if least < clearance:
            break
        skip = 0
        if i + 1 < len(j5s) and math.isfinite(lever) and lever > 0:
            step = float(j5s[i + 1] - j5s[i])
            # A hair under the bound's count, so that rounding never passes over a step that could fail.
            skip = max(0, int(math.floor((least - clearance) / (lever * step) * (1 - 1e-9))))
        last = min(i + skip, len(j5s) - 1)
        best = float(j5s[last])
        i = last + 1
    return best
