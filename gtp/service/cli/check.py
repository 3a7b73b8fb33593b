"""`gtp check FILE... [--junit PATH] [--markdown PATH]`: evaluate each design's requirements.

Exit 0 when every requirement of every design holds, 1 when one fails (each failure is printed on
stderr with the measured and the required value), 2 when a file is invalid input. Every file is
checked either way, and the JSON report goes to stdout.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gtp.analysis.errors import InvalidDesign
from gtp.service.cli.output import emit_json

EXIT_OK, EXIT_FAILED, EXIT_INVALID = 0, 1, 2


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE",
                        help="design documents (JSON or YAML, '-' for stdin)")
    parser.add_argument("--junit", metavar="PATH",
                        help="also write a JUnit XML report (one testcase per requirement)")
    parser.add_argument("--markdown", metavar="PATH",
                        help="also write a markdown summary (for a pull-request comment)")


def main(args: argparse.Namespace) -> int:
    from gtp.service.checks import CheckRun, DesignReport, check_design, junit_xml, markdown
    from gtp.service.loading import load_design

    reports = []
    for source in args.files:
        try:
            design = load_design(source)
        except InvalidDesign as err:
            reports.append(DesignReport(source, error=str(err)))
            continue
        reports.append(check_design(design, source))
    run = CheckRun(tuple(reports))
    if args.junit:
        _write(args.junit, "--junit", junit_xml(run))
    if args.markdown:
        _write(args.markdown, "--markdown", markdown(run).encode("utf-8"))
    emit_json(run.as_json())
    for report in run.reports:
        if report.error is not None:
            sys.stderr.write(f"error: {report.error}\n")
        for check in report.checks:
            if not check.passed:
                sys.stderr.write(f"FAIL {report.source}: {check.detail}\n")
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
