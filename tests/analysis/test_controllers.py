"""DOB, ISC and MRAC laws (SPEC section 5): formulas, known closed-loop behaviour, applicability."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from gtp.analysis.controllers import (
    DobParams,
    MracParams,
    PdGains,
    dob_law,
    isc_law,
    largest_stable_dt,
    mrac_reference,
    mrac_stable_dt,
    pd_law,
)
from gtp.analysis.pattern import feasible_pairs
from gtp.analysis.spectrum import spectrum
from gtp.core.loading import validate_design
from gtp.core.tasks.context import DesignContext
from gtp.core.tasks.simulate import run_simulation
from gtp.errors import InvalidDesign, NotApplicable
from gtp.solvers.comparison import SimulationRun
from tests.helpers import PAPER_AXIS, PAPER_JSON, PAPER_L, PAPER_X0

AXIS = PAPER_AXIS
GAMMA_P, GAMMA_V = np.array([5, 4, 9, 3, 1.0]), np.array([10, 7.5, 5, 7, 2.0])


def _run(segments: int, **simulation: Any) -> SimulationRun:
    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = simulation
    return run_simulation(DesignContext(validate_design(doc)), segments)


def _block(run: SimulationRun, system: str, name: str) -> np.ndarray:
    lay = run.trajectory.layout
    return np.asarray(run.trajectory.states[lay.slices[(system, name)]])


def test_dob_estimate_obeys_first_order_filter() -> None:
    rng = np.random.default_rng(1)
    theta, omega, q, d = rng.normal(size=(4, 6))
    dob = DobParams(h_p=rng.uniform(0, 2, 6), h_v=rng.uniform(1, 60, 6))
    gains = PdGains(k_p=np.full(6, 10.0), k_v=np.full(6, 10.0))
    u0 = pd_law(theta, omega, 3.0, gains.k_p, gains.k_v)
    u, q_dot, d_hat = dob_law(theta, omega, q, u0, dob.h_p, dob.h_v)
    theta_dd = u + d
    d_hat_dot = q_dot + dob.h_p * omega + dob.h_v * theta_dd
    assert np.allclose(d_hat_dot, dob.h_v * (d - d_hat))
    assert np.allclose(u, u0 - d_hat)


def test_isc_sign_and_boundary_layer() -> None:
    s = np.array([-1.0, -0.01, 0.0, 0.02, 3.0])
    u0 = np.zeros(5)

    m, phi = np.full(5, 0.5), np.full(5, 0.04)
    assert np.array_equal(isc_law(s, u0, m, phi, False), [0.5, 0.5, 0.0, -0.5, -0.5])
    assert np.allclose(isc_law(s, u0, m, phi, True), [0.5, 0.125, 0.0, -0.25, -0.5])


def test_dob_estimate_converges_at_rate_h_v() -> None:
    """Constant disturbance 0.3 from t = 0: d_hat(t) = 0.3 (1 - e^{-h_v t}) exactly."""
    run = _run(50, t_sim=0.1, dt=1e-4, controllers=["dob"], delta=0.0, step_sizes=0.3,
               step_times=0.0, noise_std=0.0, h_p=0.0, h_v=50.0)
    t = run.trajectory.times
    d_hat = _block(run, "dob", "q") + 50.0 * _block(run, "dob", "omega")
    expected = 0.3 * (1.0 - np.exp(-50.0 * t))
    assert np.max(np.abs(d_hat - expected[None, :])) < 1e-9


def test_isc_stays_on_the_surface_from_t0() -> None:
    """|d| <= 0.115 + 0.1 + noise < m = 0.5: s = theta' - theta'(0) - int u0 never leaves
    the switching band of one step (|s| <= m dt), while the disturbance alone moves it ~1e-1."""
    run = _run(4000, t_sim=4.0, dt=1e-3, controllers=["isc"], step_times=[5, 10, 20, 30, 40])
    s = _block(run, "isc", "omega") - _block(run, "isc", "z")
    assert np.max(np.abs(s)) <= 0.5 * 1e-3
    assert abs(run.trajectory.final[run.trajectory.layout.slices[("isc", "theta")]][0]
               - run.pair.theta_f) < 1e-3


def _mrac_error(run: SimulationRun) -> np.ndarray:
    e = _block(run, "mrac", "p") - _block(run, "mrac", "p_ref")
    return np.asarray(np.sqrt((e.reshape(3, 5, -1) ** 2).sum(axis=0)).max(axis=0))


@pytest.mark.slow
def test_mrac_tracking_error_decays_with_constant_gain_angle() -> None:
    """No disturbance: theta_u = theta(0) is constant, the matching gains exist and the
    tracking error e = p - p_ref decays; with adaptation switched off it grows instead."""
    quiet = {"t_sim": 40.0, "dt": 1e-3, "controllers": ["mrac"], "delta": 0.0,
             "step_sizes": 0.0, "noise_std": 0.0, "normalized": False}
    err = _mrac_error(_run(40, **quiet))
    assert err[30:].max() < 0.5 * err[:10].max()
    assert err[30:].max() < 3e-3
    frozen = _mrac_error(_run(40, **quiet, gamma_p=1e-9, gamma_v=1e-9))
    assert frozen[30:].max() > 100 * err[30:].max()


def test_largest_stable_dt_known_limits() -> None:
    assert largest_stable_dt(np.array([[-1.0]])) == pytest.approx(2.785293563, abs=1e-8)
    rotation = np.array([[0.0, 1.0], [-1.0, 0.0]])  # eigenvalues +-i
    assert largest_stable_dt(rotation) == pytest.approx(2.0 * np.sqrt(2.0), abs=1e-8)


def _paper_reference() -> Any:
    pair = feasible_pairs(spectrum(PAPER_L)).pairs[0]
    return pair, mrac_reference(PAPER_L, pair.theta_f, pair.g_f, AXIS, 3, 5.0)


def test_mrac_reference_lyapunov() -> None:
    _, ref = _paper_reference()
    for a, p in zip(ref.a_ref, ref.lyap, strict=True):
        assert np.allclose(a.T @ p + p @ a, -5.0 * np.eye(3), atol=1e-10)
        assert np.linalg.eigvalsh(p).min() > 0


def test_raw_mrac_stable_dt_is_bounded_by_the_adaptation_frequency() -> None:
    """Raw law (m2 = 1): e'' ~ -Gamma |p|^2 P e oscillates at ~sqrt(5.3e4) rad/s for agent 3, so
    RK4 is stable up to about 2.8 / 230 s; the normalised law allows a far larger step."""
    _, ref = _paper_reference()
    raw, agent = mrac_stable_dt(ref, PAPER_L, PAPER_X0, MracParams(GAMMA_P, GAMMA_V, 5.0, False))
    assert agent == 3
    assert raw == pytest.approx(0.012243, rel=1e-3)
    norm, _ = mrac_stable_dt(ref, PAPER_L, PAPER_X0, MracParams(GAMMA_P, GAMMA_V, 5.0, True))
    assert norm > 20 * raw


def test_raw_mrac_refused_beyond_its_stable_dt() -> None:
    with pytest.raises(InvalidDesign, match=r"simulation.dt.*raw.*0\.01224.*agent 3"):
        _run(1, t_sim=1.0, dt=0.02, controllers=["mrac"], normalized=False)


def test_mrac_not_applicable_names_the_agent() -> None:
    lap = PAPER_L.copy()
    lap[4, 3], lap[4, 4] = -3.0, 3.0  # mu = -3 = -L_44 lands on the hull: A_ref_4 is marginal
    pair = feasible_pairs(spectrum(lap)).pairs[0]
    with pytest.raises(NotApplicable, match="agent 4"):
        mrac_reference(lap, pair.theta_f, pair.g_f, AXIS, 3, 5.0)
