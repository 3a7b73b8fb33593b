"""Starting a real `gtp serve` on a free loopback port for the end-to-end tests."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[2]
PAPER_JSON_PATH = ROOT / "examples" / "paper.json"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@dataclass
class Server:
    process: subprocess.Popen[bytes]
    url: str
    log: Path

    def client(self, **kwargs: Any) -> httpx.Client:
        return httpx.Client(base_url=self.url, **{"timeout": 30, **kwargs})

    def output(self) -> str:
        return self.log.read_text(errors="replace")


def _wait_ready(server: Server, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if server.process.poll() is not None:
            raise RuntimeError(f"server exited during start-up:\n{server.output()}")
        try:
            if httpx.get(server.url + "/readyz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"server not ready after {timeout} s:\n{server.output()}")


def kill_group(process: subprocess.Popen[bytes]) -> None:
    """SIGKILL the server's whole session (server and its worker processes)."""
    with suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=10)


@contextmanager
def serve(db: Path, workers: int = 2, env: dict[str, str] | None = None,
          timeout: float = 60, http_workers: int = 1) -> Iterator[Server]:
    """A running server on ``db``; always killed (with its workers) on exit."""
    port = free_port()
    log = db.with_name(f"{db.name}.{port}.log")
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    with log.open("wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "gtp", "serve", "--port", str(port), "--db", str(db),
             "--workers", str(workers), "--http-workers", str(http_workers)],
            cwd=ROOT, env=full_env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
        )
    server = Server(process, f"http://127.0.0.1:{port}", log)
    try:
        _wait_ready(server, timeout)
        yield server
    finally:
        kill_group(process)


def session_processes(session: int) -> list[int]:
    """Live (not zombie) processes of a session: the server started with its own session and
    everything it started, however deep."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        state, _ppid, _group, sid = stat[stat.rindex(")") + 2:].split()[:4]
        if int(sid) == session and state != "Z":
            found.append(int(entry.name))
    return found


def session_cpu_seconds(session: int) -> float:
    """User + system CPU time of the session's live processes so far."""
    ticks = 0
    for pid in session_processes(session):
        with suppress(OSError):
            stat = Path(f"/proc/{pid}/stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            ticks += int(fields[11]) + int(fields[12])
    return ticks / os.sysconf("SC_CLK_TCK")


def wait_job(client: httpx.Client, job_id: str, timeout: float = 120,
             until: tuple[str, ...] = ("succeeded", "failed", "cancelled")) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        doc: dict[str, Any] = client.get(f"/v1/jobs/{job_id}",
                                         params={"results": "false"}).json()
        if doc["status"] in until:
            return doc
        time.sleep(0.1)
    raise TimeoutError(f"job {job_id} still {doc['status']} after {timeout} s")


def ring_design(n: int, skew: float = 0.0) -> dict[str, Any]:
    """A directed ring of n agents (agent i pursues i+1), optionally with one heavier edge.

    As an edge list, so large rings stay small request bodies."""
    edges = [{"from": (i + 1) % n, "to": i, "weight": 1.0 + (skew if i == 0 else 0.0)}
             for i in range(n)]
    return {"graph": {"edges": edges, "n": n}, "dimension": 3, "axis": [1, 2, 3]}
