"""Rotations R(theta) about a fixed axis (paper eq. 6) and their eigenvectors."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gtp.errors import InvalidDesign


def unit_axis(axis: NDArray[np.float64] | list[float]) -> NDArray[np.float64]:
    """Normalise the rotation axis: ``a / |a|``, computed as ``b / |b|`` with ``b = a / max|a_i|``
    so that neither the norm of a huge axis overflows nor a tiny one underflows. A zero or
    non-finite axis is rejected."""
    a = np.asarray(axis, dtype=np.float64)
    if a.shape != (3,):
        raise InvalidDesign("axis", f"must have 3 components, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise InvalidDesign("axis", "components must be finite numbers")
    scale = float(np.abs(a).max())
    if scale == 0.0:
        raise InvalidDesign("axis", "must not be the zero vector")
    b = a / scale
    return b / float(np.linalg.norm(b))


def cross_matrix(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """K with ``K v = axis x v``."""
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation(theta: float, axis: NDArray[np.float64], dimension: int) -> NDArray[np.float64]:
    """Proper rotation by ``theta``: Rodrigues ``I + sin(t) K + (1 - cos(t)) K^2`` in 3-D
    (paper eq. 6), the planar rotation in 2-D (axis ignored)."""
    c, s = np.cos(theta), np.sin(theta)
    if dimension == 2:
        return np.array([[c, -s], [s, c]])
    k = cross_matrix(axis)
    rot: NDArray[np.float64] = np.eye(3) + s * k + (1.0 - c) * (k @ k)
    return rot


def rotations(thetas: NDArray[np.float64], axis: NDArray[np.float64], dimension: int
              ) -> NDArray[np.float64]:
    """Stack of ``rotation(theta_i)``, shape (n, d, d)."""
    c, s = np.cos(thetas)[:, None, None], np.sin(thetas)[:, None, None]
    if dimension == 2:
        eye, k = np.eye(2), np.array([[0.0, -1.0], [1.0, 0.0]])
        planar: NDArray[np.float64] = c * eye + s * k
        return planar
    k = cross_matrix(axis)
    rots: NDArray[np.float64] = np.eye(3) + s * k + (1.0 - c) * (k @ k)
    return rots


def rotation_eigenvector(axis: NDArray[np.float64], dimension: int) -> NDArray[np.complex128]:
    """Unit eigenvector r of R(theta) for eigenvalue e^{+i theta} (any theta):
    ``(e1 - i e2) / sqrt 2`` with (e1, e2, axis) a right-handed orthonormal frame. R is normal,
    so r is also its left eigenvector."""
    r: NDArray[np.complex128]  # np.sqrt of a float is typed Any
    if dimension == 2:
        r = np.array([1.0, -1.0j]) / np.sqrt(2.0)
        return r
    k = cross_matrix(axis)  # k @ v = axis x v (np.cross is slow on 3-vectors)
    e1 = k[:, int(np.argmin(np.abs(axis)))]  # axis x (the basis vector least aligned with it)
    e1 = e1 / np.linalg.norm(e1)
    e2 = k @ e1
    r = (e1 - 1.0j * e2) / np.sqrt(2.0)
    return r


def pattern_plane(axis: NDArray[np.float64], dimension: int) -> NDArray[np.float64]:
    """Orthonormal basis (2, d) of the plane the steady pattern turns in (orthogonal to the axis):
    ``sqrt 2 [Re r, -Im r]`` for the rotation eigenvector ``r = (e1 - i e2) / sqrt 2``."""
    r = rotation_eigenvector(axis, dimension)
    basis: NDArray[np.float64] = np.sqrt(2.0) * np.array([r.real, -r.imag])
    return basis
