from __future__ import annotations

import numpy as np
import pytest

import gtp.analysis.graph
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


@pytest.mark.parametrize("seed", range(12))
def test_compiled_spanning_tree_search_agrees_with_tarjan(seed: int,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Large graphs go through scipy's routines: the same root and unreachable agents as the
    pure-Python search, on seeded random digraphs with and without a spanning tree."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 60))
    density = float(rng.choice([0.02, 0.05, 0.2, 0.6]))
    a = (rng.random((n, n)) < density) * rng.uniform(0.1, 2.0, (n, n))
    graphs: list[Digraph] = [laplacian(a), edge_list([Edge(int(j), int(i), float(a[i, j]))
                                       for i, j in zip(*np.nonzero(a), strict=True)], n)]
    for graph in graphs:
        python = unreachable_agents(graph)
        monkeypatch.setattr(gtp.analysis.graph, "COMPILED_EDGES", -1)
        assert unreachable_agents(graph) == python
        monkeypatch.undo()


def test_dense_budget_is_checked_before_allocating() -> None:
    with pytest.raises(InvalidDesign, match=r"^n: 8193 agents need a 0\.5 GiB dense"):
        EdgeList(MAX_DENSE_AGENTS + 1, *(np.zeros(0, dtype=np.int64),) * 2,
                 np.zeros(0)).laplacian()
    assert MAX_DENSE_AGENTS == 8192
