"""What compiled solvers print (CasADi's ``NaN detected for output ...`` warnings, IPOPT banners)
goes to the result's status reason, never to the terminal: the CLI promises one line on stderr.

CasADi and IPOPT write to the process's file descriptors 1 and 2 from C++, below Python's
``sys.stdout``, so the capture swaps the descriptors themselves for a temporary file while the
solver runs. That is process-wide: output of other threads during a capture is captured too.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
from collections.abc import Iterator

SHOWN = 1  # distinct messages quoted in a reason


def _flush_c_stdio() -> None:
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def captured_native_output() -> Iterator[list[str]]:
    """Collect what C code writes to fds 1 and 2 inside the block; the lines are in the yielded
    list once the block ends. Without usable descriptors (closed), nothing is captured."""
    lines: list[str] = []
    try:
        saved = (os.dup(1), os.dup(2))
    except OSError:
        yield lines
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            _flush_c_stdio()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            text = sink.read().decode("utf-8", errors="replace")
            lines.extend(line.strip() for line in text.splitlines() if line.strip())


def summary(lines: list[str]) -> str:
    """``"; the solver printed 48 lines, e.g. 'NaN detected for output g'"`` (empty if none)."""
    if not lines:
        return ""
    distinct = list(dict.fromkeys(lines))[:SHOWN]
    quoted = ", ".join(repr(line[:120]) for line in distinct)
    return f"; the solver printed {len(lines)} line(s), e.g. {quoted}"
