"""Full-matrix certified growth bound: fixed S-procedure multipliers, P from a Riccati equation.

The circular part ``z' = M(dtheta(t)) z`` with ``M = diag(cos dtheta) M0 + diag(sin dtheta) N0``
(see :mod:`gtp.solvers.certificate`) is the LFT ``M = Mc + B Delta C`` with two real channels
per agent: ``Mc = diag(1 - r_p) M0``, rows ``r_p,i m0_i`` and ``r_q,i n0_i`` of C, B sending each
channel to its agent's row, ``Delta`` real diagonal in [-1, 1] (``r_p = (1 - cos eps) / 2``,
``r_q = sin eps``: a box around the arc, so every dtheta(t) in the box is covered). With
``v = C z``, ``w = Delta v`` every channel satisfies ``s_k (|v_k|^2 - |w_k|^2) >= 0`` and
``g_k Im(conj(v_k) w_k) = 0`` (real Delta) at every instant, so ``P > 0``, ``S = diag(s) > 0``
and ``G = diag(g)`` with

    ``Z(gamma) = Mc^H P + P Mc - 2 gamma P + C^H S C + Y S^{-1} Y^H < 0``,  ``Y = P B + i C^H G``

(the Schur complement of the S-procedure LMI) give ``d/dt z^H P z < 2 gamma z^H P z`` for every
time-varying dtheta in the box. For fixed (P, S, G) the least such gamma is one generalized
eigenvalue, ``lambda_max(P^{-1} Z(0)) / 2`` (:func:`certified_rate`): every bound reported is
that number, computed in numpy from the returned matrices, whatever produced them.

Producing them costs O(n^3) per step, no SDP: for fixed (S, G), ``Z(gamma) = 0`` is the Riccati
equation ``At^H P + P At + P R P + Q = 0`` with ``At = Mc - gamma I - i B S^{-1} G C``,
``R = B S^{-1} B^H`` (diagonal) and ``Q = C^H (S + G S^{-1} G) C``; it has a stabilizing solution
iff At is Hurwitz and the Hamiltonian ``[[At, R], [-Q, -At^H]]`` has no imaginary eigenvalue,
which a bisection on gamma tests. For fixed P the certified gamma is convex in (S, G) (C^H S C
is linear, Y S^{-1} Y^H matrix-convex): L-BFGS-B on (log s, g) with the top eigenvector's
gradient. A few alternating sweeps (as D-K iterations alternate), started from the structured
bound's Lyapunov matrix, give a full P where the block-diagonal one is loose: the coupling of
modes at other frequencies is absorbed by P's off-diagonal entries instead of being bounded
entry by entry.

Alternating stalls where the top eigenvalues of ``P^{-1} Z(0)`` coincide (each half-step is
optimal for the other half held fixed, a nonsmooth corner for both). The certified rate is
quasiconvex in (P, S, G) jointly (for each gamma, ``Z(gamma) <= 0`` is convex in them:
``Y S^{-1} Y^H`` is matrix-convex in (Y, S)), so :func:`polish` then descends in all of them at
once: P = Q Q^H with Q free, the maximum eigenvalue replaced by its smooth log-sum-exp
``t log sum_i exp(lambda_i / t)`` (gradient: the eigenvectors weighted by the soft-max), t
lowered stage by stage. The polished matrices are kept only where their exact certified rate
is lower (measured at 1e-2: medium n = 47 1.51 -> 1.14 times alpha, lognormal n = 12
1.32 -> 1.24).

Above RICCATI_MAX_AGENTS (:mod:`gtp.solvers.certificate`) the Hamiltonian bisection (2n x 2n
complex eigenproblems, ~9 s each at n = 1000) does not fit, and :func:`modal_bound` takes P
modal instead, with closed-form multipliers: ``P = T^H T``, ``T = [T_c W_c; diag(sqrt d) W_s]``
(W = V^{-1} the left eigenvectors of M0, T_c the structured bound's critical transform, W_s the
stable modes), so ``T^{-1} = [V_c T_c^{-1}, V_s diag(d)^{-1/2}]`` needs no inversion. In
``y = T z`` channel k adds ``s_k |u_k|^2 + |b_k|^2 / s_k`` to ``x^H H x`` (G = 0), with
``u_k = C_k T^{-1} x`` and ``b_k = (T B)_k^H x``:
- ``s_k = ||b_k|| / ||u_k||`` over the two critical coordinates (``x = e_1, e_2``), the least
  sum of those two diagonal entries: the multipliers the critical pair, which binds, asks for;
- then ``d_j = sqrt(sum_k s_k |C_k v_j|^2 / sum_k |W_{j,i_k}|^2 / s_k)``, the least diagonal entry
  of mode j for those multipliers (``|C_k v_j|`` are entries of the eps-free ``M0 V``, ``N0 V``);
- where some mode's least entry still exceeds the critical node's bound (a wide box on many slow
  modes: n = 1000 at eps = 1e-3), those modes' coordinates join the critical ones in the first
  step, alternating with the second (MIX_ROUNDS): one s per channel must serve every coordinate.
- then the critical pair and the SLOW_MODES stable modes with the largest own entries get a full
  P in those coordinates (``P = T^H blockdiag(Q Q^H, I) T``), Q lowering that block's top
  eigenvalue for these multipliers (:class:`_SlowBlock`): where many slow modes move in the box
  their couplings are absorbed by Q's off-diagonal entries (n = 1000, eps = 1e-3: 0.551 -> 0.191).
Every number it reports is still :func:`certified_rate` of the returned (P, S, G).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair
from gtp.analysis.sensitivity import (
    cosine_reach,
    nominal_blocks,
    sine_reach,
)
from gtp.solvers.structured import CriticalTransform, ModalSplit, StructuredBound

SWEEPS = 6  # alternations "P by Riccati, then the multipliers for that P", at most
PROGRESS = 0.02  # and only while each lowers the rate by this fraction
BISECTION_TOL = 1e-2  # relative width of the Riccati bisection on gamma
# L-BFGS-B function evaluations per multiplier update: each is an n x 2n product and an n x n
# eigenproblem (n = 100: ~5 ms), so the budget shrinks like n^-3 from 800 at n = 50 to 100
MULTIPLIER_WORK = 800 * 50.0 ** 3
MULTIPLIER_EVALUATIONS = (100, 800)
# The rate is a largest eigenvalue, nonsmooth where the top ones meet, and L-BFGS-B stops at such
# a kink where its tolerances (absolute: rates are 1e-4..1e-2) happen to say so; the same
# descent on the rate divided by its starting value stops elsewhere, and either may be the lower
# (measured at eps*: ring n = 13 1.040 -> 1.004 alpha, lattice n = 21 1.109 -> 1.026; at 1e-2
# lattice n = 21 1.26 -> 2.89 on the first step). Both run; the lower exact rate is kept.
LOG_SCALE_BOUND = 40.0  # |log s_k| kept below this (s_k far outside is numerically void)
IMAGINARY_TOL = 1e-9  # Hamiltonian eigenvalues this close (relative) to the axis count as on it
STRICT = 1e-9  # relative margin making the reported rate strictly certified
# The joint polish (:func:`polish`): smoothed-maximum temperatures, from POLISH_START times the
# top eigenvalue down by POLISH_SHRINK per stage; its evaluations (one n x n eigendecomposition
# each) shrink like n^-3 from 1600 at n = 47 (~4 s CPU, measured) and it runs up to 60 agents
POLISH_MAX_AGENTS = 60
POLISH_REACH = 1.5  # polished only within this factor of the bound to beat (it gained <= 1.32x)
POLISH_PROGRESS = 2e-3  # two stages in a row lowering the rate by less than this fraction end it
POLISH_STAGES = 8
POLISH_START = 0.6
POLISH_SHRINK = 0.3
POLISH_WORK = 1600 * 47.0 ** 3
POLISH_EVALUATIONS = (200, 1600)


@dataclass(frozen=True)
class Channels:
    """The LFT of one box: ``centre`` = Mc, ``rows`` = C (one row per channel), ``agents`` the
    agent (row of M) each channel enters; channels of agents with eps_i = 0 are left out.
    ``inputs`` = B where a channel enters other than one agent's row (:func:`adjoint`); None:
    B is the selector of ``agents``."""

    centre: NDArray[np.complex128]
    rows: NDArray[np.complex128]
    agents: NDArray[np.intp]
    inputs: NDArray[np.complex128] | None = None

    def entering(self, p: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """``P B``."""
        return p[:, self.agents] if self.inputs is None else p @ self.inputs

    def input_matrix(self) -> NDArray[np.complex128]:
        """B, dense."""
        if self.inputs is not None:
            return self.inputs
        into = np.zeros((self.n, len(self.agents)), dtype=np.complex128)
        into[self.agents, np.arange(len(self.agents))] = 1.0
        return into

    @property
    def n(self) -> int:
        return int(self.centre.shape[0])


def adjoint(ch: Channels) -> Channels:
    """The LFT of ``M(dtheta)^H = Mc^H + C^H Delta B^H`` (Delta real diagonal, so Delta^H = Delta).
    ``P M + M^H P <= 2 gamma P`` for every dtheta in the box iff ``M Q + Q M^H <= 2 gamma Q``
    with Q = P^{-1} (a congruence, pointwise in dtheta): a rate the adjoint certifies with Q
    holds for the original with P = Q^{-1}, time-varying errors included. Its S-procedure is
    the SDP's (the dual form of :mod:`gtp.solvers.certificate`) with both channels per agent."""
    return Channels(ch.centre.conj().T.copy(), ch.input_matrix().conj().T.copy(), ch.agents,
                    ch.rows.conj().T.copy())


def channels(network: Network, pair: Pair, eps: NDArray[np.float64]) -> Channels:
    m0, n0 = nominal_blocks(network.laplacian, pair)
    r_p = cosine_reach(eps)
    r_q = sine_reach(eps)
    live = np.flatnonzero(eps > 0)
    rows = np.vstack([r_p[live, None] * m0[live], r_q[live, None] * n0[live]])
    return Channels(((1.0 - r_p)[:, None] * m0).astype(np.complex128),
                    rows.astype(np.complex128), np.concatenate([live, live]))


@dataclass(frozen=True)
class RiccatiCertificate:
    """``circular`` = :func:`certified_rate` of (``lyapunov``, ``scales``, ``skew``): the
    multipliers S = diag(scales), G = diag(skew), one per channel of :func:`channels`."""

    circular: float
    lyapunov: NDArray[np.complex128]
    scales: NDArray[np.float64]
    skew: NDArray[np.float64]
    sweeps: int


def _schur_terms(ch: Channels, p: NDArray[np.complex128], s: NDArray[np.float64],
                 g: NDArray[np.float64]) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """``Z(0)`` and ``Y = P B + i C^H G``."""
    y = ch.entering(p) + 1j * ch.rows.conj().T * g
    z = (ch.centre.conj().T @ p + p @ ch.centre + (ch.rows.conj().T * s) @ ch.rows
         + (y / s) @ y.conj().T)
    return z, y


def certified_rate(ch: Channels, p: NDArray[np.complex128], s: NDArray[np.float64],
                   g: NDArray[np.float64]) -> float:
    """The least gamma that (P, S, G) certifies: ``lambda_max(P^{-1} Z(0)) / 2`` plus a margin,
    relative (STRICT) or the rounding of the computation where that is larger (an
    ill-conditioned P) (``inf`` unless P > 0 and S > 0)."""
    p = (p + p.conj().T) / 2.0
    if not (np.all(s > 0) and np.all(np.isfinite(s)) and np.all(np.isfinite(g))):
        return math.inf
    try:
        half = np.linalg.inv(np.linalg.cholesky(p))
    except np.linalg.LinAlgError:
        return math.inf
    z, _ = _schur_terms(ch, p, s, g)
    top = largest_generalized(z, half) / 2.0
    if not math.isfinite(top):
        return math.inf
    # forming L^{-1} Z L^{-H} in floating point errs by up to ~ n u ||Z|| ||L^{-1}||^2
    rounding = ch.n * np.finfo(float).eps * np.linalg.norm(z) * np.linalg.norm(half) ** 2 / 2
    return top + max(STRICT * max(abs(top), 1e-300), float(rounding))


def largest_generalized(s: NDArray[np.complexfloating], chol_inv: NDArray[np.complexfloating]
                        ) -> float:
    """Largest eigenvalue of ``L^{-1} S L^{-H}`` (``P = L L^H``, ``chol_inv`` = L^{-1}): the
    largest generalized eigenvalue of (S, P); over a stack of S too."""
    half = chol_inv @ s @ chol_inv.conj().T
    half = (half + np.swapaxes(half, -1, -2).conj()) / 2.0
    return float(np.linalg.eigvalsh(half)[..., -1].max())


def _multipliers(ch: Channels, p: NDArray[np.complex128], s: NDArray[np.float64],
                 g: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """(S, G) lowering the rate P certifies: L-BFGS-B on (log s, g) from (s, g). In
    ``y = L^H z`` (``P = L L^H``) the rate is ``lambda_max(H) / 2`` with
    ``H = L^{-1} Z(0) L^{-H}``; for its top eigenvector x, ``u = C L^{-H} x`` and
    ``b = L^H B``-part ``- i g u`` give ``x^H H x = const + sum_k s_k |u_k|^2 + |b_k|^2 / s_k``."""
    from scipy.optimize import minimize  # here: every margins run imports this module

    chol = np.linalg.cholesky((p + p.conj().T) / 2.0).astype(np.complex128)
    inv = np.linalg.inv(chol)
    rows = ch.rows @ inv.conj().T  # C L^{-H}
    into = ch.entering(chol.conj().T)  # L^{-1} P B = L^H B
    base = inv @ (ch.centre.conj().T @ p + p @ ch.centre) @ inv.conj().T
    base = ((base + base.conj().T) / 2.0).astype(np.complex128)
    m = len(s)

    def value(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        scale, skew = np.exp(x[:m]), x[m:]
        top_value, top = _top(base, rows, into, scale, skew)
        u = rows @ top
        b = into.conj().T @ top - 1j * skew * u  # Y^H x
        du, db = np.abs(u) ** 2, np.abs(b) ** 2
        grad_log = (du * scale - db / scale) / 2.0
        grad_skew = np.real(np.conj(b) * (-1j * u)) / scale
        return top_value / 2.0, np.concatenate([grad_log, grad_skew])

    x0 = np.concatenate([np.log(np.clip(s, math.exp(-LOG_SCALE_BOUND),
                                        math.exp(LOG_SCALE_BOUND))), g])
    bounds = [(-LOG_SCALE_BOUND, LOG_SCALE_BOUND)] * m + [(None, None)] * m
    evaluations = int(np.clip(MULTIPLIER_WORK / ch.n ** 3, *MULTIPLIER_EVALUATIONS))
    options = {"maxfun": evaluations, "maxiter": evaluations}
    unit = max(abs(value(x0)[0]), 1e-300)

    def normalised(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        rate, grad = value(x)
        return rate / unit, grad / unit

    def descended(objective: Callable[[NDArray[np.float64]],
                                      tuple[float, NDArray[np.float64]]]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        with np.errstate(all="ignore"):
            found = minimize(objective, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                             options=options)
        x = found.x if np.all(np.isfinite(found.x)) else x0
        s_new, g_new = np.exp(x[:m]), x[m:]
        return s_new, g_new, certified_rate(ch, p, s_new, g_new)

    # both descents (see MULTIPLIER_EVALUATIONS), the lower exact rate kept
    return min((descended(value), descended(normalised)), key=lambda found: found[2])


def _top(base: NDArray[np.complex128], rows: NDArray[np.complex128],
         into: NDArray[np.complex128], scale: NDArray[np.float64], skew: NDArray[np.float64]
         ) -> tuple[float, NDArray[np.complex128]]:
    """Top eigenpair of ``H = base + R^H S R + Y S^{-1} Y^H``, ``Y = into + i R^H G``: one
    n x 2m product and the top of one Hermitian eigenproblem (dense: the optimiser drives the
    top eigenvalues together, where Lanczos needs hundreds of products, measured)."""
    y = into + 1j * rows.conj().T * skew
    left = np.hstack([rows.conj().T * scale, y / scale])
    h = base + left @ np.vstack([rows, y.conj().T])
    n = base.shape[0]
    vals, vecs = scipy.linalg.eigh((h + h.conj().T) / 2.0, subset_by_index=[n - 1, n - 1],
                                   driver="evr", check_finite=False)
    return float(vals[-1]), vecs[:, -1]


@dataclass(frozen=True)
class SmoothedTop:
    """``value`` = ``(t log sum_i exp(lambda_i / t)) / 2`` over the eigenvalues of
    ``Q^{-1} Z Q^{-H}``, ``grad_q`` its gradient as ``d value = Re tr(dQ^H grad_q)``, and the
    generalized eigenvectors v (``Z v = lambda P v``, ``v^H P v = 1``) with their soft-max
    ``weights``."""

    value: float
    grad_q: NDArray[np.complex128]
    vectors: NDArray[np.complex128]
    weights: NDArray[np.float64]


def smoothed_top(q: NDArray[np.complex128], z: NDArray[np.complex128],
                 flow: NDArray[np.complex128], temperature: float) -> SmoothedTop | None:
    """:class:`SmoothedTop` of ``Z = A^H P + P A + F + P R P`` at ``P = Q Q^H`` (F, R fixed
    Hermitian, the Riccati form of ``Z(0)``), ``flow`` = ``A + R P``; None when Q is singular.
    ``d lambda = v^H (dZ - lambda dP) v = 2 Re(v^H dP u)`` with ``u = (A + R P) v - lambda v / 2``
    and ``dP = dQ Q^H + Q dQ^H``, so ``grad_q = (W + W^H) Q`` for ``W = sum_i w_i u_i v_i^H``."""
    try:
        inverse = np.linalg.inv(q)
    except np.linalg.LinAlgError:
        return None
    h = inverse @ z @ inverse.conj().T
    vals, vecs = np.linalg.eigh((h + h.conj().T) / 2.0)
    weights = np.exp((vals - vals[-1]) / temperature)
    total = float(weights.sum())
    weights /= total
    v = inverse.conj().T @ vecs
    w = ((flow @ v - v * (vals / 2.0)) * weights) @ v.conj().T
    return SmoothedTop((float(vals[-1]) + temperature * math.log(total)) / 2.0,
                       (w + w.conj().T) @ q, v, weights)


def _riccati(ch: Channels, s: NDArray[np.float64], g: NDArray[np.float64], lo: float,
             hi: float) -> NDArray[np.complex128] | None:
    """The stabilizing Riccati solution at the least gamma in [lo, hi] (bisection to
    BISECTION_TOL) whose Hamiltonian has no imaginary eigenvalue; None when hi has one."""
    n = ch.n
    eye = np.eye(n)
    into = ch.input_matrix()
    tilted = ch.centre - 1j * (into * (g / s)) @ ch.rows
    r = (into / s) @ into.conj().T
    q = (ch.rows.conj().T * (s + g * g / s)) @ ch.rows
    ham0 = np.block([[tilted, r], [-q, -tilted.conj().T]])
    flip = np.concatenate([np.ones(n), -np.ones(n)])

    def separated(gamma: float) -> bool:
        if np.linalg.eigvals(tilted - gamma * eye).real.max() >= 0.0:
            return False
        vals = np.linalg.eigvals(ham0 - gamma * np.diag(flip))
        return bool(np.abs(vals.real).min() > IMAGINARY_TOL * np.abs(vals).max())

    if not separated(hi):
        return None
    lo = min(max(lo, 0.0), hi)
    while hi - lo > BISECTION_TOL * abs(hi):
        mid = (lo + hi) / 2.0
        if separated(mid):
            hi = mid
        else:
            lo = mid
    _, vecs, stable = scipy.linalg.schur(ham0 - hi * np.diag(flip), output="complex",
                                         sort="lhp")
    if stable != n:
        return None
    try:
        x = vecs[n:, :n] @ np.linalg.inv(vecs[:n, :n])
    except np.linalg.LinAlgError:
        return None
    x = (x + x.conj().T) / 2.0
    solution: NDArray[np.complex128] = (x / max(float(np.trace(x).real), 1e-300)).astype(
        np.complex128)
    return solution


def riccati_bound(ch: Channels, start: NDArray[np.complex128], *, lower: float = 0.0,
                  multipliers: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
                  sweeps: int = SWEEPS, beat: float = math.inf) -> RiccatiCertificate | None:
    """The smallest rate certified along ``sweeps`` alternations from the Lyapunov matrix
    ``start`` (e.g. the structured bound's) and ``multipliers`` (S, G; default S = I, G = 0),
    then polished (:func:`polish`) unless ``beat`` (a bound already had, e.g. the structured
    one) is out of its reach; ``lower`` (a rate no common P can beat, e.g. the attained alpha)
    floors the bisection. None when nothing finite is certified."""
    if len(ch.agents) == 0:
        return None
    p = start / max(float(np.trace(start).real), 1e-300)
    m = len(ch.agents)
    s, g = multipliers if multipliers is not None else (np.ones(m), np.zeros(m))
    try:
        s, g, rate = _multipliers(ch, p, s, g)
    except np.linalg.LinAlgError:
        return None
    best = RiccatiCertificate(rate, p, s, g, 0)
    for sweep in range(1, sweeps + 1):
        if not math.isfinite(best.circular):
            break
        try:
            x = _riccati(ch, s, g, lower, best.circular)
            if x is None:
                break
            s, g, rate = _multipliers(ch, x, s, g)
        except np.linalg.LinAlgError:
            break
        if rate < best.circular:
            done = rate > (1.0 - PROGRESS) * best.circular
            best = RiccatiCertificate(rate, x, s, g, sweep)
            if done:
                break
    if not math.isfinite(best.circular):
        return None
    worth = ch.n <= POLISH_MAX_AGENTS and best.circular < POLISH_REACH * beat
    return polish(ch, best) if worth else best


def polish(ch: Channels, found: RiccatiCertificate) -> RiccatiCertificate:
    """``found`` improved by L-BFGS-B on the smoothed rate in (Q, log s, g) jointly, P = Q Q^H
    (see the module docstring); ``found`` itself unless the polished rate is lower. Q = L R
    with L the Cholesky factor of ``found``'s P and R from the identity, and the rate divided by
    ``found``'s: L-BFGS-B's first steps and its tolerances then see a problem of unit scale
    (measured at eps*: small_world n = 47 1.522 -> 1.507 alpha in the same evaluations)."""
    from scipy.optimize import minimize  # here: every margins run imports this module

    n, m = ch.n, len(found.scales)
    chol = np.linalg.cholesky((found.lyapunov + found.lyapunov.conj().T) / 2.0)
    smooth = _SmoothRate(ch, chol.astype(np.complex128), abs(found.circular))
    eye = np.eye(n)
    x = np.concatenate([eye.ravel(), np.zeros(n * n), np.log(found.scales), found.skew])
    bounds = [(None, None)] * (2 * n * n) + [(-LOG_SCALE_BOUND, LOG_SCALE_BOUND)] * m + [
        (None, None)] * m
    evaluations = int(np.clip(POLISH_WORK / n ** 3, *POLISH_EVALUATIONS)) // POLISH_STAGES
    best, temperature, stalled = found, POLISH_START * 2.0 * abs(found.circular), 0
    for _ in range(POLISH_STAGES):
        with np.errstate(all="ignore"):
            step = minimize(smooth.value, x, args=(temperature,), jac=True, method="L-BFGS-B",
                            bounds=bounds, options={"maxfun": evaluations,
                                                    "maxiter": evaluations})
        if not np.all(np.isfinite(step.x)):
            break
        x = step.x
        q, scales, skew = smooth.unpack(x)
        p = q @ q.conj().T
        size = max(float(np.trace(p).real), 1e-300)  # (P, S, G) / size certify the same rate
        p = p / size
        rate = certified_rate(ch, p, scales / size, skew / size)
        stalled = stalled + 1 if not rate < (1.0 - POLISH_PROGRESS) * best.circular else 0
        if rate < best.circular:
            best = RiccatiCertificate(rate, p.astype(np.complex128), scales / size,
                                      skew / size, found.sweeps)
        if stalled == 2:  # a warm temperature's step may not lower the maximum itself
            break
        temperature *= POLISH_SHRINK
    return best


class _SmoothRate:
    """:func:`smoothed_top` of (P = Q Q^H, S, G), divided by ``unit``, and its gradient in
    (Re R, Im R, log s, g), ``Q = basis R``: for each generalized
    eigenvector v, with ``b = Y^H v``, ``d lambda`` gains
    ``sum_k (|(C v)_k|^2 ds_k - |b_k|^2 ds_k / s_k^2 + 2 Re(conj b_k (-i) (C v)_k) dg_k / s_k)``,
    and ``d value = Re tr(dQ^H grad_q) = Re tr(dR^H basis^H grad_q)``."""

    def __init__(self, ch: Channels, basis: NDArray[np.complex128], unit: float = 1.0) -> None:
        self.ch = ch
        self.into = ch.input_matrix()  # B
        self.basis = basis
        self.unit = max(unit, 1e-300)

    def unpack(self, x: NDArray[np.float64]) -> tuple[NDArray[np.complex128],
                                                      NDArray[np.float64], NDArray[np.float64]]:
        """(Q, s, g)."""
        n2 = self.ch.n ** 2
        m = len(self.ch.agents)
        r = (x[:n2] + 1j * x[n2:2 * n2]).reshape(self.ch.n, self.ch.n).astype(np.complex128)
        q = self.basis @ r
        return q, np.exp(x[2 * n2:2 * n2 + m]), x[2 * n2 + m:]

    def value(self, x: NDArray[np.float64], t: float) -> tuple[float, NDArray[np.float64]]:
        ch = self.ch
        q, s, g = self.unpack(x)
        p = q @ q.conj().T
        y = p @ self.into + 1j * ch.rows.conj().T * g
        z = (ch.centre.conj().T @ p + p @ ch.centre + (ch.rows.conj().T * s) @ ch.rows
             + (y / s) @ y.conj().T)
        # A + R P of the Riccati form: Mc - i B S^{-1} G C + B S^{-1} B^H P = Mc + B S^{-1} Y^H
        top = smoothed_top(q, z, ch.centre + (self.into / s) @ y.conj().T, t)
        if top is None:
            return math.inf, np.zeros_like(x)
        b = y.conj().T @ top.vectors
        cv = ch.rows @ top.vectors
        grad_log = ((np.abs(cv) ** 2) @ top.weights * s - (np.abs(b) ** 2) @ top.weights / s) / 2
        grad_skew = (np.real(np.conj(b) * (-1j * cv)) @ top.weights) / s
        grad_r = self.basis.conj().T @ top.grad_q
        return top.value / self.unit, np.concatenate(
            [grad_r.real.ravel(), grad_r.imag.ravel(), grad_log, grad_skew]) / self.unit


def modal_bound(split: ModalSplit, structured: StructuredBound, eps: NDArray[np.float64]
                ) -> RiccatiCertificate | None:
    """The rate certified by the modal P and closed-form multipliers of the module docstring
    (O(n^3): forming P and :func:`certified_rate`; no eigenproblem beyond the split's), with
    ``structured``'s critical transform. None when nothing finite is certified."""
    ch = channels(split.network, split.pair, eps)
    if len(ch.agents) == 0:
        return None
    _, w, mv, nv, _ = split.basis
    a, b = split.critical
    stable = split.stable_order
    t = CriticalTransform(structured.rho, structured.coupling)
    live = ch.agents[: len(ch.agents) // 2]  # channels: p rows of live agents, then q rows
    reach = np.concatenate([cosine_reach(eps)[live], sine_reach(eps)[live]])
    modal_rows = np.vstack([mv[live], nv[live]])[:, stable] * reach[:, None]  # C V_s
    modal_into = w[stable][:, ch.agents].T  # (T B)_s in unit weights
    own = split.nominal.diagonal().real[stable]
    critical_u = reach[:, None] * np.vstack([mv[live], nv[live]])[:, [a, b]] @ t.inverse
    critical_b = (t.matrix @ w[[a, b], :])[:, ch.agents].T
    s = _scales(critical_b, critical_u)
    d, entry = _mode_weights(s, modal_rows, modal_into, own)
    binding = np.flatnonzero(entry > structured.critical)
    for _ in range(MIX_ROUNDS if len(binding) else 0):
        root = np.sqrt(d[binding])
        s = _scales(np.hstack([critical_b, modal_into[:, binding] * root]),
                    np.hstack([critical_u, modal_rows[:, binding] / root]))
        d, entry = _mode_weights(s, modal_rows, modal_into, own)
    rows = np.vstack([t.matrix @ w[[a, b], :], np.sqrt(d)[:, None] * w[stable]])
    # the slow block: the critical pair and the SLOW_MODES stable modes with the largest own
    # entries get a full P (in y = rows @ z, where the modal P is the identity), the rest keep
    # their weights; the multipliers stay those of the closed form
    chosen = np.argsort(-entry, kind="stable")[:SLOW_MODES]  # positions in stable
    slow = np.concatenate([[0, 1], 2 + chosen])
    root = np.sqrt(d[chosen])
    inverse = scipy.linalg.block_diag(t.inverse, np.diag(1.0 / root))  # of rows on these modes
    modes = np.concatenate([[a, b], stable[chosen]])
    kept = 1.0 - cosine_reach(eps)  # Mc = diag(kept) M0, so Mc V = diag(kept) M0 V
    block = _SlowBlock(rows[slow] @ (kept[:, None] * mv[:, modes]) @ inverse, s,
                       np.hstack([critical_u, modal_rows[:, chosen] / root]),
                       np.hstack([critical_b, modal_into[:, chosen] * root]))
    rows[slow] = block.factor().conj().T @ rows[slow]
    size = max(float(np.sum(np.abs(rows) ** 2)), 1e-300)  # tr P: P and S scaled together
    p = (rows.conj().T @ rows / size).astype(np.complex128)
    scales, skew = s / size, np.zeros(len(s))
    rate = certified_rate(ch, p, scales, skew)
    return RiccatiCertificate(rate, p, scales, skew, 0) if math.isfinite(rate) else None


MIX_ROUNDS = 3  # alternations "multipliers for the binding coordinates, then mode weights"
# the slow block's size: seeded n = 1000 at eps = 1e-3 (modal P 0.55), with the sharper
# temperature alone 30 / 60 / 100 / 200 modes certify 0.32 / 0.28 / 0.24 / 0.22 (1.4 s CPU
# at 100 modes, 8.4 s at 200); 100 with both temperatures 0.19
SLOW_MODES = 100
# the block's top eigenvalue smoothed by log-sum-exp at these temperatures (relative to its
# modal value), one L-BFGS-B run each: the sharper run alone stops at a P whose couplings
# to the fast modes certify 0.22 against 0.19 at n = 1000
SLOW_TEMPERATURES = (0.1, 0.03)
SLOW_EVALUATIONS = 150  # per temperature (300: 0.1913 against 0.1917 at n = 1000, +0.6 s)


def _scales(into: NDArray[np.complexfloating], rows: NDArray[np.complexfloating]
            ) -> NDArray[np.float64]:
    """Per channel, the s minimising ``sum_r s |u_r|^2 + |b_r|^2 / s`` over the coordinates r
    (columns: ``b = (T B)_r``, ``u = (C T^{-1})_r``): ``||b|| / ||u||``, kept in range."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.linalg.norm(into, axis=1) / np.linalg.norm(rows, axis=1)
    s = np.where(np.isfinite(s) & (s > 0), s, 1.0)
    out: NDArray[np.float64] = np.clip(s, math.exp(-LOG_SCALE_BOUND), math.exp(LOG_SCALE_BOUND))
    return out


def _mode_weights(s: NDArray[np.float64], rows: NDArray[np.complexfloating],
                  into: NDArray[np.complexfloating], own: NDArray[np.float64]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per stable mode j, the weight d_j minimising its own entry
    ``Re lambda_j + (sum_k s_k |C_k v_j|^2 / d_j + d_j sum_k |W_{j,i_k}|^2 / s_k) / 2`` for the
    multipliers s, and that least entry ``Re lambda_j + sqrt(A_j B_j)`` (a rate)."""
    spread = s @ np.abs(rows) ** 2
    gather = (1.0 / s) @ np.abs(into) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.sqrt(spread / gather)
    d = np.where(np.isfinite(d) & (d > 0), d, 1.0)
    return d, own + np.sqrt(spread * gather)


class _SlowBlock:
    """The slow coordinates' block of ``x^H H x`` for ``P = Q Q^H`` there (fixed multipliers,
    G = 0): ``Z = A^H P + P A + U^H S U + P R P``, ``R = B S^{-1} B^H`` (B = ``into``^T), and
    the block's rate ``lambda_max(Q^{-1} Z Q^{-H}) / 2``, lowered from Q = I (the modal P)."""

    def __init__(self, centre: NDArray[np.complex128], s: NDArray[np.float64],
                 rows: NDArray[np.complex128], into: NDArray[np.complex128]) -> None:
        self.centre = centre
        self.fixed = (rows.conj().T * s) @ rows
        self.spread = (into.T / s) @ into.conj()
        self.k = centre.shape[0]

    def smoothed(self, x: NDArray[np.float64], temperature: float
                 ) -> tuple[float, NDArray[np.float64]]:
        """:func:`smoothed_top` at Q of ``x`` = (Re Q, Im Q), and its gradient there."""
        k = self.k
        q = (x[: k * k] + 1j * x[k * k:]).reshape(k, k)
        p = q @ q.conj().T
        pa = p @ self.centre
        top = smoothed_top(q, pa.conj().T + pa + self.fixed + p @ self.spread @ p,
                           self.centre + self.spread @ p, temperature)
        if top is None:
            return math.inf, np.zeros_like(x)
        return top.value, np.concatenate([top.grad_q.real.ravel(), top.grad_q.imag.ravel()])

    def factor(self) -> NDArray[np.complex128]:
        """Q after one L-BFGS-B run per SLOW_TEMPERATURES (each relative to the block's modal
        top eigenvalue); the identity when that fails or does not lower the block's rate."""
        from scipy.optimize import minimize  # here: every margins run imports this module

        k = self.k
        identity = np.concatenate([np.eye(k).ravel(), np.zeros(k * k)])
        start = self.smoothed(identity, 1e-300)[0]
        x = identity
        for relative in SLOW_TEMPERATURES:
            with np.errstate(all="ignore"):
                run = minimize(self.smoothed, x, args=(relative * abs(start),), jac=True,
                               method="L-BFGS-B",
                               options={"maxfun": SLOW_EVALUATIONS, "maxiter": SLOW_EVALUATIONS})
            if np.all(np.isfinite(run.x)):
                x = run.x
        if not self.smoothed(x, 1e-300)[0] < start:
            x = identity
        out: NDArray[np.complex128] = (x[: k * k] + 1j * x[k * k:]).reshape(k, k)
        return out
