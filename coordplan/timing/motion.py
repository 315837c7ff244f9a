"""A timed piece's motion law as plain data, and the piece again from it.

plan.json keeps, per robot segment, what timed it (``segments[k].motion``, docs/plan_format.md):
enough to compute every sample again at any time, which ``coordplan export --rate-hz`` does
instead of interpolating the stored samples. The laws, by ``law``:

- ``feed``: the TCP at ``feed_mm_s`` along a joint path q(s) (s the TCP arc length [mm]; the
  cubic spline through the path's waypoints), from or to rest through a ramp of constant path
  acceleration ``ramp_mm_s2`` where ``ramp_in`` / ``ramp_out`` (the paper's instant start where
  neither).
- ``hold``: standing at ``q`` for ``duration_s`` (a stroke's dwell).
- ``chain``: its ``parts`` one after the other (a stroke: down, dwell, up).
- ``toppra``: TOPP-RA's output along a joint path over u = s / length in [0, 1]: the path speed
  du/dt ``velocities`` at the ``gridpoints``, constant path acceleration between them
  (TOPP-RA's ``ParametrizeConstAccel``).
- ``ruckig``: Ruckig's rest-to-rest move of its inputs (ends, limits, synchronisation, minimum
  duration), computed again by Ruckig.
- ``stretched``: ``inner`` slowed uniformly to ``duration_s``.

A path is ``{"s": [...], "q": [[...] x 6], "spline": "not-a-knot" | "natural"}``. Every number is
rounded to 1e-12 (``LAW_DIGITS``), so a rebuilt piece reproduces the stored samples to the
samples' own 1e-9 rounding (``REPRODUCE_TOL``, tested on every reference job).
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import toppra as ta

from coordplan.errors import CoordplanError
from coordplan.timing.paths import JointPath, spline_end_condition
from coordplan.timing.pieces import (
    Chain,
    ConstAccelPath,
    ConstantFeed,
    Hold,
    RampedFeed,
    RuckigInputs,
    RuckigMove,
    Stretched,
    ToppraPath,
    grid_times,
    ruckig_solve,
)

#: Decimal places of every number of a law (assumption: three more than the samples' 1e-9,
#: timing/trajectory.py). A joint spline's acceleration amplifies its knots' rounding by the inverse
#: square of their spacing: at 1e-9, a fast transfer's TOPP-RA path with knots 0.0064 apart
#: reproduced J6's qdd only to 4.8e-4 rad/s^2 and a random 11-hole job (random_jobs.py seed 42,
#: r039) was refused "plan invalid"; at 1e-12 the same law is within 3e-8 rad/s^2 of its samples.
LAW_DIGITS = 12
#: A rebuilt motion must reproduce the stored samples within these (q [rad], qd [rad/s], qdd
#: [rad/s^2]) (assumption: 1000x the samples' 1e-9 rounding;
#: measured on four reference jobs with the laws at 1e-12: within 5e-10 rad, 6e-10 rad/s and
#: 2e-8 rad/s^2, benchmarks/results/resample_law12.md; see REPRODUCE_SWITCH_S for qdd).
REPRODUCE_TOL = (1e-6, 1e-6, 1e-4)
#: Beyond REPRODUCE_TOL's, qdd may differ by this share of itself [-] (assumption: TOPP-RA's path
#: acceleration between grid points du apart is (v1^2 - v0^2) / (2 du) of path speeds rounded to
#: 1e-9, so its relative round-off grows as 1e-9 / (v du); measured: a transfer of a rotated sheet
#: with grid points 1.3 ms apart reproduced J1's 2.58 rad/s^2 to 1.04e-4 rad/s^2, 4e-5 of it, with
#: the laws at 1e-9, before LAW_DIGITS = 12; kept, now generous: the reference jobs' laws come
#: within 2e-8 rad/s^2).
REPRODUCE_QDD_REL = 1e-4
#: A sample within this of a segment boundary, where the velocity may jump, may hold either side's
#: velocity: qd is not compared there [s] (assumption: 10x the file's 1e-9 s rounding of times).
REPRODUCE_SWITCH_S = 1e-8
#: A sample within this of an instant where the law's acceleration may jump (a boundary, TOPP-RA's
#: grid points, a ramp's ends, a chain's joins) may hold either side's acceleration: qdd is not
#: compared there [s] (assumption: TOPP-RA's grid times add up the 1e-9 rounding of the grid and
#: its path speeds; an independent review measured drifts of 3e-8 s with the laws at 1e-9, before
#: LAW_DIGITS = 12; 1e-6 s leaves room and skips 0.1 s of an 8000 s plan with 1e5 grid points).
REPRODUCE_ACCEL_SWITCH_S = 1e-6
#: Samples compared at a time (assumption: ~60 MB of temporaries, as the clearance checks' chunks).
REPRODUCE_CHUNK_SAMPLES = 200_000
#: A time this close below a segment's end is its end [s] (round-off of the file's times).
END_EPS_S = 1e-12


#: The Ruckig that computes a Ruckig law (written with it: another version may compute a move that
#: differs in the last digits; the export's check against the samples says whether it matters).
RUCKIG_VERSION = importlib.metadata.version("ruckig")


class MotionError(CoordplanError):
    """A segment's motion law that cannot be read or does not reproduce the plan's samples."""


def _r(a: Any) -> Any:
    """Rounded to LAW_DIGITS (-0.0 as 0.0), as plain floats / nested lists."""
    return (np.round(np.asarray(a, dtype=float), LAW_DIGITS) + 0.0).tolist()


def _path(p: JointPath) -> dict[str, Any]:
    return {"s": _r(p.s), "q": _r(p.q), "spline": spline_end_condition(len(p.s))}


def describe(piece: object) -> dict[str, Any]:
    """The motion law of a timed piece (plain data, numbers rounded to LAW_DIGITS).

    Raises:
        MotionError: a piece of an unknown kind, or a TOPP-RA or Ruckig piece made without its
            inputs recorded.
    """
    if isinstance(piece, ConstantFeed):
        return {"law": "feed", "path": _path(piece.path), "feed_mm_s": _r(piece.v), "ramp_mm_s2": None,
                "ramp_in": False, "ramp_out": False}
    if isinstance(piece, RampedFeed):
        return {"law": "feed", "path": _path(piece.path), "feed_mm_s": _r(piece.v), "ramp_mm_s2": _r(piece.a),
                "ramp_in": bool(piece.ramp_in), "ramp_out": bool(piece.ramp_out)}
    if isinstance(piece, Hold):
        return {"law": "hold", "q": _r(piece.q), "duration_s": _r(piece.duration)}
    if isinstance(piece, Chain):
        return {"law": "chain", "parts": [describe(p) for p in piece.parts]}
    if isinstance(piece, ToppraPath):
        if piece.path is None or piece.gridpoints is None or piece.velocities is None:
            raise MotionError("a TOPP-RA piece without its path and grid")
        return {"law": "toppra", "path": _path(piece.path), "gridpoints": _r(piece.gridpoints),
                "velocities": _r(piece.velocities), "duration_s": _r(piece.duration)}
    if isinstance(piece, RuckigMove):
        i = piece.inputs
        if i is None:
            raise MotionError("a Ruckig piece without its inputs")
        return {"law": "ruckig", "q_start": _r(i.q_start), "q_end": _r(i.q_end),
                "max_velocity_rad_s": _r(i.max_velocity), "max_acceleration_rad_s2": _r(i.max_acceleration),
                "max_jerk_rad_s3": _r(i.max_jerk), "synchronization": "phase" if i.straight else "time",
                "minimum_duration_s": None if i.minimum_duration is None else _r(i.minimum_duration),
                "duration_s": _r(piece.duration), "ruckig_version": RUCKIG_VERSION}
    if isinstance(piece, Stretched):
        return {"law": "stretched", "inner": describe(piece.inner), "duration_s": _r(piece.duration)}
    raise MotionError(f"a piece of kind {type(piece).__name__} has no motion law")


def _joint_path(d: Mapping[str, Any]) -> JointPath:
    s = np.asarray(d["s"], dtype=float)
    q = np.asarray(d["q"], dtype=float)
    if s.ndim != 1 or len(s) < 2 or q.shape != (len(s), 6) or np.any(np.diff(s) <= 0):
        raise MotionError(f"path: s ({len(s)} values) must increase, q must be ({len(s)}, 6)")
    return JointPath(s, q, ta.SplineInterpolator(s, q, bc_type=str(d["spline"])), ())


def rebuild(law: Mapping[str, Any]) -> Any:
    """The piece of a motion law (a ``Sampler``: ``duration`` [s], ``sample(t)``).

    Raises:
        MotionError: an unknown law or inconsistent numbers; Ruckig's failure on its inputs.
    """
    kind = law.get("law")
    if kind == "feed":
        path = _joint_path(law["path"])
        if law["ramp_mm_s2"] is None:
            return ConstantFeed(path, float(law["feed_mm_s"]))
        piece = RampedFeed(path, float(law["feed_mm_s"]), float(law["ramp_mm_s2"]), bool(law["ramp_in"]),
                           bool(law["ramp_out"]))
        ramps = (int(piece.ramp_in) + int(piece.ramp_out)) * 0.5 * piece.v * piece.ramp_time
        if ramps > path.length:
            raise MotionError(f"feed: its ramps need {ramps:.6g} mm, longer than the path's {path.length:.6g} mm")
        return piece
    if kind == "hold":
        return Hold(np.asarray(law["q"], dtype=float), float(law["duration_s"]))
    if kind == "chain":
        return Chain([rebuild(p) for p in law["parts"]])
    if kind == "toppra":
        jp = _joint_path(law["path"])
        spline = ta.SplineInterpolator(jp.s / jp.length, jp.q, bc_type=str(law["path"]["spline"]))
        u, ud = np.asarray(law["gridpoints"], dtype=float), np.asarray(law["velocities"], dtype=float)
        if u.shape != ud.shape or len(u) < 2 or np.any(np.diff(u) <= 0) or np.any(ud < 0) \
                or np.any(ud[:-1] + ud[1:] <= 0):
            raise MotionError("toppra: gridpoints must increase and velocities be >= 0, never two zeros in a row")
        traj = ConstAccelPath(spline, u, ud)
        return ToppraPath(traj, float(traj.times[-1]), jp, u, ud)
    if kind == "ruckig":
        def vec(key: str) -> tuple[float, ...]:
            return tuple(float(x) for x in law[key])

        inputs = RuckigInputs(vec("q_start"), vec("q_end"), vec("max_velocity_rad_s"), vec("max_acceleration_rad_s2"),
                              vec("max_jerk_rad_s3"), straight=law["synchronization"] == "phase",
                              minimum_duration=None if law["minimum_duration_s"] is None
                              else float(law["minimum_duration_s"]))
        try:
            return ruckig_solve(inputs)
        except CoordplanError as exc:
            raise MotionError(str(exc)) from None  # "Ruckig: why"
    if kind == "stretched":
        inner, duration = rebuild(law["inner"]), float(law["duration_s"])
        if not (duration > 0 and inner.duration > 0):
            raise MotionError(f"stretched: duration_s = {duration!r} and its inner motion's {inner.duration!r} s "
                              "must be > 0")
        return Stretched(inner, duration)
    raise MotionError(f"law = {kind!r}: unknown (feed, hold, chain, toppra, ruckig, stretched)")


def switch_times(piece: Any) -> list[float]:
    """Local times [s] where ``piece``'s acceleration may jump (its parts' joins, TOPP-RA's grid
    points, a ramp's ends)."""
    if isinstance(piece, Chain):
        starts = piece.starts()
        return starts + [t0 + x for t0, p in zip(starts, piece.parts) for x in switch_times(p)]
    if isinstance(piece, RampedFeed):
        return [piece.ramp_time, piece.duration - piece.ramp_time]
    if isinstance(piece, ToppraPath) and piece.gridpoints is not None and piece.velocities is not None:
        return grid_times(piece.gridpoints, piece.velocities).tolist()
    if isinstance(piece, Stretched):
        k = piece.duration / piece.inner.duration
        return [k * x for x in switch_times(piece.inner)]
    return []


@dataclass(frozen=True)
class TimedLaw:
    """A segment's piece placed at ``start_s`` [s] (absolute) and lasting to ``end_s``."""

    start_s: float
    end_s: float
    piece: Any


class MotionSampler:
    """The robot's motion at absolute times from its segments' laws: a segment's piece from its
    start; from its end until the next segment starts, standing at its end (a wait). At a shared
    instant, the later segment's state (as the planner samples); at an end followed by a wait, the
    wait's (at rest)."""

    def __init__(self, laws: list[TimedLaw]):
        if not laws:
            raise MotionError("no segments")
        self.laws = laws
        self.starts = np.array([x.start_s for x in laws])

    def segment_at(self, t: np.ndarray) -> np.ndarray:
        """The segment owning each time: the last one started at or before it."""
        return np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.laws) - 1)

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        owner = self.segment_at(t)
        q, qd, qdd = (np.zeros((len(t), 6)) for _ in range(3))
        order = np.argsort(owner, kind="stable")
        ks, first = np.unique(owner[order], return_index=True)
        for k, lo, hi in zip(ks, first, np.append(first[1:], len(order))):
            law = self.laws[int(k)]
            idx = order[lo:hi]
            local = np.clip(t[idx] - law.start_s, 0.0, law.piece.duration)
            # From its end on (the end itself included) the robot stands: the later state, a wait's.
            moving = t[idx] < law.end_s - END_EPS_S
            a, b, c = law.piece.sample(local)
            q[idx], qd[idx], qdd[idx] = a, np.where(moving[:, None], b, 0.0), np.where(moving[:, None], c, 0.0)
        return q, qd, qdd

    def boundaries(self) -> np.ndarray:
        """Every segment's start and end [s] (where the velocity may jump: the paper's instant
        starts and stops)."""
        return np.unique(np.asarray([x for law in self.laws for x in (law.start_s, law.end_s)], dtype=float))

    def velocity_jumps(self) -> np.ndarray:
        """Absolute times where the velocity may jump [s]: segment boundaries and a chain's joins
        (a stroke's bottom, the paper's instant stop and reversal)."""
        joins = [law.start_s + x for law in self.laws if isinstance(law.piece, Chain) for x in law.piece.starts()]
        return np.unique(np.concatenate([self.boundaries(), np.asarray(joins, dtype=float)]))

    def switches(self) -> np.ndarray:
        """Absolute times where the acceleration may jump (segment ends and every law's own) [s]."""
        out = [x for law in self.laws for x in [law.start_s, law.end_s]
               + [law.start_s + s for s in switch_times(law.piece)]]
        return np.unique(np.asarray(out, dtype=float))


def motion_sampler(segments: list[tuple[float, float, Mapping[str, Any]]]) -> MotionSampler:
    """The sampler of segments given as (start [s], end [s], motion law).

    Raises:
        MotionError: a law that cannot be rebuilt, naming its segment.
    """
    laws = []
    for k, (start, end, law) in enumerate(segments):
        try:
            laws.append(TimedLaw(float(start), float(end), rebuild(law)))
        except (MotionError, KeyError, TypeError, ValueError, ArithmeticError) as exc:
            raise MotionError(f"segments[{k}].motion: {exc}") from None
    return MotionSampler(laws)


def _near(t: np.ndarray, times: np.ndarray, tol: float) -> np.ndarray:
    if len(times) == 0:
        return np.zeros(len(t), dtype=bool)
    k = np.clip(np.searchsorted(times, t), 1, max(len(times) - 1, 1))
    return np.minimum(np.abs(t - times[k - 1]), np.abs(times[np.minimum(k, len(times) - 1)] - t)) <= tol


def reproduction_error(sampler: MotionSampler, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                       chunk: int = REPRODUCE_CHUNK_SAMPLES) -> tuple[tuple[float, float, float], tuple[int, int, int]]:
    """Largest |difference| between the sampler and stored samples, for q, qd and qdd (qdd's less
    ``REPRODUCE_QDD_REL`` of the stored value's size), and the sample index of each. At an
    instant where a quantity may jump the stored sample may hold either side's value (times are
    rounded to 1e-9 s): qd is not compared within
    REPRODUCE_SWITCH_S of a segment boundary, qdd not within REPRODUCE_ACCEL_SWITCH_S of any
    switch time. ``chunk`` samples at a time (memory)."""
    boundaries, switches = sampler.boundaries(), sampler.switches()
    worst = [0.0, 0.0, 0.0]
    where = [0, 0, 0]
    for lo in range(0, len(t), chunk):
        sl = slice(lo, lo + chunk)
        tt = t[sl]
        with np.errstate(all="ignore"):  # a law's overflow shows as a non-finite difference
            got = sampler(tt)
        keep = (np.ones(len(tt), dtype=bool), ~_near(tt, boundaries, REPRODUCE_SWITCH_S),
                ~_near(tt, switches, REPRODUCE_ACCEL_SWITCH_S))
        for k, (a, b) in enumerate(zip(got, (q[sl], qd[sl], qdd[sl]))):
            diff = np.abs(a - b)
            if k == 2:  # qdd: what is left beyond its share of itself (REPRODUCE_QDD_REL)
                diff = np.maximum(diff - REPRODUCE_QDD_REL * np.abs(b), 0.0)  # NaN stays NaN
            d = diff.max(axis=1)
            e = np.where(keep[k], np.where(np.isnan(d), np.inf, d), 0.0)  # NaN: as far off as can be
            i = int(np.argmax(e))
            if e[i] > worst[k]:
                worst[k], where[k] = float(e[i]), lo + i
    return (worst[0], worst[1], worst[2]), (where[0], where[1], where[2])


@dataclass(frozen=True)
class Departure:
    """Where a sampler departs from stored samples beyond REPRODUCE_TOL: the segment, the quantity
    (q, qd, qdd), by how much, its unit and tolerance, and when [s]."""

    segment: int
    quantity: str
    error: float
    unit: str
    tolerance: float
    time_s: float


def departures(sampler: MotionSampler, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
               ) -> list[Departure]:
    """Each quantity whose largest difference from the stored samples (``reproduction_error``)
    exceeds REPRODUCE_TOL."""
    err, idx = reproduction_error(sampler, t, q, qd, qdd)
    return [Departure(int(sampler.segment_at(np.array([t[i]]))[0]), what, e, unit, tol, float(t[i]))
            for what, e, i, tol, unit in zip(("q", "qd", "qdd"), err, idx, REPRODUCE_TOL, ("rad", "rad/s", "rad/s^2"))
            if e > tol]


__all__ = ["Departure", "departures", "ConstAccelPath", "LAW_DIGITS", "MotionError", "MotionSampler", "REPRODUCE_ACCEL_SWITCH_S",
           "REPRODUCE_QDD_REL", "REPRODUCE_SWITCH_S", "REPRODUCE_TOL", "RUCKIG_VERSION",
           "TimedLaw", "describe", "motion_sampler", "rebuild", "reproduction_error", "switch_times"]
