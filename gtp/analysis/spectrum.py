"""Spectrum of -L (paper eq. 8-11): mu_1 = 0, the others with negative real part."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.graph import strongly_connected_components

# Relative tolerances (times the spectral radius). Defective eigenvalues of multiplicity m split
# by about eps^(1/m), hence the loose clustering tolerance.
REAL_SNAP_TOL = 1e-10
REPEAT_TOL = 1e-6


@dataclass(frozen=True)
class Spectrum:
    """Eigenvalues of -L, sorted by (real part descending, imaginary part ascending), with the
    zero eigenvalue exact, conjugate pairs exactly conjugate and near-real ones exactly real.

    ``multiplicity[k]`` counts the eigenvalues within ``REPEAT_TOL * scale`` of ``eigenvalues[k]``.
    """

    eigenvalues: NDArray[np.complex128]
    multiplicity: NDArray[np.int64]
    scale: float

    @property
    def n(self) -> int:
        return int(self.eigenvalues.size)


def _snap(mu: NDArray[np.complex128], scale: float) -> NDArray[np.complex128]:
    mu = mu.copy()
    small_im = np.abs(mu.imag) <= REAL_SNAP_TOL * scale
    mu[small_im] = mu[small_im].real
    mu[int(np.argmin(np.abs(mu)))] = 0.0
    # LAPACK returns conjugate pairs adjacently with mirrored values; make them exactly so.
    upper = np.flatnonzero(mu.imag > 0)
    for k in upper:
        partner = int(np.argmin(np.abs(mu - np.conj(mu[k]))))
        mu[partner] = np.conj(mu[k])
    return mu


def _multiplicities(mu: NDArray[np.complex128], scale: float) -> NDArray[np.int64]:
    order = np.argsort(mu.real)
    sorted_mu = mu[order]
    counts = np.ones(mu.size, dtype=np.int64)
    tol = REPEAT_TOL * scale
    window = np.searchsorted(sorted_mu.real, sorted_mu.real + tol, side="right")
    start = np.searchsorted(sorted_mu.real, sorted_mu.real - tol, side="left")
    for k in range(mu.size):
        near = sorted_mu[start[k]:window[k]]
        counts[order[k]] = int(np.count_nonzero(np.abs(near - sorted_mu[k]) <= tol))
    return counts


def _block_eigenvalues(lap: NDArray[np.float64]) -> NDArray[np.complex128]:
    """Eigenvalues of -L block by block over the strongly connected components: L is block
    triangular in their order, so this is exact, costs sum |C|^3 instead of n^3, and is more
    accurate (a leader-follower tree has singleton blocks: its eigenvalues are the diagonal)."""
    parts = []
    for comp in strongly_connected_components(lap):
        block = -lap[np.ix_(comp, comp)]
        parts.append(block[0].astype(np.complex128) if comp.size == 1 else np.linalg.eigvals(block))
    return np.concatenate(parts).astype(np.complex128)


def spectrum(lap: NDArray[np.float64]) -> Spectrum:
    """Eigenvalues mu_i of -L from the n x n Laplacian alone (never the 3n x 3n system)."""
    mu = _block_eigenvalues(np.asarray(lap, dtype=np.float64))
    scale = max(float(np.abs(mu).max()), 1e-300)
    mu = _snap(mu, scale)
    order = np.lexsort((mu.imag, -mu.real))
    mu = mu[order]
    return Spectrum(eigenvalues=mu, multiplicity=_multiplicities(mu, scale), scale=scale)
