"""Independent re-check of a plan file: it uses only the file's contents (and Pinocchio for the
kinematics, from the DH table written in the file), never the planner's intermediate results.

The robot's rules are here, the collision pass in validate_collision.py and the fixture's rules
(reach, head contact and height, edge margin, PKM rotation, head separation, base continuity and
steps, pins, vacuum cups, agents' bodies, stroke support, locomotion) in validate_fixture.py.
Each violation names its time and what it concerns (and, for a fixture rule, the rule); a plan is
valid when there is none.

The checks read the typed model of the file (coordplan/plan/model.py): an entry point given a
plan-file dict reads it once with the model (:func:`as_plan_file`), and a dict the model refuses,
or a plan without a field the model leaves optional but a check needs, is one violation naming the
field (rule :data:`PLAN_FORMAT`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin
from pydantic import ValidationError

from coordplan.plan.model import (
    PlanFile,
    RobotInfo,
    SampledTrajectory,
    SegmentKind,
    TrajectoryRef,
    first_error,
    plain_numbers,
)
from coordplan.plan.validate_collision import (
    CollisionReport,
    MissingField,
    check_collisions,
    require,
    surface_height,
    surface_normal,
)
from coordplan.violation import Violation

#: Slack for times compared across the file (they are written to 1e-9 s) [s].
TIME_SLACK_S = 1e-6
#: Slack for joint limits and eta [rad].
ANGLE_SLACK_RAD = 1e-7
#: Slack on joint speeds between samples [fraction of the limit] (assumption: chord speeds of
#: samples written to 1e-9 rad over a 4 ms period err by ~1e-6 of a rad/s limit; 1e-3 is far above).
SPEED_SLACK = 1e-3
#: Samples checked at once for steps and speeds (assumption: keeps temporaries near 20 MB).
VALIDATE_CHUNK_SAMPLES = 200_000
#: Slack for distances [mm].
LENGTH_SLACK_MM = 1e-6
#: Shortest sample interval used for chord speeds [s]: joints are written to 1e-9 rad, so over
#: shorter intervals the chord speed is round-off (1e-9 rad x 1 m / 1e-6 s = 1 mm/s).
MIN_CHORD_DT_S = 1e-3
#: Velocity step the joints' acceleration limits must cover beyond their continuous motion [s]
#: (assumption, docs/timing.md: the paper's constant speed starts from rest instantly, a step a
#: controller takes up over two 4 ms periods; the planner's own checks allow the same).
VELOCITY_STEP_ALLOWANCE_S = 0.008
#: Chord-speed windows of the acceleration rule [samples]: over m intervals the speed may change by
#: at most the limit times the time between the chords, plus the step allowance where the window
#: holds a segment boundary; short windows catch steps, long ones a sustained excess (beside a
#: boundary, 64 x 4 ms: one 12 % over the limit for 0.26 s; inside a move, any over SPEED_SLACK).
ACCELERATION_WINDOWS = (1, 4, 16, 64)
#: Shortest sample interval used for the acceleration rule's chord speeds [s] (assumption: joints
#: are written to 1e-9 rad, so a chord speed over 50 us errs by at most 2e-5 rad/s, a thousandth
#: of what a 5 rad/s^2 limit allows over the 4 ms controller period; a plan sampled at 0.8 ms is
#: checked in full, and shorter intervals occur only beside segment boundaries).
MIN_ACCEL_CHORD_DT_S = 5e-5
#: A TCP position's error from the joints' rounding to 1e-9 rad, at two ends of a chord [mm]
#: (assumption: 6 joints x 5e-10 rad x 2 m levers, twice): the stroke-feed rule uses the chords
#: over which this is at most half the feed tolerance.
FEED_CHORD_ROUNDING_MM = 1.2e-5
#: Chords this close to a declared ramp are not held to the feed [s] (assumption: the bottom's ramp
#: is centred on the sample nearest the bottom, up to half a sample interval from the true turn;
#: measured: a 0.8 ms plan of mrroc_m3 had chords beside its bottom ramps' windows at 4.72-4.78 mm/s
#: for a 5 mm/s feed; with this pad it is valid).
RAMP_PAD_S = 1e-3
#: The file's rounding of a position change against the trapezoid of its velocities [rad]
#: (positions and velocities are written to 1e-9; two positions, and dt x 1e-9 rad/s).
RATE_ROUNDING_RAD = 1e-8
#: The feed tolerance of a plan whose process block gives none [-].
DEFAULT_FEED_TOLERANCE = 0.01
#: The rule of a violation that says the plan cannot be checked: a field the model refuses or that
#: a check needs and the plan leaves out.
PLAN_FORMAT = "plan format"


def as_plan_file(plan: PlanFile | Mapping[str, Any]) -> PlanFile | Violation:
    """``plan`` as the typed model: a PlanFile as it is; a plan-file dict read once with
    ``PlanFile.model_validate`` (inline samples first made numpy arrays, so that the model does
    not check them one number at a time); a dict the model refuses as one violation naming the
    first field that does not fit."""
    if isinstance(plan, PlanFile):
        return plan
    try:
        return PlanFile.model_validate(_samples_as_arrays(plan))
    except ValidationError as exc:
        where, _, why = first_error(exc).partition(": ")
        return Violation(None, where, why, rule=PLAN_FORMAT)


def _samples_as_arrays(plan: Any) -> Any:
    """``plan`` with its inline trajectory columns (t, q, qd, qdd) as float arrays, their shapes
    then checked by the validator as for samples in memory; a trajectory whose columns do not all
    convert is left as it is, for the model to name."""
    try:
        tr = plan["robot"]["trajectory"]
        if "file" in tr:
            return plan
        cols = {k: np.asarray(v, dtype=float) for k, v in tr.items() if k in SampledTrajectory.model_fields
                and v is not None and plain_numbers(v)}  # others (a "0.5", a true) left for the model to refuse
        return {**plan, "robot": {**plan["robot"], "trajectory": {**tr, **cols}}}
    except (KeyError, TypeError, ValueError, AttributeError):
        return plan


def missing_field(exc: MissingField) -> Violation:
    """The violation of a plan that leaves out a field a check needs (the model leaves it optional)."""
    return Violation(None, exc.field, exc.reason, rule=PLAN_FORMAT)


def _rz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _after_joint(d: float, a: float, alpha: float) -> pin.SE3:
    ca, sa = math.cos(alpha), math.sin(alpha)
    return pin.SE3(np.array([[1.0, 0, 0], [0, ca, -sa], [0, sa, ca]]), np.array([a, 0.0, d]))


def model_from_plan(robot: RobotInfo) -> tuple[pin.Model, int]:
    """A Pinocchio model of the DH chain in the file, with the tool frame; (model, tool frame id)."""
    base = np.array(robot.base_in_world, dtype=float)
    tool = np.array(robot.tool, dtype=float)
    dh = robot.dh
    model = pin.Model()
    parent = 0
    placement = pin.SE3(base[:3, :3], base[:3, 3]) * pin.SE3(_rz(dh[0].theta_offset_rad), np.zeros(3))
    jid = 0
    for k, row in enumerate(dh):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{k + 1}")
        after = _after_joint(row.d_mm, row.a_mm, row.alpha_rad)
        if k + 1 < len(dh):
            placement = after * pin.SE3(_rz(dh[k + 1].theta_offset_rad), np.zeros(3))
        parent = jid
    fid = model.addFrame(pin.Frame("tool", jid, 0, after * pin.SE3(tool[:3, :3], tool[:3, 3]), pin.FrameType.OP_FRAME))
    return model, fid


def tool_positions(model: pin.Model, fid: int, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (N, 3) [mm] and drill axes (N, 3) of the plan's model at joint rows Q (N, 6) (Pinocchio)."""
    data = model.createData()
    P = np.zeros((len(Q), 3))
    Z = np.zeros((len(Q), 3))
    for i, q in enumerate(Q):
        pin.framesForwardKinematics(model, data, q)
        M = data.oMf[fid]
        P[i] = M.translation
        Z[i] = M.rotation[:, 2]
    return P, Z


def _boundary_windows(plan: PlanFile, tk: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """For each sample time in ``tk``: how many segment boundaries lie before it (less TIME_SLACK_S)
    and at or before it (plus TIME_SLACK_S); a window of samples i..j holds a boundary when the
    second count at j exceeds the first at i. None when the plan has no segment table (then every
    window may hold one: that table's absence is a violation of its own)."""
    if not plan.segments:
        return None
    bounds = np.unique([x for sg in plan.segments for x in (sg.start_s, sg.end_s)])
    return (np.searchsorted(bounds, tk - TIME_SLACK_S, side="left"),
            np.searchsorted(bounds, tk + TIME_SLACK_S, side="right"))


def _check_accelerations(plan: PlanFile, t: np.ndarray, Q: np.ndarray) -> list[Violation]:
    """Joint accelerations from the samples alone: between chord speeds m intervals apart (m in
    ACCELERATION_WINDOWS; a sample closer than MIN_ACCEL_CHORD_DT_S to the next is left out, its
    chord speed is round-off) the speed changes by at most the acceleration limit times the time
    between the chords' midpoints (SPEED_SLACK on it), plus the limit times
    VELOCITY_STEP_ALLOWANCE_S where the window holds a segment boundary (the paper's instant
    starts and reversals happen there, nowhere else). The worst joint is named.

    Raises:
        MissingField: the plan gives no acceleration limits.
    """
    robot = plan.robot
    if robot.acceleration_limits is None:
        raise MissingField("robot.acceleration_limits", "is missing: the joints' accelerations cannot be checked")
    amax = np.asarray(robot.acceleration_limits, dtype=float)
    keep = np.flatnonzero(np.append(np.diff(t) >= MIN_ACCEL_CHORD_DT_S, True))  # indices: Q is copied by chunk
    tk = t[keep]
    counts = _boundary_windows(plan, tk)
    worst, at = 0.0, (0, 1)  # the largest speed change beyond what is allowed [s of the limit]
    reach = max(ACCELERATION_WINDOWS)
    for a in range(0, max(len(tk) - 2, 0), VALIDATE_CHUNK_SAMPLES):
        b = min(len(tk), a + VALIDATE_CHUNK_SAMPLES + reach + 1)
        # Chord speeds over the limits [s], one row per joint (reductions over the joints run along rows).
        w = np.ascontiguousarray((np.diff(Q[keep[a:b]], axis=0) / (np.diff(tk[a:b])[:, None] * amax)).T)
        mid = 0.5 * (tk[a + 1:b] + tk[a:b - 1])
        n_own = min(VALIDATE_CHUNK_SAMPLES, w.shape[1])  # chords starting in this chunk
        for m in ACCELERATION_WINDOWS:
            if m >= w.shape[1]:
                break
            k = min(n_own, w.shape[1] - m)
            allowed = (mid[m:m + k] - mid[:k]) * (1.0 + SPEED_SLACK)
            if counts is None:
                allowed = allowed + VELOCITY_STEP_ALLOWANCE_S
            else:  # chords a+i .. a+i+m span samples a+i .. a+i+m+1
                lo, hi = counts[0][a:a + k], counts[1][a + m + 1:a + m + 1 + k]
                allowed = allowed + np.where(hi > lo, VELOCITY_STEP_ALLOWANCE_S, 0.0)
            excess = np.abs(w[:, m:m + k] - w[:, :k]).max(axis=0) - allowed
            i = int(np.argmax(excess))
            if excess[i] > worst:
                worst, at = float(excess[i]), (a + i, m)
    if worst <= 0.0:
        return []
    i, m = at
    q0, q1, q2, q3 = (Q[keep[x]] for x in (i, i + 1, i + m, i + m + 1))
    dv = (q3 - q2) / (tk[i + m + 1] - tk[i + m]) - (q1 - q0) / (tk[i + 1] - tk[i])
    j = int(np.argmax(np.abs(dv) / amax))
    t0, t1 = float(tk[i]), float(tk[i + m + 1])
    span = 0.5 * (tk[i + m + 1] + tk[i + m]) - 0.5 * (tk[i + 1] + tk[i])
    return [Violation(t0, f"joint J{j + 1}", f"changes speed by {abs(dv[j]):.4f} rad/s between {t0:.4f} and "
                      f"{t1:.4f} s, more than its {amax[j]:.4f} rad/s^2 acceleration limit allows over {span:.4f} s "
                      f"(a velocity step of {VELOCITY_STEP_ALLOWANCE_S * 1e3:g} ms of the limit is allowed at segment boundaries only)")]


def _check_rates(robot: RobotInfo, t: np.ndarray, Q: np.ndarray, qd: np.ndarray | None = None,
                 qdd: np.ndarray | None = None) -> list[Violation]:
    """The velocity and acceleration columns a controller is sent (the ROS 2 export's velocities and
    accelerations) against the limits (SPEED_SLACK), and the velocities against the positions:
    over each interval the positions move by the trapezoid of the velocities at its ends, within
    the acceleration limit's reach (a quarter of it times the interval squared, for piecewise
    constant accelerations; plus half the VELOCITY_STEP_ALLOWANCE_S step times the interval, for a
    velocity step at the interval's end) and 1e-8 rad of the file's rounding. The first joint off
    is named per column."""
    out: list[Violation] = []
    vmax = np.asarray(robot.velocity_limits, dtype=float)
    amax = None if robot.acceleration_limits is None else np.asarray(robot.acceleration_limits, dtype=float)
    for name, x, lim, unit in (("qd", qd, vmax, "rad/s"), ("qdd", qdd, amax, "rad/s^2")):
        if x is None or lim is None:
            continue
        for a in range(0, len(x), VALIDATE_CHUNK_SAMPLES):  # in chunks: no whole-column temporaries
            over = np.abs(x[a:a + VALIDATE_CHUNK_SAMPLES]) > lim * (1.0 + SPEED_SLACK)
            if over.any():
                i, j = (int(v) for v in np.argwhere(over)[0])
                i += a
                out.append(Violation(float(t[i]), f"robot.trajectory.{name}", f"J{j + 1} at {x[i, j]:.6f} {unit}, "
                                     f"above its {lim[j]:.4f} {unit} limit"))
                break
    if qd is None or amax is None:
        return out
    for a in range(0, len(Q) - 1, VALIDATE_CHUNK_SAMPLES):
        b = min(len(Q), a + VALIDATE_CHUNK_SAMPLES + 1)
        dt = np.diff(t[a:b])[:, None]
        moved = np.diff(Q[a:b], axis=0)
        off = np.abs(moved - dt * 0.5 * (qd[a:b - 1] + qd[a + 1:b]))
        tol = amax * (0.25 * dt * dt + 0.5 * VELOCITY_STEP_ALLOWANCE_S * dt) * (1.0 + SPEED_SLACK) + RATE_ROUNDING_RAD
        bad = off > tol
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            k = a + i
            out.append(Violation(float(t[k]), "robot.trajectory.qd", f"J{j + 1} at {qd[k, j]:.6f} and {qd[k + 1, j]:.6f} "
                                 f"rad/s does not match the positions, which move {moved[i, j] / dt[i, 0]:.6f} rad/s "
                                 f"on average over the next {dt[i, 0]:.4f} s (the controller is sent these velocities)"))
            break
    return out


def _check_segments(plan: PlanFile, makespan: float, t: np.ndarray, Q: np.ndarray) -> list[Violation]:
    """The segment table: in order from the first sample to the makespan, every segment of some
    duration, never overlapping, the robot standing still in the waits between them (the exports
    turn a gap into a wait), and each stroke segment at its hole's drill times."""
    out: list[Violation] = []
    segs = plan.segments
    if not segs:
        return [Violation(None, "segments", "missing or empty: the table of home moves, transfers and strokes that "
                          "the exports build their controller programs from")]
    if abs(segs[0].start_s - float(t[0])) > TIME_SLACK_S:
        out.append(Violation(segs[0].start_s, f"segments[0] ({segs[0].kind.value})", f"starts at {segs[0].start_s:.6f} "
                             f"s, not at the first sample {float(t[0]):.6f} s"))
    prev = float(t[0])
    for k, sg in enumerate(segs):
        a, b = sg.start_s, sg.end_s
        if a < prev - TIME_SLACK_S or b < a + TIME_SLACK_S:
            out.append(Violation(a, f"segments[{k}] ({sg.kind.value})", f"runs {a:.6f}-{b:.6f} s, overlapping the one "
                                 f"before (ends {prev:.6f} s), backwards or of no duration"))
        elif a > prev + TIME_SLACK_S:  # a wait: the robot stands still from the end before to this start
            i0 = int(np.searchsorted(t, prev - TIME_SLACK_S, side="left"))
            i1 = int(np.searchsorted(t, a + TIME_SLACK_S, side="right"))
            moved = float(np.abs(Q[i0:i1] - Q[i0]).max()) if i1 > i0 else 0.0
            if moved > ANGLE_SLACK_RAD:
                out.append(Violation(prev, f"segments[{k}] ({sg.kind.value})", f"the robot moves {moved:.6f} rad in the "
                                     f"wait from {prev:.6f} to {a:.6f} s, which no segment covers"))
        prev = max(prev, b)
    if abs(prev - makespan) > TIME_SLACK_S:
        out.append(Violation(prev, "segments", f"end at {prev:.6f} s, not at the makespan {makespan:.6f} s"))
    drill = {h.id: (h.drill_start_s, h.drill_end_s) for h in plan.holes}
    strokes = [sg for sg in segs if sg.kind is SegmentKind.STROKE]
    for sg in strokes:
        d = drill.get(sg.hole)
        if d is None or abs(d[0] - sg.start_s) > TIME_SLACK_S or abs(d[1] - sg.end_s) > TIME_SLACK_S:
            out.append(Violation(sg.start_s, f"stroke segment of hole {sg.hole}",
                                 f"runs {sg.start_s:.6f}-{sg.end_s:.6f} s, not at the hole's drill times {d}"))
    stroked = [sg.hole for sg in strokes]
    if len(strokes) != len(drill) or set(stroked) != set(drill):
        twice = sorted({h for h in stroked if stroked.count(h) > 1})
        none = sorted(set(drill) - set(stroked))
        out.append(Violation(None, "segments", f"{len(strokes)} stroke segments for {len(drill)} holes"
                             + (f"; twice: {', '.join(twice)}" if twice else "")
                             + (f"; none for: {', '.join(none)}" if none else "")))
    return out


def validate_plan(plan: PlanFile | Mapping[str, Any]) -> list[Violation]:
    """Every violation found in ``plan`` (the typed model, or a plan-file dict; empty when valid)."""
    return validate_plan_report(plan)[0]


def validate_plan_report(plan: PlanFile | Mapping[str, Any]) -> tuple[list[Violation], CollisionReport | None]:
    """Every violation found in ``plan`` (the typed model, or a plan-file dict), and what the
    collision pass measured (None when the plan could not be checked)."""
    typed = as_plan_file(plan)
    if isinstance(typed, Violation):
        return [typed], None
    try:
        return _validate(typed)
    except MissingField as exc:
        return [missing_field(exc)], None


def _validate(plan: PlanFile) -> tuple[list[Violation], CollisionReport | None]:
    """:func:`validate_plan_report` on the typed model (MissingField when it leaves out a field a check needs)."""
    out: list[Violation] = []
    robot = plan.robot
    tr = robot.trajectory
    if isinstance(tr, TrajectoryRef):
        return [Violation(None, "robot.trajectory", f"the samples are not loaded (a reference to {tr.file}: read "
                          "the plan with load_plan)")], None
    try:
        t = np.asarray(tr.t, dtype=float)
        Q = np.asarray(tr.q, dtype=float)
        qd, qdd = (None if x is None else np.asarray(x, dtype=float) for x in (tr.qd, tr.qdd))
        rates = [x for x in (qd, qdd) if x is not None]
    except (TypeError, ValueError):
        return [Violation(None, "robot.trajectory", "t, q, qd and qdd must be numbers")], None
    if t.ndim != 1 or Q.ndim != 2 or Q.shape[1:] != (6,) or len(t) != len(Q) or len(t) < 2:
        return [Violation(None, "robot.trajectory", f"t must be one time per sample and q one row of 6 angles per "
                          f"sample, at least 2 (got shapes {t.shape} and {Q.shape})")], None
    if any(x.shape != Q.shape for x in rates):
        return [Violation(None, "robot.trajectory", f"qd and qdd must have q's shape {Q.shape}")], None
    for name, x in (("t", t), ("q", Q), *zip(("qd", "qdd"), rates)):
        if not np.all(np.isfinite(x)):
            i = int(np.argmax(~np.isfinite(x).reshape(len(x), -1).all(axis=1)))
            return [Violation(None, f"robot.trajectory.{name}", f"sample {i} is not finite")], None
    out += _check_rigid(robot)
    out += _check_hole_lists(plan)
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        out.append(Violation(float(t[i]), "robot.trajectory", "time does not increase"))
    lim = np.asarray(robot.joint_limits, dtype=float)
    for j in range(Q.shape[1]):
        bad = np.where((Q[:, j] < lim[j, 0] - ANGLE_SLACK_RAD) | (Q[:, j] > lim[j, 1] + ANGLE_SLACK_RAD))[0]
        if len(bad):
            i = int(bad[0])
            out.append(Violation(float(t[i]), f"joint J{j + 1}", f"at {Q[i, j]:.6f} rad, outside its limits "
                                 f"[{lim[j, 0]:.6f}, {lim[j, 1]:.6f}] rad"))
    eta = robot.eta
    vmax = np.asarray(robot.velocity_limits, dtype=float)
    # Largest joint step and speed between samples, in chunks (a 1000-hole paper plan has 1.9
    # million samples; whole-array temporaries took 0.5 GB).
    step_max, step_at, ratio_max, ratio_at, speed_at = 0.0, (0, 0), 0.0, (0, 0), 0.0
    for a in range(0, len(Q) - 1, VALIDATE_CHUNK_SAMPLES):
        b = min(len(Q), a + VALIDATE_CHUNK_SAMPLES + 1)
        steps = np.abs(np.diff(Q[a:b], axis=0))
        si, sj = (int(x) for x in np.unravel_index(np.argmax(steps), steps.shape))
        if steps[si, sj] > step_max:
            step_max, step_at = float(steps[si, sj]), (a + si, sj)
        dt = np.diff(t[a:b])[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(dt > 0, steps / dt, 0.0)
        r = speed / vmax
        ri, rj = (int(x) for x in np.unravel_index(np.argmax(r), r.shape))
        if r[ri, rj] > ratio_max:
            ratio_max, ratio_at, speed_at = float(r[ri, rj]), (a + ri, rj), float(speed[ri, rj])
    if step_max > eta + ANGLE_SLACK_RAD:
        i, j = step_at
        out.append(Violation(float(t[i + 1]), f"joint J{j + 1}", f"changes by {step_max:.6f} rad between samples, "
                             f"more than eta = {eta:.6f} rad"))
    if ratio_max > 1.0 + SPEED_SLACK:
        i, j = ratio_at
        out.append(Violation(float(t[i + 1]), f"joint J{j + 1}", f"moves at {speed_at:.4f} rad/s, above its "
                             f"{vmax[j]:.4f} rad/s limit"))
    out += _check_accelerations(plan, t, Q)
    out += _check_rates(robot, t, Q, qd, qdd)
    makespan = plan.makespan_s
    if abs(makespan - float(t[-1])) > TIME_SLACK_S:
        out.append(Violation(makespan, "makespan_s", f"differs from the trajectory's end {t[-1]:.6f} s"))
    out.extend(_check_segments(plan, makespan, t, Q))
    lb = plan.diagnostics.lower_bound_s
    if lb is not None and lb > makespan + TIME_SLACK_S:
        out.append(Violation(None, "diagnostics.lower_bound_s", f"{lb:.6f} s is above the makespan "
                             f"{makespan:.6f} s: not a lower bound"))
    model, fid = model_from_plan(robot)
    home = np.asarray(robot.home, dtype=float)
    for end, name in ((Q[0], "start"), (Q[-1], "end")):
        if np.abs(end - home).max() > ANGLE_SLACK_RAD:
            out.append(Violation(float(t[0] if name == "start" else t[-1]), "robot", f"not at home at the {name}"))
    out.extend(_check_strokes(plan, t, Q, model, fid))
    collisions, report = check_collisions(plan, t, Q, Violation)
    out.extend(collisions)
    from coordplan.plan.validate_fixture import fixture_violations  # it imports this module's slacks

    out.extend(fixture_violations(plan))
    return out, report


#: Slack on a rotation's orthonormality, |R^T R - I| and |det R - 1| [-] (the file's 1e-9 digits
#: give ~1e-9; assumption: 1e-6 refuses a tool turned or stretched by a hand edit, never round-off).
ROTATION_SLACK = 1e-6


def _check_rigid(robot: RobotInfo) -> list[Violation]:
    """The tool and the base placement are rigid transforms: orthonormal rotation, det +1, the last
    row (0, 0, 0, 1). A stretched or sheared matrix would move the drill axis without the axis
    check seeing it."""
    out = []
    for name, m in (("robot.tool", robot.tool), ("robot.base_in_world", robot.base_in_world)):
        T = np.asarray(m, dtype=float)
        R = T[:3, :3]
        err = max(float(np.abs(R.T @ R - np.eye(3)).max()), abs(float(np.linalg.det(R)) - 1.0),
                  float(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max()))
        if err > ROTATION_SLACK:
            out.append(Violation(None, name, f"is not a rigid transform (its rotation is off orthonormal by {err:.2e}; "
                                 f"tolerance {ROTATION_SLACK:g})"))
    return out


def _check_hole_lists(plan: PlanFile) -> list[Violation]:
    """Every hole of the problem's table is drilled once, the count agrees, and each support holds
    drilled holes only."""
    out = []
    drilled = [h.id for h in plan.holes]
    seen: set[str] = set()
    for hid in drilled:
        if hid in seen:
            out.append(Violation(None, f"hole {hid}", "is drilled twice (listed twice in holes)"))
        seen.add(hid)
    table = [r.id for r in plan.problem.hole_table or []]
    for hid in table:
        if hid not in seen:
            out.append(Violation(None, f"hole {hid}", "is in the problem's hole table but never drilled"))
    if plan.problem.holes is not None and plan.problem.holes != len(drilled):
        out.append(Violation(None, "problem.holes", f"says {plan.problem.holes} holes; the plan drills {len(drilled)}"))
    for s in plan.supports:
        for hid in s.holes:
            if hid not in seen:
                out.append(Violation(s.engaged_s, f"support {s.index + 1}", f"holds hole {hid}, which the plan does "
                                     "not drill"))
    return out


def _check_strokes(plan: PlanFile, t: np.ndarray, Q: np.ndarray, model: pin.Model, fid: int) -> list[Violation]:
    out = []
    proc = plan.process
    sheet = require(plan.sheet, "sheet")
    tol_p, tol_a, v = proc.position_tolerance_mm, proc.axis_tolerance_rad, proc.tool_feed_mm_s
    ftol = DEFAULT_FEED_TOLERANCE if proc.feed_tolerance is None else proc.feed_tolerance
    depth, clearance = proc.drill_depth_mm, proc.clearance_mm
    prev_end = -math.inf
    table = {r.id: r for r in plan.problem.hole_table or []}
    for h in plan.holes:
        hid = h.id
        t0, t1 = h.drill_start_s, h.drill_end_s
        if not t0 < t1:
            out.append(Violation(t0, f"hole {hid}", "drill_end_s is not after drill_start_s"))
            continue
        if t0 < prev_end - TIME_SLACK_S:
            out.append(Violation(t0, f"hole {hid}", "drilled while the previous hole is still being drilled"))
        prev_end = t1
        m = np.where((t >= t0 - TIME_SLACK_S) & (t <= t1 + TIME_SLACK_S))[0]
        if len(m) < 3:
            out.append(Violation(t0, f"hole {hid}", "no trajectory samples during its stroke"))
            continue
        P, Z = tool_positions(model, fid, Q[m])
        pos = np.asarray(h.position)
        # The hole and its normal from the problem (the hole table as given, else the sheet's own
        # surface in the file), never the planner's copy in holes[].
        row = table.get(hid)
        if table and row is None:
            out.append(Violation(None, f"hole {hid}", "is not in the problem's hole table"))
        if row is not None and math.hypot(pos[0] - row.x_mm, pos[1] - row.y_mm) > LENGTH_SLACK_MM:
            out.append(Violation(None, f"hole {hid}", f"drilled at ({pos[0]:.3f}, {pos[1]:.3f}) mm, not at the hole "
                                 f"table's ({row.x_mm:.3f}, {row.y_mm:.3f}) mm"))
        if row is not None and row.z_mm is not None and abs(pos[2] - row.z_mm) > LENGTH_SLACK_MM:
            out.append(Violation(None, f"hole {hid}", f"drilled at z {pos[2]:.3f} mm, not at the hole table's "
                                 f"{row.z_mm:.3f} mm"))
        if row is not None and row.normal is not None:
            n = np.asarray(row.normal)
            n = n / np.linalg.norm(n)
            normal_from = "hole table's normal"
        else:
            n = surface_normal(sheet, float(pos[0]), float(pos[1]))
            normal_from = "sheet normal"
        z_s = float(surface_height(sheet, pos[0], pos[1]))
        if not math.isfinite(z_s) or not np.all(np.isfinite(n)):
            out.append(Violation(None, f"hole {hid}", "lies off the sheet's surface mesh"))
            continue
        if abs(z_s - pos[2]) > tol_p:
            out.append(Violation(None, f"hole {hid}", f"lies {pos[2] - z_s:+.3f} mm off the sheet's surface "
                                 f"(tolerance {tol_p:g} mm)"))
        rel = P - pos
        along = rel @ n
        lateral = np.linalg.norm(rel - along[:, None] * n[None, :], axis=1)
        if lateral.max() > tol_p:
            i = int(np.argmax(lateral))
            out.append(Violation(float(t[m[i]]), f"hole {hid}", f"TCP {lateral.max():.4f} mm off the hole's axis "
                                 f"(tolerance {tol_p:g} mm)"))
        ang = np.arccos(np.clip(-(Z @ n), -1.0, 1.0))
        if ang.max() > tol_a:
            i = int(np.argmax(ang))
            out.append(Violation(float(t[m[i]]), f"hole {hid}", f"drill axis {math.degrees(ang.max()):.3f} deg off the "
                                 f"{normal_from} (tolerance {math.degrees(tol_a):.3f} deg)"))
        if along.min() > -depth + tol_p:
            out.append(Violation(t0, f"hole {hid}", f"drill reaches only {-along.min():.3f} mm deep, not {depth:g} mm"))
        if abs(along[0] - clearance) > tol_p or abs(along[-1] - clearance) > tol_p:
            out.append(Violation(t0, f"hole {hid}", "stroke does not start and end at the approach point"))
        # Feed: chord speeds between samples, except the pairs around the turn at the bottom, and
        # the ramps the plan declares at the start, the bottom and the end (where the joints could
        # not take an instant start or reversal); nowhere faster than the feed.
        dts = np.diff(t[m])
        dz = np.diff(along)
        spd = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.maximum(dts, 1e-12)
        moving = np.abs(dz) > 1e-9
        same_dir = np.r_[True, np.sign(dz[1:]) == np.sign(dz[:-1])] & np.r_[np.sign(dz[:-1]) == np.sign(dz[1:]), True]
        ramps = h.ramps_s
        r0, rb, r1 = (0.0, 0.0, 0.0) if ramps is None else (ramps.start, ramps.bottom, ramps.end)
        t_bottom = float(t[m][int(np.argmin(along))])
        lo_t, hi_t = t[m][:-1], t[m][1:]
        in_ramp = np.zeros(len(lo_t), dtype=bool)
        for w0, w1, on in ((t0, t0 + r0, r0 > 0), (t_bottom - rb, t_bottom + rb, rb > 0), (t1 - r1, t1, r1 > 0)):
            if on:  # a chord that overlaps the ramp, or ends within RAMP_PAD_S of it, is not at the constant feed
                in_ramp |= (hi_t > w0 - RAMP_PAD_S) & (lo_t < w1 + RAMP_PAD_S)
        dt_min = min(MIN_CHORD_DT_S, FEED_CHORD_ROUNDING_MM / (0.5 * ftol * v))  # chords longer than round-off
        fast = moving & (dts >= dt_min) & (spd > v * (1 + ftol))
        if fast.any():
            i = int(np.where(fast)[0][0])
            out.append(Violation(float(t[m[i]]), f"hole {hid}", f"TCP speed {spd[i]:.3f} mm/s during the stroke, faster "
                                 f"than the tool feed {v:g} mm/s by more than {100 * ftol:g} %"))
        use = moving & same_dir & (dts >= dt_min) & ~in_ramp
        if use.any():
            err = np.abs(spd[use] - v) / v
            if err.max() > ftol:
                i = int(np.where(use)[0][int(np.argmax(err))])
                out.append(Violation(float(t[m[i]]), f"hole {hid}", f"TCP speed {spd[i]:.3f} mm/s during the stroke, "
                                     f"off the tool feed {v:g} mm/s by more than {100 * ftol:g} %"))
    return out
