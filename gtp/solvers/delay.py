"""Communication delay answers (SPEC section 10) from the characteristic roots of
:mod:`gtp.analysis.delay`.

- :func:`delay_roots`: the rightmost root over every mode at a uniform delay h (the growth), the
  mode reaching it, and the two critical roots (their decay). Relative model: Lambert W per mode,
  exact at any n. Neighbours model: the Chebyshev collocation of the generator refined by Newton
  while ``n (N + 1) <= COLLOCATION_MAX_SIZE``; above, Newton continuation in h of the
  ``TRACKED_OTHERS`` rightmost non-critical roots at h = 0 (per block) plus the two critical ones
  (for small delays the roots born at ``Re s = -infinity`` stay far left: every root with
  ``Re s >= -c`` lies in the discs ``|s + g + rho d_i| <= d_i e^{c h}``; the corpus tests check
  continuation against collocation where both run).
- :func:`delay_margin`: ``h*``, the first uniform delay where ``max(growth, decay) * T`` reaches
  ``ln(1 + tau)`` (decay = ``max_k -Re s_k`` of the critical roots), by Brent's method from the
  first-order bracket ``limit / max_k |Re ds_k/dh|``.
- :func:`delay_sweep`: the curve at log-spaced h.
- :func:`worst_case_delays`: the largest critical growth over ``0 <= h_ij <= bound_ij`` (IPOPT
  on ``Delta(s; H) v = 0, c^H v = 1`` up to ``IPOPT_MAX_AGENTS``, L-BFGS-B on ``Re s(H)`` with the
  analytic ``ds/dh_ij`` above), the witness reproduced by Newton continuation along ``t H``.
- :func:`delay_aware_gains`: (theta_f(h0), g_f(h0)) putting both critical roots on the axis:
  Newton on the four real equations ``s_k(theta, g; h) = i omega_k`` (k = a, b) continued from
  h = 0, then every other root checked to be left of the axis.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.special import lambertw

from gtp.analysis.delay import (
    MAX_DELAY,
    DelayBlock,
    DelayModel,
    RefinedRoot,
    collocated_roots,
    collocation_nodes,
    delay_blocks,
    delay_slope,
    lambert_rightmost,
    null_vectors,
    refine_root,
    root_rate,
)
from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair
from gtp.analysis.spectrum import Spectrum, spectrum
from gtp.analysis.timescale import critical_indices
from gtp.errors import InvalidDesign
from gtp.solvers.scalar import MIN_RTOL, bracketed_root
from gtp.solvers.status import IPOPT_STATUS, SolverStatus

ModeName = Literal["a", "b", "other"]
COLLOCATION_MAX_SIZE = 600  # n (N + 1): above, continuation (dense eig is O((n N)^3))
COLLOCATED = 8  # generator eigenvalues refined per block
TRACKED_OTHERS = {"plane": 3, "axis": 1}  # non-critical roots followed per block at scale
MATCH_TOL = 1e-7  # relative: a root this close to a critical root's continuation is that mode
MIN_DELAY = 1e-15  # s: below this the margin search gives up
MARGIN_RTOL = 1e-10
BRACKET_STEP = 1.5
IPOPT_MAX_AGENTS = 20
GRADIENT_ITERATIONS = 80
FEASIBLE_TOL = 1e-9  # an other root with Re s above -FEASIBLE_TOL is not left of the axis
NOMINAL_TOL = 1e-12  # |Re s_k| at the delay-aware gains
CONTINUATION_STEPS = 4000
JUMP_FLOOR = 1e-10  # relative: a corrector this close to the predictor is on the branch


@dataclass(frozen=True)
class DelayRoots:
    """Roots at a uniform delay ``h``: ``growth = Re(rightmost)`` over every mode, reached by
    ``mode``; ``critical`` the continuations of ``i omega_a, i omega_b``; ``decay =
    max_k -Re(critical_k)``; ``method`` "lambert" (exact), "collocation" or "continuation"."""

    h: float
    growth: float
    mode: ModeName
    rightmost: complex
    critical: tuple[complex, complex]
    decay: float
    method: str


@dataclass(frozen=True)
class DelayMargin:
    """``h_star`` (s) or None with ``reason``; ``rate_limit = ln(1 + tolerance) / horizon``;
    ``at_least`` when no crossing was found below MAX_DELAY."""

    h_star: float | None
    horizon: float
    tolerance: float
    rate_limit: float
    evaluations: int
    at_least: bool
    reason: str | None


@dataclass(frozen=True)
class DelayWorstCase:
    """Largest critical growth over the box of per-edge delays, its witness ``delays`` (n x n,
    h_ij on the edges), the mode, the solver status and the root reproduced at the witness."""

    delays: NDArray[np.float64]
    growth: float
    mode: ModeName
    root: complex
    status: SolverStatus
    bounds: NDArray[np.float64]


@dataclass(frozen=True)
class DelayAwareGains:
    """Critical gains for the nominal delay ``h``; ``omega`` = (omega_a, omega_b) there;
    ``residual`` = max |Re s_k| at the gains; ``rightmost_other`` the largest real part of every
    other root; ``feasible`` with ``reason`` when not."""

    h: float
    theta_f: float | None
    g_f: float | None
    omega: tuple[float, float] | None
    residual: float | None
    rightmost_other: float | None
    feasible: bool
    reason: str | None


# ---------------------------------------------------------------- the problem

@dataclass(frozen=True)
class _Anchor:
    """A root followed in h: its value and vectors at h = 0, its block and mode."""

    block: int
    mode: ModeName
    start: RefinedRoot


@dataclass
class DelayProblem:
    """A design's delayed blocks and the roots at h = 0 (built once per design and model)."""

    network: Network
    pair: Pair
    model: DelayModel
    blocks: tuple[DelayBlock, ...]
    critical: tuple[_Anchor, _Anchor]
    others: tuple[_Anchor, ...]
    critical_index: tuple[int, int]
    spectrum: Spectrum
    memo: dict[tuple[int, float], RefinedRoot] = dataclasses.field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.network.n

    @property
    def plane(self) -> DelayBlock:
        return self.blocks[0]


def _anchor(block: DelayBlock, index: int, mode: ModeName, mu: complex) -> _Anchor:
    """The h = 0 root ``mu rho - g`` of a block with its null vectors (inverse iteration)."""
    s = complex(mu * block.rho - block.gain)
    delta = block.matrix(s, 0.0)
    v, w = null_vectors(delta, np.ones(block.n, dtype=np.complex128))
    return _Anchor(index, mode, RefinedRoot(s, v, w, True, 0))


def delay_problem(network: Network, pair: Pair, model: DelayModel,
                  theta: float | None = None, gain: float | None = None,
                  spec: Spectrum | None = None) -> DelayProblem:
    """Blocks at the pair's critical gains (or the given ones) and the anchored roots;
    ``spec`` is the network's spectrum when already computed."""
    spec = spectrum(network.laplacian) if spec is None else spec
    mu = spec.eigenvalues
    theta = pair.theta_f if theta is None else theta
    gain = pair.g_f if gain is None else gain
    blocks = delay_blocks(network.laplacian, mu, theta, gain, network.dimension, model)
    ia, ib = critical_indices(spec, pair)
    critical = (_anchor(blocks[0], 0, "a", mu[ia]), _anchor(blocks[0], 0, "b", mu[ib]))
    others: list[_Anchor] = []
    for index, block in enumerate(blocks if model == "neighbours" else ()):
        values = mu * block.rho - gain
        order = [int(k) for k in np.argsort(-values.real)
                 if index != 0 or int(k) not in (ia, ib)]
        if block.name == "axis":  # one root per conjugate pair of mu is enough: real block
            order = [k for k in order if mu[k].imag >= 0]
        others.extend(_anchor(block, index, "other", mu[k])
                      for k in order[:TRACKED_OTHERS[block.name]])
    return DelayProblem(network, pair, model, blocks, (critical[0], critical[1]), tuple(others),
                        (ia, ib), spec)


# ---------------------------------------------------------------- continuation in h

def _on_branch(cand: RefinedRoot, pred: complex, prev: complex) -> bool:
    """Accept a corrector that converged quickly and stayed within a quarter of the predicted
    move of the predictor (plus rounding): farther, it may have jumped to another root."""
    slack = 0.25 * abs(pred - prev) + JUMP_FLOOR * max(1.0, abs(pred))
    return cand.converged and cand.iterations <= 10 and abs(cand.value - pred) <= slack


def follow(block: DelayBlock, start: RefinedRoot, h: float, h_start: float = 0.0
           ) -> RefinedRoot | None:
    """The root ``start`` (at ``h_start``) continued to the uniform delay ``h``: first-order
    predictor ``s + ds/dh dh``, Newton corrector, the step halved when Newton fails or lands
    off the predicted branch (farther from the prediction than a tenth of the step's move)."""
    root, h_now = start, h_start
    step = h - h_start
    for _ in range(CONTINUATION_STEPS):
        if h_now == h:
            return root
        h_next = h if abs(h - h_now) <= abs(step) else h_now + step
        pred = root.value + delay_slope(block, root, h_now) * (h_next - h_now)
        cand = refine_root(block, h_next, pred, root.right)
        if _on_branch(cand, pred, root.value):
            root, h_now = cand, h_next
            step *= 1.5
        else:
            step /= 2.0
            if abs(step) <= 1e-14 * max(abs(h), 1e-300):
                return None
    return None


def _followed(problem: DelayProblem, anchor: _Anchor, h: float) -> RefinedRoot | None:
    """Continuation of an anchored root to h, from the nearest h already reached (memo)."""
    key = id(anchor)
    block = problem.blocks[anchor.block]
    reached = [(hh, r) for (k, hh), r in problem.memo.items() if k == key and hh <= h]
    h0, start = max(reached, key=lambda item: item[0], default=(0.0, anchor.start))
    root = follow(block, start, h, h0)
    if root is not None:
        problem.memo[(key, h)] = root
    return root


def _critical_roots(problem: DelayProblem, h: float) -> tuple[complex, complex]:
    if problem.model == "relative":
        mu = problem.plane.modes[list(problem.critical_index)] * problem.plane.rho
        z = mu * h * math.exp(problem.plane.gain * h)
        # the principal branch is the continuation from h = 0 (z never on its cut)
        values = mu - problem.plane.gain if h == 0.0 else -problem.plane.gain + lambertw(z) / h
        return complex(values[0]), complex(values[1])
    out = []
    for anchor in problem.critical:
        root = _followed(problem, anchor, h)
        out.append(complex("nan") if root is None else root.value)
    return out[0], out[1]


def _mode_of(value: complex, critical: tuple[complex, complex]) -> ModeName:
    for name, c in zip(("a", "b"), critical, strict=True):
        if abs(value - c) <= MATCH_TOL * max(1.0, abs(c)):
            return name  # type: ignore[return-value]
    return "other"


def _lambert_rightmost(problem: DelayProblem, h: float) -> tuple[complex, int, int]:
    """Rightmost root over every block and mode: (value, block, mode index)."""
    best: tuple[complex, int, int] | None = None
    for index, block in enumerate(problem.blocks):
        roots = lambert_rightmost(block.modes * block.rho, block.gain, h).roots
        k = int(np.argmax(roots.real))
        if best is None or roots[k].real > best[0].real:
            best = (complex(roots[k]), index, k)
    assert best is not None
    return best


def _collocation_size(problem: DelayProblem, h: float) -> int:
    return max(problem.n * (collocation_nodes(b, h, 1.0) + 1) for b in problem.blocks)


def rightmost_by_collocation(block: DelayBlock, h: float, count: int = COLLOCATED,
                             nodes: int | None = None) -> list[RefinedRoot]:
    """The ``count`` rightmost generator eigenvalues, each refined by Newton (converged ones,
    duplicates merged), in descending real part."""
    n_nodes = collocation_nodes(block, h, 1.0) if nodes is None else nodes
    found = collocated_roots(block, h, count, n_nodes)
    roots: list[RefinedRoot] = []
    for s0, v0 in zip(found.values, found.vectors, strict=True):
        root = refine_root(block, h, complex(s0), v0)
        if root.converged and all(abs(root.value - r.value) > 1e-9 * max(1.0, abs(r.value))
                                  for r in roots):
            roots.append(root)
    return sorted(roots, key=lambda r: -r.value.real)


def delay_roots(problem: DelayProblem, h: float) -> DelayRoots:
    """Growth, mode and critical roots at the uniform delay h (module docstring)."""
    if not (h >= 0.0 and math.isfinite(h)):
        raise InvalidDesign("delay.bound", f"a delay must be a finite number >= 0 (s), got {h}")
    critical = _critical_roots(problem, h)
    decay = max(-critical[0].real, -critical[1].real)
    if problem.model == "relative" or h == 0.0:
        value, index, k = _lambert_rightmost(problem, h) if problem.model == "relative" else \
            _zero_delay_rightmost(problem)
        mode: ModeName = "other"
        if index == 0 and k in problem.critical_index:
            mode = "a" if k == problem.critical_index[0] else "b"
        return DelayRoots(h, value.real, mode, value, critical, decay,
                          "lambert" if problem.model == "relative" else "exact")
    if _collocation_size(problem, h) <= COLLOCATION_MAX_SIZE:
        candidates = [r.value for b in problem.blocks for r in rightmost_by_collocation(b, h)]
        method = "collocation"
    else:
        candidates = [r.value for a in problem.others
                      if (r := _followed(problem, a, h)) is not None]
        method = "continuation"
    candidates += [c for c in critical if np.isfinite(c)]
    top = max(candidates, key=lambda c: c.real)
    return DelayRoots(h, top.real, _mode_of(top, critical), top, critical, decay, method)


def _zero_delay_rightmost(problem: DelayProblem) -> tuple[complex, int, int]:
    """Without delay the roots are ``mu rho - g``: the critical pair is on the axis."""
    ia, _ = problem.critical_index
    return complex(problem.plane.modes[ia] * problem.plane.rho - problem.plane.gain), 0, ia


def critical_slopes(problem: DelayProblem) -> tuple[float, float]:
    """``Re ds_k/dh`` at h = 0 for modes a and b (implicit differentiation of Delta)."""
    a, b = (delay_slope(problem.plane, anchor.start, 0.0).real for anchor in problem.critical)
    return a, b


# ---------------------------------------------------------------- margin and sweep

def delay_margin(problem: DelayProblem, horizon: float, tolerance: float) -> DelayMargin:
    """First h with ``max(growth, decay) = ln(1 + tau) / T`` (module docstring)."""
    limit = math.log1p(tolerance) / horizon
    calls = 0

    def excess(h: float) -> float:
        nonlocal calls
        calls += 1
        roots = delay_roots(problem, h)
        if not all(np.isfinite(roots.critical)):
            raise _LostRoot(h)
        return max(roots.growth, roots.decay) - limit

    slope = max(abs(s) for s in critical_slopes(problem))
    h = min(limit / slope if slope > 0 else MAX_DELAY, MAX_DELAY)
    try:
        if excess(h) <= 0.0:
            lo = h
            while True:
                if h >= MAX_DELAY:
                    return DelayMargin(MAX_DELAY, horizon, tolerance, limit, calls, True, None)
                h = min(h * BRACKET_STEP, MAX_DELAY)
                if excess(h) > 0.0:
                    hi = h
                    break
                lo = h
        else:
            hi = h
            while True:
                h /= BRACKET_STEP
                if h <= MIN_DELAY:
                    return DelayMargin(None, horizon, tolerance, limit, calls, False,
                                       f"the rates exceed the limit at every delay down to "
                                       f"{MIN_DELAY:g} s")
                if excess(h) <= 0.0:
                    lo = h
                    break
                hi = h
        h_star = bracketed_root(excess, lo, hi, xtol=MARGIN_RTOL * lo, rtol=MIN_RTOL)
    except _LostRoot as lost:
        return DelayMargin(None, horizon, tolerance, limit, calls, False,
                           f"a critical root could not be followed to h = {lost.h:.3g} s")
    return DelayMargin(float(h_star), horizon, tolerance, limit, calls, False, None)


class _LostRoot(Exception):
    def __init__(self, h: float) -> None:
        super().__init__(h)
        self.h = h


def delay_sweep(problem: DelayProblem, h_min: float, h_max: float, count: int
                ) -> tuple[DelayRoots, ...]:
    """Roots at ``count`` log-spaced uniform delays in [h_min, h_max]."""
    if not 0.0 < h_min <= h_max or not math.isfinite(h_max):
        raise InvalidDesign("sweep", "needs 0 < H_MIN <= H_MAX (s)")
    if count < 1:
        raise InvalidDesign("sweep", "needs at least one point")
    hs = np.geomspace(h_min, h_max, count) if count > 1 else np.array([h_min])
    return tuple(delay_roots(problem, float(h)) for h in hs)


# ---------------------------------------------------------------- per-edge worst case

def edge_bounds(network: Network, bound: float, edges: list[tuple[int, int, float]] | None,
                field: str = "delay.edges") -> NDArray[np.float64]:
    """n x n bounds ``h_ij`` on the edges (a_ij > 0): ``bound`` unless ``edges`` gives
    (from j, to i, bound) for the edge; a listed pair that is not an edge is refused."""
    adjacency = -network.laplacian.copy()
    np.fill_diagonal(adjacency, 0.0)
    out = np.where(adjacency > 0, bound, 0.0)
    for k, (source, target, value) in enumerate(edges or []):
        n = network.n
        if not (0 <= source < n and 0 <= target < n) or adjacency[target, source] <= 0:
            raise InvalidDesign(f"{field}[{k}]",
                                f"{source} -> {target} is not an edge of the graph")
        if not (value >= 0.0 and math.isfinite(value)):
            raise InvalidDesign(f"{field}[{k}].bound", "must be a finite number >= 0 (s)")
        out[target, source] = value
    return out


@lru_cache(maxsize=16)
def _delay_nlp(n: int, edges: tuple[tuple[int, int], ...], model: DelayModel) -> Any:
    """IPOPT on ``max sign Re s`` s.t. ``Delta(s; H) v = 0, c^H v = 1`` for one edge pattern.

    x = [h_e (m), Re v, Im v (n each), Re s, Im s];
    p = [a_e (m), d (n), Re rho, Im rho, g, Re c, Im c (n each)]."""
    import casadi as ca

    m = len(edges)
    x = ca.SX.sym("x", m + 2 * n + 2)
    p = ca.SX.sym("p", m + 3 * n + 3)
    h, vr, vi, sr, si = x[:m], x[m:m + n], x[m + n:m + 2 * n], x[-2], x[-1]
    a, d = p[:m], p[m:m + n]
    rr, ri, g = p[m + n], p[m + n + 1], p[m + n + 2]
    cr, ci = p[m + n + 3:m + 2 * n + 3], p[m + 2 * n + 3:]
    # (rho (diag(dd) - A o E)) v, row by row; E_e = e^{-s h_e} = e^{-sr h}(cos(si h) - i sin)
    er = ca.exp(-sr * h) * ca.cos(si * h)
    ei = -ca.exp(-sr * h) * ca.sin(si * h)
    rows_r: list[Any] = [(sr + g) * vr[i] - si * vi[i] for i in range(n)]
    rows_i: list[Any] = [(sr + g) * vi[i] + si * vr[i] for i in range(n)]
    inner_r: list[Any] = [0] * n
    inner_i: list[Any] = [0] * n
    if model == "neighbours":
        for i in range(n):
            inner_r[i] = d[i] * vr[i]
            inner_i[i] = d[i] * vi[i]
    for e, (i, j) in enumerate(edges):
        diff_r = vr[j] - (vr[i] if model == "relative" else 0)
        diff_i = vi[j] - (vi[i] if model == "relative" else 0)
        inner_r[i] -= a[e] * (er[e] * diff_r - ei[e] * diff_i)
        inner_i[i] -= a[e] * (er[e] * diff_i + ei[e] * diff_r)
    for i in range(n):
        rows_r[i] += rr * inner_r[i] - ri * inner_i[i]
        rows_i[i] += rr * inner_i[i] + ri * inner_r[i]
    g_eq = ca.vertcat(*rows_r, *rows_i, ca.dot(cr, vr) + ca.dot(ci, vi) - 1.0,
                      ca.dot(cr, vi) - ca.dot(ci, vr))
    opts: dict[str, Any] = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                            "ipopt.tol": 1e-12, "ipopt.max_iter": 200}
    return ca.nlpsol("delay_eigenpair", "ipopt", {"x": x, "p": p, "f": -sr, "g": g_eq}, opts)


def _follow_path(block: DelayBlock, start: RefinedRoot, delays: NDArray[np.float64]
                 ) -> RefinedRoot | None:
    """A root continued along ``t H``, t from 0 to 1 (Newton corrector, halving steps)."""
    root, t, step = start, 0.0, 1.0
    for _ in range(CONTINUATION_STEPS):
        if t >= 1.0:
            return root
        t_next = min(1.0, t + step)
        rate = block.edge_rates(root.value, t * delays, root.right, root.left)
        pred = root.value + complex(np.sum(rate * delays)) * (t_next - t)
        cand = refine_root(block, t_next * delays, pred, root.right)
        if _on_branch(cand, pred, root.value):
            root, t = cand, t_next
            step *= 1.5
        else:
            step /= 2.0
            if step <= 1e-14:
                return None
    return None


def _edge_list(bounds: NDArray[np.float64], adjacency: NDArray[np.float64]
               ) -> tuple[tuple[int, int], ...]:
    rows, cols = np.nonzero(adjacency > 0)
    return tuple((int(i), int(j)) for i, j in zip(rows, cols, strict=True))


def _ipopt_worst(problem: DelayProblem, anchor: _Anchor, bounds: NDArray[np.float64],
                 start: NDArray[np.float64]) -> tuple[NDArray[np.float64], SolverStatus]:
    block = problem.plane
    edges = _edge_list(bounds, block.adjacency)
    idx = tuple(np.array(edges).T)
    root = _follow_path(block, anchor.start, start)
    v, s = (root.right, root.value) if root is not None else (anchor.start.right,
                                                             anchor.start.value)
    c = v / np.vdot(v, v)
    solver = _delay_nlp(block.n, edges, problem.model)
    x0 = np.concatenate([start[idx], v.real, v.imag, [s.real, s.imag]])
    params = np.concatenate([block.adjacency[idx], block.degree,
                             [block.rho.real, block.rho.imag, block.gain], c.real, c.imag])
    inf = np.full(2 * block.n + 2, np.inf)
    sol = solver(x0=x0, p=params, lbx=np.concatenate([np.zeros(len(edges)), -inf]),
                 ubx=np.concatenate([bounds[idx], inf]), lbg=0.0, ubg=0.0)
    status = IPOPT_STATUS.get(solver.stats()["return_status"], SolverStatus.FAILED)
    out = np.zeros_like(bounds)
    out[idx] = np.clip(np.asarray(sol["x"]).ravel()[:len(edges)], 0.0, bounds[idx])
    return out, status


def _gradient_worst(problem: DelayProblem, anchor: _Anchor, bounds: NDArray[np.float64],
                    start: NDArray[np.float64]) -> tuple[NDArray[np.float64], SolverStatus]:
    block = problem.plane
    edges = _edge_list(bounds, block.adjacency)
    idx = tuple(np.array(edges).T)
    state: dict[str, RefinedRoot | None] = {"root": _follow_path(block, anchor.start, start)}

    def objective(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        delays = np.zeros_like(bounds)
        delays[idx] = x
        prev = state["root"]
        root = refine_root(block, delays, prev.value, prev.right) if prev is not None else None
        if root is None or not root.converged:
            root = _follow_path(block, anchor.start, delays)
        if root is None:
            raise _LostRoot(float(x.max(initial=0.0)))
        state["root"] = root
        rate = block.edge_rates(root.value, delays, root.right, root.left)
        return -root.value.real, -rate.real[idx]

    try:
        res = minimize(objective, start[idx], jac=True, method="L-BFGS-B",
                       bounds=list(zip(np.zeros(len(edges)), bounds[idx], strict=True)),
                       options={"maxiter": GRADIENT_ITERATIONS, "ftol": 1e-15, "gtol": 1e-14})
    except (_LostRoot, np.linalg.LinAlgError):
        return start, SolverStatus.FAILED
    out = np.zeros_like(bounds)
    out[idx] = np.clip(res.x, 0.0, bounds[idx])
    status = SolverStatus.OPTIMAL if res.success else (
        SolverStatus.MAX_ITERATIONS if res.nit >= GRADIENT_ITERATIONS else SolverStatus.INACCURATE)
    return out, status


def worst_case_delays(problem: DelayProblem, bounds: NDArray[np.float64]) -> DelayWorstCase:
    """Largest Re s of the critical roots over ``0 <= h_ij <= bounds_ij`` (module docstring).
    Starts: every edge at its bound, and the vertex the first-order rates ``Re ds/dh_ij`` point
    to; each candidate's root is reproduced by continuation along ``t H`` and the best kept."""
    block = problem.plane
    best: DelayWorstCase | None = None
    solve: Callable[[DelayProblem, _Anchor, NDArray[np.float64], NDArray[np.float64]],
                    tuple[NDArray[np.float64], SolverStatus]]
    solve = _ipopt_worst if problem.n <= IPOPT_MAX_AGENTS else _gradient_worst
    for anchor in problem.critical:
        rate0 = block.edge_rates(anchor.start.value, 0.0, anchor.start.right,
                                 anchor.start.left).real
        starts = [bounds, np.where(rate0 > 0, bounds, 0.0)]
        for start in starts:
            candidates = [(start, SolverStatus.OPTIMAL)]
            if np.any(bounds > 0):
                with contextlib.suppress(RuntimeError):  # CasADi: NaN in the NLP
                    candidates.insert(0, solve(problem, anchor, bounds, start))
            for delays, status in candidates:
                root = _follow_path(block, anchor.start, delays)
                if root is not None and (best is None or root.value.real > best.growth):
                    best = DelayWorstCase(delays, root.value.real, anchor.mode, root.value,
                                          status, bounds)
    if best is None:
        return DelayWorstCase(bounds, float("nan"), "a", complex("nan"), SolverStatus.FAILED,
                              bounds)
    return best


# ---------------------------------------------------------------- delay-aware gains

def _gains_step(problem: DelayProblem, theta: float, gain: float, h: float,
                roots: tuple[RefinedRoot, RefinedRoot]
                ) -> tuple[float, float, tuple[RefinedRoot, RefinedRoot]] | None:
    """Newton on F(theta, g, omega_a, omega_b) = (s_a - i omega_a, s_b - i omega_b) (four real
    equations) at delay h, the roots s_k(theta, g) refined from ``roots`` at every iterate."""
    current = roots
    for _ in range(30):
        block = dataclasses.replace(problem.plane, rho=complex(np.exp(1j * theta)), gain=gain)
        refined = tuple(refine_root(block, h, r.value, r.right) for r in current)
        if not all(r.converged for r in refined):
            return None
        current = (refined[0], refined[1])
        omega = [r.value.imag for r in current]
        residual = np.array([v for r, om in zip(current, omega, strict=True)
                             for v in (r.value.real, r.value.imag - om)])
        jac = np.zeros((4, 4))
        for k, r in enumerate(current):
            d_theta = root_rate(block, h, r, block.theta_derivative(r.value, h))
            d_gain = root_rate(block, h, r, np.eye(block.n, dtype=np.complex128))
            jac[2 * k] = [d_theta.real, d_gain.real, 0.0, 0.0]
            jac[2 * k + 1] = [d_theta.imag, d_gain.imag, 0.0, 0.0]
            jac[2 * k + 1, 2 + k] = -1.0
        if np.abs(residual[::2]).max() <= NOMINAL_TOL:
            return theta, gain, current
        try:
            step = np.linalg.solve(jac, -residual)
        except np.linalg.LinAlgError:
            return None
        theta, gain = theta + float(step[0]), gain + float(step[1])
    return None


def delay_aware_gains(problem: DelayProblem, h0: float) -> DelayAwareGains:
    """Critical gains for the nominal delay h0 by continuation from h = 0 (module docstring)."""
    if not (h0 >= 0.0 and math.isfinite(h0)):
        raise InvalidDesign("delay.nominal", f"must be a finite number >= 0 (s), got {h0}")
    theta, gain = problem.pair.theta_f, problem.pair.g_f
    roots = (problem.critical[0].start, problem.critical[1].start)
    h, step = 0.0, h0
    while h < h0:
        h_next = min(h0, h + step)
        done = _gains_step(problem, theta, gain, h_next, roots)
        if done is None:
            step /= 2.0
            if step <= 1e-12 * h0:
                return DelayAwareGains(h0, None, None, None, None, None, False,
                                       f"Newton continuation lost the critical roots at "
                                       f"h = {h:.3g} s")
            continue
        theta, gain, roots = done
        h, step = h_next, step * 1.5
    omega = (roots[0].value.imag, roots[1].value.imag)
    residual = max(abs(r.value.real) for r in roots)
    theta = math.remainder(theta, 2 * math.pi)
    other = _rightmost_other(problem, theta, gain, h0, (roots[0].value, roots[1].value))
    reason = None
    if gain <= 0.0:
        reason = f"the gain g_f = {gain:.6g} is not positive"
    elif omega[0] == 0.0 or omega[1] == 0.0 or abs(abs(omega[0]) - abs(omega[1])) <= 1e-9:
        reason = "the critical frequencies are zero or equal in magnitude"
    elif other is None:
        reason = "the other roots could not be computed"
    elif other >= -FEASIBLE_TOL:
        reason = f"another root has Re s = {other:.3g} 1/s, not left of the axis"
    return DelayAwareGains(h0, theta, gain, omega, residual, other, reason is None, reason)


def _rightmost_other(problem: DelayProblem, theta: float, gain: float, h: float,
                     critical: tuple[complex, complex]) -> float | None:
    """Largest Re s over every root but the two critical ones, at (theta, gain, h)."""
    shifted = delay_problem(problem.network, problem.pair, problem.model, theta, gain,
                            problem.spectrum)
    values: list[complex] = []
    if problem.model == "relative":
        for index, block in enumerate(shifted.blocks):
            nu = block.modes * block.rho
            roots = lambert_rightmost(nu, gain, h).roots
            if index == 0:  # the critical modes' other branches count, their principal not
                crit = list(problem.critical_index)
                roots = np.concatenate([np.delete(roots, crit),
                                        lambert_rightmost(nu[crit], gain, h, 1).roots])
            values.extend(complex(r) for r in roots)
    elif h > 0 and _collocation_size(shifted, h) <= COLLOCATION_MAX_SIZE:
        values = [r.value for b in shifted.blocks for r in rightmost_by_collocation(b, h)]
    else:
        followed = [_followed(shifted, a, h) for a in shifted.others]
        if any(r is None for r in followed):
            return None
        values = [r.value for r in followed if r is not None]
    rest = [v for v in values if _mode_of(v, critical) == "other"]
    return max((v.real for v in rest), default=-math.inf)
