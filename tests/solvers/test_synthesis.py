"""Weight synthesis (gtp.solvers.synthesis): every answer re-checked by the spectrum analysis,
never taken from the optimiser's variables."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gtp.analysis.modes import rate_limit
from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair, feasible_pairs
from gtp.analysis.sensitivity import sensitivities
from gtp.analysis.spectrum import spectrum
from gtp.analysis.timescale import (
    Targets,
    constraints,
    first_order_slope,
    modal_coupling,
    other_modes_fragility,
    time_scale,
)
from gtp.analysis.weights import edges_of_laplacian
from gtp.solvers.margin import margin
from gtp.solvers.status import SolverStatus
from gtp.solvers.synthesis import Candidate, synthesize
from tests.helpers import PAPER_AXIS, PAPER_L, random_design

LIMIT = rate_limit(100.0, 0.1)  # the default horizon and tolerance


def _problem(lap: np.ndarray, pair: Pair, dim: int = 3, ratio: float | None = None
             ) -> tuple[Network, Targets]:
    scale = time_scale(spectrum(lap), pair)
    edges, w = edges_of_laplacian(lap)
    goal = Targets(scale.slow_frequency, scale.settling, min(scale.settling, scale.separation),
                   ratio, np.full(edges.m, 0.1 * w.max()), np.full(edges.m, 10 * w.max()))
    return Network(lap, PAPER_AXIS, dim), goal


def _recheck(net: Network, cand: Candidate, goal: Targets) -> float:
    """Constraints and fragility of the candidate's weights from scratch (numpy analysis)."""
    edges, _ = edges_of_laplacian(net.laplacian)
    lap = edges.laplacian(cand.weights)
    spec = spectrum(lap)
    assert cand.pair is not None
    pair = min(feasible_pairs(spec).pairs, key=lambda p: abs(p.mu_a - cand.pair.mu_a)  # type: ignore[union-attr]
               + abs(p.mu_b - cand.pair.mu_b))  # type: ignore[union-attr]
    failed = [c.name for c in constraints(time_scale(spec, pair), cand.weights, goal)
              if not c.holds]
    assert failed == []
    return _fragility(Network(lap, net.axis, net.dimension), pair)


def _fragility(net: Network, pair: Pair, limit: float = LIMIT) -> float:
    """First-order growth rate per radian over every mode (the critical pair's slope and
    coupling, the other modes' relative fragility at ``limit``)."""
    rates = sensitivities(net.laplacian, pair, net.axis, net.dimension).rate
    critical = first_order_slope(rates) + modal_coupling(net.laplacian, pair, net.axis,
                                                         net.dimension)
    return max(critical, other_modes_fragility(net, pair, limit))


def test_paper_design_is_three_times_less_fragile() -> None:
    pair = feasible_pairs(spectrum(PAPER_L)).pair(0)
    net, goal = _problem(PAPER_L, pair)
    syn = synthesize(net, pair, edges_of_laplacian(PAPER_L)[0], goal, LIMIT, seed=0)
    assert syn.status is SolverStatus.OPTIMAL
    best = syn.best
    assert best.holds and best.origin != "input"
    assert _fragility(net, pair) / _recheck(net, best, goal) >= 3.0
    assert any(c.origin == "input" for c in syn.candidates)


@pytest.mark.slow  # 1.1 s CPU
def test_paper_ratio_pinned() -> None:
    pair = feasible_pairs(spectrum(PAPER_L)).pair(0)
    net, goal = _problem(PAPER_L, pair, ratio=-8067 / 1000)
    syn = synthesize(net, pair, edges_of_laplacian(PAPER_L)[0], goal, LIMIT, seed=0, starts=2)
    assert syn.best.holds
    assert syn.best.scale is not None
    assert syn.best.scale.ratio == pytest.approx(-8.067, rel=1e-6)
    assert _recheck(net, syn.best, goal) <= _fragility(net, pair) * (1 + 1e-9)


@pytest.mark.slow  # 1.8 s CPU
def test_a_ratio_no_weights_give_ends_infeasible_with_the_closest() -> None:
    pair = feasible_pairs(spectrum(PAPER_L)).pair(0)
    net, goal = _problem(PAPER_L, pair, ratio=1000.0)
    syn = synthesize(net, pair, edges_of_laplacian(PAPER_L)[0], goal, LIMIT, seed=0, starts=2)
    assert syn.status is SolverStatus.INFEASIBLE
    assert not any(c.holds for c in syn.candidates)
    assert syn.best.violation == min(c.violation for c in syn.candidates)
    assert "closest" in syn.reason


def test_fixed_edges_keep_their_weight() -> None:
    pair = feasible_pairs(spectrum(PAPER_L)).pair(0)
    net, goal = _problem(PAPER_L, pair)
    edges, w = edges_of_laplacian(PAPER_L)
    goal.lower[[0, 6]] = goal.upper[[0, 6]] = w[[0, 6]]
    syn = synthesize(net, pair, edges, goal, LIMIT, seed=1, starts=2)
    assert syn.best.holds
    assert syn.best.weights[[0, 6]].tolist() == w[[0, 6]].tolist()
    _recheck(net, syn.best, goal)


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "n", "dim"), [(11, 5, 3), (12, 6, 2), (13, 8, 3)])
def test_seeded_designs_meet_every_constraint(seed: int, n: int, dim: int) -> None:
    lap, pair = random_design(seed, n)
    net, goal = _problem(lap, pair, dim)
    syn = synthesize(net, pair, edges_of_laplacian(lap)[0], goal, LIMIT, seed=seed, starts=1)
    assert syn.best.holds
    assert _recheck(net, syn.best, goal) <= _fragility(net, pair) * (1 + 1e-6)


def follower_design(seed: int, n: int, delta: float) -> tuple[np.ndarray, Pair]:
    """A random digraph (:func:`tests.helpers.random_design`) and a follower of one agent whose
    eigenvalue of -L sits a relative ``delta`` inside the pair's hull edge line (where it meets
    the real axis): a third mode that decays ``delta``-slowly, and whose weight the critical
    pair does not see (no one listens to the follower)."""
    base, pair = random_design(seed, n)
    step = pair.mu_b - pair.mu_a
    crossing = (pair.mu_a - (pair.mu_a.imag / step.imag) * step).real
    lap = np.zeros((n + 1, n + 1))
    lap[:n, :n] = base
    lap[n, n], lap[n, seed % n] = -crossing * (1 - delta), crossing * (1 - delta)
    return lap, next(p for p in feasible_pairs(spectrum(lap)).pairs
                     if abs(p.mu_a - pair.mu_a) + abs(p.mu_b - pair.mu_b) < 1e-8)


@pytest.mark.slow
def test_the_critical_only_objective_drags_a_third_mode_the_all_mode_one_does_not() -> None:
    """Issue 18: on a follower design the critical pair's objective alone (rate limit 0) buys
    a 40 times smaller critical slope by leaving the follower's mode 6e-5 from the axis, so
    that mode binds the attained margin; counting every mode gives a margin several times
    larger."""
    lap, pair = follower_design(1, 5, 1e-4)
    net, goal = _problem(lap, pair)
    scale = time_scale(spectrum(lap), pair)  # the character `gtp design` keeps by default
    goal = replace(goal, sense=float(np.sign(scale.ratio)),
                   fast_band=(0.5 * scale.fast_frequency, 2.0 * scale.fast_frequency))
    edges = edges_of_laplacian(lap)[0]
    picked = {}
    for limit in (0.0, LIMIT):
        best = synthesize(net, pair, edges, goal, limit, seed=0).best
        assert best.holds and best.pair is not None
        out = Network(edges.laplacian(best.weights), net.axis, net.dimension)
        picked[limit] = (best.slope + best.coupling, other_modes_fragility(out, best.pair, LIMIT),
                         margin(out, best.pair, 100.0, 0.1, guaranteed=False))
    (old_critical, old_other, old), (new_critical, new_other, new) = picked[0.0], picked[LIMIT]
    # the old pick: a small critical fragility, a third mode far more fragile, and binding
    assert old_other > 10 * old_critical
    assert old.binding is not None and "another mode" in old.binding
    # the all-mode pick: less fragile over every mode, a margin several times the old pick's
    assert max(new_critical, new_other) < old_other
    assert new.bound > 5 * old.bound


@pytest.mark.slow
def test_the_all_mode_design_is_never_worse_than_the_critical_only_one() -> None:
    """A seeded 10-agent design (the design bench's n = 10, seed 2) where the all-mode NLP run
    from the raw starts stalled at fragility 2.5 while the critical pair's NLP reached 1.1 with
    no other mode binding: measured over every mode, the all-mode synthesis keeps the better."""
    lap, pair = random_design(1102, 10)
    net, goal = _problem(lap, pair)
    scale = time_scale(spectrum(lap), pair)
    goal = replace(goal, sense=float(np.sign(scale.ratio)),
                   fast_band=(0.5 * scale.fast_frequency, 2.0 * scale.fast_frequency))
    edges = edges_of_laplacian(lap)[0]
    every_mode = synthesize(net, pair, edges, goal, LIMIT, seed=0).best
    critical_only = synthesize(net, pair, edges, goal, 0.0, seed=0).best
    assert every_mode.holds and critical_only.holds
    assert _recheck(net, every_mode, goal) <= _recheck(net, critical_only, goal) * (1 + 1e-6)
