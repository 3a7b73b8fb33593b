"""Every mode of the perturbed formation and the pattern-loss criterion (SPEC section 4).

With per-agent angles ``theta_i = theta_f + d_i`` and gains ``g_i = Re(mu_a e^{i theta_i})``
(paper eq. 16b) the dn x dn system ``A(theta_f + d)`` splits exactly (every R(theta_i) shares the
rotation axis and the eigenvector r) into

- the plane block ``M(d) = -diag(g_i) - diag(e^{i (theta_f + d_i)}) L`` on ``C^n (x) r`` (complex
  n x n; its conjugate is the block on ``C^n (x) conj r``, same real parts);
- in 3-D the axis block ``-diag(g_i) - L`` (real n x n, the motion along the axis).

The spectrum of A is the union of the blocks' spectra, so every mode's rate costs two n x n
eigenvalue problems instead of one dn x dn one. At d = 0 the plane block is
``M0 = -g_f I - e^{i theta_f} L``: the eigenvectors V of L, eigenvalues ``mu_k e^{i theta_f} - g_f``
(the critical pair ``i omega_a, i omega_b`` among them, the others decaying), and the axis block
has eigenvalues ``mu_k - g_f``.

The pattern survives a constant d when, over the mission horizon T with radius tolerance tau,
no mode grows faster than ``ln(1 + tau) / T`` and neither critical mode decays faster than that:

    ``lost(d)  <=>  max(abscissa(d), decay(d)) > ln(1 + tau) / T``,

``abscissa`` the largest real part over ALL eigenvalues (both blocks), ``decay`` the larger of
``-Re lambda_a(d)``, ``-Re lambda_b(d)`` with the critical modes followed by continuation from
their nominal eigenvalues (nearest eigenvalue along ``t d``, t in ``steps``). A step whose pick is
not clearly the nearest (another eigenvalue within ``1 / AMBIGUITY`` times its distance, or a move
longer than ``AMBIGUITY`` times the gap to its neighbours at the step's start: a near-degenerate
cluster, where a coarse step jumps between branches) is taken again in halves, down to
``MIN_STEP``: the fixed steps are a first pass, the labels are those of the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.network import Network, gain_for_angle
from gtp.analysis.pattern import Pair
from gtp.analysis.sensitivity import nominal_blocks

CONTINUATION_STEPS = (0.25, 0.5, 0.75, 1.0)
EXACT_BATCH_ELEMENTS = 1 << 20  # complex entries of the per-step products at a time (~16 MB)
AMBIGUITY = 0.5  # a step's pick is clear when every other eigenvalue is 2x farther (moves < gap/2)
MIN_STEP = 1.0 / 256  # a refined step this short takes the nearest eigenvalue whatever the gap


def rate_limit(horizon: float, tolerance: float) -> float:
    """``ln(1 + tau) / T``: the largest growth or decay rate that keeps the radius within
    ``[1/(1+tau), 1+tau]`` over the horizon T (SPEC section 4)."""
    return math.log1p(tolerance) / horizon


def plane_blocks(network: Network, pair: Pair, deltas: NDArray[np.float64]
                 ) -> NDArray[np.complex128]:
    """``M(d)`` for each row d of ``deltas`` (shape (..., n) -> (..., n, n)), built as
    ``diag(cos d) M0 + diag(sin d) N0`` (exact: row i of M depends on d_i alone)."""
    return _Blocks(network, pair)(np.asarray(deltas, dtype=np.float64))


class _Blocks:
    """``d -> M(d)`` with M0 and N0 built once (a continuation evaluates many d)."""

    def __init__(self, network: Network, pair: Pair) -> None:
        self.m0, self.n0 = nominal_blocks(network.laplacian, pair)

    def __call__(self, d: NDArray[np.float64]) -> NDArray[np.complex128]:
        out: NDArray[np.complex128] = (np.cos(d)[..., :, None] * self.m0
                                       + np.sin(d)[..., :, None] * self.n0)
        return out


# The last design's blocks and nominal plane eigenvalues (its Laplacian and pair by identity): a
# margins run continues one design's modes ~100 times (worst cases, margin searches, per-agent
# tolerances), and building M0, N0 and their eigenvalues each time cost ~20 ms at n = 10.
_LAST_BLOCKS: list[tuple[NDArray[np.float64], Pair, _Blocks, NDArray[np.complex128]]] = []


def _nominal_blocks(network: Network, pair: Pair) -> tuple[_Blocks, NDArray[np.complex128]]:
    last = _LAST_BLOCKS[0] if _LAST_BLOCKS else None  # one read: other threads may replace it
    if last is not None and last[0] is network.laplacian and last[1] is pair:
        return last[2], last[3]
    blocks = _Blocks(network, pair)
    eigenvalues = np.linalg.eigvals(blocks.m0).astype(np.complex128)
    eigenvalues.setflags(write=False)
    _LAST_BLOCKS[:] = [(network.laplacian, pair, blocks, eigenvalues)]  # atomic under the GIL
    return blocks, eigenvalues


def axis_blocks(network: Network, pair: Pair, deltas: NDArray[np.float64]
                ) -> NDArray[np.float64]:
    """``-diag(g_i) - L`` for each row d of ``deltas`` (3-D only: the motion along the axis)."""
    d = np.asarray(deltas, dtype=np.float64)
    gains = gain_for_angle(pair.mu_a, pair.theta_f + d)
    out: NDArray[np.float64] = np.broadcast_to(-network.laplacian, d.shape + d.shape[-1:]).copy()
    idx = np.arange(network.n)
    out[..., idx, idx] -= gains
    return out


@dataclass(frozen=True)
class ModeRates:
    """At each row d of the input: ``abscissa`` = largest real part over every eigenvalue of
    A(theta_f + d) (both blocks), ``top`` = that eigenvalue, ``critical`` = the eigenvalues of the
    modes a and b followed by continuation (shape (m, 2)); ``decay = -min Re(critical)``."""

    abscissa: NDArray[np.float64]
    top: NDArray[np.complex128]
    critical: NDArray[np.complex128]

    @property
    def decay(self) -> NDArray[np.float64]:
        out: NDArray[np.float64] = -self.critical.real.min(axis=1)
        return out

    def worst(self) -> NDArray[np.float64]:
        """``max(abscissa, decay)``: the rate compared with ``ln(1 + tau) / T``."""
        out: NDArray[np.float64] = np.maximum(self.abscissa, self.decay)
        return out

    def lost(self, limit: float) -> NDArray[np.bool_]:
        """Pattern lost: some mode grows or a critical mode decays faster than ``limit``."""
        out: NDArray[np.bool_] = self.worst() > limit
        return out


def _two_nearest(values: NDArray[np.complex128], targets: NDArray[np.complex128]
                 ) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """Per row and target: index of the nearest of ``values`` (m, n), its distance and the
    second nearest's (inf for n = 1)."""
    dist = np.abs(values[:, None, :] - targets[:, :, None])
    if values.shape[1] == 1:
        return np.zeros(dist.shape[:2], dtype=np.intp), dist[..., 0], np.full(dist.shape[:2],
                                                                               np.inf)
    two = np.partition(dist, 1, axis=2)
    return np.argmin(dist, axis=2), two[..., 0], two[..., 1]


def _nearest(values: NDArray[np.complex128], targets: NDArray[np.complex128],
             before: NDArray[np.complex128]) -> tuple[NDArray[np.complex128], NDArray[np.bool_]]:
    """Per row: the eigenvalue in ``values`` (m, n) nearest each target in ``targets`` (m, k),
    and whether every pick of the row is clear: the second nearest ``1 / AMBIGUITY`` as far, and
    the pick moved less than ``AMBIGUITY`` times the target's gap to the other eigenvalues of
    ``before`` (the step's start: a step longer than the gap can jump to a neighbour that is
    clearly nearer than the branch itself)."""
    idx, first, second = _two_nearest(values, targets)
    gap = _two_nearest(before, targets)[2]  # the nearest of ``before`` is the target itself
    clear: NDArray[np.bool_] = np.all((first <= AMBIGUITY * second) & (first <= AMBIGUITY * gap),
                                      axis=1)
    out: NDArray[np.complex128] = np.take_along_axis(values, idx, axis=1)
    return out, clear


def follow(network: Network, pair: Pair, deltas: NDArray[np.float64],
           start: NDArray[np.complex128], steps: tuple[float, ...] = CONTINUATION_STEPS
           ) -> NDArray[np.complex128]:
    """Plane-block eigenvalues continued along ``t d`` from ``start`` (m, k): their values at
    t = 0, for each row d of ``deltas`` (m, n)."""
    d = np.atleast_2d(np.asarray(deltas, dtype=np.float64))
    return _continued(network, pair, d, np.array(start, dtype=np.complex128), steps, True)[0]


def _continued(network: Network, pair: Pair, d: NDArray[np.float64],
               targets: NDArray[np.complex128], steps: tuple[float, ...], refine: bool
               ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """(the continued eigenvalues, the plane block's eigenvalues at t = steps[-1]): the fixed
    steps for every row, then (``refine``) the rows with an unclear step again with adaptive
    steps."""
    blocks, eigenvalues = _nominal_blocks(network, pair)
    nominal = np.broadcast_to(eigenvalues, (len(d), network.n))
    plane = nominal
    unclear = np.zeros(len(d), dtype=np.bool_)
    start = targets.copy()
    for t in steps:
        before, plane = plane, np.linalg.eigvals(blocks(t * d)).astype(np.complex128)
        targets, clear = _nearest(plane, targets, before)
        unclear |= ~clear
    rows = np.flatnonzero(unclear & refine)
    if rows.size:
        targets[rows] = _adaptive(blocks, d[rows], start[rows], nominal[rows],
                                  0.5 * min(np.diff((0.0, *steps))))
    return targets, plane


def _adaptive(blocks: _Blocks, d: NDArray[np.float64], targets: NDArray[np.complex128],
              nominal: NDArray[np.complex128], first: float) -> NDArray[np.complex128]:
    """Each row followed from t = 0 (eigenvalues ``nominal``) to 1 with its own step: a clear
    step is taken and the next one doubled, an unclear one halved (down to MIN_STEP, then
    taken: a true crossing)."""
    t = np.zeros(len(d))
    h = np.full(len(d), first)
    targets, before = targets.copy(), nominal.copy()
    while np.any(t < 1.0):
        rows = np.flatnonzero(t < 1.0)
        step = np.minimum(h[rows], 1.0 - t[rows])
        end = np.where(t[rows] + step >= 1.0 - 1e-12, 1.0, t[rows] + step)  # exactly d at last
        plane = np.linalg.eigvals(blocks(end[:, None] * d[rows])).astype(np.complex128)
        picked, clear = _nearest(plane, targets[rows], before[rows])
        take = clear | (step <= MIN_STEP)
        targets[rows[take]] = picked[take]
        before[rows[take]] = plane[take]
        t[rows[take]] = end[take]
        h[rows] = np.where(take, 2.0 * step, 0.5 * step)
    return targets


def mode_rates(network: Network, pair: Pair, deltas: NDArray[np.float64],
               steps: tuple[float, ...] = CONTINUATION_STEPS, *, refine: bool = False
               ) -> ModeRates:
    """Every mode's rate at each row of ``deltas`` (m, n) (vectorised numpy eigenvalues of the
    two n x n blocks; the critical modes followed along ``t d``, t in ``steps``, and with
    ``refine`` unclear steps refined: the worst case's beta follows them so. The fixed steps
    stay the default because tests/solvers/test_comparison_corpus.py's drift bounds were set on
    them; on its near_degenerate n = 43 design 4 steps jump to another branch)."""
    d = np.atleast_2d(np.asarray(deltas, dtype=np.float64))
    nominal = np.array([1j * pair.omega_a, 1j * pair.omega_b], dtype=np.complex128)
    targets, plane = _continued(network, pair, d, np.broadcast_to(nominal, (len(d), 2)).copy(),
                                steps, refine)
    top = _top(network, pair, d, plane if steps[-1] == 1.0 else None)
    return ModeRates(abscissa=top.real.copy(), top=top, critical=targets)


def abscissa(network: Network, pair: Pair, deltas: NDArray[np.float64]
             ) -> NDArray[np.complex128]:
    """The eigenvalue with the largest real part (both blocks) at each row of ``deltas``: the
    all-mode rate without following the critical modes."""
    return _top(network, pair, np.atleast_2d(np.asarray(deltas, dtype=np.float64)), None)


def _top(network: Network, pair: Pair, d: NDArray[np.float64],
         plane: NDArray[np.complex128] | None) -> NDArray[np.complex128]:
    if plane is None:
        plane = np.linalg.eigvals(plane_blocks(network, pair, d)).astype(np.complex128)
    values = plane
    if network.dimension == 3:
        values = np.concatenate(
            [plane, np.linalg.eigvals(axis_blocks(network, pair, d)).astype(np.complex128)],
            axis=1)
    out: NDArray[np.complex128] = values[np.arange(len(d)), np.argmax(values.real, axis=1)]
    return out


def pattern_lost(network: Network, pair: Pair, deltas: NDArray[np.float64], horizon: float,
                 tolerance: float) -> NDArray[np.bool_]:
    """For each constant error d (rows of ``deltas``): is the pattern lost over the horizon?
    (some mode grows or a critical mode decays faster than ``ln(1 + tau) / T``)."""
    return mode_rates(network, pair, deltas).lost(rate_limit(horizon, tolerance))


@dataclass(frozen=True)
class NominalModes:
    """The nominal modes of both blocks and their first-order sensitivities.

    ``eigenvalues[j]`` (plane: ``mu_j e^{i theta_f} - g_f``, then in 3-D the axis block's
    ``mu_j - g_f``), ``block[j]`` = "plane" or "axis", ``right[:, j]`` / ``left[j, :]`` the
    eigenvectors (``left @ right = I`` per block), ``sensitivity[i, j] = d lambda_j / d theta_i``
    (``left[j, i] (dB/d theta_i right[:, j])_i``: only row i of a block depends on theta_i),
    ``critical`` the indices of modes a and b."""

    eigenvalues: NDArray[np.complex128]
    block: tuple[str, ...]
    right: NDArray[np.complex128]
    left: NDArray[np.complex128]
    sensitivity: NDArray[np.complex128]
    critical: tuple[int, int]

    def reach(self, eps: NDArray[np.float64]) -> NDArray[np.float64]:
        """First-order predicted largest real part of each mode over the box ``|d_i| <= eps_i``:
        ``Re lambda_j + sum_i |Re d lambda_j / d theta_i| eps_i``."""
        out: NDArray[np.float64] = self.eigenvalues.real + np.abs(self.sensitivity.real).T @ eps
        return out


# The last design's modes: one margins request asks for them from the worst case, the per-agent
# tolerances and the slowest other mode (an n = 1000 eigendecomposition costs seconds).
_LAST: list[tuple[Network, Pair, NominalModes]] = []


def nominal_modes(network: Network, pair: Pair) -> NominalModes:
    """Eigenvectors of L give both blocks' nominal modes (O(n^3) once per design)."""
    last = _LAST[0] if _LAST else None  # one read: other threads may replace the entry
    if last is not None and last[0] is network and last[1] is pair:
        return last[2]
    modes = _nominal_modes(network, pair)
    _LAST[:] = [(network, pair, modes)]  # a slice assignment: atomic under the GIL
    return modes


def _nominal_modes(network: Network, pair: Pair) -> NominalModes:
    lap, n = network.laplacian, network.n
    _, n0 = nominal_blocks(lap, pair)
    mu, v = np.linalg.eig(-lap.astype(np.complex128))
    v = v.astype(np.complex128)
    w = np.linalg.inv(v)
    plane = mu * np.exp(1j * pair.theta_f) - pair.g_f
    sens_plane = w.T * (n0 @ v)  # [i, j] = W[j, i] (N0 V)[i, j]
    a = int(np.argmin(np.abs(plane - 1j * pair.omega_a)))
    rest = np.abs(plane - 1j * pair.omega_b)
    rest[a] = np.inf
    b = int(np.argmin(rest))
    if network.dimension == 2:
        return NominalModes(plane.astype(np.complex128), ("plane",) * n, v, w,
                            sens_plane.astype(np.complex128), (a, b))
    # axis block: d/d theta_i of -g_i = Im(mu_a e^{i theta_i}) = omega_a at theta_f
    sens_axis = pair.omega_a * w.T * v
    return NominalModes(
        np.concatenate([plane, mu - pair.g_f]).astype(np.complex128),
        ("plane",) * n + ("axis",) * n,
        np.concatenate([v, v], axis=1), np.concatenate([w, w], axis=0),
        np.concatenate([sens_plane, sens_axis], axis=1).astype(np.complex128), (a, b))


@dataclass(frozen=True)
class Separation:
    """Gershgorin discs of the plane block in the nominal eigenbasis, for following the critical
    modes without continuation.

    With ``M0 = V Lambda W`` (``W = V^-1``, V the eigenvectors of L) and
    ``M(d) - M0 = diag(c) M0 + diag(s) N0`` (``c = cos d - 1``, ``s = sin d``), the matrix
    ``W M(d) V = Lambda + F``, ``F = W diag(c) M0 V + W diag(s) N0 V``, has its eigenvalues in the
    discs centred at ``lambda_i`` of radius ``rho_i`` = the absolute row sum of F, bounded by
    ``sum_l |W_il| (|c_l| m_l + |s_l| n_l)`` (``m``, ``n`` the absolute row sums of ``M0 V``,
    ``N0 V``), and also in those of the column sums, bounded by
    ``sum_l w_l (|c_l| |M0 V|_lj + |s_l| |N0 V|_lj)`` (``w`` the column sums of ``|W|``): O(n^2)
    per sample. The radii only shrink along ``t d`` (t in [0, 1], ``|d_i| <= pi/2``). When,
    for both critical modes k, ``|lambda_k - lambda_i| > 3 rho_k + rho_i`` for every other i
    (rows or columns), disc k holds exactly one eigenvalue all along the path and every other
    eigenvalue stays farther from it than one step can move it: the nearest eigenvalue at d is
    the one continuation follows."""

    nominal: NDArray[np.complex128]
    critical: tuple[int, int]
    left: NDArray[np.complex128]  # W = V^-1
    m0v: NDArray[np.complex128]  # M0 V
    n0v: NDArray[np.complex128]  # N0 V
    left_abs: NDArray[np.float64]  # |W|
    m0v_abs: NDArray[np.float64]  # |M0 V|
    n0v_abs: NDArray[np.float64]  # |N0 V|
    right_rows: NDArray[np.float64]  # absolute row sums of V
    gain_vector: complex  # c0 = mu_a e^{i theta_f}: g_i - g_f = Re(c0 (e^{i d_i} - 1))
    axis_real: NDArray[np.float64] | None  # Re(mu_j) - g_f: the axis block at d = 0 (3-D)

    def axis_bound(self, deltas: NDArray[np.float64]) -> NDArray[np.float64]:
        """Upper bound on the axis block's largest real part for each row d (3-D): in the
        eigenbasis of L, ``-diag(g) - L = V (diag(mu) - g_f) W - diag(g - g_f)``, so by
        Gershgorin every eigenvalue has ``Re <= max_j (Re mu_j - g_f + sum_l |W_jl|
        |g_l - g_f| v_l)``, ``v_l`` the absolute row sums of V. O(n^2) per sample."""
        if self.axis_real is None:
            raise ValueError("a 2-D design has no axis block")
        d = np.atleast_2d(np.asarray(deltas, dtype=np.float64))
        shift = np.abs(np.real(self.gain_vector * np.expm1(1j * d)))
        rho = (shift * self.right_rows) @ self.left_abs.T
        out: NDArray[np.float64] = (self.axis_real + rho).max(axis=1)
        return out

    def radii(self, deltas: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                           NDArray[np.float64]]:
        """Row and column disc radii for each row d of ``deltas`` (S, n): two (S, n) arrays."""
        d = np.asarray(deltas, dtype=np.float64)
        c, s = np.abs(np.cos(d) - 1.0), np.abs(np.sin(d))
        rows = (c * self.m0v_abs.sum(axis=1) + s * self.n0v_abs.sum(axis=1)) @ self.left_abs.T
        w = self.left_abs.sum(axis=0)
        columns = (c * w) @ self.m0v_abs + (s * w) @ self.n0v_abs
        return rows, columns

    def _isolated(self, rho: NDArray[np.float64]) -> NDArray[np.bool_]:
        free = np.ones(rho.shape[0], dtype=np.bool_)
        for k in self.critical:
            others = np.arange(self.nominal.size) != k
            gap = np.abs(self.nominal - self.nominal[k])[others]
            free &= np.all(gap > 3.0 * rho[:, [k]] + rho[:, others], axis=1)
        return free

    def continuation_free(self, deltas: NDArray[np.float64],
                          steps: tuple[float, ...] = CONTINUATION_STEPS) -> NDArray[np.bool_]:
        """Rows where ``mode_rates(..., steps=(1.0,))`` equals ``mode_rates(..., steps)``
        exactly: first the O(n^2) bound on the discs along the whole path, then, for the rows
        it leaves, the discs of the exact F at each step (one n x n product per step)."""
        d = np.atleast_2d(np.asarray(deltas, dtype=np.float64))
        rows, columns = self.radii(d)
        out: NDArray[np.bool_] = ((np.abs(d).max(axis=-1) <= math.pi / 2)
                                  & (self._isolated(rows) | self._isolated(columns)))
        left = np.flatnonzero(~out)
        per_batch = max(1, EXACT_BATCH_ELEMENTS // (self.nominal.size ** 2))
        for start in range(0, left.size, per_batch):
            rows_here = left[start:start + per_batch]
            out[rows_here] = self._steps_isolated(d[rows_here], steps)
        return out

    def _steps_isolated(self, d: NDArray[np.float64], steps: tuple[float, ...]
                        ) -> NDArray[np.bool_]:
        """Exact Gershgorin discs of ``Lambda + F(t d)`` (centres ``lambda_i + F_ii``, radii the
        off-diagonal row sums) at each step t: for each critical mode k, disc k is apart from
        every other disc and, with the previous step's eigenvalue anywhere in the previous disc
        k, every eigenvalue in disc k is nearer to it than any eigenvalue of another disc; at
        the last step the same holds from the nominal eigenvalue (the single nearest pick)."""
        ok = np.ones(d.shape[0], dtype=np.bool_)
        nominal = self.nominal
        for k in self.critical:
            prev_centre = np.full(d.shape[0], nominal[k])
            prev_radius = np.zeros(d.shape[0])
            for t in steps:
                f = self.left @ ((np.cos(t * d) - 1.0)[:, :, None] * self.m0v
                                 + np.sin(t * d)[:, :, None] * self.n0v)
                diag = np.diagonal(f, axis1=1, axis2=2)
                centres = nominal + diag
                radii = np.abs(f).sum(axis=2) - np.abs(diag)
                others = np.arange(nominal.size) != k
                ck, rk = centres[:, k], radii[:, k]
                co, ro = centres[:, others], radii[:, others]
                apart = np.abs(co - ck[:, None]) > ro + rk[:, None]
                reach = np.abs(ck - prev_centre) + rk + prev_radius
                nearest = np.abs(co - prev_centre[:, None]) - ro - prev_radius[:, None]
                ok &= apart.all(axis=1) & (reach[:, None] < nearest).all(axis=1)
                prev_centre, prev_radius = ck, rk
            final = np.abs(centres[:, others] - nominal[k]) - radii[:, others]
            ok &= ((np.abs(ck - nominal[k]) + rk)[:, None] < final).all(axis=1)
        return ok


def separation(network: Network, pair: Pair) -> Separation:
    """:class:`Separation` of the design (eigenvectors of L, O(n^3) once; with a defective L
    the inverse is not finite and every row is continued)."""
    modes = nominal_modes(network, pair)
    n = network.n
    m0, n0 = nominal_blocks(network.laplacian, pair)
    right, left = modes.right[:, :n], modes.left[:n, :]
    with np.errstate(all="ignore"):
        left_abs = np.abs(left)
        if not np.all(np.isfinite(left_abs)):
            left_abs = np.full((n, n), np.inf)
    axis_real = (modes.eigenvalues[n:].real.copy() if network.dimension == 3 else None)
    m0v, n0v = m0 @ right, n0 @ right
    return Separation(modes.eigenvalues[:n].copy(), modes.critical, left, m0v, n0v, left_abs,
                      np.abs(m0v), np.abs(n0v), np.abs(right).sum(axis=1),
                      complex(pair.mu_a * np.exp(1j * pair.theta_f)), axis_real)


def lost_rows(network: Network, pair: Pair, sep: Separation, deltas: NDArray[np.float64],
              limit: float, steps: tuple[float, ...] = CONTINUATION_STEPS) -> NDArray[np.bool_]:
    """Which rows of ``deltas`` (S, n) lose the pattern: ``mode_rates(..., steps).lost(limit)``
    exactly, with the work it cannot need left out:

    - in 3-D, the axis block's eigenvalues where its Gershgorin bound is already within the
      limit (``Separation.axis_bound``: it cannot decide ``max(...) > limit`` there);
    - the continuation steps where a mode grows too fast already (the abscissa does not depend
      on how the critical modes are followed) or where the Gershgorin discs of ``sep`` prove the
      nearest eigenvalues are the continued ones (``Separation.continuation_free``). The other
      rows are continued along ``steps``."""
    lost = np.empty(deltas.shape[0], dtype=np.bool_)
    top = np.empty(deltas.shape[0])
    axis_needed = (sep.axis_bound(deltas) > limit if network.dimension == 3
                   else np.zeros(deltas.shape[0], np.bool_))
    plane_only = Network(network.laplacian, network.axis, 2)
    for rows, net in ((axis_needed, network), (~axis_needed, plane_only)):
        if rows.any():
            rates = mode_rates(net, pair, deltas[rows], steps=(1.0,))
            lost[rows], top[rows] = rates.lost(limit), rates.abscissa
    redo = (top <= limit) & ~sep.continuation_free(deltas, steps)
    for rows, net in ((redo & axis_needed, network), (redo & ~axis_needed, plane_only)):
        if rows.any():
            lost[rows] = mode_rates(net, pair, deltas[rows], steps=steps).lost(limit)
    return lost
