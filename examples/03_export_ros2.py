"""Export a plan for a controller: a ROS 2 JointTrajectory at 125 Hz and a COMAU PDL2 program,
and read the ROS 2 file back to compare it with the plan.

Run from any folder:  python examples/03_export_ros2.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import coordplan
from coordplan.export import read_ros2_yaml

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
#: Rate of the exported ROS 2 trajectory [Hz] (a typical joint_trajectory_controller rate).
RATE_HZ = 125.0


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    plan = coordplan.plan(PROBLEMS / "paper_close_even.toml", mode="fast")
    plan.write(out)
    loaded = coordplan.load_plan(out / "plan.json")
    loaded.export("ros2", out / "trajectory.yaml", rate_hz=RATE_HZ)
    loaded.export("pdl2", out / f"{loaded.model.problem.name}.pdl")
    back = read_ros2_yaml((out / "trajectory.yaml").read_text())
    print(f"ROS 2: {len(back.t)} points over {back.t[-1]:.2f} s, joints {', '.join(back.joint_names)}")
    home = np.asarray(loaded.model.robot.home)
    assert np.abs(back.q[0] - home).max() < 1e-6, "the first point is the plan's start state (home)"
    assert abs(back.t[-1] - plan.makespan_s) < 1e-6
    print("wrote", out / "trajectory.yaml", "and", out / f"{loaded.model.problem.name}.pdl")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="coordplan_03_")))
