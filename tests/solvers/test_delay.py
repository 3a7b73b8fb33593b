"""Delay answers (gtp.solvers.delay) checked independently: growth rates against a simulation of
the full real delayed formation (tests/dde.py), the relative model's margin against Lambert W
written out here, continuation against collocation, the per-edge worst case against sampled
boxes, and the delay-aware gains by the roots they leave on the axis."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import brentq
from scipy.special import lambertw

import gtp.core.tasks.delay as delay_task
import gtp.solvers.delay as delay_solver
from gtp.analysis.delay import MODELS, DelayModel, null_vector, refine_root
from gtp.analysis.rotation import rotation_eigenvector
from gtp.analysis.spectrum import spectrum
from gtp.core.loading import validate_design
from gtp.core.tasks.context import DesignContext
from gtp.solvers.delay import (
    DelayProblem,
    delay_aware_gains,
    delay_margin,
    delay_problem,
    delay_roots,
    delay_sweep,
    edge_bounds,
    worst_case_delays,
)
from tests.corpus import CorpusDesign, corpus
from tests.dde import delayed_system, growth_rate, integrate
from tests.helpers import PAPER_JSON, PAPER_L, PAPER_PAIR

PAPER = DesignContext(validate_design(json.loads(PAPER_JSON.read_text())))


def _paper(model: str) -> DelayProblem:
    """The delay task's problem for the paper's design (its one home: gtp.core.tasks.delay)."""
    return delay_task.problem(PAPER, model=model)  # type: ignore[arg-type]


def _lambert_growth(h: float) -> float:
    """Paper design, relative model: the rightmost root over every mode, plane and axis block,
    Lambert branches -3..3, written out independently of gtp.analysis.delay."""
    spec = spectrum(PAPER_L)
    pair = PAPER_PAIR
    nu = np.concatenate([spec.eigenvalues * np.exp(1j * pair.theta_f), spec.eigenvalues])
    z = nu * h * np.exp(pair.g_f * h)
    roots = [-pair.g_f + lambertw(z[z != 0], k) / h for k in range(-3, 4)]
    return float(max(np.max(r.real) for r in roots))


def test_paper_relative_model_growth_and_margin_equal_lambert_w() -> None:
    problem = _paper("relative")
    for h in (1e-4, 0.72e-3, 0.05):
        assert delay_roots(problem, h).growth == pytest.approx(_lambert_growth(h), rel=1e-9)
    margin = delay_margin(problem, 100.0, 0.1)
    limit = math.log1p(0.1) / 100.0
    expected = brentq(lambda h: _lambert_growth(h) - limit, 1e-4, 1e-2, xtol=1e-16)
    assert margin.h_star == pytest.approx(expected, rel=1e-6)
    assert margin.h_star == pytest.approx(0.7213e-3, rel=1e-3)  # the issue's ~0.72 ms


def test_paper_neighbours_model_margin() -> None:
    problem = _paper("neighbours")
    margin = delay_margin(problem, 100.0, 0.1)
    assert margin.h_star is not None
    assert margin.h_star == pytest.approx(0.6224e-3, rel=1e-3)  # the issue's ~0.62 ms
    at = delay_roots(problem, margin.h_star)
    assert at.growth == pytest.approx(margin.rate_limit, rel=1e-8)
    assert at.mode == "a"


@pytest.mark.parametrize("model", MODELS)
def test_paper_delay_aware_gains_put_the_critical_roots_on_the_axis(model: str) -> None:
    problem = _paper(model)
    gains = delay_aware_gains(problem, 0.05)
    assert gains.theta_f is not None and gains.g_f is not None and gains.omega is not None
    shifted = delay_problem(problem.network, problem.pair, problem.model, gains.theta_f,
                            gains.g_f)
    for omega in gains.omega:  # i omega is a root of the shifted plane block at h0
        sv = np.linalg.svd(shifted.plane.matrix(1j * omega, 0.05), compute_uv=False)
        assert sv[-1] <= 1e-10 * sv[0]
    roots = delay_roots(shifted, 0.05)
    assert max(abs(c.real) for c in roots.critical) <= 1e-9
    if model == "relative":  # feasible: the rightmost root is on the axis
        assert gains.feasible, gains.reason
        assert abs(roots.growth) <= 1e-9
    else:  # the reason names the root that is not left of the axis
        assert not gains.feasible and gains.reason and "Re s" in gains.reason
        assert gains.rightmost_other is not None and gains.rightmost_other > 0


def _simulated_rate(problem: DelayProblem, h: float, run: float = 15.0) -> tuple[float, float]:
    """(root growth, simulated growth): the history is the rightmost root's eigenfunction
    ``2 Re(e^{s theta} v (x) r)`` plus a generic constant 1e-4 perturbation, so a root to its
    right would take over; the rate is read off ln ||x(t)|| over the second half of the run."""
    roots = delay_roots(problem, h)
    s = roots.rightmost
    net = problem.network
    block = min(problem.blocks, key=lambda b: np.linalg.svd(b.matrix(s, h),
                                                            compute_uv=False)[-1])
    guess = np.linspace(1.0, 2.0, net.n) + 0.3j * np.arange(net.n)
    v = null_vector(block.matrix(s, h), guess)
    direction = rotation_eigenvector(net.axis, net.dimension) if block.name == "plane" \
        else net.axis.astype(np.complex128)
    shape = np.outer(v, direction).ravel()
    rng = np.random.default_rng(0)
    noise = 1e-4 * rng.normal(size=shape.size) * np.abs(shape).max()

    def history(t: float) -> NDArray[np.float64]:
        return np.asarray(2.0 * np.real(np.exp(s * t) * shape) + noise, dtype=np.float64)

    f0, f1 = delayed_system(net, problem.pair.theta_f, problem.pair.g_f, problem.model)
    scale = max(1.0, float(np.abs(f0).sum(axis=1).max() + np.abs(f1).sum(axis=1).max()))
    per_delay = max(4, math.ceil(h * scale / 0.05))
    t_end = min(4.0 * run, run / max(abs(s.real), 0.05))
    return roots.growth, growth_rate(integrate(f0, f1, h, history, t_end, per_delay))


def _check_simulation(designs: list[CorpusDesign]) -> None:
    for design in designs:
        for model in MODELS:
            problem = delay_problem(design.network, design.pair, model)
            h = 0.3 / max(abs(design.pair.omega_a), abs(design.pair.omega_b))
            root, simulated = _simulated_rate(problem, h)
            assert abs(simulated - root) <= 1e-3 * abs(root), (design.name, model)


@pytest.mark.parametrize("model", MODELS)
def test_paper_growth_equals_the_simulated_growth(model: str) -> None:
    root, simulated = _simulated_rate(_paper(model), 0.2, run=6.0)
    assert abs(simulated - root) <= 1e-3 * abs(root)


@pytest.mark.slow
def test_corpus_growth_equals_the_simulated_growth() -> None:
    """2-D and 3-D, both models, n = 3-60."""
    designs = list(corpus(10, seed=21, low=3, high=60))
    assert {d.network.dimension for d in designs} == {2, 3}
    assert max(d.network.n for d in designs) >= 30
    _check_simulation(designs)


def _continuation_agrees(monkeypatch: pytest.MonkeyPatch, count: int, high: int) -> None:
    for design in corpus(count, seed=8, high=high):
        problem = delay_problem(design.network, design.pair, "neighbours")
        hs = [1e-3, 0.05 / max(abs(design.pair.omega_a), abs(design.pair.omega_b))]
        collocated = [delay_roots(problem, h) for h in hs]
        assert all(r.method == "collocation" for r in collocated)
        with monkeypatch.context() as patch:
            patch.setattr(delay_solver, "COLLOCATION_MAX_SIZE", 0)
            continued = [delay_roots(problem, h) for h in hs]
        for a, b in zip(collocated, continued, strict=True):
            assert b.method == "continuation"
            assert b.growth == pytest.approx(a.growth, rel=1e-9, abs=1e-12)


def test_continuation_equals_collocation(monkeypatch: pytest.MonkeyPatch) -> None:
    """The method used at scale (continuation from h = 0) finds the same growth as collocation
    where both run."""
    _continuation_agrees(monkeypatch, 3, 10)


@pytest.mark.slow
def test_continuation_equals_collocation_up_to_30_agents(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    _continuation_agrees(monkeypatch, 8, 30)


def test_sweep_is_log_spaced_and_starts_on_the_first_order_slope() -> None:
    problem = _paper("relative")
    curve = delay_sweep(problem, 1e-5, 1e-1, 5)
    np.testing.assert_allclose([c.h for c in curve], np.geomspace(1e-5, 1e-1, 5))
    assert curve[0].growth == pytest.approx(problem.pair.omega_a**2 * 1e-5, rel=1e-3)


@pytest.mark.parametrize("model", MODELS)
def test_worst_case_over_edge_delays_beats_every_sampled_box_point(model: DelayModel) -> None:
    design = next(iter(corpus(1, seed=2, low=5, high=7)))
    problem = delay_problem(design.network, design.pair, model)
    bound = 0.05 / max(abs(design.pair.omega_a), abs(design.pair.omega_b))
    bounds = edge_bounds(design.network, bound, None)
    worst = worst_case_delays(problem, bounds)
    assert np.all(worst.delays >= 0) and np.all(worst.delays <= bounds)
    # the witness is reproduced: its root is a root of Delta(s; H)
    sv = np.linalg.svd(problem.plane.matrix(worst.root, worst.delays), compute_uv=False)
    assert sv[-1] <= 1e-10 * sv[0]
    uniform = delay_roots(problem, bound)
    assert worst.growth >= max(uniform.critical[0].real, uniform.critical[1].real) - 1e-12
    rng = np.random.default_rng(0)
    for _ in range(20):
        sample = bounds * rng.random(bounds.shape)
        for anchor in problem.critical:
            root = delay_solver._follow_path(problem.plane, anchor.start, sample)
            assert root is not None
            assert root.value.real <= worst.growth + 1e-9 * abs(worst.growth)


def test_edge_bounds_refuse_a_non_edge() -> None:
    problem = _paper("neighbours")
    with pytest.raises(ValueError, match=r"delay.edges\[0\]"):
        edge_bounds(problem.network, 1e-3, [(4, 0, 1e-3)])
    bounds = edge_bounds(problem.network, 1e-3, [(1, 0, 5e-3)])
    assert bounds[0, 1] == 5e-3 and bounds[0, 2] == 1e-3 and bounds[0, 3] == 0.0


def test_refined_root_is_a_root_of_the_full_characteristic_equation() -> None:
    """The n x n block roots are roots of the 3n x 3n delayed system's characteristic matrix."""
    problem = _paper("neighbours")
    h = 0.1
    s = delay_roots(problem, h).rightmost
    f0, f1 = delayed_system(problem.network, problem.pair.theta_f, problem.pair.g_f,
                            "neighbours")
    full = s * np.eye(f0.shape[0]) - f0 - np.exp(-s * h) * f1
    sv = np.linalg.svd(full, compute_uv=False)
    assert sv[-1] <= 1e-12 * sv[0]
    refined = refine_root(problem.plane, h, s + 1e-3, np.ones(5, dtype=complex))
    assert refined.converged
