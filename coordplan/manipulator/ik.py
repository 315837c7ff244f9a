"""Per-waypoint inverse kinematics by damped least squares, for seeding and probing the NLP.

Hand-written because it runs once per waypoint (thousands of times per plan) from a warm start,
where a few Newton steps on the CasADi chain cost tens of microseconds; SciPy's bounded least
squares costs milliseconds per call, which would dominate the planning time.

With a :class:`Floor`, every check disc of the arm's bodies must stay above the sheet's surface by
the floor's offset: a one-sided residual (zero when clear) pulls the arm up, and a solution counts
as converged only when it is clear.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coordplan.kinematics.casadi_fk import evaluate, fk_function
from coordplan.kinematics.chain import TOOL_FRAME_INDEX
from coordplan.kinematics.clearance import CheckPoint, lowest_points_function
from coordplan.kinematics.dh import beyond_reach
from coordplan.problem.surface import PolySurface
from coordplan.problem.workcell import Robot


@functools.lru_cache(maxsize=16)
def fk_axis_jacobian(robot: Robot) -> ca.Function:
    """``f(q) -> (p, z, Jp, Jz, x, Jx, low, Jlow)``: TCP position, drill axis, tool x axis, the
    lowest points of the bodies' check discs (3 x P) and their Jacobians (SX, built once)."""
    q = ca.SX.sym("q", 6)
    p, R = fk_function(robot.chain)(q)
    x, z = R[:, 0], R[:, 2]
    low_f, _ = lowest_points_function(robot.chain)
    low = low_f(q)
    return ca.Function("ns16_fk_axis", [q], [p, z, ca.jacobian(p, q), ca.jacobian(z, q), x, ca.jacobian(x, q),
                                             low, ca.jacobian(ca.vec(low), q)])


@functools.lru_cache(maxsize=16)
def fk_axis_flat(robot: Robot) -> ca.Function:
    """:func:`fk_axis_jacobian`'s outputs as one column (each output's ``vec``, in order)."""
    q = ca.SX.sym("q", 6)
    outs = fk_axis_jacobian(robot)(q)
    return ca.Function("ns16_fk_axis_flat", [q], [ca.vertcat(*[ca.vec(o) for o in outs])])


@dataclass(frozen=True)
class Floor:
    """What the bodies must stay above: the sheet's surface raised by ``offset``.

    Attributes:
        surface: The sheet's top surface.
        offset: Required height of every check disc's lowest point above the surface [mm]
            (the clearance plus the planner's margin).
        wrist_bend: Largest |J5| the planner uses [rad] (``wrist_bend_limit``: beyond it the
            tool swings into the forearm); infinite: the joint limits alone.
    """

    surface: PolySurface
    offset: float
    wrist_bend: float = math.inf

    def bounds(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint bounds [rad] narrowed to the wrist bend (J5 within +-wrist_bend)."""
        lo, hi = np.array(lower, dtype=float), np.array(upper, dtype=float)
        lo[4], hi[4] = max(lo[4], -self.wrist_bend), min(hi[4], self.wrist_bend)
        return lo, hi

    def joint_bounds(self, robot: Robot, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """The planner's joint bounds [rad]: ``robot``'s effective range less ``margin`` [rad] at each
        end, narrowed to the wrist bend (:meth:`bounds`)."""
        return self.bounds(np.array(robot.lower_effective) + margin, np.array(robot.upper) - margin)

    def deficits(self, low: np.ndarray, raise_by: np.ndarray | float = 0.0) -> np.ndarray:
        """How far each lowest point (3 x P) is below the floor, raised by ``raise_by`` [mm]
        (negative: clear)."""
        return self.surface.height(low[0], low[1]) + self.offset + raise_by - low[2]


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
    """Outcome of one IK solve: joints [rad], position error [mm], axis error [rad], whether it
    converged, and the largest clearance deficit [mm] (negative: clear; -inf: no floor)."""

    q: np.ndarray
    position_error: float
    axis_error: float
    converged: bool
    clearance_deficit: float = -math.inf


#: Weight of the axis residual (unit vector) against the position residual [mm per unit].
AXIS_WEIGHT_MM = 500.0
#: Weight of a clearance deficit against the position residual [-] (assumption: the arm is moved
#: up strongly, the TCP target still wins at convergence).
CLEARANCE_WEIGHT = 1.0
#: Clearance deficits above this take part in the residual [mm] (slightly negative: the residual
#: switches on just before the floor, so the solution settles on it, not below).
IK_CLEARANCE_TOL_MM = 1e-6
#: Pull of a repaired configuration towards where it started [mm/rad] (small: the clearance wins).
REPAIR_REG = 1.0
#: Largest clearance deficit of a converged solution [mm] (the NLP closes the rest).
IK_CONVERGED_CLEARANCE_MM = 1e-3
#: Convergence thresholds of the damped Newton iteration.
IK_POSITION_TOL_MM = 1e-7
IK_AXIS_TOL_RAD = 1e-9


class WaypointIK:
    """Damped-least-squares IK for one robot, with joint limits, the wrap of +-360 deg joints and,
    with a floor, the clearance of its bodies."""

    def __init__(self, robot: Robot, floor: Floor | None = None, limit_margin: float = 0.0) -> None:
        self.robot = robot
        self.f = fk_axis_jacobian(robot)
        # One flat output for the whole evaluation: converting eight CasADi matrices to numpy cost
        # more than evaluating them (measured); slices of one vector cost nothing.
        self._flat = fk_axis_flat(robot)
        self._shapes = [self.f.size_out(k) for k in range(self.f.n_out())]
        self.points: tuple[CheckPoint, ...] = lowest_points_function(robot.chain)[1]
        self.floor = floor
        #: 1 for the arm's check discs, 0 for the tool's (which the TCP target places).
        self.arm_points = np.array([0.0 if cp.frame == TOOL_FRAME_INDEX else 1.0 for cp in self.points])
        self.limit_margin = limit_margin
        self.lower = np.array(robot.lower_effective) + limit_margin
        self.upper = np.array(robot.upper) - limit_margin
        if floor is not None:
            self.lower, self.upper = floor.bounds(self.lower, self.upper)
        self.wrap = robot.wrapping_joints

    def _all(self, q: np.ndarray) -> list[np.ndarray]:
        """Every output of the FK-axis function at ``q``, as numpy arrays of their shapes."""
        flat = evaluate(self._flat, q)[0].ravel()
        out, k = [], 0
        for r, c in self._shapes:
            out.append(flat[k:k + r * c].reshape(c, r).T)  # CasADi stores column-major
            k += r * c
        return out

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p, z, Jp, Jz) at ``q``."""
        p, z, Jp, Jz = self._all(q)[:4]
        return p.ravel(), z.ravel(), Jp, Jz

    def deficits(self, q: np.ndarray, floor: Floor | None = None) -> np.ndarray:
        """How far each check disc is below the floor at ``q`` [mm] (negative: clear)."""
        fl = floor or self.floor
        if fl is None:
            return np.full(len(self.points), -np.inf)
        return fl.deficits(self._all(q)[6])

    def errors(self, q: np.ndarray, target: IKTarget) -> tuple[float, float]:
        """Position error [mm] and axis error beyond the cone [rad] at ``q``."""
        _, _, pe, ae, _ = self._residual(q, target, None, 0.0)
        return pe, ae

    def _residual(self, q: np.ndarray, target: IKTarget | None, ref: np.ndarray | None, reg: float,
                  comfort: float = 0.0) -> tuple[np.ndarray, np.ndarray, float, float, float]:
        """Stacked residual and Jacobian, with the position error [mm], the axis error [rad] and
        the largest clearance deficit [mm]; ``target`` None: the clearance alone."""
        p, z, Jp, Jz, x, Jx, low, Jlow = self._all(q)
        p, z, x = p.ravel(), z.ravel(), x.ravel()
        rs: list[np.ndarray] = []
        Js: list[np.ndarray] = []
        ae = 0.0
        dp = np.zeros(3)
        if target is None:
            pass
        else:
            dp = p - target.position
            rs.append(dp)
            Js.append(Jp)
        if target is not None and target.x_axis is not None:
            rs.append(AXIS_WEIGHT_MM * (x - target.x_axis))
            Js.append(AXIS_WEIGHT_MM * Jx)
        if target is not None and target.axis is not None:
            a = target.axis
            ang = math.acos(max(-1.0, min(1.0, float(z @ a))))
            ae = max(0.0, ang - target.cone)
            if target.cone == 0.0 or ang > target.cone:
                # Pull z towards the cone's boundary direction (exact when cone = 0).
                goal = a if target.cone == 0.0 else _towards(z, a, target.cone)
                rs.append(AXIS_WEIGHT_MM * (z - goal))
                Js.append(AXIS_WEIGHT_MM * Jz)
        de = 0.0
        if self.floor is not None:
            d = self.floor.deficits(low, comfort * self.arm_points)
            de = float(d.max())
            on = d > -IK_CLEARANCE_TOL_MM
            if on.any():
                # d = h(x, y) + offset - z_low: its gradient from the rows of Jlow (vec of 3 x P).
                Jx_, Jy_, Jz_ = (Jlow[r::3] for r in range(3))
                gx, gy = self.floor.surface.gradient(low[0], low[1])
                Jd = gx[:, None] * Jx_ + gy[:, None] * Jy_ - Jz_
                rs.append(CLEARANCE_WEIGHT * np.maximum(d[on], 0.0))
                Js.append(CLEARANCE_WEIGHT * Jd[on])
        if ref is not None and reg > 0.0:
            rs.append(reg * (q - ref))
            Js.append(reg * np.eye(6))
        if not rs:
            return np.zeros(1), np.zeros((1, 6)), 0.0, ae, de
        return np.concatenate(rs), np.vstack(Js), float(np.sqrt(dp @ dp)), ae, de

    def solve(self, target: IKTarget, q0: np.ndarray, ref: np.ndarray | None = None, reg: float = 0.0,
              iterations: int = 60, comfort: float = 0.0) -> IKResult:
        """Damped Newton from ``q0``; ``ref``/``reg`` add a pull towards a reference configuration;
        ``comfort`` [mm] raises the floor for the arm's bodies (not the tool's) by that much."""
        q = np.clip(np.asarray(q0, dtype=float).copy(), self.lower, self.upper)
        mu = 1e-3
        r, J, pe, ae, de = self._residual(q, target, ref, reg, comfort)
        cost = float(r @ r)
        eye = np.eye(6)
        for _ in range(iterations):
            if pe < IK_POSITION_TOL_MM and ae < IK_AXIS_TOL_RAD and de <= IK_CLEARANCE_TOL_MM and (
                    reg == 0.0 or target is None):
                break
            H = J.T @ J
            dq = -np.linalg.solve(H + mu * (np.diag(np.diag(H)) + 1e-9 * eye), J.T @ r)
            qn = np.clip(q + dq, self.lower, self.upper)
            rn, Jn, pen, aen, den = self._residual(qn, target, ref, reg, comfort)
            cn = float(rn @ rn)
            if cn < cost:
                q, r, J, cost, pe, ae, de = qn, rn, Jn, cn, pen, aen, den
                mu = max(mu / 5.0, 1e-12)
                if float(np.max(np.abs(dq))) < 1e-13:
                    break
            else:
                mu *= 8.0
                if mu > 1e8:
                    break
        return IKResult(q, pe, ae, pe < 1e-4 and ae < 1e-6 and de <= IK_CONVERGED_CLEARANCE_MM, de)

    def repair(self, q0: np.ndarray, comfort: float = 0.0, reg: float = REPAIR_REG) -> IKResult:
        """The configuration nearest ``q0`` (weighted by ``reg``) with every check disc clear of
        the floor raised by ``comfort`` [mm]; no TCP target (for the home moves' waypoints)."""
        return self.solve(None, q0, ref=np.asarray(q0, dtype=float), reg=reg, comfort=comfort)  # type: ignore[arg-type]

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
        (stopping once ``stop_after`` have converged); none, without a solve, for a point beyond
        the arm's reach (:func:`~coordplan.kinematics.dh.beyond_reach`)."""
        rng = np.random.default_rng(seed)
        out: list[IKResult] = []
        if beyond_reach(self.robot.chain, target.position) > 0.0:
            return out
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


def worst_body(ik: WaypointIK, q: np.ndarray, floor: Floor) -> str:
    """Which body is lowest against the floor at ``q``, and how far it is from the sheet."""
    d = ik.deficits(q, floor)
    k = int(np.argmax(d))
    above = floor.offset - float(d[k])
    body = ik.points[k].body.replace("_", " ")
    where = f"{-above:.0f} mm below the sheet" if above < 0 else f"only {above:.0f} mm above the sheet"
    return f"the {body} would be {where} (clearance {floor.offset:g} mm)"
