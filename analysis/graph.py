"""Communication digraphs and their Laplacians (paper section 2, eqs. 1-3).

Convention (SPEC section 2): ``a[i][j] >= 0`` means agent i receives agent j's position,
``L = D_in - A`` with ``D_in[i][i] = sum_j a[i][j]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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
    lap = -a  # a fresh array: the caller's matrix is left alone
    np.fill_diagonal(lap, 0.0)  # self-loops do not change L = D_in - A
    lap[np.diag_indices_from(lap)] = -lap.sum(axis=1)
    return lap


def laplacian_from_edges(edges: Sequence[Edge], n: int) -> NDArray[np.float64]:
    """Laplacian of the digraph given as edges ``from -> to`` (agent ``to`` pursues ``from``)."""
    if n < MIN_AGENTS:
        raise InvalidDesign("graph.n", f"needs at least {MIN_AGENTS} agents, got n = {n}")
    src = np.array([e.source for e in edges], dtype=np.int64)
    dst = np.array([e.target for e in edges], dtype=np.int64)
    weight = np.array([e.weight for e in edges], dtype=np.float64)
    for name, idx in (("from", src), ("to", dst)):
        bad = np.flatnonzero((idx < 0) | (idx >= n))
        if bad.size:
            k = int(bad[0])
            raise InvalidDesign(
                f"graph.edges[{k}].{name}", f"agent {idx[k]} is out of range 0..{n - 1}"
            )
    bad = np.flatnonzero(~np.isfinite(weight) | (weight < 0))
    if bad.size:
        k = int(bad[0])
        raise InvalidDesign(
            f"graph.edges[{k}].weight", f"must be a finite number >= 0, got {weight[k]}"
        )
    a = np.zeros((n, n))
    np.add.at(a, (dst, src), weight)
    return laplacian(a)


def validate_laplacian(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    """Check that ``matrix`` is a digraph Laplacian: off-diagonals <= 0, rows summing to 0."""
    m = _square_finite(matrix, "graph.laplacian")
    pos = np.argwhere(m > 0)
    pos = pos[pos[:, 0] != pos[:, 1]]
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


def _reach(succ: list[list[int]], root: int) -> list[bool]:
    seen = [False] * len(succ)
    seen[root] = True
    stack = [root]
    while stack:
        for j in succ[stack.pop()]:
            if not seen[j]:
                seen[j] = True
                stack.append(j)
    return seen


def _last_finished(succ: list[list[int]]) -> int:
    """The vertex finishing last in a depth-first search: it lies in a source strongly connected
    component, so if any vertex reaches all others, this one does (Kosaraju's first pass)."""
    n = len(succ)
    seen = [False] * n
    last = 0
    for start in range(n):
        if seen[start]:
            continue
        seen[start] = True
        stack = [(start, iter(succ[start]))]
        while stack:
            node, it = stack[-1]
            child = next((j for j in it if not seen[j]), None)
            if child is None:
                stack.pop()
                last = node
            else:
                seen[child] = True
                stack.append((child, iter(succ[child])))
    return last


def unreachable_agents(lap: NDArray[np.float64]) -> tuple[int, list[int]]:
    """Best root candidate and the agents it cannot reach along edges ``from -> to``.

    A directed spanning tree exists exactly when the returned list is empty.
    """
    n = lap.shape[0]
    succ: list[list[int]] = [[] for _ in range(n)]
    for i, j in zip(*np.nonzero(lap < 0), strict=True):  # agent i listens to j: edge j -> i
        succ[int(j)].append(int(i))
    # Report from the candidate root that reaches most: the last-finished vertex, or an agent
    # that listens to nobody (each such agent roots its own tree).
    deaf = [i for i in range(n) if not np.any(lap[i] < 0)]
    candidates = dict.fromkeys([_last_finished(succ), *deaf[:50]])
    reach = {root: _reach(succ, root) for root in candidates}
    root = max(candidates, key=lambda r: (sum(reach[r]), -r))
    return root, [i for i in range(n) if not reach[root][i]]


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
