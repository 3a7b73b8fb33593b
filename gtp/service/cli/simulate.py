"""`gtp simulate FILE [--series K]`: DOB, ISC, MRAC and fixed gains against the reference."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from gtp.service.cli.output import emit_json
from gtp.service.loading import load_design
from gtp.service.tasks import run_task


def add_series_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--series", type=int, metavar="K", default=None,
        help="also output every agent's position at K+1 equally spaced times (K >= 1)",
    )


def check_series(parser_error: Callable[[str], None], k: int | None) -> None:
    if k is not None and not 1 <= k <= 100_000:
        parser_error(f"--series: K must be in 1..100000, got {k}")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="design document (JSON or YAML, '-' for stdin)")
    add_series_option(parser)
    parser.set_defaults(parser_error=parser.error)


def progress_bar(label: str) -> Callable[[int, int], None] | None:
    """A one-line bar on stderr, only when stderr is a terminal (never in pipes or logs)."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        width = 30
        filled = width * done // max(total, 1)
        sys.stderr.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] "
                         f"{100 * done // max(total, 1):3d}%")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def main(args: argparse.Namespace) -> int:
    check_series(args.parser_error, args.series)
    doc = run_task("simulate", load_design(args.file), series=args.series,
                   progress=progress_bar("simulating"))
    emit_json(doc.model_dump(mode="json", exclude_none=True))
    return 0
