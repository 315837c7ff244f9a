"""Fixture: lattice and SaD geometry, supports on every reference problem, SARSA vs the exact optimum."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tolerances as tol
from conftest import JOBS, PROBLEMS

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
    # (the pose nearest the bench's middle, so the half turn stays on the bench: never skipped)
    t = lat.triangles[int(np.argmin(np.linalg.norm(lat.centres - lat.centres.mean(axis=0), axis=1)))]
    poses = lat.apply(t, Step(t[0], 3))
    assert poses is not None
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


def _moves_steps(lat, tr, mv) -> list[tuple[int, int]]:  # noqa: ANN001
    """A move's base steps as (pose index, action index), from its sad-step actions."""
    out = []
    for a in mv.actions:
        if a.name == "sad-step":
            s = lat.index[a.from_pins]
            out.append((s, tr.actions.index((a.from_pins.index(a.step.pivot), a.step.k))))
    return out


def test_plan_moves_are_sarsas_own_paths() -> None:
    """Each base move of the plan is the path SARSA learned (re-learned here on the same MDP: the
    same start, goal and other agents' pins, and seed), not Dijkstra's."""
    pr = load_problem(JOBS[0].parent / "paper_sparse.toml")
    settings = FixtureSettings()
    plan = plan_fixture(pr, settings)
    lat = lattice_for(pr.workcell.bench)
    fx = pr.workcell.fixture
    tr = transitions(lat, fx.max_steps, fx.timing)
    learned = 0
    for mv in plan.moves:
        if mv.learning is None:
            continue
        s, g = lat.index[mv.base_path[0]], lat.index[mv.base_path[-1]]
        table = legal_table(tr, mv.blocked)
        opt = shortest(tr, table, s, g)
        assert opt is not None and mv.learning is not None
        again = sarsa(tr, table, s, g, opt.duration, settings, settings.seed + mv.to_support, lower_bound(lat, fx.timing, g))
        assert mv.learning.used == "sarsa"
        assert again.steps is not None and _moves_steps(lat, tr, mv) == list(again.steps)
        assert mv.learning.sarsa_duration == pytest.approx(sum(a.duration for a in mv.actions if a.name == "sad-step"),
                                                           abs=1e-9)
        learned += 1
    assert learned == 6


def test_a_sarsa_gap_is_kept_and_reported() -> None:
    """With exploration (epsilon 0.1) SARSA's on-policy values miss the optimum on some moves: the
    plan keeps SARSA's longer path, records the gap and says so in its notes."""
    pr = load_problem(JOBS[0].parent / "mrroc_50x100.toml")
    plan = plan_fixture(pr, FixtureSettings(epsilon=0.1))
    gaps = [mv for mv in plan.moves if mv.learning is not None and mv.learning.gap > 1e-9]
    assert gaps
    for mv in gaps:
        assert mv.learning is not None
        steps = sum(a.duration for a in mv.actions if a.name == "sad-step")
        assert mv.learning.used == "sarsa"
        assert steps == pytest.approx(mv.learning.sarsa_duration, abs=1e-9)
        assert steps == pytest.approx(mv.learning.optimum_duration + mv.learning.gap, abs=1e-9)
        assert any(f"to support {mv.to_support + 1}: SARSA's path is {mv.learning.gap:.3f} s longer" in n
                   for n in plan.notes)
    assert plan.summary()["sarsa_nonzero_gaps"] == len(gaps)


def test_a_fallback_to_dijkstra_is_reported() -> None:
    """With one one-step episode SARSA cannot learn the longer moves: those (only) fall back to
    Dijkstra's path, and the plan says so."""
    pr = load_problem(JOBS[0].parent / "mrroc_50x100.toml")
    plan = plan_fixture(pr, FixtureSettings(episodes=1, max_episode_steps=1))
    back = [mv for mv in plan.moves if mv.learning is not None and mv.learning.used != "sarsa"]
    assert back
    for mv in back:
        assert mv.learning is not None
        assert mv.learning.used == "dijkstra (fallback)"
        steps = sum(a.duration for a in mv.actions if a.name == "sad-step")
        assert steps == pytest.approx(mv.learning.optimum_duration, abs=1e-9)
        assert any(f"to support {mv.to_support + 1}: SARSA's path is illegal or misses the goal: fell back" in n
                   for n in plan.notes)
    assert plan.summary()["sarsa_fallbacks"] == len(back)


def test_cold_sarsa_as_the_paper_ran_it(workcell) -> None:
    """Q = 0, epsilon-greedy (Sutton and Barto's alpha 0.5, epsilon 0.1, undiscounted) on seeded
    moves of up to 35 s: its greedy path, when it reaches the goal, is never shorter than the
    optimum; they settle within the budget; it takes far more episodes than the warm start; reproducible."""
    from coordplan.fixture.moves import sarsa_cold
    from coordplan.fixture.settings import ColdSarsa

    lat = lattice_for(workcell.bench)
    tr = transitions(lat, workcell.fixture.max_steps, workcell.fixture.timing)
    rng = random.Random(13)
    settings, params = FixtureSettings(), ColdSarsa()
    assert (params.alpha, params.gamma, params.epsilon) == (0.5, 1.0, 0.1)
    cold_eps, warm_eps, settled, n = [], [], 0, 0
    while n < 12:
        s, g = rng.randrange(len(lat.triangles)), rng.randrange(len(lat.triangles))
        if s == g:
            continue
        table = legal_table(tr, frozenset())
        opt = shortest(tr, table, s, g)
        assert opt is not None
        if opt.duration > 35.0:  # the reference plans' longest base move is 35 s (3 steps)
            continue
        cold = sarsa_cold(tr, table, s, g, opt.duration, params, settings, seed=n)
        warm = sarsa(tr, table, s, g, opt.duration, settings, seed=n, bound=lower_bound(lat, workcell.fixture.timing, g))
        if cold.legal:
            assert cold.duration >= opt.duration - 1e-9
        settled += cold.settled
        assert sarsa_cold(tr, table, s, g, opt.duration, params, settings, seed=n).steps == cold.steps
        cold_eps.append(cold.episodes)
        warm_eps.append(warm.episodes)
        n += 1
    # Moves up to 35 s, as in the reference plans (measured with this seed: all 12 settle;
    # longer moves across the bench often do not within 5000 episodes). Kept: at least 10.
    assert settled >= 10
    assert min(cold_eps) > params.stable_episodes and max(warm_eps) < min(cold_eps)


def test_goal_rule_is_an_enum() -> None:
    from coordplan.errors import ProblemError
    from coordplan.fixture.settings import GoalRule

    assert FixtureSettings(goal_rule="paper").goal_rule is GoalRule.PAPER  # type: ignore[arg-type]  # the CLI's string
    assert FixtureSettings().goal_rule is GoalRule.LOOKAHEAD
    with pytest.raises(ProblemError, match="must be one of 'lookahead', 'nearest-head', 'stay', 'paper'"):
        FixtureSettings(goal_rule="closest")  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["paper_sparse", "mrroc_50x100"])
def test_paper_goal_rule_is_eq6_to_8_as_written(name: str) -> None:
    """goal_rule = paper: every chosen base has its centre in the square of half-side l_arm around
    the head (Eq. 6-7), every corner l_arm or more from the other agents' base centres (Eq. 8's
    C_cd), the head in the PKM's reach; and every pose passing those tests nearer the head would
    have left the next support (the other agent's) no pose."""
    pr = load_problem(JOBS[0].parent / f"{name}.toml")
    from coordplan.fixture.settings import GoalRule

    plan = plan_fixture(pr, FixtureSettings(goal_rule=GoalRule.PAPER))
    _check_plan(pr, plan)
    lat = lattice_for(pr.workcell.bench)
    fx = pr.workcell.fixture
    l_arm = fx.reach_max
    def passes(t, head, others) -> bool:  # noqa: ANN001
        c = lat.centre(t)
        return (bool(np.all(np.abs(c - head[:2]) <= l_arm + 1e-9))
                and all(np.linalg.norm(lat.xy[p] - lat.centre(o)) >= l_arm - 1e-9 for p in t for o in others)
                and bool(fx.reach_min - 1e-9 <= np.linalg.norm(c - head[:2]) <= fx.reach_max + 1e-9)
                and not {p for o in others for p in o} & set(t))

    standing: dict[int, tuple] = {}
    nearest = 0
    for k, s in enumerate(plan.supports):
        others = [t for a, t in standing.items() if a != s.agent]
        assert passes(s.base, s.head, others)
        d = np.linalg.norm(lat.centre(s.base) - s.head[:2])
        nearer = [t for t in lat.triangles if passes(t, s.head, others) and np.linalg.norm(lat.centre(t) - s.head[:2]) < d - 1e-9]
        nxt = plan.supports[k + 1] if k + 1 < len(plan.supports) else None
        for t in nearer:
            assert nxt is not None and nxt.agent != s.agent
            assert not any(passes(u, nxt.head, [t]) for u in lat.triangles)
        nearest += not nearer
        standing[s.agent] = s.base
    assert nearest >= len(plan.supports) - 2
    default = plan_fixture(pr)
    assert [s.base for s in default.supports] != [s.base for s in plan.supports]


def test_pkm_rotation_stays_in_its_range() -> None:
    """Every support's PKM rotation on its base lies in +-180 deg and points the PKM at the head
    from the base's heading (first pin at the agent's first support, + 60 k deg per step); a turn
    of the PKM alone lasts the MRROC time of the joint's own travel (never through +-180 deg)."""
    pr = load_problem(JOBS[0].parent / "scale_100.toml")
    plan = plan_fixture(pr)
    lat = lattice_for(pr.workcell.bench)
    tim = pr.workcell.fixture.timing
    heading: dict[int, float] = {}
    prev: dict[int, Any] = {}
    rotations = 0
    for s, mv in zip(plan.supports, plan.moves):
        assert mv.to_support == s.index
        if s.agent not in heading:
            v = lat.xy[s.base[0]] - lat.centre(s.base)
            heading[s.agent] = math.atan2(v[1], v[0])
        heading[s.agent] += sum(math.pi / 3 * a.step.k for a in mv.actions if a.name == "sad-step" and a.step is not None)
        assert abs(s.pkm_rotation) <= math.pi
        err = (heading[s.agent] + s.pkm_rotation - s.pkm_theta + math.pi) % (2 * math.pi) - math.pi
        assert abs(err) < 1e-9
        rot = [a for a in mv.actions if a.name == "pkm-rotation"]
        if rot and not any(a.name == "sad-step" for a in mv.actions):
            assert rot[0].duration == pytest.approx(tim.pkm_rotation(abs(s.pkm_rotation - prev[s.agent].pkm_rotation)),
                                                    abs=1e-9)
            rotations += 1
        prev[s.agent] = s
    assert rotations > 0


def test_the_plan_file_says_when_a_move_fell_back() -> None:
    """Through make_plan: the base move that fell back is marked ``planned_by: dijkstra
    (fallback)`` in the plan, counted and noted in its diagnostics, and the plan is valid."""
    from coordplan.pipeline import PlanSettings, make_plan
    from coordplan.planfile.io import split_timings
    from coordplan.timing import Mode, TimingSettings
    from coordplan.validator import validate_plan

    pr = load_problem(JOBS[0].parent / "mrroc_50x100.toml")
    b = make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST), schedule="turn",
                                   fixture=FixtureSettings(episodes=1, max_episode_steps=1)))
    plan, _ = split_timings(b.plan)
    back = [mv for mv in plan["base_moves"] if mv["planned_by"] != "sarsa"]
    assert back and all(mv["planned_by"] == "dijkstra (fallback)" for mv in back)
    diag = plan["diagnostics"]
    assert diag["fixture"]["sarsa_fallbacks"] == len(back)
    assert sum(1 for m in diag["sarsa"] if m["used"] == "dijkstra (fallback)") == len(back)
    assert any("fell back to Dijkstra's optimum" in n for n in diag["fixture"]["notes"])
    assert validate_plan(plan) == []


def test_placement_only_keeps_heads_whose_cup_clears_their_holes() -> None:
    """A 60-hole grid (the benchmark's generator): the program once chose five 4-hole blocks whose
    every head's cup covers one of their own holes (no plan). Now every support's kept heads can turn
    their cup clear of the holes they support, by the planner's own rule (fixture/cup.py)."""
    from coordplan.bench.cases import Case, build_problem
    from coordplan.fixture.cup import cup_yaw
    from coordplan.fixture.planner import place_supports

    pr, _ = build_problem(Case("scale_60", None, 60), PROBLEMS)
    H = np.array([[h.x, h.y] for h in pr.job.holes])
    need = pr.workcell.process.hole_diameter / 2.0 + pr.workcell.collision.bit_clearance
    pl = place_supports(pr)
    assert any(len(s.holes) >= 4 for s in pl.supports)  # blocks of four are still chosen where a cup clears them
    for s in pl.supports:
        for head in (s.head, *s.alternatives):
            assert cup_yaw(np.asarray(head[:2]), pr.workcell.fixture.head_side, H[list(s.holes)], H, need) is not None


def test_cup_evidence_refuses_exactly_the_heads_cup_yaw_refuses() -> None:
    """The placement's lazy cup check answers every block that keeps a head from one check of the
    head against the holes near it (fixture/placement.py ``_CupEvidence``). On a tight cluster of
    holes (where cups fail), every (block, head) it refuses is one that ``cup_yaw`` refuses for the
    block's own holes, and every one it keeps, ``cup_yaw`` keeps (seeded random blocks and heads)."""
    from coordplan.fixture.cup import cup_yaw
    from coordplan.fixture.placement import _CupEvidence

    rng = np.random.default_rng(11)
    side, need = 120.0, 6.0
    H = rng.uniform(0.0, 160.0, size=(40, 2))
    cands = rng.uniform(-20.0, 180.0, size=(60, 2))
    blocks = [(i, j) for i in range(len(H)) for j in range(i, min(i + 8, len(H)))]
    best = [sorted(rng.choice(len(cands), size=5, replace=False).tolist()) for _ in blocks]
    cups = _CupEvidence(H, cands, blocks, best, side, need)
    assert cups.check(np.arange(len(blocks))) == bool((cups.alive > 0).all())
    kept = refused = 0
    for b, (i, j) in enumerate(blocks):
        want = [c for c in best[b] if cup_yaw(cands[c], side, H[i:j + 1], H[i:j + 1], need) is not None]
        assert cups.clear(b) == want, (i, j)
        kept, refused = kept + len(want), refused + len(best[b]) - len(want)
        assert (b in set(cups.refused().tolist())) == (not want)
    assert kept > 0 and refused > 0  # both answers occur on this cluster


@pytest.mark.parametrize("stem", ["mrroc_m3", "paper_sparse", "paper_close_even", "paper_close_uneven", "skin_cylinder"])
def test_placement_lp_is_the_milps_optimum(stem: str, monkeypatch) -> None:  # noqa: ANN001
    """Large placements are solved as their LP (issue 27: the block matrix is an interval matrix,
    so the simplex's vertex is integral; fixture/placement.py LP_MIN_BLOCKS). Forced on every
    reference job: the LP's partition costs what the MILP's does (to 1e-9 of it), each hole is in
    exactly one block, and where no two partitions tie it is the MILP's own (mrroc_m3,
    paper_sparse); paper_close_even's and paper_close_uneven's symmetric patterns tie."""
    import coordplan.fixture.placement as placement
    from coordplan.fixture.planner import place_supports

    pr = load_problem(PROBLEMS / f"{stem}.toml")
    milp = place_supports(pr)
    monkeypatch.setattr(placement, "LP_MIN_BLOCKS", 0)
    lp = place_supports(pr)
    assert "as its LP" in lp.method and "as its LP" not in milp.method
    assert lp.objective == pytest.approx(milp.objective, rel=1e-9, abs=1e-9)
    held = sorted(h for s in lp.supports for h in s.holes)
    assert held == list(range(len(pr.job.holes)))
    if stem in ("mrroc_m3", "paper_sparse"):
        assert [s.holes for s in lp.supports] == [s.holes for s in milp.supports]


def test_block_enumeration_is_numpys_intersection() -> None:
    """The placement's blocks (fixture/placement.py ``_blocks``: candidates narrowed hole by hole by
    a sorted lookup; each block's best by a partition, then a sort of those at or below the k-th
    sum) are those numpy's ``intersect1d`` and a whole ``lexsort`` give: the same blocks, the same
    candidates in the same order and the same smallest distance sums, exactly, on 40 seeded random
    rings (some empty, some disjoint from their neighbours, some with equal distance sums)."""
    from coordplan.fixture.placement import _blocks

    def reference(ring_of, k):  # the loop before stop 45
        blocks, best, least = [], [], []
        for i in range(len(ring_of)):
            ids, sums = ring_of[i]
            for j in range(i, len(ring_of)):
                if j > i:
                    ids_j, d_j = ring_of[j]
                    ids, ia, ja = np.intersect1d(ids, ids_j, assume_unique=True, return_indices=True)
                    sums = sums[ia] + d_j[ja]
                if len(ids) == 0:
                    break
                top = np.lexsort((ids, sums))[:k]
                blocks.append((i, j))
                best.append([int(c) for c in ids[top]])
                least.append(float(sums[top[0]]))
        return blocks, best, least

    rng = np.random.default_rng(45)
    ring_of = []
    for i in range(40):
        size = 0 if i in (7, 23) else int(rng.integers(1, 30))
        lo = 3 * i if i != 31 else 10_000  # hole 31's candidates meet no neighbour's
        ids = np.unique(rng.integers(lo, lo + 60, size)).astype(np.int32)
        # whole-mm distances half the time: equal sums occur, and their ties go by id
        d = rng.uniform(0.0, 150.0, len(ids))
        ring_of.append((ids, np.round(d) if i % 2 else d))
    got, want = _blocks(ring_of, 4), reference(ring_of, 4)
    assert got == want
    assert len(got[0]) > 60 and max(j - i for i, j in got[0]) >= 3  # blocks of several holes occur


def test_a_blocks_best_are_lexsorts_first_k_with_ties_at_the_kth() -> None:
    """The placement's best k of a block (``_smallest``: a partition, then a sort of those at or
    below the k-th sum) are ``lexsort((ids, sums))[:k]``, on seeded sums of few distinct values
    (ties at the k-th sum nearly always, which only the sort of every tied entry gets right), for
    k from 0 to past the length."""
    from coordplan.fixture.placement import _smallest

    rng = np.random.default_rng(48)
    straddled = 0
    for trial in range(400):
        n = int(rng.integers(1, 60))
        ids = rng.permutation(1000)[:n].astype(np.int32)
        sums = rng.integers(0, 6, n).astype(float) * 12.5
        k = int(rng.integers(0, n + 3))
        want = np.lexsort((ids, sums))[:k]
        assert np.array_equal(_smallest(sums, ids, k), want), (trial, k)
        if 0 < k < n:
            kth = np.sort(sums)[k - 1]
            straddled += int((sums[want] == kth).sum() < (sums == kth).sum())
    assert straddled > 100, straddled


def test_two_agents_meet_exactly_when_coal_says_so(workcell) -> None:
    """fixture.bodies.meets skips a pair of solids whose own boxes lie the clearance apart (stop
    40); on 3000 seeded pairs of agents standing on random bench poses with random heads, it
    answers as coal over every pair of solids does, at four clearances (the mutation suite's -1
    among them), and many answers of both kinds occur."""
    import dataclasses

    import coal

    from coordplan.fixture.bodies import hold_pose, meets

    wc = workcell
    lat = lattice_for(wc.bench)
    rng = np.random.default_rng(40)
    z = wc.sheet.height - wc.sheet.thickness
    answers = {True: 0, False: 0}
    for _ in range(3000):
        poses = []
        for _agent in range(2):
            tri = lat.triangles[int(rng.integers(len(lat.triangles)))]
            xy = np.array([lat.xy[p] for p in tri])
            head = np.r_[xy.mean(axis=0) + rng.uniform(-400.0, 400.0, 2), z]
            poses.append(hold_pose(wc.fixture, wc.bench, xy, head, float(rng.uniform(-math.pi, math.pi))))
        a, b = poses
        for clearance in (-1.0, 0.0, 30.0, 120.0):
            plain = [dataclasses.replace(p, solid_boxes=()) for p in (a, b)]  # coal for every pair
            every = any(float(coal.distance(ga, ta, gb, tb, coal.DistanceRequest(), coal.DistanceResult()))
                        < clearance for ga, ta in a.solids for gb, tb in b.solids)
            gap = max(a.box[0] - b.box[2], b.box[0] - a.box[2], a.box[1] - b.box[3], b.box[1] - a.box[3])
            expect = every and gap < clearance
            assert meets(a, b, clearance) == expect == meets(plain[0], plain[1], clearance)
            answers[expect] += 1
    assert min(answers.values()) > 500


def test_cross3_is_numpys_cross_bit_for_bit() -> None:
    """The agents' solids' frame (fixture/bodies.cross3, issue 27) takes numpy's products."""
    from coordplan.fixture.bodies import cross3

    rng = np.random.default_rng(27)
    for _ in range(5000):
        u = rng.standard_normal(3) * 10.0 ** rng.integers(-3, 4)
        v = rng.standard_normal(3) * 10.0 ** rng.integers(-3, 4)
        assert np.array_equal(cross3(u, v), np.cross(u, v))


def test_meets_is_any_pair_of_solids_within_the_clearance() -> None:
    """``meets`` (the PKMs' pair tried first, the boxes' quick rejects) answers what coal says of
    every pair of two agents' solids, on seeded random poses of the default bench: some meet by
    their PKMs, some by a base or a head, most not at all."""
    import coal

    from coordplan.fixture.bodies import hold_pose, meets

    pr = load_problem(PROBLEMS / "paper_sparse.toml")
    wc = pr.workcell
    lat = lattice_for(wc.bench)
    rng = np.random.default_rng(28)
    clearance = 20.0  # [mm] (a test value: wide enough that every kind of meeting occurs)

    def pose() -> Any:
        t = lat.triangles[int(rng.integers(len(lat.triangles)))]
        base = np.array([lat.xy[p] for p in t])
        c = base.mean(axis=0) + rng.uniform(-250.0, 250.0, 2)
        return hold_pose(wc.fixture, wc.bench, base, np.array([c[0], c[1], 800.0]), float(rng.uniform(0, 2.1)))

    kinds: set[tuple[int, int]] = set()
    answers = []
    for _ in range(400):
        a, b = pose(), pose()
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        close = set()
        for i, (ga, ta) in enumerate(a.solids):
            for j, (gb, tb) in enumerate(b.solids):
                res.clear()
                if float(coal.distance(ga, ta, gb, tb, req, res)) < clearance:
                    close.add((i, j))
        kinds |= close
        answers.append(bool(close))
        assert meets(a, b, clearance) == bool(close)
    assert any(answers) and not all(answers)
    assert kinds - {(1, 1)}, "no meeting other than the PKMs' was drawn: the test would not see their order"
