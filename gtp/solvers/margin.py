"""Robustness margins (SPEC section 4): the largest uniform bound eps that keeps the formation's
radius within ``[1/(1+tau), 1+tau]`` over the mission horizon T, i.e.

    ``max(alpha(eps), beta(eps)) * T <= ln(1 + tau)``.

The attained margin uses the worst case over every mode (:mod:`gtp.solvers.worst_case`: alpha is
the worst spectral abscissa, beta the critical modes' decay); the guaranteed margin uses
the structured certified growth bound ``alpha_upper`` (:mod:`gtp.solvers.structured`, valid for
time-varying errors, O(n^3) once per design and cheap per eps) in place of alpha. The certificate
bounds growth only, so the decay side of the guaranteed margin still rests on the attained beta
(nondecreasing in eps, so it holds below eps*). The rates grow about linearly with eps and the
worst case keeps its sign pattern, so the attained search roots a cheap lower bound: the rate at
the witnesses found so far, scaled to the box (every mode at each point: a few eigenvalue
problems, no optimisation); at that root one full multi-start worst case (warm-started from the
scaled witnesses) checks it, and when it finds a worse rate its witnesses join and the root moves
down. So eps* is where a full worst case holds the limit and the witnesses' rate at eps*(1 +
tolerance) breaks it, in two or three worst cases instead of one per root-finding step.

:func:`sweep` gives alpha, beta and alpha_upper at log-spaced bounds: the curve eps* is read from.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.modes import lost_rows, nominal_modes, rate_limit, separation
from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair
from gtp.analysis.sensitivity import Sensitivity, sensitivities
from gtp.errors import InvalidDesign
from gtp.solvers.certificate import ONE_SOLVE_MAX_AGENTS, RICCATI_MAX_AGENTS, certified_bound
from gtp.solvers.scalar import bracketed_root
from gtp.solvers.structured import ModalSplit
from gtp.solvers.worst_case import DEFAULT_STARTS, WorstCase, witness_rate, worst_case

REL_TOL = 1e-3  # relative accuracy of the attained margin
GUARANTEED_REL_TOL = 1e-3  # cheap: the structured bound is O(n^2) per eps after its set-up
GUARANTEED_DIGITS = 3  # significant digits reported (the search's tolerance supports them)
UNCERTIFIED = 1e300  # the rate an uncertifiable box is treated as having
MIN_BOUND = 1e-12  # rad: below this the search gives up (reported as "no margin")
MAX_BOUND = 1.0  # rad: a larger margin is reported as "at least MAX_BOUND"
BRACKET_STEP = 1.25
RECHECKS = 6  # rounds of "full worst case at the root; if it is worse, root again below"
WARM_KEPT = 24  # witnesses passed on between the worst cases of one search
RICCATI_BELOW = 0.9  # the Riccati bound is tried when the structured margin is below this * eps*
RICCATI_CHECKS = 3  # Riccati bounds at most per guaranteed search
# and only up to this size: n = 56 ~1-3 s CPU per bound, n = 100 ~3 s (its whole margins process
# 4 -> 7.5 s CPU with one), n = 161 20-60 s; and again above RICCATI_MAX_AGENTS (its modal form:
# n = 1000 ~3 s per bound with the structured bound's per-eps part)
RICCATI_MARGIN_AGENTS = 60


@dataclass(frozen=True)
class Margin:
    """``bound`` = attained margin eps*, ``guaranteed_bound`` = certified one (None when not
    asked for or not certifiable, then ``guaranteed_reason`` says why);
    ``rate_limit = ln(1 + tolerance) / horizon``; ``evaluations`` full worst cases in the
    attained search, ``certificates`` structured bounds in the guaranteed one."""

    bound: float
    horizon: float
    tolerance: float
    rate_limit: float
    guaranteed_bound: float | None
    evaluations: int
    certificates: int
    guaranteed_reason: str | None = None
    binding: str | None = None  # what reaches the limit at eps*: "growth of mode b", ...


@dataclass
class _Warm:
    """Worst cases of one search: each starts from the witnesses found so far, as they are (a
    smaller box's lie in this one: a sweep never falls) and scaled to this box (the sign pattern
    of a worst case moves little with eps)."""

    network: Network
    pair: Pair
    found: list[WorstCase] = field(default_factory=list)
    last: dict[float, WorstCase] = field(default_factory=dict)

    def __call__(self, eps: float, starts: int = DEFAULT_STARTS) -> WorstCase:
        # newest first: the worst case values its first warm witnesses whatever their rank
        found = self.found[::-1]
        warm = [w for wc in found for w in (wc.delta_theta, wc.beta_delta_theta)]
        scaled = [w * (eps / float(wc.bound.max())) for wc in found
                  for w in (wc.delta_theta, wc.beta_delta_theta)]
        wc = worst_case(self.network, self.pair, np.full(self.network.n, eps), starts=starts,
                        warm=[*warm[:WARM_KEPT], *scaled[:WARM_KEPT]])
        self.found.append(wc)
        self.last[eps] = wc
        return wc

    def lower(self, eps: float) -> float:
        """A lower bound on max(alpha, beta) at the uniform bound eps: every witness found so
        far, scaled into that box."""
        return max(witness_rate(self.network, self.pair, wc, eps / float(wc.bound.max()))
                   for wc in self.found)


def binding(wc: WorstCase) -> str:
    """Which side of the criterion is the larger at this worst case."""
    if wc.alpha >= wc.beta:
        name = f"mode {wc.mode}" if wc.mode != "other" else \
            f"another mode (nominal {wc.nominal.real:.6g}{wc.nominal.imag:+.6g}i)"
        return f"growth of {name}"
    return f"decay of mode {wc.beta_mode}"


def _largest(rate: Callable[[float], float], limit: float, guess: float, rel_tol: float,
             step: float) -> tuple[float, int]:
    """Largest eps in (0, MAX_BOUND] with ``rate(eps) <= limit`` (rate nondecreasing), to
    ``rel_tol``; the bracket grows from ``guess`` by factors ``step``."""
    known: dict[float, float] = {}  # Brent's method starts by valuing the bracket's ends again

    def excess(eps: float) -> float:
        if eps not in known:
            known[eps] = rate(eps) - limit
        return known[eps]

    lo, hi = None, None
    eps = min(guess, MAX_BOUND)
    while lo is None or hi is None:
        if excess(eps) <= 0.0:
            lo = eps
            if eps >= MAX_BOUND:
                return MAX_BOUND, len(known)
            eps = min(eps * step, MAX_BOUND)
        else:
            hi = eps
            eps /= step
        if eps < MIN_BOUND:
            return 0.0, len(known)
    root = bracketed_root(excess, lo, hi, xtol=rel_tol * lo, rtol=rel_tol)
    safe = max(lo, float(root) * (1.0 - rel_tol))  # on the safe side of the tolerance
    if safe != lo and excess(safe) > 0.0:  # checked, not interpolated
        safe = lo
    return safe, len(known)


def margin(
    network: Network,
    pair: Pair,
    horizon: float,
    tolerance: float,
    *,
    guaranteed: bool = True,
    split: ModalSplit | None = None,
    sensitivity: Sensitivity | None = None,
    start: WorstCase | None = None,
) -> Margin:
    """Attained margin eps* (worst case) and, when ``guaranteed``, the certified margin.
    ``split`` reuses the certificate's eps-independent modal data, ``sensitivity`` the caller's
    sensitivities of (network, pair), ``start`` a worst case of the design the caller has (its
    witnesses seed the search)."""
    if not horizon > 0:
        raise InvalidDesign("horizon", "must be > 0 (s)")
    if not tolerance > 0:
        raise InvalidDesign("tolerance", "must be > 0")
    limit = rate_limit(horizon, tolerance)
    sens = sensitivity if sensitivity is not None else sensitivities(
        network.laplacian, pair, network.axis, network.dimension)
    slope = float(np.abs(sens.rate).sum(axis=0).max())
    guess = min(max(limit / slope if slope > 0 else MAX_BOUND, MIN_BOUND), MAX_BOUND)
    search = _Warm(network, pair)
    if start is not None and start.bound.max() > 0:
        search.found.append(start)
    else:
        search(guess)
    bound = _attained(search, limit, guess)
    bind = binding(search.last[bound]) if bound in search.last else None
    calls = len(search.last)
    if not guaranteed:
        return Margin(bound, horizon, tolerance, limit, None, calls, 0, binding=bind)
    if bound <= 0:
        return Margin(bound, horizon, tolerance, limit, None, calls, 0,
                      f"no bound above {MIN_BOUND:g} rad keeps the attained rate within the limit")
    found, certs, reason = _guaranteed(network, pair, bound, limit, split)
    return Margin(bound, horizon, tolerance, limit, found, calls, certs, reason, bind)


def _attained(search: _Warm, limit: float, guess: float) -> float:
    """Root of the witnesses' rate, checked by a full worst case there; a worse rate found by the
    check joins the witnesses and the root moves down (the check's own witnesses are above the
    limit at that bound), until a check holds. After RECHECKS failed rounds the bound shrinks
    by BRACKET_STEP per check: every bound returned has held a full worst case."""
    bound = guess
    for _ in range(RECHECKS):
        bound, _ = _largest(search.lower, limit, bound, REL_TOL, BRACKET_STEP)
        if bound <= 0:
            return 0.0  # the witnesses break the limit already: so does every worst case
        wc = search(bound)
        if max(wc.alpha, wc.beta) <= limit:
            return bound
    while bound >= MIN_BOUND:
        bound /= BRACKET_STEP
        wc = search(bound)
        if max(wc.alpha, wc.beta) <= limit:
            return bound
    return 0.0


def _guaranteed(network: Network, pair: Pair, attained: float, limit: float,
                split: ModalSplit | None) -> tuple[float | None, int, str | None]:
    """Largest eps <= eps* whose certified growth bound is below ``limit`` (every eps returned
    is certified); below eps* the decay side holds already (beta is nondecreasing in eps).
    The structured bound (cheap per eps) is rooted; where it leaves the margin below
    RICCATI_BELOW * eps*, a few Riccati bounds (:func:`_riccati_margin`) may raise it: up to
    RICCATI_MARGIN_AGENTS, and above RICCATI_MAX_AGENTS, where they take the modal form."""
    split = split if split is not None else ModalSplit(network, pair)
    found, calls, reason = _structured_margin(network, pair, attained, limit, split)
    affordable = network.n <= RICCATI_MARGIN_AGENTS or network.n > RICCATI_MAX_AGENTS
    if affordable and (found is None or found < RICCATI_BELOW * attained):
        better, more = _riccati_margin(network, pair, attained, limit, split, found or 0.0)
        calls += more
        if better is not None and (found is None or better > found):
            found, reason = better, None
    return found, calls, reason


def _upper(network: Network, pair: Pair, eps: float, split: ModalSplit, riccati: bool) -> float:
    """alpha_upper at the uniform bound eps (UNCERTIFIED when not certifiable: finite, for
    Brent's method)."""
    cert = certified_bound(network, pair, np.full(network.n, eps), split=split, sdp=False,
                           riccati=riccati)
    return cert.alpha_upper if cert.alpha_upper is not None else UNCERTIFIED


def _structured_margin(network: Network, pair: Pair, attained: float, limit: float,
                       split: ModalSplit) -> tuple[float | None, int, str | None]:
    """The root of the structured bound below eps* (Brent), rounded down."""
    known: dict[float, float] = {}  # Brent's method starts by valuing the bracket's ends again

    def upper(eps: float) -> float:
        if eps not in known:
            known[eps] = _upper(network, pair, eps, split, riccati=False)
        return known[eps]

    first = upper(attained)
    if first <= limit:
        return attained, len(known), None  # eps* itself: never above the attained margin
    # eps* fails, so the root is bracketed from above by it; the linear guess from below
    hi = attained
    lo = attained * limit / first if first < UNCERTIFIED else attained / 10.0
    while upper(lo) > limit:
        hi, lo = lo, lo / 4.0
        if lo < MIN_BOUND:
            return None, len(known), (f"no bound above {MIN_BOUND:g} rad has a certified "
                                      "growth rate within the limit")
    root = bracketed_root(lambda eps: upper(eps) - limit, lo, hi, xtol=GUARANTEED_REL_TOL * lo,
                          rtol=GUARANTEED_REL_TOL)
    found = max(lo, float(root) * (1.0 - GUARANTEED_REL_TOL))
    found = found if upper(found) <= limit else lo  # certified, not interpolated
    # the digits the tolerance supports, rounded down: a smaller box, still certified (the
    # Lyapunov function of a box holds in every box inside it)
    return round_down(found, GUARANTEED_DIGITS), len(known), None


def _riccati_margin(network: Network, pair: Pair, attained: float, limit: float,
                    split: ModalSplit, floor: float) -> tuple[float | None, int]:
    """The largest of at most RICCATI_CHECKS bounds in (floor, eps*] that the certificate with
    the Riccati bound holds within the limit: eps* first, then secant steps
    ``eps * limit / alpha_upper(eps)`` (the rate grows at least linearly in eps, so a step
    from above lands at or above the root only when the growth is near linear: each is checked).
    None when none is certified above floor."""
    eps, calls = attained, 0
    while calls < RICCATI_CHECKS:
        calls += 1
        upper = _upper(network, pair, eps, split, riccati=True)
        if upper <= limit:
            return eps, calls
        if upper >= UNCERTIFIED:
            break
        eps = round_down(eps * limit / upper * (1.0 - GUARANTEED_REL_TOL), GUARANTEED_DIGITS)
        if eps <= floor:
            break
    return None, calls


@dataclass(frozen=True)
class SweepPoint:
    """alpha, beta (worst case) and alpha_upper (certified; None when not certifiable) at one
    uniform bound; ``mode`` reaches alpha."""

    bound: float
    alpha: float
    beta: float
    alpha_upper: float | None
    mode: str = "a"


def sweep(network: Network, pair: Pair, eps_min: float, eps_max: float, count: int,
          *, split: ModalSplit | None = None) -> tuple[SweepPoint, ...]:
    """alpha, beta and alpha_upper at ``count`` log-spaced uniform bounds in
    ``[eps_min, eps_max]`` (SPEC section 4, the curve a designer reads eps* from).

    Monotone by construction: each worst case starts from the smaller bounds' witnesses (they
    lie in its box), so alpha and beta never fall; a certificate for a box also holds for every
    smaller box, so alpha_upper at each bound is the smallest certified at it or above.
    Above ONE_SOLVE_MAX_AGENTS the sweep's certificates are the structured and Riccati bounds:
    the far one solve (20-60 s CPU each) is for a single bound."""
    if not 0 < eps_min <= eps_max < math.pi:
        raise InvalidDesign("sweep", f"needs 0 < EPS_MIN <= EPS_MAX < pi, got {eps_min:g}, "
                                     f"{eps_max:g}")
    if count < 1:
        raise InvalidDesign("sweep", f"needs K >= 1 bounds, got {count}")
    split = split if split is not None else ModalSplit(network, pair)
    search = _Warm(network, pair)
    # above ONE_SOLVE_MAX_AGENTS the only SDP is the far one solve, 20-60 s CPU per bound
    sdp = None if network.n <= ONE_SOLVE_MAX_AGENTS else False
    points = []
    for eps in np.geomspace(eps_min, eps_max, count):
        wc = search(float(eps))
        cert = certified_bound(network, pair, np.full(network.n, eps), lower=wc.alpha,
                               split=split, sdp=sdp)
        points.append(SweepPoint(float(eps), wc.alpha, wc.beta, cert.alpha_upper, wc.mode))
    best: float | None = None
    for k in range(len(points) - 1, -1, -1):
        upper = points[k].alpha_upper
        if upper is not None and (best is None or upper < best):
            best = upper
        if best is not None and best != upper:
            points[k] = dataclasses.replace(points[k], alpha_upper=best)
    return tuple(points)


PER_AGENT_MAX_AGENTS = 60  # above: not computed (2n block eigenproblems per search step)
PER_AGENT_TOP = 3.0  # rad: an agent tolerating this alone is reported as not mattering
PER_AGENT_STEPS = (0.5, 1.0)  # continuation of the critical modes along one coordinate
PER_AGENT_BISECTIONS = 10  # a factor-2 bracket to about 7e-4 relative


@dataclass(frozen=True)
class AgentTolerance:
    """``bound`` = eps_i*: the largest |dtheta_i| with only agent i perturbed that keeps the
    pattern (None when no error below PER_AGENT_TOP loses it, or when not computed: then
    ``reason`` says why)."""

    bound: float | None
    reason: str | None = None


def per_agent_tolerances(network: Network, pair: Pair, limit: float
                         ) -> tuple[AgentTolerance, ...]:
    """eps_i* for every agent (SPEC section 4), all agents at once: both signs of
    ``dtheta = +-e e_i`` are tested against ``max(abscissa, decay) <= limit`` (every mode,
    :mod:`gtp.analysis.modes`); e grows by factors 2 from the first-order estimate
    ``limit / max_k |d Re lambda_k / d theta_i|`` (or shrinks) to a bracket, then geometric
    bisection. Each test is :func:`gtp.analysis.modes.lost_rows` (the axis block and the
    continuation steps only where they can decide the answer)."""
    n = network.n
    if n > PER_AGENT_MAX_AGENTS:
        why = (f"per-agent tolerances are computed up to {PER_AGENT_MAX_AGENTS} agents "
               f"(this design has {n})")
        return tuple(AgentTolerance(None, why) for _ in range(n))
    nominal = nominal_modes(network, pair)
    sep = separation(network, pair)
    slope = np.abs(nominal.sensitivity[:, list(nominal.critical)].real).max(axis=1)
    guess = np.clip(np.where(slope > 0, limit / np.maximum(slope, 1e-300), 1e-2), 1e-9,
                    PER_AGENT_TOP)

    def lost(agents: NDArray[np.intp], size: NDArray[np.float64]) -> NDArray[np.bool_]:
        k = len(agents)
        d = np.zeros((2 * k, n))
        d[np.arange(k), agents] = size
        d[k + np.arange(k), agents] = -size
        lost_at = lost_rows(network, pair, sep, d, limit, PER_AGENT_STEPS)
        out: NDArray[np.bool_] = lost_at[:k] | lost_at[k:]
        return out

    lo = np.zeros(n)
    hi = np.full(n, np.inf)
    size = guess.copy()
    open_ = np.arange(n)
    while len(open_):  # bracket: lo kept, hi lost (or lo at the top)
        bad = lost(open_, size[open_])
        hi[open_[bad]] = size[open_[bad]]
        lo[open_[~bad]] = size[open_[~bad]]
        done = np.isfinite(hi[open_]) & (lo[open_] > 0) | (~bad & (size[open_] >= PER_AGENT_TOP))
        done |= bad & (size[open_] <= 1e-12)
        open_ = open_[~done]
        size[open_] = np.where(np.isfinite(hi[open_]), size[open_] / 2.0,
                               np.minimum(size[open_] * 2.0, PER_AGENT_TOP))
    finite = np.flatnonzero(np.isfinite(hi) & (lo > 0))
    for _ in range(PER_AGENT_BISECTIONS):
        if not len(finite):
            break
        mid = np.sqrt(lo[finite] * hi[finite])
        bad = lost(finite, mid)
        hi[finite[bad]] = mid[bad]
        lo[finite[~bad]] = mid[~bad]
    out = []
    for i in range(n):
        if np.isfinite(hi[i]):
            out.append(AgentTolerance(float(lo[i])))
        elif slope[i] == 0:
            out.append(AgentTolerance(None, f"agent {i}'s gain does not matter: no error below "
                                            f"{PER_AGENT_TOP:g} rad on it alone loses the pattern "
                                            "(zero first-order sensitivity)"))
        else:
            out.append(AgentTolerance(None, f"no error below {PER_AGENT_TOP:g} rad on agent {i} "
                                            "alone loses the pattern"))
    return tuple(out)


def round_down(value: float, digits: int) -> float:
    """``value`` rounded down to ``digits`` significant digits."""
    if not math.isfinite(value) or value <= 0.0:
        return value
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(value)))
    return math.floor(value * scale * (1 + 1e-15)) / scale
