"""gtp.solvers.sphere: the geodesic grid, the covering its bound rests on, and the bound itself
against convex functions whose maximum over the ball is known."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from gtp.solvers.sphere import (
    BASE_FREQUENCY,
    REL_TOL,
    _first_grid,
    _quartered,
    ball_maximum,
    geodesic_sphere,
    plane_distances,
)


def _directions(count: int, seed: int) -> NDArray[np.float64]:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(count, 3))
    out: NDArray[np.float64] = u / np.linalg.norm(u, axis=1, keepdims=True)
    return out


@pytest.mark.parametrize("frequency", [1, 5, BASE_FREQUENCY])
def test_the_geodesic_grid_is_a_closed_triangulated_sphere(frequency: int) -> None:
    """10 f^2 + 2 unit points, every edge in exactly two triangles, V - E + F = 2 (no gap, no
    overlap) and every triangle counterclockwise seen from outside."""
    points, triangles = geodesic_sphere(frequency)
    assert len(points) == 10 * frequency**2 + 2 and len(triangles) == 20 * frequency**2
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]],
                                    triangles[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)
    assert len(points) - len(unique) + len(triangles) == 2
    assert np.allclose(np.linalg.norm(points, axis=1), 1.0)
    a, b, c = (points[triangles[:, k]] for k in range(3))
    assert np.all(np.einsum("ij,ij->i", np.cross(b - a, c - a), a) > 0)


def test_the_first_grid_scaled_contains_the_ball() -> None:
    """The argument's first step, checked: every point scaled by its factor, the support
    function is >= 1 in 10^5 sampled directions (the unit ball lies in the hull), and the least
    plane distance is qhull's inradius of the grid (our triangles are its hull's facets)."""
    points, triangles, scale = _first_grid()
    scaled = points * scale[:, None]
    support = (_directions(100_000, 1) @ scaled.T).max(axis=1)
    assert support.min() >= 1.0
    hull = ConvexHull(points)
    least = float(plane_distances(points[triangles]).min())
    assert least == pytest.approx(float(-hull.equations[:, 3].max()), rel=1e-12)
    assert scale.max() < 1.01  # within 1 % of the sphere


def test_the_four_children_s_cones_tile_their_parent_s() -> None:
    """A direction in a triangle's cone lies in exactly one of its children's cones (up to the
    boundaries): the refinement leaves no direction uncovered."""
    points, triangles = geodesic_sphere(2)
    parent = points[triangles[:3]]
    children, mids = _quartered(parent)
    assert np.allclose(np.linalg.norm(mids, axis=1), 1.0)
    rng = np.random.default_rng(2)
    for k in range(3):
        weights = rng.dirichlet(np.ones(3), size=5000)
        inside = weights @ parent[k]  # directions in the parent's cone
        coefficients = np.stack([np.linalg.solve(child.T, inside.T).T
                                 for child in children[4 * k:4 * k + 4]])
        in_child = (coefficients >= -1e-12).all(axis=2)  # (4, samples)
        assert np.all(in_child.sum(axis=0) >= 1)
        assert np.mean(in_child.sum(axis=0) == 1) > 0.99  # more than one only on a boundary


Batch = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def _norm_of(a: NDArray[np.float64]) -> tuple[Batch, float]:
    """|A m| (convex): its maximum over the ball is A's largest singular value."""
    def f(m: NDArray[np.float64]) -> NDArray[np.float64]:
        out: NDArray[np.float64] = np.linalg.norm(m @ a.T, axis=1)
        return out
    return f, float(np.linalg.norm(a, 2))


def _linear(h: NDArray[np.float64], c: float) -> tuple[Batch, float]:
    """c + h . m: its maximum is c + |h|."""
    def f(m: NDArray[np.float64]) -> NDArray[np.float64]:
        out: NDArray[np.float64] = m @ h + c
        return out
    return f, c + float(np.linalg.norm(h))


def _tolerance(f: Batch) -> float:
    """How far above its best sphere value the bound may stop (see ball_maximum)."""
    return 1.01 * REL_TOL * float(np.abs(f(geodesic_sphere(BASE_FREQUENCY)[0])).max())


@pytest.mark.parametrize("seed", range(8))
def test_the_bound_is_above_the_maximum_and_within_the_tolerance(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3, 3)) * rng.uniform(0.1, 3.0, 3)
    h = rng.normal(size=3)
    # rank one: maxima at +-a / |a| only, nonsmooth at 0
    for f, exact in (_linear(h, 0.5), _norm_of(a), _norm_of(a[:1])):
        found = ball_maximum(f)
        assert found.lower <= exact <= found.upper <= exact + _tolerance(f)


def test_a_nonsmooth_maximum_of_planes_is_bounded_from_above() -> None:
    """A maximum of 40 planes (the critical node's value is a sum of such kinks): the bound is
    above every sampled value of the ball and above its own best sphere value."""
    rng = np.random.default_rng(9)
    normals, offsets = rng.normal(size=(40, 3)), rng.normal(size=40)

    def f(m: NDArray[np.float64]) -> NDArray[np.float64]:
        out: NDArray[np.float64] = (m @ normals.T + offsets).max(axis=1)
        return out

    found = ball_maximum(f)
    sampled = _directions(200_000, 3) * rng.uniform(0, 1, (200_000, 1)) ** (1 / 3)
    sampled = np.vstack([sampled, _directions(200_000, 4)])
    assert f(sampled).max() <= found.upper
    assert found.upper <= found.lower + _tolerance(f)
