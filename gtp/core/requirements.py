"""Evaluating a design's ``requirements`` (SPEC section 6) for ``gtp check``, plus the JUnit XML
and markdown reports CI systems show.

Each requirement becomes one :class:`Check` (the two controller requirements one per controller):
- ``min_feasible_pairs``: number of feasible (mu_a, mu_b) pairs >= the minimum.
- ``min_margin``: the attained margin eps* (``margins`` task, ``margin.bound``: the largest uniform
  bound with max(alpha, beta) T <= ln(1 + tau) for the design's horizon T and tolerance tau)
  >= the minimum.
- ``min_delay_margin``: the delay margin h* (``delay`` task, ``margin.h_star``: the first uniform
  communication delay at which a root's growth or a critical root's decay, times T, reaches
  ln(1 + tau)) >= the minimum (s).
- ``max_loss_probability``: the upper Clopper-Pearson bound of the loss probability at
  ``uncertainty.bound`` (``probabilistic`` task, ``loss_probability.upper``) <= the maximum.
- ``controllers_keep_formation``: the controller keeps both critical modes (``simulate`` task,
  ``controllers.<name>.kept``: mode amplitude ratios within [1/(1+tau), 1+tau] at t_sim).
- ``controllers_hold_formation``: the controller holds the pattern (``controllers.<name>.holds``:
  the modes' drift, the largest |slope| of ln r_k(t) over the last half of the run, times the
  horizon T within ln(1 + tau); a one-time rescaling during the transient is allowed).
Both come from one simulation of the controllers either names; a failed check's detail says by
how much it missed.

A requirement that cannot be evaluated because the design has no answer for it (no feasible pair
at the chosen index, MRAC not applicable, a solver failure) fails: CI must not pass a design whose
property could not be shown. Invalid input is not a failure but an error (``InvalidDesign``).
"""

from __future__ import annotations

import math
import re
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from html import escape
from typing import Any

from gtp.analysis.metrics import kept_band
from gtp.analysis.modes import rate_limit
from gtp.core.schemas.design import DesignDocument
from gtp.core.schemas.margins import MarginsResponse
from gtp.core.schemas.probabilistic import ProbabilisticResponse
from gtp.core.schemas.simulation import ControllerOut, NotApplicableOut, SimulateResponse
from gtp.core.tasks import run_task
from gtp.core.tasks.context import DesignContext
from gtp.errors import GtpError, InvalidDesign

Measured = int | float | list[float] | None
# (requirement, a controller's metrics, required value, required text, context) -> the check
Judge = Callable[[str, "ControllerOut | NotApplicableOut", Any, str, str], "Check"]


@dataclass(frozen=True)
class Check:
    """One requirement of one design: what was measured against what was required."""

    requirement: str
    passed: bool
    measured: Measured
    required: int | float | list[float]
    measured_text: str
    required_text: str
    context: str = ""
    seconds: float = 0.0

    @property
    def detail(self) -> str:
        verdict = "holds" if self.passed else "FAILS"
        where = f" ({self.context})" if self.context else ""
        return (f"{self.requirement} {verdict}: measured {self.measured_text}, "
                f"required {self.required_text}{where}")

    def as_json(self) -> dict[str, Any]:
        return {"requirement": self.requirement, "passed": self.passed,
                "measured": self.measured, "required": self.required, "detail": self.detail}


@dataclass(frozen=True)
class DesignReport:
    """All checks of one design file, or the reason it could not be checked (``error``):
    ``gtp.CheckResult``, the result of ``gtp.check``.

    ``checks``: one entry per requirement (``requirement``, ``passed``, ``measured``,
    ``required``, ``detail``: one readable line).
    """

    source: str
    checks: tuple[Check, ...] = ()
    error: str | None = None
    seconds: float = 0.0
    label: str | None = None  # the design's `name` (the file name unless the document has one)

    @property
    def name(self) -> str:
        return self.label or self.source

    @property
    def passed(self) -> bool:
        return self.error is None and all(c.passed for c in self.checks)

    def as_json(self) -> dict[str, Any]:
        return {"file": self.source, "name": self.name, "passed": self.passed, "error": self.error,
                "checks": [c.as_json() for c in self.checks]}

    def to_dict(self) -> dict[str, Any]:
        """This design's entry of ``gtp check``'s JSON (``"designs"[k]``)."""
        return self.as_json()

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


@dataclass(frozen=True)
class CheckRun:
    reports: tuple[DesignReport, ...]

    @property
    def counts(self) -> dict[str, int]:
        checks = [c for r in self.reports for c in r.checks]
        return {
            "designs": len(self.reports),
            "checks": len(checks),
            "failed": sum(not c.passed for c in checks),
            "errors": sum(r.error is not None for r in self.reports),
        }

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.reports)

    def as_json(self) -> dict[str, Any]:
        return {"passed": self.passed, "summary": self.counts,
                "designs": [r.as_json() for r in self.reports]}


# --- evaluation ------------------------------------------------------------------------------


def check_design(design: DesignDocument, source: str) -> DesignReport:
    """Evaluate every requirement of ``design``; InvalidDesign from any task makes it an error."""
    start = time.perf_counter()
    ctx = DesignContext(design)
    req = design.requirements
    checks: list[Check] = []
    try:
        if req.min_feasible_pairs is not None:
            checks.append(_timed(lambda: _feasible_pairs(ctx, req.min_feasible_pairs or 0)))
        margins: dict[str, Any] = {}  # one margins run serves both margin requirements
        if req.min_margin is not None:
            checks.append(_timed(lambda: _margin(ctx, float(req.min_margin or 0.0), "bound",
                                                 margins)))
        if req.min_guaranteed_margin is not None:
            checks.append(_timed(lambda: _margin(ctx, float(req.min_guaranteed_margin or 0.0),
                                                 "guaranteed_bound", margins)))
        if req.min_delay_margin is not None:
            checks.append(_timed(lambda: _delay_margin(ctx, float(req.min_delay_margin or 0.0))))
        if req.max_loss_probability is not None:
            checks.append(_timed(lambda: _loss_probability(ctx, float(
                req.max_loss_probability if req.max_loss_probability is not None else 1.0))))
        if req.controllers_keep_formation or req.controllers_hold_formation:
            checks += _formation(design, list(dict.fromkeys(req.controllers_keep_formation or [])),
                                 list(dict.fromkeys(req.controllers_hold_formation or [])))
    except InvalidDesign as err:
        return DesignReport(source, error=f"{source}: {err}", seconds=time.perf_counter() - start,
                            label=design.name)
    return DesignReport(source, tuple(checks), seconds=time.perf_counter() - start,
                        label=design.name)


def _timed(evaluate: Callable[[], Check]) -> Check:
    start = time.perf_counter()
    check = evaluate()
    return _with_time(check, time.perf_counter() - start)


def _with_time(check: Check, seconds: float) -> Check:
    return Check(check.requirement, check.passed, check.measured, check.required,
                 check.measured_text, check.required_text, check.context, seconds)


def _unavailable(requirement: str, required: Any, required_text: str, err: GtpError,
                 context: str = "") -> Check:
    """The failed check for a requirement the design has no answer for."""
    if isinstance(err, InvalidDesign):  # bad input is the caller's error, not a failed check
        raise err
    return Check(requirement, False, None, required, f"nothing (not available: {err})",
                 required_text, context)


def _feasible_pairs(ctx: DesignContext, minimum: int) -> Check:
    count = len(ctx.pairs.pairs)
    return Check("min_feasible_pairs", count >= minimum, count, minimum,
                 f"{count} feasible pair(s)", f">= {minimum}")


MARGIN_REQUIREMENTS = {"bound": ("min_margin", "attained margin eps*"),
                       "guaranteed_bound": ("min_guaranteed_margin", "guaranteed margin")}


def _margin(ctx: DesignContext, minimum: float, key: str, cache: dict[str, Any]) -> Check:
    """min_margin (key "bound") or min_guaranteed_margin ("guaranteed_bound"); the detail names
    what binds at eps* (the growth of a mode, or a critical mode's decay)."""
    name, label = MARGIN_REQUIREMENTS[key]
    unc = ctx.design.uncertainty
    context = f"pair {ctx.design.pair}, horizon T = {unc.horizon:g} s, tolerance {unc.tolerance:g}"
    required_text = f">= {minimum:.4g} rad"
    try:
        if "margins" not in cache:
            cache["margins"] = run_task("margins", ctx)
    except GtpError as err:
        return _unavailable(name, minimum, required_text, err, context)
    margins = cache["margins"]
    assert isinstance(margins, MarginsResponse)
    marg = margins.margin
    binds = f" (binds: {marg.binding})" if marg.binding else ""
    value = marg.bound if key == "bound" else marg.guaranteed_bound
    if value is None:
        why = marg.guaranteed_reason or "not certified"
        return Check(name, False, None, minimum, f"no {label} ({why})", required_text, context)
    return Check(name, value >= minimum, value, minimum, f"{label} = {value:.4g} rad{binds}",
                 required_text, context)


def _delay_margin(ctx: DesignContext, minimum: float) -> Check:
    unc, spec = ctx.design.uncertainty, ctx.design.delay
    context = (f"pair {ctx.design.pair}, {spec.model} model, horizon T = {unc.horizon:g} s, "
               f"tolerance {unc.tolerance:g}")
    required_text = f">= {minimum:.4g} s"
    try:
        doc = run_task("delay", ctx).model_dump(mode="json")
    except GtpError as err:
        return _unavailable("min_delay_margin", minimum, required_text, err, context)
    h_star = doc["margin"]["h_star"]
    if h_star is None:
        return Check("min_delay_margin", False, None, minimum,
                     f"no delay margin: {doc['margin']['reason']}", required_text, context)
    return Check("min_delay_margin", h_star >= minimum, float(h_star), minimum,
                 f"delay margin h* = {h_star:.4g} s", required_text, context)


def _loss_probability(ctx: DesignContext, maximum: float) -> Check:
    """The upper confidence bound of P_lost at uncertainty.bound must be <= the maximum: with
    the confidence c the pattern is lost with probability at most that."""
    unc, spec = ctx.design.uncertainty, ctx.design.probabilistic
    context = (f"pair {ctx.design.pair}, {unc.distribution} errors, bound {unc.bound}, "
               f"confidence {spec.confidence:g}, T = {unc.horizon:g} s, tolerance "
               f"{unc.tolerance:g}")
    required_text = f"upper bound <= {maximum:.4g}"
    try:
        result = run_task("probabilistic", ctx)
    except GtpError as err:
        return _unavailable("max_loss_probability", maximum, required_text, err, context)
    assert isinstance(result, ProbabilisticResponse)
    loss = result.loss_probability
    return Check("max_loss_probability", loss.upper <= maximum, loss.upper, maximum,
                 f"loss probability {loss.estimate:.4g} in [{loss.lower:.4g}, {loss.upper:.4g}] "
                 f"from {result.samples} samples", required_text, context)


def _formation(design: DesignDocument, keep: list[str],
               hold: list[str]) -> list[Check]:
    """One simulation of just the controllers the two requirements name; one check per
    (requirement, controller)."""
    unc = design.uncertainty
    tol = unc.tolerance
    band = list(kept_band(tol))
    limit = rate_limit(unc.horizon, tol)
    keep_text = f"both mode amplitude ratios within [{band[0]:.4g}, {band[1]:.4g}]"
    hold_text = (f"mode drift <= ln(1 + {tol:g}) / T = {limit:.4g} 1/s "
                 f"(T = {unc.horizon:g} s)")
    context = f"t_sim = {design.simulation.t_sim:g} s, tolerance {tol:g}"
    names = list(dict.fromkeys([*keep, *hold]))
    wanted: list[tuple[str, str, Any, str, Judge]] = [
        (_keep_name(n), n, band, keep_text, _kept) for n in keep] + [
        (_hold_name(n), n, limit, hold_text, _holds) for n in hold]
    # Frozen models: copy with just the named controllers (the others would only cost time).
    simulation = design.simulation.model_copy(update={"controllers": names})
    start = time.perf_counter()
    try:
        result = run_task("simulate", design.model_copy(update={"simulation": simulation}))
    except GtpError as err:
        seconds = (time.perf_counter() - start) / len(wanted)
        return [_with_time(_unavailable(req, required, text, err, context), seconds)
                for req, _, required, text, _ in wanted]
    assert isinstance(result, SimulateResponse)
    seconds = (time.perf_counter() - start) / len(wanted)
    return [_with_time(judge(req, result.controllers[n], required, text, context), seconds)
            for req, n, required, text, judge in wanted]


def _keep_name(controller: str) -> str:
    return f"controllers_keep_formation[{controller}]"


def _hold_name(controller: str) -> str:
    return f"controllers_hold_formation[{controller}]"


def _not_applicable(requirement: str, metrics: NotApplicableOut, required: Any,
                    required_text: str, context: str) -> Check:
    return Check(requirement, False, None, required,
                 f"nothing (not applicable: {metrics.reason})", required_text, context)


def _kept(requirement: str, metrics: ControllerOut | NotApplicableOut, band: list[float],
          required_text: str, context: str) -> Check:
    if isinstance(metrics, NotApplicableOut):  # e.g. MRAC with a non-Hurwitz reference model
        return _not_applicable(requirement, metrics, band, required_text, context)
    ratios = [float(r) for r in metrics.mode_amplitude_ratio]  # NaN: a mode not excited
    shown = f"mode amplitude ratios r_a = {ratios[0]:.4g}, r_b = {ratios[1]:.4g}"
    if not metrics.kept:
        # How far outside the band, as a factor: ln r beyond ln(1 + tol).
        worst = max(abs(math.log(r)) if r > 0 else math.inf for r in ratios)
        shown += (f", {math.exp(worst - math.log(band[1])):.4g}x beyond the band"
                  if math.isfinite(worst) else ", a mode not excited or collapsed")
        if metrics.holds:
            shown += " (the pattern holds: a one-time rescaling, see controllers_hold_formation)"
    return Check(requirement, metrics.kept, ratios, band, shown, required_text, context)


def _holds(requirement: str, metrics: ControllerOut | NotApplicableOut, limit: float,
           required_text: str, context: str) -> Check:
    if isinstance(metrics, NotApplicableOut):
        return _not_applicable(requirement, metrics, limit, required_text, context)
    drift = metrics.drift
    if drift is None:
        return Check(requirement, False, None, limit, "nothing (no critical mode excited)",
                     required_text, context)
    shown = f"mode drift {drift:.4g} 1/s"
    if not metrics.holds:
        shown += f", {drift / limit:.4g}x the limit"
    if metrics.holds_reason:
        shown += f" ({metrics.holds_reason})"
    return Check(requirement, metrics.holds, float(drift), limit, shown, required_text, context)


# --- reports ---------------------------------------------------------------------------------


# Characters XML 1.0 cannot hold at all, even escaped: written as \\x.. / \\u.... escapes. A
# design's name cannot hold them (it is validated), but a file name or an echoed key can.
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def _xml_text(text: str) -> str:
    return _NOT_XML.sub(lambda m: repr(m.group())[1:-1], text)


def junit_xml(run: CheckRun) -> bytes:
    """JUnit XML: a testsuite per design file, a testcase per requirement; failures carry the
    measured and the required value, invalid designs are errors."""
    root = ET.Element("testsuites", _suite_attrs("gtp check", run.reports))
    for report in run.reports:
        suite = ET.SubElement(root, "testsuite", _suite_attrs(report.name, [report]))
        if report.name != report.source:
            properties = ET.SubElement(suite, "properties")
            ET.SubElement(properties, "property", name="file", value=report.source)
        if report.error is not None:
            case = ET.SubElement(suite, "testcase", classname=report.source, name="design",
                                 time=f"{report.seconds:.3f}")
            error = ET.SubElement(case, "error", message=report.error, type="InvalidDesign")
            error.text = report.error
            continue
        if not report.checks:
            case = ET.SubElement(suite, "testcase", classname=report.source, name="requirements",
                                 time="0.000")
            ET.SubElement(case, "skipped", message="the design states no requirements")
        for check in report.checks:
            case = ET.SubElement(suite, "testcase", classname=report.source,
                                 name=check.requirement, time=f"{check.seconds:.3f}")
            if not check.passed:
                failure = ET.SubElement(case, "failure", type="RequirementNotMet",
                                        message=check.detail)
                failure.text = (f"measured: {check.measured_text}\n"
                                f"required: {check.required_text}\n"
                                + (f"context: {check.context}\n" if check.context else ""))
    for element in root.iter():
        element.attrib = {k: _xml_text(v) for k, v in element.attrib.items()}
        if element.text:
            element.text = _xml_text(element.text)
    ET.indent(root)
    body: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return body


def _suite_attrs(name: str, reports: Sequence[DesignReport]) -> dict[str, str]:
    checks = [c for r in reports for c in r.checks]
    skipped = sum(r.error is None and not r.checks for r in reports)
    errors = sum(r.error is not None for r in reports)
    return {
        "name": name,
        "tests": str(len(checks) + errors + skipped),
        "failures": str(sum(not c.passed for c in checks)),
        "errors": str(errors),
        "skipped": str(skipped),
        "time": f"{sum(r.seconds for r in reports):.3f}",
    }


def markdown(run: CheckRun) -> str:
    """A pull-request comment: verdict line, one table row per requirement, then the failures."""
    c = run.counts
    if run.passed:
        title = (f"### ✅ gtp check: all {c['checks']} requirement(s) "
                 f"of {c['designs']} design(s) hold")
    else:
        parts = [f"{c['failed']} of {c['checks']} requirement(s) failed"]
        if c["errors"]:
            parts.append(f"{c['errors']} design(s) invalid")
        title = "### ❌ gtp check: " + ", ".join(parts)
    lines = [title, "", "| Design | Requirement | Measured | Required | Result |",
             "|---|---|---|---|---|"]
    for r in run.reports:
        if r.error is not None:
            lines.append(f"| {_code(r.source)} | (design) | invalid input | | ⚠️ error |")
        lines += [
            f"| {_code(r.source)} | {_cell(k.requirement)} | {_cell(k.measured_text)} | "
            f"{_cell(k.required_text)} | {'✅ pass' if k.passed else '❌ **fail**'} |"
            for k in r.checks
        ]
    problems = [f"- {_code(r.source)}: {_cell(r.error)}" for r in run.reports if r.error]
    problems += [f"- {_code(r.source)}: {_cell(k.detail)}"
                 for r in run.reports for k in r.checks if not k.passed]
    if problems:
        lines += ["", "**Details**", "", *problems]
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    """Plain text in a table cell or a list item: one line, its pipes escaped, no raw HTML."""
    one_line = " ".join(_xml_text(text).split())
    return one_line.replace("|", "\\|").replace("<", "&lt;")


def _code(text: str) -> str:
    """``text`` as a code span: fenced by more backticks than it holds, pipes escaped (GFM
    reads a table row's pipes before code spans)."""
    one_line = " ".join(_xml_text(text).split())
    fence = "`" * (max((len(run) for run in re.findall("`+", one_line)), default=0) + 1)
    pad = " " if one_line.startswith("`") or one_line.endswith("`") else ""
    return f"{fence}{pad}{one_line.replace('|', chr(92) + '|')}{pad}{fence}"
