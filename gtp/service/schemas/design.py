"""The design document (SPEC section 6), shared by the CLI, the REST API and batch jobs."""

from __future__ import annotations

from dataclasses import fields
from functools import cached_property
from typing import Annotated, Any, Literal, Self

import numpy as np
from pydantic import Field, PositiveFloat, model_validator
from pydantic_core import PydanticCustomError

from gtp.analysis.errors import InvalidDesign
from gtp.analysis.graph import (
    Edge,
    laplacian,
    laplacian_from_edges,
    require_spanning_tree,
    validate_laplacian,
)
from gtp.analysis.network import Network
from gtp.analysis.rotation import unit_axis
from gtp.analysis.scenario import (
    DEFAULTS,
    H_P,
    H_V,
    ISC_GAIN,
    K_P,
    K_V,
    STEP_SIZE,
    SimulationParameters,
    check_parameters,
)
from gtp.service.design_limits import check_agents, check_steps
from gtp.service.fields import SIMULATION_FIELDS, document_fields
from gtp.service.schemas.common import StrictModel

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


PerAgent = float | list[float]


class SimulationSpec(StrictModel):
    """Controller comparison inputs (SPEC section 5). Per-agent entries take one number (all
    agents) or one per agent; left out, they take the paper's values (cycled for n != 5)."""

    t_sim: PositiveFloat = Field(DEFAULTS.t_sim, description="simulated time (s)")
    dt: PositiveFloat = Field(DEFAULTS.dt, description="RK4 step (s)")
    controllers: list[ControllerName] = Field(default_factory=lambda: list(ALL_CONTROLLERS))
    max_steps: Annotated[int, Field(ge=1)] = Field(
        2_000_000, description="refuse runs with t_sim/dt above this many steps")
    series: Annotated[int, Field(ge=1, le=100_000)] | None = Field(
        None, description="downsample the trajectories to this many intervals (K + 1 samples)")
    seed: Annotated[int, Field(ge=0)] = Field(DEFAULTS.seed,
                                              description="seed of the held white noise")
    theta0: list[float] | None = Field(
        None, description="theta_i(0) (rad); default theta_f + the paper's offsets, cycled")
    delta: PerAgent | None = Field(None, description="sine amplitude delta_i (rad/s^2)")
    omega: PerAgent | None = Field(None, description="sine frequency omega_i (rad/s)")
    step_times: PerAgent | None = Field(None, description="step time t_i in % of t_sim")
    step_sizes: PerAgent = Field(STEP_SIZE, description="step size s_i (rad/s^2)")
    noise_std: float = Field(DEFAULTS.noise_std, ge=0,
                             description="white noise standard deviation")
    noise_rate: PositiveFloat = Field(DEFAULTS.noise_rate, description="noise hold rate (Hz)")
    k_p: PerAgent = Field(K_P, description="PD gain kappa_p (> 0)")
    k_v: PerAgent = Field(K_V, description="PD gain kappa_v (> 0)")
    h_p: PerAgent = Field(H_P, description="observer gain h_p")
    h_v: PerAgent = Field(H_V,
                          description="observer gain h_v (> 0): d_hat converges at rate h_v")
    m: PerAgent = Field(ISC_GAIN, description="ISC switching gain m_i (> 0)")
    phi: PerAgent | None = Field(None, description="ISC boundary layer (> 0); none: pure sign")
    q: PositiveFloat = Field(DEFAULTS.q, description="MRAC Lyapunov weight, Q = q I")
    gamma_p: PerAgent | None = Field(None, description="MRAC adaptation rate Gamma_p (> 0)")
    gamma_v: PerAgent | None = Field(None, description="MRAC adaptation rate Gamma_v (> 0)")
    normalized: bool = Field(DEFAULTS.normalized,
                             description="MRAC normalised by m2 = 1 + |p|^2 + |pJ|^2")

    @model_validator(mode="after")
    def _within_step_limit(self) -> Self:
        try:
            check_steps(self.t_sim, self.dt)
            self._check_grid()
        except InvalidDesign as err:
            raise _invalid(err) from None
        return self

    def _check_grid(self) -> None:
        if self.dt > self.t_sim:
            raise InvalidDesign("simulation.dt", f"{self.dt} is longer than t_sim = {self.t_sim}")
        steps = self.t_sim / self.dt
        if steps > self.max_steps:
            raise InvalidDesign(
                "simulation.dt",
                f"t_sim/dt = {steps:.4g} steps exceed max_steps = {self.max_steps}: "
                "enlarge dt, shorten t_sim or raise simulation.max_steps",
            )

    def parameters(self, tolerance: float) -> SimulationParameters:
        """This section as the maths layer's parameters (the paper's defaults live there)."""
        given = {f.name: getattr(self, f.name) for f in fields(SimulationParameters)
                 if f.name != "tolerance"}
        given["controllers"] = tuple(self.controllers)
        return SimulationParameters(**given, tolerance=tolerance)

    def check_agents(self, n: int) -> None:
        """Every per-agent entry resolves for n agents (InvalidDesign naming the field)."""
        with document_fields(SIMULATION_FIELDS):
            check_parameters(self.parameters(DEFAULTS.tolerance), n)


class DesignDocument(StrictModel):
    name: str | None = Field(
        None, max_length=200, description="label of the design in reports, job results and "
        "JUnit (default: the file name)")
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
        try:
            self.simulation.check_agents(n)
        except InvalidDesign as err:
            raise _invalid(err) from None
        return self

    @cached_property
    def network(self) -> Network:
        return Network(self.graph.matrix, unit_axis(self.axis), self.dimension)

    def positions(self) -> np.ndarray | None:
        """Initial positions as an (n, dimension) array, when given."""
        if self.initial_positions is None:
            return None
        return np.array(self.initial_positions, dtype=np.float64)
