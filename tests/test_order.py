"""Hole order (issue 15): keep means keep, optimize recovers a good order from a shuffled table,
the same input gives the same plan, and the reported bound is a bound."""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path

import plans
import pytest
from conftest import PROBLEMS, WORKCELL

from coordplan.pipeline import PlanSettings, make_plan
from coordplan.planfile.bounds import named_bounds
from coordplan.planfile.io import split_timings
from coordplan.planfile.model import PlanFile
from coordplan.problem import Hole, Job, Order, Problem, load_problem, load_workcell
from coordplan.timing import Mode, TimingSettings
from coordplan.validator.common import as_plan_file

#: A shuffled grid's optimized makespan within this of the serpentine's (issue target: 2 %) [-].
SERPENTINE_REL = 0.02


def _grid(nx: int, ny: int, pitch: float, x0: float, y0: float) -> list[Hole]:
    out = []
    for j in range(ny):
        xs = range(nx) if j % 2 == 0 else reversed(range(nx))
        out += [Hole(f"G{j}_{i}", x0 + i * pitch, y0 + j * pitch) for i in xs]
    return out


def _plan(problem: Problem, mode: Mode = Mode.FAST) -> dict:
    plan, _ = split_timings(make_plan(problem, PlanSettings(timing=TimingSettings(mode=mode))).plan)
    return plan


def test_keep_keeps_the_table_order() -> None:
    pr = plans.problem("paper_sparse")
    assert pr.job.order == Order.KEEP  # the paper's jobs say so in their files
    plan = plans.plan_dict("paper_sparse")  # fast mode, shared (tests/plans.py)
    assert [h["id"] for h in plan["holes"]] == [h.id for h in pr.job.holes]
    starts = [h["drill_start_s"] for h in plan["holes"]]
    assert starts == sorted(starts)
    assert plan["diagnostics"]["order"]["order"] == "keep"


@pytest.mark.parametrize("mode", [Mode.FAST, Mode.PAPER], ids=lambda m: m.value)
def test_a_shuffled_grid_recovers_its_serpentine(mode: Mode) -> None:
    """A 3 x 4 grid at 50 mm, shuffled: the optimized plan is within 2 % of the serpentine's
    makespan, and the lower bound is below both."""
    wc = load_workcell(WORKCELL)
    holes = _grid(4, 3, 50.0, 1150.0, 1150.0)
    serp = _plan(Problem(wc, Job("serpentine", tuple(holes), order=Order.KEEP)), mode)
    shuffled = holes[:]
    random.Random(5).shuffle(shuffled)
    opt = _plan(Problem(wc, Job("shuffled", tuple(shuffled), order=Order.OPTIMIZE)), mode)
    assert opt["makespan_s"] <= serp["makespan_s"] * (1 + SERPENTINE_REL), (opt["makespan_s"], serp["makespan_s"])
    for p in (opt, serp):
        assert p["diagnostics"]["lower_bound_s"] <= p["makespan_s"] + 1e-9
        # Each named bound holds where it says: the problem-wide one below both orders' makespans,
        # the scoped one (this order only) below its own plan's.
        typed = as_plan_file(p)
        assert isinstance(typed, PlanFile), typed
        bounds = {b.scope: b for b in named_bounds(typed)}
        assert bounds["problem-wide"].bound_s <= min(opt["makespan_s"], serp["makespan_s"]) + 1e-9
        if "scoped" in bounds:
            assert bounds["scoped"].bound_s <= p["makespan_s"] + 1e-9
    assert opt["diagnostics"]["order"]["order"] == "optimize"
    assert sorted(opt["diagnostics"]["order"]["drilled_order"]) == sorted(h.id for h in holes)


def test_same_input_same_plan_bytes(tmp_path: Path) -> None:
    """An optimize job planned twice in separate processes gives byte-identical plan.json."""
    job = tmp_path / "job.toml"
    holes = _grid(3, 2, 45.0, 1200.0, 1100.0)
    random.Random(3).shuffle(holes)
    job.write_text(f'name = "j"\nworkcell = "{WORKCELL}"\norder = "optimize"\n' + "".join(
        f'[[holes]]\nid = "{h.id}"\nx_mm = {h.x}\ny_mm = {h.y}\n' for h in holes))
    outs = []
    for k in range(2):
        d = tmp_path / f"o{k}"
        r = subprocess.run([sys.executable, "-m", "coordplan", "plan", str(job), "--out", str(d), "--quiet",
                            "--time-limit", "none"],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        outs.append((d / "plan.json").read_bytes())
    assert outs[0] == outs[1]
    plan = json.loads(outs[0])
    assert plan["diagnostics"]["order"]["order"] == "optimize"


def test_a_bad_order_key_is_refused(tmp_path: Path) -> None:
    from coordplan.errors import ProblemError

    job = tmp_path / "job.toml"
    job.write_text(f'name = "j"\nworkcell = "{WORKCELL}"\norder = "random"\n[[holes]]\nid = "A"\nx_mm = 1200.0\n'
                   'y_mm = 1100.0\n')
    with pytest.raises(ProblemError, match=r"order = 'random': must be 'keep' or 'optimize'"):
        load_problem(job)


def test_a_refused_order_falls_back_to_the_next(monkeypatch) -> None:
    """When the fixture cannot follow the optimised (clustered) order, make_plan plans the tour
    without clusters, then the table's order, and records why each earlier order was refused; when
    none plans, the first order's refusal is the one raised."""
    from coordplan.errors import InfeasibleError
    from coordplan.fixture import plan_fixture as real
    from coordplan.pipeline import assemble
    from coordplan.validator import validate_plan

    pr = load_problem(PROBLEMS / "paper_sparse.toml")
    calls: list[tuple[str, ...]] = []

    def refuse_first(problem, settings, **kw):  # noqa: ANN001, ANN003, ANN202
        calls.append(tuple(h.id for h in problem.job.holes))
        if len(calls) == 1:
            raise InfeasibleError(f"support for hole {problem.job.holes[0].id}: injected", culprits=["P1"])
        return real(problem, settings, **kw)

    monkeypatch.setattr(assemble, "plan_fixture", refuse_first)
    # Turn by turn only: with the global schedule, a turn-by-turn refusal is planned by the joint
    # model instead (test_joint_schedule.py).
    b = make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST), order=Order.OPTIMIZE, schedule="turn"))
    plan, _ = split_timings(b.plan)
    assert validate_plan(plan) == []
    refused = plan["diagnostics"]["order"]["refused_orders"]
    assert len(refused) == 1 and "clusters" in refused[0] and "injected" in refused[0]
    assert len(calls) == 2 and calls[0] != calls[1]  # the second order differs from the first
    assert [h["id"] for h in plan["holes"]] == list(calls[1])

    def refuse_all(problem, settings, **kw):  # noqa: ANN001, ANN003, ANN202
        calls.append(tuple(h.id for h in problem.job.holes))
        raise InfeasibleError(f"support for hole {problem.job.holes[0].id}: injected {len(calls)}")

    calls.clear()
    monkeypatch.setattr(assemble, "plan_fixture", refuse_all)
    with pytest.raises(InfeasibleError, match="injected 1$"):
        make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST), order=Order.OPTIMIZE, schedule="turn"))
    assert len(calls) >= 2  # every distinct order was tried


def test_optimize_is_never_worse_than_the_table_order() -> None:
    """paper_sparse, where the fixture sets the cycle: the sequenced tour plans 58.1 s and the table's
    order 51.5 s. An ``optimize`` plan compares both, and the fixture-aware search's order too, and
    keeps the shortest, saying so."""
    from coordplan.api import Plan, plan

    opt = plan(PROBLEMS / "paper_sparse.toml", mode="fast", order="optimize", time_limit_s=None)
    # The table's order: paper_sparse.toml says order = "keep", so its shared fast plan is the
    # plan of plan(..., order="keep", time_limit_s=None) (tests/plans.py).
    assert plans.problem("paper_sparse").job.order == Order.KEEP
    keep = Plan(plans.model("paper_sparse"))
    o = opt.model.diagnostics.order
    assert o is not None and o.compared is not None and o.fixture_search is not None
    assert opt.makespan_s <= keep.makespan_s + 1e-6
    # The tour first, then the table's and the searched order, each planned or said why not
    # (issue 27: only what can still win is planned exactly).
    assert o.order == "optimize" and o.compared[0]["planned"] and len(o.compared) >= 2
    assert all(c["planned"] == ("makespan_s" in c or "refused" in c) for c in o.compared)
    assert all(c["planned"] or c["why"] for c in o.compared)
    assert min(c["makespan_s"] for c in o.compared if "makespan_s" in c) == pytest.approx(opt.makespan_s, abs=1e-9)
    assert [c["makespan_s"] for c in o.compared if c["kept"]] == [pytest.approx(opt.makespan_s, abs=1e-9)]
    assert o.fixture_search["kept"] == (o.drilled_order == o.fixture_search["best_order"])
    assert opt.validate() == []
