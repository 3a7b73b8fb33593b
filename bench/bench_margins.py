"""Benchmark of the robustness margins: worst case (CasADi/IPOPT), certificate (cvxpy/Clarabel)
and a sampling baseline (box vertices + random points + Nelder-Mead), for n in {5, 10, 20, 50}.

    .venv/bin/python bench/bench_margins.py            # everything, writes bench/results/margins.md
    .venv/bin/python bench/bench_margins.py --one 10   # one size, JSON on stdout

Each size runs in its own process under ``/usr/bin/time -v`` (peak RSS of that process). Times are
medians over repetitions after one cold call (which includes building the NLP / compiling the SDP).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gtp.analysis.pattern import Pair, feasible_pairs  # noqa: E402
from gtp.analysis.rotation import unit_axis  # noqa: E402
from gtp.analysis.sensitivity import circular_block, sensitivities  # noqa: E402
from gtp.analysis.spectrum import spectrum  # noqa: E402
from tests.analysis.test_sensitivity import random_design  # noqa: E402
from tests.conftest import PAPER_L  # noqa: E402

SIZES = (5, 10, 20, 50)
EPS = 0.01
AXIS = unit_axis([1.0, 2.0, 3.0])
# Certificate sizes attempted, with repetitions (the SDP cost grows like (4n)^6, see the notes).
CERT_REPS = {5: 5, 10: 3, 20: 0}
WC_REPS = {5: 7, 10: 5, 20: 5, 50: 3}
NOTES = "## README notes"
MAX_VERTICES = 1024  # the baseline enumerates all 2^n vertices up to n = 10, samples beyond


def design(n: int) -> tuple[np.ndarray, Pair]:
    """The paper's design for n = 5, otherwise the tests' seeded random weighted digraph
    (Hamiltonian cycle plus 30 % random edges) with a feasible pair."""
    if n == 5:
        return PAPER_L, feasible_pairs(spectrum(PAPER_L)).pair(0)
    return random_design(n, n)


def _timed(fn: Any, reps: int) -> tuple[float, float, Any]:
    """(cold seconds, median warm seconds, last result)."""
    start = time.perf_counter()
    result = fn()
    cold = time.perf_counter() - start
    warm = []
    for _ in range(reps):
        start = time.perf_counter()
        result = fn()
        warm.append(time.perf_counter() - start)
    return cold, statistics.median(warm) if warm else math.nan, result


def baseline(lap: np.ndarray, pair: Pair) -> dict[str, float]:
    """Sampling: all (or MAX_VERTICES random) vertices, 500 random points, then Nelder-Mead
    (bounded) from the best sample, on max_k Re(lambda_k) of the n x n block with modes
    followed from the first-order prediction."""
    from scipy.optimize import minimize

    n = lap.shape[0]
    sens = sensitivities(lap, pair, AXIS, 3).eigenvalue
    nominal = np.array([1j * pair.omega_a, 1j * pair.omega_b])
    evals = 0

    def rate(delta: np.ndarray) -> float:
        nonlocal evals
        evals += 1
        ev = np.linalg.eigvals(circular_block(lap, pair.mu_a, pair.theta_f + delta))
        pred = nominal + sens.T @ delta
        return max(float(ev[np.argmin(np.abs(ev - p))].real) for p in pred)

    rng = np.random.default_rng(0)
    start = time.perf_counter()
    if 2 ** n <= MAX_VERTICES:
        vertices = np.array(list(itertools.product([-EPS, EPS], repeat=n)))
    else:
        vertices = rng.choice([-EPS, EPS], (MAX_VERTICES, n))
    points = np.vstack([vertices, rng.uniform(-EPS, EPS, (500, n))])
    values = [rate(p) for p in points]
    sampled = max(values)
    x0 = points[int(np.argmax(values))]
    res = minimize(lambda d: -rate(np.clip(d, -EPS, EPS)), x0, method="Nelder-Mead",
                   bounds=[(-EPS, EPS)] * n,
                   options={"maxfev": 100 * n, "xatol": 1e-12, "fatol": 1e-15})
    return {"baseline_s": time.perf_counter() - start, "baseline_sampled": sampled,
            "baseline_value": max(sampled, -float(res.fun)), "baseline_evals": evals}


def one(n: int) -> dict[str, Any]:
    from gtp.analysis.network import Network
    from gtp.solvers.certificate import certified_bound
    from gtp.solvers.margin import margin
    from gtp.solvers.worst_case import worst_case

    lap, pair = design(n)
    net = Network(lap, AXIS, 3)
    out: dict[str, Any] = {"n": n}
    cold, warm, wc = _timed(lambda: worst_case(net, pair, EPS), WC_REPS[n])
    out.update(wc_cold_s=cold, wc_s=warm, alpha=wc.alpha, wc_status=wc.status.value)
    if n in CERT_REPS:
        cold, warm, cert = _timed(lambda: certified_bound(net, pair, EPS, lower=wc.alpha),
                                  CERT_REPS[n])
        out.update(cert_cold_s=cold, cert_s=warm, alpha_upper=cert.alpha_upper,
                   gap=cert.alpha_upper / wc.alpha, sdp_solves=cert.solves,
                   cert_status=cert.method,
                   lmi_lower_gap=cert.sdp.lower / wc.alpha if cert.sdp else None)
        if n == 5:
            cold, warm, marg = _timed(lambda: margin(net, pair, 100.0, 0.1), 3)
            out.update(margin_cold_s=cold, margin_s=warm, margin=marg.bound,
                       guaranteed_margin=marg.guaranteed_bound)
    out.update(baseline(lap, pair))
    return out


def _measured(cmd: list[str], env: dict[str, str] | None = None) -> tuple[str, float, int]:
    """Run under /usr/bin/time -v: (stdout, wall seconds, peak RSS in KB)."""
    run = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True,
                         check=True, env=env, cwd=ROOT)
    rss = next(int(line.split(":")[1]) for line in run.stderr.splitlines()
               if "Maximum resident set size" in line)
    wall = next(line.split("): ")[1] for line in run.stderr.splitlines()
                if "Elapsed (wall clock)" in line)
    mins, secs = wall.split(":")[-2:]
    return run.stdout, 60 * float(mins) + float(secs), rss


def _process_times(env_extra: dict[str, str], reps: int = 5) -> tuple[float, int]:
    env = {**os.environ, **env_extra}
    cmd = [str(ROOT / ".venv/bin/gtp"), "margins", "examples/paper.json"]
    runs = [_measured(cmd, env) for _ in range(reps)]
    return statistics.median(r[1] for r in runs), max(r[2] for r in runs)


def _f(x: Any, fmt: str = ".3g") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def report(rows: list[dict[str, Any]], process: dict[str, tuple[float, int]]) -> str:
    paper = rows[0]
    lines = [
        "# Robustness margins benchmark (`bench/bench_margins.py`)",
        "",
        f"eps = {EPS} rad on every agent, 3-D, axis [1, 2, 3]. n = 5 is the paper's design 0, "
        "the others seeded random digraphs (Hamiltonian cycle + 30 % random edges). "
        "Times are medians of warm repetitions (cold = first call in the process, including "
        "the NLP build / SDP compilation); RSS is the peak of that size's own process "
        "(`/usr/bin/time -v`). 2 shared cores, other jobs running: numbers are noisy.",
        "",
        "| n | worst case (s) | cold (s) | alpha | baseline (s) | baseline value | "
        "baseline / alpha | certificate (s) | cold (s) | SDPs | alpha_upper | gap | "
        "peak RSS (MB) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']} | {_f(r['wc_s'])} | {_f(r['wc_cold_s'])} | {r['alpha']:.7g} | "
            f"{_f(r['baseline_s'])} | {r['baseline_value']:.7g} | "
            f"{r['baseline_value'] / r['alpha']:.6f} | {_f(r.get('cert_s'))} | "
            f"{_f(r.get('cert_cold_s'))} | {r.get('sdp_solves', '-')} | "
            f"{_f(r.get('alpha_upper'), '.5g')} | "
            f"{_f(r.get('gap'), '.3f')} | {r['rss_kb'] / 1024:.0f} |")
    lines += [
        "",
        "Speed-up of the worst case over the sampling baseline (same process, same design): "
        + ", ".join(f"n = {r['n']}: {r['baseline_s'] / r['wc_s']:.1f}x" for r in rows) + ".",
        "",
        "Whole process `gtp margins examples/paper.json` (median of 5, includes imports of "
        "casadi and cvxpy, the NLP build and the SDP compilation):",
        "",
        "| environment | wall (s) | peak RSS (MB) |",
        "|---|---|---|",
    ]
    for name, (wall, rss) in process.items():
        lines.append(f"| {name} | {wall:.2f} | {rss / 1024:.0f} |")
    lines += [
        "",
        f"Paper design, in process: margins (attained + guaranteed) {_f(paper['margin_s'])} s "
        f"warm, {_f(paper['margin_cold_s'])} s cold; eps* = {paper['margin']:.4g} rad, "
        f"guaranteed {paper['guaranteed_margin']:.4g} rad. The LMI itself is infeasible up to "
        f"{paper['lmi_lower_gap']:.4f} alpha (the rest of the gap is the bisection tolerance "
        "and the cos-term checked a posteriori).",
        "",
    ]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--one", type=int, default=None, help="run one size, JSON on stdout")
    args = parser.parse_args()
    if args.one is not None:
        json.dump(one(args.one), sys.stdout)
        return 0
    rows = []
    for n in SIZES:
        stdout, _, rss = _measured([sys.executable, __file__, "--one", str(n)])
        row = json.loads(stdout)
        row["rss_kb"] = rss
        rows.append(row)
        print(json.dumps(row), flush=True)
    process = {"default (OpenBLAS threads = cores)": _process_times({}),
               "OPENBLAS_NUM_THREADS=1": _process_times({"OPENBLAS_NUM_THREADS": "1"})}
    out = ROOT / "bench" / "results" / "margins.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    text = report(rows, process)
    if out.exists() and NOTES in out.read_text():  # keep the hand-written notes
        text += "\n" + NOTES + out.read_text().split(NOTES, 1)[1]
    out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
