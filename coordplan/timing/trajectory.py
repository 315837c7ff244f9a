"""The dense joint trajectory: every segment placed at its start time, sampled at the controller
period; the robot stands still between segments (waits the time plan inserts)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from coordplan.timing.motion import describe
from coordplan.timing.robot import RobotTiming


@dataclass(frozen=True)
class SegmentRow:
    """One row of the segment table (times in s, absolute); ``motion``: the law that reproduces its
    samples (timing/motion.py)."""

    kind: str
    hole_id: str
    start: float
    end: float
    method: str
    motion: dict[str, Any] | None = None


@dataclass(frozen=True)
class Trajectory:
    """Samples t (N,) [s], q, qd, qdd (N, 6) [rad, rad/s, rad/s^2], the segment table, and for
    each sample the index of the segment it belongs to (-1 while waiting between segments)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    segment_of: np.ndarray
    segments: tuple[SegmentRow, ...]

    @property
    def duration(self) -> float:
        """End time of the last sample [s]."""
        return float(self.t[-1])


#: Decimal places of every sample (the plan file's resolution, 1e-9 s, rad, rad/s, rad/s^2).
SAMPLE_DIGITS = 9
def sample_trajectory(timing: RobotTiming, period: float, starts: list[float] | None = None) -> Trajectory:
    """Sample ``timing`` at ``period``; ``starts`` are the segments' start times (default: back to back).

    Every segment's exact start and end instants are samples too, so each segment is seen whole.
    """
    segs = timing.segments
    if starts is None:
        starts, t = [], 0.0
        for s in segs:
            starts.append(t)
            t += s.duration
    ends = [st + s.duration for st, s in zip(starts, segs)]
    T = ends[-1]
    grid = np.arange(0.0, T, period)
    # Grid samples within 1 % of a period of a segment boundary add nothing but round-off.
    bounds = np.unique(np.concatenate([np.array(starts), np.array(ends)]))
    j = np.clip(np.searchsorted(bounds, grid), 1, len(bounds) - 1)
    gap = np.minimum(np.abs(grid - bounds[j - 1]), np.abs(bounds[j] - grid))
    grid = grid[gap >= 0.01 * period]
    # Rounded to 1e-9 s (the plan file's resolution) so no two samples share a written time.
    times = np.unique(np.round(np.concatenate([grid, np.array(starts), np.array(ends), [T]]), 9))
    q = np.zeros((len(times), 6))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    # A sample belongs to the last segment started at or before it (a shared instant: the later
    # segment); past that segment's end it is a wait, holding the segment's end configuration.
    owner = np.full(len(times), -1, dtype=int)
    first = np.searchsorted(times, np.array(starts), side="left")
    for k, s in enumerate(segs):
        lo = int(first[k])
        hi = int(first[k + 1]) if k + 1 < len(segs) else len(times)
        moving_hi = lo + int(np.searchsorted(times[lo:hi], ends[k] + 1e-12, side="right"))
        if moving_hi > lo:
            sl = slice(lo, moving_hi)
            q[sl], qd[sl], qdd[sl] = s.piece.sample(np.clip(times[sl] - starts[k], 0.0, s.duration))  # type: ignore[attr-defined]
            owner[sl] = k
        q[moving_hi:hi] = s.q_end
    rows = tuple(SegmentRow(s.kind, s.hole_id, float(st), float(en), s.method, describe(s.piece))
                 for s, st, en in zip(segs, starts, ends))
    for a in (q, qd, qdd):  # the plan file's resolution, in place (the plan shares these arrays)
        np.round(a, SAMPLE_DIGITS, out=a)
        a += 0.0  # -0.0 as 0.0
    for a in (times, q, qd, qdd, owner):
        a.flags.writeable = False
    return Trajectory(times, q, qd, qdd, owner, rows)
