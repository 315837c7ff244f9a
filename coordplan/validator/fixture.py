"""The fixture's rules, all of them: reach, head contact and height, edge margin, PKM rotation, head
separation, base continuity and steps, pins, vacuum cups, agents' bodies, stroke support,
locomotion. Each violation names its rule (fixture_common.RULES)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from coordplan.planfile.model import PlanFile
from coordplan.validator.common import MissingField, as_plan_file, missing_field
from coordplan.validator.fixture_motion import check_agents, check_bodies, check_locomotion
from coordplan.validator.fixture_steps import check_pins, check_pkm, check_steps, replay_fixture
from coordplan.validator.fixture_support import check_cups, check_geometry, check_separation, check_supports
from coordplan.violation import Violation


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
    out += check_geometry(plan)
    out += check_separation(plan)
    out += check_cups(plan)
    out += check_supports(plan)
    out += check_steps(plan)
    out += check_pins(plan)
    replay, problems = replay_fixture(plan)
    out += problems
    out += check_pkm(plan, replay)
    out += check_locomotion(plan)
    out += check_agents(plan)
    out += check_bodies(plan, replay)
    return out
