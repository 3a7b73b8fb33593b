"""The controller comparison on a seeded corpus (issue 23): `kept` and `holds` per controller.

    .venv/bin/python bench/bench_controllers.py            # writes bench/results/controllers.md
    .venv/bin/python bench/bench_controllers.py --count 4  # a subset, JSON lines on stdout

Designs: tests/corpus.py ``corpus(count, seed=23, low=5, high=60)`` (every family, 2-D and 3-D)
plus issue 9's family at n = 7-13 (``issue_designs(8, 7, 13)``, the designs issue 23 was measured
on), the document's defaults (the paper's disturbance and gains cycled over the agents, 100 s,
dt = 1e-3, horizon 100 s, tolerance 0.1). Per design and controller: kept, holds, drift, rescale
and, where the pattern does not hold, the reason the result gives. Wall seconds per run and the
machine load are recorded (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gtp.analysis.scenario import CONTROLLERS, SimulationParameters  # noqa: E402
from gtp.solvers.comparison import simulate_comparison  # noqa: E402
from tests.corpus import CorpusDesign, corpus, issue_designs  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "controllers.md"
SEED = 23


def designs(count: int) -> list[CorpusDesign]:
    return [*corpus(count, seed=SEED, low=5, high=60), *issue_designs(8, 7, 13)]


def measure(design: CorpusDesign, t_sim: float) -> dict[str, Any]:
    start = time.perf_counter()
    run = simulate_comparison(design.network, design.pair, SimulationParameters(t_sim=t_sim))
    row: dict[str, Any] = {"design": design.name, "n": design.network.n,
                           "dimension": design.network.dimension,
                           "seconds": round(time.perf_counter() - start, 1),
                           "load": round(os.getloadavg()[0], 1)}
    for name in CONTROLLERS:
        if name in run.not_applicable:
            row[name] = {"applicable": False, "reason": run.not_applicable[name]}
            continue
        m = run.metrics[name].overall
        assert m.drift is not None
        row[name] = {"kept": m.kept, "holds": m.drift.holds, "drift": m.drift.drift,
                     "rescale": m.drift.rescale, "reason": m.holds_reason}
    return row


def _cell(c: dict[str, Any]) -> str:
    if not c.get("applicable", True):
        return "n/a"
    return (f"{'K' if c['kept'] else '-'}{'H' if c['holds'] else '-'} "
            f"{c['drift']:.2g}")


def write_table(rows: list[dict[str, Any]]) -> None:
    lines = ["# Controller comparison on a seeded corpus (bench/bench_controllers.py)", "",
             "Defaults of the design document (the paper's disturbance and gains cycled), "
             "100 s, dt = 1e-3; limit ln(1.1)/100 = 9.5e-4 1/s. Cell: K = kept, H = holds, "
             "then the drift (1/s).", "",
             "| design | n | d | s (load) | " + " | ".join(CONTROLLERS) + " |",
             "|---|---|---|---|" + "---|" * len(CONTROLLERS)]
    for r in rows:
        lines.append(f"| {r['design']} | {r['n']} | {r['dimension']} | {r['seconds']} "
                     f"({r['load']}) | " + " | ".join(_cell(r[c]) for c in CONTROLLERS) + " |")
    lines += ["", "| controller | applicable | kept | holds |", "|---|---|---|---|"]
    for c in CONTROLLERS:
        ran = [r[c] for r in rows if r[c].get("applicable", True)]
        lines.append(f"| {c} | {len(ran)} of {len(rows)} | {sum(x['kept'] for x in ran)} | "
                     f"{sum(x['holds'] for x in ran)} |")
    reasons = [f"- {r['design']} {c}: {r[c]['reason']}" for r in rows for c in ("mrac",)
               if r[c].get("reason")]
    if reasons:
        lines += ["", "MRAC where it does not hold (the result's `holds_reason`):", "", *reasons]
    RESULTS.write_text("\n".join(lines) + "\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, help="corpus designs (default 14, writes the table)")
    parser.add_argument("--t-sim", type=float, default=100.0)
    args = parser.parse_args()
    rows = []
    for design in designs(args.count or 14):
        row = measure(design, args.t_sim)
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.count is None:
        write_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
