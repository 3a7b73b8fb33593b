"""Per-controller metrics of the simulated comparison (SPEC section 5, paper Table 2).

From the final state's running integrals: ``control_effort = int u^2`` (angle input for DOB/ISC,
corrective velocity for MRAC, 0 for fixed gains), ``gain_variation = int ||dA_i/dt||_F`` (the total
variation of each agent's own gain matrix; the jumps of an uncorrected angle at the steps and
noise switches are added here), ``rms_error = sqrt(int sum_i |p_i - p_ref_i|^2 / (n t_sim))``,
``radius_ratio = sqrt(int_last20% sum |p_i|^2 / int_last20% sum |p_ref_i|^2)`` and the critical
modes' amplitude ratios ``|w_k^H x(t_sim)| / |w_k^H x_ref(t_sim)|``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.disturbance import Disturbance
from gtp.analysis.pattern import wrap_angle
from gtp.analysis.rotation import rotations
from gtp.analysis.simulation import Layout

MODE_FLOOR = 1e-12  # a reference mode amplitude below this (relative) is "not excited"
JUMP_CHUNK = 1 << 16  # (switch, agent) pairs per batch of the jump variation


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


@dataclass(frozen=True)
class ControllerMetrics:
    overall: Metrics
    agent0: Metrics


def gain_matrices(thetas: NDArray[np.float64], mu_a: complex, lii: NDArray[np.float64],
                  axis: NDArray[np.float64], dimension: int) -> NDArray[np.float64]:
    """``A_i(theta_i) = -g(theta_i) I - L_ii R(theta_i)`` for an array of angles (..., n)."""
    th = np.asarray(thetas, dtype=np.float64)
    rot = rotations(th.reshape(-1), axis, dimension).reshape(*th.shape, dimension, dimension)
    g = np.real(mu_a * np.exp(1j * th))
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
        left = theta0 + dist(times - tau) / k_p
        right = theta0 + dist(times + tau) / k_p
        d_sin = np.sin(right) - np.sin(left)
        d_cos = np.cos(right) - np.cos(left)
        a = -(mu_a.real * d_cos - mu_a.imag * d_sin)  # -dg, g = Re(mu_a e^{i theta})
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


def is_kept(ratios: tuple[float | None, float | None], tolerance: float) -> bool:
    """Both critical modes keep their amplitude within ``[1/(1+tol), 1+tol]``."""
    lo, hi = 1.0 / (1.0 + tolerance), 1.0 + tolerance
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
    left: NDArray[np.complex128], tolerance: float,
) -> ControllerMetrics:
    """Metrics of ``system`` from the final state; ``theta_final`` is the gain angle each agent
    uses at t_sim, ``jumps`` the per-agent jump variation (zeros for continuous angles)."""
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
    n = lay.n

    def ratio(a: float, b: float) -> float:
        return math.sqrt(a / b) if b > 0 else 1.0

    overall = Metrics(
        control_effort=float(effort.sum()), gain_variation=float(gv.sum()),
        max_error=float(max_err.max()), rms_error=math.sqrt(float(err2.sum()) / (n * t_sim)),
        theta_error_final=float(theta_err.max()),
        radius_ratio=ratio(float(win2.sum()), float(ref_win2.sum())),
        mode_amplitude_ratio=ratios, kept=kept,
    )
    agent0 = Metrics(
        control_effort=float(effort[0]), gain_variation=float(gv[0]),
        max_error=float(max_err[0]), rms_error=math.sqrt(float(err2[0]) / t_sim),
        theta_error_final=float(theta_err[0]),
        radius_ratio=ratio(float(win2[0]), float(ref_win2[0])),
        mode_amplitude_ratio=ratios, kept=kept,
    )
    return ControllerMetrics(overall, agent0)


def relative_efforts(efforts: dict[str, float]) -> dict[str, float]:
    """Each effort over the largest (paper Table 2); all 0 when no controller acted."""
    top = max(efforts.values(), default=0.0)
    return {k: (v / top if top > 0 else 0.0) for k, v in efforts.items()}
