"""A real server under hostile synchronous load: the deadline and a client's disconnect stop the
work (the server's CPU use drops to idle), SIGTERM with a synchronous request in flight exits
within the drain grace, and kill -9 leaves no process behind (forkserver, resource tracker,
pool and sync workers, other uvicorn processes)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import suppress
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.helpers import (
    free_port,
    ring_design,
    serve,
    session_cpu_seconds,
    session_processes,
)

pytestmark = [pytest.mark.slow, pytest.mark.integration, pytest.mark.timeout(180)]

# A simulation the up-front estimate lets through (optimistic: ~2.3 s) that really takes many
# more: 30 agents x 4 controllers x 30 000 RK4 steps (~4 s with the numba engine on a quiet
# machine) and a 10 000-sample series (~4.5 M positions to build and encode: ~6 s more).
LONG = {**ring_design(30), "simulation": {"t_sim": 30.0, "series": 10_000}}
# CPU-seconds of the whole server (every process) over a 3 s window. Idle it uses ~0.02; one
# running analysis uses up to 3, and still ~0.3 when it gets a tenth of a core on a busy machine.
IDLE_CPU = 0.25


def _cpu_over(session: int, seconds: float = 3.0) -> float:
    before = session_cpu_seconds(session)
    time.sleep(seconds)
    return session_cpu_seconds(session) - before


def _started(session: int, processes: int) -> None:
    """Wait until the server has started its workers (and the forkserver's imports are over)."""
    deadline = time.monotonic() + 60
    while len(session_processes(session)) < processes and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(session_processes(session)) >= processes


def _busy(session: int) -> None:
    """Wait until the analysis is running (a worker burns CPU), so the test hits work in flight."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if _cpu_over(session, 0.5) > 0.1:
            return
    raise AssertionError("the analysis never started")


def test_deadline_and_disconnect_stop_the_work(tmp_path: Path) -> None:
    env = {"GTP_SYNC_TIMEOUT": "3", "GTP_SYNC_WORKERS": "1"}
    with serve(tmp_path / "jobs.sqlite3", env=env) as server, server.client() as client:
        session = server.process.pid
        late = client.post("/v1/simulate", json=LONG)
        assert late.status_code == 503
        assert late.json()["detail"] == (
            "the simulate analysis did not finish within this server's synchronous deadline of "
            "3 s (GTP_SYNC_TIMEOUT) and was stopped; submit it as a batch job: POST /v1/jobs")
        time.sleep(0.5)  # the replacement worker starts
        assert _cpu_over(session) < IDLE_CPU

        with pytest.raises(httpx.ReadTimeout):
            client.post("/v1/simulate", json=LONG, timeout=1.0)  # the client leaves
        time.sleep(0.5)
        assert _cpu_over(session) < IDLE_CPU
        assert '"status": 499' in server.output()
        assert "never retrieved" not in server.output()  # each abort logged that once

        # The pool still answers, and hopeless requests are refused before they start.
        assert client.post("/v1/spectrum", json=ring_design(40)).status_code == 200
        hopeless = client.post("/v1/margins", json=ring_design(300))
        assert hopeless.status_code == 422
        assert hopeless.json()["detail"].startswith("graph: the margins analysis of 300 agents")
        assert "POST /v1/jobs" in hopeless.json()["detail"]


def test_sigterm_with_a_sync_request_in_flight_exits_within_the_grace(tmp_path: Path) -> None:
    env = {"GTP_SYNC_TIMEOUT": "120", "GTP_DRAIN_GRACE": "1", "GTP_SYNC_WORKERS": "2"}
    answer: dict[str, Any] = {}
    with serve(tmp_path / "jobs.sqlite3", env=env) as server:
        def call() -> None:
            with server.client(timeout=60) as client:
                response = client.post("/v1/simulate", json=LONG)
                answer.update(status=response.status_code, body=response.json())

        caller = threading.Thread(target=call)
        _started(server.process.pid, 7)
        caller.start()
        _busy(server.process.pid)
        server.process.send_signal(signal.SIGTERM)
        # Grace 1 s for the request, then the batch drain (nothing running): well under 15 s.
        code = server.process.wait(timeout=15)
        caller.join(timeout=15)
        assert code in (0, -signal.SIGTERM), server.output()
        assert answer["status"] == 503, answer
        assert answer["body"]["detail"].startswith("the server is shutting down")
        deadline = time.monotonic() + 10
        while session_processes(server.process.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert session_processes(server.process.pid) == []


@pytest.mark.parametrize("http_workers", [1, 2])
def test_kill9_leaves_no_process_behind(tmp_path: Path, http_workers: int) -> None:
    """Killed while a sync worker and a batch worker are busy: an idle worker would end on its
    closed pipe anyway, a busy one only by its parent-death signal."""
    env = {"GTP_SYNC_WORKERS": "2"}
    with serve(tmp_path / "jobs.sqlite3", env=env, http_workers=http_workers) as server, \
            server.client() as client:
        session = server.process.pid
        # Per HTTP process: itself, its forkserver, 2 sync and 2 batch workers; one resource
        # tracker (shared with spawned children); the supervisor when there are several.
        _started(session, http_workers * 6 + 1 + (http_workers > 1))
        job = client.post("/v1/jobs", json={"designs": [LONG], "tasks": ["simulate"]})
        assert job.status_code == 202

        def call() -> None:
            with suppress(httpx.HTTPError), server.client(timeout=60) as caller:
                caller.post("/v1/simulate", json=LONG)

        threading.Thread(target=call, daemon=True).start()
        _busy(session)
        time.sleep(1.0)  # both analyses running
        _kill9_and_count(server.process)


# A process that would outlive its parent on its own runs on for seconds (the analyses 5-20 s,
# the forkserver's imports 6-10 s); one killed by its parent-death signal is gone in milliseconds,
# but tearing down a few hundred MB on a loaded machine (the suite runs in two processes) took
# over the 1 s this used to sleep once. Polling up to 3 s keeps the two apart.
ORPHAN_DEADLINE = 3.0


def _kill9_and_count(process: subprocess.Popen[bytes]) -> None:
    """kill -9 the server: within ORPHAN_DEADLINE nothing of its session runs."""
    os.kill(process.pid, signal.SIGKILL)
    process.wait(timeout=10)
    deadline = time.monotonic() + ORPHAN_DEADLINE
    while session_processes(process.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = {pid: _cmdline(pid) for pid in session_processes(process.pid)}
    assert left == {}


def _cmdline(pid: int) -> str:
    with suppress(OSError):
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    return "(gone)"


def _forkserver_started(session: int) -> bool:
    for pid in session_processes(session):
        with suppress(OSError):
            if b"multiprocessing.forkserver" in Path(f"/proc/{pid}/cmdline").read_bytes():
                return True
    return False


@pytest.mark.parametrize("moment", ["ready", "preload"])
@pytest.mark.parametrize("http_workers", [1, 2])
def test_kill9_at_start_up_leaves_no_process_behind(tmp_path: Path, moment: str,
                                                    http_workers: int) -> None:
    """Killed as soon as /healthz answers, or as soon as a forkserver exists (its imports of
    the task code take seconds): the forkserver and the resource tracker lived 6-10 s."""
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "gtp", "serve", "--port", str(port), "--db",
         str(tmp_path / "jobs.sqlite3"), "--workers", "1", "--http-workers", str(http_workers)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # bounded: polls every 20 ms
            if moment == "preload" and _forkserver_started(process.pid):
                break
            if moment == "ready":
                with suppress(httpx.HTTPError):
                    if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).is_success:
                        break
            time.sleep(0.02)
        else:
            raise AssertionError(f"the server never reached {moment!r}")
        _kill9_and_count(process)
    finally:
        with suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
