"""Fixed-step RK4 for the simulated comparison, rolled by CasADi (no Python in the step loop).

The RK4 step of the stacked state (reference + every requested controller, see
:mod:`gtp.analysis.simulation`) is one SX Function whose numbers (Laplacian nonzeros, gains, ...)
are inputs, so it is built once per problem shape and cached. ``Function.fold`` rolls it over one
output segment inside CasADi's virtual machine; Python only loops over the (few) segments. The
parameters ride along in the fold's accumulator rather than as a repeated input, so nothing of
size steps x parameters is ever allocated. Piecewise-constant inputs are constant on every
interval by construction of the grid (switching times are grid points).

Long runs of small networks use the step compiled to C (``gcc -O1``, about 5 s once for the
paper's n = 5, then cached on disk under ``$XDG_CACHE_HOME/gtp/casadi`` keyed by a hash of the
generated code): about 5x faster per step than the virtual machine. Short runs, large networks
and machines without a C compiler use the virtual machine (a cached library is always used).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from gtp.analysis.disturbance import Disturbance
from gtp.analysis.simulation import (
    WINDOW_FRACTION,
    Layout,
    ModelParams,
    Segment,
    flatten,
    layout,
    position_errors,
    rhs,
)
from gtp.solvers.status import SolverStatus

MAX_FOLD = 500  # steps per fold call: building a fold costs superlinearly beyond ~500
COMPILE_WORK = 1.5e9  # instructions x steps above which compiling (~5 s) pays off in "auto"
# gcc time grows faster than the code: n = 100 (4.5e5 instructions) takes minutes and runs only
# ~1.5x faster than the virtual machine, so "auto" compiles small problems only.
COMPILE_MAX_INSTRUCTIONS = 150_000
CompileMode = Literal["auto", "always", "never"]
_VECTORS = ("lii", "k_p", "k_v", "h_p", "h_v", "m", "phi", "gamma_p", "gamma_v", "theta0",
            "omega0", "delta", "freq")
_SCALARS = ("mu_re", "mu_im", "theta_f", "g_f")


@dataclass(frozen=True)
class Shape:
    """Everything the compiled step depends on besides numbers."""

    n: int
    dimension: int
    controllers: tuple[str, ...]
    boundary_layer: bool
    normalized: bool
    rows: tuple[int, ...]  # Laplacian sparsity (CCS row indices and column starts)
    colind: tuple[int, ...]


@dataclass(frozen=True)
class Trajectory:
    """States at the segment ends ``times`` (column k is the state at ``times[k]``)."""

    layout: Layout
    times: NDArray[np.float64]
    states: NDArray[np.float64]
    status: SolverStatus
    steps: int
    compiled: bool

    @property
    def final(self) -> NDArray[np.float64]:
        return self.states[:, -1]


def _lap_sparsity(lap: NDArray[np.float64]) -> ca.Sparsity:
    return ca.sparsify(ca.DM(lap)).sparsity()


def _symbolic(shape: Shape) -> tuple[ModelParams, ca.SX]:
    """A ModelParams of SX symbols and their concatenation, in :func:`_values` order."""
    n, d = shape.n, shape.dimension
    sp = ca.Sparsity(n, n, list(shape.colind), list(shape.rows))
    lap_nz = ca.SX.sym("lap", sp.nnz())
    lap = ca.SX(sp, lap_nz)
    parts: list[ca.SX] = [lap_nz]
    values: dict[str, Any] = {"lap": lap}
    axis = ca.SX.sym("axis", 3)
    parts.append(axis)
    values["axis"] = [axis[k] for k in range(3)]
    for name in _SCALARS:
        values[name] = ca.SX.sym(name)
        parts.append(values[name])
    for name in _VECTORS:
        if name == "phi" and not shape.boundary_layer:
            values[name] = None
            continue
        values[name] = ca.SX.sym(name, n)
        parts.append(values[name])
    lyap = ca.SX.sym("lyap", d * d * n)
    parts.append(lyap)
    values["lyap"] = [[lyap[(r * d + c) * n:(r * d + c + 1) * n] for c in range(d)]
                      for r in range(d)]
    prm = ModelParams(normalized=shape.normalized, dimension=d, **values)
    return prm, ca.vertcat(*parts)


def _values(prm: ModelParams) -> NDArray[np.float64]:
    """Numeric parameter vector matching :func:`_symbolic`."""
    parts = [np.asarray(ca.sparsify(ca.DM(prm.lap)).nonzeros(), dtype=np.float64)]
    axis = np.zeros(3) if prm.dimension == 2 else np.asarray(prm.axis, dtype=np.float64)
    parts.append(axis)
    parts += [np.atleast_1d(np.float64(getattr(prm, k))) for k in _SCALARS]
    parts += [np.asarray(getattr(prm, k), dtype=np.float64)
              for k in _VECTORS if getattr(prm, k) is not None]
    parts.append(np.asarray(prm.lyap, dtype=np.float64).reshape(-1))
    return np.concatenate(parts)


def _shape_of(prm: ModelParams, controllers: tuple[str, ...]) -> Shape:
    sp = _lap_sparsity(np.asarray(prm.lap, dtype=np.float64))
    return Shape(int(np.asarray(prm.lii).size), prm.dimension, controllers,
                 prm.phi is not None, prm.normalized, tuple(sp.row()), tuple(sp.colind()))


@lru_cache(maxsize=16)
def _step(shape: Shape) -> tuple[ca.Function, int]:
    """One RK4 step ``(x|p, t0, h, d_pc, window) -> x|p`` (params appended to the state)."""
    prm, pvec = _symbolic(shape)
    lay = layout(shape.controllers, shape.n, shape.dimension)
    x = ca.SX.sym("x", lay.size)
    t0, h, win = ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("window")
    d_pc = ca.SX.sym("d_pc", shape.n)

    def f(state: ca.SX, t: ca.SX) -> ca.SX:
        full = ca.vertcat(state, ca.SX.zeros(lay.size - lay.ode_size))
        rate: ca.SX = ca.vertcat(*flatten(rhs(full, t, d_pc, win, prm, lay, ca), lay))
        return rate

    xo = x[:lay.ode_size]
    k1 = f(xo, t0)
    k2 = f(xo + h / 2 * k1, t0 + h / 2)
    k3 = f(xo + h / 2 * k2, t0 + h / 2)
    k4 = f(xo + h * k3, t0 + h)
    x_new = xo + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    full_new = ca.vertcat(x_new, x[lay.ode_size:])
    maxima = [ca.fmax(x[sl], position_errors(full_new, lay, system, ca))
              for system, sl in lay.max_error.items()]
    acc = ca.cse(ca.vertcat(x_new, *maxima, pvec))  # shared sin/cos across RK4 stages
    fn = ca.Function("rk4_step", [ca.vertcat(x, pvec), t0, h, d_pc, win], [acc])
    return fn, int(pvec.numel())


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gtp" / "casadi"


@lru_cache(maxsize=16)
def _library_path(shape: Shape) -> tuple[Path, str]:
    """Where the compiled step of ``shape`` lives (keyed by its generated code) and that code."""
    fn = _step(shape)[0]
    gen = ca.CodeGenerator(f"{fn.name()}.c")
    gen.add(fn)
    code: str = gen.dump()
    key = hashlib.sha256((str(ca.CasadiMeta.version()) + code).encode()).hexdigest()[:24]
    return _cache_dir() / f"rk4_{key}.so", code


def _build_library(path: Path, code: str) -> bool:
    """gcc the generated code into ``path`` (atomic rename: concurrent builds are harmless)."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        source, lib = Path(tmp) / "step.c", Path(tmp) / "step.so"
        source.write_text(code)
        done = subprocess.run([compiler, "-O1", "-shared", "-fPIC", str(source), "-o", str(lib),
                               "-lm"], capture_output=True, check=False)
        if done.returncode != 0:
            return False
        os.replace(lib, path)
    return True


@lru_cache(maxsize=16)
def _kernel(shape: Shape, compiled: bool) -> ca.Function:
    """The step, compiled (when asked and possible) or as an SX virtual-machine function."""
    fn = _step(shape)[0]
    if not compiled:
        return fn
    path, code = _library_path(shape)
    if path.exists() or _build_library(path, code):
        return ca.external(fn.name(), str(path))
    return fn


def _use_compiled(shape: Shape, steps: int, mode: CompileMode) -> bool:
    if mode != "auto":
        return mode == "always"
    fn = _step(shape)[0]
    if _library_path(shape)[0].exists():
        return True
    worth = fn.n_instructions() * steps >= COMPILE_WORK
    return worth and fn.n_instructions() <= COMPILE_MAX_INSTRUCTIONS


@lru_cache(maxsize=32)
def _segment(shape: Shape, steps: int, compiled: bool) -> ca.Function:
    """``steps`` RK4 steps folded into one call."""
    return _kernel(shape, compiled).fold(steps)


def simulate(
    prm: ModelParams,
    controllers: tuple[str, ...],
    disturbance: Disturbance,
    segments: list[Segment],
    initial: NDArray[np.float64],
    progress: Callable[[int, int], None] | None = None,
    compile_mode: CompileMode = "auto",
) -> Trajectory:
    """Integrate every system from ``initial`` over the given segments (see
    :func:`gtp.analysis.simulation.time_grid`); returns the state at ``0`` and each segment end."""
    shape = _shape_of(prm, controllers)
    lay = layout(controllers, shape.n, shape.dimension)
    width = segments[0].h.size
    n_chunks = -(-width // MAX_FOLD)
    chunk = -(-width // n_chunks)  # pads each segment by fewer than n_chunks empty steps
    compiled = _use_compiled(shape, width * len(segments), compile_mode)
    fold = _segment(shape, chunk, compiled)
    window_start = (1.0 - WINDOW_FRACTION) * disturbance.t_sim
    acc = np.concatenate([initial, _values(prm)])
    states, times = [initial], [0.0]
    status = SolverStatus.OPTIMAL
    for k, seg in enumerate(segments):
        pad = n_chunks * chunk - width
        t0 = np.concatenate([seg.t0, np.full(pad, seg.t0[-1] + seg.h[-1])])
        h = np.concatenate([seg.h, np.zeros(pad)])
        mid = t0 + 0.5 * h
        d_pc = disturbance.piecewise(mid).T
        window = (mid >= window_start).astype(np.float64)
        for c in range(n_chunks):
            part = slice(c * chunk, (c + 1) * chunk)
            out = fold(acc, t0[None, part], h[None, part], d_pc[:, part], window[None, part])
            acc = np.asarray(out, dtype=np.float64).reshape(-1)
        states.append(acc[:lay.size].copy())
        times.append(float(seg.t0[-1] + seg.h[-1]))
        if not np.all(np.isfinite(acc[:lay.size])):
            status = SolverStatus.FAILED
            break
        if progress is not None:
            progress(k + 1, len(segments))
    steps = int(sum(np.count_nonzero(s.h) for s in segments))
    return Trajectory(lay, np.array(times), np.array(states).T, status, steps, compiled)

