"""Every mode from the two n x n blocks: the same spectrum as the full dn x dn A, the critical
modes followed like a continuation on the full A, and the loss criterion at the rate limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gtp.analysis.modes import (
    axis_blocks,
    lost_rows,
    mode_rates,
    nominal_modes,
    pattern_lost,
    rate_limit,
    separation,
)
from gtp.analysis.network import Network, gain_for_angle
from gtp.analysis.pattern import feasible_pairs
from gtp.analysis.sensitivity import sensitivities
from gtp.analysis.spectrum import spectrum
from tests.corpus import CorpusDesign, corpus
from tests.helpers import PAPER_AXIS as AXIS
from tests.helpers import PAPER_L

PAPER_PAIR = feasible_pairs(spectrum(PAPER_L)).pair(0)


def _full_eigenvalues(net: Network, pair: object, delta: np.ndarray) -> np.ndarray:
    th = pair.theta_f + delta  # type: ignore[attr-defined]
    a = net.system_matrix(th, gain_for_angle(pair.mu_a, th))  # type: ignore[attr-defined]
    return np.linalg.eigvals(a)


@pytest.mark.parametrize("design", list(corpus(7)), ids=lambda d: d.name)
def test_blocks_give_the_full_spectrum(design: object) -> None:
    net, pair = design.network, design.pair  # type: ignore[attr-defined]
    rng = np.random.default_rng(1)
    deltas = rng.uniform(-0.05, 0.05, (4, net.n))
    rates = mode_rates(net, pair, deltas)
    for row, delta in enumerate(deltas):
        full = _full_eigenvalues(net, pair, delta)
        assert rates.abscissa[row] == pytest.approx(full.real.max(), abs=1e-11)
        for value in rates.critical[row]:  # each followed critical mode is an eigenvalue of A
            assert np.abs(full - value).min() <= 1e-9 * max(1.0, abs(value))
    nominal = nominal_modes(net, pair)
    sens = sensitivities(net.laplacian, pair, net.axis, net.dimension)
    np.testing.assert_allclose(nominal.sensitivity[:, list(nominal.critical)], sens.eigenvalue,
                               atol=1e-9 * max(1.0, float(np.abs(sens.eigenvalue).max())))


def test_sensitivities_of_every_mode_by_finite_differences() -> None:
    net = Network(PAPER_L, AXIS, 3)
    nominal = nominal_modes(net, PAPER_PAIR)
    h = 1e-7
    for i in range(net.n):
        step = np.zeros(net.n)
        step[i] = h
        ev = _full_eigenvalues(net, PAPER_PAIR, step)
        for j, lam in enumerate(nominal.eigenvalues):
            moved = ev[np.argmin(np.abs(ev - (lam + h * nominal.sensitivity[i, j])))]
            assert (moved - lam) / h == pytest.approx(nominal.sensitivity[i, j], abs=1e-5)


def test_paper_design_alpha_and_criterion() -> None:
    """SPEC worked example: at the witness [eps]*4 + free, alpha = 0.0129454 (mode b); the
    pattern is kept at d = 0 and lost at the witness for T = 100 s, tau = 0.1."""
    net = Network(PAPER_L, AXIS, 3)
    witness = np.array([[0.01, 0.01, 0.01, 0.01, 0.0], [0.0] * 5])
    rates = mode_rates(net, PAPER_PAIR, witness)
    assert rates.abscissa[0] == pytest.approx(0.0129454, abs=1e-6)
    assert rates.critical[0, 1].real == pytest.approx(rates.abscissa[0], abs=1e-12)
    assert rates.abscissa[1] == pytest.approx(0.0, abs=1e-12)
    assert rate_limit(100.0, 0.1) == pytest.approx(math.log(1.1) / 100.0)
    lost = pattern_lost(net, PAPER_PAIR, witness, 100.0, 0.1)
    assert lost.tolist() == [True, False]


def test_a_third_mode_counts() -> None:
    """A mode that is not critical but grows fastest is the abscissa, not the pair's rate."""
    net = Network(PAPER_L, AXIS, 2)
    rng = np.random.default_rng(5)
    deltas = rng.uniform(-1.0, 1.0, (200, net.n))
    rates = mode_rates(net, PAPER_PAIR, deltas)
    assert np.all(rates.abscissa >= rates.critical.real.max(axis=1) - 1e-12)
    assert np.any(rates.abscissa > rates.critical.real.max(axis=1) + 1e-6)


@pytest.mark.parametrize("design", list(corpus(7, seed=3)), ids=lambda d: d.name)
def test_continuation_free_rows_give_the_continued_critical_modes(design: object) -> None:
    """Where the Gershgorin discs certify it, the nearest eigenvalue at d (no continuation)
    is exactly what continuation follows; bigger errors are not certified."""
    net, pair = design.network, design.pair  # type: ignore[attr-defined]
    sep = separation(net, pair)
    rng = np.random.default_rng(2)
    for scale in (1e-4, 1e-3, 1e-2, 1e-1):
        deltas = scale * rng.uniform(-1.0, 1.0, (50, net.n))
        free = sep.continuation_free(deltas)
        if not free.any():
            continue
        fast = mode_rates(net, pair, deltas[free], steps=(1.0,))
        slow = mode_rates(net, pair, deltas[free])
        np.testing.assert_array_equal(fast.critical, slow.critical)
    assert not sep.continuation_free(np.full((1, net.n), 2.0)).any()


def test_paper_design_needs_no_continuation_at_its_margin() -> None:
    net = Network(PAPER_L, AXIS, 3)
    sep = separation(net, PAPER_PAIR)
    assert sep.continuation_free(np.full((1, net.n), 1e-3)).all()
    assert not sep.continuation_free(np.full((1, net.n), 0.5)).any()


@pytest.mark.parametrize("design", [d for d in corpus(9, seed=4) if d.network.dimension == 3],
                         ids=lambda d: d.name)
def test_axis_bound_is_above_the_axis_block_abscissa(design: object) -> None:
    net, pair = design.network, design.pair  # type: ignore[attr-defined]
    sep = separation(net, pair)
    rng = np.random.default_rng(6)
    for scale in (1e-4, 1e-2, 0.3):
        deltas = scale * rng.uniform(-1.0, 1.0, (40, net.n))
        actual = np.linalg.eigvals(axis_blocks(net, pair, deltas)).real.max(axis=1)
        bound = sep.axis_bound(deltas)
        assert np.all(bound >= actual - 1e-12)
    nominal = np.linalg.eigvals(axis_blocks(net, pair, np.zeros((1, net.n)))).real.max()
    assert sep.axis_bound(np.zeros((1, net.n)))[0] == pytest.approx(nominal, abs=1e-9)


def test_exact_discs_certify_what_the_cheap_bound_cannot() -> None:
    """A 40-agent digraph at 1e-3 rad: the O(n^2) bound certifies no row, the per-step exact
    discs certify them, and those rows give exactly the continued critical modes."""
    design = next(d for d in corpus(30, seed=8, low=40, high=40)
                  if d.family == "medium" and d.network.dimension == 2)
    net, pair = design.network, design.pair
    sep = separation(net, pair)
    deltas = 1e-3 * np.random.default_rng(1).uniform(-1.0, 1.0, (30, net.n))
    rows, columns = sep.radii(deltas)
    assert not (sep._isolated(rows) | sep._isolated(columns)).any()
    free = sep.continuation_free(deltas)
    assert free.mean() > 0.5
    np.testing.assert_array_equal(mode_rates(net, pair, deltas[free], steps=(1.0,)).critical,
                                  mode_rates(net, pair, deltas[free]).critical)


@pytest.mark.parametrize("design", [d for d in corpus(40) if 8 <= d.network.n <= 25][:4],
                         ids=lambda d: d.name)
def test_lost_rows_is_mode_rates_on_one_agent_errors(design: CorpusDesign) -> None:
    """The per-agent tolerances' test (one agent perturbed, two continuation steps) with the
    axis block and the continuation left out where they cannot decide: exactly mode_rates'
    answer, at sizes where lost and kept rows both occur."""
    net, pair = design.network, design.pair
    n, limit, steps = net.n, math.log1p(0.1) / 100.0, (0.5, 1.0)
    sep = separation(net, pair)
    both = 0
    for size in np.geomspace(1e-5, 1.0, 11):
        deltas = np.vstack([size * np.eye(n), -size * np.eye(n)])
        lost = lost_rows(net, pair, sep, deltas, limit, steps)
        assert np.array_equal(lost, mode_rates(net, pair, deltas, steps=steps).lost(limit))
        both += bool(0 < lost.sum() < lost.size)
    assert both >= 1
