"""`gtp simulate` (issue 4): the paper scenario against a plain numpy RK4 loop, and growth with n.

1. Paper scenario: ``gtp simulate examples/paper.json`` (DOB, ISC, MRAC, fixed x 100 s at
   dt = 1e-3, plus the reference) as a whole process, with the compiled step already cached (the
   normal case after the first run) and once with an empty cache (includes gcc).
2. Baseline in the same run: a straightforward numpy RK4 loop of the reference dynamics
   ``x' = A(theta_f) x`` over 10 s at dt = 1e-3, as its own process (whole-process time and the
   loop alone). Target: ours <= 0.1 x the baseline's time (>= 500x faster per controller-second).
3. Engines in-process on the paper scenario: CasADi virtual machine vs the compiled step.
4. Growth with n: 5 (paper), 20 and 100 agents (directed cycle with one chord, the feasible pair
   with the largest g_f), 4 controllers x 10 s at dt = 1e-3, whole process, warm cache.

Medians of ``--repeats`` runs (the machine is shared and noisy); peak memory is the "Maximum
resident set size" of ``/usr/bin/time -v`` around each measured process.

Run: ``.venv/bin/python bench/bench_simulation.py [--repeats 3] [--no-write]``
Writes bench/results/simulation.md (table only; the prose around it is kept).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from timing import Run, run_once

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "examples" / "paper.json"
GTP = str(ROOT / ".venv" / "bin" / "gtp")
PYTHON = sys.executable
RESULTS = ROOT / "bench" / "results" / "simulation.md"
MARK_BEGIN, MARK_END = "<!-- bench:begin -->", "<!-- bench:end -->"

BASELINE = """
import json, sys, time
import numpy as np
from gtp.analysis.network import system_matrix
from gtp.analysis.pattern import feasible_pairs
from gtp.analysis.rotation import unit_axis
from gtp.analysis.spectrum import spectrum
doc = json.load(open(sys.argv[1]))
lap = np.array(doc["graph"]["laplacian"], dtype=float)
pair = feasible_pairs(spectrum(lap)).pairs[0]
n = lap.shape[0]
a = system_matrix(lap, np.full(n, pair.theta_f), np.full(n, pair.g_f), unit_axis(doc["axis"]), 3)
x = np.array(doc["initial_positions"], dtype=float).reshape(-1)
dt, steps = 1e-3, 10_000
start = time.perf_counter()
for _ in range(steps):
    k1 = a @ x
    k2 = a @ (x + dt / 2 * k1)
    k3 = a @ (x + dt / 2 * k2)
    k4 = a @ (x + dt * k3)
    x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
print(time.perf_counter() - start)
"""

ENGINES = """
import json, sys, time
import numpy as np
from gtp.service.loading import load_design
from gtp.service.tasks.context import DesignContext
from gtp.service.tasks.simulate import run_simulation
from gtp.analysis.simulation import time_grid
from gtp.solvers.integrator import simulate
ctx = DesignContext(load_design(sys.argv[1]))
run = run_simulation(ctx, 1)  # builds everything once (short: t_sim from the file)
""".strip()


def _env(cache: Path) -> dict[str, str]:
    return {**os.environ, "XDG_CACHE_HOME": str(cache), "PYTHONPATH": str(ROOT)}


def _run_env(cmd: list[str], env: dict[str, str]) -> Run:
    old = dict(os.environ)
    os.environ.update(env)
    try:
        return run_once(cmd)
    finally:
        os.environ.clear()
        os.environ.update(old)


def _median_env(cmd: list[str], env: dict[str, str], repeats: int) -> Run:
    runs = [_run_env(cmd, env) for _ in range(repeats)]
    return Run(statistics.median(r.wall for r in runs), max(r.peak_rss_mib for r in runs))


def _cycle_design(n: int, t_sim: float) -> dict[str, Any]:
    from gtp.analysis.pattern import feasible_pairs
    from gtp.analysis.spectrum import spectrum

    lap = np.eye(n)
    for i in range(n):
        lap[i, (i + 1) % n] = -1.0
    lap[0, n // 2], lap[0, 0] = -0.5, 1.5  # a chord breaks the circulant symmetry
    pairs = feasible_pairs(spectrum(lap)).pairs
    best = max(pairs, key=lambda p: p.g_f).index
    return {"graph": {"laplacian": lap.tolist()}, "axis": [1, 2, 3], "pair": best,
            "simulation": {"t_sim": t_sim, "dt": 1e-3}}


def _engines(design: Path, env: dict[str, str], repeats: int) -> dict[str, float]:
    """Median compute time of the paper scenario per engine (in one process, after warm-up)."""
    code = ENGINES + f"""
seg = time_grid(run.disturbance.t_sim, 1e-3, run.disturbance.switch_times(), 50)
out = {{}}
for mode in ("never", "always"):
    times = []
    for _ in range({repeats}):
        start = time.perf_counter()
        simulate(run.params, run.trajectory.layout.systems[1:], run.disturbance, seg,
                 run.trajectory.states[:, 0], compile_mode=mode)
        times.append(time.perf_counter() - start)
    out[mode] = sorted(times)[len(times) // 2]
print(json.dumps(out))
"""
    proc = subprocess.run([PYTHON, "-c", code, str(design)], capture_output=True, text=True,
                          env=env, check=True)
    result: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def _baseline_loop(env: dict[str, str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        proc = subprocess.run([PYTHON, "-c", BASELINE, str(PAPER)], capture_output=True,
                              text=True, env=env, check=True)
        times.append(float(proc.stdout.strip()))
    return statistics.median(times)


def _table(rows: list[tuple[str, ...]], header: tuple[str, ...]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _paper_metrics(env: dict[str, str]) -> dict[str, Any]:
    proc = subprocess.run([GTP, "simulate", str(PAPER)], capture_output=True, text=True,
                          env=env, check=True)
    doc: dict[str, Any] = json.loads(proc.stdout)
    return doc


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    r = args.repeats
    lines: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cold_env, warm_env = _env(work / "cold"), _env(work / "warm")
        cold = _run_env([GTP, "simulate", str(PAPER)], cold_env)
        _run_env([GTP, "simulate", str(PAPER)], warm_env)  # fills the warm cache
        ours = _median_env([GTP, "simulate", str(PAPER)], warm_env, r)
        base = _median_env([PYTHON, "-c", BASELINE, str(PAPER)], warm_env, r)
        loop = _baseline_loop(warm_env, r)
        engines = _engines(PAPER, warm_env, r)
        paper = _paper_metrics(warm_env)

        ctrl_s_ours, ctrl_s_base = 4 * 100.0, 10.0
        rows = [
            ("ours: `gtp simulate` paper, 4 x 100 s, warm cache", f"{ours.wall:.2f}",
             f"{ours.peak_rss_mib:.0f}", f"{ours.wall / ctrl_s_ours * 1e3:.2f}"),
            ("ours: same, empty cache (includes gcc)", f"{cold.wall:.2f}",
             f"{cold.peak_rss_mib:.0f}", f"{cold.wall / ctrl_s_ours * 1e3:.2f}"),
            ("baseline: numpy RK4 loop, reference, 10 s (process)", f"{base.wall:.2f}",
             f"{base.peak_rss_mib:.0f}", f"{base.wall / ctrl_s_base * 1e3:.2f}"),
            ("baseline: the loop alone", f"{loop:.3f}", "-", f"{loop / ctrl_s_base * 1e3:.2f}"),
        ]
        lines += ["### Paper scenario vs the numpy loop (medians of "
                  f"{r} runs)", ""]
        lines += _table(rows, ("process", "wall (s)", "peak RSS (MiB)",
                               "ms per controller-second"))
        ratio = ours.wall / base.wall
        per_ctrl = (base.wall / ctrl_s_base) / (ours.wall / ctrl_s_ours)
        per_ctrl_loop = (loop / ctrl_s_base) / (ours.wall / ctrl_s_ours)
        lines += ["", f"- ours / baseline process time: **{ratio:.2f}x** (target <= 0.1x)",
                  f"- per controller-second, ours is **{per_ctrl:.1f}x** faster than the baseline "
                  f"process and **{per_ctrl_loop:.1f}x** faster than its bare loop "
                  "(target >= 500x)", ""]
        lines += ["### Engines, paper scenario compute only (in-process, medians)", ""]
        lines += _table([
            ("CasADi virtual machine (SX fold)", f"{engines['never']:.2f}",
             f"{engines['never'] / 100_000 * 1e6:.1f}"),
            ("compiled step (gcc -O1, folded)", f"{engines['always']:.2f}",
             f"{engines['always'] / 100_000 * 1e6:.1f}"),
        ], ("engine", "100 000 steps (s)", "us per step (5 systems)"))
        lines += ["", f"- compiled / VM: {engines['always'] / engines['never']:.2f}", ""]

        growth = []
        for n in (5, 20, 100):
            if n == 5:
                doc = json.loads(PAPER.read_text())
                doc["simulation"] = {"t_sim": 10.0, "dt": 1e-3}
            else:
                doc = _cycle_design(n, 10.0)
            path = work / f"n{n}.json"
            path.write_text(json.dumps(doc))
            first = _run_env([GTP, "simulate", str(path)], warm_env)  # may compile
            run = _median_env([GTP, "simulate", str(path)], warm_env, r)
            info = json.loads(subprocess.run([GTP, "simulate", str(path)], capture_output=True,
                                             text=True, env=warm_env, check=True).stdout)["info"]
            growth.append((str(n), info["engine"], f"{first.wall:.1f}", f"{run.wall:.2f}",
                           f"{run.wall / 40.0 * 1e3:.1f}", f"{run.peak_rss_mib:.0f}"))
        lines += ["### Growth with n: 4 controllers x 10 s at dt = 1e-3 (10 000 steps)", ""]
        lines += _table(growth, ("n", "engine", "first run (s)", "warm median (s)",
                                 "ms per controller-second", "peak RSS (MiB)"))
        lines += ["", "### The paper's Table 2 beside ours (100 s, seed 0)", ""]
        c = paper["controllers"]
        lines += _table([
            (name.upper(), tbl_eff, f"{c[name]['relative_effort']:.3f}",
             f"{c[name]['agent0']['relative_effort']:.3f}", tbl_err,
             f"{c[name]['agent0']['max_error']:.3f}", f"{c[name]['agent0']['rms_error']:.3f}",
             f"{c[name]['mode_amplitude_ratio'][0]:.3f} / {c[name]['mode_amplitude_ratio'][1]:.3f}",
             str(c[name]["kept"]))
            for name, tbl_eff, tbl_err in (("dob", "~0.43", "+-0.178"), ("isc", "~0.88", "+-0.181"),
                                          ("mrac", "1", "+-0.03"), ("fixed", "-", "-"))
        ], ("controller", "paper effort", "ours effort (all)", "ours effort (agent 0)",
            "paper error", "ours max error (agent 0)", "ours RMS error (agent 0)",
            "mode ratios r_a / r_b", "kept"))
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        _write(text)


def _write(table: str) -> None:
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    block = f"{MARK_BEGIN}\n{table}\n{MARK_END}"
    if RESULTS.exists() and MARK_BEGIN in RESULTS.read_text():
        old = RESULTS.read_text()
        new = old[:old.index(MARK_BEGIN)] + block + old[old.index(MARK_END) + len(MARK_END):]
    else:
        new = f"# Simulation benchmark\n\n{block}\n"
    RESULTS.write_text(new)


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"\n(bench took {time.perf_counter() - start:.0f} s)", file=sys.stderr)
