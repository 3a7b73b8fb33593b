"""Printing results as JSON on stdout, and a progress bar on stderr."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from typing import Any

from pydantic import BaseModel

from gtp.errors import InvalidDesign


def write_stdout(text: str) -> None:
    """Write and flush now, so a failure is this command's error (exit 2 naming stdout), not an
    "Exception ignored" at exit. A closed pipe (``gtp ... | head``) raises BrokenPipeError,
    which the entry point turns into a quiet exit, as Unix tools do."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as err:
        raise InvalidDesign("<stdout>", f"cannot write ({err.strerror or err})") from None


def emit_json(result: BaseModel | dict[str, Any]) -> None:
    data = result.model_dump(mode="json") if isinstance(result, BaseModel) else result
    # Indented for people; compact (and several times faster to encode) when piped.
    write_stdout(json.dumps(data, indent=2 if sys.stdout.isatty() else None) + "\n")


def bar(done: int, total: int, width: int = 30) -> str:
    """``[#####.....]``: the one progress bar of the CLI (``gtp simulate`` and ``gtp submit
    --wait``); nothing done of nothing counts as full."""
    filled = width * done // total if total else width
    return f"[{'#' * filled}{'.' * (width - filled)}]"


def progress_bar(label: str) -> Callable[[int, int], None] | None:
    """A one-line bar on stderr, only when stderr is a terminal (never in pipes or logs)."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        sys.stderr.write(f"\r{label} {bar(done, total)} {100 * done // max(total, 1):3d}%")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def job_items(progress: dict[str, Any]) -> str:
    """``3/12 done``, and how many were cancelled when some were (a cancelled item is not
    done: it never ran, or was dropped)."""
    done = f"{progress['done']}/{progress['total']} done"
    cancelled = progress.get("cancelled", 0)
    return f"{done}, {cancelled} cancelled" if cancelled else done
