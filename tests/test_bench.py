"""The benchmark harness: a tiny run, resuming, and a batch on a local Dask cluster."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PROBLEMS, WORKCELL, main_cli

from coordplan.bench import Case, dask_executor, local_executor, plan_tasks, read_rows, sweep_cases
from coordplan.bench.summary import fit_exponent


def _bench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "coordplan", "bench", *args], capture_output=True, text=True)


def test_tiny_benchmark_runs_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "b"
    prob = str(PROBLEMS / "paper_close_uneven.toml")
    r = _bench(prob, "--modes", "fast", "--repeats", "1", "--out", str(out), "--problems-dir", str(PROBLEMS))
    assert r.returncode == 0, r.stderr
    rows = read_rows(out / "results.csv")
    stages = {row["stage"] for row in rows}
    assert {"nlp", "baseline", "timing", "fixture:program", "fixture:eq5", "time_plan:program", "plan"} <= stages
    summary = (out / "summary.md").read_text()
    assert "## Whole-path NLP against the paper's per-waypoint IK" in summary
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in summary.splitlines() if line.startswith("|")]
    row = next(c for c in cells if c[:3] == ["paper_close_uneven", "16", "fast"])
    assert float(row[3]) > 0  # the makespan, a number in the Markdown table
    # Resume: nothing new to measure (in this process: conftest.main_cli; the first run above is
    # the command in a fresh process, as a user runs it).
    r = main_cli("bench", prob, "--modes", "fast", "--repeats", "1", "--out", str(out), "--problems-dir", str(PROBLEMS))
    assert "0 tasks to run" in r.stderr
    assert len(read_rows(out / "results.csv")) == len(rows)
    r = main_cli("bench", prob, "--modes", "fast", "--repeats", "1", "--out", str(out), "--force", "--quiet",
                 "--problems-dir", str(PROBLEMS))
    assert r.returncode == 0 and len(read_rows(out / "results.csv")) == len(rows)


def _deterministic(rows: list[dict]) -> dict:
    keep = {}
    for r in rows:
        f = r["figures"]
        for k in ("makespan_s", "supports", "base_steps", "drilling_span_s", "waypoints", "iterations"):
            if k in f:
                keep[(r["case"], r["mode"], r["stage"], k)] = round(float(f[k]), 6)
    return keep


def test_dask_batch_equals_in_process(tmp_path: Path) -> None:
    pytest.importorskip("dask.distributed")
    # The first four holes of paper_close_uneven (every stage of a task runs, as on the whole job:
    # the executors, not the job, are under test), swept over two safe distances.
    from coordplan.problem import load_problem

    holes = load_problem(PROBLEMS / "paper_close_uneven.toml").job.holes[:4]
    job = tmp_path / "four.toml"
    job.write_text(f'name = "four"\nworkcell = "{WORKCELL}"\norder = "keep"\n' + "".join(
        f'[[holes]]\nid = "{h.id}"\nx_mm = {h.x}\ny_mm = {h.y}\n' for h in holes))
    cases = sweep_cases([Case("four", str(job))], ["process.safe_d_mm=35,45"])
    tasks = plan_tasks(cases, ["fast"], 1, PROBLEMS, set())
    assert len(tasks) == 2
    local = [row for rows in local_executor(tasks) for row in rows]
    remote = [row for rows in dask_executor(None, workers=2)(tasks) for row in rows]
    assert _deterministic(local) == _deterministic(remote)
    assert len(_deterministic(local)) > 5


def test_fit_exponent() -> None:
    assert fit_exponent([10, 100, 1000], [1.0, 10.0, 100.0]) == pytest.approx(1.0)
    assert fit_exponent([10, 100], [1.0, 100.0]) == pytest.approx(2.0)


def test_markdown_table_cells_read_back() -> None:
    from coordplan.report.tables import markdown_table

    lines = markdown_table(["case", "makespan s", "gap %"], [["a|b", "1.50", "0.1"], ["refused: the NLP"]])
    assert len(lines) == 4 and set(lines[1]) <= set("|:-")
    import re

    cells = [[c.strip() for c in re.split(r"(?<!\\)\|", line.strip("|"))] for line in lines]
    assert cells[0] == ["case", "makespan s", "gap %"]
    assert cells[2] == [r"a\|b", "1.50", "0.1"]  # a pipe inside a cell is escaped
    assert cells[3] == ["refused: the NLP", "", ""]  # a short row is padded
