"""The 3D scene of a plan, from plan.json and trajectory.npz alone (the validator's rule: never
the planner's objects): the arm's bodies and chain, the sheet's mesh, the holes, the bench and
its pins, each agent's base and head over time, the segments and the least clearance.

``build_scene(plan)`` returns plain JSON-ready data; the page (viewer.js) draws it. The agents'
poses are keys in time that the page interpolates linearly: a base swings about its pivot pin
through a key every ``swing_step_deg``; a head keys where its actions (approach, engage, release,
park, PKM rotation) start and end, and "parked" keys follow the base they stand over.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from coordplan.errors import PlanFileError
from coordplan.planfile.model import PlanFile, SheetInfo, Surface
from coordplan.planfile.surface import polynomial_height
from coordplan.view.settings import ViewSettings

#: Segment kinds in the page's segment table (0, 1, 2).
SEGMENT_KINDS = ("home-move", "transfer", "stroke")
#: The agents' colours (matplotlib's tab10, as the report's 2D figures draw them).
AGENT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22")
#: A base's rotated pins must land on the step's pins within this [mm] for the swing to be drawn
#: as a rotation (else the base is drawn sliding from one pose to the other).
SWING_MATCH_MM = 1.0


def need(value: Any, field: str) -> Any:
    """``value``, or a one-line refusal naming the plan field the viewer needs."""
    if value is None:
        raise PlanFileError(f"{field}: missing: the 3D view draws it")
    return value


def _r(x: Any, nd: int = 3) -> Any:
    """Rounded to ``nd`` decimals (mm: micrometres), as plain lists."""
    return np.round(np.asarray(x, dtype=float), nd).tolist()


# --- the sheet --------------------------------------------------------------------------------

def surface_z(surf: Surface, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The plan's polynomial surface z(x, y) [mm] (coordplan.planfile.surface: the format's definition)."""
    return polynomial_height(need(surf.centre_mm, "sheet.surface.centre_mm"),
                             need(surf.scale_mm, "sheet.surface.scale_mm"), surf.degree, surf.coefficients_mm, x, y)


def _inside(poly: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Points P (n, 2) inside polygon ``poly`` (m, 2) (even-odd rule)."""
    x, y = P[:, 0], P[:, 1]
    inside = np.zeros(len(P), dtype=bool)
    for (x1, y1), (x2, y2) in zip(poly, np.roll(poly, -1, axis=0)):
        crosses = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (x < xc)
    return inside


def _nearest_on_outline(poly: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Each point of P (n, 2) moved to the nearest point of the polygon's boundary."""
    best = np.full(len(P), np.inf)
    out = P.copy()
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        ab = b - a
        s = np.clip(((P - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        Q = a + s[:, None] * ab
        d = np.linalg.norm(P - Q, axis=1)
        closer = d < best
        best[closer], out[closer] = d[closer], Q[closer]
    return out


def _grid_top(sheet: SheetInfo, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """The top surface over the outline: a grid (``cells`` along the longer side), triangles with
    their centre inside the outline, vertices outside it moved onto it."""
    poly = np.asarray(sheet.outline, dtype=float)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    step = float((hi - lo).max()) / cells
    nx, ny = (max(1, math.ceil(float(w) / step)) for w in (hi - lo))
    gx, gy = np.linspace(lo[0], hi[0], nx + 1), np.linspace(lo[1], hi[1], ny + 1)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    P = np.column_stack([X.ravel(), Y.ravel()])
    idx = np.arange(len(P)).reshape(nx + 1, ny + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    keep = _inside(poly, P[F].mean(axis=1))
    F = F[keep]
    used = np.unique(F)
    out = ~_inside(poly, P)
    P[out] = _nearest_on_outline(poly, P[out])
    moved = np.flatnonzero(out & np.isin(np.arange(len(P)), used))
    if len(moved):  # each corner of the outline taken by the nearest vertex moved onto it
        for c in poly:
            P[moved[np.argmin(np.linalg.norm(P[moved] - c, axis=1))]] = c
    remap = -np.ones(len(P), dtype=int)
    remap[used] = np.arange(len(used))
    P = P[used]
    V = np.column_stack([P, surface_z(sheet.surface, P[:, 0], P[:, 1])])
    return V, remap[F]


def _boundary_loops(F: np.ndarray) -> list[tuple[int, int]]:
    """The mesh's boundary edges (used by one face), oriented as in that face."""
    count: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for f in F:
        for i, j in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            count.setdefault((min(i, j), max(i, j)), []).append((int(i), int(j)))
    return [e[0] for e in count.values() if len(e) == 1]


def sheet_mesh(sheet: SheetInfo, cells: int) -> dict[str, Any]:
    """The sheet as one closed mesh [mm]: its top (the plan's mesh where it has one, else the
    polynomial over the outline), the bottom ``thickness_mm`` lower, and the walls between them."""
    if sheet.mesh is not None:
        V = np.asarray(sheet.mesh.vertices_mm, dtype=float)
        F = np.asarray(sheet.mesh.faces, dtype=int)
        if len(F) == 0 or F.min() < 0 or F.max() >= len(V):
            raise PlanFileError(f"sheet.mesh.faces: a face names a vertex outside 0..{len(V) - 1}")
    else:
        V, F = _grid_top(sheet, cells)
    # The top's faces turned to face up (the page draws both sides; normals point up for shading).
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    F = np.where((n[:, 2] < 0)[:, None], F[:, [0, 2, 1]], F)
    m = len(V)
    Vb = V - np.array([0.0, 0.0, sheet.thickness_mm])
    walls = [[i, j, j + m] for i, j in _boundary_loops(F)] + [[i, j + m, i + m] for i, j in _boundary_loops(F)]
    faces = np.concatenate([F, F[:, [0, 2, 1]] + m, np.asarray(walls, dtype=int).reshape(-1, 3)])
    return {"vertices": _r(np.concatenate([V, Vb]).ravel(), 2), "faces": faces.ravel().tolist(),
            "outline": _r(np.column_stack([np.asarray(sheet.outline, dtype=float),
                                           surface_z(sheet.surface, *np.asarray(sheet.outline, dtype=float).T)]), 2)
            if sheet.mesh is None else None,
            "thickness_mm": sheet.thickness_mm, "from": "mesh" if sheet.mesh is not None else "polynomial surface"}


# --- the agents -------------------------------------------------------------------------------

def _rotate(P: np.ndarray, c: np.ndarray, ang: float) -> np.ndarray:
    R = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    return (P - c) @ R.T + c


def _same_set(A: np.ndarray, B: np.ndarray, tol: float) -> bool:
    return all(float(np.linalg.norm(B - a, axis=1).min()) <= tol for a in A)


def base_keys(plan: PlanFile, agent: int, settings: ViewSettings) -> list[list[float]]:
    """[t, x1, y1, x2, y2, x3, y3] keys of an agent's base (its three pins' xy [mm]) in time."""
    xy = {(p.row, p.col): np.asarray(p.xy, dtype=float) for p in plan.bench.pins}

    def pts(pins: list[list[int]], what: str) -> np.ndarray:
        for p in pins:
            if (p[0], p[1]) not in xy:
                raise PlanFileError(f"{what}: pin {p} is not a pin of the bench")
        return np.array([xy[(p[0], p[1])] for p in pins])

    sups = sorted((s for s in plan.supports if s.agent == agent), key=lambda s: s.engaged_s)
    if not sups:
        return []
    cur = pts(sups[0].base_pins, f"supports.{sups[0].index}.base_pins")
    keys = [[-1.0, *cur.ravel()]]
    steps = sorted((st for mv in plan.base_moves if mv.agent == agent for st in mv.steps), key=lambda st: st.start_s)
    for k, st in enumerate(steps):
        src = pts(st.from_pins, f"base_moves step {k} of agent {agent + 1}: from_pins")
        dst = pts(st.to_pins, f"base_moves step {k} of agent {agent + 1}: to_pins")
        keys.append([st.start_s, *cur.ravel()])
        keys.append([st.start_s, *src.ravel()])
        pivot = pts([st.pivot], f"base_moves step {k} of agent {agent + 1}: pivot")[0]
        total = math.radians(60.0 * st.k)
        sign = next((s for s in (1.0, -1.0) if _same_set(_rotate(src, pivot, s * total), dst, SWING_MATCH_MM)), None)
        if sign is not None:
            n = max(2, math.ceil(abs(math.degrees(total)) / settings.swing_step_deg))
            for j in range(1, n + 1):
                f = j / n
                keys.append([st.start_s + f * (st.end_s - st.start_s), *_rotate(src, pivot, sign * f * total).ravel()])
            cur = _rotate(src, pivot, sign * total)
        else:  # not a rotation about the pivot (a hand-edited step): drawn sliding
            keys.append([st.end_s, *dst.ravel()])
            cur = dst
    return [[round(float(key[0]), 9), *(round(float(v), 3) for v in key[1:])] for key in keys]


def head_keys(plan: PlanFile, agent: int, settings: ViewSettings) -> list[list[float]]:
    """[t, parked, x, y, z, yaw] keys of an agent's head [s, 0/1, mm, rad]: at its support while
    engaged, ``approach_drop_mm`` below it before the engage and after the release, parked over
    its base (``parked`` 1: x, y follow the base's centre) between supports."""
    fx = plan.fixture
    by_index = {s.index: s for s in plan.supports}
    park_z = fx.head_z_mm[0] - settings.park_drop_mm
    drop = settings.approach_drop_mm

    def at(i: int, below: bool) -> list[float]:
        s = by_index[i]
        h = s.head_position
        return [0.0, h[0], h[1], h[2] - (drop if below else 0.0), s.head_yaw_rad]

    def parked(i: int | None) -> list[float]:
        return [1.0, 0.0, 0.0, park_z, by_index[i].head_yaw_rad if i is not None else 0.0]

    moves = sorted((m for m in plan.fixture_actions or [] if m.agent == agent),
                   key=lambda m: min((a.start_s for a in m.actions), default=0.0))
    sups = sorted((s for s in plan.supports if s.agent == agent), key=lambda s: s.engaged_s)
    if not sups:
        return []
    keys: list[list[float]] = [[-1.0, *parked(sups[0].index)]]
    for m in moves:
        if m.to_support not in by_index or (m.from_support is not None and m.from_support not in by_index):
            raise PlanFileError(f"fixture_actions: agent {agent + 1}'s move names a support the plan does not have")
        f, s = m.from_support, m.to_support
        for a in sorted(m.actions, key=lambda a: a.start_s):
            if a.name == "release" and f is not None:
                keys += [[a.start_s, *at(f, False)], [a.end_s, *at(f, True)]]
            elif a.name == "park" and f is not None:
                keys += [[a.start_s, *at(f, True)], [a.end_s, *parked(f)]]
            elif a.name == "pkm-rotation":
                keys += [[a.start_s, *parked(f if f is not None else s)], [a.end_s, *parked(s)]]
            elif a.name == "approach":
                keys += [[a.start_s, *parked(s)], [a.end_s, *at(s, True)]]
            elif a.name == "engage":
                keys += [[a.start_s, *at(s, True)], [a.end_s, *at(s, False)]]
    last = sups[-1]  # the last support: released, then parked (as the validator's windows say)
    t = last.released_s
    keys += [[t, *at(last.index, False)], [t + fx.release_s, *at(last.index, True)],
             [t + fx.release_s + fx.to_park_s, *parked(last.index)]]
    keys.sort(key=lambda k: k[0])
    return [[round(float(key[0]), 9), *(round(float(v), 4) for v in key[1:])] for key in keys]


#: What an agent is doing during each of its actions (the page's status line).
ACTIVITY = {"release": "releasing support {f}", "park": "parking its head", "pkm-rotation": "turning its PKM",
            "approach": "approaching support {s}", "engage": "engaging support {s}"}


def activities(plan: PlanFile, agent: int) -> list[list[Any]]:
    """[start, end, text] of what the agent does, in time [s]: its actions, the waits under a
    support between approach and engage, its holds (with their holes) and its base steps."""
    out: list[list[Any]] = []
    for m in plan.fixture_actions or []:
        if m.agent != agent:
            continue
        f = "" if m.from_support is None else str(m.from_support + 1)
        acts = sorted(m.actions, key=lambda a: a.start_s)
        for a in acts:
            if a.name in ACTIVITY:
                out.append([a.start_s, a.end_s, ACTIVITY[a.name].format(f=f, s=m.to_support + 1)])
        names = {a.name: a for a in acts}
        if "approach" in names and "engage" in names:
            out.append([names["approach"].end_s, names["engage"].start_s, f"waiting under support {m.to_support + 1}"])
        if "release" in names and "park" in names:
            out.append([names["release"].end_s, names["park"].start_s, f"waiting under support {f}, released"])
    for sup in plan.supports:
        if sup.agent == agent:
            holes = ", ".join(sup.holes) if len(sup.holes) <= 5 else f"{', '.join(sup.holes[:4])}, ... {len(sup.holes)} holes"
            out.append([sup.engaged_s, sup.released_s, f"holding support {sup.index + 1} ({holes})"])
    for mv in plan.base_moves:
        if mv.agent == agent:
            for st in mv.steps:
                out.append([st.start_s, st.end_s, f"base stepping: {60 * st.k:+d} deg about pin {st.pivot[0]},{st.pivot[1]}"])
    return sorted(out, key=lambda r: (r[0], r[1]))


# --- the least clearance ----------------------------------------------------------------------

_AGENT_PART = re.compile(r"^agent-(base|pkm|head) (\d+)")
_PIN = re.compile(r"^pin (\d+),(\d+)$")


def clearance_target(obstacle: str, body_names: set[str]) -> dict[str, Any]:
    """What the page highlights for a clearance record's obstacle name (the validator's names:
    ``sheet``, ``bench plate``, ``pin r,c``, ``agent-head 2 at support 2``, a robot body)."""
    m = _AGENT_PART.match(obstacle)
    if m:
        return {"kind": "agent-" + m.group(1), "agent": int(m.group(2)) - 1}
    m = _PIN.match(obstacle)
    if m:
        return {"kind": "pin", "pin": [int(m.group(1)), int(m.group(2))]}
    if obstacle == "sheet":
        return {"kind": "sheet"}
    if obstacle == "bench plate":
        return {"kind": "plate"}
    if obstacle in body_names:
        return {"kind": "body", "body": obstacle}
    return {"kind": "none"}


def _clearance(plan: PlanFile, body_names: set[str]) -> dict[str, Any] | None:
    c = plan.clearance
    if c is None or c.time_s is None or not math.isfinite(c.min_mm):
        return None
    rows = [{"kind": k, "min_mm": round(v.min_mm, 3), "time_s": v.time_s, "body": v.body, "obstacle": v.obstacle,
             "target": clearance_target(v.obstacle, body_names)}
            for k, v in sorted(c.by_obstacle.items(), key=lambda kv: kv[1].min_mm)
            if v.time_s is not None and math.isfinite(v.min_mm)]
    return {"min_mm": round(c.min_mm, 3), "time_s": c.time_s, "body": c.body, "obstacle": c.obstacle,
            "checked_by": c.checked_by, "target": clearance_target(c.obstacle, body_names), "by_obstacle": rows}


# --- the whole scene --------------------------------------------------------------------------

def build_scene(plan: PlanFile, settings: ViewSettings) -> dict[str, Any]:
    """Everything the page draws but the frames (frames.py), as JSON-ready data [mm, s, rad].

    Raises:
        PlanFileError: the plan lacks what the view draws (its robot bodies, sheet, bench plate or
            heights), naming the field.
    """
    robot = plan.robot
    bodies = need(robot.bodies, "robot.bodies")
    sheet = need(plan.sheet, "sheet")
    bench = plan.bench
    plate = need(bench.plate_mm, "bench.plate_mm")
    pin_z = need(bench.pin_z_mm, "bench.pin_z_mm")
    names = {b.name for b in bodies}
    holes = sorted(plan.holes, key=lambda h: h.drill_start_s)
    hole_index = {h.id: i for i, h in enumerate(holes)}
    fx = plan.fixture
    return {
        "name": plan.problem.name, "mode": plan.mode.value, "makespan_s": plan.makespan_s,
        "robot": {
            "name": robot.name or "robot",
            "dh": [[r.theta_offset_rad, r.d_mm, r.a_mm, r.alpha_rad] for r in robot.dh],
            "base": np.asarray(robot.base_in_world, dtype=float).ravel().tolist(),
            "tool": np.asarray(robot.tool, dtype=float).ravel().tolist(),
            "bodies": [{"name": b.name, "frame": b.frame, "shape": b.shape, "a": b.a_mm, "b": b.b_mm,
                        "r": b.radius_mm, "cutting": b.cutting} for b in bodies],
        },
        "sheet": sheet_mesh(sheet, settings.sheet_grid),
        "holes": {"ids": [h.id for h in holes], "p": _r([h.position for h in holes]),
                  "n": _r([h.normal for h in holes], 6), "t0": [h.drill_start_s for h in holes],
                  "t1": [h.drill_end_s for h in holes],
                  "marker_mm": max(settings.hole_marker_mm, plan.process.hole_diameter_mm / 2.0)},
        "bench": {"plate": plate, "z": pin_z, "thickness_mm": bench.plate_thickness_mm or 0.0,
                  "pins": [[p.row, p.col, *p.xy] for p in bench.pins],
                  "pin_r": bench.pin_radius_mm or 0.0, "pin_h": bench.pin_height_mm or 0.0},
        "fixture": {"base_height_mm": fx.base_height_mm, "pkm_radius_mm": fx.pkm_radius_mm,
                    "head_height_mm": fx.head_height_mm, "head_side_mm": fx.head_side_mm},
        "agents": [{"colour": AGENT_COLOURS[a % len(AGENT_COLOURS)], "base": base_keys(plan, a, settings),
                    "head": head_keys(plan, a, settings),
                    "activity": activities(plan, a)}
                   for a in range(fx.agents)],
        "supports": [{"index": s.index, "agent": s.agent, "head": s.head_position, "engaged_s": s.engaged_s,
                      "released_s": s.released_s, "holes": s.holes} for s in plan.supports],
        "segments": [[s.start_s, s.end_s, SEGMENT_KINDS.index(s.kind.value), hole_index.get(s.hole, -1)]
                     for s in plan.segments or []],
        "clearance": _clearance(plan, names),
        "required_clearance_mm": plan.collision.clearance_mm if plan.collision is not None else None,
    }
