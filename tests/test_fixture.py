"""Fixture: lattice and SaD geometry, supports on every reference problem, SARSA vs the exact optimum."""

from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest

import tolerances as tol
from conftest import JOBS
from coordplan.errors import InfeasibleError
from coordplan.fixture import FixtureSettings, Step, lattice_for, plan_fixture
from coordplan.fixture.moves import legal_table, lower_bound, sarsa, shortest, transitions
from coordplan.problem import Hole, Job, Problem, Sheet, load_problem

FAST_JOBS = [p for p in JOBS if p.stem != "scale_1000"]


def _check_plan(pr: Problem, plan) -> None:
    wc = pr.workcell
    p, fx = wc.process, wc.fixture
    lat = lattice_for(wc.bench)
    covered = [i for s in plan.supports for i in s.holes]
    assert covered == list(range(len(pr.job.holes)))  # every hole once, in order
    for s in plan.supports:
        assert list(s.holes) == list(range(s.holes[0], s.holes[-1] + 1))  # consecutive
        for i in s.holes:
            h = pr.job.holes[i]
            d = math.hypot(s.head[0] - h.x, s.head[1] - h.y)
            assert p.safe_d - tol.FIXTURE_MM <= d <= p.max_support_d + tol.FIXTURE_MM
        assert pr.sheet.contains(s.head[0], s.head[1])
        assert pr.sheet.edge_distance(s.head[0], s.head[1]) >= p.edge_margin - tol.FIXTURE_MM
        assert all(pin in lat.xy for pin in s.base)
        assert s.base in lat.index  # three mutually adjacent pins
        r = float(np.linalg.norm(lat.centre(s.base) - s.head[:2]))
        assert fx.reach_min - tol.FIXTURE_MM <= r <= fx.reach_max + tol.FIXTURE_MM
        assert fx.head_z_min <= s.head[2] <= fx.head_z_max
    # Agents take turns (another agent only when the turn's cannot reach); consecutive supports of
    # different agents are held together, so their bases share no pin.
    for a, b in zip(plan.supports, plan.supports[1:]):
        if a.agent != b.agent:
            assert not set(a.base) & set(b.base)
    assert [s.agent for s in plan.supports[: wc.fixture.agents]] == list(range(min(wc.fixture.agents, len(plan.supports))))
    for mv in plan.moves:
        names = [a.name for a in mv.actions]
        if mv.from_support is None:
            assert names == ["approach", "engage"]
        else:
            assert names[:2] == ["release", "park"] and names[-2:] == ["approach", "engage"]
            for a in mv.actions:
                if a.name == "sad-step":
                    assert 1 <= abs(a.step.k) <= fx.max_steps
                    assert a.duration == pytest.approx(fx.timing.sad_step(a.step.k))
            if mv.learning is not None:
                assert mv.learning.gap == pytest.approx(0.0, abs=1e-9)
                assert mv.learning.used == "sarsa"


@pytest.mark.parametrize("placement", ["program", "eq5"])
@pytest.mark.parametrize("path", FAST_JOBS, ids=lambda p: p.stem)
def test_every_problem_gets_valid_supports(path: Path, placement: str) -> None:
    pr = load_problem(path)
    plan = plan_fixture(pr, FixtureSettings(placement=placement))
    _check_plan(pr, plan)
    if placement == "eq5":
        assert len(plan.supports) == len(pr.job.holes)


def test_program_needs_fewer_supports_than_eq5() -> None:
    pr = load_problem(JOBS[0].parent / "mrroc_50x100.toml")
    prog = plan_fixture(pr, FixtureSettings(placement="program"))
    eq5 = plan_fixture(pr, FixtureSettings(placement="eq5"))
    assert len(prog.supports) < len(eq5.supports)
    assert prog.locomotion_time < eq5.locomotion_time


def test_sad_step_lands_on_the_adjacent_triangle(workcell) -> None:
    lat = lattice_for(workcell.bench)
    checked = 0
    for t in lat.triangles:
        for pivot in t:
            for k in (1, -1):
                poses = lat.apply(t, Step(pivot, k))
                if poses is None:
                    continue
                new = poses[-1]
                assert pivot in new and len(set(new) & set(t)) == 2  # shares an edge: adjacent
                # The moved leg sits one pitch from the pivot, 60 deg on.
                moved = (set(new) - set(t)).pop()
                assert np.linalg.norm(lat.xy[moved] - lat.xy[pivot]) == pytest.approx(workcell.bench.pitch,
                                                                                      abs=tol.LATTICE_MM)
                checked += 1
    assert checked > 100
    # k = 3 about a pivot lands on the triangle opposite, and passes two poses on the way.
    t = lat.triangles[len(lat.triangles) // 2]
    poses = lat.apply(t, Step(t[0], 3))
    if poses is not None:
        assert len(poses) == 3 and not set(poses[-1]) & (set(t) - {t[0]})


def test_sarsa_reaches_the_exact_optimum_on_seeded_moves(workcell) -> None:
    lat = lattice_for(workcell.bench)
    tr = transitions(lat, workcell.fixture.max_steps, workcell.fixture.timing)
    rng = random.Random(2022)
    settings = FixtureSettings()
    moves = 0
    while moves < 60:
        s, g = rng.randrange(len(lat.triangles)), rng.randrange(len(lat.triangles))
        other = lat.triangles[rng.randrange(len(lat.triangles))]
        blocked = frozenset(other)
        if s == g or blocked & set(lat.triangles[s]) or blocked & set(lat.triangles[g]):
            continue
        table = legal_table(tr, blocked)
        opt = shortest(tr, table, s, g)
        if opt is None:
            continue
        learned = sarsa(tr, table, s, g, opt.duration, settings, seed=moves,
                        bound=lower_bound(lat, workcell.fixture.timing, g))
        assert learned.legal
        assert learned.duration == pytest.approx(opt.duration, abs=1e-9)
        moves += 1


def test_sarsa_is_reproducible(workcell) -> None:
    pr = load_problem(JOBS[0].parent / "paper_sparse.toml")
    a = plan_fixture(pr)
    b = plan_fixture(pr)
    assert [m.base_path for m in a.moves] == [m.base_path for m in b.moves]
    assert [m.learning.curve for m in a.moves if m.learning] == [m.learning.curve for m in b.moves if m.learning]


def test_hole_too_near_the_edge_is_named(workcell) -> None:
    strip = Sheet(outline=((800.0, 1150.0), (1600.0, 1150.0), (1600.0, 1250.0), (800.0, 1250.0)),
                  height=1570.0, thickness=1.6)
    pr = Problem(workcell, Job("strip", (Hole("EDGE", 1200.0, 1200.0),), sheet=strip))
    with pytest.raises(InfeasibleError) as e:
        plan_fixture(pr)
    assert str(e.value).startswith("hole EDGE: too near the sheet edge to be supported")


def test_head_no_base_can_reach_is_named(workcell) -> None:
    far = Sheet(outline=((2500.0, 1000.0), (4000.0, 1000.0), (4000.0, 1600.0), (2500.0, 1600.0)),
                height=1570.0, thickness=1.6)
    pr = Problem(workcell, Job("far", (Hole("OFF", 3600.0, 1300.0),), sheet=far))
    with pytest.raises(InfeasibleError) as e:
        plan_fixture(pr)
    assert str(e.value).startswith("hole OFF: no base pose on the bench reaches a head position")


def test_lattice_counts(workcell) -> None:
    lat = lattice_for(workcell.bench)
    assert len(lat.pins) == 64
    assert len(lat.triangles) == 2 * 7 * 7
    assert lat.max_disjoint() >= workcell.fixture.agents
