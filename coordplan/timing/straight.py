"""A stroke's joint path dense enough that a constant feed along it is a constant TCP speed.

A stroke is timed along the cubic spline q(s) through its NLP waypoints, s the TCP's distance
along the stroke [mm]: at the feed v, ds/dt = v, and the TCP's speed is v |dp/ds|. Between the
waypoints (``stroke_spacing`` apart, 2.5 mm by default) |dp/ds| is 1 only as far as the spline
follows the arm's inverse kinematics. Close to the edge of the NS16's reach the joints turn fast
and nonlinearly along the line (a raised base and the sheet's far corner: J3 0.1 rad over 7.5 mm),
and the spline's TCP ran 2.6 % slow at the bottom of a stroke, beyond the 1 % feed tolerance
(issue 28, variant 2's r008 at seed 39).

:func:`straight_stroke` measures |dp/ds| densely along the spline and, where it strays by more
than a share of the tolerance, puts configurations on the TCP line half way between the waypoints
(a few Newton steps from the spline's own value onto the line point and the stroke's drill axis,
the roll left as the spline has it), until it keeps to the share or the rounds are spent. The
waypoints themselves do not move: the plan's check still finds the TCP through every one of them
(:attr:`JointPath.waypoint_s`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import toppra as ta

from coordplan.kinematics.casadi_fk import evaluate, mapped, tcp_velocity_function
from coordplan.manipulator.ik import fk_axis_jacobian
from coordplan.problem.workcell import Robot
from coordplan.timing.paths import JointPath, spline_end_condition

#: Share of the feed tolerance the spline's own speed error may use; the rest is left to the
#: controller's sampling and ramps [-] (assumption).
FEED_ERROR_SHARE = 0.25
#: Halvings of the stroke's waypoint spacing at most (2.5 mm -> 0.16 mm) [-] (assumption).
REFINE_ROUNDS = 4
#: Samples per spline interval for measuring |dp/ds| [-] (assumption).
SAMPLES_PER_INTERVAL = 24
#: Newton steps onto the line point and the drill axis at most [-] (assumption).
NEWTON_STEPS = 12
#: A new configuration lies on the line within this [mm] ...
NEWTON_POSITION_TOL_MM = 1e-7
#: ... and its drill axis within this of the stroke's [rad] (assumption, both far inside the
#: plan's position and axis tolerances).
NEWTON_AXIS_TOL = 1e-9


def speed_error(robot: Robot, path: JointPath) -> np.ndarray:
    """Largest | |dp/ds| - 1 | in each interval of ``path`` (a TCP-arc-length path) [-]."""
    f = tcp_velocity_function(robot.chain)
    k = SAMPLES_PER_INTERVAL
    s0, s1 = path.s[:-1], path.s[1:]
    frac = (np.arange(k) + 0.5) / k
    ss = (s0[:, None] + (s1 - s0)[:, None] * frac[None, :]).ravel()
    q, dq = np.asarray(path.spline(ss)), np.asarray(path.spline(ss, 1))
    v = evaluate(mapped(f, len(ss)), q.T, dq.T)[0]
    err = np.abs(np.linalg.norm(v, axis=0) - 1.0)
    return err.reshape(len(s0), k).max(axis=1)


def _onto_line(robot: Robot, q: np.ndarray, p_t: np.ndarray, z_t: np.ndarray, lo: np.ndarray, hi: np.ndarray
               ) -> np.ndarray | None:
    """Newton (least-norm steps) from ``q`` onto TCP position ``p_t`` [mm] and drill axis ``z_t``;
    None when it does not converge or leaves the joint limits."""
    f = fk_axis_jacobian(robot)
    for step in range(NEWTON_STEPS + 1):
        p, z, Jp, Jz = (np.asarray(x) for x in f(q)[:4])
        dp, dz = p.ravel() - p_t, z.ravel() - z_t
        if np.linalg.norm(dp) < NEWTON_POSITION_TOL_MM and np.linalg.norm(dz) < NEWTON_AXIS_TOL:
            return q if bool(np.all(q >= lo) and np.all(q <= hi)) else None
        if step == NEWTON_STEPS:
            break
        J = np.vstack([Jp, Jz])
        q = q - np.linalg.lstsq(J, np.concatenate([dp, dz]), rcond=1e-10)[0]
    return None


@dataclass(frozen=True)
class Straightened:
    """A stroke's way down after :func:`straight_stroke`.

    Attributes:
        path: The path (the one given, where nothing was added or nothing helped).
        before: Largest | |dp/ds| - 1 | of the given path's spline [-].
        after: The same of ``path`` [-].
        added: Configurations added on the line [-].
    """

    path: JointPath
    before: float
    after: float
    added: int


def straight_stroke(robot: Robot, path: JointPath, positions: np.ndarray, tolerance: float) -> Straightened:
    """``path`` (a stroke's way down through ``positions`` (n, 3) [mm], its waypoints' TCP points)
    with configurations added on the TCP line until the spline's |dp/ds| keeps within
    FEED_ERROR_SHARE x ``tolerance`` (the relative feed tolerance) of 1, or REFINE_ROUNDS halvings
    are spent (the plan's own check then names the stroke); each path's error measured once."""
    limit = FEED_ERROR_SHARE * tolerance
    err = speed_error(robot, path)
    before = float(err.max())
    if before <= limit:
        return Straightened(path, before, before, 0)
    lo, hi = np.array(robot.lower_effective), np.array(robot.upper)
    s, Q, P = path.s.copy(), path.q.copy(), np.asarray(positions, dtype=float).copy()
    f_axis = fk_axis_jacobian(robot)
    axes = np.array([np.asarray(f_axis(q)[1]).ravel() for q in Q])
    current = path
    for _ in range(REFINE_ROUNDS):
        bad = np.flatnonzero(err > limit)
        if not len(bad):
            break
        add_s: list[float] = []
        add_q: list[np.ndarray] = []
        add_p: list[np.ndarray] = []
        add_z: list[np.ndarray] = []
        for i in bad:
            sm = 0.5 * (s[i] + s[i + 1])
            pm = 0.5 * (P[i] + P[i + 1])
            zm = axes[i] + axes[i + 1]
            zm = zm / np.linalg.norm(zm)
            qm = _onto_line(robot, np.asarray(current.spline(sm)).ravel(), pm, zm, lo, hi)
            if qm is None:
                continue
            add_s.append(float(sm))
            add_q.append(qm)
            add_p.append(pm)
            add_z.append(zm)
        if not add_s:
            break
        order = np.argsort(np.concatenate([s, add_s]), kind="stable")
        s = np.concatenate([s, add_s])[order]
        Q = np.vstack([Q, add_q])[order]
        P = np.vstack([P, add_p])[order]
        axes = np.vstack([axes, add_z])[order]
        current = JointPath(s, Q, ta.SplineInterpolator(s, Q, bc_type=spline_end_condition(len(s))),
                            path.waypoints, path.at_waypoints())
        err = speed_error(robot, current)
    after = float(err.max())
    # Kept only where it helps (a stroke Newton could not put points on stays as it was, and the
    # plan's own feed check names it).
    if current is path or after >= before:
        return Straightened(path, before, before, 0)
    return Straightened(current, before, after, len(current.s) - len(path.s))


def reversed_path(path: JointPath) -> JointPath:
    """The same path walked backwards (a stroke's way up), s from its far end."""
    s = path.length - path.s[::-1]
    q = path.q[::-1]
    return JointPath(s, q, ta.SplineInterpolator(s, q, bc_type=spline_end_condition(len(s))),
                     path.waypoints[::-1], path.length - path.at_waypoints()[::-1])
