"""Feasible eigenvalue pairs, critical gains and the trochoid pattern (paper eqs. 9-13).

For an ordered pair (mu_a, mu_b) the critical gains are (SPEC section 3)
``theta_f = pi/2 - arg(mu_a - mu_b)`` and ``g_f = Re(mu_a e^{i theta_f})`` (paper eq. 12),
which put ``mu_a e^{i theta_f} - g_f = i omega_a`` and ``mu_b e^{i theta_f} - g_f = i omega_b``
on the imaginary axis. The eigenvalues of A are ``mu_i rho - g_f`` (paper eq. 11) and the
spectrum is closed under conjugation, so every eigenvalue of A has real part
``Re(mu_j e^{i theta_f}) - g_f`` for some j (or ``Re(mu_j) - g_f`` in 3-D). Hence the pair is
feasible exactly when (mu_a, mu_b) is an edge of the convex hull of the spectrum, away from 0,
with no third eigenvalue on it, simple endpoints and distinct nonzero frequencies. Conditions
(9) and (13) of the paper are a special case.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.network import gain_for_angle
from gtp.analysis.rotation import rotation_eigenvector
from gtp.analysis.spectrum import REPEAT_TOL, Spectrum
from gtp.errors import InfeasibleRequest, InvalidDesign

COLLINEAR_TOL = 1e-8  # relative to the spectral radius
FREQUENCY_TOL = 1e-8


def wrap_angle(angle: float) -> float:
    """Wrap to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


@dataclass(frozen=True)
class CriticalGains:
    theta_f: float
    g_f: float
    omega_a: float
    omega_b: float


def critical_gains(mu_a: complex, mu_b: complex) -> CriticalGains:
    """theta_f = pi/2 - arg(mu_a - mu_b), g_f = Re(mu_a e^{i theta_f}) (paper eq. 12), and the two
    frequencies omega_k = Im(mu_k e^{i theta_f})."""
    theta = wrap_angle(math.pi / 2 - cmath.phase(mu_a - mu_b))
    rot = cmath.exp(1j * theta)
    return CriticalGains(
        theta_f=theta,
        g_f=(mu_a * rot).real,
        omega_a=(mu_a * rot).imag,
        omega_b=(mu_b * rot).imag,
    )


@dataclass(frozen=True)
class Pair:
    """A feasible design: A(theta_f, g_f) has exactly the four simple imaginary-axis eigenvalues
    +-i omega_a, +-i omega_b and every other eigenvalue in the open left half-plane."""

    index: int
    mu_a: complex
    mu_b: complex
    theta_f: float
    g_f: float
    omega_a: float
    omega_b: float
    mirror_of: int | None


@dataclass(frozen=True)
class Rejection:
    """A convex-hull edge that cannot produce a pattern, with the reason."""

    mu_a: complex
    mu_b: complex
    reason: str


@dataclass(frozen=True)
class PairAnalysis:
    pairs: tuple[Pair, ...]
    rejected: tuple[Rejection, ...]

    def pair(self, index: int) -> Pair:
        """The design with this index, or :class:`InfeasibleRequest` naming what exists."""
        if not self.pairs:
            raise InfeasibleRequest("pair", "the graph has no feasible eigenvalue pair")
        if not 0 <= index < len(self.pairs):
            last = len(self.pairs) - 1
            raise InfeasibleRequest(
                "pair", f"index {index} is out of range: feasible pairs are 0..{last}"
            )
        return self.pairs[index]


def _cross(o: complex, a: complex, b: complex) -> float:
    return (a - o).real * (b - o).imag - (a - o).imag * (b - o).real


def _hull_clockwise_from_origin(points: NDArray[np.complex128], tol: float) -> list[complex]:
    """Convex hull vertices (Andrew's monotone chain), listed clockwise starting at the origin,
    which is always the unique rightmost vertex of a Laplacian spectrum. A point within ``tol`` of
    the line through its neighbours is dropped, so rounding cannot split one edge in two."""
    pts = sorted({(p.real, p.imag) for p in points})
    cpts = [complex(x, y) for x, y in pts]
    if len(cpts) <= 2:
        return cpts[::-1]

    def chain(seq: list[complex]) -> list[complex]:
        out: list[complex] = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-2], out[-1], p) <= tol * abs(p - out[-2]):
                out.pop()
            out.append(p)
        return out

    lower, upper = chain(cpts), chain(cpts[::-1])
    ccw = lower[:-1] + upper[:-1]
    clockwise = ccw[::-1]
    start = int(np.argmin([abs(p) for p in clockwise]))
    return clockwise[start:] + clockwise[:start]


def _rejection_reason(
    mu_a: complex, mu_b: complex, gains: CriticalGains, spec: Spectrum
) -> str | None:
    tol = COLLINEAR_TOL * spec.scale
    ftol = FREQUENCY_TOL * spec.scale
    mu = spec.eigenvalues
    if gains.g_f <= tol:
        return "touches the origin: the edge passes through mu = 0, so g_f would be 0"
    near = np.abs(mu[:, None] - np.array([mu_a, mu_b])[None, :]) <= REPEAT_TOL * spec.scale
    if np.any(spec.multiplicity[near.any(axis=1)] > 1):
        return "repeated eigenvalue: an endpoint is not simple"
    support = gain_for_angle(mu, gains.theta_f)
    if np.count_nonzero(support >= gains.g_f - tol) > 2:
        return "collinear third eigenvalue: another eigenvalue lies on the edge"
    if abs(gains.omega_a) <= ftol or abs(gains.omega_b) <= ftol:
        return "zero-frequency mode: an imaginary-axis eigenvalue would sit at 0 (double)"
    if abs(abs(gains.omega_a) - abs(gains.omega_b)) <= ftol:
        return "equal frequencies: |omega_a| = |omega_b|, the axis eigenvalues would be double"
    return None


def feasible_pairs(spec: Spectrum) -> PairAnalysis:
    """All feasible (mu_a, mu_b) pairs (SPEC section 3), ordered clockwise around the hull from the
    origin, and every rejected hull edge with its reason. A real spectrum (undirected graph) has
    no feasible pair: the hull degenerates to a segment through 0."""
    hull = _hull_clockwise_from_origin(spec.eigenvalues, COLLINEAR_TOL * spec.scale)
    if len(hull) == 2:
        edges = [(hull[0], hull[1])]
    else:
        edges = list(zip(hull, hull[1:] + hull[:1], strict=True))
    found: list[tuple[complex, complex, CriticalGains]] = []
    rejected: list[Rejection] = []
    for mu_a, mu_b in edges:
        gains = critical_gains(mu_a, mu_b)
        if gains.g_f < 0:  # only for the degenerate segment: walk it the other way
            mu_a, mu_b = mu_b, mu_a
            gains = critical_gains(mu_a, mu_b)
        reason = _rejection_reason(mu_a, mu_b, gains, spec)
        if reason is None:
            found.append((mu_a, mu_b, gains))
        else:
            rejected.append(Rejection(mu_a, mu_b, reason))
    pairs = []
    for k, (mu_a, mu_b, g) in enumerate(found):
        mirror = next(
            (j for j, (a2, b2, _) in enumerate(found)
             if j != k and abs(a2 - mu_b.conjugate()) + abs(b2 - mu_a.conjugate())
             <= COLLINEAR_TOL * spec.scale),
            None,
        )
        pairs.append(Pair(k, mu_a, mu_b, g.theta_f, g.g_f, g.omega_a, g.omega_b, mirror))
    return PairAnalysis(tuple(pairs), tuple(rejected))


@dataclass(frozen=True)
class Pattern:
    """Steady motion: the sum of two rotations at omega_a and omega_b about the axis."""

    omega_a: float
    omega_b: float
    ratio: float
    closed: bool
    ratio_fraction: tuple[int, int] | None
    period: float | None


def describe_pattern(pair: Pair, tolerance: float = 1e-6, max_denominator: int = 100) -> Pattern:
    """Frequency ratio ``omega_a / omega_b``; the curve is closed when the ratio is p/q within
    ``tolerance`` (q <= max_denominator), with period ``2 pi q / |omega_b|``; otherwise it densely
    covers an annulus."""
    ratio = pair.omega_a / pair.omega_b
    frac = Fraction(ratio).limit_denominator(max_denominator)
    closed = abs(ratio - float(frac)) <= tolerance * max(1.0, abs(ratio))
    period = 2.0 * math.pi * frac.denominator / abs(pair.omega_b) if closed else None
    return Pattern(
        omega_a=pair.omega_a,
        omega_b=pair.omega_b,
        ratio=ratio,
        closed=closed,
        ratio_fraction=(frac.numerator, frac.denominator) if closed else None,
        period=period,
    )


@dataclass(frozen=True)
class CriticalModes:
    """Eigenvalues ``i omega_a, i omega_b`` of A(theta_f) with right vectors ``u_k (x) r`` and left
    vectors ``y_k (x) r`` (rows), scaled so that ``left[k]^H right[k] = 1``."""

    eigenvalues: NDArray[np.complex128]
    right: NDArray[np.complex128]
    left: NDArray[np.complex128]
    agent_right: NDArray[np.complex128]  # u_k, shape (2, n)


def _null_vectors(
    matrix: NDArray[np.complex128], mu: complex, scale: float
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Right and left eigenvectors (u, y: ``matrix u = mu u``, ``y^H matrix = mu y^H``) for the
    simple eigenvalue ``mu`` by shifted inverse iteration on both sides with one LU (an explicit
    inverse costs 3x an LU: at n = 1000 four of them took ~4 s CPU). The start vector is
    generic so that it is not orthogonal to the eigenvector even for circulant graphs."""
    from scipy.linalg import lu_factor, lu_solve  # here: pattern.py is on every start-up path

    n = matrix.shape[0]
    shift = mu + 1e-10 * scale * (1 + 1j)
    lu = lu_factor(matrix - shift * np.eye(n))
    start = np.exp(1j * np.sqrt(2.0) * np.arange(n)) * (1.0 + np.arange(n) / n)
    u, y = start, start
    for _ in range(3):
        u = lu_solve(lu, u)
        u /= np.linalg.norm(u)
        y = lu_solve(lu, y, trans=2)  # (matrix - shift)^H: the left side, shift conjugated
        y /= np.linalg.norm(y)
    return u.astype(np.complex128), y.astype(np.complex128)


def critical_modes(
    lap: NDArray[np.float64], pair: Pair, axis: NDArray[np.float64], dimension: int
) -> CriticalModes:
    """Right and left eigenvectors of the two critical modes from the n x n Laplacian."""
    neg = -np.asarray(lap, dtype=np.complex128)
    scale = max(1.0, abs(pair.mu_a), abs(pair.mu_b))
    r = rotation_eigenvector(axis, dimension)
    rights, lefts, agents = [], [], []
    for mu in (pair.mu_a, pair.mu_b):
        u, y = _null_vectors(neg, mu, scale)  # y^H (-L) = mu y^H
        y = y / np.vdot(y, u).conjugate()  # y^H u = 1 (and r^H r = 1)
        rights.append(np.outer(u, r).ravel())
        lefts.append(np.outer(y, r).ravel())
        agents.append(u)
    rot = cmath.exp(1j * pair.theta_f)
    eig = np.array([mu * rot - pair.g_f for mu in (pair.mu_a, pair.mu_b)])
    return CriticalModes(eig, np.array(rights), np.array(lefts), np.array(agents))


@dataclass(frozen=True)
class AnnulusRadii:
    """Per agent: radius of the omega_a and omega_b circles and the annulus they sweep."""

    radius_a: NDArray[np.float64]
    radius_b: NDArray[np.float64]
    inner: NDArray[np.float64]
    outer: NDArray[np.float64]


def annulus_radii(modes: CriticalModes, initial_positions: NDArray[np.float64]) -> AnnulusRadii:
    """Modal decomposition of the steady motion: agent i moves on
    ``2 Re(c_a u_{a,i} r e^{i omega_a t}) + 2 Re(c_b u_{b,i} r e^{i omega_b t})`` with
    ``c_k = w_k^H x(0)``; each term is a circle of radius ``sqrt(2) |c_k u_{k,i}|``."""
    x0 = np.asarray(initial_positions, dtype=np.float64)
    n = modes.agent_right.shape[1]
    if x0.ndim != 2 or x0.shape[0] != n:
        raise InvalidDesign("initial_positions", f"must have one row per agent ({n})")
    coeff = modes.left.conj() @ x0.reshape(-1)
    radii = math.sqrt(2.0) * np.abs(coeff[:, None] * modes.agent_right)
    return AnnulusRadii(radii[0], radii[1], np.abs(radii[0] - radii[1]), radii[0] + radii[1])
