"""Rules the independent review found unchecked (an agent leaving a support it does not hold, agent
indices past fixture.agents, two bases stepping at once, a base move's span off its steps, the
segment table, a lower bound above the makespan): each hand edit of a real plan is refused by name."""

from __future__ import annotations

import fixture_mutations as fm

from coordplan.validator import check_fixture, validate_plan


def _plan() -> dict:
    return fm.base_plan("paper_sparse", "fast")


def _rules(plan: dict) -> set[str]:
    return {v.rule for v in check_fixture(plan)}


def _act(fa: dict, name: str) -> dict:
    return next(a for a in fa["actions"] if a["name"] == name)


def test_the_base_plan_is_clean() -> None:
    assert check_fixture(_plan()) == []


def test_leaving_a_support_the_agent_does_not_hold() -> None:
    """An agent's move to its third support claims to leave its first (release and park there):
    its head would be engaged at two supports at once."""
    p = _plan()
    ag = next(a for a in {s["agent"] for s in p["supports"]}
              if sum(s["agent"] == a for s in p["supports"]) >= 3)
    mine = sorted(s["index"] for s in p["supports"] if s["agent"] == ag)
    fa = fm.actions_to(p, mine[2])
    first = next(s for s in p["supports"] if s["index"] == mine[0])
    fa["from_support"] = mine[0]
    rel, park = _act(fa, "release"), _act(fa, "park")
    rel["start_s"], rel["end_s"] = first["released_s"], first["released_s"] + p["fixture"]["release_s"]
    park["start_s"], park["end_s"] = rel["end_s"], rel["end_s"] + p["fixture"]["to_park_s"]
    msgs = [str(v) for v in check_fixture(p) if v.rule == "locomotion"]
    assert any("its previous one" in m for m in msgs), msgs
    assert any("releases of this support are recorded, not one" in m for m in msgs), msgs


def test_agent_past_the_fixture_count() -> None:
    """Agent 2 relabelled agent 6 everywhere (the fixture has two)."""
    p = _plan()
    n = int(p["fixture"]["agents"])
    for key in ("supports", "base_moves", "fixture_actions"):
        for r in p[key]:
            if r["agent"] == 1:
                r["agent"] = n + 3
    assert "agent count" in _rules(p)


def test_two_bases_stepping_at_once() -> None:
    """One agent's first base step written to start during the other agent's step."""
    p = _plan()
    steps = sorted(((st, mv) for mv in p["base_moves"] for st in mv["steps"]), key=lambda x: x[0]["start_s"])
    a, b = next((x, y) for x, y in zip(steps, steps[1:]) if x[1]["agent"] != y[1]["agent"])
    dur = b[0]["end_s"] - b[0]["start_s"]
    b[0]["start_s"] = (a[0]["start_s"] + a[0]["end_s"]) / 2
    b[0]["end_s"] = b[0]["start_s"] + dur
    assert "one base moving" in _rules(p)


def test_base_move_span_off_its_steps() -> None:
    p = _plan()
    mv = p["base_moves"][0]
    mv["start_s"] -= 3.0
    mv["end_s"] -= 3.0
    msgs = [str(v) for v in check_fixture(p) if v.rule == "locomotion"]
    assert any("its steps" in m for m in msgs), msgs


def test_segment_table_and_bound_are_checked() -> None:
    """A stroke segment off its hole's drill times, the table running past the makespan, and a lower
    bound above the makespan: each named."""
    p = _plan()
    stroke = next(s for s in p["segments"] if s["kind"] == "stroke")
    stroke["start_s"] -= 0.5
    p["segments"][-1]["end_s"] += 5.0
    p["diagnostics"]["lower_bound_s"] = p["makespan_s"] + 1.0
    what = [v.what for v in validate_plan(p)]
    assert f"stroke segment of hole {stroke['hole']}" in what
    assert "segments" in what and "diagnostics.lower_bound_s" in what


def test_a_missing_or_relabelled_segment_table_is_refused() -> None:
    """The exports build their controller programs from the segment table (PDL2: a stroke is a
    linear move at the feed): an empty or missing table, and a stroke relabelled to another hole
    (one hole stroked twice, one never), are each named."""
    for edit in ("empty", "removed"):
        p = _plan()
        if edit == "empty":
            p["segments"] = []
        else:
            del p["segments"]
        msgs = [str(v) for v in validate_plan(p)]
        assert any("segments: missing or empty" in m for m in msgs), (edit, msgs)
    p = _plan()
    strokes = [s for s in p["segments"] if s["kind"] == "stroke"]
    lost = strokes[1]["hole"]
    strokes[1]["hole"] = strokes[0]["hole"]
    msgs = [str(v) for v in validate_plan(p) if v.what == "segments"]
    assert any(f"twice: {strokes[0]['hole']}" in m and f"none for: {lost}" in m for m in msgs), msgs


def _own_robot(p: dict) -> dict:
    """The plan's robot block, copied so that it can be edited (clone shares it)."""
    import copy

    p["robot"] = copy.deepcopy(p["robot"])
    return p["robot"]


def test_accelerations_are_checked_from_the_samples() -> None:
    """The validator's acceleration rule works on the samples alone: the unedited plan passes; a
    1 mrad-scale kink in J2 at one sample of a transfer (a velocity step far beyond what the limit
    covers in 8 ms, yet within eta and the speed limit) is named; so is a sustained excess, the
    plan's acceleration limits cut by 30 % (its fast transfers use them in full)."""
    import numpy as np

    from coordplan.validator.common import VELOCITY_STEP_ALLOWANCE_S

    p = _plan()
    assert not [v for v in validate_plan(p) if "acceleration limit" in v.reason]
    robot = _own_robot(p)
    tr = robot["trajectory"]
    t, q = np.asarray(tr["t"]), np.asarray(tr["q"], dtype=float).copy()
    seg = next(s for s in p["segments"] if s["kind"] == "transfer" and s["end_s"] - s["start_s"] > 0.1)
    k = int(np.searchsorted(t, 0.5 * (seg["start_s"] + seg["end_s"])))
    dt = float(t[k + 1] - t[k])
    amax = float(robot["acceleration_limits"][1])
    bump = 2.0 * amax * (dt + VELOCITY_STEP_ALLOWANCE_S) * dt  # twice the velocity step the rule allows
    assert bump / dt < robot["velocity_limits"][1] and bump < robot["eta"]
    q[k, 1] += bump
    tr["q"] = q
    hits = [str(v) for v in validate_plan(p) if "acceleration limit" in v.reason]
    assert len(hits) == 1 and "joint J2" in hits[0], hits
    p = _plan()
    robot = _own_robot(p)
    robot["acceleration_limits"] = [0.7 * a for a in robot["acceleration_limits"]]
    hits = [str(v) for v in validate_plan(p) if "acceleration limit" in v.reason]
    assert len(hits) == 1, hits


def test_the_velocity_and_acceleration_columns_are_checked() -> None:
    """The ROS 2 export sends the plan's qd and qdd to the controller, so the validator checks them:
    qd zeroed over a transfer, or scaled by 1.1, no longer matches the positions (named); qdd over
    the acceleration limit is named; the unedited columns pass."""
    import numpy as np

    p = _plan()
    assert not [v for v in validate_plan(p) if v.what.startswith("robot.trajectory.q")]
    tr0 = p["robot"]["trajectory"]
    t = np.asarray(tr0["t"])
    seg = max((s for s in p["segments"] if s["kind"] == "transfer"), key=lambda s: s["end_s"] - s["start_s"])
    inside = (t > seg["start_s"]) & (t < seg["end_s"])
    for edit in ("zero", "scale", "qdd"):
        p = _plan()
        robot = _own_robot(p)
        tr = robot["trajectory"]
        qd, qdd = np.asarray(tr["qd"], dtype=float).copy(), np.asarray(tr["qdd"], dtype=float).copy()
        if edit == "zero":
            qd[inside] = 0.0
        elif edit == "scale":
            qd[inside] *= 1.1
        else:
            k = int(np.flatnonzero(inside)[len(np.flatnonzero(inside)) // 2])
            qdd[k, 0] = 1.5 * robot["acceleration_limits"][0]
        tr["qd"], tr["qdd"] = qd, qdd
        hits = [str(v) for v in validate_plan(p) if v.what.startswith("robot.trajectory.q")]
        want = "above its" if edit == "qdd" else "does not match the positions"
        assert len(hits) == 1 and want in hits[0], (edit, hits)


def test_a_vibration_inside_a_move_and_missing_acceleration_limits_are_refused() -> None:
    """The 8 ms velocity step is allowed at segment boundaries only: a 125 Hz vibration inside the
    first home move (every other sample lifted, each step within that allowance) is named; a plan
    without acceleration limits cannot be checked and says so."""
    import numpy as np

    p = _plan()
    robot = _own_robot(p)
    tr = robot["trajectory"]
    t, q = np.asarray(tr["t"]), np.asarray(tr["q"], dtype=float).copy()
    first = p["segments"][0]
    i = np.flatnonzero((t > first["start_s"] + 0.2) & (t < first["end_s"] - 0.2))[::2]
    q[i] += 0.6 * np.asarray(robot["acceleration_limits"]) * 0.012 * 0.004 / 2
    tr["q"] = q
    hits = [str(v) for v in validate_plan(p) if "acceleration limit" in v.reason]
    assert len(hits) == 1, hits
    p = _plan()
    del _own_robot(p)["acceleration_limits"]
    assert any("robot.acceleration_limits: is missing" in str(v) for v in validate_plan(p))


def test_dense_samples_keep_the_feed_and_acceleration_rules() -> None:
    """A plan the planner samples every 0.8 ms (every interval under the 1 ms the chord speeds once
    needed, which left its strokes' feed and its accelerations unchecked) is valid; its first
    stroke driven three times too fast is named, as on the 4 ms grid."""
    import numpy as np

    p = fm.clone(fm._generated("paper_sparse", "fast", 0.0008))
    assert validate_plan(p) == []
    robot = _own_robot(p)
    tr = robot["trajectory"]
    g = np.asarray(tr["t"])
    assert np.diff(g).max() < 1e-3
    h = p["holes"][0]
    m = (g >= h["drill_start_s"]) & (g <= h["drill_end_s"])
    q0 = np.asarray(tr["q"], dtype=float)
    fast = np.clip(h["drill_start_s"] + (g[m] - h["drill_start_s"]) * 3.0, h["drill_start_s"], h["drill_end_s"])
    q = q0.copy()
    for j in range(6):
        q[m, j] = np.interp(fast, g[m], q0[m, j])
    tr["q"] = q
    msgs = [str(v) for v in validate_plan(p)]
    assert any(f"hole {h['id']}" in x and "TCP speed" in x for x in msgs), msgs


def test_a_segment_table_with_holes_in_it_is_refused() -> None:
    """Deleting a transfer leaves a wait in which the robot moves; deleting the first home move
    starts the table after the first sample; a segment of no duration: each named."""
    p = _plan()
    k = next(i for i, s in enumerate(p["segments"]) if s["kind"] == "transfer" and i > 0)
    del p["segments"][k]
    assert any("which no segment covers" in str(v) for v in validate_plan(p))
    p = _plan()
    del p["segments"][0]
    assert any("not at the first sample" in str(v) for v in validate_plan(p))
    p = _plan()
    p["segments"][3]["end_s"] = p["segments"][3]["start_s"]
    assert any("of no duration" in str(v) for v in validate_plan(p))


def test_the_bottom_ramps_window_holds_wherever_the_samples_fall() -> None:
    """A stroke whose feed ramps at the bottom (a 60-hole job's m45 at the sheet's far corner, a
    2.9 ms ramp): the validator finds the bottom at the deepest sample, which can be most of a
    sample period from the true turn. Resampled so that it is 1.9 ms after it, the chord before
    the turn overlaps the ramp; it was refused (``TCP speed 4.936 mm/s during the stroke, off the
    tool feed 5 mm/s by more than 1 %``); the window now spans the samples either side of the
    deepest. The same samples with the feed slowed 3 % outside the ramps are still refused."""
    import numpy as np
    import plans
    from conftest import WORKCELL

    from coordplan.pipeline import make_plan
    from coordplan.problem import Hole, Job, Problem, load_workcell
    from coordplan.timing.motion import rebuild
    from coordplan.validator.chain import model_from_plan, tool_positions
    from coordplan.validator.strokes import check_strokes

    problem = Problem(load_workcell(WORKCELL), Job("m45", (Hole("m45", 1741.224, 1531.258),)))
    m = make_plan(problem, plans.settings("fast")).plan
    h = m.holes[0]
    assert h.ramps_s is not None and h.ramps_s.bottom > 2.5e-3  # a ramp longer than the 1.9 ms offset
    assert m.segments is not None
    seg = next(s for s in m.segments if s.kind.value == "stroke")
    assert seg.motion is not None
    piece = rebuild(seg.motion.model_dump())
    t0, t1 = h.drill_start_s, h.drill_end_s
    model, fid = model_from_plan(m.robot)
    dense = np.linspace(t0, t1, 20001)
    P, _ = tool_positions(model, fid, piece.sample(dense - seg.start_s)[0])
    tb = float(dense[int(np.argmin(P[:, 2]))])  # the true turn (the sheet is flat: depth is -z)
    period = 0.004
    t = np.unique(np.r_[t0, np.arange(tb + 1.9e-3 - period * int((tb - t0) / period), t1, period), t1])
    t = t[(t >= t0) & (t <= t1)]
    Q = piece.sample(t - seg.start_s)[0]
    feed = [v for v in check_strokes(m, t, Q, model, fid) if "TCP speed" in str(v)]
    assert feed == [], feed
    slow = t0 + (t - t0) * 1.03  # the same path 3 % slower: every chord 3 % under the feed
    late = m.model_copy(update={"holes": [h.model_copy(update={"drill_end_s": float(slow[-1])})]})
    assert any("off the tool feed" in str(v) for v in check_strokes(late, slow, Q, model, fid))


def test_a_stroke_with_a_dwell_and_ramps_is_valid() -> None:
    """With a dwell at the bottom (process.dwell_s = 1.5 s) the stroke rests at its deepest for
    the dwell and its way up ramps from the dwell's end: the bottom ramp's window spans every
    deepest sample (a far-corner hole, K3, was refused 'TCP speed 4.348 mm/s during the stroke')."""
    import dataclasses

    import plans
    from conftest import WORKCELL

    from coordplan.pipeline import make_plan
    from coordplan.problem import Hole, Job, Problem, load_workcell

    wc = load_workcell(WORKCELL)
    wc = dataclasses.replace(wc, process=dataclasses.replace(wc.process, dwell=1.5))
    m = make_plan(Problem(wc, Job("dwell", (Hole("K3", 712.0, 1558.0),))), plans.settings("fast")).plan
    h = m.holes[0]
    assert h.ramps_s is not None and h.ramps_s.bottom > 0.0
    assert h.drill_end_s - h.drill_start_s > 1.5 + 2 * wc.process.drill_depth / wc.process.tool_feed
    assert validate_plan(m) == []


def test_the_validators_two_kinematics_agree() -> None:
    """The stroke check computes every sample's tool frame with the validator's numpy DH frames and
    holds Pinocchio's to it at each stroke's ends and middle: over seeded configurations across the
    joint ranges the two agree far inside that rule's 1e-6 mm."""
    import numpy as np
    import tolerances as TOL

    from coordplan.planfile.model import PlanFile
    from coordplan.validator.chain import model_from_plan, tool_frames, tool_positions

    robot = PlanFile.model_validate(_plan()).robot
    lo, hi = np.array(robot.joint_limits).T  # [rad]
    Q = np.random.default_rng(27).uniform(lo, hi, size=(500, 6))
    model, fid = model_from_plan(robot)
    P, Z = tool_frames(robot, Q)
    Pp, Zp = tool_positions(model, fid, Q)
    assert np.abs(P - Pp).max() < TOL.VALIDATOR_KINEMATICS_MM
    assert np.abs(Z - Zp).max() < TOL.VALIDATOR_KINEMATICS_RAD


def _strokes_robot_rules(plan: dict) -> list:
    """The stroke check's "robot" violations of a plan dict (the check alone: its samples, its model)."""
    import numpy as np

    from coordplan.planfile.model import PlanFile
    from coordplan.validator.chain import model_from_plan
    from coordplan.validator.strokes import check_strokes

    typed = PlanFile.model_validate(plan)
    samples = typed.samples()
    model, fid = model_from_plan(typed.robot)
    return [v for v in check_strokes(typed, np.asarray(samples["t"]), np.asarray(samples["q"]), model, fid)
            if v.what == "robot"]


def test_a_wrong_dh_frame_is_caught_by_pinocchio(monkeypatch) -> None:
    """Break the validator's numpy tool frame, its position by 0.1 mm or its axis by 1e-3 rad: the
    stroke check's Pinocchio probe refuses the plan once, naming the robot block, so a bug in one
    kinematics cannot pass a stroke the other puts elsewhere."""
    import numpy as np

    from coordplan.validator import strokes
    from coordplan.validator.chain import tool_frames as real
    c, s_ = np.cos(1e-3), np.sin(1e-3)
    turn = np.array([[1.0, 0.0, 0.0], [0.0, c, -s_], [0.0, s_, c]])
    for broken in (lambda P, Z: (P + np.array([0.1, 0.0, 0.0]), Z), lambda P, Z: (P, Z @ turn.T)):
        monkeypatch.setattr(strokes, "tool_frames", lambda robot, Q, b=broken: b(*real(robot, Q)))
        bad = _strokes_robot_rules(_plan())
        assert len(bad) == 1 and "Pinocchio" in bad[0].reason, bad


def test_a_base_rounded_off_orthonormal_is_no_kinematics_disagreement() -> None:
    """A base turned 2 deg about x and written to 6 digits is a rigid transform to check_rigid's
    1e-6, and the two kinematics, which treat its rotation differently (Pinocchio as orthonormal),
    then put the tool ~1e-5 mm apart: the stroke check allows what the base's own departure
    explains, so the robot block is not refused for it (review, stop 43)."""
    import math

    import numpy as np

    from coordplan.planfile.model import PlanFile
    from coordplan.validator.file import ROTATION_SLACK, check_rigid, rigid_error

    p = _plan()
    a = math.radians(2.0)
    tilt = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a), 0.0], [0.0, math.sin(a), math.cos(a), 0.0],
                     [0.0, 0.0, 0.0, 1.0]])
    base = np.round(np.asarray(p["robot"]["base_in_world"]) @ tilt, 6)
    _own_robot(p)["base_in_world"] = base.tolist()
    assert 1e-8 < rigid_error(base) <= ROTATION_SLACK
    assert check_rigid(PlanFile.model_validate(p).robot) == []
    assert _strokes_robot_rules(p) == []


def test_a_strokes_samples_by_bisection_are_those_the_mask_finds() -> None:
    """The stroke check's bisection (times in order) picks the samples the whole-array test does:
    seeded sorted times with repeats, and windows whose ends (less or plus the slack) fall exactly
    on a sample, a rounding step either side of one, before the first or after the last."""
    import numpy as np

    from coordplan.validator.common import TIME_SLACK_S
    from coordplan.validator.strokes import stroke_samples

    rng = np.random.default_rng(48)
    for _ in range(300):
        t = np.sort(np.round(rng.uniform(0.0, 2.0, int(rng.integers(2, 80))), 3))
        t = np.sort(np.concatenate([t, t[rng.integers(0, len(t), 3)]]))  # repeated times
        a, b = np.sort(rng.choice(t, 2))
        for t0, t1 in ((a, b), (a + TIME_SLACK_S, b - TIME_SLACK_S), (np.nextafter(a + TIME_SLACK_S, 9.0),
                       np.nextafter(b - TIME_SLACK_S, -9.0)), (t[0] - 1.0, t[-1] + 1.0), (b, a), (a, a)):
            want = np.where((t >= t0 - TIME_SLACK_S) & (t <= t1 + TIME_SLACK_S))[0]
            assert np.array_equal(stroke_samples(t, t0, t1, True), want)


def test_the_stroke_check_finds_its_samples_with_the_times_out_of_order_too() -> None:
    """The stroke check finds each stroke's samples by bisection when the times are in order, else
    by testing every sample: a plan with one hole moved 0.5 mm off its drilled axis gets the same
    stroke violations either way (two samples outside every stroke swapped in time make the
    times out of order; the sample check names that)."""
    import numpy as np

    from coordplan.planfile.model import PlanFile
    from coordplan.validator.chain import model_from_plan
    from coordplan.validator.strokes import check_strokes

    p = _plan()
    p["holes"][0]["position"][0] += 0.5
    typed = PlanFile.model_validate(p)
    samples = typed.samples()
    t, Q = np.asarray(samples["t"], dtype=float), np.asarray(samples["q"], dtype=float)
    model, fid = model_from_plan(typed.robot)
    inside = np.zeros(len(t), dtype=bool)
    for h in typed.holes:
        inside |= (t >= h.drill_start_s - 1e-3) & (t <= h.drill_end_s + 1e-3)
    i, j = np.flatnonzero(~inside)[[10, 20]]
    shuffled = t.copy()
    shuffled[[i, j]] = shuffled[[j, i]]
    assert not np.all(np.diff(shuffled) >= 0)
    in_order = [str(v) for v in check_strokes(typed, t, Q, model, fid)]
    out_of_order = [str(v) for v in check_strokes(typed, shuffled, Q, model, fid)]
    assert any(f"hole {typed.holes[0].id}" in m and "off the hole's axis" in m for m in in_order), in_order
    assert out_of_order == in_order
