"""A plain-numpy model of the simulated comparison, kept as the TEST ORACLE of the compiled RK4
kernel (gtp/solvers/rk4_kernel.py); gtp itself never uses it.

It restates, vectorised over the agents and written independently of the kernel and of
gtp.analysis.controllers, the right-hand side of every block of the state laid out by
:func:`gtp.analysis.simulation.layout`: the formation dynamics (eqs. 5, 6, 16), PD (eq. 21), DOB
(eqs. 22-24), ISC (eq. 27), fixed gains at theta_u, MRAC with its reference model (eqs. 37-43),
and the running integrals; a controller registered at run time brings its own numpy law
(:data:`NumpyLaw`). :func:`numpy_rk4` runs it in a plain RK4 loop, and
tests/solvers/test_integrator.py requires the kernel's states to equal it to round-off.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from gtp.analysis.simulation import QUADRATURES, WINDOW_FRACTION, Layout, ModelParams, Segment
from gtp.solvers.comparison import SimulationRun

Vec = Any  # a length-n array
Comp = list[Any]  # d component vectors
# A registered angle law restated for the oracle: (theta, theta', own state, u0) -> (u, own').
NumpyLaw = Callable[[Vec, Vec, Vec, Vec], tuple[Vec, Vec]]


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


def rotate(theta: Vec, v: Comp, prm: ModelParams) -> Comp:
    """``R(theta_i) v_i`` per agent (paper eq. 6)."""
    k, k2 = _generator(prm)
    s, c1 = np.sin(theta), 1.0 - np.cos(theta)
    kv, k2v = _matvec(k, v), _matvec(k2, v)
    return [v[r] + s * kv[r] + c1 * k2v[r] for r in range(len(v))]


def gain(theta: Vec, prm: ModelParams) -> Vec:
    """``g(theta) = Re(mu_a e^{i theta})`` (eq. 16b)."""
    return prm.mu_re * np.cos(theta) - prm.mu_im * np.sin(theta)


def agent_velocity(theta: Vec, p: Comp, prm: ModelParams) -> Comp:
    """``p_i' = -g(theta_i) p_i - R(theta_i) sum_j L_ij p_j`` (eqs. 5, 16)."""
    g = gain(theta, prm)
    lp = rotate(theta, [prm.lap @ pc for pc in p], prm)
    return [-g * p[c] - lp[c] for c in range(len(p))]


def gain_matrix_rate(theta: Vec, rate: Vec, prm: ModelParams,
                     extra: list[Comp] | None = None) -> Vec:
    """``||dA_i/dt||_F`` with ``A_i(theta) = -g(theta) I - L_ii R(theta)``:
    ``dA/dt = (-g'(theta) I - L_ii (cos K + sin K^2)) theta'`` (+ ``extra`` = dK_p/dt for MRAC)."""
    k, k2 = _generator(prm)
    s, c = np.sin(theta), np.cos(theta)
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
    return np.sqrt(total)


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
        laws: Mapping[str, NumpyLaw] | None = None) -> dict[str, dict[str, Any]]:
    """Time derivatives of every block. ``d_pc`` is the piecewise-constant part of the
    disturbance (step + held noise) on this interval, ``window`` 1 inside the last 20 %;
    ``laws`` the registered angle controllers' laws by name."""
    laws = laws or {}
    s = split(x, lay)
    ref_p = s["reference"]["p"]
    d_t = prm.delta * np.sin(prm.freq * t) + d_pc  # eq. 49
    d_smooth_rate = prm.delta * prm.freq * np.cos(prm.freq * t)
    out: dict[str, dict[str, Any]] = {"reference": {
        "p": agent_velocity(prm.theta_f + 0.0 * prm.lii, ref_p, prm),
        "window2": window * _norm2(ref_p),
    }}
    for system in lay.systems[1:]:
        st = s[system]
        p = st["p"]
        if system in ("dob", "isc", *laws):
            theta, omega = st["theta"], st["omega"]
            u0 = -prm.k_p * (theta - prm.theta_f) - prm.k_v * omega  # eq. 21
            if system in laws:
                own_name = next(k for k in st if k not in ("p", "theta", "omega", *QUADRATURES))
                u, own_rate = laws[system](theta, omega, st[own_name], u0)
                own = {own_name: own_rate}
            elif system == "dob":
                d_hat = st["q"] + prm.h_p * theta + prm.h_v * omega  # eqs. 22-24
                u = u0 - d_hat
                own = {"q": -prm.h_v * d_hat - (prm.h_p * omega + prm.h_v * u)}
            else:
                surface = omega - prm.omega0 - st["z"]  # eq. 27, integral sliding surface
                u = u0 - prm.m * (np.sign(surface) if prm.phi is None
                                  else np.clip(surface / prm.phi, -1.0, 1.0))
                own = {"z": u0}
            out[system] = {
                "p": agent_velocity(theta, p, prm), "theta": omega, "omega": u + d_t, **own,
                **_quads(u * u, gain_matrix_rate(theta, omega, prm) , p, ref_p, window),
            }
            continue
        theta_u = prm.theta0 + d_t / prm.k_p
        theta_u_rate = d_smooth_rate / prm.k_p  # the steps and noise jump: added in metrics
        vel = agent_velocity(theta_u, p, prm)
        if system == "fixed":
            out[system] = {"p": vel, **_quads(0.0 * theta_u, gain_matrix_rate(
                theta_u, theta_u_rate, prm), p, ref_p, window)}
            continue
        out[system] = _mrac_rhs(st, vel, theta_u, theta_u_rate, ref_p, window, prm)
    return out


def _mrac_rhs(st: dict[str, Any], vel: Comp, theta_u: Vec, theta_u_rate: Vec, ref_p: Comp,
              window: Any, prm: ModelParams) -> dict[str, Any]:
    """Plant ``p' = A_i(theta_u) p + R(theta_u) pJ + u`` and reference model
    ``p_ref' = A_ref p_ref + R(theta_f) pJ`` with the actual neighbours
    ``pJ = L_ii p - (L p)_i``."""
    p, p_ref = st["p"], st["p_ref"]
    d = len(p)
    pj = [prm.lii * p[c] - prm.lap @ p[c] for c in range(d)]
    theta_f = prm.theta_f + 0.0 * prm.lii
    rot_ref = rotate(theta_f, p_ref, prm)
    rot_pj = rotate(theta_f, pj, prm)
    ref_dot = [-prm.g_f * p_ref[c] - prm.lii * rot_ref[c] + rot_pj[c] for c in range(d)]
    u, kp_dot, kv_dot = _mrac_law(p, pj, p_ref, st["k_p"], st["k_v"], prm)
    return {
        "p": [vel[c] + u[c] for c in range(d)], "p_ref": ref_dot, "k_p": kp_dot, "k_v": kv_dot,
        **_quads(_norm2(u), gain_matrix_rate(theta_u, theta_u_rate, prm, kp_dot),
                 p, ref_p, window),
    }


def _mrac_law(p: Comp, pj: Comp, p_ref: Comp, k_p: list[Comp], k_v: list[Comp],
              prm: ModelParams) -> tuple[Comp, list[Comp], list[Comp]]:
    """MRAC correction (eqs. 37-43): ``u = dK_p p + dK_v pJ``, ``e = p - p_ref``,
    ``dK_p' = -Gamma_p P e p^T / m2``, ``dK_v' = -Gamma_v P e pJ^T / m2`` with
    ``m2 = 1 + |p|^2 + |pJ|^2`` (normalised) or 1 (the paper's raw law)."""
    d = len(p)
    u = [sum(k_p[r][c] * p[c] + k_v[r][c] * pj[c] for c in range(d)) for r in range(d)]
    e = [p[c] - p_ref[c] for c in range(d)]
    pe = [sum(prm.lyap[r][c] * e[c] for c in range(d)) for r in range(d)]
    scale_p, scale_v = -prm.gamma_p, -prm.gamma_v
    if prm.normalized:
        m2 = 1.0 + sum(p[c] * p[c] + pj[c] * pj[c] for c in range(d))
        scale_p, scale_v = scale_p / m2, scale_v / m2
    kp_dot = [[scale_p * pe[r] * p[c] for c in range(d)] for r in range(d)]
    kv_dot = [[scale_v * pe[r] * pj[c] for c in range(d)] for r in range(d)]
    return u, kp_dot, kv_dot


def position_errors(x: Any, lay: Layout, system: str) -> Vec:
    """``|p_i - p_ref_i|`` per agent against the reference system."""
    s = split(x, lay)
    p, ref = s[system]["p"], s["reference"]["p"]
    return np.sqrt(_norm2([p[c] - ref[c] for c in range(len(p))]))


def numpy_rk4(run: SimulationRun, segments: list[Segment],
              laws: Mapping[str, NumpyLaw] | None = None) -> Any:
    """The model in a plain RK4 loop over the run's grid: the oracle of its final state."""
    prm, lay, dist = run.params, run.trajectory.layout, run.disturbance
    x = run.trajectory.states[:, 0].copy()
    start = (1.0 - WINDOW_FRACTION) * dist.t_sim
    for seg in segments:
        for t, h in zip(seg.t0, seg.h, strict=True):
            if h == 0.0:
                continue
            mid = t + h / 2
            d_pc, window = dist.piecewise(np.array([mid]))[0], float(mid >= start)

            def f(state: np.ndarray, time: float, d_pc: np.ndarray = d_pc,
                  window: float = window) -> np.ndarray:
                return np.concatenate(flatten(rhs(state, time, d_pc, window, prm, lay, laws), lay))

            xo = x[:lay.ode_size]
            k1 = f(x, t)
            k2 = f(np.concatenate([xo + h / 2 * k1, x[lay.ode_size:]]), t + h / 2)
            k3 = f(np.concatenate([xo + h / 2 * k2, x[lay.ode_size:]]), t + h / 2)
            k4 = f(np.concatenate([xo + h * k3, x[lay.ode_size:]]), t + h)
            x[:lay.ode_size] = xo + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            for system, sl in lay.max_error.items():
                x[sl] = np.maximum(x[sl], position_errors(x, lay, system))
    return x
