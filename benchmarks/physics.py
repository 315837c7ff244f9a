"""Process-physics benchmark (issue 31): every hole of a plan evaluated (the thrust, the sheet's
plate model, the arm's compliance, the cups' hold), from a plan already written (planning the
1000-hole job takes minutes; plan it once and pass its folder).

    python benchmarks/physics.py --plan mrroc_50x100=/tmp/p/mrroc_50x100 --plan scale_1000=/tmp/p/scale_1000 \
        [--repeats 3] [--refine 10] [--out benchmarks/results/physics.md]

Per plan: the wall time of the whole evaluation (plate assembly and factorisation included; the
median of the repeats, each from a fresh plate), the plate's unknowns and support sets, the worst
figures and the holes outside the tolerances. ``--refine H`` also evaluates once on an H mm mesh,
to show how far the default mesh's figures are from a finer one's.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordplan.physics.evaluate import evaluate_plan  # noqa: E402
from coordplan.planfile.io import load_plan  # noqa: E402
from coordplan.problem import load_problem  # noqa: E402
from coordplan.problem.physics import AEROSPACE_DEFLECTION_MM, AEROSPACE_NORMALITY_RAD  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plan", action="append", required=True, help="JOB=DIR: problems/JOB.toml's plan in DIR")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--refine", type=float, default=None, help="also evaluate on this mesh size [mm]")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "physics.md")
    args = ap.parse_args()
    load = os.getloadavg()[0]
    lines = ["# Process physics at every hole (benchmarks/physics.py)", "",
             f"Load average at the start: {load:.1f} on {os.cpu_count()} cores.", "",
             "| job | holes | support sets | plate unknowns | evaluation s (median) | worst deflection mm (hole) "
             "| worst normality deg (hole) | worst arm lateral mm | worst sag mm | smallest cup margin | refused "
             "| beyond 0.2 mm / 0.5 deg |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for item in args.plan:
        job, _, folder = item.partition("=")
        problem = load_problem(ROOT / "problems" / f"{job}.toml")
        plan = load_plan(Path(folder) / "plan.json")
        times, result = [], None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            result = evaluate_plan(problem, plan)
            times.append(time.perf_counter() - t0)
        assert result is not None
        worst_d = max(result.holes, key=lambda h: h.deflection)
        worst_n = max(result.holes, key=lambda h: h.normality)
        margins = [c.margin for h in result.holes for c in h.cups if not math.isinf(c.margin)]
        refused = sorted({v.what for v in result.violations})
        tight = sum(1 for h in result.holes if h.deflection > AEROSPACE_DEFLECTION_MM
                    or h.normality > AEROSPACE_NORMALITY_RAD)
        lines.append(
            f"| {job} | {len(result.holes)} | {result.support_sets} | {result.plate.unknowns} | "
            f"{statistics.median(times):.2f} | {worst_d.deflection:.3f} ({worst_d.hole}) | "
            f"{math.degrees(worst_n.normality):.3f} ({worst_n.hole}) | "
            f"{max(h.arm.lateral for h in result.holes):.3f} | {max(h.sag for h in result.holes):.3f} | "
            f"{min(margins):.2f} | {len(refused)} | {tight} of {len(result.holes)} |" if margins else
            f"| {job} | {len(result.holes)} | {result.support_sets} | {result.plate.unknowns} | "
            f"{statistics.median(times):.2f} | {worst_d.deflection:.3f} ({worst_d.hole}) | "
            f"{math.degrees(worst_n.normality):.3f} ({worst_n.hole}) | "
            f"{max(h.arm.lateral for h in result.holes):.3f} | {max(h.sag for h in result.holes):.3f} | - | "
            f"{len(refused)} | {tight} of {len(result.holes)} |")
        if refused:
            notes.append(f"- {job}: refused at {len(refused)} holes; the first: {result.violations[0]}")
        if args.refine:
            ps = dataclasses.replace(problem.workcell.physics, mesh_size=args.refine)
            fine_problem = dataclasses.replace(problem, workcell=dataclasses.replace(problem.workcell, physics=ps))
            t0 = time.perf_counter()
            fine = evaluate_plan(fine_problem, plan)
            dt = time.perf_counter() - t0
            rel = max(abs(a.deflection / b.deflection - 1) for a, b in zip(result.holes, fine.holes))
            srel = max(abs(a.slope / b.slope - 1) for a, b in zip(result.holes, fine.holes) if b.slope > 0)
            notes.append(f"- {job}: on a {args.refine:g} mm mesh ({fine.plate.unknowns} unknowns, {dt:.1f} s) the "
                         f"deflections differ from the {problem.workcell.physics.mesh_size:g} mm mesh's by at most {100 * rel:.1f} %, the slopes by {100 * srel:.1f} %")
        print(lines[-1], flush=True)
    text = "\n".join(lines + [""] + notes) + "\n"
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
