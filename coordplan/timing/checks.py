"""Checks on the sampled trajectory; a trajectory that fails one is an error, not a result."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from coordplan.kinematics.casadi_fk import evaluate, fk_function, mapped, tcp_velocity_function
from coordplan.manipulator.result import PathResult
from coordplan.manipulator.waypoints import SegmentKind
from coordplan.problem.job import Problem
from coordplan.timing.clearance import CHUNK_SAMPLES, ClearanceCheck, thinned
from coordplan.timing.motion import MotionError, departures, motion_sampler
from coordplan.timing.robot import RobotTiming
from coordplan.timing.settings import Mode, TimingSettings
from coordplan.timing.trajectory import SAMPLE_DIGITS, Trajectory
from coordplan.violation import Violation

if TYPE_CHECKING:
    from coordplan.problem.workcell import Robot

#: Slack on limits for floating-point round-off (relative).
LIMIT_SLACK = 1e-6
#: Slack on joint position limits [rad] (IPOPT meets bounds to its constraint tolerance).
POSITION_SLACK_RAD = 1e-8
#: Shortest sample interval a jerk is read over [s] (assumption: the samples' times and
#: accelerations are rounded to 1e-9, so over 1e-5 s a finite difference errs by at most 1e-4 of
#: itself; two samples a nanosecond apart, where one segment's rounded end meets the next's
#: start, carry round-off alone and read 1.003 x the limit on a Ruckig move that keeps it).
JERK_MIN_DT_S = 1e-5
#: Slack on clearances [mm] (IPOPT meets its rows to 1e-8; the samples between waypoints keep
#: the planner's margin).
CLEARANCE_SLACK_MM = 1e-6


@dataclass
class TrajectoryChecks:
    """What the checks found: ``violations`` is empty for a valid trajectory."""

    violations: list[Violation] = field(default_factory=list)
    max_velocity_ratio: float = 0.0
    max_acceleration_ratio: float = 0.0
    max_jerk_ratio: float = 0.0
    max_feed_error: float = 0.0
    max_waypoint_error: float = 0.0
    min_clearance: float = float("inf")
    min_clearance_time: float = 0.0
    min_clearance_body: str = ""
    min_bit_height: float = float("inf")

    @property
    def ok(self) -> bool:
        return not self.violations


def tcp_positions(robot: Robot, q: np.ndarray) -> np.ndarray:
    """TCP positions (N, 3) [mm] for joint rows q (N, 6)."""
    return evaluate(mapped(fk_function(robot.chain), q.shape[0]), q.T)[0].T


def check_trajectory(problem: Problem, path: PathResult, timing: RobotTiming, traj: Trajectory,
                     settings: TimingSettings) -> TrajectoryChecks:
    """Joint limits, speeds, accelerations (jerk on Ruckig segments in fast mode), stroke feed
    within tolerance, the TCP through every NLP waypoint on path-following segments, every arm
    body at least the clearance above the sheet at every sample, and the bit above the surface by
    its clearance outside the strokes."""
    robot = problem.workcell.robot
    res = TrajectoryChecks()
    lo, hi = np.array(robot.lower_effective), np.array(robot.upper)
    vmax, amax, jmax = np.array(robot.velocity), np.array(robot.acceleration), np.array(robot.jerk)
    bad = np.where((traj.q < lo - POSITION_SLACK_RAD) | (traj.q > hi + POSITION_SLACK_RAD))
    if len(bad[0]):
        i, j = bad[0][0], bad[1][0]
        res.violations.append(Violation(float(traj.t[i]), f"J{j + 1}", f"at {traj.q[i, j]:.4f} rad outside its limits"))
    # In chunks of samples: a 1000-hole paper plan has 1.9 million (temporaries stay ~100 MB).
    allowed = amax * settings.period * settings.velocity_step_periods
    peak: dict[str, tuple[float, int, int]] = {"velocity": (0.0, 0, 0), "acceleration": (0.0, 0, 0), "step": (0.0, 0, 0)}
    n = len(traj.t)
    for lo_i in range(0, n, CHUNK_SAMPLES):
        hi_i = min(n, lo_i + CHUNK_SAMPLES)
        for what, x, lim in (("velocity", traj.qd, vmax), ("acceleration", traj.qdd, amax)):
            r = np.abs(x[lo_i:hi_i]) / lim
            i, j = np.unravel_index(np.argmax(r), r.shape)
            if r[i, j] > peak[what][0]:
                peak[what] = (float(r[i, j]), lo_i + int(i), int(j))
        # Velocity steps between samples (the paper's instant start at constant feed) must be
        # reachable within velocity_step_periods controller periods at the acceleration limit.
        top = min(n, hi_i + 1)
        if top - lo_i >= 2:
            dqd = np.abs(np.diff(traj.qd[lo_i:top], axis=0))
            dt = np.diff(traj.t[lo_i:top])[:, None]
            step = np.where(dqd > amax * dt * (1 + LIMIT_SLACK) + 1e-12, dqd / allowed, 0.0)
            if step.size:
                i, j = np.unravel_index(np.argmax(step), step.shape)
                if step[i, j] > peak["step"][0]:
                    peak["step"] = (float(step[i, j]), lo_i + int(i), int(j))
    res.max_velocity_ratio = peak["velocity"][0]
    res.max_acceleration_ratio = peak["acceleration"][0]
    for what in ("velocity", "acceleration"):
        r, i, j = peak[what]
        if r > 1.0 + LIMIT_SLACK:
            res.violations.append(Violation(float(traj.t[i]), f"J{j + 1}", f"{what} at {r:.3f} x its limit"))
    r, i, j = peak["step"]
    if r > 1.0 + LIMIT_SLACK:
        jump = abs(traj.qd[i + 1, j] - traj.qd[i, j])
        res.violations.append(Violation(float(traj.t[i]), f"J{j + 1}", f"velocity jumps by {jump:.4f} rad/s"))
    bounds = np.append(np.searchsorted(traj.t, [r.start for r in traj.segments], side="left"), len(traj.t))
    if settings.mode == Mode.FAST:
        for k, seg in enumerate(timing.segments):
            if not seg.method.startswith("ruckig"):
                continue
            m = np.arange(bounds[k], bounds[k + 1])
            m = m[traj.segment_of[m] == k]
            if len(m) < 3:
                continue
            dt = np.diff(traj.t[m])
            wide = dt >= JERK_MIN_DT_S
            if not wide.any():
                continue
            jerk = np.abs(np.diff(traj.qdd[m], axis=0)[wide] / dt[wide][:, None])
            # Ruckig's jerk is piecewise constant: the finite difference between samples is exact
            # inside a phase; a sample pair straddling a phase switch averages two phases.
            r = float((jerk / jmax).max())
            res.max_jerk_ratio = max(res.max_jerk_ratio, r)
            if r > 1.0 + 1e-3:
                res.violations.append(Violation(None, f"segment {k} ({seg.kind})", f"jerk at {r:.3f} x its limit"))
    # Stroke feed: TCP speed |Jp(q) qd| at every sample of every stroke (dwell samples excluded).
    v = problem.workcell.process.tool_feed
    stroke_idx = [k for k, s in enumerate(timing.segments) if s.kind == "stroke"]
    cruise = np.zeros(len(traj.t), dtype=bool)
    for k in stroke_idx:
        sel = np.where(traj.segment_of == k)[0]
        if len(sel):
            cruise[sel] = timing.segments[k].piece.cruising(traj.t[sel] - traj.segments[k].start)  # type: ignore[attr-defined]
    m = np.where(cruise & (np.abs(traj.qd).max(axis=1) > 0))[0]
    if len(m):
        f = tcp_velocity_function(robot.chain)
        vel = np.concatenate([evaluate(mapped(f, len(c)), traj.q[c].T, traj.qd[c].T)[0]
                              for c in np.array_split(m, -(-len(m) // CHUNK_SAMPLES))], axis=1)
        spd = np.linalg.norm(vel, axis=0)
        err = np.abs(spd - v) / v
        res.max_feed_error = float(err.max())
        if res.max_feed_error > settings.feed_tolerance:
            i = m[int(np.argmax(err))]
            res.violations.append(Violation(float(traj.t[i]), f"stroke of hole {timing.segments[traj.segment_of[i]].hole_id}",
                                            f"TCP speed {spd[int(np.argmax(err))]:.3f} mm/s, off the tool feed by "
                                            f"{100 * res.max_feed_error:.2f} %"))
    # Clearance: every sample's bodies above the sheet by the clearance; the bit outside strokes.
    # Thinned to samples at most clearance_check_periods apart at the joints' speed limits (the
    # validator checks every sample): paper mode's 5 mm/s moves would otherwise be checked
    # hundreds of times per millimetre.
    cc = ClearanceCheck(problem)
    step = np.asarray(robot.velocity) * settings.period * settings.clearance_check_periods
    kept = thinned(traj.q, step)
    margin, disc = cc.margins(traj.q[kept])
    i = int(np.argmin(margin))
    k_min = int(kept[i])
    res.min_clearance = float(margin[i] + problem.workcell.collision.clearance)
    res.min_clearance_time = float(traj.t[k_min])
    res.min_clearance_body = cc.body_name(int(disc[i]))
    if margin[i] < -CLEARANCE_SLACK_MM:
        res.violations.append(Violation(float(traj.t[k_min]), f"the {res.min_clearance_body.replace('_', ' ')}",
                                        f"{res.min_clearance:.2f} mm from the sheet, closer than the "
                                        f"{problem.workcell.collision.clearance:g} mm clearance"))
    outside = np.flatnonzero(~np.isin(traj.segment_of, stroke_idx))
    if len(outside):
        outside = outside[thinned(traj.q[outside], step)]
        need = problem.workcell.collision.bit_clearance
        above = cc.bit_margins(traj.q[outside]) + need  # the bit's lowest point above the sheet
        j = int(np.argmin(above))
        res.min_bit_height = float(above[j])
        if above[j] < need - CLEARANCE_SLACK_MM:
            res.violations.append(Violation(float(traj.t[outside[j]]), "the drill bit",
                                            f"{above[j]:.2f} mm above the sheet outside a stroke, less than its "
                                            f"{need:g} mm clearance"))
    # Waypoints: path-following segments pass through their NLP waypoints' configurations (the
    # TCP of every segment's spline at its waypoints, in one evaluation).
    wps = path.waypoints
    at: list[np.ndarray] = []
    which: list[int] = []
    for seg in timing.segments:
        if seg.method.startswith("ruckig") or not seg.waypoints:
            continue
        spline = seg.piece.parts[0].path if seg.kind == SegmentKind.STROKE else getattr(seg.piece, "path", None)  # type: ignore[attr-defined]
        if spline is None:  # TOPP-RA: the spline through the waypoints is the path it times
            continue
        at.append(spline.spline(spline.at_waypoints()))
        which += spline.waypoints
    worst = 0.0
    if at:
        p = tcp_positions(robot, np.concatenate(at))
        worst = float(np.linalg.norm(p - wps.positions[which], axis=1).max())
    res.max_waypoint_error = worst
    if worst > problem.workcell.process.position_tolerance:
        res.violations.append(Violation(None, "the TCP", f"misses an NLP waypoint by {worst:.3g} mm"))
    res.violations += laws_reproduce(traj)
    return res


def laws_reproduce(traj: Trajectory) -> list[Violation]:
    """The segments' motion laws, as plan.json will hold them (times rounded to the file's 1e-9 s),
    against the samples: the laws must compute every sample again (within REPRODUCE_TOL), or the
    export's resampling would refuse the plan. One violation per quantity off, naming the segment."""
    rows = traj.segments
    if not rows or any(r.motion is None for r in rows):
        return [Violation(None, "segments", "a segment without its motion law")]
    try:
        ms = motion_sampler([(round(r.start, SAMPLE_DIGITS), round(r.end, SAMPLE_DIGITS), r.motion or {})
                             for r in rows])
    except MotionError as exc:
        return [Violation(None, "segments", str(exc))]
    return [Violation(d.time_s, f"segments[{d.segment}].motion",
                      f"{d.quantity} off the samples by {d.error:.3g} {d.unit} (more than {d.tolerance:g})")
            for d in departures(ms, traj.t, traj.q, traj.qd, traj.qdd)]
