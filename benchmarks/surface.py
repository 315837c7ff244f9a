"""Curved-sheet benchmark (issue 14): planning time of each curved reference job against its flat
twin (the same holes, x and y, on the workcell's flat sheet at 1570 mm, no normals), in the same
run, alternating, medians over the repeats.

    python benchmarks/surface.py [--repeats 3] [--mode fast] [--out benchmarks/results/surface.csv]

One row per (case, surface, repeat): the whole-path NLP (seed + solve, its iterations, on the holes
in the order make_plan drills them) and the
end-to-end plan (every stage and the validator), the validator alone, the plan's smallest
clearance. Writes the CSV and a Markdown table of medians beside it (``surface.md``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordplan.manipulator import solve_path  # noqa: E402
from coordplan.pipeline import PlanSettings, make_plan  # noqa: E402
from coordplan.pipeline.order import order_problem  # noqa: E402
from coordplan.problem import Hole, Job, Problem, load_problem  # noqa: E402
from coordplan.report.tables import markdown_table  # noqa: E402
from coordplan.timing import Mode, TimingSettings  # noqa: E402

CASES = ("skin_cylinder", "skin_double", "mrroc_m3")
FIELDS = ("case", "surface", "mode", "holes", "repeat", "nlp_s", "nlp_iterations", "plan_s", "validation_s",
          "min_clearance_mm")


def flat_twin(pr: Problem) -> Problem:
    """The same holes (x, y only) on the workcell's flat sheet, over the curved sheet's outline."""
    wc = pr.workcell
    sheet = dataclasses.replace(wc.sheet, outline=pr.sheet.outline)
    holes = tuple(Hole(h.id, h.x, h.y) for h in pr.job.holes)
    return Problem(wc, Job(pr.job.name + "_flat", holes, sheet=sheet, order=pr.job.order))


def run(case: str, mode: Mode, repeats: int) -> list[dict]:
    pr = load_problem(ROOT / "problems" / f"{case}.toml")
    rows = []
    for r in range(repeats):
        for surface, p in (("curved", pr), ("flat", flat_twin(pr))):
            ordered = order_problem(p, mode).problem  # the order make_plan drills in
            t0 = time.perf_counter()
            path = solve_path(ordered)
            nlp = time.perf_counter() - t0
            t1 = time.perf_counter()
            b = make_plan(p, PlanSettings(timing=TimingSettings(mode=mode)))
            plan_s = time.perf_counter() - t1
            rows.append({"case": case, "surface": surface, "mode": mode.value, "holes": len(p.job.holes), "repeat": r,
                         "nlp_s": round(nlp, 3), "nlp_iterations": path.iterations, "plan_s": round(plan_s, 3),
                         "validation_s": round(b.stage_times.get("validation_s", float("nan")), 3),
                         "min_clearance_mm": b.plan.clearance.min_mm if b.plan.clearance is not None else float("nan")})
            print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mode", choices=[m.value for m in Mode], default=Mode.FAST.value)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "surface.csv")
    a = ap.parse_args()
    rows = []
    for case in a.cases.split(","):
        rows += run(case, Mode(a.mode), a.repeats)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with a.out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    table: list[list] = []
    for case in a.cases.split(","):
        med = {}
        for surface in ("curved", "flat"):
            rs = [r for r in rows if r["case"] == case and r["surface"] == surface]
            med[surface] = {k: statistics.median(r[k] for r in rs) for k in ("nlp_s", "nlp_iterations", "plan_s",
                                                                                "validation_s", "min_clearance_mm")}
        for surface in ("curved", "flat"):
            m = med[surface]
            ratio = f"{med['curved']['plan_s'] / med['flat']['plan_s']:.2f}" if surface == "curved" else ""
            table.append([case, rs[0]["holes"], surface, f"{m['nlp_s']:.2f}", f"{m['nlp_iterations']:.0f}",
                          f"{m['plan_s']:.2f}", f"{m['validation_s']:.2f}", f"{m['min_clearance_mm']:.2f}", ratio])
    lines = markdown_table(["case", "holes", "surface", "NLP s (median)", "NLP iterations", "plan s (median)",
                            "validation s", "min clearance mm", "curved / flat (plan)"], table)
    (a.out.parent / "surface.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
