"""Shared benchmark helpers: run a command under /usr/bin/time -v, take medians."""

from __future__ import annotations

import re
import resource
import statistics
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

TIME_BIN = Path("/usr/bin/time")


@dataclass(frozen=True)
class Run:
    wall: float  # seconds
    peak_rss_mib: float


def run_once(cmd: list[str]) -> Run:
    """Wall time and peak resident memory of one process (``/usr/bin/time -v`` when present)."""
    if TIME_BIN.exists():
        start = time.perf_counter()
        proc = subprocess.run([str(TIME_BIN), "-v", *cmd], capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"{cmd} failed: {proc.stderr[-2000:]}")
        match = re.search(r"Maximum resident set size \(kbytes\): (\d+)", proc.stderr)
        return Run(wall, int(match.group(1)) / 1024 if match else float("nan"))
    start = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True)
    wall = time.perf_counter() - start
    return Run(wall, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)


def median_run(cmd: list[str], repeats: int) -> Run:
    runs = [run_once(cmd) for _ in range(repeats)]
    return Run(statistics.median(r.wall for r in runs), max(r.peak_rss_mib for r in runs))
