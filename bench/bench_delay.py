"""Benchmark of the communication-delay answers (issue 19, SPEC section 10).

    .venv/bin/python bench/bench_delay.py            # everything -> bench/results/delay.md
    .venv/bin/python bench/bench_delay.py --scaling 100 1000

- Paper design: growth at h = 0.72 ms and h* (T = 100 s, tau = 0.1) in the relative model against
  Lambert W written out here (all modes, branches -3..3, Brent on the growth), both models'
  first-order slopes, the neighbours model's h*, and the delay-aware gains for h0 = 50 ms (the
  rightmost root's distance from the axis).
- Neighbours model against a fine collocation: on seeded corpus designs with n <= 30, the
  growth gtp reports (collocation at the default N refined by Newton) against the rightmost
  eigenvalue of the generator at N = 30 without refinement, at h = 0.3 / omega_max.
- Whole process: `gtp delay FILE` (imports, spectrum, roots at delay.bound, slopes, h*) on one
  seeded digraph per size under ``/usr/bin/time -v``, both models, OPENBLAS_NUM_THREADS=1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.timing import median_run  # noqa: E402
from tests.corpus import corpus, large  # noqa: E402

PAPER_L = [[1.5, -1, -0.5, 0, 0], [0, 1.5, -1.5, 0, 0], [0, 0, 1.5, -1.5, 0],
           [-1, -1, 0, 2, 0], [0, 0, 0, -2, 2]]
SIZES = (100, 1000)
TARGETS = {100: 5.0, 1000: 60.0}  # issue 19: whole process, quiet machine, seconds
FINE_NODES = 30


def _paper_problem(model: str) -> Any:
    from gtp.analysis.network import Network
    from gtp.analysis.pattern import feasible_pairs
    from gtp.analysis.rotation import unit_axis
    from gtp.analysis.spectrum import spectrum
    from gtp.solvers.delay import delay_problem

    lap = np.array(PAPER_L, dtype=float)
    pair = feasible_pairs(spectrum(lap)).pairs[0]
    return delay_problem(Network(lap, unit_axis([1.0, 2.0, 3.0]), 3), pair, model)


def _lambert_growth(problem: Any, h: float) -> float:
    from scipy.special import lambertw

    pair = problem.pair
    mu = problem.plane.modes
    nu = np.concatenate([mu * np.exp(1j * pair.theta_f), mu])
    z = nu[nu != 0] * h * math.exp(pair.g_f * h)
    return float(max((-pair.g_f + lambertw(z, k) / h).real.max() for k in range(-3, 4)))


def paper() -> dict[str, Any]:
    from scipy.optimize import brentq

    from gtp.solvers.delay import (
        critical_slopes,
        delay_aware_gains,
        delay_margin,
        delay_problem,
        delay_roots,
    )

    out: dict[str, Any] = {}
    rel = _paper_problem("relative")
    limit = math.log1p(0.1) / 100.0
    growth = delay_roots(rel, 0.72e-3).growth
    lambert = _lambert_growth(rel, 0.72e-3)
    margin = delay_margin(rel, 100.0, 0.1)
    h_lambert = brentq(lambda h: _lambert_growth(rel, h) - limit, 1e-4, 1e-2, xtol=1e-16)
    out["relative"] = {
        "slopes": critical_slopes(rel), "growth_0.72ms": growth, "lambert_0.72ms": lambert,
        "growth_rel_error": abs(growth - lambert) / lambert, "h_star": margin.h_star,
        "h_star_lambert": h_lambert,
        "h_star_rel_error": abs((margin.h_star or math.nan) - h_lambert) / h_lambert,
    }
    nb = _paper_problem("neighbours")
    nb_margin = delay_margin(nb, 100.0, 0.1)
    out["neighbours"] = {"slopes": critical_slopes(nb), "h_star": nb_margin.h_star,
                         "growth_0.72ms": delay_roots(nb, 0.72e-3).growth}
    for model, problem in (("relative", rel), ("neighbours", nb)):
        gains = delay_aware_gains(problem, 0.05)
        entry: dict[str, Any] = {"theta_f": gains.theta_f, "g_f": gains.g_f,
                                 "omega": gains.omega, "feasible": gains.feasible,
                                 "reason": gains.reason}
        if gains.theta_f is not None and gains.g_f is not None:
            shifted = delay_problem(problem.network, problem.pair, problem.model,
                                    gains.theta_f, gains.g_f)
            entry["critical_on_axis"] = max(abs(c.real) for c in
                                            delay_roots(shifted, 0.05).critical)
            entry["rightmost"] = delay_roots(shifted, 0.05).growth
        out[model]["nominal_50ms"] = entry
    return out


def fine_collocation(count: int) -> dict[str, Any]:
    from gtp.analysis.delay import collocated_roots
    from gtp.solvers.delay import delay_problem, delay_roots

    errors = []
    for design in corpus(count, seed=31, high=30):
        problem = delay_problem(design.network, design.pair, "neighbours")
        h = 0.3 / max(abs(design.pair.omega_a), abs(design.pair.omega_b))
        ours = delay_roots(problem, h)
        fine = max((complex(collocated_roots(b, h, 1, FINE_NODES).values[0])
                    for b in problem.blocks), key=lambda s: s.real)
        errors.append(abs(ours.rightmost - fine) / max(1.0, abs(fine)))
    return {"designs": len(errors), "max_rel_error": max(errors),
            "median_rel_error": statistics.median(errors)}


def scaling(sizes: tuple[int, ...], repeats: int = 1) -> list[dict[str, Any]]:
    rows = []
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # inherited by the timed processes
    for design in large(sizes):
        lap = design.network.laplacian
        edges = [{"from": int(j), "to": int(i), "weight": float(-lap[i, j])}
                 for i, j in zip(*np.nonzero(lap), strict=True) if i != j]
        for model in ("relative", "neighbours"):
            doc = {"graph": {"edges": edges, "n": design.network.n},
                   "axis": design.network.axis.tolist(), "pair": design.pair.index,
                   "delay": {"model": model}}
            with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as fh:
                json.dump(doc, fh)
            cmd = [sys.executable, "-m", "gtp", "delay", fh.name]
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            run = median_run(cmd, repeats)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime) / repeats
            answer = json.loads(subprocess.run(cmd, capture_output=True, text=True).stdout)
            Path(fh.name).unlink()
            row = {"n": design.network.n, "model": model, "wall": run.wall, "cpu": cpu,
                   "peak_rss_mib": run.peak_rss_mib, "h_star": answer["margin"]["h_star"],
                   "growth": answer["growth"]}
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def report(result: dict[str, Any], fine: dict[str, Any], rows: list[dict[str, Any]],
           load: str) -> str:
    rel, nb = result["relative"], result["neighbours"]
    lines = [
        "# Communication delay benchmark (bench/bench_delay.py)", "",
        f"Machine load at the start: `{load}`.", "",
        "## Paper design (T = 100 s, tau = 0.1)", "",
        "| quantity | relative model | neighbours model |", "|---|---|---|",
        f"| Re ds/dh, modes a / b (1/s per s) | {rel['slopes'][0]:.4f} / {rel['slopes'][1]:.4f}"
        f" | {nb['slopes'][0]:.4f} / {nb['slopes'][1]:.4f} |",
        f"| growth at h = 0.72 ms (1/s) | {rel['growth_0.72ms']:.6e} | "
        f"{nb['growth_0.72ms']:.6e} |",
        f"| h* (ms) | {1e3 * rel['h_star']:.6f} | {1e3 * nb['h_star']:.6f} |", "",
        f"Relative model against Lambert W written out in the benchmark: growth relative error "
        f"{rel['growth_rel_error']:.1e}, h* relative error {rel['h_star_rel_error']:.1e} "
        f"(target 1e-6).", "",
        "Delay-aware gains for h0 = 50 ms:", "",
        "| model | theta_f | g_f | omega_a, omega_b | max abs Re of the critical roots | "
        "rightmost root Re | feasible |", "|---|---|---|---|---|---|---|",
    ]
    for model in ("relative", "neighbours"):
        g = result[model]["nominal_50ms"]
        omega = ", ".join(f"{w:.6f}" for w in g["omega"]) if g["omega"] else "-"
        lines.append(f"| {model} | {g['theta_f']:.7f} | {g['g_f']:.7f} | {omega} | "
                     f"{g.get('critical_on_axis', float('nan')):.1e} | "
                     f"{g.get('rightmost', float('nan')):.3e} | {g['feasible']}"
                     f"{' (' + g['reason'] + ')' if g['reason'] else ''} |")
    lines += [
        "", "## Neighbours model against a fine collocation", "",
        f"{fine['designs']} corpus designs (n <= 30, 2-D and 3-D), h = 0.3 / omega_max: "
        f"largest relative difference of the rightmost root {fine['max_rel_error']:.1e}, "
        f"median {fine['median_rel_error']:.1e} (target 1e-6).", "",
        "## Whole process `gtp delay FILE` (OPENBLAS_NUM_THREADS=1)", "",
        "| n | model | wall (s) | CPU (s) | target (s, quiet machine) | peak RSS (MiB) |",
        "|---|---|---|---|---|---|",
    ]
    lines += [f"| {r['n']} | {r['model']} | {r['wall']:.1f} | {r['cpu']:.1f} | "
              f"{TARGETS.get(r['n'], '-')} | {r['peak_rss_mib']:.0f} |" for r in rows]
    lines += ["", "CPU is user + system time of the process (`getrusage` of the children): on "
              "the shared 2-core machine the wall time is the CPU time stretched by the load."]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scaling", type=int, nargs="*", default=None, metavar="N")
    parser.add_argument("--count", type=int, default=12, help="designs against the fine "
                                                              "collocation (default 12)")
    args = parser.parse_args()
    if args.scaling is not None:
        scaling(tuple(args.scaling) or SIZES)
        return 0
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    text = report(paper(), fine_collocation(args.count), scaling(SIZES), load)
    (ROOT / "bench" / "results" / "delay.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
