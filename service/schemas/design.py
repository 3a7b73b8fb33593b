"""The design document (SPEC section 6), shared by the CLI, the REST API and batch jobs."""

from __future__ import annotations

from functools import cached_property
from typing import Annotated, Any, Literal, Self

import numpy as np
from pydantic import Field, PositiveFloat, model_validator
from pydantic_core import PydanticCustomError

from analysis.errors import InvalidDesign
from analysis.graph import (
    Edge,
    laplacian,
    laplacian_from_edges,
    require_spanning_tree,
    validate_laplacian,
)
from analysis.network import Network
from analysis.rotation import unit_axis
from service.limits import check_agents, check_steps
from service.schemas.common import StrictModel

ControllerName = Literal["dob", "isc", "mrac", "fixed"]
ALL_CONTROLLERS: tuple[ControllerName, ...] = ("dob", "isc", "mrac", "fixed")


def _invalid(err: InvalidDesign) -> PydanticCustomError:
    return PydanticCustomError("invalid_design", "{message}", {"message": str(err)})


class EdgeSpec(StrictModel):
    source: int = Field(alias="from", description="agent whose position is sent")
    target: int = Field(alias="to", description="agent that receives it (pursues `from`)")
    weight: float = Field(1.0, ge=0)


class GraphSpec(StrictModel):
    """Exactly one of `laplacian`, `adjacency` or `edges` (with `n`)."""

    laplacian: list[list[float]] | None = None
    adjacency: list[list[float]] | None = None
    edges: list[EdgeSpec] | None = None
    n: int | None = Field(None, description="number of agents (with `edges`)")

    @model_validator(mode="before")
    @classmethod
    def _within_server_limit(cls, data: Any) -> Any:
        # Before any field is parsed: an oversized graph is refused without building it.
        try:
            check_agents(data)
        except InvalidDesign as err:
            raise _invalid(err) from None
        return data

    @model_validator(mode="after")
    def _one_form(self) -> Self:
        given = [k for k in ("laplacian", "adjacency", "edges") if getattr(self, k) is not None]
        if len(given) != 1:
            raise PydanticCustomError(
                "graph_form",
                "give exactly one of 'laplacian', 'adjacency' or 'edges', got {given}",
                {"given": given or "none"},
            )
        if self.edges is not None and self.n is None:
            raise PydanticCustomError("graph_n", "'n' is required with 'edges'")
        try:
            require_spanning_tree(self.matrix)
        except InvalidDesign as err:
            raise _invalid(err) from None
        return self

    @cached_property
    def matrix(self) -> np.ndarray:
        """The Laplacian L = D_in - A, validated."""
        if self.laplacian is not None:
            return validate_laplacian(_as_matrix(self.laplacian, "graph.laplacian"))
        if self.adjacency is not None:
            return laplacian(_as_matrix(self.adjacency, "graph.adjacency"))
        edges = [Edge(e.source, e.target, e.weight) for e in self.edges or []]
        return laplacian_from_edges(edges, int(self.n or 0))


def _as_matrix(rows: list[list[float]], field: str) -> np.ndarray:
    widths = {len(r) for r in rows}
    if len(widths) > 1:
        raise InvalidDesign(field, f"rows have different lengths {sorted(widths)}")
    return np.array(rows, dtype=np.float64).reshape(len(rows), -1)


class UncertaintySpec(StrictModel):
    bound: PositiveFloat | list[PositiveFloat] = Field(
        0.01, description="|dtheta_i| <= bound (rad): one value or one per agent"
    )
    horizon: PositiveFloat = Field(100.0, description="mission horizon T (s)")
    tolerance: PositiveFloat = Field(
        0.1, description="radius may change by a factor within [1/(1+tol), 1+tol]"
    )


class RequirementsSpec(StrictModel):
    min_feasible_pairs: Annotated[int, Field(ge=0)] | None = None
    min_margin: PositiveFloat | None = Field(None, description="attained margin eps* (rad)")
    controllers_keep_formation: list[ControllerName] | None = None


class SimulationSpec(StrictModel):
    t_sim: PositiveFloat = Field(100.0, description="simulated time (s)")
    dt: PositiveFloat = Field(1e-3, description="RK4 step (s)")
    controllers: list[ControllerName] = Field(default_factory=lambda: list(ALL_CONTROLLERS))

    @model_validator(mode="after")
    def _within_step_limit(self) -> Self:
        try:
            check_steps(self.t_sim, self.dt)
        except InvalidDesign as err:
            raise _invalid(err) from None
        return self


class DesignDocument(StrictModel):
    graph: GraphSpec
    dimension: Literal[2, 3] = 3
    axis: list[float] = Field(default_factory=lambda: [0.0, 0.0, 1.0], min_length=3,
                              max_length=3, description="rotation axis (normalised); 3-D only")
    pair: Annotated[int, Field(ge=0)] = Field(0, description="index of the feasible pair to use")
    initial_positions: list[list[float]] | None = Field(
        None, description="one row of `dimension` coordinates per agent"
    )
    uncertainty: UncertaintySpec = Field(default_factory=UncertaintySpec)
    simulation: SimulationSpec = Field(default_factory=SimulationSpec)
    requirements: RequirementsSpec = Field(default_factory=RequirementsSpec)

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        try:
            unit_axis(self.axis)
        except InvalidDesign as err:
            raise _invalid(err) from None
        n = self.graph.matrix.shape[0]
        if self.initial_positions is not None:
            shape = (len(self.initial_positions), {len(r) for r in self.initial_positions})
            if shape[0] != n or shape[1] != {self.dimension}:
                raise _invalid(InvalidDesign(
                    "initial_positions",
                    f"must be {n} rows (one per agent) of {self.dimension} coordinates, got "
                    f"{shape[0]} rows of lengths {sorted(shape[1])}",
                ))
        if isinstance(self.uncertainty.bound, list) and len(self.uncertainty.bound) != n:
            got = len(self.uncertainty.bound)
            raise _invalid(InvalidDesign(
                "uncertainty.bound", f"needs one value per agent ({n}), got {got}"
            ))
        return self

    @cached_property
    def network(self) -> Network:
        return Network(self.graph.matrix, unit_axis(self.axis), self.dimension)

    def positions(self) -> np.ndarray | None:
        """Initial positions as an (n, dimension) array, when given."""
        if self.initial_positions is None:
            return None
        return np.array(self.initial_positions, dtype=np.float64)
