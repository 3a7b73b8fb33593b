"""Edge weights that make a pattern as robust as possible at a fixed time scale (SPEC section 7),
by CasADi + IPOPT.

With the eigenpairs ``(-L) u_k = mu_k u_k`` and ``(-L)^T z_k = mu_k z_k`` (``z_k^T u_k = 1``) of the
two critical eigenvalues, the sensitivities of :mod:`gtp.analysis.sensitivity` reduce to
participation factors (``R'(theta) r = i e^{i theta} r`` and ``L u_k = -mu_k u_k``):

    ``d lambda_k / d theta_i = z_{k,i} u_{k,i} (omega_a - omega_k + i g_f)``,

and with ``d = mu_a - mu_b``, ``e^{i theta_f} = i conj(d) / |d|`` (paper eq. 12), so g_f and the
omegas are smooth in the eigenvalues. The same holds for every other plane mode nu_j of -L,
``d lambda_j / d theta_i = z_{j,i} v_{j,i} (omega_a + i nu_j e^{i theta_f})``, and for the two zero
modes (plane and axis: ``sum_i |Re .| = |omega_a|``, decaying at g_f). The NLP over the weights w
of the allowed edges is

    min  t   s.t.  t >= sum_i |Re(d lambda_k / d theta_i)| + coupling  (k = a, b; epigraph
                                                                    variables s for the |.|)
                   t (l + s_j) >= l sum_i |Re(d lambda_j / d theta_i)|  (the K competitors and
                                                                    the zero modes)
                   eigenpair equations of mu_a, mu_b and of the K competitors nu_j (right, left),
                   |omega_slow| = target, |omega_fast| >= target + separation,
                   [omega_fast / omega_slow = r], [|omega_fast| in a band],
                   [omega_fast turns the input's way relative to omega_slow],
                   g_f >= settling, Re(nu_j e^{i theta_f}) <= g_f - settling,
                   lower <= w <= upper,

all in the n x n complex spectrum of -L (2-D and 3-D alike: see :mod:`gtp.analysis.timescale`).
The objective is the first-order bound on the certified growth rate per radian of error
(:func:`gtp.analysis.timescale.modal_coupling`): the slope alone is blind to how strongly the
errors couple the two critical modes, and minimising it drives designs there (a seeded 10-agent
design: slope 4.8 times smaller, guaranteed margin 3 times smaller). The pattern is every mode
(SPEC section 4), so the objective counts the other slow modes too: mode j, decaying at
``s_j = g_f - Re(nu_j e^{i theta_f})``, reaches the rate limit ``l = ln(1 + tau) / T`` at
``eps = (l + s_j) / slope_j`` (:func:`gtp.analysis.timescale.relative_fragility`), so a smaller
critical slope bought by dragging a third mode toward the axis (or steepening it) no longer
pays. ``l = 0`` leaves the critical pair alone in the objective (every decaying mode out of
reach: the objective of SPEC section 7 before the all-mode margin).
The competitors are the K non-critical eigenvalues nearest the pair's hull edge and the most
fragile ones (in turn); when the numpy check finds a constraint broken, the NLP is solved again
with the competitors picked afresh (an active set). The NLP depends on the edge structure and K
only (the targets, the rate limit and the normalisation vectors are parameters), so it is built
once per shape and reused.

Starts (seeded): the input weights, then the best of a screened random sample (log-uniform in the
bounds, rescaled to the slow frequency: multiplying every weight by c scales every eigenvalue by c).
From each start the critical pair's NLP (l = 0) runs first, and the all-mode one continues from
its answer only where another mode binds there (:func:`_descend`).
Every candidate is judged by the numpy analysis (spectrum, feasible pairs, sensitivities of every
mode, :func:`gtp.analysis.timescale.constraints`), never by the NLP's own variables.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eig

from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair, feasible_pairs, wrap_angle
from gtp.analysis.sensitivity import sensitivities
from gtp.analysis.spectrum import spectrum
from gtp.analysis.timescale import (
    Targets,
    TimeScale,
    constraints,
    first_order_slope,
    modal_coupling,
    other_modes_fragility,
    relative_fragility,
    time_scale,
    violation,
)
from gtp.analysis.weights import EdgeSet
from gtp.solvers.native import captured_native_output, summary
from gtp.solvers.status import IPOPT_STATUS, SolverStatus

DEFAULT_STARTS = 4  # IPOPT starts besides the input weights
SAMPLES = 200  # random weight vectors screened for the starts
COMPETITORS = 6  # non-critical eigenvalues tracked in the NLP
ROUNDS = 2  # active-set rounds per start
MAX_ITERATIONS = 150  # per IPOPT run: a run stopped early still gives a checked candidate
SMOOTHING = 1e-4  # |.| as sqrt(.^2 + SMOOTHING^2) in the coupling: smooth (and well scaled) at 0
SCALARS = 9  # scalar parameters of the NLP (after the normalisation vectors)


@dataclass(frozen=True)
class Candidate:
    """Weights judged by the numpy analysis. ``pair`` is the feasible pair designed around (in
    the candidate's own spectrum), ``slope`` and ``coupling`` the critical pair's first-order
    fragility, ``other`` the other modes' (:func:`gtp.analysis.timescale.other_modes_fragility`;
    ranked by :attr:`fragility`), ``holds`` whether every constraint holds, ``origin`` "input"
    or "start k"."""

    weights: NDArray[np.float64]
    pair: Pair | None
    scale: TimeScale | None
    slope: float
    coupling: float
    other: float
    holds: bool
    violation: float
    status: SolverStatus
    origin: str

    @property
    def fragility(self) -> float:
        """``max(slope + coupling, other)``: first-order growth rate per radian of error over
        every mode (first-order ``eps* ~ rate limit / fragility``)."""
        return max(self.slope + self.coupling, self.other)


@dataclass(frozen=True)
class Synthesis:
    """Candidates best first: those meeting every constraint by fragility, then the others by
    violation. ``status`` is INFEASIBLE when none meets them all (the first is then the
    closest), else the IPOPT status of the solve that produced the first."""

    candidates: tuple[Candidate, ...]
    status: SolverStatus
    reason: str
    solves: int

    @property
    def best(self) -> Candidate:
        return self.candidates[0]


# --- the NLP ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Layout:
    """Blocks of x: w (m), mu_a, mu_b, xi_a, xi_b (2 each), u_a, u_b, z_a, z_b (2n each),
    K times (nu_j, xi_j (2 each), v_j, z_j (2n each)), s (n each: mode a, b, the K rivals), t."""

    n: int
    m: int
    k: int

    @property
    def vectors(self) -> int:
        return self.m + 8

    @property
    def rivals(self) -> int:
        return self.vectors + 8 * self.n

    @property
    def rival_size(self) -> int:
        return 4 * self.n + 4

    @property
    def slack(self) -> int:
        return self.rivals + self.k * self.rival_size

    @property
    def size(self) -> int:
        return self.slack + (2 + self.k) * self.n + 1


@dataclass(frozen=True)
class _Nlp:
    solver: Any
    layout: _Layout
    equalities: int
    inequalities: int


def _times(ar: Any, ai: Any, br: Any, bi: Any) -> tuple[Any, Any]:
    """Real and imaginary parts of a complex product (elementwise)."""
    return ar * br - ai * bi, ar * bi + ai * br


@lru_cache(maxsize=8)
def _weights_nlp(n: int, source: tuple[int, ...], target: tuple[int, ...], k: int) -> _Nlp:
    """IPOPT solver for one edge structure and K rivals (x as in :class:`_Layout`);
    p = [c_a, c_b, q_a, q_b, c_1..c_K, q_1..q_K (2n each), omega target, settling, separation,
    ratio, slow selector (1: mode a is the slow one), sign of omega_slow, sign of omega_fast,
    rate limit l, reference l + settling (the rivals' rows are divided by it: well scaled)].

    Right eigenpairs: ``(-L - mu) v = 0, c^H v = 1`` (square, regular for a simple eigenvalue).
    Left vectors: the bordered system ``(-L^T - mu_k) z_k + xi_k q_k = 0, z_k^T u_k = 1``; the
    plain left equations would repeat one equation already implied by mu_k being an eigenvalue
    (IPOPT's multipliers then drift without bound), and ``xi_k = 0`` at every solution since
    ``u_k^T q_k != 0``."""
    import casadi as ca

    lay = _Layout(n, len(source), k)
    x = ca.SX.sym("x", lay.size)
    p = ca.SX.sym("p", 2 * n * (4 + 2 * k) + SCALARS)
    w = x[:lay.m]

    def neg_lap(vr: Any, vi: Any, transpose: bool) -> list[Any]:
        """(-L) v or (-L)^T v edge by edge: (L v)_t += w (v_t - v_s), (L^T v)_s -= w v_t."""
        out = [[ca.SX(0) for _ in range(n)] for _ in range(2)]
        for e, (s, t) in enumerate(zip(source, target, strict=True)):
            for part, v in enumerate((vr, vi)):
                if transpose:
                    out[part][t] -= w[e] * v[t]
                    out[part][s] += w[e] * v[t]
                else:
                    out[part][t] -= w[e] * (v[t] - v[s])
        return [ca.vertcat(*o) for o in out]

    def vector(offset: int) -> tuple[Any, Any]:
        return x[offset:offset + n], x[offset + n:offset + 2 * n]

    def eigen_residual(lr: Any, li: Any, v: tuple[Any, Any], transpose: bool) -> list[Any]:
        ar, ai = neg_lap(*v, transpose)
        mr, mi = _times(lr, li, *v)
        return [ar - mr, ai - mi]

    def normalised(c: tuple[Any, Any], v: tuple[Any, Any]) -> list[Any]:  # c^H v = 1
        return [ca.dot(c[0], v[0]) + ca.dot(c[1], v[1]) - 1.0,
                ca.dot(c[0], v[1]) - ca.dot(c[1], v[0])]

    def eigenpair(mu: tuple[Any, Any], xi: tuple[Any, Any], u: tuple[Any, Any],
                  z: tuple[Any, Any], c: tuple[Any, Any], q: tuple[Any, Any]) -> list[Any]:
        """Right vector u (c^H u = 1) and left vector z (bordered by xi q, z^T u = 1) of mu."""
        res = eigen_residual(*mu, z, transpose=True)
        qr, qi = _times(*xi, *q)
        zu_r, zu_i = _times(*z, *u)
        return [*eigen_residual(*mu, u, transpose=False), res[0] + qr, res[1] + qi,
                *normalised(c, u), ca.sum1(zu_r) - 1.0, ca.sum1(zu_i)]

    def rate(z: tuple[Any, Any], u: tuple[Any, Any], factor: tuple[Any, Any]) -> Any:
        """Re(z_i u_i f) per agent: d Re(lambda) / d theta_i."""
        pr, pi = _times(*z, *u)
        return pr * factor[0] - pi * factor[1]

    mus = [(x[lay.m + 2 * j], x[lay.m + 2 * j + 1]) for j in range(2)]
    xis = [(x[lay.m + 4 + 2 * j], x[lay.m + 5 + 2 * j]) for j in range(2)]
    us = [vector(lay.vectors + 2 * n * j) for j in range(2)]
    zs = [vector(lay.vectors + 2 * n * (2 + j)) for j in range(2)]
    given = [(p[2 * n * j:2 * n * j + n], p[2 * n * j + n:2 * n * (j + 1)])
             for j in range(4 + 2 * k)]
    cs, qs = given[:2] + given[4:4 + k], given[2:4] + given[4 + k:]
    (omega_target, settling, separation, ratio, slow_a, sign_slow, sign_fast, limit,
     reference) = (p[j - SCALARS] for j in range(SCALARS))

    dr, di = mus[0][0] - mus[1][0], mus[0][1] - mus[1][1]
    size = ca.sqrt(dr * dr + di * di)
    cos_t, sin_t = di / size, dr / size  # e^{i theta_f} = i conj(d) / |d|
    g_f = mus[0][0] * cos_t - mus[0][1] * sin_t
    omegas = [mr * sin_t + mi * cos_t for mr, mi in mus]
    omega_slow = slow_a * omegas[0] + (1 - slow_a) * omegas[1]
    omega_fast = slow_a * omegas[1] + (1 - slow_a) * omegas[0]
    slack, t = x[lay.slack:lay.size - 1], x[lay.size - 1]

    def reach(decay: Any, slope: Any) -> Any:  # t (l + s_j) >= l slope_j, scaled
        return (t * (limit + decay) - limit * slope) / reference

    eq: list[Any] = [sign_slow * omega_slow - omega_target]
    ineq: list[Any] = [g_f - settling,
                       sign_fast * omega_fast - omega_target - separation]
    for j in range(2):
        eq += eigenpair(mus[j], xis[j], us[j], zs[j], cs[j], qs[j])
    # the zero modes: sum_i |Re .| = |omega_a| (omega_a's sign is the slow or the fast one's)
    ineq.append(reach(g_f, omegas[0] * (slow_a * sign_slow + (1 - slow_a) * sign_fast)))
    for j in range(k):
        base = lay.rivals + j * lay.rival_size
        nu = (x[base], x[base + 1])
        v, z = vector(base + 4), vector(base + 4 + 2 * n)
        eq += eigenpair(nu, (x[base + 2], x[base + 3]), v, z, cs[2 + j], qs[2 + j])
        turned = _times(*nu, cos_t, sin_t)  # nu e^{i theta_f}
        decay = g_f - turned[0]
        ineq.append(decay - settling)
        s_j = slack[(2 + j) * n:(3 + j) * n]
        r_j = rate(z, v, (omegas[0] - turned[1], turned[0]))  # omega_a + i nu e^{i theta_f}
        ineq += [s_j - r_j, s_j + r_j, reach(decay, ca.sum1(s_j))]
    factors = [(ca.SX(0), g_f), (omegas[0] - omegas[1], g_f)]  # omega_a - omega_k + i g_f
    spread = []
    for j in range(2):  # |z_j,i u_l,i f_l| summed over agents, l the other mode
        cr, ci = _times(*zs[j], *us[1 - j])
        mr, mi = _times(cr, ci, *factors[1 - j])
        spread.append(ca.sum1(ca.sqrt(mr * mr + mi * mi + SMOOTHING ** 2)))
    coupling = ca.sqrt(spread[0] * spread[1])
    for j in range(2):
        r_j, s_j = rate(zs[j], us[j], factors[j]), slack[j * n:(j + 1) * n]
        ineq += [s_j - r_j, s_j + r_j, t - ca.sum1(s_j) - coupling]
    free = omega_fast - ratio * omega_slow  # held at 0 only when a ratio is asked for
    fast = sign_fast * omega_fast  # |omega_fast|, within the band given at solve time
    equalities, inequalities = ca.vertcat(*eq), ca.vertcat(*ineq)
    opts: dict[str, Any] = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                            "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-7,
                            "ipopt.mu_strategy": "adaptive", "ipopt.max_iter": MAX_ITERATIONS}
    solver = ca.nlpsol("weights", "ipopt",
                       {"x": x, "p": p, "f": t,
                        "g": ca.vertcat(equalities, inequalities, free, fast)},
                       opts)
    return _Nlp(solver, lay, int(equalities.numel()), int(inequalities.numel()))


# --- evaluation ------------------------------------------------------------------------------


PairChoice = Callable[[tuple[Pair, ...]], Pair]


def _near_angle(theta_f: float) -> PairChoice:
    """The pair whose hull edge faces the same way (closest theta_f): a random start keeps the
    orientation (not the mirror image) of the pair it is designed around."""
    return lambda pairs: min(pairs, key=lambda p: abs(wrap_angle(p.theta_f - theta_f)))


def _near_eigenvalues(mu_a: complex, mu_b: complex) -> PairChoice:
    return lambda pairs: min(pairs, key=lambda p: abs(p.mu_a - mu_a) + abs(p.mu_b - mu_b))


def _assess(network: Network, edges: EdgeSet, weights: NDArray[np.float64], choose: PairChoice,
            targets: Targets, limit: float, status: SolverStatus, origin: str) -> Candidate:
    """The numpy verdict on ``weights``; ``limit`` the rate limit the other modes are weighed
    with (:func:`gtp.analysis.timescale.relative_fragility`)."""
    lap = edges.laplacian(weights)
    spec = spectrum(lap)
    pairs = feasible_pairs(spec).pairs
    if not pairs:
        return Candidate(weights, None, None, np.inf, np.inf, np.inf, False, np.inf, status,
                         origin)
    pair = choose(pairs)
    scale = time_scale(spec, pair)
    slope = first_order_slope(sensitivities(lap, pair, network.axis, network.dimension).rate)
    coupling = modal_coupling(lap, pair, network.axis, network.dimension)
    other = other_modes_fragility(Network(lap, network.axis, network.dimension), pair, limit)
    holds = all(c.holds for c in constraints(scale, weights, targets))
    return Candidate(weights, pair, scale, slope, coupling, other, holds,
                     violation(scale, weights, targets),
                     status, origin)


def _rank(c: Candidate) -> tuple[bool, float]:
    return (not c.holds, c.fragility if c.holds else c.violation)


def _pinned(network: Network, edges: EdgeSet, cand: Candidate, targets: Targets, limit: float
            ) -> Candidate:
    """The candidate with every weight times ``c = omega_slow target / its slow frequency``
    (every eigenvalue times c: the slow frequency pinned exactly), clipped to the bounds; the
    candidate itself when some edge is fixed or it has no feasible pair."""
    if cand.scale is None or cand.pair is None or np.any(targets.lower == targets.upper):
        return cand
    c = targets.omega_slow / cand.scale.slow_frequency
    w = np.clip(cand.weights * c, targets.lower, targets.upper)
    return _assess(network, edges, w, _near_eigenvalues(c * cand.pair.mu_a, c * cand.pair.mu_b),
                   targets, limit, cand.status, cand.origin)


def _samples(network: Network, edges: EdgeSet, weights: NDArray[np.float64], theta_f: float,
             targets: Targets, limit: float, count: int, rng: np.random.Generator
             ) -> list[Candidate]:
    """Seeded log-uniform weights within the bounds, each scaled so that its slow frequency is
    the target (then clipped to the bounds; not scaled when some edge is fixed), best first."""
    fixed = targets.lower == targets.upper
    lo, hi = np.log(targets.lower[~fixed]), np.log(targets.upper[~fixed])
    choose = _near_angle(theta_f)
    out = []
    for _ in range(count):
        w = weights.copy()
        w[~fixed] = np.exp(rng.uniform(lo, hi))
        cand = _pinned(network, edges, _assess(network, edges, w, choose, targets, limit,
                                               SolverStatus.OPTIMAL, "sample"), targets, limit)
        if cand.scale is not None:
            out.append(cand)
    return sorted(out, key=_rank)


# --- one start -------------------------------------------------------------------------------


def _unit(v: NDArray[np.complex128]) -> NDArray[np.complex128]:
    return np.asarray(v / np.linalg.norm(v), dtype=np.complex128)


def _parts(v: NDArray[np.complex128] | complex) -> NDArray[np.float64]:
    z = np.atleast_1d(np.asarray(v, dtype=np.complex128))
    return np.concatenate([z.real, z.imag])


def _left(left: NDArray[np.complex128], j: int, u: NDArray[np.complex128]
          ) -> NDArray[np.complex128]:
    """z with ``(-L)^T z = mu_j z`` and ``z^T u = 1`` from scipy's left eigenvector j."""
    z = left[:, j].conj()
    return np.asarray(z / (z @ u), dtype=np.complex128)


def _pick_rivals(slowest: list[int], fragile: list[int], k: int) -> list[int]:
    """k modes, the slowest and the most fragile in turn (each list best first)."""
    out: list[int] = []
    for pair in zip(slowest, fragile, strict=True):
        out += [j for j in dict.fromkeys(pair) if j not in out]
    return out[:k]


def _initial(edges: EdgeSet, cand: Candidate, k: int, limit: float
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """x0 at the candidate's weights (numpy eigenpairs of -L; the rivals are k non-critical
    nonzero eigenvalues: the nearest the pair's hull edge and those of the largest relative
    fragility at ``limit``, in turn) and the vectors c and q (parameters)."""
    pair = cand.pair
    assert pair is not None
    lap = edges.laplacian(cand.weights)
    vals, left, right = eig(-lap, left=True, right=True)
    pick = [int(np.argmin(np.abs(vals - mu))) for mu in (pair.mu_a, pair.mu_b)]
    zero = int(np.argmin(np.abs(vals)))
    others = [j for j in range(vals.size) if j not in (*pick, zero)]
    turned = vals * np.exp(1j * pair.theta_f)
    vs = {j: _unit(right[:, j]) for j in others}
    zo = {j: _left(left, j, vs[j]) for j in others}
    rates_o = {j: np.real(zo[j] * vs[j] * (pair.omega_a + 1j * turned[j])) for j in others}
    decay = {j: pair.g_f - float(turned[j].real) for j in others}
    fragile = {j: float(relative_fragility(np.abs(rates_o[j]).sum(), np.array(decay[j]),
                                           limit)) for j in others}
    rivals = _pick_rivals(sorted(others, key=lambda j: decay[j]),
                          sorted(others, key=lambda j: (-fragile[j], decay[j])), k)
    us = [_unit(right[:, j]) for j in pick]
    zs = [_left(left, j, us[i]) for i, j in enumerate(pick)]
    factors = (1j * pair.g_f, pair.omega_a - pair.omega_b + 1j * pair.g_f)
    rates = [np.real(zs[i] * us[i] * factors[i]) for i in range(2)]
    spread = [float(np.abs(zs[j] * us[1 - j] * factors[1 - j]).sum()) for j in range(2)]
    zero_modes = float(relative_fragility(np.array(abs(pair.omega_a)), np.array(pair.g_f), limit))
    top = max([max(float(np.abs(r).sum()) for r in rates) + np.sqrt(spread[0] * spread[1]),
               zero_modes] + [fragile[j] for j in rivals])
    x0 = np.concatenate([
        cand.weights, *(_parts(vals[j]) for j in pick), np.zeros(4),
        *(_parts(v) for v in us + zs),
        *(np.concatenate([_parts(vals[j]), np.zeros(2), _parts(vs[j]), _parts(zo[j])])
          for j in rivals),
        np.abs(np.concatenate(rates + [rates_o[j] for j in rivals])), [top],
    ])
    return x0, np.concatenate([_parts(v) for v in us + [_unit(z) for z in zs]
                               + [vs[j] for j in rivals] + [_unit(zo[j]) for j in rivals]])


def _solve(nlp: _Nlp, edges: EdgeSet, cand: Candidate, targets: Targets, limit: float
           ) -> tuple[NDArray[np.float64], complex, complex, SolverStatus]:
    """One IPOPT run from the candidate; its weights and critical eigenvalues."""
    assert cand.scale is not None
    lay = nlp.layout
    x0, normals = _initial(edges, cand, lay.k, limit)
    omegas = (cand.scale.omega_a, cand.scale.omega_b)
    slow = cand.scale.slow_mode
    sign_slow = float(np.sign(omegas[slow]))
    # The fast mode turns the way the ratio asked for, or the pattern's sense requires, or (free)
    # the way it turns at the start.
    sense = (float(np.sign(targets.ratio)) if targets.ratio is not None else targets.sense)
    sign_fast = (sign_slow * sense if sense is not None
                 else float(np.sign(omegas[1 - slow])))
    params = np.concatenate([normals, [targets.omega_slow, targets.settling, targets.separation,
                                       targets.ratio or 0.0, 1.0 - slow, sign_slow, sign_fast,
                                       limit, limit + targets.settling]])
    inf = np.full(lay.size - lay.m, np.inf)
    lower = np.concatenate([targets.lower, -inf])
    upper = np.concatenate([targets.upper, inf])
    lower[lay.slack:] = 0.0  # slacks and t are nonnegative
    ratio_bound = 0.0 if targets.ratio is not None else np.inf
    band = targets.fast_band if targets.fast_band is not None else (-np.inf, np.inf)
    lbg = np.concatenate([np.zeros(nlp.equalities + nlp.inequalities), [-ratio_bound, band[0]]])
    ubg = np.concatenate([np.zeros(nlp.equalities), np.full(nlp.inequalities, np.inf),
                          [ratio_bound, band[1]]])
    sol = nlp.solver(x0=x0, p=params, lbx=lower, ubx=upper, lbg=lbg, ubg=ubg)
    status = IPOPT_STATUS.get(nlp.solver.stats()["return_status"], SolverStatus.FAILED)
    x = np.asarray(sol["x"], dtype=np.float64).ravel()
    mu = x[lay.m:lay.m + 4]
    w = np.clip(x[:lay.m], targets.lower, targets.upper)
    return w, complex(mu[0], mu[1]), complex(mu[2], mu[3]), status


def _rounds(network: Network, edges: EdgeSet, start: Candidate, targets: Targets,
            objective: float, limit: float, label: str) -> tuple[Candidate, int]:
    """Active-set rounds from one start: solve the NLP weighing the other modes at
    ``objective``, check in numpy (at ``limit``), and while a constraint fails solve again from
    there with the rivals picked afresh. The best candidate seen, and the number of IPOPT runs."""
    k = min(COMPETITORS, edges.n - 3)
    nlp = _weights_nlp(edges.n, tuple(edges.source.tolist()), tuple(edges.target.tolist()), k)
    best, current, solves = start, start, 0
    for _ in range(ROUNDS):
        if current.pair is None:
            break
        try:
            w, mu_a, mu_b, status = _solve(nlp, edges, current, targets, objective)
        except RuntimeError:  # CasADi raises on an evaluation error (NaN in the NLP)
            break
        finally:
            solves += 1
        if not np.all(np.isfinite(w)):
            break
        current = _assess(network, edges, w, _near_eigenvalues(mu_a, mu_b), targets, limit,
                          status, label)
        if not current.holds:  # IPOPT stopped short of the slow frequency: scaling pins it
            current = min(current, _pinned(network, edges, current, targets, limit), key=_rank)
        best = min(best, current, key=_rank)
        if current.holds:
            break
    return best, solves


def _descend(network: Network, edges: EdgeSet, start: Candidate, targets: Targets, limit: float,
             label: str) -> tuple[Candidate, int]:
    """The critical pair's NLP first, then, where another mode binds at its answer, the
    all-mode NLP from there (a continuation: from a raw start the all-mode NLP stalled, e.g. a
    seeded 10-agent design at fragility 2.51 where this reaches 1.14). When no other mode binds,
    the critical optimum is the all-mode one: max(critical, other) cannot go below the critical
    term's minimum. The best candidate by the all-mode fragility, and the IPOPT runs."""
    first, solves = _rounds(network, edges, start, targets, 0.0, limit, label)
    if limit == 0.0 or (first.holds and first.other <= first.slope + first.coupling):
        return first, solves
    second, more = _rounds(network, edges, first, targets, limit, limit, label)
    return min(first, second, key=_rank), solves + more


def synthesize(network: Network, pair: Pair, edges: EdgeSet, targets: Targets, limit: float, *,
               starts: int = DEFAULT_STARTS, seed: int = 0) -> Synthesis:
    """Weights of ``edges`` that minimise the first-order fragility of ``pair`` over every mode
    subject to ``targets`` (module docstring); ``limit`` = ln(1 + tau) / T, the rate limit of
    the margin (0: the critical pair alone). The network's Laplacian gives the input weights
    (its entries on the allowed edges); the input weights always compete as a candidate."""
    lap = network.laplacian
    weights = -lap[edges.target, edges.source]
    given = _assess(network, edges, weights, _near_eigenvalues(pair.mu_a, pair.mu_b), targets,
                    limit, SolverStatus.OPTIMAL, "input")
    rng = np.random.default_rng(seed)
    sampled = _samples(network, edges, weights, pair.theta_f, targets, limit, SAMPLES, rng)
    found, solves = [given], 0
    with captured_native_output() as printed:  # CasADi's NaN warnings: into the reason
        for j, start in enumerate(([given] if given.pair else []) + sampled[:starts]):
            result, runs = _descend(network, edges, start, targets, limit,
                                    "input" if j == 0 and start is given else f"start {j}")
            found += [start, result]
            solves += runs
    ranked = tuple(sorted({id(c): c for c in found}.values(), key=_rank))
    best = ranked[0]
    if not best.holds:
        return Synthesis(ranked, SolverStatus.INFEASIBLE,
                         "no weights found meet every constraint; the closest are given"
                         + summary(printed), solves)
    reason = ("no start improved on the input weights" if best is given
              else f"best of {solves} IPOPT runs from {len(found) // 2} starts ({best.origin})")
    return Synthesis(ranked, best.status, reason + summary(printed), solves)
