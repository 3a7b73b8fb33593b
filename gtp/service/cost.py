"""What a synchronous analysis may cost, checked before it runs (no web framework here: the
HTTP process and the workers that validate large bodies both import it).

:func:`estimate` is an *optimistic* cost from n, the simulation steps, the series size and the
sweep size (the fastest rates measured on this code), so only a request that cannot finish
within the deadline even on a fast, idle machine is refused; the rest are tried.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from gtp.errors import InvalidDesign

if TYPE_CHECKING:
    from gtp.core.schemas.design import DesignDocument

# Optimistic unit costs (seconds), from the fastest measurements in bench/ on this code:
# a dense eigen-decomposition ~5e-10 n^3 (n = 1200: 0.94 s), the worst case's 12 IPOPT solves
# ~3.3e-5 n^3 (n = 50: 4.1 s), the SDP certificate ~8 s at n = 10 growing like n^6, one RK4 step
# ~900 n operations per simulated system at 0.5 ns each (compiled), ~50 ns per series value.
_EIG = 2.5e-10
_WORST_CASE = 8e-6
_CERTIFICATE = 2.0
_STEP_OP = 0.5e-9
_SERIES_VALUE = 5e-8
# A sweep point is a worst case and a certificate of its own: at least 0.15 s even at n = 5
# (measured 0.24 CPU-s per point on the paper design), whatever the n^3 terms say.
_SWEEP_POINT = 0.15
# One sample's two n x n eigenvalue problems take at least ~4 us even at n = 5 (numpy's per-call
# overhead: 40 us measured at load 11 in bench/results/probabilistic.md); eps* is ~10 worst cases.
_SAMPLE_FLOOR = 4e-6
_MARGIN_SEARCH = 10


@dataclass(frozen=True)
class SyncCaps:
    """The caps a synchronous request is checked against (picklable, for the workers)."""

    max_series: int
    deadline: float


def sweep_points(sweep: list[float] | None) -> int:
    """Bounds a margins sweep evaluates (each one a worst case and a certificate)."""
    if not sweep:
        return 0
    if len(sweep) == 3:
        return int(sweep[2])
    from gtp.core.tasks.margins import SWEEP_POINTS

    return SWEEP_POINTS


def estimate(kind: str, design: DesignDocument, options: dict[str, Any]) -> tuple[float, str]:
    """An optimistic run time in seconds, and the field that drives it."""
    n = design.graph.agents
    if kind == "spectrum":
        return _EIG * n**3, "graph"
    if kind == "margins":
        certificate = _CERTIFICATE * (n / 10) ** 6 if n <= 12 else 0.0
        one = _WORST_CASE * n**3 + certificate
        points = sweep_points(options.get("sweep"))
        seconds = _EIG * n**3 + one + points * max(one, _SWEEP_POINT)
        return seconds, "sweep" if points else "graph"
    if kind in ("simulate", "analyze"):
        sim = design.simulation
        systems = len(sim.controllers) + 1  # and the reference
        steps = sim.t_sim / sim.dt
        series = options.get("series")
        k = series if series is not None else sim.series
        values = (k + 1) * n * design.dimension * systems if k else 0
        seconds = steps * 900 * n * systems * _STEP_OP + values * _SERIES_VALUE
        if kind == "analyze":
            seconds += estimate("margins", design, {})[0]
        return seconds, "simulation"
    if kind == "probabilistic":
        return _probabilistic(design, options)
    return 0.0, "graph"  # a task without a cost model: only the deadline applies


def _probabilistic(design: DesignDocument, options: dict[str, Any]) -> tuple[float, str]:
    """Every sample is evaluated at the bound and each eps of the curve: two n x n eigenvalue
    problems (complex ~4x real) each, at least ``_SAMPLE_FLOOR``; plus eps*'s worst cases."""
    from gtp.analysis.probabilistic import chernoff_samples
    from gtp.solvers.probabilistic import EVALUATIONS

    n, spec = design.graph.agents, design.probabilistic
    option = options.get("samples")
    given = option if option is not None else spec.samples
    confidence = options.get("confidence") or spec.confidence
    samples = given if given is not None else chernoff_samples(spec.accuracy, confidence)
    per_sample = EVALUATIONS * max(_SAMPLE_FLOOR, 5 * _EIG * n**3)
    seconds = _MARGIN_SEARCH * _WORST_CASE * n**3 + samples * per_sample
    field = "samples" if option is not None else (
        "probabilistic.samples" if spec.samples is not None else "probabilistic.accuracy")
    return seconds, field


def check_cost(caps: SyncCaps, kind: str, design: DesignDocument,
               options: dict[str, Any]) -> None:
    """InvalidDesign for a series above the cap or a request that cannot finish within the
    deadline."""
    series = options.get("series")
    for where, value in (("series", series), ("simulation.series", design.simulation.series)):
        if value is not None and value > caps.max_series:
            raise InvalidDesign(where, f"{value} samples exceed this server's limit of "
                                       f"{caps.max_series} (GTP_MAX_SERIES)")
    seconds, where = estimate(kind, design, options)
    if seconds > caps.deadline:
        raise InvalidDesign(
            where,
            f"the {kind} analysis of {design.graph.agents} agents needs about {_round(seconds)} s "
            f"or more, over this server's synchronous deadline of {caps.deadline:g} s "
            "(GTP_SYNC_TIMEOUT); submit it as a batch job: POST /v1/jobs",
        )


def _round(seconds: float) -> str:
    return f"{seconds:.2g}" if seconds < 100 else f"{10 ** int(math.log10(seconds)):g}"
