from __future__ import annotations

import numpy as np
import pytest

from gtp.analysis.graph import (
    MAX_DENSE_AGENTS,
    Digraph,
    Edge,
    EdgeList,
    edge_list,
    laplacian,
    laplacian_from_edges,
    require_spanning_tree,
    strongly_connected_components,
    unreachable_agents,
    validate_laplacian,
)
from gtp.errors import InvalidDesign


def test_laplacian_is_in_degree_minus_adjacency() -> None:
    a = np.array([[0, 1, 0.5], [0, 0, 2], [3, 0, 0]], dtype=float)
    lap = laplacian(a)
    np.testing.assert_allclose(lap, [[1.5, -1.0, -0.5], [0.0, 2.0, -2.0], [-3.0, 0.0, 3.0]])
    np.testing.assert_allclose(lap.sum(axis=1), 0)


def test_edges_mean_to_pursues_from() -> None:
    lap = laplacian_from_edges([Edge(1, 0, 2.0), Edge(2, 1, 1.0), Edge(0, 2, 1.0)], 3)
    assert lap[0, 1] == -2.0 and lap[1, 2] == -1.0 and lap[2, 0] == -1.0


def test_paper_laplacian_from_adjacency(paper_laplacian: np.ndarray) -> None:
    adjacency = -paper_laplacian + np.diag(np.diag(paper_laplacian))
    np.testing.assert_allclose(laplacian(adjacency), paper_laplacian)


@pytest.mark.parametrize(
    ("matrix", "needle"),
    [
        (np.ones((3, 4)), "square"),
        (np.zeros((2, 2)), "at least 3"),
        (np.array([[0, -1, 0], [0, 0, 1], [1, 0, 0.0]]), "negative"),
        (np.array([[0, np.nan, 0], [0, 0, 1], [1, 0, 0.0]]), "finite"),
    ],
)
def test_bad_adjacency(matrix: np.ndarray, needle: str) -> None:
    with pytest.raises(InvalidDesign, match=needle) as err:
        laplacian(matrix)
    assert err.value.field == "adjacency"  # the parameter (the schema maps it to graph.adjacency)


def test_bad_laplacian_rows_and_signs() -> None:
    with pytest.raises(InvalidDesign, match=r"row 1 sums to 0\.5"):
        validate_laplacian(np.array([[1, -1, 0], [0, 0.5, 0], [-1, 0, 1.0]]))
    with pytest.raises(InvalidDesign, match=r"off-diagonal entry \[0\]\[1\]"):
        validate_laplacian(np.array([[-1, 1, 0], [0, 0, 0], [0, 0, 0.0]]))


def test_edge_out_of_range_names_the_edge() -> None:
    with pytest.raises(InvalidDesign) as err:
        laplacian_from_edges([Edge(0, 1, 1.0), Edge(0, 7, 1.0)], 3)
    assert err.value.field == "edges[1].to"


def test_negative_edge_weight() -> None:
    with pytest.raises(InvalidDesign) as err:
        laplacian_from_edges([Edge(0, 1, -1.0)], 3)
    assert err.value.field == "edges[0].weight"


def test_spanning_tree_detection_names_unreachable_agents() -> None:
    # 0 -> 1 -> 2 and 3 -> 4: two separate trees, no root reaches everyone.
    lap = laplacian_from_edges([Edge(0, 1, 1), Edge(1, 2, 1), Edge(3, 4, 1)], 5)
    root, missing = unreachable_agents(lap)
    assert (root, missing) == (0, [3, 4])
    with pytest.raises(InvalidDesign, match=r"agents \[3, 4\] are unreachable"):
        require_spanning_tree(lap)


def test_paper_graph_has_spanning_tree(paper_laplacian: np.ndarray) -> None:
    assert unreachable_agents(paper_laplacian)[1] == []


def test_strongly_connected_components() -> None:
    # 0 <-> 1 cycle, 2 listens to 1, 3 <-> 4 cycle listening to 2.
    edges = [Edge(0, 1, 1), Edge(1, 0, 1), Edge(1, 2, 1), Edge(2, 3, 1), Edge(3, 4, 1),
             Edge(4, 3, 1)]
    comps = strongly_connected_components(laplacian_from_edges(edges, 5))
    assert sorted(c.tolist() for c in comps) == [[0, 1], [2], [3, 4]]


def _reach_matrix(a: np.ndarray) -> np.ndarray:
    """reach[u, v]: agent v is reachable from u along edges u -> v (v listens to u), by
    repeated boolean squaring of (I + A^T) (brute force, independent of scipy)."""
    step = np.eye(a.shape[0], dtype=bool) | (a.T > 0)
    reach = step
    for _ in range(int(np.ceil(np.log2(max(a.shape[0], 2)))) + 1):
        reach = reach | ((reach.astype(np.int64) @ reach.astype(np.int64)) > 0)
    return reach


def _brute_force_root(a: np.ndarray) -> tuple[int, list[int]]:
    """The rule of unreachable_agents by brute force: a source component's agents reach every
    agent that reaches them; of those components' smallest agents the 50 smallest compete on
    (agents reached, -index)."""
    reach = _reach_matrix(a)
    n = a.shape[0]
    mutual = reach & reach.T
    source = [v for v in range(n) if np.all(reach[v, reach[:, v]])]
    roots = sorted(v for v in source if not mutual[:v, v].any())[:50]
    root = max(roots, key=lambda r: (int(reach[r].sum()), -r))
    return root, [int(i) for i in np.flatnonzero(~reach[root])]


def _random_adjacency(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 60))
    density = float(rng.choice([0.02, 0.05, 0.2, 0.6]))
    return (rng.random((n, n)) < density) * rng.uniform(0.1, 2.0, (n, n))


@pytest.mark.parametrize("seed", range(12))
def test_spanning_tree_search_agrees_with_brute_force(seed: int) -> None:
    """scipy's components and breadth-first search give the root and unreachable agents of a
    brute-force reachability matrix, on seeded random digraphs with and without a spanning
    tree, as a Laplacian and as an edge list."""
    a = _random_adjacency(seed)
    np.fill_diagonal(a, 0.0)
    n = a.shape[0]
    graphs: list[Digraph] = [laplacian(a), edge_list([Edge(int(j), int(i), float(a[i, j]))
                                       for i, j in zip(*np.nonzero(a), strict=True)], n)]
    expected = _brute_force_root(a)
    for graph in graphs:
        assert unreachable_agents(graph) == expected


@pytest.mark.parametrize("seed", range(12))
def test_components_order_makes_the_laplacian_block_triangular(seed: int) -> None:
    """The components are the brute-force mutual-reachability classes, and L permuted to their
    order (sinks first) has nothing below its diagonal blocks."""
    a = _random_adjacency(seed + 100)
    np.fill_diagonal(a, 0.0)
    lap = laplacian(a)
    comps = strongly_connected_components(lap)
    mutual = _reach_matrix(a) & _reach_matrix(a).T
    classes = {tuple(int(v) for v in np.flatnonzero(row)) for row in mutual}
    assert sorted(tuple(c.tolist()) for c in comps) == sorted(classes)
    block = np.concatenate([np.full(c.size, k) for k, c in enumerate(comps)])
    order = np.concatenate(comps)
    permuted = lap[np.ix_(order, order)]
    rows, cols = np.nonzero(permuted)
    assert np.all(block[rows] <= block[cols])


def test_dense_budget_is_checked_before_allocating() -> None:
    with pytest.raises(InvalidDesign, match=r"^n: 8193 agents need a 0\.5 GiB dense"):
        EdgeList(MAX_DENSE_AGENTS + 1, *(np.zeros(0, dtype=np.int64),) * 2,
                 np.zeros(0)).laplacian()
    assert MAX_DENSE_AGENTS == 8192


def test_the_small_graph_path_agrees_with_the_component_search() -> None:
    """require_spanning_tree's path doubling (n <= SMALL_GRAPH) against scipy's components and
    BFS (unreachable_agents) on seeded random digraphs, sparse to dense, with and without a
    spanning tree."""
    from gtp.analysis.graph import SMALL_GRAPH, _edges, _some_root_reaches_all, unreachable_agents

    rng = np.random.default_rng(22)
    seen = set()
    for _ in range(400):
        n = int(rng.integers(1, 12)) if rng.random() < 0.9 else SMALL_GRAPH
        adjacency = (rng.random((n, n)) < rng.uniform(0.02, 0.5)).astype(float)
        np.fill_diagonal(adjacency, 0.0)
        lap = np.diag(adjacency.sum(axis=1)) - adjacency
        expected = unreachable_agents(lap)[1] == []
        seen.add(expected)
        assert _some_root_reaches_all(*_edges(lap)) == expected
    assert seen == {True, False}


def test_small_components_are_scipys() -> None:
    """The small-n component labels give scipy's partition, sinks of the condensation first (a
    listener's label never above its speaker's)."""
    from gtp.analysis.graph import _component_labels, _edges, _small_component_labels

    rng = np.random.default_rng(7)
    for _ in range(300):
        n = int(rng.integers(1, 14))
        adjacency = (rng.random((n, n)) < rng.uniform(0.05, 0.4)).astype(float)
        np.fill_diagonal(adjacency, 0.0)
        lap = np.diag(adjacency.sum(axis=1)) - adjacency
        speakers, listeners, _ = _edges(lap)
        ours = _small_component_labels(speakers, listeners, n)
        theirs = _component_labels(speakers, listeners, n)[1]
        same = ours[:, None] == ours[None, :]
        assert np.array_equal(same, theirs[:, None] == theirs[None, :])
        assert np.all(ours[listeners] <= ours[speakers])
