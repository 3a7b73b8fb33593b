"""The `probabilistic` task: loss probability, degradation curve and eps_q (SPEC section 11)."""

from __future__ import annotations

from gtp.core.schemas.probabilistic import (
    CurvePointOut,
    LossProbabilityOut,
    ProbabilisticResponse,
)
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign
from gtp.solvers.margin import margin
from gtp.solvers.probabilistic import probabilistic, sample_count
from gtp.solvers.worst_case import per_agent


def run(ctx: DesignContext, samples: int | None = None, confidence: float | None = None,
        risk: float | None = None) -> ProbabilisticResponse:
    """``samples``, ``confidence`` and ``risk`` override the document's ``probabilistic``
    section; the errors' spread is ``uncertainty.bound``, their law ``uncertainty.distribution``."""
    net, unc, spec = ctx.network, ctx.design.uncertainty, ctx.design.probabilistic
    chosen = ctx.pair()
    bound = per_agent(unc.bound, net.n, "uncertainty.bound")
    if not (bound > 0).all():
        raise InvalidDesign("uncertainty.bound", "every bound must be a finite number > 0 (rad)")
    level = spec.confidence if confidence is None else confidence
    count = sample_count(spec.samples if samples is None else samples, spec.accuracy, level)
    eps_star = margin(net, chosen, unc.horizon, unc.tolerance, guaranteed=False).bound
    found = probabilistic(net, chosen, bound, unc.horizon, unc.tolerance, eps_star,
                          samples=count, confidence=level,
                          risk=spec.risk if risk is None else risk, seed=spec.seed,
                          distribution=unc.distribution, map=ctx.chunk_map)
    return ProbabilisticResponse(
        pair=chosen.index, bound=unc.bound, distribution=found.distribution,
        samples=found.samples, confidence=found.confidence, seed=found.seed,
        loss_probability=LossProbabilityOut(estimate=found.loss.estimate,
                                            lower=found.loss.lower, upper=found.loss.upper),
        risk=found.risk, eps_q=found.eps_q, eps_star=found.eps_star,
        curve=[CurvePointOut(eps=p.eps, estimate=p.estimate, lower=p.lower, upper=p.upper)
               for p in found.curve],
    )
