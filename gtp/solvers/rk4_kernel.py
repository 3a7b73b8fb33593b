"""The RK4 loop of the simulated comparison, compiled by numba (LLVM inside the llvmlite wheel, so
no system C compiler is needed) and cached on disk.

One loop over the agents per RK4 stage evaluates the reference and every requested controller,
scalar by scalar: a CSR row of L per position block, the agent's sin/cos, a few states. The
per-agent laws (PD, the uncorrected angle, MRAC's normaliser) are the functions of
:mod:`gtp.analysis.controllers`, and the gain ``g(theta)`` that of :mod:`gtp.analysis.network`,
compiled in here (inlined); the angle laws of the registry (DOB, ISC and any registered one) are
inlined into the loop that :func:`compiled` builds and caches per registry. This module holds
the rest of the model: the formation dynamics, the reference model and the MRAC adaptation, the
integrals.
tests/solvers/numpy_model.py is the plain-numpy oracle it is tested against. Cost and memory are
linear in nnz(L) + n.
The time-only terms (the sine disturbance, the uncorrected angle theta_u and its sin/cos) are
computed once per stage time and shared by the systems (and by stages 2 and 3, which share t).

Block offsets come from the state :class:`~gtp.analysis.simulation.Layout` as ``blocks[row]``
(one row per registered controller, in the registry's order; -1 when absent) with the columns
below, so one compiled function serves every controller subset, dimension and size.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
import tempfile
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

from gtp.analysis import controllers as laws
from gtp.analysis import network

# Columns of ``blocks``: positions, three own states, the four running integrals, the maxima.
P, OWN1, OWN2, OWN3, EFFORT, GAIN_VARIATION, ERROR2, WINDOW2, MAX_ERROR = range(9)
# Rows of ``vec`` (one value per agent) the kernel reads; the angle laws' parameters follow.
VEC_ROWS = ("lii", "k_p", "k_v", "gamma_p", "gamma_v", "theta0", "delta", "freq")
LII, KP, KV, GAMMA_P, GAMMA_V, THETA0, DELTA, FREQ = range(8)
# Entries of ``sca``: the rotation axis takes three (z in 2-D).
MU_RE, MU_IM, THETA_F, G_F, NORMALIZED, SIN_F, COS_F, AXIS = range(8)
SCALARS = AXIS + 3
# Rows of the per-stage-time terms.
D_T, D_RATE, SIN_U, COS_U, RATE_U = range(5)


def _laws_version() -> str:
    """Digest of the compiled-in functions' source (:data:`COMPILED_IN`): numba's cache only
    watches the file of the cached function, so machine code compiled from an older law must not
    be reused; edits elsewhere in those modules keep the cache."""
    source = "".join(inspect.getsource(f) for f in COMPILED_IN)
    return hashlib.sha256(source.encode()).hexdigest()[:16]


def _cache_dir() -> str:
    """A directory this process can write, one per version of the laws: below
    ``NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/gtp/numba`` (``~/.cache``), else the
    temporary directory (a read-only home, as in the container); empty when none is writable
    (then nothing is cached)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return str(Path(os.environ["NUMBA_CACHE_DIR"]) / f"laws-{_laws_version()}")
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    for root in (Path(base) / "gtp", Path(tempfile.gettempdir()) / f"gtp-{os.getuid()}"):
        folder = root / "numba" / f"laws-{_laws_version()}"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tempfile.TemporaryFile(dir=folder).close()
        except OSError:
            continue
        return str(folder)
    return ""


# The functions of gtp.analysis compiled into the loop (inlined below).
COMPILED_IN = (laws.pd_law, laws.uncertain_angle, laws.mrac_normalizer,
               network.gain_from_sin_cos)
CACHE_DIR = _cache_dir()
numba.config.CACHE_DIR = CACHE_DIR  # type: ignore[attr-defined]  # read at decoration
_jit = numba.njit(cache=bool(CACHE_DIR), error_model="numpy", nogil=True)
_inline = numba.njit(cache=bool(CACHE_DIR), error_model="numpy", nogil=True, inline="always")
# Inlined and never cached on its own: what depends on the registry's laws, which lives only in
# the machine code of the loop compiled() caches per registry.
_inline_here = numba.njit(error_model="numpy", nogil=True, inline="always")
# The laws of gtp.analysis.controllers, compiled for one agent's floats.
_Scalar = Callable[..., float]
_pd_law: _Scalar = _inline(laws.pd_law)
_uncertain_angle: _Scalar = _inline(laws.uncertain_angle)
_mrac_normalizer: _Scalar = _inline(laws.mrac_normalizer)
_gain: _Scalar = _inline(network.gain_from_sin_cos)  # g = Re(mu_a e^{i theta}), eq. 16b


def _callees(fn: types.FunctionType) -> list[types.FunctionType]:
    """The plain functions ``fn`` calls by a global name (numba compiles them with it)."""
    found = [fn.__globals__.get(name) for name in fn.__code__.co_names]
    return [f for f in found if isinstance(f, types.FunctionType)]


def _source_digest(fn: types.FunctionType) -> str:
    """Digest of ``fn``'s source and its callees', recursively (what its machine code is from)."""
    parts = [inspect.getsource(fn), *(_source_digest(f) for f in _callees(fn))]
    return hashlib.sha256("".join(parts).encode()).hexdigest()[:16]


def _with_globals(fn: Callable[..., Any], suffix: str = "", **names: Any) -> types.FunctionType:
    """A copy of ``fn`` that sees ``names`` among its globals (numba freezes them in), named
    ``fn``'s name + ``suffix``. Copies compiled for different registries need different names:
    numba mangles a symbol from the qualified name and a per-process counter, so two copies
    loaded from caches written by two processes can carry the same symbol, and the JIT linker
    then binds one registry's loop to the other's machine code (a crash or wrong numbers)."""
    assert isinstance(fn, types.FunctionType)
    copy = types.FunctionType(fn.__code__, {**fn.__globals__, **names}, fn.__name__ + suffix,
                              fn.__defaults__, fn.__closure__)
    copy.__qualname__ = fn.__qualname__ + suffix
    return copy


@functools.cache
def compile_law(law: types.FunctionType) -> Any:
    """An angle law for one agent's floats, inlined where it is called, with every plain
    function it calls compiled too: a law of gtp.analysis compiles as written while staying
    plain Python in its own module. Not cached on its own: it lives in the loop's machine code."""
    callees = {f.__name__: compile_law(f) for f in _callees(law)}
    return _inline_here(_with_globals(law, **callees))


@_jit
def _time_terms(t: float, dpc: np.ndarray, k: int, vec: np.ndarray, uncorrected: bool,
                out: np.ndarray) -> None:
    """``d_i(t)`` (eq. 49), its smooth rate, and ``theta_u = theta(0) + d / k_p`` with its
    sin, cos and rate (SPEC section 5) for every agent; ``dpc[k]`` is the piecewise part."""
    for i in range(vec.shape[1]):
        arg = vec[FREQ, i] * t
        d_t = vec[DELTA, i] * np.sin(arg) + dpc[k, i]
        rate = vec[DELTA, i] * vec[FREQ, i] * np.cos(arg)
        out[D_T, i] = d_t
        out[D_RATE, i] = rate
        if uncorrected:
            theta_u = _uncertain_angle(vec[THETA0, i], d_t, vec[KP, i])
            out[SIN_U, i] = np.sin(theta_u)
            out[COS_U, i] = np.cos(theta_u)
            out[RATE_U, i] = rate / vec[KP, i]


@_inline
def _get(y: np.ndarray, p: int, i: int, n: int, d: int) -> tuple[float, float, float]:
    """Agent i's position in the block at ``p`` (z = 0 in 2-D)."""
    return y[p + i], y[p + n + i], y[p + 2 * n + i] if d == 3 else 0.0


@_inline
def _put(dy: np.ndarray, p: int, i: int, n: int, d: int, v0: float, v1: float,
         v2: float) -> None:
    dy[p + i] = v0
    dy[p + n + i] = v1
    if d == 3:
        dy[p + 2 * n + i] = v2


@_inline
def _lap(y: np.ndarray, p: int, i: int, n: int, d: int, ptr: np.ndarray, idx: np.ndarray,
         val: np.ndarray) -> tuple[float, float, float]:
    """``(L p)_i`` for the position block at ``p`` (one CSR row)."""
    l0 = 0.0
    l1 = 0.0
    l2 = 0.0
    for k in range(ptr[i], ptr[i + 1]):
        j = idx[k]
        v = val[k]
        l0 += v * y[p + j]
        l1 += v * y[p + n + j]
        if d == 3:
            l2 += v * y[p + 2 * n + j]
    return l0, l1, l2


@_inline
def _rotate(v0: float, v1: float, v2: float, s: float, c1: float,
            sca: np.ndarray) -> tuple[float, float, float]:
    """``R(theta) v = v + sin (a x v) + (1 - cos) (a (a.v) - v)`` (eq. 6, Rodrigues: K v = a x v,
    K^2 = a a^T - I); 2-D runs as 3-D about a = z with v_z = 0."""
    a0, a1, a2 = sca[AXIS], sca[AXIS + 1], sca[AXIS + 2]
    dot = a0 * v0 + a1 * v1 + a2 * v2
    return (v0 + s * (a1 * v2 - a2 * v1) + c1 * (a0 * dot - v0),
            v1 + s * (a2 * v0 - a0 * v2) + c1 * (a1 * dot - v1),
            v2 + s * (a0 * v1 - a1 * v0) + c1 * (a2 * dot - v2))


@_inline
def _velocity(y: np.ndarray, dy: np.ndarray, p: int, i: int, n: int, d: int, s: float, c: float,
              ptr: np.ndarray, idx: np.ndarray, val: np.ndarray,
              sca: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """``p_i' = -g(theta_i) p_i - R(theta_i) (L p)_i`` (eqs. 5, 16, 16b) into ``dy``; returns
    p_i and (L p)_i."""
    g = _gain(sca[MU_RE], sca[MU_IM], s, c)
    p0, p1, p2 = _get(y, p, i, n, d)
    l0, l1, l2 = _lap(y, p, i, n, d, ptr, idx, val)
    r0, r1, r2 = _rotate(l0, l1, l2, s, 1.0 - c, sca)
    _put(dy, p, i, n, d, -g * p0 - r0, -g * p1 - r1, -g * p2 - r2)
    return p0, p1, p2, l0, l1, l2


@_inline
def _gain_rate2(s: float, c: float, rate: float, lii: float, d: int, sca: np.ndarray) -> float:
    """``||dA_i/dt||_F^2`` with ``dA/dt = (alpha I + beta K + gamma K^2) theta'``, alpha = -g',
    beta = -L_ii cos, gamma = -L_ii sin: ``||K||^2 = ||K^2||^2 = 2``, ``tr K^2 = -2`` and K is
    orthogonal to I and K^2, so the square is ``((d - 2) alpha^2 + 2 beta^2
    + 2 (gamma - alpha)^2) theta'^2``."""
    alpha: float = sca[MU_RE] * s + sca[MU_IM] * c
    beta = -lii * c
    gamma = -lii * s
    return ((d - 2) * alpha * alpha + 2 * beta * beta + 2 * (gamma - alpha) ** 2) * rate * rate


@_inline
def _quadratures(dy: np.ndarray, b: np.ndarray, system: int, i: int,
                 p: tuple[float, float, float], ref: tuple[float, float, float], effort: float,
                 gain_rate: float, window: float) -> None:
    """Integrands of effort, gain variation, |p - p_ref|^2 and the windowed |p|^2."""
    e0, e1, e2 = p[0] - ref[0], p[1] - ref[1], p[2] - ref[2]
    dy[b[system, EFFORT] + i] = effort
    dy[b[system, GAIN_VARIATION] + i] = gain_rate
    dy[b[system, ERROR2] + i] = e0 * e0 + e1 * e1 + e2 * e2
    dy[b[system, WINDOW2] + i] = window * (p[0] * p[0] + p[1] * p[1] + p[2] * p[2])


@_jit
def _reference(y: np.ndarray, dy: np.ndarray, window: float, ptr: np.ndarray, idx: np.ndarray,
               val: np.ndarray, sca: np.ndarray, ref: int, ref_w2: int, n: int, d: int) -> None:
    """theta_i = theta_f exactly, no disturbance."""
    s, c = sca[SIN_F], sca[COS_F]
    for i in range(n):
        p0, p1, p2, _, _, _ = _velocity(y, dy, ref, i, n, d, s, c, ptr, idx, val, sca)
        dy[ref_w2 + i] = window * (p0 * p0 + p1 * p1 + p2 * p2)


@_inline_here
def _maintained(law: Any, system: int, row: int, y: np.ndarray, dy: np.ndarray, tt: np.ndarray,
                window: float, ptr: np.ndarray, idx: np.ndarray, val: np.ndarray,
                vec: np.ndarray, sca: np.ndarray, b: np.ndarray, ref: int, d: int) -> None:
    """An angle controller: the angle is a state, ``theta'' = u + d`` (eq. 16a), PD ``u0``
    (eq. 21), ``u`` and its own state's rate from its law (parameters from ``vec[row]`` on)."""
    n = vec.shape[1]
    p, th, om, own = b[system, P], b[system, OWN1], b[system, OWN2], b[system, OWN3]
    theta_f = sca[THETA_F]
    for i in range(n):
        theta = y[th + i]
        omega = y[om + i]
        s = np.sin(theta)
        c = np.cos(theta)
        p0, p1, p2, _, _, _ = _velocity(y, dy, p, i, n, d, s, c, ptr, idx, val, sca)
        u0 = _pd_law(theta, omega, theta_f, vec[KP, i], vec[KV, i])
        u, own_rate = law(theta, omega, y[own + i], u0, vec, row, i)
        dy[own + i] = own_rate
        dy[th + i] = omega
        dy[om + i] = u + tt[D_T, i]
        rate = np.sqrt(_gain_rate2(s, c, omega, vec[LII, i], d, sca))
        _quadratures(dy, b, system, i, (p0, p1, p2), _get(y, ref, i, n, d), u * u, rate, window)


@_jit
def _fixed(system: int, y: np.ndarray, dy: np.ndarray, tt: np.ndarray, window: float,
           ptr: np.ndarray, idx: np.ndarray, val: np.ndarray, vec: np.ndarray, sca: np.ndarray,
           b: np.ndarray, ref: int, d: int) -> None:
    """No maintenance: every agent uses theta_u."""
    n = vec.shape[1]
    for i in range(n):
        s, c = tt[SIN_U, i], tt[COS_U, i]
        p0, p1, p2, _, _, _ = _velocity(y, dy, b[system, P], i, n, d, s, c, ptr, idx, val, sca)
        rate = np.sqrt(_gain_rate2(s, c, tt[RATE_U, i], vec[LII, i], d, sca))
        _quadratures(dy, b, system, i, (p0, p1, p2), _get(y, ref, i, n, d), 0.0, rate, window)


@_inline
def _matvec(a: np.ndarray, base: int, i: int, n: int, d: int, v0: float, v1: float,
            v2: float) -> tuple[float, float, float]:
    """``K v`` with agent i's d x d matrix K stored row-major at ``a[base + (r d + c) n + i]``."""
    m = base + i
    if d == 3:
        return (a[m] * v0 + a[m + n] * v1 + a[m + 2 * n] * v2,
                a[m + 3 * n] * v0 + a[m + 4 * n] * v1 + a[m + 5 * n] * v2,
                a[m + 6 * n] * v0 + a[m + 7 * n] * v1 + a[m + 8 * n] * v2)
    return a[m] * v0 + a[m + n] * v1, a[m + 2 * n] * v0 + a[m + 3 * n] * v1, 0.0


@_jit
def _mrac(system: int, y: np.ndarray, dy: np.ndarray, tt: np.ndarray, window: float,
          ptr: np.ndarray, idx: np.ndarray, val: np.ndarray, vec: np.ndarray, lyap: np.ndarray,
          sca: np.ndarray, b: np.ndarray, ref: int, d: int) -> None:
    """Plant ``p' = A_i(theta_u) p + R(theta_u) pJ + u``, reference model
    ``p_ref' = A_ref p_ref + R(theta_f) pJ``, ``u = dK_p p + dK_v pJ`` and the adaptation
    ``dK' = -Gamma P e (.)^T / m2`` (eqs. 37-43)."""
    n = vec.shape[1]
    p, p_ref, k_p, k_v = b[system, P], b[system, OWN1], b[system, OWN2], b[system, OWN3]
    a0, a1, a2 = sca[AXIS], sca[AXIS + 1], sca[AXIS + 2]
    for i in range(n):
        lii = vec[LII, i]
        s, c = tt[SIN_U, i], tt[COS_U, i]
        p0, p1, p2, l0, l1, l2 = _velocity(y, dy, p, i, n, d, s, c, ptr, idx, val, sca)
        j0, j1, j2 = lii * p0 - l0, lii * p1 - l1, lii * p2 - l2  # pJ = L_ii p - (L p)_i
        f0, f1, f2 = _get(y, p_ref, i, n, d)
        q0, q1, q2 = _rotate(f0, f1, f2, sca[SIN_F], 1.0 - sca[COS_F], sca)
        w0, w1, w2 = _rotate(j0, j1, j2, sca[SIN_F], 1.0 - sca[COS_F], sca)
        g_f = sca[G_F]
        _put(dy, p_ref, i, n, d, -g_f * f0 - lii * q0 + w0, -g_f * f1 - lii * q1 + w1,
             -g_f * f2 - lii * q2 + w2)
        x0, x1, x2 = _matvec(y, k_p, i, n, d, p0, p1, p2)
        z0, z1, z2 = _matvec(y, k_v, i, n, d, j0, j1, j2)
        u0, u1, u2 = x0 + z0, x1 + z1, x2 + z2
        e0, e1, e2 = p0 - f0, p1 - f1, p2 - f2
        pe = _matvec(lyap, 0, i, n, d, e0, e1, e2)
        m2 = _mrac_normalizer((p0, p1, p2), (j0, j1, j2), sca[NORMALIZED] != 0.0)
        scale_p = -vec[GAMMA_P, i] / m2
        scale_v = -vec[GAMMA_V, i] / m2
        pos = (p0, p1, p2)
        pj = (j0, j1, j2)
        for r in range(d):
            for col in range(d):
                entry = (r * d + col) * n + i
                dy[k_p + entry] = scale_p * pe[r] * pos[col]
                dy[k_v + entry] = scale_v * pe[r] * pj[col]
        dy[p + i] += u0
        dy[p + n + i] += u1
        if d == 3:
            dy[p + 2 * n + i] += u2
        # ||dA/dt + dK_p'||_F^2 with the rank-one dK_p' = scale_p (P e) p^T.
        alpha = sca[MU_RE] * s + sca[MU_IM] * c
        rate = tt[RATE_U, i]
        pe_p = pe[0] * p0 + pe[1] * p1 + pe[2] * p2
        pe_kp = pe[0] * (a1 * p2 - a2 * p1) + pe[1] * (a2 * p0 - a0 * p2) + pe[2] * (
            a0 * p1 - a1 * p0)
        pe_k2p = (a0 * pe[0] + a1 * pe[1] + a2 * pe[2]) * (a0 * p0 + a1 * p1 + a2 * p2) - pe_p
        cross = scale_p * rate * (alpha * pe_p - lii * c * pe_kp - lii * s * pe_k2p)
        pe2 = pe[0] * pe[0] + pe[1] * pe[1] + pe[2] * pe[2]
        total = (_gain_rate2(s, c, rate, lii, d, sca) + 2.0 * cross
                 + scale_p * scale_p * pe2 * (p0 * p0 + p1 * p1 + p2 * p2))
        _quadratures(dy, b, system, i, pos, _get(y, ref, i, n, d), u0 * u0 + u1 * u1 + u2 * u2,
                     np.sqrt(max(total, 0.0)), window)


@_inline
def _present(b: np.ndarray, row: int) -> bool:
    """Whether controller row ``row`` (-1: not registered) runs."""
    return row >= 0 and b[row, P] >= 0


def _no_angle_controller(y: np.ndarray, dy: np.ndarray, tt: np.ndarray, window: float,
                         ptr: np.ndarray, idx: np.ndarray, val: np.ndarray, vec: np.ndarray,
                         sca: np.ndarray, b: np.ndarray, ref: int, d: int) -> None:
    """The start of :func:`_angle_chain`: nothing to evaluate."""


def _link(before: Any, law: Any, system: int, row: int) -> Any:
    """``before``'s controllers, then the angle controller of kernel row ``system`` with its
    compiled ``law`` (parameters from ``vec[row]`` on), all frozen in as constants."""

    def link(y: np.ndarray, dy: np.ndarray, tt: np.ndarray, window: float, ptr: np.ndarray,
             idx: np.ndarray, val: np.ndarray, vec: np.ndarray, sca: np.ndarray, b: np.ndarray,
             ref: int, d: int) -> None:
        before(y, dy, tt, window, ptr, idx, val, vec, sca, b, ref, d)
        if b[system, P] >= 0:
            _maintained(law, system, row, y, dy, tt, window, ptr, idx, val, vec, sca, b, ref, d)

    return _inline_here(link)


def _angle_chain(entries: tuple[tuple[types.FunctionType, int, int], ...]) -> Any:
    """One compiled function evaluating these angle controllers (law, kernel row, first
    parameter row) in order, their laws inlined as if written here."""
    chain = _inline_here(_no_angle_controller)
    for law, system, row in entries:
        chain = _link(chain, compile_law(law), system, row)
    return chain


def _rhs(y: np.ndarray, dy: np.ndarray, tt: np.ndarray, window: float, ptr: np.ndarray,
         idx: np.ndarray, val: np.ndarray, vec: np.ndarray, lyap: np.ndarray, sca: np.ndarray,
         b: np.ndarray, ref: int, ref_w2: int, d: int, mrac: int, fixed: int) -> None:
    """Time derivatives of every block (layout: :func:`gtp.analysis.simulation.layout`):
    ``_angle_controllers`` is the registry's chain (:func:`compiled`); ``mrac`` and ``fixed``
    are those controllers' rows (-1: not registered)."""
    _reference(y, dy, window, ptr, idx, val, sca, ref, ref_w2, vec.shape[1], d)
    _angle_controllers(y, dy, tt, window, ptr, idx, val, vec, sca, b, ref, d)
    if _present(b, mrac):
        _mrac(mrac, y, dy, tt, window, ptr, idx, val, vec, lyap, sca, b, ref, d)
    if _present(b, fixed):
        _fixed(fixed, y, dy, tt, window, ptr, idx, val, vec, sca, b, ref, d)


@_jit
def _update_maxima(x: np.ndarray, b: np.ndarray, ref: int, n: int, d: int) -> None:
    """Each controller's running maximum of ``|p_i - p_ref_i|`` after a step."""
    for system in range(b.shape[0]):
        p, top = b[system, P], b[system, MAX_ERROR]
        if p < 0:
            continue
        for i in range(n):
            p0, p1, p2 = _get(x, p, i, n, d)
            r0, r1, r2 = _get(x, ref, i, n, d)
            err = np.sqrt((p0 - r0) ** 2 + (p1 - r1) ** 2 + (p2 - r2) ** 2)
            x[top + i] = max(x[top + i], err)


def integrate(x: np.ndarray, t0: np.ndarray, h: np.ndarray, dpc: np.ndarray,
              window: np.ndarray, ptr: np.ndarray, idx: np.ndarray, val: np.ndarray,
              vec: np.ndarray, lyap: np.ndarray, sca: np.ndarray, blocks: np.ndarray, ref: int,
              ref_w2: int, ode_size: int, d: int, angle: np.ndarray, mrac: int,
              fixed: int) -> None:
    """Classical RK4 over the intervals ``[t0_k, t0_k + h_k]`` (h = 0: padding, skipped), in place
    on the full state ``x``; ``dpc[k]`` is the piecewise-constant disturbance on interval k;
    ``angle[k, 0]`` the rows of the angle controllers. Compiled per registry by
    :func:`compiled`."""
    n = vec.shape[1]
    ks = np.empty((4, ode_size))
    y = np.empty(ode_size)
    t_a = np.zeros((5, n))
    t_b = np.zeros((5, n))
    t_c = np.zeros((5, n))
    uncorrected = _present(blocks, mrac) or _present(blocks, fixed)
    timed = uncorrected
    for a in range(angle.shape[0]):
        timed = timed or blocks[angle[a, 0], P] >= 0
    for k in range(t0.size):
        hk = h[k]
        if hk == 0.0:
            continue
        tk = t0[k]
        half = hk / 2
        if timed:
            _time_terms(tk, dpc, k, vec, uncorrected, t_a)
            _time_terms(tk + half, dpc, k, vec, uncorrected, t_b)
            _time_terms(tk + hk, dpc, k, vec, uncorrected, t_c)
        for stage in range(4):  # one call site: the inlined right-hand side is compiled once
            src = x if stage == 0 else y
            tt = t_a if stage == 0 else t_b if stage < 3 else t_c
            dy = ks[stage]
            _rhs(src, dy, tt, window[k], ptr, idx, val, vec, lyap, sca, blocks, ref, ref_w2, d,
                 mrac, fixed)
            if stage < 3:
                step = hk if stage == 2 else half
                for j in range(ode_size):
                    y[j] = x[j] + step * dy[j]
        sixth = hk / 6
        for j in range(ode_size):
            x[j] = x[j] + sixth * (ks[0, j] + 2 * ks[1, j] + 2 * ks[2, j] + ks[3, j])
        _update_maxima(x, blocks, ref, n, d)


# The functions that _angle_controllers and _rhs name: frozen in by compiled().
_angle_controllers = _no_angle_controller


@functools.cache
def compiled(entries: tuple[tuple[types.FunctionType, int, int], ...]) -> Any:
    """:func:`integrate` compiled for these angle controllers (law, kernel row, first parameter
    row), cached on disk below a folder named by their laws' sources and rows: numba's cache
    keys a function by its own code, not by the functions it calls."""
    key = "".join(f"{_source_digest(law)}:{system}:{row};" for law, system, row in entries)
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    folder = Path(CACHE_DIR) / f"registry-{digest}" if CACHE_DIR else None
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        numba.config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]
    try:
        jit = numba.njit(cache=folder is not None, error_model="numpy", nogil=True)
        suffix = f"_{digest}"
        rhs = jit(_with_globals(_rhs, suffix, _angle_controllers=_angle_chain(entries)))
        return jit(_with_globals(integrate, suffix, _rhs=rhs))
    finally:
        numba.config.CACHE_DIR = CACHE_DIR  # type: ignore[attr-defined]
