"""Plan the whole NS16 path: waypoints -> chained-IK start -> one NLP -> checks -> PathResult."""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from typing import Any

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.kinematics.clearance import lowest_points, wrist_bend_limit
from coordplan.manipulator.checks import check_path, failures
from coordplan.manipulator.home import JointMove, plan_home_move
from coordplan.manipulator.ik import Floor, WaypointIK, worst_body
from coordplan.manipulator.nlp import build_nlp, nlp_arguments, options_key, pair_weights, surface_key
from coordplan.manipulator.pose import PoseSolver
from coordplan.manipulator.result import PathResult
from coordplan.manipulator.seed import chained_seeds, target_for
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import Kind, Waypoints, build_waypoints
from coordplan.problem.job import Problem
from coordplan.status import Status, from_ipopt

log = logging.getLogger(__name__)

#: Random starts per waypoint when probing an infeasible path waypoint by waypoint (the pose
#: solver finds a clear pose from about one start in four; 40 leave a miss below 1e-5).
PROBE_STARTS = 40
#: Transfer waypoints probed at most when no hole is to blame.
TRANSFER_PROBES = 200


#: Times the path is planned again with arms reached from home in place of walled-off
#: candidates [-] (assumption: each round gives every hole found so far its reached arm).
ARM_ROUNDS = 2


def path_floor(problem: Problem, settings: PathSettings) -> Floor:
    """The floor the arm's bodies keep above: the sheet's surface, raised by the workcell's
    clearance plus the planner's margin."""
    own = problem.workcell.collision.self_clearance + settings.clearance_margin
    return Floor(problem.sheet.surface, problem.workcell.collision.clearance + settings.clearance_margin,
                 wrist_bend_limit(problem.workcell.robot.chain, own))


def solve_path(problem: Problem, settings: PathSettings = PathSettings(), free_transfers: bool = False) -> PathResult:
    """Solve the whole-path NLP for ``problem`` and check the result; add the home moves
    (:func:`_solve_path`). Where that is refused for the path's own reasons (not a hole's
    candidates), a hole walled off from home (:mod:`coordplan.manipulator.reach`) is named instead,
    in the line ``coordplan check`` prints for it (its screen walks the same question, pipeline/screen.py).

    Raises:
        InfeasibleError: as :func:`_solve_path`, or the walled-off hole's refusal.
    """
    from coordplan.manipulator.ladder import JobRungs, whole_turns

    floor = path_floor(problem, settings)
    ik = WaypointIK(problem.workcell.robot, floor, settings.limit_margin)
    rungs: Any = JobRungs(problem, ik, settings)
    robot = problem.workcell.robot
    lower, upper = floor.joint_bounds(robot, settings.limit_margin)
    first: InfeasibleError | None = None  # the path's own refusal, before any arm was given
    last: InfeasibleError | None = None
    for _ in range(ARM_ROUNDS + 1):
        try:
            return _solve_path(problem, settings, free_transfers, floor, ik, rungs)
        except InfeasibleError as exc:
            if exc.details.get("any_order"):
                raise
            last = exc
            try:
                made = rungs()  # made already where the ladder's start was asked for
            except InfeasibleError:
                raise exc from None  # a hole with no candidate: the path's own refusal stands
            reached = dict(exc.details.get("reached_arms", {}))  # found by the joint-space transfers
            if not reached:
                first = first or exc
                reached = _refuse_walled_off(problem, settings, floor, made)
            if not reached:
                raise (first or exc) from None
        # Holes whose candidates were all walled off, reached on another arm: planned again, their
        # rungs that arm alone (with its whole-turn copies).
        given = [dataclasses.replace(r, q=np.array(whole_turns(reached[r.hole], lower, upper, robot.wrapping_joints)),
                                     fallback=True) if r.hole in reached else r for r in made]
        rungs = _Given(given)
    assert last is not None
    raise first or last


class _Given:
    """Rungs given (a hole's walled-off candidates replaced by the arm reached instead), asked for as
    :class:`~coordplan.manipulator.ladder.JobRungs` is."""

    def __init__(self, rungs: list[Any]) -> None:
        self.rungs = rungs

    def __call__(self) -> list[Any]:
        return self.rungs


def _refuse_walled_off(problem: Problem, settings: PathSettings, floor: Floor, rungs: list[Any]
                       ) -> dict[int, np.ndarray]:
    """Raise the refusal of the first hole (in the path's order) whose candidates no clear way joins
    to home or to the holes before it, when every candidate arm of it is walled off from home;
    else the holes whose candidates all are, each with the other arm reached instead [rad]
    (:func:`~coordplan.manipulator.reach.refuse_unreachable`)."""
    from coordplan.manipulator.reach import Reach, refuse_unreachable, walled_off

    reach = Reach(problem, settings, floor)
    Q: list[np.ndarray] = []
    last = reach.home
    asked = [r for r in rungs if len(r.q)]  # a rung left empty (its points clear on their own) is the NLP's
    for r in asked:  # each hole's candidate nearest the one before
        last = r.q[int(np.argmin(np.abs(r.q - last).max(axis=1)))]
        Q.append(last)
    reached: dict[int, np.ndarray] = {}
    for k in walled_off(reach, Q, [r.hole for r in asked]):
        q = refuse_unreachable(reach, asked[k])
        if q is not None:
            reached[asked[k].hole] = q
    return reached


def _solve_path(problem: Problem, settings: PathSettings, free_transfers: bool, floor: Floor, ik: WaypointIK,
                rungs: Any) -> PathResult:
    """Solve the whole-path NLP for ``problem`` and check the result; add the home moves.

    The start: chained IK along the drill path (lift point to lift point, every body clear of the
    sheet); the NLP plans the whole drill path in one solve; the joint-space moves from home and
    back (:mod:`coordplan.manipulator.home`) join its ends.

    ``free_transfers`` (fast mode): when no start gives a valid path, the path is planned again
    with joint-space transfers between holes (:mod:`coordplan.manipulator.transfers`).

    Returns:
        A PathResult whose status is OPTIMAL/FEASIBLE only when every check passed.

    Raises:
        InfeasibleError: when no valid path was found, naming the holes or waypoints and the
            constraint responsible (found by probing each waypoint on its own).
    """
    robot = problem.workcell.robot
    home = np.array(robot.home)
    low, pts = lowest_points(robot.chain, home, prune=False)
    d = floor.deficits(low[0])
    if d.max() > 0:
        k = int(np.argmax(d))
        raise InfeasibleError(
            f"robot.home_deg: the home pose is not clear of the sheet: the {pts[k].body.replace('_', ' ')} is "
            f"{floor.offset - float(d[k]):.0f} mm from its surface (needs {floor.offset:g} mm)",
            culprits=["robot.home_deg"], constraint="clearance", details={"any_order": True})
    drill = build_waypoints(problem, settings.waypoints)
    # Issue 28, item 2: the ladder graph's start beside the chained one; the better starts the NLP.
    # Its rungs (and the refusal of a hole with none) come before the chained start's best effort.
    from coordplan.manipulator.ladder import pick_start

    seeds = chained_seeds(drill, ik, settings, before_best_effort=rungs)
    seed, seeds = pick_start(problem, drill, ik, settings, seeds, rungs=rungs)
    line_refusal: InfeasibleError | None = None
    early = None
    if seed.failed:
        try:
            diagnose(problem, drill, ik, settings, seed_failed=seed.failed, q_guess=seed.q)
        except InfeasibleError as exc:
            # A transfer's straight TCP line with no clear pose on it: in fast mode the transfers go
            # in joint space instead (a hole's own refusal stands).
            if not (free_transfers and "transfer" in exc.details):
                raise
            line_refusal = exc
    if line_refusal is not None:
        from coordplan.manipulator.transfers import solve_free_transfers

        early = solve_free_transfers(problem, settings, ik, floor, rungs=rungs)
        if early.fails:
            raise InfeasibleError(
                f"{line_refusal.one_line()}; the joint-space transfers failed too ({'; '.join(early.fails[:2])}) "
                "(coordplan check screens each hole alone and cannot see a transfer)",
                culprits=line_refusal.culprits, constraint=line_refusal.constraint, details=line_refusal.details)
    wps = drill
    surface = problem.sheet.surface
    t0 = time.perf_counter()
    cache_before = build_nlp.cache_info().hits
    if line_refusal is None:
        built = build_nlp(robot, surface_key(surface), wps.count, wps.prev, options_key(settings),
                          pair_weights(wps, settings))
    build_time = (time.perf_counter() - t0) if build_nlp.cache_info().hits == cache_before else 0.0
    solve_time = seed_time = 0.0
    first: tuple[Any, dict[str, Any], np.ndarray, Any, list[str], Any] | None = None
    restarts = 0
    while line_refusal is None:
        seed_time += seed.time
        args = nlp_arguments(robot, wps, settings, seed.q, surface, floor.offset, floor.wrist_bend)
        t1 = time.perf_counter()
        sol = built.solver(**args)
        solve_time += time.perf_counter() - t1
        stats = built.solver.stats()
        Q = np.asarray(sol["x"]).reshape(wps.count, 6)
        checks = check_path(robot, wps, Q, settings, floor)
        fails = failures(wps, checks, settings)
        if not fails and from_ipopt(str(stats.get("return_status", ""))).ok:
            break
        # A local solver's answer depends on its start: the next chained start, if any.
        first = first or (sol, stats, Q, checks, fails, seed)
        nxt = next(seeds, None) if restarts < settings.nlp_restarts and not seed.failed else None
        if nxt is None or nxt.failed:
            sol, stats, Q, checks, fails, seed = first  # none did better: the first start's answer
            break
        restarts += 1
        seed = nxt
    free: tuple[int, ...] = ()
    if early is not None and line_refusal is not None:  # the straight transfer lines refused: joint-space ones
        seed_time, solve_time = early.seed.time, early.solve_time
        wps, Q, sol, stats, checks, fails, free = (early.waypoints, early.q, early.sol, early.stats, early.checks,
                                                   early.fails, early.free_holes)
        seed = dataclasses.replace(early.seed, method=early.seed.method + f" ({line_refusal.one_line()})")
    elif fails and free_transfers:  # issue 28, item 3: the transfers in joint space (a hole's refusal propagates)
        from coordplan.manipulator.transfers import solve_free_transfers

        alt = solve_free_transfers(problem, settings, ik, floor, rungs=rungs)
        seed_time += alt.seed.time
        solve_time += alt.solve_time
        if not alt.fails:
            wps, Q, sol, stats, checks, fails, free = (alt.waypoints, alt.q, alt.sol, alt.stats, alt.checks, alt.fails,
                                                       alt.free_holes)
            seed = dataclasses.replace(alt.seed, method=alt.seed.method + f" (the line-following NLP failed: "
                                                                          f"{'; '.join(first[4]) if first else ''})")
    home_in: tuple[JointMove, ...] = ()
    home_out: tuple[JointMove, ...] = ()
    if not fails:
        t_home = time.perf_counter()
        own = problem.workcell.collision.self_clearance
        bit = problem.workcell.collision.bit_clearance
        home_in = (plan_home_move(robot, floor, home, Q[0], settings, "in", f"hole {wps.hole_ids[0]}", own, bit),)
        home_out = (plan_home_move(robot, floor, home, Q[-1], settings, "out", f"home from hole {wps.hole_ids[-1]}",
                                  own, bit),)
        solve_time += time.perf_counter() - t_home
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
        seed_time=seed_time,
        solve_time=solve_time,
        objective=float(sol["f"]),
        seed_method=seed.method + (f"; the NLP solved from {restarts + 1} starts" if restarts else ""),
        history=history,
        messages=tuple(fails),
        clearance_offset=floor.offset,
        home_in=home_in,
        home_out=home_out,
        transfer_cone=settings.transfer_cone,
        free_transfers=free,
    )
    log.info("whole-path NLP: %s in %d iterations, %.3f s", ipopt_status, result.iterations, solve_time)
    if not status.ok:
        diagnose(problem, wps, ik, settings, result=result)
    return result


def _probe(ik: WaypointIK, wps: Waypoints, settings: PathSettings, w: int, q_guess: np.ndarray | None = None
           ) -> str | None:
    """None when waypoint ``w`` is reachable on its own with every body clear, else the reason;
    ``q_guess``: a configuration near it (the failed start's or the NLP's), from which one damped
    least-squares solve settles most waypoints before any random start."""
    target = target_for(wps, w, settings)
    if (q_guess is not None and ik.floor is not None and bool(np.all(np.isfinite(q_guess)))
            and ik.solve(target, q_guess).converged):
        return None
    if ik.floor is None:
        return None if ik.multistart(target, PROBE_STARTS, settings.seed + w, stop_after=1) else "out of reach"
    poses = PoseSolver(ik.robot, ik.floor, ik.limit_margin)
    best = poses.best_effort(target, PROBE_STARTS, settings.seed + w)
    if best is not None and best.clear:
        return None
    if best is not None:
        return f"no collision-free pose: {worst_body(ik, best.q, ik.floor)}"
    pos_only = type(target)(target.position, None, 0.0)
    return ("axis not reachable at that point" if WaypointIK(ik.robot).multistart(pos_only, PROBE_STARTS, w)
            else "out of reach")


def diagnose(problem: Problem, wps: Waypoints, ik: WaypointIK, settings: PathSettings,
             seed_failed: tuple[int, ...] = (), result: PathResult | None = None,
             q_guess: np.ndarray | None = None) -> None:
    """Find which holes or waypoints make the path infeasible, and raise InfeasibleError.

    Probed on its own (a damped least-squares solve from ``q_guess``, the (W, 6) configurations
    of the failed start, else ``result``'s; then multi-start IK, with its axis rule, then by
    position alone): first each suspect hole's approach and bottom points, then the suspect
    transfer waypoints. If every waypoint is reachable alone, eta is the culprit: the pair with
    the largest step is named.
    """
    if q_guess is None and result is not None:
        q_guess = result.q

    def guess(w: int) -> np.ndarray | None:
        return None if q_guess is None else q_guess[w]

    suspects = list(seed_failed) or list(range(wps.count))
    hole_idx = sorted({int(wps.holes[w]) for w in suspects if wps.holes[w] >= 0})
    drill_points: dict[int, list[int]] = {}
    for w in range(wps.count):
        if wps.kinds[w] in (Kind.APPROACH, Kind.BOTTOM) and int(wps.holes[w]) in hole_idx:
            drill_points.setdefault(int(wps.holes[w]), []).append(w)
    bad_holes: list[tuple[int, int, str]] = []
    for i in sorted(drill_points):
        for w in drill_points[i]:
            reason = _probe(ik, wps, settings, w, guess(w))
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
        if wps.kinds[w] != Kind.TRANSFER or not np.all(np.isfinite(wps.positions[w])):
            continue
        reason = _probe(ik, wps, settings, w, guess(w))
        if reason is not None:
            i = int(wps.holes[w])
            between = (f"between holes {wps.hole_ids[i]} and {wps.hole_ids[i + 1]}" if 0 <= i < len(wps.hole_ids) - 1
                       else "at the lift point")
            raise InfeasibleError(
                f"transfer {between}: {reason} ({wps.label(w)}, target "
                f"{np.round(wps.positions[w], 3).tolist()} mm)",
                culprits=[wps.hole_ids[j] for j in (i, i + 1) if 0 <= j < len(wps.hole_ids)],
                constraint=reason, details={"waypoint": w, "transfer": between},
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
