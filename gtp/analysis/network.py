"""The closed-loop network x' = A x (paper eqs. 5, 7, 8, 15)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.rotation import rotations


def gain_from_sin_cos(mu_re: Any, mu_im: Any, sin: Any, cos: Any) -> Any:
    """``Re(mu e^{i theta}) = Re(mu) cos(theta) - Im(mu) sin(theta)`` from the sine and cosine
    (floats or arrays; the RK4 kernel compiles this for one agent, reusing its sin/cos)."""
    return mu_re * cos - mu_im * sin


def gain_for_angle(mu_a: complex | NDArray[np.complex128],
                   theta: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Gain keeping mode a on the imaginary axis: ``g = Re(mu_a e^{i theta})`` (paper eq. 16b);
    the one home of that formula (an array of eigenvalues gives each one's ``Re(mu e^{i theta})``,
    the support function of the spectrum in the direction theta)."""
    angle = np.asarray(theta, dtype=np.float64)
    mu = np.asarray(mu_a)
    gains: NDArray[np.float64] = gain_from_sin_cos(mu.real, mu.imag, np.sin(angle), np.cos(angle))
    return gains


def system_matrix(
    lap: NDArray[np.float64],
    thetas: NDArray[np.float64],
    gains: NDArray[np.float64],
    axis: NDArray[np.float64],
    dimension: int,
) -> NDArray[np.float64]:
    """``A`` with per-agent gains: block (i, j) is ``-g_i delta_ij I - L_ij R(theta_i)``.

    With equal gains this is ``A = -g_f I - L (x) R(theta_f)`` (paper eq. 8).
    """
    n, d = lap.shape[0], dimension
    rot = rotations(np.asarray(thetas, dtype=np.float64), axis, d)  # (n, d, d)
    blocks = -lap[:, :, None, None] * rot[:, None, :, :]  # (i, j, d, d)
    a = blocks.transpose(0, 2, 1, 3).reshape(n * d, n * d)
    a[np.diag_indices(n * d)] -= np.repeat(np.asarray(gains, dtype=np.float64), d)
    return a


@dataclass(frozen=True)
class Network:
    """A validated design's network: Laplacian L (n x n), unit rotation axis, dimension 2 or 3."""

    laplacian: NDArray[np.float64]
    axis: NDArray[np.float64]
    dimension: int

    @property
    def n(self) -> int:
        return int(self.laplacian.shape[0])

    def system_matrix(self, thetas: NDArray[np.float64], gains: NDArray[np.float64]
                      ) -> NDArray[np.float64]:
        """A for per-agent angles and gains (see :func:`system_matrix`)."""
        return system_matrix(self.laplacian, thetas, gains, self.axis, self.dimension)

    def uncertain_system_matrix(self, mu_a: complex, theta_f: float,
                                delta_theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """``A(theta_f + dtheta)`` of paper eq. 16: agent i turns by ``theta_i = theta_f +
        dtheta_i`` with the gain ``g_i = Re(mu_a e^{i theta_i})`` that goes with it (eq. 16b)."""
        thetas = theta_f + np.asarray(delta_theta, dtype=np.float64)
        return self.system_matrix(thetas, gain_for_angle(mu_a, thetas))
