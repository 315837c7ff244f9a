"""What the fixture rules share: the rules by name, a violation of one, pins and angles."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from coordplan.planfile.model import FixtureAction, PlanFile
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


def fixture_violation(time: float | None, what: str, rule: str, reason: str) -> Violation:
    assert rule in RULES, rule
    return Violation(time, what, reason, rule)


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


#: A bench pin by (row, col).
Pin = tuple[int, int]


def as_pin(p: Sequence[int]) -> Pin:
    return p[0], p[1]


def bench_pins(plan: PlanFile) -> dict[Pin, np.ndarray]:
    return {(p.row, p.col): np.asarray(p.xy) for p in plan.bench.pins}


def pins_key(pins: Sequence[Sequence[int]]) -> tuple[Pin, ...]:
    return tuple(sorted(as_pin(p) for p in pins))


def fmt_pins(pins: Sequence[Sequence[int]]) -> str:
    return str([list(p) for p in pins_key(pins)])


def actions_by_support(plan: PlanFile) -> dict[int, list[FixtureAction]]:
    out: dict[int, list[FixtureAction]] = {}
    for fa in plan.fixture_actions or []:
        out.setdefault(fa.to_support, []).extend(fa.actions)
    return out
