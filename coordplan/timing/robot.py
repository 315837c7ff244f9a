"""Time the whole robot motion: home moves, transfers and strokes, in paper or fast mode."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from coordplan.kinematics.casadi_fk import evaluate, fk_function, mapped
from coordplan.manipulator.home import JointMove
from coordplan.manipulator.result import PathResult
from coordplan.manipulator.waypoints import SegmentKind, segment_waypoints
from coordplan.problem.job import Problem
from coordplan.timing.clearance import ClearanceCheck, thinned
from coordplan.timing.paths import JointPath, configuration_path, joint_path
from coordplan.timing.pieces import (
    Chain,
    ConstantFeed,
    Hold,
    RampedFeed,
    Stretched,
    ToppraPath,
    ruckig_move,
    toppra_move,
)
from coordplan.timing.settings import Mode, TimingSettings
from coordplan.timing.straight import FEED_ERROR_SHARE, reversed_path, straight_stroke
from coordplan.timing.stroke import FeedLimit, StrokeRamps, check_feed, stroke_ramps

if TYPE_CHECKING:
    from coordplan.problem.workcell import Robot
    from coordplan.timing.retime import Pair


@dataclass
class RobotSegment:
    """One timed robot segment.

    Attributes:
        kind: Home move, transfer or stroke (a stroke holds down, dwell and up).
        hole: Hole index (stroke: its hole; transfer: the hole it leaves, -1 before the first).
        hole_id: That hole's id ("" when none).
        method: What timed it: ``constant feed``, ``ruckig``, ``toppra``, ``ruckig (paper duration)``,
            ``toppra (paper duration)``.
        duration: [s].
        piece: The sampler.
        q_start: Configuration at its start [rad].
        q_end: Configuration at its end [rad].
        time_spent: Seconds the timing method took to compute it.
        feed_limit: For strokes: the fastest feasible feed.
        waypoints: NLP waypoints it passes through (path-following pieces) or spans (Ruckig).
        ramps: For strokes: where the feed ramps from or to rest (None: constant feed throughout).
    """

    kind: SegmentKind
    hole: int
    hole_id: str
    method: str
    duration: float
    piece: object
    q_start: np.ndarray
    q_end: np.ndarray
    time_spent: float = 0.0
    feed_limit: FeedLimit | None = None
    waypoints: tuple[int, ...] = ()
    ramps: StrokeRamps | None = None


@dataclass
class RobotTiming:
    """Every robot segment in motion order, with timing statistics."""

    mode: Mode
    segments: list[RobotSegment]
    toppra_time: float = 0.0
    ruckig_time: float = 0.0
    feed_time: float = 0.0
    notes: list[str] = field(default_factory=list)
    #: Pieces timed again because their first timing broke a limit (timing/retime.py), one line each.
    retimed: list[str] = field(default_factory=list)

    @property
    def duration(self) -> float:
        """Robot motion alone, no waits [s]."""
        return float(sum(s.duration for s in self.segments))

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary."""
        methods: dict[str, int] = {}
        for s in self.segments:
            methods[s.method] = methods.get(s.method, 0) + 1
        return {"mode": self.mode.value, "robot_motion_s": self.duration, "segments": len(self.segments),
                "methods": methods, "toppra_time_s": self.toppra_time, "ruckig_time_s": self.ruckig_time,
                "feed_check_time_s": self.feed_time, "notes": list(self.notes),
                "retimed": len(self.retimed), "retimed_pieces": list(self.retimed)}


def _line_deviation(robot: Robot, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Largest TCP distance from segment a-b [mm] and largest drill-axis tilt from -z [rad]."""
    p, R = evaluate(mapped(fk_function(robot.chain), q.shape[0]), q.T)
    p = p.T
    z = R[:, 2::3].T
    ab = b - a
    L2 = float(ab @ ab)
    t = np.clip(((p - a) @ ab) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
    dev = np.linalg.norm(p - (a + t[:, None] * ab), axis=1).max()
    tilt = float(np.arccos(np.clip(-z[:, 2], -1.0, 1.0)).max())
    return float(dev), tilt



#: Strokes and transfers from which a plan's are timed in two halves side by side [-] (assumption:
#: a fork and its worker cost ~0.1 s, the pieces' pickles back ~0.1 s at 1000 holes; scale_1000's
#: 2001 take 3-4 s; as timing/retime.py's SPLIT_CHECKS_SEGMENTS).
SPLIT_TIMING_SEGMENTS = 400


def _samples(duration: float, period: float) -> np.ndarray:
    """Sample times of a piece at the controller period, both ends included [s]."""
    return np.unique(np.append(np.arange(0.0, duration, period), duration))


def time_robot(problem: Problem, path: PathResult, settings: TimingSettings = TimingSettings(),
               transfer_cone: float | None = None, side: Pair | None = None) -> RobotTiming:
    """Time every robot segment of ``path`` (see the module docs and ``docs/timing.md``).

    Home moves: each phase (turn, unfold; fold, turn) a phase-synchronised Ruckig move along its
    straight joint line when every sample of it is clear of the sheet, else TOPP-RA along the
    planned configurations. Transfers in fast mode: a Ruckig joint-space move when its TCP stays
    in the tube, its drill axis in the cone and every sample clear, else TOPP-RA along the NLP path.

    ``side``: runs two calls side by side (coordplan.pipeline.side_by_side.beside), for the pieces'
    checks of a large plan (:func:`coordplan.timing.retime.retime_segments`); None: one after the
    other here.

    Raises:
        InfeasibleError: a stroke whose feed the joints cannot follow (naming stroke and joint).
        SolverError: TOPP-RA or Ruckig failed.
    """
    robot = problem.workcell.robot
    proc = problem.workcell.process
    if transfer_cone is None:
        transfer_cone = path.transfer_cone
    wps, Q = path.waypoints, path.q
    v = proc.tool_feed
    timing = RobotTiming(settings.mode, [])
    ids = wps.hole_ids
    lift = float(np.linalg.norm(wps.positions[0] - wps.positions[wps.segments[0].end]))
    home = np.array(robot.home)
    clearance = ClearanceCheck(problem)
    check_step = np.asarray(robot.velocity) * settings.period * settings.clearance_check_periods

    def toppra(jp: JointPath, per_waypoint: int | None = None, acc: RobotTiming = timing) -> ToppraPath:
        t1 = time.perf_counter()
        tp = toppra_move(robot, jp, per_waypoint or settings.toppra_gridpoints_per_waypoint,
                         settings.toppra_limit_fraction)
        acc.toppra_time += time.perf_counter() - t1
        return tp

    def home_move(move: JointMove, hole_idx: int, paper_duration: float, near: str) -> RobotSegment:
        """A home move: phase-synchronised Ruckig along the straight joint line between its ends
        when every sample of that line is clear, else TOPP-RA along the planned configurations;
        in paper mode at least the paper's duration."""
        t0 = time.perf_counter()
        minimum = paper_duration if settings.mode == Mode.PAPER else None
        piece: Any = None
        method = ""
        mv = ruckig_move(robot, move.start, move.end, minimum_duration=minimum, straight=True)
        timing.ruckig_time += time.perf_counter() - t0
        Qs = mv.sample(_samples(mv.duration, settings.period))[0]
        if clearance.clear(Qs[thinned(Qs, check_step)]):
            piece, method = mv, "ruckig" if minimum is None else "ruckig (paper duration)"
        else:
            tp = toppra(configuration_path(move.q), settings.toppra_gridpoints_per_home_waypoint)
            piece, method = tp, "toppra"
            if minimum is not None and tp.duration < minimum:
                piece, method = Stretched(tp, minimum), "toppra (paper duration)"
        if minimum is not None and piece.duration > minimum + 1e-9:
            timing.notes.append(f"home move near hole {near} needs {piece.duration:.3f} s, longer than the paper's "
                                f"{minimum:.3f} s")
        return RobotSegment(SegmentKind.HOME_MOVE, hole_idx, "", method, piece.duration, piece, move.start, move.end,
                            time.perf_counter() - t0)

    first, last = problem.job.holes[0], problem.job.holes[-1]
    home_p = np.asarray(fk_function(robot.chain)(home)[0]).ravel()
    d_first = math.hypot(first.x - home_p[0], first.y - home_p[1])
    d_last = math.hypot(last.x - home_p[0], last.y - home_p[1])
    # Paper Eq. 12 for the first hole: the TCP reaches it d_xy(home, hole)/tool_feed after the start;
    # the descent from the lift point takes lift/tool_feed of that.
    for mv_in in path.home_in:
        timing.segments.append(home_move(mv_in, -1, d_first / v - lift / v, ids[0]))

    def time_segments(segs: list[Any]) -> RobotTiming:
        """The strokes and transfers ``segs``, in order, timed (their segments, notes and
        timing statistics; the home moves are timed apart)."""
        acc = RobotTiming(settings.mode, [])
        for seg in segs:
            if seg.kind == SegmentKind.STROKE:
                t0 = time.perf_counter()
                down = joint_path(wps, Q, seg)
                made = straight_stroke(robot, down, wps.positions[list(down.waypoints)], settings.feed_tolerance)
                if made.added:  # configurations added on the line (timing/straight.py)
                    acc.notes.append(f"stroke of hole {ids[seg.hole]}: {made.added} configurations added on its "
                                     f"line, the spline's TCP speed off by {100 * made.before:.2f} % before, "
                                     f"{100 * made.after:.2f} % after")
                    down, up = made.path, reversed_path(made.path)
                else:  # the way up through the same waypoints (fitted only here: a straightened stroke has its own)
                    up = joint_path(wps, Q, seg, reverse=True)
                    if made.before > FEED_ERROR_SHARE * settings.feed_tolerance:
                        acc.notes.append(f"stroke of hole {ids[seg.hole]}: its spline's TCP speed is off by "
                                         f"{100 * made.before:.2f} % and could not be made straight (no configuration "
                                         "found on its line)")
                lim = check_feed(robot, down, v, ids[seg.hole], settings.toppra_gridpoints_per_waypoint)
                acc.feed_time += time.perf_counter() - t0
                allowed = np.array(robot.acceleration) * settings.period * settings.velocity_step_periods
                ramps = stroke_ramps(robot, down, v, allowed)
                parts: list[Any] = [RampedFeed(down, v, ramps.a, ramps.start, ramps.bottom) if ramps.any
                                    else ConstantFeed(down, v)]
                if proc.dwell > 0:
                    parts.append(Hold(down.q[-1], proc.dwell))
                parts.append(RampedFeed(up, v, ramps.a, ramps.bottom, ramps.end) if ramps.any else ConstantFeed(up, v))
                chain = Chain(parts)
                method = "constant feed" if not ramps.any else "constant feed, ramps"
                acc.segments.append(RobotSegment(SegmentKind.STROKE, seg.hole, ids[seg.hole], method,
                                                 chain.duration, chain, down.q[0], up.q[-1], 0.0, lim,
                                                 down.waypoints, ramps))
                continue
            jp = joint_path(wps, Q, seg)
            hole_id = ids[seg.hole] if seg.hole >= 0 else ""
            if settings.mode == Mode.PAPER:
                cf = ConstantFeed(jp, v)
                acc.segments.append(RobotSegment(SegmentKind.TRANSFER, seg.hole, hole_id, "constant feed", cf.duration,
                                                 cf, jp.q[0], jp.q[-1], 0.0, None, jp.waypoints))
                continue
            if seg.hole in path.free_transfers:  # issue 28, item 3: a joint-space transfer (no TCP line)
                t0 = time.perf_counter()
                mv = ruckig_move(robot, jp.q[0], jp.q[-1], straight=True)
                acc.ruckig_time += time.perf_counter() - t0
                qs = mv.sample(_samples(mv.duration, settings.period))[0]
                piece_f: Any = mv
                method_f = "ruckig (joint-space transfer)"
                if not clearance.clear(qs[thinned(qs, check_step)]):
                    piece_f, method_f = toppra(configuration_path(jp.q), acc=acc), "toppra (joint-space transfer)"
                acc.segments.append(RobotSegment(SegmentKind.TRANSFER, seg.hole, hole_id, method_f, piece_f.duration,
                                                 piece_f, jp.q[0], jp.q[-1], time.perf_counter() - t0))
                continue
            t0 = time.perf_counter()
            mv = ruckig_move(robot, jp.q[0], jp.q[-1])
            acc.ruckig_time += time.perf_counter() - t0
            qs = mv.sample(_samples(mv.duration, settings.period))[0]
            a, b = wps.positions[seg.start], wps.positions[seg.end]
            dev, tilt = _line_deviation(robot, qs, a, b)
            if dev <= settings.tube and tilt <= transfer_cone and clearance.clear(qs):
                acc.segments.append(RobotSegment(SegmentKind.TRANSFER, seg.hole, hole_id, "ruckig", mv.duration, mv,
                                                 jp.q[0], jp.q[-1], time.perf_counter() - t0, None,
                                                 tuple(segment_waypoints(wps, seg))))
                continue
            t1 = time.perf_counter()
            tp = toppra(jp, acc=acc)
            acc.segments.append(RobotSegment(SegmentKind.TRANSFER, seg.hole, hole_id, "toppra", tp.duration, tp,
                                             jp.q[0], jp.q[-1], time.perf_counter() - t1, None, jp.waypoints))
        return acc

    segs = list(wps.segments)
    if side is not None and len(segs) >= SPLIT_TIMING_SEGMENTS:  # (each segment's timing reads only its own)
        half = len(segs) // 2
        mine, later = side(lambda: time_segments(segs[:half]), lambda: time_segments(segs[half:]))
        halves = [mine, later.get()]
    else:
        halves = [time_segments(segs)]
    for part in halves:
        timing.segments += part.segments
        timing.notes += part.notes
        timing.toppra_time += part.toppra_time
        timing.ruckig_time += part.ruckig_time
        timing.feed_time += part.feed_time
    for mv_out in path.home_out:
        timing.segments.append(home_move(mv_out, len(ids) - 1, d_last / v - lift / v, ids[-1]))
    # Issue 28, item 4: every piece checked where it is made; one that breaks a limit is timed again.
    from coordplan.timing.retime import retime_segments

    timing.segments, timing.retimed = retime_segments(
        robot, timing.segments, settings.period, settings.velocity_step_periods,
        settings.toppra_gridpoints_per_waypoint, settings.toppra_limit_fraction, side=side)
    return timing
