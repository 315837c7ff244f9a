"""Fixture rules of the bases' walk: each swing-and-dock step between bases on the lattice, the pins
it sweeps and docks on, the replay of every agent's base and head over time, the PKM's rotation."""

from __future__ import annotations

import math

import numpy as np

from coordplan.planfile.model import BaseMove, BaseStep, PlanFile, Support
from coordplan.validator.common import ANGLE_SLACK_RAD, TIME_SLACK_S
from coordplan.validator.fixture_common import (
    Pin,
    actions_by_support,
    as_pin,
    bench_pins,
    fixture_violation,
    fmt_pins,
    pins_key,
    wrap_angle,
)
from coordplan.violation import Violation

#: Angle between two sampled poses of a swinging base [deg].
SWING_SAMPLE_DEG = 5.0


def rot2(th: float) -> np.ndarray:
    return np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])


def check_steps(plan: PlanFile) -> list[Violation]:
    """Every swing-and-dock step legal; no base moving while its head is engaged."""
    out = []
    fx = plan.fixture
    xy = bench_pins(plan)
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
                out.append(fixture_violation(a0, f"agent {ag + 1}", "base still while engaged", f"base moves ({a0:.3f}-{a1:.3f} s) "
                              f"while its head is engaged at support {idx + 1} ({e:.3f}-{r:.3f} s)"))
        prev_end = mv.start_s
        for st in mv.steps:
            s0, s1 = st.start_s, st.end_s
            k = st.k
            ang = 60.0 * k if st.angle_deg is None else st.angle_deg
            what = f"base step of agent {mv.agent + 1}"
            rule = "swing-and-dock step"
            if abs(ang / 60.0 - round(ang / 60.0)) > 1e-9 or round(ang / 60.0) != k:
                out.append(fixture_violation(s0, what, rule, f"rotates {ang:g} deg: a swing-and-dock step turns by k x 60 deg"))
                continue
            if not 1 <= abs(k) <= fx.max_steps:
                out.append(fixture_violation(s0, what, rule, f"k = {k} outside 1..{fx.max_steps}"))
                continue
            if abs((s1 - s0) - (t_fixed + t_per * abs(k))) > 1e-6:
                out.append(fixture_violation(s0, what, rule, f"lasts {s1 - s0:.4f} s, not {t_fixed + t_per * abs(k):.4f} s for "
                              f"|k| = {abs(k)}"))
            if s0 < prev_end - TIME_SLACK_S:
                out.append(fixture_violation(s0, what, rule, "starts before the previous step ends"))
            prev_end = s1
            frm = [as_pin(p) for p in st.from_pins]
            to = [as_pin(p) for p in st.to_pins]
            pv = as_pin(st.pivot)
            if pv not in frm or pv not in to:
                out.append(fixture_violation(s0, what, rule, f"pivot {list(pv)} is not a docked leg"))
                continue
            if any(p not in xy for p in frm + to):
                out.append(fixture_violation(s0, what, rule, "lands off the bench"))
                continue
            if len(set(frm)) != 3 or not _is_base(xy, frm, pitch):
                out.append(fixture_violation(s0, what, rule, f"starts from {fmt_pins(frm)}, not three mutually adjacent pins"))
                continue
            R = rot2(math.radians(60 * k))
            landed = sorted(p for p in to if p != pv)
            rotated = []
            for p in frm:
                if p == pv:
                    continue
                target = xy[pv] + R @ (xy[p] - xy[pv])
                hit = [q for q, v in xy.items() if np.linalg.norm(v - target) < 1e-3 * pitch]
                rotated.append(hit[0] if hit else None)
            if None in rotated or sorted(rotated) != landed:  # type: ignore[type-var]
                out.append(fixture_violation(s0, what, rule, f"from {frm} about {list(pv)} by {60 * k} deg does not land on {to}"))
                continue
            # Every 60 deg pose it passes must stand on the bench's pins (it docks nowhere else).
            for i in range(1, abs(k)):
                Ri = rot2(math.radians(60 * i * (1 if k > 0 else -1)))
                for p in frm:
                    if p != pv and not any(np.linalg.norm(v - (xy[pv] + Ri @ (xy[p] - xy[pv]))) < 1e-3 * pitch
                                           for v in xy.values()):
                        out.append(fixture_violation(s0, what, rule, f"passes off the bench at {60 * i} deg"))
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
    xy = bench_pins(plan)
    pitch = plan.bench.pitch_mm
    frm = [as_pin(p) for p in st.from_pins]
    pv = as_pin(st.pivot)
    out = set(frm) | {as_pin(p) for p in st.to_pins}
    if pv not in xy or any(p not in xy for p in frm):
        return out
    k = st.k
    for i in range(1, abs(k)):
        R = rot2(math.radians(60 * i * (1 if k > 0 else -1)))
        for p in frm:
            target = xy[pv] + R @ (xy[p] - xy[pv])
            out |= {q for q, v in xy.items() if np.linalg.norm(v - target) < 1e-3 * pitch}
    return out


def check_pins(plan: PlanFile) -> list[Violation]:
    """No pin under two bases at once: replay every agent's base poses over time."""
    out = []
    agents = plan.fixture.agents
    first: dict[int, list[Pin]] = {}
    for s in sorted(plan.supports, key=lambda s: s.index):
        first.setdefault(s.agent, [as_pin(p) for p in s.base_pins])
    events = []  # (time, order, agent, pins after)
    for mv in plan.base_moves:
        for st in mv.steps:
            events.append((st.start_s, 1, mv.agent, _swept_pins(plan, st)))
            events.append((st.end_s, 0, mv.agent, {as_pin(p) for p in st.to_pins}))
    events.sort(key=lambda e: (e[0], e[1]))
    occ = {a: set(first.get(a, [])) for a in range(agents)}
    for a in range(agents):
        for b in range(a + 1, agents):
            if occ[a] & occ[b]:
                out.append(fixture_violation(0.0, f"agents {a + 1} and {b + 1}", "shared pins",
                              f"start on shared pins {sorted(occ[a] & occ[b])}"))
    for tm, _o, ag, pins in events:
        occ[ag] = set(pins)
        for b in range(agents):
            if b != ag and occ[b] & occ[ag]:
                out.append(fixture_violation(tm, f"agents {ag + 1} and {b + 1}", "shared pins", f"share pins {sorted(occ[b] & occ[ag])}"))
    return out


class Replay:
    """Per agent: its supports in order, the base and heading at each, and the moves between."""

    def __init__(self) -> None:
        self.supports: dict[int, list[Support]] = {}
        self.heading: dict[int, float] = {}  # support index -> base heading [rad]
        self.moves_to: dict[int, list[BaseMove]] = {}  # support index -> base moves that bring it
        self.start_pins: dict[int, tuple[Pin, ...]] = {}


def replay_fixture(plan: PlanFile) -> tuple[Replay, list[Violation]]:
    out: list[Violation] = []
    rp = Replay()
    xy = bench_pins(plan)
    sups = sorted(plan.supports, key=lambda s: s.index)
    by_index = {s.index: s for s in sups}
    for s in sups:
        rp.supports.setdefault(s.agent, []).append(s)
    for mv in plan.base_moves:
        ag, to = mv.agent, mv.to_support
        if to is None or to not in by_index or by_index[to].agent != ag:
            out.append(fixture_violation(mv.start_s, f"base move of agent {ag + 1}", "base continuity",
                          f"goes to support {to + 1 if to is not None else to}, which is not one of agent {ag + 1}'s"))
            continue
        rp.moves_to.setdefault(to, []).append(mv)
    pitch = plan.bench.pitch_mm
    for s in sups:
        listed = [as_pin(p) for p in s.base_pins]
        if len(set(listed)) != 3 or any(p not in xy for p in listed) or not _is_base(xy, listed, pitch):
            out.append(fixture_violation(s.engaged_s, f"support {s.index + 1}", "base continuity",
                          f"base on {fmt_pins(listed)}: not three mutually adjacent pins of the bench"))
    for ag, mine in rp.supports.items():
        first = mine[0]
        pins = pins_key(first.base_pins)
        rp.start_pins[ag] = pins
        listed = [as_pin(p) for p in first.base_pins]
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
                    out.append(fixture_violation(mv.start_s, f"base move of agent {ag + 1}", "base continuity",
                                  f"moves the base to support {s.index + 1}, the agent's first (it starts there)"))
                continue
            for mv in sorted(here, key=lambda m: m.start_s):
                if pins_key(mv.from_pins) != pins:
                    out.append(fixture_violation(mv.start_s, f"base move of agent {ag + 1}", "base continuity",
                                  f"starts from {fmt_pins(mv.from_pins)}, but the base stands on {fmt_pins(pins)}"))
                cur = pins_key(mv.from_pins)
                for st in mv.steps:
                    if pins_key(st.from_pins) != cur:
                        out.append(fixture_violation(st.start_s, f"base step of agent {ag + 1}", "base continuity",
                                      f"starts from {fmt_pins(st.from_pins)}, but the base stands on {fmt_pins(cur)}"))
                    cur = pins_key(st.to_pins)
                    heading += math.radians(60.0 * st.k)
                if pins_key(mv.to_pins) != cur:
                    out.append(fixture_violation(mv.end_s, f"base move of agent {ag + 1}", "base continuity",
                                  f"says it ends on {fmt_pins(mv.to_pins)}, but its steps end on {fmt_pins(cur)}"))
                pins = cur
            if pins_key(s.base_pins) != pins:
                out.append(fixture_violation(s.engaged_s, f"support {s.index + 1}", "base continuity",
                              f"base on {fmt_pins(s.base_pins)}, but agent {ag + 1}'s last move left it on {fmt_pins(pins)}"))
                pins = pins_key(s.base_pins)
            rp.heading[s.index] = heading
    return rp, out


def check_pkm(plan: PlanFile, rp: Replay) -> list[Violation]:
    out = []
    fx = plan.fixture
    xy = bench_pins(plan)
    lo, hi = fx.pkm_range_rad
    t_fix, t_rad = fx.pkm_rotation_fixed_s, fx.pkm_rotation_per_rad_s
    acts = actions_by_support(plan)
    rule = "PKM rotation"
    for mine in rp.supports.values():
        for k, s in enumerate(mine):
            what = f"support {s.index + 1}"
            t = s.engaged_s
            th = s.pkm_theta_rad
            rel = s.pkm_rotation_rad
            pins = [as_pin(p) for p in s.base_pins]
            if all(p in xy for p in pins):
                c = np.mean([xy[p] for p in pins], axis=0)
                v = np.asarray(s.head_position[:2]) - c
                want = math.atan2(float(v[1]), float(v[0]))
                if not -math.pi - ANGLE_SLACK_RAD <= th <= math.pi + ANGLE_SLACK_RAD or abs(wrap_angle(th - want)) > 1e-6:
                    out.append(fixture_violation(t, what, rule, f"pkm_theta_rad = {th:.6f} rad, but the head lies in direction "
                                  f"{want:.6f} rad from the base's centre"))
            if not lo - ANGLE_SLACK_RAD <= rel <= hi + ANGLE_SLACK_RAD:
                out.append(fixture_violation(t, what, rule, f"the PKM is turned {math.degrees(rel):.1f} deg on its base, outside its "
                              f"range {math.degrees(lo):g}..{math.degrees(hi):g} deg"))
            heading = rp.heading.get(s.index)
            if heading is not None and abs(wrap_angle(heading + rel - th)) > 1e-6:
                out.append(fixture_violation(t, what, rule, f"the PKM turned {math.degrees(rel):.3f} deg on a base heading "
                              f"{math.degrees(wrap_angle(heading)):.3f} deg points at {math.degrees(wrap_angle(heading + rel)):.3f} deg, "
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
                    out.append(fixture_violation(steps[0].start_s, what, rule,
                                  f"the PKM turns {math.degrees(turn):.1f} deg on its base during the base steps: "
                                  f"{t_rad * turn:.3f} s at {t_rad:g} s/rad, longer than the steps' {t_steps:.3f} s"
                                  + (f" and its rotation's {t_rot:.3f} s" if rot else "")))
            elif turn > 1e-9 or rot:
                need = t_fix + t_rad * turn if turn > 1e-9 else 0.0
                got = sum(a.end_s - a.start_s for a in rot)
                if abs(got - need) > 1e-6:
                    out.append(fixture_violation(prev.released_s, what, rule,
                                  f"the PKM turns {math.degrees(turn):.1f} deg on its base from support "
                                  f"{prev.index + 1} (base still): {need:.3f} s, but its PKM rotation lasts {got:.3f} s"))
    return out
