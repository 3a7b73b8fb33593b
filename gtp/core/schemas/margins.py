"""Result of `gtp margins` / `POST /v1/margins` / `gtp.margins` (SPEC sections 4, 6 and 8)."""

from __future__ import annotations

from html import escape
from typing import Literal

from pydantic import Field

from gtp.core.results import Result, short
from gtp.core.schemas.common import ComplexNumber, FloatArray, FloatMatrix, MaybeFloatArray

ModeName = Literal["a", "b"]
AnyMode = Literal["a", "b", "other"]


class ExtremeOut(Result):
    title = "ExtremeResult"

    mode: AnyMode = Field(description="the branch: critical mode a or b, or another slow mode")
    nominal: ComplexNumber = Field(description="the branch's eigenvalue at dtheta = 0")
    direction: Literal["max", "min"] = Field(
        description="max: largest Re(lambda_k) on the box; min: smallest")
    rate: float = Field(description="Re(lambda_k) of the branch at delta_theta (followed from "
                                    "its nominal eigenvalue)")
    delta_theta: FloatArray = Field(
        description="the maximising (or minimising) dtheta per agent (rad)")
    status: str = Field(description="optimiser status (IPOPT or L-BFGS-B) of that run")


class WorstCaseOut(Result):
    title = "WorstCaseResult"

    alpha: float = Field(description="worst spectral abscissa: the largest real part of ANY "
                                     "eigenvalue of A(theta_f + dtheta) on the box (1/s)")
    beta: float = Field(description="largest decay rate -min Re(lambda_k) of the two critical "
                                    "modes on the box, followed by continuation (1/s)")
    delta_theta: FloatArray = Field(description="witness of alpha (rad), inside the box")
    mode: AnyMode = Field(description="the mode reaching alpha: critical a or b, or 'other' "
                                      "(see `nominal`)")
    nominal: ComplexNumber = Field(description="that mode's eigenvalue at dtheta = 0")
    omega: float | None = Field(description="nominal frequency of that mode when critical "
                                            "(rad/s); null for another mode")
    eigenvalue: ComplexNumber = Field(description="eigenvalue of A at the witness (Re = alpha)")
    beta_mode: ModeName = Field(description="critical mode reaching beta")
    beta_delta_theta: FloatArray = Field(description="witness of beta (rad)")
    status: str = Field(description="optimiser status of the run that produced alpha")
    extremes: list[ExtremeOut] = Field(
        description="max of each branch followed (a, b and the slowest others), min of a and b")
    reason: str | None = Field(None, description="a near-degenerate cluster around a critical "
                                                 "mode (its labels rest on continuation); null "
                                                 "when there is none")


class CertifiedOut(Result):
    title = "CertifiedResult"

    alpha_upper: float | None = Field(
        description="growth-rate bound valid for every time-varying dtheta(t) in the box (1/s); "
                    "null when nothing could be certified (see `reason`)")
    gap: float | None = Field(description="alpha_upper / alpha (null when alpha = 0 or failed)")
    circular: float | None = Field(
        None, description="bound on the C^n (x) r part (common Lyapunov matrix)")
    axis: float | None = Field(None, description="bound on the axis part -min g_i (3-D only)")
    critical: float | None = Field(
        None, description="the structured bound's critical-pair node alone (the limit of "
                          "`circular` as the coupling to the other modes vanishes)")
    lmi_lower: float | None = Field(
        None, description="largest gamma Clarabel reported the LMI infeasible at (a solver "
                          "claim, not certified): the bisection's floor (SDP only)")
    status: Literal["certified", "failed"] = Field(
        description="'certified' when alpha_upper is given, 'failed' otherwise (see `reason`)")
    method: Literal["structured", "riccati", "sdp"] | None = Field(
        None, description="which bound is reported: the structured modal bound (every size), "
                          "the full-matrix Riccati bound (up to 200 agents) or the SDP (small "
                          "designs), whichever is tightest")
    sdp_status: str | None = Field(
        None, description="Clarabel status of the SDP behind its bound (re-verified in numpy); "
                          "null when the SDP was not run")
    solves: int = Field(0, description="SDPs solved in the bisection on gamma")
    reason: str | None = Field(None, description="why nothing could be certified")


class MarginOut(Result):
    title = "MarginResult"

    bound: float = Field(description="attained margin eps*: largest uniform bound with "
                                     "max(alpha, beta) * horizon <= ln(1 + tolerance) (rad)")
    horizon: float = Field(description="mission horizon T (s), from uncertainty.horizon")
    tolerance: float = Field(description="radius tolerance tau, from uncertainty.tolerance")
    rate_limit: float = Field(description="ln(1 + tolerance) / horizon (1/s)")
    guaranteed_bound: float | None = Field(
        description="same with alpha_upper in place of alpha (growth certified for "
                    "time-varying errors; the decay side uses the attained beta); null when no "
                    "bound could be certified (see `guaranteed_reason`)")
    guaranteed_reason: str | None = Field(None, description="why guaranteed_bound is null")
    normalized: float = Field(
        description="eps* / bound, bound the largest per-agent bound analysed (>= 1: the bound "
                    "is tolerated; the normalised margin MATLAB's robstab reports)")
    guaranteed_normalized: float | None = Field(
        description="guaranteed_bound / bound (null with guaranteed_bound)")
    per_agent: MaybeFloatArray = Field(
        description="eps_i*: the largest |dtheta_i| with only agent i perturbed that keeps the "
                    "pattern (rad); null when no error below 3 rad on agent i loses it or when "
                    "not computed (see `per_agent_reason`)")
    per_agent_reason: list[str | None] = Field(
        description="why per_agent[i] is null (null where it is a number)")
    binding: str | None = Field(
        None, description="what reaches the rate limit at eps*: the growth of mode a, b or "
                          "another mode (its nominal eigenvalue), or the decay of mode a or b")


class SweepPointOut(Result):
    title = "SweepPointResult"

    bound: float = Field(description="uniform bound eps (rad)")
    alpha: float = Field(description="worst-case growth rate at eps, every mode (1/s)")
    mode: AnyMode = Field("a", description="the mode reaching alpha")
    beta: float = Field(description="worst-case decay rate at eps (1/s)")
    alpha_upper: float | None = Field(
        description="certified growth bound at eps (1/s); null where nothing was certified")


class OtherModeOut(Result):
    title = "OtherModeResult"

    nominal: ComplexNumber = Field(description="its eigenvalue at dtheta = 0 (1/s)")
    rate: FloatArray = Field(description="dRe(lambda)/dtheta_i per agent (1/s/rad)")


class MarginsResponse(Result):
    """``gtp.MarginsResult``: worst case, certified bound, margin eps* and sensitivities for
    one bound and pair, and the sweep when asked for (``gtp margins``, ``POST /v1/margins``).

    Attributes
    ----------
    pair : int
    bound : float or numpy.ndarray
        The eps analysed (rad), as given.
    worst_case : WorstCaseResult
        ``alpha``, ``beta``, ``delta_theta`` (array), ``eigenvalue`` (complex), ``extremes``.
    certified : CertifiedResult
        ``alpha_upper``, ``gap``, ``status``, ``reason``.
    margin : MarginResult
        ``bound`` (eps*), ``guaranteed_bound``, ``horizon``, ``tolerance``, ``rate_limit``.
    sensitivity : numpy.ndarray, shape (n, 2)
    most_sensitive_agent : int
    sweep : list of SweepPointResult or None
    """

    docstring_for_python = True
    title = "MarginsResult"

    pair: int = Field(description="index of the feasible pair analysed")
    bound: float | FloatArray = Field(description="the eps analysed, as given (rad)")
    worst_case: WorstCaseOut = Field(
        description="worst-case growth and decay rates over the box (IPOPT)")
    certified: CertifiedOut = Field(
        description="certified growth bound for time-varying errors (SDP)")
    margin: MarginOut = Field(
        description="the largest uniform bound keeping the radius within tolerance")
    sensitivity: FloatMatrix = Field(
        description="agent-major: [dRe(lambda_a)/dtheta_i, dRe(lambda_b)/dtheta_i] per agent")
    most_sensitive_agent: int = Field(description="agent with the largest |sensitivity|")
    sensitivity_other: OtherModeOut | None = Field(
        None, description="the slowest non-critical mode: its nominal eigenvalue and "
                          "dRe(lambda)/dtheta_i per agent")
    sweep: list[SweepPointOut] | None = Field(
        None, description="with --sweep EPS_MIN EPS_MAX [K]: alpha, beta and alpha_upper at K "
                          "log-spaced uniform bounds (the curve eps* is read from); else null")

    def __repr__(self) -> str:
        wc, cert = self.worst_case, self.certified
        upper = cert.status if cert.alpha_upper is None else f"{cert.alpha_upper:.5g}"
        return (f"MarginsResult(pair={self.pair}, bound={short(self.bound)}, "
                f"alpha={wc.alpha:.5g}, beta={wc.beta:.5g}, alpha_upper={upper}, "
                f"margin={self.margin.bound:.5g})")

    def _repr_html_(self) -> str:
        wc, cert, marg = self.worst_case, self.certified, self.margin
        rows = [("pair", self.pair), ("bound (rad)", short(self.bound)),
                ("alpha (1/s)", short(wc.alpha)), ("beta (1/s)", short(wc.beta)),
                ("alpha_upper (1/s)", short(cert.alpha_upper)), ("gap", short(cert.gap)),
                ("margin eps* (rad)", short(marg.bound)),
                ("most sensitive agent", self.most_sensitive_agent)]
        body = "".join(f"<tr><th style='text-align:left'>{k}</th><td>{escape(str(v))}</td></tr>"
                       for k, v in rows)
        return f"<table><caption>MarginsResult</caption>{body}</table>"
