"""Plan output benchmark (issue 17): size and write time of the plan files, format 2 (plan.json +
trajectory.npz) against format 1 (the samples inline in plan.json, plus trajectory.csv) in the
same run; peak memory of ``coordplan plan``; the CLI's time over ``coordplan check`` on a paper
pattern.

    python benchmarks/plan_output.py [--repeats 3] [--big scale_1000] [--out benchmarks/results/plan_output.md]

Writes a Markdown table of medians (and the raw figures) to ``--out``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordplan.pipeline import PlanSettings, make_plan  # noqa: E402
from coordplan.planfile import write_plan  # noqa: E402
from coordplan.planfile.io import dumps, split_timings, trajectory_csv  # noqa: E402
from coordplan.problem import load_problem  # noqa: E402
from coordplan.timing import Mode, TimingSettings  # noqa: E402

PROBLEMS = ROOT / "problems"


def _cli(*args: str) -> tuple[float, int]:
    """(wall time [s], peak RSS of the child [MB]) of one ``coordplan`` run in a fresh process."""
    code = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
            "r = subprocess.run([sys.executable, '-m', 'coordplan', *sys.argv[1:]], capture_output=True); "
            "dt = time.perf_counter() - t; "
            "print(dt, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss // 1024, r.returncode)")
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=ROOT).stdout.split()
    if out[2] != "0":
        raise SystemExit(f"coordplan {' '.join(args)} failed")
    return float(out[0]), int(out[1])


def _size_mb(folder: Path) -> float:
    return sum(f.stat().st_size for f in folder.iterdir() if f.is_file()) / 1e6


def write_figures(stem: str, mode: str, repeats: int) -> dict[str, float]:
    """Plan once in-process; then write format 2 and format 1, alternating, ``repeats`` times."""
    pr = load_problem(PROBLEMS / f"{stem}.toml")
    b = make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode(mode))))
    f2, f1, s2, s1 = [], [], 0.0, 0.0
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            write_plan(Path(d), b.plan)
            f2.append(time.perf_counter() - t)
            s2 = _size_mb(Path(d))
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            clean, _ = split_timings(b.plan.to_dict())
            tr = clean["robot"]["trajectory"]  # format 1 wrote t and q inline (no qd, qdd)
            clean = {**clean, "robot": {**clean["robot"], "trajectory": {"t": tr["t"], "q": tr["q"]}}}
            (Path(d) / "plan.json").write_text(dumps(clean))
            (Path(d) / "trajectory.csv").write_text(trajectory_csv(b.plan))
            f1.append(time.perf_counter() - t)
            s1 = _size_mb(Path(d))
    return {"samples": len(b.trajectory.t), "format2_write_s": statistics.median(f2), "format2_mb": s2,
            "format1_write_s": statistics.median(f1), "format1_mb": s1}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--big", default="scale_1000")
    ap.add_argument("--pattern", default="paper_close_even")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "plan_output.md")
    args = ap.parse_args()
    lines = ["# Plan output (benchmarks/plan_output.py)", "",
             f"Machine: {os.cpu_count()} cores; medians of {args.repeats} repeats; `coordplan` runs each in a fresh "
             "process (wall time includes Python start-up and imports).", ""]
    # 1. The CLI on a paper pattern against `coordplan check` on the same job.
    job = str(PROBLEMS / f"{args.pattern}.toml")
    plan_s, check_s = [], []
    with tempfile.TemporaryDirectory() as d:
        for _ in range(args.repeats):
            check_s.append(_cli("check", job)[0])
            plan_s.append(_cli("plan", job, "--mode", "paper", "--out", d, "--quiet")[0])
    mp, mc = statistics.median(plan_s), statistics.median(check_s)
    lines += [f"## `coordplan plan {args.pattern} --mode paper` against `coordplan check`", "",
              "| plan [s] | check [s] | difference [s] | target |", "|---|---|---|---|",
              f"| {mp:.2f} | {mc:.2f} | {mp - mc:.2f} | < 1.5 |", ""]
    # 2. The big paper plan: peak memory of the CLI, sizes and write times of both formats.
    with tempfile.TemporaryDirectory() as d:
        wall, peak = _cli("plan", str(PROBLEMS / f"{args.big}.toml"), "--mode", "paper", "--out", d, "--quiet")
        size = _size_mb(Path(d))
    w = write_figures(args.big, "paper", args.repeats)
    lines += [f"## `{args.big}`, paper mode ({w['samples']} samples)", "",
              "| | format 2 (plan.json + trajectory.npz) | format 1 (inline samples + CSV) | target |",
              "|---|---|---|---|",
              f"| whole output [MB] | {w['format2_mb']:.1f} | {w['format1_mb']:.1f} | < 40 |",
              f"| write time [s] | {w['format2_write_s']:.2f} | {w['format1_write_s']:.2f} | < 3 |",
              f"| `coordplan plan` peak memory [MB] | {peak} | (6166 before, issue 17) | < 1500 |",
              f"| `coordplan plan` wall time [s] | {wall:.1f} | | |", "",
              f"(CLI output folder: {size:.1f} MB.)", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
