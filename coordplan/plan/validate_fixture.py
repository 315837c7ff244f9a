"""The validator's fixture pass: every rule a fixture engineer checks before two robots touch a sheet.

Like the rest of the validator it reads only the plan file, through its typed model (the sheet's
surface and outline, the bench's pins, the fixture block's sizes, ranges and times, the supports,
base moves and fixture actions), and never the planner's code or intermediate results. Each
violation carries the name of the rule it breaks (:data:`RULES`) in ``Violation.rule``, printed at
the end of its line as ``[rule: NAME]``.

How the agents are replayed from the file:

* An agent starts on the base pins of its first support (it is placed before the job). Its base
  then changes only through its base moves, step by step; each support's base must be where the
  agent's last move left it.
* The base's heading: at an agent's first support, the direction from the base's centre to the
  first pin listed in its ``base_pins`` (the legs are listed in order); every swing-and-dock step
  turns it by 60 k deg. The PKM's rotation on the base (``pkm_rotation_rad``) is measured from it.
* An agent's PKM and head stand at a support from the start of the approach that brings the head
  under it to the end of the park that takes it away (for an agent's last support: its release plus
  the release and park times); otherwise the agent is its base alone (the PKM parked above it).
  During a swing the base turns about the pivot; its pose is sampled every
  :data:`SWING_SAMPLE_DEG`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import coal
import numpy as np

from coordplan.plan.model import BaseMove, BaseStep, FixtureAction, FixtureActions, PlanFile, Support
from coordplan.plan.validate import ANGLE_SLACK_RAD, LENGTH_SLACK_MM, TIME_SLACK_S, as_plan_file, missing_field
from coordplan.plan.validate_collision import MissingField, cup_corners, prism, require, surface_height
from coordplan.violation import Violation

#: The rules, by the name every message starts with, and what each checks.
RULES: dict[str, str] = {
    "reach annulus": "each support's head lies reach_mm[0]..reach_mm[1] from its base's centre (horizontally)",
    "head contact": "each head touches the sheet's underside (top surface minus thickness) at its x, y, within "
                    "process.position_tolerance_mm",
    "head height range": "each head's z lies in the head's reachable range fixture.head_z_mm",
    "edge margin": "each head centre lies inside the sheet outline, process.edge_margin_mm or more from its edge",
    "PKM rotation": "pkm_theta_rad points from the base's centre to the head; the PKM's rotation on the base "
                    "lies in fixture.pkm_range_rad and agrees with the base's heading; a PKM-only rotation lasts "
                    "what its turn takes, and the turn during a base move fits in its steps",
    "head separation": "two heads engaged at the same time are fixture.head_separation_mm or more apart",
    "base continuity": "each support's base stands on three mutually adjacent pins, where that agent's last base "
                       "move left it; every move starts where the agent stands and its steps follow each other",
    "swing-and-dock step": "every step turns k x 60 deg (1 <= |k| <= max_steps) about one of its docked legs, "
                           "lands on the pins named and lasts sad_fixed_s + sad_per_60deg_s |k|",
    "shared pins": "no pin under two bases at once",
    "base still while engaged": "no base moves while its agent's head is engaged",
    "vacuum cup over hole": "no hole whose edge (diameter/2 + collision.bit_clearance_mm) reaches an engaged cup "
                            "is drilled; a support's own holes never under its cup",
    "agent bodies": "no two agents' bodies (base prism, PKM capsule, head prism) intersect in any hold or swing "
                    "(coal)",
    "stroke support": "every hole belongs to one support, engaged safe_d..max_support_d from it for its whole "
                      "stroke",
    "head under the drill": "no engaged head lies closer than safe_d to a hole being drilled",
    "locomotion": "each move is release, park, base steps or a PKM rotation, approach, engage, in order, each "
                  "lasting its time, with the supports' engaged_s and released_s at its engage and release; an "
                  "agent leaves only the support it holds (its previous one), and every support but its last is "
                  "left by a release; a base move spans its steps",
    "agent count": "every support and move belongs to an agent 1..fixture.agents",
    "one base moving": "base steps of two agents never overlap in time",
}

#: Angle between two sampled poses of a swinging base [deg].
SWING_SAMPLE_DEG = 5.0

_ACTION_ORDER = ("release", "park", "sad-step", "pkm-rotation", "approach", "engage")


def _v(time: float | None, what: str, rule: str, reason: str) -> Violation:
    assert rule in RULES, rule
    return Violation(time, what, reason, rule)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


#: A bench pin by (row, col).
Pin = tuple[int, int]


def _pin(p: Sequence[int]) -> Pin:
    return p[0], p[1]


def _pins(plan: PlanFile) -> dict[Pin, np.ndarray]:
    return {(p.row, p.col): np.asarray(p.xy) for p in plan.bench.pins}


def _key(pins: Sequence[Sequence[int]]) -> tuple[Pin, ...]:
    return tuple(sorted(_pin(p) for p in pins))


def _fmt(pins: Sequence[Sequence[int]]) -> str:
    return str([list(p) for p in _key(pins)])


def check_fixture(plan: PlanFile | Mapping[str, Any]) -> list[Violation]:
    """Every fixture rule (:data:`RULES`) on ``plan`` (the typed model, or a plan-file dict); empty
    when all hold."""
    typed = as_plan_file(plan)
    if isinstance(typed, Violation):
        return [typed]
    try:
        return fixture_violations(typed)
    except MissingField as exc:
        return [missing_field(exc)]


def fixture_violations(plan: PlanFile) -> list[Violation]:
    """:func:`check_fixture` on the typed model.

    Raises:
        MissingField: the plan leaves out a field the model leaves optional and a rule needs.
    """
    out: list[Violation] = []
    out += _check_geometry(plan)
    out += _check_separation(plan)
    out += _check_cups(plan)
    out += _check_supports(plan)
    out += _check_steps(plan)
    out += _check_pins(plan)
    replay, problems = _replay(plan)
    out += problems
    out += _check_pkm(plan, replay)
    out += _check_locomotion(plan)
    out += _check_agents(plan)
    out += _check_bodies(plan, replay)
    return out


# --- geometry of each support ------------------------------------------------------------------

def _point_in_polygon(poly: np.ndarray, x: float, y: float) -> bool:
    inside = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x1 + (y - y1) * (x2 - x1) / (y2 - y1) > x:
            inside = not inside
    return inside


def _edge_distance(poly: np.ndarray, x: float, y: float) -> float:
    best = math.inf
    p = np.array([x, y])
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ab = b - a
        L2 = float(ab @ ab)
        t = 0.0 if L2 == 0 else min(1.0, max(0.0, float((p - a) @ ab) / L2))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best


def _check_geometry(plan: PlanFile) -> list[Violation]:
    """Reach annulus, head contact, head height range, edge margin."""
    out = []
    fx, proc, sheet = plan.fixture, plan.process, require(plan.sheet, "sheet")
    xy = _pins(plan)
    r_lo, r_hi = fx.reach_mm
    z_lo, z_hi = fx.head_z_mm
    tol, margin = proc.position_tolerance_mm, proc.edge_margin_mm
    outline = np.asarray(sheet.outline)
    th = sheet.thickness_mm
    for s in plan.supports:
        what = f"support {s.index + 1}"
        t = s.engaged_s
        h = np.asarray(s.head_position)
        pins = [_pin(p) for p in s.base_pins]
        if all(p in xy for p in pins):
            c = np.mean([xy[p] for p in pins], axis=0)
            d = float(np.linalg.norm(h[:2] - c))
            if not r_lo - LENGTH_SLACK_MM <= d <= r_hi + LENGTH_SLACK_MM:
                out.append(_v(t, what, "reach annulus", f"head {d:.1f} mm from its base's centre, outside the PKM's "
                              f"reach {r_lo:g}-{r_hi:g} mm"))
        under = float(surface_height(sheet, h[0], h[1])) - th
        if abs(h[2] - under) > tol + LENGTH_SLACK_MM:
            side = "above the sheet's underside (into the sheet)" if h[2] > under else "below the sheet's underside (not touching)"
            out.append(_v(t, what, "head contact", f"head at z = {h[2]:.3f} mm, {abs(h[2] - under):.3f} mm {side} "
                          f"at z = {under:.3f} mm (tolerance {tol:g} mm)"))
        if not z_lo - LENGTH_SLACK_MM <= h[2] <= z_hi + LENGTH_SLACK_MM:
            out.append(_v(t, what, "head height range", f"head at z = {h[2]:.3f} mm, outside the head's range "
                          f"{z_lo:g}-{z_hi:g} mm"))
        if not _point_in_polygon(outline, h[0], h[1]):
            out.append(_v(t, what, "edge margin", f"head at ({h[0]:.1f}, {h[1]:.1f}) mm lies off the sheet outline"))
        else:
            e = _edge_distance(outline, h[0], h[1])
            if e < margin - LENGTH_SLACK_MM:
                out.append(_v(t, what, "edge margin", f"head {e:.1f} mm from the sheet edge, less than the edge "
                              f"margin {margin:g} mm"))
    return out


# --- heads over time ---------------------------------------------------------------------------

def _check_separation(plan: PlanFile) -> list[Violation]:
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
                out.append(_v(t0, f"supports {a.index + 1} and {b.index + 1}", "head separation",
                              f"heads engaged together ({t0:.3f}-{t1:.3f} s) {d:.1f} mm apart, less than the "
                              f"head separation {sep:g} mm"))
    return out


#: The cup's corners: the collision pass's own (one shape of the cup in the validator).
cup_triangle = cup_corners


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


def _check_cups(plan: PlanFile) -> list[Violation]:
    out = []
    side = plan.fixture.head_side_mm
    need = plan.process.hole_diameter_mm / 2.0 + require(plan.collision, "collision").bit_clearance_mm
    holes = {h.id: h for h in plan.holes}
    for s in plan.supports:
        tri = cup_triangle(np.asarray(s.head_position), side, s.head_yaw_rad)
        e, r = s.engaged_s, s.released_s
        own = set(s.holes)
        for hid, h in holes.items():
            d = triangle_distance(np.asarray(h.position[:2]), tri)
            if d >= need - LENGTH_SLACK_MM:
                continue
            t0, t1 = h.drill_start_s, h.drill_end_s
            where = "under the cup" if d == 0.0 else f"{d:.1f} mm from the cup"
            if hid in own:
                out.append(_v(t0, f"support {s.index + 1}", "vacuum cup over hole",
                              f"its own hole {hid} is {where} (its edge needs {need:g} mm)"))
            elif e < t1 - TIME_SLACK_S and r > t0 + TIME_SLACK_S:
                out.append(_v(t0, f"support {s.index + 1}", "vacuum cup over hole",
                              f"hole {hid} is drilled ({t0:.3f}-{t1:.3f} s) {where} while it is engaged "
                              f"({e:.3f}-{r:.3f} s; its edge needs {need:g} mm)"))
    return out


def _check_supports(plan: PlanFile) -> list[Violation]:
    """Stroke support, head under the drill, support times."""
    out = []
    proc, sheet = plan.process, require(plan.sheet, "sheet")
    lo, hi = proc.safe_d_mm, proc.max_support_d_mm
    sups = plan.supports
    owner: dict[str, list[Support]] = {}
    for s in sups:
        if not s.engaged_s < s.released_s + TIME_SLACK_S:
            out.append(_v(s.engaged_s, f"support {s.index + 1}", "locomotion", "released before it is engaged"))
        for hid in s.holes:
            owner.setdefault(hid, []).append(s)
    for h in plan.holes:
        t0, t1 = h.drill_start_s, h.drill_end_s
        pos = np.asarray(h.position)
        mine = owner.get(h.id, [])
        if len(mine) != 1:
            out.append(_v(t0, f"hole {h.id}", "stroke support", f"listed by {len(mine)} supports, not one"))
        ok = False
        for s in mine:
            if s.engaged_s <= t0 + TIME_SLACK_S and s.released_s >= t1 - TIME_SLACK_S:
                head = np.asarray(s.head_position[:2])
                d = float(np.linalg.norm(head - pos[:2]))  # in x, y: never under the drill
                top = np.array([head[0], head[1], float(surface_height(sheet, head[0], head[1]))])
                d_surface = float(np.linalg.norm(top - pos))  # on the sheet's surface: the support's reach
                ok |= lo - LENGTH_SLACK_MM <= d and d_surface <= hi + LENGTH_SLACK_MM
        if mine and not ok:
            out.append(_v(t0, f"hole {h.id}", "stroke support", f"no head engaged {lo:g}-{hi:g} mm from it (on the surface) for its "
                          f"whole stroke ({t0:.3f}-{t1:.3f} s)"))
        for s in sups:
            d = float(np.linalg.norm(np.asarray(s.head_position[:2]) - pos[:2]))
            if d < lo - LENGTH_SLACK_MM and s.engaged_s < t1 and s.released_s > t0:
                out.append(_v(t0, f"hole {h.id}", "head under the drill", f"head of support {s.index + 1} is "
                              f"engaged {d:.1f} mm from it (under the drill) while it is drilled"))
    return out


# --- base steps and pins -----------------------------------------------------------------------

def _rot(th: float) -> np.ndarray:
    return np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])


def _check_steps(plan: PlanFile) -> list[Violation]:
    """Every swing-and-dock step legal; no base moving while its head is engaged."""
    out = []
    fx = plan.fixture
    xy = _pins(plan)
    pitch = plan.bench.pitch_mm
    t_fixed, t_per = fx.sad_fixed_s, fx.sad_per_60deg_s
    held = [(s.agent, s.engaged_s, s.released_s, s.index) for s in plan.supports]
    for mv in plan.base_moves:
        spans = [(mv.start_s, mv.end_s)] + [(st.start_s, st.end_s) for st in mv.steps]
        for ag, e, r, idx in held:
            if ag != mv.agent:
                continue
            hit = [(a0, a1) for a0, a1 in spans if a0 < r - TIME_SLACK_S and a1 > e + TIME_SLACK_S]
            if hit:
                a0, a1 = hit[0]
                out.append(_v(a0, f"agent {ag + 1}", "base still while engaged", f"base moves ({a0:.3f}-{a1:.3f} s) "
                              f"while its head is engaged at support {idx + 1} ({e:.3f}-{r:.3f} s)"))
        prev_end = mv.start_s
        for st in mv.steps:
            s0, s1 = st.start_s, st.end_s
            k = st.k
            ang = 60.0 * k if st.angle_deg is None else st.angle_deg
            what = f"base step of agent {mv.agent + 1}"
            rule = "swing-and-dock step"
            if abs(ang / 60.0 - round(ang / 60.0)) > 1e-9 or round(ang / 60.0) != k:
                out.append(_v(s0, what, rule, f"rotates {ang:g} deg: a swing-and-dock step turns by k x 60 deg"))
                continue
            if not 1 <= abs(k) <= fx.max_steps:
                out.append(_v(s0, what, rule, f"k = {k} outside 1..{fx.max_steps}"))
                continue
            if abs((s1 - s0) - (t_fixed + t_per * abs(k))) > 1e-6:
                out.append(_v(s0, what, rule, f"lasts {s1 - s0:.4f} s, not {t_fixed + t_per * abs(k):.4f} s for "
                              f"|k| = {abs(k)}"))
            if s0 < prev_end - TIME_SLACK_S:
                out.append(_v(s0, what, rule, "starts before the previous step ends"))
            prev_end = s1
            frm = [_pin(p) for p in st.from_pins]
            to = [_pin(p) for p in st.to_pins]
            pv = _pin(st.pivot)
            if pv not in frm or pv not in to:
                out.append(_v(s0, what, rule, f"pivot {list(pv)} is not a docked leg"))
                continue
            if any(p not in xy for p in frm + to):
                out.append(_v(s0, what, rule, "lands off the bench"))
                continue
            if len(set(frm)) != 3 or not _is_base(xy, frm, pitch):
                out.append(_v(s0, what, rule, f"starts from {_fmt(frm)}, not three mutually adjacent pins"))
                continue
            R = _rot(math.radians(60 * k))
            landed = sorted(p for p in to if p != pv)
            rotated = []
            for p in frm:
                if p == pv:
                    continue
                target = xy[pv] + R @ (xy[p] - xy[pv])
                hit = [q for q, v in xy.items() if np.linalg.norm(v - target) < 1e-3 * pitch]
                rotated.append(hit[0] if hit else None)
            if None in rotated or sorted(rotated) != landed:  # type: ignore[type-var]
                out.append(_v(s0, what, rule, f"from {frm} about {list(pv)} by {60 * k} deg does not land on {to}"))
                continue
            # Every 60 deg pose it passes must stand on the bench's pins (it docks nowhere else).
            for i in range(1, abs(k)):
                Ri = _rot(math.radians(60 * i * (1 if k > 0 else -1)))
                for p in frm:
                    if p != pv and not any(np.linalg.norm(v - (xy[pv] + Ri @ (xy[p] - xy[pv]))) < 1e-3 * pitch
                                           for v in xy.values()):
                        out.append(_v(s0, what, rule, f"passes off the bench at {60 * i} deg"))
                        break
                else:
                    continue
                break
    return out


def _is_base(xy: dict[Pin, np.ndarray], pins: list[Pin], pitch: float) -> bool:
    return all(abs(float(np.linalg.norm(xy[pins[i]] - xy[pins[j]])) - pitch) < 1e-3 * pitch
               for i in range(3) for j in range(i + 1, 3))


def _swept_pins(plan: PlanFile, st: BaseStep) -> set[Pin]:
    """Pins a step docks on or swings over: its start and end and every 60 deg pose between."""
    xy = _pins(plan)
    pitch = plan.bench.pitch_mm
    frm = [_pin(p) for p in st.from_pins]
    pv = _pin(st.pivot)
    out = set(frm) | {_pin(p) for p in st.to_pins}
    if pv not in xy or any(p not in xy for p in frm):
        return out
    k = st.k
    for i in range(1, abs(k)):
        R = _rot(math.radians(60 * i * (1 if k > 0 else -1)))
        for p in frm:
            target = xy[pv] + R @ (xy[p] - xy[pv])
            out |= {q for q, v in xy.items() if np.linalg.norm(v - target) < 1e-3 * pitch}
    return out


def _check_pins(plan: PlanFile) -> list[Violation]:
    """No pin under two bases at once: replay every agent's base poses over time."""
    out = []
    agents = plan.fixture.agents
    first: dict[int, list[Pin]] = {}
    for s in sorted(plan.supports, key=lambda s: s.index):
        first.setdefault(s.agent, [_pin(p) for p in s.base_pins])
    events = []  # (time, order, agent, pins after)
    for mv in plan.base_moves:
        for st in mv.steps:
            events.append((st.start_s, 1, mv.agent, _swept_pins(plan, st)))
            events.append((st.end_s, 0, mv.agent, {_pin(p) for p in st.to_pins}))
    events.sort(key=lambda e: (e[0], e[1]))
    occ = {a: set(first.get(a, [])) for a in range(agents)}
    for a in range(agents):
        for b in range(a + 1, agents):
            if occ[a] & occ[b]:
                out.append(_v(0.0, f"agents {a + 1} and {b + 1}", "shared pins",
                              f"start on shared pins {sorted(occ[a] & occ[b])}"))
    for tm, _o, ag, pins in events:
        occ[ag] = set(pins)
        for b in range(agents):
            if b != ag and occ[b] & occ[ag]:
                out.append(_v(tm, f"agents {ag + 1} and {b + 1}", "shared pins", f"share pins {sorted(occ[b] & occ[ag])}"))
    return out


# --- replaying each agent ------------------------------------------------------------------------

class _Replay:
    """Per agent: its supports in order, the base and heading at each, and the moves between."""

    def __init__(self) -> None:
        self.supports: dict[int, list[Support]] = {}
        self.heading: dict[int, float] = {}  # support index -> base heading [rad]
        self.moves_to: dict[int, list[BaseMove]] = {}  # support index -> base moves that bring it
        self.start_pins: dict[int, tuple[Pin, ...]] = {}


def _replay(plan: PlanFile) -> tuple[_Replay, list[Violation]]:
    out: list[Violation] = []
    rp = _Replay()
    xy = _pins(plan)
    sups = sorted(plan.supports, key=lambda s: s.index)
    by_index = {s.index: s for s in sups}
    for s in sups:
        rp.supports.setdefault(s.agent, []).append(s)
    for mv in plan.base_moves:
        ag, to = mv.agent, mv.to_support
        if to is None or to not in by_index or by_index[to].agent != ag:
            out.append(_v(mv.start_s, f"base move of agent {ag + 1}", "base continuity",
                          f"goes to support {to + 1 if to is not None else to}, which is not one of agent {ag + 1}'s"))
            continue
        rp.moves_to.setdefault(to, []).append(mv)
    pitch = plan.bench.pitch_mm
    for s in sups:
        listed = [_pin(p) for p in s.base_pins]
        if len(set(listed)) != 3 or any(p not in xy for p in listed) or not _is_base(xy, listed, pitch):
            out.append(_v(s.engaged_s, f"support {s.index + 1}", "base continuity",
                          f"base on {_fmt(listed)}: not three mutually adjacent pins of the bench"))
    for ag, mine in rp.supports.items():
        first = mine[0]
        pins = _key(first.base_pins)
        rp.start_pins[ag] = pins
        listed = [_pin(p) for p in first.base_pins]
        if all(p in xy for p in listed):
            c = np.mean([xy[p] for p in listed], axis=0)
            v = xy[listed[0]] - c
            heading = math.atan2(float(v[1]), float(v[0]))
        else:
            heading = 0.0
        rp.heading[first.index] = heading
        for k, s in enumerate(mine):
            here = rp.moves_to.get(s.index, [])
            if k == 0:
                for mv in here:
                    out.append(_v(mv.start_s, f"base move of agent {ag + 1}", "base continuity",
                                  f"moves the base to support {s.index + 1}, the agent's first (it starts there)"))
                continue
            for mv in sorted(here, key=lambda m: m.start_s):
                if _key(mv.from_pins) != pins:
                    out.append(_v(mv.start_s, f"base move of agent {ag + 1}", "base continuity",
                                  f"starts from {_fmt(mv.from_pins)}, but the base stands on {_fmt(pins)}"))
                cur = _key(mv.from_pins)
                for st in mv.steps:
                    if _key(st.from_pins) != cur:
                        out.append(_v(st.start_s, f"base step of agent {ag + 1}", "base continuity",
                                      f"starts from {_fmt(st.from_pins)}, but the base stands on {_fmt(cur)}"))
                    cur = _key(st.to_pins)
                    heading += math.radians(60.0 * st.k)
                if _key(mv.to_pins) != cur:
                    out.append(_v(mv.end_s, f"base move of agent {ag + 1}", "base continuity",
                                  f"says it ends on {_fmt(mv.to_pins)}, but its steps end on {_fmt(cur)}"))
                pins = cur
            if _key(s.base_pins) != pins:
                out.append(_v(s.engaged_s, f"support {s.index + 1}", "base continuity",
                              f"base on {_fmt(s.base_pins)}, but agent {ag + 1}'s last move left it on {_fmt(pins)}"))
                pins = _key(s.base_pins)
            rp.heading[s.index] = heading
    return rp, out


def _check_pkm(plan: PlanFile, rp: _Replay) -> list[Violation]:
    out = []
    fx = plan.fixture
    xy = _pins(plan)
    lo, hi = fx.pkm_range_rad
    t_fix, t_rad = fx.pkm_rotation_fixed_s, fx.pkm_rotation_per_rad_s
    acts = _actions_by_support(plan)
    rule = "PKM rotation"
    for mine in rp.supports.values():
        for k, s in enumerate(mine):
            what = f"support {s.index + 1}"
            t = s.engaged_s
            th = s.pkm_theta_rad
            rel = s.pkm_rotation_rad
            pins = [_pin(p) for p in s.base_pins]
            if all(p in xy for p in pins):
                c = np.mean([xy[p] for p in pins], axis=0)
                v = np.asarray(s.head_position[:2]) - c
                want = math.atan2(float(v[1]), float(v[0]))
                if not -math.pi - ANGLE_SLACK_RAD <= th <= math.pi + ANGLE_SLACK_RAD or abs(_wrap(th - want)) > 1e-6:
                    out.append(_v(t, what, rule, f"pkm_theta_rad = {th:.6f} rad, but the head lies in direction "
                                  f"{want:.6f} rad from the base's centre"))
            if not lo - ANGLE_SLACK_RAD <= rel <= hi + ANGLE_SLACK_RAD:
                out.append(_v(t, what, rule, f"the PKM is turned {math.degrees(rel):.1f} deg on its base, outside its "
                              f"range {math.degrees(lo):g}..{math.degrees(hi):g} deg"))
            heading = rp.heading.get(s.index)
            if heading is not None and abs(_wrap(heading + rel - th)) > 1e-6:
                out.append(_v(t, what, rule, f"the PKM turned {math.degrees(rel):.3f} deg on a base heading "
                              f"{math.degrees(_wrap(heading)):.3f} deg points at {math.degrees(_wrap(heading + rel)):.3f} deg, "
                              f"not at the head ({math.degrees(th):.3f} deg)"))
            if k == 0:
                continue
            prev = mine[k - 1]
            turn = abs(rel - prev.pkm_rotation_rad)
            names = acts.get(s.index, [])
            steps = [a for a in names if a.name == "sad-step"]
            rot = [a for a in names if a.name == "pkm-rotation"]
            if steps:
                t_steps = sum(a.end_s - a.start_s for a in steps)
                t_rot = sum(a.end_s - a.start_s for a in rot)
                if t_rad * turn > t_steps + t_rot + 1e-6:
                    out.append(_v(steps[0].start_s, what, rule,
                                  f"the PKM turns {math.degrees(turn):.1f} deg on its base during the base steps: "
                                  f"{t_rad * turn:.3f} s at {t_rad:g} s/rad, longer than the steps' {t_steps:.3f} s"
                                  + (f" and its rotation's {t_rot:.3f} s" if rot else "")))
            elif turn > 1e-9 or rot:
                need = t_fix + t_rad * turn if turn > 1e-9 else 0.0
                got = sum(a.end_s - a.start_s for a in rot)
                if abs(got - need) > 1e-6:
                    out.append(_v(prev.released_s, what, rule,
                                  f"the PKM turns {math.degrees(turn):.1f} deg on its base from support "
                                  f"{prev.index + 1} (base still): {need:.3f} s, but its PKM rotation lasts {got:.3f} s"))
    return out


# --- the five-step locomotion --------------------------------------------------------------------

def _actions_by_support(plan: PlanFile) -> dict[int, list[FixtureAction]]:
    out: dict[int, list[FixtureAction]] = {}
    for fa in plan.fixture_actions or []:
        out.setdefault(fa.to_support, []).extend(fa.actions)
    return out


def _check_locomotion(plan: PlanFile) -> list[Violation]:
    out = []
    fx = plan.fixture
    dur = {"release": fx.release_s, "park": fx.to_park_s, "approach": fx.to_approach_s, "engage": fx.engage_s}
    sups = {s.index: s for s in plan.supports}
    seen: dict[int, int] = {}
    rule = "locomotion"
    moves_steps: dict[int | None, list[tuple[float, float]]] = {}
    for mv in plan.base_moves:
        moves_steps.setdefault(mv.to_support, []).extend((st.start_s, st.end_s) for st in mv.steps)
    fixture_actions = plan.fixture_actions or []
    for fa in fixture_actions:
        to, frm, ag = fa.to_support, fa.from_support, fa.agent
        what = f"agent {ag + 1}'s move to support {to + 1}"
        seen[to] = seen.get(to, 0) + 1
        if to not in sups or sups[to].agent != ag:
            out.append(_v(None, what, rule, f"support {to} is not one of agent {ag + 1}'s"))
            continue
        acts = fa.actions
        names = [a.name for a in acts]
        order = [_ACTION_ORDER.index(n) if n in _ACTION_ORDER else -1 for n in names]
        head = ["release", "park"] if frm is not None else []
        mid = [n for n in names if n in ("sad-step", "pkm-rotation")]
        ok_names = (-1 not in order and order == sorted(order) and names[:len(head)] == head
                    and names[len(head):] == mid + ["approach", "engage"])
        if not ok_names:
            out.append(_v(acts[0].start_s if acts else None, what, rule,
                          f"actions {names}, not {'release, park, ' if frm is not None else ''}[base steps or a PKM "
                          "rotation,] approach, engage"))
            continue
        prev_end = -math.inf
        for a in acts:
            a0, a1 = a.start_s, a.end_s
            if a.name in dur and abs((a1 - a0) - dur[a.name]) > 1e-6:
                out.append(_v(a0, what, rule, f"{a.name} lasts {a1 - a0:.4f} s, not {dur[a.name]:.4f} s"))
            if a0 < prev_end - TIME_SLACK_S:
                out.append(_v(a0, what, rule, f"{a.name} starts at {a0:.3f} s, before the previous action ends "
                              f"({prev_end:.3f} s)"))
            prev_end = max(prev_end, a1)
        eng = acts[-1].end_s
        if abs(eng - sups[to].engaged_s) > TIME_SLACK_S:
            out.append(_v(eng, what, rule, f"engage ends at {eng:.3f} s, but support {to + 1} says engaged_s = "
                          f"{sups[to].engaged_s:.3f} s"))
        if frm is not None:
            if frm not in sups or sups[frm].agent != ag:
                out.append(_v(None, what, rule, f"leaves support {frm}, not one of agent {ag + 1}'s"))
            elif abs(acts[0].start_s - sups[frm].released_s) > TIME_SLACK_S:
                out.append(_v(acts[0].start_s, what, rule, f"release starts at {acts[0].start_s:.3f} s, "
                              f"but support {frm + 1} says released_s = {sups[frm].released_s:.3f} s"))
        steps = sorted((a.start_s, a.end_s) for a in acts if a.name == "sad-step")
        planned = sorted(moves_steps.get(to, []))
        if len(steps) != len(planned) or any(abs(a[0] - b[0]) > TIME_SLACK_S or abs(a[1] - b[1]) > TIME_SLACK_S
                                             for a, b in zip(steps, planned)):
            out.append(_v(steps[0][0] if steps else None, what, rule,
                          f"its {len(steps)} base-step actions are not the {len(planned)} steps of its base move "
                          "(count or times differ)"))
    for idx, s in sups.items():
        if seen.get(idx, 0) != 1:
            out.append(_v(s.engaged_s, f"support {idx + 1}", rule,
                          f"{seen.get(idx, 0)} moves bring agent {s.agent + 1}'s head to it, not one"))
    # An agent leaves the support it holds: its previous one, in support order; each of its
    # supports but the last is left by exactly one move.
    by_agent: dict[int, list[int]] = {}
    for idx in sorted(sups):
        by_agent.setdefault(sups[idx].agent, []).append(idx)
    left: dict[int, int] = {}
    for fa in fixture_actions:
        to, frm, ag = fa.to_support, fa.from_support, fa.agent
        mine = by_agent.get(ag, [])
        if to not in mine:
            continue
        pos = mine.index(to)
        want = mine[pos - 1] if pos > 0 else None
        if frm != want:
            out.append(_v(fa.actions[0].start_s if fa.actions else None,
                          f"agent {ag + 1}'s move to support {to + 1}", rule,
                          f"leaves support {frm + 1 if frm is not None else frm}, but the agent holds support "
                          f"{want + 1 if want is not None else 'none'} then (its previous one)"))
        if frm is not None:
            left[frm] = left.get(frm, 0) + 1
    for ag, mine in by_agent.items():
        for idx in mine[:-1]:
            if left.get(idx, 0) != 1:
                out.append(_v(sups[idx].released_s, f"support {idx + 1}", rule,
                              f"agent {ag + 1} moves on to support {mine[mine.index(idx) + 1] + 1} but {left.get(idx, 0)} "
                              "releases of this support are recorded, not one"))
    for mv in plan.base_moves:
        a0, a1 = mv.steps[0].start_s, mv.steps[-1].end_s
        if abs(mv.start_s - a0) > TIME_SLACK_S or abs(mv.end_s - a1) > TIME_SLACK_S:
            out.append(_v(mv.start_s, f"agent {mv.agent + 1}'s base move", rule,
                          f"spans {mv.start_s:.3f}-{mv.end_s:.3f} s, its steps {a0:.3f}-{a1:.3f} s"))
    return out


def _check_agents(plan: PlanFile) -> list[Violation]:
    """Agent indices within fixture.agents; two agents' base steps never at the same time."""
    out = []
    n = plan.fixture.agents
    for s in plan.supports:
        if not 0 <= s.agent < n:
            out.append(_v(s.engaged_s, f"support {s.index + 1}", "agent count",
                          f"held by agent {s.agent + 1}, but the fixture has {n}"))
    for key, agents in (("fixture_actions", [fa.agent for fa in plan.fixture_actions or []]),
                        ("base_moves", [mv.agent for mv in plan.base_moves])):
        for ag in agents:
            if not 0 <= ag < n:
                out.append(_v(None, f"{key} of agent {ag + 1}", "agent count", f"the fixture has {n} agents"))
    steps = sorted((st.start_s, st.end_s, mv.agent) for mv in plan.base_moves for st in mv.steps)
    for i, (a0, a1, ag) in enumerate(steps):
        for b0, b1, bg in steps[i + 1:]:
            if b0 >= a1 - TIME_SLACK_S:
                break
            if bg != ag:
                out.append(_v(b0, f"agents {ag + 1} and {bg + 1}", "one base moving",
                              f"step at {a0:.3f}-{a1:.3f} s and step at {b0:.3f}-{b1:.3f} s overlap"))
    return out


# --- agents' bodies ------------------------------------------------------------------------------

def _capsule(a: np.ndarray, b: np.ndarray, r: float) -> tuple[coal.ShapeBase, coal.Transform3s]:
    z = b - a
    L = float(np.linalg.norm(z))
    z = z / L if L > 0 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return coal.Capsule(r, L), coal.Transform3s(np.column_stack([x, np.cross(z, x), z]), (a + b) / 2.0)


class _Solids:
    """An agent's bodies in one pose: (name, shape, placement) each."""

    def __init__(self, plan: PlanFile, base_xy: np.ndarray, head: np.ndarray | None = None, yaw: float = 0.0):
        fx = plan.fixture
        z0 = require(plan.bench.pin_z_mm, "bench.pin_z_mm")
        top = z0 + fx.base_height_mm
        I = coal.Transform3s()
        self.items: list[tuple[str, coal.ShapeBase, coal.Transform3s]] = [("base", prism(base_xy, z0, top, "an agent's base"), I)]
        if head is not None:
            hz, hh, r = float(head[2]), fx.head_height_mm, fx.pkm_radius_mm
            c = base_xy.mean(axis=0)
            shape, tf = _capsule(np.array([c[0], c[1], top]), np.array([head[0], head[1], hz - hh - r]), r)
            self.items.append(("PKM", shape, tf))
            cup = cup_triangle(head, fx.head_side_mm, yaw)
            self.items.append(("head", prism(cup, hz - hh, hz, "an agent's head"), I))


def _timeline(plan: PlanFile, rp: _Replay, ag: int) -> list[tuple[float, float, str, list[_Solids]]]:
    """(from, to, what, poses) covering all time for agent ``ag``: holds, base alone, swings."""
    xy = _pins(plan)
    fx = plan.fixture
    after = fx.release_s + fx.to_park_s
    acts: dict[int, dict[str, FixtureActions]] = {}
    for fa in plan.fixture_actions or []:
        acts.setdefault(fa.to_support, {}).update({"to": fa})
        if fa.from_support is not None:
            acts.setdefault(fa.from_support, {}).update({"from": fa})

    def base_at(pins: Sequence[Sequence[int]]) -> np.ndarray | None:
        pts = [_pin(p) for p in pins]
        return np.array([xy[p] for p in pts]) if len(set(pts)) == 3 and all(p in xy for p in pts) else None

    def act(fa: FixtureActions | None, name: str, end: bool) -> float | None:
        if fa is None:
            return None
        for a in fa.actions:
            if a.name == name:
                return a.end_s if end else a.start_s
        return None

    out: list[tuple[float, float, str, list[_Solids]]] = []
    t = -math.inf
    mine = rp.supports.get(ag, [])
    for k, s in enumerate(mine):
        a_to = acts.get(s.index, {}).get("to")
        a_from = acts.get(s.index, {}).get("from")
        w0 = act(a_to, "approach", False)
        w1 = act(a_from, "park", True)
        w0 = s.engaged_s - fx.to_approach_s - fx.engage_s if w0 is None else w0
        w1 = s.released_s + after if w1 is None else w1
        # The base steps (or stillness) before this hold.
        for mv in sorted(rp.moves_to.get(s.index, []) if k > 0 else [], key=lambda m: m.start_s):
            for st in mv.steps:
                b = base_at(st.from_pins)
                s0, s1 = st.start_s, st.end_s
                if b is not None and s0 > t:
                    out.append((t, s0, f"agent {ag + 1}'s base on {_fmt(st.from_pins)}", [_Solids(plan, b)]))
                if b is not None and _pin(st.pivot) in xy:
                    pv = xy[_pin(st.pivot)]
                    n = max(1, int(math.ceil(abs(60.0 * st.k) / SWING_SAMPLE_DEG)))
                    poses = [_Solids(plan, pv + (b - pv) @ _rot(math.radians(60.0 * st.k * i / n)).T)
                             for i in range(n + 1)]
                    out.append((s0, s1, f"agent {ag + 1}'s base swinging about {st.pivot} by "
                                f"{60 * st.k} deg", poses))
                t = max(t, s1)
        b = base_at(s.base_pins)
        if b is None:
            continue
        if w0 > t:
            out.append((t, w0, f"agent {ag + 1}'s base on {_fmt(s.base_pins)}", [_Solids(plan, b)]))
        out.append((w0, w1, f"agent {ag + 1} at support {s.index + 1}",
                    [_Solids(plan, b, np.asarray(s.head_position), s.head_yaw_rad)]))
        t = max(t, w1)
        if k == len(mine) - 1:
            out.append((t, math.inf, f"agent {ag + 1}'s base on {_fmt(s.base_pins)}", [_Solids(plan, b)]))
    return out


def _check_bodies(plan: PlanFile, rp: _Replay) -> list[Violation]:
    """No two agents' bodies intersect at any moment (each pair of overlapping intervals: every pose
    of one against every pose of the other, which for two swings at once is conservative)."""
    out = []
    req, res = coal.CollisionRequest(), coal.CollisionResult()
    lines = {ag: _timeline(plan, rp, ag) for ag in rp.supports}
    ags = sorted(lines)
    for i, a in enumerate(ags):
        for b in ags[i + 1:]:
            reported: set[tuple[str, str]] = set()
            for a0, a1, wa, pa in lines[a]:
                for b0, b1, wb, pb in lines[b]:
                    t0, t1 = max(a0, b0), min(a1, b1)
                    if t1 - t0 <= TIME_SLACK_S or (wa, wb) in reported:
                        continue
                    hit = _first_hit(pa, pb, req, res)
                    if hit is not None:
                        reported.add((wa, wb))
                        out.append(_v(t0 if math.isfinite(t0) else None, f"agents {a + 1} and {b + 1}", "agent bodies",
                                      f"{wa} and {wb}: the {hit[0]} of agent {a + 1} intersects the {hit[1]} of agent "
                                      f"{b + 1} ({t0:.3f}-{t1:.3f} s)"))
    return out


def _first_hit(pa: list[_Solids], pb: list[_Solids], req: coal.CollisionRequest, res: coal.CollisionResult
               ) -> tuple[str, str] | None:
    for sa in pa:
        for na, ga, ta in sa.items:
            for sb in pb:
                for nb, gb, tb in sb.items:
                    res.clear()
                    if coal.collide(ga, ta, gb, tb, req, res):
                        return na, nb
    return None


__all__ = ["RULES", "SWING_SAMPLE_DEG", "check_fixture", "cup_triangle", "fixture_violations", "triangle_distance"]
