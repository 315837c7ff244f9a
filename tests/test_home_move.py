"""The joint-space moves from home and back (coordplan/manipulator/home.py), and the reach bound
that lets a point out of reach be refused without a pose search (coordplan/kinematics/dh.py)."""

from __future__ import annotations

import numpy as np
import plans
import pytest
import tolerances as tol

from coordplan.kinematics.dh import beyond_reach, fk_numpy
from coordplan.manipulator.home import (
    HOME_MOVE_POINTS,
    HOME_ROWS,
    SEED_ORDERS,
    STRAIGHT_LINE_STATUS,
    _seed,
    home_move_solver,
)
from coordplan.manipulator.ik import WaypointIK
from coordplan.manipulator.nlp import surface_key
from coordplan.manipulator.path import path_floor
from coordplan.manipulator.settings import PathSettings


def _nlp_move(stem: str, q_path: np.ndarray) -> np.ndarray:
    """The home-move NLP solved from its default start (what plan_home_move did before it took
    the straight line where that is clear), the rows' bounds as plan_home_move sets them."""
    problem = plans.problem(stem)
    robot, s = problem.workcell.robot, PathSettings()
    floor = path_floor(problem, s)
    home, K = np.array(robot.home), HOME_MOVE_POINTS
    lo, hi = floor.bounds(np.array(robot.lower_effective) + s.limit_margin, np.array(robot.upper) - s.limit_margin)
    col = problem.workcell.collision
    m = s.clearance_margin
    lb = np.tile([floor.offset, -np.inf, col.self_clearance + m, col.bit_clearance + m], K)
    solver = home_move_solver(robot, surface_key(floor.surface), s.eta, K)
    sol = solver(x0=np.clip(_seed(home, q_path, SEED_ORDERS[0], K), lo, hi).ravel(),
                 p=np.concatenate([home, q_path, floor.surface.coefficients]), lbx=np.tile(lo, K), ubx=np.tile(hi, K),
                 lbg=np.concatenate([lb, np.full(6 * (K + 1), -s.eta)]),
                 ubg=np.concatenate([np.full(HOME_ROWS * K, np.inf), np.full(6 * (K + 1), s.eta)]))
    assert solver.stats()["success"]
    return np.vstack([home, np.asarray(sol["x"]).reshape(K, 6), q_path])


@pytest.mark.parametrize("stem", ["paper_close_even", "paper_sparse"])
def test_a_clear_straight_line_is_the_home_nlps_own_answer(stem: str) -> None:
    """Where the straight joint line is clear, the planner takes it without a solve, and it is
    what the NLP itself returns (to HOME_LINE_RAD), for both moves."""
    path = plans.path(stem)
    for move in (*path.home_in, *path.home_out):
        assert move.status == STRAIGHT_LINE_STATUS
        q = move.q if move.name == "in" else move.q[::-1]
        np.testing.assert_allclose(q, _nlp_move(stem, q[-1]), atol=tol.HOME_LINE_RAD, rtol=0.0)


def test_a_blocked_straight_line_is_solved_and_clear() -> None:
    """mrroc_m3's straight lines from home dip below the sheet: both moves come from the NLP, and
    every configuration on them keeps the floor; the line itself does not."""
    problem = plans.problem("mrroc_m3")
    path = plans.path("mrroc_m3")
    ik = WaypointIK(problem.workcell.robot, path_floor(problem, PathSettings()))
    for move in (*path.home_in, *path.home_out):
        assert move.status != STRAIGHT_LINE_STATUS
        assert max(float(ik.deficits(q).max()) for q in move.q) <= tol.CLEARANCE_MM
        line = move.q[0] + np.outer(np.linspace(0.0, 1.0, len(move.q)), move.q[-1] - move.q[0])
        assert max(float(ik.deficits(q).max()) for q in line) > 1.0


def test_the_reach_bound_holds_for_every_configuration() -> None:
    """No configuration (joint limits ignored: 5000 seeded random ones over two turns) puts the
    TCP beyond the bound; the farthest comes within 20 % of it (a bound, not a guess)."""
    chain = plans.problem("paper_sparse").workcell.robot.chain
    rng = np.random.default_rng(7)
    beyond = np.array([beyond_reach(chain, fk_numpy(chain, q)[:3, 3]) for q in rng.uniform(-2 * np.pi, 2 * np.pi, (5000, 6))])
    assert beyond.max() <= tol.FK_POSITION_MM
    from coordplan.kinematics.dh import reach_radius

    assert beyond.max() >= -0.2 * reach_radius(chain)
