"""What the validator catches: move one sample of a written plan's joint 2 down by 0.2 rad (the
arm dips towards the sheet, and joint 2 jumps more than eta between two samples) and validate.

Run from any folder:  python examples/04_break_a_plan.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import coordplan

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
#: The edit [rad].
DIP_RAD = 0.2


def main(out: Path) -> None:
    plan = coordplan.plan(PROBLEMS / "paper_close_even.toml", mode="fast")
    data = plan.to_dict()  # a plain copy to edit (plan.model is the typed, frozen plan)
    q = data["robot"]["trajectory"]["q"].copy()
    k = len(q) // 2
    q[k, 1] += DIP_RAD
    broken = {**data, "robot": {**data["robot"], "trajectory": {**data["robot"]["trajectory"], "q": q}}}
    violations = coordplan.validate(broken)
    for v in violations[:5]:
        print("violation:", v)
    assert violations, "the validator must catch the edit"
    print(f"{len(violations)} violation(s) found; the unedited plan has {len(coordplan.validate(plan))}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="coordplan_04_")))
