"""Probabilistic margin (SPEC section 11): how likely the pattern is lost under random gain errors.

The gain-angle errors ``dtheta_i`` are independent draws, uniform on ``[-eps, eps]`` or normal with
standard deviation ``eps`` (``uncertainty.distribution``), constant in time. Every draw is written
``dtheta = eps * u`` with a *unit* sample u (uniform on ``[-1, 1]^n`` or standard normal), so one
set of unit samples serves every eps of the degradation curve (common random numbers: the curve
is smooth and cheap, as in Barmish, Lagoa and Tempo's degradation curves).

With k losses among N independent samples the loss probability P is estimated by ``k / N``, with
the exact two-sided Clopper-Pearson interval at confidence c (Chen, Aravena and Zhou):

    ``lower = B^-1((1 - c)/2; k, N - k + 1)``,   ``upper = B^-1((1 + c)/2; k + 1, N - k)``

(B^-1 the beta quantile; lower = 0 when k = 0, upper = 1 when k = N). It covers P with probability
at least c for every P and N, without a normal approximation. The sample count for a requested
accuracy a (``|k/N - P| <= a`` with probability at least c) is the Chernoff-Hoeffding bound

    ``N >= ln(2 / (1 - c)) / (2 a^2)``.

The probabilistic margin ``eps_q`` is the largest eps whose upper confidence bound is at most the
risk q: with confidence c, at eps_q the pattern is lost with probability at most q.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gtp.errors import InvalidDesign

Distribution = Literal["uniform", "normal"]
DISTRIBUTIONS: tuple[Distribution, ...] = ("uniform", "normal")
# The document's defaults and cap (here, not with the sampler: the design schema and the task
# registry read them on every command's start-up, and the sampler's module costs ~7 ms to import)
MAX_SAMPLES = 10_000_000
DEFAULT_ACCURACY = 0.02  # Chernoff accuracy when no sample count is given (N = 6623 at 0.99)
DEFAULT_CONFIDENCE = 0.99
DEFAULT_RISK = 0.01


@dataclass(frozen=True)
class Interval:
    """``estimate = losses / samples`` with its Clopper-Pearson ``[lower, upper]`` (arrays when
    the losses are)."""

    estimate: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise InvalidDesign("confidence", f"must lie in (0, 1), got {confidence:g}")


def clopper_pearson(losses: ArrayLike, samples: int, confidence: float) -> Interval:
    """Exact two-sided interval for a binomial probability from ``losses`` out of ``samples``
    (vectorised over ``losses``)."""
    _check_confidence(confidence)
    if samples < 1:
        raise InvalidDesign("samples", f"must be at least 1, got {samples}")
    k = np.asarray(losses, dtype=np.float64)
    if np.any((k < 0) | (k > samples)) or np.any(k != np.round(k)):
        raise InvalidDesign("losses", f"must be whole numbers in [0, {samples}]")
    from scipy.stats import beta  # here: the design schema imports this module's defaults

    tail = (1.0 - confidence) / 2.0
    with np.errstate(invalid="ignore"):  # the k = 0 and k = N ends are set below
        lower = np.where(k > 0, beta.ppf(tail, k, samples - k + 1.0), 0.0)
        upper = np.where(k < samples, beta.ppf(1.0 - tail, k + 1.0, samples - k), 1.0)
    return Interval(k / samples, np.asarray(lower, dtype=np.float64),
                    np.asarray(upper, dtype=np.float64))


def chernoff_samples(accuracy: float, confidence: float) -> int:
    """Smallest N with ``N >= ln(2 / (1 - c)) / (2 a^2)``: then ``|k/N - P| <= a`` with
    probability at least c (Chernoff-Hoeffding)."""
    _check_confidence(confidence)
    if not 0.0 < accuracy < 1.0:
        raise InvalidDesign("accuracy", f"must lie in (0, 1), got {accuracy:g}")
    return math.ceil(math.log(2.0 / (1.0 - confidence)) / (2.0 * accuracy * accuracy))


def unit_samples(rng: np.random.Generator, count: int, n: int, distribution: Distribution
                 ) -> NDArray[np.float64]:
    """``count`` unit samples of n independent errors: uniform on [-1, 1] or standard normal;
    the errors at spread eps are ``eps * u``."""
    if distribution == "uniform":
        return rng.uniform(-1.0, 1.0, size=(count, n))
    if distribution == "normal":
        return rng.standard_normal(size=(count, n))
    raise InvalidDesign("distribution", f"must be one of {', '.join(DISTRIBUTIONS)}, "
                                        f"got {distribution!r}")


def degradation_grid(eps_star: float, bound: float, points: int, span: float
                     ) -> NDArray[np.float64]:
    """The curve's ``points`` log-spaced eps: from half the smaller of eps* and the bound up to
    ``span`` times eps* (or the bound, if larger), kept below pi."""
    low = 0.5 * min(x for x in (eps_star, bound) if x > 0)
    high = min(max(span * max(eps_star, low), bound), 3.0)
    return np.geomspace(low, max(high, 2.0 * low), points)


def probabilistic_margin(eps: ArrayLike, upper: ArrayLike, risk: float) -> float | None:
    """``eps_q`` = the largest eps (of those evaluated) whose upper confidence bound is <= q;
    None when none is (too few samples, or the risk is reached below every eps evaluated)."""
    if not 0.0 < risk < 1.0:
        raise InvalidDesign("risk", f"must lie in (0, 1), got {risk:g}")
    e, u = np.asarray(eps, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    within = u <= risk
    return float(e[within].max()) if within.any() else None


def refinement(eps: ArrayLike, upper: ArrayLike, risk: float, points: int
               ) -> NDArray[np.float64]:
    """``points`` log-spaced eps strictly between ``eps_q`` and the next evaluated eps above it
    (where the upper bound first exceeds q): the second pass that pins eps_q down. Empty when
    there is nothing to refine."""
    e, u = np.asarray(eps, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    found = probabilistic_margin(e, u, risk)
    above = e[e > found] if found is not None else e[e > 0]
    if found is None or above.size == 0:
        return np.empty(0)
    return np.geomspace(found, float(above.min()), points + 2)[1:-1]
