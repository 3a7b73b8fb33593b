"""Robustness margins (SPEC section 4): the largest uniform bound eps that keeps the formation's
radius within ``[1/(1+tau), 1+tau]`` over the mission horizon T, i.e.

    ``max(alpha(eps), beta(eps)) * T <= ln(1 + tau)``.

The attained margin uses the worst case (:mod:`gtp.solvers.worst_case`); the guaranteed margin uses
the certified growth bound ``alpha_upper`` (:mod:`gtp.solvers.certificate`, valid for time-varying
errors) in place of alpha. The certificate bounds growth only, so the decay side of the guaranteed
margin still rests on the attained beta. The rates grow about linearly with eps, so the root search
starts from the first-order estimate and needs only a few evaluations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from gtp.analysis.errors import InvalidDesign
from gtp.analysis.pattern import Pair
from gtp.analysis.sensitivity import sensitivities
from gtp.solvers.certificate import Certificate, certified_bound, recertified_bound
from gtp.solvers.worst_case import DEFAULT_STARTS, worst_case

REL_TOL = 1e-3  # relative accuracy of the attained margin
GUARANTEED_REL_TOL = 1e-3  # cheap: numpy re-checks of two certificates
MAX_BOUND = 1.0  # rad: a larger margin is reported as "at least MAX_BOUND"
BRACKET_STEP = 1.25


@dataclass(frozen=True)
class Margin:
    """``bound`` = attained margin eps*, ``guaranteed_bound`` = certified one (None when not
    asked for); ``rate_limit = ln(1 + tolerance) / horizon``; ``evaluations`` worst cases in the
    attained search, ``certificates`` SDP bisections for the guaranteed one."""

    bound: float
    horizon: float
    tolerance: float
    rate_limit: float
    guaranteed_bound: float | None
    evaluations: int
    certificates: int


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
        if eps < 1e-12:
            return 0.0, calls
    root = brentq(excess, lo, hi, xtol=rel_tol * lo, rtol=rel_tol)
    return max(lo, float(root) * (1.0 - rel_tol)), calls  # on the safe side of the tolerance


def margin(
    lap: NDArray[np.float64],
    pair: Pair,
    axis: NDArray[np.float64],
    dimension: int,
    horizon: float,
    tolerance: float,
    *,
    guaranteed: bool = True,
) -> Margin:
    """Attained margin eps* (worst case) and, when ``guaranteed``, the certified margin."""
    if not horizon > 0:
        raise InvalidDesign("uncertainty.horizon", "must be > 0 (s)")
    if not tolerance > 0:
        raise InvalidDesign("uncertainty.tolerance", "must be > 0")
    n = lap.shape[0]
    limit = math.log1p(tolerance) / horizon
    slope = float(np.abs(sensitivities(lap, pair, axis, dimension).rate).sum(axis=0).max())
    guess = limit / slope if slope > 0 else MAX_BOUND

    def attained(eps: float, starts: int = 0) -> float:
        wc = worst_case(lap, pair, axis, dimension, np.full(n, eps), starts=starts)
        return max(wc.alpha, wc.beta)

    # The search uses the sensitivity-vertex start only; the answer is re-checked with the
    # random multi-starts too, and searched again with them if they find a worse rate.
    bound, calls = _largest(attained, limit, guess, REL_TOL, BRACKET_STEP)
    calls += 1
    if attained(bound, DEFAULT_STARTS) > limit:
        bound, more = _largest(lambda eps: attained(eps, DEFAULT_STARTS), limit, bound,
                               REL_TOL, BRACKET_STEP)
        calls += more
    certified, sdps = None, 0
    if guaranteed and bound > 0:
        certified, sdps = _guaranteed(lap, pair, axis, dimension, bound, limit)
    return Margin(bound, horizon, tolerance, limit, certified, calls, sdps)


def _guaranteed(lap: NDArray[np.float64], pair: Pair, axis: NDArray[np.float64],
                dimension: int, attained: float, limit: float) -> tuple[float, int]:
    """Largest eps <= eps* whose growth is certified below ``limit``. One certificate (SDP
    bisection) at eps*, then at the eps its multipliers reach; between them the search only
    re-checks those multipliers in numpy. Every eps returned is certified. Below eps* the
    decay side holds already (beta is nondecreasing in eps)."""
    n = lap.shape[0]
    best, centre, sdps = 0.0, attained, 0
    for _ in range(2):
        # alpha only seeds the bisection's floor: the vertex start is enough
        alpha = worst_case(lap, pair, axis, dimension, np.full(n, centre), starts=0).alpha
        cert = certified_bound(lap, pair, dimension, np.full(n, centre), lower=alpha)
        sdps += 1

        def upper(eps: float, cert: Certificate = cert) -> float:
            return recertified_bound(lap, pair, dimension, np.full(n, eps), cert)

        found, _ = _largest(upper, limit, centre * limit / max(cert.alpha_upper, limit),
                            GUARANTEED_REL_TOL, 1.0 + 2.0 * GUARANTEED_REL_TOL)
        best, centre = max(best, min(found, attained)), found
        if centre <= 0.0:  # nothing certified below eps*: no second certificate to try
            break
    return best, sdps
