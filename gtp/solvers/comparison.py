"""The simulated controller comparison (SPEC section 5): integrate, then measure.

:func:`simulate_comparison` takes a network, a feasible pair and
:class:`gtp.analysis.scenario.SimulationParameters`, integrates the reference and every
controller together (:func:`gtp.solvers.integrator.simulate`) and returns the metrics of each
against the reference, with the trajectory for figures.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.disturbance import Disturbance
from gtp.analysis.errors import SolverFailure
from gtp.analysis.metrics import ControllerMetrics, angle_jump_variation, controller_metrics
from gtp.analysis.network import Network
from gtp.analysis.pattern import Pair, critical_modes
from gtp.analysis.scenario import Scenario, SimulationParameters, assemble
from gtp.analysis.simulation import ModelParams, initial_state, layout, time_grid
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


def simulate_comparison(net: Network, pair: Pair, params: SimulationParameters,
                        x0: NDArray[np.float64] | None = None,
                        segments: int = DEFAULT_SEGMENTS,
                        progress: Progress | None = None) -> SimulationRun:
    """Integrate the reference and ``params.controllers`` on ``net`` at ``pair``, sampled at
    ``segments`` + 1 equally spaced times; metrics of each controller against the reference.

    ``x0`` (n x dimension) defaults as :func:`gtp.analysis.scenario.initial_positions` says.
    SolverFailure when the state stops being finite.
    """
    sc = assemble(net, pair, params, x0)
    lay = layout(sc.controllers, net.n, net.dimension)
    grid = time_grid(params.t_sim, params.dt, sc.disturbance.switch_times(), segments)
    traj = simulate(sc.model, sc.controllers, sc.disturbance, grid,
                    initial_state(sc.model, lay, sc.x0), progress)
    if not np.all(np.isfinite(traj.states)):
        last = float(traj.times[-1])
        raise SolverFailure("simulation", f"the state became non-finite before t = {last:g} s")
    return SimulationRun(pair, sc.model, sc.disturbance, traj, _metrics(net, pair, sc, traj),
                         sc.not_applicable, sc.positions_source, sc.stable_dt)


def _metrics(net: Network, pair: Pair, sc: Scenario, traj: Trajectory
             ) -> dict[str, ControllerMetrics]:
    prm, dist = sc.model, sc.disturbance
    left = critical_modes(net.laplacian, pair, net.axis, net.dimension).left
    t_end = np.array([traj.times[-1]])
    out = {}
    for system in sc.controllers:
        uncorrected = system in ("fixed", "mrac")
        jumps = (angle_jump_variation(dist, prm.theta0, prm.k_p, pair.mu_a, prm.lii, net.axis,
                                      net.dimension) if uncorrected else np.zeros(net.n))
        if uncorrected:
            theta_end = prm.theta0 + dist(t_end)[0] / prm.k_p
        else:
            theta_end = traj.final[traj.layout.slices[(system, "theta")]]
        out[system] = controller_metrics(traj.final, traj.layout, system, float(traj.times[-1]),
                                         theta_end, pair.theta_f, jumps, left,
                                         sc.params.tolerance)
    return out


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
