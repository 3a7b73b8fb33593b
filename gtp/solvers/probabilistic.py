"""Probabilistic margin (SPEC section 11): the loss probability under random gain errors, its
degradation curve and ``eps_q``, by seeded sampling of the mode blocks.

Each sample ``dtheta`` is one n x n complex eigenvalue problem of the plane block
``M(dtheta) = diag(cos dtheta) M0 + diag(sin dtheta) N0`` (plus the real axis block
``-diag(g_i) - L`` in 3-D), solved in stacks by numpy's batched ``eigvals``. A sample is *lost*
when some mode grows, or a critical mode decays, faster than ``ln(1 + tau) / T``: the all-mode
criterion of the margins, computed by the same code (:func:`gtp.analysis.modes.mode_rates`).

Reproducibility: the N samples are cut into chunks of ``CHUNK`` (fixed by N alone); chunk j draws
its unit samples from child j of ``numpy.random.SeedSequence(seed).spawn(chunks)``. A chunk's loss
counts depend only on (design, seed, j), and the totals are sums of integers, so any ``map`` (the
builtin, a process pool, a Dask executor) gives identical results whatever ran which chunk.

The unit samples of a chunk are reused at every eps (the bound, the degradation grid and the
second pass that pins eps_q between two grid points): two passes over the chunks in all.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.modes import Separation, lost_rows, rate_limit, separation
from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair
from gtp.analysis.probabilistic import (
    DEFAULT_CONFIDENCE,
    DEFAULT_RISK,
    MAX_SAMPLES,
    Distribution,
    chernoff_samples,
    clopper_pearson,
    degradation_grid,
    probabilistic_margin,
    refinement,
    unit_samples,
)
from gtp.errors import InvalidDesign

CHUNK = 1024  # samples per chunk: fixes the random streams, never the worker count
BATCH_ELEMENTS = 1 << 21  # complex entries per stacked eigvals call (~32 MB): bounds memory
GRID_POINTS = 17  # degradation curve: log-spaced eps ...
GRID_SPAN = 32.0  # ... from eps*/2 up to GRID_SPAN * eps* (or the bound)
REFINE_POINTS = 6  # second pass between eps_q and the next grid point (~4 % resolution)
EVALUATIONS = 1 + GRID_POINTS + 1 + REFINE_POINTS  # spreads per sample: bound, grid, eps*, refine

Mapper = Callable[..., Iterable[Any]]  # map(function, iterable) -> results in order




@dataclass(frozen=True)
class LossModel:
    """Everything a chunk needs (picklable: it travels to process and Dask workers)."""

    network: Network
    pair: Pair
    rate_limit: float
    distribution: Distribution
    seed: int
    samples: int
    separation: Separation

    @property
    def n(self) -> int:
        return self.network.n

    @property
    def chunks(self) -> int:
        return math.ceil(self.samples / CHUNK)

    def chunk_size(self, chunk: int) -> int:
        return min(CHUNK, self.samples - chunk * CHUNK)

    def lost(self, deltas: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which rows of ``deltas`` (S, n) lose the pattern: the all-mode criterion of
        :func:`gtp.analysis.modes.mode_rates` (:func:`gtp.analysis.modes.lost_rows`: the
        axis block and the continuation only where they can decide)."""
        return lost_rows(self.network, self.pair, self.separation, deltas, self.rate_limit)


def loss_model(network: Network, pair: Pair, horizon: float, tolerance: float,
               distribution: Distribution, seed: int, samples: int) -> LossModel:
    """The design's :class:`LossModel` (its O(n^3) mode separation computed once)."""
    if not horizon > 0 or not tolerance > 0:
        raise InvalidDesign("uncertainty", "horizon and tolerance must be > 0")
    return LossModel(network, pair, rate_limit(horizon, tolerance), distribution, seed, samples,
                     separation(network, pair))


def chunk_units(model: LossModel, chunk: int) -> NDArray[np.float64]:
    """Chunk ``chunk``'s unit samples, from its own child of the seed's SeedSequence: the same
    stream as ``SeedSequence(seed).spawn(chunks)[chunk]``, built without the other children."""
    child = np.random.SeedSequence(model.seed, spawn_key=(chunk,))
    return unit_samples(np.random.default_rng(child), model.chunk_size(chunk), model.n,
                        model.distribution)


def chunk_losses(model: LossModel, points: NDArray[np.float64], chunk: int) -> NDArray[np.int64]:
    """Losses among chunk ``chunk``'s samples at each spread in ``points`` (P, n): the errors
    at point p are ``points[p] * u`` (per-agent spreads, a uniform eps is a constant row)."""
    units = chunk_units(model, chunk)
    per_batch = max(1, BATCH_ELEMENTS // (model.n * model.n * units.shape[0]))
    counts = np.empty(points.shape[0], dtype=np.int64)
    for start in range(0, points.shape[0], per_batch):
        block = points[start:start + per_batch]
        deltas = (block[:, None, :] * units[None, :, :]).reshape(-1, model.n)
        lost = model.lost(deltas).reshape(block.shape[0], units.shape[0])
        counts[start:start + block.shape[0]] = lost.sum(axis=1)
    return counts


def total_losses(model: LossModel, points: NDArray[np.float64], map: Mapper = map
                 ) -> NDArray[np.int64]:
    """Losses among all N samples at each spread of ``points``, the chunks run through ``map``."""
    counts: Iterator[NDArray[np.int64]] = iter(
        map(partial(chunk_losses, model, points), range(model.chunks)))
    return np.asarray(sum(counts, np.zeros(points.shape[0], dtype=np.int64)))


@dataclass(frozen=True)
class CurvePoint:
    """Loss probability at uniform spread ``eps``: estimate with its Clopper-Pearson interval."""

    eps: float
    losses: int
    estimate: float
    lower: float
    upper: float


@dataclass(frozen=True)
class Probabilistic:
    """``loss`` at the bound (per-agent spreads), the degradation ``curve`` at uniform eps, the
    probabilistic margin ``eps_q`` (None with ``eps_q_reason``) and the worst-case ``eps_star``."""

    bound: tuple[float, ...]
    distribution: Distribution
    samples: int
    confidence: float
    seed: int
    risk: float
    rate_limit: float
    loss: CurvePoint
    eps_q: float | None
    eps_q_reason: str | None
    eps_star: float
    curve: tuple[CurvePoint, ...]


def sample_count(samples: int | None, accuracy: float, confidence: float) -> int:
    """The given N, or the Chernoff count for ``accuracy`` at ``confidence``; within limits."""
    count = chernoff_samples(accuracy, confidence) if samples is None else samples
    if not 1 <= count <= MAX_SAMPLES:
        field = "samples" if samples is not None else "accuracy"
        raise InvalidDesign(field, f"needs between 1 and {MAX_SAMPLES} samples, got {count}")
    return count


def _points(model: LossModel, eps: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    return np.repeat(np.asarray(eps, dtype=np.float64)[:, None], model.n, axis=1)


def probabilistic(
    network: Network,
    pair: Pair,
    bound: NDArray[np.float64],
    horizon: float,
    tolerance: float,
    eps_star: float,
    *,
    samples: int,
    confidence: float = DEFAULT_CONFIDENCE,
    risk: float = DEFAULT_RISK,
    seed: int = 0,
    distribution: Distribution = "uniform",
    map: Mapper = map,
) -> Probabilistic:
    """Loss probability at ``bound`` (per agent) from ``samples`` seeded draws, the degradation
    curve around ``eps_star`` (the attained worst-case margin, from :mod:`gtp.solvers.margin`)
    and ``eps_q``. ``map`` runs the chunks (builtin map, an executor's map, Dask's)."""
    model = loss_model(network, pair, horizon, tolerance, distribution, seed, samples)
    grid = degradation_grid(eps_star, float(bound.max()), GRID_POINTS, GRID_SPAN)
    if eps_star > 0:  # on the curve itself: inside the attained worst case nothing is lost
        grid = np.unique(np.append(grid, eps_star))
    first = total_losses(model, np.vstack([bound[None, :], _points(model, grid)]), map)
    at_bound, on_grid = int(first[0]), first[1:]
    upper = clopper_pearson(on_grid, samples, confidence).upper
    finer = refinement(grid, upper, risk, REFINE_POINTS)
    eps = np.concatenate([grid, finer])
    losses = np.concatenate([on_grid, total_losses(model, _points(model, finer), map)
                             if finer.size else np.empty(0, dtype=np.int64)])
    order = np.argsort(eps)
    eps, losses = eps[order], losses[order]
    band = clopper_pearson(losses, samples, confidence)
    curve = tuple(CurvePoint(float(e), int(k), float(p), float(lo), float(hi)) for e, k, p, lo, hi
                  in zip(eps, losses, band.estimate, band.lower, band.upper, strict=True))
    eps_q = probabilistic_margin(eps, band.upper, risk)
    reason = None if eps_q is not None else _no_margin_reason(samples, confidence, risk,
                                                              float(eps[0]))
    point = clopper_pearson(at_bound, samples, confidence)
    loss = CurvePoint(float(bound.max()), at_bound, float(point.estimate), float(point.lower),
                      float(point.upper))
    return Probabilistic(tuple(bound.tolist()), distribution, samples, confidence, seed, risk,
                         model.rate_limit, loss, eps_q, reason, eps_star, curve)


def _no_margin_reason(samples: int, confidence: float, risk: float, smallest: float) -> str:
    floor = float(clopper_pearson(0, samples, confidence).upper)
    if floor > risk:
        # A risk near the smallest float needs a count no float (let alone a run) can hold.
        needed = math.log(2 / (1 - confidence)) / risk
        count = f"at least {math.ceil(needed)}" if math.isfinite(needed) else "more than any run's"
        return (f"{samples} samples cannot show a loss probability <= {risk:g} at confidence "
                f"{confidence:g} (with no loss the upper bound is {floor:.3g}); "
                f"give {count} samples")
    return f"the upper confidence bound exceeds {risk:g} already at eps = {smallest:.3g} rad"
