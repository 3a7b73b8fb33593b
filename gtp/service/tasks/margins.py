"""The `margins` task: worst case, certified bound, margins and sensitivities (SPEC section 4)."""

from __future__ import annotations

import numpy as np

from gtp.analysis.sensitivity import sensitivities
from gtp.service.schemas.common import Complex
from gtp.service.schemas.margins import (
    CertifiedOut,
    ExtremeOut,
    MarginOut,
    MarginsResponse,
    WorstCaseOut,
)
from gtp.service.tasks.context import DesignContext
from gtp.solvers.certificate import MAX_AGENTS, Certificate, certified_bound
from gtp.solvers.margin import margin
from gtp.solvers.worst_case import WorstCase, box_bound, worst_case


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


def _certified_out(cert: Certificate | None, alpha: float, n: int) -> CertifiedOut:
    if cert is None:
        return CertifiedOut(
            alpha_upper=None, gap=None, status="skipped",
            reason=f"n = {n} agents is above {MAX_AGENTS}: the SDP's cost grows like n^6 "
                   "(n = 20 takes minutes and 1.5 GB), so only the attained worst case is given",
        )
    return CertifiedOut(
        alpha_upper=cert.alpha_upper,
        gap=cert.alpha_upper / alpha if alpha > 0 else None,
        circular=cert.circular, axis=cert.axis, lmi_lower=cert.lower,
        status=cert.status.value, solves=cert.solves,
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
    certify = net.n <= MAX_AGENTS
    cert = certified_bound(lap, chosen, net.dimension, eps, lower=wc.alpha) if certify else None
    marg = margin(lap, chosen, net.axis, net.dimension, unc.horizon, unc.tolerance,
                  guaranteed=certify)
    rates = sensitivities(lap, chosen, net.axis, net.dimension).rate
    return MarginsResponse(
        pair=chosen.index,
        bound=given,
        worst_case=_worst_case_out(wc, {"a": chosen.omega_a, "b": chosen.omega_b}),
        certified=_certified_out(cert, wc.alpha, net.n),
        margin=MarginOut(bound=marg.bound, horizon=marg.horizon, tolerance=marg.tolerance,
                         rate_limit=marg.rate_limit, guaranteed_bound=marg.guaranteed_bound),
        sensitivity=rates.tolist(),
        most_sensitive_agent=int(np.argmax(np.abs(rates).max(axis=1))),
    )
