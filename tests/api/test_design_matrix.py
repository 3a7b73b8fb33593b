"""Design.from_laplacian, Design.system_matrix and Design.state_space (issue 21): A(theta_f +
dtheta) against a block-by-block assembly from Rodrigues' formula, its spectrum against the pair's
frequencies and the worst case's rate, and python-control's view of it; margins' horizon and
tolerance keywords against the document's own."""

from __future__ import annotations

import numpy as np
import pytest

import gtp
from tests.helpers import PAPER_AXIS, PAPER_JSON, PAPER_L, random_design


def rodrigues(theta: float, axis: np.ndarray) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    r: np.ndarray = np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * k @ k
    return r


def by_blocks(lap: np.ndarray, axis: np.ndarray, mu_a: complex, thetas: np.ndarray
              ) -> np.ndarray:
    """Paper eq. 16 written out: p_i' = -g_i p_i - R(theta_i) sum_j L_ij p_j."""
    n = lap.shape[0]
    a = np.zeros((3 * n, 3 * n))
    for i in range(n):
        g_i = (mu_a * np.exp(1j * thetas[i])).real
        for j in range(n):
            block = -lap[i, j] * rodrigues(thetas[i], axis)
            if i == j:
                block -= g_i * np.eye(3)
            a[3 * i:3 * i + 3, 3 * j:3 * j + 3] = block
    return a


def test_from_laplacian_is_the_document_of_that_laplacian() -> None:
    d = gtp.Design.from_laplacian(PAPER_L, axis=PAPER_AXIS)
    same = gtp.load_design({"graph": {"laplacian": PAPER_L.tolist()},
                            "axis": PAPER_AXIS.tolist()})
    assert d.to_dict() == same.to_dict() and d.n == 5
    assert gtp.Design.from_laplacian(PAPER_L.tolist(), dimension=2).dimension == 2
    with pytest.raises(gtp.InvalidDesign, match=r"^laplacian: must be a square matrix"):
        gtp.Design.from_laplacian([1.0, 2.0])  # type: ignore[list-item]  # a wrong input
    with pytest.raises(gtp.InvalidDesign, match=r"^graph\.laplacian: row 0 sums to 1"):
        gtp.Design.from_laplacian(np.eye(3))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_system_matrix_is_paper_eq_16(seed: int) -> None:
    lap, _ = random_design(seed, 6)
    axis = np.random.default_rng(seed).normal(size=3)
    d = gtp.Design.from_laplacian(lap, axis=axis)
    pair = gtp.spectrum(d).pairs[0]  # random_design has one
    dtheta = np.random.default_rng(seed).uniform(-0.05, 0.05, size=6)
    expected = by_blocks(lap, axis / np.linalg.norm(axis), pair.mu_a, pair.theta_f + dtheta)
    np.testing.assert_allclose(d.system_matrix(dtheta), expected, atol=1e-12)
    # At dtheta = 0, the pattern: +-i omega_a and +-i omega_b, everything else to the left.
    lam = np.linalg.eigvals(d.system_matrix())
    on_axis = np.sort(np.abs(lam.imag[np.abs(lam.real) < 1e-8]))
    np.testing.assert_allclose(on_axis, np.sort(np.repeat(np.abs(pair.omega), 2)), rtol=1e-8)
    assert np.sum(lam.real < -1e-8) == lam.size - 4


@pytest.mark.slow  # 3 s CPU
def test_system_matrix_reproduces_the_worst_case() -> None:
    d = gtp.load_design(PAPER_JSON)
    m = gtp.margins(d, bound=0.01)
    rate = np.linalg.eigvals(d.system_matrix(m.worst_case.delta_theta)).real.max()
    assert rate == pytest.approx(m.worst_case.alpha, abs=1e-8)
    mirror = np.linalg.eigvals(d.system_matrix(pair=1)).real.max()
    assert abs(mirror) < 1e-9


def test_system_matrix_refuses_a_wrong_delta_theta() -> None:
    d = gtp.load_design(PAPER_JSON)
    with pytest.raises(gtp.InvalidDesign, match=r"^delta_theta: must be one finite number or 5"):
        d.system_matrix([0.1, 0.2])
    with pytest.raises(gtp.InvalidDesign, match=r"^delta_theta"):
        d.system_matrix(np.nan)
    with pytest.raises(gtp.InfeasibleRequest, match=r"^pair: index 2 is out of range"):
        d.system_matrix(pair=2)


def test_state_space_for_python_control() -> None:
    control = pytest.importorskip("control")
    d = gtp.load_design(PAPER_JSON)
    sys = d.state_space(0.01)
    assert isinstance(sys, control.StateSpace)
    np.testing.assert_array_equal(sys.A, d.system_matrix(0.01))
    np.testing.assert_array_equal(sys.B, np.eye(15))
    np.testing.assert_array_equal(sys.C, np.eye(15))
    np.testing.assert_allclose(np.sort_complex(control.poles(sys)),
                               np.sort_complex(np.linalg.eigvals(sys.A)), atol=1e-10)
    # The nominal pattern is marginally stable; 0.01 rad on every gain makes it grow.
    assert not control.poles(d.state_space()).real.max() > 1e-9
    assert control.poles(sys).real.max() > 0.01


@pytest.mark.slow  # 6 s CPU
def test_margins_horizon_and_tolerance_keywords() -> None:
    doc = {"graph": {"laplacian": PAPER_L.tolist()}, "axis": PAPER_AXIS.tolist(),
           "uncertainty": {"bound": 0.01, "horizon": 50.0, "tolerance": 0.2}}
    by_keywords = gtp.margins(PAPER_L, axis=PAPER_AXIS, horizon=50.0, tolerance=0.2)
    assert by_keywords.to_dict() == gtp.margins(doc).to_dict()
    assert by_keywords.margin.horizon == 50.0 and by_keywords.margin.tolerance == 0.2
    with pytest.raises(gtp.InvalidDesign, match=r"^uncertainty\.horizon"):
        gtp.margins(PAPER_L, axis=PAPER_AXIS, horizon=-1.0)
