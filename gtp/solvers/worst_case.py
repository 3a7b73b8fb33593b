"""Worst-case growth of every mode and decay of the critical modes over a box of gain-angle errors.

``alpha`` is the worst spectral abscissa over ``|dtheta_i| <= eps_i``: the largest real part of ANY
eigenvalue of ``A(theta_f + dtheta)``, computed from the exact split of A into the complex n x n
plane block ``M(d) = diag(cos d) M0 + diag(sin d) N0`` and (3-D) the real axis block
``-diag(g) - L`` (:mod:`gtp.analysis.modes`). ``beta`` is the largest decay rate of the two critical
modes, each followed by continuation from its nominal eigenvalue.

The abscissa is a maximum over branches and nonsmooth where they cross, but
``max_box max_j Re lambda_j = max_j max_box Re lambda_j``: each branch j (the critical pair and the
slowest other modes, ranked by their first-order reach over the box) is maximised on its own, where
it is smooth, by the eigenpair NLP

    max  +-Re(lambda)   over dtheta, v in C^n, lambda in C
    s.t. M(theta_f + dtheta) v = lambda v,   u^H v = 1,   |dtheta_i| <= eps_i

(u the branch's eigenvector at the start: the normalisation follows the branch). Every witness,
every start, every box vertex the sensitivities of the slow modes point to, the uniform vertices
(the axis block's worst case) and the caller's ``warm`` witnesses (a smaller box's answers, which
lie in this box) are then ranked by the all-mode abscissa; from the best one the branch on top
there is ascended again (an active-branch step: where two branches cross, the one on top is the
one to push), until the abscissa stops rising. So the answer is never below a vertex, a start or a
warm witness, and a sweep that passes its witnesses along never falls. Branches whose first-order
spread cannot reach the critical modes' top (``REACH_SLACK``) are not maximised (their vertex
stays in the pool). beta is found the same way: each critical branch pushed down from its
vertex, its starts and the pool's points where it is lowest (seeded samples of the box among them
for small n), followed from its nominal eigenvalue with refined steps in a cluster.

Up to ``IPOPT_MAX_AGENTS`` the NLP is solved by CasADi + IPOPT (built once per n, the design as
parameters); above, its dense n x n data make IPOPT too costly, and the same branch problem is
solved by L-BFGS-B on ``Re lambda_j(dtheta)`` itself: the eigentriple follows the branch by inverse
iteration (one LU of the n x n block per evaluation; from ``MODAL_MIN_AGENTS`` agents, where the LU
costs ~0.1 s at n = 1000, by Davidson iteration preconditioned with the nominal eigenbasis: O(n^2)
per step, the LU only where it does not converge), the analytic gradient is
``d lambda / d dtheta_i = conj(w_i) (dM/d dtheta_i v)_i / (w^H v)``. The reported rate is numpy's on
the full dn x dn A up to ``IPOPT_MAX_AGENTS``, the blocks' numpy eigenvalues (the same spectrum) up
to ``DENSE_MAX_AGENTS``, and above that the top branch's eigenvalue checked on the full A by its
residual ``||A (v (x) r) - lambda v (x) r||`` (Bauer-Fike).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lu_factor, lu_solve

if TYPE_CHECKING:  # scipy.sparse and scipy.optimize serve large n only: imported there
    from scipy.sparse import csr_matrix

from gtp.analysis.modes import (
    NominalModes,
    abscissa,
    axis_blocks,
    follow,
    mode_rates,
    nominal_modes,
)
from gtp.analysis.network import Network, gain_for_angle
from gtp.analysis.pattern import Pair
from gtp.analysis.rotation import rotation_eigenvector
from gtp.analysis.sensitivity import nominal_blocks
from gtp.errors import InvalidDesign
from gtp.solvers.status import IPOPT_STATUS, SolverStatus

MODES = ("a", "b")
DEFAULT_STARTS = 2  # random starts per (branch, direction), after the sensitivity vertex
IPOPT_MAX_AGENTS = 20  # above: L-BFGS-B on the eigenvalue (see the module docstring)
DENSE_MAX_AGENTS = 400  # up to: every mode from numpy eigenvalues of the blocks at each candidate
LARGE_STARTS_MAX_AGENTS = 200  # above: the sensitivity vertex only (one LU costs ~0.1-0.5 s)
OTHER_BRANCHES = 3  # slowest other modes (by first-order reach) maximised on their own
REACH_SLACK = 4.0  # ... unless 4x their first-order spread leaves them below the critical top
WARM_TRACKED = 2  # leading warm witnesses valued whatever their prediction (a sweep's last answer)
POOL_OTHERS = 12  # other modes whose sensitivity vertices join the candidate pool (small n)
POLISH_ROUNDS = 3  # active-branch ascents from the best candidate
POOL_SAMPLES = 32  # seeded uniform points of the box in the candidate pools (small n)
POOL_DESCENTS = 2  # best points of that pool each critical mode is pushed down from
EXACT_CHECKED = 3  # candidates whose every mode is computed (above IPOPT_MAX_AGENTS)
GRADIENT_ITERATIONS = 60
GRADIENT_FTOL = 1e-12  # L-BFGS-B stops when a step gains less (rates ~1e-3: 1e-9 relative)
GRADIENT_GTOL = 1e-10  # ... or the projected gradient is this small
LARGE_GRADIENT_ITERATIONS = 8  # above LARGE_STARTS_MAX_AGENTS: after the vertex hops
VERTEX_HOPS = 4
RESIDUAL_TOL = 1e-8  # relative residual on the full A for a reported eigenvalue
SNAP_TOL = 1e-6  # relative: an IPOPT coordinate this close to a bound is tried on the bound
CLUSTER_REACH = 2.0  # an eigenvalue within this many first-order reaches of a critical one
MODAL_MIN_AGENTS = 200  # from: Davidson eigentriples, not an LU (a worst case at eps = 1e-3,
# measured: n = 100 0.41 s CPU with the LU against 0.73 s, n = 200 1.23 against 0.97 s)
MODAL_ITERATIONS = 30  # Davidson expansions per side before falling back to the LU
MODAL_TOL = 1e-12  # residual ||M v - lambda v|| relative to ||M0||_1 that ends an iteration


@dataclass(frozen=True)
class Extreme:
    """One (branch, direction) result: the branch's real part at ``delta_theta``. ``mode`` is
    "a", "b" or "other" (then ``nominal`` says which: its eigenvalue at dtheta = 0)."""

    mode: str
    direction: str  # "max" or "min"
    rate: float
    eigenvalue: complex
    delta_theta: NDArray[np.float64]
    status: SolverStatus
    nominal: complex = 0j


@dataclass(frozen=True)
class WorstCase:
    """``alpha`` = worst spectral abscissa over the box (every mode), reached at ``delta_theta``
    by ``mode`` ("a", "b" or "other"; ``nominal`` its eigenvalue at dtheta = 0, ``eigenvalue`` at
    the witness); ``beta`` = largest decay rate ``-min Re(lambda_k)`` of the critical modes
    (followed by continuation), reached at ``beta_delta_theta``; ``reason`` names a near-degenerate
    cluster around a critical mode (None when there is none)."""

    alpha: float
    beta: float
    mode: str
    delta_theta: NDArray[np.float64]
    beta_mode: str
    beta_delta_theta: NDArray[np.float64]
    status: SolverStatus
    extremes: tuple[Extreme, ...]
    bound: NDArray[np.float64]
    eigenvalue: complex = 0j
    nominal: complex = 0j
    reason: str | None = None

    @property
    def witnesses(self) -> tuple[NDArray[np.float64], ...]:
        """Every witness found: warm starts for a larger box (they lie inside it)."""
        return (self.delta_theta, self.beta_delta_theta,
                *(e.delta_theta for e in self.extremes))


Bound = float | list[float] | NDArray[np.float64]


def per_agent(bound: Bound, n: int, field: str = "bound") -> NDArray[np.float64]:
    """Per-agent bounds ``0 <= eps_i < pi`` from a scalar or a list of n values (a zero bound is
    an exactly known gain). ``field`` names the parameter in the error: the edge passes the
    document's field, the solvers their own parameter."""
    eps = np.broadcast_to(np.asarray(bound, dtype=np.float64), (n,)) if np.ndim(bound) == 0 \
        else np.asarray(bound, dtype=np.float64)
    if eps.shape != (n,):
        raise InvalidDesign(field, f"needs one value per agent ({n}), got {eps.size}")
    if not np.all(np.isfinite(eps)) or np.any(eps < 0):
        raise InvalidDesign(field, "every bound must be a finite number >= 0 (rad)")
    if np.any(eps >= np.pi):
        raise InvalidDesign(field, "bounds must be below pi (rad)")
    return np.array(eps)


@lru_cache(maxsize=16)
def _eigenpair_nlp(n: int) -> Any:
    """IPOPT solver for the eigenpair NLP of size n, built once and reused for every design.

    x = [dtheta (n), Re v (n), Im v (n), Re lambda, Im lambda];
    p = [Re M0, Im M0, Re N0, Im N0 (column-major n x n each), Re u, Im u, sign]."""
    import casadi as ca

    x = ca.SX.sym("x", 3 * n + 2)
    p = ca.SX.sym("p", 4 * n * n + 2 * n + 1)
    d, vr, vi, lr, li = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n], x[3 * n + 1]
    mats = [ca.reshape(p[k * n * n:(k + 1) * n * n], n, n) for k in range(4)]
    ur, ui = p[4 * n * n:4 * n * n + n], p[4 * n * n + n:4 * n * n + 2 * n]
    sign = p[-1]
    mvr, mvi = mats[0] @ vr - mats[1] @ vi, mats[0] @ vi + mats[1] @ vr
    nvr, nvi = mats[2] @ vr - mats[3] @ vi, mats[2] @ vi + mats[3] @ vr
    c, s = ca.cos(d), ca.sin(d)
    g = ca.vertcat(
        c * mvr + s * nvr - (lr * vr - li * vi),
        c * mvi + s * nvi - (lr * vi + li * vr),
        ca.dot(ur, vr) + ca.dot(ui, vi) - 1.0,  # Re(u^H v) = 1
        ca.dot(ur, vi) - ca.dot(ui, vr),  # Im(u^H v) = 0
    )
    opts: dict[str, Any] = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.tol": 1e-12, "ipopt.max_iter": 100}
    return ca.nlpsol("eigenpair", "ipopt", {"x": x, "p": p, "f": -sign * lr, "g": g}, opts)


@dataclass(frozen=True)
class _Resolvent:
    """The plane block's data for eigentriples without an LU (:func:`_modal_triple`), built once
    per design: L (sparse: ``M(d) u = -g o u - e^{i theta} o (L u)`` costs one product with L),
    the nominal eigenbasis (``(M0 - z)^{-1} = V (Lambda - z)^{-1} W``: the preconditioner) and
    ``||M0||_1`` (the residual's scale). The eigenvectors are kept in single precision: the
    products with them are the iteration's cost (memory-bound: half the bytes, half the time),
    and a preconditioner's rounding only slows convergence, the residual is M(d)'s own in double.
    The conjugate transposes are stored: the left side would otherwise copy two n x n matrices
    per use."""

    lap: csr_matrix
    lap_t: csr_matrix
    right: NDArray[np.complex64]  # V
    left: NDArray[np.complex64]  # W = V^{-1}
    right_h: NDArray[np.complex64]  # V^H
    left_h: NDArray[np.complex64]  # W^H
    nominal: NDArray[np.complex128]
    scale: float


@dataclass(frozen=True)
class _Problem:
    network: Network
    pair: Pair
    eps: NDArray[np.float64]
    m0: NDArray[np.complex128]
    n0: NDArray[np.complex128]
    modes: NominalModes
    resolvent: _Resolvent | None = None

    @property
    def n(self) -> int:
        return self.network.n

    @property
    def critical(self) -> tuple[int, int]:
        return self.modes.critical

    def block(self, delta: NDArray[np.float64]) -> NDArray[np.complex128]:
        return np.cos(delta)[:, None] * self.m0 + np.sin(delta)[:, None] * self.n0

    def right(self, j: int) -> NDArray[np.complex128]:
        v = self.modes.right[:, j]
        return v / np.linalg.norm(v)

    def left(self, j: int) -> NDArray[np.complex128]:
        """w with ``w^H M0 = lambda_j w^H`` (a row of V^{-1}, conjugated)."""
        w = self.modes.left[j, :].conj()
        return w / np.linalg.norm(w)

    def label(self, j: int) -> str:
        a, b = self.critical
        return "a" if j == a else "b" if j == b else "other"

    def predicted(self, j: int, delta: NDArray[np.float64]) -> complex:
        return complex(self.modes.eigenvalues[j] + self.modes.sensitivity[:, j] @ delta)

    def system(self, delta: NDArray[np.float64]) -> NDArray[np.float64]:
        th = self.pair.theta_f + delta
        return self.network.system_matrix(th, gain_for_angle(self.pair.mu_a, th))


# The eps-independent part of the last problem: a margin search solves the same design at
# several eps, and at n = 300 the modal data cost ~0.5 s.
_LAST: list[tuple[Network, Pair, _Problem]] = []


def _problem(network: Network, pair: Pair, eps: NDArray[np.float64]) -> _Problem:
    last = _LAST[0] if _LAST else None  # one read: other threads may replace the entry
    if last is not None and last[0] is network and last[1] is pair:
        return dataclasses.replace(last[2], eps=eps)
    lap, n = network.laplacian, network.n
    m0, n0 = nominal_blocks(lap, pair)
    modes = nominal_modes(network, pair)
    prob = _Problem(network=network, pair=pair, eps=eps, m0=m0, n0=n0, modes=modes,
                    resolvent=_resolvent(lap, m0, modes) if n >= MODAL_MIN_AGENTS else None)
    _LAST[:] = [(network, pair, prob)]  # a slice assignment: atomic under the GIL
    return prob


def _resolvent(lap: NDArray[np.float64], m0: NDArray[np.complex128], modes: NominalModes
               ) -> _Resolvent:
    from scipy.sparse import csr_matrix

    n = len(lap)
    v, w = modes.right[:, :n].astype(np.complex64), modes.left[:n, :].astype(np.complex64)
    return _Resolvent(
        lap=csr_matrix(lap), lap_t=csr_matrix(lap.T), right=v, left=w,
        right_h=np.ascontiguousarray(v.conj().T), left_h=np.ascontiguousarray(w.conj().T),
        nominal=modes.eigenvalues[:n], scale=float(np.abs(m0).sum(axis=0).max()))


def _plane_others(prob: _Problem, count: int) -> list[int]:
    """The ``count`` non-critical plane modes with the largest first-order reach over the box."""
    n = prob.n
    reach = prob.modes.reach(prob.eps)[:n]
    order = [int(j) for j in np.argsort(-reach, kind="stable") if j not in prob.critical]
    return order[:count]


def _vertex(prob: _Problem, j: int, sign: float) -> NDArray[np.float64]:
    """The box vertex branch j's first-order rates point to (agents with zero rate at 0)."""
    return sign * np.sign(prob.modes.sensitivity[:, j].real) * prob.eps


def _nearest(values: NDArray[np.complexfloating[Any, Any]], target: complex) -> complex:
    return complex(values[int(np.argmin(np.abs(values - target)))])


CONTINUATION_STEPS = (0.25, 0.5, 0.75, 1.0)
CLUSTER_STEPS = 32


def _follow(prob: _Problem, j: int, delta: NDArray[np.float64]) -> complex:
    """Branch j's eigenvalue at ``delta``: from its nominal eigenvalue along ``t delta`` (numpy
    eigenvalues of the block for small n, unclear steps refined: :func:`gtp.analysis.modes.follow`;
    inverse iteration from the first-order prediction above ``IPOPT_MAX_AGENTS``)."""
    return complex(_followed(prob, j, [delta])[0])


def _followed(prob: _Problem, j: int, deltas: Sequence[NDArray[np.float64]]
              ) -> NDArray[np.complex128]:
    """:func:`_follow` at each of ``deltas`` (vectorised for small n)."""
    if prob.n > IPOPT_MAX_AGENTS:
        return np.array([_eigentriple(prob, d, prob.predicted(j, d), prob.right(j),
                                      prob.left(j))[0] for d in deltas], dtype=np.complex128)
    stack = np.array(deltas, dtype=np.float64).reshape(-1, prob.n)
    start = np.full((len(stack), 1), prob.modes.eigenvalues[j], dtype=np.complex128)
    steps = tuple(float(t) for t in _continuation_steps(prob))
    return follow(prob.network, prob.pair, stack, start, steps)[:, 0]


def _continuation_steps(prob: _Problem) -> tuple[float, ...] | NDArray[np.float64]:
    """Four steps along ``t delta``, or CLUSTER_STEPS where a near-degenerate cluster makes
    coarse steps jump between branches."""
    return CONTINUATION_STEPS if _cluster_reason(prob) is None else \
        np.linspace(1.0 / CLUSTER_STEPS, 1.0, CLUSTER_STEPS)


def _eigentriple(prob: _Problem, delta: NDArray[np.float64], guess: complex,
                 right: NDArray[np.complex128], left: NDArray[np.complex128]
                 ) -> tuple[complex, NDArray[np.complex128], NDArray[np.complex128]]:
    """(lambda, v, w) of the block at ``delta`` nearest ``guess``, v and w of unit norm: by
    Davidson iteration from MODAL_MIN_AGENTS agents (:func:`_modal_triple`), else (or where it
    does not converge) by inverse iteration on both sides with one LU, lambda the two-sided
    Rayleigh quotient."""
    if prob.resolvent is not None:
        found = _modal_triple(prob, prob.resolvent, delta, guess, right, left)
        if found is not None:
            return found
    m = prob.block(delta)
    shift = guess + 1e-10 * max(abs(guess), 1.0) * (1 + 1j)  # never exactly singular
    lu = lu_factor(m - shift * np.eye(prob.n))
    v, w = right, left
    for _ in range(3):
        v = lu_solve(lu, v)
        v = v / np.linalg.norm(v)
        w = lu_solve(lu, w, trans=2)
        w = w / np.linalg.norm(w)
    return complex(np.vdot(w, m @ v) / np.vdot(w, v)), v, w


Operator = Callable[[NDArray[np.complex128]], NDArray[np.complex128]]


def _modal_triple(prob: _Problem, res: _Resolvent, delta: NDArray[np.float64], guess: complex,
                  right: NDArray[np.complex128], left: NDArray[np.complex128]
                  ) -> tuple[complex, NDArray[np.complex128], NDArray[np.complex128]] | None:
    """The eigentriple of M(d) nearest ``guess`` without factoring M(d): Davidson iteration on
    M(d) (right vector) and on M(d)^H (left), each preconditioned by the nominal resolvent
    ``(M0 - theta)^{-1}`` (two products with the eigenvectors of L: O(n^2) where an LU costs
    O(n^3); M(d) - M0 is O(eps), so a few expansions reach the tolerance). Both sides must
    converge to the same eigenvalue, else None (the caller's LU decides)."""
    th = prob.pair.theta_f + delta
    gains = gain_for_angle(prob.pair.mu_a, th)
    phase = np.exp(1j * th)
    lam0 = res.nominal

    def apply(u: NDArray[np.complex128]) -> NDArray[np.complex128]:
        out: NDArray[np.complex128] = -gains * u - phase * (res.lap @ u)
        return out

    def apply_h(u: NDArray[np.complex128]) -> NDArray[np.complex128]:
        out: NDArray[np.complex128] = -gains * u - res.lap_t @ (np.conj(phase) * u)
        return out

    def solve(r: NDArray[np.complex128], z: complex) -> NDArray[np.complex128]:
        scaled = (res.left @ r.astype(np.complex64)) / _guarded(lam0 - z, res.scale)
        out: NDArray[np.complex128] = (res.right @ scaled.astype(np.complex64)
                                       ).astype(np.complex128)
        return out

    def solve_h(r: NDArray[np.complex128], z: complex) -> NDArray[np.complex128]:
        scaled = (res.right_h @ r.astype(np.complex64)) / _guarded(np.conj(lam0) - z, res.scale)
        out: NDArray[np.complex128] = (res.left_h @ scaled.astype(np.complex64)
                                       ).astype(np.complex128)
        return out

    tol = MODAL_TOL * res.scale
    found_r = _davidson(apply, solve, right, guess, tol)
    found_l = _davidson(apply_h, solve_h, left, complex(np.conj(guess)), tol)
    if found_r is None or found_l is None:
        return None
    (lam_r, v), (lam_l, w) = found_r, found_l
    if abs(lam_r - np.conj(lam_l)) > 1e-6 * max(1.0, abs(lam_r)):  # two different eigenvalues
        return None
    return complex(np.vdot(w, apply(v)) / np.vdot(w, v)), v, w


def _guarded(denominator: NDArray[np.complex128], scale: float) -> NDArray[np.complex128]:
    """``lambda_k - theta`` kept away from 0 (theta on a nominal eigenvalue, e.g. d = 0)."""
    tiny = 1e-14 * scale
    out: NDArray[np.complex128] = np.where(np.abs(denominator) < tiny, tiny, denominator)
    return out


def _davidson(apply: Operator, precondition: Callable[[NDArray[np.complex128], complex],
                                                      NDArray[np.complex128]],
              start: NDArray[np.complex128], target: complex, tol: float
              ) -> tuple[complex, NDArray[np.complex128]] | None:
    """Eigenpair (theta, unit u) of ``apply`` nearest ``target``: Rayleigh-Ritz on a subspace
    grown from ``start`` by preconditioned residuals ``precondition(r, theta)``, until
    ``||apply(u) - theta u|| <= tol`` (None after MODAL_ITERATIONS Rayleigh-Ritz steps)."""
    basis = (start / np.linalg.norm(start))[:, None]
    image = apply(basis[:, 0])[:, None]
    for _ in range(MODAL_ITERATIONS):
        values, vectors = np.linalg.eig(basis.conj().T @ image)
        k = int(np.argmin(np.abs(values - target)))
        theta, coef = complex(values[k]), vectors[:, k]
        u, au = basis @ coef, image @ coef
        size = np.linalg.norm(u)
        u, au = u / size, au / size
        residual = au - theta * u
        if np.linalg.norm(residual) <= tol:
            return theta, u
        t = precondition(residual, theta)
        for _ in range(2):  # twice: one Gram-Schmidt pass loses orthogonality
            t = t - basis @ (basis.conj().T @ t)
        norm = np.linalg.norm(t)
        if not norm > 0 or not np.isfinite(norm):
            return None
        t = t / norm
        basis = np.column_stack([basis, t])
        image = np.column_stack([image, apply(t)])
    return None


def _abscissa(prob: _Problem, deltas: Sequence[NDArray[np.float64]], branches: Sequence[int],
              tracked: int = 0) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """All-mode abscissa and the eigenvalue on top at each delta (a lower bound where marked
    below). Up to ``IPOPT_MAX_AGENTS``: every eigenvalue of both blocks (numpy) everywhere.
    Above: the tracked ``branches`` by inverse iteration rank the candidates (one LU each; above
    ``LARGE_STARTS_MAX_AGENTS`` only the ``EXACT_CHECKED`` best by the branches' first-order
    predictions and the first ``tracked`` deltas are tracked, the rest are -inf: an LU per
    branch and candidate costs minutes at n = 1000), and the ``EXACT_CHECKED`` best get every
    mode (numpy eigenvalues of both blocks up to ``DENSE_MAX_AGENTS``; beyond, the branches plus
    the axis block where its bound ``-min g_i`` could reach the top). Exact values are >= the
    branches' ones, so the largest returned value is an exact abscissa."""
    stack = np.array(deltas, dtype=np.float64).reshape(-1, prob.n)
    if prob.n <= IPOPT_MAX_AGENTS:
        top = abscissa(prob.network, prob.pair, stack)
        return top.real.copy(), top
    rows = np.arange(len(stack))
    if prob.n > LARGE_STARTS_MAX_AGENTS:
        cols = list(branches)
        predicted = (stack @ prob.modes.sensitivity[:, cols].real
                     + prob.modes.eigenvalues[cols].real).max(axis=1)
        rows = np.union1d(np.argsort(-predicted, kind="stable")[:EXACT_CHECKED],
                          np.arange(min(tracked, len(stack))))
    tops = np.full(len(stack), -np.inf, dtype=np.complex128)
    tops[rows] = [max((_eigentriple(prob, stack[k], prob.predicted(j, stack[k]), prob.right(j),
                                    prob.left(j))[0] for j in branches),
                      key=lambda lam: lam.real) for k in rows]
    best = rows[np.argsort(-tops[rows].real, kind="stable")[:EXACT_CHECKED]]
    if prob.n <= DENSE_MAX_AGENTS:
        tops[best] = abscissa(prob.network, prob.pair, stack[best])
    else:
        tops[best] = [_with_axis(prob, stack[k], complex(tops[k])) for k in best]
    return tops.real.copy(), tops


def _with_axis(prob: _Problem, delta: NDArray[np.float64], top: complex) -> complex:
    """``top`` or the axis block's largest eigenvalue, whichever is larger (the block's numpy
    eigenvalues only when its bound ``-min g_i`` exceeds ``top``: Metzler, row sums -g_i)."""
    if prob.network.dimension != 3:
        return top
    gains = gain_for_angle(prob.pair.mu_a, prob.pair.theta_f + delta)
    if -float(gains.min()) <= top.real:
        return top
    axis = np.linalg.eigvals(axis_blocks(prob.network, prob.pair, delta))
    return max(top, complex(axis[int(np.argmax(axis.real))]), key=lambda z: z.real)


def _eigenpair_at(prob: _Problem, delta: NDArray[np.float64], lam: complex
                  ) -> tuple[complex, NDArray[np.complex128], NDArray[np.complex128]]:
    """Right and left eigenvectors of the block at ``delta`` for its eigenvalue ``lam``."""
    rng = np.random.default_rng(0)
    start = rng.normal(size=prob.n) + 1j * rng.normal(size=prob.n)
    start = start / np.linalg.norm(start)
    return _eigentriple(prob, delta, lam, start.astype(np.complex128),
                        start.conj().astype(np.complex128))


def _solve_from(prob: _Problem, u: NDArray[np.complex128], v: NDArray[np.complex128],
                lam: complex, sign: float, start: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], complex, SolverStatus]:
    """One IPOPT run from ``start`` seeded with the eigenpair (v, lam), normalised u^H v = 1."""
    n = prob.n
    scale = np.vdot(u, v)
    v = v / scale if abs(scale) > 1e-300 else u / np.vdot(u, u)
    x0 = np.concatenate([start, v.real, v.imag, [lam.real, lam.imag]])
    params = np.concatenate([
        prob.m0.real.ravel(order="F"), prob.m0.imag.ravel(order="F"),
        prob.n0.real.ravel(order="F"), prob.n0.imag.ravel(order="F"),
        u.real, u.imag, [sign],
    ])
    inf = np.full(2 * n + 2, np.inf)
    solver = _eigenpair_nlp(n)
    sol = solver(x0=x0, p=params, lbx=np.concatenate([-prob.eps, -inf]),
                 ubx=np.concatenate([prob.eps, inf]), lbg=0.0, ubg=0.0)
    status = IPOPT_STATUS.get(solver.stats()["return_status"], SolverStatus.FAILED)
    x = np.asarray(sol["x"], dtype=np.float64).ravel()
    return x[:n], complex(x[3 * n], x[3 * n + 1]), status


def _snapped(prob: _Problem, delta: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """The optimiser's point clipped to the box, and with near-bound coordinates on the bound."""
    clipped = np.clip(delta, -prob.eps, prob.eps)
    snapped = np.where(np.abs(clipped) >= prob.eps * (1 - SNAP_TOL),
                       np.sign(clipped) * prob.eps, clipped)
    return [clipped, snapped]


def _ascend(prob: _Problem, start: NDArray[np.float64], sign: float, lam: complex,
            v: NDArray[np.complex128], w: NDArray[np.complex128]
            ) -> tuple[list[NDArray[np.float64]], SolverStatus]:
    """Push the branch through (lam, v, w) at ``start`` up (sign +1) or down (-1) over the box:
    IPOPT's eigenpair NLP (small n) or L-BFGS-B on the eigenvalue. Returns in-box candidates."""
    if prob.n <= IPOPT_MAX_AGENTS:
        try:
            delta, found, status = _solve_from(prob, v, v, lam, sign, start)
        except RuntimeError:  # CasADi raises on an evaluation error (NaN in the NLP)
            return [], SolverStatus.FAILED
        if not (np.all(np.isfinite(delta)) and np.isfinite(found)):
            return [], SolverStatus.FAILED
        return _snapped(prob, delta), status
    state = [(lam, v, w)]  # the last eigentriple: the next evaluation's starting point

    def objective(delta: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        value, vv, ww = _eigentriple(prob, delta, *state[0])
        state[0] = (value, vv, ww)
        rows = -np.sin(delta) * (prob.m0 @ vv) + np.cos(delta) * (prob.n0 @ vv)
        grad = (np.conj(ww) * rows / np.vdot(ww, vv)).real
        return -sign * value.real, -sign * grad

    from scipy.optimize import minimize

    iterations = GRADIENT_ITERATIONS
    try:
        if prob.n > LARGE_STARTS_MAX_AGENTS:  # one LU costs ~0.1-0.5 s: hops, then a short polish
            start, iterations = _hopped(objective, start, prob.eps), LARGE_GRADIENT_ITERATIONS
        res = minimize(objective, start, jac=True, method="L-BFGS-B",
                       bounds=list(zip(-prob.eps, prob.eps, strict=True)),
                       options={"maxiter": iterations, "ftol": GRADIENT_FTOL,
                                "gtol": GRADIENT_GTOL})
    except (np.linalg.LinAlgError, ValueError):
        return [], SolverStatus.FAILED
    status = SolverStatus.OPTIMAL
    if not res.success:
        status = SolverStatus.MAX_ITERATIONS if res.nit >= iterations \
            else SolverStatus.INACCURATE
    return [np.clip(res.x, -prob.eps, prob.eps)], status


def _hopped(objective: Callable[[NDArray[np.float64]], tuple[float, NDArray[np.float64]]],
            start: NDArray[np.float64], eps: NDArray[np.float64]) -> NDArray[np.float64]:
    """From ``start`` to the box vertex the gradient points to, while the (minimised) objective
    falls, at most VERTEX_HOPS times: rates are nearly linear in a small box, so the best vertex
    is a few LUs away (a coordinate with zero gradient stays where it is)."""
    x = start
    value, grad = objective(x)
    for _ in range(VERTEX_HOPS):
        nxt = np.where(grad != 0, -np.sign(grad) * eps, x)
        if np.array_equal(nxt, x):
            break
        more, more_grad = objective(nxt)
        if not more < value:
            break
        x, value, grad = nxt, more, more_grad
    return x


def _starts(prob: _Problem, j: int, sign: float, count: int, rng: np.random.Generator
            ) -> list[NDArray[np.float64]]:
    return [_vertex(prob, j, sign)] + [rng.uniform(-prob.eps, prob.eps) for _ in range(count)]


def _branch_extreme(prob: _Problem, j: int, direction: str, starts: list[NDArray[np.float64]]
                    ) -> tuple[Extreme, list[NDArray[np.float64]]]:
    """Branch j pushed up or down from each start; the best point by the branch's own rate
    (followed from its nominal eigenvalue) and every candidate seen (for the all-mode pool)."""
    sign = 1.0 if direction == "max" else -1.0
    # The branch followed at every start, then at every optimiser's point, in one batched
    # continuation each (small n: a continuation per point cost ~0.1 s of a 10-agent run)
    at_starts = _followed(prob, j, starts)
    ascents = [_ascend(prob, start, sign, *_seeded(prob, j, start, complex(value)))
               for start, value in zip(starts, at_starts, strict=True)]
    found_all = [cand for found, _ in ascents for cand in found]
    at_found = iter(_followed(prob, j, found_all) if found_all else ())
    best: Extreme | None = None
    seen: list[NDArray[np.float64]] = []
    for start, at_start, (found, status) in zip(starts, at_starts, ascents, strict=True):
        # the start too: never worse than the vertex
        cands = [(cand, next(at_found)) for cand in found] + [(start, at_start)]
        for cand, value in cands:
            seen.append(cand)
            if best is None or sign * value.real > sign * best.rate:
                best = Extreme(prob.label(j), direction, value.real, value, cand,
                               status,
                               complex(prob.modes.eigenvalues[j]))
    assert best is not None
    return best, seen


def _seeded(prob: _Problem, j: int, start: NDArray[np.float64], followed: complex
            ) -> tuple[complex, NDArray[np.complex128], NDArray[np.complex128]]:
    """Branch j's eigentriple at ``start``: at its ``followed`` eigenvalue there for small n (in
    a cluster the first-order prediction can be nearer another branch), else by inverse
    iteration from the prediction."""
    if prob.n > IPOPT_MAX_AGENTS:
        return _eigentriple(prob, start, prob.predicted(j, start), prob.right(j), prob.left(j))
    return _eigenpair_at(prob, start, followed)


def _lowest(prob: _Problem, j: int, starts: list[NDArray[np.float64]],
            pool: Sequence[NDArray[np.float64]]) -> Extreme:
    """Critical branch j pushed down from its starts, then from the ``POOL_DESCENTS`` points of
    ``pool`` where it is lowest (followed from its nominal eigenvalue for small n, the first-order
    prediction above), then again from the best point while it keeps falling: never above a
    point of the pool, whose samples are the kind of points a brute force tries (above
    ``LARGE_STARTS_MAX_AGENTS``: one descent from the pool's best, no polish)."""
    low, _ = _branch_extreme(prob, j, "min", starts)
    if prob.n <= IPOPT_MAX_AGENTS:
        values = _followed(prob, j, pool).real
    else:
        values = np.array([prob.predicted(j, d).real for d in pool])
    large = prob.n > LARGE_STARTS_MAX_AGENTS  # an LU costs ~0.1-0.5 s: one descent, no polish
    picks: list[NDArray[np.float64]] = []
    for k in np.argsort(values, kind="stable")[:1 if large else POOL_DESCENTS]:
        # a point already descended from (the pool repeats vertices) gives the same descent
        if not any(np.array_equal(pool[k], s) for s in [*starts, *picks]):
            picks.append(pool[k])
    for _ in range(0 if not picks else 1 if large else POLISH_ROUNDS):
        more, _ = _branch_extreme(prob, j, "min", picks)
        if not more.rate < low.rate - 1e-15 * max(1.0, abs(low.rate)):
            break
        low = more
        if any(np.array_equal(more.delta_theta, p) for p in picks):
            break  # a start that no descent improved: from it again is the same descent
        picks = [more.delta_theta]
    return low


def _out_of_reach(prob: _Problem, j: int, found: Sequence[Extreme]) -> bool:
    """Branch j cannot reach the critical modes' top: even REACH_SLACK times its first-order
    spread over the box leaves it below (its vertex still joins the pool)."""
    spread = float(np.abs(prob.modes.sensitivity[:, j].real) @ prob.eps)
    top = max(e.rate for e in found)
    return float(prob.modes.eigenvalues[j].real) + REACH_SLACK * spread < top


def _cluster_reason(prob: _Problem) -> str | None:
    """A nominal eigenvalue of the plane block within CLUSTER_REACH first-order reaches of a
    critical one: the labels rest on continuation there (said, never silent)."""
    n, lam = prob.n, prob.modes.eigenvalues[:prob.n]
    reach = np.abs(prob.modes.sensitivity[:, :n]).T @ prob.eps
    notes = []
    for k in prob.critical:
        dist = np.abs(lam - lam[k])
        dist[k] = np.inf
        near = int(np.argmin(dist))
        if dist[near] <= CLUSTER_REACH * (reach[k] + reach[near]):
            notes.append(f"mode {prob.label(k)} ({_fmt(lam[k])}) has {_fmt(lam[near])} "
                         f"within the perturbation's reach (distance {dist[near]:.3g})")
    if not notes:
        return None
    return ("near-degenerate cluster: " + "; ".join(notes)
            + ": critical modes followed by continuation from their nominal eigenvalues")


def _fmt(z: complex) -> str:
    return f"{z.real:.6g}{z.imag:+.6g}i"


def _label_top(prob: _Problem, delta: NDArray[np.float64], top: complex,
               branches: Sequence[int]) -> tuple[str, complex]:
    """Which nominal mode the eigenvalue on top at ``delta`` continues: plane modes followed
    along ``t delta`` (all of them up to DENSE_MAX_AGENTS, else the tracked branches); an
    eigenvalue of the axis block is "other" with its nominal ``mu_j - g_f``. ``top`` may be
    the conjugate of a plane eigenvalue (the full real A has both: the same real mode), and
    numpy's eigenvalues of the full A and of the block differ by far more than rounding near a
    defective cluster, so the nearer block wins, not a fixed tolerance (it took a 2-D follower
    design's plane mode for an axis one, and 2-D has no axis block)."""
    n = prob.n
    if n <= DENSE_MAX_AGENTS:
        plane = np.linalg.eigvals(prob.block(delta))
        axis_nominal = prob.modes.eigenvalues[n:]
        if axis_nominal.size and _axis_distance(prob, delta, top) < _conjugate_distance(
                plane, top).min():
            j = int(np.argmin(np.abs(axis_nominal - top)))
            return "other", complex(axis_nominal[j])
        targets = prob.modes.eigenvalues[:n].copy()
        for t in _continuation_steps(prob):
            values = np.linalg.eigvals(prob.block(t * delta))
            targets = values[np.argmin(np.abs(values[None, :] - targets[:, None]), axis=1)]
        j = int(np.argmin(_conjugate_distance(targets, top)))
    else:
        j = min(branches, key=lambda b: abs(_follow(prob, b, delta) - top))
    return prob.label(j), complex(prob.modes.eigenvalues[j])


def _conjugate_distance(values: NDArray[Any], z: complex) -> NDArray[np.float64]:
    """|value - z| or |conj(value) - z|, whichever is smaller, per value."""
    values = np.asarray(values, dtype=np.complex128)
    return np.minimum(np.abs(values - z), np.abs(values.conj() - z))


def _axis_distance(prob: _Problem, delta: NDArray[np.float64], z: complex) -> float:
    """Distance from ``z`` to the axis block's spectrum at ``delta`` (3-D only)."""
    axis = np.linalg.eigvals(axis_blocks(prob.network, prob.pair, delta))
    return float(_conjugate_distance(axis, z).min())


def _reported(prob: _Problem, delta: NDArray[np.float64], top: complex
              ) -> tuple[float, complex, bool]:
    """The winner's rate as reported: numpy on the full dn x dn A (small n), the blocks' numpy
    eigenvalues (the same spectrum, moderate n), or the residual check on the full A (large n).
    The flag is False when the residual check fails."""
    if prob.n <= IPOPT_MAX_AGENTS:
        ev = np.linalg.eigvals(prob.system(delta)).astype(np.complex128)
        lam = _nearest(ev, top)  # the same eigenvalue, not its conjugate
        return lam.real, lam, True
    if prob.n <= DENSE_MAX_AGENTS:
        return top.real, top, True
    lam, v, _ = _eigenpair_at(prob, delta, top)
    if abs(lam - top) > 1e-6 * max(1.0, abs(top)):  # the axis block's (numpy eigenvalues)
        return top.real, top, True
    a = prob.system(delta)
    x = np.outer(v, rotation_eigenvector(prob.network.axis, prob.network.dimension)).ravel()
    residual = np.linalg.norm(a @ x - lam * x) / (np.linalg.norm(a, 1) * np.linalg.norm(x))
    return lam.real, lam, bool(residual <= RESIDUAL_TOL)


def worst_case(
    network: Network,
    pair: Pair,
    eps: NDArray[np.float64],
    *,
    starts: int = DEFAULT_STARTS,
    seed: int = 0,
    warm: Sequence[NDArray[np.float64]] = (),
) -> WorstCase:
    """Worst spectral abscissa over every mode (``alpha``) and largest critical decay (``beta``)
    over ``|dtheta_i| <= eps_i`` (SPEC section 4), with in-box witnesses. ``warm``: earlier
    witnesses (e.g. a smaller box's), clipped to this box and counted as candidates, so the
    answer is never below them (above ``LARGE_STARTS_MAX_AGENTS``: never below the first
    ``WARM_TRACKED``; the others are ranked by first-order prediction). ``status``: the
    optimiser's status at the alpha witness. ``eps``: n bounds as :func:`per_agent` checked
    them (at the edge; trusted here)."""
    prob = _problem(network, pair, eps)
    rng = np.random.default_rng(seed)
    count = starts if network.n <= LARGE_STARTS_MAX_AGENTS else 0
    warm_in = [np.clip(np.asarray(w, dtype=np.float64), -eps, eps) for w in warm
               if np.shape(w) == (network.n,)]
    others = _plane_others(prob, OTHER_BRANCHES)
    branches = [*prob.critical, *others]
    extremes: list[Extreme] = []
    pool: list[NDArray[np.float64]] = [*warm_in, eps.copy(), -eps]  # uniform: the axis's worst
    for j in [*prob.critical, *others]:
        if j not in prob.critical and _out_of_reach(prob, j, extremes):
            pool.append(_vertex(prob, j, 1.0))
            branches.remove(j)
            continue
        best, seen = _branch_extreme(prob, j, "max", _starts(prob, j, 1.0, count, rng))
        extremes.append(best)
        pool += seen
    if network.n <= IPOPT_MAX_AGENTS:  # cheap: vertices of more slow modes, both signs, and
        # seeded samples of the box (the kind of points a brute force tries)
        pool += [_vertex(prob, j, s) for j in _plane_others(prob, POOL_OTHERS) for s in (1, -1)]
        pool += list(rng.uniform(-eps, eps, (POOL_SAMPLES, network.n)))
    lows = []
    for j in prob.critical:
        low = _lowest(prob, j, _starts(prob, j, -1.0, count, rng),
                      [*pool, *(e.delta_theta for e in extremes)])
        extremes.append(low)
        lows.append(low)
    delta, top, status = _polished(prob, pool, branches, WARM_TRACKED)
    alpha, eigenvalue, verified = _reported(prob, delta, top)
    if not verified:
        status = SolverStatus.FAILED
    mode, nominal = _label_top(prob, delta, eigenvalue, branches)
    low = min(lows, key=lambda e: e.rate)
    return WorstCase(
        alpha=alpha, beta=-low.rate, mode=mode, delta_theta=delta,
        beta_mode=low.mode, beta_delta_theta=low.delta_theta, status=status,
        extremes=tuple(extremes), bound=eps, eigenvalue=eigenvalue, nominal=nominal,
        reason=_cluster_reason(prob),
    )


def _polished(prob: _Problem, pool: list[NDArray[np.float64]], branches: Sequence[int],
              tracked: int) -> tuple[NDArray[np.float64], complex, SolverStatus]:
    """The best candidate by the all-mode abscissa (the first ``tracked`` always valued), then
    the branch on top there ascended again until the abscissa stops rising (active-branch
    steps; see the module docstring)."""
    values, tops = _abscissa(prob, pool, branches, tracked)
    k = int(np.argmax(values))
    delta, value, top, status = pool[k], float(values[k]), complex(tops[k]), SolverStatus.OPTIMAL
    if not np.any(prob.eps > 0):
        return delta, top, status
    for _ in range(POLISH_ROUNDS):
        lam, v, w = _eigenpair_at(prob, delta, top)
        found, st = _ascend(prob, delta, 1.0, lam, v, w)
        if not found:
            break
        more, more_tops = _abscissa(prob, found, branches)
        best = int(np.argmax(more))
        if not more[best] > value * (1 + 1e-12) + 1e-15:
            break
        delta, value, top, status = found[best], float(more[best]), complex(more_tops[best]), st
    return delta, top, status


def witness_rate(network: Network, pair: Pair, wc: WorstCase, scale: float) -> float:
    """A lower bound on ``max(alpha, beta)`` over the box ``scale * wc.bound``: the rate at wc's
    witnesses scaled into it, every mode and the followed critical ones (numpy eigenvalues of
    the blocks, small n), or above ``IPOPT_MAX_AGENTS`` each extreme's own branch (one inverse
    iteration each: an eigenvalue of the block, so still a lower bound)."""
    prob = _problem(network, pair, wc.bound * scale)
    if network.n <= IPOPT_MAX_AGENTS:
        points = np.array([w * scale for w in wc.witnesses])
        steps = tuple(float(t) for t in _continuation_steps(prob))
        return float(mode_rates(network, pair, points, steps=steps, refine=True).worst().max())
    nominal = prob.modes.eigenvalues[:network.n]
    rates = []
    for e in wc.extremes:
        j = dict(zip(MODES, prob.critical, strict=True)).get(
            e.mode, int(np.argmin(np.abs(nominal - e.nominal))))
        value = _follow(prob, j, e.delta_theta * scale).real
        rates.append(value if e.direction == "max" else -value)
    return max(rates)
