"""One status vocabulary for every numerical solver (IPOPT, Clarabel, integrators)."""

from __future__ import annotations

from enum import StrEnum


class SolverStatus(StrEnum):
    OPTIMAL = "optimal"  # converged to the requested tolerance
    INACCURATE = "inaccurate"  # finished, but only to reduced accuracy
    MAX_ITERATIONS = "max_iterations"
    INFEASIBLE = "infeasible"
    FAILED = "failed"  # numerical breakdown or an unexpected solver return
