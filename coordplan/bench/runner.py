"""The benchmark runner: stages timed with perf_counter, results CSV (resumable), Markdown summary.

One run measures, per case, mode and repeat: the whole-path NLP (cold: its solver cache is cleared,
so the build is included), the paper's per-waypoint baseline (once per case), the robot timing,
the fixture (constrained program and the Eq. 5 rule), SARSA against Dijkstra, the time plan, and
the whole plan. The fixture also runs with the paper's Eq. 6-8 goal rule (``fixture:goal-paper``),
and every base move is learned again by SARSA started cold, as the paper ran it (``sarsa:cold``).
Each row of the CSV is one (case, mode, stage, repeat) with its seconds and its figures (JSON).
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import resource
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from coordplan.bench.cases import Case, build_problem

CSV_FIELDS = ["case", "holes", "mode", "stage", "repeat", "seconds", "figures"]


@dataclass(frozen=True)
class Task:
    """One unit of work for an executor: a case in a mode, one repeat, maybe with the baseline."""

    case: Case
    mode: str
    repeat: int
    baseline: bool
    problems_dir: str


def machine() -> dict[str, Any]:
    """CPU, cores and the solver libraries' versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for pkg in ("casadi", "toppra", "ruckig", "cvxpy", "highspy", "pin", "numpy", "scipy"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = "-"
    try:
        import casadi

        versions["ipopt"] = "bundled with casadi " + getattr(casadi, "__version__", "?")
    except ImportError:  # pragma: no cover
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30),
            "python": platform.python_version(), "versions": versions}


def peak_memory_mb() -> float:
    """Peak resident memory of this process [MB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_task(task: Task) -> list[dict[str, Any]]:
    """Run one task in this process; returns its CSV rows (figures as dicts)."""
    from coordplan.errors import CoordplanError
    from coordplan.fixture import FixtureSettings, plan_fixture
    from coordplan.fixture.settings import GoalRule
    from coordplan.manipulator import PathSettings, solve_path, solve_per_waypoint
    from coordplan.manipulator.nlp import build_nlp
    from coordplan.pipeline import PlanSettings, make_plan
    from coordplan.pipeline.assemble import robot_segments
    from coordplan.schedule import plan_time
    from coordplan.timing import Mode, TimingSettings, time_robot

    pr, overrides = build_problem(task.case, Path(task.problems_dir))
    n = len(pr.job.holes)
    rows: list[dict[str, Any]] = []

    def row(stage: str, seconds: float, figures: dict[str, Any]) -> None:
        rows.append({"case": task.case.name, "holes": n, "mode": task.mode, "stage": stage, "repeat": task.repeat,
                     "seconds": seconds, "figures": figures})

    path_settings = PathSettings(**overrides)
    mode = Mode(task.mode)
    try:
        build_nlp.cache_clear()
        t0 = time.perf_counter()
        path = solve_path(pr, path_settings)
        c = path.checks
        row("nlp", time.perf_counter() - t0, {
            "status": path.status.value, "waypoints": path.waypoints.count, "build_s": path.build_time,
            "seed_s": path.seed_time, "solve_s": path.solve_time, "iterations": path.iterations,
            "joint_travel_rad": c.joint_travel, "max_step_rad": c.max_step,
            "max_residual_mm": c.max_position_residual, "max_axis_error_rad": c.max_axis_error})
        if task.baseline:
            t0 = time.perf_counter()
            b = solve_per_waypoint(pr, path_settings)
            row("baseline", time.perf_counter() - t0, {
                "status": b.status.value, "waypoints": b.waypoints.count, "joint_travel_rad": b.checks.joint_travel,
                "max_step_rad": b.checks.max_step, "max_residual_mm": b.checks.max_position_residual,
                "max_axis_error_rad": b.checks.max_axis_error})
        ts = TimingSettings(mode=mode)
        t0 = time.perf_counter()
        timing = time_robot(pr, path, ts, path_settings.transfer_cone)
        per: dict[str, Any] = {}
        for s in timing.segments:
            per.setdefault(s.method, []).append(s.time_spent)
        row("timing", time.perf_counter() - t0, {
            "robot_motion_s": timing.duration, "toppra_s": timing.toppra_time, "ruckig_s": timing.ruckig_time,
            "feed_check_s": timing.feed_time, "segments": len(timing.segments),
            "per_segment_ms": {k: 1e3 * sum(v) / len(v) for k, v in per.items()},
            "methods": {k: len(v) for k, v in per.items()}})
        segs = robot_segments(timing)
        # The fixture three ways: the program's supports with the default goal rule, the Eq. 5
        # supports, and the program's supports with the paper's Eq. 6-8 as written (goal-paper).
        for label, fs in (("program", FixtureSettings()), ("eq5", FixtureSettings(placement="eq5")),
                          ("goal-paper", FixtureSettings(goal_rule=GoalRule.PAPER))):
            t0 = time.perf_counter()
            try:
                fp = plan_fixture(pr, fs)
            except CoordplanError as exc:
                row(f"fixture:{label}", time.perf_counter() - t0, {"refused": exc.one_line()})
                continue
            t_fix = time.perf_counter() - t0
            gaps = [m.learning for m in fp.moves if m.learning is not None]
            t0 = time.perf_counter()
            sched = plan_time(pr, segs, fp)
            t_tp = time.perf_counter() - t0
            strokes = [(sched.robot_starts[k], sched.robot_starts[k] + s.duration)
                       for k, s in enumerate(segs) if s.kind == "stroke"]
            row(f"fixture:{label}", t_fix, {
                "supports": len(fp.supports), "base_steps": fp.base_steps, "locomotion_s": fp.locomotion_time,
                "base_moves": sum(1 for m in fp.moves if m.base_steps), "goal_rule": fs.goal_rule.value,
                "placement_s": fp.timings["placement_s"], "sarsa_s": fp.timings["sarsa_s"],
                "dijkstra_s": fp.timings["dijkstra_s"], "sarsa_moves": len(gaps),
                "sarsa_nonzero_gaps": sum(1 for g in gaps if abs(g.gap) > 1e-9),
                "sarsa_max_gap_s": max((g.gap for g in gaps), default=0.0),
                "sarsa_fallbacks": sum(1 for g in gaps if g.used != "sarsa"),
                "sarsa_episodes": [g.episodes for g in gaps],
                "sarsa_per_move_ms": [1e3 * g.learning_time for g in gaps]})
            row(f"time_plan:{label}", t_tp, {
                "makespan_s": sched.makespan, "robot_idle_s": sched.robot_idle,
                "drilling_span_s": strokes[-1][1] - strokes[0][0], "solved": sched.problem_kind})
            if label == "program":
                row("sarsa:cold", *_cold_sarsa(pr, fp, fs))
        t0 = time.perf_counter()
        bundle = make_plan(pr, PlanSettings(path=path_settings, timing=ts))
        row("plan", time.perf_counter() - t0, {
            "makespan_s": bundle.plan.makespan_s, "drilling_span_s": bundle.plan.drilling_span_s,
            "robot_idle_s": bundle.plan.robot_idle_s, "stage_times_s": bundle.stage_times,
            "supports": len(bundle.fixture.supports), "base_steps": bundle.fixture.base_steps,
            "peak_memory_mb": peak_memory_mb()})
    except CoordplanError as exc:
        row("error", 0.0, {"error": exc.one_line()})
    return rows


def _cold_sarsa(pr: Any, fp: Any, fs: Any) -> tuple[float, dict[str, Any]]:
    """Every base move of ``fp`` learned again by SARSA as the paper ran it (Q = 0, epsilon-greedy,
    ColdSarsa's alpha and gamma), on the same MDP (start, goal, the other agents' pins)."""
    from coordplan.fixture import lattice_for
    from coordplan.fixture.moves import legal_table, sarsa_cold, transitions
    from coordplan.fixture.settings import ColdSarsa

    params = ColdSarsa()
    lat = lattice_for(pr.workcell.bench)
    fx = pr.workcell.fixture
    tr = transitions(lat, fx.max_steps, fx.timing)
    runs = []
    t0 = time.perf_counter()
    for m in fp.moves:
        if m.learning is None:
            continue
        L = sarsa_cold(tr, legal_table(tr, m.blocked), lat.index[m.base_path[0]], lat.index[m.base_path[-1]],
                       m.learning.optimum_duration, params, fs, fs.seed + m.to_support)
        runs.append(L)
    gaps = [L.gap for L in runs if L.legal]
    return time.perf_counter() - t0, {
        "alpha": params.alpha, "gamma": params.gamma, "epsilon": params.epsilon, "moves": len(runs),
        "episodes": [L.episodes for L in runs],
        "settled_after": [L.episodes - params.stable_episodes for L in runs if L.settled],
        "per_move_s": [L.time for L in runs], "unsettled": sum(1 for L in runs if not L.settled),
        "no_path": sum(1 for L in runs if not L.legal),
        "nonzero_gaps": sum(1 for g in gaps if abs(g) > 1e-9), "max_gap_s": max(gaps, default=0.0),
        "sum_gap_s": float(sum(gaps))}


def _key(r: dict[str, Any]) -> tuple[str, str, str, int]:
    return (r["case"], r["mode"], r["stage"], int(r["repeat"]))


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows of an existing results CSV (figures decoded)."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        out = []
        for r in csv.DictReader(f):
            r["seconds"] = float(r["seconds"])
            r["repeat"] = int(r["repeat"])
            r["holes"] = int(r["holes"])
            r["figures"] = json.loads(r["figures"])
            out.append(r)
        return out


def append_rows(path: Path, rows: Iterable[dict[str, Any]]) -> None:
    """Append rows to the results CSV (writing the header for a new file)."""
    new = not path.exists()
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        if new:
            w.writeheader()
        for r in rows:
            w.writerow({**r, "figures": json.dumps(r["figures"], sort_keys=True)})


def plan_tasks(cases: list[Case], modes: list[str], repeats: int, problems_dir: Path,
               done: set[tuple[str, str, int]]) -> list[Task]:
    """Tasks not yet measured (``done``: (case, mode, repeat) already in the CSV)."""
    out = []
    for c in cases:
        for m in modes:
            for rep in range(repeats):
                if (c.name, m, rep) in done:
                    continue
                out.append(Task(c, m, rep, baseline=(rep == 0 and m == modes[0]), problems_dir=str(problems_dir)))
    return out


def execute(tasks: list[Task], executor: Callable[[list[Task]], Iterable[list[dict[str, Any]]]],
            results: Path, progress: Callable[[str], None] = lambda _m: None) -> list[dict[str, Any]]:
    """Run tasks with ``executor``, appending each task's rows as they come (resumable)."""
    all_rows = []
    for i, rows in enumerate(executor(tasks)):
        append_rows(results, rows)
        all_rows.extend(rows)
        if rows:
            progress(f"[{i + 1}/{len(tasks)}] {rows[0]['case']} {rows[0]['mode']} repeat {rows[0]['repeat']}")
    return all_rows


def local_executor(tasks: list[Task]) -> Iterable[list[dict[str, Any]]]:
    """In-process, one task after the other."""
    for t in tasks:
        yield run_task(t)


def dask_executor(scheduler: str | None, workers: int = 2) -> Callable[[list[Task]], Iterable[list[dict[str, Any]]]]:
    """Send tasks to a Dask distributed cluster (``scheduler`` address), or to a local one."""
    def run(tasks: list[Task]) -> Iterable[list[dict[str, Any]]]:
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        try:
            futures = [client.submit(run_task, t, pure=False) for t in tasks]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    return run


def median(xs: list[float]) -> float:
    """Median (nan for none)."""
    if not xs:
        return math.nan
    s = sorted(xs)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])
