"""The `simulate` task: DOB, ISC, MRAC and fixed gains against the reference (SPEC section 5)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.controllers import (
    DobParams,
    IscParams,
    MracParams,
    PdGains,
    mrac_reference,
    mrac_stable_dt,
)
from gtp.analysis.disturbance import Disturbance
from gtp.analysis.errors import InvalidDesign, NotApplicable, SolverFailure
from gtp.analysis.metrics import (
    ControllerMetrics,
    Metrics,
    angle_jump_variation,
    controller_metrics,
    relative_efforts,
)
from gtp.analysis.pattern import Pair, critical_modes
from gtp.analysis.simulation import (
    CONTROLLERS,
    ModelParams,
    initial_state,
    layout,
    model_params,
    time_grid,
)
from gtp.service.schemas.design import PAPER_POSITIONS, SimulationSpec
from gtp.service.schemas.simulation import (
    ControllerOut,
    MetricsOut,
    NotApplicableOut,
    RunInfo,
    SimulateResponse,
)
from gtp.service.tasks.context import DesignContext
from gtp.solvers.integrator import Trajectory, simulate

DEFAULT_SEGMENTS = 50  # progress granularity when no series is asked for
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class SimulationRun:
    """Everything a report or a figure needs from one run."""

    pair: Pair
    params: ModelParams
    disturbance: Disturbance
    trajectory: Trajectory
    metrics: dict[str, ControllerMetrics]
    not_applicable: dict[str, str]
    positions_source: str
    stable_dt: float | None


def initial_positions(ctx: DesignContext) -> tuple[NDArray[np.float64], str]:
    """x(0): the design's, else the paper's for n = 5 in 3-D, else seeded uniform in [-10, 10]."""
    given = ctx.design.positions()
    if given is not None:
        return given, "design"
    n, d = ctx.network.n, ctx.network.dimension
    if n == 5 and d == 3:
        return np.array(PAPER_POSITIONS), "paper default (n = 5)"
    seed = ctx.design.simulation.seed
    rng = np.random.default_rng(seed)
    return rng.uniform(-10.0, 10.0, (n, d)), f"seeded uniform in [-10, 10] (seed {seed})"


def _disturbance(sim: SimulationSpec, n: int) -> Disturbance:
    return Disturbance(
        delta=sim.per_agent("delta", n), omega=sim.per_agent("omega", n),
        step_times=sim.per_agent("step_times", n) / 100.0 * sim.t_sim,
        step_sizes=sim.per_agent("step_sizes", n), noise_std=sim.noise_std,
        noise_rate=sim.noise_rate, seed=sim.seed, t_sim=sim.t_sim,
    )


def _mrac_lyapunov(ctx: DesignContext, pair: Pair, mrac: MracParams, x0: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], float]:
    """P_i of the reference models; InvalidDesign when dt is beyond the loop's stable step."""
    net, sim = ctx.network, ctx.design.simulation
    ref = mrac_reference(net.laplacian, pair.theta_f, pair.g_f, net.axis, net.dimension, mrac.q)
    stable, agent = mrac_stable_dt(ref, net.laplacian, x0, mrac)
    if sim.dt > stable:
        law = "normalised" if mrac.normalized else "raw (un-normalised, m2 = 1)"
        raise InvalidDesign(
            "simulation.dt",
            f"dt = {sim.dt:g} s is too large for the {law} MRAC law: RK4 is unstable for its "
            f"adaptation loop beyond dt = {stable:.4g} s (agent {agent}); use dt <= {stable:.4g}"
            + ("" if mrac.normalized else " or set simulation.normalized = true"),
        )
    return ref.lyap, stable


def run_simulation(ctx: DesignContext, segments: int, progress: Progress | None = None
                   ) -> SimulationRun:
    """Integrate the reference and every requested controller over ``segments`` output segments."""
    sim, net = ctx.design.simulation, ctx.network
    pair, n = ctx.pair(), net.n
    x0, source = initial_positions(ctx)
    dist = _disturbance(sim, n)
    mrac = MracParams(sim.per_agent("gamma_p", n), sim.per_agent("gamma_v", n), sim.q,
                      sim.normalized)
    wanted = tuple(c for c in CONTROLLERS if c in sim.controllers)
    not_applicable: dict[str, str] = {}
    lyap, stable = None, None
    if "mrac" in wanted:
        try:
            lyap, stable = _mrac_lyapunov(ctx, pair, mrac, x0)
        except NotApplicable as err:
            not_applicable["mrac"] = err.message
    controllers = tuple(c for c in wanted if c not in not_applicable)
    prm = model_params(
        net.laplacian, net.axis, net.dimension, pair,
        PdGains(sim.per_agent("k_p", n), sim.per_agent("k_v", n)),
        DobParams(sim.per_agent("h_p", n), sim.per_agent("h_v", n)),
        IscParams(sim.per_agent("m", n), None if sim.phi is None else sim.per_agent("phi", n)),
        mrac, lyap, sim.theta0_for(pair.theta_f, n), dist,
    )
    lay = layout(controllers, n, net.dimension)
    traj = simulate(prm, controllers, dist, time_grid(sim.t_sim, sim.dt, dist.switch_times(),
                                                       segments),
                    initial_state(prm, lay, x0), progress)
    if not np.all(np.isfinite(traj.states)):
        last = float(traj.times[-1])
        raise SolverFailure("simulation", f"the state became non-finite before t = {last:g} s")
    metrics = _metrics(ctx, pair, prm, dist, traj, controllers)
    return SimulationRun(pair, prm, dist, traj, metrics, not_applicable, source, stable)


def gain_angles(run: SimulationRun, system: str, times: NDArray[np.float64]
                ) -> NDArray[np.float64]:
    """theta_i(t) each agent uses, shape (len(times), n): the state for DOB/ISC, the uncorrected
    ``theta(0) + d(t) / k_p`` for fixed and MRAC, theta_f for the reference."""
    prm, lay = run.params, run.trajectory.layout
    if system in ("dob", "isc"):
        states = run.trajectory.states
        idx = np.searchsorted(run.trajectory.times, times)
        return np.asarray(states[lay.slices[(system, "theta")]][:, idx].T)
    if system == "reference":
        return np.full((times.size, lay.n), float(prm.theta_f))
    return np.asarray(prm.theta0 + run.disturbance(times) / prm.k_p)


def _metrics(ctx: DesignContext, pair: Pair, prm: ModelParams, dist: Disturbance,
             traj: Trajectory, controllers: tuple[str, ...]) -> dict[str, ControllerMetrics]:
    net = ctx.network
    left = critical_modes(net.laplacian, pair, net.axis, net.dimension).left
    tol = ctx.design.uncertainty.tolerance
    t_end = np.array([traj.times[-1]])
    out = {}
    for system in controllers:
        uncorrected = system in ("fixed", "mrac")
        jumps = (angle_jump_variation(dist, prm.theta0, prm.k_p, pair.mu_a, prm.lii, net.axis,
                                      net.dimension) if uncorrected else np.zeros(net.n))
        if uncorrected:
            theta_end = prm.theta0 + dist(t_end)[0] / prm.k_p
        else:
            theta_end = traj.final[traj.layout.slices[(system, "theta")]]
        out[system] = controller_metrics(traj.final, traj.layout, system, float(traj.times[-1]),
                                         theta_end, pair.theta_f, jumps, left, tol)
    return out


def _metrics_out(m: Metrics, relative: float) -> MetricsOut:
    return MetricsOut(
        control_effort=m.control_effort, relative_effort=relative,
        gain_variation=m.gain_variation, max_error=m.max_error, rms_error=m.rms_error,
        theta_error_final=m.theta_error_final, radius_ratio=m.radius_ratio,
        mode_amplitude_ratio=list(m.mode_amplitude_ratio), kept=m.kept,
    )


def _series(run: SimulationRun) -> dict[str, list[Any]]:
    traj, lay = run.trajectory, run.trajectory.layout
    d, n = lay.dimension, lay.n
    out: dict[str, list[Any]] = {"t": traj.times.tolist()}
    for system in lay.systems:
        block = traj.states[lay.slices[(system, "p")]]  # (d n, T), component-major
        out[system] = block.reshape(d, n, -1).transpose(2, 1, 0).tolist()
    return out


def response(ctx: DesignContext, run: SimulationRun, with_series: bool) -> SimulateResponse:
    overall = relative_efforts({k: m.overall.control_effort for k, m in run.metrics.items()})
    agent0 = relative_efforts({k: m.agent0.control_effort for k, m in run.metrics.items()})
    results: dict[str, ControllerOut | NotApplicableOut] = {}
    for name in (c for c in CONTROLLERS if c in ctx.design.simulation.controllers):
        if name in run.not_applicable:
            results[name] = NotApplicableOut(reason=run.not_applicable[name])
            continue
        m = run.metrics[name]
        results[name] = ControllerOut(
            **_metrics_out(m.overall, overall[name]).model_dump(),
            agent0=_metrics_out(m.agent0, agent0[name]),
        )
    sim = ctx.design.simulation
    info = RunInfo(
        pair=run.pair.index, t_sim=sim.t_sim, dt=sim.dt, steps=run.trajectory.steps,
        engine="compiled" if run.trajectory.compiled else "virtual machine", seed=sim.seed,
        initial_positions=run.positions_source, tolerance=ctx.design.uncertainty.tolerance,
        mrac_stable_dt=run.stable_dt,
    )
    return SimulateResponse(controllers=results, series=_series(run) if with_series else None,
                            info=info)


def run(ctx: DesignContext, series: int | None = None, progress: Progress | None = None
        ) -> SimulateResponse:
    """Metrics of every requested controller; with ``series`` K (or ``simulation.series``) also
    the positions at K + 1 equally spaced times."""
    k = series if series is not None else ctx.design.simulation.series
    sim_run = run_simulation(ctx, k or DEFAULT_SEGMENTS, progress)
    return response(ctx, sim_run, with_series=k is not None)
