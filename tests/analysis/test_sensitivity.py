"""Analytic critical-mode sensitivities against finite differences, and the circular block."""

from __future__ import annotations

import numpy as np
import pytest

from gtp.analysis.network import gain_for_angle, system_matrix
from gtp.analysis.pattern import Pair, feasible_pairs
from gtp.analysis.sensitivity import (
    circular_block,
    circular_block_derivative,
    sensitivities,
    sine_reach,
)
from gtp.analysis.spectrum import spectrum
from tests.helpers import PAPER_AXIS, PAPER_L, random_design

AXIS = PAPER_AXIS


def _rates(lap: np.ndarray, pair: Pair, delta: np.ndarray, dim: int) -> np.ndarray:
    th = pair.theta_f + delta
    ev = np.linalg.eigvals(system_matrix(lap, th, gain_for_angle(pair.mu_a, th), AXIS, dim))
    targets = (1j * pair.omega_a, 1j * pair.omega_b)
    return np.array([ev[np.argmin(np.abs(ev - t))].real for t in targets])


def _finite_differences(lap: np.ndarray, pair: Pair, dim: int, h: float = 1e-6) -> np.ndarray:
    n = lap.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        out[i] = (_rates(lap, pair, e, dim) - _rates(lap, pair, -e, dim)) / (2 * h)
    return out


def test_paper_sensitivities_match_finite_differences_and_agent_4_is_zero() -> None:
    pair = feasible_pairs(spectrum(PAPER_L)).pair(0)
    sens = sensitivities(PAPER_L, pair, AXIS, 3)
    assert sens.rate.shape == (5, 2)
    np.testing.assert_allclose(sens.rate, _finite_differences(PAPER_L, pair, 3), atol=1e-7)
    assert np.all(sens.rate[4] == 0.0)
    assert np.all(np.abs(sens.rate[:4]) > 1e-3)
    # First order at the vertex [eps]*4: sum of |dRe(lambda_b)/dtheta_i| eps ~ alpha.
    assert np.abs(sens.rate[:, 1]).sum() * 0.01 == pytest.approx(0.0129454, rel=1e-3)


@pytest.mark.parametrize(("seed", "n", "dim"), [(1, 5, 3), (2, 6, 2), (3, 7, 3), (4, 8, 2)])
def test_random_digraphs_match_finite_differences(seed: int, n: int, dim: int) -> None:
    lap, pair = random_design(seed, n)
    sens = sensitivities(lap, pair, AXIS, dim)
    np.testing.assert_allclose(sens.rate, _finite_differences(lap, pair, dim), atol=1e-6)


def test_circular_block_carries_the_spectrum_of_a() -> None:
    """eig(A) = eig(M) + conj(eig(M)) + eig(-diag(g) - L) (3-D), for any per-agent angles."""
    pair = feasible_pairs(spectrum(PAPER_L)).pair(0)
    th = pair.theta_f + np.random.default_rng(0).uniform(-0.5, 0.5, 5)
    g = gain_for_angle(pair.mu_a, th)
    m = np.linalg.eigvals(circular_block(PAPER_L, pair.mu_a, th))
    axis_part = np.linalg.eigvals(-np.diag(g) - PAPER_L)
    expected = np.sort_complex(np.concatenate([m, m.conj(), axis_part]))
    full = np.sort_complex(np.linalg.eigvals(system_matrix(PAPER_L, th, g, AXIS, 3)))
    np.testing.assert_allclose(full, expected, atol=1e-9)
    planar = np.sort_complex(np.linalg.eigvals(system_matrix(PAPER_L, th, g, AXIS, 2)))
    np.testing.assert_allclose(planar, np.sort_complex(np.concatenate([m, m.conj()])), atol=1e-9)


def test_rows_are_exact_in_cos_and_sin() -> None:
    pair = feasible_pairs(spectrum(PAPER_L)).pair(0)
    nominal = np.full(5, pair.theta_f)
    m0 = circular_block(PAPER_L, pair.mu_a, nominal)
    n0 = circular_block_derivative(PAPER_L, pair.mu_a, nominal)
    delta = np.array([0.3, -1.2, 2.0, 0.0, -0.01])
    exact = circular_block(PAPER_L, pair.mu_a, nominal + delta)
    np.testing.assert_allclose(np.cos(delta)[:, None] * m0 + np.sin(delta)[:, None] * n0, exact,
                               atol=1e-13)


@pytest.mark.parametrize("eps", [1e-3, 0.5, 1.5, np.pi / 2, 1.8, 2.5, 3.1])
def test_sine_reach_is_the_largest_sine_over_the_box(eps: float) -> None:
    """The radius of the sine term the certificates use: a dense grid of |d| <= eps reaches it
    and never exceeds it (``sin eps`` falls short once eps > pi/2, where d = pi/2 is inside)."""
    grid = np.linspace(-eps, eps, 20_001)
    assert float(sine_reach(np.array(eps))) == pytest.approx(np.abs(np.sin(grid)).max(),
                                                             abs=1e-8)
    assert np.abs(np.sin(grid)).max() <= float(sine_reach(np.array(eps))) + 1e-15
