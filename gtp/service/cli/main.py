"""`gtp` command line: JSON on stdout, `error: <message>` on stderr, always exactly one line
(CI tools read it): warnings are not printed, multi-line messages are joined.

Exit codes: 0 success, 2 invalid input, 1 a `gtp check` requirement failed, 3 internal error.
Each subcommand lives in ``gtp.service.cli.<name>`` and imports its heavy dependencies lazily.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence
from importlib import import_module
from typing import NoReturn

from gtp.analysis.errors import GtpError

COMMANDS: dict[str, str] = {
    "spectrum": "eigenvalues of -L, feasible pairs, critical gains and patterns",
    "margins": "worst-case drift, certified bound, robustness margin and sensitivities",
    "simulate": "simulate DOB, ISC, MRAC and fixed gains against the reference; metrics",
    "analyze": "spectrum + margins + simulation in one document (--plots DIR for figures)",
    "check": "evaluate each design's requirements (CI): exit 1 when one fails; JUnit/markdown",
    "serve": "run the HTTP service",
    "submit": "submit designs as a batch job to a running service (prints the job id)",
    "status": "show a batch job's status, progress and results",
}

EXIT_INVALID = 2
EXIT_INTERNAL = 3


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        _error(f"{message} (see `{self.prog} --help`)")
        raise SystemExit(EXIT_INVALID)


def _error(message: str) -> None:
    sys.stderr.write(f"error: {' '.join(message.split())}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gtp", description="Generalized topology pursuit formation analysis.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, summary in COMMANDS.items():
        module = import_module(f"gtp.service.cli.{name}")
        cmd = sub.add_parser(name, help=summary, description=summary)
        module.configure(cmd)
        cmd.set_defaults(handler=module.main)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    with warnings.catch_warnings():
        # Last resort: the numerics avoid overflow by validating input ranges first, but a
        # warning would still break the one-line stderr contract (GTP_DEBUG shows them).
        if not os.environ.get("GTP_DEBUG"):
            warnings.simplefilter("ignore")
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    try:
        code: int = args.handler(args)
        return code
    except GtpError as err:
        _error(str(err))
        return EXIT_INVALID
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    except Exception as err:  # a bug, not bad input: say so without a traceback
        if os.environ.get("GTP_DEBUG"):
            raise
        _error(f"internal error ({err.__class__.__name__}: {err}); "
               "rerun with GTP_DEBUG=1 for details")
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
