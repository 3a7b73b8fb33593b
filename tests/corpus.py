"""Seeded corpus of designs for the margins tests and benchmark: a generator, not a data dump.

Every design is a weighted digraph with a directed spanning tree (so the formation is connected)
and at least one feasible pair; ``corpus(count)`` cycles through the families below with sizes
log-uniform in [3, 60], 2-D and 3-D (random axes), ``large()`` gives a few of 200-1000 agents and
``issue_designs()`` the family issue 9 was reported on; ``hard_corpus(count)`` gives issue 18's six
families (a third slow mode, clusters near a critical eigenvalue, badly conditioned modal bases).
Design k of a call depends only on (seed, k), so a test can take a sparse sample and the benchmark
the whole corpus.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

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

    def document(self, bound: float, horizon: float, tolerance: float) -> dict[str, Any]:
        """The design as a `gtp` design document (an edge list) with a uniform bound."""
        lap = self.network.laplacian
        rows, cols = np.nonzero(lap)
        edges = [{"from": int(j), "to": int(i), "weight": float(-lap[i, j])}
                 for i, j in zip(rows, cols, strict=True) if i != j]
        return {"graph": {"edges": edges, "n": self.network.n},
                "axis": self.network.axis.tolist(), "dimension": self.network.dimension,
                "pair": self.pair.index,
                "uncertainty": {"bound": bound, "horizon": horizon, "tolerance": tolerance}}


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
            axis: NDArray[np.float64] | None = None,
            families: dict[str, Family] = FAMILIES) -> CorpusDesign | None:
    rng = np.random.default_rng(seed)
    axis = axis if axis is not None else unit_axis(rng.normal(size=3).tolist())
    for _ in range(TRIES):
        lap = laplacian(families[family](rng, n))
        pairs = feasible_pairs(spectrum(lap)).pairs
        if pairs:
            pair = pairs[int(rng.integers(0, len(pairs)))]
            return CorpusDesign(f"{family}-n{n}-d{dimension}-s{seed}", family,
                                Network(lap, axis, dimension), pair)
    return None


def _families_in_turn(count: int, seed: int, low: int, high: int, names: list[str],
                      make: Callable[[str, int, int, int], CorpusDesign | None], smallest: int
                      ) -> Iterator[CorpusDesign]:
    """``count`` designs of ``names`` in turn, n log-uniform in [low, high] (at least
    ``smallest``), one in three 2-D; design k depends only on (seed, k)."""
    made, k = 0, 0
    while made < count:
        rng = np.random.default_rng([seed, k])
        family = names[k % len(names)]
        n = round(math.exp(rng.uniform(math.log(low), math.log(high + 0.5))))
        dimension = 2 if rng.random() < 1 / 3 else 3
        found = make(family, max(n, smallest), dimension, seed * 100003 + k)
        k += 1
        if found is not None:
            made += 1
            yield found


def corpus(count: int, seed: int = 0, low: int = 3, high: int = 60) -> Iterator[CorpusDesign]:
    """``count`` designs (families in turn, n log-uniform in [low, high], one in three 2-D)."""
    return _families_in_turn(count, seed, low, high, list(FAMILIES), _design, 3)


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


# --- issue 18's hard families ---------------------------------------------------------------
# Designs the margins issue measured eps* being overstated on: a third slow mode, clusters near
# a critical eigenvalue, badly conditioned modal bases. Families 1-4 are graphs; 5-6 add
# followers whose eigenvalues sit a relative ``delta`` in [1e-4, 1e-2] inside the critical hull
# edge of a base design's feasible pair (a pure follower adds its own row's eigenvalue to the
# spectrum of -L: nobody pursues it).


def _small_world(rng: np.random.Generator, n: int) -> Adjacency:
    """Directed ring (i listens to i + 1) with random chords (about n / 5 of them)."""
    adj = np.zeros((n, n))
    adj[np.arange(n), (np.arange(n) + 1) % n] = rng.uniform(0.5, 1.5, n)
    for _ in range(max(1, n // 5)):
        i, j = rng.integers(0, n, 2)
        if i != j:
            adj[i, j] = rng.uniform(0.2, 1.5)
    return adj


def _lattice(rng: np.random.Generator, n: int) -> Adjacency:
    """2-D lattice (rows x cols ~ n, periodic along the rows) with a directed bias: listening
    forward weighs 1 + b, backward 1 - b (b in [0.3, 0.8]), weights perturbed by 10 %."""
    cols = max(round(math.sqrt(n)), 2)
    rows = max(n // cols, 1)
    size = rows * cols
    bias = rng.uniform(0.3, 0.8)
    adj = np.zeros((n, n))

    def add(i: int, j: int, w: float) -> None:
        adj[i, j] = w * (1.0 + rng.uniform(-0.1, 0.1))

    for r in range(rows):
        for c in range(cols):
            i = r * cols + c
            add(i, r * cols + (c + 1) % cols, 1.0 + bias)
            add(i, r * cols + (c - 1) % cols, 1.0 - bias)
            if r + 1 < rows:
                add(i, i + cols, 1.0 - bias / 2)
                add(i + cols, i, 1.0 + bias / 2)
    for extra in range(size, n):  # the remainder listens to the lattice
        add(extra, int(rng.integers(0, size)), 1.0)
    np.fill_diagonal(adj, 0.0)
    return adj


def _lognormal(rng: np.random.Generator, n: int) -> Adjacency:
    """Tree plus random edges (density 0.3) with heavy-tailed weights: lognormal, sigma 1.5."""
    adj = _tree(rng, n)
    extra = (rng.random((n, n)) < 0.3) & (adj == 0)
    adj[extra] = 1.0
    np.fill_diagonal(adj, 0.0)
    mask = adj > 0
    adj[mask] = rng.lognormal(0.0, 1.5, int(mask.sum()))
    return adj


def _leader_cycles(rng: np.random.Generator, n: int) -> Adjacency:
    """A leader and k >= 2 near-identical directed follower cycles (weights equal to 1e-3), one
    agent of each listening to the leader, the leader weakly listening to one follower."""
    k = int(rng.integers(2, 5)) if n >= 7 else 2
    length = max((n - 1) // k, 2)
    adj = np.zeros((n, n))
    base = rng.uniform(0.5, 1.5, length)
    agent = 1
    for _ in range(k):
        members = list(range(agent, min(agent + length, n)))
        if len(members) < 2:
            break
        for pos, i in enumerate(members):
            adj[i, members[(pos + 1) % len(members)]] = base[pos % length] * (
                1.0 + 1e-3 * rng.uniform(-1, 1))
        adj[members[0], 0] = 0.5
        agent += len(members)
    for extra in range(agent, n):
        adj[extra, 0] = 1.0
    adj[0, 1] = rng.uniform(0.05, 0.2)
    return adj


HARD_FAMILIES: dict[str, Family] = {
    "small_world": _small_world, "lattice": _lattice, "lognormal": _lognormal,
    "leader_cycles": _leader_cycles,
}
FOLLOWER_FAMILIES = ("follower_edge", "follower_cycle")


def _edge_point(pair: Pair, delta: float) -> float | None:
    """The real point a relative ``delta`` inside the pair's hull edge line, moving from where
    the line meets the real axis toward 0 (which is inside the hull); None for a horizontal
    edge or a point that is not left of 0."""
    step = pair.mu_b - pair.mu_a
    if abs(step.imag) < 1e-9:
        return None
    x0 = (pair.mu_a + (-pair.mu_a.imag / step.imag) * step).real
    if not x0 < 0:
        return None
    return x0 * (1.0 - delta)


def _inside_edge(rng: np.random.Generator, pair: Pair, delta: float) -> complex:
    """A point of the pair's hull edge (a random fraction along it) moved a relative ``delta``
    inward (toward 0, which is inside the hull)."""
    step = pair.mu_b - pair.mu_a
    q = pair.mu_a + rng.uniform(0.2, 0.8) * step
    normal = 1j * step / abs(step)
    if (normal.conjugate() * q).real < 0:  # outward: away from 0
        normal = -normal
    return complex(q - delta * abs(q) * normal)


def _with_followers(rng: np.random.Generator, base: NDArray[np.float64], pair: Pair,
                    family: str) -> NDArray[np.float64] | None:
    """``base`` plus a follower whose real eigenvalue of -L sits ``delta`` (log-uniform in
    [1e-4, 1e-2]) inside the pair's hull edge line (where it meets the real axis), or a follower
    3-cycle whose complex eigenvalue sits ``delta`` inside the edge itself."""
    delta = math.exp(rng.uniform(math.log(1e-4), math.log(1e-2)))
    m = base.shape[0]
    anchor = int(rng.integers(0, m))
    if family == "follower_edge":
        point = _edge_point(pair, delta)
        if point is None:
            return None
        lap = np.zeros((m + 1, m + 1))
        lap[:m, :m] = base
        lap[m, m], lap[m, anchor] = -point, point  # its eigenvalue of -L: -(its row sum)
        return lap
    # 3-cycle, each listening to the next (c) and to the anchor (w): eigenvalues of -L are
    # -w and -(w + c) + c e^{+-2 pi i / 3}; the complex pair is put at the inner point
    target = _inside_edge(rng, pair, delta)
    c = abs(target.imag) / (math.sqrt(3.0) / 2.0)
    w = -target.real - 1.5 * c
    if not w > 0:
        return None
    lap = np.zeros((m + 3, m + 3))
    lap[:m, :m] = base
    for k in range(3):
        i = m + k
        lap[i, m + (k + 1) % 3] = -c
        lap[i, anchor] = -w
        lap[i, i] = w + c
    return lap


def _hard_design(family: str, n: int, dimension: int, seed: int) -> CorpusDesign | None:
    if family in HARD_FAMILIES:
        return _design(family, n, dimension, seed, families=HARD_FAMILIES)
    rng = np.random.default_rng(seed)
    axis = unit_axis(rng.normal(size=3).tolist())
    for _ in range(TRIES):
        extra = 1 if family == "follower_edge" else 3
        base = laplacian(_digraph(0.3)(rng, max(n - extra, 3)))
        base_pairs = feasible_pairs(spectrum(base)).pairs
        if not base_pairs:
            continue
        chosen = base_pairs[int(rng.integers(0, len(base_pairs)))]
        lap_f = _with_followers(rng, base, chosen, family)
        if lap_f is None:
            continue
        for pair in feasible_pairs(spectrum(lap_f)).pairs:  # the same edge, still feasible
            if abs(pair.mu_a - chosen.mu_a) + abs(pair.mu_b - chosen.mu_b) < 1e-8:
                return CorpusDesign(f"{family}-n{lap_f.shape[0]}-d{dimension}-s{seed}", family,
                                    Network(lap_f, axis, dimension), pair)
    return None


HARD_NAMES = (*HARD_FAMILIES, *FOLLOWER_FAMILIES)


def hard_corpus(count: int, seed: int = 18, low: int = 5, high: int = 60
                ) -> Iterator[CorpusDesign]:
    """``count`` designs of issue 18's six families in turn (n log-uniform in [low, high], one
    in three 2-D); design k depends only on (seed, k)."""
    return _families_in_turn(count, seed, low, high, list(HARD_NAMES), _hard_design, 5)
