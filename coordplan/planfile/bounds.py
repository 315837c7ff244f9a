"""The lower bounds a plan file carries, each named by what it is valid for.

A plan holds up to two bounds on its makespan, of different reach:

- **problem-wide** (``diagnostics.order.robot_alone_bound_s``): the robot alone, every stroke plus
  the 1-tree bound of the transfers over any order of the holes (in fast mode: between the plan's
  own approach configurations); no plan of the job in any order is shorter;
- **scoped** (``diagnostics.time_plan.fixture_schedule.bound_s``): the joint CP-SAT model's best
  bound, valid only for this hole order, these head candidates and agents taking supports in turn.

``diagnostics.lower_bound_s`` is the higher of the two (what the plan is proven against in its
scope). A reader that shows one gap without its scope lets a user read "optimal" where only the
scoped model is closed; the CLI's summary and the report show both, each named.
"""

from __future__ import annotations

from dataclasses import dataclass

from coordplan.planfile.model import PlanFile


@dataclass(frozen=True)
class NamedBound:
    """A lower bound on the makespan and what it holds for.

    Attributes:
        scope: ``problem-wide`` or ``scoped``.
        bound_s: The bound [s].
        gap: (makespan - bound) / makespan [-].
        holds_for: What the bound is valid for, in words.
    """

    scope: str
    bound_s: float
    gap: float
    holds_for: str


def named_bounds(plan: PlanFile) -> list[NamedBound]:
    """The plan's problem-wide bound, then its scoped one where it has them (each at most once)."""
    out: list[NamedBound] = []
    span = plan.makespan_s
    d = plan.diagnostics
    order = d.order
    if order is not None and order.robot_alone_bound_s is not None:
        where = ("between the plan's approach configurations" if order.cost_kind not in (None, "distance")
                 else "at the tool feed")
        out.append(NamedBound("problem-wide", order.robot_alone_bound_s, _gap(span, order.robot_alone_bound_s),
                              f"the robot alone, any hole order (transfers {where})"))
    fs = d.time_plan.fixture_schedule
    if fs is not None and fs.bound_s is not None:
        out.append(NamedBound("scoped", fs.bound_s, _gap(span, fs.bound_s),
                              fs.bound_scope or "this hole order, these head candidates, agents in turn"))
    return out


def bounds_line(plan: PlanFile) -> str:
    """One line for a terminal: every named bound with its gap, or that the plan has none."""
    parts = [f">= {b.bound_s:.2f} s {b.scope} ({b.holds_for}; gap {100 * b.gap:.1f} %)" for b in named_bounds(plan)]
    return "makespan " + "; ".join(parts) if parts else "no lower bound recorded"


def _gap(makespan: float, bound: float) -> float:
    return (makespan - bound) / makespan if makespan > 0 else 0.0
