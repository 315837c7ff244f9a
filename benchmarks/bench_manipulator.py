"""Benchmark of the NS16 path planners (issue: whole-path NLP).

    python benchmarks/bench_manipulator.py [--repeats 3] [--out docs/bench_manipulator.md]

For every reference problem and the scaling set (10..1000 holes, problems/make_problems.py
scale_holes): build + seed + solve time of the whole-path NLP (cold: the solver cache is cleared
before each repeat, so the build is included), time per waypoint, and the paper's per-waypoint
baseline on the same waypoints (success, joint travel, largest step, time). Medians of the
repeats; the fitted exponent of solve time against waypoints. Both methods run in the same
process, one after the other, on the same problems.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "problems"))

from coordplan.manipulator import build_waypoints, solve_path, solve_per_waypoint  # noqa: E402
from coordplan.manipulator.nlp import build_nlp  # noqa: E402
from coordplan.problem import Hole, Job, Problem, load_problem, load_workcell  # noqa: E402
from make_problems import scale_holes  # noqa: E402


def _problems() -> list[tuple[str, Problem]]:
    out = []
    for name in ("paper_close_even", "paper_close_uneven", "paper_sparse", "mrroc_m3", "mrroc_50x100",
                 "scale_100", "scale_1000"):
        out.append((name, load_problem(ROOT / "problems" / f"{name}.toml")))
    wc = load_workcell(ROOT / "problems" / "workcell_default.toml")
    for n in (10, 30, 300):
        holes = tuple(Hole(h, x, y) for h, x, y, _ in scale_holes(n))
        out.append((f"scale_{n}", Problem(wc, Job(f"scale_{n}", holes))))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline-max-holes", type=int, default=300)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    rows = []
    for name, pr in _problems():
        n_wp = build_waypoints(pr).count
        totals, builds, solves, seeds = [], [], [], []
        r = None
        for _ in range(args.repeats):
            build_nlp.cache_clear()
            t0 = time.perf_counter()
            r = solve_path(pr)
            totals.append(time.perf_counter() - t0)
            builds.append(r.build_time)
            solves.append(r.solve_time)
            seeds.append(r.seed_time)
        b = None
        if len(pr.job.holes) <= args.baseline_max_holes:
            t0 = time.perf_counter()
            b = solve_per_waypoint(pr)
            b_time = time.perf_counter() - t0
        rows.append({
            "problem": name, "holes": len(pr.job.holes), "waypoints": n_wp,
            "total": statistics.median(totals), "build": statistics.median(builds),
            "seed": statistics.median(seeds), "solve": statistics.median(solves),
            "iters": r.iterations, "status": r.status.value,
            "travel": r.checks.joint_travel, "max_step": r.checks.max_step,
            "b_status": b.status.value if b else "-", "b_time": b_time if b else float("nan"),
            "b_travel": b.checks.joint_travel if b else float("nan"),
            "b_max_step": b.checks.max_step if b else float("nan"),
            "b_axis_deg": math.degrees(b.checks.max_axis_error) if b else float("nan"),
        })
        print(rows[-1], flush=True)
    scal = [r for r in rows if r["problem"].startswith("scale_")]
    scal.sort(key=lambda r: r["waypoints"])
    x = np.log([r["waypoints"] for r in scal])
    exp_total = float(np.polyfit(x, np.log([r["total"] for r in scal]), 1)[0])
    exp_solve = float(np.polyfit(x, np.log([r["solve"] for r in scal]), 1)[0])
    lines = [
        f"Run {time.strftime('%Y-%m-%d')} on {platform.processor() or platform.machine()}, "
        f"{__import__('os').cpu_count()} cores, Python {platform.python_version()}, "
        f"casadi {__import__('casadi').__version__}; medians of {args.repeats} cold runs (build included).",
        "",
        "| problem | holes | waypoints | total s | build s | seed s | solve s | IPOPT iters | ms/waypoint "
        "| joint travel rad | max step rad | baseline | baseline s | baseline ms/wp | baseline travel rad "
        "| baseline max step rad | baseline axis error deg |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['problem']} | {r['holes']} | {r['waypoints']} | {r['total']:.3f} | {r['build']:.3f} | "
            f"{r['seed']:.3f} | {r['solve']:.3f} | {r['iters']} | {1e3 * r['total'] / r['waypoints']:.2f} | "
            f"{r['travel']:.2f} | {r['max_step']:.3f} | {r['b_status']} | {r['b_time']:.2f} | "
            f"{1e3 * r['b_time'] / r['waypoints']:.2f} | {r['b_travel']:.2f} | {r['b_max_step']:.3f} | "
            f"{r['b_axis_deg']:.1f} |")
    lines += ["", f"Fitted exponent (scale problems, time against waypoints): total {exp_total:.2f}, "
              f"IPOPT solve {exp_solve:.2f}."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
