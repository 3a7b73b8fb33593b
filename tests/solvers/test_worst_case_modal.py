"""The large-n eigentriples (Davidson iteration on the nominal resolvent, no LU per evaluation)
against the LU's inverse iteration and numpy's eigenvalues, on seeded designs with a
near-degenerate cluster, a follower near the critical hull edge, heavy-tailed weights and
near-identical cycles; and the whole worst case through both paths."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gtp.analysis.modes import mode_rates
from gtp.solvers import worst_case as wc_module
from gtp.solvers.worst_case import worst_case
from tests.corpus import CorpusDesign, corpus, hard_corpus

NAMES = ("near_degenerate-n31-d3-s27", "near_degenerate-n54-d2-s62",
         "follower_edge-n26-d2-s1800058", "follower_edge-n47-d3-s1800070",
         "lognormal-n38-d3-s1800068", "leader_cycles-n32-d2-s1800057")


def _designs() -> dict[str, CorpusDesign]:
    return {d.name: d for d in [*corpus(60), *hard_corpus(40)] if d.name in NAMES}


DESIGNS = _designs()


@pytest.fixture
def modal_everywhere(monkeypatch: pytest.MonkeyPatch) -> None:
    """The Davidson path at every size (it starts at MODAL_MIN_AGENTS agents), no cached
    problem from another test."""
    monkeypatch.setattr(wc_module, "MODAL_MIN_AGENTS", 0)
    monkeypatch.setattr(wc_module, "_LAST", [])


def _points(prob: wc_module._Problem, j: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [wc_module._vertex(prob, j, 1.0), wc_module._vertex(prob, j, -1.0),
            *rng.uniform(-prob.eps, prob.eps, (2, prob.n))]


@pytest.mark.usefixtures("modal_everywhere")
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("eps", [1e-3, 1e-2])
def test_davidson_eigentriple_is_the_lu_one(name: str, eps: float) -> None:
    """An eigenvalue of the block (numpy's) with small residuals on both sides, and the LU
    path's one, for the critical modes and the slowest others at their vertices and samples."""
    design = DESIGNS[name]
    prob = wc_module._problem(design.network, design.pair, np.full(design.network.n, eps))
    assert prob.resolvent is not None
    dense = dataclasses.replace(prob, resolvent=None)
    converged = 0
    for j in [*prob.critical, *wc_module._plane_others(prob, 3)]:
        for k, delta in enumerate(_points(prob, j, j)):
            args = (delta, prob.predicted(j, delta), prob.right(j), prob.left(j))
            found = wc_module._modal_triple(prob, prob.resolvent, *args)
            lu_lam, _, _ = wc_module._eigentriple(dense, *args)
            exact = np.linalg.eigvals(prob.block(delta))
            if found is None:  # the caller's LU decides: nothing to compare
                continue
            converged += 1
            lam, v, w = found
            m = prob.block(delta)
            scale = np.abs(m).sum(axis=0).max()
            assert np.linalg.norm(v) == pytest.approx(1.0)
            assert np.linalg.norm(w) == pytest.approx(1.0)
            assert np.linalg.norm(m @ v - lam * v) <= 1e-10 * scale, (j, k)
            assert np.linalg.norm(m.conj().T @ w - np.conj(lam) * w) <= 1e-10 * scale, (j, k)
            size = max(1.0, abs(lam))
            assert np.abs(exact - lam).min() <= 1e-9 * size, (j, k)
            # where the LU's 3 inverse iterations converged (in a cluster they can stop between
            # two eigenvalues), it is the same eigenvalue, or one farther from the guess
            if np.abs(exact - lu_lam).min() <= 1e-9 * size and abs(lam - lu_lam) > 1e-8 * size:
                assert abs(lam - args[1]) <= abs(lu_lam - args[1]), (j, k, lam, lu_lam)
    assert converged >= 0.8 * 4 * (2 + 3)  # the fallback is the exception


@pytest.mark.usefixtures("modal_everywhere")
@pytest.mark.parametrize("name", [pytest.param(NAMES[1], marks=pytest.mark.slow),  # 2.5 s
                                  *NAMES[2:4]])
def test_worst_case_is_the_same_through_both_paths(name: str,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    design = DESIGNS[name]
    eps = np.full(design.network.n, 3e-3)
    modal = worst_case(design.network, design.pair, eps)
    monkeypatch.setattr(wc_module, "MODAL_MIN_AGENTS", 10 ** 9)
    monkeypatch.setattr(wc_module, "_LAST", [])
    dense = worst_case(design.network, design.pair, eps)
    assert modal.alpha == pytest.approx(dense.alpha, abs=1e-8)
    assert modal.beta == pytest.approx(dense.beta, abs=1e-8)
    assert (modal.mode, modal.beta_mode) == (dense.mode, dense.beta_mode)
    assert modal.nominal == pytest.approx(dense.nominal, abs=1e-9)


@pytest.mark.slow  # 5 s CPU
@pytest.mark.usefixtures("modal_everywhere")
def test_cluster_worst_case_beats_vertices_and_samples() -> None:
    """In the n = 31 cluster (modes a and b 1.3e-3 apart) the LU's 3 inverse iterations stop
    between two eigenvalues, so the two paths' ascents end at different local maxima (measured:
    1.940e-4 here, 1.984e-4 through the LU): the answer is still exact at its witness and never
    below a sample or a slow mode's vertex of the box."""
    design = DESIGNS[NAMES[0]]
    n, eps = design.network.n, 3e-3
    wc = worst_case(design.network, design.pair, np.full(n, eps))
    prob = wc_module._problem(design.network, design.pair, np.full(n, eps))
    rng = np.random.default_rng(5)
    points = np.vstack([rng.uniform(-eps, eps, (300, n)),
                        *[wc_module._vertex(prob, j, s)[None, :]
                          for j in range(n) for s in (1.0, -1.0)]])
    rates = mode_rates(design.network, design.pair, points, refine=True)
    assert wc.alpha >= rates.abscissa.max() - 1e-12
    assert wc.beta >= rates.decay.max() - 1e-12
    again = mode_rates(design.network, design.pair, wc.delta_theta[None, :]).abscissa[0]
    assert again == pytest.approx(wc.alpha, abs=1e-10)


@pytest.mark.usefixtures("modal_everywhere")
def test_no_convergence_falls_back_to_the_lu(monkeypatch: pytest.MonkeyPatch) -> None:
    """One Rayleigh-Ritz step cannot reach the tolerance: None, and the eigentriple is the
    LU's."""
    design = DESIGNS[NAMES[0]]
    prob = wc_module._problem(design.network, design.pair, np.full(design.network.n, 1e-2))
    assert prob.resolvent is not None
    j = prob.critical[0]
    delta = wc_module._vertex(prob, j, 1.0)
    args = (delta, prob.predicted(j, delta), prob.right(j), prob.left(j))
    monkeypatch.setattr(wc_module, "MODAL_ITERATIONS", 1)
    assert wc_module._modal_triple(prob, prob.resolvent, *args) is None
    lam, _, _ = wc_module._eigentriple(prob, *args)
    assert lam == wc_module._eigentriple(dataclasses.replace(prob, resolvent=None), *args)[0]
