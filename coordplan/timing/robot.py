"""Time the whole robot motion: home moves, transfers and strokes, in paper or fast mode."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from coordplan.kinematics.casadi_fk import fk_function
from coordplan.manipulator.result import PathResult
from coordplan.manipulator.waypoints import segment_waypoints
from coordplan.problem.job import Problem
from coordplan.timing.paths import joint_path
from coordplan.timing.pieces import ConstantFeed, Hold, RuckigMove, Chain, ruckig_move, toppra_move
from coordplan.timing.settings import Mode, TimingSettings
from coordplan.timing.stroke import FeedLimit, check_feed


@dataclass
class RobotSegment:
    """One timed robot segment.

    Attributes:
        kind: ``home-move``, ``transfer`` or ``stroke`` (a stroke holds down, dwell and up).
        hole: Hole index (stroke: its hole; transfer: the hole it leaves, -1 before the first).
        hole_id: That hole's id ("" when none).
        method: What timed it: ``constant feed``, ``ruckig``, ``toppra``, ``ruckig (paper duration)``.
        duration: [s].
        piece: The sampler.
        q_start: Configuration at its start [rad].
        q_end: Configuration at its end [rad].
        time_spent: Seconds the timing method took to compute it.
        feed_limit: For strokes: the fastest feasible feed.
        waypoints: NLP waypoints it passes through (path-following pieces) or spans (Ruckig).
    """

    kind: str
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


@dataclass
class RobotTiming:
    """Every robot segment in motion order, with timing statistics."""

    mode: Mode
    segments: list[RobotSegment]
    toppra_time: float = 0.0
    ruckig_time: float = 0.0
    feed_time: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def duration(self) -> float:
        """Robot motion alone, no waits [s]."""
        return float(sum(s.duration for s in self.segments))

    def summary(self) -> dict:
        """JSON-ready summary."""
        methods: dict[str, int] = {}
        for s in self.segments:
            methods[s.method] = methods.get(s.method, 0) + 1
        return {"mode": self.mode.value, "robot_motion_s": self.duration, "segments": len(self.segments),
                "methods": methods, "toppra_time_s": self.toppra_time, "ruckig_time_s": self.ruckig_time,
                "feed_check_time_s": self.feed_time, "notes": list(self.notes)}


def _line_deviation(robot, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Largest TCP distance from segment a-b [mm] and largest drill-axis tilt from -z [rad]."""
    fk = fk_function(robot).map(q.shape[0])
    p, R = fk(q.T)
    p = np.asarray(p).T
    z = np.asarray(R)[:, 2::3].T
    ab = b - a
    L2 = float(ab @ ab)
    t = np.clip(((p - a) @ ab) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
    dev = np.linalg.norm(p - (a + t[:, None] * ab), axis=1).max()
    tilt = float(np.arccos(np.clip(-z[:, 2], -1.0, 1.0)).max())
    return float(dev), tilt


#: Samples of a Ruckig transfer checked against the tube.
TUBE_SAMPLES = 24


def time_robot(problem: Problem, path: PathResult, settings: TimingSettings = TimingSettings(),
               transfer_cone: float | None = None) -> RobotTiming:
    """Time every robot segment of ``path`` (see the module docs and ``docs/timing.md``).

    Raises:
        InfeasibleError: a stroke whose feed the joints cannot follow (naming stroke and joint).
        SolverError: TOPP-RA or Ruckig failed.
    """
    robot = problem.workcell.robot
    proc = problem.workcell.process
    if transfer_cone is None:  # the NLP's own cone (PathSettings' default)
        from coordplan.manipulator.settings import PathSettings

        transfer_cone = PathSettings().transfer_cone
    wps, Q = path.waypoints, path.q
    v = proc.tool_feed
    timing = RobotTiming(settings.mode, [])
    ids = wps.hole_ids
    lift = float(np.linalg.norm(wps.positions[0] - wps.positions[wps.segments[0].end]))
    home = np.array(robot.home)

    def home_move(q0: np.ndarray, q1: np.ndarray, hole_idx: int, paper_duration: float) -> RobotSegment:
        t0 = time.perf_counter()
        if settings.mode == Mode.PAPER:
            mv = ruckig_move(robot, q0, q1, minimum_duration=max(0.0, paper_duration))
            method = "ruckig (paper duration)"
            if mv.duration > paper_duration + 1e-9:
                timing.notes.append(f"home move near hole {ids[hole_idx]} needs {mv.duration:.3f} s, longer "
                                    f"than the paper's {paper_duration:.3f} s")
        else:
            mv = ruckig_move(robot, q0, q1)
            method = "ruckig"
        dt = time.perf_counter() - t0
        timing.ruckig_time += dt
        return RobotSegment("home-move", -1 if q0 is home else hole_idx, "", method, mv.duration, mv, q0, q1, dt)

    first, last = problem.job.holes[0], problem.job.holes[-1]
    home_p = np.asarray(fk_function(robot)(home)[0]).ravel()
    d_first = math.hypot(first.x - home_p[0], first.y - home_p[1])
    d_last = math.hypot(last.x - home_p[0], last.y - home_p[1])
    # Paper Eq. 12 for the first hole: the TCP reaches it d_xy(home, hole)/tool_v after the start;
    # the descent from the lift point takes lift/tool_v of that.
    timing.segments.append(home_move(home, Q[0], 0, d_first / v - lift / v))
    for seg in wps.segments:
        if seg.kind == "stroke":
            t0 = time.perf_counter()
            down = joint_path(wps, Q, seg)
            lim = check_feed(robot, down, v, ids[seg.hole], settings.toppra_gridpoints_per_waypoint)
            timing.feed_time += time.perf_counter() - t0
            up = joint_path(wps, Q, seg, reverse=True)
            parts = [ConstantFeed(down, v)]
            if proc.dwell > 0:
                parts.append(Hold(down.q[-1], proc.dwell))
            parts.append(ConstantFeed(up, v))
            piece = Chain(parts)
            timing.segments.append(RobotSegment("stroke", seg.hole, ids[seg.hole], "constant feed",
                                                piece.duration, piece, down.q[0], up.q[-1], 0.0, lim,
                                                down.waypoints))
            continue
        jp = joint_path(wps, Q, seg)
        hole_id = ids[seg.hole] if seg.hole >= 0 else ""
        if settings.mode == Mode.PAPER:
            piece = ConstantFeed(jp, v)
            timing.segments.append(RobotSegment("transfer", seg.hole, hole_id, "constant feed", piece.duration,
                                                piece, jp.q[0], jp.q[-1], 0.0, None, jp.waypoints))
            continue
        t0 = time.perf_counter()
        mv: RuckigMove | None = ruckig_move(robot, jp.q[0], jp.q[-1])
        timing.ruckig_time += time.perf_counter() - t0
        ts = np.linspace(0.0, mv.duration, TUBE_SAMPLES)
        qs = mv.sample(ts)[0]
        a, b = wps.positions[seg.start], wps.positions[seg.end]
        dev, tilt = _line_deviation(robot, qs, a, b)
        if dev <= settings.tube and tilt <= transfer_cone:
            timing.segments.append(RobotSegment("transfer", seg.hole, hole_id, "ruckig", mv.duration, mv,
                                                jp.q[0], jp.q[-1], time.perf_counter() - t0, None,
                                                tuple(segment_waypoints(wps, seg))))
            continue
        t1 = time.perf_counter()
        tp = toppra_move(robot, jp, settings.toppra_gridpoints_per_waypoint, settings.toppra_limit_fraction)
        dt = time.perf_counter() - t1
        timing.toppra_time += dt
        timing.segments.append(RobotSegment("transfer", seg.hole, hole_id, "toppra", tp.duration, tp,
                                            jp.q[0], jp.q[-1], dt, None, jp.waypoints))
    timing.segments.append(home_move(Q[-1], home, len(ids) - 1, d_last / v - lift / v))
    return timing
