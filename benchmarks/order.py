"""Hole-order benchmark (issue 15): file order, nearest neighbour + 2-opt, OR-Tools on distances and
OR-Tools with the support clusters, on the reference jobs and seeded shuffled copies of them.

    python benchmarks/order.py [--mode fast] [--cases paper_sparse,mrroc_m3,...] [--shuffles 1]
                               [--out benchmarks/results/order.csv]

One row per (case, variant, mode): makespan, robot idle, supports, base steps, sequencing time,
the robot-alone lower bound and the gap to it. Writes the CSV and a Markdown table beside it
(``order.md``); docs/benchmarks.md quotes it. Every plan passes the validator (make_plan checks).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import random
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordplan.errors import CoordplanError  # noqa: E402
from coordplan.pipeline import PlanSettings, make_plan  # noqa: E402
from coordplan.pipeline.order import OrderSettings  # noqa: E402
from coordplan.problem import Order, Problem, load_problem  # noqa: E402
from coordplan.sequence import SequenceMethod, SequenceSettings  # noqa: E402
from coordplan.timing import Mode, TimingSettings  # noqa: E402

#: The variants compared: (name, the job's order, the sequencer, keep clusters together).
VARIANTS = (
    ("file order", Order.KEEP, SequenceMethod.KEEP, False),
    ("nearest neighbour + 2-opt", Order.OPTIMIZE, SequenceMethod.NEAREST_2OPT, False),
    ("OR-Tools on distances", Order.OPTIMIZE, SequenceMethod.ORTOOLS, False),
    ("OR-Tools with support clusters", Order.OPTIMIZE, SequenceMethod.ORTOOLS, True),
)
DEFAULT_CASES = ("paper_sparse", "paper_close_even", "paper_close_uneven", "mrroc_m3", "mrroc_50x100", "scale_100")
FIELDS = ("case", "variant", "mode", "holes", "makespan_s", "robot_idle_s", "supports", "base_steps",
          "sequencing_s", "lower_bound_s", "gap", "plan_s", "status")


def shuffled(pr: Problem, seed: int) -> Problem:
    """The same holes in a seeded random table order."""
    holes = list(pr.job.holes)
    random.Random(seed).shuffle(holes)
    job = dataclasses.replace(pr.job, name=f"{pr.job.name}~shuffled{seed}", holes=tuple(holes))
    return dataclasses.replace(pr, job=job)


def run(pr: Problem, variant: tuple, mode: Mode) -> dict:
    name, order, method, clusters = variant
    settings = PlanSettings(timing=TimingSettings(mode=mode, period=0.008 if len(pr.job.holes) > 200 else 0.004),
                            order=order,
                            ordering=OrderSettings(SequenceSettings(method=method if method != SequenceMethod.KEEP
                                                                    else SequenceMethod.ORTOOLS), clusters))
    t0 = time.perf_counter()
    row = {"case": pr.job.name, "variant": name, "mode": mode.value, "holes": len(pr.job.holes)}
    try:
        b = make_plan(pr, settings)
    except CoordplanError as exc:
        return {**row, "status": f"refused: {exc.one_line()[:120]}", "plan_s": time.perf_counter() - t0}
    p, d = b.plan, b.plan.diagnostics
    order = d.order.model_dump() if d.order is not None else {}
    return {**row, "makespan_s": p.makespan_s, "robot_idle_s": p.robot_idle_s,
            "supports": d.fixture.supports, "base_steps": d.fixture.base_steps,
            "sequencing_s": round(b.stage_times.get("order_s", 0.0), 3), "lower_bound_s": d.lower_bound_s,
            "gap": d.lower_bound_gap, "plan_s": round(time.perf_counter() - t0, 2),
            "status": "planned" if not order.get("refused_orders") else
            f"planned in {order['method'][:40]} (this order refused: {order['refused_orders'][0][-90:]})"}


def markdown(rows: list[dict]) -> str:
    head = "| case | variant | mode | makespan s | robot idle s | supports | base steps | sequencing s | bound s | gap |"
    out = [head, "|" + "---|" * 10]
    for r in rows:
        if not r["status"].startswith("planned"):
            out.append(f"| {r['case']} | {r['variant']} | {r['mode']} | {r['status']} |  |  |  |  |  |  |")
            continue
        variant = r["variant"] if r["status"] == "planned" else f"{r['variant']} ({r['status']})"
        out.append(f"| {r['case']} | {variant} | {r['mode']} | {r['makespan_s']:.1f} | {r['robot_idle_s']:.1f} | "
                   f"{r['supports']} | {r['base_steps']} | {r['sequencing_s']:.2f} | {r['lower_bound_s']:.1f} | "
                   f"{100 * r['gap']:.1f} % |")
    return "\n".join(out) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=["fast", "paper"], default="fast")
    ap.add_argument("--cases", default=",".join(DEFAULT_CASES))
    ap.add_argument("--shuffles", type=int, default=1, help="seeded shuffled copies of each case")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "order.csv")
    args = ap.parse_args()
    mode = Mode(args.mode)
    rows = []
    for case in args.cases.split(","):
        base = load_problem(ROOT / "problems" / f"{case}.toml")
        for pr in [base] + [shuffled(base, s + 1) for s in range(args.shuffles)]:
            for v in VARIANTS:
                r = run(pr, v, mode)
                rows.append(r)
                print(" ".join(f"{k}={r.get(k)}" for k in FIELDS if k in r), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in FIELDS})
    args.out.with_suffix(".md").write_text(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
