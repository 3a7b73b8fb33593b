"""The time scale of a pattern and the first-order fragility of its gains (SPEC section 7).

Multiplying every weight by c multiplies every eigenvalue of A(theta_f) by c and divides the margin
eps* by c, so robustness is compared at a fixed time scale:

- the **slow frequency** ``min(|omega_a|, |omega_b|)`` of the pattern (paper eq. 13);
- the **settling rate** ``s = -max Re(lambda)`` over the eigenvalues of A(theta_f) other than
  the four critical ``+-i omega_a, +-i omega_b``. The eigenvalues of A are
  ``mu_j e^{+-i theta_f} - g_f`` (paper eq. 11) and, in 3-D, ``mu_j - g_f``; the spectrum of -L is
  closed under conjugation, so ``s = g_f - max_{j != a, b} Re(mu_j e^{i theta_f})`` (``mu = 0``
  gives ``g_f`` itself, and the axis part ``Re(mu_j) - g_f <= -g_f`` is never slower), the same
  in 2-D and 3-D;
- the **frequency ratio** ``omega_fast / omega_slow`` (signed: negative when the two rotations turn
  in opposite senses); p/q makes the curve closed;
- the **separation** ``|omega_fast| - |omega_slow|``: the distance between the nearest two of the
  four critical eigenvalues ``+-i omega_a, +-i omega_b``. Closer than the non-critical modes are to
  the axis, the two critical modes couple at second order and the first-order fragility stops
  predicting the margin (on a seeded 10-agent design, weights with ratio 1.01 looked 68 times less
  fragile at first order and had a 10 times smaller guaranteed margin).

The first-order fragility is ``max_k sum_i |d Re(lambda_k) / d theta_i|`` (the analytic
sensitivities of :mod:`gtp.analysis.sensitivity`): the attained margin is about
``ln(1 + tau) / (T * slope)``. The pattern is every mode (SPEC section 4): a decaying mode j
(``Re lambda_j = -s_j``) reaches the rate limit ``l = ln(1 + tau) / T`` at
``eps_j = (l + s_j) / slope_j``, so its fragility on the same scale (``eps* ~ l / fragility``) is
``l slope_j / (l + s_j)``: a slow mode with a steep slope binds before the critical pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.modes import nominal_modes
from gtp.analysis.network import Network, gain_for_angle
from gtp.analysis.pattern import Pair, critical_modes
from gtp.analysis.rotation import rotation_eigenvector
from gtp.analysis.spectrum import Spectrum

FREQUENCY_RTOL = 1e-6  # a pinned frequency or ratio holds within this relative error
SETTLING_RTOL = 1e-6  # a settling rate this close below the required one still holds


@dataclass(frozen=True)
class TimeScale:
    """``slow_mode`` is 0 when mode a is the slow one, 1 for mode b."""

    omega_a: float
    omega_b: float
    slow_frequency: float
    ratio: float
    settling: float
    slow_mode: int

    @property
    def fast_frequency(self) -> float:
        """``|omega_fast|``."""
        return abs(self.ratio) * self.slow_frequency

    @property
    def separation(self) -> float:
        return self.fast_frequency - self.slow_frequency


def critical_indices(spec: Spectrum, pair: Pair) -> tuple[int, int]:
    """Positions of mu_a and mu_b in ``spec.eigenvalues`` (nearest; a feasible pair's endpoints
    are simple, so they are distinct)."""
    mu = spec.eigenvalues
    a = int(np.argmin(np.abs(mu - pair.mu_a)))
    dist_b = np.abs(mu - pair.mu_b)
    dist_b[a] = np.inf
    return a, int(np.argmin(dist_b))


def support(mu: NDArray[np.complex128] | complex, theta_f: float) -> NDArray[np.float64]:
    """``Re(mu e^{i theta_f})``: the real part of ``mu e^{i theta_f} - g_f`` plus ``g_f``."""
    return gain_for_angle(np.asarray(mu), theta_f)


def settling_rate(spec: Spectrum, pair: Pair) -> float:
    """``g_f - max_{j != a, b} Re(mu_j e^{i theta_f})``: decay rate of the slowest non-critical
    mode of A(theta_f) (module docstring)."""
    keep = np.ones(spec.n, dtype=bool)
    keep[list(critical_indices(spec, pair))] = False
    return float(pair.g_f - support(spec.eigenvalues[keep], pair.theta_f).max())


def time_scale(spec: Spectrum, pair: Pair) -> TimeScale:
    slow = 0 if abs(pair.omega_a) < abs(pair.omega_b) else 1
    omegas = (pair.omega_a, pair.omega_b)
    return TimeScale(
        omega_a=pair.omega_a, omega_b=pair.omega_b, slow_frequency=abs(omegas[slow]),
        ratio=omegas[1 - slow] / omegas[slow], settling=settling_rate(spec, pair), slow_mode=slow,
    )


def first_order_slope(rate: NDArray[np.float64]) -> float:
    """``max_k sum_i |d Re(lambda_k) / d theta_i|`` from the (n, 2) sensitivity rates."""
    return float(np.abs(rate).sum(axis=0).max())


def relative_fragility(slope: NDArray[np.float64], decay: NDArray[np.float64], limit: float
                       ) -> NDArray[np.float64]:
    """``l slope_j / (l + s_j)``: the fragility of decaying modes (rate ``-s_j``, first-order
    slope ``slope_j``) on the critical pair's scale (module docstring); 0 for ``l = 0``."""
    out: NDArray[np.float64] = limit * slope / (limit + decay)
    return out


def other_modes_fragility(network: Network, pair: Pair, limit: float) -> float:
    """The largest :func:`relative_fragility` over every non-critical mode of A(theta_f) (both
    blocks, the zero modes included): with the critical pair's slope (and coupling), first-order
    ``eps* ~ limit / max(both)`` over all modes."""
    modes = nominal_modes(network, pair)
    rest = np.ones(modes.eigenvalues.size, dtype=bool)
    rest[list(modes.critical)] = False
    slope = np.abs(modes.sensitivity.real).sum(axis=0)[rest]
    return float(relative_fragility(slope, -modes.eigenvalues.real[rest], limit).max(initial=0.0))


def modal_coupling(lap: NDArray[np.float64], pair: Pair, axis: NDArray[np.float64],
                   dimension: int) -> float:
    """``sqrt(sum_i |s_ab,i| * sum_i |s_ba,i|)``: how strongly the gain errors couple the two
    critical modes. In modal coordinates the critical block of A(theta_f + dtheta) is
    ``diag(i omega_a, i omega_b) + sum_i dtheta_i S_i + O(dtheta^2)`` with
    ``(S_i)_kj = conj(y_k,i) u_j,i (omega_a - omega_j + i g_f)`` (y, u the left and right vectors
    of -L, ``y_k^H u_k = 1``; the diagonal is :mod:`gtp.analysis.sensitivity`'s). With the
    Lyapunov function ``|D x|^2``, D diagonal, the growth rate under any time-varying
    ``|dtheta_i| <= eps`` is at most ``eps (first_order_slope + modal_coupling)`` to first order
    (the Hermitian part of the 2 x 2 block, D balancing its off-diagonal entries): a large
    coupling is what makes a design with a small slope certify poorly."""
    modes = critical_modes(lap, pair, axis, dimension)
    r = rotation_eigenvector(axis, dimension)
    n = lap.shape[0]
    y = [modes.left[k].reshape(n, dimension) @ r.conj() for k in range(2)]
    u = modes.agent_right
    factors = (1j * pair.g_f, pair.omega_a - pair.omega_b + 1j * pair.g_f)
    spread = [float(np.abs(y[k].conj() * u[1 - k] * factors[1 - k]).sum()) for k in range(2)]
    return float(np.sqrt(spread[0] * spread[1]))


@dataclass(frozen=True)
class Constraint:
    """One requirement of a synthesis, measured on a design."""

    name: str
    value: float | list[float]
    required: float | list[float]
    holds: bool


@dataclass(frozen=True)
class Targets:
    """What the synthesis must keep: the slow frequency, a settling rate and a separation at
    least ``settling`` and ``separation``, the ratio when given, weights within [lower, upper]
    per edge (equal bounds fix an edge); the pattern's character: ``sense`` the sign of the
    ratio (+1: both rotations turn the same way, -1: opposite; None: either) and ``fast_band``
    the range of ``|omega_fast|`` (None: any)."""

    omega_slow: float
    settling: float
    separation: float
    ratio: float | None
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    sense: float | None = None
    fast_band: tuple[float, float] | None = None


def _relative_error(value: float, target: float) -> float:
    return abs(value - target) / max(abs(target), 1e-300)


def constraints(scale: TimeScale | None, weights: NDArray[np.float64], targets: Targets
                ) -> list[Constraint]:
    """Every requirement of ``targets`` checked on a design; ``scale`` is None when the design
    has lost its feasible pair (then only the weights can be measured)."""
    w = np.asarray(weights, dtype=np.float64)
    fixed = targets.lower == targets.upper
    span = [float(w.min()), float(w.max())]
    out = [Constraint("feasible_pair", 1.0 if scale else 0.0, 1.0, scale is not None)]
    if scale is not None:
        out.append(Constraint("omega_slow", scale.slow_frequency, targets.omega_slow,
                              _relative_error(scale.slow_frequency, targets.omega_slow)
                              <= FREQUENCY_RTOL))
        out.append(Constraint("settling", scale.settling, targets.settling,
                              scale.settling >= targets.settling * (1.0 - SETTLING_RTOL)))
        out.append(Constraint("separation", scale.separation, targets.separation,
                              scale.separation >= targets.separation * (1.0 - SETTLING_RTOL)))
        if targets.ratio is not None:
            out.append(Constraint("ratio", scale.ratio, targets.ratio,
                                  _relative_error(scale.ratio, targets.ratio) <= FREQUENCY_RTOL))
        if targets.sense is not None:
            out.append(Constraint("sense", float(np.sign(scale.ratio)), targets.sense,
                                  np.sign(scale.ratio) == targets.sense))
        if targets.fast_band is not None:
            lo, hi = targets.fast_band
            fast = scale.fast_frequency
            out.append(Constraint("omega_fast", fast, [lo, hi],
                                  lo * (1 - FREQUENCY_RTOL) <= fast <= hi * (1 + FREQUENCY_RTOL)))
    in_bounds = bool(np.all(w >= targets.lower * (1 - 1e-12))
                     and np.all(w <= targets.upper * (1 + 1e-12)))
    out.append(Constraint("weights", span,
                          [float(targets.lower[~fixed].min(initial=np.inf)),
                           float(targets.upper[~fixed].max(initial=-np.inf))]
                          if np.any(~fixed) else span, in_bounds))
    if np.any(fixed):
        moved = float(np.abs(w[fixed] - targets.lower[fixed]).max())
        out.append(Constraint("fixed", moved, 0.0, moved <= 1e-12 * max(1.0, float(w.max()))))
    return out


def violation(scale: TimeScale | None, weights: NDArray[np.float64], targets: Targets) -> float:
    """Sum of relative constraint violations (0 when all hold; inf without a feasible pair)."""
    if scale is None:
        return float("inf")
    w = np.asarray(weights, dtype=np.float64)
    total = _relative_error(scale.slow_frequency, targets.omega_slow)
    total += max(0.0, targets.settling - scale.settling) / targets.settling
    total += max(0.0, targets.separation - scale.separation) / targets.separation
    if targets.ratio is not None:
        total += _relative_error(scale.ratio, targets.ratio)
    if targets.sense is not None and np.sign(scale.ratio) != targets.sense:
        total += 1.0 + abs(scale.ratio)  # the other sense: as far off as the ratio is from 0
    if targets.fast_band is not None:
        lo, hi = targets.fast_band
        fast = scale.fast_frequency
        total += (max(0.0, lo - fast) + max(0.0, fast - hi)) / lo
    total += float(np.sum(np.maximum(targets.lower - w, 0.0) + np.maximum(w - targets.upper, 0.0))
                   / max(float(targets.upper.max()), 1e-300))
    return total
