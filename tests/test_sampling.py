"""OMPL's joint-space moves (coordplan/manipulator/sampling.py): a way round the sheet where the
straight joint line dips into it, every configuration on it clear, no joint step over the asked
one, the same path from the same seed."""

from __future__ import annotations

import dataclasses

import numpy as np
import plans
import tolerances as tol

from coordplan.manipulator.home import home_row_function
from coordplan.manipulator.ik import WaypointIK
from coordplan.manipulator.nlp import surface_key
from coordplan.manipulator.path import path_floor
from coordplan.manipulator.sampling import ClearTest, SamplingSettings, plan_joint_move
from coordplan.manipulator.settings import PathSettings


def _case() -> tuple[ClearTest, np.ndarray, np.ndarray, WaypointIK, PathSettings]:
    """mrroc_m3's home and its first lift point's configuration (the straight line between them
    goes more than 1 mm below the floor: test_home_move)."""
    problem = plans.problem("mrroc_m3")
    path = plans.path("mrroc_m3")
    s = PathSettings()
    robot = problem.workcell.robot
    floor = path_floor(problem, s)
    lo, hi = floor.bounds(np.array(robot.lower_effective) + s.limit_margin, np.array(robot.upper) - s.limit_margin)
    home, q = np.array(robot.home), path.q[0]
    col = problem.workcell.collision
    test = ClearTest(robot, floor, home_row_function(robot, surface_key(floor.surface)), lo, hi,
                     col.self_clearance, col.bit_clearance, s.clearance_margin, (home, q))
    return test, home, q, WaypointIK(robot, floor), s


def test_rrtconnect_finds_a_clear_way_where_the_straight_line_is_blocked() -> None:
    test, home, q, ik, s = _case()
    line = home + np.outer(np.linspace(0.0, 1.0, 200), q - home)
    assert max(float(ik.deficits(c).max()) for c in line) > 1.0  # the line is blocked
    step = s.home_step_fraction * s.eta
    P = plan_joint_move(test, home, q, step)
    assert P is not None
    np.testing.assert_array_equal(P[0], home)
    np.testing.assert_array_equal(P[-1], q)
    assert float(np.abs(np.diff(P, axis=0)).max()) <= step * (1 + 1e-9)
    # Every configuration, and the chords between them at a tenth of the step, keep the floor
    # (the planner's check discs) and the other rows.
    fine = np.vstack([a + np.outer(np.linspace(0.0, 1.0, 11), b - a) for a, b in zip(P[:-1], P[1:])])
    assert max(float(ik.deficits(c).max()) for c in fine) <= tol.CLEARANCE_MM
    assert all(test(c) for c in P)


def test_the_same_seed_gives_the_same_path_and_an_impossible_end_gives_none() -> None:
    test, home, q, _, s = _case()
    step = s.home_step_fraction * s.eta
    a = plan_joint_move(test, home, q, step, SamplingSettings(seed=3))
    b = plan_joint_move(test, home, q, step, SamplingSettings(seed=3))
    assert a is not None and b is not None
    np.testing.assert_array_equal(a, b)
    below = q.copy()
    below[1] += 0.3  # J2 down: the arm into the sheet
    assert not test(below)
    assert plan_joint_move(test, home, below, step) is None


def test_the_search_budget_counts_validity_tests_not_seconds(monkeypatch) -> None:
    """RRTConnect's budget is a number of validity tests, not a time. The same search on a machine
    made 4 ms slower per test (a slow or busy one) makes the same tests and finds the same path
    with a budget worth 0.5 s: its search alone makes about 300 tests, 1.2 s at that pace, where
    a clock of 0.5 s would have stopped it. A budget of 20 tests, too small for the way, finds
    none on both, after the same tests: the budget, an overrun of at most 2, and the two end
    checks before the search."""
    import time

    test, home, q, _, s = _case()
    step = s.home_step_fraction * s.eta
    made = [0]
    quick = ClearTest.batch

    def counted(self: ClearTest, Q: np.ndarray, all_or_none: bool = False) -> np.ndarray:
        made[0] += 1
        return quick(self, Q, all_or_none)

    def slowed(self: ClearTest, Q: np.ndarray, all_or_none: bool = False) -> np.ndarray:
        time.sleep(0.004)
        return counted(self, Q, all_or_none)

    half = SamplingSettings().worth(0.5)
    runs = {}
    for name, batch in (("quick", counted), ("slow", slowed)):
        monkeypatch.setattr(ClearTest, "batch", batch)
        for budget in (half.tests, 20):
            made[0] = 0
            t0 = time.perf_counter()
            P = plan_joint_move(test, home, q, step, dataclasses.replace(half, tests=budget))
            runs[name, budget] = (P, made[0], time.perf_counter() - t0)
    (a, n_a, _), (b, n_b, t_b) = runs["quick", half.tests], runs["slow", half.tests]
    assert a is not None and b is not None and n_a == n_b
    np.testing.assert_array_equal(a, b)
    assert t_b > 2 * 0.5  # the slowed search outlasted the budget's worth (its sleeps alone: ~2.4 s)
    (c, n_c, _), (d, n_d, _) = runs["quick", 20], runs["slow", 20]
    assert c is None and d is None and n_c == n_d
    assert n_c <= 20 + 2 + 2


def _moved_job(tmp_path, holes: list[tuple[str, float, float]], moved: tuple[float, float, float] = (1.0, -6.0, -135.0)):
    """The default cell with its base moved by ``moved`` [mm] (default: random_jobs.py's variant 1,
    seed 28), with ``holes`` in their order."""
    import re

    from coordplan.problem import load_problem

    dx, dy, dz = moved
    text = (plans.PROBLEMS / "workcell_default.toml").read_text()
    text = re.sub(r"base_position_mm = \[([-\d.]+), ([-\d.]+), ([-\d.]+)\]",
                  lambda m: f"base_position_mm = [{float(m[1]) + dx}, {float(m[2]) + dy}, {float(m[3]) + dz}]",
                  text, count=1)
    (tmp_path / "wc.toml").write_text(text)
    (tmp_path / "job.toml").write_text('name = "walled"\nworkcell = "wc.toml"\norder = "keep"\n\n' + "".join(
        f'[[holes]]\nid = "{i}"\nx_mm = {x}\ny_mm = {y}\n\n' for i, x, y in holes))
    return load_problem(tmp_path / "job.toml")


def test_a_hole_walled_off_from_home_is_refused_by_name_and_a_neighbour_is_not(tmp_path, monkeypatch) -> None:
    """R6 of variant 1's r003 lies 410 mm from the lowered base's axis: its only clear poses (the
    pose solver's, every roll sample too low) are on a shoulder branch that RRTConnect joins to
    home from none of them; R9, 170 mm further out, is joined. The refusal names R6, holds for
    any order, and ``check`` prints it too."""
    import pytest

    from coordplan.errors import InfeasibleError
    from coordplan.manipulator.ladder import ladder_rungs
    from coordplan.manipulator.reach import Reach, refuse_unreachable

    problem = _moved_job(tmp_path, [("R6", 1432.9, 915.1), ("R9", 1479.3, 1078.7)])
    s = PathSettings()
    floor = path_floor(problem, s)
    rungs = ladder_rungs(problem, WaypointIK(problem.workcell.robot, floor, s.limit_margin), s)
    assert rungs[0].fallback and len(rungs[0].q) > 0 and len(rungs[1].q) > 0
    # RRTConnect's budget per arm, in validity tests worth seconds on the development machine (the
    # same on any machine): 2 s's for R9 (reached in about 600 tests of its 12 000), 0.5 s's for
    # the refusal instead of 10 (the test's time: R6 is not reached in 30 s, docs/ladder.md).
    monkeypatch.setattr("coordplan.manipulator.reach.REFUSE_SEARCH_S", 2.0)
    reach = Reach(problem, s, floor)
    refuse_unreachable(reach, rungs[1])  # R9: reached, no refusal
    monkeypatch.setattr("coordplan.manipulator.reach.REFUSE_SEARCH_S", 0.5)
    with pytest.raises(InfeasibleError) as exc:
        refuse_unreachable(reach, rungs[0])
    line = exc.value.one_line()
    assert line.startswith("hole R6: no collision-free joint-space way from home") and "RRTConnect" in line
    assert exc.value.details["any_order"] is True
    # coordplan check's screen walks its own poses from home and refuses R6 in the same line
    # (issue 28, item 5: a job plan refuses is one check names).
    from coordplan.pipeline.screen import screen

    with pytest.raises(InfeasibleError) as checked:
        screen(problem)
    assert checked.value.one_line() == line and checked.value.culprits == ["R6"]


def test_check_refuses_a_walled_off_hole_whose_rung_inside_the_table_is_empty(tmp_path, monkeypatch) -> None:
    """r015 of random_jobs.py's variant 2, seed 40 (the base moved (-24.5, +41.9, -70.8) mm): R4,
    close under the base, has no clear roll sample where it sits inside the table (check's rung;
    the plan's tour starts there, and its rung, the lift point asked for too, has one arm). Its
    clear poses are on the arm's flipped branch (J1 ~180 deg), which no clear way joins to home.
    Until stop 41 check took the empty rung for a hole the NLP decides and accepted the job that
    plan refused by name; now it tries the pose solver's arms, as plan tries its non-empty rung's
    and those arms, and refuses R4 too."""
    import pytest

    from coordplan.errors import InfeasibleError
    from coordplan.manipulator.ladder import ladder_rungs
    from coordplan.pipeline.screen import screen

    problem = _moved_job(tmp_path, [("R3", 1468.0, 1208.4), ("R4", 1113.6, 857.9), ("R5", 1415.9, 1006.6)],
                         moved=(-24.5, 41.9, -70.8))
    s = PathSettings()
    floor = path_floor(problem, s)
    inside = ladder_rungs(problem, WaypointIK(problem.workcell.robot, floor, s.limit_margin), s, only={1})[0]
    assert len(inside.q) == 0  # the case: no candidate where R4 is neither first nor last
    # The test's time: 0.5 s's budget per arm (10 s's in use; a review ran it at 10 s: R4 refused, 2
    # arms, 21.5 s). R3 and R5 are reached in 230-500 validity tests of the walk's 12 000.
    monkeypatch.setattr("coordplan.manipulator.reach.REFUSE_SEARCH_S", 0.5)
    with pytest.raises(InfeasibleError) as checked:
        screen(problem)
    line = checked.value.one_line()
    assert line.startswith("hole R4: no collision-free joint-space way from home") and "RRTConnect" in line
    assert checked.value.culprits == ["R4"] and checked.value.details["any_order"] is True
