"""Clopper-Pearson intervals, the Chernoff count and eps_q (gtp.analysis.probabilistic)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binom, binomtest

from gtp.analysis.probabilistic import (
    chernoff_samples,
    clopper_pearson,
    degradation_grid,
    probabilistic_margin,
    refinement,
    unit_samples,
)
from gtp.errors import InvalidDesign


@pytest.mark.parametrize(("losses", "samples"), [(0, 10), (3, 10), (10, 10), (17, 2000),
                                                 (1, 1), (0, 1), (999, 1000)])
@pytest.mark.parametrize("confidence", [0.9, 0.99])
def test_interval_matches_scipy_exact_binomial_ci(losses: int, samples: int,
                                                  confidence: float) -> None:
    ours = clopper_pearson(losses, samples, confidence)
    theirs = binomtest(losses, samples).proportion_ci(confidence, method="exact")
    assert float(ours.lower) == pytest.approx(theirs.low, abs=1e-12)
    assert float(ours.upper) == pytest.approx(theirs.high, abs=1e-12)
    assert float(ours.estimate) == losses / samples


def test_interval_ends_in_closed_form() -> None:
    """No loss: upper = 1 - ((1-c)/2)^(1/N); all lost: lower = ((1-c)/2)^(1/N)."""
    n, c = 500, 0.99
    tail = (1 - c) / 2
    assert float(clopper_pearson(0, n, c).upper) == pytest.approx(1 - tail ** (1 / n), rel=1e-12)
    assert float(clopper_pearson(n, n, c).lower) == pytest.approx(tail ** (1 / n), rel=1e-12)


def test_interval_is_vectorised() -> None:
    band = clopper_pearson([0, 5, 100], 100, 0.99)
    assert band.lower.shape == band.upper.shape == (3,)
    assert band.lower[0] == 0.0 and band.upper[2] == 1.0
    assert np.all(band.lower <= band.estimate) and np.all(band.estimate <= band.upper)


@pytest.mark.parametrize(("p", "samples"), [(0.003, 400), (0.05, 200), (0.3, 60)])
def test_coverage_in_1000_seeded_repetitions(p: float, samples: int) -> None:
    """A problem with a known loss probability: Bernoulli(p) draws through the same interval
    code; the 0.99 interval contains p in at least 99 % of 1000 seeded repetitions."""
    rng = np.random.default_rng([20, samples])
    losses = (rng.random((1000, samples)) < p).sum(axis=1)
    band = clopper_pearson(losses, samples, 0.99)
    covered = np.mean((band.lower <= p) & (p <= band.upper))
    assert covered >= 0.99


@pytest.mark.parametrize("samples", [20, 300])
def test_exact_coverage_is_at_least_the_confidence_for_every_p(samples: int) -> None:
    """The exact coverage sum_k binom(k; N, p) [p in CI(k)] >= c on a fine grid of p."""
    k = np.arange(samples + 1)
    band = clopper_pearson(k, samples, 0.95)
    for p in np.linspace(0.001, 0.999, 400):
        inside = (band.lower <= p) & (p <= band.upper)
        assert binom.pmf(k, samples, p)[inside].sum() >= 0.95 - 1e-12


def test_chernoff_count_is_the_smallest_satisfying_the_bound() -> None:
    n = chernoff_samples(0.01, 0.99)
    assert n == 26492
    need = math.log(2 / 0.01) / (2 * 0.01**2)
    assert n >= need > n - 1


def test_chernoff_accuracy_holds_empirically() -> None:
    a, c, p = 0.05, 0.9, 0.4
    n = chernoff_samples(a, c)
    rng = np.random.default_rng(3)
    estimates = (rng.random((2000, n)) < p).mean(axis=1)
    assert np.mean(np.abs(estimates - p) <= a) >= c


@pytest.mark.parametrize(("call", "field"), [
    (lambda: clopper_pearson(1, 10, 1.0), "confidence"),
    (lambda: clopper_pearson(11, 10, 0.9), "losses"),
    (lambda: clopper_pearson(0, 0, 0.9), "samples"),
    (lambda: chernoff_samples(0.0, 0.9), "accuracy"),
    (lambda: probabilistic_margin([1.0], [0.0], 1.5), "risk"),
])
def test_bad_parameters_name_themselves(call: object, field: str) -> None:
    with pytest.raises(InvalidDesign, match=f"^{field}: "):
        call()  # type: ignore[operator]


def test_unit_samples_have_the_unit_spread() -> None:
    rng = np.random.default_rng(0)
    u = unit_samples(rng, 20000, 3, "uniform")
    assert u.min() >= -1 and u.max() <= 1 and u.var() == pytest.approx(1 / 3, rel=0.03)
    z = unit_samples(rng, 20000, 3, "normal")
    assert z.std() == pytest.approx(1.0, rel=0.03)
    with pytest.raises(InvalidDesign, match=r"^distribution: "):
        unit_samples(rng, 1, 1, "cauchy")  # type: ignore[arg-type]


def test_eps_q_is_the_largest_eps_within_the_risk() -> None:
    eps = np.array([1.0, 2.0, 3.0, 4.0])
    upper = np.array([0.001, 0.02, 0.005, 0.5])  # not monotone: the largest passing one counts
    assert probabilistic_margin(eps, upper, 0.01) == 3.0
    assert probabilistic_margin(eps, upper, 1e-4) is None
    finer = refinement(eps, upper, 0.01, 3)
    assert finer.size == 3 and np.all((finer > 3.0) & (finer < 4.0))
    assert refinement(eps, upper, 1e-4, 3).size == 0


def test_degradation_grid_spans_eps_star_and_the_bound() -> None:
    grid = degradation_grid(1e-3, 1e-2, 9, 32.0)
    assert grid[0] == pytest.approx(5e-4) and grid[-1] == pytest.approx(3.2e-2)
    assert np.allclose(np.diff(np.log(grid)), np.log(grid[1] / grid[0]))
    no_margin = degradation_grid(0.0, 1e-2, 5, 32.0)  # eps* = 0: from half the bound
    assert no_margin[0] == pytest.approx(5e-3)
