"""The `delay` task: growth, slopes, margin, curve, per-edge worst case and delay-aware gains
under communication delay (SPEC section 10)."""

from __future__ import annotations

import numpy as np

from gtp.analysis.delay import DelayModel
from gtp.core.schemas.delay import (
    DelayMarginOut,
    DelayNominalOut,
    DelayPointOut,
    DelayResponse,
    DelayWorstCaseOut,
    EdgeDelayOut,
)
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign
from gtp.solvers.delay import (
    DelayProblem,
    critical_slopes,
    delay_aware_gains,
    delay_margin,
    delay_problem,
    delay_roots,
    delay_sweep,
    edge_bounds,
    worst_case_delays,
)
from gtp.solvers.status import SolverStatus

SWEEP_POINTS = 9  # K when --sweep gives only H_MIN H_MAX
MAX_SWEEP_POINTS = 200


def _curve(problem: DelayProblem, given: list[float]) -> list[DelayPointOut]:
    """``given`` = [H_MIN, H_MAX] or [H_MIN, H_MAX, K]."""
    count = given[2] if len(given) == 3 else SWEEP_POINTS
    if count != int(count) or not 1 <= count <= MAX_SWEEP_POINTS:
        raise InvalidDesign("sweep", f"K must be a whole number in [1, {MAX_SWEEP_POINTS}], "
                                     f"got {count:g}")
    if not given[0] <= given[1]:
        raise InvalidDesign("sweep", f"H_MIN ({given[0]:g}) must not exceed H_MAX "
                                     f"({given[1]:g})")
    return [DelayPointOut(h=p.h, growth=p.growth, mode=p.mode)
            for p in delay_sweep(problem, given[0], given[1], int(count))]


def _worst_case(ctx: DesignContext, problem: DelayProblem) -> DelayWorstCaseOut:
    spec = ctx.design.delay
    edges = [(e.source, e.target, e.bound) for e in spec.edges or []]
    bounds = edge_bounds(ctx.network, spec.bound, edges)
    worst = worst_case_delays(problem, bounds)
    if not np.isfinite(worst.growth):
        return DelayWorstCaseOut(delays=None, growth=None, status=worst.status.value,
                                 reason="no critical root could be followed into the box")
    rows, cols = np.nonzero(bounds > 0)
    delays = [EdgeDelayOut(source=int(j), target=int(i), h=float(worst.delays[i, j]))
              for i, j in zip(rows, cols, strict=True)]
    reason = None if worst.status is not SolverStatus.FAILED else \
        "the solver failed; growth is the best start's (every edge at its bound or the " \
        "first-order vertex)"
    return DelayWorstCaseOut(delays=delays, growth=worst.growth, mode=worst.mode,
                             status=worst.status.value, reason=reason)


def _nominal(problem: DelayProblem, h0: float) -> DelayNominalOut:
    gains = delay_aware_gains(problem, h0)
    return DelayNominalOut(h=h0, theta_f=gains.theta_f, g_f=gains.g_f,
                           omega=list(gains.omega) if gains.omega is not None else None,
                           feasible=gains.feasible, reason=gains.reason)


def problem(ctx: DesignContext, pair: int | None = None, model: DelayModel | None = None
            ) -> DelayProblem:
    """What every part of the task solves: the delay problem of the document's (or the given)
    pair and model, on the design's network and spectrum."""
    return delay_problem(ctx.network, ctx.pair(pair), model or ctx.design.delay.model,
                         spec=ctx.spectrum)


def run(ctx: DesignContext, bound: float | None = None, pair: int | None = None,
        sweep: list[float] | None = None) -> DelayResponse:
    """``bound`` overrides ``delay.bound`` and ``pair`` the document's ``pair``; ``sweep`` =
    [H_MIN, H_MAX] or [H_MIN, H_MAX, K] adds the curve at K log-spaced delays."""
    spec, unc = ctx.design.delay, ctx.design.uncertainty
    h = spec.bound if bound is None else bound
    solved = problem(ctx, pair)
    roots = delay_roots(solved, h)
    margin = delay_margin(solved, unc.horizon, unc.tolerance)
    return DelayResponse(
        pair=solved.pair.index, model=spec.model, bound=h, growth=roots.growth, mode=roots.mode,
        slope=list(critical_slopes(solved)),
        margin=DelayMarginOut(h_star=margin.h_star, horizon=margin.horizon,
                              tolerance=margin.tolerance, rate_limit=margin.rate_limit,
                              at_least=margin.at_least, reason=margin.reason),
        curve=_curve(solved, sweep) if sweep is not None else None,
        worst_case=_worst_case(ctx, solved) if spec.edges is not None else None,
        nominal=_nominal(solved, spec.nominal) if spec.nominal is not None else None,
    )
