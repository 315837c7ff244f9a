"""Standard (distal) Denavit-Hartenberg transforms, for numpy and CasADi alike."""

from __future__ import annotations

from typing import Any

import numpy as np

from coordplan.kinematics.chain import Chain


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """A = Rz(theta) Tz(d) Tx(a) Rx(alpha) as a 4x4 numpy array (mm, rad)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_matrix_symbolic(theta: Any, d: float, a: float, alpha: float) -> Any:
    """The same transform with a CasADi symbolic ``theta`` (alpha, d, a are numbers)."""
    import casadi as ca

    ct, st = ca.cos(theta), ca.sin(theta)
    cal, sal = float(np.cos(alpha)), float(np.sin(alpha))
    return ca.vertcat(
        ca.horzcat(ct, -st * cal, st * sal, a * ct),
        ca.horzcat(st, ct * cal, -ct * sal, a * st),
        ca.horzcat(0, sal, cal, d),
        ca.horzcat(0, 0, 0, 1),
    )


def frames_numpy(chain: Chain, q: np.ndarray) -> list[np.ndarray]:
    """Frames 0..7 in the world (base, after each joint, tool) by plain numpy [mm]."""
    T = chain.base_in_world
    out = [T]
    for qk, row in zip(q, chain.dh):
        T = T @ dh_matrix(qk + row.theta_offset, row.d, row.a, row.alpha)
        out.append(T)
    out.append(T @ chain.tool_in_flange)
    return out


def fk_numpy(chain: Chain, q: np.ndarray) -> np.ndarray:
    """Tool pose in the world frame (4x4, mm) by plain numpy: the reference the others are tested on."""
    return frames_numpy(chain, q)[-1]


def reach_radius(chain: Chain) -> float:
    """An upper bound on the distance from frame 1's origin to the TCP over every configuration
    [mm]: each later DH row moves the origin by ``hypot(d, a)``, the tool by its translation
    (the triangle inequality; joint limits only make the true reach shorter)."""
    hops = sum(float(np.hypot(row.d, row.a)) for row in chain.dh[1:])
    return hops + float(np.linalg.norm(chain.tool_in_flange[:3, 3]))


def beyond_reach(chain: Chain, p: np.ndarray) -> float:
    """How far the point ``p`` [mm, world] lies beyond :func:`reach_radius` from every place frame
    1's origin can take (a circle of radius ``|a1|`` at height ``d1`` about the base's z) [mm];
    positive: no configuration puts the TCP at ``p``, whatever the tool's axis."""
    row = chain.dh[0]
    pb = np.linalg.solve(chain.base_in_world, np.append(np.asarray(p, dtype=float), 1.0))[:3]
    to_circle = float(np.hypot(np.hypot(pb[0], pb[1]) - abs(row.a), pb[2] - row.d))
    return to_circle - reach_radius(chain)
