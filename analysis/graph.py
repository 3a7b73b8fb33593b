"""Communication digraphs and their Laplacians (paper section 2, eqs. 1-3).

Convention (SPEC section 2): ``a[i][j] >= 0`` means agent i receives agent j's position,
``L = D_in - A`` with ``D_in[i][i] = sum_j a[i][j]``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from analysis.errors import InvalidDesign

MIN_AGENTS = 3
ROW_SUM_TOL = 1e-9


@dataclass(frozen=True)
class Edge:
    """Agent ``target`` pursues agent ``source`` with weight ``weight``."""

    source: int
    target: int
    weight: float


def _square_finite(matrix: NDArray[np.float64], field: str) -> NDArray[np.float64]:
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise InvalidDesign(field, f"must be a square matrix, got shape {list(m.shape)}")
    if m.shape[0] < MIN_AGENTS:
        raise InvalidDesign(field, f"needs at least {MIN_AGENTS} agents, got n = {m.shape[0]}")
    bad = np.argwhere(~np.isfinite(m))
    if bad.size:
        i, j = bad[0]
        raise InvalidDesign(field, f"entry [{i}][{j}] is not a finite number")
    return m


def laplacian(adjacency: NDArray[np.float64]) -> NDArray[np.float64]:
    """Graph Laplacian ``L = D_in - A`` (paper eq. 1-3) of a weighted adjacency matrix."""
    a = _square_finite(adjacency, "graph.adjacency")
    neg = np.argwhere(a < 0)
    if neg.size:
        i, j = neg[0]
        raise InvalidDesign("graph.adjacency", f"weight [{i}][{j}] = {a[i, j]} is negative")
    a = a.copy()
    np.fill_diagonal(a, 0.0)  # self-loops do not change L = D_in - A
    return np.diag(a.sum(axis=1)) - a


def laplacian_from_edges(edges: Iterable[Edge], n: int) -> NDArray[np.float64]:
    """Laplacian of the digraph given as edges ``from -> to`` (agent ``to`` pursues ``from``)."""
    if n < MIN_AGENTS:
        raise InvalidDesign("graph.n", f"needs at least {MIN_AGENTS} agents, got n = {n}")
    a = np.zeros((n, n))
    for k, e in enumerate(edges):
        for name, idx in (("from", e.source), ("to", e.target)):
            if not 0 <= idx < n:
                raise InvalidDesign(
                    f"graph.edges[{k}].{name}", f"agent {idx} is out of range 0..{n - 1}"
                )
        if not np.isfinite(e.weight) or e.weight < 0:
            raise InvalidDesign(
                f"graph.edges[{k}].weight", f"must be a finite number >= 0, got {e.weight}"
            )
        a[e.target, e.source] += e.weight
    return laplacian(a)


def validate_laplacian(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    """Check that ``matrix`` is a digraph Laplacian: off-diagonals <= 0, rows summing to 0."""
    m = _square_finite(matrix, "graph.laplacian")
    off = m - np.diag(np.diag(m))
    pos = np.argwhere(off > 0)
    if pos.size:
        i, j = pos[0]
        raise InvalidDesign(
            "graph.laplacian", f"off-diagonal entry [{i}][{j}] = {m[i, j]} is positive"
        )
    sums = m.sum(axis=1)
    scale = max(1.0, float(np.abs(m).max()))
    bad = np.flatnonzero(np.abs(sums) > ROW_SUM_TOL * scale * m.shape[0])
    if bad.size:
        i = int(bad[0])
        raise InvalidDesign("graph.laplacian", f"row {i} sums to {sums[i]:.6g}, not 0")
    return m


def unreachable_agents(lap: NDArray[np.float64]) -> tuple[int, list[int]]:
    """Best root candidate and the agents it cannot reach along edges ``from -> to``.

    A directed spanning tree exists exactly when the returned list is empty.
    """
    n = lap.shape[0]
    # Edge j -> i whenever agent i listens to agent j (L[i, j] < 0).
    rows, cols = np.nonzero(lap < 0)
    forward = csr_matrix((np.ones(rows.size), (cols, rows)), shape=(n, n))
    n_comp, labels = connected_components(forward, directed=True, connection="strong")
    has_incoming = np.zeros(n_comp, dtype=bool)
    cross = labels[cols] != labels[rows]
    has_incoming[labels[rows[cross]]] = True
    best_root, best_reach = 0, np.zeros(0, dtype=np.int64)
    for comp in np.flatnonzero(~has_incoming):
        root = int(np.flatnonzero(labels == comp)[0])
        reach = breadth_first_order(forward, root, directed=True, return_predecessors=False)
        if reach.size > best_reach.size:
            best_root, best_reach = root, reach
    missing = np.setdiff1d(np.arange(n), best_reach)
    return best_root, [int(i) for i in missing]


def require_spanning_tree(lap: NDArray[np.float64]) -> NDArray[np.float64]:
    """Raise :class:`InvalidDesign` unless the digraph of ``lap`` has a directed spanning tree."""
    root, missing = unreachable_agents(lap)
    if missing:
        shown = ", ".join(str(i) for i in missing[:20]) + (" ..." if len(missing) > 20 else "")
        raise InvalidDesign(
            "graph",
            "has no directed spanning tree: no agent reaches every other; "
            f"from the best root candidate, agent {root}, agents [{shown}] are unreachable",
        )
    return lap
