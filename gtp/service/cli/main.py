"""`gtp` command line: JSON on stdout, `error: <message>` on stderr, always exactly one line
(CI tools read it): warnings are not printed, multi-line messages are joined.

Exit codes: 0 success, 2 invalid input, 1 a `gtp check` requirement failed, 3 no answer for a
valid input (a solver failed: ``SolverFailure``; or an internal error).
Every analysis task of the registry (``gtp.core.tasks.TASKS``) is a subcommand built by
``gtp.service.cli.tasks``; the other commands live in ``gtp.service.cli.<name>``. Each imports its
heavy dependencies lazily.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import sys
import threading
import warnings
from collections.abc import Sequence
from importlib import import_module
from typing import NoReturn

from gtp import __version__
from gtp.core.tasks import TASKS
from gtp.errors import GtpError, SolverFailure

# Commands that are not analysis tasks (those come from TASKS).
COMMANDS: dict[str, str] = {
    "check": "evaluate each design's requirements (CI): exit 1 when one fails; JUnit/markdown",
    "serve": "run the HTTP service",
    "submit": "submit designs as a batch job to a running service (prints the job id)",
    "status": "show a batch job's status, progress and results",
    "jobs": "list your batch jobs on a running service (newest first)",
    "cancel": "cancel a batch job on a running service",
}

EXIT_INVALID = 2
EXIT_INTERNAL = 3
EXIT_PIPE = 128 + 13  # what a shell reports for a tool ended by SIGPIPE (`gtp ... | head`)

# Optional dependencies (pyproject extras) by import name: a missing one is a setup problem to
# name, not an internal error.
EXTRA_OF: dict[str, str] = {
    "fastapi": "server", "starlette": "server", "uvicorn": "server",
    "prometheus_client": "server", "pydantic_settings": "server", "fastapi_offline": "server",
    "dask": "dask", "distributed": "dask", "matplotlib": "plots", "plotly": "report",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        _error(f"{message} (see `{self.prog} --help`)")
        raise SystemExit(EXIT_INVALID)


def _error(message: str) -> None:
    sys.stderr.write(f"error: {' '.join(message.split())}\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Every command's parser; given ``command``, only that one gets its options (the others
    keep their name and summary, all that ``gtp --help`` and argparse's "invalid choice" need),
    so a run imports its own command's module and no other (start-up time)."""
    parser = _Parser(prog="gtp", description="Generalized topology pursuit formation analysis.")
    parser.add_argument("--version", action="version", version=f"gtp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, task in TASKS.items():
        cmd = sub.add_parser(name, help=task.summary, description=task.summary)
        if command in (None, name):
            import_module("gtp.service.cli.tasks").configure(cmd, task)
    for name, summary in COMMANDS.items():
        cmd = sub.add_parser(name, help=summary, description=summary)
        if command in (None, name):
            module = import_module(f"gtp.service.cli.{name}")
            module.configure(cmd)
            cmd.set_defaults(handler=module.main)
    return parser


def _command(argv: Sequence[str]) -> str:
    """The command ``argv`` names: its first word that is not an option (the top level has no
    option taking a value), "" for none (``gtp --help``, ``gtp --version``)."""
    return next((word for word in argv if not word.startswith("-")), "")


def main(argv: Sequence[str] | None = None) -> int:
    """The entry point (``argv`` None: the process's own arguments, and an analysis task's
    process ends without the interpreter's teardown, see :func:`_end_now`)."""
    words = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_command(words)).parse_args(words)
    if argv is None and args.command in TASKS:
        keep_freed_memory()
    with warnings.catch_warnings():
        # Last resort: the numerics avoid overflow by validating input ranges first, but a
        # warning would still break the one-line stderr contract (GTP_DEBUG shows them).
        if not os.environ.get("GTP_DEBUG"):
            warnings.simplefilter("ignore")
        code = _run(args)
    if argv is None and args.command in TASKS and _alone():
        _end_now(code)
    return code


# glibc malloc's M_TRIM_THRESHOLD and M_MMAP_THRESHOLD (mallopt's parameter numbers)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
KEPT_FREE = 64 << 20  # bytes of freed heap kept for reuse before any goes back to the system
MAPPED_ABOVE = 32 << 20  # allocations from this size get their own mapping


def keep_freed_memory() -> None:
    """Let glibc's malloc keep freed memory for the next allocation. By default a block above
    128 KB gets its own mapping, unmapped when freed, and a free heap top above twice that is
    given back (both thresholds rise with the largest block freed so far, so the cost depends on
    what ran before): the solvers' numpy temporaries (a 400 x n grid's values from n = 40, n x n
    matrices) then come back as fresh pages call after call, a fault per 4 KB page. A 100-agent
    `gtp margins` took 77 000 page faults and 0.23 s of system CPU (281 000 and 0.73 s before its
    4000 x n arrays went), 21 600 and 0.10 s with these settings, the same peak RSS; 1000 agents
    183 000 -> 144 000, 943 MB either way. Another C library than glibc: nothing changes."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt(_M_MMAP_THRESHOLD, MAPPED_ABOVE)
    mallopt(_M_TRIM_THRESHOLD, KEPT_FREE)


def _alone() -> bool:
    """Nothing but this thread runs: no other thread and no child process to wait for."""
    if threading.active_count() > 1:
        return False
    children = sys.modules.get("multiprocessing")
    return children is None or not children.active_children()


def _end_now(code: int) -> NoReturn:
    """Flush the output and end the process at once. The interpreter's teardown frees every
    module's objects (scipy's, casadi's IPOPT, pydantic's schemas): ~0.2 s of CPU after the
    answer, 15 % of a 10-agent `gtp margins` (mypy ends its runs the same way)."""
    try:
        sys.stdout.flush()
    except BrokenPipeError:  # the reader left after the last write: quiet, as in _run
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = EXIT_PIPE
    except OSError as err:
        _error(f"<stdout>: cannot write ({err.strerror or err})")
        code = EXIT_INVALID
    sys.stderr.flush()
    os._exit(code)


def _run(args: argparse.Namespace) -> int:
    try:
        code: int = args.handler(args)
        return code
    except SolverFailure as err:  # not the input's fault: not exit 2
        _error(str(err))
        return EXIT_INTERNAL
    except GtpError as err:
        _error(str(err))
        return EXIT_INVALID
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    except BrokenPipeError:  # the reader left: quiet, and nothing more for the closed pipe
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_PIPE
    except Exception as err:  # a bug, not bad input: say so without a traceback
        extra = _missing_extra(err)
        if extra is not None:
            _error(f"`gtp {args.command}` needs the '{extra}' extra: "
                   f"pip install 'gtp[{extra}]' ({err})")
            return EXIT_INVALID
        if os.environ.get("GTP_DEBUG"):
            raise
        _error(f"internal error ({err.__class__.__name__}: {err}); "
               "rerun with GTP_DEBUG=1 for details")
        return EXIT_INTERNAL


def _missing_extra(err: Exception) -> str | None:
    """The extra that provides the module whose import failed, if it is an optional one."""
    if not isinstance(err, ModuleNotFoundError) or err.name is None:
        return None
    return EXTRA_OF.get(err.name.partition(".")[0])


if __name__ == "__main__":
    raise SystemExit(main())
