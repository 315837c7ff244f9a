"""Checks of a joint path against its waypoints: residuals, drill axis, eta, joint limits."""

from __future__ import annotations

import math

import numpy as np

from coordplan.kinematics.casadi_fk import evaluate, fk_function, mapped
from coordplan.kinematics.clearance import lowest_points
from coordplan.manipulator.ik import Floor
from coordplan.manipulator.result import PathChecks
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import DRILL_KINDS, Waypoints
from coordplan.problem.workcell import Robot


def tcp_and_axis(robot: Robot, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """TCP positions (W, 3) [mm] and drill axes (W, 3) for joint rows Q (W, 6)."""
    p, R = evaluate(mapped(fk_function(robot.chain), Q.shape[0]), Q.T)
    p = p.T  # R: 3 x 3W, blocks of 3 columns
    z = R[:, 2::3].T
    return p, z


def check_path(robot: Robot, wps: Waypoints, Q: np.ndarray, settings: PathSettings,
               floor: Floor | None = None) -> PathChecks:
    """Compute every check figure for joint rows ``Q`` at ``wps`` (with ``floor``: the bodies'
    clearance too)."""
    p, z = tcp_and_axis(robot, Q)
    pos_err = np.linalg.norm(p - wps.positions, axis=1)
    axis_err = np.zeros(wps.count)
    clear = np.full(wps.count, np.inf)
    worst_body = ""
    if floor is not None:
        low, pts = lowest_points(robot.chain, Q)
        margin = -np.stack([floor.deficits(low[w]) for w in range(wps.count)])  # W x P
        clear = margin.min(axis=1)
        w_c = int(np.argmin(clear))
        worst_body = pts[int(np.argmin(margin[w_c]))].body
    for w in range(wps.count):
        k = wps.kinds[w]
        cone = settings.axis_cone if k in DRILL_KINDS else settings.transfer_cone
        ang = math.acos(max(-1.0, min(1.0, float(-z[w] @ wps.normals[w]))))
        axis_err[w] = max(0.0, ang - cone)
    ws = np.array([w for w in range(wps.count) if wps.prev[w] >= 0])
    ps = np.array([wps.prev[w] for w in ws])
    steps = np.abs(Q[ws] - Q[ps])
    lo = np.array(robot.lower_effective)
    hi = np.array(robot.upper)
    margin = np.minimum(Q - lo, hi - Q).min(axis=0)
    i_step = int(np.argmax(steps.max(axis=1)))
    return PathChecks(
        max_position_residual=float(pos_err.max()),
        max_axis_error=float(axis_err.max()),
        max_step_over_eta=float(steps.max() / settings.eta),
        min_limit_margin=tuple(float(m) for m in margin),
        joint_travel=float(steps.sum()),
        max_step=float(steps.max()),
        worst_position_waypoint=int(np.argmax(pos_err)),
        worst_axis_waypoint=int(np.argmax(axis_err)),
        worst_step_pair=(int(ps[i_step]), int(ws[i_step])),
        min_clearance=float(clear.min()),
        worst_clearance_waypoint=int(np.argmin(clear)),
        worst_clearance_body=worst_body,
        clearances=tuple(float(x) for x in clear),
        residuals=tuple(float(x) for x in pos_err),
        axis_errors=tuple(float(x) for x in axis_err),
        margins=tuple(float(x) for x in np.minimum(Q - lo, hi - Q).min(axis=1)),
        eta_usage=tuple(float(x) for x in steps.max(axis=1) / settings.eta),
    )


def failures(wps: Waypoints, c: PathChecks, settings: PathSettings) -> list[str]:
    """One line per failed check (empty when the path passes)."""
    out = []
    if c.max_position_residual > settings.position_check:
        out.append(f"TCP misses {wps.label(c.worst_position_waypoint)} by {c.max_position_residual:.3g} mm "
                   f"(limit {settings.position_check:g} mm)")
    if c.max_axis_error > settings.axis_check:
        out.append(f"drill axis off the sheet normal by {math.degrees(c.max_axis_error):.3g} deg at "
                   f"{wps.label(c.worst_axis_waypoint)}")
    if c.max_step_over_eta > 1.0 + 1e-6:
        a, b = c.worst_step_pair
        out.append(f"eta exceeded ({c.max_step_over_eta:.3f} x eta) between waypoints {a} and {b} "
                   f"({wps.label(b)})")
    if c.min_clearance < -settings.clearance_check:
        out.append(f"the {c.worst_clearance_body.replace('_', ' ')} is {-c.min_clearance:.3g} mm short of its clearance "
                   f"at {wps.label(c.worst_clearance_waypoint)}")
    if min(c.min_limit_margin) < -1e-9:
        j = int(np.argmin(c.min_limit_margin))
        out.append(f"joint J{j + 1} past its limit by {-c.min_limit_margin[j]:.3g} rad")
    return out
