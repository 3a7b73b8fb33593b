"""Fixed-step RK4 for the simulated comparison, compiled to native code by numba.

The step of the stacked state (reference + every requested controller, see
:mod:`gtp.analysis.simulation`) is one loop over the agents per RK4 stage
(:mod:`gtp.solvers.rk4_kernel`): linear in nnz(L) + n in time and memory, L in CSR form, no dense
n x n anywhere. numba compiles it with the LLVM shipped inside the llvmlite wheel, so machines
without a C compiler (the container) run the same code; the machine code is cached on disk (see
:data:`gtp.solvers.rk4_kernel.CACHE_DIR`), so only the first run on a machine compiles (a few
seconds). One compiled function serves every design, controller subset and dimension.

Python only loops over the output segments: per segment it evaluates the piecewise-constant
disturbance at the interval midpoints (constant on every interval by construction of the grid:
switching times are grid points) and hands the whole segment to the compiled loop.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from types import FunctionType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix

from gtp.analysis.controllers import REGISTRY
from gtp.analysis.disturbance import Disturbance
from gtp.analysis.simulation import (
    WINDOW_FRACTION,
    Layout,
    ModelParams,
    Segment,
    blocks,
    layout,
)
from gtp.solvers import rk4_kernel as kernel
from gtp.solvers.status import SolverStatus

# Kernel columns of a controller's blocks: the positions and up to three own states in the order
# the registry lists them, then the integrals.
_OWN = (kernel.P, kernel.OWN1, kernel.OWN2, kernel.OWN3)
_QUADRATURES = {"effort": kernel.EFFORT, "gain_variation": kernel.GAIN_VARIATION,
                "error2": kernel.ERROR2, "window2": kernel.WINDOW2}


@dataclass(frozen=True)
class Samples:
    """What the same run recorded at ``times`` (finer than the segments): per system the
    projections ``w_k^H p(t)`` of its positions on the probe rows (the critical modes' left
    eigenvectors, agent-major as :func:`gtp.analysis.pattern.critical_modes` gives them), shape
    (T, k), and per system with an angle state the largest ``|theta_i(t) - theta_f|``, (T,)."""

    times: NDArray[np.float64]
    modes: dict[str, NDArray[np.complex128]]
    angle_error: dict[str, NDArray[np.float64]]


@dataclass(frozen=True)
class Trajectory:
    """States at the segment ends ``times`` (column k is the state at ``times[k]``) and the
    finer ``samples`` of the critical modes taken during the same integration."""

    layout: Layout
    times: NDArray[np.float64]
    states: NDArray[np.float64]
    status: SolverStatus
    steps: int
    samples: Samples | None = None

    @property
    def final(self) -> NDArray[np.float64]:
        return self.states[:, -1]


class _Sampler:
    """Records :class:`Samples` from the state after each chunk of RK4 intervals."""

    def __init__(self, probe: NDArray[np.complex128], lay: Layout, theta_f: float) -> None:
        n, d = lay.n, lay.dimension
        # Positions are stored component-major (d, n); the probe rows are agent-major (n, d).
        self.rows = np.ascontiguousarray(
            probe.reshape(-1, n, d).transpose(0, 2, 1).reshape(-1, d * n).conj())
        self.lay, self.theta_f = lay, theta_f
        self.times: list[float] = []
        self.modes: dict[str, list[NDArray[np.complex128]]] = {s: [] for s in lay.systems}
        self.angles: dict[str, list[float]] = {
            s: [] for s in lay.systems if (s, "theta") in lay.slices}

    def record(self, t: float, x: NDArray[np.float64]) -> None:
        self.times.append(t)
        for system, out in self.modes.items():
            out.append(self.rows @ x[self.lay.slices[(system, "p")]])
        for system, errs in self.angles.items():
            err = np.angle(np.exp(1j * (x[self.lay.slices[(system, "theta")]] - self.theta_f)))
            errs.append(float(np.max(np.abs(err))))

    def result(self) -> Samples:
        return Samples(np.array(self.times), {s: np.array(v) for s, v in self.modes.items()},
                       {s: np.array(v) for s, v in self.angles.items()})


def _blocks(lay: Layout) -> NDArray[np.int64]:
    """Offset of every (controller, block) in the state, one row per registered controller in
    the registry's order, -1 for absent controllers."""
    rows = {name: k for k, name in enumerate(REGISTRY)}
    out = np.full((len(rows), kernel.MAX_ERROR + 1), -1, dtype=np.int64)
    for system in lay.systems[1:]:
        columns = {name: _OWN[k] for k, (name, _) in enumerate(blocks(system))} | _QUADRATURES
        for name, column in columns.items():
            out[rows[system], column] = lay.slices[(system, name)].start
        out[rows[system], kernel.MAX_ERROR] = lay.max_error[system].start
    return out


def _angle_rows(prm: ModelParams, n: int) -> tuple[NDArray[np.int64], list[NDArray[np.float64]]]:
    """Per registered angle controller its kernel row and the first ``vec`` row of its law's
    parameters, with those parameter rows (after :data:`gtp.solvers.rk4_kernel.VEC_ROWS`)."""
    rows: list[tuple[int, int]] = []
    params: list[NDArray[np.float64]] = []
    first = len(kernel.VEC_ROWS)
    for k, (name, entry) in enumerate(REGISTRY.items()):
        if entry.kind == "angle":  # one that does not run reads nothing: zeros
            values = prm.laws.get(name, (np.zeros(n),) * len(entry.parameters))
            rows.append((k, first + len(params)))
            params += values
    return np.array(rows, dtype=np.int64).reshape(-1, 2), params


def _angle_laws() -> list[FunctionType]:
    """The registered angle laws, in the rows' order of :func:`_angle_rows`."""
    return [c.law for c in REGISTRY.values() if isinstance(c.law, FunctionType)]


def _row(kind: str) -> int:
    """The kernel row of the (one) controller of this kind, -1 when none is registered."""
    return next((k for k, c in enumerate(REGISTRY.values()) if c.kind == kind), -1)


def _per_agent(value: Any, n: int) -> NDArray[np.float64]:
    return np.broadcast_to(np.asarray(value, dtype=np.float64), (n,))


def kernel_arguments(prm: ModelParams, lay: Layout) -> tuple[Any, ...]:
    """Everything :func:`gtp.solvers.rk4_kernel.integrate` takes after the time grid."""
    n, d = lay.n, lay.dimension
    lap = csr_matrix(np.asarray(prm.lap, dtype=np.float64))
    lap.eliminate_zeros()
    lap.sort_indices()
    angle, law_params = _angle_rows(prm, n)
    vec = np.ascontiguousarray(np.stack(
        [_per_agent(0.0 if getattr(prm, k) is None else getattr(prm, k), n)
         for k in kernel.VEC_ROWS] + law_params))
    lyap = np.ascontiguousarray(np.asarray(prm.lyap, dtype=np.float64).reshape(-1))
    theta_f = float(prm.theta_f)
    sca = np.zeros(kernel.SCALARS)
    sca[kernel.MU_RE], sca[kernel.MU_IM] = prm.mu_re, prm.mu_im
    sca[kernel.THETA_F], sca[kernel.G_F] = theta_f, prm.g_f
    sca[kernel.NORMALIZED] = float(bool(prm.normalized))
    sca[kernel.SIN_F], sca[kernel.COS_F] = np.sin(theta_f), np.cos(theta_f)
    # 2-D rotates about z with z = 0 (K v = a x v, K^2 = a a^T - I).
    sca[kernel.AXIS:] = np.asarray(prm.axis, dtype=np.float64) if d == 3 else (0.0, 0.0, 1.0)
    ref = lay.slices[("reference", "p")].start
    ref_w2 = lay.slices[("reference", "window2")].start
    return (lap.indptr.astype(np.int64), lap.indices.astype(np.int64), lap.data, vec, lyap, sca,
            _blocks(lay), ref, ref_w2, lay.ode_size, d, angle, _row("mrac"), _row("fixed"))


def simulate(
    prm: ModelParams,
    controllers: tuple[str, ...],
    disturbance: Disturbance,
    segments: list[Segment],
    initial: NDArray[np.float64],
    progress: Callable[[int, int], None] | None = None,
    probe: NDArray[np.complex128] | None = None,
    samples: int = 0,
) -> Trajectory:
    """Integrate every system from ``initial`` over the given segments (see
    :func:`gtp.analysis.simulation.time_grid`); returns the state at ``0`` and each segment end.

    With ``probe`` (rows of length n d, agent-major) the same integration also records
    :class:`Samples` at about ``samples`` + 1 times (each segment cut into equal chunks of
    intervals): O(rows n d) per sample, nothing stored but the projections."""
    lay = layout(controllers, int(np.asarray(prm.lii).size), prm.dimension)
    args = kernel_arguments(prm, lay)
    angle = args[-3]
    step = kernel.compiled(tuple((law, int(system), int(row)) for law, (system, row)
                                 in zip(_angle_laws(), angle, strict=True)))
    window_start = (1.0 - WINDOW_FRACTION) * disturbance.t_sim
    x = np.array(initial, dtype=np.float64)
    states, times = [x.copy()], [0.0]
    status = SolverStatus.OPTIMAL
    sampler = None if probe is None else _Sampler(probe, lay, float(prm.theta_f))
    chunks = max(1, -(-samples // max(len(segments), 1))) if sampler else 1
    if sampler:
        sampler.record(0.0, x)
    for k, seg in enumerate(segments):
        mid = seg.t0 + 0.5 * seg.h
        d_pc = np.ascontiguousarray(disturbance.piecewise(mid))
        window = (mid >= window_start).astype(np.float64)
        t0 = np.ascontiguousarray(seg.t0, dtype=np.float64)
        h = np.ascontiguousarray(seg.h, dtype=np.float64)
        cuts = np.linspace(0, t0.size, chunks + 1).round().astype(int)
        for a, b in itertools.pairwise(cuts):
            if b > a:
                step(x, t0[a:b], h[a:b], d_pc[a:b], window[a:b], *args)
                if sampler and h[a:b].any():
                    sampler.record(float(t0[b - 1] + h[b - 1]), x)
        states.append(x.copy())
        times.append(float(seg.t0[-1] + seg.h[-1]))
        if not np.all(np.isfinite(x)):
            status = SolverStatus.FAILED
            break
        if progress is not None:
            progress(k + 1, len(segments))
    steps = int(sum(np.count_nonzero(s.h) for s in segments))
    return Trajectory(lay, np.array(times), np.array(states).T, status, steps,
                      sampler.result() if sampler else None)
