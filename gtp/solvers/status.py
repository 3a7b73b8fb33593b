"""One status vocabulary for every numerical solver (IPOPT, Clarabel, integrators)."""

from __future__ import annotations

from enum import StrEnum


class SolverStatus(StrEnum):
    OPTIMAL = "optimal"  # converged to the requested tolerance
    INACCURATE = "inaccurate"  # finished, but only to reduced accuracy
    MAX_ITERATIONS = "max_iterations"
    INFEASIBLE = "infeasible"
    FAILED = "failed"  # numerical breakdown or an unexpected solver return


# IPOPT's return_status strings (CasADi ``solver.stats()``); anything else is FAILED.
IPOPT_STATUS = {
    "Solve_Succeeded": SolverStatus.OPTIMAL,
    "Solved_To_Acceptable_Level": SolverStatus.INACCURATE,
    "Maximum_Iterations_Exceeded": SolverStatus.MAX_ITERATIONS,
    "Infeasible_Problem_Detected": SolverStatus.INFEASIBLE,
}
