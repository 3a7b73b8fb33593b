"""Result of `gtp spectrum` / `POST /v1/spectrum` / `gtp.spectrum` (SPEC sections 6 and 8)."""

from __future__ import annotations

from html import escape

from pydantic import Field

from gtp.core.results import Result, short
from gtp.core.schemas.common import ComplexArray, ComplexNumber, FloatArray


class PatternOut(Result):
    title = "PatternResult"

    ratio: float = Field(description="omega_a / omega_b")
    closed: bool = Field(description="ratio rational within tolerance: the curve closes")
    fraction: list[int] | None = Field(None, description="[p, q] with ratio = p/q when closed")
    period: float | None = Field(None, description="period of the closed curve (s)")


class AnnulusOut(Result):
    title = "AnnulusResult"

    radius_a: FloatArray = Field(description="per agent: radius of the omega_a circle")
    radius_b: FloatArray = Field(description="per agent: radius of the omega_b circle")
    inner: FloatArray = Field(description="per agent: inner annulus radius |r_a - r_b|")
    outer: FloatArray = Field(description="per agent: outer annulus radius r_a + r_b")


class PairOut(Result):
    """A feasible pair (mu_a, mu_b), its critical gains and the pattern they make."""

    docstring_for_python = True
    title = "PairResult"

    index: int = Field(description="index of this feasible pair (the design's `pair` selects one)")
    mu_a: ComplexNumber = Field(description="first eigenvalue of -L of the pair")
    mu_b: ComplexNumber = Field(description="second eigenvalue of -L of the pair")
    theta_f: float = Field(description="critical angle (rad), pi/2 - arg(mu_a - mu_b)")
    g_f: float = Field(description="critical gain Re(mu_a e^{i theta_f})")
    omega: FloatArray = Field(description="[omega_a, omega_b] = Im(mu_k e^{i theta_f}) (rad/s)")
    mirror_of: int | None = Field(description="index of the conjugate (mirror) design")
    pattern: PatternOut = Field(
        description="the steady pattern: frequency ratio, closed or annulus-filling")
    annulus: AnnulusOut | None = Field(None, description="with initial_positions only")


class RejectedOut(Result):
    title = "RejectedResult"

    mu_a: ComplexNumber = Field(description="first end of the rejected hull edge")
    mu_b: ComplexNumber = Field(description="second end of the rejected hull edge")
    reason: str = Field(description="why the edge cannot produce a pattern")


class SpectrumResponse(Result):
    """``gtp.SpectrumResult``: eigenvalues of -L, the feasible pairs with their critical gains
    and patterns, the rejected hull edges (``gtp spectrum``, ``POST /v1/spectrum``).

    Attributes
    ----------
    n, dimension : int
    eigenvalues : numpy.ndarray of complex
        The eigenvalues of -L.
    pairs : list of PairResult
        ``index``, ``mu_a``, ``mu_b`` (complex), ``theta_f``, ``g_f``, ``omega`` (array),
        ``mirror_of``, ``pattern``, ``annulus``.
    rejected : list of RejectedResult
        ``mu_a``, ``mu_b``, ``reason``.
    """

    docstring_for_python = True
    title = "SpectrumResult"

    n: int = Field(description="number of agents")
    dimension: int = Field(description="2 or 3")
    eigenvalues: ComplexArray = Field(description="eigenvalues of -L")
    pairs: list[PairOut] = Field(
        description="feasible (mu_a, mu_b) pairs, clockwise around the hull from 0")
    rejected: list[RejectedOut] = Field(
        description="every other hull edge, with the reason it fails")

    def __repr__(self) -> str:
        return (f"SpectrumResult(n={self.n}, dimension={self.dimension}, "
                f"{len(self.pairs)} feasible pair(s), {len(self.rejected)} rejected edge(s))")

    def _repr_html_(self) -> str:
        head = "".join(f"<th>{h}</th>" for h in
                       ("pair", "mu_a", "mu_b", "theta_f", "g_f", "omega_a", "omega_b"))
        rows = "".join(
            f"<tr><td>{p.index}</td><td>{escape(short(p.mu_a))}</td>"
            f"<td>{escape(short(p.mu_b))}</td><td>{p.theta_f:.7g}</td><td>{p.g_f:.7g}</td>"
            f"<td>{p.omega[0]:.7g}</td><td>{p.omega[1]:.7g}</td></tr>" for p in self.pairs)
        return (f"<p>Spectrum of -L: n = {self.n}, dimension {self.dimension}, "
                f"{len(self.pairs)} feasible pair(s), {len(self.rejected)} rejected edge(s)</p>"
                f"<table><tr>{head}</tr>{rows}</table>")
