"""The maximum of a convex function over the unit ball of R^3, bounded from above with a proof
(the structured certificate's critical node, :mod:`gtp.solvers.structured`), numpy only.

Why the bound holds. A flat triangle T with corners a, b, c (on the unit sphere) lies at
distance r_T from 0 (its plane's). Every x in the cone from 0 over T with |x| <= 1 is t y with y
in T and t <= 1 / |y| <= 1 / r_T, so it lies in the simplex conv(0, a / r_T, b / r_T, c / r_T),
where a convex f is at most its largest corner value. If the cones over a set of triangles cover
space, max over the ball of f <= the largest of f(0) and f(corner / r_T) over the triangles: no
Lipschitz constant, no sampling argument. The triangles start as a geodesic grid (the
icosahedron's faces cut into frequency^2 triangles, corners moved radially to the sphere: their
cones tile space as the faces' do), and a triangle is cut into four at its edges' midpoints
(moved to the sphere: the four cones tile its cone) wherever its bound exceeds the best value
seen on the sphere (a lower bound) by more than the tolerance, so the bound closes on the
maximum where it is, not on the whole sphere. Rounding leaves slivers of ~1e-16 rad between
cones and moves each r_T by as much; the factor ``1 + ROUNDING`` on every 1 / r_T covers both.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

ROUNDING = 1e-12
BASE_FREQUENCY = 6  # the first grid: 362 points, 720 triangles (each within 0.8 % of the sphere)
REL_TOL = 1e-6  # of the largest |f| on the first grid: where refining stops
MAX_LEVELS = 12  # halvings of the first triangles' edges at most (~5e-5 rad)
MAX_TRIANGLES = 4096  # refined at once at most (else the bound stops where it is: still valid)

Batch = Callable[[NDArray[np.float64]], NDArray[np.float64]]  # (K, 3) points -> (K,) values


def _icosahedron() -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The regular icosahedron's 12 vertices (cyclic permutations of (0, +-1, +-golden ratio))
    and its 20 faces: the vertex triples at mutual distance 2, ordered counterclockwise seen
    from outside."""
    g = (1.0 + math.sqrt(5.0)) / 2.0
    vertices = np.array([p for s1 in (-1.0, 1.0) for s2 in (-g, g)
                         for p in ((0.0, s1, s2), (s1, s2, 0.0), (s2, 0.0, s1))])
    faces = []
    for face in itertools.combinations(range(12), 3):
        a, b, c = vertices[list(face)]
        if all(abs(np.linalg.norm(x - y) - 2.0) < 1e-9 for x, y in ((a, b), (b, c), (c, a))):
            faces.append(face if np.linalg.det(np.array([a, b, c])) > 0 else face[::-1])
    return vertices, np.array(faces)


@lru_cache(maxsize=4)
def geodesic_sphere(frequency: int) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """A geodesic grid on the unit sphere: each icosahedron face cut into frequency^2 triangles,
    their ``10 frequency^2 + 2`` vertices moved radially to the sphere; the (K, 3) vertices and
    the (20 frequency^2, 3) triangles of vertex indices, counterclockwise seen from outside. A
    grid point of a face is an integer combination of the icosahedron's vertices (weights
    summing to ``frequency``), which names a point that two faces share exactly."""
    ico, faces = _icosahedron()
    steps = [(i, j) for i in range(frequency + 1) for j in range(frequency + 1 - i)]
    index = {step: k for k, step in enumerate(steps)}
    local = [(index[i, j], index[i + 1, j], index[i, j + 1]) for i, j in steps
             if i + j < frequency]  # both kinds keep the face's orientation
    local += [(index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]) for i, j in steps
              if i + j < frequency - 1]
    ij = np.array(steps)
    corner_weights = np.column_stack([frequency - ij.sum(axis=1), ij])  # (points, 3)
    weights = np.zeros((len(faces), len(steps), 12), dtype=np.int64)
    np.add.at(weights, (np.arange(len(faces))[:, None, None], np.arange(len(steps))[None, :, None],
                        faces[:, None, :]), corner_weights[None, :, :])
    keys, shared = np.unique(weights.reshape(-1, 12), axis=0, return_inverse=True)
    points = keys @ ico
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    triangles = shared.reshape(len(faces), len(steps))[:, np.array(local)].reshape(-1, 3)
    return points, triangles


def plane_distances(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance from 0 to the plane of each triangle of (L, 3, 3) corners."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    normal = np.cross(b - a, c - a)
    distances: NDArray[np.float64] = (np.abs(np.einsum("ij,ij->i", normal, a))
                                      / np.linalg.norm(normal, axis=1))
    return distances


def _quartered(corners: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                     NDArray[np.float64]]:
    """Each triangle's four children (cut at its edges' midpoints, moved to the sphere) and the
    (3L, 3) new midpoints."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    ab, bc, ca = (x + y for x, y in ((a, b), (b, c), (c, a)))
    mids = np.stack([ab, bc, ca], axis=1)
    mids /= np.linalg.norm(mids, axis=2, keepdims=True)
    ab, bc, ca = mids[:, 0], mids[:, 1], mids[:, 2]
    children = np.stack([np.stack(t, axis=1) for t in
                         ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))], axis=1)
    return children.reshape(-1, 3, 3), mids.reshape(-1, 3)


@dataclass(frozen=True)
class BallMaximum:
    """``upper`` >= max of f over the unit ball (see module) >= ``lower`` (f at a unit vector);
    ``evaluations`` points f was evaluated at."""

    upper: float
    lower: float
    evaluations: int


def _corner_bounds(f: Batch, corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each triangle's bound: the largest f(corner / r_T) (see module)."""
    scale = (1.0 + ROUNDING) / plane_distances(corners)
    values = f((corners * scale[:, None, None]).reshape(-1, 3)).reshape(-1, 3)
    bounds: NDArray[np.float64] = values.max(axis=1)
    return bounds


@lru_cache(maxsize=1)
def _first_grid() -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64]]:
    """The first grid's points, triangles and each point's scale ``(1 + ROUNDING) / min r_T``
    over the triangles at that point: a triangle's corners, each scaled by its own factor
    (>= the triangle's 1 / r_T), span a simplex containing the triangle's (the bound of every
    first triangle then takes one value per grid point, not three per triangle)."""
    points, triangles = geodesic_sphere(BASE_FREQUENCY)
    nearest = np.full(len(points), np.inf)
    np.minimum.at(nearest, triangles.ravel(), np.repeat(plane_distances(points[triangles]), 3))
    return points, triangles, (1.0 + ROUNDING) / nearest


def ball_maximum(f: Batch, rel_tol: float = REL_TOL) -> BallMaximum:
    """An upper bound on the maximum over the unit ball of a convex f given as a batch of points
    -> values, within ``rel_tol`` of the largest |f| on the first grid above the best value
    found (unless MAX_LEVELS or MAX_TRIANGLES end the refinement first: still a bound)."""
    points, triangles, scale = _first_grid()
    values = f(np.vstack([points, points * scale[:, None], np.zeros((1, 3))]))
    on_sphere, scaled, done = values[:len(points)], values[len(points):-1], float(values[-1])
    lower = float(on_sphere.max())  # f(0) starts ``done``: a corner of every simplex
    tol = rel_tol * float(np.abs(on_sphere).max())
    corners, bounds = points[triangles], scaled[triangles].max(axis=1)
    evaluations = values.size
    for _ in range(MAX_LEVELS):
        open_ = bounds > lower + tol  # may hold a value above lower + tol
        if not open_.any() or open_.sum() > MAX_TRIANGLES:
            break
        done = max(done, float(bounds[~open_].max(initial=-np.inf)))
        corners, mids = _quartered(corners[open_])
        lower = max(lower, float(f(mids).max()))
        bounds = _corner_bounds(f, corners)
        evaluations += len(mids) + bounds.size * 3
    return BallMaximum(max(done, float(bounds.max())), lower, evaluations)
