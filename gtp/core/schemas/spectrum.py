"""Response of `gtp spectrum` / `POST /v1/spectrum` (SPEC section 6)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from gtp.core.schemas.common import Complex


class PatternOut(BaseModel):
    ratio: float = Field(description="omega_a / omega_b")
    closed: bool = Field(description="ratio rational within tolerance: the curve closes")
    fraction: list[int] | None = Field(None, description="[p, q] with ratio = p/q when closed")
    period: float | None = Field(None, description="period of the closed curve (s)")


class AnnulusOut(BaseModel):
    radius_a: list[float] = Field(description="per agent: radius of the omega_a circle")
    radius_b: list[float] = Field(description="per agent: radius of the omega_b circle")
    inner: list[float] = Field(description="per agent: inner annulus radius |r_a - r_b|")
    outer: list[float] = Field(description="per agent: outer annulus radius r_a + r_b")


class PairOut(BaseModel):
    index: int = Field(description="index of this feasible pair (the design's `pair` selects one)")
    mu_a: Complex = Field(description="first eigenvalue of -L of the pair")
    mu_b: Complex = Field(description="second eigenvalue of -L of the pair")
    theta_f: float = Field(description="critical angle (rad), pi/2 - arg(mu_a - mu_b)")
    g_f: float = Field(description="critical gain Re(mu_a e^{i theta_f})")
    omega: list[float] = Field(description="[omega_a, omega_b] = Im(mu_k e^{i theta_f}) (rad/s)")
    mirror_of: int | None = Field(description="index of the conjugate (mirror) design")
    pattern: PatternOut = Field(
        description="the steady pattern: frequency ratio, closed or annulus-filling")
    annulus: AnnulusOut | None = Field(None, description="with initial_positions only")


class RejectedOut(BaseModel):
    mu_a: Complex = Field(description="first end of the rejected hull edge")
    mu_b: Complex = Field(description="second end of the rejected hull edge")
    reason: str = Field(description="why the edge cannot produce a pattern")


class SpectrumResponse(BaseModel):
    n: int = Field(description="number of agents")
    dimension: int = Field(description="2 or 3")
    eigenvalues: list[Complex] = Field(description="eigenvalues of -L")
    pairs: list[PairOut] = Field(
        description="feasible (mu_a, mu_b) pairs, clockwise around the hull from 0")
    rejected: list[RejectedOut] = Field(
        description="every other hull edge, with the reason it fails")
