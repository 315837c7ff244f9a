"""Fixture rules over time: each support's locomotion actions in order and of the right durations,
the agents' count, and the agents' bodies never meeting."""

from __future__ import annotations

import math
from collections.abc import Sequence

import coal
import numpy as np

from coordplan.planfile.model import FixtureActions, PlanFile
from coordplan.validator.common import TIME_SLACK_S, require
from coordplan.validator.fixture_common import as_pin, bench_pins, fixture_violation, fmt_pins
from coordplan.validator.fixture_steps import SWING_SAMPLE_DEG, Replay, rot2
from coordplan.validator.geometry import cup_corners, prism
from coordplan.violation import Violation

_ACTION_ORDER = ("release", "park", "sad-step", "pkm-rotation", "approach", "engage")


def check_locomotion(plan: PlanFile) -> list[Violation]:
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
            out.append(fixture_violation(None, what, rule, f"support {to} is not one of agent {ag + 1}'s"))
            continue
        acts = fa.actions
        names = [a.name for a in acts]
        order = [_ACTION_ORDER.index(n) if n in _ACTION_ORDER else -1 for n in names]
        head = ["release", "park"] if frm is not None else []
        mid = [n for n in names if n in ("sad-step", "pkm-rotation")]
        ok_names = (-1 not in order and order == sorted(order) and names[:len(head)] == head
                    and names[len(head):] == mid + ["approach", "engage"])
        if not ok_names:
            out.append(fixture_violation(acts[0].start_s if acts else None, what, rule,
                          f"actions {names}, not {'release, park, ' if frm is not None else ''}[base steps or a PKM "
                          "rotation,] approach, engage"))
            continue
        prev_end = -math.inf
        for a in acts:
            a0, a1 = a.start_s, a.end_s
            if a.name in dur and abs((a1 - a0) - dur[a.name]) > 1e-6:
                out.append(fixture_violation(a0, what, rule, f"{a.name} lasts {a1 - a0:.4f} s, not {dur[a.name]:.4f} s"))
            if a0 < prev_end - TIME_SLACK_S:
                out.append(fixture_violation(a0, what, rule, f"{a.name} starts at {a0:.3f} s, before the previous action ends "
                              f"({prev_end:.3f} s)"))
            prev_end = max(prev_end, a1)
        eng = acts[-1].end_s
        if abs(eng - sups[to].engaged_s) > TIME_SLACK_S:
            out.append(fixture_violation(eng, what, rule, f"engage ends at {eng:.3f} s, but support {to + 1} says engaged_s = "
                          f"{sups[to].engaged_s:.3f} s"))
        if frm is not None:
            if frm not in sups or sups[frm].agent != ag:
                out.append(fixture_violation(None, what, rule, f"leaves support {frm}, not one of agent {ag + 1}'s"))
            elif abs(acts[0].start_s - sups[frm].released_s) > TIME_SLACK_S:
                out.append(fixture_violation(acts[0].start_s, what, rule, f"release starts at {acts[0].start_s:.3f} s, "
                              f"but support {frm + 1} says released_s = {sups[frm].released_s:.3f} s"))
        steps = sorted((a.start_s, a.end_s) for a in acts if a.name == "sad-step")
        planned = sorted(moves_steps.get(to, []))
        if len(steps) != len(planned) or any(abs(a[0] - b[0]) > TIME_SLACK_S or abs(a[1] - b[1]) > TIME_SLACK_S
                                             for a, b in zip(steps, planned)):
            out.append(fixture_violation(steps[0][0] if steps else None, what, rule,
                          f"its {len(steps)} base-step actions are not the {len(planned)} steps of its base move "
                          "(count or times differ)"))
    for idx, s in sups.items():
        if seen.get(idx, 0) != 1:
            out.append(fixture_violation(s.engaged_s, f"support {idx + 1}", rule,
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
            out.append(fixture_violation(fa.actions[0].start_s if fa.actions else None,
                          f"agent {ag + 1}'s move to support {to + 1}", rule,
                          f"leaves support {frm + 1 if frm is not None else frm}, but the agent holds support "
                          f"{want + 1 if want is not None else 'none'} then (its previous one)"))
        if frm is not None:
            left[frm] = left.get(frm, 0) + 1
    for ag, mine in by_agent.items():
        for idx in mine[:-1]:
            if left.get(idx, 0) != 1:
                out.append(fixture_violation(sups[idx].released_s, f"support {idx + 1}", rule,
                              f"agent {ag + 1} moves on to support {mine[mine.index(idx) + 1] + 1} but {left.get(idx, 0)} "
                              "releases of this support are recorded, not one"))
    for mv in plan.base_moves:
        a0, a1 = mv.steps[0].start_s, mv.steps[-1].end_s
        if abs(mv.start_s - a0) > TIME_SLACK_S or abs(mv.end_s - a1) > TIME_SLACK_S:
            out.append(fixture_violation(mv.start_s, f"agent {mv.agent + 1}'s base move", rule,
                          f"spans {mv.start_s:.3f}-{mv.end_s:.3f} s, its steps {a0:.3f}-{a1:.3f} s"))
    return out


def check_agents(plan: PlanFile) -> list[Violation]:
    """Agent indices within fixture.agents; two agents' base steps never at the same time."""
    out = []
    n = plan.fixture.agents
    for s in plan.supports:
        if not 0 <= s.agent < n:
            out.append(fixture_violation(s.engaged_s, f"support {s.index + 1}", "agent count",
                          f"held by agent {s.agent + 1}, but the fixture has {n}"))
    for key, agents in (("fixture_actions", [fa.agent for fa in plan.fixture_actions or []]),
                        ("base_moves", [mv.agent for mv in plan.base_moves])):
        for ag in agents:
            if not 0 <= ag < n:
                out.append(fixture_violation(None, f"{key} of agent {ag + 1}", "agent count", f"the fixture has {n} agents"))
    steps = sorted((st.start_s, st.end_s, mv.agent) for mv in plan.base_moves for st in mv.steps)
    for i, (a0, a1, ag) in enumerate(steps):
        for b0, b1, bg in steps[i + 1:]:
            if b0 >= a1 - TIME_SLACK_S:
                break
            if bg != ag:
                out.append(fixture_violation(b0, f"agents {ag + 1} and {bg + 1}", "one base moving",
                              f"step at {a0:.3f}-{a1:.3f} s and step at {b0:.3f}-{b1:.3f} s overlap"))
    return out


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
            cup = cup_corners(head, fx.head_side_mm, yaw)
            self.items.append(("head", prism(cup, hz - hh, hz, "an agent's head"), I))


def _timeline(plan: PlanFile, rp: Replay, ag: int) -> list[tuple[float, float, str, list[_Solids]]]:
    """(from, to, what, poses) covering all time for agent ``ag``: holds, base alone, swings."""
    xy = bench_pins(plan)
    fx = plan.fixture
    after = fx.release_s + fx.to_park_s
    acts: dict[int, dict[str, FixtureActions]] = {}
    for fa in plan.fixture_actions or []:
        acts.setdefault(fa.to_support, {}).update({"to": fa})
        if fa.from_support is not None:
            acts.setdefault(fa.from_support, {}).update({"from": fa})

    def base_at(pins: Sequence[Sequence[int]]) -> np.ndarray | None:
        pts = [as_pin(p) for p in pins]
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
                    out.append((t, s0, f"agent {ag + 1}'s base on {fmt_pins(st.from_pins)}", [_Solids(plan, b)]))
                if b is not None and as_pin(st.pivot) in xy:
                    pv = xy[as_pin(st.pivot)]
                    n = max(1, int(math.ceil(abs(60.0 * st.k) / SWING_SAMPLE_DEG)))
                    poses = [_Solids(plan, pv + (b - pv) @ rot2(math.radians(60.0 * st.k * i / n)).T)
                             for i in range(n + 1)]
                    out.append((s0, s1, f"agent {ag + 1}'s base swinging about {st.pivot} by "
                                f"{60 * st.k} deg", poses))
                t = max(t, s1)
        b = base_at(s.base_pins)
        if b is None:
            continue
        if w0 > t:
            out.append((t, w0, f"agent {ag + 1}'s base on {fmt_pins(s.base_pins)}", [_Solids(plan, b)]))
        out.append((w0, w1, f"agent {ag + 1} at support {s.index + 1}",
                    [_Solids(plan, b, np.asarray(s.head_position), s.head_yaw_rad)]))
        t = max(t, w1)
        if k == len(mine) - 1:
            out.append((t, math.inf, f"agent {ag + 1}'s base on {fmt_pins(s.base_pins)}", [_Solids(plan, b)]))
    return out


def check_bodies(plan: PlanFile, rp: Replay) -> list[Violation]:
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
                        out.append(fixture_violation(t0 if math.isfinite(t0) else None, f"agents {a + 1} and {b + 1}", "agent bodies",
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
