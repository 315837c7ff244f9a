"""Sampling-based joint-space moves: OMPL's RRTConnect with path simplification (issue 28, item 3).

Where the straight joint-space line between two configurations is not clear (a transfer between
holes whose chosen configurations lie on different branches, a home move that dips through the
sheet), the home-move NLP (:mod:`coordplan.manipulator.home`) bends it from a hand-made start, and
a local solver started in the wrong homotopy class (under the sheet instead of round it) fails.
A sampling-based planner finds a way round first:

- the state space: the six joints within the planner's bounds (the joint limits less the
  planner's margin, J5 within the wrist-bend limit), OMPL's ``RealVectorStateSpace``;
- a configuration is valid when it passes the home-move NLP's own tests (:class:`ClearTest`):
  every check disc of the arm and the spindle the floor's offset above the sheet, the arm's
  bodies apart by the self clearance (enclosing spheres), below the base's underside, the drill
  bit above the sheet; each with the planner's clearance margin, or no more than the move's ends
  keep where they keep less (an approach point's tip is at the approach height);
- a motion is checked every ``check_step`` radians of its largest joint's travel, all its
  configurations in one mapped CasADi evaluation (a motion validator of this module's);
- RRTConnect within a budget of ``tests`` validity tests (a configuration's or a motion's), then
  OMPL's simplifier (shortcuts, vertex reduction, B-spline smoothing, each step kept valid) until
  nothing improves; OMPL's random generator is seeded, the budget counts work, not seconds, and
  the simplifier runs without a clock, so a move, and whether one is found at all, is the same on
  a fast machine, a slow one or a busy one (a wall-clock budget found a way on an idle machine
  that it missed under load: a test's hole and ``check``'s verdict on it changed with the load);
  ``time_ceiling`` seconds stop a search only where a machine is many times slower than the
  budget's measure, a guard, not the budget;
- the path is resampled so that no joint steps more than the caller's ``step`` and every
  configuration on it is tested again: a path is returned only when every one passes.

The result seeds the NLP (a transfer's free waypoints, a home move's configurations); the NLP's
own checks, the timing's sample checks and the validator have the last word, as for every seed.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from coordplan.kinematics.casadi_fk import evaluate
from coordplan.kinematics.clearance import lowest_points_function
from coordplan.manipulator.ik import Floor
from coordplan.problem.workcell import Robot

log = logging.getLogger(__name__)

#: Validity tests RRTConnect makes per second of search on the development machine, idle [1/s]
#: (measured, docs/ladder.md stop 51: searches that find nothing, from home to a hole walled off
#: from it, 5200-8500 per s over six runs of 2 and 10 s); it turns a budget of seconds into one of
#: work, the same on every machine.
TESTS_PER_S = 6000
#: The default search's worth on the development machine [s] (assumption: 2 s; measured: the
#: moved cells' blocked transfers solve in 0.01-0.3 s, an impossible one uses it all).
SEARCH_S = 2.0
#: The wall-clock guard on a search, as a multiple of its worth [-] (assumption: 15; it stops a
#: search only on a machine that much slower than the development machine, where the budget's
#: outcome is then no longer the same as here).
CEILING_FACTOR = 15.0


def budget(seconds: float) -> int:
    """RRTConnect's budget [validity tests] worth ``seconds`` [s] of search on the development
    machine (TESTS_PER_S)."""
    return max(1, round(seconds * TESTS_PER_S))


@dataclass(frozen=True)
class SamplingSettings:
    """OMPL's budget and resolution for one joint-space move.

    Attributes:
        tests: RRTConnect's budget per move [validity tests: a configuration's or a motion's]
            (``budget(SEARCH_S)``).
        time_ceiling: A wall-clock guard on the search [s] (``CEILING_FACTOR`` times its worth;
            :meth:`worth` sets both, while ``tests`` given alone keeps the default's guard).
        check_step: The largest joint's travel between two checked configurations of a motion
            [rad] (assumption: 2 deg; a body 1.8 m from a joint axis leaves the chord between
            two checks by under 0.3 mm, well inside the planner's 3 mm clearance margin).
        seed: OMPL's random seed [-].
    """

    tests: int = budget(SEARCH_S)
    time_ceiling: float = CEILING_FACTOR * SEARCH_S
    check_step: float = math.radians(2.0)
    seed: int = 28

    def worth(self, seconds: float) -> SamplingSettings:
        """These settings with a budget worth ``seconds`` [s] on the development machine, and its
        guard."""
        return dataclasses.replace(self, tests=budget(seconds), time_ceiling=CEILING_FACTOR * seconds)


@functools.lru_cache(maxsize=64)
def _mapped(f: ca.Function, n: int) -> ca.Function:
    return f.map(n)


class ClearTest:
    """The home-move NLP's tests of configurations (module docstring), with the planner's margin."""

    def __init__(self, robot: Robot, floor: Floor, rows: ca.Function, lower: np.ndarray, upper: np.ndarray,
                 self_clearance: float, bit_clearance: float, margin: float, ends: tuple[np.ndarray, ...] = ()
                 ) -> None:
        """``rows``: the home-move NLP's row function of one configuration (``home_row_function``:
        sheet, self, ceiling and bit rows [mm]); ``lower``, ``upper``: the joint bounds [rad];
        the clearances and ``margin`` [mm]; ``ends``: the move's ends [rad]."""
        self.floor = floor
        self.low, pts = lowest_points_function(robot.chain)  # the check discs of WaypointIK's deficits
        self.points = len(pts)
        self.rows = rows
        self.c = floor.surface.coefficients
        # The bounds hold the ends (home's J1 is at its limit, past the margin).
        self.lower = np.min([np.asarray(lower, dtype=float), *ends], axis=0)
        self.upper = np.max([np.asarray(upper, dtype=float), *ends], axis=0)
        # Near its ends a move can be no better than they are: the drill's tip is at the approach
        # height there (the bit row a hair under the bit clearance, by the rim's smoothing), a wrist
        # can be near the base's underside, and the self row is a bound (enclosing spheres). Each
        # row asks no more than its least value at the ends.
        self.need = np.array([self_clearance, self_clearance, bit_clearance]) + margin
        #: How far a check disc may be below the floor [mm]: 0, or what an end already has (a
        #: converged damped-least-squares pose may leave IK_CONVERGED_CLEARANCE_MM).
        self.floor_slack = 0.0
        if ends:
            E = np.array(ends)
            self.need = np.minimum(self.need, self._rows(E)[1:].min(axis=1))
            self.floor_slack = max(0.0, float(self._deficits(E).max()))

    def _deficits(self, Q: np.ndarray) -> np.ndarray:
        """(n,) the largest check-disc deficit below the floor of each configuration of Q (n, 6) [mm]."""
        low = evaluate(_mapped(self.low, len(Q)), Q.T)[0].reshape(3, len(Q), self.points)  # 3 x (n P)
        return np.asarray(self.floor.deficits(low).max(axis=1))

    def _rows(self, Q: np.ndarray) -> np.ndarray:
        """(4, n) home-move rows of the configurations Q (n, 6)."""
        return evaluate(_mapped(self.rows, len(Q)), Q.T, self.c)[0]

    def batch(self, Q: np.ndarray, all_or_none: bool = False) -> np.ndarray:
        """Whether each configuration of ``Q`` (n, 6) [rad] is within the bounds and passes every
        test; ``all_or_none``: every entry False as soon as one fails the bounds or the floor (a
        motion's test: the floor is cheap, the other rows cost eight times as much)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        ok = ((Q >= self.lower - 1e-12) & (Q <= self.upper + 1e-12)).all(axis=1)
        if all_or_none and not ok.all():
            return np.zeros(len(Q), dtype=bool)
        ok &= self._deficits(Q) <= self.floor_slack
        if all_or_none and not ok.all():
            return np.zeros(len(Q), dtype=bool)
        return ok & (self._rows(Q)[1:] >= self.need[:, None]).all(axis=0)

    def __call__(self, q: np.ndarray) -> bool:
        """Whether ``q`` [rad] is within the bounds and passes every test."""
        return bool(self.batch(q)[0])


def _resample(P: np.ndarray, step: float) -> np.ndarray:
    """The polyline ``P`` (m, 6) through configurations no joint step over ``step`` apart, evenly
    by its largest-joint length (its corners kept)."""
    out = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        m = max(1, math.ceil(float(np.abs(b - a).max()) / step))
        out.append(a + np.outer(np.arange(1, m + 1) / m, b - a))
    return np.vstack(out)


def plan_joint_move(test: ClearTest, qa: np.ndarray, qb: np.ndarray, step: float,
                    settings: SamplingSettings = SamplingSettings()) -> np.ndarray | None:
    """A clear joint-space path from ``qa`` to ``qb`` [rad] (both included, no joint step over
    ``step`` [rad], every configuration passing ``test``), or None when OMPL finds none within its
    budget or the resampled path fails a test."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    qa, qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
    if not (test(qa) and test(qb)):
        return None
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(settings.seed)
    space = ob.RealVectorStateSpace(6)
    bounds = ob.RealVectorBounds(6)
    for j in range(6):
        bounds.setLow(j, float(test.lower[j]))
        bounds.setHigh(j, float(test.upper[j]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)

    def vec(s: Any) -> np.ndarray:
        return np.array([s[j] for j in range(6)])

    tested = [0]  # validity tests so far (RRTConnect's budget)

    def valid(s: Any) -> bool:
        tested[0] += 1
        return test(vec(s))

    class Motion(ob.MotionValidator):  # type: ignore[misc]
        """A motion is valid when its configurations every ``check_step`` of the largest joint's
        travel are (one mapped evaluation per motion)."""

        def checkMotion(self, s1: Any, s2: Any) -> bool:  # noqa: N802 (OMPL's name)
            tested[0] += 1
            a, b = vec(s1), vec(s2)
            m = max(1, math.ceil(float(np.abs(b - a).max()) / settings.check_step))
            return bool(test.batch(a + np.outer(np.arange(1, m + 1) / m, b - a), all_or_none=True).all())

    setup.setStateValidityChecker(valid)
    info = setup.getSpaceInformation()
    motion = Motion(info)
    info.setMotionValidator(motion)
    start, goal = space.allocState(), space.allocState()
    for j in range(6):
        start[j], goal[j] = float(qa[j]), float(qb[j])
    setup.setStartAndGoalStates(start, goal)
    setup.setPlanner(og.RRTConnect(info))
    spent = ob.PlannerTerminationCondition(lambda: tested[0] >= settings.tests)
    solved = setup.solve(ob.plannerOrTerminationCondition(
        spent, ob.timedPlannerTerminationCondition(settings.time_ceiling)))
    if not (bool(solved) and setup.haveExactSolutionPath()):
        if tested[0] < settings.tests:  # the guard, not the budget, ended it: say so
            log.warning("RRTConnect stopped by its %g s wall-clock guard after %d of its %d validity tests: "
                        "this machine is too slow for the budget, and the answer may differ elsewhere",
                        settings.time_ceiling, tested[0], settings.tests)
        return None
    path = setup.getSolutionPath()
    setup.getPathSimplifier().simplifyMax(path)  # until nothing improves (no clock: repeatable)
    P = np.array([[path.getState(k)[j] for j in range(6)] for k in range(path.getStateCount())])
    P[0], P[-1] = qa, qb
    if not test.batch(_resample(P, min(step, settings.check_step))).all():
        return None
    out = _resample(P, step)
    out[0], out[-1] = qa, qb  # the ends exactly (the resampling's last point is qa + 1 (qb - qa))
    return out


__all__ = ["CEILING_FACTOR", "SEARCH_S", "TESTS_PER_S", "ClearTest", "SamplingSettings", "budget", "plan_joint_move"]
