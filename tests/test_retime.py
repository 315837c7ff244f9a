"""Issue 28, item 4: a timed piece that breaks a limit is timed again where it is made."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import toppra as ta

from coordplan.errors import InfeasibleError
from coordplan.problem import load_workcell
from coordplan.timing.paths import JointPath
from coordplan.timing.pieces import Chain, ConstantFeed, RampedFeed, RuckigInputs, ruckig_solve
from coordplan.timing.retime import check_piece, retime
from coordplan.timing.stroke import stroke_ramps
from coordplan.validator.motion import check_accelerations

PERIOD_S = 0.004
STEP_PERIODS = 2.0
FEED_MM_S = 5.0


@pytest.fixture(scope="module")
def robot():
    return load_workcell("problems/workcell_default.toml").robot


def _stroke(robot, dq_ds: float) -> Chain:
    """A 10 mm stroke down and straight back up whose J3 moves ``dq_ds`` rad per mm (no dwell)."""
    q0 = np.array(robot.home, dtype=float)
    s = np.linspace(0.0, 10.0, 5)
    q = np.tile(q0, (len(s), 1))
    q[:, 2] += dq_ds * s
    down = JointPath(s, q, ta.SplineInterpolator(s, q, bc_type="not-a-knot"), ())
    up = JointPath(s, q[::-1], ta.SplineInterpolator(s, q[::-1], bc_type="not-a-knot"), ())
    return Chain([ConstantFeed(down, FEED_MM_S), ConstantFeed(up, FEED_MM_S)])


def _validator_says(robot, piece) -> list:
    """The independent validator's acceleration rule on the piece sampled as a plan samples it
    (one segment, at rest 0.5 s before and after)."""
    T = piece.duration
    t = np.unique(np.round(np.concatenate([np.arange(-0.5, T + 0.5, PERIOD_S) + 0.0013, [0.0, T]]), 9))
    q = piece.sample(np.clip(t, 0.0, T))[0]
    plan = SimpleNamespace(robot=SimpleNamespace(acceleration_limits=list(robot.acceleration)),
                           segments=[SimpleNamespace(start_s=0.0, end_s=T)])
    return check_accelerations(plan, t, q)  # type: ignore[arg-type]


def test_bottom_reversal_within_the_stroke_ramp_rule_is_caught_and_ramped(robot) -> None:
    # J3's reversal at the bottom jumps by 2 * 0.0035 * 5 = 0.035 rad/s: under the 2-period step
    # the stroke-ramp rule lets through (0.042 rad/s), over the one period of the acceleration
    # limit a step inside a segment gets (0.021 rad/s): issue 28's "plan invalid: joint J3".
    piece = _stroke(robot, 0.0035)
    allowed = np.array(robot.acceleration) * PERIOD_S * STEP_PERIODS
    assert not stroke_ramps(robot, piece.parts[0].path, FEED_MM_S, allowed).any
    assert _validator_says(robot, piece), "the validator refuses the piece as first timed"
    first = check_piece(robot, piece, PERIOD_S, STEP_PERIODS)
    assert first.rule == "velocity step" and first.joint == 2
    r = retime(robot, piece, PERIOD_S, STEP_PERIODS, 4, 0.98, "stroke of hole H1")
    assert r.rounds >= 1 and r.ramps is not None and r.ramps.bottom
    assert check_piece(robot, r.piece, PERIOD_S, STEP_PERIODS).ok
    assert _validator_says(robot, r.piece) == []
    # The feed is the process's: every part still runs at 5 mm/s, with ramps, so it takes longer.
    assert all(isinstance(p, RampedFeed) and p.v == FEED_MM_S for p in r.piece.parts)
    assert r.piece.duration > piece.duration


def test_a_piece_within_the_limits_is_kept(robot) -> None:
    piece = _stroke(robot, 0.0005)
    r = retime(robot, piece, PERIOD_S, STEP_PERIODS, 4, 0.98, "stroke of hole H1")
    assert r.rounds == 0 and r.piece is piece


def test_a_ruckig_move_over_the_limits_is_timed_again_under_tighter_ones(robot) -> None:
    q0 = np.array(robot.home, dtype=float)
    over = 1.3  # a move computed against limits 30 % above the robot's
    inputs = RuckigInputs(tuple(q0), tuple(q0 + np.array([0.8, 0.3, -0.4, 0.5, 0.2, 0.1])),
                          tuple(over * v for v in robot.velocity), tuple(over * a for a in robot.acceleration),
                          tuple(robot.jerk))
    piece = ruckig_solve(inputs)
    first = check_piece(robot, piece, PERIOD_S, STEP_PERIODS)
    assert first.rule in ("velocity", "acceleration")
    r = retime(robot, piece, PERIOD_S, STEP_PERIODS, 4, 0.98, "transfer near hole H1")
    assert check_piece(robot, r.piece, PERIOD_S, STEP_PERIODS).ok
    _, qd, qdd = r.piece.sample(np.linspace(0.0, r.piece.duration, 2000))
    assert (np.abs(qd) <= np.array(robot.velocity) * (1 + 1e-6)).all()
    assert (np.abs(qdd) <= np.array(robot.acceleration) * (1 + 1e-6)).all()


def test_a_stroke_no_ramp_can_save_is_refused_naming_it(robot) -> None:
    # J3 at 40 rad/mm x 5 mm/s = 200 rad/s: over its speed limit at the feed itself.
    with pytest.raises(InfeasibleError, match="stroke of hole H9"):
        retime(robot, _stroke(robot, 40.0), PERIOD_S, STEP_PERIODS, 4, 0.98, "stroke of hole H9")


def test_a_transfer_ending_at_speed_is_slowed_until_its_end_step_keeps_the_trajectorys_rule(robot) -> None:
    """A paper-mode transfer at a 20 mm/s tool feed stops dead at its end: J3 at 0.0524 rad/s, 1.25
    x what the acceleration reaches in two periods (0.0419 rad/s). The chord rule allowed the
    step the time between chord midpoints as well, so it passed, and the trajectory's check (the
    end sample and the next segment's start a nanosecond apart) refused the whole plan. Now the
    piece check sees the end step and the retiming slows the transfer until it keeps it."""
    from coordplan.timing.pieces import Stretched

    q0 = np.array(robot.home, dtype=float)
    s = np.linspace(0.0, 40.0, 9)
    q = np.tile(q0, (len(s), 1))
    q[:, 2] += 0.0524 / 20.0 * s  # J3 rad per mm: 0.0524 rad/s at 20 mm/s
    piece = ConstantFeed(JointPath(s, q, ta.SplineInterpolator(s, q, bc_type="not-a-knot"), ()), 20.0)
    allowed = robot.acceleration[2] * PERIOD_S * STEP_PERIODS
    first = check_piece(robot, piece, PERIOD_S, STEP_PERIODS)
    assert first.rule == "velocity step" and first.joint == 2
    assert first.ratio == pytest.approx(0.0524 / allowed, rel=1e-3)
    r = retime(robot, piece, PERIOD_S, STEP_PERIODS, 4, 0.98, "transfer between holes K3 and K2")
    assert isinstance(r.piece, Stretched) and r.rounds >= 1 and check_piece(robot, r.piece, PERIOD_S, STEP_PERIODS).ok
    _, qd, _ = r.piece.sample(np.array([0.0, r.piece.duration]))
    assert np.abs(qd[:, 2]).max() <= allowed * (1 + 1e-6)
    # Its law is one the plan file holds (a stretched feed: the plan model refused it, a traceback
    # of pydantic's) and rebuilds to the same motion.
    from pydantic import TypeAdapter

    from coordplan.planfile.laws import MotionLaw
    from coordplan.timing.motion import describe, rebuild

    law = TypeAdapter(MotionLaw).validate_python(describe(r.piece))
    again = rebuild(law.model_dump())
    tt = np.linspace(0.0, r.piece.duration, 50)
    assert np.abs(again.sample(tt)[0] - r.piece.sample(tt)[0]).max() < 1e-9


def test_a_toppra_piece_is_checked_between_the_controller_phases(robot) -> None:
    """The piece check sees a TOPP-RA piece's acceleration peak wherever it falls: its samples
    (four controller phases, each grid interval's ends and inside, the path's knots) reach the peak of a 50 us
    sampling within 0.2 %, where the four phases alone fall short of it on some of these paths
    (stop 39: a home move's J3 peaked at 1.005 x its limit between them, and the trajectory's
    check refused the whole plan)."""
    from coordplan.timing.paths import configuration_path
    from coordplan.timing.pieces import toppra_move
    from coordplan.timing.retime import _grid_times

    rng = np.random.default_rng(39)
    amax = np.array(robot.acceleration)
    short = 0
    for _ in range(3):
        Q = np.array(robot.home) + np.cumsum(rng.normal(0.0, 0.08, size=(40, 6)), axis=0)
        piece = toppra_move(robot, configuration_path(Q), 4, 0.98)
        T = piece.duration
        dense = np.abs(piece.sample(np.linspace(0.0, T, int(T / 5e-5) + 1))[2]) / amax
        phases = np.concatenate([np.arange(k * PERIOD_S / 4, T, PERIOD_S) for k in range(4)])
        seen = np.abs(piece.sample(np.concatenate([phases, _grid_times(piece)]))[2]) / amax
        assert seen.max() >= dense.max() * (1 - 2e-3)
        short += int(np.abs(piece.sample(phases)[2]).max() < (dense * amax).max() * (1 - 2e-3))
    assert short >= 1  # the grid's own samples are what catches the peak on some path


def test_the_largest_ratio_is_argmax_over_the_stacked_ratios() -> None:
    """The piece check's largest |x| / limit, its row and joint, taken part by part, is the
    row-major argmax of the stacked ratios, ties included: seeded arrays where joints 0 and 4 share
    the smallest limit and a copied column (ties across joints), rows repeated (ties across rows,
    also across the two parts), and the cases two reviews (helper-22, helper-23) built against a
    same-row tie taken at the last joint, a row order ignored across joints and a part read
    column by column."""
    from coordplan.timing.retime import _largest_ratio

    def argmax(parts, lim):
        r = np.abs(np.vstack(parts)) / lim
        i, j = np.unravel_index(int(np.argmax(r)), r.shape)
        return float(r[i, j]), int(i), int(j)

    rng = np.random.default_rng(48)
    lim = np.array([0.5, 2.0, 1.0, 4.0, 0.5, 3.0])
    ties = {"joints": 0, "rows": 0}
    for trial in range(300):
        a, b = (rng.normal(size=(int(rng.integers(0, 40)), 6)) for _ in range(2))
        if trial % 3 == 0 and len(a) > 3:
            a[:, 4] = a[:, 0]  # the same ratio on joints 0 and 4 in every row
        if trial % 2 == 0 and len(a) > 3:  # the row holding a's largest ratio, again later
            a[-1] = a[int(np.argmax((np.abs(a) / lim).max(axis=1)))]
        if trial % 5 == 0 and len(a):
            b = np.vstack([b, -a[:1]])  # the second part may hold the same extreme
        parts = (a, b)
        if not len(a) + len(b):
            continue
        want = argmax(parts, lim)
        r = np.abs(np.vstack(parts)) / lim
        top = np.argwhere(r == want[0])
        ties["joints"] += int(len(set(top[:, 1])) > 1)
        ties["rows"] += int(len(set(top[:, 0])) > 1)
        assert _largest_ratio(parts, lim) == want
    assert ties["joints"] > 10 and ties["rows"] > 10, ties
    one = np.ones(6)
    for parts in ((np.array([[0.0] * 6, [1, 0, 0, 0, 1, 0]]), np.array([[1.0, 0, 0, 0, 0, 0]])),
                  (np.array([[0.0] * 6, [0, 0, 0, 0, 1, 0]]), np.array([[1.0, 0, 0, 0, 0, 0]])),
                  # a later row's lower joint within one part (a second review's, helper-23:
                  # column-major order within a part passed every case above)
                  (np.array([[0, 0, 0, 0, 1.0, 0], [1.0, 0, 0, 0, 0, 0]]), np.zeros((0, 6)))):
        assert _largest_ratio(parts, one) == argmax(parts, one)
    # Infinities and NaNs (argmax takes the first NaN for the largest), in either part.
    for a_bad, b_bad in (((3, 2), None), (None, (0, 5)), ((1, 1), (0, 0)), ((4, 3), (2, 2))):
        a, b = rng.normal(size=(6, 6)), rng.normal(size=(4, 6))
        a[0, 1], b[3, 4] = np.inf, -np.inf
        for x, at in ((a, a_bad), (b, b_bad)):
            if at is not None:
                x[at] = np.nan
        got, want = _largest_ratio((a, b), lim), argmax((a, b), lim)
        assert got[1:] == want[1:] and (got[0] == want[0] or (np.isnan(got[0]) and np.isnan(want[0]))), (got, want)
