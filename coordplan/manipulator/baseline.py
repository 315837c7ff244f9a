"""The paper's method as a baseline: one IK problem per waypoint, in sequence (Eq. 1-4).

Each waypoint w solves ``min |p(q) - x_w|^2`` (Eq. 1) subject to the joint limits (Eq. 2),
0 <= q1 (Eq. 3) and |q - q_(w-1)| <= eta (Eq. 4), started from the previous waypoint's answer.
Like the paper it constrains the TCP position only, so the drill axis is whatever falls out;
its axis error is reported, not enforced. The first waypoint has no predecessor: started from
the home pose, a local solver lands in a wrong local minimum (150-250 mm off on the reference
problems), so the baseline gets the same seeded multi-start as the whole-path NLP for that one
waypoint (position only, the start nearest to home in joint space), and eta from there on. One small CasADi/IPOPT NLP is built once and re-solved
with the target and the eta box as parameters and bounds.
"""

from __future__ import annotations

import functools
import time
from typing import Any

import casadi as ca
import numpy as np

from coordplan.kinematics.casadi_fk import fk_function
from coordplan.manipulator.checks import check_path, failures
from coordplan.manipulator.ik import IKTarget, WaypointIK
from coordplan.manipulator.result import PathResult
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import Waypoints, build_waypoints
from coordplan.problem.job import Problem
from coordplan.problem.workcell import Robot
from coordplan.status import Status


@functools.lru_cache(maxsize=8)
def _point_solver(robot: Robot) -> ca.Function:
    q = ca.SX.sym("q", 6)
    t = ca.SX.sym("t", 3)
    p, _ = fk_function(robot.chain)(q)
    opts: dict[str, Any] = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-12,
            "ipopt.max_iter": 200}
    return ca.nlpsol("paper_ik", "ipopt", {"x": q, "p": t, "f": ca.sumsqr(p - t)}, opts)


def solve_per_waypoint(problem: Problem, settings: PathSettings = PathSettings(),
                       wps: Waypoints | None = None) -> PathResult:
    """Run the paper's per-waypoint IK over the same waypoints as the whole-path NLP."""
    robot = problem.workcell.robot
    wps = wps if wps is not None else build_waypoints(problem, settings.waypoints)
    t0 = time.perf_counter()
    cache_before = _point_solver.cache_info().hits
    solver = _point_solver(robot)
    build_time = (time.perf_counter() - t0) if _point_solver.cache_info().hits == cache_before else 0.0
    lo = np.array(robot.lower_effective)
    hi = np.array(robot.upper)
    Q = np.zeros((wps.count, 6))
    iterations = 0
    not_succeeded: dict[str, int] = {}
    objective = 0.0
    t1 = time.perf_counter()
    home = np.array(robot.home)
    ik = WaypointIK(robot)
    for w in range(wps.count):
        if wps.prev[w] < 0:
            cands = ik.multistart(IKTarget(wps.positions[w]), settings.seed_starts, settings.seed)
            q_prev = min((c.q for c in cands), key=lambda q: float(np.max(np.abs(q - home))), default=home)
            lbx, ubx = lo, hi
        else:
            q_prev = Q[wps.prev[w]]
            lbx, ubx = np.maximum(lo, q_prev - settings.eta), np.minimum(hi, q_prev + settings.eta)
        sol = solver(x0=np.clip(q_prev, lbx, ubx), p=wps.positions[w], lbx=lbx, ubx=ubx)
        st = solver.stats()
        iterations += int(st.get("iter_count", 0))
        if not st.get("success", False):
            key = str(st.get("return_status", "unknown"))
            not_succeeded[key] = not_succeeded.get(key, 0) + 1
        Q[w] = np.asarray(sol["x"]).ravel()
        objective += float(sol["f"])
    solve_time = time.perf_counter() - t1
    checks = check_path(robot, wps, Q, settings)
    fails = failures(wps, checks, settings)
    # The paper's problem is position only: judge it on position, eta and limits (the axis error
    # is reported in the checks). IPOPT often stops with "search direction too small" at an
    # exact zero residual; those waypoints are counted in the solver status.
    position_ok = (checks.max_position_residual <= settings.position_check and checks.max_step_over_eta <= 1 + 1e-6
                   and min(checks.min_limit_margin) >= -1e-9)
    status = Status.OPTIMAL if position_ok else Status.INFEASIBLE
    worst = "Solve_Succeeded" if not not_succeeded else ", ".join(f"{k} x{v}" for k, v in sorted(not_succeeded.items()))
    return PathResult(
        method="per-waypoint IK (paper)",
        status=status,
        solver_status=worst,
        q=Q,
        waypoints=wps,
        checks=checks,
        iterations=iterations,
        build_time=build_time,
        seed_time=0.0,
        solve_time=solve_time,
        objective=objective,
        seed_method="each waypoint from the previous one (the first from a seeded multi-start)",
        transfer_cone=settings.transfer_cone,
        messages=tuple(fails),
    )
