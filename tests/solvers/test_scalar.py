"""gtp.solvers.scalar against scipy (imported here only): Brent's root and Nelder-Mead reach the
same points in as many evaluations, on seeded functions and on the calls the margins make."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import brentq, minimize

from gtp.solvers import margin as margin_module
from gtp.solvers import structured as structured_module
from gtp.solvers.margin import margin
from gtp.solvers.scalar import Minimum, bracketed_root, nelder_mead
from gtp.solvers.structured import ModalSplit, structured_bound
from tests.corpus import hard_corpus, large


class Counted:
    """f with a count of its calls."""

    def __init__(self, f: Callable[..., float]) -> None:
        self.f, self.calls = f, 0

    def __call__(self, x: Any) -> float:
        self.calls += 1
        return self.f(x)


Root = Callable[[float], float]


def _smooth(root: float, a: float, b: float) -> Root:
    return lambda x: a * (x - root) + (x - root) ** 3 + b * (math.exp(x - root) - 1.0)


def _kinked(root: float, slopes: NDArray[np.float64], bends: NDArray[np.float64]) -> Root:
    """A maximum of increasing pieces, as a worst-case rate is."""
    return lambda x: float(np.max(slopes * (x - root) + bends * (x - root) ** 2 * (x > root)))


def _flat(root: float, a: float) -> Root:
    return lambda x: a * (x - root) ** 5 + 1e-3 * (x - root)


def _seeded_roots(count: int) -> list[tuple[Root, float, float]]:
    """Increasing functions with one root in [lo, hi]: smooth (cubic + exp), kinked and flat
    near the root (a high odd power)."""
    rng = np.random.default_rng(7)
    out: list[tuple[Root, float, float]] = []
    for k in range(count):
        root = float(rng.uniform(1e-4, 1.0))
        a, b = (float(v) for v in rng.uniform(0.1, 3.0, 2))
        f = (_smooth(root, a, b), _kinked(root, np.sort(rng.uniform(0.1, 5.0, 4)),
                                          rng.uniform(-0.5, 0.0, 4)), _flat(root, a))[k % 3]
        lo, hi = root * float(rng.uniform(0.1, 0.9)), root * float(rng.uniform(1.1, 3.0))
        out.append((f, lo, hi))
    return out


@pytest.mark.parametrize("rtol", [1e-3, 1e-8, 4 * np.finfo(float).eps])
def test_brent_finds_scipy_s_root_in_as_many_evaluations(rtol: float) -> None:
    for f, lo, hi in _seeded_roots(60):
        ours, theirs = Counted(f), Counted(f)
        xtol = rtol * lo
        root = bracketed_root(ours, lo, hi, xtol=xtol, rtol=rtol)
        expected = brentq(theirs, lo, hi, xtol=xtol, rtol=rtol)
        assert lo <= root <= hi  # it stays in the bracket
        assert root == expected and ours.calls == theirs.calls  # the same steps


def test_brent_meets_its_tolerance_and_takes_either_end_order() -> None:
    for f, lo, hi in _seeded_roots(30):
        root = bracketed_root(f, hi, lo, xtol=1e-12, rtol=1e-10)  # a reversed bracket
        # the exact root is within the tolerance: f changes sign across its interval
        width = 1e-12 + 1e-10 * abs(root)
        assert f(root - width) <= 0.0 <= f(root + width)


def test_brent_returns_an_end_that_is_a_root_and_refuses_bad_input() -> None:
    assert bracketed_root(lambda x: x - 1.0, 1.0, 3.0, xtol=1e-9, rtol=1e-6) == 1.0
    with pytest.raises(ValueError, match="same sign"):
        bracketed_root(lambda x: x * x + 1.0, -1.0, 1.0, xtol=1e-9, rtol=1e-6)
    with pytest.raises(ValueError, match="NaN"):
        bracketed_root(lambda x: math.nan if x > 0.5 else x - 0.7, 0.0, 1.0, xtol=1e-9, rtol=1e-6)
    with pytest.raises(ValueError, match="rtol"):
        bracketed_root(lambda x: x, -1.0, 1.0, xtol=1e-9, rtol=1e-17)
    with pytest.raises(RuntimeError, match="no root"):
        bracketed_root(lambda x: math.exp(x) - 1.5, 0.0, 3.0, xtol=1e-15, rtol=1e-15,
                       iterations=3)


def _scipy_minimum(f: Callable[[NDArray[np.float64]], float], simplex: NDArray[np.float64],
                   evaluations: int, xatol: float, fatol: float) -> tuple[Any, int]:
    counted = Counted(f)
    found = minimize(counted, simplex[0], method="Nelder-Mead",
                     options={"initial_simplex": simplex, "maxfev": evaluations,
                              "xatol": xatol, "fatol": fatol})
    return found, counted.calls


def _same_as_scipy(ours: Minimum, theirs: Any, calls: int,
                   f: Callable[[NDArray[np.float64]], float]) -> None:
    """The same search: the same point, value and evaluations (also where the budget ran out
    inside a shrink, which leaves the best vertex where it was)."""
    assert ours.evaluations == calls
    assert np.array_equal(ours.x, theirs.x) and ours.value == theirs.fun == f(ours.x)


Objective = Callable[[NDArray[np.float64]], float]


def _rosenbrock(centre: NDArray[np.float64]) -> Objective:
    def f(x: NDArray[np.float64]) -> float:
        y = x - centre
        return float(np.sum(100.0 * (y[1:] - y[:-1] ** 2) ** 2 + (1.0 - y[:-1]) ** 2))
    return f


def _bowl(centre: NDArray[np.float64], scale: NDArray[np.float64]) -> Objective:
    """A quadratic with a kink at its minimum (as a maximum over vertices has)."""
    return lambda x: float(np.sum(scale * (x - centre) ** 2) + 0.3 * np.abs(x - centre).max())


@pytest.mark.parametrize("budget", [5, 9, 14, 60, 1000])  # small: cut inside a step
def test_nelder_mead_takes_scipy_s_steps(budget: int) -> None:
    rng = np.random.default_rng(3)
    for k in range(40):
        n = 2 + k % 3
        centre = rng.normal(size=n)
        scale = rng.uniform(0.2, 5.0, n)
        f = _rosenbrock(centre) if k % 2 == 0 else _bowl(centre, scale)
        x0 = rng.normal(size=n)
        simplex = x0 + np.vstack([np.zeros(n), np.diag(rng.uniform(0.01, 0.5, n))])
        ours = nelder_mead(f, simplex, evaluations=budget, xatol=1e-4, fatol=1e-6)
        theirs, calls = _scipy_minimum(f, simplex, budget, 1e-4, 1e-6)
        _same_as_scipy(ours, theirs, calls, f)
        assert ours.value <= min(f(v) for v in simplex)  # never worse than its start


def test_nelder_mead_refuses_a_simplex_of_the_wrong_shape() -> None:
    with pytest.raises(ValueError, match="shape"):
        nelder_mead(lambda x: float(x.sum()), np.zeros((3, 3)), evaluations=10, xatol=1e-4,
                    fatol=1e-4)


def _designs() -> list[Any]:
    """A seeded 10-agent digraph (the margins bench's) and two of issue 18's hard families."""
    hard = [d for d in hard_corpus(12) if d.network.n <= 12][:2]
    return [next(large((10,), seed=1)), *hard]


def test_the_margins_root_finding_matches_brentq(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every root the margin searches take (attained and structured) is scipy's, in at most as
    many evaluations (the searches cache their values, so brentq's calls cost nothing)."""
    calls: list[tuple[float, float]] = []

    def both(f: Root, lo: float, hi: float, *, xtol: float, rtol: float) -> float:
        ours, theirs = Counted(f), Counted(f)
        root = bracketed_root(ours, lo, hi, xtol=xtol, rtol=rtol)
        assert root == brentq(theirs, lo, hi, xtol=xtol, rtol=rtol)
        assert ours.calls <= theirs.calls
        calls.append((lo, hi))
        return root

    monkeypatch.setattr(margin_module, "bracketed_root", both)
    for design in _designs():
        found = margin(design.network, design.pair, 100.0, 0.1)
        assert found.bound > 0
    assert len(calls) >= len(_designs())  # the attained search roots at least once per design


def test_the_critical_transform_s_tuning_matches_scipy(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[Minimum] = []

    def both(f: Callable[[NDArray[np.float64]], float], simplex: NDArray[np.float64],
             **options: Any) -> Minimum:
        ours = nelder_mead(f, simplex, **options)
        theirs, calls = _scipy_minimum(f, simplex, options["evaluations"], options["xatol"],
                                       options["fatol"])
        _same_as_scipy(ours, theirs, calls, f)
        seen.append(ours)
        return ours

    monkeypatch.setattr(structured_module, "nelder_mead", both)
    for design in _designs():
        split = ModalSplit(design.network, design.pair)
        for eps in (1e-3, 1e-2):
            structured_bound(split, np.full(design.network.n, eps))
    assert len(seen) == 2 * len(_designs())
