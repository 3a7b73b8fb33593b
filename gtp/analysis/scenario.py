"""The simulated controller comparison's inputs: the paper's defaults and their assembly (SPEC
section 5).

:class:`SimulationParameters` holds what a user may set, each per-agent entry as one number (every
agent), one value per agent, or None (the paper's 5-agent value; agent i takes paper agent
i mod 5). :func:`assemble` turns them, for a network and a feasible pair, into the step model's
numbers (:class:`gtp.analysis.simulation.ModelParams`), the disturbance of paper eq. 49 and the
MRAC reference models, refusing a raw MRAC law whose RK4 step would be unstable.

Errors name the parameter (``k_p``, ``dt``, ``x0``); where it sits in a design document
(``simulation.k_p``) is the service's business.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.controllers import CONTROLLERS, REGISTRY, names, parameter_values
from gtp.analysis.disturbance import Disturbance
from gtp.errors import InvalidDesign, NotApplicable

if TYPE_CHECKING:  # the step model pulls in scipy: imported when a run is assembled
    from gtp.analysis.controllers import MracParams
    from gtp.analysis.network import Network
    from gtp.analysis.pattern import Pair
    from gtp.analysis.simulation import ModelParams

PerAgent = float | Sequence[float]


# The paper's 5-agent values (section 4); theta(0) as offsets from its theta_f = 3.0772951, so
# another design keeps the same initial gain errors.
PAPER_DELTA = (-0.08, 0.115, 0.0275, 0.11, 0.0063)
PAPER_OMEGA = (14.8, 25.0, 17.8, 26.8, 17.4)
PAPER_STEP_TIMES = (42.92, 26.32, 14.77, 9.60, 18.93)  # % of t_sim
PAPER_GAMMA_P = (5.0, 4.0, 9.0, 3.0, 1.0)
PAPER_GAMMA_V = (10.0, 7.5, 5.0, 7.0, 2.0)
PAPER_THETA0 = (3.0293, 3.1808, 3.0488, 3.069, 3.0128)
PAPER_THETA_F = 3.0772951
PAPER_POSITIONS = ((15.0, 4.0, 0.0), (5.0, 3.0, 0.0), (8.0, 5.0, 0.0), (13.0, 19.0, 0.0),
                   (6.0, 3.0, 0.0))
PAPER_PER_AGENT: dict[str, tuple[float, ...]] = {
    "delta": PAPER_DELTA, "omega": PAPER_OMEGA, "step_times": PAPER_STEP_TIMES,
    "gamma_p": PAPER_GAMMA_P, "gamma_v": PAPER_GAMMA_V,
}
# Per-agent gains that are one number in the paper: K = [k_p, k_v], H = [h_p, h_v]; the step size
# s_i and the ISC gain m_i are left open by the paper (SPEC section 5 fixes these defaults).
K_P, K_V, H_P, H_V = 10.0, 10.0, 0.0, 50.0
STEP_SIZE, ISC_GAIN = 0.1, 0.5
POSITIVE = frozenset({"k_p", "k_v", "h_v", "m", "phi", "gamma_p", "gamma_v", "omega"})


@dataclass(frozen=True)
class SimulationParameters:
    """Inputs of one simulated comparison; the defaults are the paper's (SPEC section 5).

    ``step_times`` are in % of ``t_sim``; ``theta0`` None means theta_f plus the paper's offsets;
    ``phi`` None is the pure sign law of ISC; ``tolerance`` is the band of ``kept``, and with
    the mission ``horizon`` (s) the drift limit of ``holds``: ``ln(1 + tolerance) / horizon``.
    """

    t_sim: float = 100.0
    dt: float = 1e-3
    controllers: tuple[str, ...] = CONTROLLERS
    seed: int = 0
    theta0: Sequence[float] | None = None
    delta: PerAgent | None = None
    omega: PerAgent | None = None
    step_times: PerAgent | None = None
    step_sizes: PerAgent = STEP_SIZE
    noise_std: float = 0.01
    noise_rate: float = 100.0
    k_p: PerAgent = K_P
    k_v: PerAgent = K_V
    h_p: PerAgent = H_P
    h_v: PerAgent = H_V
    m: PerAgent = ISC_GAIN
    phi: PerAgent | None = None
    q: float = 5.0
    gamma_p: PerAgent | None = None
    gamma_v: PerAgent | None = None
    normalized: bool = True
    tolerance: float = 0.1
    horizon: float = 100.0


DEFAULTS = SimulationParameters()
PER_AGENT = ("delta", "omega", "step_times", "step_sizes", "k_p", "k_v", "h_p", "h_v", "m", "phi",
             "gamma_p", "gamma_v")


def per_agent(params: SimulationParameters, name: str, n: int) -> NDArray[np.float64]:
    """Parameter ``name`` as n values: a number for every agent, one per agent, or (None) the
    paper's values cycled; InvalidDesign naming it for a wrong length or sign."""
    value = getattr(params, name)
    if value is None:
        paper = PAPER_PER_AGENT[name]
        out = np.array([paper[i % len(paper)] for i in range(n)], dtype=np.float64)
    elif isinstance(value, int | float):
        out = np.full(n, float(value))
    else:
        if len(value) != n:
            raise InvalidDesign(name, f"needs one value per agent ({n}), got {len(value)}")
        out = np.array(value, dtype=np.float64)
    if name in POSITIVE and np.any(out <= 0):
        raise InvalidDesign(name, "every value must be > 0")
    if name == "step_times" and np.any((out < 0) | (out > 100)):
        raise InvalidDesign(name, "is a percentage of t_sim, in [0, 100]")
    return out


def initial_angles(params: SimulationParameters, theta_f: float, n: int) -> NDArray[np.float64]:
    """theta_i(0): given, or theta_f plus the paper's offsets theta_i(0) - 3.0772951 (cycled;
    exactly the paper's values for its design)."""
    if params.theta0 is None:
        offsets = [PAPER_THETA0[i % 5] - PAPER_THETA_F for i in range(n)]
        return theta_f + np.array(offsets)
    if len(params.theta0) != n:
        raise InvalidDesign("theta0", f"needs one value per agent ({n}), got {len(params.theta0)}")
    return np.array(params.theta0, dtype=np.float64)


def check_parameters(params: SimulationParameters, n: int) -> None:
    """Every per-agent parameter resolves for n agents (InvalidDesign naming it otherwise)."""
    initial_angles(params, 0.0, n)
    for name in PER_AGENT:
        if name != "phi" or params.phi is not None:
            per_agent(params, name, n)


def initial_positions(x0: NDArray[np.float64] | None, n: int, dimension: int, seed: int
                      ) -> tuple[NDArray[np.float64], str]:
    """x(0) and where it came from: the given one, else the paper's for n = 5 in 3-D, else
    seeded uniform in [-10, 10]."""
    if x0 is not None:
        given = np.asarray(x0, dtype=np.float64)
        if given.shape != (n, dimension):
            raise InvalidDesign("x0", f"must be {n} rows (one per agent) of {dimension} "
                                      f"coordinates, got shape {list(given.shape)}")
        return given, "design"
    if n == 5 and dimension == 3:
        return np.array(PAPER_POSITIONS), "paper default (n = 5)"
    rng = np.random.default_rng(seed)
    return rng.uniform(-10.0, 10.0, (n, dimension)), f"seeded uniform in [-10, 10] (seed {seed})"


def disturbance(params: SimulationParameters, n: int) -> Disturbance:
    """d_i(t) of paper eq. 49 with the step times converted from % of t_sim to seconds."""
    return Disturbance(
        delta=per_agent(params, "delta", n), omega=per_agent(params, "omega", n),
        step_times=per_agent(params, "step_times", n) / 100.0 * params.t_sim,
        step_sizes=per_agent(params, "step_sizes", n), noise_std=params.noise_std,
        noise_rate=params.noise_rate, seed=params.seed, t_sim=params.t_sim,
    )


def mrac_lyapunov(net: Network, pair: Pair, mrac: MracParams, x0: NDArray[np.float64],
                  dt: float) -> tuple[NDArray[np.float64], float]:
    """P_i of the MRAC reference models (eq. 43) and the largest stable RK4 step of its
    adaptation loop at x(0); InvalidDesign naming ``dt`` when the step is beyond it."""
    from gtp.analysis.controllers import mrac_reference, mrac_stable_dt

    ref = mrac_reference(net.laplacian, pair.theta_f, pair.g_f, net.axis, net.dimension, mrac.q)
    stable, agent = mrac_stable_dt(ref, net.laplacian, x0, mrac)
    if dt > stable:
        law = "normalised" if mrac.normalized else "raw (un-normalised, m2 = 1)"
        raise InvalidDesign(
            "dt",
            f"dt = {dt:g} s is too large for the {law} MRAC law: RK4 is unstable for its "
            f"adaptation loop beyond dt = {stable:.4g} s (agent {agent}); use dt <= {stable:.4g}"
            + ("" if mrac.normalized else " or set normalized = true"),
        )
    return ref.lyap, stable


@dataclass(frozen=True)
class Scenario:
    """One comparison ready to integrate: the step model's numbers, the disturbance, x(0), the
    controllers that run and those that do not apply (with the reason)."""

    params: SimulationParameters
    model: ModelParams
    disturbance: Disturbance
    x0: NDArray[np.float64]
    positions_source: str
    controllers: tuple[str, ...]
    not_applicable: dict[str, str]
    stable_dt: float | None


def assemble(net: Network, pair: Pair, params: SimulationParameters,
             x0: NDArray[np.float64] | None = None) -> Scenario:
    """The comparison of ``params.controllers`` on ``net`` at ``pair`` (SPEC section 5).

    MRAC is left out, with the reason, when a reference model A_ref_i is not Hurwitz.
    """
    from gtp.analysis.controllers import DobParams, IscParams, MracParams, PdGains
    from gtp.analysis.simulation import model_params

    unknown = [c for c in params.controllers if c not in names()]
    if unknown:
        raise InvalidDesign("controllers", f"unknown controller {unknown[0]!r}; "
                                           f"available: {', '.join(names())}")
    n = net.n
    start, source = initial_positions(x0, n, net.dimension, params.seed)
    dist = disturbance(params, n)
    mrac = MracParams(per_agent(params, "gamma_p", n), per_agent(params, "gamma_v", n), params.q,
                      params.normalized)
    wanted = tuple(c for c in names() if c in params.controllers)
    not_applicable: dict[str, str] = {}
    lyap, stable = None, None
    if "mrac" in wanted:
        try:
            lyap, stable = mrac_lyapunov(net, pair, mrac, start, params.dt)
        except NotApplicable as err:
            not_applicable["mrac"] = err.message
    model = model_params(
        net.laplacian, net.axis, net.dimension, pair,
        PdGains(per_agent(params, "k_p", n), per_agent(params, "k_v", n)),
        DobParams(per_agent(params, "h_p", n), per_agent(params, "h_v", n)),
        IscParams(per_agent(params, "m", n),
                  None if params.phi is None else per_agent(params, "phi", n)),
        mrac, lyap, initial_angles(params, pair.theta_f, n), dist,
    )
    # An angle law's parameters: the model's (h_v, m, ...), else the simulation section's.
    def value(name: str) -> object:
        return getattr(model, name) if hasattr(model, name) else per_agent(params, name, n)

    model = replace(model, laws={c: parameter_values(REGISTRY[c], value, n) for c in wanted
                                 if REGISTRY[c].kind == "angle"})
    return Scenario(params, model, dist, start, source,
                    tuple(c for c in wanted if c not in not_applicable), not_applicable, stable)

