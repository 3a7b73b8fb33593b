"""CasADi/IPOPT worst case: the paper's alpha, witnesses reproduced by numpy, never beaten by a
vertex or a sample of the box."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gtp.analysis.network import Network, gain_for_angle
from gtp.analysis.pattern import Pair
from gtp.errors import InvalidDesign
from gtp.solvers.margin import _Warm
from gtp.solvers.status import SolverStatus
from gtp.solvers.worst_case import _eigenpair_nlp, per_agent, worst_case
from tests.corpus import _hard_design
from tests.helpers import PAPER_AXIS as AXIS
from tests.helpers import PAPER_L, PAPER_PAIR, all_mode_rates_on, mode_rates_on, random_design
from tests.helpers import PAPER_NETWORK as PAPER


def mode_rates(lap: np.ndarray, pair: Pair, deltas: np.ndarray, dim: int) -> np.ndarray:
    return mode_rates_on(Network(lap, AXIS, dim), pair, deltas)


def test_paper_design_known_answer() -> None:
    wc = worst_case(PAPER, PAPER_PAIR, per_agent(0.01, 5))
    assert wc.alpha == pytest.approx(0.0129454, abs=1e-6)
    assert wc.mode == "b"
    assert wc.status is SolverStatus.OPTIMAL
    np.testing.assert_allclose(wc.delta_theta[:4], 0.01, atol=1e-9)
    assert np.all(np.abs(wc.delta_theta) <= 0.01)
    assert wc.beta == pytest.approx(0.0129454, abs=1e-6)
    np.testing.assert_allclose(wc.beta_delta_theta[:4], -0.01, atol=1e-9)
    # The reported number is numpy's eigenvalue of A at the witness.
    assert mode_rates(PAPER_L, PAPER_PAIR, wc.delta_theta[None, :], 3)[0, 1] == pytest.approx(
        wc.alpha, abs=1e-10)


def test_per_agent_bounds_and_witness_inside() -> None:
    eps = np.array([0.02, 0.001, 0.01, 0.005, 0.03])
    wc = worst_case(PAPER, PAPER_PAIR, per_agent(eps.tolist(), 5))
    assert np.all(np.abs(wc.delta_theta) <= eps)
    vertices = np.array(list(itertools.product([-1.0, 1.0], repeat=5))) * eps
    assert wc.alpha >= mode_rates(PAPER_L, PAPER_PAIR, vertices, 3).max() - 1e-12


@pytest.mark.parametrize(("seed", "n", "dim", "eps"),
                         [(11, 4, 3, 0.02), (12, 5, 2, 0.05),
                          pytest.param(13, 6, 3, 0.01, marks=pytest.mark.slow),  # 1.3 s CPU
                          pytest.param(14, 7, 2, 0.03, marks=pytest.mark.slow),  # 1.3 s CPU
                          pytest.param(15, 8, 3, 0.02, marks=pytest.mark.slow)])  # 2 s CPU
def test_random_digraphs_beat_vertices_and_samples(seed: int, n: int, dim: int, eps: float
                                                   ) -> None:
    lap, pair = random_design(seed, n)
    wc = worst_case(Network(lap, AXIS, dim), pair, per_agent(eps, n))
    rng = np.random.default_rng(seed)
    points = np.vstack([np.array(list(itertools.product([-eps, eps], repeat=n))),
                        rng.uniform(-eps, eps, (500, n))])
    sampled = mode_rates(lap, pair, points, dim)
    net = Network(lap, AXIS, dim)
    assert wc.alpha >= all_mode_rates_on(net, pair, points).max() - 1e-12
    assert wc.beta >= -sampled.min() - 1e-12
    assert np.all(np.abs(wc.delta_theta) <= eps)
    assert np.all(np.abs(wc.beta_delta_theta) <= eps)
    again = all_mode_rates_on(net, pair, wc.delta_theta[None, :])[0]
    assert again == pytest.approx(wc.alpha, abs=1e-8)


@pytest.mark.parametrize("bound", [-0.01, [0.01, 0.01, -0.1, 0.01, 0.01], float("nan"), 4.0])
def test_invalid_bound_names_the_parameter(bound: float | list[float]) -> None:
    """Checked once, at the edge (the solvers trust the array it gives)."""
    with pytest.raises(InvalidDesign, match=r"^bound: "):
        per_agent(bound, 5)


def test_zero_bound_is_the_nominal_design() -> None:
    """An exactly known gain is a valid box (internal callers reach it): the modes stay put."""
    wc = worst_case(PAPER, PAPER_PAIR, per_agent(0.0, 5))
    assert abs(wc.alpha) <= 1e-9 and abs(wc.beta) <= 1e-9
    np.testing.assert_array_equal(wc.delta_theta, 0.0)


def test_wrong_number_of_bounds_is_rejected() -> None:
    with pytest.raises(InvalidDesign, match="one value per agent"):
        per_agent([0.01, 0.02], 5)


def test_nlp_is_built_once_per_size() -> None:
    worst_case(PAPER, PAPER_PAIR, per_agent(0.01, 5))
    before = _eigenpair_nlp.cache_info()
    worst_case(Network(PAPER_L, AXIS, 2), PAPER_PAIR, per_agent(0.02, 5))
    after = _eigenpair_nlp.cache_info()
    assert after.misses == before.misses
    assert after.hits > before.hits


def test_warm_witnesses_make_a_larger_box_at_least_as_bad() -> None:
    """A smaller box's witnesses are candidates in the larger box: alpha and beta cannot fall."""
    lap, pair = random_design(13, 6)
    net = Network(lap, AXIS, 3)
    small = worst_case(net, pair, per_agent(0.01, 6))
    large = worst_case(net, pair, per_agent(0.0101, 6), starts=0, warm=small.witnesses)
    assert large.alpha >= small.alpha - 1e-12
    assert large.beta >= small.beta - 1e-12


def test_mode_names_and_nominal_eigenvalue() -> None:
    wc = worst_case(PAPER, PAPER_PAIR, per_agent(0.01, 5))
    assert wc.nominal == pytest.approx(1j * PAPER_PAIR.omega_b, abs=1e-9)
    assert wc.eigenvalue.real == pytest.approx(wc.alpha, abs=1e-15)
    assert {e.mode for e in wc.extremes} >= {"a", "b"}
    assert wc.reason is None


@pytest.mark.slow  # the sweep's 5 worst cases, 1 s CPU (with its certificates 86 s)
def test_a_2d_follower_design_labels_its_top_mode_without_an_axis_block() -> None:
    """A 2-D follower design of the hard corpus whose top eigenvalue in its sweep (numpy on the
    full 2n x 2n A) differs from the plane block's by more than 1e-9: it was taken for an
    axis-block mode, and 2-D has none (an argmin of an empty array ended the sweep). Every point
    now answers with a label, alpha never falls, and each reported alpha is the full A's.

    The sweep's worst cases are its search's (margin._Warm at its log-spaced bounds: the points'
    alpha and mode are these); its certificates, four SCS solves here (80 s CPU), play no part
    in the labels and are tested in 2-D in tests/solvers/test_certificate.py."""
    design = _hard_design("follower_edge", 26, 2, 1800058)
    assert design is not None and design.network.dimension == 2
    net, pair = design.network, design.pair
    search = _Warm(net, pair)
    points = [search(float(eps)) for eps in np.geomspace(1e-4, 3e-2, 5)]
    assert all(p.mode in ("a", "b", "other") for p in points)
    assert all(later.alpha >= earlier.alpha for earlier, later in itertools.pairwise(points))
    wc = worst_case(net, pair, points[2].bound)
    theta = pair.theta_f + wc.delta_theta
    full = np.linalg.eigvals(net.system_matrix(theta, gain_for_angle(pair.mu_a, theta)))
    assert wc.alpha == pytest.approx(full.real.max(), rel=1e-9)
