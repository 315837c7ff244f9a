"""Joint-space transfers between holes, for a path the line-following NLP cannot plan (issue 28, item 3).

The whole-path NLP holds every transfer waypoint on the straight TCP line between two approach
points, which is what the paper's constant tool feed needs (Eq. 12) and what fast mode used to
time. Between two holes whose clear configurations lie on different IK branches (or far apart in
the roll about the drill axis), that line cannot be followed within eta: the arm must leave it.
In fast mode the transfers are then planned in joint space:

1. the ladder graph (:mod:`coordplan.manipulator.ladder`) chooses every hole's configuration, its
   edges not limited by eta (the waypoints follow the joint distance);
2. each transfer gets at least ``ceil(max |dq| / (step_fraction eta))`` waypoints, seeded on the
   straight joint-space line between the chosen configurations;
3. the same NLP solves it with those transfer waypoints free of their TCP targets and of the
   transfer cone (a transfer round the sheet may turn the tool): the TCP's height (no lower than
   the approach height) and every body's clearance (the spindle's included) hold there, and eta
   between consecutive waypoints; the bit runs from the TCP to the spindle, both above the sheet,
   so on a flat sheet it is above it too (on a curved one, timing's and the validator's sample
   checks have the last word);
4. the free waypoints' targets and normals become the solved TCP's position and axis, so every
   later check compares the path with itself; timing moves such a transfer as a joint-space move (Ruckig along the straight
   joint line when every sample is clear, else TOPP-RA through the NLP's configurations).

Where the straight joint line of a transfer is not clear, OMPL's RRTConnect
(:mod:`coordplan.manipulator.sampling`) finds a clear joint-space path that seeds the transfer's
free waypoints; failing that, the home-move NLP; failing both, a hole none of whose candidate arm
configurations OMPL reaches from home is refused (in any order: no order can drill it), else the
straight line seeds the NLP, whose clearance rows push it clear or the path is refused. The seed's
method line (the report's) names the transfers that needed a planner and which.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.manipulator.checks import check_path, failures, tcp_and_axis
from coordplan.manipulator.home import plan_home_move
from coordplan.manipulator.ik import Floor, WaypointIK
from coordplan.manipulator.ladder import LadderSettings, Rung, choose, describe, solve_from
from coordplan.manipulator.nlp import (
    build_nlp,
    nlp_arguments,
    options_key,
    pair_weights,
    rows_per_waypoint,
    surface_key,
)
from coordplan.manipulator.reach import Reach, refuse_unreachable
from coordplan.manipulator.result import PathChecks
from coordplan.manipulator.sampling import ClearTest, SamplingSettings, plan_joint_move
from coordplan.manipulator.seed import Seed
from coordplan.manipulator.settings import PathSettings
from coordplan.manipulator.waypoints import Kind, SegmentKind, Waypoints, build_waypoints, segment_waypoints

if TYPE_CHECKING:
    from coordplan.problem.job import Problem


#: Which planner found a transfer round the sheet (the report's words).
SAMPLED = "OMPL's RRTConnect"
HOME_NLP = "the home-move planner"


@dataclasses.dataclass(frozen=True)
class FreeSolve:
    """The joint-space-transfer NLP's outcome (what solve_path needs of it)."""

    waypoints: Waypoints
    q: np.ndarray
    sol: Any
    stats: dict[str, Any]
    checks: PathChecks
    fails: list[str]
    seed: Seed
    free_holes: tuple[int, ...]
    solve_time: float


def _free_waypoints(wps: Waypoints, n_holes: int) -> frozenset[int]:
    """The interior waypoints of every transfer between two holes."""
    out: set[int] = set()
    for s in wps.segments:
        if s.kind == SegmentKind.TRANSFER and 0 <= s.hole < n_holes - 1:
            idx = segment_waypoints(wps, s)
            out.update(w for w in idx[1:-1] if wps.kinds[w] == Kind.TRANSFER)
    return frozenset(out)


def _resample(P: np.ndarray, count: int) -> np.ndarray:
    """``count`` configurations along the polyline ``P`` (m, 6), evenly by its largest-joint length."""
    seg = np.abs(np.diff(P, axis=0)).max(axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    u = np.linspace(0.0, s[-1], count)
    return np.column_stack([np.interp(u, s, P[:, j]) for j in range(6)])


def _transfer_paths(problem: Problem, settings: PathSettings, floor: Floor, ik: WaypointIK,
                    chosen: list[np.ndarray], rungs: list[Rung], step: float,
                    sampling: SamplingSettings = SamplingSettings()) -> tuple[dict[int, np.ndarray], dict[int, str]]:
    """Each transfer's joint-space path (from hole i: configurations from its choice to the next
    hole's, both included, no joint step over ``step``): the straight joint line where every
    configuration on it is clear; else OMPL's RRTConnect (:mod:`coordplan.manipulator.sampling`:
    the same clearance, self-clearance, ceiling and bit tests as the home-move NLP); else the
    home-move planner's clear move between the two (manipulator/home.py), when it finds one (else
    the straight line, which the NLP then bends). Returns the paths and, per transfer that needed a
    planner, which one."""
    robot = problem.workcell.robot
    own, bit = problem.workcell.collision.self_clearance, problem.workcell.collision.bit_clearance
    reach = Reach(problem, settings, floor, sampling)  # its bounds and rows are the transfers' tests' too
    paths: dict[int, np.ndarray] = {}
    planned: dict[int, str] = {}
    for i in range(len(chosen) - 1):
        a, b = chosen[i], chosen[i + 1]
        m = max(2, math.ceil(float(np.abs(b - a).max()) / step) + 1)
        line = np.linspace(a, b, m)
        if max(float(ik.deficits(q).max()) for q in line) <= 0.0:
            paths[i] = line
            continue
        test = ClearTest(robot, floor, reach.rows, reach.lower, reach.upper, own, bit, settings.clearance_margin, (a, b))
        sampled = plan_joint_move(test, a, b, step, sampling)
        if sampled is not None:
            paths[i] = sampled
            planned[i] = SAMPLED
            continue
        for h in (i, i + 1):  # a hole whose every pose is walled off from home cannot be drilled in any order
            other = refuse_unreachable(reach, rungs[h])
            if other is not None:  # its candidates are, another arm is not: planned again with that one
                hid = problem.job.holes[h].id
                raise InfeasibleError(f"hole {hid}: every candidate configuration is walled off from home; "
                                      "another arm is reached from home", culprits=[hid], constraint="clearance",
                                      details={"reached_arms": {rungs[h].hole: other}})
        try:
            mv = plan_home_move(robot, floor, a, b, settings, "in", f"hole {problem.job.holes[i + 1].id}", own, bit)
        except InfeasibleError:
            paths[i] = line
            continue
        P = mv.q[::-1] if np.abs(mv.q[0] - a).max() > np.abs(mv.q[-1] - a).max() else mv.q
        m = max(len(P), math.ceil(float(np.abs(np.diff(P, axis=0)).max(axis=1).sum()) / step) + 1)
        paths[i] = _resample(P, m)
        planned[i] = HOME_NLP
    return paths, planned


def solve_free_transfers(problem: Problem, settings: PathSettings, ik: WaypointIK, floor: Floor,
                         ladder: LadderSettings = LadderSettings(), rungs: Any = None) -> FreeSolve:
    """Plan the path with joint-space transfers (module docstring); ``rungs``: the job's rungs (a
    callable, :class:`~coordplan.manipulator.ladder.JobRungs`; None: made here).

    Raises:
        InfeasibleError: a hole with no candidate configuration (the ladder's refusal), or one
            walled off from home (``details["any_order"]``: no order can drill it), or one whose
            candidates are walled off but another arm is reached (``details["reached_arms"]``:
            hole -> that configuration [rad]; manipulator/path.py plans again with it).
    """
    t0 = time.perf_counter()
    robot = problem.workcell.robot
    n = len(problem.job.holes)
    base = build_waypoints(problem, settings.waypoints)
    chosen, rung_list, cost, bad = choose(problem, base, ik, settings, ladder, free=True, rungs=rungs)
    step = ladder.step_fraction * settings.eta
    paths, planned = _transfer_paths(problem, settings, floor, ik, chosen, rung_list, step)
    need = {i + 1: len(P) - 2 for i, P in paths.items()}
    wps = build_waypoints(problem, settings.waypoints, need)
    free = _free_waypoints(wps, n)
    Q0, failed = solve_from(wps, ik, settings, chosen, free)
    for s in wps.segments:  # the free waypoints start on their transfer's joint-space path
        if s.kind == SegmentKind.TRANSFER and s.hole in paths:
            idx = segment_waypoints(wps, s)
            Q0[idx[1:-1]] = _resample(paths[s.hole], len(idx))[1:-1]
    ids = problem.job.holes
    by: dict[str, list[str]] = {}
    for i, who in planned.items():
        by.setdefault(who, []).append(ids[i + 1].id)
    note = f"; {len(free)} joint-space transfer waypoints" + "".join(
        f"; transfers to {', '.join(h)} planned round the sheet by {who} (the straight joint line was not clear)"
        for who, h in by.items())
    seed = Seed(Q0, describe(rung_list, ladder, cost, bad, failed) + note, tuple(failed), time.perf_counter() - t0)
    surface = problem.sheet.surface
    built = build_nlp(robot, surface_key(surface), wps.count, wps.prev, options_key(settings),
                      pair_weights(wps, settings))
    args = nlp_arguments(robot, wps, settings, Q0, surface, floor.offset, floor.wrist_bend)
    rows = rows_per_waypoint(robot)
    lbg, ubg = np.array(args["lbg"], dtype=float), np.array(args["ubg"], dtype=float)
    for w in free:  # the TCP free but for its height; the clearance stays
        lbg[w * rows:w * rows + 2], ubg[w * rows:w * rows + 2] = -np.inf, np.inf
        lbg[w * rows + 2], ubg[w * rows + 2] = 0.0, np.inf
        lbg[w * rows + 3:w * rows + 6], ubg[w * rows + 3:w * rows + 6] = -np.inf, np.inf
    args["lbg"], args["ubg"] = lbg, ubg
    t1 = time.perf_counter()
    sol = built.solver(**args)
    solve_time = time.perf_counter() - t1
    stats = built.solver.stats()
    Q = np.asarray(sol["x"]).reshape(wps.count, 6)
    # The free waypoints' targets are where the solved TCP is (their height rule held).
    p, z = tcp_and_axis(robot, Q)
    pos, nrm = wps.positions.copy(), wps.normals.copy()
    idx = sorted(free)
    pos[idx], nrm[idx] = p[idx], -z[idx]
    wps = dataclasses.replace(wps, positions=pos, normals=nrm)
    checks = check_path(robot, wps, Q, settings, floor)
    fails = failures(wps, checks, settings)
    holes = tuple(sorted({int(wps.holes[w]) for w in free}))
    return FreeSolve(wps, Q, sol, stats, checks, fails, seed, holes, solve_time)


__all__ = ["FreeSolve", "solve_free_transfers"]
