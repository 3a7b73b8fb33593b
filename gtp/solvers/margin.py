"""Robustness margins (SPEC section 4): the largest uniform bound eps that keeps the formation's
radius within ``[1/(1+tau), 1+tau]`` over the mission horizon T, i.e.

    ``max(alpha(eps), beta(eps)) * T <= ln(1 + tau)``.

The attained margin uses the worst case (:mod:`gtp.solvers.worst_case`); the guaranteed margin uses
the structured certified growth bound ``alpha_upper`` (:mod:`gtp.solvers.structured`, valid for
time-varying errors, O(n^3) once per design and cheap per eps) in place of alpha. The certificate
bounds growth only, so the decay side of the guaranteed margin still rests on the attained beta
(nondecreasing in eps, so it holds below eps*). The rates grow about linearly with eps, so the
root searches start from the first-order estimate and need only a few evaluations.

:func:`sweep` gives alpha, beta and alpha_upper at log-spaced bounds: the curve eps* is read from.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from gtp.analysis.modes import rate_limit
from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair
from gtp.analysis.sensitivity import Sensitivity, sensitivities
from gtp.errors import InvalidDesign
from gtp.solvers.certificate import certified_bound
from gtp.solvers.structured import ModalSplit
from gtp.solvers.worst_case import DEFAULT_STARTS, worst_case

REL_TOL = 1e-3  # relative accuracy of the attained margin
GUARANTEED_REL_TOL = 1e-3  # cheap: the structured bound is O(n^2) per eps after its set-up
UNCERTIFIED = 1e300  # the rate an uncertifiable box is treated as having
MIN_BOUND = 1e-12  # rad: below this the search gives up (reported as "no margin")
MAX_BOUND = 1.0  # rad: a larger margin is reported as "at least MAX_BOUND"
BRACKET_STEP = 1.25


@dataclass(frozen=True)
class Margin:
    """``bound`` = attained margin eps*, ``guaranteed_bound`` = certified one (None when not
    asked for or not certifiable, then ``guaranteed_reason`` says why);
    ``rate_limit = ln(1 + tolerance) / horizon``; ``evaluations`` worst cases in the attained
    search, ``certificates`` structured bounds in the guaranteed one."""

    bound: float
    horizon: float
    tolerance: float
    rate_limit: float
    guaranteed_bound: float | None
    evaluations: int
    certificates: int
    guaranteed_reason: str | None = None


def _largest(rate: Callable[[float], float], limit: float, guess: float, rel_tol: float,
             step: float) -> tuple[float, int]:
    """Largest eps in (0, MAX_BOUND] with ``rate(eps) <= limit`` (rate nondecreasing), to
    ``rel_tol``; the bracket grows from ``guess`` by factors ``step``."""
    calls = 0

    def excess(eps: float) -> float:
        nonlocal calls
        calls += 1
        return rate(eps) - limit

    lo, hi = None, None
    eps = min(guess, MAX_BOUND)
    while lo is None or hi is None:
        if excess(eps) <= 0.0:
            lo = eps
            if eps >= MAX_BOUND:
                return MAX_BOUND, calls
            eps = min(eps * step, MAX_BOUND)
        else:
            hi = eps
            eps /= step
        if eps < MIN_BOUND:
            return 0.0, calls
    root = brentq(excess, lo, hi, xtol=rel_tol * lo, rtol=rel_tol)
    return max(lo, float(root) * (1.0 - rel_tol)), calls  # on the safe side of the tolerance


def margin(
    network: Network,
    pair: Pair,
    horizon: float,
    tolerance: float,
    *,
    guaranteed: bool = True,
    split: ModalSplit | None = None,
    sensitivity: Sensitivity | None = None,
) -> Margin:
    """Attained margin eps* (worst case) and, when ``guaranteed``, the certified margin.
    ``split`` reuses the certificate's eps-independent modal data, ``sensitivity`` the caller's
    sensitivities of (network, pair)."""
    if not horizon > 0:
        raise InvalidDesign("horizon", "must be > 0 (s)")
    if not tolerance > 0:
        raise InvalidDesign("tolerance", "must be > 0")
    n = network.n
    limit = rate_limit(horizon, tolerance)
    sens = sensitivity if sensitivity is not None else sensitivities(
        network.laplacian, pair, network.axis, network.dimension)
    slope = float(np.abs(sens.rate).sum(axis=0).max())
    guess = limit / slope if slope > 0 else MAX_BOUND

    def attained(eps: float, starts: int = 0) -> float:
        wc = worst_case(network, pair, np.full(n, eps), starts=starts)
        return max(wc.alpha, wc.beta)

    # The search uses the sensitivity-vertex start only; the answer is re-checked with the
    # random multi-starts too, and searched again with them if they find a worse rate.
    bound, calls = _largest(attained, limit, guess, REL_TOL, BRACKET_STEP)
    if bound > 0:
        calls += 1
        if attained(bound, DEFAULT_STARTS) > limit:
            bound, more = _largest(lambda eps: attained(eps, DEFAULT_STARTS), limit, bound,
                                   REL_TOL, BRACKET_STEP)
            calls += more
    if not guaranteed:
        return Margin(bound, horizon, tolerance, limit, None, calls, 0)
    if bound <= 0:
        return Margin(bound, horizon, tolerance, limit, None, calls, 0,
                      f"no bound above {MIN_BOUND:g} rad keeps the attained rate within the limit")
    found, certs, reason = _guaranteed(network, pair, bound, limit, split)
    return Margin(bound, horizon, tolerance, limit, found, calls, certs, reason)


def _guaranteed(network: Network, pair: Pair, attained: float, limit: float,
                split: ModalSplit | None) -> tuple[float | None, int, str | None]:
    """Largest eps <= eps* whose certified growth bound is below ``limit`` (every eps returned
    is certified); below eps* the decay side holds already (beta is nondecreasing in eps)."""
    split = split if split is not None else ModalSplit(network, pair)
    calls = 0

    def upper(eps: float) -> float:
        nonlocal calls
        calls += 1
        cert = certified_bound(network, pair, eps, split=split, sdp=False)
        # not certifiable counts as far above the limit (finite, for Brent's method)
        return cert.alpha_upper if cert.alpha_upper is not None else UNCERTIFIED

    first = upper(attained)
    if first <= limit:
        return attained, calls, None
    # eps* fails, so the root is bracketed from above by it; the linear guess from below
    hi = attained
    lo = attained * limit / first if first < UNCERTIFIED else attained / 10.0
    while upper(lo) > limit:
        hi, lo = lo, lo / 4.0
        if lo < MIN_BOUND:
            return None, calls, (f"no bound above {MIN_BOUND:g} rad has a certified growth "
                                 "rate within the limit")
    root = brentq(lambda eps: upper(eps) - limit, lo, hi, xtol=GUARANTEED_REL_TOL * lo,
                  rtol=GUARANTEED_REL_TOL)
    found = max(lo, float(root) * (1.0 - GUARANTEED_REL_TOL))
    return (found if upper(found) <= limit else lo), calls, None  # certified, not interpolated


@dataclass(frozen=True)
class SweepPoint:
    """alpha, beta (worst case) and alpha_upper (certified; None when not certifiable) at one
    uniform bound."""

    bound: float
    alpha: float
    beta: float
    alpha_upper: float | None


def sweep(network: Network, pair: Pair, eps_min: float, eps_max: float, count: int,
          *, split: ModalSplit | None = None) -> tuple[SweepPoint, ...]:
    """alpha, beta and alpha_upper at ``count`` log-spaced uniform bounds in
    ``[eps_min, eps_max]`` (SPEC section 4, the curve a designer reads eps* from)."""
    if not 0 < eps_min <= eps_max < math.pi:
        raise InvalidDesign("sweep", f"needs 0 < EPS_MIN <= EPS_MAX < pi, got {eps_min:g}, "
                                     f"{eps_max:g}")
    if count < 1:
        raise InvalidDesign("sweep", f"needs K >= 1 bounds, got {count}")
    split = split if split is not None else ModalSplit(network, pair)
    points = []
    for eps in np.geomspace(eps_min, eps_max, count):
        wc = worst_case(network, pair, float(eps))
        cert = certified_bound(network, pair, float(eps), lower=wc.alpha, split=split)
        points.append(SweepPoint(float(eps), wc.alpha, wc.beta, cert.alpha_upper))
    return tuple(points)
