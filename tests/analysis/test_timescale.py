"""Time scale, constraints and first-order fragility of a pattern (gtp.analysis.timescale), and
edge weights (gtp.analysis.weights): checked against the full dn x dn system matrix."""

from __future__ import annotations

import numpy as np
import pytest

from gtp.analysis.graph import Edge, laplacian_from_edges
from gtp.analysis.network import gain_for_angle, system_matrix
from gtp.analysis.pattern import Pair, critical_modes, feasible_pairs
from gtp.analysis.sensitivity import sensitivities
from gtp.analysis.spectrum import spectrum
from gtp.analysis.timescale import (
    Targets,
    constraints,
    first_order_slope,
    modal_coupling,
    time_scale,
    violation,
)
from gtp.analysis.weights import edge_set, edges_of_laplacian
from gtp.errors import InvalidDesign
from tests.helpers import PAPER_AXIS, PAPER_L, random_design

SEEDED = [(seed, n, dim) for seed, n in ((1, 5), (2, 8), (3, 12), (4, 20)) for dim in (2, 3)]


def _full_settling(lap: np.ndarray, pair: Pair, dim: int) -> float:
    """-max Re over the eigenvalues of A(theta_f) off the imaginary axis (independent)."""
    n = lap.shape[0]
    th = np.full(n, pair.theta_f)
    ev = np.linalg.eigvals(system_matrix(lap, th, gain_for_angle(pair.mu_a, th), PAPER_AXIS, dim))
    critical = [1j * w * s for w in (pair.omega_a, pair.omega_b) for s in (1, -1)]
    keep = np.ones(ev.size, dtype=bool)
    for lam in critical:
        keep[int(np.argmin(np.where(keep, np.abs(ev - lam), np.inf)))] = False
    return float(-ev[keep].real.max())


def test_paper_time_scale() -> None:
    pair = feasible_pairs(spectrum(PAPER_L)).pair(0)
    scale = time_scale(spectrum(PAPER_L), pair)
    assert scale.slow_frequency == pytest.approx(0.1427785, abs=1e-7)
    assert scale.slow_mode == 1
    assert scale.ratio == pytest.approx(-8.06693, abs=1e-5)  # opposite senses
    assert scale.separation == pytest.approx(1.1517840 - 0.1427785, abs=1e-6)
    assert scale.settling == pytest.approx(_full_settling(PAPER_L, pair, 3), abs=1e-9)


@pytest.mark.parametrize(("seed", "n", "dim"), SEEDED)
def test_settling_is_that_of_the_full_system(seed: int, n: int, dim: int) -> None:
    lap, pair = random_design(seed, n)
    assert time_scale(spectrum(lap), pair).settling == pytest.approx(
        _full_settling(lap, pair, dim), abs=1e-8 * max(1.0, abs(pair.mu_a)))


def _modal_block_derivatives(lap: np.ndarray, pair: Pair, dim: int, h: float = 1e-6
                             ) -> np.ndarray:
    """(n, 2, 2): W^H (dA / dtheta_i) V on the two critical modes, by central differences of
    the full A (V, W right and left vectors, W^H V = I)."""
    n = lap.shape[0]
    modes = critical_modes(lap, pair, PAPER_AXIS, dim)
    out = np.empty((n, 2, 2), dtype=np.complex128)
    for i in range(n):
        mats = []
        for step in (h, -h):
            th = np.full(n, pair.theta_f)
            th[i] += step
            mats.append(system_matrix(lap, th, gain_for_angle(pair.mu_a, th), PAPER_AXIS, dim))
        d_a = (mats[0] - mats[1]) / (2 * h)
        out[i] = modes.left.conj() @ d_a @ modes.right.T
    return out


@pytest.mark.parametrize(("seed", "n", "dim"), [(0, 0, 3), *SEEDED[:4]])
def test_slope_and_coupling_from_the_modal_block(seed: int, n: int, dim: int) -> None:
    lap, pair = (PAPER_L, feasible_pairs(spectrum(PAPER_L)).pair(0)) if n == 0 \
        else random_design(seed, n)
    blocks = _modal_block_derivatives(lap, pair, dim)
    slope = float(np.abs(blocks[:, [0, 1], [0, 1]].real).sum(axis=0).max())
    coupling = float(np.sqrt(np.abs(blocks[:, 0, 1]).sum() * np.abs(blocks[:, 1, 0]).sum()))
    rates = sensitivities(lap, pair, PAPER_AXIS, dim).rate
    assert first_order_slope(rates) == pytest.approx(slope, rel=1e-5)
    assert modal_coupling(lap, pair, PAPER_AXIS, dim) == pytest.approx(coupling, rel=1e-5)


def _targets(m: int, **change: float) -> Targets:
    values = {"omega_slow": 0.1427785, "settling": 0.1, "separation": 0.1, "lo": 0.2, "hi": 20.0}
    values.update(change)
    return Targets(values["omega_slow"], values["settling"], values["separation"],
                   change.get("ratio"), np.full(m, values["lo"]), np.full(m, values["hi"]))


def test_constraints_on_the_paper() -> None:
    edges, w = edges_of_laplacian(PAPER_L)
    scale = time_scale(spectrum(PAPER_L), feasible_pairs(spectrum(PAPER_L)).pair(0))
    held = {c.name: c.holds for c in constraints(scale, w, _targets(edges.m))}
    assert held == {"feasible_pair": True, "omega_slow": True, "settling": True,
                    "separation": True, "weights": True}
    assert violation(scale, w, _targets(edges.m)) == pytest.approx(0.0, abs=1e-6)
    failing = constraints(scale, w, _targets(edges.m, settling=0.5, ratio=-8.0, lo=1.2))
    assert {c.name for c in failing if not c.holds} == {"settling", "ratio", "weights"}
    assert violation(scale, w, _targets(edges.m, settling=0.5)) == pytest.approx(
        (0.5 - scale.settling) / 0.5, rel=1e-4)
    assert violation(None, w, _targets(edges.m)) == np.inf


def test_fixed_edges_are_a_constraint() -> None:
    edges, w = edges_of_laplacian(PAPER_L)
    scale = time_scale(spectrum(PAPER_L), feasible_pairs(spectrum(PAPER_L)).pair(0))
    goal = _targets(edges.m)
    goal.lower[0] = goal.upper[0] = 1.0
    assert next(c for c in constraints(scale, w, goal) if c.name == "fixed").holds
    goal.lower[0] = goal.upper[0] = 0.9
    assert not next(c for c in constraints(scale, w, goal) if c.name == "fixed").holds


def test_edge_sets_give_the_graph_laplacian() -> None:
    rng = np.random.default_rng(7)
    edges, w = edges_of_laplacian(random_design(5, 9)[0])
    assert np.allclose(edges.laplacian(w), random_design(5, 9)[0])
    new = rng.uniform(0.1, 3.0, edges.m)
    expected = laplacian_from_edges([Edge(s, t, x) for (s, t), x in
                                     zip(edges.pairs(), new, strict=True)], edges.n)
    assert np.allclose(edges.laplacian(new), expected)
    assert edges.index(*edges.pairs()[3]) == 3 and edges.index(0, 0) is None


@pytest.mark.parametrize(("pairs", "field"), [([(0, 0)], "edges[0]"), ([(0, 1), (0, 1)],
                                                                        "edges[1]"),
                                              ([(0, 5)], "edges[0]")])
def test_bad_edge_sets_name_the_edge(pairs: list[tuple[int, int]], field: str) -> None:
    with pytest.raises(InvalidDesign) as err:
        edge_set(3, pairs)
    assert err.value.field == field
