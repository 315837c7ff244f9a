"""Issue 28, items 2 and 5: the NS16's IK branches in closed form, the ladder graph's shortest path,
and ``check`` and ``plan`` refusing a hole with no configuration in the same line."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from coordplan.errors import InfeasibleError
from coordplan.kinematics.dh import fk_numpy
from coordplan.manipulator.branches import branch_solutions
from coordplan.manipulator.ladder import Rung, shortest_path
from coordplan.problem import load_problem, load_workcell

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
#: A closed-form branch recovers a configuration to this [rad] (round-off of atan2/acos).
BRANCH_TOL_RAD = 1e-6


@pytest.fixture(scope="module")
def robot():
    return load_workcell(PROBLEMS / "workcell_default.toml").robot


def test_closed_form_branches_recover_every_random_configuration(robot) -> None:
    rng = np.random.default_rng(28)
    lo, hi = np.array(robot.lower), np.array(robot.upper)
    counts = []
    for _ in range(40):
        q = rng.uniform(lo, hi)
        T = fk_numpy(robot.chain, q)
        sols = branch_solutions(robot.chain, T, lo, hi)
        assert any(np.abs(s - q).max() < BRANCH_TOL_RAD for s in sols), q
        for s in sols:  # every solution reaches the pose and keeps the limits
            assert np.abs(fk_numpy(robot.chain, s) - T).max() < 1e-6
            assert (s >= lo - 1e-12).all() and (s <= hi + 1e-12).all()
        counts.append(len(sols))
    # Up to 8 branches, times the +-2 pi twins of J4 and J6 (360 deg ranges each side).
    assert max(counts) <= 8 * 4 and max(counts) >= 8


def test_ladder_shortest_path_is_the_brute_force_optimum() -> None:
    rng = np.random.default_rng(5)
    v = np.array([3.0, 3.0, 3.0, 7.9, 6.5, 9.6])
    home = np.zeros(6)
    rungs = [Rung(i, rng.uniform(-2, 2, (int(rng.integers(1, 5)), 6)), 0, 0, 0, 0) for i in range(5)]
    limits = [1.5] * 4  # some edges beyond it: they cost the penalty

    def cost(picks: tuple[int, ...]) -> float:
        qs = [r.q[k] for r, k in zip(rungs, picks)]
        c = float((np.abs(qs[0] - home) / v).max())
        for a, b, lim in zip(qs, qs[1:], limits):
            c += float((np.abs(a - b) / v).max()) + (1e3 if np.abs(a - b).max() > lim else 0.0)
        return c + float((np.abs(qs[-1] - home) / v).max())

    best = min(itertools.product(*[range(len(r.q)) for r in rungs]), key=cost)
    picks, total, _ = shortest_path(rungs, home, v, limits)
    assert total == pytest.approx(cost(best), rel=1e-12)
    assert cost(tuple(picks)) == pytest.approx(total, rel=1e-12)


@pytest.fixture(scope="module")
def unreachable_job(tmp_path_factory):
    """The default cell with its base 400 mm higher: holes near the base are reached, the far edge
    is not (J2/J3 limits)."""
    d = tmp_path_factory.mktemp("high")
    text = (PROBLEMS / "workcell_default.toml").read_text()
    import re

    text = re.sub(r"base_position_mm = \[([-\d.]+), ([-\d.]+), ([-\d.]+)\]",
                  lambda m: f"base_position_mm = [{m[1]}, {m[2]}, {float(m[3]) + 400.0}]", text, count=1)
    (d / "wc.toml").write_text(text)
    holes = [("A1", 1250.0, 800.0), ("B7", 750.0, 1600.0), ("A2", 1150.0, 900.0)]
    (d / "job.toml").write_text('name = "high"\nworkcell = "wc.toml"\norder = "keep"\n\n' + "".join(
        f'[[holes]]\nid = "{i}"\nx_mm = {x}\ny_mm = {y}\n\n' for i, x, y in holes))
    return load_problem(d / "job.toml")


def test_check_and_plan_refuse_an_unreachable_hole_in_the_same_line(unreachable_job) -> None:
    from coordplan.pipeline import make_plan
    from coordplan.pipeline.screen import screen

    with pytest.raises(InfeasibleError) as by_check:
        screen(unreachable_job)
    with pytest.raises(InfeasibleError) as by_plan:
        make_plan(unreachable_job)
    line = by_check.value.one_line()
    # B7's IK branches all lie outside J2/J3's limits: no pose with the drill normal at all.
    assert line.startswith("hole B7: ") and ("drill cannot be normal" in line or "out of the robot's reach" in line)
    assert by_plan.value.one_line() == line
