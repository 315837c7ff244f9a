"""Samples at a requested rate.

The plan reproduces its samples from its segments (Ruckig, TOPP-RA, constant feed); this module
only builds the time grid and calls a sampler on it, so any source of motion can be resampled:

- ``uniform_grid(duration_s, rate_hz)``: t_k = k / rate_hz for every t_k < duration_s, then
  duration_s itself, exactly (the last interval may be shorter than 1 / rate_hz; a grid point
  within TIME_EPS_S of the end is replaced by the end rather than kept as a near duplicate).
  t_k is computed as k / rate_hz, not by adding periods, so the grid does not drift.
- ``resample(sample, duration_s, rate_hz)``: the grid and sample(grid).
- ``hermite_sampler(t, q, qd, qdd)``: for when only samples are at hand, the piecewise quintic
  Hermite interpolant through them (it matches q, qd and qdd at every sample, so it reproduces
  the samples exactly and is twice continuously differentiable).
- ``resample_trajectory(traj, rate_hz)``: an ExportTrajectory at the new rate, its segment
  boundaries kept as samples (the exports need the exact states there).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import replace

import numpy as np

from coordplan.export.model import N_JOINTS, TIME_EPS_S, ExportError, ExportTrajectory

#: Most samples a grid may hold (assumption: beyond it t, q, qd, qdd alone take > 15 GB).
MAX_SAMPLES = 100_000_000
#: A sampler: times (M,) [s] -> (q, qd, qdd), each (M, 6) [rad, rad/s, rad/s^2].
Sampler = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def uniform_grid(duration_s: float, rate_hz: float, extra_times: Iterable[float] = ()) -> np.ndarray:
    """Times 0, 1/rate, 2/rate, ... below ``duration_s``, then ``duration_s`` exactly [s].

    Args:
        duration_s: End time [s], > 0.
        rate_hz: Sampling rate [Hz], > 0.
        extra_times: Further times to include (e.g. segment boundaries) [s], in [0, duration_s];
            grid points within TIME_EPS_S of one are dropped in its favour.

    Raises:
        ExportError: a non-finite or non-positive duration or rate, an extra time out of range, or
            more than MAX_SAMPLES samples.
    """
    if not (math.isfinite(duration_s) and duration_s > TIME_EPS_S):
        raise ExportError("duration_s", duration_s, f"must be finite and > {TIME_EPS_S} s")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ExportError("rate_hz", rate_hz, "must be finite and > 0")
    n = math.ceil(duration_s * rate_hz)
    if n > MAX_SAMPLES:
        raise ExportError("rate_hz", rate_hz,
                          f"gives {n} samples over {duration_s} s, more than {MAX_SAMPLES}")
    grid = np.arange(n + 1, dtype=float) / rate_hz
    grid = grid[grid < duration_s - TIME_EPS_S]
    extra = np.array(sorted(float(x) for x in extra_times), dtype=float)
    if len(extra):
        if not np.all(np.isfinite(extra)) or extra[0] < -TIME_EPS_S or extra[-1] > duration_s + TIME_EPS_S:
            raise ExportError("extra_times", (float(extra[0]), float(extra[-1])),
                              f"must lie in [0, {duration_s!r}] s")
        extra = np.clip(extra, 0.0, duration_s)
        extra = extra[np.concatenate([[True], np.diff(extra) > TIME_EPS_S])]
        j = np.searchsorted(extra, grid)
        left = extra[np.clip(j - 1, 0, len(extra) - 1)]
        right = extra[np.clip(j, 0, len(extra) - 1)]
        grid = grid[np.minimum(np.abs(grid - left), np.abs(grid - right)) > TIME_EPS_S]
        extra = extra[extra < duration_s - TIME_EPS_S]
    return np.concatenate([np.sort(np.concatenate([grid, extra])), [float(duration_s)]])


def resample(sample: Sampler, duration_s: float, rate_hz: float,
             extra_times: Iterable[float] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample ``sample`` on ``uniform_grid(duration_s, rate_hz, extra_times)``.

    Args:
        sample: times (M,) [s] -> (q, qd, qdd), each (M, 6).
        duration_s: End time [s].
        rate_hz: Rate [Hz].
        extra_times: Further times to include [s].

    Returns:
        (t, q, qd, qdd): t (M,) [s], the others (M, 6) [rad, rad/s, rad/s^2].

    Raises:
        ExportError: a bad grid, or a sampler returning the wrong shape or non-finite values.
    """
    t = uniform_grid(duration_s, rate_hz, extra_times)
    out = sample(t)
    if len(out) != 3:
        raise ExportError("sample", type(out).__name__, "must return (q, qd, qdd)")
    arrays = []
    for name, a in zip(("q", "qd", "qdd"), out):
        a = np.asarray(a, dtype=float)
        if a.shape != (len(t), N_JOINTS):
            raise ExportError(f"sample(t).{name}", f"shape {a.shape}", f"expected ({len(t)}, {N_JOINTS})")
        if not np.all(np.isfinite(a)):
            raise ExportError(f"sample(t).{name}", "...", "must be finite (not NaN or infinite)")
        arrays.append(a)
    return t, arrays[0], arrays[1], arrays[2]


def hermite_sampler(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                    breaks: Iterable[float] = ()) -> Sampler:
    """The piecewise quintic Hermite interpolant through samples (t, q, qd, qdd).

    On each interval [t_i, t_i+1] the quintic matching q, qd, qdd at both ends; outside [t_0, t_N]
    the end states are held. A quintic joint move sampled at any rate is reproduced exactly.

    ``breaks`` are sample times where velocity and acceleration may jump (segment boundaries: a
    stroke starting at the feed, TOPP-RA's switch points); the sample there holds the later
    segment's state. An interval ending at a break is the cubic through the left sample's q, qd,
    qdd and the break's q, so no state of the next segment leaks into the one before.
    """
    t, q, qd, qdd = _samples(t, q, qd, qdd)
    ends_at_break = _ends_at_break(t, breaks)

    def sample(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        i, h, s = _interval(t, tt)
        p0, v0, a0 = q[i], qd[i] * h, qdd[i] * h**2
        p1, v1, a1 = q[i + 1], qd[i + 1] * h, qdd[i + 1] * h**2
        # Quintic in s on [0, 1] with value, slope and curvature p, v, a at both ends.
        c0, c1, c2 = p0, v0, a0 / 2
        c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - (3 * a0 - a1) / 2
        c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + (3 * a0 - 2 * a1) / 2
        c5 = 6 * (p1 - p0) - 3 * (v0 + v1) - (a0 - a1) / 2
        left = ends_at_break[i][:, None]  # cubic from the left state to the break's position
        c3 = np.where(left, p1 - p0 - v0 - a0 / 2, c3)
        c4 = np.where(left, 0.0, c4)
        c5 = np.where(left, 0.0, c5)
        pos = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
        vel = c1 + s * (2 * c2 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))
        acc = 2 * c2 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))
        return pos, vel / h, acc / h**2

    return sample


def bounded_sampler(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                    breaks: Iterable[float] = ()) -> Sampler:
    """Positions and velocities from the cubic Hermite interpolant of (t, q, qd), accelerations
    interpolated linearly between the samples: never beyond the samples' own accelerations, so a
    resampled plan keeps its acceleration limits also across TOPP-RA's switch points, where the
    acceleration jumps between two samples and a quintic through both would overshoot.

    ``breaks``: sample times where velocity and acceleration may jump (segment boundaries; the
    sample there holds the later segment's state). An interval ending at a break uses only the left
    sample's velocity and acceleration (a quadratic through its q, qd and the break's q).
    """
    t, q, qd, qdd = _samples(t, q, qd, qdd)
    ends_at_break = _ends_at_break(t, breaks)

    def sample(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        i, h, s = _interval(t, tt)
        p0, v0, p1, v1 = q[i], qd[i] * h, q[i + 1], qd[i + 1] * h
        left = ends_at_break[i][:, None]
        c2 = np.where(left, p1 - p0 - v0, 3 * (p1 - p0) - 2 * v0 - v1)
        c3 = np.where(left, 0.0, -2 * (p1 - p0) + v0 + v1)
        pos = p0 + s * (v0 + s * (c2 + s * c3))
        vel = (v0 + s * (2 * c2 + 3 * s * c3)) / h
        a1 = np.where(left, qdd[i], qdd[i + 1])
        acc = qdd[i] + s * (a1 - qdd[i])
        return pos, vel, acc

    return sample


def _samples(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The samples as float arrays, checked: t strictly increasing, q, qd, qdd (N, 6)."""
    t = np.asarray(t, dtype=float)
    q, qd, qdd = (np.asarray(a, dtype=float) for a in (q, qd, qdd))
    if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ExportError("t", f"{len(t)} samples", "expected >= 2 strictly increasing times")
    for name, a in (("q", q), ("qd", qd), ("qdd", qdd)):
        if a.shape != (len(t), N_JOINTS):
            raise ExportError(name, f"shape {a.shape}", f"expected ({len(t)}, {N_JOINTS})")
    return t, q, qd, qdd


def _interval(t: np.ndarray, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per query time (clipped to [t0, tN]): its interval i, the interval's length h (K, 1) and
    the position s in it (K, 1) in [0, 1]."""
    tt = np.clip(np.asarray(tt, dtype=float), t[0], t[-1])
    i = np.clip(np.searchsorted(t, tt, side="right") - 1, 0, len(t) - 2)
    h = (t[i + 1] - t[i])[:, None]
    return i, h, ((tt - t[i])[:, None]) / h


def _ends_at_break(t: np.ndarray, breaks: Iterable[float]) -> np.ndarray:
    """Per interval i (t_i, t_i+1): whether t_i+1 is one of ``breaks``."""
    b = np.asarray(sorted(breaks), dtype=float)
    out = np.zeros(len(t), dtype=bool)
    if len(b):
        k = np.clip(np.searchsorted(t, b), 0, len(t) - 1)
        hit = (np.abs(t[k] - b) <= TIME_EPS_S) & (k > 0)
        out[k[hit] - 1] = True
    return out


def resample_trajectory(traj: ExportTrajectory, rate_hz: float,
                        sample: Sampler | None = None) -> ExportTrajectory:
    """``traj`` at ``rate_hz``, with every segment boundary (and stroke bottom) kept as a sample.

    Args:
        traj: The trajectory.
        rate_hz: New rate [Hz].
        sample: The motion's own sampler (absolute times [s]); default: ``bounded_sampler`` over
            traj's samples with the segment boundaries as breaks.

    Returns:
        A new ExportTrajectory with the same segments and metadata.
    """
    # Stroke bottoms found from the old samples are made explicit, so the new grid cannot move them.
    segments = tuple(replace(s, bottom_s=float(traj.t[traj.bottom_index(k)]))
                     if s.kind == "stroke" and s.bottom_s is None else s
                     for k, s in enumerate(traj.segments))
    extra = [x for s in segments for x in (s.start_s, s.end_s, s.bottom_s) if x is not None]
    if sample is None:
        sample = bounded_sampler(traj.t, traj.q, traj.qd, traj.qdd,
                                 breaks=[x for s in segments for x in (s.start_s, s.end_s)])
    t, q, qd, qdd = resample(sample, traj.duration_s, rate_hz, extra)
    return ExportTrajectory(traj.joint_names, t, q, qd, qdd, segments, traj.tool_feed_mm_s,
                            traj.program_name, traj.source_problem, traj.coordplan_version)


__all__ = ["Sampler", "bounded_sampler", "hermite_sampler", "resample", "resample_trajectory", "uniform_grid"]
