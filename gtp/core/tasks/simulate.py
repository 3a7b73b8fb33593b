"""The `simulate` task: DOB, ISC, MRAC and fixed gains against the reference (SPEC section 5)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.controllers import names
from gtp.analysis.metrics import Metrics, relative_efforts
from gtp.core.fields import SIMULATION_FIELDS, document_fields
from gtp.core.schemas.simulation import (
    ControllerOut,
    MetricsOut,
    ModeSeriesOut,
    NotApplicableOut,
    RunInfo,
    SimulateResponse,
)
from gtp.core.tasks.context import DesignContext
from gtp.solvers.comparison import DEFAULT_SEGMENTS, Progress, SimulationRun, simulate_comparison


def run_simulation(ctx: DesignContext, segments: int, progress: Progress | None = None
                   ) -> SimulationRun:
    """The design's comparison (:func:`gtp.solvers.comparison.simulate_comparison`) over
    ``segments`` output segments; errors name the document's fields."""
    design = ctx.design
    params = design.simulation.parameters(design.uncertainty.tolerance,
                                           design.uncertainty.horizon)
    with document_fields(SIMULATION_FIELDS):
        return simulate_comparison(ctx.network, ctx.pair(), params, design.positions(),
                                   segments, progress)


def _metrics_out(m: Metrics, relative: float) -> MetricsOut:
    drift = m.drift
    assert drift is not None  # simulate_comparison measures it for every controller
    return MetricsOut(
        control_effort=m.control_effort, relative_effort=relative,
        gain_variation=m.gain_variation, max_error=m.max_error, rms_error=m.rms_error,
        theta_error_final=m.theta_error_final, radius_ratio=m.radius_ratio,
        mode_amplitude_ratio=[np.nan if r is None else r for r in m.mode_amplitude_ratio],
        kept=m.kept, drift=drift.drift, drift_limit=drift.limit,
        transient_end=drift.transient_end,
        rescale=[np.nan if r is None else r for r in drift.rescale], holds=drift.holds,
        holds_reason=m.holds_reason,
    )


def _series(run: SimulationRun) -> dict[str, NDArray[np.float64]]:
    traj, lay = run.trajectory, run.trajectory.layout
    d, n = lay.dimension, lay.n
    out = {"t": traj.times.copy()}
    for system in lay.systems:
        block = traj.states[lay.slices[(system, "p")]]  # (d n, T), component-major
        out[system] = np.ascontiguousarray(block.reshape(d, n, -1).transpose(2, 1, 0))
    return out


def _modes(run: SimulationRun) -> ModeSeriesOut:
    drifts = {name: m.overall.drift for name, m in run.metrics.items()}
    first = next(iter(drifts.values()), None)
    times = first.times if first is not None else np.zeros(0)
    return ModeSeriesOut(
        t=times, window_start=first.window_start if first is not None else 0.0,
        log_ratio={k: d.log_ratio for k, d in drifts.items() if d is not None},
        slopes={k: [np.nan if v is None else v for v in d.slopes]
                for k, d in drifts.items() if d is not None},
        fit={k: [None if f is None else list(f) for f in d.fit]
             for k, d in drifts.items() if d is not None})


def response(ctx: DesignContext, run: SimulationRun, with_series: bool) -> SimulateResponse:
    overall = relative_efforts({k: m.overall.control_effort for k, m in run.metrics.items()})
    agent0 = relative_efforts({k: m.agent0.control_effort for k, m in run.metrics.items()})
    results: dict[str, ControllerOut | NotApplicableOut] = {}
    for name in (c for c in names() if c in ctx.design.simulation.controllers):
        if name in run.not_applicable:
            results[name] = NotApplicableOut(reason=run.not_applicable[name])
            continue
        m = run.metrics[name]
        results[name] = ControllerOut(
            **dict(_metrics_out(m.overall, overall[name])),
            agent0=_metrics_out(m.agent0, agent0[name]),
        )
    sim = ctx.design.simulation
    info = RunInfo(
        pair=run.pair.index, t_sim=sim.t_sim, dt=sim.dt, steps=run.trajectory.steps,
        seed=sim.seed,
        initial_positions=run.positions_source, tolerance=ctx.design.uncertainty.tolerance,
        horizon=ctx.design.uncertainty.horizon, axis=ctx.network.axis.tolist(),
        mrac_stable_dt=run.stable_dt,
    )
    return SimulateResponse(controllers=results, series=_series(run) if with_series else None,
                            modes=_modes(run) if with_series else None, info=info)


def run(ctx: DesignContext, series: int | None = None, progress: Progress | None = None
        ) -> SimulateResponse:
    """Metrics of every requested controller; with ``series`` K (or ``simulation.series``) also
    the positions at K + 1 equally spaced times."""
    k = series if series is not None else ctx.design.simulation.series
    sim_run = run_simulation(ctx, k or DEFAULT_SEGMENTS, progress)
    return response(ctx, sim_run, with_series=k is not None)
