"""Plan a reference job in one call, write the plan and check it independently.

Run from any folder:  python examples/01_plan_a_job.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import coordplan

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


def main(out: Path) -> None:
    plan = coordplan.plan(PROBLEMS / "paper_close_uneven.toml", mode="fast")
    print(f"{len(plan.holes)} holes, makespan {plan.makespan_s:.1f} s, robot idle {plan.robot_idle_s:.1f} s, "
          f"lower bound {plan.lower_bound_s:.1f} s")
    print("drilling order:", " ".join(plan.holes))
    files = plan.write(out)
    print("wrote", ", ".join(f.name for f in files), "in", out)
    # The validator shares no code with the planner; a plan read back from disk must pass it too.
    violations = coordplan.validate(out / "plan.json")
    assert violations == [], violations
    again = coordplan.load_plan(out / "plan.json")
    assert again.makespan_s == plan.makespan_s and again.holes == plan.holes
    print("validated: no violations")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="coordplan_01_")))
