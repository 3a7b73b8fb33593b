"""Metrics of the simulated comparison: known answers for each formula."""

from __future__ import annotations

import numpy as np
import pytest

from gtp.analysis import metrics
from gtp.analysis.disturbance import Disturbance
from gtp.analysis.metrics import (
    angle_jump_variation,
    controller_metrics,
    gain_matrices,
    is_kept,
    mode_ratios,
    relative_efforts,
)
from gtp.analysis.network import system_matrix
from gtp.analysis.pattern import critical_modes, feasible_pairs
from gtp.analysis.rotation import rotation
from gtp.analysis.simulation import layout
from gtp.analysis.spectrum import spectrum
from tests.helpers import PAPER_AXIS, PAPER_L

AXIS = PAPER_AXIS
MU_A = complex(-2.138940045537579, -1.2918873647591618)


def test_gain_matrices_are_the_diagonal_blocks_of_a() -> None:
    thetas = np.array([3.0, 3.1, 2.9, 3.05, 3.2])
    gains = np.real(MU_A * np.exp(1j * thetas))
    a = system_matrix(PAPER_L, thetas, gains, AXIS, 3)
    mats = gain_matrices(thetas, MU_A, np.diag(PAPER_L), AXIS, 3)
    for i in range(5):
        assert np.allclose(mats[i], a[3 * i:3 * i + 3, 3 * i:3 * i + 3])


def test_angle_jump_variation_of_one_step() -> None:
    dist = Disturbance(np.zeros(1), np.ones(1), np.array([2.0]), np.array([0.4]), 0.0, 10.0, 0,
                       5.0)
    theta0, k_p, lii = np.array([3.0]), np.array([10.0]), np.array([1.5])
    jumps = angle_jump_variation(dist, theta0, k_p, MU_A, lii, AXIS, 3)
    def g(t: float) -> float:
        return float(np.real(MU_A * np.exp(1j * t)))

    expected = np.linalg.norm((-g(3.04) * np.eye(3) - 1.5 * rotation(3.04, AXIS, 3))
                              - (-g(3.0) * np.eye(3) - 1.5 * rotation(3.0, AXIS, 3)))
    assert jumps[0] == pytest.approx(expected, rel=1e-9)
    planar = angle_jump_variation(dist, theta0, k_p, MU_A, lii, AXIS, 2)
    expected = np.linalg.norm((-g(3.04) * np.eye(2) - 1.5 * rotation(3.04, AXIS, 2))
                              - (-g(3.0) * np.eye(2) - 1.5 * rotation(3.0, AXIS, 2)))
    assert planar[0] == pytest.approx(expected, rel=1e-9)


def test_mode_ratios_and_kept_band() -> None:
    pair = feasible_pairs(spectrum(PAPER_L)).pairs[0]
    left = critical_modes(PAPER_L, pair, AXIS, 3).left
    rng = np.random.default_rng(0)
    x_ref = rng.normal(size=15)
    assert mode_ratios(left, x_ref, x_ref) == pytest.approx((1.0, 1.0))
    assert mode_ratios(left, 2.0 * x_ref, x_ref) == pytest.approx((2.0, 2.0))
    # A mode the reference does not excite has no ratio (and is not "kept").
    orth = x_ref - np.vdot(left[0], x_ref) / np.vdot(left[0], left[0]) * left[0]
    ratios = mode_ratios(left, x_ref, orth)
    assert ratios[0] is None and ratios[1] is not None
    assert is_kept((1.05, 0.95), 0.1) and not is_kept((1.05, 1.2), 0.1)
    assert not is_kept(ratios, 0.1)
    assert is_kept((1 / 1.1 + 1e-12, 1.1), 0.1)


def test_relative_efforts() -> None:
    assert relative_efforts({"dob": 1.0, "isc": 2.0, "mrac": 4.0, "fixed": 0.0}) == {
        "dob": 0.25, "isc": 0.5, "mrac": 1.0, "fixed": 0.0}
    assert relative_efforts({"fixed": 0.0}) == {"fixed": 0.0}


def test_controller_metrics_from_a_state() -> None:
    """Hand-built final state: every metric is its formula of the integrals stored there."""
    lay = layout(("dob",), 5, 3)
    x = np.zeros(lay.size)
    ref_p = np.arange(15, dtype=float) + 1.0
    x[lay.slices[("reference", "p")]] = ref_p
    x[lay.slices[("dob", "p")]] = 1.05 * ref_p
    x[lay.slices[("dob", "effort")]] = [1, 2, 3, 4, 5]
    x[lay.slices[("dob", "gain_variation")]] = 0.5
    x[lay.slices[("dob", "error2")]] = [4.0, 0, 0, 0, 0]
    x[lay.slices[("dob", "window2")]] = 4.0
    x[lay.slices[("reference", "window2")]] = 1.0
    x[lay.max_error["dob"]] = [0.1, 0.7, 0.2, 0.3, 0.4]
    pair = feasible_pairs(spectrum(PAPER_L)).pairs[0]
    left = critical_modes(PAPER_L, pair, AXIS, 3).left
    m = controller_metrics(x, lay, "dob", 10.0, np.full(5, pair.theta_f + 0.01), pair.theta_f,
                           np.full(5, 0.1), left, 0.1)
    assert m.overall.control_effort == 15.0 and m.agent0.control_effort == 1.0
    assert m.overall.gain_variation == pytest.approx(3.0)
    assert m.overall.max_error == 0.7 and m.agent0.max_error == 0.1
    assert m.overall.rms_error == pytest.approx(np.sqrt(4.0 / 50.0))
    assert m.agent0.rms_error == pytest.approx(np.sqrt(0.4))
    assert m.overall.radius_ratio == pytest.approx(2.0)
    assert m.overall.theta_error_final == pytest.approx(0.01)
    assert m.overall.mode_amplitude_ratio == pytest.approx((1.05, 1.05))
    assert m.overall.kept


def test_angle_jump_variation_in_batches_equals_all_at_once(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Batched over switching times (memory stays bounded at large n) with the same sum."""
    rng = np.random.default_rng(3)
    n = 7
    dist = Disturbance(rng.uniform(0, 0.1, n), rng.uniform(5, 20, n), rng.uniform(0.5, 2.5, n),
                       rng.uniform(-0.2, 0.2, n), 0.02, 20.0, 3, 3.0)
    theta0, k_p, lii = rng.uniform(2.9, 3.2, n), np.full(n, 10.0), rng.uniform(1, 2, n)
    whole = angle_jump_variation(dist, theta0, k_p, MU_A, lii, AXIS, 3)
    monkeypatch.setattr(metrics, "JUMP_CHUNK", 2 * n)  # two switches per batch
    batched = angle_jump_variation(dist, theta0, k_p, MU_A, lii, AXIS, 3)
    assert dist.switch_times().size > 10
    assert np.allclose(batched, whole, rtol=1e-13, atol=0)


def test_mode_drift_recovers_a_known_slope_and_the_rescale() -> None:
    """ln r_a = 0.3 (a rescaling) then a slope of 2e-3 1/s; ln r_b flat: drift = 2e-3, rescale
    e^0.3 at the transient end, holds only when 2e-3 T <= ln(1 + tol)."""
    times = np.linspace(0.0, 100.0, 401)
    log_ratio = np.stack([0.3 + 2e-3 * times, np.full_like(times, -0.1)], axis=1)
    d = metrics.mode_drift(times, log_ratio, 5.0, horizon=100.0, tolerance=0.1)
    assert d.drift == pytest.approx(2e-3, rel=1e-9)
    assert d.slopes[1] == pytest.approx(0.0, abs=1e-12)
    assert d.rescale[0] == pytest.approx(np.exp(0.3 + 2e-3 * 5.0))
    assert d.rescale[1] == pytest.approx(np.exp(-0.1))
    assert d.window_start == pytest.approx(50.0)
    assert not d.holds and d.limit == pytest.approx(np.log(1.1) / 100.0)
    assert metrics.mode_drift(times, log_ratio, 5.0, horizon=10.0, tolerance=0.1).holds


def test_mode_drift_without_an_excited_mode_does_not_hold() -> None:
    times = np.linspace(0.0, 10.0, 11)
    d = metrics.mode_drift(times, np.full((11, 2), np.nan), None, 10.0, 0.1)
    assert d.drift is None and not d.holds and d.rescale == (None, None)


def test_settle_time_is_the_last_exit_from_the_two_percent_band() -> None:
    times = np.arange(6.0)
    assert metrics.settle_time(times, np.array([1.0, 0.5, 0.01, 0.03, 0.01, 0.0])) == 4.0
    assert metrics.settle_time(times, np.array([1.0, 0.5, 0.3, 0.2, 0.1, 0.05])) is None


def test_pd_settle_time_matches_the_integrated_loop() -> None:
    """e'' = -k_p e - k_v e' from e = 1 integrated with scipy: the same 2 % settling time."""
    from scipy.integrate import solve_ivp

    times = np.linspace(0.0, 10.0, 2001)
    for k_p, k_v in ((10.0, 10.0), (25.0, 2.0), (4.0, 4.0)):
        sol = solve_ivp(lambda _, y, kp=k_p, kv=k_v: [y[1], -kp * y[0] - kv * y[1]],
                        (0.0, 10.0), [1.0, 0.0], t_eval=times, rtol=1e-10, atol=1e-12)
        expected = metrics.settle_time(times, np.abs(sol.y[0]))
        got = metrics.pd_settle_time(times, np.array([k_p]), np.array([k_v]))
        assert got == pytest.approx(expected)


def test_drift_reason_names_the_cause_and_the_shortfall() -> None:
    times = np.linspace(0.0, 100.0, 401)
    drifting = metrics.mode_drift(times, np.stack([3e-3 * times, 0 * times], axis=1), 4.0,
                                  100.0, 0.1)
    held = metrics.mode_drift(times, np.zeros((401, 2)), 4.0, 100.0, 0.1)
    assert metrics.drift_reason("dob", held, 1e-4) is None
    ratio = f"{3e-3 / held.limit:.3g}x the limit"
    assert ratio in (metrics.drift_reason("fixed", drifting, 0.05) or "")
    mrac = metrics.drift_reason("mrac", drifting, 0.05, (0.12, 3)) or ""
    assert "agent 3's" in mrac and "0.12 of the" in mrac and "raise gamma_p" in mrac
    assert "0.05 rad" in (metrics.drift_reason("isc", drifting, 0.05) or "")
