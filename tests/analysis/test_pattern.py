from __future__ import annotations

import cmath
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from gtp.analysis.network import system_matrix
from gtp.analysis.pattern import (
    Pair,
    annulus_radii,
    critical_gains,
    critical_modes,
    describe_pattern,
    feasible_pairs,
    wrap_angle,
)
from gtp.analysis.spectrum import spectrum
from gtp.errors import InfeasibleRequest
from tests.helpers import PAPER_AXIS, PAPER_X0, cycle_laplacian

AXIS = PAPER_AXIS


def test_paper_designs(paper_laplacian: np.ndarray) -> None:
    result = feasible_pairs(spectrum(paper_laplacian))
    assert len(result.pairs) == 2
    d0, d1 = result.pairs
    assert d0.mu_a == pytest.approx(-2.138940 - 1.291887j, abs=1e-6)
    assert d0.mu_b == pytest.approx(-2.222120, abs=1e-6)
    assert d0.theta_f == pytest.approx(3.0772951, abs=1e-7)
    assert d0.g_f == pytest.approx(2.2175282, abs=1e-7)
    assert sorted(abs(w) for w in (d0.omega_a, d0.omega_b)) == pytest.approx(
        [0.1427785, 1.1517840], abs=1e-7
    )
    assert d1.mu_a == pytest.approx(-2.222120, abs=1e-6)
    assert d1.mu_b == pytest.approx(-2.138940 + 1.291887j, abs=1e-6)
    assert d1.theta_f == pytest.approx(-3.0772951, abs=1e-7)
    assert d1.g_f == pytest.approx(d0.g_f, abs=1e-12)
    assert (d0.mirror_of, d1.mirror_of) == (1, 0)
    assert [r.reason.split(":")[0] for r in result.rejected] == ["touches the origin"] * 2


def test_paper_design_puts_exactly_four_eigenvalues_on_axis(paper_laplacian: np.ndarray) -> None:
    for p in feasible_pairs(spectrum(paper_laplacian)).pairs:
        a = system_matrix(paper_laplacian, np.full(5, p.theta_f), np.full(5, p.g_f), AXIS, 3)
        re = np.sort(np.linalg.eigvals(a).real)[::-1]
        assert np.all(np.abs(re[:4]) < 1e-9) and re[4] < -0.1


@pytest.mark.parametrize("n", [5, 6, 7, 9, 12])
def test_cycle_pairs_closed_form(n: int) -> None:
    """On the circle mu_k = e^{i phi_k} - 1 the chord (phi1, phi2) gives theta_f =
    -(phi1 + phi2)/2, g_f = cos(h) - cos(s), omega_a = sin(h) + sin(s), omega_b = -sin(h) + sin(s)
    with h = (phi1 - phi2)/2, s = (phi1 + phi2)/2."""
    result = feasible_pairs(spectrum(cycle_laplacian(n)))
    phis = [2 * math.pi * k / n for k in range(n - 1, 0, -1)]  # clockwise from the origin
    expected, zero, equal = [], 0, 0
    for p1, p2 in itertools.pairwise(phis):
        h, s = (p1 - p2) / 2, (p1 + p2) / 2
        w_a, w_b = math.sin(h) + math.sin(s), -math.sin(h) + math.sin(s)
        if min(abs(w_a), abs(w_b)) < 1e-9:
            zero += 1
        elif abs(abs(w_a) - abs(w_b)) < 1e-9:
            equal += 1
        else:
            expected.append((p1, p2, math.cos(h) - math.cos(s), w_a, w_b))
    assert len(result.pairs) == len(expected)
    for pair, (p1, p2, g, w_a, w_b) in zip(result.pairs, expected, strict=True):
        assert pair.mu_a == pytest.approx(cmath.exp(1j * p1) - 1, abs=1e-12)
        assert pair.theta_f == pytest.approx(wrap_angle(-(p1 + p2) / 2), abs=1e-12)
        assert pair.g_f == pytest.approx(g, abs=1e-12)
        assert (pair.omega_a, pair.omega_b) == pytest.approx((w_a, w_b), abs=1e-12)
    reasons = [r.reason.split(":")[0] for r in result.rejected]
    assert reasons.count("touches the origin") == 2
    assert reasons.count("equal frequencies") == equal
    assert reasons.count("zero-frequency mode") == zero


def test_undirected_graph_has_no_pair_and_says_why() -> None:
    a = np.array([[0, 1, 0, 1], [1, 0, 1, 0], [0, 1, 0, 1], [1, 0, 1, 0.0]])
    lap = np.diag(a.sum(1)) - a
    result = feasible_pairs(spectrum(lap))
    assert result.pairs == ()
    assert result.rejected and all("origin" in r.reason for r in result.rejected)
    with pytest.raises(InfeasibleRequest, match="no feasible"):
        result.pair(0)


def _rooted_cycles(root_weights: list[float]) -> np.ndarray:
    """Agent 0 is a root; each further block is a directed 3-cycle whose agents also listen to
    agent 0 with weight r. Block spectrum of -L: -(r + 1.5) +- i sqrt(3)/2 and -r."""
    blocks = [np.eye(3) - np.roll(np.eye(3), 1, axis=1) + r * np.eye(3) for r in root_weights]
    n = 1 + 3 * len(blocks)
    lap = np.zeros((n, n))
    for k, (block, r) in enumerate(zip(blocks, root_weights, strict=True)):
        rows = slice(1 + 3 * k, 4 + 3 * k)
        lap[rows, rows] = block
        lap[rows, 0] = -r
    return lap


def test_repeated_endpoint_is_rejected() -> None:
    result = feasible_pairs(spectrum(_rooted_cycles([1.0, 1.0])))
    assert result.pairs == ()
    assert [r.reason.split(":")[0] for r in result.rejected].count("repeated eigenvalue") == 1


def test_collinear_third_eigenvalue_is_rejected() -> None:
    # Tops of the three blocks' spectra share Im = sqrt(3)/2: -2.5, -3.5, -4.5 on one hull edge.
    result = feasible_pairs(spectrum(_rooted_cycles([1.0, 2.0, 3.0])))
    reasons = [r.reason.split(":")[0] for r in result.rejected]
    assert result.pairs == ()
    assert reasons.count("collinear third eigenvalue") == 2
    assert reasons.count("equal frequencies") == 1


def test_pair_index_out_of_range(paper_laplacian: np.ndarray) -> None:
    with pytest.raises(InfeasibleRequest, match=r"0\.\.1"):
        feasible_pairs(spectrum(paper_laplacian)).pair(2)


def test_critical_gains_put_both_on_the_axis() -> None:
    g = critical_gains(-1 - 2j, -3 + 0.5j)
    rot = cmath.exp(1j * g.theta_f)
    assert ((-1 - 2j) * rot).real == pytest.approx(g.g_f)
    assert ((-3 + 0.5j) * rot).real == pytest.approx(g.g_f)


def test_closed_pattern_period() -> None:
    pair = Pair(0, -1 + 0j, -2 + 0j, 0.0, 1.0, omega_a=1.0, omega_b=3.0, mirror_of=None)
    pattern = describe_pattern(pair)
    assert pattern.closed and pattern.ratio_fraction == (1, 3)
    assert pattern.period == pytest.approx(2 * math.pi)


def test_paper_pattern_covers_an_annulus(paper_laplacian: np.ndarray) -> None:
    pair = feasible_pairs(spectrum(paper_laplacian)).pairs[0]
    pattern = describe_pattern(pair)
    assert not pattern.closed and pattern.period is None
    assert pattern.ratio == pytest.approx(pair.omega_a / pair.omega_b)


@pytest.mark.parametrize("dimension", [2, 3])
def test_modal_decomposition_matches_expm(paper_laplacian: np.ndarray, dimension: int) -> None:
    pair = feasible_pairs(spectrum(paper_laplacian)).pairs[0]
    modes = critical_modes(paper_laplacian, pair, AXIS, dimension)
    a = system_matrix(paper_laplacian, np.full(5, pair.theta_f), np.full(5, pair.g_f), AXIS,
                      dimension)
    x0 = PAPER_X0[:, :dimension].reshape(-1)
    for k in range(2):
        np.testing.assert_allclose(a @ modes.right[k], modes.eigenvalues[k] * modes.right[k],
                                   atol=1e-10)
    coeff = modes.left.conj() @ x0
    for t in (250.0, 333.3):
        steady = 2 * np.real((coeff * np.exp(modes.eigenvalues * t)) @ modes.right)
        np.testing.assert_allclose(expm(a * t) @ x0, steady, atol=1e-9)
    radii = annulus_radii(modes, PAPER_X0[:, :dimension])
    ts = np.linspace(250.0, 650.0, 4001)
    traj = 2 * np.real((coeff[None, :] * np.exp(np.outer(ts, modes.eigenvalues))) @ modes.right)
    dist = np.linalg.norm(traj.reshape(ts.size, 5, dimension), axis=2)
    assert np.all(dist <= radii.outer + 1e-9) and np.all(dist >= radii.inner - 1e-9)
    assert np.all(dist.max(axis=0) >= 0.98 * radii.outer)


# --- property test: hull pairs equal a brute-force check on the full dn x dn spectrum ---

AXIS_TOL = 1e-8


def _brute_force(lap: np.ndarray, dimension: int) -> set[tuple[complex, complex]] | None:
    """Every ordered pair of distinct nonzero eigenvalues whose gains give exactly four simple
    imaginary-axis eigenvalues with distinct nonzero frequencies; None when any candidate is too
    close to the feasibility boundary to call numerically."""
    mu = np.linalg.eigvals(-lap)
    nonzero = [m for m in mu if abs(m) > 1e-9]
    found = set()
    n = lap.shape[0]
    for i, ma in enumerate(nonzero):
        for j, mb in enumerate(nonzero):
            if i == j or abs(ma - mb) < 1e-9:
                continue
            g = critical_gains(ma, mb)
            a = system_matrix(lap, np.full(n, g.theta_f), np.full(n, g.g_f), AXIS, dimension)
            re = np.linalg.eigvals(a).real
            on_axis = np.abs(re) < AXIS_TOL
            if np.any((np.abs(re) >= AXIS_TOL) & (np.abs(re) < 1e-4)):
                return None
            if np.count_nonzero(on_axis) != 4 or np.any(re[~on_axis] > 0):
                continue
            w = sorted(abs(x) for x in (g.omega_a, g.omega_b))
            if w[0] < 1e-4 or w[1] - w[0] < 1e-4:
                if w[0] < 1e-7 or w[1] - w[0] < 1e-7:
                    continue
                return None
            found.add((complex(ma), complex(mb)))
    return found


@st.composite
def digraphs(draw: st.DrawFn) -> np.ndarray:
    n = draw(st.integers(3, 7))
    weight = st.floats(0.2, 3.0, allow_nan=False)
    order = draw(st.permutations(range(n)))
    a = np.zeros((n, n))
    for k in range(1, n):  # a random spanning tree rooted at order[0]
        parent = order[draw(st.integers(0, k - 1))]
        a[order[k], parent] = draw(weight)
    for i, j in draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)),
                              max_size=2 * n)):
        if i != j:
            a[i, j] = draw(weight)
    return np.diag(a.sum(1)) - a


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lap=digraphs(), dimension=st.sampled_from([2, 3]))
def test_hull_pairs_equal_brute_force(lap: np.ndarray, dimension: int) -> None:
    brute = _brute_force(lap, dimension)
    assume(brute is not None)
    assert brute is not None
    pairs = feasible_pairs(spectrum(lap)).pairs
    ours = {(p.mu_a, p.mu_b) for p in pairs}
    assert len(ours) == len(brute)
    for ma, mb in ours:
        assert any(abs(ma - x) + abs(mb - y) < 1e-7 for x, y in brute)
    n = lap.shape[0]
    for p in pairs:
        a = system_matrix(lap, np.full(n, p.theta_f), np.full(n, p.g_f), AXIS, dimension)
        ev = np.linalg.eigvals(a)
        on_axis = ev[np.abs(ev.real) < AXIS_TOL]
        assert on_axis.size == 4 and np.all(ev.real[np.abs(ev.real) >= AXIS_TOL] < 0)
        expected = sorted([p.omega_a, -p.omega_a, p.omega_b, -p.omega_b])
        np.testing.assert_allclose(np.sort(on_axis.imag), expected, atol=1e-7)
