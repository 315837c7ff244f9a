"""Robot motion rules, from the samples alone: joint limits, eta between samples, joint speeds,
accelerations (chord speeds), the qd and qdd columns a controller is sent."""

from __future__ import annotations

import numpy as np

from coordplan.planfile.model import PlanFile, RobotInfo
from coordplan.validator.common import (
    ANGLE_SLACK_RAD,
    SPEED_SLACK,
    TIME_SLACK_S,
    VALIDATE_CHUNK_SAMPLES,
    VELOCITY_STEP_ALLOWANCE_S,
    MissingField,
)
from coordplan.violation import Violation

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


#: The file's rounding of a position change against the trapezoid of its velocities [rad]
#: (positions and velocities are written to 1e-9; two positions, and dt x 1e-9 rad/s).
RATE_ROUNDING_RAD = 1e-8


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


def check_accelerations(plan: PlanFile, t: np.ndarray, Q: np.ndarray) -> list[Violation]:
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


def check_rates(robot: RobotInfo, t: np.ndarray, Q: np.ndarray, qd: np.ndarray | None = None,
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


def check_samples(robot: RobotInfo, t: np.ndarray, Q: np.ndarray) -> list[Violation]:
    """Time increases; every joint within its limits, changing by at most eta between samples and
    no faster than its speed limit (each rule names the first or worst joint)."""
    out: list[Violation] = []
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
    return out


def check_home(robot: RobotInfo, t: np.ndarray, Q: np.ndarray) -> list[Violation]:
    """The robot starts and ends at its home pose."""
    out: list[Violation] = []
    home = np.asarray(robot.home, dtype=float)
    for end, name in ((Q[0], "start"), (Q[-1], "end")):
        if np.abs(end - home).max() > ANGLE_SLACK_RAD:
            out.append(Violation(float(t[0] if name == "start" else t[-1]), "robot", f"not at home at the {name}"))
    return out
