"""Validate once per process (issue 17): what one request costs in validation, before and after.

Counts, for one margins request on the paper's design along the synchronous HTTP path (the HTTP
process validates the body, the worker runs ``run_document``): document validations, spanning-tree
checks (the strongly connected components), dense Laplacian checks and sensitivity computations.
Times, for ring designs of n agents: the HTTP process's validation, and what the worker spends
before it can start the task: re-validating the canonical JSON (before) or unpickling the
validated document, Laplacian included (after; a job item, read back from the store, is
re-validated once, see ``gtp.core.loading.stored_design``).

    python bench/bench_validate_once.py      # writes bench/results/validate_once.md
"""

from __future__ import annotations

import collections
import importlib
import json
import os
import pickle
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

COUNTS: collections.Counter[str] = collections.Counter()


def _count(module: str, attribute: str, label: str) -> None:
    mod = importlib.import_module(module)
    if not hasattr(mod, attribute):
        return
    inner = getattr(mod, attribute)

    def counted(*args: Any, **kwargs: Any) -> Any:
        COUNTS[label] += 1
        return inner(*args, **kwargs)

    setattr(mod, attribute, counted)


def count_margins_request() -> dict[str, int]:
    for module in ("gtp.core.schemas.design", "gtp.analysis.graph"):
        _count(module, "require_spanning_tree", "spanning-tree checks")
        _count(module, "validate_laplacian", "dense Laplacian checks")
    for module in ("gtp.solvers.worst_case", "gtp.solvers.margin", "gtp.core.tasks.margins"):
        _count(module, "sensitivities", "sensitivity computations")
    import gtp.core.loading as loading
    from gtp.core.tasks import TASKS
    from gtp.service.batch import executors

    _count("gtp.core.loading", "validate_design", "document validations")
    doc = json.loads((ROOT / "examples" / "paper.json").read_text())
    design = loading.validate_design(doc)  # the HTTP process
    reply = executors.run_document(TASKS["margins"], *_handed(design), {})  # the worker
    assert reply[0] == "ok", reply
    return {k: v for k, v in COUNTS.items() if k}


def _handed(design: Any) -> tuple[Any]:
    """What the HTTP process hands the worker (pickled by the pool, as a real hand-off is)."""
    return (pickle.loads(pickle.dumps(design)),)


def ring(n: int) -> dict[str, Any]:
    edges = [{"from": (i + 1) % n, "to": i, "weight": 1.0 + 0.3 * (i % 3)} for i in range(n)]
    edges += [{"from": (i + 2) % n, "to": i, "weight": 0.5} for i in range(n)]
    lap = [[0.0] * n for _ in range(n)]
    for e in edges:
        lap[e["to"]][e["from"]] -= e["weight"]
        lap[e["to"]][e["to"]] += e["weight"]
    return {"graph": {"laplacian": lap}, "axis": [1, 2, 3]}


def median(f: Any, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _row(n: int) -> str:
    from gtp.analysis.graph import require_spanning_tree
    from gtp.core.content import canonical_json
    from gtp.core.loading import validate_design

    doc = ring(n)
    design = validate_design(doc)
    http = median(lambda: validate_design(doc))
    text = canonical_json(design)
    revalidate = median(lambda: validate_design(json.loads(text)).graph.matrix)
    tree = median(lambda: require_spanning_tree(design.graph.matrix))
    blob = pickle.dumps(design)
    unpickle = median(lambda: pickle.loads(blob))
    return (f"| {n} | {1e3 * http:.1f} | {1e3 * revalidate:.1f} | {1e3 * unpickle:.1f} "
            f"| {1e3 * tree:.1f} | {len(text) / 1e6:.2f} / {len(blob) / 1e6:.2f} |")


def main() -> None:
    counts = count_margins_request()
    rows = []
    for n in (5, 200, 800):
        rows.append(_row(n))
    load = os.getloadavg()[0]
    lines = ["# Validate once per process", "",
             f"Load average {load:.1f} on {os.cpu_count()} cores (medians of 5).", "",
             "One margins request on the paper's design, sync HTTP path (HTTP process + worker):",
             "", "| what | count |", "|---|---|",
             *[f"| {k} | {v} |" for k, v in sorted(counts.items())], "",
             "Validation per request (ms), ring designs:", "",
             "| n | HTTP process validates | worker re-validates the JSON (before; jobs still, "
             "once) | worker unpickles the validated document (after, sync) | the "
             "spanning-tree check alone | JSON / pickle MB |",
             "|---|---|---|---|---|---|", *rows, ""]
    out = ROOT / "bench" / "results" / "validate_once.md"
    out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
