"""Timed pieces of robot motion: constant feed along a path, TOPP-RA along a path, Ruckig moves.

A piece knows its duration and samples q, qd, qdd at local times in [0, duration].
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import ruckig
import toppra as ta
import toppra.algorithm as talgo
import toppra.constraint as tcon

from coordplan.errors import SolverError
from coordplan.problem.workcell import Robot
from coordplan.timing.paths import JointPath

logging.getLogger("toppra").setLevel(logging.WARNING)


class Sampler(Protocol):
    """Anything that samples a motion at local times."""

    duration: float

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd), each (len(t), 6), at local times ``t`` [s]."""
        ...  # pragma: no cover


@dataclass
class ConstantFeed:
    """TCP at constant speed ``v`` [mm/s] along a joint path parametrised by arc length."""

    path: JointPath
    v: float

    @property
    def duration(self) -> float:
        return self.path.length / self.v

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.clip(np.asarray(t) * self.v, 0.0, self.path.length)
        sp = self.path.spline
        return sp(s), sp(s, 1) * self.v, sp(s, 2) * self.v**2

    def cruising(self, t: np.ndarray) -> np.ndarray:
        """True where the feed is the constant feed (everywhere)."""
        return np.ones(len(np.atleast_1d(t)), dtype=bool)


@dataclass
class RampedFeed:
    """TCP along a joint path at feed ``v`` [mm/s], starting and/or ending at rest through a ramp
    of constant path acceleration ``a`` [mm/s^2] where the joints cannot take the paper's instant
    start (``ramp_in``) or stop (``ramp_out``); constant feed everywhere else."""

    path: JointPath
    v: float
    a: float
    ramp_in: bool
    ramp_out: bool

    @property
    def ramp_time(self) -> float:
        """Length of one ramp [s]."""
        return self.v / self.a

    @property
    def duration(self) -> float:
        extra = 0.5 * self.ramp_time * (int(self.ramp_in) + int(self.ramp_out))
        return self.path.length / self.v + extra

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        v, a, ta, T = self.v, self.a, self.ramp_time, self.duration
        s = t * v
        sd = np.full_like(t, v)
        sdd = np.zeros_like(t)
        if self.ramp_in:
            s = np.where(t < ta, 0.5 * a * t**2, v * (t - 0.5 * ta))
            sd = np.where(t < ta, a * t, v)
            sdd = np.where(t < ta, a, 0.0)
        if self.ramp_out:
            tr = T - t
            end = np.where(tr < ta, self.path.length - 0.5 * a * tr**2, s)
            s = end
            sd = np.where(tr < ta, a * tr, sd)
            sdd = np.where(tr < ta, -a, sdd)
        s = np.clip(s, 0.0, self.path.length)
        sp = self.path.spline
        d1, d2 = sp(s, 1), sp(s, 2)
        return sp(s), d1 * sd[:, None], d2 * (sd**2)[:, None] + d1 * sdd[:, None]

    def cruising(self, t: np.ndarray) -> np.ndarray:
        """True where the feed is the constant feed (outside the ramps)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        ok = np.ones(len(t), dtype=bool)
        if self.ramp_in:
            ok &= t >= self.ramp_time
        if self.ramp_out:
            ok &= t <= self.duration - self.ramp_time
        return ok


@dataclass
class Hold:
    """Standing still at ``q`` for ``duration`` [s] (a dwell or a wait)."""

    q: np.ndarray
    duration: float

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(np.atleast_1d(t))
        return np.tile(self.q, (n, 1)), np.zeros((n, 6)), np.zeros((n, 6))

    def cruising(self, t: np.ndarray) -> np.ndarray:
        """Never: a hold does not move."""
        return np.zeros(len(np.atleast_1d(t)), dtype=bool)


@dataclass
class Chain:
    """Pieces one after the other (a stroke: down, dwell, up)."""

    parts: list[Any]

    @property
    def duration(self) -> float:
        return float(sum(p.duration for p in self.parts))

    def starts(self) -> list[float]:
        """Each part's start, then the chain's end [s] (local time)."""
        out = [0.0]
        for p in self.parts:
            out.append(out[-1] + p.duration)
        return out

    def _split(self, t: np.ndarray) -> Iterator[tuple[Any, np.ndarray, np.ndarray]]:  # (part, mask, local times)
        starts = self.starts()
        for i, p in enumerate(self.parts):
            start, end = starts[i], starts[i + 1]
            last = i == len(self.parts) - 1
            m = (t >= start) & ((t <= end) if last else (t < end))
            if m.any():
                yield p, m, t[m] - start

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        q, qd, qdd = (np.zeros((len(t), 6)) for _ in range(3))
        for p, m, tl in self._split(t):
            q[m], qd[m], qdd[m] = p.sample(tl)
        return q, qd, qdd

    def cruising(self, t: np.ndarray) -> np.ndarray:
        """True where a part runs at its constant feed."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros(len(t), dtype=bool)
        for p, m, tl in self._split(t):
            out[m] = p.cruising(tl)
        return out


def grid_times(u: np.ndarray, ud: np.ndarray) -> np.ndarray:
    """When TOPP-RA's constant-acceleration parametrisation reaches each grid point u [s], from the
    path speeds ud [1/s] there (its ``ParametrizeConstAccel``)."""
    return np.concatenate([[0.0], np.cumsum(2 * np.diff(u) / (ud[:-1] + ud[1:]))])


class ConstAccelPath:
    """TOPP-RA's ``ParametrizeConstAccel`` evaluated with numpy: q(u(t)) with u'' constant between
    grid points (the same formulas, to 1 ulp: numpy squares an array and a scalar differently;
    TOPP-RA's evaluates one time at a time in Python).

    Attributes:
        path: q(u), u in [0, 1].
        u: Grid points [-].
        ud: Path speed at each [1/s].
        times: When each grid point is reached [s].
    """

    def __init__(self, path: ta.SplineInterpolator, u: np.ndarray, ud: np.ndarray):
        self.path, self.u, self.ud = path, u, ud
        self.times = grid_times(u, ud)
        self._udd = 0.5 * np.diff(ud**2) / np.diff(u)

    def __call__(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        """q (order 0), qd (1) or qdd (2) at times ``t`` [s] (TOPP-RA's call)."""
        return self.states(t)[order]

    def states(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd at times ``t`` [s] (one search for the three)."""
        udd = self._udd
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(udd) - 1)
        dt = t - self.times[k]
        u = self.u[k] + dt * self.ud[k] + 0.5 * dt**2 * udd[k]
        ud = self.ud[k] + dt * udd[k]
        d1 = np.asarray(self.path(u, 1))
        return (np.asarray(self.path(u)), d1 * ud[:, None],
                np.asarray(self.path(u, 2)) * (ud**2)[:, None] + d1 * udd[k][:, None])


@dataclass
class ToppraPath:
    """Time-optimal, rest-to-rest motion along a joint path under velocity and acceleration limits.

    Attributes:
        traj: TOPP-RA's output trajectory (callable: ``traj(t, order)``).
        duration: [s].
        path: The joint path it follows (over u = s / length in [0, 1]).
        gridpoints: TOPP-RA's grid over u [-].
        velocities: The path speed du/dt at each grid point [1/s]; between grid points the path
            acceleration is constant (TOPP-RA's ``ParametrizeConstAccel``). With ``path`` they
            reproduce ``traj`` (timing/motion.py).
    """

    traj: object
    duration: float
    path: JointPath | None = None
    gridpoints: np.ndarray | None = None
    velocities: np.ndarray | None = None
    _evaluator: ConstAccelPath | None = field(default=None, repr=False, compare=False)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.atleast_1d(t), 0.0, self.duration)
        return self.evaluator().states(t)

    def evaluator(self) -> ConstAccelPath:
        """``traj`` as a :class:`ConstAccelPath` (TOPP-RA's own evaluates one time at a time in
        Python: 9 s of mrroc_m3's paper-mode timing went there), built once."""
        if isinstance(self.traj, ConstAccelPath):
            return self.traj
        if self._evaluator is None:
            if self.path is None or self.gridpoints is None or self.velocities is None:
                raise SolverError("TOPP-RA", "a piece without its grid cannot be sampled")
            self._evaluator = ConstAccelPath(self.path.unit_spline(), self.gridpoints, self.velocities)
        return self._evaluator


@dataclass
class RuckigMove:
    """A jerk-limited, rest-to-rest joint-space move computed by Ruckig.

    Attributes:
        traj: Ruckig's trajectory.
        duration: [s].
        inputs: What Ruckig was given (``RuckigInputs``), enough to compute it again.
    """

    traj: ruckig.Trajectory
    duration: float
    inputs: RuckigInputs | None = None

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickled as its inputs, computed again when unpickled (Ruckig's trajectory does not pickle;
        the same inputs give the same move): a piece timed in a forked worker comes back whole."""
        if self.inputs is None:
            raise TypeError("a Ruckig move without its inputs does not pickle")
        return ruckig_solve, (self.inputs,)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        fast = ruckig_states(self.traj, t)
        if fast is not None:
            return fast
        out = [self.traj.at_time(float(ti)) for ti in t]
        return (np.array([o[0] for o in out]), np.array([o[1] for o in out]), np.array([o[2] for o in out]))


def _integrate(dt: np.ndarray, p: Any, v: Any, a: Any, j: Any
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State after dt at constant jerk j from (p, v, a) (Ruckig's ``integrate``)."""
    return (p + dt * (v + dt * (a / 2 + dt * j / 6)), v + dt * (a + dt * j / 2), a + dt * j)


def ruckig_states(traj: ruckig.Trajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Positions, velocities, accelerations (len(t), dofs) of a one-section Ruckig trajectory at
    times t, evaluated from its profiles in numpy (Ruckig's own ``at_time`` per DOF: the brake
    pre-trajectory, the seven constant-jerk phases, then constant velocity). Equal to ``at_time``
    to round-off (tests/test_timing.py); None when the trajectory has several sections or an
    acceleration pre-trajectory, which the caller then samples with ``at_time``."""
    profiles = traj.profiles
    if len(profiles) != 1:
        return None
    if any(prof.accel.duration > 0 for prof in profiles[0]):
        return None
    t0 = np.array(t, dtype=float)
    out = tuple(np.empty((len(t0), len(profiles[0]))) for _ in range(3))
    for d, prof in enumerate(profiles[0]):
        states = _dof_states(prof, t0) if prof.brake.duration > 0 else _dof_states_unbraked(prof, t0)
        for o, x in zip(out, states):
            o[:, d] = x
    return out  # type: ignore[return-value]


def _dof_states(prof: Any, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One DOF's states at times t, through its brake pre-trajectory first (a DOF without one:
    :func:`_dof_states_unbraked`)."""
    td = np.array(t, dtype=float)
    pos, vel, acc = np.empty_like(td), np.empty_like(td), np.empty_like(td)
    b = prof.brake
    done = td < b.duration
    second = done & (td >= b.t[0])
    for idx, sel in ((0, done & ~second), (1, second)):
        dt = td[sel] - (b.t[0] if idx else 0.0)
        pos[sel], vel[sel], acc[sel] = _integrate(dt, b.p[idx], b.v[idx], b.a[idx], b.j[idx])
    td = td - b.duration
    t_sum = np.cumsum(prof.t)
    P, V, A, J = (np.asarray(x, dtype=float) for x in (prof.p, prof.v, prof.a, prof.j))
    after = ~done & (td >= t_sum[-1])
    pos[after], vel[after], acc[after] = _integrate(td[after] - t_sum[-1], P[-1], V[-1], A[-1], 0.0)
    rest = ~done & ~after
    k = np.searchsorted(t_sum, td[rest], side="right")
    start = np.where(k > 0, t_sum[np.maximum(k - 1, 0)], 0.0)
    pos[rest], vel[rest], acc[rest] = _integrate(td[rest] - start, P[k], V[k], A[k], J[k])
    return pos, vel, acc


def _dof_states_unbraked(prof: Any, td: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_dof_states` of a DOF without a brake pre-trajectory: every time's phase state
    integrated at once, then the times past the last phase overwritten (the same arithmetic for
    every time as the masked version, without its gathers and scatters: issue 27, a paper
    transfer's tens of thousands of samples)."""
    t_sum = np.cumsum(prof.t)
    P, V, A, J = (np.asarray(x, dtype=float) for x in (prof.p, prof.v, prof.a, prof.j))
    k = np.minimum(np.searchsorted(t_sum, td, side="right"), len(t_sum) - 1)
    start = np.where(k > 0, t_sum[np.maximum(k - 1, 0)], 0.0)
    pos, vel, acc = _integrate(td - start, P[k], V[k], A[k], J[k])
    after = td >= t_sum[-1]
    if after.any():
        pos[after], vel[after], acc[after] = _integrate(td[after] - t_sum[-1], P[-1], V[-1], A[-1], 0.0)
    return pos, vel, acc


@functools.lru_cache(maxsize=64)
def _constraints(velocity: tuple[float, ...], acceleration: tuple[float, ...], fraction: float
                 ) -> tuple[tcon.JointVelocityConstraint, tcon.JointAccelerationConstraint]:
    """TOPP-RA's joint velocity and acceleration constraints at ``fraction`` of the limits, made once
    per limits: they hold the limits alone (the path comes with each instance's
    ``compute_constraint_params``), and their constructors format the limits into a string, which
    cost 1.6 s of scale_1000's 2000 stroke and transfer instances (issue 27, stop 45)."""
    v = fraction * np.array(velocity)
    a = fraction * np.array(acceleration)
    return (tcon.JointVelocityConstraint(np.stack([-v, v], axis=1)),
            tcon.JointAccelerationConstraint(np.stack([-a, a], axis=1)))


def toppra_instance(robot: Robot, path: JointPath, gridpoints_per_waypoint: int, fraction: float = 1.0
                    ) -> talgo.TOPPRA:
    """A TOPP-RA problem on ``path`` (over u = s / length) with the joint velocity and
    acceleration limits."""
    n = max(len(path.s) * gridpoints_per_waypoint, 10)
    grid = np.linspace(0.0, 1.0, n)
    cons = list(_constraints(tuple(robot.velocity), tuple(robot.acceleration), float(fraction)))
    return talgo.TOPPRA(cons, path.unit_spline(), gridpoints=grid, parametrizer="ParametrizeConstAccel")


def toppra_move(robot: Robot, path: JointPath, gridpoints_per_waypoint: int, fraction: float) -> ToppraPath:
    """Time-optimal rest-to-rest timing of ``path``.

    Raises:
        SolverError: when TOPP-RA finds no parametrisation.
    """
    vmax, amax = np.array(robot.velocity), np.array(robot.acceleration)
    for _ in range(TOPPRA_RETRIES + 1):
        inst = toppra_instance(robot, path, gridpoints_per_waypoint, fraction)
        traj = inst.compute_trajectory(0.0, 0.0)
        if traj is None:
            raise SolverError("TOPP-RA", f"no time parametrisation along a {path.length:.1f} mm path")
        data = inst.problem_data
        out = ToppraPath(traj, float(traj.duration), path, np.array(data.gridpoints, dtype=float),
                         np.array(data.sd_vec, dtype=float))
        # Its spline between grid points can overshoot the limits planned against (seen: 3 % at
        # 0.98 of them on a steep skin): checked densely, and planned again against limits cut
        # by the overshoot until the whole piece is within the robot's own.
        t = np.linspace(0.0, out.duration, max(int(out.duration / TOPPRA_CHECK_STEP_S) + 2, 50))
        _, qd, qdd = out.sample(t)
        ratio = max(float((np.abs(qd) / vmax).max()), float((np.abs(qdd) / amax).max()))
        if ratio <= TOPPRA_ACCEPT_RATIO:
            return out
        fraction *= TOPPRA_RETRY_SHRINK / ratio
    return out


#: TOPP-RA pieces are checked against the joint limits every this [s] (half the default controller
#: period: the plan is sampled at another phase), accepted up to TOPPRA_ACCEPT_RATIO of them (the
#: peak between two check samples may lie a little higher), and planned again at most
#: TOPPRA_RETRIES times against limits shrunk by the overshoot times TOPPRA_RETRY_SHRINK [-]
#: (assumptions; measured: a 4 ms check let a 1.008 x peak through at the plan's own samples).
TOPPRA_CHECK_STEP_S = 0.002
TOPPRA_ACCEPT_RATIO = 0.995
TOPPRA_RETRIES = 3
TOPPRA_RETRY_SHRINK = 0.99


#: Ruckig results that are errors, with what they mean.
RUCKIG_ERRORS = {
    ruckig.Result.Error: "error",
    ruckig.Result.ErrorInvalidInput: "invalid input",
    ruckig.Result.ErrorExecutionTimeCalculation: "execution time calculation failed",
    ruckig.Result.ErrorSynchronizationCalculation: "synchronisation failed",
    ruckig.Result.ErrorPositionalLimits: "positional limits violated",
}
#: Ruckig's result codes that its Python enum does not list (ruckig's result.hpp).
RUCKIG_UNLISTED = {"-101": "the trajectory's duration exceeds Ruckig's numerical limits (result -101)"}


@dataclass
class Stretched:
    """A piece slowed down uniformly to a longer ``duration`` [s]: q(t) = q_inner(t * T_inner / T)."""

    inner: Sampler
    duration: float

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = self.inner.duration / self.duration
        q, qd, qdd = self.inner.sample(np.clip(np.atleast_1d(t), 0.0, self.duration) * k)
        return q, qd * k, qdd * k * k


@dataclass(frozen=True)
class RuckigInputs:
    """A rest-to-rest Ruckig move's input: from ``q_start`` to ``q_end`` [rad] under per-joint
    ``max_velocity`` [rad/s], ``max_acceleration`` [rad/s^2], ``max_jerk`` [rad/s^3]; ``straight``:
    phase-synchronised (the joints on the straight line between the ends), else time-synchronised;
    ``minimum_duration`` [s] or None."""

    q_start: tuple[float, ...]
    q_end: tuple[float, ...]
    max_velocity: tuple[float, ...]
    max_acceleration: tuple[float, ...]
    max_jerk: tuple[float, ...]
    straight: bool = False
    minimum_duration: float | None = None


def ruckig_move(robot: Robot, q0: np.ndarray, q1: np.ndarray, minimum_duration: float | None = None,
                straight: bool = False) -> RuckigMove:
    """Time-optimal (or at least ``minimum_duration`` long) rest-to-rest jerk-limited move;
    ``straight``: phase-synchronised, so the joints move along the straight line from q0 to q1.

    Raises:
        SolverError: with Ruckig's result when it fails.
    """
    return ruckig_solve(RuckigInputs(tuple(map(float, q0)), tuple(map(float, q1)), tuple(map(float, robot.velocity)),
                                     tuple(map(float, robot.acceleration)), tuple(map(float, robot.jerk)), straight,
                                     None if minimum_duration is None else float(minimum_duration)))


def ruckig_solve(inputs: RuckigInputs) -> RuckigMove:
    """The Ruckig move of ``inputs``.

    Raises:
        SolverError: with Ruckig's result when it fails.
    """
    n = len(inputs.q_start)
    otg = ruckig.Ruckig(n)
    inp = ruckig.InputParameter(n)
    if inputs.straight:
        inp.synchronization = ruckig.Synchronization.Phase
    inp.current_position = list(inputs.q_start)
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = list(inputs.q_end)
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = list(inputs.max_velocity)
    inp.max_acceleration = list(inputs.max_acceleration)
    inp.max_jerk = list(inputs.max_jerk)
    if inputs.minimum_duration is not None:
        inp.minimum_duration = inputs.minimum_duration
    traj = ruckig.Trajectory(n)
    try:
        res = otg.calculate(inp, traj)
    except (RuntimeError, getattr(ruckig, "RuckigError", RuntimeError)) as exc:  # invalid input, in some builds
        raise SolverError("Ruckig", " ".join(str(exc).split(" input:")[0].split())) from None  # not its input dump
    except ValueError as exc:  # a result code its Python enum lacks ("-101 is not a valid Result")
        code = str(exc).split(" ", 1)[0]
        raise SolverError("Ruckig", RUCKIG_UNLISTED.get(code, f"result {code}")) from None
    if res in RUCKIG_ERRORS:
        raise SolverError("Ruckig", RUCKIG_ERRORS[res])
    return RuckigMove(traj, float(traj.duration), inputs)


__all__ = ["Chain", "ConstantFeed", "grid_times", "Hold", "RampedFeed", "RuckigInputs", "RuckigMove", "Sampler", "Stretched",
           "ToppraPath", "ruckig_move", "ruckig_solve",
           "toppra_instance", "toppra_move"]
