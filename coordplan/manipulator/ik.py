"""Per-waypoint inverse kinematics by damped least squares, for seeding and probing the NLP.

Hand-written because it runs once per waypoint (thousands of times per plan) from a warm start,
where a few Newton steps on the CasADi chain cost tens of microseconds; SciPy's bounded least
squares costs milliseconds per call, which would dominate the planning time.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coordplan.kinematics.casadi_fk import fk_function
from coordplan.problem.workcell import Robot


@functools.lru_cache(maxsize=16)
def fk_axis_jacobian(robot: Robot) -> ca.Function:
    """``f(q) -> (p, z, Jp, Jz)``: TCP position, drill axis and their Jacobians (SX, built once)."""
    q = ca.SX.sym("q", 6)
    p, R = fk_function(robot)(q)
    x, z = R[:, 0], R[:, 2]
    return ca.Function("ns16_fk_axis", [q], [p, z, ca.jacobian(p, q), ca.jacobian(z, q), x, ca.jacobian(x, q)])


@dataclass(frozen=True)
class IKTarget:
    """What one waypoint asks of the robot.

    Attributes:
        position: TCP target [mm].
        axis: Required drill axis (unit), or None for a free orientation.
        cone: Allowed angle between the drill axis and ``axis`` [rad] (0: exact).
        x_axis: Required tool x axis (with ``axis``: a full orientation), or None.
    """

    position: np.ndarray
    axis: np.ndarray | None = None
    cone: float = 0.0
    x_axis: np.ndarray | None = None


@dataclass(frozen=True)
class IKResult:
    """Outcome of one IK solve: joints [rad], position error [mm], axis error [rad]."""

    q: np.ndarray
    position_error: float
    axis_error: float
    converged: bool


#: Weight of the axis residual (unit vector) against the position residual [mm per unit].
AXIS_WEIGHT_MM = 500.0
#: Convergence thresholds of the damped Newton iteration.
IK_POSITION_TOL_MM = 1e-7
IK_AXIS_TOL_RAD = 1e-9


class WaypointIK:
    """Damped-least-squares IK for one robot, with joint limits and the wrap of +-360 deg joints."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.f = fk_axis_jacobian(robot)
        self.lower = np.array(robot.lower_effective)
        self.upper = np.array(robot.upper)
        self.wrap = robot.wrapping_joints

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p, z, Jp, Jz) at ``q``."""
        p, z, Jp, Jz, _, _ = self.f(q)
        return np.asarray(p).ravel(), np.asarray(z).ravel(), np.asarray(Jp), np.asarray(Jz)

    def errors(self, q: np.ndarray, target: IKTarget) -> tuple[float, float]:
        """Position error [mm] and axis error beyond the cone [rad] at ``q``."""
        _, _, pe, ae = self._residual(q, target, None, 0.0)
        return pe, ae

    def _residual(self, q: np.ndarray, target: IKTarget, ref: np.ndarray | None, reg: float
                  ) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Stacked residual and Jacobian, with the position error [mm] and axis error [rad]."""
        p, z, Jp, Jz, x, Jx = (np.asarray(m) for m in self.f(q))
        p, z, x = p.ravel(), z.ravel(), x.ravel()
        dp = p - target.position
        rs = [dp]
        Js = [Jp]
        ae = 0.0
        if target.x_axis is not None:
            rs.append(AXIS_WEIGHT_MM * (x - target.x_axis))
            Js.append(AXIS_WEIGHT_MM * Jx)
        if target.axis is not None:
            a = target.axis
            ang = math.acos(max(-1.0, min(1.0, float(z @ a))))
            ae = max(0.0, ang - target.cone)
            if target.cone == 0.0 or ang > target.cone:
                # Pull z towards the cone's boundary direction (exact when cone = 0).
                goal = a if target.cone == 0.0 else _towards(z, a, target.cone)
                rs.append(AXIS_WEIGHT_MM * (z - goal))
                Js.append(AXIS_WEIGHT_MM * Jz)
        if ref is not None and reg > 0.0:
            rs.append(reg * (q - ref))
            Js.append(reg * np.eye(6))
        return np.concatenate(rs), np.vstack(Js), float(np.sqrt(dp @ dp)), ae

    def solve(self, target: IKTarget, q0: np.ndarray, ref: np.ndarray | None = None, reg: float = 0.0,
              iterations: int = 60) -> IKResult:
        """Damped Newton from ``q0``; ``ref``/``reg`` add a pull towards a reference configuration."""
        q = np.clip(np.asarray(q0, dtype=float).copy(), self.lower, self.upper)
        mu = 1e-3
        r, J, pe, ae = self._residual(q, target, ref, reg)
        cost = float(r @ r)
        eye = np.eye(6)
        for _ in range(iterations):
            if pe < IK_POSITION_TOL_MM and ae < IK_AXIS_TOL_RAD and reg == 0.0:
                break
            H = J.T @ J
            dq = -np.linalg.solve(H + mu * (np.diag(np.diag(H)) + 1e-9 * eye), J.T @ r)
            qn = np.clip(q + dq, self.lower, self.upper)
            rn, Jn, pen, aen = self._residual(qn, target, ref, reg)
            cn = float(rn @ rn)
            if cn < cost:
                q, r, J, cost, pe, ae = qn, rn, Jn, cn, pen, aen
                mu = max(mu / 5.0, 1e-12)
                if float(np.max(np.abs(dq))) < 1e-13:
                    break
            else:
                mu *= 8.0
                if mu > 1e8:
                    break
        return IKResult(q, pe, ae, pe < 1e-4 and ae < 1e-6)

    def unwrap_near(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Shift the wrapping joints of ``q`` by multiples of 2 pi towards ``ref``, within limits."""
        q = q.copy()
        for k in self.wrap:
            best = q[k]
            for m in (-2, -1, 1, 2):
                c = q[k] + 2.0 * math.pi * m
                if self.lower[k] <= c <= self.upper[k] and abs(c - ref[k]) < abs(best - ref[k]):
                    best = c
            q[k] = best
        return q

    def multistart(self, target: IKTarget, starts: int, seed: int, stop_after: int | None = None) -> list[IKResult]:
        """Converged solutions from ``starts`` seeded random starts within the joint limits
        (stopping once ``stop_after`` have converged)."""
        rng = np.random.default_rng(seed)
        out: list[IKResult] = []
        for _ in range(starts):
            res = self.solve(target, rng.uniform(self.lower, self.upper), iterations=100)
            if res.converged:
                out.append(res)
                if stop_after is not None and len(out) >= stop_after:
                    break
        return out


def _towards(z: np.ndarray, a: np.ndarray, cone: float) -> np.ndarray:
    """The unit vector at angle ``cone`` from ``a`` in the plane of ``a`` and ``z``."""
    perp = z - (z @ a) * a
    n = np.linalg.norm(perp)
    if n < 1e-12:
        return a
    return math.cos(cone) * a + math.sin(cone) * perp / n
