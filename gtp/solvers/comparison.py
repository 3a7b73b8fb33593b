"""The simulated controller comparison (SPEC section 5): integrate, then measure.

:func:`simulate_comparison` takes a network, a feasible pair and
:class:`gtp.analysis.scenario.SimulationParameters`, integrates the reference and every
controller together (:func:`gtp.solvers.integrator.simulate`) and returns the metrics of each
against the reference, with the trajectory for figures.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.controllers import uncertain_angle
from gtp.analysis.disturbance import Disturbance
from gtp.analysis.metrics import (
    ControllerMetrics,
    ModeDrift,
    angle_jump_variation,
    controller_metrics,
    log_ratios,
    mode_drift,
    pd_settle_time,
    positions,
    settle_time,
)
from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair, critical_modes
from gtp.analysis.scenario import Scenario, SimulationParameters, assemble
from gtp.analysis.simulation import (
    ModelParams,
    angle_state,
    initial_state,
    layout,
    time_grid,
    uncorrected,
)
from gtp.errors import InvalidDesign
from gtp.solvers.integrator import Trajectory, simulate

DEFAULT_SEGMENTS = 50  # progress granularity when no series is asked for
# Samples of the critical modes per run for the drift (about 200 in its window: the slope of a
# straight line through them is far more precise than the limits it is compared with).
DRIFT_SAMPLES = 400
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


def simulate_comparison(net: Network, pair: Pair, params: SimulationParameters,
                        x0: NDArray[np.float64] | None = None,
                        segments: int = DEFAULT_SEGMENTS,
                        progress: Progress | None = None) -> SimulationRun:
    """Integrate the reference and ``params.controllers`` on ``net`` at ``pair``, sampled at
    ``segments`` + 1 equally spaced times; metrics of each controller against the reference.

    ``x0`` (n x dimension) defaults as :func:`gtp.analysis.scenario.initial_positions` says.
    A controller whose state stops being finite is reported in ``not_applicable`` (the others
    are simulated again without it); InvalidDesign naming ``dt`` when the reference does.
    """
    sc = assemble(net, pair, params, x0)
    grid = time_grid(params.t_sim, params.dt, sc.disturbance.switch_times(), segments)
    left = critical_modes(net.laplacian, pair, net.axis, net.dimension).left
    controllers, diverged = sc.controllers, dict[str, str]()
    while True:
        lay = layout(controllers, net.n, net.dimension)
        traj = simulate(sc.model, controllers, sc.disturbance, grid,
                        initial_state(sc.model, lay, sc.x0), progress, left, DRIFT_SAMPLES)
        bad = _diverged(traj)
        if not bad:
            break
        last = float(traj.times[-1])
        if "reference" in bad:
            raise InvalidDesign("dt", _unstable_step(net, pair, params.dt, last))
        # The systems are independent, so the others are simulated again without it: a
        # controller that blows up is that controller's result, not a failed run.
        for system in bad:
            diverged[system] = (f"diverged: its state became non-finite before t = {last:g} s "
                                "(a gain or rate too large for this dt; try a smaller dt)")
        controllers = tuple(c for c in controllers if c not in bad)
    sc = replace(sc, controllers=controllers, not_applicable=sc.not_applicable | diverged)
    return SimulationRun(pair, sc.model, sc.disturbance, traj,
                         _metrics(net, pair, sc, traj, left), sc.not_applicable,
                         sc.positions_source, sc.stable_dt)


def _diverged(traj: Trajectory) -> tuple[str, ...]:
    """Systems whose part of the final state is not finite (the integrator stops there)."""
    final, lay = traj.final, traj.layout
    return tuple(system for system in lay.systems
                 if not all(np.all(np.isfinite(final[sl]))
                            for (owner, _), sl in lay.slices.items() if owner == system))


def _unstable_step(net: Network, pair: Pair, dt: float, last: float) -> str:
    """Why the reference (the nominal pattern, marginally stable) cannot diverge but for RK4."""
    # Gershgorin: every |mu_i| <= 2 max_i L_ii, and A's eigenvalues are mu_i e^{i theta} - g_f.
    fastest = 2.0 * float(np.max(np.diag(net.laplacian))) + abs(pair.g_f)
    return (f"the reference trajectory diverged before t = {last:g} s: RK4 with dt = {dt:g} s "
            f"is unstable for this network (rates up to about {fastest:.3g} 1/s); "
            f"use dt <= {2.5 / fastest:.3g} s")


def _drifts(sc: Scenario, traj: Trajectory) -> dict[str, ModeDrift]:
    """The mode drift of every controller from the samples of the same run; the transient ends
    when the angle errors settle (:func:`gtp.analysis.metrics.settle_time`): measured on the
    angle state of DOB and ISC, the nominal PD loop's for the uncorrected angles of fixed gains
    and MRAC (their model theta(0) + d / k_p is what that loop leaves once settled)."""
    samples = traj.samples
    assert samples is not None  # simulate_comparison always samples
    prm, times = sc.model, samples.times
    ref = samples.modes["reference"]
    x_ref_norm = float(np.linalg.norm(sc.x0))
    pd_end = pd_settle_time(times, np.asarray(prm.k_p), np.asarray(prm.k_v))
    out = {}
    for system in sc.controllers:
        if system in samples.angle_error:
            end = settle_time(times, samples.angle_error[system])
        else:
            end = pd_end
        out[system] = mode_drift(times, log_ratios(samples.modes[system], ref, x_ref_norm), end,
                                 sc.params.horizon, sc.params.tolerance)
    return out


def _metrics(net: Network, pair: Pair, sc: Scenario, traj: Trajectory,
             left: NDArray[np.complex128]) -> dict[str, ControllerMetrics]:
    prm, dist = sc.model, sc.disturbance
    drifts = _drifts(sc, traj)
    t_end = np.array([traj.times[-1]])
    out = {}
    for system in sc.controllers:
        at_theta_u = system in uncorrected()
        jumps = (angle_jump_variation(dist, prm.theta0, prm.k_p, pair.mu_a, prm.lii, net.axis,
                                      net.dimension) if at_theta_u else np.zeros(net.n))
        if at_theta_u:
            theta_end = uncertain_angle(prm.theta0, dist(t_end)[0], prm.k_p)
        else:
            theta_end = traj.final[traj.layout.slices[(system, "theta")]]
        mrac = system == "mrac"
        out[system] = controller_metrics(traj.final, traj.layout, system, float(traj.times[-1]),
                                         theta_end, pair.theta_f, jumps, left,
                                         sc.params.tolerance, drifts[system],
                                         _tracking(traj) if mrac else None)
    return out


def _tracking(traj: Trajectory) -> tuple[float, int]:
    """MRAC's largest ``|p_i - p_ref_i|`` at the end against its own reference model, relative
    to the formation's RMS distance from the origin, and the agent."""
    lay = traj.layout
    p = positions(traj.final, lay, "mrac")
    ref = traj.final[lay.slices[("mrac", "p_ref")]].reshape(lay.dimension, lay.n).T
    scale = max(float(np.sqrt(np.mean(np.sum(p * p, axis=1)))), 1e-300)
    err = np.linalg.norm(p - ref, axis=1) / scale
    agent = int(np.argmax(err))
    return float(err[agent]), agent


def gain_angles(run: SimulationRun, system: str, times: NDArray[np.float64]
                ) -> NDArray[np.float64]:
    """theta_i(t) each agent uses, shape (len(times), n): the state for DOB/ISC, the uncorrected
    ``theta(0) + d(t) / k_p`` for fixed and MRAC, theta_f for the reference."""
    prm, lay = run.params, run.trajectory.layout
    if system in angle_state():
        states = run.trajectory.states
        idx = np.searchsorted(run.trajectory.times, times)
        return np.asarray(states[lay.slices[(system, "theta")]][:, idx].T)
    if system == "reference":
        return np.full((times.size, lay.n), float(prm.theta_f))
    return np.asarray(uncertain_angle(prm.theta0, run.disturbance(times), prm.k_p))
