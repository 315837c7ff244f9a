"""CP-SAT's solve with the global fixture schedule's settings, and the two solution callbacks its
models use (schedule/joint.py): the distinct choices found, and a stop at a known optimum."""

from __future__ import annotations

from typing import Any

from coordplan.schedule.joint_data import JointSettings


class Choices:
    """CP-SAT's solutions' choices, distinct, in the order found (a solution callback over the
    support variables it is bound to)."""

    def __init__(self) -> None:
        from ortools.sat.python import cp_model

        outer = self

        class _CB(cp_model.CpSolverSolutionCallback):
            def on_solution_callback(self) -> None:
                c = [int(self.value(p)) for p in outer.bound_to]
                if c not in outer.found:
                    outer.found.append(c)

        self.found: list[list[int]] = []
        self.bound_to: list[Any] = []
        self.callback = _CB()

    def bind(self, P: list[Any]) -> None:
        self.bound_to = P


class StopAt:
    """A solution callback that stops CP-SAT's search at the first solution whose ``T`` is at most
    ``value`` (a known optimum)."""

    def __init__(self, T: Any, value: int) -> None:
        from ortools.sat.python import cp_model

        class _CB(cp_model.CpSolverSolutionCallback):
            def on_solution_callback(self) -> None:
                if int(self.value(T)) <= value:
                    self.stop_search()

        self.callback = _CB()


def solve(md: Any, js: JointSettings, limit: float, callback: Any = None) -> tuple[Any, Any]:  # (CpSolver, status)
    """Solve ``md`` with the joint schedule's CP-SAT settings (one worker, ``js``'s seed, presolve,
    probing, in-processing and linearization level) in ``limit`` deterministic s, ``callback`` on
    every solution."""
    from ortools.sat.python import cp_model

    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    solver.parameters.random_seed = js.seed
    solver.parameters.max_deterministic_time = limit
    solver.parameters.cp_model_presolve = js.presolve
    solver.parameters.cp_model_probing_level = js.probing_level
    solver.parameters.use_sat_inprocessing = js.inprocessing
    solver.parameters.linearization_level = js.linearization_level
    # Ctrl-C is the caller's: CP-SAT's own handler stopped the solve as if at its limit (a worse
    # plan, exit 0) and then left SIGINT at its default, so a later Ctrl-C killed the command with
    # no cleanup (a review's finding, stop 46; the command line answers KeyboardInterrupt).
    solver.parameters.catch_sigint_signal = False
    status = solver.solve(md, callback)
    return solver, status


__all__ = ["Choices", "StopAt", "solve"]
