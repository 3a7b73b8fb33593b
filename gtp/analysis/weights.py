"""Edge weights of a fixed communication topology (paper eqs. 1-3): which agent may listen to
which, and the Laplacian those edges give for a weight vector.

``L(w) = sum_e w_e (e_t e_t^T - e_t e_s^T)`` for edges ``e = s -> t`` (agent t pursues s), so L is
linear in the weights: multiplying every weight by c multiplies every eigenvalue of -L by c.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.errors import InvalidDesign


@dataclass(frozen=True)
class EdgeSet:
    """Allowed edges ``source[e] -> target[e]`` (distinct, no self-loops) among ``n`` agents."""

    n: int
    source: NDArray[np.int64]
    target: NDArray[np.int64]

    @property
    def m(self) -> int:
        return int(self.source.size)

    def pairs(self) -> list[tuple[int, int]]:
        """The edges as ``(from, to)`` tuples, in order."""
        return [(int(s), int(t)) for s, t in zip(self.source, self.target, strict=True)]

    def laplacian(self, weights: NDArray[np.float64]) -> NDArray[np.float64]:
        """``L(w) = D_in - A(w)`` with ``a[t][s] = w_e`` (SPEC section 2)."""
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (self.m,):
            raise InvalidDesign("weights", f"needs one value per edge ({self.m}), got {w.size}")
        lap = np.zeros((self.n, self.n))
        np.add.at(lap, (self.target, self.source), -w)
        np.add.at(lap, (self.target, self.target), w)
        return lap

    def index(self, source: int, target: int) -> int | None:
        """Position of the edge ``source -> target``, or None when it is not allowed."""
        hits = np.flatnonzero((self.source == source) & (self.target == target))
        return int(hits[0]) if hits.size else None


def edges_of_laplacian(lap: NDArray[np.float64]) -> tuple[EdgeSet, NDArray[np.float64]]:
    """The edges with nonzero weight of a Laplacian (row-major order) and their weights
    ``w_e = -L[t][s]``."""
    off = np.asarray(lap, dtype=np.float64).copy()
    np.fill_diagonal(off, 0.0)
    target, source = np.nonzero(off < 0)
    edges = EdgeSet(int(off.shape[0]), source.astype(np.int64), target.astype(np.int64))
    return edges, -off[target, source]


def edge_set(n: int, pairs: list[tuple[int, int]]) -> EdgeSet:
    """An :class:`EdgeSet` from ``(from, to)`` pairs, refusing self-loops and repeats."""
    seen: set[tuple[int, int]] = set()
    for k, (s, t) in enumerate(pairs):
        if not (0 <= s < n and 0 <= t < n):
            raise InvalidDesign(f"edges[{k}]", f"agent out of range 0..{n - 1}")
        if s == t:
            raise InvalidDesign(f"edges[{k}]", f"is a self-loop on agent {s}")
        if (s, t) in seen:
            raise InvalidDesign(f"edges[{k}]", f"repeats the edge {s} -> {t}")
        seen.add((s, t))
    src = np.array([s for s, _ in pairs], dtype=np.int64)
    dst = np.array([t for _, t in pairs], dtype=np.int64)
    return EdgeSet(n, src, dst)
