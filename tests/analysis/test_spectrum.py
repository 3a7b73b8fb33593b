from __future__ import annotations

import numpy as np
import pytest

from analysis.spectrum import spectrum


def cycle_laplacian(n: int) -> np.ndarray:
    """Agent i pursues agent i+1 (mod n): L = I - P, a circulant."""
    return np.eye(n) - np.roll(np.eye(n), 1, axis=1)


def test_paper_spectrum(paper_laplacian: np.ndarray) -> None:
    mu = spectrum(paper_laplacian).eigenvalues
    expected = [0, -2, -2.138940 - 1.291887j, -2.138940 + 1.291887j, -2.222120]
    np.testing.assert_allclose(mu, expected, atol=5e-7)
    assert mu[0] == 0  # snapped exactly
    assert mu[2] == np.conj(mu[3])


@pytest.mark.parametrize("n", [3, 4, 5, 8, 13])
def test_cycle_spectrum_closed_form(n: int) -> None:
    mu = spectrum(cycle_laplacian(n)).eigenvalues
    closed = np.exp(2j * np.pi * np.arange(n) / n) - 1
    assert np.max(np.abs(mu[:, None] - closed[None, :]).min(axis=0)) < 1e-12
    # Real ones are exactly real, conjugates exactly conjugate.
    assert np.all(np.isin(np.conj(mu), mu))


def test_repeated_eigenvalues_are_counted() -> None:
    # Star: every agent pursues agent 0 -> eigenvalue -1 with multiplicity n - 1.
    n = 5
    lap = np.eye(n)
    lap[:, 0] -= 1
    lap[0, 0] = 0
    spec = spectrum(lap)
    assert sorted(spec.multiplicity.tolist()) == [1, 4, 4, 4, 4]
