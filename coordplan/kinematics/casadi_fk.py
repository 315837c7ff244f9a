"""The NS16 chain as CasADi SX functions, built once per chain and reused."""

from __future__ import annotations

import functools
import os

import casadi as ca
import numpy as np

from coordplan.kinematics.chain import Chain
from coordplan.kinematics.dh import dh_matrix_symbolic


def frames_symbolic(chain: Chain, q: ca.SX) -> list[ca.SX]:
    """Frames 0..7 (base, after each joint, tool) as 4x4 SX expressions of ``q`` [mm]."""
    T = ca.SX(chain.base_in_world)
    out = [T]
    for k, row in enumerate(chain.dh):
        T = ca.mtimes(T, dh_matrix_symbolic(q[k] + row.theta_offset, row.d, row.a, row.alpha))
        out.append(T)
    out.append(ca.mtimes(T, ca.SX(chain.tool_in_flange)))
    return out


#: Threads a mapped numeric evaluation uses (assumption: the machine's two cores; CasADi's
#: "thread" map evaluates the columns in parallel).
MAP_THREADS = max(1, min(2, os.cpu_count() or 1))


@functools.lru_cache(maxsize=64)
def mapped(f: ca.Function, n: int) -> ca.Function:
    """``f`` mapped over ``n`` columns for numeric evaluation (built once per function and n:
    building a 50 000-column map costs as much as evaluating it)."""
    return f.map(n, "thread", MAP_THREADS) if MAP_THREADS > 1 else f.map(n)


@functools.lru_cache(maxsize=16)
def frames_function(chain: Chain) -> ca.Function:
    """``frames(q) -> (T0, ..., T7)``: every frame in the world [mm] (SX, built once per chain)."""
    q = ca.SX.sym("q", 6)
    Ts = frames_symbolic(chain, q)
    return ca.Function("ns16_frames", [q], Ts, ["q"], [f"T{k}" for k in range(len(Ts))])


@functools.lru_cache(maxsize=16)
def fk_function(chain: Chain) -> ca.Function:
    """``fk(q) -> (p, R)``: tool position [mm] and rotation in the world frame.

    The drill axis is ``R[:, 2]`` (the tool frame's z axis). Built once per chain (cached).
    """
    q = ca.SX.sym("q", 6)
    T = frames_symbolic(chain, q)[-1]
    return ca.Function("ns16_fk", [q], [T[:3, 3], T[:3, :3]], ["q"], ["p", "R"])


@functools.lru_cache(maxsize=16)
def tcp_velocity_function(chain: Chain) -> ca.Function:
    """``v(q, qd) -> Jp(q) qd``: TCP velocity in the world frame [mm/s] (SX, built once)."""
    q = ca.SX.sym("q", 6)
    qd = ca.SX.sym("qd", 6)
    p, _ = fk_function(chain)(q)
    return ca.Function("ns16_tcp_vel", [q, qd], [ca.jtimes(p, q, qd)], ["q", "qd"], ["v"])


@functools.lru_cache(maxsize=16)
def fk_jacobian_function(chain: Chain) -> ca.Function:
    """``jac(q) -> (Jp, Jw)``: position Jacobian [mm/rad] and angular (world-frame) Jacobian."""
    q = ca.SX.sym("q", 6)
    p, R = fk_function(chain)(q)
    Jp = ca.jacobian(p, q)
    # Angular velocity in the world frame: [w]x = dR/dt R^T; column k from dR/dq_k R^T.
    cols = []
    for k in range(6):
        dR = ca.jacobian(ca.vec(R), q[k])
        dR = ca.reshape(dR, 3, 3)
        W = ca.mtimes(dR, R.T)
        cols.append(ca.vertcat(W[2, 1], W[0, 2], W[1, 0]))
    Jw = ca.horzcat(*cols)
    return ca.Function("ns16_jac", [q], [Jp, Jw], ["q"], ["Jp", "Jw"])


def tool_pose(chain: Chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Numeric tool position [mm] and rotation for one configuration [rad]."""
    p, R = fk_function(chain)(np.asarray(q, dtype=float))
    return np.asarray(p).ravel(), np.asarray(R)


def map_fk(chain: Chain, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (K, 3) [mm] and drill axes (K, 3) for configurations Q (K, 6) in one call."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    p, R = mapped(fk_function(chain), Q.shape[0])(Q.T)
    return np.asarray(p).T, np.asarray(R)[:, 2::3].T
