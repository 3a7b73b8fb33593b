"""The `design` task: weights for the allowed edges that make the pattern most robust at the
input's time scale (SPEC section 7).

The synthesis (:func:`gtp.solvers.synthesis.synthesize`) ranks candidate weights by their
first-order fragility over every mode (at the design's rate limit ln(1 + tau) / T); every
number reported here comes from the `margins` task run on the input document and on the output
document, and the constraints from the spectrum analysis of the output. A candidate whose
verified margin is below the input's is passed over; when none is better, the input weights are
kept.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.modes import rate_limit
from gtp.analysis.pattern import annulus_radii, critical_modes
from gtp.analysis.timescale import (
    Targets,
    TimeScale,
    constraints,
    first_order_slope,
    time_scale,
)
from gtp.analysis.weights import EdgeSet, edge_set, edges_of_laplacian
from gtp.core.loading import validate_design
from gtp.core.schemas.design import DesignDocument, GraphSpec, SynthesisSpec
from gtp.core.schemas.margins import MarginsResponse
from gtp.core.schemas.synthesis import (
    ChangeOut,
    ConstraintOut,
    DesignPoint,
    DesignResponse,
    EdgeWeight,
)
from gtp.core.tasks import run_task
from gtp.core.tasks.context import DesignContext
from gtp.errors import GtpError, InvalidDesign
from gtp.solvers.status import SolverStatus
from gtp.solvers.synthesis import Candidate, synthesize

DEFAULT_SPAN = (0.1, 10.0)  # weight bounds, times the input's largest weight
# The pattern keeps its character by default: |omega_fast| within this band, times the input's
# (a factor 2 either way: the pattern's shape may change, not into another pattern), and the sense
# of the ratio (synthesis.keep_sense). Both are overridable in the synthesis block.
FAST_BAND = (0.5, 2.0)
VERIFIED = 2  # distinct candidates checked with the full margins; the best verified one wins


def allowed_edges(graph: GraphSpec) -> EdgeSet:
    """The edges the designer allows: every edge listed (also with weight 0; repeats merged,
    self-loops dropped), or every nonzero off-diagonal entry of a matrix."""
    if graph.edges is None:
        return edges_of_laplacian(graph.matrix)[0]
    pairs = dict.fromkeys((e.source, e.target) for e in graph.edges if e.source != e.target)
    return edge_set(int(graph.n or 0), list(pairs))


def targets(spec: SynthesisSpec, edges: EdgeSet, weights: NDArray[np.float64], scale: TimeScale
            ) -> Targets:
    """The synthesis block resolved against the input design: by default its slow frequency and
    settling rate, and a separation of the critical modes at least that settling rate (or the
    input's separation, when smaller)."""
    top = float(weights.max())
    bounds = spec.weights
    lo, hi = (bounds.min, bounds.max) if bounds else (DEFAULT_SPAN[0] * top, DEFAULT_SPAN[1] * top)
    lower, upper = np.full(edges.m, lo), np.full(edges.m, hi)
    for k, (source, target) in enumerate(spec.fixed):
        e = edges.index(source, target)
        if e is None:
            raise InvalidDesign(f"synthesis.fixed[{k}]",
                                f"edge {source} -> {target} is not an edge of the graph")
        lower[e] = upper[e] = weights[e]
    ratio = None if spec.ratio is None else spec.ratio[0] / spec.ratio[1]
    settling = spec.settling or scale.settling
    separation = spec.separation or min(settling, scale.separation)
    sense = float(np.sign(scale.ratio)) if spec.keep_sense and ratio is None else None
    band: tuple[float, float] | None = None
    if spec.omega_fast is not None:
        band = (spec.omega_fast.min, spec.omega_fast.max)
    elif ratio is None:
        omega_slow = spec.omega_slow or scale.slow_frequency  # the band moves with a new scale
        fast = scale.fast_frequency * omega_slow / scale.slow_frequency
        band = (FAST_BAND[0] * fast, FAST_BAND[1] * fast)
    return Targets(spec.omega_slow or scale.slow_frequency, settling, separation, ratio, lower,
                   upper, sense=sense, fast_band=band)


def _document(design: DesignDocument, edges: EdgeSet, weights: NDArray[np.float64], pair: int
              ) -> dict[str, Any]:
    """The input document (as given) with new weights and the pair index designed around."""
    out: dict[str, Any] = design.model_dump(mode="json", by_alias=True, exclude_unset=True)
    graph = out["graph"]
    lap = edges.laplacian(weights)
    if "laplacian" in graph:
        graph["laplacian"] = lap.tolist()
    elif "adjacency" in graph:
        adj = np.array(graph["adjacency"], dtype=np.float64)
        adj[edges.target, edges.source] = weights
        graph["adjacency"] = adj.tolist()
    else:
        graph["edges"] = _split_repeats(graph["edges"], edges, weights)
    out["pair"] = pair
    return out


def _split_repeats(items: list[dict[str, Any]], edges: EdgeSet, weights: NDArray[np.float64]
                   ) -> list[dict[str, Any]]:
    """Edge entries with new weights; an edge listed twice shares its weight in proportion to
    the input's (equally when they were all 0)."""
    given: dict[tuple[int, int], list[float]] = {}
    for item in items:
        given.setdefault((item["from"], item["to"]), []).append(float(item.get("weight", 1.0)))
    out = []
    for item in items:
        key = (item["from"], item["to"])
        e = edges.index(*key)
        if e is not None:
            share = given[key]
            part = (float(item.get("weight", 1.0)) / sum(share) if sum(share) > 0
                    else 1.0 / len(share))
            item = {**item, "weight": float(weights[e]) * part}
        out.append(item)
    return out


def _point(ctx: DesignContext, margins: MarginsResponse, edges: EdgeSet) -> DesignPoint:
    pair = ctx.pair()
    scale = time_scale(ctx.spectrum, pair)
    lap = ctx.network.laplacian
    return DesignPoint(
        pair=pair.index, omega=np.array([pair.omega_a, pair.omega_b]), ratio=scale.ratio,
        settling=scale.settling,
        sensitivity=first_order_slope(margins.sensitivity), margin=margins.margin,
        weights=[EdgeWeight(source=s, target=t, weight=float(-lap[t, s]))
                 for s, t in edges.pairs()],
    )


def _basis(before: DesignPoint, after: DesignPoint) -> str:
    both = before.margin.guaranteed_bound is not None and after.margin.guaranteed_bound is not None
    return "guaranteed_bound" if both else "bound"


def _eps(point: DesignPoint, basis: str) -> float:
    value = point.margin.guaranteed_bound if basis == "guaranteed_bound" else point.margin.bound
    return float(value or 0.0)


def _distinct(candidates: list[Candidate]) -> list[Candidate]:
    """Candidates with different weights (several starts often reach the same optimum)."""
    out: list[Candidate] = []
    for cand in candidates:
        if all(not np.allclose(cand.weights, seen.weights, rtol=1e-6, atol=0.0) for seen in out):
            out.append(cand)
    return out


def _context(design: DesignDocument, edges: EdgeSet, cand: Candidate) -> DesignContext:
    assert cand.pair is not None
    return DesignContext(validate_design(_document(design, edges, cand.weights, cand.pair.index),
                                         "design"))


def _outer_radii(ctx: DesignContext) -> NDArray[np.float64] | None:
    """Each agent's outer annulus radius (SPEC section 3), when the design has positions."""
    x0 = ctx.design.positions()
    if x0 is None:
        return None
    net = ctx.network
    modes = critical_modes(net.laplacian, ctx.pair(), net.axis, net.dimension)
    return annulus_radii(modes, x0).outer


def _sense(ratio: float) -> str:
    return "turn the same way" if ratio > 0 else "turn opposite ways"


def changes(ctx: DesignContext, before: DesignPoint, out_ctx: DesignContext, after: DesignPoint,
            goal: Targets) -> list[ChangeOut]:
    """What the new weights change in the pattern, in words (issue 21: a design that flips the
    sense of rotation or parks its weights on a bound says so)."""
    flipped = np.sign(before.ratio) != np.sign(after.ratio)
    out = [ChangeOut(
        name="ratio", before=before.ratio, after=after.ratio,
        summary=f"frequency ratio {before.ratio:.4g} -> {after.ratio:.4g}: "
                + (f"the sense flipped (the two rotations now {_sense(after.ratio)})" if flipped
                   else f"same sense (the two rotations {_sense(after.ratio)})"))]
    fast = [abs(p.ratio) * min(abs(w) for w in p.omega) for p in (before, after)]
    within = ("" if goal.fast_band is None else
              f", allowed [{goal.fast_band[0]:.4g}, {goal.fast_band[1]:.4g}]")
    out.append(ChangeOut(name="omega_fast", before=fast[0], after=fast[1],
                         summary=f"fast frequency |omega_fast| {fast[0]:.4g} -> {fast[1]:.4g} "
                                 f"rad/s (x{fast[1] / fast[0]:.3g}{within})"))
    radii = _outer_radii(ctx), _outer_radii(out_ctx)
    if radii[0] is not None and radii[1] is not None:
        scale = radii[1] / np.maximum(radii[0], 1e-300)
        most = int(np.argmax(np.abs(np.log(np.maximum(scale, 1e-300)))))
        out.append(ChangeOut(
            name="annulus", before=radii[0].tolist(), after=radii[1].tolist(),
            summary=f"outer annulus radii x{scale.min():.3g} to x{scale.max():.3g} "
                    f"(agent {most} the most: {radii[0][most]:.4g} -> {radii[1][most]:.4g})"))
    weights = np.array([e.weight for e in after.weights])
    free = goal.lower != goal.upper
    low = free & (weights <= goal.lower * (1 + 1e-6))
    high = free & (weights >= goal.upper * (1 - 1e-6))
    parts = [f"{int(k.sum())} at the {side} ({float(b[k].max()):.4g})"
             for k, side, b in ((low, "lower", goal.lower), (high, "upper", goal.upper)) if k.any()]
    out.append(ChangeOut(
        name="weights_on_bound", before=None, after=float(low.sum() + high.sum()),
        summary=f"{int(low.sum() + high.sum())} of {int(free.sum())} free weight(s) on a bound"
                + (f": {', '.join(parts)}" if parts else "")))
    return out


def run(ctx: DesignContext) -> DesignResponse:
    design, net = ctx.design, ctx.network
    pair = ctx.pair()
    edges = allowed_edges(design.graph)
    weights = -net.laplacian[edges.target, edges.source]
    scale = time_scale(ctx.spectrum, pair)
    goal = targets(design.synthesis, edges, weights, scale)
    unc = design.uncertainty
    syn = synthesize(net, pair, edges, goal, rate_limit(unc.horizon, unc.tolerance),
                     starts=design.synthesis.starts, seed=design.synthesis.seed)
    before = _point(ctx, _margins(ctx), edges)
    reason = syn.reason
    if syn.status is SolverStatus.INFEASIBLE:
        pool = [syn.best]  # the closest weights, reported as they are
    else:
        pool = _distinct([c for c in syn.candidates if c.holds and c.origin != "input"])
    verified: list[tuple[DesignContext, DesignPoint]] = []
    for cand in pool[:VERIFIED]:
        out_ctx = _context(design, edges, cand)
        try:
            verified.append((out_ctx, _point(out_ctx, _margins(out_ctx), edges)))
        except GtpError as err:  # a solver's trouble on one candidate: the others remain
            reason = f"{reason}; a candidate's margins failed ({err})"
    chosen = max(verified, key=lambda v: _eps(v[1], _basis(before, v[1])), default=None)
    if syn.status is not SolverStatus.INFEASIBLE and (
            chosen is None or _eps(chosen[1], _basis(before, chosen[1]))
            < _eps(before, _basis(before, chosen[1]))):
        if verified:
            reason = (f"{reason}; the verified margins of the best {len(verified)} "
                      "candidate(s) were below the input's, so the input weights are kept")
        chosen = None
    if chosen is None:
        chosen = (ctx, before)
    out_ctx, after = chosen
    basis = _basis(before, after)
    eps_before = _eps(before, basis)
    after_pair = out_ctx.pair()
    w_after = -out_ctx.network.laplacian[edges.target, edges.source]
    checks = constraints(time_scale(out_ctx.spectrum, after_pair), w_after, goal)
    return DesignResponse(
        design=_document(design, edges, w_after, after_pair.index),
        before=before, after=after,
        improvement=_eps(after, basis) / eps_before if eps_before > 0 else None,
        improvement_basis=basis, status=syn.status.value, reason=reason,
        constraints=[ConstraintOut(name=c.name, value=c.value, required=c.required,
                                   holds=c.holds) for c in checks],
        solves=syn.solves,
        changes=changes(ctx, before, out_ctx, after, goal),
    )


def _margins(ctx: DesignContext) -> MarginsResponse:
    result = run_task("margins", ctx)
    assert isinstance(result, MarginsResponse)
    return result
