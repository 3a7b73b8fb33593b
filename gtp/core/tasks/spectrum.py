"""The `spectrum` task: eigenvalues, feasible pairs, critical gains and patterns."""

from __future__ import annotations

import numpy as np

from gtp.analysis.pattern import Pair, annulus_radii, critical_modes, describe_pattern
from gtp.core.schemas.spectrum import (
    AnnulusOut,
    PairOut,
    PatternOut,
    RejectedOut,
    SpectrumResponse,
)
from gtp.core.tasks.context import DesignContext


def _annulus(ctx: DesignContext, pair: Pair) -> AnnulusOut | None:
    x0 = ctx.design.positions()
    if x0 is None:
        return None
    net = ctx.network
    radii = annulus_radii(critical_modes(net.laplacian, pair, net.axis, net.dimension), x0)
    return AnnulusOut(radius_a=radii.radius_a, radius_b=radii.radius_b, inner=radii.inner,
                      outer=radii.outer)


def _pair_out(ctx: DesignContext, pair: Pair) -> PairOut:
    pattern = describe_pattern(pair)
    return PairOut(
        index=pair.index,
        mu_a=pair.mu_a,
        mu_b=pair.mu_b,
        theta_f=pair.theta_f,
        g_f=pair.g_f,
        omega=np.array([pair.omega_a, pair.omega_b]),
        mirror_of=pair.mirror_of,
        pattern=PatternOut(
            ratio=pattern.ratio,
            closed=pattern.closed,
            fraction=list(pattern.ratio_fraction) if pattern.ratio_fraction else None,
            period=pattern.period,
        ),
        annulus=_annulus(ctx, pair),
    )


def run(ctx: DesignContext) -> SpectrumResponse:
    analysis = ctx.pairs
    return SpectrumResponse(
        n=ctx.network.n,
        dimension=ctx.network.dimension,
        eigenvalues=ctx.spectrum.eigenvalues,
        pairs=[_pair_out(ctx, p) for p in analysis.pairs],
        rejected=[
            RejectedOut(mu_a=r.mu_a, mu_b=r.mu_b, reason=r.reason)
            for r in analysis.rejected
        ],
    )
