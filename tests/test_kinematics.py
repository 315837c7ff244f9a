"""NS16 kinematics: CasADi chain vs Pinocchio model vs finite differences vs the DH table."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import tolerances as tol

from coordplan.kinematics import fk_function, fk_jacobian_function, fk_numpy
from coordplan.kinematics.pinocchio_model import build_model, tool_jacobian, tool_pose
from coordplan.kinematics.urdf import model_from_urdf, to_urdf

N_RANDOM = 1000


def _random_q(robot, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(np.array(robot.lower), np.array(robot.upper), size=(n, 6))


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    # acos is ill-conditioned near 1; use the norm of the skew part for small angles.
    S = Ra.T @ Rb - Rb.T @ Ra
    s = np.linalg.norm([S[2, 1], S[0, 2], S[1, 0]]) / 2.0
    return math.atan2(s, c)


def test_casadi_matches_pinocchio_on_1000_configurations(workcell) -> None:
    robot = workcell.robot
    fk = fk_function(robot.chain)
    worst_p = worst_r = 0.0
    for q in _random_q(robot, N_RANDOM, seed=1):
        p, R = fk(q)
        M = tool_pose(robot.chain, q)
        worst_p = max(worst_p, float(np.max(np.abs(np.asarray(p).ravel() - M.translation))))
        worst_r = max(worst_r, _rot_angle(np.asarray(R), M.rotation))
    assert worst_p < tol.FK_POSITION_MM
    assert worst_r < tol.FK_ROTATION_RAD


def test_casadi_jacobian_matches_finite_differences(workcell) -> None:
    robot = workcell.robot
    fk, jac = fk_function(robot.chain), fk_jacobian_function(robot.chain)
    h = tol.FD_STEP_RAD
    for q in _random_q(robot, 50, seed=2):
        Jp = np.asarray(jac(q)[0])
        fd = np.zeros((3, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            fd[:, k] = (np.asarray(fk(q + e)[0]).ravel() - np.asarray(fk(q - e)[0]).ravel()) / (2 * h)
        assert np.max(np.abs(Jp - fd)) < tol.JACOBIAN_FD_MM_PER_RAD


def test_casadi_jacobian_matches_pinocchio(workcell) -> None:
    robot = workcell.robot
    jac = fk_jacobian_function(robot.chain)
    for q in _random_q(robot, 50, seed=3):
        Jp, Jw = (np.asarray(m) for m in jac(q))
        J = tool_jacobian(robot.chain, q)
        assert np.max(np.abs(Jp - J[:3])) < tol.JACOBIAN_PIN
        assert np.max(np.abs(Jw - J[3:])) < tol.JACOBIAN_PIN


def _rz(t: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]]
    return T


def _rx(t: float) -> np.ndarray:
    T = np.eye(4)
    T[1:3, 1:3] = [[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]]
    return T


def _tr(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def test_paper_home_pose_is_what_the_dh_table_implies(workcell) -> None:
    """Paper Table 1 at the paper's home pose (180, 0, -90, 0, 0, 0) deg, multiplied out by hand,
    with the default tool (the TCP 120 mm along the flange's -x axis, drilling along it)."""
    robot = workcell.robot
    d = math.radians
    rows = [(180 + 0, -600, 300, -90), (0 - 90, 0, -700, 0), (-90 + 0, 0, -185, -90),
            (0, 624, 0, 90), (0, 0, 0, -90), (0, 255, 0, 0)]
    T = np.eye(4)
    for th, dd, a, al in rows:
        T = T @ _rz(d(th)) @ _tr(0, 0, dd) @ _tr(a, 0, 0) @ _rx(d(al))
    c, s = math.cos(d(-90)), math.sin(d(-90))
    ry = np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])
    T = T @ _tr(-120, 0, 0) @ ry
    # In the base frame the TCP sits 605 mm from the axis and 421 mm below the mounting, the drill
    # axis along the base's -x.
    np.testing.assert_allclose(T[:3, 3], [-605.0, 0.0, -421.0], atol=1e-9)
    np.testing.assert_allclose(T[:3, 2], [-1.0, 0.0, 0.0], atol=1e-12)
    q = np.radians([180.0, 0.0, -90.0, 0.0, 0.0, 0.0])
    p, R = fk_function(robot.chain)(q)
    expected = robot.base_in_world @ T
    np.testing.assert_allclose(np.asarray(p).ravel(), expected[:3, 3], atol=1e-9)
    np.testing.assert_allclose(np.asarray(R), expected[:3, :3], atol=1e-12)
    np.testing.assert_allclose(fk_numpy(robot.chain, q), expected, atol=1e-9)


def test_urdf_round_trip(workcell) -> None:
    robot = workcell.robot
    model = model_from_urdf(to_urdf(robot.chain))
    data = model.createData()
    fid = model.getFrameId("tool")
    for q in _random_q(robot, 20, seed=4):
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(data.oMf[fid].translation * 1000.0, fk_numpy(robot.chain, q)[:3, 3],
                                   atol=tol.URDF_POSITION_MM)
    assert model.nq == 6
    np.testing.assert_allclose(model.upperPositionLimit, robot.upper)


def test_fk_function_is_built_once(workcell) -> None:
    assert fk_function(workcell.robot.chain) is fk_function(workcell.robot.chain)
    assert build_model(workcell.robot.chain) is build_model(workcell.robot.chain)


def test_wrist_scan_skips_only_steps_that_cannot_fail(workcell) -> None:
    # The wrist-bend scan passes over J5 steps using a lever bound; the bound holds (no gap moves
    # faster than lever x dJ5 on seeded random wrists), and the answer equals evaluating every step.
    from coordplan.kinematics import clearance as C

    chain = workcell.robot.chain
    pairs = C.wrist_pairs(chain)
    f = C.wrist_gaps_function(chain, pairs)
    lever = C.wrist_lever(chain, pairs)
    rng = np.random.default_rng(11)
    W = rng.uniform(-math.pi, math.pi, (3, 500))
    d = rng.uniform(-0.05, 0.05, 500)
    W2 = W.copy()
    W2[1] += d
    change = np.abs(np.asarray(f.map(500)(W2)) - np.asarray(f.map(500)(W))).ravel()
    assert np.all(change <= lever * np.abs(d) + 1e-9)
    assert change.max() > 0.1 * lever * np.abs(d).max()  # and the bound is not vacuous
    j5s = np.arange(0.0, 2.1, C.WRIST_BEND_STEP_RAD)
    for clearance in (workcell.collision.self_clearance, 40.0, 120.0, 400.0):
        assert C.wrist_scan(f, j5s, clearance, lever) == C.wrist_scan(f, j5s, clearance, math.inf)


def test_numeric_evaluation_is_casadis_own_to_the_bit(workcell) -> None:
    """kinematics.casadi_fk.evaluate (CasADi's FunctionBuffer, numpy in and out) gives the very
    doubles of a DM call: one configuration, a thread map of many (rows of any memory layout), a
    sparse output (the IK's FK-axis column), a map's shared argument given once; and from two
    threads at once."""
    from concurrent.futures import ThreadPoolExecutor

    import casadi as ca

    from coordplan.kinematics.casadi_fk import evaluate, mapped, tcp_velocity_function
    from coordplan.manipulator.ik import fk_axis_flat

    robot = workcell.robot
    Q = _random_q(robot, 257, seed=5)
    fk = fk_function(robot.chain)
    for mine, theirs in zip(evaluate(fk, Q[0]), fk(Q[0])):
        assert np.array_equal(mine, np.asarray(theirs))
    F = mapped(fk, len(Q))
    for layout in (Q, np.asfortranarray(Q), Q[::-1][::-1]):
        for mine, theirs in zip(evaluate(F, layout.T), F(Q.T)):
            assert mine.shape == theirs.shape and np.array_equal(mine, np.asarray(theirs))
    flat = fk_axis_flat(robot)
    assert not flat.sparsity_out(0).is_dense()
    assert np.array_equal(evaluate(flat, Q[3])[0], np.asarray(flat(Q[3])))
    x, c = ca.SX.sym("x", 2), ca.SX.sym("c", 1)
    shared = ca.Function("shared", [x, c], [x * c]).map(7)
    X = np.arange(14.0).reshape(7, 2).T
    assert np.array_equal(evaluate(shared, X, 3.0)[0], np.asarray(shared(X, 3.0)))
    # What CasADi's own call refuses is refused, not read some other way: a missing input (the
    # buffer would read the last call's freed array), a matrix the wrong way round.
    import pytest

    with pytest.raises(ValueError, match="inputs given"):
        evaluate(shared, X)
    with pytest.raises(ValueError, match="shape"):
        evaluate(F, Q)
    with pytest.raises(RuntimeError):
        F(Q)
    V = mapped(tcp_velocity_function(robot.chain), 64)
    rng = np.random.default_rng(6)
    cases = [(Q[k:k + 64], rng.normal(size=(64, 6))) for k in range(0, 192, 64)] * 4
    with ThreadPoolExecutor(2) as pool:
        got = list(pool.map(lambda a: evaluate(V, a[0].T, a[1].T)[0], cases))
    for (q, qd), g in zip(cases, got):
        assert np.array_equal(g, np.asarray(V(q.T, qd.T)))
