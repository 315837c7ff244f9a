"""A stroke at the edge of the NS16's reach keeps its feed once made straight (timing/straight.py).

The stroke is the one refused in issue 28's variant 2 (r008, hole R2 at (1708.3, 1443.6) mm, the
robot's base moved by (-10, -103, +101) mm): four NLP waypoints 2.5 mm apart, J3 turning 0.1 rad
over the 7.5 mm. The cubic spline through them ran the TCP 2.7 % off the feed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import plans
import pytest
import toppra as ta
from conftest import WORKCELL
from tolerances import PATH_AXIS_RAD, PATH_POSITION_MM

from coordplan.kinematics.casadi_fk import fk_function, mapped, tcp_velocity_function
from coordplan.manipulator.ik import fk_axis_jacobian
from coordplan.manipulator.waypoints import SegmentKind
from coordplan.problem import load_workcell
from coordplan.timing.paths import JointPath, joint_path, spline_end_condition
from coordplan.timing.pieces import ConstantFeed
from coordplan.timing.straight import FEED_ERROR_SHARE, _onto_line, reversed_path, speed_error, straight_stroke

#: The plan's feed tolerance (issue: 1 %).
FEED_TOL = 0.01
#: Variant 2's base [mm] (benchmarks/random_jobs.py --variants 2 --seed 39).
BASE_MM = (1239.7, 446.9, 3000.8)
#: The stroke's top, 5 mm over the sheet [mm], its spacing [mm] and waypoints.
TOP_MM = np.array([1708.3, 1443.6, 1575.0])
SPACING_MM = 2.5
POINTS = 4
#: The NLP's configurations at the four waypoints, rounded [rad] (each is put back on its point
#: by Newton below).
Q_NLP = np.array([[-0.4231166081, 1.0952774707, 1.1244833664, 0.0887199920, 0.9237283005, 3.0880183735],
                  [-0.4249887773, 1.0816634078, 1.1493806492, 0.0792558308, 0.9120710325, 3.0930158296],
                  [-0.4270613697, 1.0651302978, 1.1803446615, 0.0687018195, 0.8972694738, 3.0986989089],
                  [-0.4296963088, 1.0413779344, 1.2262932243, 0.0551242659, 0.8746695696, 3.1062231024]])


@pytest.fixture(scope="module")
def stroke():
    wc = load_workcell(WORKCELL)
    robot = dataclasses.replace(wc.robot, base_position=BASE_MM)
    down = np.array([0.0, 0.0, -1.0])
    P = TOP_MM + SPACING_MM * np.arange(POINTS)[:, None] * down
    lo, hi = np.array(robot.lower_effective), np.array(robot.upper)
    Q = np.array([_onto_line(robot, q, p, down, lo, hi) for q, p in zip(Q_NLP, P)])
    s = SPACING_MM * np.arange(POINTS, dtype=float)
    path = JointPath(s, Q, ta.SplineInterpolator(s, Q, bc_type=spline_end_condition(POINTS)), tuple(range(POINTS)))
    return robot, path, P, down


def _tcp_speed(robot, piece: ConstantFeed) -> np.ndarray:
    t = np.linspace(0.0, piece.duration, 4001)
    q, qd, _ = piece.sample(t)
    v = np.asarray(mapped(tcp_velocity_function(robot.chain), len(t))(q.T, qd.T))
    return np.linalg.norm(v, axis=0)


def test_the_splines_feed_is_off_before_and_kept_after(stroke) -> None:
    robot, path, P, down = stroke
    feed = 5.0
    before = _tcp_speed(robot, ConstantFeed(path, feed))
    assert np.abs(before / feed - 1).max() > FEED_TOL  # the refused stroke, reproduced
    made = straight_stroke(robot, path, P, FEED_TOL).path
    assert len(made.s) > len(path.s)
    for piece in (ConstantFeed(made, feed), ConstantFeed(reversed_path(made), feed)):
        after = _tcp_speed(robot, piece)
        # Sampled 4001 times (not at the check's own samples): within the share, and 5 % of it
        # for the samples between.
        assert np.abs(after / feed - 1).max() <= 1.05 * FEED_ERROR_SHARE * FEED_TOL
    assert float(speed_error(robot, made).max()) <= FEED_ERROR_SHARE * FEED_TOL


def test_the_added_configurations_lie_on_the_line_and_the_waypoints_stay(stroke) -> None:
    robot, path, P, down = stroke
    made = straight_stroke(robot, path, P, FEED_TOL).path
    f = fk_axis_jacobian(robot)
    for s, q in zip(made.s, made.q):
        p, z = (np.asarray(x).ravel() for x in f(q)[:2])
        assert np.linalg.norm(p - (TOP_MM + s * down)) <= PATH_POSITION_MM
        assert np.linalg.norm(z - down) <= PATH_AXIS_RAD
        assert np.all(q >= np.array(robot.lower_effective)) and np.all(q <= np.array(robot.upper))
    # The NLP's waypoints are where they were, at their own arc lengths.
    assert made.waypoints == path.waypoints
    np.testing.assert_allclose(made.at_waypoints(), path.s, atol=1e-12)
    fk = fk_function(robot.chain)
    at = np.array([np.asarray(fk(made.spline(s))[0]).ravel() for s in made.at_waypoints()])
    np.testing.assert_allclose(at, P, atol=PATH_POSITION_MM)
    back = reversed_path(made)
    np.testing.assert_allclose(np.asarray(back.spline(back.at_waypoints())), path.q[::-1], atol=1e-9)


def test_the_reference_strokes_are_left_as_they_are() -> None:
    """The paper's sparse pattern in the default cell: every stroke's spline keeps the feed, and
    none is changed (its plan stays byte for byte what it was)."""
    pr, r = plans.problem("paper_sparse"), plans.path("paper_sparse")
    wps, robot = r.waypoints, pr.workcell.robot
    strokes = [seg for seg in wps.segments if seg.kind == SegmentKind.STROKE]
    assert len(strokes) == len(pr.job.holes)
    for seg in strokes:
        path = joint_path(wps, r.q, seg)
        assert float(speed_error(robot, path).max()) <= FEED_ERROR_SHARE * FEED_TOL
        assert straight_stroke(robot, path, wps.positions[list(path.waypoints)], FEED_TOL).path is path


def test_the_timing_makes_the_refused_stroke_straight_and_the_plan_keeps_the_feed(tmp_path) -> None:
    """The wiring (timing/robot.py): hole R2 alone in variant 2's cell, through the whole-path NLP,
    the timing and the trajectory checks. Its stroke is made straight (the note says so, with the
    error before and after), the way up follows the same refined path, and the sampled
    trajectory keeps the feed within the plan's tolerance at every sample of both ways."""
    from coordplan.manipulator.path import solve_path
    from coordplan.problem import load_problem
    from coordplan.timing import TimingSettings, check_trajectory, sample_trajectory, time_robot

    text = WORKCELL.read_text()
    assert "base_position_mm = [1250.0, 550.0, 2900.0]" in text
    (tmp_path / "wc.toml").write_text(text.replace("base_position_mm = [1250.0, 550.0, 2900.0]",
                                                   f"base_position_mm = [{BASE_MM[0]}, {BASE_MM[1]}, {BASE_MM[2]}]"))
    (tmp_path / "job.toml").write_text(f'name = "r2"\nworkcell = "wc.toml"\n'
                                       f'holes = [{{ id = "R2", x_mm = {TOP_MM[0]}, y_mm = {TOP_MM[1]} }}]\n')
    pr = load_problem(tmp_path / "job.toml")
    path = solve_path(pr, free_transfers=True)
    s = TimingSettings(feed_tolerance=FEED_TOL)
    timing = time_robot(pr, path, s)
    assert any(n.startswith("stroke of hole R2:") and "added on its line" in n for n in timing.notes), timing.notes
    stroke = next(seg for seg in timing.segments if str(seg.kind) == "stroke")
    down, up = stroke.piece.parts[0].path, stroke.piece.parts[-1].path  # type: ignore[attr-defined]
    assert len(down.s) > len(down.waypoints) and np.allclose(up.q, down.q[::-1])
    checks = check_trajectory(pr, path, timing, sample_trajectory(timing, s.period), s)
    assert checks.ok, checks.violations
    assert checks.max_feed_error <= FEED_ERROR_SHARE * FEED_TOL * 1.05
