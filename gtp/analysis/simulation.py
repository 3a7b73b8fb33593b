"""The simulated comparison (SPEC section 5): state layout, right-hand side and time grid.

All systems of one run share one state vector: the ``reference`` (theta_i = theta_f, no
disturbance) and each requested controller. Per system the state holds the positions p (d
components of n agents, component-major), the controller's own states and four running integrals
(``effort`` = int u^2, ``gain_variation`` = int ||dA_i/dt||_F, ``error2`` = int |p_i - p_ref_i|^2,
``window2`` = int over the last 20 % of |p_i|^2); a final block keeps each agent's running maximum
position error (updated after every step, not integrated). The right-hand side is
:mod:`gtp.solvers.rk4_kernel` (per agent, with the laws of :mod:`gtp.analysis.controllers`);
tests/solvers/numpy_model.py restates it in plain numpy as the tests' oracle.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.controllers import (
    REGISTRY,
    DobParams,
    IscParams,
    MracParams,
    PdGains,
    of_kind,
)
from gtp.analysis.disturbance import Disturbance
from gtp.analysis.pattern import Pair

QUADRATURES = ("effort", "gain_variation", "error2", "window2")
WINDOW_FRACTION = 0.2  # radius_ratio looks at the last 20 % of the run
SNAP = 1e-9  # a switch closer than SNAP * dt to a grid point is that grid point

# Block name -> multiplicity: "p" holds d components, "k" d*d entries, "1" one value per agent.
_REFERENCE = (("p", "p"), ("window2", "1"))


def blocks(system: str) -> tuple[tuple[str, str], ...]:
    """The state blocks of the reference or of a registered controller (positions first)."""
    return _REFERENCE if system == "reference" else (("p", "p"), *REGISTRY[system].state)


def angle_state() -> tuple[str, ...]:
    """Controllers whose gain angle is a state (theta'' = u + d, eq. 16a)."""
    return of_kind("angle")


def uncorrected() -> tuple[str, ...]:
    """Controllers that run at the uncorrected angle theta_u (fixed gains; MRAC corrects the
    velocity instead)."""
    return tuple(c for c in REGISTRY if c not in angle_state())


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
    # The parameters of every angle law that runs, in its order (n values each), by controller.
    laws: Mapping[str, tuple[NDArray[np.float64], ...]] = field(default_factory=dict)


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
    """State layout for the reference plus ``controllers`` (registered, in the registry's order)."""
    mult = {"p": dimension, "k": dimension * dimension, "1": 1}
    systems = ("reference", *controllers)
    slices: dict[tuple[str, str], slice] = {}
    offset = 0
    for system in systems:
        own = blocks(system) + (() if system == "reference"
                                else tuple((q, "1") for q in QUADRATURES))
        for name, kind in own:
            size = mult[kind] * n
            slices[(system, name)] = slice(offset, offset + size)
            offset += size
    ode = offset
    max_error = {}
    for system in controllers:
        max_error[system] = slice(offset, offset + n)
        offset += n
    return Layout(systems, n, dimension, slices, ode, max_error, offset)


def initial_state(prm: ModelParams, lay: Layout, x0: NDArray[np.float64]) -> NDArray[np.float64]:
    """Positions x0 (n, d) everywhere, theta(0) = theta0, theta'(0) = omega0, an angle law's own
    state as its ``initial`` says (0 without one: d_hat(0) = 0 for DOB), p_ref(0) = p(0),
    dK(0) = 0, integrals and maxima 0."""
    x = np.zeros(lay.size)
    flat = np.asarray(x0, dtype=np.float64).T.reshape(-1)  # component-major
    for (_, name), sl in lay.slices.items():
        if name in ("p", "p_ref"):
            x[sl] = flat
        elif name == "theta":
            x[sl] = prm.theta0
        elif name == "omega":
            x[sl] = prm.omega0
    for system in lay.systems[1:]:
        entry = REGISTRY[system]
        if entry.initial is not None:
            own = entry.state[-1][0]
            x[lay.slices[(system, own)]] = entry.initial(prm.theta0, prm.omega0, prm.laws[system])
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
