"""Probabilistic margin (issue 20): per-sample cost against bare batched numpy eigvals, and the
paper's design at 1e6 samples on 2 cores.

1. Per sample: the loss test of :class:`gtp.solvers.probabilistic.LossModel` (sampling, the
   blocks, the all-mode criterion of ``gtp.analysis.modes``, the critical modes, the count) on
   chunks of ``CHUNK`` samples, against ``numpy.linalg.eigvals`` of the same stacked blocks
   (the plane block, plus the axis block in 3-D) built beforehand. Seeded 3-D corpus designs
   (``tests.corpus``) with n = 5, 20, 100, at eps* and at 4 eps* (where most samples are lost
   and continuation is needed more often). Target: ratio <= 2.
2. The paper's design: the loss count at the bound (0.01 rad) from 1e6 samples, chunks mapped
   over a 2-process pool (target <= 60 s), and a whole ``gtp.probabilistic`` run (bound, curve,
   eps_q) with the default sample count, 1 and 2 processes.

Run: ``.venv/bin/python bench/bench_probabilistic.py [--repeats 3] [--samples 1000000]``
(writes bench/results/probabilistic.md). BLAS single-threaded (the machine is shared).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gtp.analysis.modes import axis_blocks, plane_blocks  # noqa: E402
from gtp.analysis.network import Network  # noqa: E402
from gtp.analysis.pattern import Pair  # noqa: E402
from gtp.analysis.probabilistic import chernoff_samples  # noqa: E402
from gtp.solvers.probabilistic import CHUNK, chunk_losses, chunk_units, total_losses  # noqa: E402
from tests.corpus import corpus  # noqa: E402
from tests.helpers import (  # noqa: E402
    PAPER_NETWORK,
    PAPER_PAIR,
    mission_loss_model,
    mission_margin,
    mission_probabilistic,
)


def _median(f: object, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()  # type: ignore[operator]
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _design(n: int) -> tuple[Network, Pair]:
    found = next(d for d in corpus(200, seed=11, low=n, high=n) if d.network.dimension == 3)
    return found.network, found.pair


def _bare(planes: np.ndarray, axes: np.ndarray) -> None:
    np.linalg.eigvals(planes)
    np.linalg.eigvals(axes)


def per_sample(n: int, repeats: int) -> list[tuple[str, float, float, float]]:
    net, pair = _design(n)
    eps_star = mission_margin(net, pair)
    samples = CHUNK if n <= 20 else 256
    model = mission_loss_model(net, pair, samples)
    rows = []
    for label, eps in (("eps*", eps_star), ("4 eps*", 4 * eps_star)):
        points = np.full((1, n), eps)
        deltas = eps * chunk_units(model, 0)
        planes, axes = plane_blocks(net, pair, deltas), axis_blocks(net, pair, deltas)

        ours = _median(partial(chunk_losses, model, points, 0), repeats) / samples
        floor = _median(partial(_bare, planes, axes), repeats) / samples
        rows.append((f"{label} = {eps:.3g}", ours, floor, ours / floor))
        print(f"n={n} {label}: {ours * 1e6:.1f} us/sample, eigvals {floor * 1e6:.1f} us, "
              f"ratio {ours / floor:.2f}", file=sys.stderr)
    return rows


def million(samples: int) -> tuple[float, int]:
    net, pair = PAPER_NETWORK, PAPER_PAIR
    model = mission_loss_model(net, pair, samples)
    start = time.perf_counter()
    with ProcessPoolExecutor(2) as pool:
        losses = int(total_losses(model, np.full((1, net.n), 0.01), pool.map)[0])
    return time.perf_counter() - start, losses


def whole_run(workers: int) -> tuple[float, str]:
    net, pair = PAPER_NETWORK, PAPER_PAIR
    eps_star = mission_margin(net, pair)
    samples = chernoff_samples(0.02, 0.99)
    start = time.perf_counter()
    if workers == 1:
        result = mission_probabilistic(net, pair, 0.01, eps_star, samples=samples)
    else:
        with ProcessPoolExecutor(workers) as pool:
            result = mission_probabilistic(net, pair, 0.01, eps_star, samples=samples,
                                           map=pool.map)
    seconds = time.perf_counter() - start
    eps_q = result.eps_q or 0.0
    summary = (f"N = {samples}, {len(result.curve)} curve points, eps* = {eps_star:.4g}, "
               f"eps_q = {eps_q:.4g} (ratio {eps_q / eps_star:.3f}), P(0.01) = "
               f"{result.loss.estimate:.4f} [{result.loss.lower:.4f}, {result.loss.upper:.4f}]")
    return seconds, summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 20, 100])
    args = parser.parse_args()
    load_before = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    lines = ["# Probabilistic margin benchmark (`bench/bench_probabilistic.py`)", "",
             f"Load at the start: `{load_before}`; BLAS single-threaded.", "",
             "## Per sample: loss test vs bare batched numpy eigvals of the same blocks", "",
             "3-D corpus designs (plane block + axis block), medians of "
             f"{args.repeats} runs of one chunk.", "",
             "| n | eps | loss test (us/sample) | numpy eigvals (us/sample) | ratio |",
             "|---|---|---|---|---|"]
    for n in args.sizes:
        for label, ours, floor, ratio in per_sample(n, args.repeats):
            lines.append(f"| {n} | {label} | {ours * 1e6:.1f} | {floor * 1e6:.1f} | "
                         f"{ratio:.2f} |")
    seconds, losses = million(args.samples)
    print(f"{args.samples} samples: {seconds:.1f} s, {losses} lost", file=sys.stderr)
    lines += ["", "## The paper's design (n = 5, 3-D), T = 100 s, tau = 0.1", "",
              f"- loss at the bound 0.01 rad from {args.samples:,} samples on 2 processes: "
              f"{seconds:.1f} s ({losses} lost, estimate {losses / args.samples:.5f})"]
    for workers in (1, 2):
        wall, summary = whole_run(workers)
        print(f"whole run, {workers} process(es): {wall:.1f} s; {summary}", file=sys.stderr)
        lines.append(f"- whole `probabilistic` run, {workers} process(es): {wall:.1f} s; "
                     f"{summary}")
    load_after = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    lines += ["", f"Load at the end: `{load_after}`."]
    out = ROOT / "bench" / "results" / "probabilistic.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
