"""Define a job in Python: the default workcell with a faster drilling feed and a hole grid made
in code, drilled in the order coordplan chooses.

Run from any folder:  python examples/02_custom_workcell.py [OUT_DIR]
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import coordplan
from coordplan import Hole, Job, Problem, load_workcell

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
#: Drilling feed of this example's tool [mm/s] (the paper's is 5 mm/s).
FEED_MM_S = 8.0
#: A 2 x 5 grid of holes at this pitch [mm], with its first hole here [mm] (inside the NS16's reach).
PITCH_MM = 45.0
FIRST_HOLE_MM = (1110.0, 1180.0)


def main(out: Path) -> None:
    wc = load_workcell(PROBLEMS / "workcell_default.toml")
    wc = dataclasses.replace(wc, process=dataclasses.replace(wc.process, tool_feed=FEED_MM_S))
    x0, y0 = FIRST_HOLE_MM
    holes = tuple(Hole(f"G{r}{c}", x0 + c * PITCH_MM, y0 + r * PITCH_MM) for r in range(2) for c in range(5))
    problem = Problem(wc, Job("grid_in_code", holes))  # order: optimize (the default)
    plan = coordplan.plan(problem, mode="fast")
    print(f"{len(plan.holes)} holes at {FEED_MM_S:g} mm/s: makespan {plan.makespan_s:.1f} s")
    print("coordplan's order:", " ".join(plan.holes))
    assert plan.model.process.tool_feed_mm_s == FEED_MM_S
    assert plan.validate() == []
    plan.write(out)
    print("wrote", out / "plan.json")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="coordplan_02_")))
