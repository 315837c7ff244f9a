"""The reference jobs' plans, made once per test session and shared by every test file that only
reads them (docs/testing.md).

``bundle(stem, settings)`` plans ``problems/STEM.toml`` with ``settings`` the first time a test in
this process asks for it and returns the same :class:`~coordplan.pipeline.PlanBundle` afterwards;
``plan_dict`` is that plan as a dict without its wall-clock keys (a fresh dict on every call: edit
it freely). ``model(stem, settings)`` is the typed plan alone, shared between the xdist workers of
one run too: the first worker to ask plans it and pickles it into the run's shared temporary folder,
under a lock (``fcntl``), and the others load it. (A bundle cannot cross processes: the timing
stage's Ruckig trajectories do not pickle.) ``path(stem)`` is the whole-path NLP alone.

The cache key is the job and the settings themselves (frozen, hashable dataclasses): two tests share
a plan exactly when they would have planned it with equal settings. The plans are read-only: a test
that edits a plan edits a copy (``plan_dict``, ``copy.deepcopy``), never the shared model or bundle.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

from conftest import PROBLEMS

#: The run's folder shared by its xdist workers (set by conftest's session fixture); None: this
#: process is the only one, nothing is written to disk.
SHARED_DIR: Path | None = None
#: Where ``written`` writes its plan files (set by the same fixture, xdist or not; None: a new
#: temporary folder of this process's).
WRITTEN_DIR: Path | None = None


#: The default run plans every CI_EVERY-th hole of the curved skins, from the first (the same mesh,
#: the same normals, rows leaning both ways: the code paths and rules of the whole job); --slow
#: plans every hole (docs/testing.md).
CI_EVERY = {"skin_cylinder": 4, "skin_double": 5}


def every(config: Any, stem: str) -> int:
    """1 (every hole) with --slow, else the job's CI_EVERY (1 for the jobs not listed)."""
    return 1 if config.getoption("--slow") else CI_EVERY.get(stem, 1)


def settings(mode: str = "fast", period: float | None = None, **kw: Any) -> Any:
    """PlanSettings for ``mode`` (``fast`` or ``paper``), the sampling period [s] (None: the
    default 4 ms) and any other PlanSettings field."""
    from coordplan.pipeline import PlanSettings
    from coordplan.timing import Mode, TimingSettings

    timing = TimingSettings(mode=Mode(mode)) if period is None else TimingSettings(mode=Mode(mode), period=period)
    return PlanSettings(timing=timing, **kw)


@functools.cache
def problem(stem: str, every: int = 1) -> Any:
    """``problems/STEM.toml`` loaded (frozen: shared as it is); with ``every`` > 1, the same job with
    every ``every``-th hole of its table only (from the first: a smaller, derandomised profile of a
    long job for the default run, docs/testing.md)."""
    import dataclasses

    from coordplan.problem import load_problem

    pr = load_problem(PROBLEMS / f"{stem}.toml")
    if every == 1:
        return pr
    return dataclasses.replace(pr, job=dataclasses.replace(pr.job, holes=pr.job.holes[::every]))


_bundles: dict[tuple[str, Any, int], Any] = {}
_models: dict[tuple[str, Any, int], Any] = {}


def tour_only(mode: str = "fast", **kw: Any) -> Any:
    """``settings(mode, **kw)`` planning the sequencer's tour alone: no fixture-aware order search
    and no exact plan of the table's order (both tested on flat jobs: test_order.py,
    test_fixture_order.py, test_plan_once.py). For the default run's share of a long job whose
    tests are not about its order (docs/testing.md)."""
    from coordplan.pipeline.order import FixtureSearchSettings, OrderSettings

    return settings(mode, ordering=OrderSettings(compare_table_order_holes=0,
                                                 fixture_search=FixtureSearchSettings(max_estimates=0)), **kw)


def bundle(stem: str, plan_settings: Any = None, every: int = 1) -> Any:
    """``problem(stem, every)`` planned with ``plan_settings`` (None: fast mode, every default),
    once per process. Under xdist its typed plan is also left for the other workers (``model``),
    and a plan another worker is making is waited for rather than made twice at once."""
    from coordplan.pipeline import make_plan

    key = _key(stem, plan_settings, every)
    if key in _bundles:
        return _bundles[key]
    if SHARED_DIR is None:
        _bundles[key] = make_plan(problem(stem, every), key[1])
        return _bundles[key]
    file = SHARED_DIR / f"plan-{stem}-{_name(key)}.pkl"
    with open(file.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        _bundles[key] = make_plan(problem(stem, every), key[1])
        if not file.exists():
            _publish(file, _bundles[key].plan)
    return _bundles[key]


def _publish(file: Path, m: Any) -> None:
    """Pickle the typed plan ``m`` to ``file`` (atomically: a temporary file renamed)."""
    tmp = file.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_bytes(pickle.dumps(m, protocol=pickle.HIGHEST_PROTOCOL))
    tmp.replace(file)


def _key(stem: str, plan_settings: Any, every: int) -> tuple[str, Any, int]:
    return (stem, plan_settings if plan_settings is not None else settings(), every)


def model(stem: str, plan_settings: Any = None, every: int = 1) -> Any:
    """The typed plan (PlanFile) of ``bundle(stem, plan_settings)``, made once per run: by this
    process, or by another xdist worker of the same run (read from the shared folder)."""
    key = _key(stem, plan_settings, every)
    if key in _models:
        return _models[key]
    if key in _bundles or SHARED_DIR is None:
        _models[key] = bundle(*key).plan
        return _models[key]
    file = SHARED_DIR / f"plan-{stem}-{_name(key)}.pkl"
    with open(file.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another worker planning it: wait for its file
        if file.exists():
            _models[key] = pickle.loads(file.read_bytes())
        else:
            m = _bundles[key].plan if key in _bundles else make_plan_once(key)
            _publish(file, m)
            _models[key] = m
    return _models[key]


def make_plan_once(key: tuple[str, Any, int]) -> Any:
    """The typed plan of ``key``, made here and kept as this process's bundle (the caller holds
    the key's lock)."""
    from coordplan.pipeline import make_plan

    _bundles[key] = make_plan(problem(key[0], key[2]), key[1])
    return _bundles[key].plan


def written(stem: str, plan_settings: Any = None, every: int = 1) -> Path:
    """plan.json of the shared plan, written once per run (``write_plan``: plan.json,
    trajectory.npz, timings.json) into a folder of the run's; read-only: copy the files to edit them."""
    key = _key(stem, plan_settings, every)
    base = SHARED_DIR or WRITTEN_DIR or Path(tempfile.mkdtemp(prefix="coordplan-tests-"))
    base.mkdir(parents=True, exist_ok=True)
    out = base / f"written-{stem}-{_name(key)}"
    with open(out.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / "plan.json").exists():
            from coordplan.planfile import write_plan

            tmp = out.with_suffix(f".{os.getpid()}.tmp")
            write_plan(tmp, model(*key))
            tmp.replace(out)
    return out / "plan.json"


def _name(key: tuple[str, Any, int]) -> str:
    """A file name for a cache key: equal keys, equal names, in every process (a dataclass's repr)."""
    return hashlib.sha256(repr(key).encode()).hexdigest()[:16]


def plan_dict(stem: str, plan_settings: Any = None, every: int = 1) -> dict:
    """The shared plan as a fresh dict without its wall-clock keys (as written to plan.json)."""
    from coordplan.planfile.io import split_timings

    return split_timings(model(stem, plan_settings, every))[0]


@functools.cache
def path(stem: str) -> Any:
    """The whole-path NLP of the job's holes in file order (default PathSettings), once per process."""
    from coordplan.manipulator import solve_path

    return solve_path(problem(stem))


#: The failed run shared by tests/test_plan.py (the one-line refusal and its diagnostics.json) and
#: tests/test_report.py (the report of a failed run): the default workcell on a 2700 x 2400 mm
#: sheet, and a hole (FAR) out of the robot's reach beside one it reaches (A).
FAR_OUTLINE = ("[[650.0, 700.0], [1850.0, 700.0], [1850.0, 1620.0], [650.0, 1620.0]]",
               "[[0.0, 0.0], [2700.0, 0.0], [2700.0, 2400.0], [0.0, 2400.0]]")
FAR_HOLES = "id,x_mm,y_mm\nA,1200,1100\nFAR,2500,2250\n"


def far_run() -> tuple[Any, Path]:
    """``coordplan plan --workcell WC --holes far.csv --out OUT --quiet`` (the job above), run once
    per run (in the process of the first test to ask: conftest.main_cli) and shared: the
    CompletedProcess (exit code, stdout, stderr) and the folder OUT (read-only: copy it to edit).
    Planning it takes ~30-60 s (every pose search for FAR fails), twice as long as the tests that
    read it."""
    import json
    import subprocess

    from conftest import WORKCELL, main_cli

    base = SHARED_DIR or WRITTEN_DIR or Path(tempfile.mkdtemp(prefix="coordplan-tests-"))
    base.mkdir(parents=True, exist_ok=True)
    d = base / "far-run"
    done = d / "completed.json"
    with open(base / "far-run.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            d.mkdir(exist_ok=True)
            (d / "wc.toml").write_text(WORKCELL.read_text().replace(*FAR_OUTLINE))
            (d / "far.csv").write_text(FAR_HOLES)
            r = main_cli("plan", "--workcell", str(d / "wc.toml"), "--holes", str(d / "far.csv"), "--out",
                         str(d / "out"), "--quiet")
            done.write_text(json.dumps({"args": r.args, "returncode": r.returncode, "stdout": r.stdout,
                                        "stderr": r.stderr}))
    c = json.loads(done.read_text())
    return subprocess.CompletedProcess(c["args"], c["returncode"], c["stdout"], c["stderr"]), d / "out"
