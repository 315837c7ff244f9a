"""The fixture-aware order search (issue 15, coordplan/pipeline/fixture_order.py): its neighbourhood,
its robot-time estimate, its determinism, and the target on paper_sparse's shuffled copy."""

from __future__ import annotations

import dataclasses
import random
from pathlib import Path

import numpy as np
import pytest

from coordplan.errors import ProblemError
from coordplan.pipeline import PlanSettings, make_plan
from coordplan.pipeline.fixture_order import neighbours, robot_segments, robot_times, search_order
from coordplan.pipeline.order import FixtureSearchSettings, in_order, order_problem
from coordplan.planfile.io import write_plan
from coordplan.problem import Order, Problem, load_problem
from coordplan.timing import Mode, TimingSettings

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
#: Issue 15's target: the optimized plan within 2 % of the best known order's [-].
TARGET = 0.02


def _shuffled(pr: Problem, seed: int) -> Problem:
    """As benchmarks/order.py's ``shuffled``: the same holes in a seeded random table order."""
    holes = list(pr.job.holes)
    random.Random(seed).shuffle(holes)
    return dataclasses.replace(pr, job=dataclasses.replace(pr.job, name=f"{pr.job.name}~shuffled{seed}",
                                                           holes=tuple(holes)))


def test_neighbours_are_distinct_permutations_cheapest_first() -> None:
    rng = np.random.default_rng(15)
    arcs = rng.uniform(0.1, 1.0, (7, 7))
    order = (3, 0, 5, 1, 4, 2)
    nb = neighbours(order, arcs, 3)
    orders = [o for _how, o in nb]
    assert len(set(orders)) == len(orders) and order not in orders
    assert all(sorted(o) == list(range(6)) for o in orders)
    assert order[::-1] in orders  # the whole reversal is a 2-opt move

    def cost(o: tuple[int, ...]) -> float:
        nodes = [0, *(h + 1 for h in o), 0]
        return float(sum(arcs[a, b] for a, b in zip(nodes, nodes[1:])))

    costs = [cost(o) for o in orders]
    assert costs == sorted(costs)
    assert nb == neighbours(order, arcs, 3)


def test_robot_times_keep_the_planned_arcs() -> None:
    """Planned segments in, the same segments out for the planned order; other arcs scaled."""
    pr = load_problem(PROBLEMS / "paper_sparse.toml")
    ordering = order_problem(dataclasses.replace(pr, job=dataclasses.replace(pr.job, order=Order.OPTIMIZE)),
                             Mode.FAST)
    arcs0 = np.array(ordering.costs.times) * 0.8
    stroke0 = np.full(len(pr.job.holes), 3.0)
    segs = robot_segments(ordering.order, stroke0, arcs0)
    stroke, arcs = robot_times(ordering.order, segs, ordering.costs)
    assert np.allclose(stroke, stroke0)
    assert [s.duration for s in robot_segments(ordering.order, stroke, arcs)] == pytest.approx(
        [s.duration for s in segs], abs=1e-12)
    assert np.allclose(arcs, arcs0)  # one ratio everywhere: the unplanned arcs are scaled by it


def test_settings_refuse_in_one_line() -> None:
    with pytest.raises(ProblemError, match="fixture_search.max_estimates"):
        FixtureSearchSettings(max_estimates=-1)
    with pytest.raises(ProblemError, match="fixture_search.deterministic_time"):
        FixtureSearchSettings(deterministic_time=float("nan"))


def test_search_is_deterministic_and_never_worse_than_its_start() -> None:
    """Two searches (a small budget) on paper_sparse's shuffled copy: the same orders and estimates."""
    pr = _shuffled(load_problem(PROBLEMS / "paper_sparse.toml"), 1)
    ordering = order_problem(dataclasses.replace(pr, job=dataclasses.replace(pr.job, order=Order.OPTIMIZE)),
                             Mode.FAST)
    segs = robot_segments(ordering.order, np.full(len(pr.job.holes), 3.0), np.array(ordering.costs.times))
    fs = FixtureSearchSettings(max_estimates=6)
    a = search_order(pr, ordering.order, segs, ordering.costs, PlanSettings().fixture, fs)
    b = search_order(pr, ordering.order, segs, ordering.costs, PlanSettings().fixture, fs)
    assert (a.best.order, a.best.makespan_s, a.trace, a.scored) == (b.best.order, b.best.makespan_s, b.trace, b.scored)
    assert a.scored <= fs.max_estimates
    assert a.start.makespan_s is not None and a.best.makespan_s is not None
    assert a.best.makespan_s <= a.start.makespan_s


def test_a_search_forked_finds_what_it_finds_on_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    """The second estimate of each pair in a forked worker (pipeline/side_by_side.py, issue 27):
    the same orders scored, taken and solved, the same estimates, as two threads in this process."""
    from coordplan.pipeline import side_by_side

    if not side_by_side.can_fork():
        pytest.skip("no fork start method here")
    pr = _shuffled(load_problem(PROBLEMS / "paper_sparse.toml"), 1)
    ordering = order_problem(dataclasses.replace(pr, job=dataclasses.replace(pr.job, order=Order.OPTIMIZE)),
                             Mode.FAST)
    segs = robot_segments(ordering.order, np.full(len(pr.job.holes), 3.0), np.array(ordering.costs.times))
    fs = FixtureSearchSettings(max_estimates=8)

    made: list[side_by_side.SideBySide] = []

    class Kept(side_by_side.SideBySide):
        def __init__(self, *a: object, **k: object) -> None:
            super().__init__(*a, **k)  # type: ignore[arg-type]
            made.append(self)

    monkeypatch.setattr("coordplan.pipeline.fixture_order.SideBySide", Kept)

    def run() -> tuple[object, ...]:
        r = search_order(pr, ordering.order, segs, ordering.costs, PlanSettings().fixture, fs, threads=2)
        return (r.best, r.start, r.table, r.trace, r.scored, r.solved, r.stopped)

    forked = run()
    assert made[-1].forked_calls >= 2  # the seeds' pair and a local search's at least
    monkeypatch.setattr(side_by_side, "can_fork", lambda: False)
    assert run() == forked and made[-1].forked_calls == 0


def test_cp_sat_never_raises_a_forward_estimate() -> None:
    """The two tiers of an estimate (issue 27): on paper_sparse's shuffled copy, for the tour and
    its first neighbours, CP-SAT from the same start gives a makespan at most the forward pass's,
    and the forward pass is the model's makespan of the supports it names."""
    from coordplan.pipeline.fixture_order import FORWARD, estimate
    from coordplan.schedule.joint import JointSettings
    from coordplan.schedule.joint_data import JointMemo

    pr = _shuffled(load_problem(PROBLEMS / "paper_sparse.toml"), 1)
    ordering = order_problem(dataclasses.replace(pr, job=dataclasses.replace(pr.job, order=Order.OPTIMIZE)),
                             Mode.FAST)
    stroke, arcs = np.full(len(pr.job.holes), 3.0), np.array(ordering.costs.times)
    fs, js, memo, fixture = FixtureSearchSettings(), JointSettings(), JointMemo(), PlanSettings().fixture
    tour = estimate(pr, ordering.order, stroke, arcs, fixture, fs, js, None, memo, solve=False)
    assert tour.status == FORWARD and tour.makespan_s is not None and tour.bound_s is None
    for order in [ordering.order] + [o for _how, o in neighbours(ordering.order, arcs, fs.max_run)[:3]]:
        fwd = estimate(pr, order, stroke, arcs, fixture, fs, js, tour.goals, memo, solve=False)
        cp = estimate(pr, order, stroke, arcs, fixture, fs, js, fwd.goals, memo, solve=True)
        assert fwd.makespan_s is not None and cp.makespan_s is not None
        assert cp.makespan_s <= fwd.makespan_s + 1e-9
        again = estimate(pr, order, stroke, arcs, fixture, fs, js, fwd.goals, memo, solve=False)
        assert again.makespan_s == fwd.makespan_s and again.goals == fwd.goals  # its own supports: the same pass


@pytest.mark.slow
def test_shuffled_paper_sparse_within_target_of_the_table_order_and_deterministic(tmp_path: Path) -> None:
    """Issue 15's target on the job it missed: paper_sparse's seeded shuffled copy (the benchmark's
    ``shuffled(pr, 1)``), optimized, within 2 % of the table order's plan (51.49 s); twice, the
    same plan.json, byte for byte."""
    base = load_problem(PROBLEMS / "paper_sparse.toml")
    fast = TimingSettings(mode=Mode.FAST, period=0.004)
    table = make_plan(base, PlanSettings(timing=fast, order=Order.KEEP)).plan.makespan_s
    pr = _shuffled(base, 1)
    runs = [make_plan(pr, PlanSettings(timing=fast, order=Order.OPTIMIZE)).plan for _ in range(2)]
    assert runs[0].makespan_s <= table * (1 + TARGET)
    o = runs[0].diagnostics.order
    assert o is not None and o.fixture_search is not None
    assert o.fixture_search["orders_scored"] <= FixtureSearchSettings().max_estimates
    assert o.fixture_search["kept"] and o.drilled_order == o.fixture_search["best_order"]
    for k, p in enumerate(runs):
        write_plan(tmp_path / f"o{k}", p)
    assert (tmp_path / "o0" / "plan.json").read_bytes() == (tmp_path / "o1" / "plan.json").read_bytes()


def test_robot_bound_job_skips_the_search() -> None:
    """paper_close_uneven: the robot waits under 10 % of the makespan, so the tour is kept as before."""
    pr = load_problem(PROBLEMS / "paper_close_uneven.toml")
    b = make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST, period=0.004), order=Order.OPTIMIZE))
    o = b.plan.diagnostics.order
    assert o is not None and o.fixture_search is not None
    assert "skipped" in o.fixture_search and "fixture_order_s" not in (b.plan.diagnostics.stage_times_s or {})
    # The table's order, not scored by a search: estimated by the model's forward pass before any
    # exact plan of it (issue 27), unless its robot-alone bound already rules it out.
    table = [c for c in (o.compared or []) if c["order"] == "the hole table's order"]
    assert table and all(c["estimate_s"] is not None or "cannot be shorter" in c["why"] for c in table)


def test_table_order_wins_where_the_search_does_not_run(tmp_path: Path) -> None:
    """A 4-hole random job (benchmarks/random_jobs.py, seed 28, r008) where the robot sets the cycle,
    so the search does not run: its table's order plans 18.65 s against the tour's 19.78 s, and
    the tour's plan breaks the sheet-deflection tolerance (3.29 mm, more than 2 mm). The table's
    order must be estimated well enough to be planned: ``optimize`` plans it and keeps it, never
    longer than ``keep``'s plan of the same table."""
    job = tmp_path / "r008.toml"
    job.write_text(f'name = "r008"\nworkcell = "{PROBLEMS / "workcell_default.toml"}"\n' + "".join(
        f'[[holes]]\nid = "R{k + 1}"\nx_mm = {x}\ny_mm = {y}\n'
        for k, (x, y) in enumerate([(1778.0, 1488.6), (1164.4, 1084.7), (1198.6, 1424.1), (1487.4, 811.1)])))
    pr = load_problem(job)
    fast = TimingSettings(mode=Mode.FAST)
    opt = make_plan(pr, PlanSettings(timing=fast, order=Order.OPTIMIZE)).plan
    keep = make_plan(pr, PlanSettings(timing=fast, order=Order.KEEP)).plan
    assert opt.makespan_s <= keep.makespan_s + 1e-6
    o = opt.diagnostics.order
    assert o is not None and o.fixture_search is not None and "skipped" in o.fixture_search
    table = [c for c in (o.compared or []) if c["order"] == "the hole table's order"]
    assert table and table[0]["planned"] and table[0]["kept"]


def test_search_with_no_order_estimated_ends_cleanly(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every estimate refused (its placement or model): the search ends at its limit with the start
    as its best, no finalists, no exception."""
    import coordplan.pipeline.fixture_order as fo

    def refused(problem: Problem, order: tuple[int, ...], *args: object, **kwargs: object) -> fo.Estimate:
        return fo.Estimate(order, None, None, "refused: stand-in", {})

    monkeypatch.setattr(fo, "estimate", refused)
    pr = load_problem(PROBLEMS / "paper_sparse.toml")
    ordering = order_problem(dataclasses.replace(pr, job=dataclasses.replace(pr.job, order=Order.OPTIMIZE)),
                             Mode.FAST)
    segs = robot_segments(ordering.order, np.full(len(pr.job.holes), 3.0), np.array(ordering.costs.times))
    fs = FixtureSearchSettings(max_estimates=6)
    found = search_order(pr, ordering.order, segs, ordering.costs, PlanSettings().fixture, fs)
    assert found.best.makespan_s is None and found.best.order == ordering.order
    assert found.scored == fs.max_estimates and found.improvements == 0


def test_a_shared_memo_changes_no_model() -> None:
    """The joint model's per-candidate memo is shared by a plan's global schedules, its order
    search and its table-order estimate (stop 42: pipeline/assemble.py makes one per plan). On
    paper_sparse's shuffled copy, the tour's model built after three other orders have filled the
    memo is the model built from a fresh one, field by field, and it solves to the same answer."""
    from coordplan.fixture.planner import place_supports
    from coordplan.pipeline.fixture_order import estimate
    from coordplan.schedule.joint import JointSettings, solve_joint
    from coordplan.schedule.joint_data import JointMemo, joint_data

    pr = _shuffled(load_problem(PROBLEMS / "paper_sparse.toml"), 1)
    ordering = order_problem(dataclasses.replace(pr, job=dataclasses.replace(pr.job, order=Order.OPTIMIZE)),
                             Mode.FAST)
    stroke, arcs = np.full(len(pr.job.holes), 3.0), np.array(ordering.costs.times)
    fs, js, fixture = FixtureSearchSettings(), JointSettings(), PlanSettings().fixture
    shared = JointMemo()
    for _how, order in neighbours(ordering.order, arcs, fs.max_run)[:3]:
        estimate(pr, order, stroke, arcs, fixture, fs, js, None, shared, solve=False)
    assert shared.bodies and shared.cups and shared.under  # filled by the other orders
    tour = in_order(pr, ordering.order)
    placement = place_supports(tour, fixture)
    segs = robot_segments(ordering.order, stroke, arcs)

    def same(a: object, b: object) -> bool:
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            return bool(np.array_equal(np.asarray(a), np.asarray(b)))
        if isinstance(a, dict) and isinstance(b, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
        if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
            return type(a) is type(b) and all(same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
        return a == b

    own, before = JointMemo(), len(shared.bodies)
    fresh = joint_data(tour, segs, placement, fixture, js, memo=own)
    reused = joint_data(tour, segs, placement, fixture, js, memo=shared)
    assert len(shared.bodies) - before < len(own.bodies)  # some of the tour's solids came from the memo
    assert same(fresh, reused)
    a = solve_joint(tour, segs, placement, fixture, js=js, memo=JointMemo())
    b = solve_joint(tour, segs, placement, fixture, js=js, memo=shared)
    assert same(a.goals, b.goals) and a.model_makespan_s == b.model_makespan_s and a.bound_s == b.bound_s
