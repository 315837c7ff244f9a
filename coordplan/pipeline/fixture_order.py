"""The fixture-aware order search (issue 15): a bounded local search over hole orders scored by an
estimate of the makespan that includes the fixture.

The sequencer (pipeline/order.py) minimises the robot's own transfers. Where the fixture sets the cycle
(few holes far apart, a support each, the robot waiting for the agents) that tour can be seconds
longer than an order that suits the agents. This search starts from the planned tour and scores
orders by the global fixture schedule's model (schedule/joint.py):

* the robot's segments of an order are estimated from the plan already made: each hole's stroke
  as planned (a stroke does not depend on the order), each transfer the planned one where the plan
  has that arc, else the order's transfer-cost matrix scaled by the planned / matrix ratio over
  the plan's own arcs;
* the support placement of that order (the placement program, as the plan runs it), then the
  model over every support (agents in turn), started from the incumbent's head and base pose of
  each support that holds the same holes (a beam search where that start breaks a pin rule).
  The **forward pass** of that start (:func:`forward_makespan`, the earliest times of one
  candidate per support) is the order's estimate during the search; **CP-SAT**
  (:func:`solve_makespan`, from the same start, so never worse) solves the tour's model (or
  the plan's own global schedule, which solved it with a 30 times longer limit, is read back:
  :func:`start_from_plan`), the table's order and its reverse (their supports hold other holes than the tour's, so they start
  from a beam search's choice, whose forward pass can be far above the optimum), and, after each
  local search, the ``finalists`` orders whose forward pass is within ``finalist_share`` of
  the best estimate. Either is a makespan of the model (a relaxation of the LP's for the goals
  chosen, as in the global schedule).

Why two tiers (issue 27): in 1 deterministic second CP-SAT returned its start unchanged on all 30
orders of a 25-hole random job and on 29 of 30 of paper_sparse's shuffled copy; the one it lowered
(50.0 -> 44.9 s, the order the search kept) had a forward pass equal to the incumbent's, so it is
a finalist. CP-SAT and its model's build were 55 % of an estimate's time.

The search: the tour, then the table's order and both reversed (side by side, each from the
tour's supports); then first-improvement local
search over 2-opt reversals and Or-opt moves (a run of 1 to ``max_run`` holes moved elsewhere),
tried in order of the robot's estimated tour time (cheapest first, ties by the move), an order
taken when its estimate is at least ``min_gain_s`` shorter. It stops at a local optimum or after
``max_estimates`` estimates; then the finalists, and when CP-SAT lowers one below the incumbent,
the local search goes on from it while estimates are left. CP-SAT runs on one worker with a fixed
seed and a deterministic limit, so the same input gives the same order. pipeline/assemble.py then
plans the best order exactly when its estimate says it is shorter (pipeline/alternatives.py) and
keeps the shortest real plan.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from coordplan.errors import CoordplanError
from coordplan.fixture import FixturePlan, lattice_for
from coordplan.fixture.planner import place_supports
from coordplan.fixture.settings import FixtureSettings
from coordplan.manipulator.waypoints import SegmentKind
from coordplan.pipeline.order import FixtureSearchSettings, in_order
from coordplan.pipeline.side_by_side import SideBySide
from coordplan.problem.job import Problem
from coordplan.schedule.joint import (
    TIME_UNIT_S,
    JointSettings,
    candidate_index,
    forward_makespan,
    joint_data,
    solve_makespan,
)
from coordplan.schedule.joint_data import JointMemo, relaxed_bound
from coordplan.schedule.timeplan import RobotSeg
from coordplan.sequence import CostMatrix

#: Estimates scored side by side in the local search [-] (assumption: the machine's 2 cores; the
#: second of each pair in a forked worker, pipeline/side_by_side.py).
ESTIMATES_AT_ONCE = 2
#: An estimate's status when it is the start's forward pass alone (no CP-SAT).
FORWARD = "forward pass"
#: An estimate's status when the model's relaxed bound rules the order out (no CP-SAT).
RULED_OUT = "cannot be shorter"


#: Wall seconds a CP-SAT deterministic second may take here [s/deterministic s] (measured, stop 39,
#: with probing and in-processing off: 3-4 on the hard models of random_25_s2's seed orders; an
#: over-estimate only stops the search earlier under a --time-limit).
WALL_PER_DETERMINISTIC_S = 4.0
#: An estimate's own Python beside its CP-SAT solve (the joint model's data, the placement) [s]
#: (measured, stop 39: a review's first batch of two seeds took 1.96 s at 0.15 deterministic s
#: each; two estimates hold the GIL one after the other).
ESTIMATE_PYTHON_S = 0.4


@dataclass(frozen=True)
class Estimate:
    """One order's estimated makespan.

    Attributes:
        order: Indices into the table's holes, in drilling order.
        makespan_s: The joint model's makespan [s], or None when the order was not scheduled.
        bound_s: CP-SAT's bound on that model's makespan [s] (None: not solved; it may be given
            where CP-SAT found no schedule within its limit).
        status: ``optimal``/``feasible`` (CP-SAT), or the one-line reason it was not scheduled.
        goals: Per support, the ids of the holes it holds -> (head x, y [mm], base pose index).
    """

    order: tuple[int, ...]
    makespan_s: float | None
    bound_s: float | None
    status: str
    goals: dict[frozenset[str], tuple[tuple[float, float], int]]


@dataclass(frozen=True)
class FixtureSearch:
    """What the search tried and found.

    Attributes:
        start: The estimate of the order it started from (the planned tour).
        best: The best estimate found.
        scored: Orders estimated [-].
        improvements: Orders taken during the search [-].
        stopped: Why it stopped: ``local optimum``, ``estimate limit`` or ``time limit``.
        trace: The orders taken, in turn: (how, estimate [s], orders scored when it was taken [-]).
        time_s: Wall time of the search [s].
        table: The estimate of the hole table's order (None: not estimated, the time limit came
            first).
        solved: Orders CP-SAT solved in the search (the start unless it was read from the plan,
            the seeds it did not rule out, the finalists) [-].
    """

    start: Estimate
    best: Estimate
    scored: int
    improvements: int
    stopped: str
    trace: tuple[tuple[str, float, int], ...]
    time_s: float
    table: Estimate | None = None
    solved: int = 0

    def summary(self, ids: Sequence[str], settings: FixtureSearchSettings) -> dict[str, Any]:
        """The plan's ``diagnostics.order.fixture_search`` block (times rounded to 1e-9 s)."""
        def r(x: float | None) -> float | None:
            return None if x is None else round(float(x), 9)

        return {"method": ("first-improvement 2-opt and Or-opt local search from the tour, scored by the "
                           "global fixture schedule's model (agents in turn) on the plan's stroke and transfer "
                           "times: a forward pass from the incumbent's supports for every order, CP-SAT for the "
                           "tour and for the orders whose forward pass is close to the best"),
                "start_order": [ids[i] for i in self.start.order], "start_estimate_s": r(self.start.makespan_s),
                "best_order": [ids[i] for i in self.best.order], "best_estimate_s": r(self.best.makespan_s),
                "best_model_bound_s": r(self.best.bound_s), "best_status": self.best.status,
                "table_order_estimate_s": r(self.table.makespan_s) if self.table is not None else None,
                "table_order_bound_s": r(self.table.bound_s) if self.table is not None else None,
                "orders_scored": self.scored, "orders_solved_by_cp_sat": self.solved,
                "improvements": self.improvements, "stopped": self.stopped,
                "taken": [{"move": how, "estimate_s": r(v), "orders_scored": k} for how, v, k in self.trace],
                "limits": {"max_estimates": settings.max_estimates,
                           "deterministic_time": settings.deterministic_time, "min_gain_s": settings.min_gain_s,
                           "finalists": settings.finalists, "finalist_share": settings.finalist_share},
                "search_time_s": self.time_s}


def robot_times(planned: Sequence[int], segments: Sequence[RobotSeg], costs: CostMatrix
                ) -> tuple[np.ndarray, np.ndarray]:
    """Each hole's stroke time and every arc's transfer time, estimated from one planned order.

    Args:
        planned: The planned order (indices into the table's holes).
        segments: That plan's robot segments in order (hole: index into ``planned``).
        costs: The transfer-cost matrix in the table's indexing (node 0 home, k + 1 hole k).

    Returns:
        (n,) stroke times [s] by table index; (n + 1, n + 1) transfer times [s], node 0 home: the
        planned time on the plan's own arcs, elsewhere the matrix times the planned / matrix ratio
        over those arcs.
    """
    n = costs.n_holes
    stroke = np.zeros(n)
    seen: dict[tuple[int, int], float] = {}
    node, acc = 0, 0.0
    for s in segments:
        if s.kind == SegmentKind.STROKE:
            h = planned[s.hole]
            seen[(node, h + 1)] = acc
            stroke[h] = s.duration
            node, acc = h + 1, 0.0
        else:
            acc += s.duration
    seen[(node, 0)] = acc
    model = sum(costs.times[a, b] for a, b in seen)
    ratio = sum(seen.values()) / model if model > 0 else 1.0
    arcs = np.array(costs.times) * ratio
    for (a, b), v in seen.items():
        arcs[a, b] = v
    return stroke, arcs


def robot_segments(order: Sequence[int], stroke: np.ndarray, arcs: np.ndarray) -> list[RobotSeg]:
    """The robot's estimated segments for ``order`` (hole: index into ``order``)."""
    segs = [RobotSeg(SegmentKind.HOME_MOVE, -1, float(arcs[0, order[0] + 1]))]
    for k, h in enumerate(order):
        segs.append(RobotSeg(SegmentKind.STROKE, k, float(stroke[h])))
        if k + 1 < len(order):
            segs.append(RobotSeg(SegmentKind.TRANSFER, k, float(arcs[h + 1, order[k + 1] + 1])))
        else:
            segs.append(RobotSeg(SegmentKind.HOME_MOVE, k, float(arcs[h + 1, 0])))
    return segs


def estimate(problem: Problem, order: tuple[int, ...], stroke: np.ndarray, arcs: np.ndarray,
             fixture: FixtureSettings, settings: FixtureSearchSettings, js: JointSettings,
             hint: dict[frozenset[str], tuple[tuple[float, float], int]] | None = None,
             memo: JointMemo | None = None, solve: bool = True, above: float | None = None) -> Estimate:
    """The joint model's makespan of ``order`` (module docstring); ``hint``: the incumbent's
    (head, pose) by the holes a support holds; ``memo``: the per-candidate data of earlier
    estimates of the same job (schedule/joint_data.py); ``solve``: CP-SAT from the start (else
    the start's forward pass alone, status ``forward pass``: an upper bound of the solved one);
    ``above``: the incumbent's estimate [s]: where the model's relaxed bound
    (schedule/joint_data.relaxed_bound) is already at or above it, CP-SAT is not run and the
    estimate is that bound alone (no makespan, status ``cannot be shorter``; issue 27)."""
    p = in_order(problem, order)
    try:
        placement = place_supports(p, fixture)
        data = joint_data(p, robot_segments(order, stroke, arcs), placement, fixture, js, memo=memo)
    except CoordplanError as exc:
        return Estimate(order, None, None, f"refused: {exc.one_line()}", {})
    if solve and above is not None:
        low = relaxed_bound(data)
        if low is not None and low * TIME_UNIT_S >= above:
            return Estimate(order, None, low * TIME_UNIT_S, f"{RULED_OUT} (the model's relaxed bound)", {})
    ids = [h.id for h in p.job.holes]
    keys = [frozenset(ids[i] for i in spec.holes) for spec in placement.supports]
    h0: list[int] | None = None
    if hint:
        h0 = []
        for key, cands in zip(keys, data.cands):
            want = hint.get(key)
            k = candidate_index(cands, want[0], want[1]) if want is not None else None
            h0.append(-1 if k is None else k)
    if solve:
        status, choice, value, bound = solve_makespan(data, h0, js, settings.deterministic_time, settings.start_width)
        how = status.value
    else:
        status, choice, value = forward_makespan(data, h0, settings.start_width)
        bound, how = None, FORWARD
    if value is None:
        return Estimate(order, None, bound, f"no schedule ({'CP-SAT' if solve else FORWARD}: {status.value})", {})
    goals = {key: ((float(data.cands[m][k].head[0]), float(data.cands[m][k].head[1])), int(data.cands[m][k].pose))
             for m, (key, k) in enumerate(zip(keys, choice))}
    return Estimate(order, value, bound, how, goals)


def neighbours(order: tuple[int, ...], arcs: np.ndarray, max_run: int) -> list[tuple[str, tuple[int, ...]]]:
    """Every 2-opt reversal and Or-opt move of ``order``, each distinct order once, cheapest robot
    tour on ``arcs`` first (ties: the move's place in the list, so deterministic)."""
    n = len(order)
    moves: list[tuple[str, tuple[int, ...]]] = []
    for i in range(n - 1):
        for j in range(i + 1, n):
            moves.append((f"2-opt: reverse positions {i + 1}-{j + 1}", order[:i] + order[i:j + 1][::-1] + order[j + 1:]))
    for run in range(1, max_run + 1):
        for i in range(n - run + 1):
            rest = order[:i] + order[i + run:]
            for p in range(len(rest) + 1):
                if p == i:
                    continue
                moves.append((f"Or-opt: move positions {i + 1}-{i + run} to {p + 1}", rest[:p] + order[i:i + run] + rest[p:]))
    seen = {order}
    out: list[tuple[float, int, str, tuple[int, ...]]] = []
    for k, (how, o) in enumerate(moves):
        if o in seen:
            continue
        seen.add(o)
        nodes = [0, *(h + 1 for h in o), 0]
        out.append((float(sum(arcs[a, b] for a, b in zip(nodes, nodes[1:]))), k, how, o))
    out.sort()
    return [(how, o) for _c, _k, how, o in out]


def plan_goals(problem: Problem, plan: FixturePlan) -> dict[frozenset[str], tuple[tuple[float, float], int]]:
    """A fixture plan's (head x, y [mm], base pose index) by the ids of the holes each support holds
    (``problem``: in the plan's order), the search's hint for the planned order."""
    lat = lattice_for(problem.workcell.bench)
    ids = [h.id for h in problem.job.holes]
    return {frozenset(ids[i] for i in s.holes): ((float(s.head[0]), float(s.head[1])), int(lat.index[s.base]))
            for s in plan.supports}


def start_from_plan(planned: tuple[int, ...], joint_info: dict[str, Any] | None, agents: int,
                    goals: dict[frozenset[str], tuple[tuple[float, float], int]]) -> Estimate | None:
    """The planned order's estimate from its own plan, when the plan's fixture schedule is the
    global one over every agent in turn (``joint_info``: the plan's ``fixture_schedule`` block;
    ``goals``: :func:`plan_goals` of its fixture plan): the joint model the search would solve for
    that order is the one the global schedule solved, from the same placement and robot times,
    with a larger CP-SAT limit (issue 27: one CP-SAT solve saved per search). None
    where the plan kept turn by turn or fewer agents: the search solves the start itself."""
    if not joint_info or joint_info.get("used") != "global" or joint_info.get("agents_in_turn") != agents:
        return None
    tried = [t for t in joint_info.get("tried", []) if t.get("agents_in_turn") == agents]
    value = tried[0].get("model_makespan_s") if tried else None
    if value is None:
        return None
    return Estimate(planned, float(value), tried[0].get("bound_s"), str(tried[0].get("status")), goals)


def search_order(problem: Problem, planned: tuple[int, ...], segments: Sequence[RobotSeg], costs: CostMatrix,
                 fixture: FixtureSettings, settings: FixtureSearchSettings = FixtureSearchSettings(),
                 js: JointSettings = JointSettings(),
                 hint: dict[frozenset[str], tuple[tuple[float, float], int]] | None = None,
                 deadline: float = math.inf, threads: int = ESTIMATES_AT_ONCE,
                 start: Estimate | None = None, memo: JointMemo | None = None) -> FixtureSearch:
    """The bounded fixture-aware local search from ``planned`` (module docstring).

    Args:
        problem: The job with its holes in the table's order.
        planned: The planned order (indices into the table's holes).
        segments: That plan's robot segments (hole: index into ``planned``).
        costs: The transfer-cost matrix in the table's indexing.
        fixture: The fixture planner's settings (placement, clearances).
        settings: The search's bounds.
        js: The joint model's settings (candidates, seed).
        hint: The planned order's supports (:func:`plan_goals`), CP-SAT's start for that order.
        deadline: ``time.perf_counter()`` by which the search ends (the plan's time limit,
            pipeline/budget.py): no estimate starts unless the average one so far fits before it.
        threads: Estimates run side by side [-] (PlanSettings.threads): with 2, the second of
            each pair in a worker forked at the first pair (pipeline/side_by_side.py), on a
            thread where no fork is possible. Where an estimate runs does not change it.
        start: The planned order's estimate when the plan already solved its joint model (the
            global schedule: :func:`start_from_plan`); None: CP-SAT solves it here.
        memo: The joint model's per-candidate data of the same job's plans so far (their global
            schedules); None: a new one. It changes no estimate (schedule/joint_data.py); under a
            time limit it can change how many orders fit before the deadline, as the machine's
            speed does.
    """
    t0 = time.perf_counter()
    stroke, arcs = robot_times(planned, segments, costs)
    scored: dict[tuple[int, ...], Estimate] = {}  # every order estimated, by its forward pass (the start: CP-SAT)
    solved: dict[tuple[int, ...], Estimate] = {}  # the orders CP-SAT solved
    # Every estimate's supports' candidates, kept across the orders (issue 27), from the plan's own
    # global schedules' where given.
    memo = memo if memo is not None else JointMemo()

    batch_s: list[float] = []  # wall time of each batch of estimates side by side [s]

    given = start is not None  # the start read from the plan: no estimate timed yet

    def out_of_time() -> bool:
        # The next step's cost: the longest batch so far (a batch of two can take longer than the
        # average estimate), else the average estimate; before any, where the start was read from
        # the plan, a CP-SAT limit's worth of seconds (WALL_PER_DETERMINISTIC_S).
        if batch_s:
            each = max(batch_s)
        elif given:
            each = max(1, threads) * (settings.deterministic_time * WALL_PER_DETERMINISTIC_S + ESTIMATE_PYTHON_S)
        else:
            each = (time.perf_counter() - t0) / max(len(scored), 1)
        return time.perf_counter() + each > deadline

    def one(order: tuple[int, ...], goals: dict[frozenset[str], tuple[tuple[float, float], int]], by_cp_sat: bool,
            above: float | None) -> Estimate:
        return estimate(problem, order, stroke, arcs, fixture, settings, js, goals, memo, by_cp_sat, above)

    # Both cores: the first estimate of a batch here, the second in a worker forked at the first
    # batch (pipeline/side_by_side.py: an estimate is mostly Python, which two threads run one
    # after the other); threads where no fork is possible (CP-SAT frees the GIL while it solves).
    side = SideBySide(one, threads)

    def run(orders: list[tuple[int, ...]], hints: list[Estimate], solve: bool | list[bool],
            above: float | None = None) -> list[Estimate]:
        # The batch is fixed by the list's order, and the first improvement in that order is
        # taken, so the result does not depend on which estimate finishes first. ``solve``:
        # CP-SAT for every order, or per order; ``above``: estimate()'s.
        solves = solve if isinstance(solve, list) else [solve] * len(orders)
        tb = time.perf_counter()
        found = side.map([(o, h.goals, b, above) for o, h, b in zip(orders, hints, solves)])
        batch_s.append(time.perf_counter() - tb)
        return found

    def better(e: Estimate | None, than: Estimate) -> bool:
        return e is not None and e.makespan_s is not None and (
            than.makespan_s is None or e.makespan_s < than.makespan_s - settings.min_gain_s)

    with side:  # an error or an interrupt kills the worker rather than waits for it (SideBySide.__exit__)
        if start is None:
            start = estimate(problem, planned, stroke, arcs, fixture, settings, js, hint, memo)
        scored[planned] = solved[planned] = start
        cur = start
        trace: list[tuple[str, float, int]] = []
        table = tuple(range(len(planned)))
        # The seeds far from the tour (the table's order and its reverse: their supports hold other
        # holes, so the incumbent's supports do not start them and the forward pass of a beam search's
        # start can be far above the model's optimum) are solved by CP-SAT; the tour reversed keeps
        # the tour's supports. Each is estimated from the start's supports (issue 27: so that they can
        # run side by side) and taken, when better, in the order below.
        seeds: list[tuple[str, tuple[int, ...], bool]] = []
        for how, seed, solve in (("the table's order", table, True), ("the tour reversed", planned[::-1], False),
                                 ("the table's order reversed", table[::-1], True)):
            if seed not in scored and seed not in (o for _h, o, _s in seeds):
                seeds.append((how, seed, solve))
        seeds = seeds[:max(settings.max_estimates - len(scored), 0)]
        # CP-SAT's seeds first, so that two cores solve them side by side; a batch of ``threads`` at a
        # time, each only while the time limit allows it.
        seeds.sort(key=lambda sd: not sd[2])
        for k in range(0, len(seeds), max(threads, 1)):
            if out_of_time():
                break
            chunk = seeds[k:k + max(threads, 1)]
            # (CP-SAT only where the model's relaxed bound leaves the seed a chance against the start)
            found = run([o for _h, o, _s in chunk], [start] * len(chunk), [b for _h, _o, b in chunk], start.makespan_s)
            for (how, seed, solve), e in zip(chunk, found):
                scored[seed] = e
                if solve and not e.status.startswith(RULED_OUT):
                    solved[seed] = e
                if better(e, cur):
                    assert e.makespan_s is not None
                    cur = e
                    trace.append((how, e.makespan_s, len(scored)))
        stopped = "estimate limit"
        while True:
            # Local search on forward passes, first improvement.
            while len(scored) < settings.max_estimates:
                if out_of_time():
                    stopped = "time limit"
                    break
                todo = [(how, o) for how, o in neighbours(cur.order, arcs, settings.max_run) if o not in scored]
                taken = False
                for k in range(0, len(todo), threads):
                    if len(scored) >= settings.max_estimates:
                        break
                    if out_of_time():
                        stopped = "time limit"
                        break
                    batch = todo[k:k + min(threads, settings.max_estimates - len(scored))]
                    orders = [o for _how, o in batch]
                    found = run(orders, [cur] * len(orders), False)
                    scored.update(zip(orders, found))
                    for (how, _o), e in zip(batch, found):
                        if better(e, cur):
                            assert e.makespan_s is not None
                            cur = e
                            trace.append((how, e.makespan_s, len(scored)))
                            taken = True
                            break
                    if taken:
                        break
                else:
                    stopped = "local optimum"
                    break
                if not taken and stopped == "time limit":
                    break
            if stopped == "time limit":
                break
            # The finalists: CP-SAT on the orders whose forward pass is close to the best estimate
            # (it can only lower an estimate), closest first; the best of them is taken.
            if cur.makespan_s is None:  # no order estimated at all (every one refused): nothing is close
                break
            near = sorted((e.makespan_s, k, o) for k, (o, e) in enumerate(scored.items())
                          if o not in solved and e.makespan_s is not None
                          and e.makespan_s <= cur.makespan_s * (1 + settings.finalist_share))[:settings.finalists]
            improved = False
            for k in range(0, len(near), threads):
                if out_of_time():
                    stopped = "time limit"
                    break
                orders = [o for _v, _k, o in near[k:k + threads]]
                found = run(orders, [scored[o] for o in orders], True)
                solved.update(zip(orders, found))
                for o, e in zip(orders, found):
                    if e.makespan_s is not None:
                        scored[o] = e
                    if better(e, cur):
                        assert e.makespan_s is not None
                        cur = e
                        improved = True
                        trace.append(("CP-SAT on a close order", e.makespan_s, len(scored)))
            if not improved or stopped == "time limit" or len(scored) >= settings.max_estimates:
                break
    # (the start stays in ``solved``, so that it is never a finalist, but a start read from the plan
    # was not solved by this search)
    return FixtureSearch(start, cur, len(scored), len(trace), stopped, tuple(trace), time.perf_counter() - t0,
                         scored.get(table), len(solved) - int(given))


__all__ = ["Estimate", "FixtureSearch", "estimate", "in_order", "neighbours",
           "plan_goals", "robot_segments", "robot_times", "search_order", "start_from_plan"]
