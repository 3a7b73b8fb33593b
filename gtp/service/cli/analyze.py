"""`gtp analyze FILE [--plots DIR] [--html PATH] [--series K]`: every analysis together."""

from __future__ import annotations

import argparse
from pathlib import Path

from gtp.service.cli.output import emit_json
from gtp.service.cli.simulate import add_series_option, check_series, progress_bar
from gtp.service.loading import load_design
from gtp.service.tasks import run_task


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="design document (JSON or YAML, '-' for stdin)")
    parser.add_argument("--plots", metavar="DIR", default=None,
                        help="write the paper's figures as PNG files into DIR")
    parser.add_argument("--html", metavar="PATH", default=None,
                        help="also write the interactive, self-contained HTML report to PATH")
    add_series_option(parser)
    parser.set_defaults(parser_error=parser.error)


def main(args: argparse.Namespace) -> int:
    check_series(args.parser_error, args.series)
    label = "<stdin>" if args.file == "-" else Path(args.file).name
    doc = run_task("analyze", load_design(args.file), plots=args.plots, series=args.series,
                   progress=progress_bar("simulating"), html=args.html, label=label)
    emit_json(doc.model_dump(mode="json", exclude_none=True))
    return 0
