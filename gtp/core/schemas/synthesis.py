"""The result of `gtp design` / `POST /v1/design` / `gtp.design` (SPEC section 7); the
document's `synthesis` section is :class:`gtp.core.schemas.design.SynthesisSpec`."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, Field, model_serializer

from gtp.core.results import Result
from gtp.core.schemas.common import FloatArray
from gtp.core.schemas.margins import MarginOut

if TYPE_CHECKING:
    from gtp.core.design import Design

class EdgeWeight(BaseModel):
    """An edge ``from -> to`` (agent `to` pursues `from`) with its weight, keyed as in the
    design document."""

    source: int
    target: int
    weight: float

    @model_serializer
    def _as_in_documents(self) -> dict[str, int | float]:
        return {"from": self.source, "to": self.target, "weight": self.weight}


class DesignPoint(Result):
    """One design, analysed like `gtp spectrum` and `gtp margins` do."""

    title = "DesignPointResult"

    pair: int = Field(description="index of the feasible pair designed around")
    omega: FloatArray = Field(description="[omega_a, omega_b] (signed, rad/s)")
    ratio: float = Field(description="omega_fast / omega_slow (signed)")
    settling: float = Field(description="decay rate of the slowest non-critical mode (1/s)")
    sensitivity: float = Field(
        description="first-order fragility max_k sum_i |d Re(lambda_k) / d theta_i| (1/s/rad)")
    margin: MarginOut = Field(description="as `gtp margins` reports it")
    weights: list[EdgeWeight] = Field(description="the weight of every allowed edge")

    def edge_weights(self) -> dict[tuple[int, int], float]:
        """``{(from, to): weight}`` of every allowed edge."""
        return {(e.source, e.target): e.weight for e in self.weights}


class ConstraintOut(Result):
    title = "ConstraintResult"

    name: str = Field(description="the constraint: feasible_pair, omega_slow, settling, "
                                  "separation, ratio or weights")
    value: float | list[float] = Field(description="what the synthesized design attains")
    required: float | list[float] = Field(description="what the mission requires")
    holds: bool = Field(description="value meets required")


class ChangeOut(Result):
    """What the synthesis changed in the pattern, said in one line."""

    title = "ChangeResult"

    name: str = Field(description="ratio, omega_fast, annulus or weights_on_bound")
    before: float | list[float] | None = Field(description="the input's value(s)")
    after: float | list[float] | None = Field(description="the output's value(s)")
    summary: str = Field(description="the change in words")


class DesignResponse(Result):
    """``gtp.DesignResult``: synthesised weights (``gtp design``, ``POST /v1/design``): the new
    design, its analysis before and after, the margin improvement and every constraint as
    measured on the new design.

    Attributes
    ----------
    design : dict
        The input document with the new weights (``after_design``: it as a Design).
    before, after : DesignPointResult
        ``pair``, ``omega``, ``ratio``, ``settling``, ``margin``, ``weights``.
    improvement : float or None
    status, reason : str
    constraints : list of ConstraintResult
    """

    docstring_for_python = True
    title = "DesignResult"

    design: dict[str, Any] = Field(description="the input document with the new weights")
    before: DesignPoint = Field(
        description="the input design's pair, frequencies, settling and margins")
    after: DesignPoint = Field(description="the same for the synthesized weights")
    improvement: float | None = Field(
        description="eps*_after / eps*_before (guaranteed margins when both exist, else "
                    "attained; null when the input's is 0)")
    improvement_basis: Literal["guaranteed_bound", "bound"] = Field(
        description="which margin the improvement compares: guaranteed_bound or bound")
    status: str = Field(description="optimal, inaccurate, max_iterations, infeasible or failed")
    reason: str = Field(description="why the synthesis ended with this status")
    constraints: list[ConstraintOut] = Field(description="each requirement, measured on the "
                                                         "output by the spectrum analysis")
    solves: int = Field(description="IPOPT runs")
    changes: list[ChangeOut] = Field(
        default_factory=list, description="what the new weights change in the pattern: the "
        "frequency ratio, the fast frequency, the annulus radii, the weights left on a bound")

    @property
    def after_design(self) -> Design:
        """The new design (validated), ready for :func:`gtp.margins` and the rest."""
        from gtp.core.design import load_design

        return load_design(self.design)

    @property
    def before_design(self) -> Design:
        """The input design: the new one with the input's weights and pair."""
        design = self.after_design
        edges = [{"from": s, "to": t, "weight": w}
                 for (s, t), w in self.before.edge_weights().items()]
        return design.updated(graph={"edges": edges, "n": design.n}, pair=self.before.pair)

    def __repr__(self) -> str:
        improved = "n/a" if self.improvement is None else f"{self.improvement:.3g}x"
        held = sum(c.holds for c in self.constraints)
        # The margins the improvement compares (guaranteed or attained), not a mix of both.
        key = self.improvement_basis
        before, after = (getattr(p.margin, key) for p in (self.before, self.after))
        kind = "guaranteed" if key == "guaranteed_bound" else "attained"
        return (f"DesignResult(status={self.status!r}, {kind} margin {before:.4g} -> "
                f"{after:.4g} rad ({improved}), {held} of {len(self.constraints)} "
                "constraint(s) hold)")
