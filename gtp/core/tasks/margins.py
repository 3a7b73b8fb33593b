"""The `margins` task: worst case, certified bound, margins and sensitivities (SPEC section 4)."""

from __future__ import annotations

import numpy as np

from gtp.analysis.modes import nominal_modes
from gtp.analysis.pattern import Pair
from gtp.analysis.sensitivity import sensitivities
from gtp.core.schemas.margins import (
    CertifiedOut,
    ExtremeOut,
    MarginOut,
    MarginsResponse,
    OtherModeOut,
    SweepPointOut,
    WorstCaseOut,
)
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign
from gtp.solvers.certificate import Certificate, certified_bound
from gtp.solvers.margin import margin as attained_margin
from gtp.solvers.margin import per_agent_tolerances, sweep
from gtp.solvers.structured import ModalSplit
from gtp.solvers.worst_case import WorstCase, per_agent, worst_case


def _worst_case_out(wc: WorstCase, omega: dict[str, float]) -> WorstCaseOut:
    return WorstCaseOut(
        alpha=wc.alpha, beta=wc.beta, delta_theta=wc.delta_theta, mode=wc.mode,
        nominal=wc.nominal, omega=omega.get(wc.mode), eigenvalue=wc.eigenvalue,
        beta_mode=wc.beta_mode, beta_delta_theta=wc.beta_delta_theta, status=wc.status.value,
        extremes=[ExtremeOut(mode=e.mode, nominal=e.nominal, direction=e.direction,
                             rate=e.rate, delta_theta=e.delta_theta, status=e.status.value)
                  for e in wc.extremes],
        reason=wc.reason,
    )


def _certified_out(cert: Certificate, alpha: float) -> CertifiedOut:
    if cert.alpha_upper is None:
        return CertifiedOut(alpha_upper=None, gap=None, axis=cert.axis, status="failed",
                            reason=cert.reason, solves=cert.solves)
    return CertifiedOut(
        alpha_upper=cert.alpha_upper,
        gap=cert.alpha_upper / alpha if alpha > 0 else None,
        circular=cert.circular, axis=cert.axis,
        lmi_lower=cert.sdp.lower if cert.sdp is not None else None,
        status="certified", method=cert.method,
        sdp_status=cert.sdp.status.value if cert.sdp is not None else None,
        solves=cert.solves,
        critical=cert.structured.critical if cert.structured is not None else None,
    )


SWEEP_POINTS = 9  # K when --sweep gives only EPS_MIN EPS_MAX
MAX_SWEEP_POINTS = 200


def _sweep_out(ctx: DesignContext, chosen: Pair, given: list[float], split: ModalSplit
               ) -> list[SweepPointOut]:
    """``given`` = [EPS_MIN, EPS_MAX] or [EPS_MIN, EPS_MAX, K]."""
    count = given[2] if len(given) == 3 else SWEEP_POINTS
    if count != int(count) or not 1 <= count <= MAX_SWEEP_POINTS:
        raise InvalidDesign("sweep", f"K must be a whole number in [1, {MAX_SWEEP_POINTS}], "
                                     f"got {count:g}")
    points = sweep(ctx.network, chosen, given[0], given[1], int(count), split=split)
    return [SweepPointOut(bound=p.bound, alpha=p.alpha, mode=p.mode, beta=p.beta,
                          alpha_upper=p.alpha_upper) for p in points]


def run(ctx: DesignContext, bound: float | list[float] | None = None,
        pair: int | None = None, sweep: list[float] | None = None) -> MarginsResponse:
    """``bound`` overrides ``uncertainty.bound`` and ``pair`` the document's ``pair``; ``sweep``
    = [EPS_MIN, EPS_MAX] or [EPS_MIN, EPS_MAX, K] adds the curve at K log-spaced bounds."""
    net, unc = ctx.network, ctx.design.uncertainty
    chosen = ctx.pair(pair)
    given = unc.bound if bound is None else bound
    field = "uncertainty.bound" if bound is None else "bound"
    eps = per_agent(given, net.n, field)
    if not np.all(eps > 0):  # the edge: a user's bound must be positive
        raise InvalidDesign(field, "every bound must be a finite number > 0 (rad)")
    split = ModalSplit(net, chosen)
    # Computed once for the request: the worst case's starts, the margin's first guess and the
    # reported sensitivities (the sweep's worst cases reuse the worst case's modal data).
    sens = sensitivities(net.laplacian, chosen, net.axis, net.dimension)
    wc = worst_case(net, chosen, eps)
    curve = _sweep_out(ctx, chosen, sweep, split) if sweep is not None else None
    cert = certified_bound(net, chosen, eps, lower=wc.alpha, split=split)
    marg = attained_margin(net, chosen, unc.horizon, unc.tolerance, split=split,
                           sensitivity=sens, start=wc)
    tolerances = per_agent_tolerances(net, chosen, marg.rate_limit)
    top = float(eps.max())
    rates = sens.rate
    return MarginsResponse(
        pair=chosen.index,
        bound=given,
        worst_case=_worst_case_out(wc, {"a": chosen.omega_a, "b": chosen.omega_b}),
        certified=_certified_out(cert, wc.alpha),
        margin=MarginOut(bound=marg.bound, horizon=marg.horizon, tolerance=marg.tolerance,
                         rate_limit=marg.rate_limit, guaranteed_bound=marg.guaranteed_bound,
                         guaranteed_reason=marg.guaranteed_reason,
                         normalized=marg.bound / top,
                         guaranteed_normalized=None if marg.guaranteed_bound is None
                         else marg.guaranteed_bound / top,
                         per_agent=np.array([np.nan if t.bound is None else t.bound
                                             for t in tolerances]),
                         per_agent_reason=[t.reason for t in tolerances], binding=marg.binding),
        sensitivity=rates,
        most_sensitive_agent=int(np.argmax(np.abs(rates).max(axis=1))),
        sensitivity_other=_slowest_other(ctx, chosen),
        sweep=curve,
    )


def _slowest_other(ctx: DesignContext, chosen: Pair) -> OtherModeOut | None:
    """The non-critical mode (either block) with the largest nominal real part."""
    modes = nominal_modes(ctx.network, chosen)
    rest = [j for j in range(len(modes.eigenvalues)) if j not in modes.critical]
    if not rest:
        return None
    j = max(rest, key=lambda k: float(modes.eigenvalues[k].real))
    return OtherModeOut(nominal=complex(modes.eigenvalues[j]),
                        rate=np.array(modes.sensitivity[:, j].real))
