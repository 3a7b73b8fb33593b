"""The compiled RK4 engine: the model's formulas, the matrix exponential, exact switching, seeds."""

from __future__ import annotations

import json
from types import FunctionType
from typing import Any

import numpy as np
import pytest
from scipy.linalg import expm

from gtp.analysis.simulation import time_grid
from gtp.core.loading import validate_design
from gtp.core.tasks.context import DesignContext
from gtp.core.tasks.simulate import run_simulation
from gtp.solvers.comparison import SimulationRun
from gtp.solvers.integrator import simulate
from gtp.solvers.status import SolverStatus
from tests.helpers import PAPER_JSON
from tests.solvers.numpy_model import numpy_rk4


def _run(segments: int, **simulation: Any) -> SimulationRun:
    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = simulation
    return run_simulation(DesignContext(validate_design(doc)), segments)


def _positions(run: SimulationRun, system: str) -> np.ndarray:
    lay = run.trajectory.layout
    return np.asarray(run.trajectory.states[lay.slices[(system, "p")]])


def test_reference_matches_matrix_exponential() -> None:
    """theta = theta_f: x(t) = expm(A(theta_f) t) x(0); RK4 at dt = 1e-3 to 1e-8 after 100 s."""
    run = _run(10, t_sim=100.0, dt=1e-3, controllers=[])
    assert run.trajectory.status is SolverStatus.OPTIMAL
    assert run.trajectory.steps == 100_000
    doc = json.loads(PAPER_JSON.read_text())
    ctx = DesignContext(validate_design(doc))
    pair = ctx.pair()
    a = ctx.network.system_matrix(np.full(5, pair.theta_f), np.full(5, pair.g_f))
    x0 = np.array(doc["initial_positions"], dtype=float).reshape(-1)  # agent-major
    ours = _positions(run, "reference").reshape(3, 5, -1).transpose(1, 0, 2).reshape(15, -1)
    for k, t in enumerate(run.trajectory.times):
        assert np.max(np.abs(ours[:, k] - expm(a * t) @ x0)) <= 1e-8


def test_time_grid_refines_at_switches_and_pads() -> None:
    segments = time_grid(1.0, 0.1, np.array([0.25, 0.3, 0.7000000000001]), 3)
    widths = {s.h.size for s in segments}
    assert len(widths) == 1
    t0 = np.concatenate([s.t0 for s in segments])
    h = np.concatenate([s.h for s in segments])
    assert h.sum() == pytest.approx(1.0, abs=1e-15)
    starts = t0[h > 0]
    assert np.any(np.isclose(starts, 0.25, atol=0, rtol=1e-15))
    assert np.any(np.isclose(starts, 0.8, atol=1e-15))  # the metric window start (last 20 %)
    assert not np.any(np.isclose(starts, 0.7000000000001, atol=1e-15, rtol=0)
                      & ~np.isclose(starts, 0.7, atol=1e-16))  # snapped onto the grid point 0.7
    ends = [s.t0[-1] + s.h[-1] for s in segments]
    assert ends == pytest.approx([1 / 3, 2 / 3, 1.0], abs=1e-15)


def test_off_grid_step_is_integrated_exactly() -> None:
    """A step at t = 0.2954 s (off the 1e-3 grid, on the 2e-4 grid): both runs agree to RK4
    accuracy; moving the step to the nearest grid point instead changes the answer by ~1e-5."""
    quiet = {"t_sim": 1.0, "controllers": ["fixed"], "delta": 0.0, "noise_std": 0.0,
             "step_sizes": 2.0}
    coarse = _run(1, dt=1e-3, step_times=29.54, **quiet)
    fine = _run(1, dt=2e-4, step_times=29.54, **quiet)
    snapped = _run(1, dt=1e-3, step_times=29.5, **quiet)
    diff = np.abs(_positions(coarse, "fixed")[:, -1] - _positions(fine, "fixed")[:, -1]).max()
    moved = np.abs(_positions(coarse, "fixed")[:, -1] - _positions(snapped, "fixed")[:, -1]).max()
    assert diff < 1e-9
    assert moved > 1e3 * diff


def test_same_seed_identical_and_seed_matters() -> None:
    a = _run(5, t_sim=1.0, controllers=["dob", "fixed"], seed=7)
    b = _run(5, t_sim=1.0, controllers=["dob", "fixed"], seed=7)
    c = _run(5, t_sim=1.0, controllers=["dob", "fixed"], seed=8)
    assert np.array_equal(a.trajectory.states, b.trajectory.states)
    assert not np.array_equal(a.trajectory.states, c.trajectory.states)


def test_noise_response_independent_of_dt() -> None:
    """Pure held noise (no sine, no step): the DOB effort and the fixed-gain drift are the same
    at dt = 1e-3 and 2.5e-4, because the noise lives on its own 100 Hz clock."""
    noise_only = {"t_sim": 3.0, "controllers": ["dob", "fixed"], "delta": 0.0,
                  "step_sizes": 0.0, "noise_std": 0.05}
    coarse = _run(1, dt=1e-3, **noise_only)
    fine = _run(1, dt=2.5e-4, **noise_only)
    for system in ("dob", "fixed"):
        assert coarse.metrics[system].overall.max_error == pytest.approx(
            fine.metrics[system].overall.max_error, rel=1e-3)
    assert coarse.metrics["dob"].overall.control_effort == pytest.approx(
        fine.metrics["dob"].overall.control_effort, rel=1e-3)


VARIANTS: list[tuple[str, dict[str, Any], int]] = [
    ("3-D, all controllers", {}, 3),
    ("2-D, boundary layer, raw MRAC", {"phi": 0.05, "normalized": False}, 2),
    ("3-D, steps at t = 0, strong noise", {"step_times": 0.0, "noise_std": 0.3, "h_p": 2.0}, 3),
]


@pytest.mark.parametrize(("name", "simulation", "dimension"), VARIANTS,
                         ids=[v[0] for v in VARIANTS])
def test_compiled_loop_equals_the_model_formulas(name: str, simulation: dict[str, Any],
                                                 dimension: int) -> None:
    """Every block of every system after 60 steps (a noise switch and the metric window inside)
    equals a numpy RK4 of :func:`rhs` to round-off."""
    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 0.06, "dt": 1e-3, "noise_rate": 50.0, **simulation}
    if dimension == 2:
        doc["dimension"] = 2
        doc["initial_positions"] = [row[:2] for row in doc["initial_positions"]]
    run = run_simulation(DesignContext(validate_design(doc)), 2)
    segments = time_grid(0.06, 1e-3, run.disturbance.switch_times(), 2)
    expected = numpy_rk4(run, segments)
    got = run.trajectory.final
    assert np.max(np.abs(got - expected)) <= 1e-12 * max(1.0, float(np.abs(expected).max()))


def test_progress_is_reported_per_segment() -> None:
    run = _run(1, t_sim=0.2, dt=1e-3, controllers=["dob"])
    seen: list[tuple[int, int]] = []
    segments = time_grid(0.2, 1e-3, run.disturbance.switch_times(), 4)
    x_init = run.trajectory.states[:, 0]
    simulate(run.params, ("dob",), run.disturbance, segments, x_init, progress=lambda *a:
             seen.append(a))
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]


def test_mode_samples_come_from_the_same_integration() -> None:
    """Sampling cuts the segments into chunks without changing a bit of the states; the samples
    are w_k^H p(t) of that run (the last one is the final state's projection) and the angle
    errors of the systems with an angle state."""
    run = _run(1, t_sim=2.0, dt=1e-3, controllers=["dob", "fixed"])
    segments = time_grid(2.0, 1e-3, run.disturbance.switch_times(), 4)
    x_init = run.trajectory.states[:, 0]
    plain = simulate(run.params, ("dob", "fixed"), run.disturbance, segments, x_init)
    probe = np.array([[1.0 + 2.0j] * 15, np.arange(15.0) + 0j])
    sampled = simulate(run.params, ("dob", "fixed"), run.disturbance, segments, x_init,
                       probe=probe, samples=40)
    assert np.array_equal(plain.states, sampled.states) and plain.samples is None
    samples = sampled.samples
    assert samples is not None and samples.times.size == 41
    assert samples.times[0] == 0.0 and samples.times[-1] == pytest.approx(2.0)
    assert np.all(np.diff(samples.times) > 0)
    lay = sampled.layout
    for system in ("reference", "dob", "fixed"):
        p = sampled.final[lay.slices[(system, "p")]].reshape(3, 5).T.reshape(-1)  # agent-major
        assert np.allclose(samples.modes[system][-1], probe.conj() @ p, rtol=1e-13)
    assert set(samples.angle_error) == {"dob"}
    theta = sampled.final[lay.slices[("dob", "theta")]]
    assert samples.angle_error["dob"][-1] == pytest.approx(
        np.max(np.abs(theta - run.params.theta_f)))
    # The metrics' ln r_k(t) ends at the end-state ratios `kept` is judged on.
    for system in ("dob", "fixed"):
        m = run.metrics[system].overall
        assert m.drift is not None
        assert np.allclose(np.exp(m.drift.log_ratio[-1]), np.array(m.mode_amplitude_ratio, float),
                           rtol=1e-9)


def test_the_kernel_compiles_the_laws_of_the_analysis_layer() -> None:
    """One source per law: the kernel's PD, theta_u and MRAC normaliser are the functions of
    gtp.analysis.controllers and its g(theta) that of gtp.analysis.network (compiled); the angle
    laws it calls are the registry's (DOB, ISC), compiled with the laws they call; its disk
    cache is keyed by their source, so an edited law is recompiled rather than served from an
    older cache."""
    from gtp.analysis import controllers, network
    from gtp.solvers import rk4_kernel

    compiled = {"pd_law": controllers, "uncertain_angle": controllers,
                "mrac_normalizer": controllers, "gain": network}
    for name, module in compiled.items():
        source = getattr(module, "gain_from_sin_cos" if name == "gain" else name)
        assert getattr(rk4_kernel, f"_{name}").py_func is source
    callees = {"dob": ("dob_law",), "isc": ("sliding_surface", "isc_law")}
    for name, called in callees.items():
        law = controllers.REGISTRY[name].law
        assert isinstance(law, FunctionType)
        kernel_law = rk4_kernel.compile_law(law)
        assert kernel_law.py_func.__code__ is law.__code__
        for callee in called:
            inner = kernel_law.py_func.__globals__[callee]
            assert inner.py_func.__code__ is getattr(controllers, callee).__code__
    if rk4_kernel.CACHE_DIR:
        assert rk4_kernel.CACHE_DIR.endswith(f"laws-{rk4_kernel._laws_version()}")
        # The loop is cached per registry, in a folder named by its laws' sources and rows.
        step = rk4_kernel.compiled(((controllers.dob_step, 0, 8),))
        assert step.stats.cache_path.startswith(rk4_kernel.CACHE_DIR + "/registry-")
        other = rk4_kernel.compiled(((controllers.isc_step, 0, 8),))
        assert other.stats.cache_path != step.stats.cache_path
