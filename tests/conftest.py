"""Shared fixtures: the reference problems in problems/ and a --slow switch."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
WORKCELL = PROBLEMS / "workcell_default.toml"
JOBS = sorted(p for p in PROBLEMS.glob("*.toml") if p.name != "workcell_default.toml")
SMALL_JOBS = [p for p in JOBS if not p.name.startswith("scale_")]
#: The jobs every per-job test runs in make test: the paper's patterns and the real system's.
#: The 100-hole job and the curved skins run with --slow (tests/test_surface.py plans the skins).
CI_STEMS = ("mrroc_50x100", "mrroc_m3", "paper_close_even", "paper_close_uneven", "paper_sparse")


def job_params(paths: list[Path]) -> list:
    """``paths`` as pytest parameters, those outside CI_STEMS marked slow."""
    return [p if p.stem in CI_STEMS else pytest.param(p, marks=pytest.mark.slow) for p in paths]


class Lazy(dict):
    """key -> make(key), computed the first time a test asks for it (a module fixture holding one
    of these plans only the jobs its selected tests need)."""

    def __init__(self, make) -> None:
        super().__init__()
        self._make = make

    def __missing__(self, key):
        self[key] = self._make(key)
        return self[key]


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--slow", action="store_true", default=False,
                     help="also run tests marked slow, and the property tests' slow profile")


def pytest_configure(config: pytest.Config) -> None:
    from hypothesis import HealthCheck, Phase, settings

    common: dict[str, Any] = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}
    #: CI: a handful of random jobs, the same every run; --slow: a thousand per run, drawn from
    #: --hypothesis-seed (docs/reliability.md records the runs and their seeds).
    #: No shrinking in CI: shrinking a failing job re-plans it hundreds of times (once 5 min); the
    #: failing example is printed as found.
    settings.register_profile("ci", max_examples=8, derandomize=True, database=None,
                              phases=(Phase.explicit, Phase.generate), **common)
    settings.register_profile("slow", max_examples=1000, **common)
    settings.load_profile("slow" if config.getoption("--slow") else "ci")


def ci_examples(n: int) -> Any:
    """A property test's own example count in the CI profile (its jobs plan whole: 5-6 s each);
    the slow profile's count with --slow. Use as a decorator under ``@given``."""
    from hypothesis import settings

    return settings(max_examples=n) if settings.get_current_profile_name() == "ci" else settings()


#: make test runs ``pytest -n 2 --dist loadgroup --no-loadscope-reorder`` (docs/testing.md): each
#: xdist_group runs whole on one worker, each test outside a group is a unit of its own, and the
#: units go to the workers in collection order. Every file is one group (as ``--dist loadfile``:
#: its module fixtures are built once) but the files named here, whose tests are scheduled one by
#: one: none holds a costly per-process fixture (their plans are the run's shared ones,
#: tests/plans.py, or their own).
SPLIT_FILES = frozenset({
    "test_bench.py", "test_examples.py", "test_export_plan.py", "test_ladder.py", "test_order.py", "test_plan.py",
    "test_problem.py", "test_reach_default.py", "test_reliability.py", "test_sequence.py", "test_surface.py",
})
#: Tests of a split file that share a module fixture: one group, one worker (nodeid prefix -> group).
SPLIT_GROUPS = {
    # the cylinder share's plan (cylinder_fast): planned once, read by five tests
    "tests/test_surface.py::test_cylinder_plans": "surface-cylinder",
    "tests/test_surface.py::test_validator_checks": "surface-cylinder",
    "tests/test_surface.py::test_heads_hold": "surface-cylinder",
    "tests/test_surface.py::test_support_distances": "surface-cylinder",
}
#: The long units first (the scheduler hands them out in collection order: the longest first, the
#: short ones fill the end). A whole file's weight [s] (FILE_WEIGHTS), else the sum of its tests'
#: (WEIGHTS, nodeid prefix -> s; 1 s a test not listed, none a skipped one). Measured on this
#: 2-core machine at load 3-5 (docs/testing.md); only their order matters.
FILE_WEIGHTS = {
    "test_manipulator.py": 110.0, "test_report.py": 90.0, "test_fixture_mutations.py": 80.0, "test_model.py": 80.0,
    "test_joint_schedule.py": 53.0, "test_batch.py": 48.0, "test_collision.py": 45.0, "test_fixture.py": 39.0,
    "test_export.py": 34.0, "test_fixture_order.py": 31.0, "test_timing.py": 25.0, "test_validator_rules.py": 22.0,
    "test_view.py": 19.0, "test_validate_fixture.py": 17.0, "test_plan_once.py": 15.0, "test_threads.py": 10.0,
    "test_sampling.py": 27.0,
}
WEIGHTS = {
    "tests/test_order.py::test_optimize_is_never_worse": 80.0,
    "tests/test_reliability.py::test_random_jobs": 75.0,
    "tests/test_plan.py::test_infeasible": 55.0,
    "tests/test_surface.py::test_cylinder_plans": 35.0,
    "tests/test_reliability.py::test_same_input": 35.0,
    "tests/test_surface.py::test_a_steep": 30.0,
    "tests/test_bench.py::test_dask": 30.0,
    "tests/test_ladder.py::test_check_and_plan": 29.0,
    "tests/test_order.py::test_a_refused": 27.0,
    "tests/test_bench.py::test_tiny": 26.0,
    "tests/test_reach_default.py::test_random_jobs_plan": 25.0,
    "tests/test_reliability.py::test_unplannable": 25.0,
    "tests/test_reliability.py::test_progress": 23.0,
    "tests/test_examples.py::test_the_first": 10.0,
    "tests/test_examples.py::test_example_runs": 6.0,
    "tests/test_plan.py::test_assignment": 20.0,
    "tests/test_surface.py::test_doubly": 20.0,
    "tests/test_order.py::test_a_shuffled": 18.0,
    "tests/test_order.py::test_same_input": 18.0,
    "tests/test_reliability.py::test_ipopt": 18.0,
    "tests/test_plan.py::test_every_problem": 12.0,
    "tests/test_plan.py::test_cli": 12.0,
}


def _unit(item: pytest.Item) -> str | None:
    """The item's xdist group (None: a unit of its own)."""
    for prefix, group in SPLIT_GROUPS.items():
        if item.nodeid.startswith(prefix):
            return group
    return None if item.path.name in SPLIT_FILES else item.path.name


def _weight(item: pytest.Item) -> float:
    return next((w for prefix, w in WEIGHTS.items() if item.nodeid.startswith(prefix)), 1.0)


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.getoption("--slow"):
        skip = pytest.mark.skip(reason="slow: run with --slow")
        for item in items:
            if "slow" in item.keywords:
                item.add_marker(skip)
    # The groups, and the units in decreasing weight (a skipped test weighs nothing); the same order
    # in every worker (xdist requires it), the tests of a unit in their file's order.
    units: dict[str, list[pytest.Item]] = {}
    for item in items:
        group = _unit(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
        units.setdefault(group or item.nodeid, []).append(item)

    def weight(unit: list[pytest.Item]) -> float:
        group = _unit(unit[0])
        if group in FILE_WEIGHTS:
            return FILE_WEIGHTS[group]
        return sum(0.0 if item.get_closest_marker("skip") else _weight(item) for item in unit)

    ordered = sorted(units.values(), key=weight, reverse=True)  # stable: ties keep collection order
    items[:] = [item for unit in ordered for item in unit]


@pytest.fixture(scope="session")
def workcell():
    from coordplan.problem import load_workcell

    return load_workcell(WORKCELL)


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``python -m coordplan ARGS`` in a fresh process, as a user runs it (text output captured)."""
    return subprocess.run([sys.executable, "-m", "coordplan", *args], capture_output=True, text=True)


def main_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``coordplan ARGS`` run in this process (``coordplan.cli.main``), its stdout, stderr and exit
    code captured as ``run_cli`` gives them: for the tests of what a command says, writes and
    returns, without a fresh interpreter's ~4-5 s of imports. ``run_cli`` stays for the tests of
    the process boundary itself (docs/testing.md)."""
    import contextlib
    import io

    from coordplan.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse: --help, a usage error
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    return subprocess.CompletedProcess(["coordplan", *args], code, out.getvalue(), err.getvalue())


def cli_plan(out: Path, stem: str, *args: str) -> Path:
    """``coordplan plan problems/STEM.toml --out OUT --mode fast --quiet ARGS`` in a fresh process;
    the written plan.json (the run must succeed)."""
    r = run_cli("plan", str(PROBLEMS / f"{stem}.toml"), "--out", str(out), "--mode", "fast", "--quiet", *args)
    assert r.returncode == 0, r.stderr
    return out / "plan.json"


@pytest.fixture(scope="session", autouse=True)
def _shared_plans(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> None:
    """Under xdist, the workers of one run share the reference plans (tests/plans.py) through the
    run's temporary folder (each worker's basetemp is a subfolder of it); alone, plans.py keeps
    them in the process."""
    import plans

    if hasattr(request.config, "workerinput"):
        shared = tmp_path_factory.getbasetemp().parent / "shared_plans"
        shared.mkdir(exist_ok=True)
        plans.SHARED_DIR = shared
    plans.WRITTEN_DIR = tmp_path_factory.getbasetemp()


@pytest.fixture(autouse=True)
def _shared_robot_blocks_intact() -> Iterator[None]:
    """The mutation suite's base plans share their robot block between tests (fixture_mutations.
    clone): a test that edits it in place fails here, itself, and not a later test on the same
    worker in whatever order xdist gives (stop 43's CI failure)."""
    yield
    fm = sys.modules.get("fixture_mutations")
    if fm is not None:
        edited = fm.edited_shared_robots()
        assert not edited, f"this test edited the shared robot block of {edited}: copy it first (_own_robot)"
