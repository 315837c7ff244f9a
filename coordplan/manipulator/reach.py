"""Can the arm get there? A hole whose every clear pose is walled off from home (issue 28, item 5).

A hole can have clear drill poses and still be out of the arm's way: close under the base, its
only clear poses can sit on an elbow branch that no collision-free joint-space motion joins to
home (a base 65-150 mm lower than the default's: the forearm would sweep through the sheet's
plane, and J2's range and the ceiling leave no room above it). No order drills such a hole.
``coordplan check`` walks the poses of its screen (pipeline/screen.py: about a second on a 25-hole
job of the default cell) and ``plan`` its candidates where the path is refused, with OMPL's
RRTConnect (:mod:`coordplan.manipulator.sampling`, the home-move NLP's tests less the drill
bit's: the arm's and the spindle's way is the question); both name the hole in the same line:

- :func:`walled_off`: the holes whose configuration (one per hole, lifted along the drill axis
  by the lift height, where the drill's tip is off the bit row's bound) no clear way reaches from
  the configurations reached before it, home first: a straight joint line from one of the
  nearest reached ones where that is clear (milliseconds), else RRTConnect from the nearest;
- :func:`refuse_unreachable`: for one such hole, every distinct arm configuration of its ladder
  rung (J1-J3 apart by ``DISTINCT_ARM_RAD``) and the pose solver's other arms (an empty rung's
  too: where the hole sits decides whether its lift point is asked for, so check's rung and the
  plan's can differ) tried from home (``REFUSE_SEARCH_S``'s budget each); when RRTConnect reaches
  none, an InfeasibleError in one line, marked ``any_order`` (no other order is tried).

RRTConnect's failure within its budget is evidence, not proof: a way it misses would be refused.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.manipulator.home import home_row_function
from coordplan.manipulator.ik import Floor, IKTarget, WaypointIK
from coordplan.manipulator.nlp import surface_key
from coordplan.manipulator.sampling import ClearTest, SamplingSettings, plan_joint_move
from coordplan.manipulator.settings import PathSettings

if TYPE_CHECKING:
    from coordplan.manipulator.ladder import Rung
    from coordplan.problem.job import Problem

#: Two candidate configurations of a hole count as one arm when J1-J3 agree within this [rad]
#: (assumption: 5 deg; the roll samples are 15 deg apart).
DISTINCT_ARM_RAD = math.radians(5.0)
#: RRTConnect's search per arm configuration before a hole is refused, as its worth on the
#: development machine [s] (``SamplingSettings.worth``: a budget of validity tests, the same on any
#: machine; assumption: measured in the default cell, one of hole R14's two arms took 6.1 s from
#: home, the other 1.0 s; in the moved cell where it is refused, neither was reached in 30 s;
#: those are seconds of the old clock, 32 000-52 000 tests at the measured rates, not counted).
REFUSE_SEARCH_S = 10.0
#: Random pose-solver starts searched for arms beyond a rung's before a hole is refused [-]
#: (assumption: the ladder's fallback's 40; the screen's pose of a 65 mm lower cell's hole was
#: reached from home where its rung's one arm was not).
EXTRA_STARTS = 40
#: Arms beyond the rung's tried from home before a refusal [-] (assumption: each costs
#: REFUSE_SEARCH_S when it is not reached).
EXTRA_ARMS = 2
#: Reached configurations a hole's straight joint line is tried from, the nearest first [-]
#: (assumption: neighbouring holes' poses are near each other; more lines cost milliseconds each).
LINE_TRIES = 3


class Reach:
    """The tests of one problem's joint-space moves (the bounds, rows and clearances its home moves keep)."""

    def __init__(self, problem: Problem, settings: PathSettings, floor: Floor,
                 sampling: SamplingSettings = SamplingSettings()) -> None:
        robot = problem.workcell.robot
        self.ik = WaypointIK(robot, floor, settings.limit_margin)
        self.problem, self.settings, self.floor, self.sampling = problem, settings, floor, sampling
        self.robot = robot
        self.home = np.array(robot.home)
        self.rows = home_row_function(robot, surface_key(floor.surface))
        self.lower, self.upper = floor.joint_bounds(robot, settings.limit_margin)
        self.step = settings.home_step_fraction * settings.eta

    def lifted(self, hole: int, q: np.ndarray) -> np.ndarray:
        """Hole ``hole``'s configuration ``q`` [rad] at its approach point, moved to the point the
        lift height above it along the drill axis (the same branch: damped least squares from
        ``q``); ``q`` itself where that does not converge. At the approach point the drill's tip is
        on the bit row's bound, and every joint-space line between two approach points dips it below;
        the question here is the arm's way, asked from where the tip is free."""
        h = self.problem.job.holes[hole]
        n = self.problem.hole_normal(h)
        p = np.array([h.x, h.y, self.problem.hole_z(h)]) + (self.problem.workcell.process.clearance
                                                           + self.settings.waypoints.lift) * n
        r = self.ik.solve(IKTarget(p, -n, 0.0), q)
        return r.q if r.converged else q

    def test(self, a: np.ndarray, b: np.ndarray) -> ClearTest:
        """The test of a move from ``a`` to ``b`` [rad], less the drill bit's row: the way of the
        arm and the spindle is the question, and near an approach point the tip sits on that row's
        bound, where almost every motion dips it (the plan's own moves keep it)."""
        col = self.problem.workcell.collision
        return ClearTest(self.robot, self.floor, self.rows, self.lower, self.upper, col.self_clearance,
                         -math.inf, self.settings.clearance_margin, (a, b))

    def line_clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight joint line from ``a`` to ``b`` passes every test (at OMPL's check step)."""
        m = max(1, math.ceil(float(np.abs(b - a).max()) / self.sampling.check_step))
        line = a + np.outer(np.arange(0, m + 1) / m, b - a)
        return bool(self.test(a, b).batch(line, all_or_none=True).all())

    def joins(self, a: np.ndarray, b: np.ndarray, sampling: SamplingSettings | None = None) -> bool:
        """Whether a clear joint-space way from ``a`` to ``b`` is found (the line, else RRTConnect
        with ``sampling``, default this test's)."""
        return self.line_clear(a, b) or plan_joint_move(self.test(a, b), a, b, self.step,
                                                        sampling or self.sampling) is not None


def walled_off(reach: Reach, Q: list[np.ndarray], holes: list[int]) -> list[int]:
    """The indices of the configurations of ``Q`` [rad] (one per hole of ``holes``, in order, at its
    approach point) that no clear way joins to home or to a configuration of ``Q`` joined before
    it, each lifted (:meth:`Reach.lifted`; module docstring)."""
    reached = [reach.home]
    out: list[int] = []
    if not reach.test(reach.home, reach.home)(reach.home):
        return out  # a home that fails the tests itself is refused as such (path.solve_path)
    for i, (q, hole) in enumerate(zip(Q, holes)):
        q = reach.lifted(hole, q)
        near = sorted(reached, key=lambda r: float(np.abs(r - q).max()))
        if any(reach.line_clear(r, q) for r in near[:LINE_TRIES]) or \
                plan_joint_move(reach.test(near[0], q), near[0], q, reach.step, reach.sampling) is not None:
            reached.append(q)
        else:
            out.append(i)
    return out


def distinct_arms(Q: np.ndarray, apart: float = DISTINCT_ARM_RAD) -> list[np.ndarray]:
    """The configurations of ``Q`` (n, 6) whose arm joints (J1-J3) differ from every earlier kept
    one by more than ``apart`` [rad] (whole-turn copies of the wrist's joints count as one)."""
    kept: list[np.ndarray] = []
    for q in Q:
        if all(float(np.abs(q[:3] - k[:3]).max()) > apart for k in kept):
            kept.append(q)
    return kept


def other_arms(reach: Reach, rung: Rung, have: list[np.ndarray]) -> list[np.ndarray]:
    """Clear poses of the rung's hole at its approach point, the stroke's bottom clear from them too,
    on arms (J1-J3) apart from every one of ``have`` [rad]: the pose solver from ``EXTRA_STARTS``
    seeded random starts (the hole's own seed, as the ladder's fallback), at most ``EXTRA_ARMS``."""
    from coordplan.manipulator.ladder import approach_points, hole_seed, stroke_depth
    from coordplan.manipulator.pose import PoseSolver

    problem = reach.problem
    p, n = approach_points(problem)[rung.hole]
    poses = PoseSolver(reach.robot, reach.floor, reach.settings.limit_margin)
    found, _ = poses.search(IKTarget(p, -n, 0.0), EXTRA_STARTS, hole_seed(problem, rung.hole, reach.settings) + 2)
    bottom = IKTarget(p - stroke_depth(problem) * n, -n, 0.0)
    clear = [f.q for f in found if poses.solve(bottom, f.q).clear]
    return distinct_arms(np.array([*have, *clear]).reshape(-1, 6))[len(have):][:EXTRA_ARMS]


def refuse_unreachable(reach: Reach, rung: Rung) -> np.ndarray | None:
    """Raise InfeasibleError (``details["any_order"]``) when no clear way from home is found to any
    of the hole's distinct candidate arm configurations, nor to the arms the pose solver finds
    beside them (:func:`other_arms`); None when a candidate is reached (or the rung is empty and
    the pose solver finds no arm either: the NLP's); the reached configuration [rad] when it is one
    of the others (a rung to be given it: ``plan`` plans again with it)."""
    arms = distinct_arms(rung.q)
    confirm = reach.sampling.worth(REFUSE_SEARCH_S)
    if not reach.test(reach.home, reach.home)(reach.home) or any(
            reach.joins(reach.home, reach.lifted(rung.hole, q), confirm) for q in arms):
        return None
    # A rung left empty is no evidence of a way: the pose solver's arms are tried all the same.
    # (Stop 41: check's rung of r015's R4, fourth in the table, was empty; plan's tour put R4
    # first, where its rung, the lift point asked for too, had an arm, so check accepted the hole
    # that plan refused.)
    extra = other_arms(reach, rung, arms)
    if not arms and not extra:
        return None  # no clear pose to try: the NLP's (the ladder's refusals name a hole with none)
    for q in extra:
        if reach.joins(reach.home, reach.lifted(rung.hole, q), confirm):
            return q
    hid = reach.problem.job.holes[rung.hole].id
    raise InfeasibleError(
        f"hole {hid}: no collision-free joint-space way from home found to any of its {len(arms) + len(extra)} "
        f"clear arm configurations (OMPL's RRTConnect, {confirm.tests} validity tests each)",
        culprits=[hid], constraint="clearance", details={"any_order": True})


__all__ = ["DISTINCT_ARM_RAD", "EXTRA_ARMS", "EXTRA_STARTS", "REFUSE_SEARCH_S", "Reach", "distinct_arms",
           "other_arms", "refuse_unreachable", "walled_off"]
