"""Per-controller metrics of the simulated comparison (SPEC section 5, paper Table 2).

From the final state's running integrals: ``control_effort = int u^2`` (angle input for DOB/ISC,
corrective velocity for MRAC, 0 for fixed gains), ``gain_variation = int ||dA_i/dt||_F`` (the total
variation of each agent's own gain matrix; the jumps of an uncorrected angle at the steps and
noise switches are added here), ``rms_error = sqrt(int sum_i |p_i - p_ref_i|^2 / (n t_sim))``,
``radius_ratio = sqrt(int_last20% sum |p_i|^2 / int_last20% sum |p_ref_i|^2)`` and the critical
modes' amplitude ratios ``|w_k^H x(t_sim)| / |w_k^H x_ref(t_sim)|``.

From the mode amplitudes sampled during the same run (:func:`mode_drift`): the ``drift`` (1/s),
the largest |least-squares slope| of ``ln r_k(t)`` over the last half of the run, the ``rescale``
``r_k`` where the angle transient ends, and ``holds``: ``drift * T <= ln(1 + tol)`` for the mission
horizon T (the margin's criterion of SPEC section 4 applied to the measured rate). ``kept`` is the
paper's end-state test: a one-time rescaling in the transient fails it although the pattern then
stays; ``holds`` fails only a pattern that keeps changing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.controllers import uncertain_angle
from gtp.analysis.disturbance import Disturbance
from gtp.analysis.modes import rate_limit
from gtp.analysis.network import gain_for_angle, gain_from_sin_cos
from gtp.analysis.pattern import wrap_angle
from gtp.analysis.rotation import rotations
from gtp.analysis.simulation import Layout

MODE_FLOOR = 1e-12  # a reference mode amplitude below this (relative) is "not excited"
JUMP_CHUNK = 1 << 16  # (switch, agent) pairs per batch of the jump variation
DRIFT_WINDOW = 0.5  # the drift is the slope over the last half of the run
# The transient ends when every agent's angle error has settled within SETTLE_FRACTION of the
# largest initial one (the classic 2 % settling time), never tighter than SETTLE_FLOOR rad.
SETTLE_FRACTION = 0.02
SETTLE_FLOOR = 1e-6
TINY = 1e-300  # amplitude floor before the logarithm (a mode that collapsed to 0)


@dataclass(frozen=True)
class ModeDrift:
    """The critical modes over time (:func:`mode_drift`): ``log_ratio`` (T, 2) is
    ``ln r_k(t)`` at ``times`` (NaN for a mode the reference does not excite)."""

    times: NDArray[np.float64]
    log_ratio: NDArray[np.float64]
    drift: float | None  # 1/s: max_k |slope of ln r_k| over the last half; None: no mode
    slopes: tuple[float | None, float | None]  # the signed slopes per mode
    # Per mode the least-squares line at the window's start and at the end (for figures).
    fit: tuple[tuple[float, float] | None, tuple[float, float] | None]
    window_start: float  # where the slope's window begins (s)
    transient_end: float | None  # None: the angle errors never settled within the band
    rescale: tuple[float | None, float | None]  # r_k at transient_end
    holds: bool  # drift * horizon <= ln(1 + tolerance)
    limit: float  # ln(1 + tolerance) / horizon (1/s): the largest drift that holds


@dataclass(frozen=True)
class Metrics:
    """One controller's metrics over all agents (or over one agent)."""

    control_effort: float
    gain_variation: float
    max_error: float
    rms_error: float
    theta_error_final: float
    radius_ratio: float
    mode_amplitude_ratio: tuple[float | None, float | None]
    kept: bool
    drift: ModeDrift | None = None
    holds_reason: str | None = None  # why the pattern does not hold (None when it does)


@dataclass(frozen=True)
class ControllerMetrics:
    overall: Metrics
    agent0: Metrics


def gain_matrices(thetas: NDArray[np.float64], mu_a: complex, lii: NDArray[np.float64],
                  axis: NDArray[np.float64], dimension: int) -> NDArray[np.float64]:
    """``A_i(theta_i) = -g(theta_i) I - L_ii R(theta_i)`` for an array of angles (..., n)."""
    th = np.asarray(thetas, dtype=np.float64)
    rot = rotations(th.reshape(-1), axis, dimension).reshape(*th.shape, dimension, dimension)
    g = gain_for_angle(mu_a, th)
    eye = np.eye(dimension)
    gains: NDArray[np.float64] = -g[..., None, None] * eye - lii[..., None, None] * rot
    return gains


def angle_jump_variation(dist: Disturbance, theta0: NDArray[np.float64],
                         k_p: NDArray[np.float64], mu_a: complex, lii: NDArray[np.float64],
                         axis: NDArray[np.float64], dimension: int) -> NDArray[np.float64]:
    """Per agent ``sum ||A_i(theta_u(t+)) - A_i(theta_u(t-))||_F`` over the switching times of
    ``theta_u = theta(0) + d(t) / k_p`` (the steps and held noise are discontinuous).

    With ``R = I + sin K + (1 - cos) K^2`` the jump is ``a I + b K + c K^2`` (``a = -dg``,
    ``b = -L_ii d(sin)``, ``c = L_ii d(cos)``); for a unit axis ``||K||^2 = ||K^2||^2 = 2``,
    ``tr K^2 = -2`` and K is orthogonal to I and K^2, so its norm is
    ``sqrt((d - 2) a^2 + 2 b^2 + 2 (c - a)^2)`` whatever the (unit) ``axis``: no matrices per
    switch and agent."""
    switches = dist.switch_times()
    if switches.size == 0:
        return np.zeros(dist.n)
    gaps = np.diff(np.concatenate([[0.0], switches, [dist.t_sim]]))
    tau = min(1e-6, 0.25 * float(gaps.min()))
    norms = np.zeros(dist.n)
    step = max(1, JUMP_CHUNK // dist.n)  # (switch, agent) pairs per batch: memory stays O(n)
    for start in range(0, switches.size, step):
        times = switches[start:start + step]
        left = uncertain_angle(theta0, dist(times - tau), k_p)
        right = uncertain_angle(theta0, dist(times + tau), k_p)
        d_sin = np.sin(right) - np.sin(left)
        d_cos = np.cos(right) - np.cos(left)
        a = -gain_from_sin_cos(mu_a.real, mu_a.imag, d_sin, d_cos)  # -dg (g is linear in sin, cos)
        b, c = -lii * d_sin, lii * d_cos
        norms += np.sqrt((dimension - 2) * a * a + 2 * b * b + 2 * (c - a) ** 2).sum(axis=0)
    return norms


def mode_ratios(left: NDArray[np.complex128], x: NDArray[np.float64],
                x_ref: NDArray[np.float64]) -> tuple[float | None, float | None]:
    """``|w_k^H x| / |w_k^H x_ref|`` (agent-major stacked positions); None when the reference does
    not excite mode k."""
    num = np.abs(left.conj() @ x)
    den = np.abs(left.conj() @ x_ref)
    floor = MODE_FLOOR * max(1.0, float(np.linalg.norm(x_ref)))
    ratios = [float(a / b) if b > floor else None for a, b in zip(num, den, strict=True)]
    return ratios[0], ratios[1]


def log_ratios(modes: NDArray[np.complex128], ref_modes: NDArray[np.complex128],
               x_ref_norm: float) -> NDArray[np.float64]:
    """``ln r_k(t) = ln |w_k^H x(t)| - ln |w_k^H x_ref(t)|`` from sampled projections (T, 2);
    NaN where the reference does not excite mode k (as :func:`mode_ratios`)."""
    num, den = np.abs(modes), np.abs(ref_modes)
    excited = np.all(den > MODE_FLOOR * max(1.0, x_ref_norm), axis=0)
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.log(np.maximum(num, TINY)) - np.log(np.maximum(den, TINY))
    out[:, ~excited] = np.nan
    return np.asarray(out, dtype=np.float64)


def settle_time(times: NDArray[np.float64], angle_error: NDArray[np.float64]) -> float | None:
    """The first sample time after which ``angle_error`` (largest |theta_i - theta_f| per sample)
    stays within ``max(SETTLE_FRACTION * angle_error[0], SETTLE_FLOOR)``; None if it never does."""
    band = max(SETTLE_FRACTION * float(angle_error[0]), SETTLE_FLOOR)
    outside = np.flatnonzero(angle_error > band)
    if outside.size == 0:
        return float(times[0])
    last = int(outside[-1])
    return float(times[last + 1]) if last + 1 < times.size else None


def pd_settle_time(times: NDArray[np.float64], k_p: NDArray[np.float64],
                   k_v: NDArray[np.float64]) -> float | None:
    """:func:`settle_time` of the nominal PD loop ``e'' = -k_p e - k_v e'`` from ``e(0) = 1``,
    ``e'(0) = 0`` (the transient an uncorrected angle ``theta(0) + d / k_p`` presumes over), the
    slowest agent: ``e(t) = (s2 e^{s1 t} - s1 e^{s2 t}) / (s2 - s1)`` for the roots s1, s2 of
    ``s^2 + k_v s + k_p`` (``(1 - s t) e^{s t}`` for a double root)."""
    worst: float | None = float(times[0])
    for kp, kv in set(zip(np.asarray(k_p).tolist(), np.asarray(k_v).tolist(), strict=True)):
        root = np.sqrt(complex(kv * kv - 4.0 * kp))
        s1, s2 = (-kv + root) / 2.0, (-kv - root) / 2.0
        if abs(s1 - s2) <= 1e-9 * max(1.0, abs(s1)):
            e = (1.0 - s1 * times) * np.exp(s1 * times)
        else:
            e = (s2 * np.exp(s1 * times) - s1 * np.exp(s2 * times)) / (s2 - s1)
        end = settle_time(times, np.abs(e))
        if end is None:
            return None
        worst = max(worst or 0.0, end)
    return worst


def slope(times: NDArray[np.float64], values: NDArray[np.float64]) -> float:
    """Least-squares slope of ``values`` against ``times``."""
    centred = times - times.mean()
    return float(centred @ (values - values.mean()) / (centred @ centred))


def mode_drift(times: NDArray[np.float64], log_ratio: NDArray[np.float64],
               transient_end: float | None, horizon: float, tolerance: float) -> ModeDrift:
    """``drift`` = the largest |least-squares slope| of ``ln r_k(t)`` over the last
    DRIFT_WINDOW of the run (both critical modes), ``rescale`` = r_k at ``transient_end``,
    ``holds`` = ``drift * horizon <= ln(1 + tolerance)``. A state that stopped being finite
    drifts without bound (infinite drift)."""
    start = times[0] + (1.0 - DRIFT_WINDOW) * (times[-1] - times[0])
    window = times >= start
    slopes: list[float | None] = []
    fit: list[tuple[float, float] | None] = []
    for k in range(log_ratio.shape[1]):
        values = log_ratio[window, k]
        if np.all(np.isnan(log_ratio[:, k])):
            slopes.append(None)
            fit.append(None)
        elif not np.all(np.isfinite(values)) or window.sum() < 2:
            slopes.append(math.inf)
            fit.append(None)
        else:
            rate = slope(times[window], values)
            slopes.append(rate)
            # The least-squares line passes through the window's means.
            mid_t, mid_v = float(times[window].mean()), float(values.mean())
            fit.append((mid_v + rate * (start - mid_t), mid_v + rate * (times[-1] - mid_t)))
    known = [abs(s) for s in slopes if s is not None]
    drift = max(known) if known else None
    rescale: tuple[float | None, float | None] = (None, None)
    if transient_end is not None:
        at = min(int(np.searchsorted(times, transient_end)), times.size - 1)
        values = [math.exp(v) if np.isfinite(v) else None for v in log_ratio[at]]
        rescale = (values[0], values[1])
    limit = rate_limit(horizon, tolerance)
    return ModeDrift(times, log_ratio, drift, (slopes[0], slopes[1]), (fit[0], fit[1]),
                     float(start),
                     transient_end, rescale, drift is not None and drift <= limit, limit)


def drift_reason(system: str, drift: ModeDrift, theta_error_final: float,
                 tracking: tuple[float, int] | None = None) -> str | None:
    """Why ``system`` does not hold the pattern (None when it does), from what the run measured:
    ``theta_error_final`` (rad) and, for MRAC, its largest tracking error ``|p_i - p_ref_i|`` at
    t_sim (relative to the formation's RMS radius) with the agent."""
    if drift.holds:
        return None
    if drift.drift is None:
        return "no critical mode is excited by the initial positions"
    times = f"drift {drift.drift:.3g} 1/s = {drift.drift / drift.limit:.3g}x the limit"
    if system == "fixed":
        return (f"{times}: no gain maintenance; the angle errors theta(0) + d/k_p are never "
                "corrected, so the critical modes keep the rates of A at those angles")
    if system == "mrac" and tracking is not None:
        error, agent = tracking
        return (f"{times}: the adaptation has not settled on this design with these gains "
                f"(agent {agent}'s tracking error |p - p_ref| is still {error:.2g} of the "
                "formation's RMS radius at t_sim); raise gamma_p and gamma_v (within "
                "mrac_stable_dt) or simulate longer")
    if drift.transient_end is None:
        return (f"{times}: the angle errors never settled within {SETTLE_FRACTION:.0%} of the "
                f"initial ones ({theta_error_final:.2g} rad at t_sim)")
    return (f"{times}: the residual angle error ({theta_error_final:.2g} rad at t_sim) is more "
            "than this design tolerates")


def kept_band(tolerance: float) -> tuple[float, float]:
    """``[1/(1+tol), 1+tol]``: the mode amplitude ratios of a kept formation (SPEC section 5)."""
    return 1.0 / (1.0 + tolerance), 1.0 + tolerance


def is_kept(ratios: tuple[float | None, float | None], tolerance: float) -> bool:
    """Both critical modes keep their amplitude within :func:`kept_band`."""
    lo, hi = kept_band(tolerance)
    return all(r is not None and lo <= r <= hi for r in ratios)


def positions(x: NDArray[np.float64], lay: Layout, system: str) -> NDArray[np.float64]:
    """Positions of ``system`` as (..., n, d) from states (size,) or (size, T)."""
    block = x[lay.slices[(system, "p")]]
    d, n = lay.dimension, lay.n
    if block.ndim == 1:
        return block.reshape(d, n).T
    return block.reshape(d, n, -1).transpose(2, 1, 0)


def controller_metrics(
    final: NDArray[np.float64], lay: Layout, system: str, t_sim: float,
    theta_final: NDArray[np.float64], theta_f: float, jumps: NDArray[np.float64],
    left: NDArray[np.complex128], tolerance: float, drift: ModeDrift | None = None,
    tracking: tuple[float, int] | None = None,
) -> ControllerMetrics:
    """Metrics of ``system`` from the final state; ``theta_final`` is the gain angle each agent
    uses at t_sim, ``jumps`` the per-agent jump variation (zeros for continuous angles),
    ``drift`` the mode drift of the same run (the whole formation's: agent 0 shares it);
    ``tracking`` (MRAC) goes into the reason when it does not hold."""
    def block(name: str, sys: str = system) -> NDArray[np.float64]:
        return final[lay.slices[(sys, name)]]

    effort, gv = block("effort"), block("gain_variation") + jumps
    err2, win2, ref_win2 = block("error2"), block("window2"), block("window2", "reference")
    max_err = final[lay.max_error[system]]
    theta_err = np.abs([wrap_angle(float(t) - theta_f) for t in theta_final])
    x = positions(final, lay, system).reshape(-1)
    x_ref = positions(final, lay, "reference").reshape(-1)
    ratios = mode_ratios(left, x, x_ref)
    kept = is_kept(ratios, tolerance)
    reason = None if drift is None else drift_reason(system, drift, float(theta_err.max()),
                                                     tracking)
    n = lay.n

    def ratio(a: float, b: float) -> float:
        return math.sqrt(a / b) if b > 0 else 1.0

    overall = Metrics(
        control_effort=float(effort.sum()), gain_variation=float(gv.sum()),
        max_error=float(max_err.max()), rms_error=math.sqrt(float(err2.sum()) / (n * t_sim)),
        theta_error_final=float(theta_err.max()),
        radius_ratio=ratio(float(win2.sum()), float(ref_win2.sum())),
        mode_amplitude_ratio=ratios, kept=kept, drift=drift, holds_reason=reason,
    )
    agent0 = Metrics(
        control_effort=float(effort[0]), gain_variation=float(gv[0]),
        max_error=float(max_err[0]), rms_error=math.sqrt(float(err2[0]) / t_sim),
        theta_error_final=float(theta_err[0]),
        radius_ratio=ratio(float(win2[0]), float(ref_win2[0])),
        mode_amplitude_ratio=ratios, kept=kept, drift=drift, holds_reason=reason,
    )
    return ControllerMetrics(overall, agent0)


def relative_efforts(efforts: dict[str, float]) -> dict[str, float]:
    """Each effort over the largest (paper Table 2); all 0 when no controller acted."""
    top = max(efforts.values(), default=0.0)
    return {k: (v / top if top > 0 else 0.0) for k, v in efforts.items()}
