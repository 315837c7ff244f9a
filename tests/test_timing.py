"""Timing: both modes on every reference problem, the trajectory checks, and a too-fast feed."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import plans
import pytest
from conftest import JOBS, Lazy, job_params

from coordplan.errors import InfeasibleError
from coordplan.timing import Mode, TimingSettings, check_trajectory, sample_trajectory, time_robot
from coordplan.timing.robot import RobotTiming

#: The skins are planned in make_plan's order (tests/test_surface.py); in file order their rows jump.
FAST_JOBS = [p for p in JOBS if p.stem != "scale_1000" and not p.stem.startswith("skin_")]
#: Relative tolerance of the stroke feed (issue: 1 %).
FEED_TOL = 0.01


@pytest.fixture(scope="module")
def paths():
    return Lazy(lambda stem: (plans.problem(stem), plans.path(stem)))  # shared (tests/plans.py)


@pytest.mark.parametrize("mode", [Mode.PAPER, Mode.FAST], ids=lambda m: m.value)
@pytest.mark.parametrize("path", job_params(FAST_JOBS), ids=lambda p: p.stem)
def test_both_modes_time_every_problem(path: Path, mode: Mode, paths) -> None:
    pr, r = paths[path.stem]
    s = TimingSettings(mode=mode)
    timing = time_robot(pr, r, s)
    traj = sample_trajectory(timing, s.period)
    checks = check_trajectory(pr, r, timing, traj, s)
    assert checks.ok, checks.violations
    assert checks.max_velocity_ratio <= 1.0 + 1e-6
    assert checks.max_acceleration_ratio <= 1.0 + 1e-6
    assert checks.max_feed_error < FEED_TOL
    # Every hole has exactly one stroke, timed at constant feed, 2 x stroke length / tool_feed long;
    # where the joints cannot take the instant start or reversal, the feed ramps there, and the
    # stroke is longer by half a ramp per ramp.
    strokes = [sg for sg in timing.segments if sg.kind == "stroke"]
    assert [sg.hole_id for sg in strokes] == [h.id for h in pr.job.holes]
    proc = pr.workcell.process
    for sg in strokes:
        assert sg.method in ("constant feed", "constant feed, ramps")
        rp = sg.ramps
        assert rp is not None
        extra = 0.0 if not rp.any else 0.5 * proc.tool_feed / rp.a * 2 * (int(rp.start) + int(rp.bottom))
        assert sg.duration == pytest.approx(proc.time_per_hole + extra, rel=1e-9)
    # The samples are at the controller period plus each segment's exact ends (a grid sample
    # within 1 % of a period of an end is dropped, so a gap may reach 1.01 periods).
    assert np.diff(traj.t).max() <= 1.01 * s.period + 1e-9
    assert traj.t[-1] == pytest.approx(timing.duration)
    np.testing.assert_allclose(traj.q[0], pr.workcell.robot.home, atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], pr.workcell.robot.home, atol=1e-9)
    if mode == Mode.FAST:
        assert checks.max_jerk_ratio <= 1.0 + 1e-3
        assert {sg.method for sg in timing.segments} <= {"ruckig", "toppra", "constant feed", "constant feed, ramps"}


def test_paper_mode_transfers_at_tool_feed(paths) -> None:
    pr, r = paths["paper_close_even"]
    timing = time_robot(pr, r, TimingSettings(mode=Mode.PAPER))
    v = pr.workcell.process.tool_feed
    for sg in timing.segments:
        if sg.kind == "transfer":
            assert sg.duration == pytest.approx(sg.piece.path.length / v, rel=1e-12)  # type: ignore[attr-defined]


def test_fast_mode_is_faster(paths) -> None:
    pr, r = paths["mrroc_m3"]
    paper = time_robot(pr, r, TimingSettings(mode=Mode.PAPER)).duration
    fast = time_robot(pr, r, TimingSettings(mode=Mode.FAST)).duration
    assert fast < paper / 2


def test_too_fast_feed_names_stroke_and_joint(paths) -> None:
    pr, r = paths["paper_sparse"]
    proc = dataclasses.replace(pr.workcell.process, tool_feed=20000.0)
    wc = dataclasses.replace(pr.workcell, process=proc)
    pr2 = dataclasses.replace(pr, workcell=wc)
    with pytest.raises(InfeasibleError) as e:
        time_robot(pr2, r, TimingSettings(mode=Mode.FAST))
    msg = str(e.value)
    assert msg.startswith(f"stroke of hole {pr.job.holes[0].id}: feed 20000 mm/s exceeds the fastest feasible")
    assert "joint J" in msg


def test_a_broken_trajectory_is_caught(paths) -> None:
    pr, r = paths["paper_close_uneven"]
    s = TimingSettings(mode=Mode.FAST)
    timing = time_robot(pr, r, s)
    traj = sample_trajectory(timing, s.period)
    bad_qd = traj.qd.copy()
    bad_qd[len(bad_qd) // 2, 0] = 10.0  # rad/s, far above J1's 170 deg/s
    broken = dataclasses.replace(traj, qd=bad_qd)
    checks = check_trajectory(pr, r, timing, broken, s)
    assert not checks.ok
    assert any("J1: velocity" in str(v) for v in checks.violations)


def test_jerk_is_not_read_over_two_samples_a_nanosecond_apart(paths) -> None:
    """Where one segment's rounded end falls a nanosecond after the next one's start, the two
    samples carry round-off alone (a 4-hole job's Ruckig transfer read 1.003 x its jerk limit and
    the plan was refused); the check reads jerk over wider pairs only, and still catches a real
    jump in acceleration there."""
    from coordplan.timing.checks import JERK_MIN_DT_S

    pr, r = paths["paper_close_uneven"]
    s = TimingSettings(mode=Mode.FAST)
    timing = time_robot(pr, r, s)
    k = next(i for i, sg in enumerate(timing.segments) if sg.method == "ruckig" and i > 0)
    starts, t = [], 0.0
    for i, sg in enumerate(timing.segments):
        starts.append(t - (0.8e-9 if i == k else 0.0))  # begins 0.8 ns before the one before it ends
        t = starts[-1] + sg.duration
    traj = sample_trajectory(timing, s.period, starts)
    m = np.where(traj.segment_of == k)[0]
    assert np.diff(traj.t[m]).min() < JERK_MIN_DT_S  # the nanosecond pair is there
    checks = check_trajectory(pr, r, timing, traj, s)
    assert checks.ok, checks.violations
    assert checks.max_jerk_ratio <= 1.0 + 1e-3
    qdd = traj.qdd.copy()
    qdd[m[len(m) // 2], 0] += 50.0  # rad/s^2: a step no jerk limit allows over one period
    assert any("jerk" in str(v) for v in check_trajectory(pr, r, timing, dataclasses.replace(traj, qdd=qdd), s).violations)


def test_waits_hold_still(paths) -> None:
    pr, r = paths["paper_close_even"]
    s = TimingSettings(mode=Mode.FAST)
    timing: RobotTiming = time_robot(pr, r, s)
    starts, t = [], 0.0
    for sg in timing.segments:
        starts.append(t)
        t += sg.duration + 1.0  # a one-second wait after every segment
    traj = sample_trajectory(timing, s.period, starts)
    waiting = traj.segment_of < 0
    assert waiting.any()
    assert np.abs(traj.qd[waiting]).max() == 0.0
    assert check_trajectory(pr, r, timing, traj, s).ok


def _random_move(rng: np.random.Generator, brake: bool) -> Any:
    """A random 6-DOF Ruckig move from rest (``brake``: starting above its velocity limit, so that
    Ruckig brakes first)."""
    import ruckig

    n = 6
    inp = ruckig.InputParameter(n)
    inp.current_position = rng.uniform(-2, 2, n).tolist()
    inp.target_position = rng.uniform(-2, 2, n).tolist()
    inp.max_velocity = rng.uniform(0.5, 2, n).tolist()
    inp.max_acceleration = rng.uniform(1, 5, n).tolist()
    inp.max_jerk = rng.uniform(5, 50, n).tolist()
    if brake:
        inp.current_velocity = (np.array(inp.max_velocity) * rng.uniform(1.1, 1.5, n)).tolist()
    traj = ruckig.Trajectory(n)
    assert ruckig.Ruckig(n).calculate(inp, traj) == ruckig.Result.Working
    return traj


def test_vectorised_ruckig_sampling_equals_at_time() -> None:
    """RuckigMove samples from Ruckig's profiles in numpy; the states equal Ruckig's own at_time
    (random moves, some starting faster than the limits so that Ruckig brakes first)."""

    from coordplan.timing.pieces import ruckig_states

    rng = np.random.default_rng(11)
    braked = 0
    for trial in range(30):
        traj = _random_move(rng, brake=trial % 3 == 0)
        t = np.concatenate([np.linspace(0.0, traj.duration, 501), [traj.duration * 1.1]])
        got = ruckig_states(traj, t)
        assert got is not None
        braked += any(p.brake.duration > 0 for p in traj.profiles[0])
        ref = [traj.at_time(float(x)) for x in t]
        for i in range(3):
            want = np.array([r[i] for r in ref])
            assert np.abs(got[i] - want).max() < 1e-9, (trial, i)
    assert braked >= 5  # the brake branch was exercised


def test_unbraked_ruckig_states_are_the_masked_ones_bit_for_bit() -> None:
    """The states of a DOF without a brake pre-trajectory, integrated for every time at once
    (issue 27), are the masked evaluation's, float for float, past the move's end too."""

    from coordplan.timing.pieces import _dof_states, _dof_states_unbraked

    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(20):
        traj = _random_move(rng, brake=False)
        t = np.concatenate([rng.uniform(0.0, traj.duration * 1.05, 2000), [0.0, traj.duration]])
        for prof in traj.profiles[0]:
            assert prof.brake.duration == 0
            for a, b in zip(_dof_states_unbraked(prof, t), _dof_states(prof, t)):
                assert np.array_equal(a, b)
            checked += 1
    assert checked == 120


def test_thinned_samples_stay_within_a_step() -> None:
    # The planner's clearance pre-checks keep samples no more than one step apart in any joint
    # (or one original sample apart); a move already that coarse keeps every sample.
    from coordplan.timing.clearance import thinned

    rng = np.random.default_rng(3)
    step = np.full(6, 0.008)
    for scale, dense in ((1e-4, True), (0.02, False)):
        Q = np.cumsum(rng.normal(0.0, scale, (5000, 6)), axis=0)
        k = thinned(Q, step)
        assert k[0] == 0 and k[-1] == len(Q) - 1 and np.all(np.diff(k) > 0)
        gap = (np.abs(np.diff(Q[k], axis=0)) / step).max(axis=1)
        one = np.diff(k) == 1
        assert np.all(gap[~one] <= 1.0 + 1e-12)
        assert (len(k) < len(Q) / 10) if dense else (len(k) == len(Q))


def test_a_slow_dip_into_the_sheet_is_caught_in_paper_mode(paths) -> None:
    # Paper mode's 5 mm/s moves are checked on thinned samples: a dip of the arm into the sheet
    # over two seconds of a transfer is still found, at its deepest point within a step.
    from coordplan.timing.clearance import ClearanceCheck

    pr, r = paths["paper_close_uneven"]
    s = TimingSettings(mode=Mode.PAPER)
    timing = time_robot(pr, r, s)
    traj = sample_trajectory(timing, s.period)
    assert check_trajectory(pr, r, timing, traj, s).ok
    k = next(i for i, sg in enumerate(timing.segments) if sg.kind == "transfer")
    idx = np.flatnonzero(traj.segment_of == k)
    mid = idx[len(idx) // 2]
    cc = ClearanceCheck(pr)
    low = None
    for d2 in np.linspace(0.01, 0.5, 50):  # J2 down until some body is 10 mm into the sheet
        q = traj.q[mid].copy()
        q[1] -= d2
        if cc.margins(q[None])[0][0] + pr.workcell.collision.clearance < -10.0:
            low = q
            break
    assert low is not None
    n = int(2.0 / s.period)  # two seconds down and up, smoothly
    w = np.sin(np.linspace(0.0, np.pi, n))[:, None]
    bad_q = traj.q.copy()
    bad_q[mid - n // 2: mid - n // 2 + n] = (1 - w) * traj.q[mid - n // 2: mid - n // 2 + n] + w * low
    checks = check_trajectory(pr, r, timing, dataclasses.replace(traj, q=bad_q), s)
    assert not checks.ok
    assert checks.min_clearance < -10.0 + 1.0  # the deepest point, found within 1 mm


def test_a_ruckig_move_pickles_as_its_inputs_and_comes_back_the_same() -> None:
    """A piece timed in a forked worker comes back by pickle (timing/robot.py's two halves): a
    Ruckig move is computed again from its inputs, the same duration and samples bit for bit; one
    without its inputs refuses to pickle rather than come back without its trajectory."""
    import pickle

    from coordplan.problem import load_workcell
    from coordplan.timing.pieces import RuckigMove, ruckig_move

    robot = load_workcell(Path(__file__).resolve().parent.parent / "problems" / "workcell_default.toml").robot
    for straight, minimum in ((False, None), (True, None), (False, 4.0)):
        mv = ruckig_move(robot, np.array(robot.home), np.array(robot.home) + [0.4, -0.3, 0.2, 0.5, -0.6, 0.7],
                         minimum_duration=minimum, straight=straight)
        back = pickle.loads(pickle.dumps(mv))
        t = np.linspace(0.0, mv.duration, 257)
        assert back.duration == mv.duration and back.inputs == mv.inputs
        for x, y in zip(mv.sample(t), back.sample(t)):
            assert np.array_equal(x, y)
    with pytest.raises(TypeError, match="without its inputs"):
        pickle.dumps(RuckigMove(mv.traj, mv.duration, None))
