"""Controller exports (coordplan.export): ROS 2 JointTrajectory YAML, COMAU PDL2, CSV, resampling.

The input is a synthetic but realistic drilling trajectory: quintic rest-to-rest joint moves
from home to three holes and back, strokes at constant joint speed (down 1.5 s, up 1.5 s: 7.5 mm
at 5 mm/s), one stroke with a 0.5 s dwell, one 0.75 s wait of the time plan, sampled every 4 ms
with every segment boundary a sample, as the planner samples it.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from coordplan.errors import CoordplanError
from coordplan.export import (
    CSV_COLUMNS,
    URDF_JOINT_NAMES,
    AxisMap,
    ExportError,
    ExportSegment,
    ExportTrajectory,
    duration_msg,
    hermite_sampler,
    read_csv,
    read_pdl2,
    read_ros2_yaml,
    resample,
    resample_trajectory,
    subsample,
    to_csv,
    to_pdl2,
    to_ros2_yaml,
    uniform_grid,
)

#: ROS 2 round trip, positions [rad]: issue 17's bar (1e-6 rad); repr floats make it exact.
ROS_POSITION_RAD = 1e-6
#: ROS 2 round trip, times [s]: Duration resolves 1 ns; rounding to the nearest leaves 0.5 ns.
ROS_TIME_S = 1e-9
#: PDL2 targets [deg]: issue 17's bar (1e-3 deg); written with 6 decimals (5e-7 deg rounding).
PDL2_DEG = 1e-3
#: PDL2 planned times read from comments [s]: written with 9 decimals.
PDL2_TIME_S = 1e-9
#: CSV round trip [rad, s]: repr floats read back exactly; the bar is 1e-9.
CSV_TOL = 1e-9
#: Quintic Hermite interpolation of a quintic [rad]: exact up to round-off of O(1) values.
HERMITE_RAD = 1e-9

PERIOD_S = 0.004
FEED_MM_S = 5.0
STROKE_DOWN_S = 1.5
HOME_DEG = np.array([180.0, 0.0, -90.0, 0.0, 0.0, 0.0])
#: Approach configurations of the three holes [deg] (plausible NS16 drilling poses: wrist down).
APPROACH_DEG = {
    "H1": np.array([140.0, 35.0, -80.0, 0.0, 45.0, 140.0]),
    "H2": np.array([155.0, 30.0, -85.0, 2.0, 55.0, 150.0]),
    "H3": np.array([200.0, 40.0, -75.0, -3.0, 35.0, 200.0]),
}
#: Joint rates of each stroke [deg/s] (constant joint speed: a 7.5 mm straight stroke is nearly
#: straight in joint space too).
STROKE_RATE_DEG_S = np.array([0.0, 0.35, -0.5, 0.0, 0.15, 0.0])


def _quintic(q0: np.ndarray, q1: np.ndarray, T: float, tau: np.ndarray):
    s = tau / T
    b = 10 * s**3 - 15 * s**4 + 6 * s**5
    bd = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    bdd = (60 * s - 180 * s**2 + 120 * s**3) / T**2
    d = q1 - q0
    return q0 + np.outer(b, d), np.outer(bd, d), np.outer(bdd, d)


def _local_times(T: float) -> np.ndarray:
    return np.linspace(0.0, T, int(round(T / PERIOD_S)) + 1)


def build_trajectory(dwell_hole: str = "H2", wait_before: str = "H3", wait_s: float = 0.75):
    """(ExportTrajectory, dict of stroke info) for home -> H1 -> H2 -> H3 -> home."""
    ts, qs, qds, qdds, segs, info = [], [], [], [], [], {}
    t0 = 0.0

    def put(tau, q, qd, qdd, first: bool):
        sl = slice(0 if first else 1, None)
        ts.append(t0 + tau[sl])
        qs.append(q[sl])
        qds.append(qd[sl])
        qdds.append(qdd[sl])

    def move(q0, q1, T, kind, hole, first=False):
        nonlocal t0
        tau = _local_times(T)
        put(tau, *_quintic(q0, q1, T, tau), first)
        segs.append(ExportSegment(kind, hole, t0, t0 + T, "ruckig"))
        t0 += T

    def wait(q, T):
        nonlocal t0
        tau = _local_times(T)
        n = len(tau)
        put(tau, np.tile(q, (n, 1)), np.zeros((n, 6)), np.zeros((n, 6)), False)
        t0 += T

    def stroke(qa, hole, dwell):
        nonlocal t0
        rate = np.radians(STROKE_RATE_DEG_S)
        tau = _local_times(STROKE_DOWN_S)
        down = qa + np.outer(tau, rate)
        n = len(tau)
        put(tau, down, np.tile(rate, (n, 1)), np.zeros((n, 6)), False)
        bottom_t = t0 + STROKE_DOWN_S
        qb = down[-1]
        start = t0
        t0 += STROKE_DOWN_S
        if dwell > 0:
            wait(qb, dwell)
        tau = _local_times(STROKE_DOWN_S)
        put(tau, qb - np.outer(tau, rate), np.tile(-rate, (n, 1)), np.zeros((n, 6)), False)
        t0 += STROKE_DOWN_S
        segs.append(ExportSegment("stroke", hole, start, t0, "constant feed"))
        info[hole] = {"start": start, "bottom": bottom_t, "end": t0, "q_start": qa, "q_bottom": qb}

    home = np.radians(HOME_DEG)
    qa = {h: np.radians(v) for h, v in APPROACH_DEG.items()}
    move(home, qa["H1"], 2.4, "home-move", "", first=True)
    stroke(qa["H1"], "H1", 0.5 if dwell_hole == "H1" else 0.0)
    move(qa["H1"], qa["H2"], 1.6, "transfer", "H1")
    stroke(qa["H2"], "H2", 0.5 if dwell_hole == "H2" else 0.0)
    move(qa["H2"], qa["H3"], 2.8, "transfer", "H2")
    if wait_before == "H3" and wait_s > 0:
        wait(qa["H3"], wait_s)
    stroke(qa["H3"], "H3", 0.0)
    move(qa["H3"], home, 3.0, "home-move", "")
    # Waits are gaps between segments: the stroke after a wait starts when the wait ends.
    traj = ExportTrajectory(URDF_JOINT_NAMES, np.concatenate(ts), np.vstack(qs), np.vstack(qds),
                            np.vstack(qdds), tuple(segs), FEED_MM_S, "drill_test", "problems/test.toml",
                            "0.1.0")
    return traj, info


@pytest.fixture(scope="module")
def traj_info():
    return build_trajectory()


@pytest.fixture(scope="module")
def traj(traj_info):
    return traj_info[0]


# ------------------------------------------------------------------------------------ the model


def test_synthetic_trajectory_is_what_the_tests_assume(traj, traj_info):
    _, info = traj_info
    kinds = [s.kind for s in traj.segments]
    assert kinds == ["home-move", "stroke", "transfer", "stroke", "transfer", "stroke", "home-move"]
    # The wait before H3 is a gap between the transfer and the stroke.
    assert traj.segments[5].start_s - traj.segments[4].end_s == pytest.approx(0.75, abs=1e-12)
    for k, s in enumerate(traj.segments):
        if s.kind == "stroke":
            assert traj.t[traj.bottom_index(k)] == pytest.approx(info[s.hole_id]["bottom"], abs=1e-12)
    assert traj.dwell_s(3) == pytest.approx(0.5, abs=1e-12)
    assert traj.dwell_s(1) == 0.0
    assert not traj.q.flags.writeable


def _one_line_error(excinfo) -> str:
    msg = str(excinfo.value)
    assert isinstance(excinfo.value, CoordplanError)
    assert "\n" not in msg and msg.strip() == msg
    return msg


def _kwargs(traj: ExportTrajectory, **change):
    kw = dict(joint_names=traj.joint_names, t=traj.t, q=traj.q, qd=traj.qd, qdd=traj.qdd,
              segments=traj.segments, tool_feed_mm_s=traj.tool_feed_mm_s, program_name=traj.program_name)
    kw.update(change)
    return kw


def test_empty_segments_refused(traj):
    with pytest.raises(ExportError) as e:
        ExportTrajectory(**_kwargs(traj, segments=()))
    assert _one_line_error(e) == "segments = (): the segment list is empty"


@pytest.mark.parametrize("name", ["q", "qd", "qdd"])
def test_nan_samples_refused(traj, name):
    a = np.array(getattr(traj, name))
    a[17, 2] = np.nan
    with pytest.raises(ExportError) as e:
        ExportTrajectory(**_kwargs(traj, **{name: a}))
    assert _one_line_error(e) == f"{name}[17, 2] = nan: must be finite (not NaN or infinite)"


def test_nan_time_and_feed_refused(traj):
    t = np.array(traj.t)
    t[5] = np.nan
    with pytest.raises(ExportError) as e:
        ExportTrajectory(**_kwargs(traj, t=t))
    assert "t[5] = nan" in _one_line_error(e)
    with pytest.raises(ExportError) as e:
        ExportTrajectory(**_kwargs(traj, tool_feed_mm_s=float("nan")))
    assert _one_line_error(e) == "tool_feed_mm_s = nan: must be finite (not NaN or infinite)"
    with pytest.raises(ExportError) as e:
        ExportSegment("stroke", "H1", 0.0, float("nan"))
    assert _one_line_error(e) == "end_s = nan: must be finite (not NaN or infinite)"


def test_bad_segment_tables_refused(traj):
    segs = list(traj.segments)
    cases = {
        "not covering the start": [ExportSegment("home-move", "", 0.2, segs[0].end_s, "ruckig"), *segs[1:]],
        "not covering the end": segs[:-1],
        "overlap": [segs[0], ExportSegment("stroke", "H1", segs[1].start_s - 0.1, segs[1].end_s), *segs[2:]],
        "boundary between samples": [ExportSegment("home-move", "", 0.0, segs[0].end_s - 0.001), *segs[1:]],
    }
    expected = {
        "not covering the start": "segments[0].start_s = 0.2: must equal the first sample time 0.0",
        "not covering the end": "segments[5].end_s",
        "overlap": "segments[1].start_s",
        "boundary between samples": "is not a sample time",
    }
    for case, table in cases.items():
        with pytest.raises(ExportError) as e:
            ExportTrajectory(**_kwargs(traj, segments=tuple(table)))
        assert expected[case] in _one_line_error(e), case
    with pytest.raises(ExportError) as e:
        ExportSegment("stroke", "", 1.0, 2.0)
    assert _one_line_error(e) == "hole_id = '': a stroke must name its hole"
    with pytest.raises(ExportError) as e:
        ExportSegment("drill", "H1", 1.0, 2.0)
    assert "kind = 'drill': must be one of home-move, transfer, stroke" == _one_line_error(e)
    with pytest.raises(ExportError) as e:
        ExportSegment("transfer", "H1", 2.0, 2.0)
    assert "end_s = 2.0: must be > start_s = 2.0" == _one_line_error(e)


def test_bad_sample_arrays_refused(traj):
    with pytest.raises(ExportError) as e:
        ExportTrajectory(**_kwargs(traj, q=traj.q[:, :5]))
    assert "q = 'shape" in _one_line_error(e)
    t = np.array(traj.t)
    t[10] = t[9]
    with pytest.raises(ExportError) as e:
        ExportTrajectory(**_kwargs(traj, t=t))
    assert "t[10]" in _one_line_error(e) and "times must increase" in str(e.value)
    with pytest.raises(ExportError) as e:
        ExportTrajectory(**_kwargs(traj, t=traj.t + 1.0))
    assert "t[0] = 1.0: the trajectory must start at t = 0 s" == _one_line_error(e)
    with pytest.raises(ExportError) as e:
        ExportTrajectory(**_kwargs(traj, joint_names=("joint1",) * 6))
    assert "names must be distinct" in _one_line_error(e)


# ----------------------------------------------------------------------------------------- ROS 2


def test_ros2_yaml_has_the_message_structure(traj):
    text = to_ros2_yaml(traj)
    # libyaml's parser where PyYAML has it (the same safe constructor and resolver as safe_load:
    # the same types) on the 5014 points; pure-Python safe_load took 7.3 s of them, this 1.7 s.
    doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))  # noqa: S506 - a safe loader
    assert set(doc) == {"joint_trajectory", "coordplan_export"}
    msg = doc["joint_trajectory"]
    assert set(msg) == {"header", "joint_names", "points"}
    assert msg["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "world"}
    assert msg["joint_names"] == ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]
    assert len(msg["points"]) == len(traj.t)
    for p in msg["points"]:
        assert set(p) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
        for key in ("positions", "velocities", "accelerations"):
            assert len(p[key]) == 6 and all(type(x) is float for x in p[key])
        assert p["effort"] == []
        d = p["time_from_start"]
        assert set(d) == {"sec", "nanosec"}
        assert type(d["sec"]) is int and type(d["nanosec"]) is int
        assert 0 <= d["nanosec"] < 1_000_000_000 and 0 <= d["sec"] < 2**31
    ns = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in msg["points"]]
    assert ns[0] == 0 and all(b > a for a, b in zip(ns, ns[1:]))
    # The first point is the start state.
    assert msg["points"][0]["positions"] == list(traj.q[0])
    meta = doc["coordplan_export"]
    assert meta["tool_feed_mm_s"] == FEED_MM_S
    assert [s["kind"] for s in meta["segments"]] == [s.kind for s in traj.segments]


def test_ros2_round_trip(traj):
    back = read_ros2_yaml(to_ros2_yaml(traj))
    assert back.joint_names == traj.joint_names
    assert np.max(np.abs(back.q - traj.q)) <= ROS_POSITION_RAD
    assert np.max(np.abs(back.qd - traj.qd)) <= ROS_POSITION_RAD
    assert np.max(np.abs(back.qdd - traj.qdd)) <= ROS_POSITION_RAD
    assert np.max(np.abs(back.t - traj.t)) <= ROS_TIME_S


def test_ros2_floats_read_back_as_floats_also_in_yaml_1_1(traj):
    # PyYAML (YAML 1.1) reads "1e-05" as a string; the writer must add the dot. (A 20 Hz copy:
    # pure-Python safe_load is slow.)
    small = resample_trajectory(traj, 20.0)
    qd = np.array(small.qd)
    qd[1, :] = [1e-05, -3e-300, 1e16, 2.5e-7, -0.0, 123456789.125]
    t2 = ExportTrajectory(**_kwargs(small, qd=qd))
    doc = yaml.safe_load(to_ros2_yaml(t2))
    v = doc["joint_trajectory"]["points"][1]["velocities"]
    assert all(type(x) is float for x in v)
    assert v == list(qd[1])


def test_duration_rounding_never_overflows_nanosec():
    assert duration_msg(0.0) == (0, 0)
    assert duration_msg(1.7) == (1, 700_000_000)
    assert duration_msg(1.9999999999) == (2, 0)  # rounds up into the next second, not (1, 1e9)
    assert duration_msg(0.9999999996) == (1, 0)
    assert duration_msg(2.0000000004) == (2, 0)
    assert duration_msg(2**31 - 1.0) == (2**31 - 1, 0)
    for bad in (-1e-3, float("nan"), float("inf"), 2.0**31):
        with pytest.raises(ExportError):
            duration_msg(bad)


@given(st.floats(min_value=0.0, max_value=2.0e9, allow_nan=False, allow_infinity=False))
def test_duration_is_the_nearest_nanosecond(t):
    sec, ns = duration_msg(t)
    assert 0 <= ns < 1_000_000_000
    assert abs((sec * 10**9 + ns) - t * 1e9) <= 0.5 + 1e-6 * max(1.0, t)


def test_ros2_refuses_samples_closer_than_a_nanosecond(traj):
    t = np.array(traj.t)
    t[3] = t[2] + 4e-10
    segs = traj.segments
    t2 = ExportTrajectory(**_kwargs(traj, t=t, segments=segs))
    with pytest.raises(ExportError) as e:
        to_ros2_yaml(t2)
    assert "t[3]" in _one_line_error(e) and "within 1 ns" in str(e.value)


def test_ros2_reader_refuses_bad_files(traj):
    text = to_ros2_yaml(traj)
    with pytest.raises(ExportError) as e:
        read_ros2_yaml(text.replace("nanosec: 4000000}", "nanosec: 1000000000}", 1))
    assert _one_line_error(e) == "points[1].time_from_start.nanosec = 1000000000: must be in [0, 1e9)"
    with pytest.raises(ExportError) as e:
        read_ros2_yaml("points: [}", source="x.yaml")
    assert _one_line_error(e).startswith("x.yaml: yaml: not valid YAML")
    with pytest.raises(ExportError) as e:
        read_ros2_yaml("a: 1\n")
    assert "joint_trajectory: missing" in _one_line_error(e)


# ------------------------------------------------------------------------------------------ PDL2


def _structure(text: str) -> list[str]:
    code = [ln.split("--")[0].strip() for ln in text.splitlines()]
    return [c for c in code if c]


def test_pdl2_program_structure(traj):
    text = to_pdl2(traj)
    code = _structure(text)
    assert code[0] == "PROGRAM drill_test HOLD, PROG_ARM = 1"
    assert code[-1] == "END drill_test"
    i_var = code.index("VAR")
    i_routine = code.index("ROUTINE cp_set_targets")
    begins = [i for i, c in enumerate(code) if c == "BEGIN"]
    assert i_var < i_routine < begins[0] < code.index("END cp_set_targets") < begins[1]
    assert len(begins) == 2
    decl = [c for c in code[i_var + 1:i_routine]]
    assert decl and all(re.fullmatch(r"jp\d{4,} : JOINTPOS FOR ARM\[1\]", c) for c in decl)
    # Every declared target gets one JNT with six values; every target is moved to once.
    jnt = [c for c in code if c.startswith("JNT(")]
    assert len(jnt) == len(decl)
    moves = [c for c in code if c.startswith(("MOVE ", "MOVEFLY "))]
    assert len(moves) == len(decl)
    # Header: the controller generation and the loud joint-angle assumption.
    head = text.split("\nVAR\n")[0]
    assert "TARGET CONTROLLER: COMAU C5G" in head
    assert "JOINT ANGLES" in head and "have NOT been checked" in head
    assert "$TOOL must be the drill TCP" in head
    assert all(len(ln) <= 110 for ln in text.splitlines())


def test_pdl2_one_comment_per_hole(traj):
    text = to_pdl2(traj)
    hole_comments = re.findall(r"^\s*-- hole (\S+):", text, flags=re.M)
    strokes = [s.hole_id for s in traj.segments if s.kind == "stroke"]
    assert hole_comments == strokes
    assert read_pdl2(text).holes == tuple(strokes)


def test_pdl2_strokes_round_trip(traj, traj_info):
    _, info = traj_info
    prog = read_pdl2(to_pdl2(traj))
    targets = list(prog.targets)
    feed_m_s = FEED_MM_S / 1000
    for k, s in enumerate(traj.segments):
        if s.kind != "stroke":
            continue
        idx = [i for i, tg in enumerate(targets) if tg.segment == k]
        assert [targets[i].motion for i in idx] == ["LINEAR", "LINEAR"]
        before = targets[idx[0] - 1]
        bottom, top = targets[idx[0]], targets[idx[1]]
        # The stroke starts from a fine stop at its approach point.
        assert before.motion == "JOINT" and not before.fly and before.term == "FINE"
        for tg, q in ((before, info[s.hole_id]["q_start"]), (bottom, info[s.hole_id]["q_bottom"]),
                      (top, info[s.hole_id]["q_start"])):
            assert np.max(np.abs(tg.q_deg - np.degrees(q))) <= PDL2_DEG
            assert not tg.fly and tg.term == "FINE"
        assert bottom.t_s == pytest.approx(info[s.hole_id]["bottom"], abs=PDL2_TIME_S)
        for tg in (bottom, top):
            assert tg.lin_spd_m_s == feed_m_s  # exactly feed / 1000
            assert tg.kind == "stroke" and tg.hole_id == s.hole_id


def test_pdl2_lin_spd_is_the_feed_in_m_per_s_exactly(traj):
    for feed in (5.0, 3.3, 0.07, 12.345678901):
        t2 = ExportTrajectory(**_kwargs(traj, tool_feed_mm_s=feed))
        text = to_pdl2(t2)
        values = re.findall(r"^\s*\$LIN_SPD := (\S+)", text, flags=re.M)
        assert len(values) == 3
        assert all(float(v) == feed / 1000 for v in values)
        assert all("e" not in v.lower() for v in values)  # a plain PDL2 REAL literal


def test_pdl2_transfers_follow_the_planned_path(traj):
    step_deg = 5.0
    prog = read_pdl2(to_pdl2(traj, max_joint_step_deg=step_deg))
    targets = list(prog.targets)
    assert targets[0].kind == "start" and np.max(np.abs(targets[0].q_deg - HOME_DEG)) <= PDL2_DEG
    for k, s in enumerate(traj.segments):
        if s.kind == "stroke":
            continue
        seg = [tg for tg in targets if tg.segment == k]
        assert seg and all(tg.kind == s.kind and tg.motion == "JOINT" for tg in seg)
        # Every target is on the trajectory at its planned time.
        for tg in seg:
            i = traj.index_at(tg.t_s)
            assert np.max(np.abs(tg.q_deg - np.degrees(traj.q[i]))) <= PDL2_DEG
        assert seg[-1].t_s == pytest.approx(s.end_s, abs=PDL2_TIME_S)
        prev = [targets[targets.index(seg[0]) - 1], *seg]
        steps = [np.max(np.abs(b.q_deg - a.q_deg)) for a, b in zip(prev, prev[1:])]
        assert max(steps) <= step_deg + PDL2_DEG
        # Intermediate targets are fly-by, with the tolerance set.
        assert all(tg.fly and tg.fly_dist_mm == 2.0 for tg in seg[:-1])
    # Fine stops: before each stroke, before the wait and at the very end; the join home-move ->
    # stroke is a stop, so every segment end here is one.
    ends = [[tg for tg in targets if tg.segment == k][-1] for k in range(len(traj.segments))]
    assert all(not tg.fly and tg.term == "FINE" for tg in ends)
    # A finer step gives more targets, a coarser one fewer.
    n = len(targets)
    assert len(read_pdl2(to_pdl2(traj, max_joint_step_deg=1.0)).targets) > n
    assert len(read_pdl2(to_pdl2(traj, max_joint_step_deg=30.0)).targets) < n


def test_pdl2_waits_and_dwells_are_delays(traj):
    prog = read_pdl2(to_pdl2(traj))
    assert prog.delays_ms == (500, 750)  # H2's dwell, then the wait before H3
    synced = to_pdl2(traj, sync_din=7)
    assert len(re.findall(r"^\s*WAIT FOR \$DIN\[7\] = ON", synced, flags=re.M)) == 3
    assert read_pdl2(synced).delays_ms == (500,)


def test_pdl2_settings(traj):
    prog = read_pdl2(to_pdl2(traj, fly_dist_mm=1.5, speed_override_pct=40))
    assert prog.settings == {"$PROG_SPD_OVR": "40", "$SPD_OPT": "SPD_LIN", "$TERM_TYPE": "FINE",
                             "$FLY_TYPE": "FLY_CART", "$FLY_TRAJ": "FLY_PASS", "$FLY_DIST": "1.5"}
    nofly = to_pdl2(traj, fly_dist_mm=None)
    code = "\n".join(_structure(nofly))
    assert "MOVEFLY" not in code and "$FLY" not in code
    p2 = read_pdl2(nofly)
    inner = [tg for tg in p2.targets if tg.kind in ("transfer", "home-move")]
    assert any(tg.term == "COARSE" for tg in inner)
    assert all(tg.term == "FINE" for tg in p2.targets if tg.kind == "stroke")


def test_pdl2_tcp_comments(traj):
    segs = list(traj.segments)
    s = segs[1]
    segs[1] = ExportSegment(s.kind, s.hole_id, s.start_s, s.end_s, s.method,
                            tcp_start_mm=(1200.0, 800.5, 1575.0), tcp_bottom_mm=(1200.0, 800.5, 1567.5))
    text = to_pdl2(ExportTrajectory(**_kwargs(traj, segments=tuple(segs))))
    assert "--   TCP approach (world) [mm]: 1200.000 800.500 1575.000" in text
    assert "--   TCP bottom (world) [mm]: 1200.000 800.500 1567.500" in text
    assert read_pdl2(text).holes == ("H1", "H2", "H3")
    with pytest.raises(ExportError) as e:
        ExportSegment("stroke", "H1", 0.0, 1.0, tcp_start_mm=(1.0, float("nan"), 2.0))
    assert "tcp_start_mm = (1.0, nan, 2.0): must be finite" in _one_line_error(e)


def test_pdl2_index_assignment_equals_jnt(traj):
    a = read_pdl2(to_pdl2(traj, assignment="jnt")).targets
    b = read_pdl2(to_pdl2(traj, assignment="index")).targets
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.name == y.name and np.array_equal(x.q_deg, y.q_deg) and x.motion == y.motion


def test_pdl2_axis_map(traj):
    amap = AxisMap(sign=(1, -1, 1, -1, 1, -1), offset_deg=(-180.0, 0.0, 90.0, 0.0, 12.5, 0.0))
    text = to_pdl2(traj, axis_map=amap)
    assert "sign = +1 -1 +1 -1 +1 -1, offset = -180.0 0.0 90.0 0.0 12.5 0.0 deg" in text
    prog = read_pdl2(text, axis_map=amap)
    home = prog.targets[0]
    assert np.max(np.abs(home.q_deg - np.array([0.0, 0.0, 0.0, 0.0, 12.5, 0.0]))) <= PDL2_DEG
    assert np.max(np.abs(home.q_rad - traj.q[0])) <= math.radians(PDL2_DEG)
    with pytest.raises(ExportError):
        AxisMap(sign=(1, 2, 1, 1, 1, 1))


def test_pdl2_refuses_a_moving_wait_and_bad_options(traj):
    q = np.array(traj.q)
    i0, i1 = traj.index_at(traj.segments[4].end_s), traj.index_at(traj.segments[5].start_s)
    q[(i0 + i1) // 2, 1] += 0.01
    moving = ExportTrajectory(**_kwargs(traj, q=q))
    with pytest.raises(ExportError) as e:
        to_pdl2(moving)
    assert "the robot moves during a wait (J2 by 0.01 rad)" in _one_line_error(e)
    for kw in ({"max_joint_step_deg": 0.0}, {"fly_dist_mm": float("nan")}, {"speed_override_pct": 0},
               {"assignment": "pos"}, {"sync_din": 0}):
        with pytest.raises(ExportError):
            to_pdl2(traj, **kw)


def test_pdl2_reader_refuses_broken_programs(traj):
    text = to_pdl2(traj)
    with pytest.raises(ExportError) as e:
        read_pdl2(text.replace("END drill_test\n", ""), source="drill_test.pdl")
    assert _one_line_error(e).startswith("drill_test.pdl: line ")
    with pytest.raises(ExportError) as e:
        read_pdl2(text.replace("  jp0003 : JOINTPOS FOR ARM[1]\n", ""))
    assert "jp0003 is not declared in VAR" in _one_line_error(e)
    with pytest.raises(ExportError) as e:
        read_pdl2(text.replace("MOVE JOINT TO jp0001", "MOVE JOINT TOO jp0001"))
    assert "not a statement coordplan writes" in _one_line_error(e)


def test_pdl2_uses_waypoints_when_given(traj):
    # A transfer carrying planned waypoints is subsampled from them instead of from the samples.
    k = 2
    s = traj.segments[k]
    sl = traj.segment_slice(k)
    wps = traj.q[sl][::50]
    wps = np.vstack([wps, traj.q[sl.stop - 1]])
    segs = list(traj.segments)
    segs[k] = ExportSegment(s.kind, s.hole_id, s.start_s, s.end_s, s.method, waypoints_q=wps)
    prog = read_pdl2(to_pdl2(ExportTrajectory(**_kwargs(traj, segments=tuple(segs))), max_joint_step_deg=2.0))
    seg = [tg for tg in prog.targets if tg.segment == k]
    wdeg = np.degrees(wps)
    for tg in seg:  # every emitted target is one of the waypoints
        assert np.min(np.max(np.abs(wdeg - tg.q_deg), axis=1)) <= PDL2_DEG
    assert all(tg.t_s is None for tg in seg[:-1]) and seg[-1].t_s == pytest.approx(s.end_s, abs=PDL2_TIME_S)


def test_subsample_keeps_steps_within_the_bound():
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.normal(0.0, 0.01, size=(400, 6)), axis=0)
    q[200] += 0.3  # a jump larger than the step between two samples
    idx = subsample(q, 0.05)
    assert idx[0] == 0 and idx[-1] == len(q) - 1 and idx == sorted(set(idx))
    for a, b in zip(idx, idx[1:]):
        assert np.max(np.abs(q[b] - q[a])) <= 0.05 or b == a + 1
    # Greedy: from each kept row, every row up to the next kept one is within the bound, and the
    # row after that is not (so the next kept row is as far along as the bound allows).
    # (A pair forced by the jump, b = a + 1 farther than the bound, is exempt.)
    forced = 0
    for a, b in zip(idx, idx[1:-1]):
        if np.max(np.abs(q[b] - q[a])) > 0.05:
            forced += 1
            continue
        assert np.max(np.abs(q[a + 1:b + 1] - q[a])) <= 0.05
        assert np.max(np.abs(q[b + 1] - q[a])) > 0.05
    assert forced == 2  # into the jump and back out
    assert len(idx) < len(q) / 3


# ------------------------------------------------------------------------------------------- CSV


def test_csv_round_trip(traj):
    text = to_csv(traj)
    assert text.splitlines()[0] == ",".join(CSV_COLUMNS)
    assert CSV_COLUMNS[:3] == ("t_s", "q1_rad", "q2_rad") and CSV_COLUMNS[7] == "qd1_rad_s"
    assert CSV_COLUMNS[-1] == "qdd6_rad_s2" and len(CSV_COLUMNS) == 19
    back = read_csv(text)
    for a, b in ((back.t, traj.t), (back.q, traj.q), (back.qd, traj.qd), (back.qdd, traj.qdd)):
        assert a.shape == b.shape and np.max(np.abs(a - b)) <= CSV_TOL
    # numpy reads it as plain CSV too.
    arr = np.loadtxt(text.splitlines(), delimiter=",", skiprows=1)
    assert arr.shape == (len(traj.t), 19)


def test_csv_reader_refuses_bad_rows(traj):
    lines = to_csv(traj).splitlines()
    bad = lines[:3] + [lines[3].replace(lines[3].split(",")[2], "nan", 1)] + lines[4:]
    with pytest.raises(ExportError) as e:
        read_csv("\n".join(bad), source="traj.csv")
    assert _one_line_error(e) == "traj.csv: line 4.q2_rad = nan: must be finite (not NaN or infinite)"
    with pytest.raises(ExportError) as e:
        read_csv("\n".join(lines[:2] + [lines[2] + ",1.0"]))
    assert "expected 19 columns, found 20" in _one_line_error(e)
    with pytest.raises(ExportError) as e:
        read_csv("t,q1\n0,1\n")
    assert _one_line_error(e).startswith("header = 't,q1': expected t_s,q1_rad,...,qdd6_rad_s2")


# -------------------------------------------------------------------------------------- resample


def test_uniform_grid_includes_the_end_exactly():
    g = uniform_grid(1.0, 3.0)
    assert np.array_equal(g, np.array([0.0, 1 / 3, 2 / 3, 1.0]))
    g = uniform_grid(1.0, 4.0)
    assert np.array_equal(g, np.array([0.0, 0.25, 0.5, 0.75, 1.0]))  # no near-duplicate end
    g = uniform_grid(10.0, 250.0)
    assert len(g) == 2501 and g[-1] == 10.0 and np.all(np.diff(g) > 0)
    assert np.max(np.abs(np.diff(g) - 0.004)) < 1e-12  # k / rate: no drift
    g = uniform_grid(1.0005, 1000.0)
    assert g[-1] == 1.0005 and g[-2] == 1.0 and len(g) == 1002
    g = uniform_grid(1.0, 4.0, extra_times=[0.3, 0.5 + 1e-10, 1.0])
    assert np.array_equal(g, np.array([0.0, 0.25, 0.3, 0.5 + 1e-10, 0.75, 1.0]))
    for bad in ((0.0, 1.0), (1.0, 0.0), (float("nan"), 1.0), (1.0, float("inf"))):
        with pytest.raises(ExportError):
            uniform_grid(*bad)
    with pytest.raises(ExportError):
        uniform_grid(1.0, 10.0, extra_times=[1.5])


def test_hermite_reproduces_a_quintic():
    q0, q1 = np.radians(HOME_DEG), np.radians(APPROACH_DEG["H1"])
    T = 2.0
    tau = np.linspace(0.0, T, 9)
    sample = hermite_sampler(tau, *_quintic(q0, q1, T, tau))
    tt = np.random.default_rng(0).uniform(0.0, T, 200)
    got, want = sample(tt), _quintic(q0, q1, T, tt)
    for a, b in zip(got, want):
        assert np.max(np.abs(a - b)) <= HERMITE_RAD


def test_resample_calls_the_sampler_on_the_grid():
    calls = []

    def sample(t):
        calls.append(t)
        q = np.outer(t, np.arange(1, 7))
        return q, np.tile(np.arange(1, 7.0), (len(t), 1)), np.zeros((len(t), 6))

    t, q, qd, qdd = resample(sample, 0.1, 50.0)
    assert np.array_equal(t, uniform_grid(0.1, 50.0)) and len(calls) == 1
    assert q.shape == (6, 6) and np.array_equal(q[:, 2], 3 * t)
    with pytest.raises(ExportError):
        resample(lambda t: (np.zeros((len(t), 5)),) * 3, 0.1, 50.0)


def test_resampled_trajectory_keeps_boundaries_and_exports_the_same_strokes(traj):
    coarse = resample_trajectory(traj, 10.0)
    assert len(coarse.t) < len(traj.t) / 10
    for s in coarse.segments:
        coarse.index_at(s.start_s)
        coarse.index_at(s.end_s)
    a = [tg for tg in read_pdl2(to_pdl2(traj)).targets if tg.kind == "stroke"]
    b = [tg for tg in read_pdl2(to_pdl2(coarse)).targets if tg.kind == "stroke"]
    assert len(a) == len(b) == 6
    for x, y in zip(a, b):
        assert np.max(np.abs(x.q_deg - y.q_deg)) <= PDL2_DEG
        assert x.t_s == pytest.approx(y.t_s, abs=PDL2_TIME_S)
    # The ROS 2 export of the coarse trajectory is still well formed and starts at the start state.
    back = read_ros2_yaml(to_ros2_yaml(coarse))
    assert back.t[0] == 0.0 and back.t[-1] == pytest.approx(traj.duration_s, abs=ROS_TIME_S)
    assert np.max(np.abs(back.q[0] - traj.q[0])) <= ROS_POSITION_RAD
