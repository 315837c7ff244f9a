"""Shared fixtures: the reference problems in problems/ and a --slow switch."""

from __future__ import annotations

import subprocess
import sys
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
