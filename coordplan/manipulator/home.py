"""Joint-space moves between the home pose and the drill path (first and last approach points).

The move is the straight line in joint space, sampled so that no joint changes by more than eta
between samples (paper Eq. 4 holds by construction). Its TCP must stay above the approach plane
of the hole it goes to or comes from; :func:`home_move` reports the lowest TCP height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coordplan.manipulator.checks import tcp_and_axis
from coordplan.problem.workcell import Robot


@dataclass(frozen=True)
class HomeMove:
    """A sampled joint-space move.

    Attributes:
        q: (K, 6) joint samples from start to end [rad], both included.
        length: Straight-line TCP distance between its ends [mm] (the paper's Eq. 12 distance).
        lowest_z: Lowest TCP z over the samples other than the drill-path end [mm].
    """

    q: np.ndarray
    length: float
    lowest_z: float


def home_move(robot: Robot, q_from: np.ndarray, q_to: np.ndarray, eta: float, path_end: str) -> HomeMove:
    """Sample the joint-space line q_from -> q_to; ``path_end`` is ``"start"`` or ``"end"``: which
    end lies on the drill path (excluded from the lowest height)."""
    dq = np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float)
    n = max(1, math.ceil(float(np.max(np.abs(dq))) / eta))
    Q = np.array([q_from + dq * (i / n) for i in range(n + 1)])
    p, _ = tcp_and_axis(robot, Q)
    inner = p[:-1] if path_end == "end" else p[1:]
    return HomeMove(Q, float(np.linalg.norm(p[-1] - p[0])), float(inner[:, 2].min()))
