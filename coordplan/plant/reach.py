"""The reachability map of a workcell: which points of a dense grid over its sheet have a
collision-free drill pose (no planning).

A grid point is tested as ``coordplan check`` screens a hole (coordplan.pipeline.screen): its approach
point (the process clearance above the surface, along the normal) and its bottom point (the drill
depth below) must each have a pose with the drill along the surface's normal and every arm body
above the planner's floor (the collision clearance plus the path margin), found by the same
solvers (the damped-least-squares IK, then the IPOPT pose solver, coordplan.manipulator).

What makes a dense grid cheap is where the solves start. The grid is flood-filled: a point next to
a reachable one is first solved from that neighbour's pose (DLS, then one pose solve), which settles
almost every point in a millisecond or two; seeded random starts (the screen's pose-solver
multistart) are spent only on the points of a coarse sub-grid that no flood reached, to find
islands of reach. A point the flood reaches but cannot solve from a reachable neighbour, and that
no random start reaches, counts as unreachable: the map is an estimate of reach at the grid's
resolution (docs/batch.md), not a proof for each point; ``coordplan check`` screens a job's holes
themselves. The grid may be split into strips solved in parallel (ReachSettings.strips).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coordplan.manipulator.ik import IKTarget, WaypointIK
from coordplan.manipulator.path import path_floor
from coordplan.manipulator.pose import PoseSolver
from coordplan.manipulator.settings import PathSettings
from coordplan.pipeline.screen import SCREEN_STARTS
from coordplan.problem.job import Hole, Job, Problem
from coordplan.problem.workcell import Workcell


@dataclass(frozen=True)
class ReachSettings:
    """How dense the map is and how hard it looks.

    Attributes:
        spacing_mm: Grid spacing on the sheet [mm] (issue 30: 25 mm); points at the cells' centres.
        island_stride: Every this many grid points (along x and along y) an unreached point gets
            random starts [-] (assumption: 4, i.e. 100 mm at 25 mm spacing: an island of reach
            narrower than that may be missed).
        island_starts: Random starts of the pose solver at such a point [-] (assumption: 10; the
            pose solver finds a clear pose from about one start in four, so a reachable coarse
            point is missed with probability 0.75^10 = 6 %, an island of k coarse points with
            0.06^k; the screen spends SCREEN_STARTS = 40 on each hole, as :func:`holes_reachable`
            does: 3.7 s for each unreachable point, measured, which a dense map cannot afford).
        strips: Strips of the grid (along x) solved in parallel [-]: 1 (measured, benchmarks/batch.py:
            the default sheet took 35.6 s in one process and 72.8 s in two spawned ones on the
            loaded 2-core machine, 14.0 s against 23.2 s of processor time: each process imports
            and builds the solvers, and each strip searches its own islands). In a study the maps
            of several placements run side by side on the cluster's workers.
        seed: Seed of the random starts.
        margin_mm: Points closer than this to the sheet's edge are left out of the map [mm]; None:
            the hole radius (a hole may be drilled there). The base-pose study (issue 28,
            benchmarks/base_pose.py) maps the sheet less the process's edge margin.
    """

    spacing_mm: float = 25.0
    island_stride: int = 4
    island_starts: int = 10
    strips: int = 1
    seed: int = 0
    margin_mm: float | None = None


@dataclass(frozen=True)
class ReachMap:
    """The map of one workcell.

    Attributes:
        xs: Grid x of the columns [mm].
        ys: Grid y of the rows [mm].
        inside: Which grid points lie on the sheet (a hole may be drilled there) [ny, nx].
        reachable: Which have a collision-free drill pose [ny, nx].
        time_s: Wall time of the map [s].
        random_points: Points that took random starts [-].
        solves: Pose and IK solves spent [-].
        cpu_s: Processor time of the strips' solves, summed [s] (the wall time on an idle machine
            is about this divided by the strips, plus the workers' start).
    """

    xs: np.ndarray
    ys: np.ndarray
    inside: np.ndarray
    reachable: np.ndarray
    time_s: float
    random_points: int = 0
    solves: int = 0
    cpu_s: float = 0.0

    @property
    def points(self) -> int:
        """Grid points on the sheet."""
        return int(self.inside.sum())

    @property
    def share(self) -> float:
        """Share of the sheet's grid points that are reachable [-]."""
        return float(self.reachable.sum()) / max(1, self.points)


class PointTester:
    """The screen's per-point test (module docstring), for one workcell and sheet."""

    def __init__(self, workcell: Workcell, path_settings: PathSettings = PathSettings()) -> None:
        sheet = workcell.sheet
        probe = _probe_problem(workcell)
        floor = path_floor(probe, path_settings)
        self.sheet = sheet
        self.process = workcell.process
        self.ik = WaypointIK(workcell.robot, floor)
        self.poses = PoseSolver(workcell.robot, floor)
        self.solves = 0

    def targets(self, x: float, y: float, z: float | None = None,
                normal: np.ndarray | None = None) -> tuple[IKTarget, IKTarget]:
        """The approach and bottom targets at a surface point (its normal: the sheet's there)."""
        n = self.sheet.normal_at(x, y) if normal is None else normal
        s = np.array([x, y, self.sheet.top_height(x, y) if z is None else z])
        return (IKTarget(s + self.process.clearance * n, -n, 0.0),
                IKTarget(s - self.process.drill_depth * n, -n, 0.0))

    def _dls(self, t: IKTarget, q0: np.ndarray) -> np.ndarray | None:
        self.solves += 1
        r = self.ik.solve(t, q0)
        return r.q if r.converged else None

    def _pose(self, t: IKTarget, q0: np.ndarray) -> np.ndarray | None:
        self.solves += 1
        r = self.poses.solve(t, q0)
        return r.q if r.clear else None

    def _bottom(self, bottom: IKTarget, q_app: np.ndarray) -> np.ndarray | None:
        q = self._dls(bottom, q_app)
        return q if q is not None else self._pose(bottom, q_app)

    def from_neighbours(self, targets: tuple[IKTarget, IKTarget], warm: list[np.ndarray]) -> np.ndarray | None:
        """The approach pose when both points are solved from a neighbour's pose (DLS from each,
        then one pose solve from the first), else None."""
        app, bottom = targets
        for q0 in warm:
            q = self._dls(app, q0)
            if q is not None and self._bottom(bottom, q) is not None:
                return q
        if warm:
            q = self._pose(app, warm[0])
            if q is not None and self._bottom(bottom, q) is not None:
                return q
        return None

    def from_random(self, targets: tuple[IKTarget, IKTarget], starts: int, seed: int) -> np.ndarray | None:
        """The approach pose from seeded random starts of the pose solver (the screen's search)."""
        app, bottom = targets
        found = self.poses.multistart(app, starts, seed, stop_after=1)
        self.solves += starts if not found else 1
        if found and self._bottom(bottom, found[0].q) is not None:
            return found[0].q
        return None


def _probe_problem(workcell: Workcell) -> Problem:
    """A one-hole problem on the workcell's sheet (what path_floor takes)."""
    sheet = workcell.sheet
    c = sheet.polygon.representative_point()
    return Problem(workcell=workcell, job=Job("reach-map", (Hole("C", float(c.x), float(c.y)),)))


def grid(workcell: Workcell, spacing: float,
         margin: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell-centred grid over the sheet's bounding box, and which points lie on the sheet where a
    hole may be (inside, at least ``margin`` from the edge; None: the hole radius):
    (xs, ys, inside[ny, nx])."""
    sheet = workcell.sheet
    x0, y0, x1, y1 = sheet.polygon.bounds
    xs = np.arange(x0 + spacing / 2.0, x1, spacing)
    ys = np.arange(y0 + spacing / 2.0, y1, spacing)
    need = workcell.process.hole_diameter / 2.0 if margin is None else margin
    inside = np.array([[sheet.contains(x, y) and sheet.edge_distance(x, y) >= need for x in xs] for y in ys])
    return xs, ys, inside.reshape(len(ys), len(xs))


def fill_strip(workcell_path: str, i0: int, i1: int,
               settings: ReachSettings) -> tuple[np.ndarray, np.ndarray, int, int, float]:
    """Flood-fill the columns ``i0:i1`` of the grid of a workcell file (a worker's share).

    Returns:
        (reachable[ny, i1 - i0], approach poses [ny, i1 - i0, 6] (nan where unreachable), random
        points, solves, processor time [s]).
    """
    from coordplan.problem import load_workcell

    cpu0 = time.process_time()
    wc = load_workcell(workcell_path)
    xs, ys, inside = grid(wc, settings.spacing_mm, settings.margin_mm)
    xs, inside = xs[i0:i1], inside[:, i0:i1]
    tester = PointTester(wc)
    ny, nx = inside.shape
    q = np.full((ny, nx, 6), np.nan)
    state = np.zeros((ny, nx), dtype=np.int8)  # 0 untested, 1 reachable, 2 tested unreachable
    queued = np.zeros((ny, nx), dtype=bool)
    random_points = 0

    def neighbours(j: int, i: int) -> list[tuple[int, int]]:
        return [(a, b) for a, b in ((j - 1, i), (j + 1, i), (j, i - 1), (j, i + 1))
                if 0 <= a < ny and 0 <= b < nx and inside[a, b]]

    def flood(j0: int, i0_: int) -> None:
        todo = deque(n for n in neighbours(j0, i0_) if state[n] == 0 and not queued[n])
        for n in todo:
            queued[n] = True
        while todo:
            j, i = todo.popleft()
            warm = [q[n] for n in neighbours(j, i) if state[n] == 1]
            got = tester.from_neighbours(tester.targets(float(xs[i]), float(ys[j])), warm)
            if got is None:
                state[j, i] = 2
                continue
            state[j, i], q[j, i] = 1, got
            for n in neighbours(j, i):
                if state[n] == 0 and not queued[n]:
                    queued[n] = True
                    todo.append(n)

    # Coarse points, nearest the strip's middle first, get random starts if no flood reached them.
    cj, ci = (ny - 1) / 2.0, (nx - 1) / 2.0
    coarse = [(j, i) for j in range(settings.island_stride // 2, ny, settings.island_stride)
              for i in range(settings.island_stride // 2, nx, settings.island_stride) if inside[j, i]]
    coarse.sort(key=lambda p: (p[0] - cj) ** 2 + (p[1] - ci) ** 2)
    for k, (j, i) in enumerate(coarse):
        if state[j, i] == 1:
            continue
        random_points += 1
        got = tester.from_random(tester.targets(float(xs[i]), float(ys[j])), settings.island_starts,
                                 settings.seed + 7919 * i0 + k)
        if got is None:
            state[j, i] = 2
            continue
        state[j, i], q[j, i] = 1, got
        flood(j, i)
    return state == 1, q, random_points, tester.solves, time.process_time() - cpu0


def reach_map(workcell_path: str | Path, settings: ReachSettings = ReachSettings(),
              submit: Callable[..., Any] | None = None) -> ReachMap:
    """The reachability map of the workcell file's sheet.

    Args:
        workcell_path: Workcell TOML.
        settings: Spacing and search effort.
        submit: ``submit(fn, *args) -> future`` with ``.result()`` (a Dask client's submit, a
            process pool's); None: a process pool of ``settings.strips`` workers (in this process
            when 1).
    """
    from coordplan.problem import load_workcell

    t0 = time.perf_counter()
    wc = load_workcell(workcell_path)
    xs, ys, inside = grid(wc, settings.spacing_mm, settings.margin_mm)
    bounds = np.linspace(0, len(xs), max(1, settings.strips) + 1).round().astype(int)
    parts = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    args = [(str(workcell_path), a, b, settings) for a, b in parts]
    if submit is not None:
        results = [f.result() for f in [submit(fill_strip, *a) for a in args]]
    elif len(parts) == 1:
        results = [fill_strip(*args[0])]
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(len(parts), mp_context=multiprocessing.get_context("spawn")) as pool:
            results = [f.result() for f in [pool.submit(fill_strip, *a) for a in args]]
    reachable = np.concatenate([r[0] for r in results], axis=1)
    return ReachMap(xs, ys, inside, reachable & inside, time.perf_counter() - t0,
                    sum(r[2] for r in results), sum(r[3] for r in results), sum(r[4] for r in results))


def holes_reachable(workcell_path: str | Path, holes: list[tuple[float, float, float | None, Any]],
                    settings: ReachSettings = ReachSettings()) -> list[bool]:
    """Whether each hole (x, y, z or None, normal or None) has a collision-free drill pose by the
    same test: from the previous reachable hole's pose, else from random starts."""
    from coordplan.problem import load_workcell

    wc = load_workcell(workcell_path)
    tester = PointTester(wc)
    out = []
    warm_all: list[np.ndarray] = []
    for k, (x, y, z, n) in enumerate(holes):
        targets = tester.targets(x, y, z, None if n is None else np.asarray(n, dtype=float))
        got = tester.from_neighbours(targets, warm_all[-1:])
        if got is None:
            got = tester.from_random(targets, SCREEN_STARTS, settings.seed + k)
        if got is not None:
            warm_all.append(got)
        out.append(got is not None)
    return out


__all__ = ["PointTester", "ReachMap", "ReachSettings", "fill_strip", "grid", "holes_reachable", "reach_map"]
