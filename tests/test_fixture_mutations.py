"""The mutation suite: every generator of tests/fixture_mutations.py applied to every base plan
(three problems, both modes), each edited plan refused by the fixture pass with a message naming
the rule it breaks, and nothing but that rule and the rules physically coupled to it.

docs/reliability.md lists the generators and the count (``test_suite_size_and_coverage`` keeps
the count at least :data:`MIN_MUTATIONS`).
"""

from __future__ import annotations

import functools

import fixture_mutations as fm
import pytest

from coordplan.validator import RULES, check_fixture

#: The issue asks for at least 40 single-rule breaks.
MIN_MUTATIONS = 40


@functools.lru_cache(maxsize=1)
def _plans() -> tuple[dict, dict]:
    """The base plans that could be made, and the one-line refusal of any that could not (a
    planner failure elsewhere fails ``test_base_plans_are_made``, not the whole suite)."""
    from coordplan.errors import CoordplanError

    made, failed = {}, {}
    for name, mode, _ in fm.BASE_PLANS:
        try:
            made[(name, mode)] = fm.base_plan(name, mode)
        except CoordplanError as exc:
            failed[(name, mode)] = exc.one_line()
    return made, failed


@functools.lru_cache(maxsize=1)
def suite() -> tuple[tuple[tuple[str, str], fm.Mutation], ...]:
    """(base plan, mutation): each generator's first site in each base plan (none where it does not
    apply: e.g. a plan with no PKM-only rotation)."""
    out = []
    for key, plan in _plans()[0].items():
        for gen in fm.GENERATORS:
            m = next(gen(plan), None)
            if m is not None:
                out.append((key, m))
    return tuple(out)


def test_base_plans_are_made() -> None:
    assert _plans()[1] == {}


def test_suite_size_and_coverage() -> None:
    ms = suite()
    assert len(ms) >= MIN_MUTATIONS
    assert {m.rule for _, m in ms} == set(RULES)  # every rule broken at least once
    assert {mode for (_, mode), _ in ms} == {"fast", "paper"}
    assert len({name for (name, _), _ in ms}) >= 3
    # Every generator applies to at least one base plan (when every base plan could be made).
    if not _plans()[1]:
        assert {m.name for _, m in ms} == {g.__name__ for g in fm.GENERATORS}


@pytest.mark.parametrize("gen", fm.GENERATORS, ids=lambda g: g.__name__)
def test_mutations_are_refused_naming_their_rule(gen) -> None:  # noqa: ANN001
    cases = [(key, m) for key, m in suite() if m.name == gen.__name__]
    if not cases and _plans()[1]:
        pytest.skip(f"applies to no base plan made; not made: {_plans()[1]}")
    assert cases
    for key, m in cases:
        violations = check_fixture(m.plan)
        fired = {v.rule for v in violations}
        assert m.rule in fired, (key, m.witness, [str(v) for v in violations])
        assert fired <= {m.rule} | m.also, (key, m.witness, sorted(fired - {m.rule} - m.also))
        named = [str(v) for v in violations if v.rule == m.rule]
        assert named and all(s.endswith(f" [rule: {m.rule}]") and "\n" not in s for s in named), named
