"""The controller comparison on a seeded corpus of designs (issue 23).

Ten designs of tests/corpus.py (n = 6-44, 2-D and 3-D, every family), the paper's disturbance
cycled over the agents, simulated for T and 2 T (two horizons: two independent estimates of every
drift). DOB and ISC hold every design (their disturbance is matched and bounded: DOB's observer
and ISC's m_i > sup |d_i| are built for it) although `kept` often fails on the one-time rescaling;
fixed gains drift as the eigenvalues of A at their constant angle error say; the drift of a
controller agrees between the two horizons; where MRAC does not hold, its result says why.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from gtp.analysis.metrics import ControllerMetrics
from gtp.analysis.modes import mode_rates, rate_limit
from gtp.analysis.scenario import SimulationParameters, initial_angles, per_agent
from gtp.solvers.comparison import simulate_comparison
from tests.corpus import CorpusDesign, corpus

pytestmark = pytest.mark.slow

SEED, COUNT = 23, 10
T_SHORT = 30.0  # the transient is over by ~4 s (the PD loop's 2 % settling time at k = 10, 10)
DT = 2e-3
CONTROLLERS = ("dob", "isc", "mrac", "fixed")
DESIGNS = list(corpus(COUNT, seed=SEED, low=5, high=60))
LIMIT = rate_limit(100.0, 0.1)  # the defaults: horizon 100 s, tolerance 0.1
SLACK = 0.5 * LIMIT  # what the modes' beat can add to a slope over a 15 s window


@cache
def _metrics(name: str, t_sim: float) -> dict[str, ControllerMetrics]:
    design = next(d for d in DESIGNS if d.name == name)
    params = SimulationParameters(t_sim=t_sim, dt=DT, controllers=CONTROLLERS)
    run = simulate_comparison(design.network, design.pair, params)
    assert set(run.not_applicable) <= {"mrac"}  # a reference model that is not Hurwitz
    return run.metrics


def _drift(name: str, t_sim: float, controller: str) -> float:
    drift = _metrics(name, t_sim)[controller].overall.drift
    assert drift is not None and drift.drift is not None
    return drift.drift


def _fixed_rates(design: CorpusDesign) -> tuple[float, float]:
    """The critical modes' rates of A at the fixed gains' angle in the drift window,
    theta(0) + s / k_p (every step is on by then; the sine and the noise average out), and the
    largest rate of any mode (another mode can leak into a collapsing mode's projection)."""
    params, n = SimulationParameters(), design.network.n
    offset = (initial_angles(params, design.pair.theta_f, n) - design.pair.theta_f
              + per_agent(params, "step_sizes", n) / per_agent(params, "k_p", n))
    rates = mode_rates(design.network, design.pair, offset[None, :])
    critical = rates.critical[0].real
    return float(max(critical.max(), 0.0)), float(max(np.abs(critical).max(),
                                                       rates.abscissa[0]))


def test_the_corpus_spans_sizes_dimensions_and_families() -> None:
    sizes = [d.network.n for d in DESIGNS]
    assert min(sizes) <= 8 and max(sizes) >= 40
    assert {d.network.dimension for d in DESIGNS} == {2, 3}
    assert len({d.family for d in DESIGNS}) >= 6


@pytest.mark.parametrize("design", DESIGNS, ids=[d.name for d in DESIGNS])
def test_dob_and_isc_hold_every_design_and_fixed_gains_drift(design: CorpusDesign) -> None:
    for t_sim in (T_SHORT, 2 * T_SHORT):
        metrics = _metrics(design.name, t_sim)
        for name in ("dob", "isc"):
            m = metrics[name].overall
            assert m.drift is not None and m.drift.holds, (name, t_sim, m.drift)
            assert m.drift.transient_end is not None and m.drift.transient_end < 0.25 * t_sim
            assert m.drift.limit == pytest.approx(LIMIT)
        # The drift of fixed gains lies between the growth of the critical modes at their
        # angle error and the fastest rate of any mode (leakage into a collapsing mode), give or
        # take the beat of the two modes in ln r_k over a window of T/2 (SLACK).
        low, high = _fixed_rates(design)
        fixed = _drift(design.name, t_sim, "fixed")
        assert 0.8 * low - SLACK <= fixed <= 1.25 * high + SLACK, (t_sim, fixed, low, high)
        if low > 1.5 * LIMIT:
            assert not metrics["fixed"].overall.drift.holds  # type: ignore[union-attr]


@pytest.mark.parametrize("design", DESIGNS, ids=[d.name for d in DESIGNS])
def test_drift_agrees_between_two_horizons(design: CorpusDesign) -> None:
    """T and 2 T are independent runs with independent windows ([T/2, T] and [T, 2 T]): a real
    drift is the same rate in both; a held pattern is under a tenth of the limit in both."""
    for name in ("dob", "isc"):
        assert max(_drift(design.name, t, name) for t in (T_SHORT, 2 * T_SHORT)) < 0.1 * LIMIT
    short, long = (_drift(design.name, t, "fixed") for t in (T_SHORT, 2 * T_SHORT))
    low, high = _fixed_rates(design)
    if high > 1.5 * max(low, LIMIT):
        # A critical mode collapses faster than the other grows: its projection falls until the
        # growing mode's leakage into it dominates, so the longer run reads the growth instead
        # (a limit of ln r_k: the drift is then at least the growth, never above the collapse).
        assert min(short, long) >= 0.8 * low - SLACK and max(short, long) <= 1.25 * high + SLACK
    else:
        assert long == pytest.approx(short, rel=0.3, abs=2 * SLACK)


@pytest.mark.parametrize("design", DESIGNS, ids=[d.name for d in DESIGNS])
def test_every_mrac_drift_above_the_limit_has_a_reason(design: CorpusDesign) -> None:
    for t_sim in (T_SHORT, 2 * T_SHORT):
        metrics = _metrics(design.name, t_sim)
        if "mrac" not in metrics:
            continue
        m = metrics["mrac"].overall
        assert m.drift is not None and m.drift.drift is not None
        assert m.drift.holds == (m.drift.drift <= LIMIT)
        if m.drift.holds:
            assert m.holds_reason is None
        else:
            assert m.holds_reason is not None and "has not settled" in m.holds_reason
            assert f"{m.drift.drift / LIMIT:.3g}x the limit" in m.holds_reason
