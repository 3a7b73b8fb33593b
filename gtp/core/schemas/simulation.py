"""Responses of `gtp simulate` / `POST /v1/simulate` and `gtp analyze` (SPEC sections 5, 6)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field


class MetricsOut(BaseModel):
    control_effort: float = Field(
        description="int u^2 dt: angle input (DOB, ISC), corrective velocity (MRAC), 0 (fixed)")
    relative_effort: float = Field(description="control_effort / the largest among controllers")
    gain_variation: float = Field(description="int ||dA_i/dt||_F dt of the agents' gain matrices")
    max_error: float = Field(description="max over time of |p_i - p_ref_i|")
    rms_error: float = Field(description="RMS over time (and agents) of |p_i - p_ref_i|")
    theta_error_final: float = Field(
        description="|theta_i(t_sim) - theta_f| of the gain angle in use (rad)")
    radius_ratio: float = Field(
        description="RMS distance from the origin over the last 20 %, over the reference's")
    mode_amplitude_ratio: list[float | None] = Field(
        description="[r_a, r_b] = |w_k^H x(t_sim)| / |w_k^H x_ref(t_sim)| (null: not excited)")
    kept: bool = Field(description="both mode ratios within [1/(1+tol), 1+tol] at t_sim (the "
                       "paper's end-state test: a one-time rescaling fails it)")
    drift: float | None = Field(
        description="1/s: the largest |least-squares slope| of ln r_k(t) over the last half of "
                    "the run, both critical modes (null: no mode excited)")
    drift_limit: float = Field(
        description="ln(1 + tolerance) / horizon (1/s): the largest drift that holds")
    transient_end: float | None = Field(
        description="s: when every angle error has settled within 2 % of the largest initial "
                    "one (null: never)")
    rescale: list[float | None] = Field(
        description="[r_a, r_b] at transient_end: the one-time rescaling of the transient")
    holds: bool = Field(
        description="drift * horizon <= ln(1 + tolerance): the pattern stops changing")
    holds_reason: str | None = Field(
        None, description="why the pattern does not hold, from what the run measured (null "
                          "when it holds)")


class ControllerOut(MetricsOut):
    applicable: Literal[True] = Field(
        True, description="always true here: the controller could be simulated")
    agent0: MetricsOut = Field(description="the same metrics for agent 0 (the paper's plots)")


class NotApplicableOut(BaseModel):
    applicable: Literal[False] = Field(
        False, description="always false here: the controller could not be simulated")
    reason: str = Field(
        description="why (e.g. a reference model that is not Hurwitz, naming the agent)")


class RunInfo(BaseModel):
    pair: int = Field(description="index of the feasible pair simulated")
    t_sim: float = Field(description="simulated time (s)")
    dt: float = Field(description="RK4 step (s)")
    steps: int = Field(description="RK4 steps taken (grid refined at the input switching times)")
    engine: Literal["compiled", "virtual machine"] = Field(
        description="compiled (CasADi) or its virtual machine")
    seed: int = Field(description="seed of the held white noise")
    initial_positions: str = Field(description="where x(0) came from")
    tolerance: float = Field(description="uncertainty.tolerance used by `kept` and `holds`")
    horizon: float = Field(description="uncertainty.horizon used by `holds` (s)")
    mrac_stable_dt: float | None = Field(
        None, description="largest stable RK4 step of the MRAC loop at x(0) (s)")


class ModeSeriesOut(BaseModel):
    t: list[float] = Field(description="sample times (s) of the critical modes, same run")
    window_start: float = Field(description="where the drift's least-squares window begins (s)")
    log_ratio: dict[str, list[list[float | None]]] = Field(
        description="per controller [ln r_a, ln r_b] per sample (null: mode not excited)")
    slopes: dict[str, list[float | None]] = Field(
        description="per controller the signed slopes of ln r_a, ln r_b over the window (1/s)")
    fit: dict[str, list[list[float] | None]] = Field(
        description="per controller and mode the least-squares line's value at window_start "
                    "and at the end (null: mode not excited)")


class SimulateResponse(BaseModel):
    controllers: dict[str, ControllerOut | NotApplicableOut] = Field(
        description="metrics per controller (dob, isc, mrac, fixed)")
    series: dict[str, list[Any]] | None = Field(
        None, description='{"t": [K+1 times], "reference": [[[x, y, z] per agent] per time], '
                          '<controller>: ...} with --series K')
    modes: ModeSeriesOut | None = Field(
        None, description="ln r_k(t) of every controller behind `drift` (with --series K)")
    info: RunInfo = Field(description="how the run was made")


class AnalyzeResponse(BaseModel):
    spectrum: dict[str, Any] = Field(
        description="the `spectrum` task's document (as POST /v1/spectrum returns)")
    margins: dict[str, Any] = Field(
        description="the `margins` task's document (as POST /v1/margins returns)")
    simulate: SimulateResponse = Field(
        description="the `simulate` task's document (as POST /v1/simulate returns)")
    plots: list[str] | None = Field(None, description="PNG files written (with --plots)")
    report: str | None = Field(None, description="HTML report written (with --html)")
