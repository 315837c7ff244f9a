"""Single-rule breaks of real plans, for the fixture validator's tests (tests/test_validate_fixture.py,
tests/test_fixture_mutations.py).

Each generator edits a deep copy of a generated plan dict in one way a hand edit or a planner bug
could, and yields :class:`Mutation` objects: the rule it breaks, the rules that necessarily break
with it (``also``: e.g. two bases on shared pins also intersect), and a witness, a one-line fact
computed here from the edited plan (not by the validator) that shows the rule really is broken.

The base plans are generated once per test session (:func:`base_plan`, cached; tests/plans.py
shares them with the other test files).
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coordplan.planfile.model import SheetInfo
from coordplan.validator.surface import surface_height

Plan = dict[str, Any]


@dataclass
class Mutation:
    """One edited plan: the rule it breaks, the rules allowed to fire with it, and why it is broken."""

    rule: str
    name: str
    plan: Plan
    witness: str
    also: frozenset = field(default_factory=frozenset)


#: The base plans of the mutation suite: (problem, mode, sampling period [s]). Paper mode is sampled
#: at 8 ms (the longest period that keeps every joint within eta is 9.1 ms) to keep the suite fast.
BASE_PLANS = [("paper_sparse", "fast", 0.004), ("paper_sparse", "paper", 0.008), ("mrroc_m3", "fast", 0.004),
              ("mrroc_50x100", "fast", 0.004), ("paper_close_even", "fast", 0.004)]


@functools.cache
def _generated(name: str, mode: str, period: float) -> Plan:
    import plans  # the session's shared plans: the same settings as the other files' (4 ms: the default)

    plan = plans.plan_dict(name, plans.settings(mode, period))
    robot = plan["robot"]
    _PRINTS[(name, mode, period)] = (robot, _robot_print(robot), _saved(robot))
    return plan


#: The shared robot block of each generated plan, its fingerprint when it was made, and a copy to
#: put back (the trajectory's arrays by reference: they are the planner's read-only arrays).
_PRINTS: dict[tuple[str, str, float], tuple[dict, str, dict]] = {}


def _saved(robot: dict) -> dict:
    tr = robot.get("trajectory")
    return {k: (dict(tr) if k == "trajectory" and isinstance(tr, dict) else copy.deepcopy(v)) for k, v in robot.items()}


def _robot_print(robot: dict) -> str:
    """A cheap fingerprint of a robot block: the trajectory's numpy arrays (tests/plans.py gives
    the planner's own, read-only) by identity, shape and read-only flag (editing one in place
    raises; replacing one changes its identity), everything else in full."""
    import json

    tr = robot.get("trajectory")
    tr = tr if isinstance(tr, dict) else {"(not a dict)": repr(tr)}
    arrays = {k: (id(v), v.shape, bool(v.flags.writeable)) for k, v in tr.items() if isinstance(v, np.ndarray)}
    rest = {k: v for k, v in robot.items() if k != "trajectory"}
    other = {k: v for k, v in tr.items() if k not in arrays}
    return json.dumps([rest, other, arrays], sort_keys=True, default=str)


def edited_shared_robots() -> list[str]:
    """The generated plans whose shared robot block a test has edited in place (clone shares it:
    a test that edits it must copy it first), as "name/mode/period"; each is put back as it was
    made, so that only the test that edited it fails."""
    out = []
    for (n, m, period), (robot, made, saved) in _PRINTS.items():
        if _robot_print(robot) != made:
            out.append(f"{n}/{m}/{period:g} s")
            robot.clear()
            robot.update(_saved(saved))
    return out


def base_plan(name: str, mode: str) -> Plan:
    """The generated plan of ``name`` in ``mode`` (made once per session); a deep copy."""
    period = next(p for n, m, p in BASE_PLANS if n == name and m == mode)
    return clone(_generated(name, mode, period))


# --- helpers computed from the plan dict -----------------------------------------------------

def clone(plan: Plan) -> Plan:
    """A copy to edit: everything deep-copied but the robot block (never edited here; its
    trajectory is large), which is shared."""
    return {k: (v if k == "robot" else copy.deepcopy(v)) for k, v in plan.items()}


def pins_xy(plan: Plan) -> dict[tuple[int, int], np.ndarray]:
    return {(p["row"], p["col"]): np.asarray(p["xy"], dtype=float) for p in plan["bench"]["pins"]}


def centre(plan: Plan, pins: Any) -> np.ndarray:
    xy = pins_xy(plan)
    return np.mean([xy[tuple(p)] for p in pins], axis=0)


def lattice_triangles(plan: Plan) -> list[tuple[tuple[int, int], ...]]:
    """Every base pose of the bench: three mutually adjacent pins (one pitch apart)."""
    xy = pins_xy(plan)
    pitch = float(plan["bench"]["pitch_mm"])
    keys = sorted(xy)
    adj = {a: {b for b in keys if b != a and abs(np.linalg.norm(xy[a] - xy[b]) - pitch) < 1e-3} for a in keys}
    return sorted({tuple(sorted((a, b, c))) for a in keys for b in adj[a] for c in adj[a] & adj[b]})


def underside(plan: Plan, x: float, y: float) -> float:
    return float(surface_height(SheetInfo.model_validate(plan["sheet"]), x, y)) - float(plan["sheet"]["thickness_mm"])


def hole_xy(plan: Plan) -> dict[str, np.ndarray]:
    return {h["id"]: np.asarray(h["position"][:2], dtype=float) for h in plan["holes"]}


def cup(head: np.ndarray, side: float, yaw: float) -> np.ndarray:
    R = side / math.sqrt(3.0)
    return np.array([[head[0] + R * math.cos(yaw + 2 * math.pi * k / 3), head[1] + R * math.sin(yaw + 2 * math.pi * k / 3)]
                     for k in range(3)])


def point_triangle(p: np.ndarray, tri: np.ndarray) -> float:
    """Distance from ``p`` to the triangle (0 inside) [mm]."""
    def cross(u: np.ndarray, v: np.ndarray) -> float:
        return float(u[0] * v[1] - u[1] * v[0])
    cr = [cross(tri[(i + 1) % 3] - tri[i], p - tri[i]) for i in range(3)]
    if all(c >= 0 for c in cr) or all(c <= 0 for c in cr):
        return 0.0
    best = math.inf
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        t = float(np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1))
        best = min(best, float(np.linalg.norm(p - (a + t * (b - a)))))
    return best


def cup_need(plan: Plan) -> float:
    return float(plan["process"]["hole_diameter_mm"]) / 2 + float(plan["collision"]["bit_clearance_mm"])


def actions_to(plan: Plan, support: int) -> dict[str, Any]:
    return next(fa for fa in plan["fixture_actions"] if fa["to_support"] == support)


def engaged_together(plan: Plan) -> list[tuple[dict, dict, float]]:
    """Pairs of supports of different agents engaged at overlapping times, with their head distance."""
    out = []
    sups = plan["supports"]
    for i, a in enumerate(sups):
        for b in sups[i + 1:]:
            if a["agent"] != b["agent"] and min(a["released_s"], b["released_s"]) - max(a["engaged_s"], b["engaged_s"]) > 1e-3:
                out.append((a, b, float(np.linalg.norm(np.asarray(a["head_position"][:2]) - np.asarray(b["head_position"][:2])))))
    return out


def _shift_head(plan: Plan, s: dict, new_xy: np.ndarray) -> None:
    s["head_position"] = [float(new_xy[0]), float(new_xy[1]), underside(plan, new_xy[0], new_xy[1])]


def _holes_in_range(plan: Plan, s: dict) -> bool:
    lo, hi = plan["process"]["safe_d_mm"], plan["process"]["max_support_d_mm"]
    H = hole_xy(plan)
    head = np.asarray(s["head_position"][:2])
    return all(lo + 1 <= np.linalg.norm(H[h] - head) <= hi - 1 for h in s["holes"])


def _cup_clear(plan: Plan, s: dict) -> bool:
    H = hole_xy(plan)
    tri = cup(np.asarray(s["head_position"]), plan["fixture"]["head_side_mm"], s["head_yaw_rad"])
    return all(point_triangle(H[h], tri) >= cup_need(plan) + 1 for h in H)


# --- the generators --------------------------------------------------------------------------

def head_out_of_reach(plan: Plan) -> Iterator[Mutation]:
    """A head moved (within 90 mm) to where its holes are still safe_d..max_support_d from it and
    its cup still clear of every hole, but its base's PKM no longer reaches it; the PKM turned to
    point at it (pkm_theta and the rotation on the base follow)."""
    r_lo, r_hi = plan["fixture"]["reach_mm"]
    for i, s in enumerate(plan["supports"]):
        c = centre(plan, s["base_pins"])
        h0 = np.asarray(s["head_position"][:2])
        th0 = math.atan2(*(h0 - c)[::-1])
        best = None
        for dx in np.arange(-90.0, 91.0, 5.0):
            for dy in np.arange(-90.0, 91.0, 5.0):
                h = h0 + np.array([dx, dy])
                d = float(np.linalg.norm(h - c))
                if r_lo - 2.0 <= d <= r_hi + 2.0:
                    continue
                # The candidate edits this support only (the checks read the rest of the plan):
                # the whole plan is cloned for the chosen candidate alone (1369 clones per
                # support took most of the mutation suite's time).
                t = copy.deepcopy(s)
                _shift_head(plan, t, h)
                th = math.atan2(*(h - c)[::-1])
                dth = (th - th0 + math.pi) % (2 * math.pi) - math.pi
                if abs(t["pkm_rotation_rad"] + dth) > math.pi - 0.01:
                    continue
                t["pkm_theta_rad"], t["pkm_rotation_rad"] = th, t["pkm_rotation_rad"] + dth
                if not (_holes_in_range(plan, t) and _cup_clear(plan, t)):
                    continue
                if best is None or abs(dth) < best[0]:
                    best = (abs(dth), t, d)
        if best is not None:
            _, t, d = best
            p = clone(plan)
            p["supports"][i] = t
            yield Mutation("reach annulus", "head_out_of_reach", p, f"support {i + 1}: head {d:.1f} mm from its base's "
                           f"centre, outside {r_lo:g}-{r_hi:g} mm", frozenset({"agent bodies", "head separation", "PKM rotation"}))
            return


def reach_narrowed(plan: Plan) -> Iterator[Mutation]:
    """The cell's PKM reach in the file narrowed to end 10 mm short of a head (a cell whose PKM
    reaches less far): that head is out of reach."""
    d, i = max((float(np.linalg.norm(np.asarray(s["head_position"][:2]) - centre(plan, s["base_pins"]))), s["index"])
               for s in plan["supports"])
    p = clone(plan)
    lo = p["fixture"]["reach_mm"][0]
    p["fixture"]["reach_mm"] = [min(lo, d - 20.0), d - 10.0]
    yield Mutation("reach annulus", "reach_narrowed", p, f"support {i + 1}: head {d:.1f} mm from its base's centre, "
                   f"reach {p['fixture']['reach_mm']}", frozenset())


def base_moved_far(plan: Plan) -> Iterator[Mutation]:
    """The issue's case: a support's base moved to the pose farthest from its head (1.5-2 m)."""
    xy = pins_xy(plan)
    tris = lattice_triangles(plan)
    for i, _s in enumerate(plan["supports"]):
        p = clone(plan)
        t = p["supports"][i]
        h = np.asarray(t["head_position"][:2])
        far = max(tris, key=lambda tri: float(np.linalg.norm(np.mean([xy[q] for q in tri], axis=0) - h)))
        t["base_pins"] = [list(q) for q in far]
        d = float(np.linalg.norm(centre(p, far) - h))
        yield Mutation("reach annulus", "base_moved_far", p, f"support {i + 1}: base {d:.0f} mm from its head",
                       frozenset({"base continuity", "PKM rotation", "shared pins", "agent bodies"}))
        return


def head_into_sheet(plan: Plan) -> Iterator[Mutation]:
    """A head pushed 2 mm up into the sheet (its tolerance is 0.1 mm)."""
    for i, _s in enumerate(plan["supports"]):
        p = clone(plan)
        p["supports"][i]["head_position"][2] += 2.0
        h = p["supports"][i]["head_position"]
        yield Mutation("head contact", "head_into_sheet", p, f"support {i + 1}: head {h[2] - underside(p, h[0], h[1]):+.2f} "
                       "mm from the underside", frozenset())
        return


def head_through_sheet(plan: Plan) -> Iterator[Mutation]:
    """The issue's case: a head 60 mm above the sheet's top (through it)."""
    s = plan["supports"][len(plan["supports"]) // 2]
    p = clone(plan)
    t = p["supports"][s["index"]]
    h = t["head_position"]
    h[2] = float(surface_height(SheetInfo.model_validate(p["sheet"]), h[0], h[1])) + 60.0
    yield Mutation("head contact", "head_through_sheet", p, f"support {t['index'] + 1}: head at z = {h[2]:.1f} mm, "
                   f"{h[2] - underside(p, h[0], h[1]):.1f} mm above the underside", frozenset({"head height range"}))


def head_metre_below(plan: Plan) -> Iterator[Mutation]:
    """The issue's case: a head 1 m below the sheet."""
    p = clone(plan)
    t = p["supports"][0]
    t["head_position"][2] -= 1000.0
    yield Mutation("head height range", "head_metre_below", p, f"support 1: head at z = {t['head_position'][2]:.1f} mm, "
                   f"below the range {p['fixture']['head_z_mm']}", frozenset({"head contact", "agent bodies"}))


def head_range_narrowed(plan: Plan) -> Iterator[Mutation]:
    """The cell's head range in the file narrowed below the heads' height (a cell whose heads reach
    20 mm less high): every head is still on the sheet, out of the head's range."""
    p = clone(plan)
    lo = min(s["head_position"][2] for s in p["supports"])
    p["fixture"]["head_z_mm"] = [lo - 50.0, lo - 20.0]
    yield Mutation("head height range", "head_range_narrowed", p, f"lowest head at z = {lo:.1f} mm, range "
                   f"{p['fixture']['head_z_mm']}", frozenset())


def outline_trimmed(plan: Plan) -> Iterator[Mutation]:
    """The sheet's outline trimmed (one side of its bounding box) to 30 mm from a head, every hole
    still inside it: the head is inside the sheet but closer to its edge than the margin."""
    H = np.array(list(hole_xy(plan).values()))
    margin = plan["process"]["edge_margin_mm"]
    r = plan["process"]["hole_diameter_mm"]
    for i, s in enumerate(plan["supports"]):
        h = np.asarray(s["head_position"][:2])
        for axis in (0, 1):
            for sign in (1, -1):
                edge = h[axis] + sign * 30.0
                if not np.all(sign * (edge - H[:, axis]) > r):
                    continue
                p = clone(plan)
                out = np.asarray(p["sheet"]["outline"], dtype=float)
                out[:, axis] = np.minimum(out[:, axis], edge) if sign > 0 else np.maximum(out[:, axis], edge)
                p["sheet"]["outline"] = out.tolist()
                yield Mutation("edge margin", "outline_trimmed", p, f"support {i + 1}: head 30 mm from the trimmed edge "
                               f"(margin {margin:g} mm), every hole inside", frozenset())
                return


def head_off_sheet(plan: Plan) -> Iterator[Mutation]:
    """A head moved off the sheet (past the outline's nearest edge by 20 mm)."""
    s = plan["supports"][0]
    p = clone(plan)
    t = p["supports"][0]
    out = np.asarray(p["sheet"]["outline"], dtype=float)
    h = np.asarray(t["head_position"][:2])
    lo, hi = out.min(axis=0), out.max(axis=0)
    gaps = [h[0] - lo[0], hi[0] - h[0], h[1] - lo[1], hi[1] - h[1]]
    k = int(np.argmin(gaps))
    new = h.copy()
    new[k // 2] = (lo[k // 2] - 20.0) if k % 2 == 0 else (hi[k // 2] + 20.0)
    _shift_head(p, t, new)
    del s
    yield Mutation("edge margin", "head_off_sheet", p, f"support 1: head at {new.round(1).tolist()} mm, off the outline",
                   frozenset({"reach annulus", "stroke support", "PKM rotation", "head contact", "head height range",
                              "agent bodies", "head separation", "vacuum cup over hole", "head under the drill"}))


def pkm_wound_past_range(plan: Plan) -> Iterator[Mutation]:
    """A PKM wound one more turn: its rotation on the base + 360 deg (same direction, past +-180)."""
    i = len(plan["supports"]) // 2
    p = clone(plan)
    t = p["supports"][i]
    t["pkm_rotation_rad"] += 2 * math.pi
    yield Mutation("PKM rotation", "pkm_wound_past_range", p, f"support {i + 1}: PKM at "
                   f"{math.degrees(t['pkm_rotation_rad']):.0f} deg on its base, range +-180 deg", frozenset())


def pkm_theta_far_out(plan: Plan) -> Iterator[Mutation]:
    """The issue's case: a PKM rotated far out of any range (pkm_theta_rad = 10 rad)."""
    p = clone(plan)
    t = p["supports"][-1]
    t["pkm_theta_rad"] = 10.0
    yield Mutation("PKM rotation", "pkm_theta_far_out", p, f"support {t['index'] + 1}: pkm_theta_rad = 10", frozenset())


def pkm_rotation_too_short(plan: Plan) -> Iterator[Mutation]:
    """A PKM-only rotation (the base stays) cut to half its time."""
    for fa in plan["fixture_actions"]:
        for j, a in enumerate(fa["actions"]):
            if a["name"] == "pkm-rotation" and not any(x["name"] == "sad-step" for x in fa["actions"]):
                p = clone(plan)
                b = actions_to(p, fa["to_support"])["actions"][j]
                b["end_s"] = b["start_s"] + 0.5 * (a["end_s"] - a["start_s"])
                yield Mutation("PKM rotation", "pkm_rotation_too_short", p, f"move to support {fa['to_support'] + 1}: "
                               f"PKM rotation {b['end_s'] - b['start_s']:.3f} s instead of {a['end_s'] - a['start_s']:.3f} s",
                               frozenset())
                return


def _last_supports(plan: Plan) -> list[dict]:
    """Each agent's last support that is not the plan's last, earliest first."""
    last: dict[int, dict] = {}
    for s in plan["supports"]:
        last[s["agent"]] = s
    n = len(plan["supports"])
    return sorted((s for s in last.values() if s["index"] < n - 1), key=lambda s: s["index"])


def _hold_until(p: Plan, t: dict, until: float) -> bool:
    """Hold support ``t`` (of plan ``p``) engaged until ``until``: its release, and the park after it,
    later by the same time. False (``p`` unchanged) when the agent's next action would then start
    before the park ends."""
    dt = until - t["released_s"]
    fa = next((f for f in p["fixture_actions"] if f.get("from_support") == t["index"]), None)
    if fa is not None:
        acts = fa["actions"]
        nxt = acts[2]["start_s"] if len(acts) > 2 else math.inf
        if acts[1]["end_s"] + dt > nxt - 1e-6:
            return False
        for a in acts[:2]:
            a["start_s"] += dt
            a["end_s"] += dt
    t["released_s"] = until
    return True


def separation_raised(plan: Plan) -> Iterator[Mutation]:
    """A support held on (its release and park later, where its agent has the time) until the next
    head of the other agent has engaged, and the cell's head separation in the file raised 50 mm
    above their distance. Pairs farthest apart first (their bodies are the least likely to meet)."""
    pairs = []
    for s in plan["supports"]:
        for t in plan["supports"][s["index"] + 1:]:
            if t["agent"] != s["agent"] and t["engaged_s"] > s["released_s"]:
                d = float(np.linalg.norm(np.asarray(s["head_position"][:2]) - np.asarray(t["head_position"][:2])))
                pairs.append((d, s["index"], t["index"]))
    for d, i, j in sorted(pairs, reverse=True):
        p = clone(plan)
        if not _hold_until(p, p["supports"][i], p["supports"][j]["engaged_s"] + 0.5):
            continue
        p["fixture"]["head_separation_mm"] = d + 50.0
        yield Mutation("head separation", "separation_raised", p, f"supports {i + 1} and {j + 1} engaged together "
                       f"{d:.1f} mm apart, separation {d + 50:.1f} mm",
                       frozenset({"agent bodies", "head under the drill", "vacuum cup over hole"}))


def heads_held_together(plan: Plan) -> Iterator[Mutation]:
    """An agent's last support held on while a later support closer than the head separation is
    engaged."""
    sep = plan["fixture"]["head_separation_mm"]
    for s in _last_supports(plan):
        for t in plan["supports"][s["index"] + 1:]:
            d = float(np.linalg.norm(np.asarray(s["head_position"][:2]) - np.asarray(t["head_position"][:2])))
            if t["agent"] == s["agent"] or d >= sep:
                continue
            p = clone(plan)
            p["supports"][s["index"]]["released_s"] = t["released_s"]
            yield Mutation("head separation", "heads_held_together", p, f"supports {s['index'] + 1} and {t['index'] + 1} "
                           f"engaged together {d:.1f} mm apart (separation {sep:g} mm)",
                           frozenset({"agent bodies", "vacuum cup over hole", "head under the drill"}))
            return


def base_move_deleted(plan: Plan) -> Iterator[Mutation]:
    """The issue's case: a base move deleted with its step actions (the agent teleports)."""
    if not plan["base_moves"]:
        return
    p = clone(plan)
    mv = p["base_moves"].pop(0)
    fa = actions_to(p, mv["to_support"])
    fa["actions"] = [a for a in fa["actions"] if a["name"] != "sad-step"]
    yield Mutation("base continuity", "base_move_deleted", p, f"agent {mv['agent'] + 1} reaches support "
                   f"{mv['to_support'] + 1} on {mv['to_pins']} without a move",
                   frozenset({"PKM rotation", "shared pins", "agent bodies"}))


def move_from_elsewhere(plan: Plan) -> Iterator[Mutation]:
    """A base move recorded as starting from the other agent's pose (its steps unchanged)."""
    if not plan["base_moves"]:
        return
    p = clone(plan)
    mv = p["base_moves"][0]
    other = next(s for s in p["supports"] if s["agent"] != mv["agent"])
    mv["from_pins"] = copy.deepcopy(other["base_pins"])
    yield Mutation("base continuity", "move_from_elsewhere", p, f"move of agent {mv['agent'] + 1} starts from "
                   f"{mv['from_pins']}, where agent {other['agent'] + 1} stands", frozenset())


def step_70_degrees(plan: Plan) -> Iterator[Mutation]:
    """A step written as 70 deg."""
    if not plan["base_moves"]:
        return
    p = clone(plan)
    p["base_moves"][0]["steps"][0]["angle_deg"] = 70
    yield Mutation("swing-and-dock step", "step_70_degrees", p, "first step: 70 deg", frozenset())


def step_too_short(plan: Plan) -> Iterator[Mutation]:
    """A step (and its action) one second shorter than the swing-and-dock takes."""
    if not plan["base_moves"]:
        return
    p = clone(plan)
    mv = p["base_moves"][-1]
    st = mv["steps"][-1]
    act = next(a for a in actions_to(p, mv["to_support"])["actions"]
               if a["name"] == "sad-step" and abs(a["start_s"] - st["start_s"]) < 1e-9)
    st["end_s"] -= 1.0
    act["end_s"] -= 1.0
    mv["end_s"] = st["end_s"]
    yield Mutation("swing-and-dock step", "step_too_short", p, f"last step of agent {mv['agent'] + 1}: "
                   f"{st['end_s'] - st['start_s']:.3f} s for |k| = {abs(st['k'])}", frozenset())


def pivot_not_docked(plan: Plan) -> Iterator[Mutation]:
    """A step about a pin that is not one of its docked legs."""
    if not plan["base_moves"]:
        return
    p = clone(plan)
    st = p["base_moves"][0]["steps"][0]
    legs = {tuple(q) for q in st["from_pins"]} | {tuple(q) for q in st["to_pins"]}
    xy = pins_xy(p)
    c = centre(p, st["from_pins"])
    pv = min((q for q in xy if q not in legs), key=lambda q: float(np.linalg.norm(xy[q] - c)))
    st["pivot"] = list(pv)
    yield Mutation("swing-and-dock step", "pivot_not_docked", p, f"first step about {list(pv)}, not a leg",
                   frozenset({"shared pins", "agent bodies"}))


def bases_on_shared_pins(plan: Plan) -> Iterator[Mutation]:
    """The second agent placed on the first agent's pins at the start."""
    a = next(s for s in plan["supports"] if s["agent"] == 0)
    b = next(s for s in plan["supports"] if s["agent"] == 1)
    p = clone(plan)
    p["supports"][b["index"]]["base_pins"] = copy.deepcopy(a["base_pins"])
    yield Mutation("shared pins", "bases_on_shared_pins", p, f"agents 1 and 2 both on {a['base_pins']}",
                   frozenset({"agent bodies", "reach annulus", "base continuity", "PKM rotation"}))


def move_delayed_onto_shared_pins(plan: Plan) -> Iterator[Mutation]:
    """An agent's base move delayed (its steps, their actions and the move, where it has the time
    before its approach) until the other agent steps onto the pins it has not yet left."""
    moves = plan["base_moves"]
    for x in moves:
        fa = actions_to(plan, x["to_support"])
        appr = next(a for a in fa["actions"] if a["name"] == "approach")
        for y in moves:
            if y["agent"] == x["agent"] or y["steps"][0]["start_s"] < x["end_s"]:
                continue
            st0 = x["steps"][0]
            left = {tuple(q) for q in st0["from_pins"]}
            hit = [st for st in y["steps"] if left & ({tuple(q) for q in st["to_pins"]} | {tuple(q) for q in st["from_pins"]})]
            if not hit:
                continue
            c = hit[0]["start_s"]
            dt = c - st0["end_s"] + 0.5
            if x["end_s"] + dt > appr["start_s"] - 1e-6:
                continue
            p = clone(plan)
            mx = next(m for m in p["base_moves"] if m["to_support"] == x["to_support"])
            for st in mx["steps"]:
                st["start_s"] += dt
                st["end_s"] += dt
            mx["start_s"] += dt
            mx["end_s"] += dt
            for a in actions_to(p, x["to_support"])["actions"]:
                if a["name"] == "sad-step":
                    a["start_s"] += dt
                    a["end_s"] += dt
            yield Mutation("shared pins", "move_delayed_onto_shared_pins", p, f"agent {x['agent'] + 1} still on "
                           f"{sorted(left)} at {c:.3f} s when agent {y['agent'] + 1} steps onto "
                           f"{hit[0]['to_pins']}", frozenset({"agent bodies", "one base moving"}))
            return


def move_starts_while_engaged(plan: Plan) -> Iterator[Mutation]:
    """A base move recorded as starting 1 s before its agent's head is released."""
    for mv in plan["base_moves"]:
        prev = [s for s in plan["supports"] if s["agent"] == mv["agent"] and s["index"] < mv["to_support"]]
        if not prev:
            continue
        p = clone(plan)
        m = next(x for x in p["base_moves"] if x["to_support"] == mv["to_support"])
        m["start_s"] = prev[-1]["released_s"] - 1.0
        yield Mutation("base still while engaged", "move_starts_while_engaged", p, f"move of agent {mv['agent'] + 1} "
                       f"starts at {m['start_s']:.3f} s, released at {prev[-1]['released_s']:.3f} s", frozenset({"locomotion"}))  # its span no longer its steps'
        return


def steps_during_hold(plan: Plan) -> Iterator[Mutation]:
    """A move's first step (and its action) run while the head is still engaged."""
    for mv in plan["base_moves"]:
        prev = [s for s in plan["supports"] if s["agent"] == mv["agent"] and s["index"] < mv["to_support"]]
        if not prev:
            continue
        p = clone(plan)
        m = next(x for x in p["base_moves"] if x["to_support"] == mv["to_support"])
        st = m["steps"][0]
        act = next(a for a in actions_to(p, mv["to_support"])["actions"]
                   if a["name"] == "sad-step" and abs(a["start_s"] - st["start_s"]) < 1e-9)
        dt = st["start_s"] - (prev[-1]["released_s"] - 1.0)
        for x in (st, act):
            x["start_s"] -= dt
            x["end_s"] -= dt
        m["start_s"] = st["start_s"]
        yield Mutation("base still while engaged", "steps_during_hold", p, f"first step of agent {mv['agent'] + 1} at "
                       f"{st['start_s']:.3f} s, head released at {prev[-1]['released_s']:.3f} s",
                       frozenset({"locomotion", "swing-and-dock step", "agent bodies", "shared pins"}))
        return


def cup_over_own_hole(plan: Plan) -> Iterator[Mutation]:
    """A cup turned (yaw) so that one of its own holes lies under it."""
    H = hole_xy(plan)
    side = plan["fixture"]["head_side_mm"]
    for i, s in enumerate(plan["supports"]):
        head = np.asarray(s["head_position"])
        for k in range(1, 360):
            yaw = s["head_yaw_rad"] + math.radians(k)
            tri = cup(head, side, yaw)
            close = [h for h in s["holes"] if point_triangle(H[h], tri) < cup_need(plan) - 0.5]
            if close:
                p = clone(plan)
                p["supports"][i]["head_yaw_rad"] = yaw
                d = point_triangle(H[close[0]], tri)
                yield Mutation("vacuum cup over hole", "cup_over_own_hole", p, f"support {i + 1}: own hole {close[0]} "
                               f"{d:.1f} mm from the cup (needs {cup_need(plan):g} mm)", frozenset({"agent bodies"}))
                return


def cup_over_other_hole(plan: Plan) -> Iterator[Mutation]:
    """A support held on over the next support's holes, its cup turned over one of them."""
    H = hole_xy(plan)
    side = plan["fixture"]["head_side_mm"]
    for i, s in enumerate(plan["supports"][:-1]):
        later = [h for h in plan["holes"] if h["id"] not in s["holes"] and h["drill_start_s"] > s["released_s"]]
        head = np.asarray(s["head_position"])
        for h in later[:3]:
            for k in range(0, 360, 2):
                yaw = s["head_yaw_rad"] + math.radians(k)
                tri = cup(head, side, yaw)
                if point_triangle(H[h["id"]], tri) < cup_need(plan) - 0.5 and \
                        all(point_triangle(H[o], tri) >= cup_need(plan) + 0.5 for o in s["holes"]):
                    p = clone(plan)
                    t = p["supports"][i]
                    t["head_yaw_rad"] = yaw
                    if not _hold_until(p, t, h["drill_end_s"] + 0.1):
                        continue
                    yield Mutation("vacuum cup over hole", "cup_over_other_hole", p, f"support {i + 1}: hole {h['id']} "
                                   f"under its cup, drilled while it is held", frozenset(
                                       {"agent bodies", "head separation", "head under the drill", "locomotion",
                                        "base still while engaged", "swing-and-dock step", "shared pins"}))
                    return


def bodies_meet(plan: Plan) -> Iterator[Mutation]:
    """Of two supports held one after the other because their agents' bodies would meet (the
    planner's conflicts), the later one's approach moved to start 0.1 s before the earlier head has
    parked: the two PKMs stand at their supports together."""
    from conftest import WORKCELL

    from coordplan.fixture.bodies import hold_pose, meets
    from coordplan.problem import load_workcell

    wc = load_workcell(WORKCELL)
    xy = pins_xy(plan)
    poses = [hold_pose(wc.fixture, wc.bench, np.array([xy[tuple(q)] for q in s["base_pins"]]),
                       np.asarray(s["head_position"]), s["head_yaw_rad"]) for s in plan["supports"]]
    for s in plan["supports"]:
        for t in plan["supports"][s["index"] + 1:]:
            if t["agent"] == s["agent"] or not meets(poses[s["index"]], poses[t["index"]], -1.0):
                continue
            park = next((fa["actions"][1] for fa in plan["fixture_actions"] if fa.get("from_support") == s["index"]), None)
            park_end = park["end_s"] if park is not None else s["released_s"] + plan["fixture"]["release_s"] + plan["fixture"]["to_park_s"]
            fa = actions_to(plan, t["index"])
            j = next(k for k, a in enumerate(fa["actions"]) if a["name"] == "approach")
            before = fa["actions"][j - 1]["end_s"] if j > 0 else 0.0
            start = park_end - 0.1
            if start < before or start >= fa["actions"][j]["start_s"]:
                continue
            p = clone(plan)
            a = actions_to(p, t["index"])["actions"][j]
            a["start_s"], a["end_s"] = start, start + plan["fixture"]["to_approach_s"]
            yield Mutation("agent bodies", "bodies_meet", p, f"supports {s['index'] + 1} and {t['index'] + 1}: bodies "
                           f"intersect, both standing at {start:.3f}-{park_end:.3f} s", frozenset())
            return


def hole_dropped(plan: Plan) -> Iterator[Mutation]:
    """A hole taken off its support's list: no support holds it."""
    p = clone(plan)
    s = max(p["supports"], key=lambda s: len(s["holes"]))
    hid = s["holes"].pop()
    yield Mutation("stroke support", "hole_dropped", p, f"hole {hid} listed by no support", frozenset())


def released_early(plan: Plan) -> Iterator[Mutation]:
    """A support released 0.5 s into its first stroke."""
    p = clone(plan)
    s = p["supports"][1]
    first = next(h for h in p["holes"] if h["id"] == s["holes"][0])
    s["released_s"] = first["drill_start_s"] + 0.5
    yield Mutation("stroke support", "released_early", p, f"support 2 released at {s['released_s']:.3f} s, its hole "
                   f"{first['id']} drilled until {first['drill_end_s']:.3f} s", frozenset({"locomotion"}))


def head_under_drill(plan: Plan) -> Iterator[Mutation]:
    """An agent's last support held on to the end of the job while a later hole closer than safe_d
    to its head is drilled."""
    lo = plan["process"]["safe_d_mm"]
    H = hole_xy(plan)
    for s in _last_supports(plan):
        near = [h for h in plan["holes"] if h["drill_start_s"] > s["released_s"]
                and np.linalg.norm(H[h["id"]] - np.asarray(s["head_position"][:2])) < lo]
        if not near:
            continue
        p = clone(plan)
        t = p["supports"][s["index"]]
        t["released_s"] = p["makespan_s"]
        d = float(np.linalg.norm(H[near[0]["id"]] - np.asarray(t["head_position"][:2])))
        yield Mutation("head under the drill", "head_under_drill", p, f"support {t['index'] + 1} held to the end, "
                       f"hole {near[0]['id']} drilled {d:.1f} mm from it", frozenset({"vacuum cup over hole",
                                                                                   "head separation", "agent bodies"}))
        return


def engage_too_short(plan: Plan) -> Iterator[Mutation]:
    """An engage action 0.3 s shorter than the head takes (its start moved later)."""
    p = clone(plan)
    fa = p["fixture_actions"][-1]
    fa["actions"][-1]["start_s"] += 0.3
    yield Mutation("locomotion", "engage_too_short", p, f"engage of the move to support {fa['to_support'] + 1}: "
                   f"{fa['actions'][-1]['end_s'] - fa['actions'][-1]['start_s']:.3f} s", frozenset())


def park_before_release(plan: Plan) -> Iterator[Mutation]:
    """A move's release and park swapped (the PKM parks with the head still on the sheet)."""
    for k, fa in enumerate(plan["fixture_actions"]):
        if fa.get("from_support") is not None:
            p = clone(plan)
            acts = p["fixture_actions"][k]["actions"]
            acts[0]["name"], acts[1]["name"] = "park", "release"
            yield Mutation("locomotion", "park_before_release", p, f"move to support {fa['to_support'] + 1}: park first",
                           frozenset())
            return


def engaged_s_mismatch(plan: Plan) -> Iterator[Mutation]:
    """A support's engaged_s written 0.5 s before its engage action ends."""
    p = clone(plan)
    s = p["supports"][-1]
    s["engaged_s"] -= 0.5
    yield Mutation("locomotion", "engaged_s_mismatch", p, f"support {s['index'] + 1}: engaged_s 0.5 s before its engage "
                   "ends", frozenset())


#: Every generator, by the rule it breaks.

def agent_past_count(plan: Plan) -> Iterator[Mutation]:
    """The second agent relabelled past fixture.agents everywhere it appears."""
    p = clone(plan)
    n = int(p["fixture"]["agents"])
    if not any(s["agent"] == 1 for s in p["supports"]):
        return
    for key in ("supports", "base_moves", "fixture_actions"):
        for r in p[key]:
            if r["agent"] == 1:
                r["agent"] = n + 3
    yield Mutation("agent count", "agent_past_count", p, f"agent {n + 4} on a fixture of {n}", frozenset())


def two_bases_stepping(plan: Plan) -> Iterator[Mutation]:
    """One agent's base step written to start halfway through the other agent's step before it
    (only the step's times: its action keeps the planned times)."""
    p = clone(plan)
    steps = sorted(((st, mv) for mv in p["base_moves"] for st in mv["steps"]), key=lambda x: x[0]["start_s"])
    pair = next(((x, y) for x, y in zip(steps, steps[1:]) if x[1]["agent"] != y[1]["agent"]), None)
    if pair is None:
        return
    (sa, _ma), (sb, mb) = pair
    dur = sb["end_s"] - sb["start_s"]
    sb["start_s"] = (sa["start_s"] + sa["end_s"]) / 2
    sb["end_s"] = sb["start_s"] + dur
    yield Mutation("one base moving", "two_bases_stepping", p,
                   f"steps {sa['start_s']:.3f}-{sa['end_s']:.3f} s and {sb['start_s']:.3f}-{sb['end_s']:.3f} s overlap",
                   frozenset({"locomotion", "base still while engaged", "agent bodies", "shared pins", "swing-and-dock step"}))

GENERATORS: list[Callable[[Plan], Iterator[Mutation]]] = [
    head_out_of_reach, reach_narrowed, base_moved_far, head_into_sheet, head_through_sheet, head_metre_below,
    head_range_narrowed, outline_trimmed, head_off_sheet, pkm_wound_past_range, pkm_theta_far_out,
    pkm_rotation_too_short, separation_raised, heads_held_together, base_move_deleted, move_from_elsewhere,
    step_70_degrees, step_too_short, pivot_not_docked, bases_on_shared_pins, move_delayed_onto_shared_pins,
    move_starts_while_engaged, steps_during_hold, cup_over_own_hole, cup_over_other_hole, bodies_meet,
    hole_dropped, released_early, head_under_drill, engage_too_short, park_before_release, engaged_s_mismatch,
    agent_past_count, two_bases_stepping,
]
