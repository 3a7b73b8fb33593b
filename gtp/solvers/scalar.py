"""Two small derivative-free solvers on scalar functions, numpy only: a bracketed root
(:func:`bracketed_root`, Brent's method) and a local minimum from a simplex (:func:`nelder_mead`).

Both follow the steps of scipy's ``brentq`` and ``minimize(method="Nelder-Mead")`` for the
options gtp uses, so they reach the same points with the same number of evaluations; they live
here because importing ``scipy.optimize`` costs a margins process ~0.45 s of CPU (it loads linprog,
scipy.fft, scipy.special and scipy.spatial), several times what the calls themselves take at
n = 10.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

MIN_RTOL = 4.0 * float(np.finfo(float).eps)  # below this the step test cannot be met reliably
ROOT_ITERATIONS = 100


def bracketed_root(f: Callable[[float], float], lo: float, hi: float, *, xtol: float,
                   rtol: float, iterations: int = ROOT_ITERATIONS) -> float:
    """A root of f in [lo, hi] (``f(lo)`` and ``f(hi)`` of opposite signs or one of them zero)
    to within ``xtol + rtol * |root|``, by Brent's method (R. P. Brent, *Algorithms for
    Minimization Without Derivatives*, Prentice-Hall 1973, ch. 4; in the form of C. Harris's
    ``brentq`` in scipy): each step takes the secant or inverse quadratic interpolation step when
    it stays well inside the bracket and shrinks fast enough, else bisects, so every iterate
    stays in the bracket and the bracket at least halves every two steps. The estimate returned
    is the bracket's end with the smaller |f|.

    Raises ValueError for a bracket without a sign change, a NaN value or tolerances out of range;
    RuntimeError when ``iterations`` steps did not reach the tolerance."""
    if not xtol > 0:
        raise ValueError(f"xtol must be > 0 (got {xtol:g})")
    if not rtol >= MIN_RTOL:
        raise ValueError(f"rtol must be >= {MIN_RTOL:g} (got {rtol:g})")

    def value(x: float) -> float:
        fx = float(f(x))
        if math.isnan(fx):
            raise ValueError(f"the function is NaN at {x!r}")
        return fx

    # best: the current estimate; prev: the one before; far: the bracket's other end
    prev, best = float(lo), float(hi)
    f_prev, f_best = value(prev), value(best)
    if f_prev * f_best > 0:
        raise ValueError(f"f({lo!r}) and f({hi!r}) have the same sign: no bracket")
    if f_prev == 0:
        return prev
    if f_best == 0:
        return best
    far, f_far = 0.0, 0.0
    step = last_step = 0.0
    for _ in range(iterations):
        if f_prev != 0 and f_best != 0 and math.copysign(1.0, f_prev) != math.copysign(1.0, f_best):
            far, f_far = prev, f_prev  # the sign change is now between best and prev
            step = last_step = best - prev
        if abs(f_far) < abs(f_best):  # keep the smaller |f| as the estimate
            prev, best, far = best, far, best
            f_prev, f_best, f_far = f_best, f_far, f_best
        tol = (xtol + rtol * abs(best)) / 2.0
        half = (far - best) / 2.0  # the bisection step
        if f_best == 0 or abs(half) < tol:
            return best
        if abs(last_step) > tol and abs(f_best) < abs(f_prev):
            if prev == far:  # two points: the secant
                trial = -f_best * (best - prev) / (f_best - f_prev)
            else:  # three: inverse quadratic interpolation
                slope_prev = (f_prev - f_best) / (prev - best)
                slope_far = (f_far - f_best) / (far - best)
                trial = -f_best * (f_far * slope_far - f_prev * slope_prev) / (
                    slope_far * slope_prev * (f_far - f_prev))
            # accepted only well inside the bracket and shorter than half the step before last
            if 2 * abs(trial) < min(abs(last_step), 3 * abs(half) - tol):
                last_step, step = step, trial
            else:
                last_step = step = half
        else:
            last_step = step = half
        prev, f_prev = best, f_best
        best += step if abs(step) > tol else (tol if half > 0 else -tol)  # at least tol
        f_best = value(best)
    raise RuntimeError(f"no root to the tolerance after {iterations} steps (last {best!r})")


@dataclass(frozen=True)
class Minimum:
    """The best vertex a local search found, its value and the evaluations it took."""

    x: NDArray[np.float64]
    value: float
    evaluations: int


class _Spent(Exception):
    """The evaluation budget is used up (ends the search where it is)."""


def nelder_mead(f: Callable[[NDArray[np.float64]], float], simplex: NDArray[np.float64], *,
                evaluations: int, xatol: float, fatol: float) -> Minimum:
    """A local minimum of f by the Nelder-Mead simplex method (J. A. Nelder and R. Mead, *A
    simplex method for function minimization*, Computer Journal 7, 1965, with the standard
    coefficients: reflection 1, expansion 2, contraction and shrink 1/2; the steps of scipy's
    ``minimize(method="Nelder-Mead")`` without bounds), from the (N + 1, N) ``simplex``, in at
    most ``evaluations`` calls of f. It stops when every vertex is within ``xatol`` of the best
    in each coordinate and every value within ``fatol`` of the best one."""
    sim = np.array(simplex, dtype=float)
    n = sim.shape[1]
    if sim.shape != (n + 1, n):
        raise ValueError(f"the simplex must have shape (N + 1, N), got {sim.shape}")
    calls = 0

    def value(x: NDArray[np.float64]) -> float:
        nonlocal calls
        if calls >= evaluations:
            raise _Spent
        calls += 1
        return float(f(x.copy()))

    values = np.full(n + 1, np.inf)
    with contextlib.suppress(_Spent):
        for k in range(n + 1):
            values[k] = value(sim[k])
    order = np.argsort(values)
    sim, values = sim[order], values[order]
    while calls < evaluations:
        if (np.max(np.abs(sim[1:] - sim[0])) <= xatol
                and np.max(np.abs(values[0] - values[1:])) <= fatol):
            break
        with contextlib.suppress(_Spent):
            _step(sim, values, value)
        order = np.argsort(values)
        sim, values = sim[order], values[order]
    return Minimum(sim[0], float(values[0]), calls)


def _step(sim: NDArray[np.float64], values: NDArray[np.float64],
          value: Callable[[NDArray[np.float64]], float]) -> None:
    """One Nelder-Mead step on the sorted simplex, in place: the worst vertex is reflected
    through the others' centroid, then expanded or contracted; a shrink towards the best vertex
    when neither contraction improves."""
    n = sim.shape[1]
    centroid = np.add.reduce(sim[:-1], 0) / n
    worst = sim[-1]
    reflected = 2.0 * centroid - worst
    f_reflected = value(reflected)
    if f_reflected < values[0]:
        expanded = 3.0 * centroid - 2.0 * worst
        f_expanded = value(expanded)
        sim[-1], values[-1] = ((expanded, f_expanded) if f_expanded < f_reflected
                               else (reflected, f_reflected))
        return
    if f_reflected < values[-2]:
        sim[-1], values[-1] = reflected, f_reflected
        return
    if f_reflected < values[-1]:  # outside contraction, towards the reflected point
        outside = 1.5 * centroid - 0.5 * worst
        f_outside = value(outside)
        if f_outside <= f_reflected:
            sim[-1], values[-1] = outside, f_outside
            return
    else:  # inside contraction, towards the worst vertex
        inside = 0.5 * centroid + 0.5 * worst
        f_inside = value(inside)
        if f_inside < values[-1]:
            sim[-1], values[-1] = inside, f_inside
            return
    for j in range(1, n + 1):
        moved = sim[0] + 0.5 * (sim[j] - sim[0])
        values[j] = value(moved)  # a spent budget leaves this vertex and its value as they were
        sim[j] = moved
