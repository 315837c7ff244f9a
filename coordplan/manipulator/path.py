"""Plan the whole NS16 path: waypoints -> chained-IK start -> one NLP -> checks -> PathResult."""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.manipulator.checks import check_path, failures
from coordplan.manipulator.home import home_move
from coordplan.manipulator.ik import WaypointIK
from coordplan.manipulator.nlp import build_nlp, nlp_arguments, options_key
from coordplan.manipulator.result import PathResult
from coordplan.manipulator.seed import chained_seed, target_for
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import Kind, Waypoints, build_waypoints
from coordplan.problem.job import Problem
from coordplan.status import Status, from_ipopt

log = logging.getLogger(__name__)

#: Random starts per waypoint when probing an infeasible path waypoint by waypoint.
PROBE_STARTS = 12
#: Transfer waypoints probed at most when no hole is to blame.
TRANSFER_PROBES = 200


def solve_path(problem: Problem, settings: PathSettings = PathSettings(), wps: Waypoints | None = None
               ) -> PathResult:
    """Solve the whole-path NLP for ``problem`` and check the result.

    Returns:
        A PathResult whose status is OPTIMAL/FEASIBLE only when every check passed.

    Raises:
        InfeasibleError: when no valid path was found, naming the holes or waypoints and the
            constraint responsible (found by probing each waypoint on its own).
    """
    robot = problem.workcell.robot
    wps = wps if wps is not None else build_waypoints(problem, settings.waypoints)
    ik = WaypointIK(robot)
    seed = chained_seed(wps, ik, settings)
    if seed.failed:
        diagnose(problem, wps, ik, settings, seed_failed=seed.failed)
    t0 = time.perf_counter()
    cache_before = build_nlp.cache_info().hits
    built = build_nlp(robot, wps.count, wps.prev, options_key(settings))
    build_time = (time.perf_counter() - t0) if build_nlp.cache_info().hits == cache_before else 0.0
    args = nlp_arguments(robot, wps, settings, seed.q)
    t1 = time.perf_counter()
    sol = built.solver(**args)
    solve_time = time.perf_counter() - t1
    stats = built.solver.stats()
    Q = np.asarray(sol["x"]).reshape(wps.count, 6)
    checks = check_path(robot, wps, Q, settings)
    fails = failures(wps, checks, settings)
    home = np.array(robot.home)
    last = wps.count - 1  # the lift point above the last hole
    h_in = home_move(robot, home, Q[0], settings.eta, path_end="end")
    h_out = home_move(robot, Q[last], home, settings.eta, path_end="start")
    # The joint-space moves must stay above the approach plane of the first and last holes.
    floor_in = wps.positions[wps.segments[0].end][2]
    floor_out = wps.positions[wps.segments[-1].start][2]
    if h_in.lowest_z < floor_in:
        fails.append(f"home move to hole {wps.hole_ids[0]} dips to z = {h_in.lowest_z:.1f} mm, below its "
                     f"approach point")
    if h_out.lowest_z < floor_out:
        fails.append(f"home move from hole {wps.hole_ids[-1]} dips to z = {h_out.lowest_z:.1f} mm, below its "
                     f"approach point")
    ipopt_status = str(stats.get("return_status", "unknown"))
    status = from_ipopt(ipopt_status)
    if fails and status.ok:
        status = Status.NUMERICAL_ERROR
    if not fails and status == Status.NUMERICAL_ERROR:
        status = Status.FEASIBLE
    iters = stats.get("iterations", {})
    history = {k: [float(v) for v in iters.get(k, [])] for k in ("inf_pr", "inf_du", "obj")}
    result = PathResult(
        method="whole-path NLP",
        status=status,
        solver_status=ipopt_status,
        q=Q,
        waypoints=wps,
        checks=checks,
        iterations=int(stats.get("iter_count", 0)),
        build_time=build_time,
        seed_time=seed.time,
        solve_time=solve_time,
        objective=float(sol["f"]),
        seed_method=seed.method,
        history=history,
        messages=tuple(fails),
        home_in=h_in.q,
        home_out=h_out.q,
    )
    log.info("whole-path NLP: %s in %d iterations, %.3f s", ipopt_status, result.iterations, solve_time)
    if not status.ok:
        diagnose(problem, wps, ik, settings, result=result)
    return result


def _probe(ik: WaypointIK, wps: Waypoints, settings: PathSettings, w: int) -> str | None:
    """None when waypoint ``w`` is reachable on its own, else the reason."""
    target = target_for(wps, w, settings)
    if ik.multistart(target, PROBE_STARTS, settings.seed + w):
        return None
    pos_only = type(target)(target.position, None, 0.0)
    return "axis not reachable at that point" if ik.multistart(pos_only, PROBE_STARTS, w) else "out of reach"


def diagnose(problem: Problem, wps: Waypoints, ik: WaypointIK, settings: PathSettings,
             seed_failed: tuple[int, ...] = (), result: PathResult | None = None) -> None:
    """Find which holes or waypoints make the path infeasible, and raise InfeasibleError.

    Probed on its own (multi-start IK, with its axis rule, then by position alone): first each
    suspect hole's approach and bottom points, then the suspect transfer waypoints. If every
    waypoint is reachable alone, eta is the culprit: the pair with the largest step is named.
    """
    suspects = list(seed_failed) or list(range(wps.count))
    hole_idx = sorted({int(wps.holes[w]) for w in suspects if wps.holes[w] >= 0})
    drill_points: dict[int, list[int]] = {}
    for w in range(wps.count):
        if wps.kinds[w] in (Kind.APPROACH, Kind.BOTTOM) and int(wps.holes[w]) in hole_idx:
            drill_points.setdefault(int(wps.holes[w]), []).append(w)
    bad_holes: list[tuple[int, int, str]] = []
    for i in sorted(drill_points):
        for w in drill_points[i]:
            reason = _probe(ik, wps, settings, w)
            if reason is not None:
                bad_holes.append((i, w, reason))
                break
    if bad_holes:
        i0, w0, reason0 = bad_holes[0]
        ids = [wps.hole_ids[i] for i, _, _ in bad_holes]
        more = f" (and {len(ids) - 1} more: {', '.join(ids[1:6])})" if len(ids) > 1 else ""
        raise InfeasibleError(
            f"hole {ids[0]}: {reason0} ({wps.label(w0)}, target {np.round(wps.positions[w0], 3).tolist()} mm){more}",
            culprits=ids, constraint=reason0,
            details={"waypoints": [{"waypoint": w, "label": wps.label(w), "reason": r} for _, w, r in bad_holes]},
        )
    for w in suspects[:TRANSFER_PROBES]:
        if wps.kinds[w] != Kind.TRANSFER:
            continue
        reason = _probe(ik, wps, settings, w)
        if reason is not None:
            i = int(wps.holes[w])
            between = (f"between holes {wps.hole_ids[i]} and {wps.hole_ids[i + 1]}" if 0 <= i < len(wps.hole_ids) - 1
                       else "at the lift point")
            raise InfeasibleError(
                f"transfer {between}: {reason} ({wps.label(w)}, target "
                f"{np.round(wps.positions[w], 3).tolist()} mm)",
                culprits=[wps.hole_ids[j] for j in (i, i + 1) if 0 <= j < len(wps.hole_ids)],
                constraint=reason, details={"waypoint": w},
            )
    if result is not None:
        a, b = result.checks.worst_step_pair
        msg = "; ".join(result.messages) or f"IPOPT returned {result.solver_status}"
        if result.checks.max_step_over_eta > 1.0 + 1e-6:
            raise InfeasibleError(
                f"eta = {math.degrees(settings.eta):g} deg too tight between waypoints {a} and {b} "
                f"({wps.label(b)}): every waypoint is reachable alone; {msg}",
                culprits=[wps.label(a), wps.label(b)], constraint="eta",
                details={"solver_status": result.solver_status, "checks": result.summary()},
            )
        raise InfeasibleError(
            f"whole-path NLP failed ({result.solver_status}): {msg}",
            culprits=[], constraint="nlp", details={"checks": result.summary()},
        )
    # Seed gaps at waypoints each reachable alone: leave them to the NLP.
