"""The global fixture schedule: every support's head and base pose chosen together with the time
plan, for the makespan (CP-SAT, OR-Tools).

The turn-by-turn planner (fixture/planner.py) picks each support's base pose when its turn comes,
looking one support ahead; the LP then times what it picked. Here one model sees them all:

Decisions, per support m (the placement program's supports, in the hole order): which candidate it
is held from, a candidate being one of the placement's head positions for that block of holes
(its best and its kept alternatives) with one base pose that reaches it (the program's reading of
Eq. 6-8 on an empty bench, docs/fixture.md). Agents take the supports in turn (support m: agent m
mod n), so the supports held around the same time are the n - 1 before and after.

Times (integer milliseconds, every duration rounded down, so the model is a relaxation of the
plan the LP times): the robot's strokes in order with its own transfer times between them; a
support engaged before its first stroke and released after its last; an agent's move from its
previous support: release, park, the base's steps (the exact shortest path on an empty bench,
Dijkstra by duration) or, on the same pose, the PKM's turn (the smaller angle), approach, engage;
base steps of different agents one after the other in support order (as the LP orders them);
poses of supports held around the same time share no pin; two such supports whose heads are closer
than the head separation, or whose bodies would meet (fixture/bodies.py), held one after the
other; a head never under a hole while it is drilled. Objective: the makespan, then the total
base-step time at that makespan.

What it leaves to the exact re-check (fixture planner with these goals, SARSA and Dijkstra with the
other agents' pins blocked, then the LP with every constraint): paths longer because a pin is
taken, a PKM turn the long way round. The re-checked plan is kept only when it is shorter than the
turn-by-turn one (pipeline/assemble.py).

Scale: up to ``JointSettings.exact_supports`` supports one model over all of them; above, windows
of ``window`` supports slide over the sequence (``overlap`` re-decided in the next window), each
window a model with the supports before it fixed (a rolling horizon). CP-SAT runs on one worker
with a deterministic time limit and a fixed seed, so the same input gives the same plan.

The bound: CP-SAT's best bound of the one-model case is a valid lower bound on the makespan of any
plan in this hole order, from these supports' candidates, with agents in turn (every duration and
constraint of the model is a relaxation of the plan's). Windows give no bound.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from coordplan.fixture.settings import FixtureSettings
from coordplan.problem.job import Problem
from coordplan.schedule import cpsat
from coordplan.schedule.joint_data import (
    TIME_UNIT_S,
    JointData,
    JointMemo,
    JointSettings,
    candidate_index,
    choice_is_legal,
    evaluate,
    forward_state,
    joint_data,
    start_choice,
)
from coordplan.schedule.timeplan import RobotSeg
from coordplan.status import Status

if TYPE_CHECKING:
    from coordplan.fixture.placement import PlacementResult


@dataclass(frozen=True)
class JointResult:
    """What the global schedule chose.

    Attributes:
        status: OPTIMAL (the one model proved optimal), FEASIBLE (a solution; windows or limit),
            INFEASIBLE (no candidate choice keeps the pins apart), or ERROR.
        goals: Per support: (head position [mm], base pose index, cup yaw [rad]), or empty.
        model_makespan_s: The model's makespan [s] (a relaxation of the LP's for these goals).
        bound_s: A valid lower bound (one model only), else None [s].
        find_ties: One model only (else None): other choices to plan exactly beside the answer,
            at most ``JointSettings.ties``, distinct. Proved optimal: the answer of the solve
            with CP-SAT's own probing from the same start (a tie where it reaches the optimum in
            its limit; short of it, up to two, kept only where the model puts them before the
            answer's exact makespan, the argument [s], since the model is a relaxation), then
            ties at the same model makespan (the base-stepping solve's earlier solutions, which
            step more, the newest first, and the first solve's; then more by no-good
            constraints, stepping no more than the answer). Not proved: the first solve's
            answer, where a later solve gave another. Called only when they may plan shorter.
        method: How it was solved (for the plan's diagnostics).
        windows: Number of models solved.
        solve_time_s: Seconds in CP-SAT; build_time_s: seconds building the data and models.
    """

    status: Status
    goals: list[tuple[np.ndarray, int, float]]
    model_makespan_s: float
    bound_s: float | None
    method: str
    windows: int
    solve_time_s: float
    build_time_s: float
    candidates: list[int] = field(default_factory=list)
    find_ties: Callable[[float], list[list[tuple[np.ndarray, int, float]]]] | None = None


def _build(data: JointData, lo: int, hi: int, prefix: list[int], hint: list[int] | None,
           objective_bound: int | None = None) -> tuple[Any, list[Any], Any, Any, list[Any]]:  # (model, P, T, loco, E)
    """The CP-SAT model over supports [lo, hi); the supports before ``lo`` take ``prefix``'s
    candidates and enter as constants (their earliest times, :func:`forward_state`)."""
    from ortools.sat.python import cp_model

    n = data.agents
    rp, ae = data.free
    md = cp_model.CpModel()
    pre = forward_state(data, prefix, lo)
    horizon = pre.robot_end + sum(lead + dur for row in data.strokes[lo:hi] for lead, dur in row) + data.tail
    horizon += sum(int(data.move[m].max()) if m in data.move else 0 for m in range(lo, hi))
    horizon += (hi - lo) * 2 * (rp + ae) + data.first + pre.chain + 1
    # Every time's upper bound. Too small would cut feasible schedules (and make the bound wrong),
    # so twice the sum of every wait a support can add: loose bounds cost CP-SAT little.
    horizon *= 2
    P: dict[int, Any] = {m: prefix[m] for m in range(lo)}
    R: dict[int, Any] = {m: pre.R[m] for m in range(lo)}
    for m in range(lo, hi):
        P[m] = md.new_int_var(0, len(data.cands[m]) - 1, f"P{m}")
        R[m] = md.new_int_var(0, horizon, f"R{m}")
    E = {m: md.new_int_var(0, horizon, f"E{m}") for m in range(lo, hi)}
    S = {m: [md.new_int_var(0, horizon, f"S{m}_{i}") for i in range(len(data.strokes[m]))] for m in range(lo, hi)}

    def end(w: tuple[int, int]) -> Any:
        return pre.end[w] if w[0] < lo else S[w[0]][w[1]] + data.strokes[w[0]][w[1]][1]

    def table(vars_: list[Any], tuples: np.ndarray) -> None:
        """Allowed tuples over ``vars_`` (one row each), constants (prefix candidates) filtered
        out; the distinct rows in sorted order (as ``sorted(set(...))``, by numpy: issue 27)."""
        keep = [i for i, v in enumerate(vars_) if not isinstance(v, int)]
        ok = np.ones(len(tuples), dtype=bool)
        for i, v in enumerate(vars_):
            if isinstance(v, int):
                ok &= tuples[:, i] == v
        rows = tuples[ok][:, keep]
        rows = np.unique(rows, axis=0) if len(rows) else rows
        md.add_allowed_assignments([vars_[i] for i in keep], [tuple(r) for r in rows.tolist()])

    def chose(m: int, k: int) -> Any:
        """True when support m takes candidate k (a literal; constant for the prefix)."""
        b = md.new_bool_var(f"c{m}_{k}")
        md.add(P[m] == k).only_enforce_if(b)
        md.add(P[m] != k).only_enforce_if(b.negated())
        return b

    hints: list[tuple[Any, int]] = []
    full_choice = list(prefix[:lo]) + list(hint[lo:hi]) if hint is not None else []
    full = forward_state(data, full_choice, hi) if hint is not None and choice_is_legal(data, full_choice, hi) else None
    loco = []
    chain_prev: Any = pre.chain if lo > 0 else None
    prev_end: Any = pre.robot_end
    for m in range(lo, hi):
        for i, (lead, dur) in enumerate(data.strokes[m]):
            md.add(S[m][i] >= prev_end + lead)
            prev_end = S[m][i] + dur
        md.add(S[m][0] >= E[m])
        md.add(R[m] >= S[m][-1] + data.strokes[m][-1][1])
        if full is not None:
            hints += [(P[m], full_choice[m]), (E[m], full.E[m]), (R[m], full.R[m])]
            hints += list(zip(S[m], full.S[m]))
        if m < n:
            md.add(E[m] >= data.first)
            continue
        mv = md.new_int_var(0, int(data.move[m].max()), f"mv{m}")
        st = md.new_int_var(0, int(data.steps[m].max()), f"st{m}")
        moving = md.new_bool_var(f"moving{m}")
        I, J = np.nonzero(data.move[m] >= 0)
        sm = data.steps[m][I, J].astype(np.int64)
        table([P[m - n], P[m], mv, st, moving],
              np.column_stack([I, J, data.move[m][I, J].astype(np.int64), sm, (sm > 0).astype(np.int64)]))
        md.add(E[m] >= R[m - n] + mv)
        ss = md.new_int_var(0, horizon, f"ss{m}")
        md.add(ss >= R[m - n] + rp)
        md.add(E[m] >= ss + st + ae)
        chain = md.new_int_var(0, horizon, f"chain{m}")
        if chain_prev is not None:
            md.add(ss >= chain_prev).only_enforce_if(moving)
            md.add(chain >= chain_prev)
        md.add(chain >= ss + st).only_enforce_if(moving)
        chain_prev = chain
        loco.append(st)
        if full is not None:
            i0, j0 = full_choice[m - n], full_choice[m]
            hints += [(mv, int(data.move[m][i0, j0])), (st, int(data.steps[m][i0, j0])),
                      (moving, int(data.steps[m][i0, j0] > 0)), (ss, full.ss[m]), (chain, full.chains[m])]
    for (s, t), Pn in data.pins.items():
        if t < lo or t >= hi:
            continue
        Fm = data.meet[(s, t)]
        f = md.new_bool_var(f"f{s}_{t}")
        I, J = np.nonzero(~Pn)
        table([P[s], P[t], f], np.column_stack([I, J, Fm[I, J].astype(np.int64)]))
        md.add(E[t] >= R[s] + rp + ae).only_enforce_if(f)
        if full is not None:
            hints.append((f, int(Fm[full_choice[s], full_choice[t]])))
    for s in range(lo):  # a prefix head under a hole of the window: its strokes wait
        for t, i in data.under_after[s][prefix[s]]:
            if lo <= t < hi:
                md.add(S[t][i] >= pre.R[s] + rp)
    for m in range(lo, hi):
        for k in range(len(data.cands[m])):
            ub = data.under_before[m][k]
            ua = [w for w in data.under_after[m][k] if w[0] < hi]
            if not ub and not ua:
                continue
            b = chose(m, k)
            if full is not None:
                hints.append((b, int(full_choice[m] == k)))
            for w in ub:
                md.add(E[m] >= end(w) + ae).only_enforce_if(b)
            for t, i in ua:
                md.add(S[t][i] >= R[m] + rp).only_enforce_if(b)
    T = md.new_int_var(0, horizon, "T")
    md.add(T >= R[hi - 1] + (data.tail if hi == len(data.cands) else 0))
    if full is not None:
        hints.append((T, full.R[hi - 1] + (data.tail if hi == len(data.cands) else 0)))
        for var, val in hints:
            md.add_hint(var, val)
    elif hint is not None:
        for m in range(lo, hi):
            md.add_hint(P[m], hint[m])
    if objective_bound is not None:
        md.add(T <= objective_bound)
    return md, [P[m] for m in range(lo, hi)], T, loco, [E[m] for m in range(lo, hi)]


def first_choice(data: JointData, prefer: list[int] | None, width: int) -> list[int] | None:
    """The start :func:`solve_makespan` gives CP-SAT: ``prefer`` when it is a legal choice (one
    candidate per support, pins apart, every move possible), else :func:`start_choice`'s beam."""
    if prefer is not None and min(prefer, default=-1) >= 0 and evaluate(data, prefer) is not None:
        return list(prefer)
    return start_choice(data, prefer, width)


def forward_makespan(data: JointData, prefer: list[int] | None, width: int
                     ) -> tuple[Status, list[int], float | None]:
    """The model's makespan of :func:`first_choice`'s start, by a forward pass alone (no CP-SAT):
    the fixture-aware order search's cheap estimate of an order, an upper bound of what
    :func:`solve_makespan` returns for the same data and start (CP-SAT starts from it and only
    improves on it).

    Returns:
        Status (FEASIBLE, or INFEASIBLE when no legal start was found), the choice and the
        model's makespan [s] (None when infeasible).
    """
    if not data.cands or min(len(c) for c in data.cands) == 0:
        return Status.INFEASIBLE, [], None
    start = first_choice(data, prefer, width)
    value = evaluate(data, start) if start is not None else None
    if start is None or value is None:
        return Status.INFEASIBLE, [], None
    return Status.FEASIBLE, start, value * TIME_UNIT_S


def _solve_end(data: JointData, lo: int, hi: int, prefix: list[int], hint: list[int] | None, js: JointSettings,
               limit: float, probing: bool = False, optimum: int | None = None
               ) -> tuple[Any, list[int] | None, int | None, float]:
    """Minimise the end of supports [lo, hi) (the makespan for the one model) from ``hint``, with
    probing and in-processing off (``js``'s) or, with ``probing``, CP-SAT's own.

    ``optimum``: the end already proved optimal by another solve of the same model [ms units], or
    None. The search stops at its first solution that reaches it: a minimisation only reports
    solutions that improve on the last, so none after that one could be reported, and the answer
    is the one the whole limit would give, without the search for a proof (stop 50: r675 of the
    1000-job run, 30 holes, spent 107 of its 120 s there).

    Returns:
        CP-SAT's status (FEASIBLE or OPTIMAL when stopped at ``optimum``), the choice over [lo, hi)
        (None when it found none), the end [ms units] and CP-SAT's best bound.
    """
    from ortools.sat.python import cp_model

    params = _probed(js) if probing else js
    md, P, T, _loco, _E = _build(data, lo, hi, prefix, hint)
    md.minimize(T)
    solver, st = cpsat.solve(md, params, limit, None if optimum is None else cpsat.StopAt(T, optimum).callback)
    if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return st, [int(solver.value(p)) for p in P], int(solver.value(T)), float(solver.best_objective_bound)
    return st, None, None, float(solver.best_objective_bound)


def _probed(js: JointSettings) -> JointSettings:
    """``js`` with CP-SAT's own probing and in-processing (its defaults: the solve before stop 39)."""
    return dataclasses.replace(js, probing_level=2, inprocessing=True)


def _distinct(choices: list[list[int]], exclude: list[int]) -> list[list[int]]:
    """``choices`` without repeats and without ``exclude``, in order."""
    seen, out = {tuple(exclude)}, []
    for c in choices:
        if tuple(c) not in seen:
            seen.add(tuple(c))
            out.append(c)
    return out


def _least_stepping(data: JointData, choice: list[int], T1: int, js: JointSettings, limit: float,
                    found: cpsat.Choices | None = None) -> list[int] | None:
    """The least base stepping at model makespan T1 or less, from ``choice`` (None when there are
    no base steps to choose or CP-SAT found no solution; ``found`` collects its solutions)."""
    from ortools.sat.python import cp_model

    md, P, _T, loco, _E = _build(data, 0, len(data.cands), [], choice, objective_bound=T1)
    if not loco:
        return None
    md.minimize(sum(loco))
    if found is not None:
        found.bind(P)
    solver, st = cpsat.solve(md, js, limit, None if found is None else found.callback)
    return [int(solver.value(p)) for p in P] if st in (cp_model.OPTIMAL, cp_model.FEASIBLE) else None


def _probed_answers(data: JointData, hint: list[int] | None, js: JointSettings, optimum: int,
                    shorter_than_s: float) -> list[list[int]]:
    """The one model's answer with CP-SAT's own probing and in-processing (the schedule as it was
    before stop 39's quick solve): the makespan from ``hint`` in ``js.probed_tie_deterministic_time``,
    stopped at the first solution that reaches ``optimum`` (the quick solve's proved optimum [ms
    units]: what any longer limit would give, :func:`_solve_end`), then the least base stepping at
    its choice's model makespan (:func:`evaluate`'s forward pass; at the optimum, the optimum) in
    ``js.deterministic_time / 2``, with the quick settings (stop 41: with probing, that step alone
    took 67 wall s on a 30-hole job's model; the reference jobs' plans are the same either way).

    Short of the optimum, CP-SAT's objective may stand slack above that makespan (stop 50: r712's
    at twice it). The least stepping bounded by the objective instead is a second candidate: it
    steps less and the model puts it later, and on r601 it was the one that planned shortest
    (107.29 s against the answer's 111.77 s; the first, 111.16 s).

    Returns:
        Those choices, distinct, each whose model makespan is before ``shorter_than_s`` [s] (the
        answer's exact makespan: the model is a relaxation, so a choice it puts at or after that
        cannot plan shorter); none when the solve finds no schedule.
    """
    _st, choice, T1, _b = _solve_end(data, 0, len(data.cands), [], hint, js, js.probed_tie_deterministic_time,
                                     probing=True, optimum=optimum)
    value = None if choice is None else evaluate(data, choice)
    if choice is None or T1 is None or value is None:
        return []
    out: list[list[int]] = []
    for bound in sorted({min(T1, value), T1}):
        c = _least_stepping(data, choice, bound, js, js.deterministic_time / 2) or choice
        v = evaluate(data, c)
        if v is not None and v * TIME_UNIT_S < shorter_than_s and c not in out:
            out.append(c)
    return out


def _more_ties(data: JointData, choice: list[int], known: list[list[int]], T1: int, js: JointSettings) -> list[list[int]]:
    """Up to ``js.ties - len(known)`` more choices of model makespan T1 or less and no more base
    stepping than ``choice``'s, each unlike ``choice``, ``known`` and one another (one model, a
    no-good constraint per choice found, re-solved)."""
    from ortools.sat.python import cp_model

    M = len(data.cands)
    md, P, _T, loco, _E = _build(data, 0, M, [], choice, objective_bound=T1)
    if loco:
        md.add(sum(loco) <= sum(int(data.steps[m][choice[m - data.agents], choice[m]]) for m in range(data.agents, M)))

    def forbid(c: list[int]) -> None:
        differs: list[Any] = []
        for m, k in enumerate(c):
            b = md.new_bool_var(f"differs{len(differs)}_{m}")
            md.add(P[m] != k).only_enforce_if(b)
            differs.append(b)
        md.add_bool_or(differs)

    for c in [choice, *known]:
        forbid(c)
    out: list[list[int]] = []
    while len(known) + len(out) < js.ties:
        solver, st = cpsat.solve(md, js, js.fast_deterministic_time)
        if st not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            break
        c = [int(solver.value(p)) for p in P]
        out.append(c)
        forbid(c)
    return out


def solve_makespan(data: JointData, prefer: list[int] | None, js: JointSettings, deterministic_time: float,
                   width: int) -> tuple[Status, list[int], float | None, float | None]:
    """One CP-SAT model over every support of ``data``, the makespan only (no base-step objective,
    no windows): the fixture-aware order search's estimate of an order (pipeline/fixture_order.py).

    CP-SAT starts from ``prefer`` when that choice is legal, else from :func:`start_choice`'s; when
    it finds nothing better within the limit, the start's forward pass is the answer.

    Args:
        data: The model's data (:func:`joint_data`).
        prefer: One candidate index per support, the preferred start (or None).
        js: Seed and presolve of the solve.
        deterministic_time: CP-SAT's deterministic time limit [deterministic s].
        width: Prefixes kept by :func:`start_choice` [-].

    Returns:
        Status (OPTIMAL, FEASIBLE, INFEASIBLE or ERROR), the choice (empty when none), the model's
        makespan [s] and CP-SAT's bound on it [s] (None when there is no bound; a bound with no
        makespan when CP-SAT found no schedule within its limit).
    """
    from ortools.sat.python import cp_model

    M = len(data.cands)
    if M == 0 or min(len(c) for c in data.cands) == 0:
        return Status.INFEASIBLE, [], None, None
    start = first_choice(data, prefer, width)
    md, P, T, _loco, _E = _build(data, 0, M, [], start)
    md.minimize(T)
    solver, st = cpsat.solve(md, js, deterministic_time)
    if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        choice = [int(solver.value(p)) for p in P]
        return (Status.OPTIMAL if st == cp_model.OPTIMAL else Status.FEASIBLE, choice,
                int(solver.value(T)) * TIME_UNIT_S, int(math.floor(solver.best_objective_bound)) * TIME_UNIT_S)
    if start is not None and st != cp_model.INFEASIBLE:
        value = evaluate(data, start)
        if value is not None:
            return Status.FEASIBLE, list(start), value * TIME_UNIT_S, None
    # No schedule in the limit: CP-SAT's bound still holds (a lower bound on the model's makespan).
    lower = solver.best_objective_bound if st == cp_model.UNKNOWN else math.nan
    return ((Status.INFEASIBLE if st == cp_model.INFEASIBLE else Status.ERROR), [], None,
            int(math.floor(lower)) * TIME_UNIT_S if math.isfinite(lower) else None)


def solve_joint(problem: Problem, robot: list[RobotSeg], placement: PlacementResult, settings: FixtureSettings,
                hint: list[tuple[np.ndarray, int]] | None = None,
                js: JointSettings = JointSettings(), agents: int | None = None, memo: JointMemo | None = None
                ) -> JointResult:
    """Choose every support's head and base pose together with the time plan (module docstring).

    ``hint``: the turn-by-turn plan's (head, pose) per support, CP-SAT's first solution when it is
    among the candidates (and its agents took the supports in turn); ``agents``: how many agents
    take the supports in turn (default all); ``memo``: the per-candidate data of earlier models of
    the same job and fixture settings (schedule/joint_data.py: it changes no result).
    """
    from ortools.sat.python import cp_model

    t0 = time.perf_counter()
    data = joint_data(problem, robot, placement, settings, js, agents, memo=memo)
    M = len(data.cands)
    build = time.perf_counter() - t0
    counts = [len(c) for c in data.cands]
    if M == 0 or min(counts) == 0:
        return JointResult(Status.INFEASIBLE, [], math.nan, None, "no candidates", 0, 0.0, build, counts)
    h0: list[int] | None = None
    if hint is not None:
        h0 = []
        for m, (head, pose) in enumerate(hint):
            k = candidate_index(data.cands[m], head, pose)
            h0.append(0 if k is None else k)
    solve_t = 0.0
    windows = 0
    tied: list[list[int]] = []
    optimal = False
    T1 = 0
    if M <= js.exact_supports:
        tb = time.perf_counter()
        # First with probing and in-processing off (measured: the reference jobs' models prove
        # optimal 6-8 times sooner); where that proves no optimum, the same settings without
        # CP-SAT's LP relaxation (``retry_linearization_level``, stop 51) and with
        # ``retry_deterministic_time`` (stop 41: the models that probing took up to a minute to
        # prove, proved in seconds), and where that proves none either, the solve as before stop
        # 39 (CP-SAT's own probing, from the same start, ``deterministic_time``), the shorter
        # answer kept; its answer and the quick one are both planned exactly by the global
        # schedule (``find_ties``).
        no_lp = dataclasses.replace(js, linearization_level=js.retry_linearization_level)
        st, got, T1_or_none, bound_f = _solve_end(data, 0, M, [], h0, js, js.fast_deterministic_time)
        windows = 1
        optimal = st == cp_model.OPTIMAL
        quick = got
        tries = ([(js.retry_deterministic_time, False)] if js.retry_deterministic_time > 0 else []) + \
            [(js.deterministic_time, True)]
        retried = False  # the retry without the LP ran (the method says so)
        for limit, probing in tries:
            if optimal or st == cp_model.INFEASIBLE:
                break
            retried = retried or not probing
            st2, got2, T2_or_none, bound2 = _solve_end(data, 0, M, [], h0, js if probing else no_lp, limit,
                                                       probing=probing)
            windows += 1
            bound_f = max(bound_f, bound2) if math.isfinite(bound2) else bound_f
            if got2 is not None and T2_or_none is not None and (T1_or_none is None or T2_or_none <= T1_or_none):
                st, got, T1_or_none, optimal = st2, got2, T2_or_none, st2 == cp_model.OPTIMAL
        if got is None or T1_or_none is None:
            solve_t += time.perf_counter() - tb
            return JointResult(Status.INFEASIBLE if st == cp_model.INFEASIBLE else Status.ERROR, [], math.nan, None,
                               f"CP-SAT {'INFEASIBLE' if st == cp_model.INFEASIBLE else 'found no schedule'}",
                               windows, solve_t, build, counts)
        T1, choice = T1_or_none, got
        bound = int(math.floor(bound_f + 1e-9)) if math.isfinite(bound_f) else 0
        # Then the least base stepping at that makespan. At a proved optimum every solution of it
        # keeps the makespan T1, so each is a tie of the model's (with the first solve's choice):
        # the model is a relaxation, and the ties can differ when planned exactly (global_schedule
        # plans them).
        found = cpsat.Choices()
        fewer = _least_stepping(data, choice, T1, js if optimal else _probed(js),
                                js.fast_deterministic_time if optimal else js.deterministic_time / 2, found)
        windows += 1 if found.bound_to else 0
        before_stepping = choice
        choice = fewer or choice
        tied = (found.found[::-1] + [before_stepping]) if optimal else ([quick] if quick is not None else [])
        tied = _distinct(tied, choice)
        solve_t += time.perf_counter() - tb
        method = (f"CP-SAT, one model over {M} supports (agents in turn; 1 worker, seed {js.seed}, "
                  f"deterministic limit {js.fast_deterministic_time:g} with probing off"
                  + (f", then {js.retry_deterministic_time:g}" if js.retry_deterministic_time > 0 else "")
                  + (f" at linearization level {js.retry_linearization_level} (it ran)" if retried else "")
                  + f", then {js.deterministic_time:g} with it on where that did not prove the optimum)")
        status = Status.OPTIMAL if optimal else Status.FEASIBLE
        bound_s: float | None = bound * TIME_UNIT_S
    else:
        choice = list(h0) if h0 is not None else [0] * M
        legal = evaluate(data, choice) is not None
        if not legal:
            choice = [0] * M
        kept = 0
        lo = 0
        tb = time.perf_counter()
        while lo < M:
            hi = min(M, lo + js.window)
            # The window's end (measured on scale_1000: a locomotion term cost 3 % makespan in the limit).
            # Probing off first; short of a proof, the solve as before (CP-SAT's own probing, the
            # same start), the shorter window end kept.
            st, got, end_, _b = _solve_end(data, lo, hi, choice[:lo], choice, js, js.window_fast_deterministic_time)
            windows += 1
            if st != cp_model.OPTIMAL and st != cp_model.INFEASIBLE:
                st2, got2, end2, _b2 = _solve_end(data, lo, hi, choice[:lo], choice, js, js.window_deterministic_time,
                                                  probing=True)
                windows += 1
                if got2 is not None and end2 is not None and (end_ is None or end2 < end_):
                    st, got = st2, got2
            if got is not None:
                choice[lo:hi] = got
            elif st == cp_model.UNKNOWN and legal:
                kept += 1  # no solution within the limit: the window keeps its start (turn by turn's goals)
            else:
                solve_t += time.perf_counter() - tb
                return JointResult(Status.INFEASIBLE if st == cp_model.INFEASIBLE else Status.ERROR, [], math.nan,
                                   None, f"CP-SAT {'INFEASIBLE' if st == cp_model.INFEASIBLE else 'found no schedule'} "
                                   f"in the window of supports {lo + 1}-{hi}",
                                   windows, solve_t, build, counts)
            if hi == M:
                break
            lo = hi - js.overlap
        solve_t += time.perf_counter() - tb
        method = (f"CP-SAT, rolling horizon: windows of {js.window} supports, {js.overlap} re-decided "
                  f"(agents in turn; 1 worker, seed {js.seed}, deterministic limit {js.window_fast_deterministic_time:g} "
                  f"each with probing off, then {js.window_deterministic_time:g} with it on where that did not prove "
                  "the optimum)"
                  + (f"; {kept} of {windows} windows found nothing better than their start in that limit" if kept else ""))
        status = Status.FEASIBLE
        bound_s = None
    value = evaluate(data, choice)

    def goals_of(c: list[int]) -> list[tuple[np.ndarray, int, float]]:
        return [(data.cands[m][k].head, data.cands[m][k].pose, data.cands[m][k].yaw) for m, k in enumerate(c)]

    find_ties = None
    if M <= js.exact_supports and (tied or optimal):
        answer, T_best, proved = list(choice), T1, optimal

        def find_ties(shorter_than_s: float) -> list[list[tuple[np.ndarray, int, float]]]:
            out = list(tied)
            if proved:
                # First the answer the solve with CP-SAT's own probing gives from the same start
                # (the schedule before stop 39; its least stepping quick since stop 41), then
                # more ties. (Unproved, the probed solve has run and its answer, if shorter, is
                # the answer already.)
                out = _probed_answers(data, h0, js, T_best, shorter_than_s) + out
                out += _more_ties(data, answer, out, T_best, js) if js.ties > len(out) else []
            return [goals_of(c) for c in _distinct(out, answer)[:js.ties]]

    return JointResult(status, goals_of(choice), math.nan if value is None else value * TIME_UNIT_S, bound_s, method,
                       windows, solve_t, build, counts, find_ties)


__all__ = ["TIME_UNIT_S", "JointData", "JointResult", "JointSettings", "candidate_index", "evaluate", "first_choice",
           "forward_makespan", "joint_data", "solve_joint", "solve_makespan", "start_choice"]
