"""Fixture rules of each support where it stands: its head's reach, contact, height and edge margin,
heads apart, the vacuum cup on the sheet, each stroke supported."""

from __future__ import annotations

import math

import numpy as np

from coordplan.planfile.model import PlanFile, Support
from coordplan.validator.common import LENGTH_SLACK_MM, TIME_SLACK_S, require
from coordplan.validator.fixture_common import as_pin, bench_pins, fixture_violation
from coordplan.validator.geometry import cup_corners, edge_distance, point_in_polygon, triangle_distance
from coordplan.validator.surface import surface_height
from coordplan.violation import Violation

#: The broad phases' margin over the exact tests' distances [mm] (assumption: far above round-off;
#: a pair within it goes on to the exact test, so it changes no verdict, only what is tested).
BROAD_PHASE_SLACK_MM = 1.0


def check_geometry(plan: PlanFile) -> list[Violation]:
    """Reach annulus, head contact, head height range, edge margin."""
    out = []
    fx, proc, sheet = plan.fixture, plan.process, require(plan.sheet, "sheet")
    xy = bench_pins(plan)
    r_lo, r_hi = fx.reach_mm
    z_lo, z_hi = fx.head_z_mm
    tol, margin = proc.position_tolerance_mm, proc.edge_margin_mm
    outline = np.asarray(sheet.outline)
    th = sheet.thickness_mm
    for s in plan.supports:
        what = f"support {s.index + 1}"
        t = s.engaged_s
        h = np.asarray(s.head_position)
        pins = [as_pin(p) for p in s.base_pins]
        if all(p in xy for p in pins):
            c = np.mean([xy[p] for p in pins], axis=0)
            d = float(np.linalg.norm(h[:2] - c))
            if not r_lo - LENGTH_SLACK_MM <= d <= r_hi + LENGTH_SLACK_MM:
                out.append(fixture_violation(t, what, "reach annulus", f"head {d:.1f} mm from its base's centre, outside the PKM's "
                              f"reach {r_lo:g}-{r_hi:g} mm"))
        under = float(surface_height(sheet, h[0], h[1])) - th
        if abs(h[2] - under) > tol + LENGTH_SLACK_MM:
            side = "above the sheet's underside (into the sheet)" if h[2] > under else "below the sheet's underside (not touching)"
            out.append(fixture_violation(t, what, "head contact", f"head at z = {h[2]:.3f} mm, {abs(h[2] - under):.3f} mm {side} "
                          f"at z = {under:.3f} mm (tolerance {tol:g} mm)"))
        if not z_lo - LENGTH_SLACK_MM <= h[2] <= z_hi + LENGTH_SLACK_MM:
            out.append(fixture_violation(t, what, "head height range", f"head at z = {h[2]:.3f} mm, outside the head's range "
                          f"{z_lo:g}-{z_hi:g} mm"))
        if not point_in_polygon(outline, h[0], h[1]):
            out.append(fixture_violation(t, what, "edge margin", f"head at ({h[0]:.1f}, {h[1]:.1f}) mm lies off the sheet outline"))
        else:
            e = edge_distance(outline, h[0], h[1])
            if e < margin - LENGTH_SLACK_MM:
                out.append(fixture_violation(t, what, "edge margin", f"head {e:.1f} mm from the sheet edge, less than the edge "
                              f"margin {margin:g} mm"))
    return out


def check_separation(plan: PlanFile) -> list[Violation]:
    out = []
    sep = plan.fixture.head_separation_mm
    sups = plan.supports
    for i, a in enumerate(sups):
        for b in sups[i + 1:]:
            if a.agent == b.agent:
                continue
            t0 = max(a.engaged_s, b.engaged_s)
            t1 = min(a.released_s, b.released_s)
            if t1 - t0 <= TIME_SLACK_S:
                continue
            d = float(np.linalg.norm(np.subtract(a.head_position[:2], b.head_position[:2])))
            if d < sep - LENGTH_SLACK_MM:
                out.append(fixture_violation(t0, f"supports {a.index + 1} and {b.index + 1}", "head separation",
                              f"heads engaged together ({t0:.3f}-{t1:.3f} s) {d:.1f} mm apart, less than the "
                              f"head separation {sep:g} mm"))
    return out


def check_cups(plan: PlanFile) -> list[Violation]:
    out = []
    side = plan.fixture.head_side_mm
    need = plan.process.hole_diameter_mm / 2.0 + require(plan.collision, "collision").bit_clearance_mm
    holes = {h.id: h for h in plan.holes}
    ids = list(holes)
    xy = np.array([holes[i].position[:2] for i in ids], dtype=float).reshape(-1, 2)
    # Broad phase: the cup lies inside its circumcircle (radius side / sqrt 3), so a hole farther
    # than that plus ``need`` (and a millimetre for round-off) from the head's centre is clear.
    reach = side / math.sqrt(3.0) + need + BROAD_PHASE_SLACK_MM
    for s in plan.supports:
        tri = cup_corners(np.asarray(s.head_position), side, s.head_yaw_rad)
        e, r = s.engaged_s, s.released_s
        own = set(s.holes)
        close = np.hypot(xy[:, 0] - s.head_position[0], xy[:, 1] - s.head_position[1]) <= reach
        for k in np.nonzero(close)[0]:
            hid, h = ids[int(k)], holes[ids[int(k)]]
            d = triangle_distance(np.asarray(h.position[:2]), tri)
            if d >= need - LENGTH_SLACK_MM:
                continue
            t0, t1 = h.drill_start_s, h.drill_end_s
            where = "under the cup" if d == 0.0 else f"{d:.1f} mm from the cup"
            if hid in own:
                out.append(fixture_violation(t0, f"support {s.index + 1}", "vacuum cup over hole",
                              f"its own hole {hid} is {where} (its edge needs {need:g} mm)"))
            elif e < t1 - TIME_SLACK_S and r > t0 + TIME_SLACK_S:
                out.append(fixture_violation(t0, f"support {s.index + 1}", "vacuum cup over hole",
                              f"hole {hid} is drilled ({t0:.3f}-{t1:.3f} s) {where} while it is engaged "
                              f"({e:.3f}-{r:.3f} s; its edge needs {need:g} mm)"))
    return out


def check_supports(plan: PlanFile) -> list[Violation]:
    """Stroke support, head under the drill, support times."""
    out = []
    proc, sheet = plan.process, require(plan.sheet, "sheet")
    lo, hi = proc.safe_d_mm, proc.max_support_d_mm
    sups = plan.supports
    heads = np.array([s.head_position[:2] for s in sups], dtype=float).reshape(-1, 2)
    owner: dict[str, list[Support]] = {}
    for s in sups:
        if not s.engaged_s < s.released_s + TIME_SLACK_S:
            out.append(fixture_violation(s.engaged_s, f"support {s.index + 1}", "locomotion", "released before it is engaged"))
        for hid in s.holes:
            owner.setdefault(hid, []).append(s)
    for h in plan.holes:
        t0, t1 = h.drill_start_s, h.drill_end_s
        pos = np.asarray(h.position)
        mine = owner.get(h.id, [])
        if len(mine) != 1:
            out.append(fixture_violation(t0, f"hole {h.id}", "stroke support", f"listed by {len(mine)} supports, not one"))
        ok = False
        for s in mine:
            if s.engaged_s <= t0 + TIME_SLACK_S and s.released_s >= t1 - TIME_SLACK_S:
                head = np.asarray(s.head_position[:2])
                d = float(np.linalg.norm(head - pos[:2]))  # in x, y: never under the drill
                top = np.array([head[0], head[1], float(surface_height(sheet, head[0], head[1]))])
                d_surface = float(np.linalg.norm(top - pos))  # on the sheet's surface: the support's reach
                ok |= lo - LENGTH_SLACK_MM <= d and d_surface <= hi + LENGTH_SLACK_MM
        if mine and not ok:
            out.append(fixture_violation(t0, f"hole {h.id}", "stroke support", f"no head engaged {lo:g}-{hi:g} mm from it (on the surface) for its "
                          f"whole stroke ({t0:.3f}-{t1:.3f} s)"))
        near = np.hypot(heads[:, 0] - pos[0], heads[:, 1] - pos[1]) < lo + BROAD_PHASE_SLACK_MM  # broad phase
        for k in np.nonzero(near)[0]:
            s = sups[int(k)]
            d = float(np.linalg.norm(np.asarray(s.head_position[:2]) - pos[:2]))
            if d < lo - LENGTH_SLACK_MM and s.engaged_s < t1 and s.released_s > t0:
                out.append(fixture_violation(t0, f"hole {h.id}", "head under the drill", f"head of support {s.index + 1} is "
                              f"engaged {d:.1f} mm from it (under the drill) while it is drilled"))
    return out
