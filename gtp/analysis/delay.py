"""Characteristic roots of the delayed formation (SPEC section 10).

Two delay models (agent i hears neighbour j ``h_ij`` late):

- ``"neighbours"``: ``p_i' = -g p_i - R(theta) (d_i p_i(t) - sum_j a_ij p_j(t - h_ij))``;
- ``"relative"``: ``p_i' = -g p_i - R(theta) sum_j a_ij (p_i(t - h_ij) - p_j(t - h_ij))``, which
  for a uniform delay is ``p_i' = -g p_i - R(theta) sum_j L_ij p_j(t - h)``.

**Block split.** Every R(theta) has the eigenvector r (eigenvalue ``rho = e^{i theta}``), and in 3-D
the axis (eigenvalue 1), whatever the delays, so ``C^n (x) r`` and, in 3-D, ``R^n (x) axis`` are
invariant and the dn-dimensional delay equation splits exactly into n x n blocks
(see shared/notes/mode-block-certificate.md for the undelayed split). The conjugate block
``C^n (x) conj(r)`` has the conjugate roots. A block with ``rho`` (``e^{i theta}``: the plane
block; 1: the axis block) has the characteristic matrix

    ``Delta(s) = (s + g) I + rho (diag(dd(s)) - A o E(s))``,   ``E_ij(s) = e^{-s h_ij}``,

with ``dd = d`` (neighbours: own position at once) or ``dd = (A o E(s)) 1`` (relative). Its roots
are the characteristic roots of the block; for a uniform delay h it is the delay equation
``x' = L0 x(t) + L1 x(t - h)`` with ``L0 = -g I - rho D, L1 = rho A`` (neighbours) or
``L0 = -g I, L1 = -rho L`` (relative).

**Relative model, uniform delay: exact per mode.** ``L`` diagonalises both terms, so each eigenvalue
mu_k of -L gives the scalar equation ``s + g = mu_k rho e^{-s h}``. With ``w = (s + g) h`` it reads
``w e^w = z``, ``z = mu_k rho h e^{g h}``, so ``s = -g + W_m(z) / h`` over the branches m of
Lambert W. Rightmost branch: taking moduli, ``|w| e^{Re w} = |z|``, i.e. ``Re w = ln|z| - ln|w|``
exactly; the branch m (|m| >= 2) takes values with ``|Im w| > 2 (|m| - 1) pi`` (Corless et al.
1996, the branch cuts), so ``Re W_m(z) < ln|z| - ln(2 (|m| - 1) pi)``. :func:`lambert_rightmost`
walks m = 0, +-1, +-2, ... and stops when that bound falls below the best root found: the answer
is the rightmost root over *all* branches, not an assumption about which. For real z the
principal branch is the rightmost (Shinozaki and Mori 2006); for complex z a brute search found
it rightmost too (200 000 random arguments over |m| <= 4, and the tests over |m| <= 60), but that
is an observation, so the walk stays: it usually stops after m = 1 or 2.

**First order.** For a simple root s of Delta with right and left null vectors v, w,
``ds/dp = -(w^H dDelta/dp v) / (w^H Delta'(s) v)`` (implicit differentiation of
``Delta(s(p), p) v(p) = 0``). At ``h = 0`` (``Delta' = I``) with a uniform delay,
``dDelta/dh = s rho (dd_h) `` gives, for the critical root ``s = i omega`` of mode k:

- relative: ``ds/dh = -(i omega + g) i omega``, ``Re = omega^2 > 0``;
- neighbours: ``ds/dh = -i omega rho (w^H A v) / (w^H v) = -(i omega + g) i omega
  - i omega rho delta_k``, ``delta_k = (w^H D v) / (w^H v)`` the mode's effective in-degree:
  ``Re = omega^2 + omega Im(rho delta_k)``, whose sign depends on theta.

**Roots by collocation.** The infinitesimal generator of the delay equation, discretised on the
Chebyshev points ``theta_j = h (cos(j pi / N) - 1) / 2`` of [-h, 0] (Breda, Maset and Vermiglio
2005), is the n (N + 1) matrix with block row 0 ``[L0, 0, ..., 0, L1]`` (the equation at
theta = 0) and block rows j >= 1 ``(2 / h) D_N[j, :] (x) I`` (d/dtheta, D_N the Chebyshev
differentiation matrix). Its eigenvalues converge spectrally in N to the characteristic roots
nearest the origin; every root with ``Re s >= -c`` satisfies (row of v with the largest entry)
``|s + g + rho d_i| <= d_i e^{c h}`` (neighbours) or ``|s + g| <= |mu|_max e^{c h}``
(relative), so the roots that matter are bounded and N is chosen from ``h`` times that bound.
Each eigenvalue is then refined by Newton on ``Delta(s) v = 0, c^H v = 1`` (bordered, quadratic):
the refined roots are exact characteristic roots to rounding, whatever N.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gtp.errors import InvalidDesign

DelayModel = Literal["neighbours", "relative"]
MODELS: tuple[DelayModel, ...] = ("neighbours", "relative")
MAX_DELAY = 100.0  # s: the largest delay the document takes and the margin search looks at
# scipy is imported inside the functions: the design document's schema imports this module for
# MAX_DELAY, and every command validates a document (scipy.linalg costs ~0.3 s to import).
NEWTON_TOL = 1e-14  # relative step at which Newton on Delta stops
NEWTON_ITERATIONS = 40
MIN_NODES = 6
MAX_NODES = 60
NODES_PER_RADIUS = 1.5  # Chebyshev nodes per unit of (root radius x h)

Delays = float | NDArray[np.float64]  # a uniform h or per-edge h_ij (n x n, read where a_ij > 0)


@dataclass(frozen=True)
class DelayBlock:
    """One invariant n x n block of the delayed network (module docstring): ``rho = e^{i theta}``
    for the plane block, 1 for the axis block (3-D); ``modes`` are the eigenvalues mu_k of -L."""

    name: Literal["plane", "axis"]
    model: DelayModel
    rho: complex
    gain: float
    adjacency: NDArray[np.float64]
    degree: NDArray[np.float64]
    modes: NDArray[np.complex128]

    @property
    def n(self) -> int:
        return int(self.degree.size)

    def delayed(self, s: complex, delays: Delays) -> NDArray[np.complex128]:
        """``A o E(s)``, ``E_ij = e^{-s h_ij}``."""
        factor = np.exp(-s * np.asarray(delays, dtype=np.float64))
        out: NDArray[np.complex128] = self.adjacency * factor.astype(np.complex128)
        return out

    def matrix(self, s: complex, delays: Delays) -> NDArray[np.complex128]:
        """``Delta(s) = (s + g) I + rho (diag(dd) - A o E(s))``."""
        ae = self.delayed(s, delays)
        dd = self.degree if self.model == "neighbours" else ae.sum(axis=1)
        out = -self.rho * ae
        out[np.diag_indices(self.n)] += s + self.gain + self.rho * dd
        return out

    def s_derivative(self, s: complex, delays: Delays) -> NDArray[np.complex128]:
        """``Delta'(s) = I + rho (diag(dd') + H o A o E(s))``."""
        h = np.asarray(delays, dtype=np.float64)
        dae = -h * self.delayed(s, delays)
        out = -self.rho * dae
        if self.model == "relative":
            out[np.diag_indices(self.n)] += self.rho * dae.sum(axis=1)
        out[np.diag_indices(self.n)] += 1.0
        return out

    def theta_derivative(self, s: complex, delays: Delays) -> NDArray[np.complex128]:
        """``dDelta/dtheta = i rho (diag(dd) - A o E)`` (plane block; the axis block has none)."""
        if self.name == "axis":
            return np.zeros((self.n, self.n), dtype=np.complex128)
        ae = self.delayed(s, delays)
        dd = self.degree if self.model == "neighbours" else ae.sum(axis=1)
        out = -1j * self.rho * ae
        out[np.diag_indices(self.n)] += 1j * self.rho * dd
        return out

    def edge_rates(self, s: complex, delays: Delays, v: NDArray[np.complex128],
                   w: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """``ds/dh_ij`` (n x n, zero off the edges) for the simple root s with null vectors v, w:
        ``dDelta/dh_ij = rho s (A o E)_ij (e_i e_j^T - [relative] e_i e_i^T)``."""
        ae = self.delayed(s, delays)
        rows = np.conj(w)[:, None] * ae
        cols = v[None, :] - (v[:, None] if self.model == "relative" else 0.0)
        denom = np.vdot(w, self.s_derivative(s, delays) @ v)
        out: NDArray[np.complex128] = -self.rho * s * rows * cols / denom
        return out

    def generator_terms(self) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """(L0, L1) of ``x' = L0 x(t) + L1 x(t - h)`` for a uniform delay."""
        eye = np.eye(self.n, dtype=np.complex128)
        a = self.adjacency.astype(np.complex128)
        if self.model == "neighbours":
            return -self.gain * eye - self.rho * np.diag(self.degree), self.rho * a
        return -self.gain * eye, -self.rho * (np.diag(self.degree) - a)

    def root_radius(self, h: float, reach: float) -> float:
        """Bound on |s| for every root with ``Re s >= -reach`` (module docstring)."""
        growth = math.exp(min(reach * h, 50.0))
        if self.model == "neighbours":
            return float(self.gain + 2.0 * self.degree.max(initial=0.0) * growth)
        return float(self.gain + np.abs(self.modes).max(initial=0.0) * growth)


def delay_blocks(laplacian: NDArray[np.float64], modes: NDArray[np.complex128], theta: float,
                 gain: float, dimension: int, model: DelayModel) -> tuple[DelayBlock, ...]:
    """The plane block (rho = e^{i theta}) and, in 3-D, the axis block (rho = 1)."""
    if model not in MODELS:
        raise InvalidDesign("delay.model", f"must be one of {', '.join(MODELS)}, got {model!r}")
    lap = np.asarray(laplacian, dtype=np.float64)
    adjacency = -lap.copy()
    np.fill_diagonal(adjacency, 0.0)
    degree = np.diag(lap).copy()
    plane = DelayBlock("plane", model, complex(np.exp(1j * theta)), gain, adjacency, degree,
                       modes)
    if dimension == 2:
        return (plane,)
    return plane, DelayBlock("axis", model, 1.0 + 0.0j, gain, adjacency, degree, modes)


# ---------------------------------------------------------------- relative model: Lambert W

@dataclass(frozen=True)
class LambertRoots:
    """Rightmost root of ``s + g = nu_k e^{-s h}`` per mode k and the branch m it came from."""

    roots: NDArray[np.complex128]
    branches: NDArray[np.int64]


def lambert_rightmost(nu: NDArray[np.complex128], gain: float, h: float, first: int = 0
                      ) -> LambertRoots:
    """Rightmost root over the Lambert W branches ``|m| >= first`` of ``s + g = nu e^{-s h}``
    for each nu: ``s = -g + W_m(nu h e^{g h}) / h``; ``nu = 0`` gives ``s = -g`` and ``h = 0``
    gives ``s = nu - g`` (the principal branch; ``first = 1`` then has no root: -inf). The walk
    over branches stops at the bound of the module docstring."""
    from scipy.special import lambertw

    nu = np.asarray(nu, dtype=np.complex128)
    if h == 0.0:
        if first > 0:
            return LambertRoots(np.full(nu.size, -np.inf, dtype=np.complex128),
                                np.zeros(nu.size, dtype=np.int64))
        return LambertRoots(nu - gain, np.zeros(nu.size, dtype=np.int64))
    z = nu * h * math.exp(gain * h)
    live = z != 0
    best = np.full(nu.size, -np.inf, dtype=np.complex128)
    branch = np.zeros(nu.size, dtype=np.int64)
    if first == 0:
        best[~live] = 0.0
    log_z = np.full(nu.size, -np.inf)
    log_z[live] = np.log(np.abs(z[live]))
    m = first
    while True:
        for k in ((0,) if m == 0 else (m, -m)):
            if m >= 2:
                live &= log_z - math.log(2.0 * (m - 1) * math.pi) > best.real
            if not np.any(live):
                break
            w = lambertw(z[live], k)
            better = w.real > best.real[live]
            idx = np.flatnonzero(live)[better]
            best[idx] = w[better]
            branch[idx] = k
        if not np.any(live):
            break
        m += 1
    roots: NDArray[np.complex128] = -gain + best / h
    return LambertRoots(roots, branch)


def relative_slope(omega: float, gain: float) -> complex:
    """``ds/dh = -(i omega + g) i omega`` at h = 0 (relative model, root ``i omega``)."""
    return -(1j * omega + gain) * 1j * omega


# ---------------------------------------------------------------- Newton on Delta

@dataclass(frozen=True)
class RefinedRoot:
    """A characteristic root with unit right null vector v and left null vector w of Delta(s)."""

    value: complex
    right: NDArray[np.complex128]
    left: NDArray[np.complex128]
    converged: bool
    iterations: int


def refine_root(block: DelayBlock, delays: Delays, s0: complex,
                v0: NDArray[np.complex128]) -> RefinedRoot:
    """Newton on ``Delta(s) v = 0, c^H v = 1`` (c = v0 / |v0|^2) in its inverse-iteration form
    (Ruhe 1973; the bordered Newton step solved by one LU of Delta(s)):
    ``x = Delta(s)^{-1} Delta'(s) v``, ``s <- s - 1 / (c^H x)``, ``v <- x / (c^H x)``. The last
    LU also gives the left null vector ``w`` (one inverse iteration with ``Delta(s)^H``)."""
    import scipy.linalg

    c = v0 / np.vdot(v0, v0)
    v, s = v0.astype(np.complex128), complex(s0)
    converged, it = False, 0
    w = v
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)  # singular at the root
        for it in range(1, NEWTON_ITERATIONS + 1):  # noqa: B007 (it is reported)
            lu = scipy.linalg.lu_factor(block.matrix(s, delays), check_finite=False)
            x = scipy.linalg.lu_solve(lu, block.s_derivative(s, delays) @ v, check_finite=False)
            w = scipy.linalg.lu_solve(lu, c, trans=2, check_finite=False)
            scale = np.vdot(c, x)
            if not (np.all(np.isfinite(x)) and np.isfinite(scale)) or scale == 0:
                converged = bool(np.isfinite(scale) or np.linalg.norm(
                    block.matrix(s, delays) @ v) <= 1e-13 * max(1.0, abs(s)))
                break
            step = -1.0 / scale
            v, s = x / scale, s + complex(step)
            if abs(step) <= NEWTON_TOL * max(1.0, abs(s)):
                converged = True
                break
    v = v / np.linalg.norm(v)
    if not np.all(np.isfinite(w)) or not np.any(w):
        w = null_vector(block.matrix(s, delays), v, left=True)
    return RefinedRoot(s, v, w / np.linalg.norm(w), converged, it)


def null_vector(delta: NDArray[np.complex128], guess: NDArray[np.complex128],
                left: bool = False) -> NDArray[np.complex128]:
    """Unit ``v`` with ``Delta v = 0`` (or ``w^H Delta = 0`` when ``left``): see
    :func:`null_vectors`."""
    right_vec, left_vec = null_vectors(delta, guess)
    return left_vec if left else right_vec


def null_vectors(delta: NDArray[np.complex128], guess: NDArray[np.complex128]
                 ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Unit right and left null vectors of a matrix singular to rounding, by two inverse
    iterations each from one LU (a relative shift of 1e-13 keeps the LU finite)."""
    import scipy.linalg

    shift = 1e-13 * max(float(np.abs(delta).max()), 1e-300)
    lu = scipy.linalg.lu_factor(delta + shift * np.eye(delta.shape[0]), check_finite=False)
    out = []
    for trans in (0, 2):
        x = guess
        for _ in range(2):
            x = scipy.linalg.lu_solve(lu, x, trans=trans, check_finite=False)
            x = x / np.linalg.norm(x)
        out.append(x)
    return out[0], out[1]


def root_rate(block: DelayBlock, delays: Delays, root: RefinedRoot,
              d_delta: NDArray[np.complex128]) -> complex:
    """``ds/dp = -(w^H dDelta/dp v) / (w^H Delta'(s) v)`` for a parameter p."""
    v, w = root.right, root.left
    num = np.vdot(w, d_delta @ v)
    return complex(-num / np.vdot(w, block.s_derivative(root.value, delays) @ v))


def uniform_delay_derivative(block: DelayBlock, s: complex, h: float) -> NDArray[np.complex128]:
    """``dDelta/dh`` for a uniform delay: ``rho s (A o E) - [relative] rho s diag((A o E) 1)``."""
    ae = block.delayed(s, h)
    out = block.rho * s * ae
    if block.model == "relative":
        out[np.diag_indices(block.n)] -= block.rho * s * ae.sum(axis=1)
    return out


def delay_slope(block: DelayBlock, root: RefinedRoot, h: float = 0.0) -> complex:
    """``ds/dh`` of a simple root of a uniform-delay block (implicit differentiation)."""
    return root_rate(block, h, root, uniform_delay_derivative(block, root.value, h))


# ---------------------------------------------------------------- collocation of the generator

def chebyshev(nodes: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points ``cos(j pi / N)``, j = 0..N, and the differentiation matrix (Trefethen, cheb)."""
    if nodes == 0:
        return np.array([1.0]), np.zeros((1, 1))
    x = np.cos(np.pi * np.arange(nodes + 1) / nodes)
    c = np.ones(nodes + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(nodes + 1)
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(nodes + 1))
    d -= np.diag(d.sum(axis=1))
    return x, d


def collocation_nodes(block: DelayBlock, h: float, reach: float) -> int:
    """N from the root radius times h (module docstring), within [MIN_NODES, MAX_NODES]."""
    wanted = MIN_NODES + NODES_PER_RADIUS * block.root_radius(h, reach) * h
    return int(min(MAX_NODES, math.ceil(wanted)))


def generator_matrix(block: DelayBlock, h: float, nodes: int) -> NDArray[np.complex128]:
    """The n (N + 1) Chebyshev discretisation of the delay equation's generator (Breda, Maset,
    Vermiglio): block row 0 ``[L0, 0, ..., L1]``, rows j >= 1 ``(2 / h) D_N[j, :] (x) I``."""
    if h <= 0.0:
        raise InvalidDesign("h", "the generator needs a positive delay")
    n = block.n
    l0, l1 = block.generator_terms()
    _, diff = chebyshev(nodes)
    g = np.zeros((n * (nodes + 1), n * (nodes + 1)), dtype=np.complex128)
    g[:n, :n] = l0
    g[:n, n * nodes:] += l1
    g[n:, :] = np.kron((2.0 / h) * diff[1:, :], np.eye(n))
    return g


@dataclass(frozen=True)
class CollocatedRoots:
    """The ``count`` rightmost eigenvalues of the generator (descending real part) with the
    theta = 0 part of their eigenvectors (Newton's starting vectors) and the N used."""

    values: NDArray[np.complex128]
    vectors: NDArray[np.complex128]  # (count, n)
    nodes: int


def collocated_roots(block: DelayBlock, h: float, count: int, nodes: int) -> CollocatedRoots:
    """Rightmost ``count`` generator eigenvalues (dense eigendecomposition)."""
    import scipy.linalg

    values, vectors = scipy.linalg.eig(generator_matrix(block, h, nodes), check_finite=False)
    finite = np.isfinite(values)
    values, vectors = values[finite], vectors[:, finite]
    order = np.argsort(-values.real)[:count]
    return CollocatedRoots(values[order].astype(np.complex128),
                           vectors[:block.n, order].T.astype(np.complex128), nodes)
