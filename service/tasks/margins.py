"""The `margins` task: worst case, certified bound, margins and sensitivities (SPEC section 4)."""

from __future__ import annotations

import numpy as np

from analysis.sensitivity import sensitivities
from service.schemas.common import Complex
from service.schemas.margins import (
    CertifiedOut,
    ExtremeOut,
    MarginOut,
    MarginsResponse,
    WorstCaseOut,
)
from service.tasks.context import DesignContext
from solvers.certificate import certified_bound
from solvers.margin import margin
from solvers.worst_case import WorstCase, box_bound, worst_case


def _worst_case_out(wc: WorstCase, omega: dict[str, float]) -> WorstCaseOut:
    top = next(e for e in wc.extremes if e.direction == "max" and e.mode == wc.mode
               and e.rate == wc.alpha)
    return WorstCaseOut(
        alpha=wc.alpha, beta=wc.beta, delta_theta=wc.delta_theta.tolist(), mode=wc.mode,
        omega=omega[wc.mode], eigenvalue=Complex.of(top.eigenvalue), beta_mode=wc.beta_mode,
        beta_delta_theta=wc.beta_delta_theta.tolist(), status=wc.status.value,
        extremes=[ExtremeOut(mode=e.mode, direction=e.direction, rate=e.rate,
                             delta_theta=e.delta_theta.tolist(), status=e.status.value)
                  for e in wc.extremes],
    )


def run(ctx: DesignContext, bound: float | list[float] | None = None,
        pair: int | None = None) -> MarginsResponse:
    """``bound`` overrides ``uncertainty.bound`` and ``pair`` the document's ``pair``."""
    net, unc = ctx.network, ctx.design.uncertainty
    chosen = ctx.pair(pair)
    given = unc.bound if bound is None else bound
    eps = box_bound(given, net.n)
    lap = net.laplacian
    wc = worst_case(lap, chosen, net.axis, net.dimension, eps)
    cert = certified_bound(lap, chosen, net.dimension, eps, lower=wc.alpha)
    marg = margin(lap, chosen, net.axis, net.dimension, unc.horizon, unc.tolerance)
    rates = sensitivities(lap, chosen, net.axis, net.dimension).rate
    return MarginsResponse(
        pair=chosen.index,
        bound=given,
        worst_case=_worst_case_out(wc, {"a": chosen.omega_a, "b": chosen.omega_b}),
        certified=CertifiedOut(
            alpha_upper=cert.alpha_upper,
            gap=cert.alpha_upper / wc.alpha if wc.alpha > 0 else None,
            circular=cert.circular, axis=cert.axis, lmi_lower=cert.lower,
            status=cert.status.value, solves=cert.solves,
        ),
        margin=MarginOut(bound=marg.bound, horizon=marg.horizon, tolerance=marg.tolerance,
                         rate_limit=marg.rate_limit, guaranteed_bound=marg.guaranteed_bound),
        sensitivity=rates.tolist(),
        most_sensitive_agent=int(np.argmax(np.abs(rates).max(axis=1))),
    )
