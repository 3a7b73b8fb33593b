"""Per-agent gain uncertainty (paper eq. 16b, SPEC section 4): the uncertain system and the
first-order sensitivities of the two critical eigenvalues.

Agent i uses ``theta_i = theta_f + dtheta_i`` and ``g_i = Re(mu_a e^{i theta_i})``, so row block i
of A is ``-g_i I - sum_j L_ij R(theta_i)``. Every R(theta_i) has the same eigenvector r (eigenvalue
``e^{i theta_i}``), hence ``C^n (x) r`` is invariant under A for *every* dtheta and A restricted
to it is the n x n complex matrix

    ``M(theta) = -diag(g_i) - diag(e^{i theta_i}) L``.

The spectrum of A is ``eig(M)``, its conjugate and, in 3-D, ``eig(-diag(g) - L)`` (the axis
direction). The critical modes ``i omega_a, i omega_b`` of A(theta_f) are eigenvalues of M.
Row i of M depends on theta_i through ``cos`` and ``sin`` only, which gives the exact identity

    ``M(theta_f + dtheta) = diag(cos dtheta) M(theta_f) + diag(sin dtheta) N(theta_f)``,

with ``N`` the row-wise derivative (row i of N is ``d row_i(M) / d theta_i``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.network import gain_for_angle
from gtp.analysis.pattern import Pair, critical_modes
from gtp.analysis.rotation import cross_matrix

ROUNDING_TOL = 1e-13  # relative to the largest sensitivity


def gain_derivative(mu_a: complex, theta: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """``g'(theta) = d/dtheta Re(mu_a e^{i theta}) = -Im(mu_a e^{i theta})`` (from eq. 16b)."""
    angle = np.asarray(theta, dtype=np.float64)
    derivative: NDArray[np.float64] = -np.imag(mu_a * np.exp(1j * angle))
    return derivative


def circular_block(
    lap: NDArray[np.float64], mu_a: complex, thetas: NDArray[np.float64]
) -> NDArray[np.complex128]:
    """``M(theta) = -diag(g(theta_i)) - diag(e^{i theta_i}) L``: A on ``C^n (x) r``."""
    th = np.asarray(thetas, dtype=np.float64)
    m: NDArray[np.complex128] = -np.exp(1j * th)[:, None] * lap.astype(np.complex128)
    m[np.diag_indices_from(m)] -= gain_for_angle(mu_a, th)
    return m


def circular_block_derivative(
    lap: NDArray[np.float64], mu_a: complex, thetas: NDArray[np.float64]
) -> NDArray[np.complex128]:
    """``N(theta)``: row i is ``-g'(theta_i) e_i^T - i e^{i theta_i} L_i``, the derivative of row i
    of M with respect to theta_i (only row i depends on theta_i)."""
    th = np.asarray(thetas, dtype=np.float64)
    n: NDArray[np.complex128] = -1j * np.exp(1j * th)[:, None] * lap.astype(np.complex128)
    n[np.diag_indices_from(n)] -= gain_derivative(mu_a, th)
    return n


def nominal_blocks(lap: NDArray[np.float64], pair: Pair
                   ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """``(M0, N0) = (M(theta_f), N(theta_f))`` with every agent at the critical angle:
    ``M(theta_f + d) = diag(cos d) M0 + diag(sin d) N0`` row by row."""
    th = np.full(lap.shape[0], pair.theta_f)
    return circular_block(lap, pair.mu_a, th), circular_block_derivative(lap, pair.mu_a, th)


def cosine_reach(eps: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(1 - cos eps) / 2``: the half-width of ``cos d - 1`` over ``|d| <= eps`` (it spans
    ``[cos eps - 1, 0]``), so ``cos d = 1 - r + p`` with ``|p| <= r``: the cos term's channel in
    the certificates' LFT, its centre ``1 - r``."""
    out: NDArray[np.float64] = (1.0 - np.cos(np.asarray(eps, dtype=np.float64))) / 2.0
    return out


def sine_reach(eps: NDArray[np.float64]) -> NDArray[np.float64]:
    """``max_{|d| <= eps} |sin d| = sin(min(eps, pi/2))`` (``M(theta_f + d) = cos d M0 + sin d N0``
    row by row: the radius of the sine term over the box, which ``sin eps`` understates once
    eps > pi/2)."""
    out: NDArray[np.float64] = np.sin(np.minimum(np.asarray(eps, dtype=np.float64), np.pi / 2))
    return out


def rotation_derivative(theta: float, axis: NDArray[np.float64], dimension: int
                        ) -> NDArray[np.float64]:
    """``R'(theta)``: ``cos(t) K + sin(t) K^2`` in 3-D (derivative of Rodrigues' formula)."""
    c, s = np.cos(theta), np.sin(theta)
    if dimension == 2:
        return np.array([[-s, -c], [c, -s]])
    k = cross_matrix(axis)
    derivative: NDArray[np.float64] = c * k + s * (k @ k)
    return derivative


@dataclass(frozen=True)
class Sensitivity:
    """``eigenvalue[i, k] = d lambda_k / d theta_i`` at theta_f for the critical modes k = a, b;
    ``rate[i, k]`` is its real part (agent-major: one row per agent)."""

    eigenvalue: NDArray[np.complex128]
    rate: NDArray[np.float64]


def sensitivities(
    lap: NDArray[np.float64], pair: Pair, axis: NDArray[np.float64], dimension: int
) -> Sensitivity:
    """Analytic eigenvalue derivatives ``d lambda_k / d theta_i = w_k^H (dA/dtheta_i) v_k`` with
    ``w_k^H v_k = 1``. ``dA/dtheta_i`` is zero outside row block i, where it is
    ``-g'(theta_f) I - sum_j L_ij R'(theta_f)``; so, with v and w split into per-agent d-vectors,
    ``d lambda_k / d theta_i = w_{k,i}^H (-g' v_{k,i} - R'(theta_f) (L v_k)_i)``.

    An agent no one pursues (a zero column of L off the diagonal) has ``w_{k,i} = 0`` for every
    mode with ``mu_k`` different from its own diagonal entry: its gain does not matter."""
    n, d = lap.shape[0], dimension
    modes = critical_modes(lap, pair, axis, d)
    g_prime = float(gain_derivative(pair.mu_a, pair.theta_f))
    r_prime = rotation_derivative(pair.theta_f, axis, d)
    out = np.empty((n, 2), dtype=np.complex128)
    for k in range(2):
        v = modes.right[k].reshape(n, d)
        w = modes.left[k].reshape(n, d)
        dv = -g_prime * v - (lap @ v) @ r_prime.T  # row i: -g' v_i - R' (L v)_i
        out[:, k] = np.einsum("ij,ij->i", w.conj(), dv)
    # An exactly zero part comes out as rounding noise (~1e-27): report it as 0.
    tol = ROUNDING_TOL * max(float(np.abs(out).max()), 1e-300)
    re = np.where(np.abs(out.real) <= tol, 0.0, out.real)
    im = np.where(np.abs(out.imag) <= tol, 0.0, out.imag)
    return Sensitivity(eigenvalue=re + 1j * im, rate=re)
