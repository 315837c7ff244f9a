"""Each timed piece checked where it is made, and timed again until it keeps the limits (issue 28, item 4).

A piece is sampled as the plan will sample it: at the controller period, at several phases (the
plan's samples fall at the global period grid, whose phase inside a piece depends on when the piece
starts), with its ends as samples and the robot at rest before and after it (every segment is
rest-to-rest; a constant-feed stroke's instant start and end are velocity steps at segment
boundaries). On those samples, the rules a controller needs (the planner's own statement of them,
not the validator's code, which shares nothing with the planner):

* the velocities and accelerations of the law within the joints' limits;
* its speeds at its two ends (rest either side: velocity steps) within what the acceleration
  limit reaches in ``velocity_step_periods`` periods, the trajectory check's own rule;
* chord speeds ``(q[i+1] - q[i]) / dt`` over windows of 1, 4, 16 and 64 intervals change by no
  more than the acceleration limit times the time between the chords' midpoints, plus the step a
  controller follows within ``velocity_step_periods`` periods where the window holds one of the
  piece's ends (a velocity step inside a piece, e.g. a stroke's instant reversal at the bottom,
  gets no allowance).

A piece that breaks one is timed again, tighter each round: a Ruckig move under limits shrunk by
``RetimeSettings.shrink`` (its accelerations by the square, its jerks by the cube: the move a
uniform slow-down would give, time-optimal again), a TOPP-RA piece against a smaller fraction of
the limits, a stroke with ramps at its start, bottom and end and then a gentler
ramp (the feed itself is the process's and does not change), anything else slowed uniformly
(:class:`~coordplan.timing.pieces.Stretched`). A stroke whose constant feed alone breaks a limit is
refused naming its hole: no ramp can help there.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from coordplan.errors import InfeasibleError, SolverError
from coordplan.problem.workcell import Robot
from coordplan.timing.pieces import (
    Chain,
    ConstantFeed,
    RampedFeed,
    RuckigMove,
    Stretched,
    ToppraPath,
    grid_times,
    ruckig_solve,
    toppra_move,
)
from coordplan.timing.stroke import RAMP_ACCELERATION_SHARE, StrokeRamps


@dataclass(frozen=True)
class RetimeSettings:
    """How pieces are checked and timed again.

    Attributes:
        phases: Phases of the controller grid a piece is sampled at [-] (assumption: 4, a quarter
            period apart).
        windows: Chord-speed windows [intervals] (assumption: 1, 4, 16, 64: short ones catch
            steps, long ones a sustained excess).
        shrink: Each round multiplies the limits a piece is timed against (or its speed) by this
            [-] (assumption: 0.9).
        rounds: Rounds at most before the piece is refused [-] (assumption: 12: 0.9^12 = 0.28).
        slack: Relative slack on every limit (round-off) [-] (assumption: 1e-6, the planner's
            trajectory checks' own).
        min_chord_s: Sample intervals shorter than this are left out of the chord rule [s]
            (assumption: 5e-5 s; a chord over a shorter interval is round-off of the 1e-9 file).
    """

    phases: int = 4
    windows: tuple[int, ...] = (1, 4, 16, 64)
    shrink: float = 0.9
    rounds: int = 12
    slack: float = 1e-6
    min_chord_s: float = 5e-5


@dataclass(frozen=True)
class PieceCheck:
    """What the check of one piece found: ``rule`` is None when it keeps every limit.

    Attributes:
        rule: ``velocity``, ``acceleration`` or ``velocity step`` (None: kept).
        joint: 0-based joint of the worst excess (-1 when none).
        ratio: The worst excess as a multiple of what the rule allows [-].
        time: Local time of the worst excess [s].
    """

    rule: str | None
    joint: int = -1
    ratio: float = 0.0
    time: float = 0.0

    @property
    def ok(self) -> bool:
        return self.rule is None

    def describe(self) -> str:
        """One line: the rule, the joint, how far over."""
        return f"J{self.joint + 1} {self.rule} at {self.ratio:.3f} x its limit, t = {self.time:.4f} s into the piece"


def _times(duration: float, period: float, phase: float, pad: int) -> np.ndarray:
    """Sample times of a piece at one grid phase, its ends included, ``pad`` rest samples each side."""
    grid = np.arange(phase * period, duration, period)
    grid = grid[(grid >= 0.01 * period) & (grid <= duration - 0.01 * period)]
    before = -period * np.arange(pad, 0, -1)
    after = duration + period * np.arange(1, pad + 1)
    return np.concatenate([before, [0.0], grid, [duration], after])


#: Sample times inside each TOPP-RA grid interval beside its two ends [-] (assumption: the joint
#: acceleration there is a low-order polynomial of the path parameter, and jumps at the ends).
GRID_INTERIOR_SAMPLES = 3
#: How far inside its interval a grid end is sampled [share of the interval] (assumption: the grid
#: times are recomputed from the grid's speeds, to ~1e-7 s of TOPP-RA's; 1e-4 of a ~0.05 s
#: interval stays on the right side of the jump).
GRID_END_INSIDE = 1e-4


def _grid_times(piece: Any) -> np.ndarray:
    """Times inside a piece at which its acceleration may peak between the controller grid's
    phases: for a TOPP-RA piece (or one stretched), each grid interval's two ends (just inside),
    GRID_INTERIOR_SAMPLES points between, and the path's knots (where the acceleration has a
    corner); empty for other pieces."""
    if isinstance(piece, ToppraPath) and piece.gridpoints is not None and piece.velocities is not None:
        u, ud = np.asarray(piece.gridpoints, dtype=float), np.asarray(piece.velocities, dtype=float)
        if len(u) < 2 or np.any(ud[:-1] + ud[1:] <= 0):
            return np.zeros(0)
        t = grid_times(u, ud)
        t *= float(piece.duration) / t[-1] if t[-1] > 0 else 1.0
        f = np.concatenate([[GRID_END_INSIDE], np.arange(1, GRID_INTERIOR_SAMPLES + 1) / (GRID_INTERIOR_SAMPLES + 1),
                            [1 - GRID_END_INSIDE]])
        inside = (t[:-1, None] + np.diff(t)[:, None] * f[None, :]).ravel()
        # The path's own knots (its waypoints): the joint acceleration has a corner there.
        knots = np.zeros(0)
        if piece.path is not None and piece.path.length > 0:
            uk = np.asarray(piece.path.s, dtype=float) / float(piece.path.length)
            uk = uk[(uk > u[0]) & (uk < u[-1])]
            g = np.clip(np.searchsorted(u, uk, side="right") - 1, 0, len(u) - 2)
            du, v0 = uk - u[g], ud[g]
            a = (ud[g + 1] ** 2 - v0 ** 2) / (2.0 * (u[g + 1] - u[g]))
            with np.errstate(divide="ignore", invalid="ignore"):
                tau = np.where(np.abs(a) > 1e-12, (np.sqrt(np.maximum(v0 ** 2 + 2.0 * a * du, 0.0)) - v0) / a,
                               du / np.maximum(v0, 1e-300))
            knots = t[g] + np.clip(tau, 0.0, np.diff(t)[g])
        return np.concatenate([inside, knots])
    if isinstance(piece, Stretched) and float(piece.inner.duration) > 0:
        return _grid_times(piece.inner) * (float(piece.duration) / float(piece.inner.duration))
    return np.zeros(0)


def _largest_ratio(parts: tuple[np.ndarray, ...], lim: np.ndarray) -> tuple[float, int, int]:
    """The largest ``|x| / lim`` over the rows of ``parts`` stacked, and its row and joint: the
    first in row-major order, as ``argmax`` over the stacked ratios gives it (the same operations,
    so the same floats; a NaN, which argmax takes for the largest, too). Each part on its own, in
    place, instead of stacking them first: a 300 s paper-mode home move is 300 000 samples over
    its four grid phases, and the copy cost as much as the ratios (stop 47: 11 -> 5 ms for such a
    piece)."""
    best: tuple[float, int, int] | None = None
    at = 0
    for x in parts:
        if len(x):
            r = np.abs(x)
            r /= lim
            k = int(np.argmax(r))
            v = float(r.flat[k])
            # (a NaN is the largest, as for argmax, and the first one stays: nothing is above it)
            if best is None or v > best[0] or (math.isnan(v) and not math.isnan(best[0])):
                best = (v, at + k // r.shape[1], k % r.shape[1])
        at += len(x)
    return (0.0, 0, 0) if best is None else best


def check_piece(robot: Robot, piece: Any, period: float, step_periods: float,
                settings: RetimeSettings = RetimeSettings()) -> PieceCheck:
    """Check ``piece`` (a sampler of duration T, at rest before 0 and after T) against the joints'
    velocity and acceleration limits and the chord-speed rule (module docstring)."""
    vmax, amax = np.array(robot.velocity), np.array(robot.acceleration)
    T = float(piece.duration)
    worst = PieceCheck(None)
    pad = max(settings.windows) + 1
    phases = [_times(T, period, ph / settings.phases, pad) for ph in range(settings.phases)]
    # One call of the sampler for every phase (and the ends): a call costs more than its samples.
    every = np.concatenate([np.array([0.0, T])] + [t[(t >= 0.0) & (t <= T)] for t in phases])
    q_all, qd_all, qdd_all = piece.sample(every)
    # The limits also between the controller grid's phases: the trajectory's samples fall at any
    # phase of a piece (its start is where the time plan puts it). A TOPP-RA piece's acceleration
    # jumps at its grid points and has a corner at its path's knots, so it is sampled at both
    # (stop 39: a home move's J3 peaked at 1.005 x its limit at a knot between the four phases,
    # and the plan was refused at its end).
    extra = _grid_times(piece)
    qd_x, qdd_x = (piece.sample(extra)[1:] if len(extra) else (qd_all[:0], qdd_all[:0]))
    for rule, parts, lim in (("velocity", (qd_all, qd_x), vmax), ("acceleration", (qdd_all, qdd_x), amax)):
        ratio, row, joint = _largest_ratio(parts, lim)
        if ratio > 1.0 + settings.slack and ratio > worst.ratio:
            worst = PieceCheck(rule, joint, ratio, float(every[row] if row < len(every) else extra[row - len(every)]))
    at = 2
    allowance = period * step_periods
    # The robot rests before 0 and after T: the law's speeds at its ends are steps, which a sample
    # at the boundary sees whole (the trajectory's samples at a segment's end and the next one's
    # start can be a nanosecond apart). The chord rule below allows them the time between chord
    # midpoints as well (up to a period more): a 20 mm/s paper transfer ended at J3 0.0524 rad/s,
    # 1.25 x this rule, and passed it, to be refused whole by the trajectory's check.
    step = np.abs(qd_all[:2]) / (amax * allowance)
    i, j = np.unravel_index(int(np.argmax(step)), step.shape)
    if step[i, j] > 1.0 + settings.slack and step[i, j] > worst.ratio:
        worst = PieceCheck("velocity step", int(j), float(step[i, j]), float(every[i]))
    for t in phases:
        inside = (t >= 0.0) & (t <= T)
        n_in = int(inside.sum())
        q = np.empty((len(t), 6))
        q[inside] = q_all[at:at + n_in]
        at += n_in
        q[t < 0.0], q[t > T] = q_all[0], q_all[1]
        keep = np.flatnonzero(np.append(np.diff(t) >= settings.min_chord_s, True))
        tk, qk = t[keep], q[keep]
        w = np.diff(qk, axis=0) / (np.diff(tk)[:, None] * amax)  # chord speeds over the limits [s]
        mid = 0.5 * (tk[1:] + tk[:-1])
        for m in settings.windows:
            if m >= len(w):
                break
            lo_t, hi_t = tk[:len(w) - m], tk[m + 1:]
            at_end = ((lo_t <= 0.0) & (hi_t >= 0.0)) | ((lo_t <= T) & (hi_t >= T))
            allowed = (mid[m:] - mid[:-m]) * (1.0 + settings.slack) + np.where(at_end, allowance, 0.0)
            excess = np.abs(w[m:] - w[:-m]) / allowed[:, None]
            i, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
            if excess[i, j] > 1.0 and excess[i, j] > worst.ratio:
                worst = PieceCheck("velocity step", int(j), float(excess[i, j]), float(tk[i]))
    return worst


def _tighter(piece: Any, robot: Robot, factor: float, gridpoints_per_waypoint: int, toppra_fraction: float) -> Any:
    """``piece`` timed again against limits ``factor`` times its own (or ``factor`` times as fast)."""
    if isinstance(piece, RuckigMove) and piece.inputs is not None:
        i = piece.inputs
        return ruckig_solve(dataclasses.replace(
            i, max_velocity=tuple(factor * v for v in i.max_velocity),
            max_acceleration=tuple(factor * factor * a for a in i.max_acceleration),
            max_jerk=tuple(factor ** 3 * j for j in i.max_jerk)))
    if isinstance(piece, ToppraPath) and piece.path is not None:
        per = (max(1, round(len(piece.gridpoints) / len(piece.path.s))) if piece.gridpoints is not None
               else gridpoints_per_waypoint)
        return toppra_move(robot, piece.path, per, toppra_fraction * factor)
    if isinstance(piece, Stretched):
        return Stretched(piece.inner, piece.duration / factor)
    return Stretched(piece, piece.duration / factor)


def _ramped(piece: Chain, robot: Robot, a: float | None) -> tuple[Chain, float]:
    """A stroke's chain with ramps at its start, bottom and end of path acceleration ``a``
    [mm/s^2] (None: the most the joints allow beside the path's curvature)."""
    feeds = [p for p in piece.parts if isinstance(p, (ConstantFeed, RampedFeed))]
    if a is None:
        amax = np.array(robot.acceleration)
        room = []
        for f in feeds:
            ss = np.linspace(0.0, f.path.length, max(20, 4 * len(f.path.s)))
            d1, d2 = np.abs(f.path.spline(ss, 1)), np.abs(f.path.spline(ss, 2))
            with np.errstate(divide="ignore", invalid="ignore"):
                room.append(float(np.where(d1 > 1e-12, (RAMP_ACCELERATION_SHARE * amax - d2 * f.v ** 2) / d1,
                                           np.inf).min()))
        a = min(room)
    if not (math.isfinite(a) and a > 0.0):
        raise SolverError("retiming", "no ramp acceleration keeps the joints within their limits")
    parts: list[Any] = [RampedFeed(p.path, p.v, a, True, True) if isinstance(p, (ConstantFeed, RampedFeed)) else p
                        for p in piece.parts]
    return Chain(parts), a


@dataclass(frozen=True)
class Retimed:
    """A piece after its check: the piece (the same object when it kept the limits), how many
    rounds it was timed again, what the first check found, and, for a stroke, its ramps."""

    piece: Any
    rounds: int
    first: PieceCheck
    ramps: StrokeRamps | None = None


def retime(robot: Robot, piece: Any, period: float, step_periods: float, gridpoints_per_waypoint: int,
           toppra_fraction: float, what: str, settings: RetimeSettings = RetimeSettings(),
           first: PieceCheck | None = None) -> Retimed:
    """Check ``piece`` and time it again until it keeps the limits (module docstring).

    Args:
        what: The piece's name for a refusal (``stroke of hole H3``).
        first: :func:`check_piece` of ``piece`` with these arguments, when it was made already.

    Raises:
        InfeasibleError: no retiming within ``settings.rounds`` keeps the limits (naming ``what``,
            the joint and the rule).
    """
    if first is None:
        first = check_piece(robot, piece, period, step_periods, settings)
    if first.ok:
        return Retimed(piece, 0, first)
    stroke = isinstance(piece, Chain) and any(isinstance(p, (ConstantFeed, RampedFeed)) for p in piece.parts)
    current, found, a = piece, first, None
    ramps: StrokeRamps | None = None
    for k in range(1, settings.rounds + 1):
        try:
            if stroke:
                current, a = _ramped(piece, robot, None if a is None else a * settings.shrink)
                ramps = StrokeRamps(True, True, True, a)
            else:
                current = _tighter(piece, robot, settings.shrink ** k, gridpoints_per_waypoint, toppra_fraction)
        except SolverError:
            current = Stretched(piece, piece.duration / settings.shrink ** k)
        found = check_piece(robot, current, period, step_periods, settings)
        if found.ok:
            return Retimed(current, k, first, ramps)
    raise InfeasibleError(
        f"{what}: still breaks a limit after {settings.rounds} retimings ({found.describe()}; first: "
        f"{first.describe()})", culprits=[what], constraint=f"J{found.joint + 1} {found.rule}")


#: Segments from which a plan's first checks are made in two halves side by side [-] (assumption:
#: a fork and its worker cost ~0.1 s; scale_1000's 2002 segments' checks take 2-4 s, stop 48).
SPLIT_CHECKS_SEGMENTS = 400
#: Two calls side by side: ``pair(here, away)`` is ``(here(), later)``, ``later.get()`` giving
#: ``away()``'s value or raising its error (pipeline/side_by_side.beside).
Pair = Callable[[Callable[[], Any], Callable[[], Any]], tuple[Any, Any]]


def first_checks(robot: Robot, segments: list[Any], period: float, step_periods: float,
                 settings: RetimeSettings = RetimeSettings(), side: Pair | None = None) -> list[PieceCheck]:
    """:func:`check_piece` of every segment's piece, in order; with ``side`` and at least
    SPLIT_CHECKS_SEGMENTS segments, the second half's beside the first's (the checks are pure
    functions of the pieces: the same answers wherever they run)."""
    def checks(lo: int, hi: int) -> list[PieceCheck]:
        return [check_piece(robot, seg.piece, period, step_periods, settings) for seg in segments[lo:hi]]

    n = len(segments)
    if side is None or n < SPLIT_CHECKS_SEGMENTS:
        return checks(0, n)
    half = n // 2
    a, b = side(lambda: checks(0, half), lambda: checks(half, n))
    return [*a, *b.get()]


def retime_segments(robot: Robot, segments: list[Any], period: float, step_periods: float,
                    gridpoints_per_waypoint: int, toppra_fraction: float,
                    settings: RetimeSettings = RetimeSettings(), side: Pair | None = None
                    ) -> tuple[list[Any], list[str]]:
    """Every robot segment (``timing.robot.RobotSegment``) checked and, where it breaks a limit,
    timed again (:func:`retime`); returns the segments (a retimed one replaced) and one line per
    retimed piece for the diagnostics. ``side``: for :func:`first_checks` (a large plan's first
    checks in two halves side by side).

    Raises:
        InfeasibleError: a piece no retiming keeps within the limits.
    """
    out: list[Any] = []
    lines: list[str] = []
    firsts = first_checks(robot, segments, period, step_periods, settings, side)
    for k, seg in enumerate(segments):
        if seg.hole_id:
            what = f"{seg.kind} {'of' if str(seg.kind) == 'stroke' else 'near'} hole {seg.hole_id} (segment {k})"
        else:  # a home move: to the first hole, or back from the last
            what = f"{seg.kind} {'from' if getattr(seg, 'hole', 0) < 0 else 'back'} home (segment {k})"
        r = retime(robot, seg.piece, period, step_periods, gridpoints_per_waypoint, toppra_fraction, what, settings,
                   firsts[k])
        if r.rounds == 0:
            out.append(seg)
            continue
        # The method stays what timed it (a stroke: with ramps now); the diagnostics name the retimed.
        changes: dict[str, Any] = {"piece": r.piece, "duration": float(r.piece.duration)}
        if r.ramps is not None:
            changes["ramps"] = r.ramps
            changes["method"] = "constant feed, ramps"
        out.append(dataclasses.replace(seg, **changes))
        lines.append(f"{what}: {r.first.describe()}; timed again in {r.rounds} round(s), "
                     f"{seg.duration:.3f} s -> {r.piece.duration:.3f} s")
    return out, lines


__all__ = ["Pair", "PieceCheck", "RetimeSettings", "Retimed", "check_piece", "first_checks", "retime",
           "retime_segments"]
