"""Shipping benchmarks (issue 6): what auth, limits and metrics cost per request, and what
`gtp check` costs in a CI job.

A. Per-request overhead of the shipping middleware on ``POST /v1/spectrum`` (paper design),
   driven in-process through raw ASGI calls so the network and the load generator do not hide
   it. Baseline: the same route in a bare FastAPI app (no auth, limits, metrics or request log).
   Variants: the real ``create_app`` with auth off, and with a bearer token. Each variant runs in
   its own process under ``/usr/bin/time -v`` (peak RSS); medians over repetitions.
B. ``gtp check`` whole-process wall time and peak RSS on the examples (margins + simulation) and
   on spectrum-only requirements for n = 100 .. 2000, against ``gtp spectrum`` on the same file.

Run: ``.venv/bin/python bench/bench_ship.py [--repeats 5] [--requests 2000]``; writes
``bench/results/ship.md``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from fastapi import Request  # module level: the route's annotation is resolved from here

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "examples" / "paper.json"
FRAGILE = ROOT / "examples" / "fragile.json"
GTP = str(Path(sys.executable).parent / "gtp")
TOKEN = "bench-token-0123456789"
VARIANTS = ("echo-bare", "echo-auth-off", "echo-auth-on", "bare", "auth-off", "auth-on")
NOTES = "## README notes"


# --- A: in-process per-request cost ----------------------------------------------------------


def _app(variant: str, db: str) -> Any:
    """``bare``/``auth-off``/``auth-on``: the real route in a bare app / in ``create_app``;
    ``echo-*``: a trivial route that only reads the body, alone or under the shipping layer
    (limits and observability middleware plus the auth dependency), which isolates its cost."""
    from fastapi import Depends, FastAPI

    from gtp.service.http.app import create_app
    from gtp.service.http.limits import install_limits
    from gtp.service.http.observability import install_observability
    from gtp.service.http.routes import analysis
    from gtp.service.http.security import BearerAuth
    from gtp.service.settings import Settings

    tokens = TOKEN if variant.endswith("auth-on") else None
    settings = Settings(db=db, workers=1, api_tokens=tokens)
    if variant.startswith("echo"):
        app = FastAPI()
        deps = [] if variant == "echo-bare" else [Depends(BearerAuth(settings))]

        @app.post("/v1/spectrum", dependencies=deps)
        async def echo(request: Request) -> dict[str, int]:
            return {"bytes": len(await request.body())}

        if variant != "echo-bare":
            install_limits(app, settings)
            install_observability(app, settings)
        return app
    if variant == "bare":
        bare = FastAPI()
        bare.include_router(analysis.router)
        return bare
    return create_app(settings)


async def _latencies(app: Any, requests: int, headers: list[tuple[bytes, bytes]]) -> list[float]:
    body = PAPER.read_bytes()
    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1",
             "method": "POST", "scheme": "http", "path": "/v1/spectrum",
             "raw_path": b"/v1/spectrum", "root_path": "", "query_string": b"",
             "server": ("bench", 80), "client": ("127.0.0.1", 5000),
             "headers": [(b"content-type", b"application/json"),
                         (b"content-length", str(len(body)).encode()), *headers]}
    out = []
    for _ in range(requests):
        pending = [{"type": "http.request", "body": body, "more_body": False}]
        status = []

        async def receive(pending: list[dict[str, Any]] = pending) -> dict[str, Any]:
            return pending.pop() if pending else {"type": "http.disconnect"}

        async def send(message: dict[str, Any], status: list[int] = status) -> None:
            if message["type"] == "http.response.start":
                status.append(message["status"])

        start = time.perf_counter()
        await app(dict(scope), receive, send)
        out.append(time.perf_counter() - start)
        assert status == [200], status
    return out


def overhead_worker(requests: int, repeats: int) -> None:
    """Child process: per variant and repetition, median and p99 latency (µs), as JSON. The
    variants take turns within each repetition, so load from other jobs hits them alike."""
    with tempfile.TemporaryDirectory() as tmp:
        apps = {v: _app(v, f"{tmp}/{v}.sqlite3") for v in VARIANTS}
        auth = [(b"authorization", f"Bearer {TOKEN}".encode())]
        headers = {v: auth if v.endswith("auth-on") else [] for v in VARIANTS}
        for v in VARIANTS:  # warm-up: imports, first thread-pool hop
            asyncio.run(_latencies(apps[v], 200, headers[v]))
        reps: dict[str, list[dict[str, float]]] = {v: [] for v in VARIANTS}
        for _ in range(repeats):
            for v in VARIANTS:
                lat = sorted(asyncio.run(_latencies(apps[v], requests, headers[v])))
                reps[v].append({"median": statistics.median(lat) * 1e6,
                                "p99": lat[int(0.99 * (len(lat) - 1))] * 1e6})
    json.dump(reps, sys.stdout)


# --- process runs under /usr/bin/time -v -----------------------------------------------------


def _timed(cmd: list[str], ok: tuple[int, ...] = (0,)) -> tuple[float, float, str]:
    """Wall time (s), peak RSS (MiB) and stdout of one process."""
    start = time.perf_counter()
    proc = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode not in ok:
        raise RuntimeError(f"{cmd} exited {proc.returncode}: {proc.stderr[-2000:]}")
    match = re.search(r"Maximum resident set size \(kbytes\): (\d+)", proc.stderr)
    return wall, int(match.group(1)) / 1024 if match else float("nan"), proc.stdout


def overhead(requests: int, repeats: int) -> tuple[dict[str, dict[str, float]], float]:
    """Per variant: median over repetitions of the median and p99 latency; and the peak RSS of
    the process that ran all three."""
    _, rss, out = _timed([sys.executable, __file__, "--overhead-worker",
                          "--requests", str(requests), "--repeats", str(repeats)])
    reps = json.loads(out)
    rows = {v: {"median_us": statistics.median(r["median"] for r in reps[v]),
                "p99_us": statistics.median(r["p99"] for r in reps[v])} for v in VARIANTS}
    return rows, rss


# --- B: gtp check in a CI job -----------------------------------------------------------------


def _random_design(n: int, seed: int) -> dict[str, Any]:
    import numpy as np

    rng = np.random.default_rng(seed)
    edges = [{"from": int(rng.integers(0, k)), "to": k, "weight": float(rng.uniform(0.5, 2))}
             for k in range(1, n)]
    edges += [{"from": int(a), "to": int(b), "weight": float(rng.uniform(0.5, 2))}
              for a, b in rng.integers(0, n, size=(2 * n, 2)) if a != b]
    return {"graph": {"edges": edges, "n": n}, "requirements": {"min_feasible_pairs": 1}}


def check_costs(repeats: int, sizes: list[int]) -> list[dict[str, Any]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cases: list[tuple[str, list[str], str]] = [
            ("examples/paper.json (3 requirements)", [str(PAPER)], str(PAPER)),
            ("examples/fragile.json (4 requirements)", [str(FRAGILE)], str(PAPER)),
            ("paper + fragile", [str(PAPER), str(FRAGILE)], str(PAPER)),
        ]
        for n in sizes:
            path = Path(tmp) / f"random{n}.json"
            path.write_text(json.dumps(_random_design(n, seed=n)))
            cases.append((f"random n = {n}, min_feasible_pairs", [str(path)], str(path)))
        for label, files, baseline in cases:
            check = [_timed([GTP, "check", *files], ok=(0, 1)) for _ in range(repeats)]
            spectrum = [_timed([GTP, "spectrum", baseline]) for _ in range(repeats)]
            rows.append({
                "case": label,
                "check_s": statistics.median(r[0] for r in check),
                "check_rss": max(r[1] for r in check),
                "spectrum_s": statistics.median(r[0] for r in spectrum),
                "passed": json.loads(check[0][2])["passed"],
            })
    return rows


NAMES = {"echo-bare": "trivial route, bare app (baseline)",
         "echo-auth-off": "trivial route + shipping layer, auth off",
         "echo-auth-on": "trivial route + shipping layer, bearer token",
         "bare": "POST /v1/spectrum route, bare app (baseline)",
         "auth-off": "create_app, auth off",
         "auth-on": "create_app, bearer token"}


def report(over: dict[str, dict[str, float]], rss: float, checks: list[dict[str, Any]],
           requests: int, repeats: int) -> str:
    lines = [
        "# Shipping: auth, limits, metrics overhead and `gtp check` cost",
        "",
        f"Machine: 2 cores, shared with other jobs (noisy); medians of {repeats} repetitions.",
        "",
        "## A. Per-request cost of the shipping layer (limits + metrics + JSON request log "
        f"+ bearer auth), {requests} sequential in-process ASGI requests per repetition, "
        "paper design as the body",
        "",
        "| app | median latency (µs) | p99 (µs) | vs baseline | overhead (µs) |",
        "|---|---:|---:|---:|---:|",
    ]
    for group in (VARIANTS[:3], VARIANTS[3:]):
        base = over[group[0]]["median_us"]
        for v in group:
            r = over[v]
            lines.append(f"| {NAMES[v]} | {r['median_us']:.0f} | {r['p99_us']:.0f} | "
                         f"{r['median_us'] / base:.2f} | {r['median_us'] - base:+.0f} |")
    lines += [
        "",
        f"Variants interleaved in one process (peak RSS {rss:.0f} MiB for all six apps).",
        "",
        "## B. `gtp check` whole process (what a CI job pays), against `gtp spectrum`",
        "",
        "| design(s) | verdict | gtp check (s) | gtp spectrum (s) | ratio | peak RSS (MiB) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for c in checks:
        verdict = "pass (exit 0)" if c["passed"] else "fail (exit 1)"
        lines.append(f"| {c['case']} | {verdict} | {c['check_s']:.2f} | {c['spectrum_s']:.2f} | "
                     f"{c['check_s'] / c['spectrum_s']:.1f} | {c['check_rss']:.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--requests", type=int, default=2000)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 500, 2000])
    parser.add_argument("--check-repeats", type=int, default=3)
    parser.add_argument("--overhead-worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "ship.md")
    args = parser.parse_args()
    if args.overhead_worker:
        sys.path.insert(0, str(ROOT))
        overhead_worker(args.requests, args.repeats)
        return
    rows, rss = overhead(args.requests, args.repeats)
    table = report(rows, rss, check_costs(args.check_repeats, args.sizes), args.requests,
                   args.repeats)
    print(table)
    # The hand-written "README notes" section below the tables survives a re-run.
    old = args.out.read_text() if args.out.exists() else ""
    notes = old[old.index(NOTES):] if NOTES in old else ""
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(table + ("\n" + notes if notes else ""))


if __name__ == "__main__":
    main()
