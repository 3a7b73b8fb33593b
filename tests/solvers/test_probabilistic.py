"""Seeded loss probability, degradation curve and eps_q (gtp.solvers.probabilistic)."""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import pytest

from gtp.analysis.modes import pattern_lost
from gtp.analysis.network import Network, gain_for_angle
from gtp.analysis.pattern import Pair
from gtp.analysis.probabilistic import clopper_pearson
from gtp.solvers.probabilistic import (
    CHUNK,
    Probabilistic,
    chunk_losses,
    chunk_units,
    total_losses,
)
from tests.corpus import corpus
from tests.helpers import (
    HORIZON,
    PAPER_JSON,
    PAPER_NETWORK,
    PAPER_PAIR,
    TOLERANCE,
    mission_loss_model,
    mission_margin,
    mission_probabilistic,
)

LIMIT = math.log1p(TOLERANCE) / HORIZON
PAPER_EPS_STAR = 7.36e-4  # the attained margin of design 0 (SPEC section 4: about 7.4e-4)


@pytest.fixture(scope="module")
def paper() -> tuple[Network, Pair]:
    return PAPER_NETWORK, PAPER_PAIR


def _full_rates(net: Network, pair: Pair, delta: np.ndarray) -> tuple[float, float]:
    """Independent: alpha = max Re over the 3n x 3n A; beta = decay of the A eigenvalues nearest
    to +-i omega_a, i omega_b."""
    th = pair.theta_f + delta
    eig = np.linalg.eigvals(net.system_matrix(th, gain_for_angle(pair.mu_a, th)))
    beta = max(-eig[np.argmin(np.abs(eig - 1j * w))].real for w in (pair.omega_a, pair.omega_b))
    return float(eig.real.max()), float(beta)


def test_loss_criterion_agrees_with_the_full_system_matrix(paper: tuple[Network, Pair]) -> None:
    net, pair = paper
    model = mission_loss_model(net, pair, 300)
    deltas = 3e-3 * chunk_units(model, 0)[:300]
    lost = model.lost(deltas)
    full = np.array([max(_full_rates(net, pair, d)) > LIMIT for d in deltas])
    assert 0 < lost.sum() < lost.size  # the check means something: both outcomes occur
    assert np.array_equal(lost, full)


@pytest.mark.parametrize("design", list(corpus(5, seed=9, high=20)), ids=lambda d: d.name)
def test_losses_are_the_all_mode_criterion_of_the_margins(design: Any) -> None:
    """The sampler's shortcut (no continuation where the Gershgorin discs prove it unneeded) gives
    exactly gtp.analysis.modes.pattern_lost, at spreads where both paths are taken."""
    net, pair = design.network, design.pair
    model = mission_loss_model(net, pair, 200)
    units = chunk_units(model, 0)
    for eps in (1e-3, 3e-2, 0.3):
        deltas = eps * units
        assert np.array_equal(model.lost(deltas),
                              pattern_lost(net, pair, deltas, HORIZON, TOLERANCE))


def test_chunk_streams_are_seed_sequence_spawn_children(paper: tuple[Network, Pair]) -> None:
    net, pair = paper
    model = mission_loss_model(net, pair, 3 * CHUNK + 5, seed=42)
    children = np.random.SeedSequence(42).spawn(model.chunks)
    for j in (0, 3):
        want = np.random.default_rng(children[j]).uniform(-1, 1, (model.chunk_size(j), net.n))
        assert np.array_equal(chunk_units(model, j), want)
    assert chunk_units(model, 3).shape == (5, net.n)


def _reversed_map(function: Any, items: Any) -> list[Any]:
    """Runs the chunks in the opposite order (results still in order)."""
    items = list(items)
    return [function(x) for x in reversed(items)][::-1]


def test_totals_do_not_depend_on_how_the_chunks_ran(paper: tuple[Network, Pair]) -> None:
    net, pair = paper
    model = mission_loss_model(net, pair, 3000, seed=7)
    points = np.array([[1e-3] * 5, [2e-3] * 5])
    serial = total_losses(model, points)
    with ProcessPoolExecutor(2) as pool:
        pooled = total_losses(model, points, pool.map)
    assert np.array_equal(serial, pooled)
    assert np.array_equal(serial, total_losses(model, points, _reversed_map))
    by_chunk = sum(chunk_losses(model, points, j) for j in range(model.chunks))
    assert np.array_equal(serial, by_chunk)


def _run(net: Network, pair: Pair, **kw: Any) -> Probabilistic:
    args: dict[str, Any] = {"samples": 2000, "seed": 1} | kw
    return mission_probabilistic(net, pair, args.pop("bound", 1e-3),
                                 args.pop("eps_star", PAPER_EPS_STAR), **args)


def test_paper_design_curve(paper: tuple[Network, Pair]) -> None:
    net, pair = paper
    result = _run(net, pair)
    eps = np.array([p.eps for p in result.curve])
    est = np.array([p.estimate for p in result.curve])
    assert np.all(np.diff(eps) > 0) and PAPER_EPS_STAR in eps
    assert np.all(est[eps <= PAPER_EPS_STAR] == 0.0)  # inside the worst case nothing is lost
    assert est[-1] > 0.9  # the curve reaches (nearly) certain loss
    assert result.eps_q is not None and result.eps_q >= PAPER_EPS_STAR
    at_q = next(p for p in result.curve if p.eps == result.eps_q)
    assert at_q.upper <= 0.01
    above = [p for p in result.curve if p.eps > result.eps_q]
    assert all(p.upper > 0.01 for p in above)
    assert result.eps_q / PAPER_EPS_STAR < 1.5  # the paper's corner is not conservative
    assert result.loss.lower <= result.loss.estimate <= result.loss.upper


def test_same_seed_same_answer_other_seed_other_samples(paper: tuple[Network, Pair]) -> None:
    net, pair = paper
    assert _run(net, pair, samples=600) == _run(net, pair, samples=600)
    point = np.full((1, net.n), 1.2e-3)
    assert total_losses(mission_loss_model(net, pair, 600, seed=1), point) != \
        total_losses(mission_loss_model(net, pair, 600, seed=2), point)


@pytest.mark.slow
def test_interval_contains_a_much_larger_independent_estimate(
        paper: tuple[Network, Pair]) -> None:
    """A real design: P at eps = 1.2e-3 from 60 000 samples of an independent stream; the 0.99
    interval of 1000 samples contains it for (at least) 9 of 10 seeds."""
    net, pair = paper
    eps = np.full((1, net.n), 1.2e-3)
    big = mission_loss_model(net, pair, 60_000, seed=10**6)
    reference = float(total_losses(big, eps)[0]) / big.samples
    assert 0.05 < reference < 0.5
    covered = 0
    for seed in range(10):
        k = int(total_losses(mission_loss_model(net, pair, 1000, seed=seed), eps)[0])
        band = clopper_pearson(k, 1000, 0.99)
        covered += bool(band.lower <= reference <= band.upper)
    assert covered >= 9


def test_too_few_samples_give_no_margin_with_the_reason(paper: tuple[Network, Pair]) -> None:
    net, pair = paper
    result = _run(net, pair, samples=100)
    assert result.eps_q is None
    assert result.eps_q_reason is not None and "samples" in result.eps_q_reason


def test_normal_errors_lose_more_than_uniform_at_the_same_spread(
        paper: tuple[Network, Pair]) -> None:
    """std eps > eps / sqrt(3), and unbounded: losses already below eps*."""
    net, pair = paper
    points = np.array([[1.2e-3] * 5, [0.5 * PAPER_EPS_STAR] * 5])
    uniform = total_losses(mission_loss_model(net, pair, 1000), points)
    normal = total_losses(mission_loss_model(net, pair, 1000, distribution="normal"), points)
    assert normal[0] > uniform[0] and normal[1] > 0 == uniform[1]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_eps_q_is_at_least_eps_star_on_corpus_designs() -> None:
    """Inside the attained worst-case box nothing is lost, so with enough samples for the risk
    eps_q >= eps* (uniform errors); no sample at eps* may be lost."""
    for design in corpus(8, seed=5, high=16):
        net, pair = design.network, design.pair
        eps_star = mission_margin(net, pair)
        result = mission_probabilistic(net, pair, eps_star, eps_star, samples=1500, seed=3)
        assert result.loss.losses == 0, design.name
        assert result.eps_q is not None and result.eps_q >= eps_star, design.name



@pytest.mark.slow  # 2 s CPU
def test_a_risk_below_any_sample_count_is_an_answer_not_a_crash() -> None:
    """Found by the schema fuzzer: risk = 5e-324 made the sample-count advice overflow (HTTP 500);
    no run can show so small a loss probability, so there is no eps_q."""
    import gtp

    result = gtp.probabilistic(gtp.load_design(PAPER_JSON), samples=2000, risk=5e-324)
    assert result.eps_q is None
