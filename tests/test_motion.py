"""Segments' motion laws (coordplan/timing/motion.py): every piece kind written as plain data and
rebuilt, TOPP-RA's output evaluated in numpy, the derivatives against finite differences, the
segment ownership at shared instants and waits, and a planned job's samples reproduced from its
plan.json alone."""

from __future__ import annotations

import json

import numpy as np
import plans
import pytest

from coordplan.timing.motion import (
    REPRODUCE_TOL,
    ConstAccelPath,
    MotionError,
    describe,
    motion_sampler,
    rebuild,
    reproduction_error,
)
from coordplan.timing.paths import JointPath, configuration_path
from coordplan.timing.pieces import (
    Chain,
    ConstantFeed,
    Hold,
    RampedFeed,
    Stretched,
    ruckig_move,
    toppra_instance,
    toppra_move,
)

#: A rebuilt piece against the original at the same times [rad, rad/s, rad/s^2]: the law's numbers
#: are rounded (LAW_DIGITS), which TOPP-RA's grid times amplify (measured here with 1e-9, before
#: stop 42: up to 2.1e-9 rad, 2.7e-8 rad/s, 8.4e-7 rad/s^2, all on the TOPP-RA piece).
REBUILT = (1e-8, 1e-6, 1e-5)
#: ConstAccelPath against TOPP-RA's own evaluation (same formulas, numpy against Python floats).
SAME_FORMULAS = 1e-10
#: Central differences with h = 1e-5 s on motions with jerks below ~1e3 rad/s^3: truncation
#: ~ h^2 * 1e3 / 6, round-off ~ 1e-16 / h [rad/s] (measured: 4.2e-9 rad/s).
FD = 1e-6
#: qdd from differences of qd [rad/s^2]: across one of Ruckig's jerk switches (the acceleration has
#: a kink there) the difference is off by up to h * |jerk step| / 4 = 1e-5 * 2 * 105 / 4 = 5e-4
#: (measured: 1.2e-4 next to one; 4.6e-8 elsewhere).
FD_QDD = 1e-3


def _path(seed: int, n: int = 7) -> JointPath:
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.uniform(-0.15, 0.15, size=(n, 6)), axis=0) + np.array([3.1, 0.1, -1.4, 0.0, 0.3, 0.0])
    return configuration_path(q)


def _pieces(robot) -> dict[str, object]:
    down, up = _path(1), _path(2)
    tp = toppra_move(robot, _path(3), 20, 1.0)
    return {
        "constant feed": ConstantFeed(down, 0.05),
        "ramped feed": RampedFeed(down, 0.05, 0.5, True, False),
        "hold": Hold(down.q[-1], 0.5),
        "chain": Chain([RampedFeed(down, 0.05, 0.5, True, True), Hold(down.q[-1], 0.25), ConstantFeed(up, 0.05)]),
        "toppra": tp,
        "stretched toppra": Stretched(tp, tp.duration * 1.7),
        "ruckig": ruckig_move(robot, down.q[0], up.q[-1]),
        "ruckig, phase, minimum duration": ruckig_move(robot, down.q[0], up.q[-1], minimum_duration=4.0,
                                                       straight=True),
    }


def test_every_piece_kind_is_written_and_rebuilt(workcell) -> None:
    """describe -> JSON -> rebuild gives the same motion at random times, every piece kind."""
    rng = np.random.default_rng(7)
    for name, piece in _pieces(workcell.robot).items():
        law = json.loads(json.dumps(describe(piece)))
        again = rebuild(law)
        assert abs(again.duration - piece.duration) <= 1e-8, name  # type: ignore[attr-defined]
        t = np.sort(rng.uniform(0.0, piece.duration, 200))  # type: ignore[attr-defined]
        for k, (a, b) in enumerate(zip(piece.sample(t), again.sample(t))):  # type: ignore[attr-defined]
            assert np.abs(a - b).max() <= REBUILT[k], (name, k, np.abs(a - b).max())


def test_const_accel_path_is_toppras_parametrisation(workcell) -> None:
    inst = toppra_instance(workcell.robot, _path(4), 20)
    traj = inst.compute_trajectory(0.0, 0.0)
    mine = ConstAccelPath(inst.path, np.asarray(inst.problem_data.gridpoints), np.asarray(inst.problem_data.sd_vec))
    t = np.linspace(0.0, traj.duration, 777)
    assert abs(mine.times[-1] - traj.duration) <= SAME_FORMULAS
    for order in (0, 1, 2):
        assert np.abs(mine(t, order) - traj(t, order)).max() <= SAME_FORMULAS * 10 ** order, order


def test_a_toppra_piece_samples_as_toppra_would(workcell) -> None:
    """ToppraPath.sample evaluates TOPP-RA's parametrisation with numpy (stop 40: toppra's own
    loops over the times in Python); against toppra's own trajectory object, every order."""
    piece = toppra_move(workcell.robot, _path(4), 20, 0.98)
    t = np.linspace(-0.1, piece.duration + 0.1, 911)  # the ends clipped, as the piece rests there
    tc = np.clip(t, 0.0, piece.duration)
    for order, x in enumerate(piece.sample(t)):
        assert np.abs(x - piece.traj(tc, order)).max() <= SAME_FORMULAS * 10 ** order, order  # type: ignore[operator]


def test_rebuilt_derivatives_match_finite_differences(workcell) -> None:
    """qd and qdd of every rebuilt piece against central differences of q and qd, away from the
    instants where the law's acceleration jumps (TOPP-RA's grid points, ramp ends, part joins)."""
    from coordplan.timing.motion import switch_times

    h = 1e-5
    rng = np.random.default_rng(11)
    for name, piece in _pieces(workcell.robot).items():
        p = rebuild(describe(piece))
        sw = np.asarray(switch_times(p) + [0.0, p.duration])
        t = rng.uniform(2 * h, p.duration - 2 * h, 400)
        t = t[np.min(np.abs(t[:, None] - sw[None, :]), axis=1) > 2 * h]
        q_plus, qd_plus, _ = p.sample(t + h)
        q_minus, qd_minus, _ = p.sample(t - h)
        _, qd, qdd = p.sample(t)
        assert np.abs((q_plus - q_minus) / (2 * h) - qd).max() <= FD, name
        assert np.abs((qd_plus - qd_minus) / (2 * h) - qdd).max() <= FD_QDD, name


def test_shared_instants_and_waits(workcell) -> None:
    """At a shared instant the later segment's state; from a segment's end to the next start the
    robot stands at the end, at rest (the end instant included)."""
    a = ConstantFeed(_path(5), 0.05)  # ends at the feed: an instant stop
    b = ConstantFeed(configuration_path(a.path.q[::-1]), 0.05)  # back along the same configurations
    da = a.duration
    ms = motion_sampler([(0.0, da, describe(a)), (da, 2 * da, describe(b)), (2 * da + 1.0, 3 * da + 1.0, describe(a))])
    q, qd, _ = ms(np.array([da, 2 * da, 2 * da + 0.5, 2 * da + 1.0]))
    assert np.abs(q[0] - b.sample(np.array([0.0]))[0][0]).max() <= 1e-9
    assert np.abs(qd[0] - b.sample(np.array([0.0]))[1][0]).max() <= 1e-9  # b's start, moving
    assert np.abs(qd[1]).max() == 0.0 and np.abs(qd[2]).max() == 0.0  # b's end and the wait: at rest
    assert np.abs(q[2] - b.path.q[-1]).max() <= 1e-9
    assert np.abs(qd[3]).max() > 0  # the third segment starts at the feed


@pytest.mark.parametrize("law, message", [
    ({"law": "spline"}, r"segments\[0\]\.motion: law = 'spline': unknown"),
    ({"law": "feed", "path": {"s": [0.0, 1.0, 0.5], "q": [[0.0] * 6] * 3, "spline": "natural"},
      "feed_mm_s": 5.0, "ramp_mm_s2": None, "ramp_in": False, "ramp_out": False},
     r"segments\[0\]\.motion: path: s \(3 values\) must increase"),
    ({"law": "toppra", "path": {"s": [0.0, 1.0], "q": [[0.0] * 6, [0.1] * 6], "spline": "natural"},
      "gridpoints": [0.0, 0.5, 1.0], "velocities": [0.0, 0.0, 0.0], "duration_s": 1.0},
     r"segments\[0\]\.motion: toppra: .*never two zeros in a row"),
    ({"law": "hold", "duration_s": 1.0}, r"segments\[0\]\.motion: 'q'"),
    ({"law": "stretched", "duration_s": 0.0, "inner": {
        "law": "toppra", "path": {"s": [0.0, 1.0], "q": [[0.0] * 6, [0.1] * 6], "spline": "natural"},
        "gridpoints": [0.0, 1.0], "velocities": [0.0, 1.0], "duration_s": 2.0}},
     r"segments\[0\]\.motion: stretched: duration_s = 0.0 .* must be > 0"),
    ({"law": "feed", "path": {"s": [0.0, 1.0], "q": [[0.0] * 6, [0.1] * 6], "spline": "natural"},
      "feed_mm_s": 5.0, "ramp_mm_s2": 1.0, "ramp_in": True, "ramp_out": False},
     r"segments\[0\]\.motion: feed: its ramps need 12.5 mm, longer than the path's 1 mm"),
])
def test_a_broken_law_is_refused_by_segment(law: dict, message: str) -> None:
    with pytest.raises(MotionError, match=message):
        motion_sampler([(0.0, 1.0, law)])


@pytest.fixture(scope="module")
def m3_fast():
    import coordplan.api

    # = coordplan.api.plan(PROBLEMS / "mrroc_m3.toml", mode="fast"): the same settings, the
    # session's shared plan (tests/plans.py).
    b = plans.bundle("mrroc_m3")
    return coordplan.api.Plan(b.plan, b)


def test_a_fast_plan_is_reproduced_from_its_plan_file(m3_fast, tmp_path) -> None:
    """mrroc_m3 in fast mode (TOPP-RA transfers and home moves, constant-feed strokes): every
    stored sample computed again from plan.json's segment laws alone, within REPRODUCE_TOL."""
    import coordplan.api

    m3_fast.write(tmp_path)
    plan = coordplan.api.load_plan(tmp_path / "plan.json").model
    segs = plan.segments or []
    assert segs and all(s.motion is not None for s in segs)
    assert {s.motion.law for s in segs if s.motion is not None} >= {"chain", "toppra"}
    ms = motion_sampler([(s.start_s, s.end_s, s.motion.model_dump()) for s in segs if s.motion is not None])
    tr = plan.samples()
    err, _ = reproduction_error(ms, tr["t"], tr["q"], tr["qd"], tr["qdd"])
    assert all(e <= tol for e, tol in zip(err, REPRODUCE_TOL)), err
    # Not a check that cannot fail: a feed 0.1 % off is seen.
    k0 = next(k for k, s in enumerate(segs) if s.motion is not None and s.motion.law == "chain")
    law = segs[k0].motion.model_dump()  # type: ignore[union-attr]
    law["parts"][0]["feed_mm_s"] *= 1.001
    broken = motion_sampler([(s.start_s, s.end_s, law if k == k0 else s.motion.model_dump())  # type: ignore[union-attr]
                             for k, s in enumerate(segs)])
    err2, _ = reproduction_error(broken, tr["t"], tr["q"], tr["qd"], tr["qdd"])
    assert err2[0] > REPRODUCE_TOL[0]


def test_the_planners_checks_hold_its_laws_to_its_samples(m3_fast) -> None:
    """The planner checks its own laws before a plan leaves (timing/checks.py: laws_reproduce):
    its plan passes; a TOPP-RA law with one path speed 1 % off is named by segment."""
    import dataclasses

    from coordplan.timing.checks import laws_reproduce

    traj = m3_fast.bundle.trajectory
    assert laws_reproduce(traj) == []
    k0 = next(k for k, r in enumerate(traj.segments) if r.motion is not None and r.motion["law"] == "toppra")
    law = json.loads(json.dumps(traj.segments[k0].motion))
    law["velocities"][len(law["velocities"]) // 2] *= 1.01
    rows = tuple(dataclasses.replace(r, motion=law) if k == k0 else r for k, r in enumerate(traj.segments))
    bad = laws_reproduce(dataclasses.replace(traj, segments=rows))
    assert bad and bad[0].what == f"segments[{k0}].motion", bad


def test_a_ruckig_law_ruckig_cannot_compute_is_refused_in_one_line() -> None:
    """A minimum duration beyond Ruckig's numerical limits: Ruckig returns a result code its Python
    enum does not list; the refusal names the segment and says what the code means."""
    law = {"law": "ruckig", "q_start": [0.0] * 6, "q_end": [0.1] * 6, "max_velocity_rad_s": [1.0] * 6,
           "max_acceleration_rad_s2": [1.0] * 6, "max_jerk_rad_s3": [10.0] * 6, "synchronization": "time",
           "minimum_duration_s": 1e12, "duration_s": 1.0}
    with pytest.raises(MotionError, match=r"segments\[0\]\.motion: Ruckig: the trajectory's duration exceeds"):
        motion_sampler([(0.0, 1.0, law)])


def test_a_law_that_computes_nan_is_as_far_off_as_can_be() -> None:
    """NaN compares false with every tolerance: a law computing NaN must not pass for one that
    reproduces the samples."""
    from coordplan.timing.motion import MotionSampler, TimedLaw

    class NanPiece:
        duration = 1.0

        def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return tuple(np.full((len(t), 6), np.nan) for _ in range(3))  # type: ignore[return-value]

    t = np.linspace(0.0, 1.0, 11)
    err, _ = reproduction_error(MotionSampler([TimedLaw(0.0, 1.0, NanPiece())]), t, *(np.zeros((11, 6)),) * 3)
    assert err[0] == np.inf


def test_qdd_is_reproduced_to_a_share_of_itself_beside_the_absolute_tolerance() -> None:
    """TOPP-RA's path accelerations come from path speeds rounded to 1e-9, so a large qdd is
    reproduced to a share of itself (a rotated sheet's transfer: 1.04e-4 rad/s^2 at 2.58 rad/s^2
    was refused as 'plan invalid'). A law 5e-5 of 10 rad/s^2 off passes; 3e-4 of it does not; a
    small qdd is still held to the absolute 1e-4 rad/s^2."""
    from coordplan.timing.motion import REPRODUCE_QDD_REL, REPRODUCE_TOL, MotionSampler, TimedLaw

    class Piece:
        duration = 1.0

        def __init__(self, qdd: float) -> None:
            self.qdd = qdd

        def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            z = np.zeros((len(t), 6))
            return z, z, np.full((len(t), 6), self.qdd)

    t = np.linspace(0.1, 0.9, 9)
    z = np.zeros((9, 6))
    for stored, law, ok in ((10.0, 10.0 * (1 + 5e-5), True), (10.0, 10.0 * (1 + 3e-4), False),
                            (0.01, 0.01 + 5e-5, True), (0.01, 0.01 + 2e-4, False)):
        err, _ = reproduction_error(MotionSampler([TimedLaw(0.0, 1.0, Piece(law))]), t, z, z, np.full((9, 6), stored))
        assert (err[2] <= REPRODUCE_TOL[2]) == ok, (stored, law, err[2])
    assert REPRODUCE_QDD_REL * 10.0 > 5e-5 * 10.0


def test_a_densely_knotted_toppra_law_reproduces_its_accelerations(workcell, monkeypatch) -> None:
    """A fast TOPP-RA path through knots a few milliradians apart (r039 of random_jobs.py's seed
    42: knots 0.0064 apart, J6's qdd 4.8e-4 rad/s^2 off its samples with the laws at 1e-9, and the
    plan refused "plan invalid"): the spline's acceleration amplifies the knots' rounding by the
    inverse square of their spacing. Its law, written and read back as JSON, passes the planner's
    own rule (``reproduction_error`` against REPRODUCE_TOL, its share of qdd included, as
    ``laws_reproduce`` applies it); the same law at 1e-9 does not."""
    import coordplan.timing.motion as motion
    from coordplan.timing.motion import MotionSampler, TimedLaw

    rng = np.random.default_rng(42)
    steps = 0.006 + 0.002 * rng.random((150, 6))  # knots 6-8 mrad apart per joint, a smooth bend
    q = np.array([3.1, 0.1, -1.4, 0.0, 0.3, 0.0]) + np.cumsum(steps * np.cos(np.linspace(0, 3, 150))[:, None], axis=0)
    # (measured: qdd beyond the rule by 0 at 1e-12, 6.3e-5 at 1e-10, 4.8e-4 at 1e-9; the piece
    # lasts 4.1 s, |qdd| up to 6.1 rad/s^2)
    piece = toppra_move(workcell.robot, configuration_path(q), 20, 1.0)
    T = float(piece.duration)
    t = np.linspace(0.0, T, 4001)[1:-1]
    samples = piece.sample(t)

    def qdd_error() -> float:
        again = rebuild(json.loads(json.dumps(describe(piece))))
        return reproduction_error(MotionSampler([TimedLaw(0.0, T, again)]), t, *samples)[0][2]

    assert qdd_error() <= REPRODUCE_TOL[2]
    monkeypatch.setattr(motion, "LAW_DIGITS", 9)
    assert qdd_error() > REPRODUCE_TOL[2]  # the rounding before stop 42: refused by the same rule
