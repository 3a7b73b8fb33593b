"""`gtp spectrum` whole-process time vs the eigen-decomposition floor (issue: core analysis).

For random sparse digraphs with n in {100, 400, 1200} (a random spanning tree plus about three
in-edges per agent, stored as an `edges` design file), compare the median wall time of
``gtp spectrum FILE`` with a bare Python process that reads the same file, builds the Laplacian
with numpy and calls ``numpy.linalg.eigvals``. Target: ratio <= 1.2 at n = 1200.

Run: ``.venv/bin/python bench/bench_spectrum.py [--repeats 5] [--sizes 100 400 1200]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import median_run

BASELINE = """
import json, sys
import numpy as np
doc = json.load(open(sys.argv[1]))
g = doc["graph"]
n = g["n"]
a = np.zeros((n, n))
for e in g["edges"]:
    a[e["to"], e["from"]] += e["weight"]
lap = np.diag(a.sum(axis=1)) - a
np.linalg.eigvals(-lap)
"""


def random_design(n: int, seed: int, strongly_connected: bool = False) -> dict[str, object]:
    """A random spanning tree plus 2n random edges; with ``strongly_connected`` a ring through all
    agents instead of the tree, so the Laplacian is irreducible (one block of size n)."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    parents = [order[k - 1] if strongly_connected else order[rng.integers(0, k)]
               for k in range(1, n)]
    edges = [
        {"from": int(p), "to": int(order[k]), "weight": float(rng.uniform(0.5, 2.0))}
        for k, p in enumerate(parents, start=1)
    ]
    if strongly_connected:
        edges.append({"from": int(order[-1]), "to": int(order[0]), "weight": 1.0})
    for _ in range(2 * n):
        i, j = rng.integers(0, n, size=2)
        if i != j:
            edges.append({"from": int(j), "to": int(i), "weight": float(rng.uniform(0.5, 2.0))})
    return {"graph": {"edges": edges, "n": n}, "axis": [1, 2, 3]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 400, 1200])
    args = parser.parse_args()
    gtp = str(Path(sys.executable).with_name("gtp"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cases = [(n, False) for n in args.sizes] + [(max(args.sizes), True)]
        for n, irreducible in cases:
            label = f"{n} (strongly connected)" if irreducible else str(n)
            path = Path(tmp) / f"design_{n}_{irreducible}.json"
            path.write_text(json.dumps(random_design(n, seed=n, strongly_connected=irreducible)))
            base = median_run([sys.executable, "-c", BASELINE, str(path)], args.repeats)
            ours = median_run([gtp, "spectrum", str(path)], args.repeats)
            rows.append((label, ours, base))
            print(f"n={label}: gtp {ours.wall:.3f}s ({ours.peak_rss_mib:.0f} MiB), "
                  f"numpy {base.wall:.3f}s ({base.peak_rss_mib:.0f} MiB), "
                  f"ratio {ours.wall / base.wall:.2f}", file=sys.stderr)
    print("| n | `gtp spectrum` (s) | numpy eigvals process (s) | ratio "
          "| peak RSS gtp / numpy (MiB) |")
    print("|---|---|---|---|---|")
    for n, ours, base in rows:
        print(f"| {n} | {ours.wall:.3f} | {base.wall:.3f} | {ours.wall / base.wall:.2f} | "
              f"{ours.peak_rss_mib:.0f} / {base.peak_rss_mib:.0f} |")


if __name__ == "__main__":
    main()
