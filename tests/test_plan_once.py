"""Plan once and the time limit (issue 27): other orders are planned exactly only when they can
still win, and the plan's time limit bounds the optional work, saying how it was spent."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from typing import Any

import pytest
from conftest import PROBLEMS

from coordplan.errors import ProblemError
from coordplan.pipeline import PlanSettings, make_plan
from coordplan.pipeline.alternatives import Candidate, Planned, plan_alternatives
from coordplan.pipeline.budget import Budget
from coordplan.pipeline.order import OrderSettings
from coordplan.problem import load_problem
from coordplan.problem.job import Order
from coordplan.timing.settings import Mode, TimingSettings


def _planned(makespan: float, name: str) -> Any:
    """A stand-in for one exact plan: plan_alternatives reads its ordering and its makespan only."""
    return Planned(SimpleNamespace(name=name, result=name), None, None, None,  # type: ignore[arg-type]
                   SimpleNamespace(makespan=makespan), None)  # type: ignore[arg-type]


def _decide(first_s: float, cands: list[tuple[str, float | None, float, float]], budget: Budget | None = None
            ) -> tuple[Any, list[dict[str, Any]], list[str]]:
    """plan_alternatives on stand-ins: (name, estimate, bound, exact makespan if planned) per order."""
    exact = {name: ms for name, _e, _b, ms in cands}
    calls: list[str] = []

    def plan_stages(ordering: Any) -> Any:
        calls.append(ordering.name)
        return _planned(exact[ordering.name], ordering.name)

    first = _planned(first_s, "tour")
    cs = [Candidate(name, SimpleNamespace(name=name, result=name), e, b)  # type: ignore[arg-type]
          for name, e, b, _ms in cands]
    best, rows = plan_alternatives(first, "tour", cs, plan_stages, budget or Budget(None), 1.0, lambda _m: None)
    return best, rows, calls


def test_an_order_whose_robot_alone_bound_cannot_win_is_not_planned() -> None:
    """The table's order: robot alone 120 s against the tour's 100 s plan, its estimate 90 s
    notwithstanding: not planned, and the row says why."""
    best, rows, calls = _decide(100.0, [("table", 90.0, 120.0, 80.0)])
    assert calls == [] and best.sched.makespan == 100.0
    assert rows[1]["planned"] is False and "cannot be shorter" in rows[1]["why"]


def test_only_an_order_estimated_shorter_by_the_gain_is_planned() -> None:
    """An estimate less than min_plan_gain (1 %) below the best plan is not planned, nor one
    estimated longer; one estimated shorter by more is, and kept when its exact plan is shorter;
    the cheapest estimate is planned first."""
    gain = OrderSettings().min_plan_gain
    close = 100.0 * (1 - gain / 2)  # shorter, but by less than the gain
    longer = 100.5
    shorter = 100.0 * (1 - 2 * gain)
    best, rows, calls = _decide(100.0, [("close", close, 50.0, 70.0), ("longer", longer, 50.0, 60.0),
                                        ("shorter", shorter, 50.0, 97.0)])
    assert calls == ["shorter"] and best.sched.makespan == 97.0
    by = {r["order"]: r for r in rows}
    assert by["shorter"]["planned"] and by["shorter"]["makespan_s"] == 97.0
    assert not by["close"]["planned"] and "not 1% shorter" in by["close"]["why"]
    assert not by["longer"]["planned"] and "estimated" in by["longer"]["why"]


def test_an_order_whose_model_bound_cannot_win_is_not_planned() -> None:
    """CP-SAT found no schedule for an order in its limit (no estimate) but proved its joint model
    needs 137 s: against a 131 s plan it is not planned, and the row says why; a bound below the
    plan leaves the order to the other rules (planned here: no estimate, the robot bound allows)."""
    first = _planned(131.0, "tour")
    calls: list[str] = []

    def plan_stages(ordering: Any) -> Any:
        calls.append(ordering.name)
        return _planned(192.0, ordering.name)

    cs = [Candidate("far", SimpleNamespace(name="far", result="far"), None, 92.0, 137.0),  # type: ignore[arg-type]
          Candidate("near", SimpleNamespace(name="near", result="near"), None, 92.0, 120.0)]  # type: ignore[arg-type]
    best, rows = plan_alternatives(first, "tour", cs, plan_stages, Budget(None), 1.0, lambda _m: None)
    assert calls == ["near"] and best.sched.makespan == 131.0
    by = {r["order"]: r for r in rows}
    assert not by["far"]["planned"] and "joint fixture model" in by["far"]["why"] and by["far"]["model_bound_s"] == 137.0


def test_a_negative_gain_plans_an_order_estimated_longer() -> None:
    """min_plan_gain -0.02 (the rule before issue 27's second pass): an order estimated 1 % longer
    is planned; a gain outside (-1, 1) is refused by name."""
    best, _rows, calls = _decide(100.0, [("longer", 101.0, 50.0, 99.0)])
    assert calls == []
    exact = {"longer": 99.0}
    first = _planned(100.0, "tour")
    cs = [Candidate("longer", SimpleNamespace(name="longer", result="longer"), 101.0, 50.0)]  # type: ignore[arg-type]
    def plan_stages(ordering: Any) -> Any:
        return _planned(exact[ordering.name], ordering.name)

    best, _rows = plan_alternatives(first, "tour", cs, plan_stages, Budget(None), 1.0, lambda _m: None,
                                    min_gain=-0.02)
    assert best.sched.makespan == 99.0
    with pytest.raises(ProblemError, match="ordering.min_plan_gain"):
        OrderSettings(min_plan_gain=1.5)


def test_an_order_without_an_estimate_is_planned_when_its_bound_allows() -> None:
    """No estimate (the search did not run): the bound alone decides; a longer exact plan is not kept."""
    best, rows, calls = _decide(100.0, [("table", None, 95.0, 104.0)])
    assert calls == ["table"] and best.sched.makespan == 100.0 and rows[1]["makespan_s"] == 104.0


def test_the_time_limit_stops_exact_plans_and_is_recorded() -> None:
    """A spent budget: the order that could win is not planned; the row and the budget say so."""
    b = Budget(1.0, t0=time.perf_counter() - 5.0)
    _best, rows, calls = _decide(100.0, [("table", 90.0, 80.0, 85.0)], b)
    assert calls == [] and "time limit" in rows[1]["why"]
    assert b.skipped == ["exact plan of table"] and b.left() < 0


def test_budget_arithmetic(monkeypatch) -> None:
    """left() nets the finishing reserve; no limit leaves infinite time. The clock is held still, so a
    machine's stall between the lines cannot move the figures."""
    monkeypatch.setattr(time, "perf_counter", lambda: 1000.0)
    b = Budget(10.0, t0=998.0, reserve_s=3.0)
    assert b.left() == pytest.approx(5.0) and b.allows(4.0) and not b.allows(5.5)
    assert math.isinf(Budget(None).left()) and Budget(None).allows(1e9)
    with pytest.raises(ProblemError, match="--time-limit"):
        PlanSettings(time_limit_s=0.0)


def test_a_tight_time_limit_plans_the_first_order_only_and_says_so() -> None:
    """paper_sparse, optimized, with a 0.01 s limit: the tour is planned (and validated, as every
    plan), the search and the other orders are left out for the time limit, and the plan's
    diagnostics record the limit, what it skipped and where the time went."""
    pr = load_problem(PROBLEMS / "paper_sparse.toml")
    b = make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST, period=0.004), order=Order.OPTIMIZE,
                                   time_limit_s=0.01))
    o = b.plan.diagnostics.order
    assert o is not None and o.fixture_search is not None
    assert "time limit" in o.fixture_search["skipped"]
    budget = o.budget
    assert budget is not None and budget["time_limit_s"] == 0.01 and "the fixture-aware order search" in budget["skipped"]
    assert "first plan" in budget["timings_s"]["spent"]
    assert o.compared is not None and o.compared[0]["planned"] and o.compared[0]["kept"]
    assert [c["planned"] for c in o.compared[1:]] == [False] * (len(o.compared) - 1)
    assert all("time limit" in c["why"] or "cannot be shorter" in c["why"] for c in o.compared[1:])
    assert "fixture_order_s" not in (b.plan.diagnostics.stage_times_s or {})


def test_the_order_search_stops_at_its_deadline() -> None:
    """A deadline already past: the search estimates its start order only and says it stopped for
    the time limit (the table's order not estimated); with no deadline it scores its seeds too."""
    import dataclasses

    import numpy as np

    from coordplan.pipeline.fixture_order import robot_segments, search_order
    from coordplan.pipeline.order import FixtureSearchSettings, order_problem

    pr = load_problem(PROBLEMS / "paper_sparse.toml")
    ordering = order_problem(dataclasses.replace(pr, job=dataclasses.replace(pr.job, order=Order.OPTIMIZE)), Mode.FAST)
    segs = robot_segments(ordering.order, np.full(len(pr.job.holes), 3.0), np.array(ordering.costs.times))
    late = search_order(pr, ordering.order, segs, ordering.costs, PlanSettings().fixture,
                        FixtureSearchSettings(max_estimates=3), deadline=time.perf_counter())
    assert late.stopped == "time limit" and late.scored == 1 and late.table is None and late.best == late.start
    full = search_order(pr, ordering.order, segs, ordering.costs, PlanSettings().fixture,
                        FixtureSearchSettings(max_estimates=3))
    assert full.stopped != "time limit" and full.scored == 3 and full.table is not None
    # The start read from the plan (as make_plan passes it, issue 27): no estimate is timed before
    # the seeds, and a deadline 50 ms ahead still stops the search before its CP-SAT seeds (it once
    # ran them, 0.7-1.1 s, scoring 3 orders).
    for threads in (1, 2):
        t0 = time.perf_counter()
        given = search_order(pr, ordering.order, segs, ordering.costs, PlanSettings().fixture,
                             FixtureSearchSettings(max_estimates=3), deadline=t0 + 0.05, threads=threads,
                             start=full.start)
        assert given.stopped == "time limit" and given.scored == 1 and given.solved == 0  # no estimate ran
