"""The validator's fixture rules: each broken in a real plan (a generated plan dict, edited) and
refused with a message naming it; the planner's own plans pass every rule.

The plans are generated once per session (tests/fixture_mutations.py). Each rule's test runs the
whole validator (``validate_plan``) on the edited plan, so it also shows that validate_plan calls
the fixture pass; the larger mutation suite (tests/test_fixture_mutations.py) runs the fixture pass
alone. (The whole validator takes ~10 s on the curved M3 sheet, 0.3-0.5 s on the flat ones: the
rule tests use flat-sheet plans.)
"""

from __future__ import annotations

import math

import fixture_mutations as fm
import pytest

from coordplan.validator import RULES, check_fixture, validate_plan

#: Rules that cannot break alone in a real plan, with the rules that necessarily break with them:
#: two bases on shared pins overlap (agent bodies); a head closer than safe_d to a hole being drilled
#: stands within 130 mm of the head supporting that hole, so the two PKMs (80 mm capsules ending
#: 140 mm under the heads) meet, and the heads are closer than the head separation.
#: A move delayed onto the other's pins also steps while the other's base steps; a base move
#: shifted to start while its head is engaged no longer spans its own steps (locomotion); a step
#: moved into another agent's step no longer matches its move's actions or follows the step before.
COUPLED = {
    "shared pins": {"agent bodies", "one base moving"},
    "base still while engaged": {"locomotion"},
    "one base moving": {"locomotion", "swing-and-dock step", "base still while engaged", "agent bodies", "shared pins"},
    "head under the drill": {"agent bodies", "head separation", "vacuum cup over hole"},
}
#: Rules whose break also brings the drill bit onto a head, which the collision pass (the robot's
#: side of the validator) refuses too: a cup over a hole, or a head under a hole being drilled.
BIT_ON_HEAD = {"vacuum cup over hole", "head under the drill"}

#: (rule, generator, plans tried in order): the first candidate that breaks exactly that rule
#: (or, for COUPLED rules, that rule and only the rules coupled to it) is the test's plan.
CASES = [
    ("reach annulus", fm.head_out_of_reach, [("paper_sparse", "fast"), ("paper_close_even", "fast")]),
    ("head contact", fm.head_into_sheet, [("mrroc_50x100", "fast")]),
    ("head height range", fm.head_range_narrowed, [("paper_sparse", "fast")]),
    ("edge margin", fm.outline_trimmed, [("mrroc_50x100", "fast")]),
    ("PKM rotation", fm.pkm_wound_past_range, [("paper_sparse", "fast")]),
    ("head separation", fm.separation_raised, [("mrroc_50x100", "fast"), ("paper_sparse", "paper")]),
    ("base continuity", fm.move_from_elsewhere, [("paper_sparse", "fast")]),
    ("swing-and-dock step", fm.step_too_short, [("paper_sparse", "fast")]),
    ("shared pins", fm.move_delayed_onto_shared_pins, [("paper_sparse", "paper")]),
    ("base still while engaged", fm.move_starts_while_engaged, [("mrroc_50x100", "fast")]),
    ("vacuum cup over hole", fm.cup_over_own_hole, [("mrroc_50x100", "fast")]),
    ("agent bodies", fm.bodies_meet, [("mrroc_50x100", "fast"), ("paper_close_even", "fast")]),
    ("stroke support", fm.hole_dropped, [("paper_sparse", "fast")]),
    ("head under the drill", fm.head_under_drill, [("paper_close_even", "fast")]),
    ("locomotion", fm.engage_too_short, [("paper_sparse", "fast")]),
    ("agent count", fm.agent_past_count, [("paper_sparse", "fast")]),
    ("one base moving", fm.two_bases_stepping, [("paper_sparse", "fast"), ("mrroc_50x100", "fast")]),
]


def _rules(violations) -> set[str]:
    return {v.rule for v in violations if v.rule}


def test_every_rule_has_a_case() -> None:
    assert sorted(r for r, _, _ in CASES) == sorted(RULES)


@pytest.mark.parametrize("rule, gen, plans", CASES, ids=[c[0].replace(" ", "-") for c in CASES])
def test_rule_broken_alone_is_refused_naming_it(rule: str, gen, plans) -> None:  # noqa: ANN001
    allowed = {rule} | COUPLED.get(rule, set())
    chosen = None
    for name, mode in plans:
        for m in gen(fm.base_plan(name, mode)):
            if _rules(check_fixture(m.plan)) <= allowed:
                chosen = m
                break
        if chosen is not None:
            break
    assert chosen is not None, f"no plan of {plans} gives a break of {rule} alone"
    violations = validate_plan(chosen.plan)
    fired = _rules(violations)
    assert rule in fired and fired <= allowed, (chosen.witness, [str(v) for v in violations])
    msgs = [str(v) for v in violations if v.rule == rule]
    # One line each, the rule named at its end.
    assert msgs and all("\n" not in m and m.endswith(f" [rule: {rule}]") for m in msgs), msgs
    # Nothing else in the plan is wrong: every other violation is a fixture rule coupled to it (or
    # the bit reaching the head it puts under a hole).
    def coupled(v) -> bool:  # noqa: ANN001
        return v.rule in allowed or (rule in BIT_ON_HEAD and v.what == "robot body bit" and "agent-head" in v.reason)
    assert all(coupled(v) for v in violations), [str(v) for v in violations]


def test_generated_plans_pass_every_fixture_rule() -> None:
    """Every base plan the planner makes passes the fixture pass (make_plan refuses otherwise; a
    plan it cannot make fails tests/test_fixture_mutations.py::test_base_plans_are_made)."""
    from test_fixture_mutations import _plans

    made = _plans()[0]
    assert len(made) >= 4
    for key, plan in made.items():
        assert check_fixture(plan) == [], key


def test_issue_hand_edits_are_refused() -> None:
    """The five hand edits of issue 13, each once reported valid."""
    base = fm.base_plan("mrroc_50x100", "fast")
    cases = {
        "reach annulus": next(fm.base_moved_far(base)),        # a base 1.7 m from its head
        "head height range": next(fm.head_metre_below(base)),  # a head 1 m below the sheet
        "head contact": next(fm.head_through_sheet(base)),     # a head 60 mm above the sheet's top
        "PKM rotation": next(fm.pkm_theta_far_out(base)),      # a PKM rotated far out of any range
        "base continuity": next(fm.base_move_deleted(base)),   # a deleted base move
    }
    for rule, m in cases.items():
        fired = _rules(validate_plan(m.plan))
        assert rule in fired, (rule, m.witness, fired)


def test_base_far_from_its_head_message() -> None:
    m = next(fm.base_moved_far(fm.base_plan("mrroc_50x100", "fast")))
    d = float(m.witness.split("base ")[1].split(" mm")[0])
    assert d > 1500.0
    msg = next(str(v) for v in check_fixture(m.plan) if v.rule == "reach annulus")
    assert msg.startswith("t = ") and "support 1: head " in msg and msg.endswith(" [rule: reach annulus]")
    assert "outside the PKM's reach 345-452 mm" in msg


def test_head_contact_tolerance_is_the_position_tolerance() -> None:
    """A head 0.09 mm off the underside passes, 0.11 mm is refused (position tolerance 0.1 mm)."""
    base = fm.base_plan("paper_sparse", "fast")
    tol = base["process"]["position_tolerance_mm"]
    assert tol == pytest.approx(0.1)
    for off, bad in ((0.9 * tol, False), (1.1 * tol, True), (-1.1 * tol, True)):
        p = fm.clone(base)
        p["supports"][2]["head_position"][2] += off
        assert ("head contact" in _rules(check_fixture(p))) == bad, off


def test_head_follows_a_curved_sheet() -> None:
    """M3 is a curved part: each head sits at the underside where it stands (not at its holes' mean)."""
    plan = fm.base_plan("mrroc_m3", "fast")
    assert plan["sheet"]["surface"]["degree"] >= 1
    for s in plan["supports"]:
        h = s["head_position"]
        assert h[2] == pytest.approx(fm.underside(plan, h[0], h[1]), abs=1e-6)


def test_pkm_rotation_is_measured_from_the_base_heading() -> None:
    """The validator's replay: heading at an agent's first support = direction to its first pin,
    + 60 k deg per step; heading + pkm_rotation = pkm_theta (mod 360 deg), |pkm_rotation| <= 180 deg."""
    plan = fm.base_plan("paper_sparse", "fast")
    xy = fm.pins_xy(plan)
    heading: dict[int, float] = {}
    for s in plan["supports"]:
        ag = s["agent"]
        if ag not in heading:
            c = fm.centre(plan, s["base_pins"])
            v = xy[tuple(s["base_pins"][0])] - c
            heading[ag] = math.atan2(v[1], v[0])
        for mv in plan["base_moves"]:
            if mv["to_support"] == s["index"]:
                heading[ag] += sum(math.radians(60 * st["k"]) for st in mv["steps"])
        err = (heading[ag] + s["pkm_rotation_rad"] - s["pkm_theta_rad"] + math.pi) % (2 * math.pi) - math.pi
        assert abs(err) < 1e-6
        assert abs(s["pkm_rotation_rad"]) <= math.pi + 1e-9
