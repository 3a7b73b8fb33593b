"""gtp: design and robustness analysis for generalized-topology-pursuit formations.

The library (SPEC section 8)::

    import gtp
    design = gtp.load_design("examples/paper.json")
    s = gtp.spectrum(design)          # or gtp.spectrum(L, axis=[1, 2, 3]) for a numpy Laplacian
    m = gtp.margins(design, bound=0.01)
    sim = gtp.simulate(design, series=200)
    s.pairs[0].theta_f, m.worst_case.alpha, sim.controllers["dob"].kept
    m.to_dict()                       # exactly `gtp margins`'s JSON; s.plot() a matplotlib Figure

The functions live in :mod:`gtp.api`, the result types in :mod:`gtp.results`; both are imported
on first use, so ``import gtp`` stays light (no solver, no web framework).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

__version__ = "0.2.0"

if TYPE_CHECKING:
    from gtp.api import (
        Design,
        analyze,
        check,
        design,
        load_design,
        margins,
        simulate,
        spectrum,
    )
    from gtp.errors import (
        GtpError,
        InfeasibleRequest,
        InvalidDesign,
        NotApplicable,
        SolverFailure,
    )
    from gtp.results import (
        AnalysisResult,
        CheckResult,
        DesignResult,
        MarginsResult,
        SimulationResult,
        SpectrumResult,
    )

# Public name -> the module that defines it (imported when the name is first used).
_EXPORTS = {
    **dict.fromkeys(("Design", "load_design", "spectrum", "margins", "simulate", "analyze",
                     "check", "design", "delay", "probabilistic"), "gtp.api"),
    **dict.fromkeys(("SpectrumResult", "MarginsResult", "SimulationResult", "AnalysisResult",
                     "CheckResult", "DesignResult", "DelayResult",
                     "ProbabilisticResult"), "gtp.results"),
    **dict.fromkeys(("GtpError", "InvalidDesign", "InfeasibleRequest", "NotApplicable",
                     "SolverFailure"), "gtp.errors"),
}
__all__ = [  # noqa: RUF022 (grouped as above, not sorted)
    "__version__",
    "Design", "load_design", "spectrum", "margins", "simulate", "analyze", "check", "design",
    "delay", "probabilistic",
    "SpectrumResult", "MarginsResult", "SimulationResult", "AnalysisResult", "CheckResult",
    "DesignResult", "DelayResult", "ProbabilisticResult",
    "GtpError", "InvalidDesign", "InfeasibleRequest", "NotApplicable", "SolverFailure",
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'gtp' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
