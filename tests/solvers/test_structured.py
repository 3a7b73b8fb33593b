"""Pieces of the structured certificate: the per-agent arc maximum, the critical node's bound on
the Bloch ball, and the Lyapunov inequality of the matrix it reports."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.linalg import eigh
from scipy.spatial import ConvexHull

from gtp.analysis.sensitivity import circular_block
from gtp.solvers.structured import (
    SEARCH_COARSE,
    SEARCH_FINE,
    SEARCH_INRADIUS,
    ModalSplit,
    StructuredBound,
    arc_gain,
    critical_gamma,
    fibonacci_grid,
    lyapunov_matrix,
    structured_bound,
)
from tests.corpus import CorpusDesign, corpus


@pytest.mark.parametrize("eps", [1e-6, 1e-3, 0.3, 1.2, 2.5])
def test_arc_gain_is_the_maximum_over_the_arc(eps: float) -> None:
    rng = np.random.default_rng(0)
    p = rng.normal(size=(200, 20))
    q = rng.normal(size=(200, 20)) * rng.choice([1.0, 1e-5], (200, 20))
    e = np.full((1, 20), eps)
    grid = np.linspace(-1.0, 1.0, 4001)[:, None, None] * e
    brute = ((np.cos(grid) - 1.0) * p + np.sin(grid) * q).max(axis=0)
    value = arc_gain(p, q, e)
    assert np.all(value >= brute - 1e-15)  # never below a sampled value: it is the maximum
    assert np.allclose(value, brute, atol=2e-6 * eps * np.abs(q).max() + 1e-15)


@pytest.mark.parametrize("eps", [0.3, 2.5])
def test_arc_gain_of_a_zero_entry_is_zero(eps: float) -> None:
    """A zero entry (p = q = 0: an absent edge) gains nothing; beyond pi/2 it once gave
    0 / 0 = NaN in the closed form."""
    p, q = np.array([[0.0, 1.0, -1.0]]), np.array([[0.0, 0.0, 0.5]])
    value = arc_gain(p, q, np.full((1, 3), eps))
    assert np.all(np.isfinite(value)) and value[0, 0] == 0.0


@pytest.mark.parametrize("points", [SEARCH_COARSE, SEARCH_FINE])
def test_a_search_grid_s_scale_is_its_hull_s_inradius(points: int) -> None:
    """SEARCH_INRADIUS holds qhull's inradius of each search grid (the search keeps the steps it
    took when it bounded with these hulls; nothing certified rests on them)."""
    hull = ConvexHull(fibonacci_grid(points))
    assert len(hull.vertices) == points
    assert float(-hull.equations[:, 3].max()) == pytest.approx(SEARCH_INRADIUS[points], rel=1e-14)


def test_the_critical_node_s_bound_holds_and_is_tighter_than_the_old_polytope() -> None:
    """critical_gamma is above the node's value at every sampled Bloch vector and at most the
    maximum over the vertices of the polytope it replaced (qhull's hull of a 4000-point
    Fibonacci grid, scaled to contain the sphere), for tuned and diagonal transforms."""
    from gtp.solvers.structured import CriticalTransform, _critical_values, _tuned

    grid = fibonacci_grid(SEARCH_FINE)
    hull = ConvexHull(grid)
    polytope = grid[hull.vertices] / float(-hull.equations[:, 3].max()) * (1.0 + 1e-12)
    rng = np.random.default_rng(8)
    samples = rng.normal(size=(20000, 3))
    samples /= np.linalg.norm(samples, axis=1, keepdims=True)
    for design in [d for d in corpus(30) if d.network.n <= 20][:6]:
        split = ModalSplit(design.network, design.pair)
        for eps in (1e-4, 1e-2):
            box = np.full(design.network.n, eps)
            start = CriticalTransform(split.rho_centre)
            for t in (start, _tuned(split, box, start)):
                values = _critical_values(split, box, t)
                bound = critical_gamma(split, box, t)
                assert values(samples).max() <= bound <= values(polytope).max()


def test_lyapunov_inequality_at_vertices_and_samples() -> None:
    design = next(d for d in corpus(20) if 6 <= d.network.n <= 9)
    split = ModalSplit(design.network, design.pair)
    eps = np.full(design.network.n, 2e-3)
    found = structured_bound(split, eps)
    _assert_lyapunov_on_samples(design, split, found, eps, seed=2, samples=300)
    assert found.critical <= found.circular


def _assert_lyapunov_on_samples(design: CorpusDesign, split: ModalSplit, found: StructuredBound,
                                eps: NDArray[np.float64], seed: int,
                                samples: int) -> None:
    """The bound's Lyapunov matrix P certifies found.circular at box vertices (odd k) and
    uniform samples (even k): ``lambda_max(P M + M^H P, P) / 2 <= bound``."""
    p = lyapunov_matrix(split, found)
    rng = np.random.default_rng(seed)
    lap, pair = design.network.laplacian, design.pair
    for k in range(samples):
        delta = rng.choice([-1.0, 1.0], eps.size) * eps if k % 2 else rng.uniform(-eps, eps)
        m = circular_block(lap, pair.mu_a, pair.theta_f + delta)
        assert eigh(p @ m + m.conj().T @ p, p, eigvals_only=True)[-1] / 2 <= found.circular


def test_perron_scales_reach_the_perron_root_of_the_metzler_bound() -> None:
    """lambda_max of the comparison matrix weighted by the Perron scales equals the Perron root of
    its Metzler bound (the critical couplings, exact 2-norms, may only lower it), and no random
    diagonal scaling does better than that root."""
    from gtp.solvers.structured import CriticalTransform, _Bounds

    design = next(d for d in corpus(40) if 10 <= d.network.n <= 20)
    split = ModalSplit(design.network, design.pair)
    bounds = _Bounds(split, np.full(design.network.n, 3e-3))
    comp = bounds.comparison(4, CriticalTransform(1.0), 0.0)
    root = float(np.linalg.eigvals(comp.metzler).real.max())
    best = float(np.linalg.eigvalsh(comp.weighted(comp.perron_scales()))[-1])
    assert best <= root * (1 + 1e-9) + 1e-15
    rng = np.random.default_rng(4)
    for _ in range(200):
        scales = np.exp(rng.normal(size=len(comp.metzler)))
        scales /= scales[0]
        m = comp.metzler
        ratio = scales[:, None] / scales[None, :]
        metzler_sym = (ratio * m + (ratio * m).T) / 2.0
        assert np.linalg.eigvalsh(metzler_sym)[-1] >= root * (1 - 1e-9) - 1e-15


def test_follower_near_the_critical_edge_is_tight_at_eps_star_size() -> None:
    """A follower whose mode sits 1e-4..1e-2 inside the critical edge (issue 18): the balance
    weights alone left the structured bound 42x above alpha at 4.3e-5 rad on this design; the
    Perron D-scales bring it within 10 %."""
    from gtp.solvers.worst_case import worst_case
    from tests.corpus import hard_corpus

    design = next(d for d in hard_corpus(12) if d.name == "follower_edge-n26-d2-s1800058")
    eps = 4.33e-5
    found = structured_bound(ModalSplit(design.network, design.pair),
                             np.full(design.network.n, eps))
    alpha = worst_case(design.network, design.pair, np.full(design.network.n, eps)).alpha
    assert alpha <= found.circular <= 1.1 * alpha


def test_critical_transform_on_a_nearly_parallel_critical_mode() -> None:
    """A follower mode nearly parallel to critical mode b (|W_b| ~ 3.5e3 |W_a|): the diagonal
    weighting on the old rho grid (1e-3..1e3) left the critical node 17x above alpha and the
    bound 1130x; centring rho on (|W_a| / |W_b|)^2 and tuning the transform's mixing term brings
    the node within 5 % and the bound within 3x. The reported Lyapunov matrix still holds."""
    from gtp.solvers.structured import CriticalTransform, _tuned
    from gtp.solvers.worst_case import worst_case
    from tests.corpus import hard_corpus

    design = next(d for d in hard_corpus(16) if d.name == "follower_edge-n10-d3-s1800064")
    eps = np.full(design.network.n, 3.15e-4)
    split = ModalSplit(design.network, design.pair)
    alpha = worst_case(design.network, design.pair, np.full(design.network.n, eps)).alpha
    start = CriticalTransform(split.rho_centre)
    tuned = _tuned(split, eps, start)
    assert critical_gamma(split, eps, tuned) <= 1.05 * alpha
    found = structured_bound(split, eps)
    assert alpha <= found.circular <= 3.0 * alpha
    _assert_lyapunov_on_samples(design, split, found, eps, seed=5, samples=200)
