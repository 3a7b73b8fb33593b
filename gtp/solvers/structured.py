"""Structured certified growth bound in modal coordinates: O(n^3), valid for time-varying errors.

``z' = M(dtheta(t)) z`` with ``M(dtheta) = M0 + E(dtheta)``,
``E(dtheta) = sum_i e_i [(cos dtheta_i - 1) m_i + sin dtheta_i n_i]`` (m_i, n_i rows i of M0, N0;
see :mod:`gtp.analysis.sensitivity`). M0 = -g_f I - e^{i theta_f} L has L's eigenvectors V, so in
``w = W z`` (W = V^{-1}) the nominal is diagonal: the two critical modes ``i omega_a, i omega_b``
and n - 2 decaying ones. The Lyapunov function is ``z^H P z = |T w_c|^2 + sum_j d_j |w_j|^2``
with ``T = [[1, c], [0, sqrt(rho)]]`` on the critical pair (:class:`CriticalTransform`) and
per-mode weights d_j on the others: in ``y = (T w_c, d_j^{1/2} w_j)`` the growth rate is the
logarithmic norm ``max_{|y| = 1} y^H H(dtheta) y``, H the Hermitian part of the modal M(dtheta)
in y, for every dtheta(t) in the box. It is bounded by

- the critical node ``gamma_c``: the exact maximum over unit ``u in C^2`` and the box of
  ``u^H H_cc u``. For fixed u the agents separate: agent i adds
  ``g(p_i, q_i, eps_i) = max_{|d| <= eps_i} (cos d - 1) p_i + sin d q_i``, with p_i, q_i affine in
  the Bloch vector m of u (``u u^H = (I + m . sigma) / 2``). g is convex in (p, q) (a maximum of
  linear functions), so the sum is convex in m and its maximum over the sphere is at most its
  maximum over the corners of simplices covering the ball (:mod:`gtp.solvers.sphere`, refined
  where the maximum is): rigorous, with no Lipschitz slack;
- each other mode j: ``Re F0_jj + sum_i g(Re(W_ji M0V_ij), Re(W_ji N0V_ij), eps_i)`` (exact);
- the couplings: ``|H_jl| <= (sqrt(d_j/d_l) B_jl + sqrt(d_l/d_j) B_lj) / 2`` with
  ``B = |W| diag(1 - cos eps) |M0 V| + |W| diag(sin eps) |N0 V|`` (each entry's exact maximum
  over the box) plus the rounding residual of W M0 V; the critical node's coupling to j is the
  2-norm of its two entries.

Then for unit y, ``y^H H y <= v^T N v <= lambda_max(N)`` with ``v = (|y_c|, |y_j|...)`` and N the
symmetric comparison matrix (Schur complement form: the coupling enters at second order in eps,
divided by each mode's own decay rate). rho is searched on a log grid around
``(|W_a| / |W_b|)^2`` (far from 1 when a critical mode is nearly parallel to another mode), then
(rho, c) by Nelder-Mead on the critical node's bound, which is exact for every T. The node
weights (d_j, and kappa for the fast block) are the D-scales of the comparison matrix: N is the
symmetric part of ``D M D^{-1}`` for a Metzler matrix M of unweighted couplings, and the Perron
vectors of M give the D that makes lambda_max(N) the Perron root of M, the least any diagonal
scaling reaches (the balance of each mode's coupling to the critical pair, with a kappa grid, is
kept as a second candidate; the smaller wins). The number reported is ``lambda_max(N)`` from
one final symmetric eigenvalue problem, plus a relative rounding margin.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.linalg import solve_continuous_lyapunov

from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair
from gtp.analysis.sensitivity import nominal_blocks, sine_reach
from gtp.solvers.scalar import nelder_mead
from gtp.solvers.sphere import ball_maximum

# Fibonacci grids on the Bloch sphere on which the search compares rho, T, the block split
# (SEARCH_COARSE points) and the node weights (SEARCH_FINE), each divided by its hull's inradius
# as qhull computes it, times 1 + 1e-12: the scales these values had when they were the bound
# itself, kept so that the search takes the same steps and hands the Riccati bound the same
# Lyapunov matrix (its alternation is sensitive to its start: 1e-9 on the node's value moved
# its rate by up to 50 % on the corpus). Tests recompute them with qhull. Nothing certified
# rests on them: the node's bound reported is critical_gamma's.
SEARCH_COARSE, SEARCH_FINE = 400, 4000
SEARCH_INRADIUS = {SEARCH_COARSE: 0.990707809067895, SEARCH_FINE: 0.9990697778296806}
RHO_GRID = np.logspace(-3.0, 3.0, 13)
RHO_REFINE = 9  # points of the local refinement around the best grid rho
WEIGHT_RANGE = 1e6  # per-mode weights d_j are kept within [1/WEIGHT_RANGE, WEIGHT_RANGE]
ROUNDING = 1e-10  # relative margin added to the reported bound (floating-point error)


def fibonacci_grid(points: int) -> NDArray[np.float64]:
    """``points`` unit vectors spread evenly over the sphere (a Fibonacci spiral)."""
    k = np.arange(points) + 0.5
    z = 1.0 - 2.0 * k / points
    phi = math.pi * (1.0 + math.sqrt(5.0)) * k
    rad = np.sqrt(1.0 - z * z)
    grid: NDArray[np.float64] = np.column_stack([rad * np.cos(phi), rad * np.sin(phi), z])
    return grid


@lru_cache(maxsize=2)
def _search_rows(points: int) -> NDArray[np.float64]:
    """(K, 4) rows ``[1, m]`` of a search grid's points m (scaled: see SEARCH_INRADIUS)."""
    grid = fibonacci_grid(points) / SEARCH_INRADIUS[points] * (1.0 + 1e-12)
    rows: NDArray[np.float64] = np.column_stack([np.ones(len(grid)), grid])
    return rows


def arc_gain(p: NDArray[np.float64], q: NDArray[np.float64], eps: NDArray[np.float64]
             ) -> NDArray[np.float64]:
    """``max_{|d| <= eps} (cos d - 1) p + sin d q`` elementwise: ``R cos(d - phi) - p`` with
    ``(p, q) = R (cos phi, sin phi)`` peaks at d = phi when ``|phi| <= eps``, else at
    d = sign(q) eps. ``eps`` broadcasts against p and q (per agent: its trigonometry once)."""
    aq = np.abs(q)
    value: NDArray[np.float64] = (np.cos(eps) - 1.0) * p + np.sin(eps) * aq
    if np.all(eps < math.pi / 2):  # |phi| <= eps  <=>  p > 0 and |q| <= p tan(eps)
        inside = (p > 0) & (aq <= p * np.tan(eps))
    else:
        inside = np.abs(np.arctan2(q, p)) <= eps
    if inside.any():
        pi, qi = p[inside], q[inside]
        radius_plus_p = np.hypot(pi, qi) + pi  # 0 only where p = q = 0 (a zero entry)
        value[inside] = np.divide(qi * qi, radius_plus_p, out=np.zeros_like(qi),
                                  where=radius_plus_p > 0)  # R - p without cancellation
    return value


def _bloch(h: NDArray[np.complex128]) -> NDArray[np.float64]:
    """(h0, hx, hy, hz) with ``u^H Herm(h) u = h0 + (hx, hy, hz) . m`` for 2 x 2 h (last axes)."""
    herm12 = (h[..., 0, 1] + np.conj(h[..., 1, 0])) / 2.0
    d11, d22 = h[..., 0, 0].real, h[..., 1, 1].real
    return np.stack([(d11 + d22) / 2.0, herm12.real, -herm12.imag, (d11 - d22) / 2.0], axis=-1)


@dataclass(frozen=True)
class StructuredBound:
    """``circular`` bounds the growth of ``z' = M(dtheta(t)) z``; ``critical`` is the critical
    node's own bound (the limit of ``circular`` as the couplings vanish); the other fields define
    the Lyapunov function (:func:`lyapunov_matrix`)."""

    circular: float
    critical: float
    rho: float
    slow: int  # stable modes kept as their own nodes (the others form the fast block)
    weights: NDArray[np.float64]  # d_j of those modes
    kappa: float  # weight of the fast block
    coupling: complex = 0j  # c of the critical transform (see :class:`CriticalTransform`)


@dataclass(frozen=True)
class CriticalTransform:
    """``y_c = T w_c`` on the critical pair, ``T = [[1, c], [0, sqrt(rho)]]``: rho weighs mode b
    against mode a, c mixes b into a (it can absorb the part of the a-b coupling that the box's
    worst corner shares with the modes' own shifts; c = 0 is the diagonal weighting)."""

    rho: float
    coupling: complex = 0j

    @cached_property
    def matrix(self) -> NDArray[np.complex128]:
        return np.array([[1.0, self.coupling], [0.0, math.sqrt(self.rho)]], dtype=np.complex128)

    @cached_property
    def inverse(self) -> NDArray[np.complex128]:
        sr = math.sqrt(self.rho)
        return np.array([[1.0, -self.coupling / sr], [0.0, 1.0 / sr]], dtype=np.complex128)

    @cached_property
    def spread(self) -> float:
        """max(1, ||T||, ||T^{-1}||): how much T can enlarge a rounding residual."""
        return max(1.0, float(np.linalg.norm(self.matrix, 2)),
                   float(np.linalg.norm(self.inverse, 2)))


class ModalSplit:
    """The eps-independent part: eigenvectors of M0 and the products the bounds need."""

    def __init__(self, network: Network, pair: Pair) -> None:
        self.network, self.pair = network, pair
        self._fast: dict[int, FastBlock] = {}

    @cached_property
    def basis(self) -> tuple[NDArray[np.complex128], NDArray[np.complex128],
                              NDArray[np.complex128], NDArray[np.complex128],
                              NDArray[np.complex128]]:
        lap = self.network.laplacian
        m0, n0 = nominal_blocks(lap, self.pair)
        _, v = np.linalg.eig(lap)
        v = v.astype(np.complex128)
        w = np.linalg.inv(v)
        mv, nv = m0 @ v, n0 @ v
        return v, w, mv, nv, w @ mv

    @cached_property
    def critical(self) -> tuple[int, int]:
        """Indices of the modes i omega_a, i omega_b among the diagonal of W M0 V."""
        lam = np.diag(self.basis[4])
        a = int(np.argmin(np.abs(lam - 1j * self.pair.omega_a)))
        rest = np.abs(lam - 1j * self.pair.omega_b)
        rest[a] = np.inf
        return a, int(np.argmin(rest))

    @cached_property
    def nominal(self) -> NDArray[np.complex128]:
        """``F0 = W M0 V``: diagonal up to rounding."""
        return self.basis[4]

    @cached_property
    def _uniform(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``|W| |M0 V|`` and ``|W| |N0 V|`` for a uniform bound (then B is a combination)."""
        _, w, mv, nv, _ = self.basis
        aw = np.abs(w)
        return aw @ np.abs(mv), aw @ np.abs(nv)

    @cached_property
    def stable_order(self) -> NDArray[np.intp]:
        """The non-critical modes, slowest decay first."""
        rest = np.setdiff1d(np.arange(self.network.n), list(self.critical))
        return rest[np.argsort(-self.nominal.diagonal().real[rest], kind="stable")]

    def fast_block(self, k: int) -> FastBlock:
        """The stable modes after the k slowest, in ``y_f = C X z`` (see :class:`FastBlock`)."""
        if k not in self._fast:
            self._fast[k] = _fast_block(self, k)
        return self._fast[k]

    @cached_property
    def residual(self) -> NDArray[np.float64]:
        res = np.abs(self.nominal)
        np.fill_diagonal(res, 0.0)
        return res

    @cached_property
    def diagonal_terms(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``Re(W_ji (M0 V)_ij)`` and ``Re(W_ji (N0 V)_ij)``, indexed [j, i]."""
        _, w, mv, nv, _ = self.basis
        return (w * mv.T).real, (w * nv.T).real

    def couplings(self, eps: NDArray[np.float64]) -> NDArray[np.float64]:
        """B: entrywise maxima of |E_jl| over the box, plus the nominal's rounding residual."""
        if np.all(eps == eps[0]):
            cos_part, sin_part = self._uniform
            b = (1.0 - math.cos(eps[0])) * cos_part + float(sine_reach(eps[0])) * sin_part
        else:
            _, w, mv, nv, _ = self.basis
            aw = np.abs(w)
            b = (aw * (1.0 - np.cos(eps))) @ np.abs(mv) + (aw * sine_reach(eps)) @ np.abs(nv)
        return b + self.residual

    @cached_property
    def rho_centre(self) -> float:
        """``(|W_a| / |W_b|)^2``: the rho that gives both critical rows the same size (far from
        1 where one critical mode is nearly parallel to another mode)."""
        _, w, _, _, _ = self.basis
        a, b = self.critical
        return float((np.linalg.norm(w[a]) / np.linalg.norm(w[b])) ** 2)

    @cached_property
    def _critical_parts(self) -> tuple[NDArray[np.complex128], NDArray[np.complex128],
                                       NDArray[np.complex128], NDArray[np.complex128]]:
        """``W[c, :]``, ``(M0 V)[:, c]``, ``(N0 V)[:, c]``, ``F0[c, c]`` (c the critical pair)."""
        _, w, mv, nv, f0 = self.basis
        c = list(self.critical)
        return w[c, :], mv[:, c], nv[:, c], f0[np.ix_(c, c)]

    def critical_terms(self, t: CriticalTransform) -> tuple[NDArray[np.float64],
                                                            NDArray[np.float64],
                                                            NDArray[np.float64]]:
        """Bloch coefficients of the critical block in ``y_c = T w_c``: nominal (4,), per-agent
        cos directions (n, 4) and sin directions (n, 4)."""
        w_c, mv_c, nv_c, f0_cc = self._critical_parts
        alpha = (t.matrix @ w_c).T  # (n, 2): T W[c, i]
        beta = mv_c @ t.inverse  # (n, 2): (M0 V)[i, c] T^{-1}
        eta = nv_c @ t.inverse
        nominal = t.matrix @ f0_cc @ t.inverse
        return (_bloch(nominal), _bloch(alpha[:, :, None] * beta[:, None, :]),
                _bloch(alpha[:, :, None] * eta[:, None, :]))


def _critical_values(split: ModalSplit, eps: NDArray[np.float64], t: CriticalTransform
                     ) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """The critical node's value ``h0 + h . m + sum_i g(p_i(m), q_i(m), eps_i)`` at (K, 3)
    Bloch vectors m (convex in m: see module)."""
    nominal, cos_dir, sin_dir = split.critical_terms(t)

    def values(m: NDArray[np.float64]) -> NDArray[np.float64]:
        rows = np.column_stack([np.ones(len(m)), m])
        return _values_at(rows, nominal, cos_dir, sin_dir, eps)
    return values


def _values_at(rows: NDArray[np.float64], nominal: NDArray[np.float64],
               cos_dir: NDArray[np.float64], sin_dir: NDArray[np.float64],
               eps: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = rows @ nominal + arc_gain(rows @ cos_dir.T, rows @ sin_dir.T,
                                                         eps[None, :]).sum(axis=1)
    return out


def critical_gamma(split: ModalSplit, eps: NDArray[np.float64], t: CriticalTransform) -> float:
    """The critical node's bound: an upper bound on its maximum over the Bloch ball
    (:func:`gtp.solvers.sphere.ball_maximum`: certified, within ~1e-7 of it)."""
    return ball_maximum(_critical_values(split, eps, t)).upper


def searched_gamma(split: ModalSplit, eps: NDArray[np.float64], t: CriticalTransform,
                   points: int = SEARCH_COARSE) -> float:
    """The critical node's value the search compares: its maximum on a search grid."""
    nominal, cos_dir, sin_dir = split.critical_terms(t)
    return float(_values_at(_search_rows(points), nominal, cos_dir, sin_dir, eps).max())


def _weights(b: NDArray[np.float64], a: int, bb: int, rho: float, slow: NDArray[np.intp]
             ) -> NDArray[np.float64]:
    """d_j minimising the critical node's coupling ``N_aj^2 + N_bj^2`` to mode j (closed form)."""
    num = b[a, slow] ** 2 + rho * b[bb, slow] ** 2
    den = b[slow, a] ** 2 + b[slow, bb] ** 2 / rho
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.sqrt(num / den)
    d = np.where(np.isfinite(d) & (d > 0), d, 1.0)
    return np.clip(d, 1.0 / WEIGHT_RANGE, WEIGHT_RANGE)


def _norm(x: NDArray[np.complexfloating] | NDArray[np.floating]) -> float:
    """Spectral norm (largest singular value) through the smaller Gram matrix."""
    if x.size == 0:
        return 0.0
    gram = x @ x.conj().T if x.shape[0] <= x.shape[1] else x.conj().T @ x
    return math.sqrt(max(float(np.linalg.eigvalsh(gram)[-1]), 0.0))


@dataclass(frozen=True)
class FastBlock:
    """The modes outside ``K`` (critical pair + k slowest) together. With ``V_K, W_K`` their right
    and left eigenvectors and Q an orthonormal basis of ``ker W_K`` (the complementary invariant
    subspace), ``X = Q^H (I - V_K W_K)`` maps z to the block's coordinates, where M0 acts as
    ``S = Q^H M0 Q``; the Lyapunov equation ``S^H P + P S = -I``, ``P = C^H C``, gives the metric.
    ``rows = C X``, ``m_cols = M0 Q C^{-1}``, ``n_cols = N0 Q C^{-1}``; ``top`` is the
    logarithmic norm of S in that metric (< 0); ``norms`` the three spectral norms; ``leak`` bounds
    the nominal's off-diagonal blocks (zero but for rounding)."""

    rows: NDArray[np.complex128]
    m_cols: NDArray[np.complex128]
    n_cols: NDArray[np.complex128]
    top: float
    norms: tuple[float, float, float]
    leak: float


def _fast_block(split: ModalSplit, k: int) -> FastBlock:
    v, w, _, _, _ = split.basis
    keep = np.concatenate([list(split.critical), split.stable_order[:k]]).astype(int)
    v_k, w_k = v[:, keep], w[keep, :]
    n = split.network.n
    q_full, _ = np.linalg.qr(w_k.conj().T, mode="complete")
    q = q_full[:, len(keep):]  # orthonormal basis of ker W_K
    m0, n0 = nominal_blocks(split.network.laplacian, split.pair)
    x = q.conj().T - (q.conj().T @ v_k) @ w_k
    s = q.conj().T @ m0 @ q
    p = solve_continuous_lyapunov(s.conj().T, -np.eye(n - len(keep)))
    p = (p + p.conj().T) / 2.0
    c = np.linalg.cholesky(p).conj().T  # P = C^H C
    c_inv = np.linalg.inv(c)
    shifted = c @ s @ c_inv
    top = float(np.linalg.eigvalsh((shifted + shifted.conj().T) / 2.0)[-1])
    rows, m_cols, n_cols = c @ x, m0 @ q @ c_inv, n0 @ q @ c_inv
    leak = max(_norm(w_k @ m_cols), _norm(rows @ m0 @ v_k))
    return FastBlock(rows, m_cols, n_cols, top, (_norm(rows), _norm(m_cols), _norm(n_cols)),
                     leak)


@dataclass(frozen=True)
class _Fast:
    """Operator-norm data of the fast block f (modes in modal weight 1): ``own`` bounds
    ``||E_ff||``, ``into`` and ``out_of`` factor the couplings to any row / column set."""

    top: float  # logarithmic norm of the nominal fast block
    own: float
    leak: float
    w_cos: float  # ||W_f C^{1/2}||
    w_sin: float
    mv_cos: float  # ||C^{1/2} (M0 V)_f||
    nv_sin: float


class _Bounds:
    """The comparison matrices of one box eps (see module)."""

    def __init__(self, split: ModalSplit, eps: NDArray[np.float64]) -> None:
        self.split, self.eps = split, eps
        self.b = split.couplings(eps)
        self.diag = split.nominal.diagonal().real + arc_gain(
            *split.diagonal_terms, eps[None, :]).sum(axis=1)
        self.c_half = np.sqrt(1.0 - np.cos(eps))
        self.s_half = np.sqrt(sine_reach(eps))
        self.uniform = bool(np.all(eps == eps[0]))
        self.residual = float(np.linalg.norm(split.residual))
        self._fast: dict[int, _Fast] = {}

    def fast(self, k: int) -> _Fast | None:
        """The block of the stable modes after the k slowest (None when empty)."""
        order = self.split.stable_order
        if k >= len(order):
            return None
        if k not in self._fast:
            block = self.split.fast_block(k)
            if self.uniform:
                raw = block.norms
                c, s = float(self.c_half[0]), float(self.s_half[0])
                w_cos, w_sin, mv_cos, nv_sin = c * raw[0], s * raw[0], c * raw[1], s * raw[2]
            else:
                w_cos = _norm(block.rows * self.c_half)
                w_sin = _norm(block.rows * self.s_half)
                mv_cos = _norm(self.c_half[:, None] * block.m_cols)
                nv_sin = _norm(self.s_half[:, None] * block.n_cols)
            own = w_cos * mv_cos + w_sin * nv_sin
            self._fast[k] = _Fast(block.top, own, block.leak, w_cos, w_sin, mv_cos, nv_sin)
        return self._fast[k]

    def _rows(self, rows: NDArray[np.complex128]) -> tuple[float, float]:
        """(||X C^{1/2}||, ||X S^{1/2}||) for rows X of W (scaled)."""
        return _norm(rows * self.c_half), _norm(rows * self.s_half)

    def _cols(self, mv: NDArray[np.complex128], nv: NDArray[np.complex128]
              ) -> tuple[float, float]:
        return _norm(self.c_half[:, None] * mv), _norm(self.s_half[:, None] * nv)

    def comparison(self, k: int, t: CriticalTransform, gamma_c: float) -> Comparison:
        """Unweighted comparison data: critical node, the k slowest stable modes, the fast
        block (see :class:`Comparison`)."""
        split, b = self.split, self.b
        a, bb = split.critical
        slow = split.stable_order[:k]
        fast = self.fast(k)
        size = 1 + k + (1 if fast is not None else 0)
        out = np.zeros((size, size))
        out[0, 0] = gamma_c
        out[1:k + 1, 1:k + 1] = b[np.ix_(slow, slow)]
        out[np.arange(1, k + 1), np.arange(1, k + 1)] = self.diag[slow]
        sr, c = math.sqrt(t.rho), abs(t.coupling)
        # rows of T E_cj and columns of E_jc T^{-1}, entry by entry (triangle inequality)
        into_c = np.stack([b[a, slow] + c * b[bb, slow], sr * b[bb, slow]])  # (2, k)
        out_c = np.stack([b[slow, a], (c * b[slow, a] + b[slow, bb]) / sr])
        out[0, 1:k + 1], out[1:k + 1, 0] = np.hypot(*into_c), np.hypot(*out_c)
        if fast is None:
            return Comparison(out, into_c, out_c, 0.0)
        _, w, mv, nv, _ = split.basis
        crit = list(split.critical)
        wc_cos, wc_sin = self._rows(t.matrix @ w[crit, :])
        mc_cos, nc_sin = self._cols(mv[:, crit] @ t.inverse, nv[:, crit] @ t.inverse)
        out[0, -1] = wc_cos * fast.mv_cos + wc_sin * fast.nv_sin
        out[-1, 0] = fast.w_cos * mc_cos + fast.w_sin * nc_sin
        if k:
            wj_cos = np.linalg.norm(w[slow, :] * self.c_half, axis=1)
            wj_sin = np.linalg.norm(w[slow, :] * self.s_half, axis=1)
            mj_cos = np.linalg.norm(self.c_half[:, None] * mv[:, slow], axis=0)
            nj_sin = np.linalg.norm(self.s_half[:, None] * nv[:, slow], axis=0)
            out[1:k + 1, -1] = wj_cos * fast.mv_cos + wj_sin * fast.nv_sin
            out[-1, 1:k + 1] = fast.w_cos * mj_cos + fast.w_sin * nj_sin
        out[-1, -1] = fast.top + fast.own
        leak = fast.leak * t.spread
        return Comparison(out, into_c, out_c, leak)


@dataclass(frozen=True)
class Comparison:
    """The comparison data of one (k, rho) before the node weights: ``metzler[i, l]`` bounds
    how strongly node l drives node i in unit weights (the diagonal: each node's own rate), so
    with node scales s (s_0 = 1 for the critical node) the symmetric comparison matrix is
    ``(s_i / s_l M_il + s_l / s_i M_li) / 2``; the critical node's couplings are the exact
    2-norms of their a and b parts (``into``, ``out_of``: (2, k)), at most the Metzler entries;
    ``leak`` (fast block only) the nominal's rounding residual, scaled by the largest ratio."""

    metzler: NDArray[np.float64]
    into: NDArray[np.float64]
    out_of: NDArray[np.float64]
    leak: float

    def weighted(self, scales: NDArray[np.float64]) -> NDArray[np.float64]:
        """The symmetric comparison matrix for node scales (scales[0] = 1)."""
        m = self.metzler
        ratio = scales[:, None] / scales[None, :]
        out: NDArray[np.float64] = (ratio * m + (ratio * m).T) / 2.0
        np.fill_diagonal(out, m.diagonal())
        k = self.into.shape[1]
        sd = scales[1:k + 1]
        out[0, 1:k + 1] = out[1:k + 1, 0] = np.hypot(*((self.into / sd + sd * self.out_of) / 2.0))
        if self.leak:
            res = self.leak * float(max(ratio.max(), 1.0))
            out[-1, :-1] += res
            out[:-1, -1] += res
        return out

    def perron_scales(self) -> NDArray[np.float64]:
        """The node scales that minimise lambda_max of the Metzler bound's symmetric part: for a
        Metzler M with Perron vectors ``M x = s x``, ``y^T M = s y^T``, ``P = diag(y / x)``
        gives ``M^T P + P M <= 2 s P``, i.e. lambda_max = s(M), the least any diagonal scaling
        reaches. A tiny coupling floor keeps M irreducible (positive Perron vectors)."""
        m = self.metzler
        off = m - np.diag(m.diagonal())
        m = m + PERRON_FLOOR * max(float(off.max(initial=0.0)), 1e-300) * (1.0 - np.eye(len(m)))
        x, y = _perron_vectors(m)
        p = np.clip((y / x) / (y[0] / x[0]), 1.0 / WEIGHT_RANGE, WEIGHT_RANGE)
        scales: NDArray[np.float64] = np.sqrt(p)
        return scales


PERRON_FLOOR = 1e-9  # relative coupling added everywhere when computing the Perron scales


def _perron_vectors(m: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Right and left Perron vectors of an irreducible Metzler m (one eigendecomposition)."""
    vals, left, right = scipy.linalg.eig(m, left=True, right=True)
    i = int(np.argmax(vals.real))
    x, y = np.abs(right[:, i]), np.abs(left[:, i])
    return (np.maximum(x, 1e-300 + 1e-12 * x.max()), np.maximum(y, 1e-300 + 1e-12 * y.max()))


KAPPA_GRID = np.logspace(-6.0, 6.0, 13)


@dataclass(frozen=True)
class _Scored:
    """lambda_max of one weighting, the weights d_j and the fast block's kappa behind it."""

    value: float
    weights: NDArray[np.float64]
    kappa: float


def _value(bounds: _Bounds, k: int, t: CriticalTransform, gamma_c: float,
           kappas: NDArray[np.float64] = KAPPA_GRID, balance: bool = True) -> _Scored:
    """The smaller of two weightings of the comparison matrix: the Perron scales of its Metzler
    bound, and (when ``balance``) the per-mode balance of the couplings to the critical pair
    (closed form) with kappa searched on ``kappas``."""
    comp = bounds.comparison(k, t, gamma_c)
    split = bounds.split
    a, bb = split.critical
    d = _weights(bounds.b, a, bb, t.rho, split.stable_order[:k])
    has_fast = bounds.fast(k) is not None
    options = []
    for kap in (kappas if has_fast else [1.0]) if balance else []:
        scales = np.concatenate([[1.0], np.sqrt(d), [math.sqrt(kap)] if has_fast else []])
        options.append(_Scored(float(np.linalg.eigvalsh(comp.weighted(scales))[-1]), d,
                               float(kap)))
    perron = comp.perron_scales()
    options.append(_Scored(float(np.linalg.eigvalsh(comp.weighted(perron))[-1]),
                           perron[1:k + 1] ** 2, float(perron[-1] ** 2) if has_fast else 1.0))
    return min(options, key=lambda o: o.value)


ONE_SPLIT_ABOVE = 200  # above: one block split only (each costs a Schur form, ~n^3)
SPLITS = (0, 2, 4, 8, 16, 32, 64)  # slow modes kept as their own nodes, below ONE_SPLIT_ABOVE


def _slow_counts(stable: int) -> list[int]:
    """Numbers of stable modes kept as their own nodes (the rest form the fast block). Every
    mode its own node costs no Schur form and, with the Perron scales, is often the tightest
    where many modes are slow (n = 161 small world: 3.5x alpha against 46x with 8 nodes)."""
    if stable > ONE_SPLIT_ABOVE:
        return [8]
    return sorted({c for c in SPLITS if c <= stable} | {stable})


def _local(center: float, ratio: float, count: int) -> NDArray[np.float64]:
    return np.geomspace(center / ratio, center * ratio, count)


def _tuned(split: ModalSplit, eps: NDArray[np.float64], start: CriticalTransform
           ) -> CriticalTransform:
    """The critical transform minimising the critical node's coarse bound: Nelder-Mead on
    (log rho, Re c, Im c) from ``start``, c in units of ``sqrt(rho_centre)`` (its natural
    size). The node's bound is exact for every T, so any answer is safe, only more or less
    tight."""
    unit = math.sqrt(split.rho_centre)

    def transform(x: NDArray[np.float64]) -> CriticalTransform:
        return CriticalTransform(math.exp(float(x[0])), complex(x[1], x[2]) * unit)

    def value(x: NDArray[np.float64]) -> float:
        return searched_gamma(split, eps, transform(x))

    x0 = np.array([math.log(start.rho), 0.0, 0.0])
    first = value(x0)
    simplex = x0 + np.diag([0.0, TUNE_STEP[0], TUNE_STEP[1], TUNE_STEP[1]])[:, 1:]
    found = nelder_mead(value, simplex, evaluations=TUNE_EVALUATIONS, xatol=1e-4,
                        fatol=1e-4 * max(abs(first), 1e-300))
    return transform(found.x) if found.value < first else start


TUNE_STEP = (0.5, 1e-2)  # Nelder-Mead's first steps in log rho and in c / sqrt(rho_centre)
TUNE_EVALUATIONS = 60  # measured: 60 reach within 1 % of 400 on the hard designs


def structured_bound(split: ModalSplit, eps: NDArray[np.float64]) -> StructuredBound:
    """Certified growth bound of the circular part for the box eps (see module): rho from the
    critical node alone on a grid around ``rho_centre``, then the critical transform tuned;
    the block split and kappa for the better of the two, then rho and kappa refined (all on
    the search grids); the number reported takes the node's certified bound."""
    bounds = _Bounds(split, eps)
    grid = split.rho_centre * RHO_GRID
    coarse = [searched_gamma(split, eps, CriticalTransform(float(r)))
              for r in grid]
    diagonal = CriticalTransform(float(grid[int(np.argmin(coarse))]))
    tuned = _tuned(split, eps, diagonal)
    gamma_c = searched_gamma(split, eps, tuned)
    best, k = min(((_value(bounds, k, tuned, gamma_c), k)
                   for k in _slow_counts(len(split.stable_order))), key=lambda s: s[0].value)
    t = tuned
    if tuned is not diagonal:  # the diagonal transform at that split, in case it couples less
        found = _value(bounds, k, diagonal, searched_gamma(split, eps, diagonal))
        if found.value < best.value:
            best, t = found, diagonal
    step = float(RHO_GRID[1] / RHO_GRID[0])
    for r in _local(t.rho, step, RHO_REFINE):  # Perron scales only: the cheap candidate
        moved = CriticalTransform(float(r), t.coupling)
        found = _value(bounds, k, moved, searched_gamma(split, eps, moved),
                       balance=False)
        if found.value < best.value:
            best, t = found, moved
    kstep = float(KAPPA_GRID[1] / KAPPA_GRID[0])
    best = _value(bounds, k, t, searched_gamma(split, eps, t, SEARCH_FINE),
                  _local(best.kappa, kstep, 9))
    gamma_c = critical_gamma(split, eps, t)
    value = _weighted_value(bounds, k, t, gamma_c, best)
    return StructuredBound(value + ROUNDING * max(abs(value), abs(gamma_c)), gamma_c,
                           t.rho, k, best.weights, best.kappa, t.coupling)


def _weighted_value(bounds: _Bounds, k: int, t: CriticalTransform, gamma_c: float,
                    chosen: _Scored) -> float:
    """lambda_max of the comparison matrix with the node's bound gamma_c, in the node weights
    ``chosen`` (those of the Lyapunov matrix reported)."""
    fast = [math.sqrt(chosen.kappa)] if bounds.fast(k) is not None else []
    scales = np.concatenate([[1.0], np.sqrt(chosen.weights), fast])
    return float(np.linalg.eigvalsh(bounds.comparison(k, t, gamma_c).weighted(scales))[-1])


def lyapunov_matrix(split: ModalSplit, bound: StructuredBound) -> NDArray[np.complex128]:
    """P on ``C^n (x) r`` with ``d/dt z^H P z <= 2 bound.circular z^H P z``: ``T^H T`` with T the
    rows ``T [W_a; W_b]`` (the critical transform), ``sqrt(d_j) W_j`` (the slow modes),
    ``sqrt(kappa) C X`` (fast)."""
    _, w, _, _, _ = split.basis
    a, bb = split.critical
    slow = split.stable_order[:bound.slow]
    t = CriticalTransform(bound.rho, bound.coupling)
    rows = [t.matrix @ w[[a, bb], :], np.sqrt(bound.weights)[:, None] * w[slow, :]]
    if bound.slow < len(split.stable_order):
        rows.append(math.sqrt(bound.kappa) * split.fast_block(bound.slow).rows)
    stacked = np.vstack(rows)
    return (stacked.conj().T @ stacked).astype(np.complex128)
