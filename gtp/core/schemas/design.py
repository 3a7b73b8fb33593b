"""The design document (SPEC section 6), shared by the CLI, the REST API and batch jobs."""

from __future__ import annotations

import math
from dataclasses import fields
from functools import cached_property
from typing import Annotated, Any, Literal, Self

import numpy as np
from pydantic import (
    AfterValidator,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    ValidationInfo,
    ValidatorFunctionWrapHandler,
    WrapValidator,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from gtp.analysis.controllers import CONTROLLERS, names
from gtp.analysis.delay import MAX_DELAY
from gtp.analysis.graph import (
    MAX_DENSE_BYTES,
    MAX_WEIGHT,
    Edge,
    EdgeList,
    edge_list,
    laplacian,
    require_dense_budget,
    require_spanning_tree,
    validate_laplacian,
)
from gtp.analysis.network import Network
from gtp.analysis.probabilistic import (
    DEFAULT_ACCURACY,
    DEFAULT_CONFIDENCE,
    DEFAULT_RISK,
    MAX_SAMPLES,
)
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
from gtp.core.fields import GRAPH_FIELDS, SIMULATION_FIELDS, document_fields
from gtp.core.limits import check_agents, check_steps, limits_in
from gtp.core.schemas.common import Count, Real, StrictModel, Text, integer
from gtp.errors import InvalidDesign

ALL_CONTROLLERS = CONTROLLERS


def _registered(name: str) -> str:
    """A controller name of the registry (checked when a document is, so one registered at run
    time is accepted); the message pydantic gives a Literal."""
    if name not in names():
        quoted = [repr(c) for c in names()]
        raise PydanticCustomError("literal_error", "Input should be {expected}",
                                  {"expected": ", ".join(quoted[:-1]) + f" or {quoted[-1]}"})
    return name


class _RegisteredNames:
    """JSON schema of a controller name: the registry's names when the schema is made."""

    def __get_pydantic_json_schema__(self, schema: Any, handler: Any) -> dict[str, Any]:
        return {"enum": list(names()), "type": "string"}


ControllerName = Annotated[str, AfterValidator(_registered), _RegisteredNames()]


def _invalid(err: InvalidDesign) -> PydanticCustomError:
    return PydanticCustomError("invalid_design", "{message}", {"message": str(err)})


# Input types (Real, Count: gtp/core/schemas/common.py). The ranges keep every derived quantity
# finite (README, "Limits").
Entry = Annotated[float, Strict(), Field(ge=-MAX_WEIGHT, le=MAX_WEIGHT)]
MAX_COORDINATE = 1e9  # initial positions (m)
MAX_ANGLE = 1e3  # theta(0) (rad)
MAX_PARAMETER = 1e6  # simulation gains, rates, amplitudes, frequencies and noise
MAX_TIME = 1e9  # t_sim and the mission horizon (s)
# RK4 is stable on the negative real axis for h * lambda >= -2.785 (its stability polynomial).
RK4_REAL_STABILITY = 2.785
MAX_STEPS = 10**8  # simulation.max_steps: the time grid alone is 8 bytes per step
Coordinate = Annotated[float, Strict(), Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
Parameter = Annotated[float, Strict(), Field(ge=-MAX_PARAMETER, le=MAX_PARAMETER)]
Angle = Annotated[float, Strict(), Field(ge=-MAX_ANGLE, le=MAX_ANGLE)]
# Every list stops at its first bad item: a body of a million bad entries must cost one error,
# not a million error objects (1.2 GB and 20 s for a 1000 x 1000 matrix of strings).
FAIL_FAST = Field(fail_fast=True)
Matrix = Annotated[list[Annotated[list[Entry], FAIL_FAST]], FAIL_FAST]


def _one_or_per_agent(value: Any, handler: ValidatorFunctionWrapHandler) -> Any:
    """One message for ``number | list[number]``: the error of the branch the value is meant
    for, not pydantic's one per union branch."""
    try:
        return handler(value)
    except ValidationError as exc:
        errors = [e for e in exc.errors()
                  if str(e["loc"][0]).startswith("list[") == isinstance(value, list)]
        if isinstance(value, list) and errors:
            where = "".join(f"[{part}]" for part in errors[0]["loc"][1:])
            detail = f"item {where}: {errors[0]['msg']}"
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not errors:
            detail = "must be a number or a list of numbers (one per agent)"
        else:
            detail = errors[0]["msg"]
        raise PydanticCustomError("one_or_per_agent", "{detail}", {"detail": detail}) from None


class EdgeSpec(StrictModel):
    source: Count = Field(alias="from", ge=0, description="agent whose position is sent")
    target: Count = Field(alias="to", ge=0,
                          description="agent that receives it (pursues `from`)")
    weight: Real = Field(1.0, ge=0, le=MAX_WEIGHT, description="edge weight a[to][from] >= 0")


def _one_graph_form(schema: dict[str, Any]) -> None:
    """The rule of :meth:`GraphSpec._one_form` in JSON Schema: exactly one form, given (not
    null); `n` with `edges`."""
    def given(*keys: str) -> dict[str, Any]:
        return {"required": list(keys),
                "properties": {k: {"not": {"type": "null"}} for k in keys}}

    schema["oneOf"] = [given("laplacian"), given("adjacency"), given("edges", "n")]


class GraphSpec(StrictModel):
    """Exactly one of `laplacian`, `adjacency` or `edges` (with `n`). Edge lists stay sparse:
    the dense Laplacian is built only when an analysis needs it."""

    model_config = ConfigDict(json_schema_extra=_one_graph_form)

    laplacian: Matrix | None = Field(
        None, description="Laplacian L = D_in - A, n x n (rows sum to 0, off-diagonal <= 0)")
    adjacency: Matrix | None = Field(
        None, description="weighted adjacency a[i][j] >= 0: agent i receives agent j's position")
    edges: Annotated[list[EdgeSpec], FAIL_FAST] | None = Field(
        None, description="edge list {from, to, weight} (with `n`)")
    n: Count | None = Field(None, description="number of agents (with `edges`; with a matrix it "
                                              "must equal its size)")

    # Caps on the validated values, before the graph is built: the server's (from the
    # validation context) and the dense memory budget.
    @field_validator("laplacian", "adjacency")
    @classmethod
    def _matrix_within_limits(cls, rows: list[list[float]] | None, info: ValidationInfo
                              ) -> list[list[float]] | None:
        if rows is not None:
            _within_limits(len(rows), info, f"graph.{info.field_name}")
        return rows

    @field_validator("n")
    @classmethod
    def _n_within_limits(cls, n: int | None, info: ValidationInfo) -> int | None:
        if n is not None:
            _within_limits(n, info, "graph.n")
        return n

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
            if self.edges is None and self.n is not None and self.n != self.agents:
                raise InvalidDesign("graph.n", f"is {self.n} but graph.{given[0]} is "
                                               f"{self.agents} x {self.agents}")
            require_spanning_tree(self.sparse if self.edges is not None else self.matrix)
        except InvalidDesign as err:
            raise _invalid(err) from None
        return self

    @property
    def agents(self) -> int:
        """Number of agents n (without building anything)."""
        rows = self.laplacian if self.laplacian is not None else self.adjacency
        return len(rows) if rows is not None else int(self.n or 0)

    @cached_property
    def sparse(self) -> EdgeList:
        """The `edges` form as a validated sparse edge list."""
        edges = [Edge(e.source, e.target, e.weight) for e in self.edges or []]
        with document_fields(GRAPH_FIELDS):
            return edge_list(edges, int(self.n or 0))

    @cached_property
    def matrix(self) -> np.ndarray:
        """The Laplacian L = D_in - A, validated (dense: built when an analysis needs it)."""
        with document_fields(GRAPH_FIELDS):
            if self.laplacian is not None:
                return validate_laplacian(_as_matrix(self.laplacian, "graph.laplacian"))
            if self.adjacency is not None:
                return laplacian(_as_matrix(self.adjacency, "graph.adjacency"))
            return self.sparse.laplacian()


def _within_limits(n: int, info: ValidationInfo, field: str) -> None:
    try:
        check_agents(n, limits_in(info.context), field)
        require_dense_budget(n, field)
    except InvalidDesign as err:
        raise _invalid(err) from None


def _as_matrix(rows: list[list[float]], field: str) -> np.ndarray:
    widths = {len(r) for r in rows}
    if len(widths) > 1:
        raise InvalidDesign(field, f"rows have different lengths {sorted(widths)}")
    return np.array(rows, dtype=np.float64).reshape(len(rows), -1)


Bound = Annotated[float, Strict(), Field(gt=0, lt=math.pi)]


class UncertaintySpec(StrictModel):
    bound: Annotated[Bound | Annotated[list[Bound], FAIL_FAST],
                     WrapValidator(_one_or_per_agent)] = Field(
        0.01, description="|dtheta_i| <= bound (rad, in (0, pi)): one value or one per agent"
    )
    horizon: Real = Field(100.0, ge=1e-3, le=MAX_TIME, description="mission horizon T (s)")
    tolerance: Real = Field(
        0.1, ge=1e-6, le=1e3,
        description="radius may change by a factor within [1/(1+tol), 1+tol]"
    )
    distribution: Literal["uniform", "normal"] = Field(
        "uniform", description="how `gtp probabilistic` draws the errors: uniform on "
        "[-bound, bound] or normal with standard deviation bound")


class ProbabilisticSpec(StrictModel):
    """Sampling settings of `gtp probabilistic` (SPEC section 11)."""

    samples: Annotated[Count, Field(ge=1, le=MAX_SAMPLES)] | None = Field(
        None, description="number of samples N; default: the Chernoff count for `accuracy`")
    accuracy: Real = Field(
        DEFAULT_ACCURACY, gt=0, lt=1, description="requested accuracy a of the estimate: "
        "N >= ln(2/(1-c)) / (2 a^2) when `samples` is not given")
    confidence: Real = Field(DEFAULT_CONFIDENCE, gt=0, lt=1,
                             description="confidence c of the Clopper-Pearson intervals")
    risk: Real = Field(DEFAULT_RISK, gt=0, lt=1,
                       description="risk q: eps_q is the largest eps whose upper bound is <= q")
    seed: Count = Field(0, ge=0, le=2**64 - 1, description="seed of the samples")


Delay = Annotated[Real, Field(ge=0, le=MAX_DELAY)]


class DelayEdgeSpec(StrictModel):
    source: Count = Field(alias="from", ge=0, description="agent whose position is sent")
    target: Count = Field(alias="to", ge=0, description="agent that receives it late")
    bound: Delay = Field(description="largest delay h_ij on this edge (s)")


class DelaySpec(StrictModel):
    """Communication delay (SPEC section 10, `gtp delay`)."""

    model: Literal["neighbours", "relative"] = Field(
        "neighbours", description="neighbours: own position at once, neighbour j heard h_ij "
        "late; relative: the whole relative measurement late")
    bound: Annotated[Real, Field(gt=0, le=MAX_DELAY)] = Field(
        1e-3, description="uniform delay h (s) at which the growth is reported; also the bound "
        "of every edge `edges` does not list")
    nominal: Delay | None = Field(
        None, description="known delay h0 (s): the delay-aware critical gains for it")
    edges: Annotated[list[DelayEdgeSpec], FAIL_FAST] | None = Field(
        None, description="per-edge bounds {from, to, bound}: the worst case over the box "
        "0 <= h_ij <= bound_ij (edges not listed: `bound`)")

    @field_validator("edges")
    @classmethod
    def _distinct_edges(cls, edges: list[DelayEdgeSpec] | None) -> list[DelayEdgeSpec] | None:
        seen: set[tuple[int, int]] = set()
        for k, edge in enumerate(edges or []):
            key = (edge.source, edge.target)
            if key in seen:
                raise _invalid(InvalidDesign(
                    f"delay.edges[{k}]", f"edge {edge.source} -> {edge.target} is listed twice"))
            seen.add(key)
        return edges


class RequirementsSpec(StrictModel):
    min_feasible_pairs: Annotated[Count, Field(
        ge=0)] | None = Field(None, description="at least this many feasible pairs")
    min_margin: Annotated[Real, Field(gt=0)] | None = Field(
        None, description="attained margin eps* (rad)")
    min_delay_margin: Annotated[Real, Field(gt=0)] | None = Field(
        None, description="delay margin h* (s, `gtp delay`: margin.h_star)")
    min_guaranteed_margin: Annotated[Real, Field(gt=0)] | None = Field(
        None, description="guaranteed margin (rad): the certified eps*, valid for time-varying "
        "errors (what a safety case cites)")
    max_loss_probability: Annotated[Real, Field(ge=0, le=1)] | None = Field(
        None, description="upper confidence bound of the loss probability at "
        "uncertainty.bound (`gtp probabilistic`)")
    controllers_keep_formation: Annotated[list[ControllerName], FAIL_FAST] | None = Field(
        None, description="these controllers must keep both critical modes at t_sim (`kept`)")
    controllers_hold_formation: Annotated[list[ControllerName], FAIL_FAST] | None = Field(
        None, description="these controllers must hold the pattern: mode drift * horizon <= "
        "ln(1 + tolerance) (`holds`; a one-time rescaling in the transient is allowed)")


# check_agents' verdicts by (simulation section as JSON, n): None when it passed.
_CHECKED_SIZE = 512
_CHECKED_SIMULATIONS: dict[tuple[str, int], InvalidDesign | None] = {}

PerAgent = Annotated[Parameter | Annotated[list[Parameter], FAIL_FAST],
                     WrapValidator(_one_or_per_agent)]


class SimulationSpec(StrictModel):
    """Controller comparison inputs (SPEC section 5). Per-agent entries take one number (all
    agents) or one per agent; left out, they take the paper's values (cycled for n != 5)."""

    t_sim: Real = Field(DEFAULTS.t_sim, gt=0, le=MAX_TIME, description="simulated time (s)")
    dt: Real = Field(DEFAULTS.dt, gt=0, description="RK4 step (s)")
    controllers: Annotated[list[ControllerName], FAIL_FAST] = Field(
        default_factory=lambda: list(ALL_CONTROLLERS), description="controllers to compare (the "
        "reference always runs)")
    max_steps: Count = Field(
        2_000_000, ge=1, le=MAX_STEPS,
        description="refuse runs with t_sim/dt (or t_sim * noise_rate) above this many steps")
    series: Annotated[Count, Field(ge=1, le=100_000)] | None = Field(
        None, description="downsample the trajectories to this many intervals (K + 1 samples)")
    seed: Count = Field(DEFAULTS.seed, ge=0, le=2**64 - 1,
                        description="seed of the held white noise")
    theta0: Annotated[list[Angle], FAIL_FAST] | None = Field(
        None, description="theta_i(0) (rad); default theta_f + the paper's offsets, cycled")
    delta: PerAgent | None = Field(None, description="sine amplitude delta_i (rad/s^2)")
    omega: PerAgent | None = Field(None, description="sine frequency omega_i (rad/s)")
    step_times: PerAgent | None = Field(None, description="step time t_i in % of t_sim")
    step_sizes: PerAgent = Field(STEP_SIZE, description="step size s_i (rad/s^2)")
    noise_std: Real = Field(DEFAULTS.noise_std, ge=0, le=MAX_PARAMETER,
                            description="white noise standard deviation")
    noise_rate: Real = Field(DEFAULTS.noise_rate, gt=0, le=MAX_PARAMETER,
                             description="noise hold rate (Hz)")
    k_p: PerAgent = Field(K_P, description="PD gain kappa_p (> 0)")
    k_v: PerAgent = Field(K_V, description="PD gain kappa_v (> 0)")
    h_p: PerAgent = Field(H_P, description="observer gain h_p")
    h_v: PerAgent = Field(H_V,
                          description="observer gain h_v (> 0): d_hat converges at rate h_v")
    m: PerAgent = Field(ISC_GAIN, description="ISC switching gain m_i (> 0)")
    phi: PerAgent | None = Field(None, description="ISC boundary layer (> 0); none: pure sign")
    q: Real = Field(DEFAULTS.q, gt=0, le=MAX_PARAMETER,
                    description="MRAC Lyapunov weight, Q = q I")
    gamma_p: PerAgent | None = Field(None, description="MRAC adaptation rate Gamma_p (> 0)")
    gamma_v: PerAgent | None = Field(None, description="MRAC adaptation rate Gamma_v (> 0)")
    normalized: Annotated[bool, Strict()] = Field(
        DEFAULTS.normalized, description="MRAC normalised by m2 = 1 + |p|^2 + |pJ|^2")

    @model_validator(mode="after")
    def _within_step_limit(self, info: ValidationInfo) -> Self:
        try:
            check_steps(self.t_sim / self.dt, limits_in(info.context))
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
        for name in ("h_v", "k_v"):  # stiff real modes -h_v (observer) and ~ -k_v (PD loop)
            value = getattr(self, name)
            fastest = max(value) if isinstance(value, list) else value
            if fastest * self.dt > RK4_REAL_STABILITY:
                raise InvalidDesign(
                    "simulation.dt",
                    f"dt = {self.dt:.4g} s is too large for simulation.{name} = {fastest:.4g}: "
                    f"RK4 is unstable for that mode beyond dt = {RK4_REAL_STABILITY:.4g}/{name}"
                    f" = {RK4_REAL_STABILITY / fastest:.4g} s",
                )
        held = self.t_sim * self.noise_rate
        if held > self.max_steps:
            raise InvalidDesign(
                "simulation.noise_rate",
                f"t_sim * noise_rate = {held:.4g} held noise values exceed max_steps = "
                f"{self.max_steps}: lower noise_rate, shorten t_sim or raise simulation.max_steps",
            )

    def check_noise_table(self, n: int) -> None:
        """The held-noise table (t_sim * noise_rate + 1 rows of n values) fits the memory
        budget of one dense array."""
        size = 8 * n * (math.floor(self.t_sim * self.noise_rate) + 1)
        if size > MAX_DENSE_BYTES:
            raise InvalidDesign(
                "simulation.noise_rate",
                f"the held noise of {n} agents over t_sim * noise_rate = "
                f"{self.t_sim * self.noise_rate:.4g} holds needs {size / 2**30:.3g} GiB, over "
                f"the memory budget of {MAX_DENSE_BYTES // 2**20} MiB: lower noise_rate",
            )

    def parameters(self, tolerance: float, horizon: float = DEFAULTS.horizon
                   ) -> SimulationParameters:
        """This section as the maths layer's parameters (the paper's defaults live there);
        ``tolerance`` and ``horizon`` come from the document's uncertainty section."""
        given = {f.name: getattr(self, f.name) for f in fields(SimulationParameters)
                 if f.name not in ("tolerance", "horizon")}
        given["controllers"] = tuple(self.controllers)
        return SimulationParameters(**given, tolerance=tolerance, horizon=horizon)

    def check_agents(self, n: int) -> None:
        """Every per-agent entry resolves for n agents (InvalidDesign naming the field).

        Remembered per (section, n): the check costs about a quarter of a small design's whole
        validation, and most requests repeat the same simulation section (often the default)."""
        key = (self.model_dump_json(), n)
        if key not in _CHECKED_SIMULATIONS:
            try:
                with document_fields(SIMULATION_FIELDS):
                    check_parameters(self.parameters(DEFAULTS.tolerance), n)
                outcome: InvalidDesign | None = None
            except InvalidDesign as err:
                outcome = err
            if len(_CHECKED_SIMULATIONS) >= _CHECKED_SIZE:
                _CHECKED_SIMULATIONS.clear()
            _CHECKED_SIMULATIONS[key] = outcome
        found = _CHECKED_SIMULATIONS[key]
        if found is not None:
            raise InvalidDesign(found.field, found.message)


MAX_STARTS = 64
# JSON numbers only (no "0.1", no true), as everywhere in the design document.
Positive = Annotated[Real, Field(gt=0)]


# an edge weight the graph itself could not hold is refused here, before any eigenvalue overflows
Weight = Annotated[Real, Field(gt=0, le=MAX_WEIGHT)]


class WeightBoundsSpec(StrictModel):
    min: Weight = Field(description="smallest weight an edge may get")
    max: Weight = Field(description="largest weight an edge may get (at most the largest "
                                    "weight a graph may have)")

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.min > self.max:
            raise PydanticCustomError("weight_bounds", "min = {lo} is above max = {hi}",
                                      {"lo": self.min, "hi": self.max})
        return self


class FrequencyBandSpec(StrictModel):
    min: Positive = Field(description="smallest |omega_fast| allowed (rad/s)")
    max: Positive = Field(description="largest |omega_fast| allowed (rad/s)")

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.min > self.max:
            raise PydanticCustomError("frequency_band", "min = {lo} is above max = {hi}",
                                      {"lo": self.min, "hi": self.max})
        return self


class SynthesisSpec(StrictModel):
    """What `gtp design` must keep while it makes the pattern robust. Left out, the time scale
    is the input design's: its slow frequency and its settling rate."""

    omega_slow: Positive | None = Field(
        None, description="slower pattern frequency |omega| (rad/s); default: the input's")
    settling: Positive | None = Field(
        None, description="every non-critical mode decays at least this fast (1/s); default: "
                          "the input's slowest non-critical decay rate")
    separation: Positive | None = Field(
        None, description="|omega_fast| - |omega_slow| at least this (rad/s); default: the "
                          "settling rate, or the input's separation when smaller")
    ratio: tuple[Count, Count] | None = Field(
        None, description="[p, q]: omega_fast / omega_slow = p / q (a closed curve; negative "
                          "when the rotations turn in opposite senses), |p| > q > 0")
    keep_sense: Annotated[bool, Strict()] = Field(
        True, description="keep the sign of omega_fast / omega_slow: whether the two rotations "
                          "turn the same way (true, the default) or may flip (false); a ratio "
                          "[p, q] sets it")
    omega_fast: FrequencyBandSpec | None = Field(
        None, description="band for the faster pattern frequency |omega_fast| (rad/s); default "
                          "[0.5, 2] x the input's (none when a ratio is asked for)")
    weights: WeightBoundsSpec | None = Field(
        None, description="weight bounds for every edge; default [0.1, 10] x the input's "
                          "largest weight")
    fixed: list[tuple[Count, Count]] = Field(
        default_factory=list, description="edges [from, to] that keep their input weight")
    starts: Annotated[Count, Field(ge=0, le=MAX_STARTS)] = Field(
        4, description="IPOPT starts from screened random weights, besides the input's")
    seed: Annotated[Count, Field(ge=0, le=2**64 - 1)] = Field(
        0, description="seed of the random starts")

    @model_validator(mode="after")
    def _closed_ratio(self) -> Self:
        if self.ratio is not None:
            p, q = self.ratio
            if not 0 < q < abs(p):
                raise PydanticCustomError(
                    "ratio", "[p, q] = {ratio} needs |p| > q > 0: p / q = omega_fast / "
                    "omega_slow", {"ratio": list(self.ratio)})
        return self


class DesignDocument(StrictModel):
    name: Text | None = Field(
        None, max_length=200, description="label of the design in reports, job results and "
        "JUnit (default: the file name)")
    graph: GraphSpec = Field(
        description="the communication digraph: a Laplacian, an adjacency matrix or edges")
    dimension: Annotated[Literal[2, 3], BeforeValidator(integer)] = Field(
        3, description="2 (planar) or 3 (rotation about `axis`)")
    axis: list[Real] = Field(default_factory=lambda: [0.0, 0.0, 1.0], min_length=3,
                             max_length=3, description="rotation axis (normalised); 3-D only")
    pair: Count = Field(0, ge=0, le=2**31 - 1, description="index of the feasible pair to use")
    initial_positions: Annotated[list[Annotated[list[Coordinate], FAIL_FAST]],
                                 FAIL_FAST] | None = Field(
        None, description="one row of `dimension` coordinates per agent"
    )
    uncertainty: UncertaintySpec = Field(
        default_factory=UncertaintySpec, description="gain-angle uncertainty bound and mission "
        "horizon/tolerance")
    simulation: SimulationSpec = Field(
        default_factory=SimulationSpec, description="controller comparison settings (defaults: "
        "the paper's)")
    requirements: RequirementsSpec = Field(
        default_factory=RequirementsSpec, description="what `gtp check` requires of this design")
    probabilistic: ProbabilisticSpec = Field(
        default_factory=ProbabilisticSpec, description="sampling settings of the probabilistic "
        "margin (`gtp probabilistic`)")
    synthesis: SynthesisSpec = Field(
        default_factory=SynthesisSpec, description="what `gtp design` keeps while it makes the "
        "pattern robust (weight synthesis)")
    delay: DelaySpec = Field(
        default_factory=DelaySpec, description="communication delay model and bounds "
        "(`gtp delay`)")

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        try:
            unit_axis(self.axis)
        except InvalidDesign as err:
            raise _invalid(err) from None
        n = self.graph.agents
        if self.initial_positions is not None:
            shape = (len(self.initial_positions), {len(r) for r in self.initial_positions})
            if shape[0] != n or shape[1] != {self.dimension}:
                raise _invalid(InvalidDesign(
                    "initial_positions",
                    f"must be {n} rows (one per agent) of {self.dimension} coordinates, got "
                    f"{shape[0]} rows of lengths {sorted(shape[1])}",
                ))
        for k, edge in enumerate(self.delay.edges or []):
            if edge.source >= n or edge.target >= n:
                raise _invalid(InvalidDesign(
                    f"delay.edges[{k}]", f"agents are numbered 0..{n - 1}, got "
                    f"{edge.source} -> {edge.target}"))
        if isinstance(self.uncertainty.bound, list) and len(self.uncertainty.bound) != n:
            got = len(self.uncertainty.bound)
            raise _invalid(InvalidDesign(
                "uncertainty.bound", f"needs one value per agent ({n}), got {got}"
            ))
        try:
            self.simulation.check_agents(n)
            self.simulation.check_noise_table(n)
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
