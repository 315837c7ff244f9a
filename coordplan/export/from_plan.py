"""From a plan (the typed model, as ``load_plan`` or make_plan gives it) to the exports' input, and the
check of a resampled trajectory against the plan's joint limits.

``coordplan export`` runs: load_plan -> ``trajectory_from_plan`` -> (``resample_trajectory`` at
``--rate-hz`` from the segments' motion laws, ``motion_of``, then ``check_against_limits``) ->
to_ros2_yaml / to_pdl2 / to_csv.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from coordplan.export.model import NO_VALUE, URDF_JOINT_NAMES, ExportError, ExportSegment, ExportTrajectory
from coordplan.planfile.model import PlanFile
from coordplan.violation import Violation

if TYPE_CHECKING:
    from coordplan.timing.motion import MotionSampler

#: Slack on the joint limits for a resampled trajectory [fraction of the limit] (assumption: the
#: same 1e-3 the validator allows on joint speeds, validator/).
LIMIT_SLACK = 1e-3
#: Samples and segment boundaries this close are one instant [s] (plan.json rounds times to 1e-9 s
#: each on its own, so one instant can be written as two times 1e-9 s apart).
SNAP_S = 2e-9
#: Slack on the joint position limits [rad] (assumption: 10x the validator's 1e-7 rad, room for
#: the cubic interpolation's round-off between two samples near a limit).
ANGLE_SLACK_RAD = 1e-6
#: Export formats (``coordplan export --format``).
FORMATS = ("ros2", "pdl2", "csv")


def trajectory_from_plan(plan: PlanFile) -> ExportTrajectory:
    """The plan's samples and segment table as an ExportTrajectory.

    Raises:
        ExportError: the plan has no velocities and accelerations (a plan file of format 1, or a
            hand-made one with t and q only), or its segments do not fit its samples.
    """
    tr = plan.samples()
    missing = [k for k in ("qd", "qdd") if k not in tr]
    if missing:
        raise ExportError(f"robot.trajectory.{missing[0]}", None,
                          "the plan has no joint velocities/accelerations (plan it again with this coordplan)")
    t, q, qd, qdd = tr["t"], tr["q"], tr["qd"], tr["qdd"]
    # A segment's end and the next one's start can be two samples 1e-9 s apart (each rounded to
    # the file's 1e-9 s on its own); a controller needs them as one: keep the later (its state is
    # the next segment's, as at every shared instant).
    keep = np.append(np.diff(t) > SNAP_S, True)
    t, q, qd, qdd = t[keep], q[keep], qd[keep], qdd[keep]
    holes = {h.id: h for h in plan.holes}
    dwell = plan.process.dwell_s

    def snap(x: float) -> float:
        # Boundaries are rounded to 1e-9 s on their own in plan.json; put each on its sample.
        i = int(np.clip(np.searchsorted(t, x), 1, len(t) - 1))
        j = i - 1 if abs(t[i - 1] - x) <= abs(t[i] - x) else i
        return float(t[j]) if abs(t[j] - x) <= SNAP_S else x

    if plan.segments is None:
        raise ExportError("segments", None, "the plan has no segment table (plan it again with this coordplan)")
    segs = []
    for s in plan.segments:
        kind = s.kind.value
        hole = holes.get(s.hole) if kind == "stroke" else None
        segs.append(ExportSegment(kind, s.hole, snap(s.start_s), snap(s.end_s), s.method,
                                  dwell_s=dwell if kind == "stroke" else 0.0,
                                  tcp_bottom_mm=_xyz(hole.position) if hole is not None else None))
    return ExportTrajectory(URDF_JOINT_NAMES, t - t[0], q, qd, qdd,
                            tuple(_shift(s, float(t[0])) for s in segs),
                            plan.process.tool_feed_mm_s, program_name=plan.problem.name,
                            source_problem=plan.problem.path, coordplan_version=plan.coordplan_version or "")


#: A resampled motion against the cubic interpolant of the stored samples (positions from (q, qd)
#: at the two samples around each new instant) [rad]: a law that reproduces every sample but
#: wanders between two of them is refused (assumption: a motion within the acceleration limit a
#: departs from the interpolant by about a h^2 / 8, 10.5 rad/s^2 x (4 ms)^2 / 8 = 2.1e-5 rad for the
#: NS16, a rough bound; measured on four reference jobs at 1000 Hz: up to 8.2e-6 rad).
BETWEEN_SAMPLES_RAD = 5e-5
#: The same for velocities [rad/s], outside the 4 ms intervals holding a velocity jump (a segment
#: boundary, a stroke's bottom), where the interpolant cannot follow (assumption; measured up to
#: 2.4e-3 rad/s, across TOPP-RA's acceleration switches).
BETWEEN_SAMPLES_RAD_S = 1e-2


class PlanMotion:
    """The plan's own motion at the export's times (``sample``), from its segments' motion laws,
    and the export-time instants where its velocity may jump (``velocity_jumps`` [s])."""

    def __init__(self, sampler: MotionSampler, t0: float):
        self._sampler, self._t0 = sampler, t0
        self.velocity_jumps = sampler.velocity_jumps() - t0

    def __call__(self, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._sampler(np.asarray(tt, dtype=float) + self._t0)

    def segment_at(self, t: float) -> str:
        """The field of the segment owning export time ``t`` [s]: ``segments[k].motion``."""
        return f"segments[{int(self._sampler.segment_at(np.array([t + self._t0]))[0])}].motion"


def motion_of(plan: PlanFile, traj: ExportTrajectory, source: str | None = None) -> PlanMotion | None:
    """The plan's own motion at ``traj``'s times, rebuilt from its segments' motion laws
    (coordplan/timing/motion.py), once it is shown to reproduce every one of ``traj``'s samples;
    None for a plan whose segments hold no laws (format 3 and hand-made plans: the exports then
    interpolate the samples, ``bounded_sampler``).

    Raises:
        ExportError: a law missing where the other segments have theirs, a law that cannot be
            rebuilt, or motion that departs from the stored samples by more than REPRODUCE_TOL (the
            segment, the quantity and the time named).
    """
    from coordplan.timing.motion import MotionError, departures, motion_sampler

    segs = plan.segments or []
    missing = [k for k, s in enumerate(segs) if s.motion is None]
    if not segs or len(missing) == len(segs):
        return None
    if missing:
        raise ExportError(f"segments[{missing[0]}].motion", NO_VALUE,
                          f"missing, while {len(segs) - len(missing)} other segments have theirs", source=source)
    t0 = float(plan.samples()["t"][0])
    try:
        ms = motion_sampler([(e.start_s + t0, e.end_s + t0, s.motion.model_dump())  # type: ignore[union-attr]
                             for s, e in zip(segs, traj.segments)])
    except MotionError as exc:
        field, _, reason = str(exc).partition(": ")  # "segments[k].motion: why"
        raise ExportError(field, NO_VALUE, reason, source=source) from None
    for d in departures(ms, traj.t + t0, traj.q, traj.qd, traj.qdd)[:1]:
        raise ExportError(f"segments[{d.segment}].motion", NO_VALUE,
                          f"does not reproduce the plan's samples: {d.quantity} off by {d.error:.3g} {d.unit} at "
                          f"t = {d.time_s:.6f} s (more than {d.tolerance:g})", source=source)
    return PlanMotion(ms, t0)


def check_between_samples(new: ExportTrajectory, old: ExportTrajectory, laws: PlanMotion,
                          source: str | None = None) -> None:
    """``new`` (resampled from ``laws``) against the cubic interpolant of ``old``'s samples at
    ``new``'s times: positions within BETWEEN_SAMPLES_RAD everywhere, velocities within
    BETWEEN_SAMPLES_RAD_S outside the sample intervals holding one of the laws' velocity jumps.

    Raises:
        ExportError: the first instant off, naming its segment.
    """
    from coordplan.export.resample import bounded_sampler

    interp = bounded_sampler(old.t, old.q, old.qd, old.qdd,
                             breaks=[x for s in old.segments for x in (s.start_s, s.end_s)])
    q, qd, _ = interp(new.t)
    jumps = laws.velocity_jumps
    i = np.clip(np.searchsorted(old.t, new.t, side="right") - 1, 0, len(old.t) - 2)
    k = np.clip(np.searchsorted(jumps, old.t[i] - SNAP_S), 0, max(len(jumps) - 1, 0))
    near_jump = (jumps[k] <= old.t[i + 1] + SNAP_S) if len(jumps) else np.zeros(len(new.t), dtype=bool)
    dq = np.abs(new.q - q).max(axis=1)
    dqd = np.where(near_jump, 0.0, np.abs(new.qd - qd).max(axis=1))
    for what, d, tol, unit in (("q", dq, BETWEEN_SAMPLES_RAD, "rad"), ("qd", dqd, BETWEEN_SAMPLES_RAD_S, "rad/s")):
        j = int(np.argmax(d))
        if d[j] > tol:
            raise ExportError(laws.segment_at(float(new.t[j])), NO_VALUE,
                              f"between the plan's samples: {what} {d[j]:.3g} {unit} off them at "
                              f"t = {new.t[j]:.6f} s (more than {tol:g})", source=source)


def _xyz(p: list[float]) -> tuple[float, float, float]:
    return (p[0], p[1], p[2])


def _shift(s: ExportSegment, t0: float) -> ExportSegment:
    return replace(s, start_s=s.start_s - t0, end_s=s.end_s - t0)


def check_against_limits(traj: ExportTrajectory, plan: PlanFile) -> list[Violation]:
    """Joint positions, speeds and accelerations of ``traj`` against the plan's limits.

    Returns:
        One violation per joint and quantity over its limit (its worst time, value, limit); empty
        when within.
    """
    robot = plan.robot
    out = []
    lim = np.asarray(robot.joint_limits, dtype=float)
    if robot.acceleration_limits is None:
        raise ExportError("robot.acceleration_limits", None, "the plan has none: a resampled motion cannot be checked")
    checks = [("position", traj.q, None), ("speed", traj.qd, np.asarray(robot.velocity_limits, dtype=float)),
              ("acceleration", traj.qdd, np.asarray(robot.acceleration_limits, dtype=float))]
    for what, x, bound in checks:
        for j in range(x.shape[1]):
            if bound is None:
                over = np.maximum(lim[j, 0] - x[:, j], x[:, j] - lim[j, 1]) - ANGLE_SLACK_RAD
                unit, shown = "rad", f"[{lim[j, 0]:.6f}, {lim[j, 1]:.6f}]"
            else:
                over = np.abs(x[:, j]) - bound[j] * (1.0 + LIMIT_SLACK)
                unit, shown = ("rad/s" if what == "speed" else "rad/s^2"), f"{bound[j]:.4f}"
            if np.any(over > 0):
                i = int(np.argmax(over))
                out.append(Violation(float(traj.t[i]), f"joint{j + 1} {what}",
                                     f"{x[i, j]:.6f} {unit}, limit {shown} {unit}"))
    return out


def export_plan(plan: PlanFile, format: str, rate_hz: float | None = None, rate_field: str = "rate_hz",
                source: str | None = None, validate: bool = True) -> tuple[str, ExportTrajectory]:
    """The plan's motion as ``format`` text (and the trajectory written), resampled at ``rate_hz``
    [Hz] and checked against the plan's limits when given. With ``validate`` (the default; off
    only for a plan make_plan has just validated) the plan is first re-checked by the independent
    validator: a plan file edited by hand never reaches a controller unchecked.

    Raises:
        ExportError: unknown format, the plan breaks a rule (its first violation named, the count
            of the rest), or the resampled motion breaks a limit (named; the field given as
            ``rate_field``).
    """
    from coordplan.export.csv import to_csv
    from coordplan.export.pdl2 import to_pdl2
    from coordplan.export.resample import resample_trajectory
    from coordplan.export.ros2 import to_ros2_yaml

    writers: dict[str, Callable[..., str]] = {"ros2": to_ros2_yaml, "pdl2": to_pdl2, "csv": to_csv}
    if format not in writers:
        raise ExportError("format", format, f"must be one of {', '.join(FORMATS)}")
    if validate:
        from coordplan.validator import validate_plan

        bad = validate_plan(plan)
        if bad:
            more = f" (and {len(bad) - 1} more; coordplan validate lists them)" if len(bad) > 1 else ""
            raise ExportError("plan", NO_VALUE, f"not valid, not exported: {bad[0]}{more}", source=source)
    traj = trajectory_from_plan(plan)
    if rate_hz is not None:
        laws = motion_of(plan, traj, source)
        new = resample_trajectory(traj, rate_hz, laws)
        if laws is not None:
            check_between_samples(new, traj, laws, source)
        traj = new
        over = check_against_limits(traj, plan)
        if over:
            more = f" (and {len(over) - 1} more)" if len(over) > 1 else ""
            raise ExportError(rate_field, rate_hz, f"the resampled motion breaks a limit: {over[0]}{more}",
                              source=source)
    return writers[format](traj), traj


__all__ = ["FORMATS", "LIMIT_SLACK", "PlanMotion", "check_against_limits", "check_between_samples", "export_plan",
           "motion_of", "trajectory_from_plan"]
