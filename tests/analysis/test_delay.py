"""Characteristic roots of the delayed formation (gtp.analysis.delay): Lambert W over all branches
against a brute search, the per-mode equation against the n x n characteristic matrix, the
first-order slopes against finite differences, refined collocation roots against a fine
collocation, and the paper design's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import lambertw

from gtp.analysis.delay import (
    MODELS,
    RefinedRoot,
    collocated_roots,
    delay_blocks,
    delay_slope,
    lambert_rightmost,
    null_vector,
    refine_root,
    relative_slope,
)
from gtp.analysis.pattern import feasible_pairs
from gtp.analysis.spectrum import spectrum
from tests.corpus import CorpusDesign, corpus

FINE_NODES = 30  # the "fine" collocation: N well above what the default picks at these h
PAPER_L = np.array([[1.5, -1, -0.5, 0, 0], [0, 1.5, -1.5, 0, 0], [0, 0, 1.5, -1.5, 0],
                    [-1, -1, 0, 2, 0], [0, 0, 0, -2, 2]], dtype=float)


def _paper_blocks(model: str):  # type: ignore[no-untyped-def]
    spec = spectrum(PAPER_L)
    pair = feasible_pairs(spec).pairs[0]
    return spec, pair, delay_blocks(PAPER_L, spec.eigenvalues, pair.theta_f, pair.g_f, 3,
                                    model)  # type: ignore[arg-type]


def _critical_root(block, omega: float) -> RefinedRoot:  # type: ignore[no-untyped-def]
    delta = block.matrix(1j * omega, 0.0)
    guess = (np.linspace(1.0, 2.0, block.n) + 0.5j).astype(np.complex128)
    return RefinedRoot(1j * omega, null_vector(delta, guess), null_vector(delta, guess, True),
                       True, 0)


def test_lambert_rightmost_is_the_best_branch_of_a_brute_search() -> None:
    rng = np.random.default_rng(7)
    nu = (rng.normal(size=300) + 1j * rng.normal(size=300)) * rng.choice([0.1, 1, 10, 100], 300)
    nu[:20] = rng.normal(size=20) * 5  # real arguments too
    for gain, h in ((0.3, 1e-3), (2.0, 0.05), (0.5, 1.0), (1.0, 7.0)):
        fast = lambert_rightmost(nu, gain, h)
        z = nu * h * math.exp(gain * h)
        brute = np.array([lambertw(z, k) for k in range(-60, 61)])  # (branches, modes)
        best = brute[np.argmax(brute.real, axis=0), np.arange(nu.size)]
        # real parts: a real argument below -1/e has a conjugate pair of rightmost roots
        np.testing.assert_allclose(fast.roots.real, -gain + best.real / h, rtol=1e-12,
                                   atol=1e-12)
        residual = fast.roots + gain - nu * np.exp(-fast.roots * h)
        assert np.abs(residual).max() <= 1e-9 * np.abs(nu).max()
        # which branch won: the principal one, for real (Shinozaki-Mori) and complex arguments
        assert np.all(fast.branches == 0)


def test_relative_block_roots_are_the_per_mode_lambert_roots() -> None:
    spec, pair, blocks = _paper_blocks("relative")
    plane = blocks[0]
    for h in (1e-3, 0.3):
        roots = lambert_rightmost(spec.eigenvalues * plane.rho, pair.g_f, h).roots
        for s in roots[np.isfinite(roots)]:
            sv = np.linalg.svd(plane.matrix(complex(s), h), compute_uv=False)
            assert sv[-1] <= 1e-12 * sv[0]


def test_paper_design_first_order_slopes() -> None:
    """Relative: Re ds/dh = omega^2 (1.33 for omega_a); neighbours: computed (about 1.53)."""
    _, pair, rel = _paper_blocks("relative")
    _, _, nb = _paper_blocks("neighbours")
    for omega in (pair.omega_a, pair.omega_b):
        slope = delay_slope(rel[0], _critical_root(rel[0], omega))
        assert abs(slope - relative_slope(omega, pair.g_f)) <= 1e-10
        assert abs(slope.real - omega**2) <= 1e-10
    neighbours = delay_slope(nb[0], _critical_root(nb[0], pair.omega_a))
    assert neighbours.real == pytest.approx(1.5327, abs=1e-4)
    assert rel[0].matrix(0.0, 0.0).shape == (5, 5)


def test_paper_relative_growth_at_the_issue_delay() -> None:
    spec, pair, blocks = _paper_blocks("relative")
    roots = lambert_rightmost(spec.eigenvalues * blocks[0].rho, pair.g_f, 0.72e-3).roots
    assert roots.real.max() == pytest.approx(9.5135e-4, rel=1e-4)


def _design_blocks(design: CorpusDesign, model: str):  # type: ignore[no-untyped-def]
    spec = spectrum(design.network.laplacian)
    return delay_blocks(design.network.laplacian, spec.eigenvalues, design.pair.theta_f,
                        design.pair.g_f, design.network.dimension, model)  # type: ignore[arg-type]


@pytest.mark.parametrize("model", MODELS)
def test_slopes_match_finite_differences_of_the_followed_root(model: str) -> None:
    for design in corpus(4, seed=3, high=25):
        plane = _design_blocks(design, model)[0]
        for omega in (design.pair.omega_a, design.pair.omega_b):
            root = _critical_root(plane, omega)
            slope = delay_slope(plane, root)
            step = 1e-6 / max(1.0, abs(omega) * plane.gain)
            moved = refine_root(plane, step, root.value + slope * step, root.right)
            assert moved.converged
            assert abs((moved.value - root.value) / step - slope) <= 1e-4 * max(1.0, abs(slope))


def _collocation_agrees(model: str, count: int, high: int) -> None:
    from gtp.analysis.delay import collocation_nodes

    for design in corpus(count, seed=11, high=high):
        for block in _design_blocks(design, model):
            h = 0.3 / max(abs(design.pair.omega_a), abs(design.pair.omega_b))
            roots = []
            for nodes, count in ((collocation_nodes(block, h, 1.0), 4), (FINE_NODES, 8)):
                found = collocated_roots(block, h, count, nodes)
                refined = [refine_root(block, h, complex(s0), v0)
                           for s0, v0 in zip(found.values, found.vectors, strict=True)]
                assert all(r.converged for r in refined)
                roots.append(np.array([r.value for r in refined]))
            coarse, fine = roots
            assert coarse.real.max() == pytest.approx(fine.real.max(), rel=1e-6, abs=1e-9)
            for s in coarse:  # conjugate pairs (axis block) come in either order
                assert np.abs(fine - s).min() <= 1e-6 * max(1.0, abs(s))


@pytest.mark.parametrize("model", MODELS)
def test_refined_collocation_roots_equal_a_fine_collocation(model: str) -> None:
    """The default N (from h times the root radius) against FINE_NODES, both Newton-refined."""
    _collocation_agrees(model, 3, 10)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_refined_collocation_roots_equal_a_fine_collocation_up_to_30_agents(model: str) -> None:
    _collocation_agrees(model, 4, 30)
