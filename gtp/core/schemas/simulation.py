"""Results of `gtp simulate` / `POST /v1/simulate` / `gtp.simulate` and `gtp analyze` (SPEC
sections 5, 6 and 8)."""

from __future__ import annotations

from html import escape
from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field, PlainSerializer, WithJsonSchema

from gtp.core.results import Result, short
from gtp.core.schemas.common import FloatArray, FloatArrayND, MaybeFloatArray, MaybeFloatMatrix
from gtp.core.schemas.delay import DelayResponse
from gtp.core.schemas.margins import MarginsResponse
from gtp.core.schemas.spectrum import SpectrumResponse


class MetricsOut(Result):
    title = "MetricsResult"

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
    mode_amplitude_ratio: MaybeFloatArray = Field(
        description="[r_a, r_b] = |w_k^H x(t_sim)| / |w_k^H x_ref(t_sim)| (null: not excited)")
    kept: bool = Field(description="both mode ratios within [1/(1+tol), 1+tol] at t_sim (the "
                       "paper's end-state test: a one-time rescaling fails it)")
    drift: float | None = Field(
        None, description="1/s: the largest |least-squares slope| of ln r_k(t) over the last "
                          "half of the run, both critical modes (null: no mode excited)")
    drift_limit: float = Field(
        description="ln(1 + tolerance) / horizon (1/s): the largest drift that holds")
    # Null keys are dropped from the simulate JSON, so every nullable field has a default.
    transient_end: float | None = Field(
        None, description="s: when every angle error has settled within 2 % of the largest "
                          "initial one (null: never)")
    rescale: MaybeFloatArray = Field(
        description="[r_a, r_b] at transient_end: the one-time rescaling of the transient")
    holds: bool = Field(
        description="drift * horizon <= ln(1 + tolerance): the pattern stops changing")
    holds_reason: str | None = Field(
        None, description="why the pattern does not hold, from what the run measured (null "
                          "when it holds)")


class ControllerOut(MetricsOut):
    title = "ControllerResult"

    applicable: Literal[True] = Field(
        True, description="always true here: the controller could be simulated")
    agent0: MetricsOut = Field(description="the same metrics for agent 0 (the paper's plots)")


class NotApplicableOut(Result):
    title = "NotApplicableResult"

    applicable: Literal[False] = Field(
        False, description="always false here: the controller could not be simulated")
    reason: str = Field(
        description="why (e.g. a reference model that is not Hurwitz, naming the agent)")


class RunInfo(Result):
    title = "RunInfoResult"

    pair: int = Field(description="index of the feasible pair simulated")
    t_sim: float = Field(description="simulated time (s)")
    dt: float = Field(description="RK4 step (s)")
    steps: int = Field(description="RK4 steps taken (grid refined at the input switching times)")
    seed: int = Field(description="seed of the held white noise")
    initial_positions: str = Field(description="where x(0) came from")
    tolerance: float = Field(description="uncertainty.tolerance used by `kept` and `holds`")
    horizon: float = Field(description="uncertainty.horizon used by `holds` (s)")
    axis: list[float] = Field(
        description="the unit rotation axis: the pattern turns in the plane orthogonal to it")
    mrac_stable_dt: float | None = Field(
        None, description="largest stable RK4 step of the MRAC loop at x(0) (s)")


class ModeSeriesOut(Result):
    title = "ModeSeriesResult"

    t: FloatArray = Field(description="sample times (s) of the critical modes, same run")
    window_start: float = Field(description="where the drift's least-squares window begins (s)")
    log_ratio: dict[str, MaybeFloatMatrix] = Field(
        description="per controller [ln r_a, ln r_b] per sample (null: mode not excited)")
    slopes: dict[str, MaybeFloatArray] = Field(
        description="per controller the signed slopes of ln r_a, ln r_b over the window (1/s)")
    fit: dict[str, list[list[float] | None]] = Field(
        description="per controller and mode the least-squares line's value at window_start "
                    "and at the end (null: mode not excited)")


class SimulateResponse(Result):
    """``gtp.SimulationResult``: metrics of every controller against the reference, and the
    series when asked for (``gtp simulate``, ``POST /v1/simulate``).

    Attributes
    ----------
    controllers : dict of ControllerResult or NotApplicableResult
        ``kept``, ``holds``, ``drift``, ``relative_effort``, ``max_error``,
        ``mode_amplitude_ratio`` (array, NaN where a mode is not excited), ...
    series : dict of numpy.ndarray or None
        ``"t"`` and, per system, positions of shape (K + 1, n, dimension).
    modes : ModeSeriesResult or None
    info : RunInfoResult
    """

    docstring_for_python = True
    exclude_none: ClassVar[bool] = True
    title = "SimulationResult"

    controllers: dict[str, ControllerOut | NotApplicableOut] = Field(
        description="metrics per controller (dob, isc, mrac, fixed)")
    series: dict[str, FloatArrayND] | None = Field(
        None, description='{"t": [K+1 times], "reference": [[[x, y, z] per agent] per time], '
                          '<controller>: ...} with --series K')
    modes: ModeSeriesOut | None = Field(
        None, description="ln r_k(t) of every controller behind `drift` (with --series K)")
    info: RunInfo = Field(description="how the run was made")

    def __repr__(self) -> str:
        parts = []
        for name, c in self.controllers.items():
            if isinstance(c, ControllerOut):
                parts.append(f"{name}: {'kept' if c.kept else 'lost'}, "
                             f"effort {c.relative_effort:.3g}, error {c.max_error:.3g}")
            else:
                parts.append(f"{name}: not applicable")
        return "SimulationResult(" + "; ".join(parts) + ")"

    def _repr_html_(self) -> str:
        keys = ("kept", "relative_effort", "control_effort", "max_error", "rms_error",
                "radius_ratio")
        head = "<th>controller</th>" + "".join(f"<th>{k}</th>" for k in keys)
        rows = ""
        for name, c in self.controllers.items():
            if isinstance(c, ControllerOut):
                cells = "".join(f"<td>{escape(short(getattr(c, k)))}</td>" for k in keys)
            else:
                cells = f"<td colspan={len(keys)}>not applicable: {escape(c.reason)}</td>"
            rows += f"<tr><td>{escape(name)}</td>{cells}</tr>"
        return f"<table><caption>SimulationResult</caption><tr>{head}</tr>{rows}</table>"



def _whole(part: Result) -> dict[str, Any]:
    data: dict[str, Any] = part.model_dump(mode="json")
    return data


# The spectrum and margins parts of an analysis are typed results in Python; in JSON each is its
# task's whole document (nulls kept: the analysis drops only its own null keys), documented as
# an object in OpenAPI as it always was (its route documents its fields).
_WHOLE = PlainSerializer(_whole)


def _object(title: str) -> WithJsonSchema:
    return WithJsonSchema({"additionalProperties": True, "title": title, "type": "object"})


class AnalyzeResponse(Result):
    """``gtp.AnalysisResult``: spectrum, margins, delay and the simulated comparison of one
    design (``gtp analyze``, ``POST /v1/analyze``).

    Attributes
    ----------
    spectrum : SpectrumResult
    margins : MarginsResult
    delay : DelayResult
    simulate : SimulationResult
    plots : list of str or None
        PNG files written (``plots=``).
    report : str or None
        HTML report written (``html=``).
    """

    docstring_for_python = True
    exclude_none: ClassVar[bool] = True
    title = "AnalysisResult"

    spectrum: Annotated[SpectrumResponse, _WHOLE, _object("Spectrum")] = Field(
        description="the `spectrum` task's document (as POST /v1/spectrum returns)")
    margins: Annotated[MarginsResponse, _WHOLE, _object("Margins")] = Field(
        description="the `margins` task's document (as POST /v1/margins returns)")
    delay: Annotated[DelayResponse, _WHOLE, _object("Delay")] = Field(
        description="the `delay` task's document (as POST /v1/delay returns)")
    simulate: SimulateResponse = Field(
        description="the `simulate` task's document (as POST /v1/simulate returns)")
    plots: list[str] | None = Field(None, description="PNG files written (with --plots)")
    report: str | None = Field(None, description="HTML report written (with --html)")

    def __repr__(self) -> str:
        return (f"AnalysisResult(\n  {self.spectrum!r},\n  {self.margins!r},\n  {self.delay!r},"
                f"\n  {self.simulate!r})")

    def _repr_html_(self) -> str:
        return "".join(part._repr_html_() for part in (self.spectrum, self.margins, self.delay,
                                                       self.simulate))
