"""`gtp simulate` (issue 12): per controller-step cost against a hand-written C RK4 loop, start-up,
whole runs, the container path (no compiler) and `gtp check` at n = 100.

1. Reference loop, compiled in this run with ``gcc -O2``: classical RK4 of the nominal dynamics
   ``p_i' = -g_f p_i - R(theta_f) (L p)_i`` over a CSR L (the same design, n and dt), its time per
   step from the slope between two horizons (start-up cancels), and its final state checked
   against ``expm(A(theta_f) t) x(0)`` (scipy's ``expm_multiply`` on the sparse A) so the loop
   is honest.
2. Ours: whole ``gtp simulate`` processes (4 controllers + the reference, warm cache) at two
   horizons; per controller-step = (CPU time difference) / (4 x step difference). Once with the
   normal PATH and once with PATH reduced to the venv (no gcc/cc, CC unset): the container's case.
3. Start-up: ``gtp simulate`` of a 10-step run with an empty cache (numba compiles) and warm.
4. Whole runs at the issue's sizes: the paper design 4 x 100 s, n = 100 and n = 1000 x 100 s
   (dt = 1e-3), and ``gtp check`` of a 100-agent design requiring all four controllers to keep
   the formation.
5. The paper's Table 2 beside ours.

Times are CPU seconds (user + sys of the measured process, from ``/usr/bin/time``) unless
marked wall: the machine is shared (2 cores), and CPU time is much less sensitive to the other
engineers' load than wall time. The load average is printed with every table. Peak memory is
the maximum resident set size from ``/usr/bin/time``.
Designs for n != 5: a directed cycle with one chord (edge list), the feasible pair with the
largest g_f, seeded uniform positions in [-10, 10].

Run: ``.venv/bin/python bench/bench_simulation.py [--repeats 3] [--skip-long] [--no-write]``
Writes bench/results/simulation.md (between the markers; the prose around it is kept).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix, identity, kron
from scipy.sparse.linalg import expm_multiply

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from gtp.analysis.graph import Edge, laplacian_from_edges  # noqa: E402
from gtp.analysis.pattern import feasible_pairs  # noqa: E402
from gtp.analysis.rotation import rotation, unit_axis  # noqa: E402
from gtp.analysis.spectrum import spectrum  # noqa: E402

PAPER = ROOT / "examples" / "paper.json"
VENV_BIN = ROOT / ".venv" / "bin"
GTP = str(VENV_BIN / "gtp")
RESULTS = ROOT / "bench" / "results" / "simulation.md"
MARK_BEGIN, MARK_END = "<!-- bench:begin -->", "<!-- bench:end -->"
TIME_BIN, TIME_MARK = "/usr/bin/time", "@rusage"
SIZES = (5, 20, 100, 1000)
CONTROLLERS = 4
DT = 1e-3
# Two horizons (s) per n: the loop's CPU difference must dominate the noise of the fixed costs
# (at n = 1000 the spectrum and critical modes take seconds per process).
HORIZONS = {5: (10.0, 60.0), 20: (5.0, 30.0), 100: (2.0, 12.0), 1000: (1.0, 6.0)}
C_STEPS = {5: (20_000, 220_000), 20: (10_000, 110_000), 100: (2_000, 22_000),
           1000: (500, 5_500)}

C_LOOP = r"""
/* RK4 of p_i' = -g p_i - R (L p)_i with CSR L, component-major state (as gtp's). */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static int n, d;
static long *ptr, *idx;
static double *val, rot[9], g;

static void rhs(const double *x, double *dx) {
    for (int i = 0; i < n; i++) {
        double lp[3] = {0.0, 0.0, 0.0};
        for (long k = ptr[i]; k < ptr[i + 1]; k++)
            for (int c = 0; c < d; c++) lp[c] += val[k] * x[c * n + idx[k]];
        for (int r = 0; r < d; r++) {
            double acc = 0.0;
            for (int c = 0; c < d; c++) acc += rot[r * d + c] * lp[c];
            dx[r * n + i] = -g * x[r * n + i] - acc;
        }
    }
}

int main(void) {
    long nnz, steps;
    double h;
    if (scanf("%d %d %ld %ld %lf %lf", &n, &d, &nnz, &steps, &h, &g) != 6) return 2;
    ptr = malloc((n + 1) * sizeof(long));
    idx = malloc(nnz * sizeof(long));
    val = malloc(nnz * sizeof(double));
    for (int i = 0; i <= n; i++) if (scanf("%ld", &ptr[i]) != 1) return 2;
    for (long k = 0; k < nnz; k++) if (scanf("%ld", &idx[k]) != 1) return 2;
    for (long k = 0; k < nnz; k++) if (scanf("%lf", &val[k]) != 1) return 2;
    for (int k = 0; k < d * d; k++) if (scanf("%lf", &rot[k]) != 1) return 2;
    int m = n * d;
    double *x = malloc(m * sizeof(double)), *y = malloc(m * sizeof(double));
    double *k1 = malloc(m * sizeof(double)), *k2 = malloc(m * sizeof(double));
    double *k3 = malloc(m * sizeof(double)), *k4 = malloc(m * sizeof(double));
    for (int j = 0; j < m; j++) if (scanf("%lf", &x[j]) != 1) return 2;
    struct timespec t0, t1;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t0);
    for (long s = 0; s < steps; s++) {
        rhs(x, k1);
        for (int j = 0; j < m; j++) y[j] = x[j] + h / 2 * k1[j];
        rhs(y, k2);
        for (int j = 0; j < m; j++) y[j] = x[j] + h / 2 * k2[j];
        rhs(y, k3);
        for (int j = 0; j < m; j++) y[j] = x[j] + h * k3[j];
        rhs(y, k4);
        for (int j = 0; j < m; j++) x[j] += h / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t1);
    printf("%.9f\n", (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec));
    for (int j = 0; j < m; j++) printf("%.17g\n", x[j]);
    return 0;
}
"""


@dataclass(frozen=True)
class Proc:
    cpu: float  # user + sys seconds
    wall: float
    peak_mib: float
    stdout: str


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def run(cmd: list[str], env: dict[str, str], stdin: str | None = None) -> Proc:
    """One process under ``/usr/bin/time``: CPU time and peak RSS, wall time around it."""
    start = time.perf_counter()
    proc = subprocess.run([TIME_BIN, "-f", f"{TIME_MARK} %U %S %M", *cmd], env=env, input=stdin,
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd} failed: {proc.stderr[-2000:]}")
    line = [x for x in proc.stderr.splitlines() if x.startswith(TIME_MARK)][-1]
    user, system, rss_kib = (float(v) for v in line.split()[1:])
    return Proc(user + system, wall, rss_kib / 1024, proc.stdout)


def median(runs: list[Proc]) -> Proc:
    return Proc(statistics.median(r.cpu for r in runs), statistics.median(r.wall for r in runs),
                max(r.peak_mib for r in runs), runs[-1].stdout)


@cache
def cycle_design(n: int) -> dict[str, Any]:
    """Directed cycle (agent i pursues i + 1) with a chord 0 <- n/2 (breaks the symmetry)."""
    edges = [{"from": (i + 1) % n, "to": i} for i in range(n)] + [
        {"from": n // 2, "to": 0, "weight": 0.5}]
    lap = laplacian_from_edges([Edge(e["from"], e["to"], e.get("weight", 1.0)) for e in edges], n)
    pairs = feasible_pairs(spectrum(lap)).pairs
    best = max(pairs, key=lambda p: p.g_f).index
    x0 = np.random.default_rng(0).uniform(-10.0, 10.0, (n, 3))
    return {"graph": {"edges": edges, "n": n}, "axis": [1, 2, 3], "pair": best,
            "initial_positions": x0.tolist()}


def design(n: int, t_sim: float, **extra: Any) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(PAPER.read_text()) if n == 5 else copy.deepcopy(
        cycle_design(n))
    doc.pop("requirements", None)
    doc["simulation"] = {"t_sim": t_sim, "dt": DT, **extra}
    return doc


def nominal(doc: dict[str, Any]) -> tuple[csr_matrix, np.ndarray, float, np.ndarray]:
    """CSR L, R(theta_f), g_f and x(0) (component-major) of the design's chosen pair (the
    spectrum of a 1000-cycle takes seconds: computed once per design)."""
    return _nominal(json.dumps(doc, sort_keys=True))


@cache
def _nominal(text: str) -> tuple[csr_matrix, np.ndarray, float, np.ndarray]:
    doc = json.loads(text)
    if "laplacian" in doc["graph"]:
        lap = np.array(doc["graph"]["laplacian"], dtype=float)
    else:
        lap = laplacian_from_edges([Edge(e["from"], e["to"], e.get("weight", 1.0))
                                    for e in doc["graph"]["edges"]], doc["graph"]["n"])
    pair = feasible_pairs(spectrum(lap)).pairs[doc["pair"]]
    rot = rotation(pair.theta_f, unit_axis(doc["axis"]), 3)
    g = float(np.real(pair.mu_a * np.exp(1j * pair.theta_f)))
    x0 = np.array(doc["initial_positions"], dtype=float).T.reshape(-1)
    return csr_matrix(lap), rot, g, x0


def c_loop(binary: Path, doc: dict[str, Any], steps: int) -> tuple[float, np.ndarray]:
    lap, rot, g, x0 = nominal(doc)
    n = lap.shape[0]
    text = "\n".join([
        f"{n} 3 {lap.nnz} {steps} {DT!r} {g!r}", " ".join(map(str, lap.indptr.tolist())),
        " ".join(map(str, lap.indices.tolist())), " ".join(map(repr, lap.data.tolist())),
        " ".join(map(repr, rot.reshape(-1).tolist())), " ".join(map(repr, x0.tolist()))])
    out = run([str(binary)], dict(os.environ), text).stdout.split()
    return float(out[0]), np.array(out[1:], dtype=float)


def c_reference(binary: Path, doc: dict[str, Any], n: int) -> tuple[float, float]:
    """Seconds per RK4 step (slope) and the final state's error against expm, relative."""
    s1, s2 = C_STEPS[n]
    t1, _ = c_loop(binary, doc, s1)
    t2, x = c_loop(binary, doc, s2)
    lap, rot, g, x0 = nominal(doc)
    a = -g * identity(3 * n) - kron(lap, rot)  # agent-major, sparse
    agent_major = x0.reshape(3, n).T.reshape(-1)
    exact = expm_multiply(a * (s2 * DT), agent_major)
    err = np.abs(x.reshape(3, n).T.reshape(-1) - exact).max() / np.abs(exact).max()
    return (t2 - t1) / (s2 - s1), float(err)


def simulate(doc: dict[str, Any], env: dict[str, str], work: Path, name: str) -> Proc:
    path = work / f"{name}.json"
    path.write_text(json.dumps(doc))
    return run([GTP, "simulate", str(path)], env)


def steps_of(proc: Proc) -> int:
    return int(json.loads(proc.stdout)["info"]["steps"])


def per_controller_step(n: int, env: dict[str, str], work: Path, repeats: int) -> tuple[
        float, float]:
    """CPU and wall seconds per controller-step from two horizons (medians)."""
    short, long = HORIZONS[n]
    a = median([simulate(design(n, short), env, work, f"s{n}") for _ in range(repeats)])
    b = median([simulate(design(n, long), env, work, f"l{n}") for _ in range(repeats)])
    steps = CONTROLLERS * (steps_of(b) - steps_of(a))
    return (b.cpu - a.cpu) / steps, (b.wall - a.wall) / steps


def no_compiler_env(env: dict[str, str], work: Path) -> dict[str, str]:
    """PATH with only the venv and a directory holding nothing but links to basic tools."""
    tools = work / "bin"
    tools.mkdir(exist_ok=True)
    env = {k: v for k, v in env.items() if k not in ("CC", "CXX")}
    env["PATH"] = f"{VENV_BIN}:{tools}"
    probe = subprocess.run([str(VENV_BIN / "python"), "-c",
                            "import shutil; print(shutil.which('gcc') or shutil.which('cc'))"],
                           env=env, capture_output=True, text=True, check=True).stdout.strip()
    if probe != "None":
        raise RuntimeError(f"a compiler is still reachable: {probe}")
    return env


def table(rows: list[tuple[str, ...]], header: tuple[str, ...]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return out + ["| " + " | ".join(r) + " |" for r in rows]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-long", action="store_true", help="skip the n = 1000 x 100 s run")
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise SystemExit("the reference C loop needs gcc or cc on PATH")
    lines: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        binary = work / "rk4"
        (work / "rk4.c").write_text(C_LOOP)
        subprocess.run([gcc, "-O2", "-o", str(binary), str(work / "rk4.c")], check=True)
        warm = {**os.environ, "XDG_CACHE_HOME": str(work / "cache"), "NUMBA_CACHE_DIR": ""}
        warm.pop("NUMBA_CACHE_DIR")
        bare = no_compiler_env(warm, work)

        # Start-up: the first run fills the (empty) cache, the others find it.
        tiny = design(5, 0.01)
        cold_env = {**warm, "XDG_CACHE_HOME": str(work / "cold")}
        cold = simulate(tiny, cold_env, work, "tiny")
        cold_bare = simulate(tiny, {**bare, "XDG_CACHE_HOME": str(work / "cold-bare")}, work,
                             "tiny")
        simulate(tiny, warm, work, "tiny")  # fills the warm cache (shared by `bare`)
        warm_tiny = median([simulate(tiny, warm, work, "tiny") for _ in range(args.repeats)])
        warm_bare = median([simulate(tiny, bare, work, "tiny") for _ in range(args.repeats)])
        lines += [f"### Start-up: `gtp simulate` of the paper design, 10 steps ({load()})", ""]
        lines += table([
            ("empty cache (numba compiles), gcc on PATH", f"{cold.cpu:.2f}", f"{cold.wall:.2f}",
             f"{cold.peak_mib:.0f}"),
            ("empty cache, no compiler", f"{cold_bare.cpu:.2f}", f"{cold_bare.wall:.2f}",
             f"{cold_bare.peak_mib:.0f}"),
            ("warm cache, gcc on PATH", f"{warm_tiny.cpu:.2f}", f"{warm_tiny.wall:.2f}",
             f"{warm_tiny.peak_mib:.0f}"),
            ("warm cache, no compiler", f"{warm_bare.cpu:.2f}", f"{warm_bare.wall:.2f}",
             f"{warm_bare.peak_mib:.0f}"),
        ], ("process", "CPU (s)", "wall (s)", "peak RSS (MiB)"))

        rows = []
        for n in SIZES:
            c_step, c_err = c_reference(binary, design(n, 1.0), n)
            ours_cpu, ours_wall = per_controller_step(n, warm, work, args.repeats)
            bare_cpu, _ = per_controller_step(n, bare, work, args.repeats)
            rows.append((str(n), f"{c_step * 1e6:.3f}", f"{c_err:.1e}", f"{ours_cpu * 1e6:.2f}",
                         f"**{ours_cpu / c_step:.1f}x**", f"{bare_cpu * 1e6:.2f}",
                         f"{bare_cpu / c_step:.1f}x", f"{ours_wall * 1e6:.2f}"))
            print(rows[-1], load(), flush=True)
        lines += ["", f"### Per controller-step against the C loop ({load()} at the end)", ""]
        lines += table(rows, (
            "n", "C RK4 step, nominal (us)", "C final state vs expm (rel.)",
            "gtp per controller-step, CPU (us)", "ratio", "same, no compiler on PATH (us)",
            "ratio, no compiler", "gtp, wall (us)"))

        whole = [("paper (n = 5), warm", PAPER, warm), ("paper (n = 5), no compiler", PAPER, bare)]
        long_runs = [(100, 100.0)] + ([] if args.skip_long else [(1000, 100.0)])
        rows = []
        for label, path, env in whole:
            p = median([run([GTP, "simulate", str(path)], env) for _ in range(args.repeats)])
            rows.append((label, f"{p.cpu:.2f}", f"{p.wall:.2f}", f"{p.peak_mib:.0f}"))
            print(rows[-1], load(), flush=True)
        for n, t_sim in long_runs:
            p = simulate(design(n, t_sim), warm, work, f"whole{n}")
            rows.append((f"n = {n}, 4 x {t_sim:g} s, warm", f"{p.cpu:.1f}", f"{p.wall:.1f}",
                         f"{p.peak_mib:.0f}"))
            print(rows[-1], load(), flush=True)
        check_doc = design(100, 100.0)
        check_doc["requirements"] = {"controllers_keep_formation": ["dob", "isc", "mrac", "fixed"]}
        check_path = work / "check100.json"
        check_path.write_text(json.dumps(check_doc))
        start = time.perf_counter()
        proc = subprocess.run([GTP, "check", str(check_path)], env=warm, capture_output=True,
                              text=True)
        rows.append(("`gtp check`, n = 100, 4 controllers x 100 s (`controllers_keep_formation`)",
                     "-", f"{time.perf_counter() - start:.1f}", "-"))
        print(rows[-1], f"exit {proc.returncode}", load(), flush=True)
        lines += ["", f"### Whole runs, dt = 1e-3 ({load()} at the end)", ""]
        lines += table(rows, ("process", "CPU (s)", "wall (s)", "peak RSS (MiB)"))
        lines += ["", f"`gtp check` exit code {proc.returncode} (1 = a requirement failed: "
                  "fixed gains do not keep the formation)", ""]
        lines += table_two(run([GTP, "simulate", str(PAPER)], warm))
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write(text)


def table_two(proc: Proc) -> list[str]:
    c = json.loads(proc.stdout)["controllers"]
    lines = ["", "### The paper's Table 2 beside ours (100 s, seed 0)", ""]
    return lines + table([
        (name.upper(), paper_effort, f"{c[name]['relative_effort']:.3f}",
         f"{c[name]['agent0']['relative_effort']:.3f}", paper_error,
         f"{c[name]['agent0']['max_error']:.3f}", f"{c[name]['agent0']['rms_error']:.3f}",
         f"{c[name]['mode_amplitude_ratio'][0]:.3f} / {c[name]['mode_amplitude_ratio'][1]:.3f}",
         str(c[name]["kept"]))
        for name, paper_effort, paper_error in (
            ("dob", "~0.43", "+-0.178"), ("isc", "~0.88", "+-0.181"), ("mrac", "1", "+-0.03"),
            ("fixed", "-", "-"))
    ], ("controller", "paper effort", "ours effort (all)", "ours effort (agent 0)",
        "paper error", "ours max error (agent 0)", "ours RMS error (agent 0)",
        "mode ratios r_a / r_b", "kept"))


def write(text: str) -> None:
    block = f"{MARK_BEGIN}\n{text}\n{MARK_END}"
    old = RESULTS.read_text() if RESULTS.exists() else ""
    if MARK_BEGIN in old:
        new = old[:old.index(MARK_BEGIN)] + block + old[old.index(MARK_END) + len(MARK_END):]
    else:
        new = f"# Simulation benchmark\n\n{block}\n"
    RESULTS.write_text(new)


if __name__ == "__main__":
    begin = time.perf_counter()
    main()
    print(f"\n(bench took {time.perf_counter() - begin:.0f} s)", file=sys.stderr)
