"""Certified upper bound on the growth rate for time-varying gain errors.

:func:`certified_bound` runs the structured modal bound (:mod:`gtp.solvers.structured`, O(n^3),
every size and eps); where it is not already tight, the full-matrix Riccati bound
(:mod:`gtp.solvers.riccati`, O(n^3) per step) started from its Lyapunov matrix up to
RICCATI_MAX_AGENTS, above it the same certificate with a modal P and closed-form multipliers
(:func:`gtp.solvers.riccati.modal_bound`), and for small designs still not tight the SDP below
(a Clarabel bisection up to SDP_MAX_AGENTS, one solve up to ONE_SOLVE_MAX_AGENTS, and up to
ONE_SOLVE_FAR_AGENTS where the bound is still far above alpha); it reports the
smallest bound. A failure of any is a status with a reason, never an exception.

SDP (cvxpy + Clarabel).

A is block diagonal for every dtheta in the unitary basis ``I (x) [r, conj r, axis]`` (see
:mod:`gtp.analysis.sensitivity`): ``x' = A(dtheta(t)) x`` splits into ``z' = M(dtheta(t)) z`` on
``C^n (x) r``, its complex conjugate, and (3-D only) the axis part ``-diag(g) - L``.

Circular part. ``M(dtheta) = diag(cos dtheta) M0 + diag(sin dtheta) N0`` exactly, i.e.
``M = Mc + sum_i e_i (pt_i M0_i + q_i N0_i)`` with Mc = diag(1 + p_c) M0 and two real parameters
per agent, ``pt_i = cos dtheta_i - 1 - p_c`` in ``[-r_p, r_p]`` and ``q_i = sin dtheta_i`` in
``[-r_q, r_q]`` (``p_c = -r_p = (cos eps - 1)/2``, ``r_q = sin eps``): a structured LFT
``M = Mc + B Delta C`` with ``B = [I, I]``, ``C = [diag(r_p) M0; diag(r_q) N0]``, Delta real
diagonal with entries in [-1, 1]. Quadratic stability of ``M - gamma I`` with a common Lyapunov
matrix ``P = Q^{-1}`` follows from the S-procedure (dual form, which is linear in the data):

    ``[[Mc Q + Q Mc^H - 2 gamma Q + B D B^H,  Q C^H + i B G],
       [C Q - i G B^H,                        -D         ]] < 0``

with ``D = diag(d) > 0`` and ``G = diag(g)`` real. The G-scaling is the one real parameters allow
in a complex system (``Im(conj(z_k) delta_k z_k) = 0``): it roughly halves the bound here. Then
``d/dt z^H P z <= 2 gamma z^H P z`` for every measurable ``dtheta(t)`` in the box.

Axis part (3-D). ``-diag(g) - L`` is Metzler with row sums ``-g_i``, so its infinity-norm
logarithmic norm is ``-min_i g_i``: growth ``<= -min over the box of g_i``, also time-varying.

Bisection on gamma, the LMI compiled once per n (cvxpy Parameters). Each solution is checked
a posteriori in numpy: the smallest gamma that the returned (Q, D, G) itself certifies
(a generalized eigenvalue via the Schur complement) is the bound reported, so it does not rest on
the solver's tolerances.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair
from gtp.analysis.sensitivity import (
    cosine_reach,
    nominal_blocks,
    sine_reach,
)
from gtp.solvers.riccati import (
    RiccatiCertificate,
    adjoint,
    certified_rate,
    channels,
    largest_generalized,
    modal_bound,
    polish,
    riccati_bound,
)
from gtp.solvers.status import SolverStatus
from gtp.solvers.structured import ModalSplit, StructuredBound, lyapunov_matrix, structured_bound

REL_TOL = 1e-2  # bisection stops when (upper - lower) <= REL_TOL * upper
FIRST_STEP = 0.25  # first gamma tried: (1 + FIRST_STEP) * lower, typical of the gaps seen
MAX_SOLVES = 24
# The LMI's sparsity pattern is nearly dense; chordal decomposition only adds iterations here.
CLARABEL_SETTINGS = {"chordal_decomposition_enable": False, "tol_gap_abs": 1e-7,
                     "tol_gap_rel": 1e-7, "tol_feas": 1e-7}
STRICT = 1e-9  # relative margin making the a-posteriori certificate strict
# The LMI is a 4n x 4n real PSD cone whose KKT block Clarabel factors densely: time grows like
# n^6 and memory like n^4 (n = 10: ~8 s, n = 20: ~7 min and 1.5 GB): the SDP only refines small
# designs, and only where the structured bound leaves a gap worth the time.
SDP_MAX_AGENTS = 7
# Above it, up to ONE_SOLVE_MAX_AGENTS, where the bound is still ONE_SOLVE_WORTH times the
# attained alpha: one solve of the same LMI (constants, not Parameters: cvxpy's parametrised
# form grows like n^6) at gamma = ONE_SOLVE_TARGET * lower, by Clarabel up to
# CLARABEL_ONE_SOLVE_AGENTS (n = 10: 0.7-1 s) and by SCS above (a first-order splitting method,
# one eigendecomposition of the cone's matrix per iteration; Clarabel took 421 s CPU and 4.4 GB
# for one solve at n = 32, SCS 2-8 s), then polished (:func:`_polished_adjoint`). Its solution
# is only a candidate: the bound is what is verified of it, as for the bisection's.
ONE_SOLVE_MAX_AGENTS = 40
# Above it, up to ONE_SOLVE_FAR_AGENTS, only where the bound is still ONE_SOLVE_FAR times alpha
# (SCS's iterations there cost 20-60 s CPU: leader_cycles n = 44 at eps* 3.12 -> 1.08 alpha in
# 19 s, n = 57 4.79 -> 1.21 in 45 s, where modes decaying at 3e-4..1.4e-3 1/s sit within 0.003
# rad/s of each critical frequency and the Riccati bound stalls far above the LMI's optimum).
# A sweep does not run it (K bounds, K solves: see :func:`gtp.solvers.margin.sweep`).
ONE_SOLVE_FAR_AGENTS = 60
ONE_SOLVE_FAR = 2.5
CLARABEL_ONE_SOLVE_AGENTS = 12
# Up to here, where SCS's attempts leave the bound above ONE_SOLVE_WORTH, one Clarabel solve in
# modal coordinates (interior point: accurate where SCS's first-order solutions certify nothing
# near alpha; follower_edge n = 17 of seed 8 at eps*: SCS 59x-1.5e7x, Clarabel 1.22x alpha in
# 21 s CPU and 530 MB; its cost grows like n^6)
CLARABEL_FALLBACK_AGENTS = 18
ONE_SOLVE_WORTH = 1.5
ONE_SOLVE_TARGET = 1.2
ONE_SOLVE_RETRY = 2.0  # the second target, where the first leaves the bound above ONE_SOLVE_WORTH
SCS_SETTINGS = {"eps_abs": 1e-5, "eps_rel": 1e-5, "max_iters": 20000}
SDP_WORTH = 1.05  # run the SDP when structured alpha_upper / lower exceeds this
SDP_DIGITS = 3  # significant digits of an SDP bound (bisection to REL_TOL = 1e-2)
# The Riccati bound costs a few 2n x 2n Hamiltonian eigenproblems and L-BFGS-B steps of n x n
# eigenproblems per sweep (measured: n = 56 about 3 s CPU, see docs/performance.md); above this
# size its modal form (n = 1000: 2.6 s CPU, against ~9 s for each 2n x 2n Hamiltonian test)
RICCATI_MAX_AGENTS = 200
RICCATI_WORTH = 1.05  # run it when the structured alpha_upper / lower exceeds this
RICCATI_DIGITS = 4  # its rate is exact for the returned matrices; the matrices vary with BLAS
STRUCTURED_DIGITS = 6  # of the structured bound (deterministic up to rounding)
ARC_VERTICES_MAX_N = 10  # exact vertex check of the cos-term up to 2^10 vertices

_CVXPY_STATUS = {
    "optimal": SolverStatus.OPTIMAL,
    "optimal_inaccurate": SolverStatus.INACCURATE,
    "infeasible": SolverStatus.INFEASIBLE,
    "unbounded": SolverStatus.FAILED,
}


@dataclass(frozen=True)
class SdpCertificate:
    """The SDP's bound: ``circular`` with ``P M(dtheta) + M(dtheta)^H P <= 2 circular P`` for every
    dtheta in the box, P = ``lyapunov``; ``lower`` the largest gamma Clarabel found the LMI
    infeasible at (or the given lower bound)."""

    circular: float
    lower: float
    lyapunov: NDArray[np.complex128]
    status: SolverStatus
    solves: int
    multiplier: Multiplier


@dataclass(frozen=True)
class Certificate:
    """``alpha_upper`` bounds the growth rate of ``x' = A(dtheta(t)) x`` for every dtheta(t) in the
    box: ``max(circular, axis)``; None when nothing could be certified (then ``reason`` says
    why). ``method`` is "structured", "riccati" or "sdp" (whichever gave the smallest bound);
    ``structured``, ``riccati`` and ``sdp`` hold each method's result (None when not run or
    failed)."""

    alpha_upper: float | None
    circular: float | None
    axis: float | None  # 3-D only
    method: str | None
    reason: str | None
    structured: StructuredBound | None
    sdp: SdpCertificate | None
    split: ModalSplit
    riccati: RiccatiCertificate | None = None

    @property
    def certified(self) -> bool:
        return self.alpha_upper is not None

    @property
    def solves(self) -> int:
        return self.sdp.solves if self.sdp is not None else 0

    def lyapunov(self) -> NDArray[np.complex128]:
        """P on ``C^n (x) r`` with ``P M + M^H P <= 2 circular P`` over the box (n x n, O(n^3))."""
        if self.method == "sdp" and self.sdp is not None:
            return self.sdp.lyapunov
        if self.method == "riccati" and self.riccati is not None:
            return self.riccati.lyapunov
        if self.structured is None:
            raise ValueError("no certificate: nothing to build a Lyapunov matrix from")
        return lyapunov_matrix(self.split, self.structured)


@dataclass(frozen=True)
class Multiplier:
    """The S-procedure solution behind a certificate: Q = P^{-1}, D, G at gamma for box eps."""

    q: NDArray[np.complex128]
    d: NDArray[np.float64]
    g: NDArray[np.float64]
    gamma: float
    eps: NDArray[np.float64]


@dataclass
class _Lmi:
    problem: Any
    centre: Any
    channels: Any
    gamma: Any
    q: Any
    d: Any
    g: Any
    t: Any


@lru_cache(maxsize=8)
def _lmi(n: int) -> _Lmi:
    """max t s.t. F(Q, d, g; gamma) <= -t I, Q >= t I, tr Q = 1: always feasible, t > 0 iff
    gamma is certified; ``Q >= t I`` keeps P = Q^{-1} well conditioned, which keeps the cos-term
    added a posteriori small. Built once per n; the design enters through Parameters (DPP)."""
    import cvxpy as cp

    centre = cp.Parameter((n, n), complex=True)
    channels = cp.Parameter((n, n), complex=True)
    gamma = cp.Parameter(nonneg=True)
    return _built(n, centre, centre.H, channels, channels.H, gamma)


def _built(n: int, centre: Any, centre_h: Any, channels: Any, channels_h: Any, gamma: Any,
           inputs: NDArray[np.complex128] | None = None) -> _Lmi:
    """The LMI of :func:`_lmi` for its data: cvxpy Parameters (compiled once per n) or numpy
    constants (:func:`one_solve_bound`), with their conjugate transposes; ``inputs`` = B where
    the channels enter other than through the identity (other coordinates: ``B D B^H`` and
    ``i B G`` in place of D and i G)."""
    import cvxpy as cp

    q = cp.Variable((n, n), hermitian=True)
    d = cp.Variable(n, nonneg=True)
    g = cp.Variable(n)
    t = cp.Variable()
    spread = cp.diag(d) if inputs is None else inputs @ cp.diag(d) @ inputs.conj().T
    skew = cp.diag(g) if inputs is None else inputs @ cp.diag(g)
    x = centre @ q + q @ centre_h - 2 * gamma * q + spread
    y = q @ channels_h + 1j * skew
    f = cp.bmat([[x, y], [y.H, -cp.diag(d)]])
    problem = cp.Problem(cp.Maximize(t), [f << -t * np.eye(2 * n), q >> t * np.eye(n),
                                          cp.real(cp.trace(q)) == 1])
    return _Lmi(problem, centre, channels, gamma, q, d, g, t)


@dataclass(frozen=True)
class _Lft:
    """``M = centre + diag(q) N0 + diag(pt) M0``; ``channels = diag(r_q) N0`` (q_i / r_q_i in
    [-1, 1] is the LMI's uncertainty), ``m0`` and ``r_p`` for the a-posteriori pt term."""

    centre: NDArray[np.complex128]
    channels: NDArray[np.complex128]
    m0: NDArray[np.complex128]
    r_p: NDArray[np.float64]


def _lft(lap: NDArray[np.float64], pair: Pair, eps: NDArray[np.float64]) -> _Lft:
    m0, n0 = nominal_blocks(lap, pair)
    r_p = cosine_reach(eps)
    return _Lft((1.0 - r_p)[:, None] * m0, sine_reach(eps)[:, None] * n0, m0, r_p)


def certified_gamma(
    lft: _Lft, gamma: float,
    q: NDArray[np.complex128], d: NDArray[np.float64], g: NDArray[np.float64],
) -> tuple[float, float]:
    """Smallest gamma' that (Q, D, G) certifies for the q-channels alone and for the whole box
    (``inf`` unless Q > 0).

    q-channels: F < 0 iff D > 0 and ``S = X + Y D^{-1} Y^H < 0``; with
    ``X(gamma') = X(gamma) - 2 (gamma' - gamma) Q`` this is
    ``gamma' > gamma + lambda_max(Q^{-1/2} S Q^{-1/2}) / 2``. The pt term ``E = diag(pt) M0``
    (|pt_i| <= r_p_i ~ eps^2 / 4) is part of the nominal for the S-procedure, so the whole box
    needs ``S + E Q + Q E^H`` in place of S; that is convex in pt, hence checked exactly on the
    2^n vertices of the pt box (n <= ARC_VERTICES_MAX_N), otherwise bounded by
    ``||P^{1/2} E P^{-1/2}|| <= sum_i r_p_i sqrt(P_ii) sqrt(M0_i Q M0_i^H)`` (rank-one terms)."""
    q = (q + q.conj().T) / 2.0
    d = np.maximum(d, 1e-12 * max(float(d.max()), 1e-300))  # D must be strictly positive
    x = lft.centre @ q + q @ lft.centre.conj().T - 2.0 * gamma * q + np.diag(d)
    y = q @ lft.channels.conj().T + 1j * np.diag(g)
    s = x + (y / d) @ y.conj().T
    try:
        chol_inv = np.linalg.inv(np.linalg.cholesky(q)).astype(np.complex128)  # Q = C C^H
    except np.linalg.LinAlgError:
        return math.inf, math.inf
    shifted = gamma + largest_generalized(s, chol_inv) / 2.0
    n = q.shape[0]
    if n <= ARC_VERTICES_MAX_N:
        signs = np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
        e_q = (signs * lft.r_p)[:, :, None] * (lft.m0 @ q)[None, :, :]  # diag(pt) M0 Q
        whole = gamma + largest_generalized(s + e_q + e_q.conj().transpose(0, 2, 1),
                                            chol_inv) / 2.0
    else:
        p_diag = np.sum(np.abs(chol_inv) ** 2, axis=0)
        row_norms = np.real(np.einsum("ij,jk,ik->i", lft.m0, q, lft.m0.conj()))
        whole = shifted + float(lft.r_p @ np.sqrt(np.maximum(p_diag, 0.0)
                                                  * np.maximum(row_norms, 0.0)))
    return shifted, whole + STRICT * max(abs(whole), 1e-12)


def axis_bound(pair: Pair, eps: NDArray[np.float64]) -> float:
    """``-min_i min_{|dtheta| <= eps_i} g_f cos dtheta - omega_a sin dtheta`` (the axis part).
    ``g = |mu_a| cos(dtheta + phi)`` has its only minimum at ``dtheta + phi = pi (mod 2 pi)``."""
    amp = abs(pair.mu_a)
    phi = math.atan2(pair.omega_a, pair.g_f)
    worst = -math.inf
    for e in np.unique(eps):
        low = min(amp * math.cos(phi - e), amp * math.cos(phi + e))
        if abs(math.remainder(math.pi - phi, 2 * math.pi)) <= e:
            low = -amp
        worst = max(worst, -low)
    return worst


def _solve(lmi: _Lmi, gamma: float) -> tuple[float, SolverStatus]:
    import cvxpy as cp

    lmi.gamma.value = gamma
    # warm_start=False: a Clarabel solver re-used through update() keeps state from the
    # previous design, which made results depend on what was solved before.
    if not _solved(lmi.problem, solver=cp.CLARABEL, warm_start=False, **CLARABEL_SETTINGS):
        return -math.inf, SolverStatus.FAILED
    status = _CVXPY_STATUS.get(lmi.problem.status, SolverStatus.FAILED)
    value = lmi.t.value
    return (float(value) if value is not None else -math.inf), status


def _solved(problem: Any, **options: Any) -> bool:
    """``problem.solve(**options)``; False when the solver failed. Clarabel's Rust core reports
    internal faults as pyo3's PanicException, which derives from BaseException. A failed solve
    only loses that solve: every bound reported comes from multipliers re-checked in numpy."""
    import cvxpy as cp

    try:
        with warnings.catch_warnings():  # "inaccurate" is handled: the result is re-checked
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(**options)
    except cp.SolverError:
        return False
    except BaseException as err:
        if type(err).__name__ != "PanicException":
            raise
        return False
    return True


def sdp_bound(
    network: Network,
    pair: Pair,
    eps: NDArray[np.float64],
    *,
    lower: float = 0.0,
    rel_tol: float = REL_TOL,
) -> SdpCertificate | None:
    """The SDP's circular bound for the box eps (None when no solve could be certified).
    ``lower`` (e.g. the attained worst case alpha, which no common Lyapunov matrix can beat)
    starts the bisection."""
    n = network.n
    lft = _lft(network.laplacian, pair, eps)
    lmi = _lmi(n)
    lmi.centre.value = lft.centre
    lmi.channels.value = lft.channels
    lo = floor = max(lower, 0.0)
    scale = max(lo, float(np.abs(lft.channels).max()) * 1e-3, 1e-12)
    # hi: best q-channel bound (drives the bisection); best: best whole-box bound (reported).
    hi, best, status = math.inf, math.inf, SolverStatus.FAILED
    found: Multiplier | None = None
    gamma, solves = lo + FIRST_STEP * scale, 0
    while solves < MAX_SOLVES and (math.isinf(hi) or hi - lo > rel_tol * hi):
        t, st = _solve(lmi, gamma)
        solves += 1
        if lmi.q.value is not None and lmi.d.value is not None:
            part, whole = certified_gamma(lft, gamma, lmi.q.value, lmi.d.value, lmi.g.value)
            hi = min(hi, part)
            if whole < best:
                best, status = whole, st
                found = Multiplier(np.array(lmi.q.value), np.array(lmi.d.value),
                                   np.array(lmi.g.value), gamma, eps)
        if t <= 0.0 and gamma < hi:
            lo = max(lo, gamma)
        if hi < lo:  # a certificate beat an earlier "infeasible" claim: distrust the claims
            lo = floor
        gamma = 2.0 * gamma + scale if math.isinf(hi) else (lo + hi) / 2.0
    if found is None or not math.isfinite(best):
        return None
    return SdpCertificate(circular=best, lower=lo,
                          lyapunov=np.linalg.inv(found.q).astype(np.complex128), status=status,
                          solves=solves, multiplier=found)


def one_solve_bound(network: Network, pair: Pair, eps: NDArray[np.float64], *, lower: float,
                    split: ModalSplit | None = None) -> SdpCertificate | None:
    """One solve of the SDP's LMI at ``ONE_SOLVE_TARGET * lower`` (see SDP_MAX_AGENTS), then
    the polish, in the modal coordinates of ``split`` (:func:`modal_coordinates`). While the
    bound is still above ONE_SOLVE_WORTH times ``lower``: once more in the agents' coordinates
    (neither is always the better: follower_edge n = 26 at 1.7e-3 2.46 -> 1.19 alpha in modal
    coordinates, at 3e-2 1.15 -> 1.73), then both at ``ONE_SOLVE_RETRY * lower`` (where the
    LMI is infeasible at the first target its solution can certify far above it: follower_edge
    n = 24 at 1e-2 5.16 at 1.2 alpha, 1.52 at 2 alpha; follower_edge n = 17 of seed 8 at 1e-2
    10.2 / 8.45 at 1.2 alpha, no solution / 1.97 at 2 alpha, modal / agents); then, up to
    CLARABEL_FALLBACK_AGENTS, by Clarabel. The smallest; None when no solution certifies
    anything finite."""
    modal = modal_coordinates(split if split is not None else ModalSplit(network, pair))
    frames = [modal, None] if modal is not None else [None]
    clarabel = network.n <= CLARABEL_ONE_SOLVE_AGENTS
    attempts = [(frame, target, clarabel) for target in (ONE_SOLVE_TARGET, ONE_SOLVE_RETRY)
                for frame in frames]
    if not clarabel and network.n <= CLARABEL_FALLBACK_AGENTS:
        attempts.append((modal, ONE_SOLVE_TARGET, True))
    lft = _lft(network.laplacian, pair, eps)
    best: SdpCertificate | None = None
    for coordinates, target, interior in attempts:
        solved = _one_solve(network, pair, eps, lft, lower, coordinates, target, interior)
        if solved is not None and (best is None or solved.circular < best.circular):
            best = solved
        if best is not None and best.circular <= ONE_SOLVE_WORTH * lower:
            break
    return best


def _one_solve(network: Network, pair: Pair, eps: NDArray[np.float64], lft: _Lft,
               lower: float, modal: tuple[NDArray[np.complex128], NDArray[np.complex128]] | None,
               target: float, clarabel: bool) -> SdpCertificate | None:
    """The one solve at ``target * lower`` of the box's ``lft`` in the coordinates ``w = S z``
    of ``modal`` = (S, S^{-1}), or in the agents' (None), by Clarabel or by SCS."""
    import cvxpy as cp

    n = network.n
    gamma = target * max(lower, 1e-300)
    centre, rows, into = lft.centre, lft.channels, None
    if modal is not None:
        into, back = modal
        centre, rows = into @ centre @ back, rows @ back
    lmi = _built(n, centre, centre.conj().T, rows, rows.conj().T, gamma, inputs=into)
    options = ({"solver": cp.CLARABEL, **CLARABEL_SETTINGS} if clarabel
               else {"solver": cp.SCS, **SCS_SETTINGS})
    if not _solved(lmi.problem, **options):
        return None
    q, d, g = lmi.q, lmi.d, lmi.g
    if q.value is None or d.value is None or g.value is None:
        return None
    q_found = np.array(q.value)
    if modal is not None:
        q_found = back @ q_found @ back.conj().T
    found = Multiplier(q_found, np.array(d.value), np.array(g.value), gamma, eps)
    _, whole = certified_gamma(lft, gamma, found.q, found.d, found.g)
    polished = _polished_adjoint(network, pair, eps, found)
    if polished is not None and polished.circular < whole:
        whole, lyapunov = polished.circular, np.linalg.inv(polished.lyapunov)
    elif math.isfinite(whole):
        lyapunov = np.linalg.inv(found.q)
    else:
        return None
    status = _CVXPY_STATUS.get(lmi.problem.status, SolverStatus.FAILED)
    return SdpCertificate(circular=whole, lower=max(lower, 0.0),
                          lyapunov=lyapunov.astype(np.complex128), status=status, solves=1,
                          multiplier=found)


def modal_coordinates(split: ModalSplit) -> tuple[NDArray[np.complex128],
                                                   NDArray[np.complex128]] | None:
    """``(S, S^{-1})`` with ``S = diag(1 / |W_j|) W`` (W = V^{-1}, the left eigenvectors of M0,
    rows scaled to unit length); None where the modal basis is not finite. In ``w = S z`` the
    nominal is diagonal and the channels enter through rows of unit length, so SCS's
    first-order accuracy (eps 1e-5 of the data's scale, against rates of 1e-3) is spent on the
    certificate rather than on undoing the basis: measured at eps*, one solve certifies
    leader_cycles n = 34 1.39 -> 1.14 alpha (same CPU; eigenvalue condition 2.2), small_world
    n = 47 (above ONE_SOLVE_MAX_AGENTS) 1.85 -> 1.15, and follower_edge n = 10 (mode b nearly
    parallel to the follower's: condition 3.5e3) 2.49 -> 1.32, where Clarabel failed in the
    agents' coordinates. The LMI is congruent under every invertible S, so the certificate,
    checked back in z, does not depend on the choice, only the solver's accuracy does."""
    v, w, _, _, _ = split.basis
    lengths = np.linalg.norm(w, axis=1)
    if not (np.all(np.isfinite(lengths)) and np.all(lengths > 0) and np.all(np.isfinite(v))):
        return None
    return (w / lengths[:, None]).astype(np.complex128), (v * lengths).astype(np.complex128)


def _polished_adjoint(network: Network, pair: Pair, eps: NDArray[np.float64],
                      found: Multiplier) -> RiccatiCertificate | None:
    """The solver's (Q, D, G) is the S-procedure of the adjoint LFT
    (:func:`gtp.solvers.riccati.adjoint`) on the q-channels; with the p-channels added (the
    whole box, no a-posteriori term) it starts the joint polish there (a first-order solution
    stops short of the LMI's optimum). Its Q certifies the original with P = Q^{-1}."""
    ch = adjoint(channels(network, pair, eps))
    live = ch.agents[: len(ch.agents) // 2]  # p-channels of the live agents, then q-channels
    q = (found.q + found.q.conj().T) / 2.0
    d = np.maximum(found.d, 1e-12 * max(float(found.d.max()), 1e-300))[live]
    # a channel adds s |u|^2 + |b|^2 / s, |b| in proportion to its reach: s_p = s_q r_p / r_q
    ratio = (cosine_reach(eps) / sine_reach(eps))[live]
    scales = np.concatenate([d * ratio, d])
    skew = np.concatenate([np.zeros(len(live)), found.g[live]])
    start = RiccatiCertificate(certified_rate(ch, q, scales, skew), q, scales, skew, 0)
    if not math.isfinite(start.circular):
        return None
    return polish(ch, start)


def certified_bound(
    network: Network,
    pair: Pair,
    eps: NDArray[np.float64],
    *,
    lower: float = 0.0,
    split: ModalSplit | None = None,
    sdp: bool | None = None,
    riccati: bool | None = None,
) -> Certificate:
    """Upper bound ``alpha_upper`` on the growth rate for every time-varying ``dtheta(t)`` with
    ``|dtheta_i| <= eps_i`` (SPEC section 4). ``lower`` is a known lower bound (the attained
    alpha); ``split`` reuses the eps-independent modal data across calls; ``riccati`` and
    ``sdp`` force those bounds on or off (default: each runs where the design is small enough
    and the smaller bound so far exceeds ``RICCATI_WORTH`` / ``SDP_WORTH`` times ``lower``; the
    Riccati bound above SDP_MAX_AGENTS, or where the SDP is off, in its modal form above
    RICCATI_MAX_AGENTS).
    ``eps``: n bounds as :func:`gtp.solvers.worst_case.per_agent` checked them (trusted here)."""
    split = split if split is not None else ModalSplit(network, pair)
    structured, reasons = _structured(split, eps)
    circular = structured.circular if structured is not None else math.inf
    method = "structured" if structured is not None else None
    floor = max(lower, 1e-300)
    # up to SDP_MAX_AGENTS the SDP (P and multipliers jointly optimal) supersedes it; the paper's
    # Riccati bound costs 0.3 s CPU there and is looser (1.9x alpha at 1e-3)
    sdp_size = network.n <= SDP_MAX_AGENTS and sdp is not False
    run_riccati = riccati if riccati is not None else (
        not sdp_size and circular > RICCATI_WORTH * floor)
    scaled = _riccati(network, pair, eps, split, structured, lower) if run_riccati else None
    if run_riccati and scaled is None:
        reasons.append("the Riccati bound found no certifiable multiplier")
    if scaled is not None and scaled.circular < circular:
        circular, method = scaled.circular, "riccati"
    run_sdp = sdp if sdp is not None else (
        network.n <= SDP_MAX_AGENTS and np.all(eps > 0) and circular > SDP_WORTH * floor)
    solved = sdp_bound(network, pair, eps, lower=lower) if run_sdp else None
    one_solve = sdp is not False and not sdp_size and bool(np.all(eps > 0)) and lower > 0 and (
        (network.n <= ONE_SOLVE_MAX_AGENTS and circular > ONE_SOLVE_WORTH * floor)
        or (network.n <= ONE_SOLVE_FAR_AGENTS and circular > ONE_SOLVE_FAR * floor))
    if one_solve:
        run_sdp, solved = True, one_solve_bound(network, pair, eps, lower=lower, split=split)
    if run_sdp and solved is None:
        reasons.append("the SDP found no certifiable multiplier")
    if solved is not None and solved.circular < circular:
        circular, method = solved.circular, "sdp"
    axis = axis_bound(pair, eps) if network.dimension == 3 else None
    if method is None:
        return Certificate(None, None, axis, None, "; ".join(reasons) or "no bound", structured,
                           solved, split, scaled)
    upper = max(circular, axis) if axis is not None else circular
    upper = round_up(upper, _DIGITS[method])
    return Certificate(upper, circular, axis, method, None, structured, solved, split, scaled)


_DIGITS = {"structured": STRUCTURED_DIGITS, "riccati": RICCATI_DIGITS, "sdp": SDP_DIGITS}


def _riccati(network: Network, pair: Pair, eps: NDArray[np.float64], split: ModalSplit,
             structured: StructuredBound | None, lower: float) -> RiccatiCertificate | None:
    """The Riccati bound from the structured bound's Lyapunov matrix (the identity without one:
    the Riccati sweeps then find their own); above RICCATI_MAX_AGENTS its modal form, which
    needs the structured bound's critical transform."""
    if network.n > RICCATI_MAX_AGENTS:
        return modal_bound(split, structured, eps) if structured is not None else None
    start = (lyapunov_matrix(split, structured) if structured is not None
             else np.eye(network.n, dtype=np.complex128))
    beat = structured.circular if structured is not None else math.inf
    return riccati_bound(channels(network, pair, eps), start, lower=lower, beat=beat)


def round_up(value: float, digits: int) -> float:
    """``value`` rounded up to ``digits`` significant digits: still an upper bound, and the same
    number from process to process (the last digits of a bisection or of an SDP solve differ
    with BLAS threading and the solver's path; only the digits its tolerance supports are
    kept)."""
    if not math.isfinite(value) or value == 0.0:
        return value
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(abs(value))))
    return math.ceil(value * scale * (1 - 1e-15)) / scale


def _structured(split: ModalSplit, eps: NDArray[np.float64]
                ) -> tuple[StructuredBound | None, list[str]]:
    """The structured bound, or None and why (a singular eigenvector basis or a Lyapunov
    equation without a positive solution: a defective or nearly defective Laplacian)."""
    try:
        found = structured_bound(split, eps)
    except (np.linalg.LinAlgError, ValueError) as err:
        return None, [f"structured bound unavailable ({err})"]
    if not math.isfinite(found.circular):
        return None, ["structured bound is not finite (ill-conditioned modal basis)"]
    return found, []
