"""Resampling benchmark (format 4's motion laws): ``coordplan export --rate-hz`` evaluates each
segment's motion law; a plan without laws interpolates its 4 ms samples (``bounded_sampler``).
This plans reference jobs, resamples each both ways at several rates in the same run, and reports
how far the interpolated samples lie from the laws (away from the segment boundaries, where either
side's velocity and acceleration are right), how well the laws reproduce the stored samples, and
the time each sampler takes.

    python benchmarks/resample.py [--jobs paper_sparse:fast mrroc_m3:fast ...] [--out benchmarks/results/resample.md]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coordplan.api  # noqa: E402
from coordplan.export.from_plan import motion_of, trajectory_from_plan  # noqa: E402
from coordplan.export.resample import resample_trajectory  # noqa: E402
from coordplan.timing.motion import motion_sampler, reproduction_error  # noqa: E402

JOBS = ("paper_sparse:fast", "paper_close_uneven:paper", "mrroc_m3:fast", "mrroc_50x100:fast")
RATES = (50.0, 125.0, 300.0, 1000.0)
#: Samples this close to a segment boundary are left out of the comparison [s] (the file's 1e-9 s
#: rounding, doubled).
BOUNDARY_S = 2e-9


def _median_time(fn, repeats: int = 3) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", nargs="*", default=list(JOBS))
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "resample.md")
    args = ap.parse_args()
    lines = ["# Resampling: motion laws against interpolated samples (benchmarks/resample.py)", "",
             "Largest difference of the interpolated samples (`bounded_sampler`) from the laws, away from "
             "segment boundaries; the laws' largest departure from the stored samples; seconds per resampling "
             "(median of 3).", "",
             "| job | mode | rate [Hz] | q [rad] | qd [rad/s] | qdd [rad/s^2] | laws vs stored q, qd, qdd | laws [s] | "
             "interpolation [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for job in args.jobs:
        name, mode = job.split(":")
        plan = coordplan.api.plan(ROOT / "problems" / f"{name}.toml", mode=mode).model
        traj = trajectory_from_plan(plan)
        laws = motion_of(plan, traj)
        assert laws is not None
        segs = plan.segments or []
        ms = motion_sampler([(s.start_s, s.end_s, s.motion.model_dump()) for s in segs])  # type: ignore[union-attr]
        tr = plan.samples()
        rep, _ = reproduction_error(ms, tr["t"], tr["q"], tr["qd"], tr["qdd"])
        for rate in RATES:
            a = resample_trajectory(traj, rate, laws)
            b = resample_trajectory(traj, rate)
            inside = np.ones(len(a.t), dtype=bool)
            for s in traj.segments:
                inside &= (np.abs(a.t - s.start_s) > BOUNDARY_S) & (np.abs(a.t - s.end_s) > BOUNDARY_S)
            d = [float(np.abs(x[inside] - y[inside]).max()) for x, y in ((a.q, b.q), (a.qd, b.qd), (a.qdd, b.qdd))]
            t_laws = _median_time(lambda: resample_trajectory(traj, rate, laws))  # noqa: B023
            t_interp = _median_time(lambda: resample_trajectory(traj, rate))  # noqa: B023
            lines.append(f"| {name} | {mode} | {rate:g} | {d[0]:.1e} | {d[1]:.1e} | {d[2]:.2f} | "
                         f"{rep[0]:.0e}, {rep[1]:.0e}, {rep[2]:.0e} | {t_laws:.3f} | {t_interp:.3f} |")
            print(lines[-1], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
