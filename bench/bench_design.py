"""Benchmark of the weight synthesis (`gtp design`): margin improvement and time against n on a
seeded set of random digraphs, and against plain random search with the same time budget.

    .venv/bin/python bench/bench_design.py               # all; writes bench/results/design.md
    .venv/bin/python bench/bench_design.py --sizes 5 10  # a subset, JSON lines on stdout

Each design runs the whole `design` task in process (synthesis, then `margins` on the input and
on the candidates): wall and CPU seconds of that call. The random search draws log-uniform weights
within the same bounds, scales each to the slow frequency (so the time scale holds), keeps those
meeting every constraint and ranks them by the same first-order fragility; it gets the wall time
the optimiser's synthesis took, and its best weights are verified by the same `margins` run.
Improvements are guaranteed-margin ratios when both margins are certified, attained otherwise.
Whole-process `gtp design` (imports, NLP build, margins) is timed separately under /usr/bin/time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import gtp.core.tasks.design as design_task  # noqa: E402
from bench.timing import run_once  # noqa: E402
from gtp.analysis.network import Network  # noqa: E402
from gtp.analysis.pattern import Pair, feasible_pairs, wrap_angle  # noqa: E402
from gtp.analysis.sensitivity import sensitivities  # noqa: E402
from gtp.analysis.spectrum import spectrum  # noqa: E402
from gtp.analysis.timescale import (  # noqa: E402
    Targets,
    constraints,
    first_order_slope,
    modal_coupling,
    time_scale,
)
from gtp.analysis.weights import EdgeSet, edges_of_laplacian  # noqa: E402
from gtp.core.loading import validate_design  # noqa: E402
from gtp.core.tasks import run_task  # noqa: E402
from gtp.core.tasks.context import DesignContext  # noqa: E402
from tests.analysis.test_sensitivity import random_design  # noqa: E402

SIZES = (5, 10, 20, 30)
SEEDS = {5: 3, 10: 3, 20: 2, 30: 1}
WHOLE = (10, 30)  # sizes timed as a whole `gtp design` process
RESULTS = ROOT / "bench" / "results" / "design.md"
PAPER = ROOT / "examples" / "paper.json"


def _document(lap: np.ndarray) -> dict[str, Any]:
    return {"graph": {"laplacian": lap.tolist()}, "axis": [1, 2, 3], "synthesis": {"seed": 0}}


def _fragility(net: Network, pair: Pair) -> float:
    rates = sensitivities(net.laplacian, pair, net.axis, net.dimension).rate
    return first_order_slope(rates) + modal_coupling(net.laplacian, pair, net.axis,
                                                     net.dimension)


def random_search(net: Network, pair: Pair, edges: EdgeSet, goal: Targets, budget: float,
                  seed: int) -> tuple[np.ndarray, int, float, int]:
    """Best weights by fragility among those meeting every constraint, within ``budget`` s:
    (weights, its pair index, its fragility, samples drawn). The input weights compete."""
    rng = np.random.default_rng(seed)
    weights = -net.laplacian[edges.target, edges.source]
    best = (weights, pair.index, _fragility(net, pair))
    drawn, start = 0, time.perf_counter()
    lo, hi = np.log(goal.lower), np.log(goal.upper)
    while time.perf_counter() - start < budget:
        drawn += 1
        w = np.exp(rng.uniform(lo, hi))
        spec = spectrum(edges.laplacian(w))
        pairs = feasible_pairs(spec).pairs
        if not pairs:
            continue
        p = min(pairs, key=lambda q: abs(wrap_angle(q.theta_f - pair.theta_f)))
        w = np.clip(w * goal.omega_slow / time_scale(spec, p).slow_frequency, goal.lower,
                    goal.upper)
        lap = edges.laplacian(w)
        spec = spectrum(lap)
        pairs = feasible_pairs(spec).pairs
        if not pairs:
            continue
        p = min(pairs, key=lambda q: abs(wrap_angle(q.theta_f - pair.theta_f)))
        if not all(c.holds for c in constraints(time_scale(spec, p), w, goal)):
            continue
        value = _fragility(Network(lap, net.axis, net.dimension), p)
        if value < best[2]:
            best = (w, p.index, value)
    return best[0], best[1], best[2], drawn


def _ratio(after: float | None, before: float | None) -> float | None:
    """after / before, None when either margin is missing or the input's is 0."""
    return None if after is None or not before else after / before


def _eps(margin: dict[str, Any], basis: str) -> float:
    return float(margin["guaranteed_bound"] if basis == "guaranteed_bound" else margin["bound"])


def one(n: int, k: int) -> dict[str, Any]:
    lap, pair = random_design(1000 + 10 * n + k, n)
    doc = validate_design(_document(lap))
    timed: dict[str, float] = {}
    synthesize = getattr(design_task, "synthesize")  # noqa: B009 (timed in place below)

    def clocked(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return synthesize(*args, **kwargs)
        finally:
            timed["synthesis"] = time.perf_counter() - start

    setattr(design_task, "synthesize", clocked)  # noqa: B010
    try:
        wall, cpu = time.perf_counter(), time.process_time()
        result = run_task("design", doc).model_dump(mode="json")
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    finally:
        setattr(design_task, "synthesize", synthesize)  # noqa: B010
    net = doc.network
    edges, w = edges_of_laplacian(lap)
    goal = design_task.targets(doc.synthesis, edges, w, time_scale(spectrum(lap), pair))
    rw, rpair, rfrag, drawn = random_search(net, pair, edges, goal, timed["synthesis"], seed=k)
    basis = result["improvement_basis"]
    before = _eps(result["before"]["margin"], basis)
    ratios = {key: _ratio(result["after"]["margin"][key], result["before"]["margin"][key])
              for key in ("bound", "guaranteed_bound")}
    new = validate_design(result["design"])
    new_ctx = DesignContext(new)
    rdoc = dict(_document(edges.laplacian(rw)), pair=rpair)
    rmargin = run_task("margins", validate_design(rdoc)).model_dump(mode="json")["margin"]
    return {
        "n": n, "seed": k, "edges": edges.m, "status": result["status"],
        "holds": all(c["holds"] for c in result["constraints"]),
        "improvement": result["improvement"], "basis": basis,
        "attained_improvement": ratios["bound"],
        "guaranteed_improvement": ratios["guaranteed_bound"],
        "attained_before": result["before"]["margin"]["bound"],
        "attained_after": result["after"]["margin"]["bound"],
        "binding_before": result["before"]["margin"]["binding"],
        "binding_after": result["after"]["margin"]["binding"],
        "random_improvement": _eps(rmargin, basis) / before if before > 0 else None,
        "fragility_before": _fragility(net, pair),
        "fragility_after": _fragility(new.network, new_ctx.pair()),
        "random_fragility": rfrag, "random_samples": drawn,
        "kept_input": result["after"]["weights"] == result["before"]["weights"],
        "wall": wall, "cpu": cpu, "synthesis_wall": timed["synthesis"],
        "solves": result["solves"],
    }


def whole_process(n: int) -> dict[str, Any]:
    lap, _ = random_design(1000 + 10 * n, n)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "design.json"
        src.write_text(json.dumps(_document(lap)))
        run = run_once([str(ROOT / ".venv" / "bin" / "gtp"), "design", str(src)])
    return {"n": n, "wall": run.wall, "peak_rss_mib": run.peak_rss_mib}


def paper() -> dict[str, Any]:
    out = {}
    for label, synthesis in (("time scale pinned", {}),
                             ("ratio pinned at the paper's 8.067", {"ratio": [-8067, 1000]})):
        doc = json.loads(PAPER.read_text())
        doc["synthesis"] = synthesis
        wall = time.perf_counter()
        r = run_task("design", validate_design(doc)).model_dump(mode="json")
        out[label] = {"wall": time.perf_counter() - wall, "status": r["status"],
                      "improvement": r["improvement"], "basis": r["improvement_basis"],
                      "before": r["before"], "after": r["after"],
                      "holds": all(c["holds"] for c in r["constraints"])}
    return out


def _median(rows: list[dict[str, Any]], key: str) -> str:
    """Median of a ratio over the rows that have it ("-" when none does)."""
    values = [r[key] for r in rows if r[key] is not None]
    return f"{statistics.median(values):.2f}x" if values else "-"


def _table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| n | designs | constraints hold | kept input | median improvement | min | "
             "median attained (all-mode) | median guaranteed | "
             "median random search (same time) | optimiser beats random | median wall (s) | "
             "median CPU (s) | median synthesis (s) |", "|" + "---|" * 13]
    for n in sorted({r["n"] for r in rows}):
        rs = [r for r in rows if r["n"] == n]
        imp = [r["improvement"] or 0.0 for r in rs]
        rnd = [r["random_improvement"] or 0.0 for r in rs]
        lines.append(
            f"| {n} | {len(rs)} | {sum(r['holds'] for r in rs)}/{len(rs)} | "
            f"{sum(r['kept_input'] for r in rs)} | {statistics.median(imp):.2f}x | "
            f"{min(imp):.2f}x | {_median(rs, 'attained_improvement')} | "
            f"{_median(rs, 'guaranteed_improvement')} | {statistics.median(rnd):.2f}x | "
            f"{sum(a >= b for a, b in zip(imp, rnd, strict=True))}/{len(rs)} | "
            f"{statistics.median(r['wall'] for r in rs):.1f} | "
            f"{statistics.median(r['cpu'] for r in rs):.1f} | "
            f"{statistics.median(r['synthesis_wall'] for r in rs):.1f} |")
    return lines


def report(rows: list[dict[str, Any]], whole: list[dict[str, Any]], pap: dict[str, Any],
           load: str) -> str:
    imp = [r["improvement"] or 0.0 for r in rows]
    lines = ["# Weight synthesis benchmark (`bench/bench_design.py`)", "",
             f"Load average before / after: {load}. 2 shared cores, other engineers' jobs "
             "running: wall times are inflated by the load; CPU seconds are this process's.", "",
             "## Paper design (SPEC section 3), 7 edges", "",
             "| request | status | eps* before | eps* after | guaranteed before | guaranteed "
             "after | improvement | ratio after | settling after | wall (s) |",
             "|" + "---|" * 10]
    for label, p in pap.items():
        b, a = p["before"], p["after"]
        lines.append(f"| {label} | {p['status']} | {b['margin']['bound']:.4g} | "
                     f"{a['margin']['bound']:.4g} | {b['margin']['guaranteed_bound']:.4g} | "
                     f"{a['margin']['guaranteed_bound']:.4g} | {p['improvement']:.2f}x | "
                     f"{a['ratio']:.4g} | {a['settling']:.4g} | {p['wall']:.1f} |")
    lines += ["", "## Seeded random digraphs (Hamiltonian cycle + 30 % random edges)", "",
              *_table(rows), "",
              f"Median improvement over all {len(rows)} designs: {statistics.median(imp):.2f}x "
              f"(never below 1: a candidate whose verified margin is lower is passed over); "
              f"attained (all-mode) {_median(rows, 'attained_improvement')}, guaranteed "
              f"{_median(rows, 'guaranteed_improvement')}.", "",
              "## Whole process `gtp design FILE`", "", "| n | wall (s) | peak RSS (MiB) |",
              "|---|---|---|"]
    lines += [f"| {w['n']} | {w['wall']:.1f} | {w['peak_rss_mib']:.0f} |" for w in whole]
    lines += ["", "## Every design", "", "```", *(json.dumps(r) for r in rows), "```", ""]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=None)
    args = parser.parse_args()
    if args.sizes:
        for n in args.sizes:
            for k in range(SEEDS.get(n, 1)):
                print(json.dumps(one(n, k)), flush=True)
        return 0
    load_before = os.getloadavg()
    pap = paper()
    print(json.dumps(pap), flush=True)
    rows = []
    for n in SIZES:
        for k in range(SEEDS[n]):
            rows.append(one(n, k))
            print(json.dumps(rows[-1]), flush=True)
    whole = [whole_process(n) for n in WHOLE]
    load_after = os.getloadavg()
    load = " / ".join(", ".join(f"{x:.1f}" for x in la) for la in (load_before, load_after))
    RESULTS.write_text(report(rows, whole, pap, load))
    print(RESULTS.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
