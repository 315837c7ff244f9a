"""The NS16 chain as CasADi SX functions, built once per chain and reused."""

from __future__ import annotations

import functools
import os
import threading
from typing import Any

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


class Numeric:
    """``f`` evaluated straight into numpy arrays through CasADi's ``FunctionBuffer``: numpy in,
    numpy out, no DM on either side. The results are the same doubles as ``f(...)`` gives; the
    call costs less (measured on this machine: the IK's 294-row FK-axis function 82 -> 16 us per
    call; a 50 000-column map of 60 rows 0.66 -> 0.08 s, the DM conversions of its arguments and
    results being the rest). One buffer per thread (a buffer holds its own work memory).

    Every input must be dense; outputs may be sparse (their nonzeros are scattered into dense
    arrays, structural zeros 0).
    """

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self.shapes_in = [(int(f.size1_in(i)), int(f.size2_in(i))) for i in range(f.n_in())]
        if not all(f.sparsity_in(i).is_dense() for i in range(f.n_in())):
            raise ValueError(f"{f.name()}: a sparse input")
        self.shapes_out = [(int(f.size1_out(i)), int(f.size2_out(i))) for i in range(f.n_out())]
        # Each output's nonzeros in column-major order, as indices into its dense column-major vector.
        self.where = []
        for i in range(f.n_out()):
            sp = f.sparsity_out(i)
            r, c = self.shapes_out[i]
            self.where.append(None if sp.is_dense() else np.asarray(sp.row(), dtype=np.int64)
                              + r * np.asarray(sp.get_col(), dtype=np.int64))
        self.nnz_out = [int(f.nnz_out(i)) for i in range(f.n_out())]
        self._local = threading.local()

    def _flat(self, i: int, a: Any) -> np.ndarray:
        """Input ``i`` as CasADi's column-major vector: an (r, c) array; a vector where the input is
        a row or a column (either way round); or, where it has several columns, one column
        repeated (a map's shared argument, as a map's own call repeats it)."""
        r, c = self.shapes_in[i]
        x = np.asarray(a, dtype=float)
        if x.shape == (r, c) and r > 1 and c > 1:
            return np.ascontiguousarray(x.T).ravel()
        if (r == 1 or c == 1) and x.size == r * c and (x.ndim <= 1 or 1 in x.shape):
            return x.ravel().copy()
        if c > 1 and x.size == r and (x.ndim <= 1 or x.shape[-1] == 1 or x.shape[0] == 1):
            return np.tile(x.ravel(), c)
        raise ValueError(f"{self.f.name()}: input {i} has shape {x.shape}, expected {r} x {c}")

    def __call__(self, *args: Any) -> list[np.ndarray]:
        """The outputs, as (rows, cols) arrays, for the inputs (see :meth:`_flat`).

        Raises:
            ValueError: a wrong number of inputs, or one of the wrong shape.
        """
        if len(args) != len(self.shapes_in):
            raise ValueError(f"{self.f.name()}: {len(args)} inputs given, it takes {len(self.shapes_in)}")
        local = self._local
        if not hasattr(local, "buf"):
            local.buf, local.ev = self.f.buffer()
        buf = local.buf
        flats = [self._flat(i, a) for i, a in enumerate(args)]
        outs = [np.empty(n) for n in self.nnz_out]
        # The buffer keeps the pointers until they are set again: the arrays stay alive with it.
        local.alive = (flats, outs)
        for i, flat in enumerate(flats):
            buf.set_arg(i, memoryview(flat))  # type: ignore[arg-type]
        for i, o in enumerate(outs):
            buf.set_res(i, memoryview(o))  # type: ignore[arg-type]
        local.ev()
        res = []
        for (r, c), o, w in zip(self.shapes_out, outs, self.where):
            if w is not None:
                d = np.zeros(r * c)
                d[w] = o
                o = d
            res.append(o.reshape(c, r).T)
        return res


@functools.lru_cache(maxsize=128)
def numeric(f: ca.Function) -> Numeric:
    """:class:`Numeric` of ``f``, built once per function."""
    return Numeric(f)


def evaluate(f: ca.Function, *args: Any) -> list[np.ndarray]:
    """``f``'s outputs at numpy ``args`` as numpy arrays (:class:`Numeric`)."""
    return numeric(f)(*args)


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
    p, R = evaluate(mapped(fk_function(chain), Q.shape[0]), Q.T)
    return p.T, R[:, 2::3].T
