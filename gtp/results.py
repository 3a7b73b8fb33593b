"""Typed results of the Python API: attribute access over the documents the CLI prints.

Each result wraps the task's response model (the JSON contract of SPEC section 6) and converts
on access: ``{"re", "im"}`` becomes a Python ``complex``, a list of numbers (or of lists of
numbers) a numpy array, a nested document another result object. ``to_dict()`` is exactly the
JSON of the matching ``gtp`` command. Result classes are matched to response models by
``model``: a task's result class is a subclass naming its model, with annotations for the
attributes worth typing (any other field of the model is reachable too).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property
from html import escape
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

from gtp.core.schemas.common import Complex
from gtp.core.schemas.margins import (
    CertifiedOut,
    ExtremeOut,
    MarginOut,
    MarginsResponse,
    WorstCaseOut,
)
from gtp.core.schemas.simulation import (
    AnalyzeResponse,
    ControllerOut,
    MetricsOut,
    ModeSeriesOut,
    NotApplicableOut,
    RunInfo,
    SimulateResponse,
)
from gtp.core.schemas.spectrum import (
    AnnulusOut,
    PairOut,
    PatternOut,
    RejectedOut,
    SpectrumResponse,
)
from gtp.core.schemas.synthesis import ConstraintOut, DesignPoint, DesignResponse

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from gtp.api import Design
    from gtp.core.requirements import Check, DesignReport

_VIEWS: dict[type[BaseModel], type[Result]] = {}


def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _numeric(items: Sequence[Any]) -> bool:
    """Numbers, or equally long lists of numbers, all the way down (an array, not a record)."""
    if all(_is_number(x) for x in items):
        return True
    if not all(isinstance(x, list) and x for x in items):
        return False
    return len({len(x) for x in items}) == 1 and all(_numeric(x) for x in items)


def convert(value: Any) -> Any:
    """A response field as a Python user wants it (see the module docstring)."""
    if isinstance(value, Complex):
        return complex(value.re, value.im)
    if isinstance(value, BaseModel):
        return _VIEWS.get(type(value), Result)(value)
    if isinstance(value, list):
        if value and all(isinstance(x, Complex) for x in value):
            return np.array([complex(x.re, x.im) for x in value])
        if value and _numeric(value):
            return np.array(value, dtype=np.float64)
        return [convert(x) for x in value]
    if isinstance(value, dict):
        return {k: convert(v) for k, v in value.items()}
    return value


def _short(value: Any) -> str:
    """A value in a repr: numbers to 5 significant digits, long arrays by their shape."""
    if isinstance(value, float):
        return f"{value:.5g}"
    if isinstance(value, complex):
        return f"{value.real:.5g}{value.imag:+.5g}j"
    if isinstance(value, np.ndarray):
        if value.size > 4 or value.ndim > 1:
            return f"array(shape={value.shape})"
        return "[" + ", ".join(_short(complex(x) if np.iscomplexobj(x) else float(x))
                               for x in value) + "]"
    if isinstance(value, Result):
        return f"{type(value).__name__}(...)"
    if isinstance(value, list | dict):
        return f"<{len(value)} {'items' if isinstance(value, list) else 'entries'}>"
    return repr(value)


class Result:
    """A task's response with attribute access, ``to_dict()``, a short repr and HTML."""

    model: ClassVar[type[BaseModel] | None] = None
    exclude_none: ClassVar[bool] = False  # the command drops null keys (simulate, analyze)
    figure: ClassVar[str | None] = None  # the function of gtp.figures.plot drawing it

    def __init__(self, document: BaseModel) -> None:
        self._document = document
        self._converted: dict[str, Any] = {}  # a long series is converted once, not per access

    def __init_subclass__(cls) -> None:
        super().__init_subclass__()
        if cls.model is not None:
            _VIEWS[cls.model] = cls

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            value = getattr(self._document, name)
        except AttributeError:
            fields = ", ".join(type(self._document).model_fields)
            raise AttributeError(f"{type(self).__name__} has no attribute {name!r}; it has "
                                 f"{fields}") from None
        if name not in self._converted:
            self._converted[name] = convert(value)
        return self._converted[name]

    def __dir__(self) -> list[str]:
        return sorted({*super().__dir__(), *type(self._document).model_fields})

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Result) and self._document == other._document

    __hash__ = None  # type: ignore[assignment]

    @property
    def document(self) -> BaseModel:
        """The underlying response model (pydantic), as the REST API returns it."""
        return self._document

    def to_dict(self) -> dict[str, Any]:
        """Exactly the JSON document of the matching ``gtp`` command (a plain dict)."""
        data: dict[str, Any] = self._document.model_dump(mode="json",
                                                         exclude_none=self.exclude_none)
        return data

    def plot(self) -> Figure:
        """A matplotlib Figure of the result (needs matplotlib: the ``plots`` extra)."""
        if self.figure is None:
            raise TypeError(f"{type(self).__name__} has no figure; plot the whole result")
        from gtp.figures import plot as plotting

        fig: Figure = getattr(plotting, self.figure)(self)
        return fig

    def _fields(self) -> dict[str, Any]:
        """What the repr shows: the scalar fields and short arrays."""
        out = {}
        for name in type(self._document).model_fields:
            value = getattr(self, name)
            if value is not None and not isinstance(value, list | dict | Result):
                out[name] = value
        return out

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={_short(v)}" for k, v in self._fields().items())
        return f"{type(self).__name__}({inner})"

    def _repr_html_(self) -> str:
        rows = "".join(f"<tr><th style='text-align:left'>{escape(k)}</th>"
                       f"<td>{escape(_short(v))}</td></tr>" for k, v in self._fields().items())
        return f"<table><caption>{escape(type(self).__name__)}</caption>{rows}</table>"


# --- spectrum --------------------------------------------------------------------------------


class PatternResult(Result):
    model = PatternOut
    ratio: float
    closed: bool
    fraction: NDArray[np.float64] | None
    period: float | None


class AnnulusResult(Result):
    model = AnnulusOut
    radius_a: NDArray[np.float64]
    radius_b: NDArray[np.float64]
    inner: NDArray[np.float64]
    outer: NDArray[np.float64]


class PairResult(Result):
    """A feasible pair (mu_a, mu_b), its critical gains and the pattern they make."""

    model = PairOut
    index: int
    mu_a: complex
    mu_b: complex
    theta_f: float
    g_f: float
    omega: NDArray[np.float64]
    mirror_of: int | None
    pattern: PatternResult
    annulus: AnnulusResult | None


class RejectedResult(Result):
    model = RejectedOut
    mu_a: complex
    mu_b: complex
    reason: str


class SpectrumResult(Result):
    """Eigenvalues of -L, the feasible pairs with their critical gains, the rejected edges."""

    model = SpectrumResponse
    figure = "spectrum_figure"  # eigenvalues of -L, feasible pairs, rejected hull edges
    n: int
    dimension: int
    eigenvalues: NDArray[np.complex128]
    pairs: list[PairResult]
    rejected: list[RejectedResult]

    def __repr__(self) -> str:
        return (f"SpectrumResult(n={self.n}, dimension={self.dimension}, "
                f"{len(self.pairs)} feasible pair(s), {len(self.rejected)} rejected edge(s))")

    def _repr_html_(self) -> str:
        head = "".join(f"<th>{h}</th>" for h in
                       ("pair", "mu_a", "mu_b", "theta_f", "g_f", "omega_a", "omega_b"))
        rows = "".join(
            f"<tr><td>{p.index}</td><td>{_short(p.mu_a)}</td><td>{_short(p.mu_b)}</td>"
            f"<td>{p.theta_f:.7g}</td><td>{p.g_f:.7g}</td><td>{p.omega[0]:.7g}</td>"
            f"<td>{p.omega[1]:.7g}</td></tr>" for p in self.pairs)
        return (f"<p>Spectrum of -L: n = {self.n}, dimension {self.dimension}, "
                f"{len(self.pairs)} feasible pair(s), {len(self.rejected)} rejected edge(s)</p>"
                f"<table><tr>{head}</tr>{rows}</table>")


# --- margins ---------------------------------------------------------------------------------


class ExtremeResult(Result):
    model = ExtremeOut
    mode: str
    direction: str
    rate: float
    delta_theta: NDArray[np.float64]
    status: str


class WorstCaseResult(Result):
    model = WorstCaseOut
    alpha: float
    beta: float
    delta_theta: NDArray[np.float64]
    mode: str
    omega: float
    eigenvalue: complex
    beta_mode: str
    beta_delta_theta: NDArray[np.float64]
    status: str
    extremes: list[ExtremeResult]


class CertifiedResult(Result):
    model = CertifiedOut
    alpha_upper: float | None
    gap: float | None
    status: str
    reason: str | None


class MarginResult(Result):
    model = MarginOut
    bound: float
    horizon: float
    tolerance: float
    rate_limit: float
    guaranteed_bound: float | None


class MarginsResult(Result):
    """Worst case, certified bound, margin eps* and sensitivities for one bound and pair."""

    model = MarginsResponse
    figure = "margins_figure"  # per-agent sensitivities of both critical modes
    pair: int
    bound: float | NDArray[np.float64]
    worst_case: WorstCaseResult
    certified: CertifiedResult
    margin: MarginResult
    sensitivity: NDArray[np.float64]
    most_sensitive_agent: int

    def __repr__(self) -> str:
        wc, cert = self.worst_case, self.certified
        upper = cert.status if cert.alpha_upper is None else f"{cert.alpha_upper:.5g}"
        return (f"MarginsResult(pair={self.pair}, bound={_short(self.bound)}, "
                f"alpha={wc.alpha:.5g}, beta={wc.beta:.5g}, alpha_upper={upper}, "
                f"margin={self.margin.bound:.5g})")

    def _repr_html_(self) -> str:
        wc, cert, marg = self.worst_case, self.certified, self.margin
        rows = [("pair", self.pair), ("bound (rad)", _short(self.bound)),
                ("alpha (1/s)", _short(wc.alpha)), ("beta (1/s)", _short(wc.beta)),
                ("alpha_upper (1/s)", _short(cert.alpha_upper)), ("gap", _short(cert.gap)),
                ("margin eps* (rad)", _short(marg.bound)),
                ("most sensitive agent", self.most_sensitive_agent)]
        body = "".join(f"<tr><th style='text-align:left'>{k}</th><td>{escape(str(v))}</td></tr>"
                       for k, v in rows)
        return f"<table><caption>MarginsResult</caption>{body}</table>"


# --- design (weight synthesis) --------------------------------------------------------------


class DesignPointResult(Result):
    model = DesignPoint
    pair: int
    omega: NDArray[np.float64]
    ratio: float
    settling: float
    sensitivity: float
    margin: MarginResult

    @property
    def weights(self) -> dict[tuple[int, int], float]:
        """``{(from, to): weight}`` of every allowed edge."""
        return {(e.source, e.target): e.weight for e in self.document.weights}  # type: ignore[attr-defined]


class ConstraintResult(Result):
    model = ConstraintOut
    name: str
    holds: bool
    holds_reason: str | None


class DesignResult(Result):
    """Synthesised weights (``gtp design``): the new design, its analysis before and after, the
    margin improvement and every constraint as measured on the new design."""

    model = DesignResponse
    figure = "design_figure"  # both spectra and both margin curves
    before: DesignPointResult
    after: DesignPointResult
    improvement: float | None
    improvement_basis: str
    status: str
    reason: str
    constraints: list[ConstraintResult]

    @property
    def design(self) -> Design:
        """The new design (validated), ready for :func:`gtp.margins` and the rest."""
        from gtp.api import load_design

        return load_design(self.document.design)  # type: ignore[attr-defined]

    @property
    def before_design(self) -> Design:
        """The input design: the new one with the input's weights and pair."""
        design = self.design
        edges = [{"from": s, "to": t, "weight": w} for (s, t), w in self.before.weights.items()]
        return design.updated(graph={"edges": edges, "n": design.n}, pair=self.before.pair)

    def __repr__(self) -> str:
        improved = "n/a" if self.improvement is None else f"{self.improvement:.3g}x"
        held = sum(c.holds for c in self.constraints)
        return (f"DesignResult(status={self.status!r}, improvement={improved} "
                f"({self.improvement_basis}), margin {self.before.margin.bound:.4g} -> "
                f"{self.after.margin.bound:.4g} rad, {held} of {len(self.constraints)} "
                "constraint(s) hold)")


# --- simulation ------------------------------------------------------------------------------


class MetricsResult(Result):
    model = MetricsOut
    control_effort: float
    relative_effort: float
    gain_variation: float
    max_error: float
    rms_error: float
    theta_error_final: float
    radius_ratio: float
    mode_amplitude_ratio: list[float | None] | NDArray[np.float64]
    kept: bool
    drift: float | None
    drift_limit: float
    transient_end: float | None
    rescale: list[float | None] | NDArray[np.float64]
    holds: bool


class ControllerResult(MetricsResult):
    model = ControllerOut  # type: ignore[assignment]  # a subclass of MetricsOut
    applicable: bool
    agent0: MetricsResult


class NotApplicableResult(Result):
    model = NotApplicableOut
    applicable: bool
    reason: str


class RunInfoResult(Result):
    model = RunInfo


class ModeSeriesResult(Result):
    """ln r_k(t) of every controller (the samples behind ``drift``)."""

    model = ModeSeriesOut
    t: NDArray[np.float64]
    window_start: float
    log_ratio: dict[str, NDArray[np.float64]]
    slopes: dict[str, NDArray[np.float64]]
    fit: dict[str, NDArray[np.float64]]


class SimulationResult(Result):
    """Metrics of every controller against the reference (and the series, when asked for)."""

    model = SimulateResponse
    exclude_none = True
    figure = "simulation_figure"  # paths against the reference (with series), metrics
    controllers: dict[str, ControllerResult | NotApplicableResult]
    series: dict[str, NDArray[np.float64]] | None
    modes: ModeSeriesResult | None
    info: RunInfoResult

    def __repr__(self) -> str:
        parts = []
        for name, c in self.controllers.items():
            if isinstance(c, ControllerResult):
                parts.append(f"{name}: {'kept' if c.kept else 'lost'}, "
                             f"{'holds' if c.holds else 'drifts'}, "
                             f"effort {c.relative_effort:.3g}, error {c.max_error:.3g}")
            else:
                parts.append(f"{name}: not applicable")
        return "SimulationResult(" + "; ".join(parts) + ")"

    def _repr_html_(self) -> str:
        keys = ("kept", "holds", "drift", "relative_effort", "control_effort", "max_error",
                "rms_error", "radius_ratio")
        head = "<th>controller</th>" + "".join(f"<th>{k}</th>" for k in keys)
        rows = ""
        for name, c in self.controllers.items():
            if isinstance(c, ControllerResult):
                cells = "".join(f"<td>{escape(_short(getattr(c, k)))}</td>" for k in keys)
            else:
                cells = f"<td colspan={len(keys)}>not applicable: {escape(c.reason)}</td>"
            rows += f"<tr><td>{escape(name)}</td>{cells}</tr>"
        return f"<table><caption>SimulationResult</caption><tr>{head}</tr>{rows}</table>"


class AnalysisResult(Result):
    """Spectrum, margins and the simulated comparison of one design."""

    model = AnalyzeResponse
    exclude_none = True
    figure = "analysis_figure"  # spectrum, sensitivities, controllers side by side
    simulate: SimulationResult
    plots: list[str] | None

    @cached_property
    def spectrum(self) -> SpectrumResult:
        return SpectrumResult(SpectrumResponse.model_validate(self.document_part("spectrum")))

    @cached_property
    def margins(self) -> MarginsResult:
        return MarginsResult(MarginsResponse.model_validate(self.document_part("margins")))

    def document_part(self, name: str) -> dict[str, Any]:
        """One task's document inside the analysis (as JSON)."""
        part: dict[str, Any] = getattr(self._document, name)
        return part

    def __repr__(self) -> str:
        return f"AnalysisResult(\n  {self.spectrum!r},\n  {self.margins!r},\n  {self.simulate!r})"

    def _repr_html_(self) -> str:
        return "".join(part._repr_html_() for part in (self.spectrum, self.margins,
                                                       self.simulate))


# --- requirements ----------------------------------------------------------------------------


class CheckResult:
    """The design's requirements, each measured against what it requires (``gtp check``)."""

    def __init__(self, report: DesignReport) -> None:
        self.report = report

    @property
    def passed(self) -> bool:
        """Every requirement holds (and the design could be checked)."""
        return self.report.passed

    @property
    def checks(self) -> tuple[Check, ...]:
        """One entry per requirement: ``requirement``, ``passed``, ``measured``, ``required``,
        ``detail`` (one readable line)."""
        return self.report.checks

    @property
    def error(self) -> str | None:
        """Why the design could not be checked, if it could not."""
        return self.report.error

    def to_dict(self) -> dict[str, Any]:
        """This design's entry of ``gtp check``'s JSON (``"designs"[k]``)."""
        return self.report.as_json()

    def __repr__(self) -> str:
        if self.error is not None:
            return f"CheckResult(error={self.error!r})"
        held = sum(c.passed for c in self.checks)
        return (f"CheckResult(passed={self.passed}, {held} of {len(self.checks)} "
                f"requirement(s) hold)")

    def _repr_html_(self) -> str:
        rows = "".join(f"<tr><td>{escape(c.requirement)}</td>"
                       f"<td>{'holds' if c.passed else '<b>FAILS</b>'}</td>"
                       f"<td>{escape(c.measured_text)}</td><td>{escape(c.required_text)}</td></tr>"
                       for c in self.checks)
        head = "<tr><th>requirement</th><th></th><th>measured</th><th>required</th></tr>"
        return f"<table><caption>{escape(repr(self))}</caption>{head}{rows}</table>"
