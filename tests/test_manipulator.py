"""Whole-path NLP on every reference problem, its checks, the infeasibility report and the baseline."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import plans
import pytest
import tolerances as tol
from conftest import JOBS, PROBLEMS, Lazy

from coordplan.errors import InfeasibleError
from coordplan.kinematics.pinocchio_model import tool_pose
from coordplan.manipulator import Kind, PathSettings, solve_path, solve_per_waypoint
from coordplan.problem import Hole, Job, Problem, Sheet, load_problem

#: The path NLP on each job's holes in file order. The curved skins are listed for make_plan's
#: own order (order = "optimize"; tests/test_surface.py plans them); in file order their rows jump.
FAST_JOBS = [p for p in JOBS if p.stem != "scale_1000" and not p.stem.startswith("skin_")]


@pytest.fixture(scope="module")
def solved() -> dict[str, tuple[Problem, object]]:
    return Lazy(lambda stem: (plans.problem(stem), plans.path(stem)))  # shared (tests/plans.py)


def _check_result(pr: Problem, r, settings: PathSettings = PathSettings()) -> None:
    assert r.status.ok, r.messages
    c = r.checks
    assert c.max_position_residual < tol.PATH_POSITION_MM
    assert c.max_axis_error < tol.PATH_AXIS_RAD
    assert c.max_step_over_eta <= 1.0 + tol.PATH_BOUND_RAD / settings.eta
    robot = pr.workcell.robot
    assert np.all(r.q >= np.array(robot.lower_effective) - tol.PATH_BOUND_RAD)
    assert np.all(r.q <= np.array(robot.upper) + tol.PATH_BOUND_RAD)
    assert r.q[:, 1].min() >= -tol.PATH_BOUND_RAD  # Eq. 3
    # Every waypoint clear of the sheet by the clearance and the planner's margin.
    assert c.min_clearance >= -tol.PATH_BOUND_RAD
    (move_in,), (move_out,) = r.home_in, r.home_out
    for move in (move_in, move_out):
        steps = np.abs(np.diff(move.q, axis=0))
        assert steps.max() <= settings.eta * (1 + 1e-6)
        assert np.all(move.q >= np.array(robot.lower_effective) - tol.PATH_BOUND_RAD)
        assert np.all(move.q <= np.array(robot.upper) + tol.PATH_BOUND_RAD)
    np.testing.assert_allclose(move_in.q[0], robot.home)
    np.testing.assert_allclose(move_in.q[-1], r.q[0])
    np.testing.assert_allclose(move_out.q[0], r.q[-1])
    np.testing.assert_allclose(move_out.q[-1], robot.home)


@pytest.mark.parametrize("path", FAST_JOBS, ids=lambda p: p.stem)
def test_every_reference_problem_solves(path: Path, solved) -> None:
    pr, r = solved[path.stem]
    _check_result(pr, r)


@pytest.mark.parametrize("path", FAST_JOBS, ids=lambda p: p.stem)
def test_pinocchio_lands_on_every_hole_with_the_drill_normal(path: Path, solved) -> None:
    pr, r = solved[path.stem]
    wps = r.waypoints
    proc = pr.workcell.process
    for w in range(wps.count):
        if wps.kinds[w] not in (Kind.APPROACH, Kind.BOTTOM):
            continue
        h = pr.job.holes[int(wps.holes[w])]
        offset = proc.clearance if wps.kinds[w] == Kind.APPROACH else -proc.drill_depth
        M = tool_pose(pr.workcell.robot.chain, r.q[w])
        n = pr.hole_normal(h)  # the sheet's own normal at the hole (flat: +z; M3: its fitted plane)
        expected = np.array([h.x, h.y, pr.hole_z(h)]) + offset * n
        assert np.linalg.norm(M.translation - expected) < tol.PATH_POSITION_MM
        angle = math.acos(min(1.0, float(-M.rotation[:, 2] @ n)))
        assert angle < tol.PATH_AXIS_RAD


def test_every_hole_has_one_stroke(solved) -> None:
    pr, r = solved["mrroc_50x100"]
    strokes = [s for s in r.waypoints.segments if s.kind == "stroke"]
    assert [s.hole for s in strokes] == list(range(len(pr.job.holes)))


def test_solver_is_built_once_per_structure(solved) -> None:
    pr, _ = solved["paper_sparse"]
    again = solve_path(pr)
    assert again.build_time == 0.0
    np.testing.assert_allclose(again.q, solved["paper_sparse"][1].q, atol=1e-9)


def test_cone_mode_uses_its_freedom(solved) -> None:
    pr, exact = solved["paper_close_even"]
    settings = PathSettings(axis_cone=math.radians(0.5))
    cone = solve_path(pr, settings)
    _check_result(pr, cone, settings)
    assert cone.objective <= exact.objective + 1e-9


@pytest.mark.parametrize("ids", [("A1", "FAR"), pytest.param(("A1", "FAR", "A2"), marks=pytest.mark.slow)],
                         ids=lambda ids: "-".join(ids))
def test_hole_out_of_reach_is_named(workcell, ids: tuple[str, ...]) -> None:
    # The hole out of reach after one in reach (every pose search for FAR fails: ~10 s a hole
    # beside it, measured); with --slow, between two.
    big = Sheet(outline=((0.0, 0.0), (2700.0, 0.0), (2700.0, 2400.0), (0.0, 2400.0)), height=1570.0, thickness=1.6)
    at = {"A1": (1200.0, 1100.0), "FAR": (2500.0, 2250.0), "A2": (1250.0, 1100.0)}
    pr = Problem(workcell, Job("far", tuple(Hole(i, *at[i]) for i in ids), sheet=big))
    with pytest.raises(InfeasibleError) as e:
        solve_path(pr)
    assert str(e.value).startswith("hole FAR: out of the robot's reach") or str(e.value).startswith(
        "hole FAR: no collision-free pose: the ")
    assert e.value.culprits == ["FAR"]


def test_eta_too_tight_is_named(workcell) -> None:
    # The first three holes of paper_close_even: the same refusal (the NLP cannot keep every step
    # within eta though each waypoint is reachable) as on the whole job, found in a tenth of the
    # time (measured on the busy machine: 12 s standalone, against 120 s for the whole job in the suite).
    import dataclasses

    pr = plans.problem("paper_close_even")
    pr = dataclasses.replace(pr, job=dataclasses.replace(pr.job, holes=pr.job.holes[:3]))
    with pytest.raises(InfeasibleError) as e:
        solve_path(pr, PathSettings(eta=math.radians(0.05)))
    assert "eta" in str(e.value) and "between waypoints" in str(e.value)


def test_baseline_runs_the_same_waypoints(solved) -> None:
    pr, whole = solved["paper_sparse"]
    base = solve_per_waypoint(pr)
    assert base.method == "per-waypoint IK (paper)"
    assert base.q.shape == whole.q.shape
    assert base.checks.max_position_residual < tol.PATH_POSITION_MM
    # The paper constrains the position only: its drill axis wanders off the normal.
    assert base.checks.max_axis_error > math.radians(1.0)


def test_waypoint_spacing(solved) -> None:
    pr, r = solved["mrroc_m3"]
    wps = r.waypoints
    for w in range(1, wps.count):
        d = np.linalg.norm(wps.positions[w] - wps.positions[wps.prev[w]])
        limit = PathSettings().waypoints.stroke_spacing if wps.kinds[w] in (Kind.STROKE, Kind.BOTTOM) else 10.0
        assert d <= limit + 1e-9


@pytest.mark.slow
def test_scale_1000_solves() -> None:
    pr = load_problem(JOBS[0].parent / "scale_1000.toml")
    _check_result(pr, solve_path(pr))


def test_hand_built_lagrangian_hessian_matches_finite_differences() -> None:
    """hess_lag (assembled by hand from mapped SX blocks, manipulator/nlp.py) equals central
    differences of the Lagrangian's gradient (CasADi's AD of f + lam_g' g) along seeded random
    directions, at a seeded random point with random multipliers (a curved sheet, so the surface
    terms count)."""
    import casadi as ca

    from coordplan.manipulator.nlp import nlp_arguments, pair_weights, path_formulation, surface_key
    from coordplan.manipulator.waypoints import build_waypoints

    pr = load_problem(PROBLEMS / "skin_cylinder.toml")
    settings = PathSettings()
    robot = pr.workcell.robot
    wps = build_waypoints(pr, settings.waypoints)
    W = min(wps.count, 12)  # the first holes' waypoints are enough: the blocks repeat
    prev = tuple(p if p < W else -1 for p in wps.prev[:W])
    surface = pr.sheet.surface
    form = path_formulation(robot, surface_key(surface), W, prev, pair_weights(wps, settings)[:sum(p >= 0 for p in prev)])
    rng = np.random.default_rng(7)
    lo, hi = np.array(robot.lower_effective), np.array(robot.upper)
    x = rng.uniform(lo, hi, (W, 6)).ravel()
    p = nlp_arguments(robot, wps, settings, np.zeros((wps.count, 6)), surface, 0.0)["p"]
    p = np.concatenate([p[: 12 * W], p[12 * wps.count:]])  # the first W waypoints' parameters, weights, surface
    ng = form.nlp["g"].numel()
    lam_f, lam_g = 0.7, rng.normal(size=ng)
    X, Pm = form.nlp["x"], form.nlp["p"]
    Lf = ca.MX.sym("lf")
    Lg = ca.MX.sym("lg", ng)
    grad = ca.Function("grad", [X, Pm, Lf, Lg], [ca.gradient(Lf * form.nlp["f"] + ca.dot(Lg, form.nlp["g"]), X)])
    triu = np.asarray(ca.densify(form.hess_lag(x, p, lam_f, lam_g)))
    H = triu + triu.T - np.diag(np.diag(triu))
    h = tol.FD_STEP_RAD
    for _ in range(5):
        d = rng.normal(size=x.size)
        d /= np.linalg.norm(d)
        fd = (np.asarray(grad(x + h * d, p, lam_f, lam_g)) - np.asarray(grad(x - h * d, p, lam_f, lam_g))).ravel() / (2 * h)
        assert np.max(np.abs(H @ d - fd)) <= tol.HESSIAN_FD * max(1.0, np.max(np.abs(fd)))


def test_a_failed_nlp_is_solved_again_from_the_next_chained_start(monkeypatch) -> None:
    # The first start's answer is made to fail its checks: the NLP is solved again from the next
    # chained start, and that answer is the one returned (and says so).
    import coordplan.manipulator.path as P
    from coordplan.manipulator.checks import failures as real

    calls: list[int] = []

    def first_fails(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        calls.append(1)
        return ["injected: the first start's answer"] if len(calls) == 1 else real(*args, **kwargs)

    # The first four holes of paper_close_even: the same restart as on the whole job (the NLP and
    # its chained starts do not depend on the job's size), in a fraction of the time.
    import dataclasses

    pr = plans.problem("paper_close_even")
    pr = dataclasses.replace(pr, job=dataclasses.replace(pr.job, holes=pr.job.holes[:4]))
    monkeypatch.setattr(P, "failures", first_fails)
    r = solve_path(pr)
    assert len(calls) == 2 and r.status.ok and not r.messages
    assert r.seed_method.endswith("the NLP solved from 2 starts")
    monkeypatch.setattr(P, "failures", lambda *a, **k: ["injected: always"])
    with pytest.raises(InfeasibleError, match="injected: always"):
        solve_path(pr, PathSettings(nlp_restarts=1))


def test_m3_plans_when_its_tool_frame_changes_in_the_last_bit(monkeypatch) -> None:
    # mrroc_m3's tool rotation built by scipy (equal to the hand formula to 1.6e-16) once picked
    # another first-waypoint candidate whose NLP basin is infeasible at H1's bottom; the restart
    # from the next chained start plans it.
    from scipy.spatial.transform import Rotation

    import coordplan.kinematics.chain as ch
    import coordplan.problem.robot as W

    def rpy(r: tuple[float, float, float]) -> np.ndarray:
        return Rotation.from_euler("xyz", r).as_matrix()

    assert np.abs(rpy((0.1, -0.2, 0.3)) - ch.rpy_matrix((0.1, -0.2, 0.3))).max() < 1e-15
    monkeypatch.setattr(ch, "rpy_matrix", rpy)
    monkeypatch.setattr(W, "rpy_matrix", rpy)
    r = solve_path(load_problem(PROBLEMS / "mrroc_m3.toml"))
    assert r.status.ok and r.checks.max_axis_error <= PathSettings().axis_check
