"""Gain-maintenance laws (paper section 3, SPEC section 5) and the registry of the controllers.

Each agent's gain angle is a state, ``theta_i'' = u_i + d_i(t)`` (eq. 16a), and the agent uses
``g_i = Re(mu_a e^{i theta_i})`` (eq. 16b). The per-agent laws below are the only statement of
DOB, ISC and the nominal PD loop: :mod:`gtp.solvers.rk4_kernel` compiles these very functions
into its RK4 loop (numba), so editing a law here changes what runs. They are written with
arithmetic and numpy ufuncs only, so they take one agent's floats (the kernel) as well as
length-n arrays (the tests). The MRAC correction is stated in the kernel (``_mrac``), next to
the gain matrices it reads from the state; :func:`mrac_normalizer` is its one scalar factor.

:data:`REGISTRY` is the one list of the controllers: it drives the state layout, the kernel's
dispatch, the design document's ``controllers`` enum, the figures' styles and the tables. A
controller whose law acts on the gain angle (kind ``angle``, as DOB and ISC) is added by one
:func:`register` call with its :data:`AngleLaw`; nothing else in the package lists it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.rotation import rotation
from gtp.errors import InvalidDesign, NotApplicable

HURWITZ_TOL = 1e-9  # relative: A_ref eigenvalues closer than this to the axis are not Hurwitz
# One agent's float (inside the kernel) or a length-n array (tests, vectorised evaluation).
V = TypeVar("V", float, NDArray[np.float64])


def pd_law(theta: V, omega: V, theta_f: float, k_p: V, k_v: V) -> V:
    """``u0 = -k_p (theta - theta_f) - k_v theta'`` (eq. 21)."""
    return -k_p * (theta - theta_f) - k_v * omega


def dob_law(theta: V, omega: V, q: V, u0: V, h_p: V, h_v: V) -> tuple[V, V, V]:
    """Disturbance observer (eqs. 22-24) with ``omega_i = [theta, theta']``,
    ``Lam = [[0,1],[0,0]]``, ``Pi = [0,1]^T``, ``H = [h_p, h_v]``: ``d_hat = q + H omega_i``,
    ``u = u0 - d_hat``, ``q' = -H Pi (q + H omega_i) - H (Lam omega_i + Pi u)``. Returns
    (u, q', d_hat); then ``d_hat' = h_v (d - d_hat)``."""
    d_hat = q + h_p * theta + h_v * omega
    u = u0 - d_hat
    q_dot = -h_v * d_hat - (h_p * omega + h_v * u)
    return u, q_dot, d_hat


def sliding_surface(omega: V, omega0: V, z: V) -> V:
    """Integral sliding surface ``s = theta' - theta'(0) - int_0^t u0`` (``z' = u0``): s(0) = 0,
    so there is no reaching phase."""
    return omega - omega0 - z


def isc_law(s: V, u0: V, m: V, phi: V, boundary: bool) -> V:
    """``u = u0 - m sign(s)`` (eq. 27), or ``u0 - m sat(s / phi)`` with a boundary layer
    (``boundary`` true; ``phi`` is then used)."""
    switch: V = np.minimum(np.maximum(s / phi, -1.0), 1.0) if boundary else np.sign(s)
    return u0 - m * switch


def uncertain_angle(theta0: V, d: V, k_p: V) -> V:
    """Gain angle without maintenance: ``theta_u = theta(0) + d(t) / k_p`` (SPEC section 5)."""
    return theta0 + d / k_p


def mrac_normalizer(p: tuple[float, ...], pj: tuple[float, ...], normalized: bool) -> float:
    """``m2`` of the MRAC adaptation ``dK' = -Gamma P e (.)^T / m2`` (eqs. 37-43) for one agent's
    position p and neighbour term pJ: ``1 + |p|^2 + |pJ|^2`` normalised, 1 for the paper's raw
    law."""
    m2 = 1.0
    if normalized:
        for c in range(len(p)):
            m2 += p[c] * p[c]
            m2 += pj[c] * pj[c]
    return m2


def dob_step(theta: float, omega: float, q: float, u0: float, par: NDArray[np.float64], row: int,
             i: int) -> tuple[float, float]:
    """DOB as an :data:`AngleLaw`: parameters ``h_p, h_v`` at rows ``row, row + 1``."""
    u, q_dot, _ = dob_law(theta, omega, q, u0, par[row, i], par[row + 1, i])
    return u, q_dot


def dob_initial(theta0: NDArray[np.float64], omega0: NDArray[np.float64],
                par: tuple[NDArray[np.float64], ...]) -> NDArray[np.float64]:
    """``q(0) = -(h_p theta(0) + h_v theta'(0))``: the estimate starts at ``d_hat(0) = 0``."""
    h_p, h_v = par
    return -(h_p * theta0 + h_v * omega0)


def isc_step(theta: float, omega: float, z: float, u0: float, par: NDArray[np.float64], row: int,
             i: int) -> tuple[float, float]:
    """ISC as an :data:`AngleLaw`: parameters ``m, phi, theta'(0)`` (``phi`` 0: the pure sign);
    its state is ``z`` with ``z' = u0``."""
    phi = par[row + 1, i]
    surface = sliding_surface(omega, par[row + 2, i], z)
    return isc_law(surface, u0, par[row, i], phi, phi > 0.0), u0


@dataclass(frozen=True)
class PdGains:
    """Nominal PD ``u0 = -k_p (theta - theta_f) - k_v theta'`` (eq. 21), per agent."""

    k_p: NDArray[np.float64]
    k_v: NDArray[np.float64]


@dataclass(frozen=True)
class DobParams:
    """Observer gain ``H = [h_p, h_v]`` per agent (eq. 23); ``H Pi = h_v`` must be > 0."""

    h_p: NDArray[np.float64]
    h_v: NDArray[np.float64]


@dataclass(frozen=True)
class IscParams:
    """Switching gain ``m_i`` and optional boundary layer ``phi_i`` (None: pure sign)."""

    m: NDArray[np.float64]
    phi: NDArray[np.float64] | None


@dataclass(frozen=True)
class MracParams:
    """Adaptation rates, ``Q = q I`` and the normalisation switch (SPEC section 5)."""

    gamma_p: NDArray[np.float64]
    gamma_v: NDArray[np.float64]
    q: float
    normalized: bool


@dataclass(frozen=True)
class MracReference:
    """Per agent: ``A_ref_i = -g_f I - L_ii R(theta_f)``, ``B_ref = R(theta_f)`` and ``P_i`` with
    ``A_ref_i^T P_i + P_i A_ref_i = -Q`` (eq. 43); shapes (n, d, d) and (d, d)."""

    a_ref: NDArray[np.float64]
    b_ref: NDArray[np.float64]
    lyap: NDArray[np.float64]


def mrac_reference(lap: NDArray[np.float64], theta_f: float, g_f: float,
                   axis: NDArray[np.float64], dimension: int, q: float) -> MracReference:
    """Reference models and Lyapunov matrices; :class:`NotApplicable` naming the first agent whose
    ``A_ref_i`` is not Hurwitz (the Lyapunov equation then has no positive definite solution)."""
    if not q > 0:
        raise InvalidDesign("q", "Q = q I needs q > 0")
    rot = rotation(theta_f, axis, dimension)
    eye = np.eye(dimension)
    a_ref = np.array([-g_f * eye - lap[i, i] * rot for i in range(lap.shape[0])])
    for i, a in enumerate(a_ref):
        worst = float(np.linalg.eigvals(a).real.max())
        # An eigenvalue mu_a = -L_ii puts A_ref_i exactly on the axis: round-off decides its sign.
        if worst >= -HURWITZ_TOL * max(1.0, abs(g_f) + abs(lap[i, i])):
            raise NotApplicable(
                "controllers",
                f"MRAC is not applicable: the reference model A_ref of agent {i} is not Hurwitz "
                f"(eigenvalue real part {worst:.6g} >= 0; needs g_f + L_ii cos(theta_f) > 0)",
            )
    from scipy.linalg import solve_continuous_lyapunov  # only MRAC runs need scipy.linalg

    lyap = np.array([solve_continuous_lyapunov(a.T, -q * eye) for a in a_ref])
    return MracReference(a_ref, rot, 0.5 * (lyap + lyap.transpose(0, 2, 1)))


def _rk4_amplification(z: NDArray[np.complex128]) -> NDArray[np.float64]:
    """|R(z)| for classical RK4, ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``."""
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def adaptation_jacobian(a_ref: NDArray[np.float64], lyap: NDArray[np.float64],
                        p: NDArray[np.float64], pj: NDArray[np.float64],
                        gamma_p: float, gamma_v: float, m2: float) -> NDArray[np.float64]:
    """Jacobian of one agent's error/adaptation loop ``e' = A_ref e + dK_p p + dK_v pJ``,
    ``dK' = -Gamma P e (.)^T / m2`` in the state ``(e, vec dK_p, vec dK_v)`` (row-major vec),
    positions frozen: the fast part of the MRAC dynamics."""
    d = p.size
    size = d + 2 * d * d
    jac = np.zeros((size, size))
    jac[:d, :d] = a_ref
    jac[:d, d:d + d * d] = np.kron(np.eye(d), p[None, :])  # (dK_p p)_r = sum_c K[r, c] p_c
    jac[:d, d + d * d:] = np.kron(np.eye(d), pj[None, :])
    jac[d:d + d * d, :d] = -gamma_p / m2 * np.kron(lyap, p[:, None])  # K[r,c]' = -g (P e)_r p_c
    jac[d + d * d:, :d] = -gamma_v / m2 * np.kron(lyap, pj[:, None])
    return jac


def largest_stable_dt(jac: NDArray[np.float64]) -> float:
    """Largest RK4 step with ``|R(lambda dt)| <= 1`` for every eigenvalue of ``jac`` (bisection on
    the step; marginal eigenvalues at 0 are ignored)."""
    lam = np.linalg.eigvals(jac)
    lam = lam[np.abs(lam) > 1e-12 * max(1.0, float(np.abs(lam).max()))]
    if lam.size == 0:
        return float("inf")
    lo, hi = 0.0, 4.0 / float(np.abs(lam).max())  # RK4's stability region lies within |z| < 3
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.all(_rk4_amplification(lam * mid) <= 1.0 + 1e-12):
            lo = mid
        else:
            hi = mid
    return lo


def mrac_stable_dt(ref: MracReference, lap: NDArray[np.float64], positions: NDArray[np.float64],
                   mrac: MracParams) -> tuple[float, int]:
    """Largest stable RK4 step of the MRAC loop at the initial positions (n, d), and the agent
    that limits it. The loop ``e'' ~ -Gamma |p|^2 P e / m2`` oscillates at about
    ``sqrt(Gamma |p|^2 lambda_max(P) / m2)``."""
    n = lap.shape[0]
    pj_all = -(lap - np.diag(np.diag(lap))) @ positions  # pJ_i = sum_j a_ij p_j
    best, agent = float("inf"), 0
    for i in range(n):
        p, pj = positions[i], pj_all[i]
        m2 = 1.0 + float(p @ p + pj @ pj) if mrac.normalized else 1.0
        jac = adaptation_jacobian(ref.a_ref[i], ref.lyap[i], p, pj,
                                  float(mrac.gamma_p[i]), float(mrac.gamma_v[i]), m2)
        dt = largest_stable_dt(jac)
        if dt < best:
            best, agent = dt, i
    return best, agent


# An angle law: (theta, theta', own state, u0, parameter rows, its first row, agent) -> (u, own
# state'); ``par[row + k, i]`` is agent i's value of the law's k-th parameter. The kernel compiles
# it (and the plain functions it calls) for one agent's floats.
AngleLaw = Callable[[float, float, float, float, NDArray[np.float64], int, int],
                    tuple[float, float]]
# The own state's value at t = 0 from theta(0), theta'(0) and the law's parameters (n each).
InitialState = Callable[[NDArray[np.float64], NDArray[np.float64],
                         tuple[NDArray[np.float64], ...]], NDArray[np.float64]]
# Where a controller acts: on the gain angle through an AngleLaw (the registry's extension
# point), on the velocity through MRAC's adaptation (the kernel's _mrac), or nowhere (fixed gains).
Kind = Literal["angle", "mrac", "fixed"]


@dataclass(frozen=True)
class LineStyle:
    """How every figure draws a system: a hex colour (matplotlib and plotly read it), matplotlib's
    ``linestyle`` (a name or an (offset, on-off) pattern) and plotly's matching ``dash`` (a name
    or a px list: the named dashes leave 10-px gaps, so a line that oscillates every few pixels
    read as broken), the matplotlib width and plotly's in the report's distance panel;
    ``order``: lower is drawn first (wide lines beneath narrow ones)."""

    color: str
    linestyle: str | tuple[float, tuple[float, ...]]
    dash: str
    width: float
    error_width: float
    order: int


@dataclass(frozen=True)
class Controller:
    """One entry of :data:`REGISTRY`.

    ``state`` names the blocks after the positions, each with its multiplicity ("p": d values per
    agent, "k": d x d, "1": one); an ``angle`` controller has ``theta``, ``omega`` and its own
    state. ``parameters`` are the per-agent values its law reads, in row order: one of
    ``defaults`` (not settable from a design document), else a number of the step model
    (``h_v``, ``m``, ``omega0``, ...), else a per-agent field of the simulation section.
    """

    name: str
    label: str
    kind: Kind
    style: LineStyle
    state: tuple[tuple[str, str], ...]
    law: AngleLaw | None = None
    initial: InitialState | None = None
    parameters: tuple[str, ...] = ()
    defaults: Mapping[str, float] = field(default_factory=dict)


def _angle_state(own: str) -> tuple[tuple[str, str], ...]:
    return (("theta", "1"), ("omega", "1"), (own, "1"))


# The controllers in the step model's order (gtp.analysis.simulation lays out their state blocks
# in it, every table lists them in it). DOB and ISC often coincide: DOB's wide line lies beneath
# ISC's dots in the paper figures, ISC is drawn wide beneath DOB in the report.
REGISTRY: dict[str, Controller] = {c.name: c for c in (
    Controller("dob", "DOB", "angle", LineStyle("#1f77b4", "-", "solid", 2.6, 1.5, 2),
               _angle_state("q"), dob_step, dob_initial, ("h_p", "h_v")),
    Controller("isc", "ISC", "angle", LineStyle("#ff7f0e", (0, (1, 1.5)), "dot", 1.4, 4.5, 3),
               _angle_state("z"), isc_step, parameters=("m", "phi", "omega0")),
    Controller("mrac", "MRAC", "mrac", LineStyle("#2ca02c", "-.", "dashdot", 1.4, 1.5, 1),
               (("p_ref", "p"), ("k_p", "k"), ("k_v", "k"))),
    Controller("fixed", "fixed gains", "fixed",
               LineStyle("#d62728", (0, (6, 2, 1, 2)), "6px,2px,1.5px,2px", 1.0, 1.5, 0), ()),
)}
# The paper's four: what a comparison runs when the document names none.
CONTROLLERS: tuple[str, ...] = tuple(REGISTRY)


def register(controller: Controller) -> None:
    """Add a controller (an ``angle`` one: the kernel has no code of its own for another kind)."""
    if controller.name in REGISTRY or controller.name == "reference":
        raise ValueError(f"controller {controller.name!r} is registered already")
    if controller.kind != "angle" or controller.law is None:
        raise ValueError("only an angle controller with its law can be registered")
    if controller.state[:2] != _angle_state("")[:2] or len(controller.state) != 3:
        raise ValueError("an angle controller's state is theta, omega and one own state")
    REGISTRY[controller.name] = controller


def names() -> tuple[str, ...]:
    """Every registered controller, in the step model's order."""
    return tuple(REGISTRY)


def of_kind(kind: Kind) -> tuple[str, ...]:
    return tuple(name for name, c in REGISTRY.items() if c.kind == kind)


def parameter_values(controller: Controller, values: Callable[[str], Any], n: int
                     ) -> tuple[NDArray[np.float64], ...]:
    """The law's parameters as n values each: ``values(name)`` (None: absent, 0) or, for a name
    of ``defaults``, its default."""
    out = []
    for name in controller.parameters:
        value = controller.defaults[name] if name in controller.defaults else values(name)
        out.append(np.broadcast_to(np.asarray(0.0 if value is None else value,
                                              dtype=np.float64), (n,)))
    return tuple(out)
