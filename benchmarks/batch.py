"""Batch benchmark (issue 30): the same 40 jobs planned on a LocalCluster of 1 and of 2 worker
processes in the same run, the scheduling overhead per job, and the reachability map of the default
sheet at 25 mm spacing.

The jobs are generated (seeded): each drills ``--holes`` holes at random on the middle of the
default sheet, at least 100 mm apart. Each cluster is started and its workers have imported the
planner before the clock starts; the time is from the first submission to the last row in the
table. The overhead per job is measured on 40 jobs the planner refuses at once (a hole off the
sheet): the batch's wall time over the jobs, everything but the planning (submission, scheduling,
pickling, the table's atomic rewrite and the log line).

    python benchmarks/batch.py [--jobs 40] [--holes 2] [--out benchmarks/results/batch.md]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordplan.plant.jobs import discover  # noqa: E402
from coordplan.plant.reach import ReachSettings, reach_map  # noqa: E402
from coordplan.plant.runner import BatchSettings, dask_client, run_batch, warm_up  # noqa: E402

WORKCELL = ROOT / "problems" / "workcell_default.toml"
#: The generated holes lie in this box of the default sheet [mm] and this far apart.
BOX = (950.0, 950.0, 1550.0, 1450.0)
MIN_SPACING_MM = 100.0


def make_jobs(folder: Path, n: int, holes: int, seed: int = 30) -> None:
    """``n`` job TOMLs of ``holes`` random holes each (seeded)."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        pts: list[tuple[float, float]] = []
        while len(pts) < holes:
            p = (round(float(rng.uniform(BOX[0], BOX[2])), 1), round(float(rng.uniform(BOX[1], BOX[3])), 1))
            if all(np.hypot(p[0] - q[0], p[1] - q[1]) >= MIN_SPACING_MM for q in pts):
                pts.append(p)
        lines = [f'name = "bench{k:02d}"', f'workcell = "{WORKCELL}"', 'order = "keep"', ""]
        for i, (x, y) in enumerate(pts):
            lines += ["[[holes]]", f'id = "H{i + 1}"', f"x_mm = {x}", f"y_mm = {y}", ""]
        (folder / f"bench{k:02d}.toml").write_text("\n".join(lines))


def make_refused(folder: Path, n: int) -> None:
    """``n`` jobs with a hole off the sheet (refused as they load)."""
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        (folder / f"off{k:02d}.toml").write_text(
            f'name = "off{k:02d}"\nworkcell = "{WORKCELL}"\n[[holes]]\nid = "Z"\nx_mm = 100.0\ny_mm = {100.0 + k}\n')


def timed_batch(jobs: Path, out: Path, workers: int, job_threads: int = 1) -> tuple[float, list[dict]]:
    """Wall time of the batch on a fresh, warmed LocalCluster of ``workers`` processes [s], and its rows
    (each job's plan on ``job_threads`` threads, BatchSettings.job_threads)."""
    specs = discover([jobs], "fast")
    settings = BatchSettings(workers=workers, job_threads=job_threads)
    with dask_client(settings) as client:
        client.run(warm_up)
        t0 = time.perf_counter()
        result = run_batch(specs, out, settings, client=client)
        wall = time.perf_counter() - t0
    return wall, list(result.rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=40)
    ap.add_argument("--holes", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "batch.md")
    ap.add_argument("--no-map", action="store_true")
    args = ap.parse_args()
    load0 = os.getloadavg()
    niceness = os.nice(0)
    lines = [f"# Batch benchmark ({args.jobs} jobs of {args.holes} holes, fast mode)", "",
             f"Machine: {os.cpu_count()} cores; load average at the start {load0[0]:.1f} (1 min), "
             f"{load0[1]:.1f} (5 min); this run's niceness {niceness} (a negative one gives its processes "
             "the cores over other work at niceness 0, whatever the load average says).", ""]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        make_jobs(d / "jobs", args.jobs, args.holes)
        walls = {}
        # (workers, threads per job): the batch's default (one thread per job) on 1 and 2 workers,
        # and 2 workers whose jobs use 2 threads each (the single plan's default), in one run.
        for w, th in ((1, 1), (2, 1), (2, 2)):
            wall, rows = timed_batch(d / "jobs", d / f"out{w}_{th}", w, th)
            planned = sum(1 for r in rows if r["status"] == "planned")
            per_job = [r["wall_time_s"] for r in rows if r["wall_time_s"] is not None]
            walls[w, th] = (wall, sum(per_job), statistics.median(per_job), planned, len(rows))
            print(f"{w} worker(s), {th} thread(s) per job: {wall:.1f} s, {planned}/{len(rows)} planned, job median "
                  f"{statistics.median(per_job):.2f} s", flush=True)
        make_refused(d / "off", args.jobs)
        t_off, rows_off = timed_batch(d / "off", d / "out_off", 2)
        print(f"overhead: {args.jobs} refused jobs in {t_off:.2f} s", flush=True)
    speedup = walls[1, 1][0] / walls[2, 1][0]
    lines += ["| workers | threads per job | wall [s] | jobs' own time, summed [s] | job median [s] | planned |",
              "|---|---|---|---|---|---|"]
    lines += [f"| {w} | {th} | {v[0]:.1f} | {v[1]:.1f} | {v[2]:.2f} | {v[3]}/{v[4]} |" for (w, th), v in walls.items()]
    lines += ["", f"Speed-up of 2 worker processes over 1 (one thread per job, the batch's default): "
              f"**{speedup:.2f}x** (target >= 1.8x); with two threads per job: "
              f"{walls[1, 1][0] / walls[2, 2][0]:.2f}x.", "",
              f"Scheduling overhead per job: **{t_off / args.jobs:.3f} s** ({args.jobs} jobs refused as they load, "
              f"on 2 workers, {t_off:.2f} s in all; target < 0.2 s). From the planned run: "
              f"(2 x wall - jobs' own time) / jobs = {(2 * walls[2, 1][0] - walls[2, 1][1]) / args.jobs:.3f} s of idle "
              "worker time per job, the tail's imbalance included.", ""]
    if not args.no_map:
        times = []
        for strips in (2, 1):
            m = reach_map(WORKCELL, ReachSettings(strips=strips))
            times.append((strips, m))
            print(f"reach map, {strips} strip(s): {m.time_s:.1f} s wall, {m.cpu_s:.1f} s processor, "
                  f"{m.points} points, {100 * m.share:.1f} % reachable, {m.random_points} with random starts", flush=True)
        lines += ["| reach map (default sheet, 25 mm) | wall [s] | processor [s] | points | reachable | random-start points |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {s} process(es) | {m.time_s:.1f} | {m.cpu_s:.1f} | {m.points} | {100 * m.share:.1f} % | "
                  f"{m.random_points} |" for s, m in times]
        lines += ["", "Target: under 30 s."]
    load1 = os.getloadavg()
    lines += ["", f"Load average at the end {load1[0]:.1f} (1 min), {load1[1]:.1f} (5 min)."]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
