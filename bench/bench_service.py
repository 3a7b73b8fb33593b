"""Service benchmarks (issue 5): HTTP load on POST /v1/spectrum and batch-job worker scaling.

1. Load: a real ``gtp serve`` (1 or 2 uvicorn processes) is hit by a separate load-generating
   process (``wrk`` when installed, else an asyncio httpx client started as its own process) at
   16 and 64 concurrent connections, posting the paper design. Baseline in the same run:
   GET /healthz on the same server (the HTTP stack without any analysis). Target: >= 800 req/s
   with p99 <= 20 ms.
2. Scaling: a batch job of 1000 distinct designs x (spectrum, margins when registered) through
   the job runner with 1 and then 2 local worker processes; efficiency = T1 / (2 T2), target
   >= 90 %.

Each configuration is repeated (medians quoted); peak memory is the "Maximum resident set size"
of ``/usr/bin/time -v`` around the measured server / batch process.

Run: ``.venv/bin/python bench/bench_service.py [--repeats 3] [--duration 8] [--designs 1000]``
Writes bench/results/service.md (the table) unless ``--no-write``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "examples" / "paper.json"
RESULTS = ROOT / "bench" / "results" / "service.md"
TIME_BIN = "/usr/bin/time"

WRK_SCRIPT = """
wrk.method = "{method}"
wrk.headers["Content-Type"] = "application/json"
{body}
"""


@dataclass(frozen=True)
class Load:
    rps: float
    p50_ms: float
    p99_ms: float
    errors: int


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def _peak_rss_mib(stderr: str) -> float:
    match = re.search(r"Maximum resident set size \(kbytes\): (\d+)", stderr)
    return int(match.group(1)) / 1024 if match else float("nan")


# --- load generation ------------------------------------------------------------------------

def _ms(text: str) -> float:
    value, unit = re.fullmatch(r"([\d.]+)(us|ms|s)", text).groups()  # type: ignore[union-attr]
    return float(value) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[unit]


def _wrk(url: str, method: str, body: Path | None, connections: int, duration: float) -> Load:
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as script:
        read = (f'local f = io.open("{body}", "r")\nwrk.body = f:read("*a")\nf:close()'
                if body else "")
        script.write(WRK_SCRIPT.format(method=method, body=read))
    out = subprocess.run(
        ["wrk", "-t2", f"-c{connections}", f"-d{duration:g}s", "--timeout", "30s", "--latency",
         "-s", script.name, url],
        capture_output=True, text=True, check=True,
    ).stdout
    os.unlink(script.name)
    latency = dict(re.findall(r"^\s*(50|99)(?:\.0+)?%\s+(\S+)\s*$", out, re.M))
    errors = sum(int(n) for n in re.findall(r"(?:connect|read|write|timeout) (\d+)", out))
    non2xx = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    return Load(
        rps=float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1)),  # type: ignore[union-attr]
        p50_ms=_ms(latency["50"]), p99_ms=_ms(latency["99"]),
        errors=errors + (int(non2xx.group(1)) if non2xx else 0),
    )


async def _httpx_load(url: str, method: str, body: bytes | None, connections: int,
                      duration: float) -> dict[str, Any]:
    import httpx

    latencies: list[float] = []
    errors = 0
    stop = time.perf_counter() + duration

    async def worker(client: httpx.AsyncClient) -> None:
        nonlocal errors
        while time.perf_counter() < stop:
            start = time.perf_counter()
            response = await client.request(method, url, content=body,
                                            headers={"Content-Type": "application/json"})
            latencies.append((time.perf_counter() - start) * 1e3)
            errors += response.status_code != 200

    limits = httpx.Limits(max_connections=connections)
    async with httpx.AsyncClient(limits=limits, timeout=30) as client:
        started = time.perf_counter()
        await asyncio.gather(*(worker(client) for _ in range(connections)))
        elapsed = time.perf_counter() - started
    latencies.sort()
    return {"rps": len(latencies) / elapsed, "p50_ms": latencies[len(latencies) // 2],
            "p99_ms": latencies[int(len(latencies) * 0.99)], "errors": errors}


def _load(url: str, method: str, body: Path | None, connections: int, duration: float) -> Load:
    if shutil.which("wrk"):
        return _wrk(url, method, body, connections, duration)
    # No wrk: the same measurement from a separate Python process (slower generator).
    args = [sys.executable, __file__, "--loadgen", url, method, str(body or ""),
            str(connections), str(duration)]
    doc = json.loads(subprocess.run(args, capture_output=True, text=True, check=True).stdout)
    return Load(**doc)


# --- the server -----------------------------------------------------------------------------

class Server:
    def __init__(self, http_workers: int, db: Path, cache: int) -> None:
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        cmd = [sys.executable, "-m", "gtp", "serve", "--port", str(self.port),
               "--db", str(db), "--workers", "1", "--http-workers", str(http_workers)]
        # Access logs go to a file: a pipe nobody reads would fill and stall the server.
        self._time = db.with_suffix(".time")
        self._log = (db.with_suffix(".log")).open("wb")
        env = {**os.environ, "GTP_SYNC_CACHE": str(cache)}
        self.proc = subprocess.Popen([TIME_BIN, "-o", str(self._time), "-v", *cmd], cwd=ROOT,
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True, env=env)
        self._wait_ready()

    def _wait_ready(self) -> None:
        import httpx

        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/readyz", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.2)
        raise RuntimeError("server did not become ready")

    def stop(self) -> float:
        """SIGTERM the server (not /usr/bin/time), return its peak RSS in MiB."""
        children = Path(f"/proc/{self.proc.pid}/task/{self.proc.pid}/children").read_text()
        for pid in children.split():
            os.kill(int(pid), signal.SIGTERM)
        self.proc.wait(timeout=60)
        self._log.close()
        return _peak_rss_mib(self._time.read_text())


# (uvicorn processes, sync result cache entries): the cache answers the repeated design from memory.
CONFIGS = ((1, 0), (2, 0), (2, 256))


def bench_load(repeats: int, duration: float, configs: tuple[tuple[int, int], ...] = CONFIGS,
               connections: tuple[int, ...] = (16, 64)) -> list[dict[str, Any]]:
    rows = []
    for http_workers, cache in configs:
        with tempfile.TemporaryDirectory() as tmp:
            server = Server(http_workers, Path(tmp) / "bench.sqlite3", cache)
            try:
                _load(server.url + "/v1/spectrum", "POST", PAPER, 16, 2)  # warm-up
                for path, method, body in (("/healthz", "GET", None),
                                           ("/v1/spectrum", "POST", PAPER)):
                    for conns in connections:
                        runs = [_load(server.url + path, method, body, conns, duration)
                                for _ in range(repeats)]
                        rows.append({
                            "processes": http_workers, "cache": cache,
                            "route": f"{method} {path}",
                            "connections": conns,
                            "rps": statistics.median(r.rps for r in runs),
                            "p50": statistics.median(r.p50_ms for r in runs),
                            "p99": statistics.median(r.p99_ms for r in runs),
                            "errors": sum(r.errors for r in runs),
                        })
                        print(rows[-1], flush=True)
            finally:
                rss = server.stop()
            for row in rows:
                if (row["processes"], row["cache"]) == (http_workers, cache):
                    row["rss"] = rss
    return rows


# --- batch scaling --------------------------------------------------------------------------

def batch_designs(count: int, offset: int = 0) -> list[dict[str, Any]]:
    """Distinct variants of the paper design (perturbed axis): no two share a cache key."""
    paper = json.loads(PAPER.read_text())
    return [{**paper, "axis": [1.0, 2.0, 3.0 + 1e-4 * (k + offset)]} for k in range(count)]


def run_batch(workers: int, designs: int) -> dict[str, Any]:
    """One measured batch in this process (called under /usr/bin/time -v)."""
    sys.path.insert(0, str(ROOT))
    from gtp.core.tasks import TASKS
    from gtp.service.batch.jobs import JobService
    from gtp.service.settings import Settings

    tasks = [t for t in ("spectrum", "margins") if t in TASKS]
    with tempfile.TemporaryDirectory() as tmp:
        service = JobService(Settings(db=str(Path(tmp) / "batch.sqlite3"), workers=workers))
        service.start()
        try:
            # Warm-up: every worker imports the task code once before the clock starts.
            _finish(service, batch_designs(8 * workers, offset=10 * designs), tasks)
            started = time.perf_counter()
            errors = _finish(service, batch_designs(designs), tasks)
            seconds = time.perf_counter() - started
        finally:
            service.stop()
    return {"seconds": seconds, "tasks": tasks, "items": designs * len(tasks),
            "failed": len(errors), "first_error": errors[0] if errors else None}


def _finish(service: Any, designs: list[dict[str, Any]], tasks: list[str]) -> list[str]:
    from gtp.service.schemas.jobs import JobRequest

    job = service.submit(JobRequest(designs=designs, tasks=tasks), owner=None)
    while True:
        status = service.status(job.id, None, results=False)
        if status.status not in ("queued", "running"):
            break
        time.sleep(0.02)
    if status.status != "succeeded" or status.progress.done != status.progress.total:
        raise RuntimeError(f"batch job ended {status.status}")
    # Failed items still count as work done (they ran); the report states how many failed.
    return [r.error for r in service.status(job.id, None).results if r.error]


def bench_scaling(repeats: int, designs: int) -> list[dict[str, Any]]:
    rows = []
    for workers in (1, 2):
        runs = []
        for _ in range(repeats):
            proc = subprocess.run(
                [TIME_BIN, "-v", sys.executable, __file__, "--batch", str(workers),
                 "--designs", str(designs)], capture_output=True, text=True, cwd=ROOT,
            )
            if proc.returncode != 0:
                raise RuntimeError(proc.stderr[-3000:])
            doc = json.loads(proc.stdout.strip().splitlines()[-1])
            doc["rss"] = _peak_rss_mib(proc.stderr)
            runs.append(doc)
            print({"workers": workers, **doc}, flush=True)
        rows.append({"workers": workers, "seconds": statistics.median(r["seconds"] for r in runs),
                     "failed": runs[0]["failed"], "first_error": runs[0]["first_error"],
                     "all": [round(r["seconds"], 2) for r in runs],
                     "items": runs[0]["items"], "tasks": runs[0]["tasks"],
                     "rss": max(r["rss"] for r in runs)})
    return rows


# --- report ---------------------------------------------------------------------------------

def report_load(load: list[dict[str, Any]], args: Any) -> str:
    return report(load, [], args)


def report(load: list[dict[str, Any]], scaling: list[dict[str, Any]], args: Any) -> str:
    generator = "wrk 4.1 (-t2)" if shutil.which("wrk") else "asyncio httpx (separate process)"
    lines = [
        "# Service benchmark",
        "",
        f"Machine: {os.cpu_count()} cores, shared with other work (numbers are noisy; medians of "
        f"{args.repeats} runs of {args.duration:g} s). Load generator: {generator}, a separate "
        "process on the same 2 cores. Server: `gtp serve --workers 1 --http-workers N` "
        "(uvicorn, N processes), default logging (one JSON access-log line per request) and "
        "metrics on.",
        "",
        "## HTTP load (paper design, POST /v1/spectrum; baseline GET /healthz)",
        "",
        "| uvicorn processes | GTP_SYNC_CACHE | route | connections | req/s | p50 ms | p99 ms | "
        "errors | server peak RSS MiB |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in load:
        lines.append(f"| {r['processes']} | {r['cache']} | {r['route']} | {r['connections']} | "
                     f"{r['rps']:.0f} | {r['p50']:.1f} | {r['p99']:.1f} | {r['errors']} | "
                     f"{r['rss']:.0f} |")
    lines += ["", "Ratio spectrum / healthz throughput (same server, same connections):", ""]
    for r in load:
        if r["route"].startswith("POST"):
            base = next(b for b in load if (b["processes"], b["cache"]) == (r["processes"],
                        r["cache"]) and b["connections"] == r["connections"]
                        and b["route"].startswith("GET"))
            lines.append(f"- {r['processes']} process(es), cache {r['cache']}, "
                         f"{r['connections']} connections: {r['rps'] / base['rps']:.2f}")
    if not scaling:
        return "\n".join(lines)
    one, two = scaling
    efficiency = one["seconds"] / (2 * two["seconds"])
    lines += [
        "",
        f"## Batch scaling ({args.designs} designs x {', '.join(one['tasks'])} = "
        f"{one['items']} items, {args.scaling_repeats} run(s) each)",
        "",
        "| workers | median s | runs s | items/s | failed items | peak RSS MiB (largest process) |",
        "|---|---|---|---|---|---|",
    ]
    for r in scaling:
        lines.append(f"| {r['workers']} | {r['seconds']:.2f} | {r['all']} | "
                     f"{r['items'] / r['seconds']:.1f} | {r['failed']} | {r['rss']:.0f} |")
    failures = [r["first_error"] for r in scaling if r["first_error"]]
    if failures:
        lines += ["", f"First failed item: `{failures[0][:300]}`"]
    lines += ["", f"Speed-up {one['seconds'] / two['seconds']:.2f}x, scaling efficiency "
                  f"T1 / (2 T2) = {100 * efficiency:.0f} % (target >= 90 %).", ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--designs", type=int, default=1000)
    parser.add_argument("--scaling-repeats", type=int, default=1,
                        help="repeats of each batch run (1000 designs x margins take minutes)")
    parser.add_argument("--config", action="append", metavar="PROCESSES,CACHE",
                        help="only these (uvicorn processes, GTP_SYNC_CACHE) pairs, e.g. 2,0")
    parser.add_argument("--connections", type=int, action="append",
                        help="only these connection counts (default 16 and 64)")
    parser.add_argument("--no-write", action="store_true")
    parser.add_argument("--skip-load", action="store_true")
    parser.add_argument("--skip-scaling", action="store_true")
    parser.add_argument("--batch", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--loadgen", nargs=5, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.batch:
        print(json.dumps(run_batch(args.batch, args.designs)))
        return
    if args.loadgen:
        url, method, body, connections, duration = args.loadgen
        content = Path(body).read_bytes() if body else None
        print(json.dumps(asyncio.run(_httpx_load(url, method, content, int(connections),
                                                 float(duration)))))
        return
    pairs = [c.split(",") for c in args.config or ()]
    configs = tuple((int(p), int(c)) for p, c in pairs) or CONFIGS
    connections = tuple(args.connections or (16, 64))
    load = [] if args.skip_load else bench_load(args.repeats, args.duration, configs, connections)
    if args.skip_scaling:
        print(report_load(load, args))
        return
    scaling = bench_scaling(args.scaling_repeats, args.designs)
    text = report(load, scaling, args)
    print(text)
    if not args.no_write:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(text)


if __name__ == "__main__":
    main()
