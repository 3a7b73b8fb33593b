"""`gtp margins FILE [--bound EPS [EPS ...]] [--pair K]`."""

from __future__ import annotations

import argparse

from gtp.analysis.errors import InvalidDesign
from gtp.service.cli.output import emit_json
from gtp.service.loading import load_design
from gtp.service.tasks import run_task


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="design document (JSON or YAML, '-' for stdin)")
    parser.add_argument("--bound", type=float, nargs="+", metavar="EPS", default=None,
                        help="|dtheta_i| <= EPS (rad): one value or one per agent "
                             "(overrides uncertainty.bound)")
    parser.add_argument("--pair", type=int, metavar="K", default=None,
                        help="index of the feasible pair (overrides pair)")


def main(args: argparse.Namespace) -> int:
    bound = args.bound
    if bound is not None and not all(eps > 0 for eps in bound):  # also rejects NaN
        raise InvalidDesign("--bound", f"every bound must be > 0 (rad), got {bound}")
    design = load_design(args.file)
    value = None if bound is None else (bound[0] if len(bound) == 1 else bound)
    emit_json(run_task("margins", design, bound=value, pair=args.pair))
    return 0
