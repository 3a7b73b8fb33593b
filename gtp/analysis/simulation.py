"""The simulated comparison (SPEC section 5): state layout, right-hand side and time grid.

All systems of one run share one state vector: the ``reference`` (theta_i = theta_f, no
disturbance) and each requested controller. Per system the state holds the positions p (d
components of n agents, component-major), the controller's own states and four running integrals
(``effort`` = int u^2, ``gain_variation`` = int ||dA_i/dt||_F, ``error2`` = int |p_i - p_ref_i|^2,
``window2`` = int over the last 20 % of |p_i|^2); a final block keeps each agent's running maximum
position error (updated after every step, not integrated). The right-hand side is written with the
``xp`` namespace (numpy or casadi): it is the model's statement, and the compiled engine
(:mod:`gtp.solvers.rk4_kernel`, the same formulas per agent) is tested against it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.controllers import (
    Comp,
    DobParams,
    IscParams,
    MracParams,
    PdGains,
    Vec,
    dob_law,
    isc_law,
    mrac_law,
    pd_law,
    sliding_surface,
    uncertain_angle,
)
from gtp.analysis.disturbance import Disturbance
from gtp.analysis.pattern import Pair

CONTROLLERS = ("dob", "isc", "mrac", "fixed")
QUADRATURES = ("effort", "gain_variation", "error2", "window2")
WINDOW_FRACTION = 0.2  # radius_ratio looks at the last 20 % of the run
SNAP = 1e-9  # a switch closer than SNAP * dt to a grid point is that grid point

# Block name -> multiplicity: "p" holds d components, "k" d*d entries, "1" one value per agent.
_BLOCKS: dict[str, tuple[tuple[str, str], ...]] = {
    "reference": (("p", "p"), ("window2", "1")),
    "dob": (("p", "p"), ("theta", "1"), ("omega", "1"), ("q", "1")),
    "isc": (("p", "p"), ("theta", "1"), ("omega", "1"), ("z", "1")),
    "mrac": (("p", "p"), ("p_ref", "p"), ("k_p", "k"), ("k_v", "k")),
    "fixed": (("p", "p"),),
}


@dataclass(frozen=True)
class ModelParams:
    """Numbers of one run. Vectors have one entry per agent; ``lyap`` is (d, d, n); ``phi`` None
    means a pure sign in ISC; ``lii`` is diag(L)."""

    lap: Any
    lii: Any
    axis: Any
    mu_re: Any
    mu_im: Any
    theta_f: Any
    g_f: Any
    k_p: Any
    k_v: Any
    h_p: Any
    h_v: Any
    m: Any
    phi: Any
    gamma_p: Any
    gamma_v: Any
    lyap: Any
    theta0: Any
    omega0: Any
    delta: Any
    freq: Any
    normalized: bool
    dimension: int


@dataclass(frozen=True)
class Layout:
    """Where each (system, block) lives in the state vector; ``max_error[system]`` after ``ode``."""

    systems: tuple[str, ...]
    n: int
    dimension: int
    slices: dict[tuple[str, str], slice]
    ode_size: int
    max_error: dict[str, slice]
    size: int


def layout(controllers: tuple[str, ...], n: int, dimension: int) -> Layout:
    """State layout for the reference plus ``controllers`` (a subset of CONTROLLERS, in order)."""
    mult = {"p": dimension, "k": dimension * dimension, "1": 1}
    systems = ("reference", *controllers)
    slices: dict[tuple[str, str], slice] = {}
    offset = 0
    for system in systems:
        blocks = _BLOCKS[system] + (() if system == "reference"
                                    else tuple((q, "1") for q in QUADRATURES))
        for name, kind in blocks:
            size = mult[kind] * n
            slices[(system, name)] = slice(offset, offset + size)
            offset += size
    ode = offset
    max_error = {}
    for system in controllers:
        max_error[system] = slice(offset, offset + n)
        offset += n
    return Layout(systems, n, dimension, slices, ode, max_error, offset)


def split(x: Any, lay: Layout) -> dict[str, dict[str, Any]]:
    """View of the state: p blocks as d component vectors, k blocks as d x d nested lists."""
    n, d = lay.n, lay.dimension
    parts: dict[str, dict[str, Any]] = {s: {} for s in lay.systems}
    for (system, name), sl in lay.slices.items():
        block = x[sl]
        width = (sl.stop - sl.start) // n
        comps = [block[k * n:(k + 1) * n] for k in range(width)]
        if width == d * d and name.startswith("k_"):
            parts[system][name] = [comps[r * d:(r + 1) * d] for r in range(d)]
        elif name in ("p", "p_ref"):
            parts[system][name] = comps
        else:
            parts[system][name] = comps[0]
    return parts


def flatten(parts: dict[str, dict[str, Any]], lay: Layout) -> list[Any]:
    """Inverse of :func:`split` for the ODE part: vectors in layout order."""
    out: list[Any] = []
    for system, name in lay.slices:
        value = parts[system][name]
        if name.startswith("k_"):
            out += [v for row in value for v in row]
        elif name in ("p", "p_ref"):
            out += list(value)
        else:
            out.append(value)
    return out


def _generator(prm: ModelParams) -> tuple[list[list[Any]], list[list[Any]]]:
    """K and K^2 with ``R(theta) = I + sin(theta) K + (1 - cos(theta)) K^2`` (Rodrigues; in 2-D
    K = [[0, -1], [1, 0]] and K^2 = -I give the planar rotation)."""
    if prm.dimension == 2:
        return [[0.0, -1.0], [1.0, 0.0]], [[-1.0, 0.0], [0.0, -1.0]]
    a = prm.axis
    k = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
    k2 = [[a[r] * a[c] - (1.0 if r == c else 0.0) for c in range(3)] for r in range(3)]
    return k, k2


def _matvec(m: list[list[Any]], v: Comp) -> Comp:
    d = len(v)
    return [sum((m[r][c] * v[c] for c in range(d) if not _is_zero(m[r][c])), 0.0 * v[0])
            for r in range(d)]


def _is_zero(value: Any) -> bool:
    return isinstance(value, float) and value == 0.0


def rotate(theta: Vec, v: Comp, prm: ModelParams, xp: ModuleType) -> Comp:
    """``R(theta_i) v_i`` per agent (paper eq. 6)."""
    k, k2 = _generator(prm)
    s, c1 = xp.sin(theta), 1.0 - xp.cos(theta)
    kv, k2v = _matvec(k, v), _matvec(k2, v)
    return [v[r] + s * kv[r] + c1 * k2v[r] for r in range(len(v))]


def gain(theta: Vec, prm: ModelParams, xp: ModuleType) -> Vec:
    """``g(theta) = Re(mu_a e^{i theta})`` (eq. 16b)."""
    return prm.mu_re * xp.cos(theta) - prm.mu_im * xp.sin(theta)


def agent_velocity(theta: Vec, p: Comp, prm: ModelParams, xp: ModuleType) -> Comp:
    """``p_i' = -g(theta_i) p_i - R(theta_i) sum_j L_ij p_j`` (eqs. 5, 16)."""
    g = gain(theta, prm, xp)
    lp = rotate(theta, [prm.lap @ pc for pc in p], prm, xp)
    return [-g * p[c] - lp[c] for c in range(len(p))]


def gain_matrix_rate(theta: Vec, rate: Vec, prm: ModelParams, xp: ModuleType,
                     extra: list[Comp] | None = None) -> Vec:
    """``||dA_i/dt||_F`` with ``A_i(theta) = -g(theta) I - L_ii R(theta)``:
    ``dA/dt = (-g'(theta) I - L_ii (cos K + sin K^2)) theta'`` (+ ``extra`` = dK_p/dt for MRAC)."""
    k, k2 = _generator(prm)
    s, c = xp.sin(theta), xp.cos(theta)
    dg = -prm.mu_re * s - prm.mu_im * c
    d = prm.dimension
    total = 0.0 * theta
    for r in range(d):
        for col in range(d):
            entry = -prm.lii * (c * k[r][col] + s * k2[r][col])
            if r == col:
                entry = entry - dg
            entry = entry * rate
            if extra is not None:
                entry = entry + extra[r][col]
            total = total + entry * entry
    return xp.sqrt(total)


def _norm2(v: Comp) -> Vec:
    return sum((c * c for c in v[1:]), v[0] * v[0])


def _quads(effort: Vec, gain_rate: Vec, p: Comp, p_ref: Comp, window: Any
           ) -> dict[str, Vec]:
    return {
        "effort": effort,
        "gain_variation": gain_rate,
        "error2": _norm2([p[c] - p_ref[c] for c in range(len(p))]),
        "window2": window * _norm2(p),
    }


def rhs(x: Any, t: Any, d_pc: Vec, window: Any, prm: ModelParams, lay: Layout,
        xp: ModuleType) -> dict[str, dict[str, Any]]:
    """Time derivatives of every block. ``d_pc`` is the piecewise-constant part of the
    disturbance (step + held noise) on this interval, ``window`` 1 inside the last 20 %."""
    s = split(x, lay)
    ref_p = s["reference"]["p"]
    d_t = prm.delta * xp.sin(prm.freq * t) + d_pc  # eq. 49
    d_smooth_rate = prm.delta * prm.freq * xp.cos(prm.freq * t)
    out: dict[str, dict[str, Any]] = {"reference": {
        "p": agent_velocity(prm.theta_f + 0.0 * prm.lii, ref_p, prm, xp),
        "window2": window * _norm2(ref_p),
    }}
    for system in lay.systems[1:]:
        st = s[system]
        p = st["p"]
        if system in ("dob", "isc"):
            theta, omega = st["theta"], st["omega"]
            u0 = pd_law(theta, omega, prm.theta_f, prm)
            if system == "dob":
                u, q_dot, _ = dob_law(theta, omega, st["q"], u0, prm)
                own = {"q": q_dot}
            else:
                u = isc_law(sliding_surface(omega, prm.omega0, st["z"]), u0, prm, xp)
                own = {"z": u0}
            out[system] = {
                "p": agent_velocity(theta, p, prm, xp), "theta": omega, "omega": u + d_t, **own,
                **_quads(u * u, gain_matrix_rate(theta, omega, prm, xp) , p, ref_p, window),
            }
            continue
        theta_u = uncertain_angle(prm.theta0, d_t, prm.k_p)
        theta_u_rate = d_smooth_rate / prm.k_p  # the steps and noise jump: added in metrics
        vel = agent_velocity(theta_u, p, prm, xp)
        if system == "fixed":
            out[system] = {"p": vel, **_quads(0.0 * theta_u, gain_matrix_rate(
                theta_u, theta_u_rate, prm, xp), p, ref_p, window)}
            continue
        out[system] = _mrac_rhs(st, vel, theta_u, theta_u_rate, ref_p, window, prm, xp)
    return out


def _mrac_rhs(st: dict[str, Any], vel: Comp, theta_u: Vec, theta_u_rate: Vec, ref_p: Comp,
              window: Any, prm: ModelParams, xp: ModuleType) -> dict[str, Any]:
    """Plant ``p' = A_i(theta_u) p + R(theta_u) pJ + u`` and reference model
    ``p_ref' = A_ref p_ref + R(theta_f) pJ`` with the actual neighbours
    ``pJ = L_ii p - (L p)_i``."""
    p, p_ref = st["p"], st["p_ref"]
    d = len(p)
    pj = [prm.lii * p[c] - prm.lap @ p[c] for c in range(d)]
    theta_f = prm.theta_f + 0.0 * prm.lii
    rot_ref = rotate(theta_f, p_ref, prm, xp)
    rot_pj = rotate(theta_f, pj, prm, xp)
    ref_dot = [-prm.g_f * p_ref[c] - prm.lii * rot_ref[c] + rot_pj[c] for c in range(d)]
    u, kp_dot, kv_dot = mrac_law(p, pj, p_ref, st["k_p"], st["k_v"], prm.lyap, prm, xp)
    return {
        "p": [vel[c] + u[c] for c in range(d)], "p_ref": ref_dot, "k_p": kp_dot, "k_v": kv_dot,
        **_quads(_norm2(u), gain_matrix_rate(theta_u, theta_u_rate, prm, xp, kp_dot),
                 p, ref_p, window),
    }


def position_errors(x: Any, lay: Layout, system: str, xp: ModuleType) -> Vec:
    """``|p_i - p_ref_i|`` per agent against the reference system."""
    s = split(x, lay)
    p, ref = s[system]["p"], s["reference"]["p"]
    return xp.sqrt(_norm2([p[c] - ref[c] for c in range(len(p))]))


def initial_state(prm: ModelParams, lay: Layout, x0: NDArray[np.float64]) -> NDArray[np.float64]:
    """Positions x0 (n, d) everywhere, theta(0) = theta0, theta'(0) = omega0, d_hat(0) = 0,
    p_ref(0) = p(0), dK(0) = 0, integrals and maxima 0."""
    x = np.zeros(lay.size)
    flat = np.asarray(x0, dtype=np.float64).T.reshape(-1)  # component-major
    for (_, name), sl in lay.slices.items():
        if name in ("p", "p_ref"):
            x[sl] = flat
        elif name == "theta":
            x[sl] = prm.theta0
        elif name == "omega":
            x[sl] = prm.omega0
        elif name == "q":
            x[sl] = -(prm.h_p * prm.theta0 + prm.h_v * prm.omega0)
    return x


@dataclass(frozen=True)
class Segment:
    """Integration intervals ``[t0_k, t0_k + h_k]`` of one output segment, padded with h = 0."""

    t0: NDArray[np.float64]
    h: NDArray[np.float64]


def time_grid(t_sim: float, dt: float, switches: NDArray[np.float64], segments: int
              ) -> list[Segment]:
    """The uniform grid ``k dt`` refined at every switching time (so piecewise-constant inputs are
    constant on each interval) and at the segment ends ``k t_sim / segments``; each segment is
    padded with zero-length intervals to a common length."""
    n_steps = math.ceil(t_sim / dt - SNAP)
    grid = np.minimum(np.arange(n_steps + 1) * dt, t_sim)
    bounds = np.linspace(0.0, t_sim, segments + 1)
    extra = np.concatenate([switches, bounds, [(1.0 - WINDOW_FRACTION) * t_sim]])
    points = np.sort(np.concatenate([grid, extra[(extra > 0) & (extra < t_sim)]]))
    points = points[np.concatenate([[True], np.diff(points) > SNAP * dt])]
    points[-1] = t_sim
    bounds_idx = np.searchsorted(points, bounds - SNAP * dt)
    bounds_idx[-1] = points.size - 1
    pieces = [points[a:b + 1] for a, b in itertools.pairwise(bounds_idx)]
    width = max(p.size - 1 for p in pieces)
    out = []
    for pts in pieces:
        pad = width - (pts.size - 1)
        t0 = np.concatenate([pts[:-1], np.full(pad, pts[-1])])
        h = np.concatenate([np.diff(pts), np.zeros(pad)])
        out.append(Segment(t0, h))
    return out


def model_params(lap: NDArray[np.float64], axis: NDArray[np.float64], dimension: int,
                 pair: Pair, pd: PdGains, dob: DobParams, isc: IscParams, mrac: MracParams,
                 lyap: NDArray[np.float64] | None, theta0: NDArray[np.float64],
                 disturbance: Disturbance) -> ModelParams:
    """Collect one run's numbers; ``lyap`` (n, d, d) only when MRAC runs (zeros otherwise)."""
    n = lap.shape[0]
    lyap_dn = (np.zeros((dimension, dimension, n)) if lyap is None
               else np.asarray(lyap).transpose(1, 2, 0))
    return ModelParams(
        lap=lap, lii=np.diag(lap).copy(), axis=axis, mu_re=float(pair.mu_a.real),
        mu_im=float(pair.mu_a.imag), theta_f=pair.theta_f, g_f=pair.g_f,
        k_p=pd.k_p, k_v=pd.k_v, h_p=dob.h_p, h_v=dob.h_v, m=isc.m, phi=isc.phi,
        gamma_p=mrac.gamma_p, gamma_v=mrac.gamma_v, lyap=lyap_dn, theta0=theta0,
        omega0=np.zeros(n), delta=disturbance.delta, freq=disturbance.omega,
        normalized=mrac.normalized, dimension=dimension,
    )
