"""Communication digraphs and their Laplacians (paper section 2, eqs. 1-3).

Convention (SPEC section 2): ``a[i][j] >= 0`` means agent i receives agent j's position,
``L = D_in - A`` with ``D_in[i][i] = sum_j a[i][j]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.errors import InvalidDesign

MIN_AGENTS = 3
ROW_SUM_TOL = 1e-9
# Input range: every weight (and Laplacian entry) and every agent's total in-weight (the Laplacian
# diagonal) within 1e12, so row sums and everything computed from L stay finite.
MAX_WEIGHT = 1e12
# Memory budget for one dense n x n float64 array (the Laplacian), checked before allocating:
# 512 MiB, i.e. at most 8192 agents.
MAX_DENSE_BYTES = 512 * 2**20
MAX_DENSE_AGENTS = math.isqrt(MAX_DENSE_BYTES // 8)


@dataclass(frozen=True)
class Edge:
    """Agent ``target`` pursues agent ``source`` with weight ``weight``."""

    source: int
    target: int
    weight: float


@dataclass(frozen=True)
class EdgeList:
    """A digraph stored sparsely: edge k is ``source[k] -> target[k]`` with ``weight[k]`` (agent
    ``target[k]`` pursues ``source[k]``); the dense Laplacian is built only on demand."""

    n: int
    source: NDArray[np.int64]
    target: NDArray[np.int64]
    weight: NDArray[np.float64]

    def laplacian(self) -> NDArray[np.float64]:
        """The dense ``L = D_in - A``, within the memory budget :data:`MAX_DENSE_BYTES`."""
        require_dense_budget(self.n, "n")
        a = np.zeros((self.n, self.n))
        np.add.at(a, (self.target, self.source), self.weight)
        return laplacian(a)


def require_dense_budget(n: int, field: str) -> None:
    """InvalidDesign naming ``field`` when an n x n float64 array exceeds MAX_DENSE_BYTES."""
    if n > MAX_DENSE_AGENTS:
        raise InvalidDesign(
            field, f"{n} agents need a {8 * n * n / 2**30:.3g} GiB dense Laplacian, over the "
            f"memory budget of {MAX_DENSE_BYTES // 2**20} MiB (at most {MAX_DENSE_AGENTS} agents)"
        )


def _square_finite(matrix: NDArray[np.float64], field: str) -> NDArray[np.float64]:
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise InvalidDesign(field, f"must be a square matrix, got shape {list(m.shape)}")
    if m.shape[0] < MIN_AGENTS:
        raise InvalidDesign(field, f"needs at least {MIN_AGENTS} agents, got n = {m.shape[0]}")
    bad = np.argwhere(~(np.abs(m) <= MAX_WEIGHT))  # also catches NaN
    if bad.size:
        i, j = bad[0]
        raise InvalidDesign(
            field, f"entry [{i}][{j}] is not a finite number within +-{MAX_WEIGHT:.0e}"
        )
    return m


def _require_in_weights(in_weight: NDArray[np.float64], field: str) -> None:
    """Each agent's total in-weight (a row sum of A, the diagonal of L) within MAX_WEIGHT."""
    bad = np.flatnonzero(in_weight > MAX_WEIGHT)
    if bad.size:
        i = int(bad[0])
        raise InvalidDesign(field, f"the weights agent {i} receives sum to {in_weight[i]:.6g}, "
                                   f"above {MAX_WEIGHT:.0e}")


def laplacian(adjacency: NDArray[np.float64]) -> NDArray[np.float64]:
    """Graph Laplacian ``L = D_in - A`` (paper eq. 1-3) of a weighted adjacency matrix."""
    a = _square_finite(adjacency, "adjacency")
    neg = np.argwhere(a < 0)
    if neg.size:
        i, j = neg[0]
        raise InvalidDesign("adjacency", f"weight [{i}][{j}] = {a[i, j]} is negative")
    lap = -a  # a fresh array: the caller's matrix is left alone
    np.fill_diagonal(lap, 0.0)  # self-loops do not change L = D_in - A
    in_weight = -lap.sum(axis=1)
    _require_in_weights(in_weight, "adjacency")
    lap[np.diag_indices_from(lap)] = in_weight
    return lap


def edge_list(edges: Sequence[Edge], n: int) -> EdgeList:
    """The digraph given as edges ``from -> to`` (agent ``to`` pursues ``from``), validated and
    kept sparse: O(n + edges) memory whatever n is."""
    if n < MIN_AGENTS:
        raise InvalidDesign("n", f"needs at least {MIN_AGENTS} agents, got n = {n}")
    for k, e in enumerate(edges):  # Python ints first: an index like 10**30 must not overflow
        for name, idx in (("from", e.source), ("to", e.target)):
            if not 0 <= idx < n:
                raise InvalidDesign(
                    f"edges[{k}].{name}", f"agent {idx} is out of range 0..{n - 1}"
                )
    src = np.array([e.source for e in edges], dtype=np.int64)
    dst = np.array([e.target for e in edges], dtype=np.int64)
    weight = np.array([e.weight for e in edges], dtype=np.float64)
    bad = np.flatnonzero(~((weight >= 0) & (weight <= MAX_WEIGHT)))
    if bad.size:
        k = int(bad[0])
        raise InvalidDesign(f"edges[{k}].weight",
                            f"must be a finite number in [0, {MAX_WEIGHT:.0e}], got {weight[k]}")
    loops = src == dst  # self-loops do not change L = D_in - A
    in_weight = np.bincount(dst[~loops], weights=weight[~loops], minlength=n)
    _require_in_weights(in_weight.astype(np.float64), "graph")
    return EdgeList(n, src, dst, weight)


def laplacian_from_edges(edges: Sequence[Edge], n: int) -> NDArray[np.float64]:
    """Laplacian of the digraph given as edges ``from -> to`` (agent ``to`` pursues ``from``)."""
    return edge_list(edges, n).laplacian()


def validate_laplacian(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    """Check that ``matrix`` is a digraph Laplacian: off-diagonals <= 0, rows summing to 0."""
    m = _square_finite(matrix, "laplacian")
    pos = np.argwhere(m > 0)
    pos = pos[pos[:, 0] != pos[:, 1]]
    if pos.size:
        i, j = pos[0]
        raise InvalidDesign(
            "laplacian", f"off-diagonal entry [{i}][{j}] = {m[i, j]} is positive"
        )
    sums = m.sum(axis=1)
    scale = max(1.0, float(np.abs(m).max()))
    bad = np.flatnonzero(np.abs(sums) > ROW_SUM_TOL * scale * m.shape[0])
    if bad.size:
        i = int(bad[0])
        raise InvalidDesign("laplacian", f"row {i} sums to {sums[i]:.6g}, not 0")
    return m


Digraph = NDArray[np.float64] | EdgeList  # a dense Laplacian or a sparse edge list


def _edges(graph: Digraph) -> tuple[NDArray[np.int64], NDArray[np.int64], int]:
    """Edges ``from -> to`` as (speakers, listeners, n): agent i listens to j (L_ij < 0) gives
    j -> i; zero weights and self-loops are no edges."""
    if isinstance(graph, EdgeList):
        real = (graph.weight > 0) & (graph.source != graph.target)
        return graph.source[real], graph.target[real], graph.n
    listeners, speakers = np.nonzero(graph < 0)
    return speakers.astype(np.int64), listeners.astype(np.int64), graph.shape[0]


def _component_labels(speakers: NDArray[np.int64], listeners: NDArray[np.int64], n: int
                      ) -> tuple[Any, NDArray[np.int64]]:
    """The digraph ``from -> to`` as a scipy CSR matrix and scipy's strongly connected component
    label per agent. scipy numbers the components sinks of the condensation first (a listener's
    label is below its speaker's across components; tests/analysis/test_graph.py checks it)."""
    from scipy.sparse import csr_matrix  # imported here: ~0.2 s that loading a design skips
    from scipy.sparse.csgraph import connected_components

    g = csr_matrix((np.ones(speakers.size, dtype=np.int8), (speakers, listeners)), shape=(n, n))
    _, label = connected_components(g, directed=True, connection="strong")
    return g, label.astype(np.int64)


def strongly_connected_components(lap: NDArray[np.float64]) -> list[NDArray[np.int64]]:
    """Vertex sets of the strongly connected components of the digraph of ``lap`` (each sorted),
    sinks of the condensation first. Permuting L to follow them makes it block (upper)
    triangular, so its eigenvalues are those of the blocks ``L[C, C]``."""
    speakers, listeners, n = _edges(lap)
    label = (_small_component_labels(speakers, listeners, n) if n <= SMALL_GRAPH
             else _component_labels(speakers, listeners, n)[1])
    order = np.argsort(label, kind="stable")  # stable: each component's agents stay sorted
    bounds = np.flatnonzero(np.diff(label[order])) + 1
    return [np.asarray(c, dtype=np.int64) for c in np.split(order, bounds)]


def unreachable_agents(graph: Digraph) -> tuple[int, list[int]]:
    """Best root candidate and the agents it cannot reach along edges ``from -> to``.

    A directed spanning tree exists exactly when the condensation has one source component;
    otherwise the report comes from the source component that reaches most agents (of the
    source components' smallest agents, the 50 smallest are candidates).
    """
    from scipy.sparse.csgraph import breadth_first_order

    speakers, listeners, n = _edges(graph)
    g, label = _component_labels(speakers, listeners, n)
    fed = np.zeros(label.max() + 1, dtype=bool)
    cross = label[speakers] != label[listeners]
    fed[label[listeners[cross]]] = True
    first = np.full(fed.size, n)
    np.minimum.at(first, label, np.arange(n))
    reach = {int(r): breadth_first_order(g, int(r), directed=True, return_predecessors=False)
             for r in np.sort(first[~fed])[:50]}
    root = max(reach, key=lambda r: (reach[r].size, -r))
    reached = np.zeros(n, dtype=bool)
    reached[reach[root]] = True
    return root, np.flatnonzero(~reached).tolist()


# Up to this many agents a spanning tree is confirmed by boolean path doubling (log2 n products
# of n x n matrices: microseconds at n = 5, where scipy's graph routines cost ~1 ms per request).
SMALL_GRAPH = 64


def _reachability(speakers: NDArray[np.int64], listeners: NDArray[np.int64], n: int
                  ) -> NDArray[np.bool_]:
    """reach[i, j]: agent i reaches j along ``from -> to`` (itself included), by repeated
    squaring of (I + A): paths of length up to 2^k after k squarings."""
    reach = np.eye(n, dtype=np.uint8)
    reach[speakers, listeners] = 1
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2)))))):
        reach = (reach @ reach > 0).astype(np.uint8)
    return reach.astype(bool)


def _some_root_reaches_all(speakers: NDArray[np.int64], listeners: NDArray[np.int64],
                           n: int) -> bool:
    """Whether one agent reaches every other along ``from -> to``."""
    return bool(_reachability(speakers, listeners, n).all(axis=1).any())


def _small_component_labels(speakers: NDArray[np.int64], listeners: NDArray[np.int64],
                            n: int) -> NDArray[np.int64]:
    """:func:`_component_labels`' labels from the reachability matrix (small n): agents that
    reach each other share a component; a component reaches strictly more agents than any it
    feeds, so ranking by that count puts the condensation's sinks first, as scipy does."""
    reach = _reachability(speakers, listeners, n)
    mutual = reach & reach.T
    first = np.argmax(mutual, axis=1)  # each agent's component: its smallest member
    count = reach.sum(axis=1)
    roots = np.unique(first)
    ranked = roots[np.lexsort((roots, count[roots]))]
    label = np.empty(n, dtype=np.int64)
    label_of_root = np.empty(n, dtype=np.int64)
    label_of_root[ranked] = np.arange(ranked.size)
    label[:] = label_of_root[first]
    return label


def require_spanning_tree(graph: Digraph) -> None:
    """Raise :class:`InvalidDesign` unless the digraph (a Laplacian or an edge list) has a
    directed spanning tree."""
    speakers, listeners, n = _edges(graph)
    if n <= SMALL_GRAPH and _some_root_reaches_all(speakers, listeners, n):
        return
    root, missing = unreachable_agents(graph)
    if missing:
        shown = ", ".join(str(i) for i in missing[:20]) + (" ..." if len(missing) > 20 else "")
        raise InvalidDesign(
            "graph",
            "has no directed spanning tree: no agent reaches every other; "
            f"from the best root candidate, agent {root}, agents [{shown}] are unreachable",
        )
