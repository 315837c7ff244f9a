"""The default cell reaches its whole sheet less its edge margin (issue 28, item 1), and seeded random
jobs over that region plan in both modes (item 6's property, small in CI, larger with --slow)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import WORKCELL

from coordplan.bench.cases import random_holes
from coordplan.pipeline import PlanSettings, make_plan
from coordplan.planfile.io import split_timings
from coordplan.plant.reach import holes_reachable
from coordplan.problem import Hole, Job, Order, Problem, load_workcell
from coordplan.timing import Mode, TimingSettings
from coordplan.validator import validate_plan

#: The coarse test grid's spacing [mm] (issue 28: 100 mm; benchmarks/base_pose.py maps 25 mm).
COARSE_MM = 100.0


def margin_grid(spacing: float) -> list[tuple[float, float]]:
    """Points over the default sheet less its edge margin, its boundary included, at most
    ``spacing`` apart, in serpentine order (each point next to the one before)."""
    wc = load_workcell(WORKCELL)
    x0, y0, x1, y1 = wc.sheet.polygon.buffer(-wc.process.edge_margin).bounds
    xs = np.linspace(x0, x1, int(np.ceil((x1 - x0) / spacing)) + 1)
    ys = np.linspace(y0, y1, int(np.ceil((y1 - y0) / spacing)) + 1)
    return [(float(x), float(y)) for j, y in enumerate(ys) for x in (xs if j % 2 == 0 else xs[::-1])]


def test_default_sheet_less_margin_is_wholly_reachable():
    pts = margin_grid(COARSE_MM)
    wc = load_workcell(WORKCELL)
    assert len(pts) == 12 * 9  # 1080 x 800 mm at 98.2 x 100 mm, boundary included
    assert all(wc.sheet.edge_distance(x, y) >= wc.process.edge_margin - 1e-9 for x, y in pts)
    # The screen's test (drill along the normal, roll free, every arm body above the planner's
    # floor: the collision clearance plus the path margin), the corners of the region included.
    ok = holes_reachable(WORKCELL, [(x, y, None, None) for x, y in pts])
    missed = [p for p, k in zip(pts, ok) if not k]
    assert missed == []


def _plan_and_validate(holes: list[Hole], mode: Mode, name: str) -> None:
    wc = load_workcell(WORKCELL)
    problem = Problem(wc, Job(name, tuple(holes), order=Order.OPTIMIZE))
    bundle = make_plan(problem, PlanSettings(timing=TimingSettings(mode=mode)))
    plan, _ = split_timings(bundle.plan)
    assert validate_plan(plan) == []
    assert {h.id for h in bundle.plan.holes} == {h.id for h in holes}


def _corners() -> list[Hole]:
    wc = load_workcell(WORKCELL)
    x0, y0, x1, y1 = wc.sheet.polygon.buffer(-wc.process.edge_margin).bounds
    return [Hole("C1", x0, y0), Hole("C2", x1, y0), Hole("C3", x1, y1), Hole("C4", x0, y1)]


@pytest.mark.slow
@pytest.mark.parametrize("mode", [Mode.FAST, Mode.PAPER])
def test_the_margin_corners_plan(mode):
    # The four corners of the sheet less its margin, the far two where the old base pose had none.
    # (Fast mode was refused before the retiming of issue 28 item 4: "J5: acceleration at 1.013 x
    # its limit"; it plans now.)
    _plan_and_validate(_corners(), mode, f"corners-{mode.value}")


#: Two small seeded jobs (5 holes), one per mode, and jobs of 4-30 holes (issue 28's draw): all with
#: --slow since stop 38 (issue 27's suite budget: 16.5 s of one worker). make test's whole-sheet
#: random jobs are tests/test_reliability.py's agreement property test (1-6 holes, the job's
#: default ``optimize`` order, both modes, check and plan agree).
CI_JOBS = [(280, 5, Mode.FAST), (281, 5, Mode.PAPER)]
SLOW_JOBS = [(2800 + k, int(n), m) for k, (n, m) in
             enumerate(zip(np.random.default_rng(28).integers(4, 31, size=8), [Mode.FAST, Mode.PAPER] * 4))]


def _random_job(seed: int, n: int, mode: Mode) -> None:
    wc = load_workcell(WORKCELL)
    holes = random_holes(seed, n, wc.sheet.outline, margin=wc.process.edge_margin)
    _plan_and_validate(holes, mode, f"random-{seed}")


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "n", "mode"), CI_JOBS)
def test_random_jobs_plan(seed, n, mode):
    _random_job(seed, n, mode)


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "n", "mode"), SLOW_JOBS)
def test_random_jobs_plan_large(seed, n, mode):
    _random_job(seed, n, mode)
