"""Benchmark of the robustness margins on the seeded corpus (tests/corpus.py) and at scale.

    .venv/bin/python bench/bench_margins.py                 # everything -> bench/results/margins.md
    .venv/bin/python bench/bench_margins.py --corpus 300    # corpus statistics only (JSON lines)
    .venv/bin/python bench/bench_margins.py --hard 7 24     # the same, 24 hard designs of seed 7
    .venv/bin/python bench/bench_margins.py --scaling       # whole-process times only
    .venv/bin/python bench/bench_margins.py --scaling 5 10 100 --repeat 3   # medians of 3 runs

Corpus: the old families (every STRIDE-th design of tests/corpus.py corpus()) and issue 18's six
(hard_corpus(), n = 5-60, plus a few of 100-300 agents). For each design, the attained and
guaranteed margins (T = 100 s, tau = 0.1), then the worst case and the certificate at eps = eps*
and at eps = 1e-2: success (exit-0 answer, status certified), gap alpha_upper / alpha (alpha over
every mode), guaranteed / attained margin; a 5-point sweep 1e-4..3e-2 (does alpha, beta or
alpha_upper ever fall?); and at eps* the constant-dtheta check: every vertex (n <= 12) and 300
seeded samples of the box, every mode of both blocks, against ln(1 + tau) / T. Scaling: the whole
`gtp margins FILE` process (imports, worst case, certificate, both margins) on one seeded
digraph per size under ``/usr/bin/time -v`` (wall time, peak RSS), fitted exponent of time in n.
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
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.corpus import CorpusDesign, corpus, hard_corpus, large  # noqa: E402

SIZES = (5, 10, 20, 50, 100, 200, 500, 1000)
HORIZON, TOLERANCE = 100.0, 0.1
WIDE = 1e-2
NOTES = "## README notes"
TARGETS = {10: 1.5, 100: 5.0, 1000: 60.0}  # issue 18: whole process (quiet), seconds
STRIDE = 60  # every 60th design of the old corpus (a loaded machine: ~60 s per design)
HARD_COUNT = 12  # issue 18's six families, n = 5-60 (two of each)
HARD_LARGE = 1  # and n = 100-300
SWEEP = (1e-4, 3e-2, 5)
CONSTANT_SAMPLES = 300
MAX_VERTEX_AGENTS = 12


def _constant_violation(design: CorpusDesign, eps: float, limit: float) -> float:
    """Largest max(abscissa, decay) / limit over the box's vertices (n <= 12), its uniform
    corners and seeded samples: > 1 means a constant dtheta in the box loses the pattern."""
    from gtp.analysis.modes import mode_rates

    n = design.network.n
    rng = np.random.default_rng(len(design.name))
    points = [rng.uniform(-eps, eps, (CONSTANT_SAMPLES, n)), np.full((1, n), eps),
              np.full((1, n), -eps)]
    if n <= MAX_VERTEX_AGENTS:
        points.append(np.array(list(itertools.product([-eps, eps], repeat=n))))
    worst = mode_rates(design.network, design.pair, np.vstack(points), refine=True).worst()
    return float(worst.max() / limit)


def _one_design(design: CorpusDesign) -> dict[str, Any]:
    from gtp.solvers.certificate import certified_bound
    from gtp.solvers.margin import margin, sweep
    from gtp.solvers.structured import ModalSplit
    from gtp.solvers.worst_case import per_agent, worst_case

    net, pair = design.network, design.pair
    row: dict[str, Any] = {"name": design.name, "family": design.family, "n": net.n,
                           "dimension": net.dimension}
    start = time.perf_counter()
    try:
        split = ModalSplit(net, pair)
        m = margin(net, pair, HORIZON, TOLERANCE, split=split)
        row.update(eps_star=m.bound, guaranteed=m.guaranteed_bound,
                   guaranteed_reason=m.guaranteed_reason, binding=m.binding)
        if m.bound > 0:
            row["constant_ratio"] = _constant_violation(design, m.bound, m.rate_limit)
        points = sweep(net, pair, *SWEEP, split=split)
        row["sweep"] = [[p.bound, p.alpha, p.beta, p.alpha_upper, p.mode] for p in points]
        row["falling"] = any(
            b.alpha < a.alpha or b.beta < a.beta
            or (a.alpha_upper is not None and b.alpha_upper is not None
                and b.alpha_upper < a.alpha_upper)
            for a, b in itertools.pairwise(points))
        for tag, eps in (("star", m.bound), ("wide", WIDE)):
            if not eps > 0:
                continue
            box = per_agent(eps, net.n)
            wc = worst_case(net, pair, box)
            cert = certified_bound(net, pair, box, lower=wc.alpha, split=split)
            row[f"alpha_{tag}"] = wc.alpha
            row[f"mode_{tag}"] = wc.mode
            row[f"upper_{tag}"] = cert.alpha_upper
            row[f"method_{tag}"] = cert.method
            row[f"reason_{tag}"] = cert.reason
    except Exception as err:
        row["error"] = f"{type(err).__name__}: {err}"
        row["traceback"] = traceback.format_exc(limit=3)
    row["seconds"] = time.perf_counter() - start
    return row


def designs(count: int) -> list[CorpusDesign]:
    old = list(corpus(count))[::STRIDE]
    return (old + list(hard_corpus(HARD_COUNT))
            + list(hard_corpus(HARD_LARGE, seed=81, low=100, high=300)))


def run_corpus(sample: list[CorpusDesign]) -> list[dict[str, Any]]:
    rows = []
    for design in sample:
        row = _one_design(design)
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def _design_file(n: int, folder: Path) -> Path:
    """The paper's design for n = 5, else a seeded sparse digraph (edge list), eps = 1e-3."""
    if n == 5:
        return ROOT / "examples" / "paper.json"
    doc = next(large((n,), seed=1)).document(1e-3, HORIZON, TOLERANCE)
    path = folder / f"n{n}.json"
    path.write_text(json.dumps(doc))
    return path


def _measured(cmd: list[str], env: dict[str, str]) -> tuple[str, float, float, int, int]:
    """Run under /usr/bin/time -v: (stdout, wall seconds, CPU seconds, peak RSS in KB, exit
    code). CPU (user + system) is what a loaded machine inflates least."""
    run = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True,
                         env=env, cwd=ROOT)
    rss = next(int(line.split(":")[1]) for line in run.stderr.splitlines()
               if "Maximum resident set size" in line)
    wall = next(line.split("): ")[1] for line in run.stderr.splitlines()
                if "Elapsed (wall clock)" in line)
    parts = [float(p) for p in wall.split(":")]
    seconds = sum(p * 60 ** k for k, p in enumerate(reversed(parts)))
    cpu = sum(float(line.split(":")[1]) for line in run.stderr.splitlines()
              if "User time (seconds)" in line or "System time (seconds)" in line)
    return run.stdout, seconds, cpu, rss, run.returncode


def run_scaling(sizes: tuple[int, ...], repeat: int = 1) -> list[dict[str, Any]]:
    """Each size ``repeat`` times: the medians of wall and CPU time (a shared machine's noise
    is one-sided, a median resists it), the largest peak RSS, the last run's answer.

    gtp's bytecode is compiled first, as ``pip install`` does: this editable checkout under
    ``PYTHONDONTWRITEBYTECODE=1`` (these sessions' environment) would otherwise recompile its
    ~50 modules from source in every process (0.2-0.3 s CPU that no installed copy pays)."""
    rows = []
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    subprocess.run([str(ROOT / ".venv/bin/python"), "-m", "compileall", "-q", str(ROOT / "gtp")],
                   check=True, env=env)
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            path = _design_file(n, Path(tmp))
            runs = [_measured([str(ROOT / ".venv/bin/gtp"), "margins", str(path)], env)
                    for _ in range(repeat)]
            out, code = runs[-1][0], max(r[4] for r in runs)
            row: dict[str, Any] = {
                "n": n, "wall_s": statistics.median(r[1] for r in runs),
                "cpu_s": statistics.median(r[2] for r in runs),
                "rss_mb": max(r[3] for r in runs) / 1024, "exit": code, "runs": repeat,
                "load": os.getloadavg()[0]}
            if code == 0:
                doc = json.loads(out)
                row.update(alpha=doc["worst_case"]["alpha"],
                           alpha_upper=doc["certified"]["alpha_upper"],
                           gap=doc["certified"]["gap"], method=doc["certified"]["method"],
                           eps_star=doc["margin"]["bound"],
                           guaranteed=doc["margin"]["guaranteed_bound"])
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def _f(x: Any, fmt: str = ".3g") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def report(rows: list[dict[str, Any]], scaling: list[dict[str, Any]], load: str) -> str:
    ok = [r for r in rows if "error" not in r]
    ratios_c = [r["constant_ratio"] for r in ok if "constant_ratio" in r]
    other_star = sum(r.get("mode_star") == "other" for r in ok)
    other_wide = sum(r.get("mode_wide") == "other" for r in ok)
    other_bind = sum("another mode" in (r.get("binding") or "") for r in ok)
    lines = [
        "# Robustness margins benchmark (`bench/bench_margins.py`)",
        "",
        f"Load while running: `{load}` (2 cores shared by 8 engineers: times are noisy; BLAS "
        "single-threaded, see the notes).",
        "",
        f"## Corpus ({len(rows)} designs: every {STRIDE}th of `tests/corpus.py` corpus(), "
        f"{HARD_COUNT} + {HARD_LARGE} of hard_corpus() (issue 18's six families, n = 5-60 and "
        "100-300), one n = 200)",
        "",
        "T = 100 s, tau = 0.1. eps* = attained margin (alpha over every mode); the certificate "
        "at eps* and at eps = 1e-2.",
        "",
        f"- falling sweeps (alpha, beta or alpha_upper lower at a larger bound, 5 bounds "
        f"{SWEEP[0]:g}..{SWEEP[1]:g}): {sum(bool(r.get('falling')) for r in ok)} / "
        f"{sum('falling' in r for r in ok)}",
        f"- constant-dtheta violations at the reported eps* (some vertex or sample of the box "
        f"makes a mode grow or a critical mode decay faster than ln(1 + tau) / T): "
        f"{sum(x > 1 + 1e-9 for x in ratios_c)} / {len(ratios_c)} (largest ratio to the limit "
        f"{_f(max(ratios_c, default=None), '.6f')})",
        f"- alpha reached by a non-critical mode: at eps* {other_star}, at 1e-2 {other_wide} "
        f"designs; eps* bound by another mode's growth: {other_bind}",
        "",
        "| quantity | at eps* | at 1e-2 |",
        "|---|---|---|",
    ]
    for label, fn in (("answers (no error)", None), ("status certified", "upper"),
                      ("gap median", "median"), ("gap 95th percentile", "p95"),
                      ("gap max", "max")):
        cells = []
        for tag in ("star", "wide"):
            done = [r for r in ok if f"alpha_{tag}" in r]
            cert = [r for r in done if r.get(f"upper_{tag}") is not None]
            gaps = [r[f"upper_{tag}"] / r[f"alpha_{tag}"] for r in cert
                    if r[f"alpha_{tag}"] > 0]
            if fn is None:
                cells.append(f"{len(done)} / {len(rows)}")
            elif fn == "upper":
                share = 100 * len(cert) / max(len(done), 1)
                cells.append(f"{len(cert)} / {len(done)} ({share:.1f} %)")
            elif fn == "median":
                cells.append(_f(_pct(gaps, 50), ".3f"))
            elif fn == "p95":
                cells.append(_f(_pct(gaps, 95), ".3f"))
            else:
                cells.append(_f(max(gaps, default=math.nan), ".3g"))
        lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
    ratios = [r["guaranteed"] / r["eps_star"] for r in ok
              if r.get("guaranteed") is not None and r.get("eps_star", 0) > 0]
    lines += [
        "",
        f"Guaranteed / attained margin: median {_f(_pct(ratios, 50), '.3f')}, 5th percentile "
        f"{_f(_pct(ratios, 5), '.3f')}, min {_f(min(ratios, default=math.nan), '.3f')} "
        f"({len(ratios)} designs with a guaranteed margin). Errors: "
        f"{len(rows) - len(ok)}.",
        "",
        "By family (gap at eps*: median / max; time per design: median):",
        "",
        "| family | designs | gap median | gap max | s / design |",
        "|---|---|---|---|---|",
    ]
    for family in sorted({r["family"] for r in rows}):
        fam = [r for r in ok if r["family"] == family]
        gaps = [r["upper_star"] / r["alpha_star"] for r in fam
                if r.get("upper_star") is not None and r.get("alpha_star", 0) > 0]
        lines.append(f"| {family} | {len(fam)} | {_f(_pct(gaps, 50), '.3f')} | "
                     f"{_f(max(gaps, default=math.nan), '.3g')} | "
                     f"{_f(statistics.median([r['seconds'] for r in fam]) if fam else None)} |")
    lines += [
        "",
        "## Whole `gtp margins FILE` process against n",
        "",
        "One seeded sparse digraph per size (n = 5: the paper's design 0), eps = 1e-3, "
        "`OPENBLAS_NUM_THREADS=1`, `/usr/bin/time -v`:",
        "",
        "| n | wall (s) | CPU (s) | target (s) | peak RSS (MB) | exit | alpha | gap | method | "
        "eps* | guaranteed / eps* |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in scaling:
        ratio = (r["guaranteed"] / r["eps_star"] if r.get("guaranteed") and r.get("eps_star")
                 else None)
        lines.append(
            f"| {r['n']} | {r['wall_s']:.1f} | {_f(r.get('cpu_s'), '.1f')} | "
            f"{TARGETS.get(r['n'], '-')} | "
            f"{r['rss_mb']:.0f} | {r['exit']} | {_f(r.get('alpha'), '.4g')} | "
            f"{_f(r.get('gap'), '.3f')} | {r.get('method', '-')} | "
            f"{_f(r.get('eps_star'), '.3g')} | {_f(ratio, '.3f')} |")
    for key, label in (("wall_s", "wall"), ("cpu_s", "CPU")):
        big = [r for r in scaling if r["n"] >= 100 and r["exit"] == 0 and r.get(key)]
        if len(big) >= 2:
            slope = np.polyfit(np.log([r["n"] for r in big]), np.log([r[key] for r in big]), 1)
            lines += ["", f"Fitted exponent of {label} time in n (n >= 100): {slope[0]:.2f}."]
    lines.append("")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--corpus", type=int, default=None, help="corpus statistics only")
    parser.add_argument("--scaling", type=int, nargs="*", default=None, metavar="N",
                        help="process times only (default sizes: 5 ... 1000)")
    parser.add_argument("--count", type=int, default=300, help="corpus designs (default 300)")
    parser.add_argument("--hard", type=int, nargs=2, default=None, metavar=("SEED", "COUNT"),
                        help="corpus statistics on COUNT designs of the six hard families drawn "
                             "with SEED instead (an out-of-sample check of the sample)")
    parser.add_argument("--repeat", type=int, default=1, metavar="K",
                        help="runs per size in --scaling (medians reported; default 1)")
    parser.add_argument("--report", nargs=3, metavar=("CORPUS", "SCALING", "LOAD"),
                        help="write the results from saved JSON lines of --corpus / --scaling")
    args = parser.parse_args()
    if args.report is not None:
        corpus_rows, scaling_rows = ([json.loads(line) for line in Path(f).read_text().splitlines()
                                      if line.startswith("{")] for f in args.report[:2])
        return _write(report(corpus_rows, scaling_rows, args.report[2]))
    if args.hard is not None:
        run_corpus(list(hard_corpus(args.hard[1], seed=args.hard[0])))
        return 0
    if args.corpus is not None:
        run_corpus(designs(args.corpus))
        return 0
    if args.scaling is not None:
        run_scaling(tuple(args.scaling) or SIZES, args.repeat)
        return 0
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    scaling = run_scaling(SIZES, args.repeat)
    return _write(report(run_corpus(designs(args.count)), scaling, load))


def _write(text: str) -> int:
    out = ROOT / "bench" / "results" / "margins.md"
    if out.exists() and NOTES in out.read_text():  # keep the hand-written notes
        text += "\n" + NOTES + out.read_text().split(NOTES, 1)[1]
    out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
