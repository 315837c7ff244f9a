"""The commands that plan nothing start without the planners: ``coordplan --help``, ``validate``,
``export``, ``view`` and ``report`` build the command line and read a plan without importing the
planners' solvers (coordplan/pipeline/__init__.py and coordplan/fixture/__init__.py load their names on
first use; docs/speed.md, eighth pass), and the lazy names still resolve to the real objects."""

from __future__ import annotations

import subprocess
import sys

import pytest

#: Modules only planning needs: the placement program's cvxpy, the schedules' OR-Tools, the NLP's
#: CasADi, TOPP-RA and the planners' own entry points.
PLANNING_ONLY = ("cvxpy", "ortools", "casadi", "toppra", "coordplan.pipeline.assemble", "coordplan.fixture.planner")


def _loaded_after(code: str) -> set[str]:
    probe = code + "\nimport sys\nprint(' '.join(m for m in " + repr(PLANNING_ONLY) + " if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_the_command_line_and_the_plan_readers_load_no_planner() -> None:
    loaded = _loaded_after("from coordplan.cli import build_parser\nbuild_parser()\n"
                           "import coordplan.validator, coordplan.planfile, coordplan.export.from_plan, coordplan.view, "
                           "coordplan.report")
    assert loaded == set(), f"imported by the command line or a command that reads a plan: {sorted(loaded)}"


def test_a_batch_workers_warm_up_loads_the_planner() -> None:
    """coordplan/plant's warm-up imports the planner before a worker's first job is timed (a bare
    ``import coordplan.pipeline`` now loads nothing)."""
    loaded = _loaded_after("from coordplan.plant.runner import warm_up\nwarm_up()")
    assert loaded == set(PLANNING_ONLY), f"not imported by the warm-up: {sorted(set(PLANNING_ONLY) - loaded)}"


def test_the_lazy_names_are_the_modules_own() -> None:
    import coordplan.fixture as fixture
    import coordplan.pipeline as pipeline
    from coordplan.fixture.planner import plan_fixture
    from coordplan.fixture.settings import FixtureSettings
    from coordplan.pipeline.assemble import PlanBundle, make_plan
    from coordplan.pipeline.settings import PlanSettings

    assert (pipeline.make_plan, pipeline.PlanBundle, pipeline.PlanSettings) == (make_plan, PlanBundle, PlanSettings)
    assert (fixture.plan_fixture, fixture.FixtureSettings) == (plan_fixture, FixtureSettings)
    for module in (pipeline, fixture):
        for name in module.__all__:
            getattr(module, name)  # every public name resolves (an AttributeError otherwise)
        assert set(module.__all__) <= set(dir(module))
    with pytest.raises(AttributeError, match="no_such_name"):
        pipeline.no_such_name  # noqa: B018
