"""One status enum for every solver in coordplan, with each backend's codes mapped into it."""

from __future__ import annotations

import enum


class Status(enum.Enum):
    """Outcome of any coordplan stage."""

    OPTIMAL = "optimal"
    """Solved to the requested tolerances."""
    FEASIBLE = "feasible"
    """A valid answer that is not proven optimal (e.g. acceptable level, heuristic)."""
    INFEASIBLE = "infeasible"
    """The constraints cannot all hold."""
    ITERATION_LIMIT = "iteration_limit"
    TIME_LIMIT = "time_limit"
    NUMERICAL_ERROR = "numerical_error"
    INVALID_INPUT = "invalid_input"
    ERROR = "error"

    @property
    def ok(self) -> bool:
        """True when the answer may be used."""
        return self in (Status.OPTIMAL, Status.FEASIBLE)


#: IPOPT ``return_status`` strings (as CasADi reports them) to coordplan statuses.
IPOPT_STATUS_MAP: dict[str, Status] = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.FEASIBLE,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Search_Direction_Becomes_Too_Small": Status.NUMERICAL_ERROR,
    "Diverging_Iterates": Status.NUMERICAL_ERROR,
    "User_Requested_Stop": Status.ERROR,
    "Feasible_Point_Found": Status.FEASIBLE,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Restoration_Failed": Status.INFEASIBLE,
    "Error_In_Step_Computation": Status.NUMERICAL_ERROR,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
    "Not_Enough_Degrees_Of_Freedom": Status.INVALID_INPUT,
    "Invalid_Problem_Definition": Status.INVALID_INPUT,
    "Invalid_Option": Status.INVALID_INPUT,
    "Invalid_Number_Detected": Status.NUMERICAL_ERROR,
    "Unrecoverable_Exception": Status.ERROR,
    "NonIpopt_Exception_Thrown": Status.ERROR,
    "Insufficient_Memory": Status.ERROR,
    "Internal_Error": Status.ERROR,
}

#: cvxpy problem statuses to coordplan statuses.
CVXPY_STATUS_MAP: dict[str, Status] = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.FEASIBLE,
    "infeasible": Status.INFEASIBLE,
    "infeasible_inaccurate": Status.INFEASIBLE,
    "unbounded": Status.NUMERICAL_ERROR,
    "unbounded_inaccurate": Status.NUMERICAL_ERROR,
    "user_limit": Status.TIME_LIMIT,
    "solver_error": Status.ERROR,
}


def from_ipopt(return_status: str) -> Status:
    """Map an IPOPT return status to a coordplan status (unknown codes are errors)."""
    return IPOPT_STATUS_MAP.get(return_status, Status.ERROR)


def from_cvxpy(status: str | None) -> Status:
    """Map a cvxpy problem status to a coordplan status."""
    return CVXPY_STATUS_MAP.get(status or "", Status.ERROR)


def failure(status: Status, solver: str, message: str, constraint: str = "") -> Exception:
    """The error for a solver that did not solve: InfeasibleError only when the solver proved
    infeasibility (its evidence), SolverError for a limit, a numerical failure or anything else."""
    from coordplan.errors import InfeasibleError, SolverError

    if status == Status.INFEASIBLE:
        return InfeasibleError(message, constraint=constraint)
    return SolverError(solver, message, {"status": status.value})
