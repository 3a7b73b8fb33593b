"""Worst-case drift of the critical modes over a box of gain-angle errors (CasADi + IPOPT).

For each critical mode k and each direction (max / min) we solve the eigenpair NLP

    max  +-Re(lambda)   over dtheta, v in C^n, lambda in C
    s.t. M(theta_f + dtheta) v = lambda v,   u_k^H v = 1,   |dtheta_i| <= eps_i,

with ``M(theta_f + dtheta) = diag(cos dtheta) M0 + diag(sin dtheta) N0`` the n x n complex block of
A on ``C^n (x) r`` (see :mod:`gtp.analysis.sensitivity`): the same eigenvalues as the dn x dn real
A, so the NLP is 3n + 2 real unknowns in 2-D and 3-D alike. The normalisation ``u_k^H v = 1`` (u_k
the nominal eigenvector) follows the mode by continuation. The NLP depends on n only (the design
enters as parameters), so it is built once per n and reused. Starts: the box vertex the first-order
sensitivities point to, then seeded random points. Every candidate is polished (clipped to the box,
near-bound coordinates tried on the bound) and ranked by numpy eigenvalues of the n x n block; the
winner is re-evaluated with numpy on the full A, the number reported.

Above ``IPOPT_MAX_AGENTS`` the NLP's dense n x n data make IPOPT's KKT factorisations and the
CasADi graph too costly (n = 50: seconds per solve; n = 1000: out of reach), so the same problem
is solved by L-BFGS-B on ``Re lambda_k(dtheta)`` itself from the same starts: the eigentriple
follows the mode by inverse iteration (one LU of the n x n block per evaluation) and the
analytic gradient is ``d lambda / d dtheta_i = conj(w_i) (dM/d dtheta_i v)_i / (w^H v)``. The
reported eigenvalue is checked on the full A by its residual ``||A (v (x) r) - lambda v (x) r||``
(Bauer-Fike) instead of a dn x dn eigendecomposition.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lu_factor, lu_solve
from scipy.optimize import minimize

from gtp.analysis.network import Network, gain_for_angle
from gtp.analysis.pattern import Pair, critical_modes
from gtp.analysis.rotation import rotation_eigenvector
from gtp.analysis.sensitivity import (
    Sensitivity,
    circular_block,
    circular_block_derivative,
    sensitivities,
)
from gtp.errors import InvalidDesign
from gtp.solvers.status import IPOPT_STATUS, SolverStatus

MODES = ("a", "b")
DEFAULT_STARTS = 2  # random starts per (mode, direction), after the sensitivity vertex
IPOPT_MAX_AGENTS = 20  # above: L-BFGS-B on the eigenvalue (see the module docstring)
LARGE_STARTS_MAX_AGENTS = 200  # above: the sensitivity vertex only (one LU costs ~0.1-0.5 s)
GRADIENT_ITERATIONS = 60
RESIDUAL_TOL = 1e-8  # relative residual on the full A for a reported eigenvalue
SNAP_TOL = 1e-6  # relative: an IPOPT coordinate this close to a bound is tried on the bound


@dataclass(frozen=True)
class Extreme:
    """One (mode, direction) result: the real part reached at ``delta_theta`` (numpy-evaluated)."""

    mode: str
    direction: str  # "max" or "min"
    rate: float
    eigenvalue: complex
    delta_theta: NDArray[np.float64]
    status: SolverStatus


@dataclass(frozen=True)
class WorstCase:
    """``alpha`` = largest growth rate over modes, reached at ``delta_theta`` by mode ``mode``;
    ``beta`` = largest decay rate ``-min Re(lambda_k)``, reached at ``beta_delta_theta``."""

    alpha: float
    beta: float
    mode: str
    delta_theta: NDArray[np.float64]
    beta_mode: str
    beta_delta_theta: NDArray[np.float64]
    status: SolverStatus
    extremes: tuple[Extreme, ...]
    bound: NDArray[np.float64]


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
class _Problem:
    network: Network
    pair: Pair
    eps: NDArray[np.float64]
    m0: NDArray[np.complex128]
    n0: NDArray[np.complex128]
    lam0: NDArray[np.complex128]  # nominal i omega_a, i omega_b
    u: NDArray[np.complex128]  # (2, n) nominal right vectors of M
    y: NDArray[np.complex128]  # (2, n) nominal left vectors of M
    sens: Sensitivity

    @property
    def n(self) -> int:
        return self.network.n

    def block(self, delta: NDArray[np.float64]) -> NDArray[np.complex128]:
        return np.cos(delta)[:, None] * self.m0 + np.sin(delta)[:, None] * self.n0

    def full_eigenvalues(self, delta: NDArray[np.float64]) -> NDArray[np.complex128]:
        """Eigenvalues of the dn x dn real A(theta_f + delta), plain numpy."""
        th = self.pair.theta_f + delta
        a = self.network.system_matrix(th, gain_for_angle(self.pair.mu_a, th))
        return np.linalg.eigvals(a).astype(np.complex128)


# The eps-independent part of the last problem: a margin search solves the same design at
# several eps, and at n = 300 the critical modes and sensitivities (8 inverses) cost ~0.8 s.
_LAST: list[tuple[Network, Pair, _Problem]] = []


def _problem(network: Network, pair: Pair, eps: NDArray[np.float64],
             sens: Sensitivity | None = None) -> _Problem:
    """``sens``: the caller's sensitivities of (network, pair), when it has them already."""
    last = _LAST[0] if _LAST else None  # one read: other threads may replace the entry
    if last is not None and last[0] is network and last[1] is pair:
        return dataclasses.replace(last[2], eps=eps)
    lap, axis, dim = network.laplacian, network.axis, network.dimension
    th = np.full(network.n, pair.theta_f)
    modes = critical_modes(lap, pair, axis, dim)
    prob = _Problem(
        network=network, pair=pair, eps=eps,
        m0=circular_block(lap, pair.mu_a, th), n0=circular_block_derivative(lap, pair.mu_a, th),
        lam0=modes.eigenvalues, u=modes.agent_right,
        y=modes.left.reshape(2, network.n, dim) @ rotation_eigenvector(axis, dim).conj(),
        sens=sens if sens is not None else sensitivities(lap, pair, axis, dim),
    )
    _LAST[:] = [(network, pair, prob)]  # a slice assignment: atomic under the GIL
    return prob


def _nearest(values: NDArray[np.complexfloating[Any, Any]], target: complex) -> complex:
    return complex(values[int(np.argmin(np.abs(values - target)))])


def _starts(prob: _Problem, k: int, sign: float, count: int, rng: np.random.Generator
            ) -> list[NDArray[np.float64]]:
    """The vertex the first-order rates point to (agents with zero rate at 0), then random."""
    vertex = sign * np.sign(prob.sens.rate[:, k]) * prob.eps
    return [vertex] + [rng.uniform(-prob.eps, prob.eps) for _ in range(count)]


CONTINUATION_STEPS = (0.25, 0.5, 0.75, 1.0)


def _evaluate(prob: _Problem, k: int, delta: NDArray[np.float64]) -> tuple[float, complex]:
    """Rate of mode k at ``delta`` from the n x n block (same eigenvalues as A, a fraction of the
    cost: candidates are ranked with it), following mode k from its nominal eigenvalue along
    the segment t delta. IPOPT's own eigenvalue (``guess``) can belong to another mode: its
    normalisation u_k^H v = 1 does not pin the mode at large eps (one n = 30 design at
    eps = 0.01 reported a decay of 0.48 where mode b itself grows at 0.14)."""
    lam = complex(prob.lam0[k])
    for t in CONTINUATION_STEPS:
        lam = _nearest(np.linalg.eigvals(prob.block(t * delta)), lam)
    return lam.real, lam


def _reported(prob: _Problem, best: Extreme) -> Extreme:
    """The winner re-evaluated with numpy on the full dn x dn A: the number reported."""
    lam = _nearest(prob.full_eigenvalues(best.delta_theta), best.eigenvalue)
    return Extreme(best.mode, best.direction, lam.real, lam, best.delta_theta, best.status)


def _eigenpair_guess(prob: _Problem, k: int, start: NDArray[np.float64]
                     ) -> tuple[NDArray[np.complex128], complex]:
    """(v, lambda) of mode k at ``start`` by two inverse iterations from the nominal vector,
    shifted at the first-order prediction, normalised ``u_k^H v = 1``."""
    m, u = prob.block(start), prob.u[k]
    lam = _predicted(prob, k, start)
    try:
        lu = lu_factor(m - lam * np.eye(prob.n))
        v = u.copy()
        for _ in range(2):
            v = lu_solve(lu, v)
            v = v / np.vdot(u, v)
    except (np.linalg.LinAlgError, ValueError):
        return u, lam
    if not np.all(np.isfinite(v)):
        return u, lam
    return v, complex(np.vdot(u, m @ v))


def _predicted(prob: _Problem, k: int, delta: NDArray[np.float64]) -> complex:
    return complex(prob.lam0[k] + prob.sens.eigenvalue[:, k] @ delta)


def _solve_from(prob: _Problem, k: int, sign: float, start: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], complex, SolverStatus]:
    """One IPOPT run from ``start``, seeded with mode k's eigenpair there."""
    n = prob.n
    u = prob.u[k]
    v, lam = _eigenpair_guess(prob, k, start)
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


def _polished(prob: _Problem, k: int, sign: float, delta: NDArray[np.float64]
              ) -> tuple[float, complex, NDArray[np.float64]]:
    """Clip to the box, also try coordinates near a bound on the bound; keep the better one."""
    clipped = np.clip(delta, -prob.eps, prob.eps)
    snapped = np.where(np.abs(clipped) >= prob.eps * (1 - SNAP_TOL),
                       np.sign(clipped) * prob.eps, clipped)
    best: tuple[float, complex, NDArray[np.float64]] | None = None
    for cand in (clipped, snapped):
        rate, value = _evaluate(prob, k, cand)
        if best is None or sign * rate > sign * best[0]:
            best = (rate, value, cand)
    assert best is not None
    return best


def _eigentriple(prob: _Problem, delta: NDArray[np.float64], guess: complex,
                 right: NDArray[np.complex128], left: NDArray[np.complex128]
                 ) -> tuple[complex, NDArray[np.complex128], NDArray[np.complex128]]:
    """(lambda, v, w) of the block at ``delta`` nearest ``guess``: inverse iteration on both
    sides with one LU, lambda the two-sided Rayleigh quotient."""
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


def _gradient_extreme(prob: _Problem, k: int, direction: str, starts: int,
                      rng: np.random.Generator) -> Extreme:
    """L-BFGS-B on ``sign Re lambda_k`` over the box from each start (large designs)."""
    sign = 1.0 if direction == "max" else -1.0
    u0, y0 = prob.u[k], prob.y[k]
    best: Extreme | None = None
    bounds = list(zip(-prob.eps, prob.eps, strict=True))
    for start in _starts(prob, k, sign, starts, rng):
        state = {"lam": _predicted(prob, k, start), "v": u0, "w": y0}

        def objective(delta: NDArray[np.float64], state: dict[str, Any] = state
                      ) -> tuple[float, NDArray[np.float64]]:
            lam, v, w = _eigentriple(prob, delta, state["lam"], state["v"], state["w"])
            state.update(lam=lam, v=v, w=w)
            rows = -np.sin(delta) * (prob.m0 @ v) + np.cos(delta) * (prob.n0 @ v)
            grad = (np.conj(w) * rows / np.vdot(w, v)).real
            return -sign * lam.real, -sign * grad

        status = SolverStatus.OPTIMAL
        try:
            res = minimize(objective, start, jac=True, method="L-BFGS-B", bounds=bounds,
                           options={"maxiter": GRADIENT_ITERATIONS, "ftol": 1e-15,
                                    "gtol": 1e-14})
            delta = np.clip(res.x, -prob.eps, prob.eps)
            if not res.success:
                status = SolverStatus.MAX_ITERATIONS if res.nit >= GRADIENT_ITERATIONS \
                    else SolverStatus.INACCURATE
        except (np.linalg.LinAlgError, ValueError):
            delta, status = start, SolverStatus.FAILED
        for cand in (delta, start):  # never worse than the start
            lam, _, _ = _eigentriple(prob, cand, _predicted(prob, k, cand), u0, y0)
            if best is None or sign * lam.real > sign * best.rate:
                best = Extreme(MODES[k], direction, lam.real, lam, cand, status)
    assert best is not None
    return _reported_by_residual(prob, k, best)


def _reported_by_residual(prob: _Problem, k: int, best: Extreme) -> Extreme:
    """The winner's eigenpair checked on the full A: ``A (v (x) r) = lambda (v (x) r)`` up to
    a relative residual RESIDUAL_TOL, else FAILED (the rate is still the block's eigenvalue)."""
    lam, v, _ = _eigentriple(prob, best.delta_theta, best.eigenvalue, prob.u[k], prob.u[k])
    th = prob.pair.theta_f + best.delta_theta
    a = prob.network.system_matrix(th, gain_for_angle(prob.pair.mu_a, th))
    x = np.outer(v, rotation_eigenvector(prob.network.axis, prob.network.dimension)).ravel()
    residual = np.linalg.norm(a @ x - lam * x) / (np.linalg.norm(a, 1) * np.linalg.norm(x))
    status = best.status if residual <= RESIDUAL_TOL else SolverStatus.FAILED
    return Extreme(best.mode, best.direction, lam.real, lam, best.delta_theta, status)


def _extreme(prob: _Problem, k: int, direction: str, starts: int, rng: np.random.Generator
             ) -> Extreme:
    sign = 1.0 if direction == "max" else -1.0
    best: Extreme | None = None
    for start in _starts(prob, k, sign, starts, rng):
        candidates = []
        status = SolverStatus.FAILED
        try:
            delta, lam, status = _solve_from(prob, k, sign, start)
        except RuntimeError:  # CasADi raises on an evaluation error (NaN in the NLP)
            pass
        else:
            if np.all(np.isfinite(delta)) and np.isfinite(lam):
                candidates.append(_polished(prob, k, sign, delta))
        # The start itself is a candidate too: the answer is never worse than the vertex.
        candidates.append((*_evaluate(prob, k, start), start))
        for rate, lam_c, delta_c in candidates:
            if best is None or sign * rate > sign * best.rate:
                best = Extreme(MODES[k], direction, rate, lam_c, delta_c, status)
    assert best is not None
    return _reported(prob, best)


def worst_case(
    network: Network,
    pair: Pair,
    bound: Bound,
    *,
    starts: int = DEFAULT_STARTS,
    seed: int = 0,
    sensitivity: Sensitivity | None = None,
) -> WorstCase:
    """Largest and smallest real part of each critical mode over ``|dtheta_i| <= eps_i``
    (SPEC section 4): ``alpha = max_k max Re(lambda_k)``, ``beta = max_k -min Re(lambda_k)``.
    Reported rates are numpy eigenvalues of A at the returned (in-box) witnesses; ``status`` is
    the IPOPT status of the run that produced the alpha witness. ``sensitivity``: those of
    (network, pair) when the caller has computed them (they steer the starts)."""
    eps = per_agent(bound, network.n)
    prob = _problem(network, pair, eps, sensitivity)
    rng = np.random.default_rng(seed)
    if network.n <= IPOPT_MAX_AGENTS:
        extremes = tuple(_extreme(prob, k, direction, starts, rng)
                         for k in range(2) for direction in ("max", "min"))
    else:
        count = starts if network.n <= LARGE_STARTS_MAX_AGENTS else 0
        extremes = tuple(_gradient_extreme(prob, k, direction, count, rng)
                         for k in range(2) for direction in ("max", "min"))
    top = max((e for e in extremes if e.direction == "max"), key=lambda e: e.rate)
    low = min((e for e in extremes if e.direction == "min"), key=lambda e: e.rate)
    return WorstCase(
        alpha=top.rate, beta=-low.rate, mode=top.mode, delta_theta=top.delta_theta,
        beta_mode=low.mode, beta_delta_theta=low.delta_theta, status=top.status,
        extremes=extremes, bound=eps,
    )
