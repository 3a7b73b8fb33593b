from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gtp.analysis.spectrum import spectrum
from tests.helpers import cycle_laplacian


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


def test_leader_follower_tree_spectrum_is_the_diagonal() -> None:
    # Agent k follows agent (k - 1) // 2 with weight k: every block is a single agent.
    n = 15
    lap = np.zeros((n, n))
    for k in range(1, n):
        lap[k, (k - 1) // 2] = -float(k)
        lap[k, k] = float(k)
    np.testing.assert_array_equal(np.sort(spectrum(lap).eigenvalues.real), np.sort(-np.diag(lap)))


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 12), st.integers(0, 2**32 - 1), st.floats(0.05, 0.6))
def test_block_spectrum_equals_dense_eigvals(n: int, seed: int, density: float) -> None:
    """Random digraphs, often reducible: the per-component spectrum is the dense one."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.1, 2.0, (n, n)) * (rng.uniform(size=(n, n)) < density)
    for k in range(1, n):  # keep a spanning tree so the zero eigenvalue is simple
        a[k, rng.integers(0, k)] = rng.uniform(0.1, 2.0)
    np.fill_diagonal(a, 0.0)
    lap = np.diag(a.sum(1)) - a
    ours = spectrum(lap).eigenvalues
    dense = np.linalg.eigvals(-lap)
    dist = np.abs(ours[:, None] - dense[None, :])
    assert np.max(dist.min(axis=0)) < 1e-6 and np.max(dist.min(axis=1)) < 1e-6
