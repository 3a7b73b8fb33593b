"""Seeded corpus of designs for the margins tests and benchmark: a generator, not a data dump.

Every design is a weighted digraph with a directed spanning tree (so the formation is connected)
and at least one feasible pair; ``corpus(count)`` cycles through the families below with sizes
log-uniform in [3, 60], 2-D and 3-D (random axes), ``large()`` gives a few of 200-1000 agents and
``issue_designs()`` the family issue 9 was reported on. Design k of a call depends only on
(seed, k), so a test can take a sparse sample and the benchmark the whole corpus.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair, feasible_pairs
from gtp.analysis.rotation import unit_axis
from gtp.analysis.spectrum import spectrum

ISSUE_AXIS = (0.3, -1.0, 2.0)
TRIES = 60  # graphs drawn per design until one has a feasible pair


@dataclass(frozen=True)
class CorpusDesign:
    name: str  # "<family>-n<agents>-d<dimension>-s<seed>"
    family: str
    network: Network
    pair: Pair


Adjacency = NDArray[np.float64]
Family = Callable[[np.random.Generator, int], Adjacency]


def laplacian(adj: Adjacency) -> NDArray[np.float64]:
    """``L = diag(A 1) - A`` (row i: whom agent i listens to)."""
    out = -adj.copy()
    np.fill_diagonal(out, 0.0)
    out[np.diag_indices_from(out)] = -out.sum(axis=1)
    return out


def _tree(rng: np.random.Generator, n: int, low: float = 0.2, high: float = 2.0) -> Adjacency:
    """A random directed spanning tree: every agent but the root listens to an earlier one."""
    order = rng.permutation(n)
    adj = np.zeros((n, n))
    for k in range(1, n):
        adj[order[k], order[rng.integers(0, k)]] = rng.uniform(low, high)
    return adj


def _digraph(density: float) -> Family:
    def make(rng: np.random.Generator, n: int) -> Adjacency:
        adj = _tree(rng, n)
        extra = (rng.random((n, n)) < density) & (adj == 0)
        adj[extra] = rng.uniform(0.2, 2.0, int(extra.sum()))
        np.fill_diagonal(adj, 0.0)
        return adj
    return make


def _ring(rng: np.random.Generator, n: int) -> Adjacency:
    """Directed ring, weights 1 perturbed by up to 10 %."""
    adj = np.zeros((n, n))
    adj[np.arange(n), (np.arange(n) + 1) % n] = 1.0 + rng.uniform(-0.1, 0.1, n)
    return adj


def _circulant(rng: np.random.Generator, n: int) -> Adjacency:
    """Ring plus a second offset, perturbed weights (nearly circulant: nearly normal)."""
    adj = _ring(rng, n)
    if n > 3:
        shift = int(rng.integers(2, n - 1))
        adj[np.arange(n), (np.arange(n) + shift) % n] += rng.uniform(0.3, 1.0) * (
            1.0 + rng.uniform(-0.1, 0.1, n))
    return adj


def _leader(rng: np.random.Generator, n: int) -> Adjacency:
    """Leader-follower: a tree from the leader plus a follower cycle (the leader listens to one
    follower, weakly, so the pattern is not a pure consensus on the leader)."""
    adj = _tree(rng, n, 0.5, 2.0)
    root = int(np.flatnonzero(adj.sum(axis=1) == 0)[0])
    followers = [i for i in range(n) if i != root]
    cycle = rng.permutation(followers)
    for a, b in zip(cycle, np.roll(cycle, 1), strict=True):
        if a != b:
            adj[a, b] = max(adj[a, b], rng.uniform(0.2, 1.0))
    adj[root, followers[int(rng.integers(0, len(followers)))]] = rng.uniform(0.05, 0.2)
    return adj


def _near_degenerate(rng: np.random.Generator, n: int) -> Adjacency:
    """Two nearly equal copies of a ring-based digraph, weakly coupled: eigenvalues in close
    pairs (ill-conditioned eigenvectors)."""
    half = max(n // 2, 2)
    base = _circulant(rng, half)
    adj = np.zeros((n, n))
    adj[:half, :half] = base
    other = base * (1.0 + 1e-3 * rng.uniform(-1, 1, base.shape))
    size = min(half, n - half)
    adj[half:half + size, half:half + size] = other[:size, :size]
    for extra in range(half + size, n):  # odd n: the last agent follows the second copy
        adj[extra, half] = 1.0
    if size < half:  # a truncated copy needs its own cycle back
        adj[n - 1, half] = 1.0
    adj[0, half] = adj[half, 0] = 1e-2  # weak coupling both ways
    np.fill_diagonal(adj, 0.0)
    return adj


FAMILIES: dict[str, Family] = {
    "sparse": _digraph(0.1), "medium": _digraph(0.3), "dense": _digraph(0.6),
    "ring": _ring, "circulant": _circulant, "leader": _leader,
    "near_degenerate": _near_degenerate,
}


def _design(family: str, n: int, dimension: int, seed: int,
            axis: NDArray[np.float64] | None = None) -> CorpusDesign | None:
    rng = np.random.default_rng(seed)
    axis = axis if axis is not None else unit_axis(rng.normal(size=3).tolist())
    for _ in range(TRIES):
        lap = laplacian(FAMILIES[family](rng, n))
        pairs = feasible_pairs(spectrum(lap)).pairs
        if pairs:
            pair = pairs[int(rng.integers(0, len(pairs)))]
            return CorpusDesign(f"{family}-n{n}-d{dimension}-s{seed}", family,
                                Network(lap, axis, dimension), pair)
    return None


def corpus(count: int, seed: int = 0, low: int = 3, high: int = 60) -> Iterator[CorpusDesign]:
    """``count`` designs (families in turn, n log-uniform in [low, high], one in three 2-D)."""
    names = list(FAMILIES)
    made, k = 0, 0
    while made < count:
        rng = np.random.default_rng([seed, k])
        family = names[k % len(names)]
        n = round(math.exp(rng.uniform(math.log(low), math.log(high + 0.5))))
        dimension = 2 if rng.random() < 1 / 3 else 3
        found = _design(family, max(n, 3), dimension, seed * 100003 + k)
        k += 1
        if found is not None:
            made += 1
            yield found


def large(sizes: tuple[int, ...] = (200, 500, 1000), seed: int = 0) -> Iterator[CorpusDesign]:
    """A medium-density digraph per size (3-D)."""
    for n in sizes:
        found = _design("sparse", n, 3, seed * 7919 + n)
        if found is not None:
            yield found


def issue_designs(count: int, low: int = 4, high: int = 12) -> Iterator[CorpusDesign]:
    """Issue 9's family: directed spanning tree plus random edges, weights 0.2-2, n in
    [low, high], 3-D, axis [0.3, -1, 2]."""
    axis = unit_axis(list(ISSUE_AXIS))
    made, k = 0, 0
    while made < count:
        n = low + k % (high - low + 1)
        found = _design("medium", n, 3, 900 + k, axis)
        k += 1
        if found is not None:
            made += 1
            yield found
