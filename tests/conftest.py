"""Shared fixtures: the reference problems in problems/ and a --slow switch."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
WORKCELL = PROBLEMS / "workcell_default.toml"
JOBS = sorted(p for p in PROBLEMS.glob("*.toml") if p.name != "workcell_default.toml")
SMALL_JOBS = [p for p in JOBS if not p.name.startswith("scale_")]


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--slow", action="store_true", default=False,
                     help="also run tests marked slow, and the property tests' slow profile")


def pytest_configure(config: pytest.Config) -> None:
    from hypothesis import HealthCheck, settings

    common = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}
    #: CI: a handful of random jobs, the same every run; --slow: a thousand per run, drawn from
    #: --hypothesis-seed (docs/reliability.md records the runs and their seeds).
    settings.register_profile("ci", max_examples=8, derandomize=True, **common)
    settings.register_profile("slow", max_examples=1000, **common)
    settings.load_profile("slow" if config.getoption("--slow") else "ci")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def workcell():
    from coordplan.problem import load_workcell

    return load_workcell(WORKCELL)
