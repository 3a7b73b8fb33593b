"""`gtp check FILE... [--junit PATH] [--markdown PATH] [--suggest]`: evaluate each design's
requirements.

Exit 0 when every requirement of every design holds, 1 when one fails (each failure is printed on
stderr with the measured and the required value), 2 when a file is invalid input. Every file is
checked either way, and the JSON report goes to stdout. With ``--suggest``, a design failing
``min_margin`` is also synthesised (`gtp design`): the weights and the margin they reach are
printed and added to its JSON entry as ``suggestion`` (the exit code stays that of the check).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gtp.errors import InvalidDesign
from gtp.service.cli.output import emit_json

if TYPE_CHECKING:
    from gtp.core.requirements import DesignReport
    from gtp.core.schemas.design import DesignDocument

EXIT_OK, EXIT_FAILED, EXIT_INVALID = 0, 1, 2


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE",
                        help="design documents (JSON or YAML, '-' for stdin)")
    parser.add_argument("--junit", metavar="PATH",
                        help="also write a JUnit XML report (one testcase per requirement)")
    parser.add_argument("--markdown", metavar="PATH",
                        help="also write a markdown summary (for a pull-request comment)")
    parser.add_argument("--suggest", action="store_true",
                        help="for a design failing min_margin, synthesise edge weights "
                             "(gtp design) and print them with the margin they reach")


def main(args: argparse.Namespace) -> int:
    from gtp.core.loading import load_design
    from gtp.core.requirements import CheckRun, DesignReport, check_design, junit_xml, markdown

    reports, designs = [], {}
    for source in args.files:
        try:
            design = load_design(source)
        except InvalidDesign as err:
            reports.append(DesignReport(source, error=str(err)))
            continue
        designs[len(reports)] = design
        reports.append(check_design(design, source))
    run = CheckRun(tuple(reports))
    if args.junit:
        _write(args.junit, "--junit", junit_xml(run))
    if args.markdown:
        _write(args.markdown, "--markdown", markdown(run).encode("utf-8"))
    suggestions = ({k: suggest(designs[k], reports[k]) for k in designs
                    if _fails_margin(reports[k])} if args.suggest else {})
    report_json = run.as_json()
    for k, suggestion in suggestions.items():
        report_json["designs"][k]["suggestion"] = suggestion
    emit_json(report_json)
    for k, report in enumerate(run.reports):
        if report.error is not None:
            sys.stderr.write(f"error: {report.error}\n")
        for check in report.checks:
            if not check.passed:
                sys.stderr.write(f"FAIL {report.source}: {check.detail}\n")
        if k in suggestions:
            sys.stderr.write(_suggestion_line(report.source, suggestions[k]) + "\n")
    if run.counts["errors"]:
        return EXIT_INVALID
    return EXIT_OK if run.passed else EXIT_FAILED


def _write(path: str, option: str, content: bytes) -> None:
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(content)
    except OSError as err:
        raise InvalidDesign(option, f"cannot write {path} ({err.strerror or err})") from None


def _fails_margin(report: DesignReport) -> bool:
    return any(c.requirement == "min_margin" and not c.passed for c in report.checks)


def suggest(design: DesignDocument, report: DesignReport) -> dict[str, Any]:
    """`gtp design` on a design failing min_margin: the weights and whether they pass (the
    entry ``suggestion`` of the JSON report)."""
    from gtp.core.schemas.synthesis import DesignResponse
    from gtp.core.tasks import run_task

    required = next(c.required for c in report.checks if c.requirement == "min_margin")
    assert isinstance(required, float)
    result = run_task("design", design)
    assert isinstance(result, DesignResponse)
    after = result.after
    return {"weights": [e.model_dump(mode="json") for e in after.weights],
            "margin": after.margin.to_dict(), "before": result.before.margin.to_dict(),
            "improvement": result.improvement, "status": result.status,
            "passes": after.margin.bound >= required, "required": required}


def _suggestion_line(source: str, s: dict[str, Any]) -> str:
    weights = ", ".join(f"{e['from']}->{e['to']}: {e['weight']:.4g}" for e in s["weights"])
    verdict = "passes" if s["passes"] else "still fails"
    return (f"SUGGEST {source}: weights {weights} reach eps* = {s['margin']['bound']:.4g} rad "
            f"(was {s['before']['bound']:.4g}; required >= {s['required']:.4g}: {verdict}; "
            f"synthesis {s['status']}); `gtp design {source} --out NEW.json` writes the design")
