"""Helpers shared by the tests (imported from here only: never from conftest.py or from another
test module). The paper's design (section 4), small generated designs, a fresh-interpreter import
probe, a real `gtp serve` on a free loopback port, headless Chromium, and the Dockerfile/wheel
helpers for the tests that build gtp's wheel and install it in fresh virtualenvs without
downloading anything (overlays of the packages already installed in .venv stand in for the
wheelhouse)."""

from __future__ import annotations

import ast
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from importlib.metadata import Distribution, distribution
from pathlib import Path
from typing import TYPE_CHECKING, Any

import httpx
import numpy as np
import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from gtp.analysis.network import Network, gain_for_angle
from gtp.analysis.pattern import Pair, feasible_pairs
from gtp.analysis.rotation import unit_axis
from gtp.analysis.spectrum import spectrum

if TYPE_CHECKING:  # the margin solver loads casadi: the helpers import the solvers when run
    from gtp.analysis.probabilistic import Distribution as ErrorLaw
    from gtp.solvers.probabilistic import LossModel, Probabilistic

ROOT = Path(__file__).resolve().parent.parent
PAPER_JSON = ROOT / "examples" / "paper.json"
# What adding a task or a controller touches, as tests/api/test_add_a_task.py and
# tests/api/test_add_a_controller.py do it; the README states these counts (tests/test_readme.py).
TASK_FILES = ("gtp/core/tasks/<task>.py (its result and runner)", "gtp/core/tasks/__init__.py",
              "gtp/api.py", "gtp/__init__.py")
CONTROLLER_FILES = ("gtp/analysis/controllers.py", "tests/solvers/numpy_model.py",
                    "docs/maths.md")
# ... and when a design document sets the controller's parameters.
CONTROLLER_PARAMETER_FILES = ("gtp/analysis/scenario.py", "gtp/core/schemas/design.py")

# --- The paper's design (section 4) ------------------------------------------------------------

PAPER_AXIS = unit_axis([1.0, 2.0, 3.0])
PAPER_X0 = np.array([[15, 4, 0], [5, 3, 0], [8, 5, 0], [13, 19, 0], [6, 3, 0]], dtype=float)

PAPER_L = np.array(
    [
        [1.5, -1.0, -0.5, 0.0, 0.0],
        [0.0, 1.5, -1.5, 0.0, 0.0],
        [0.0, 0.0, 1.5, -1.5, 0.0],
        [-1.0, -1.0, 0.0, 2.0, 0.0],
        [0.0, 0.0, 0.0, -2.0, 2.0],
    ]
)
PAPER_NETWORK = Network(PAPER_L, PAPER_AXIS, 3)
PAPER_PAIR = feasible_pairs(spectrum(PAPER_L)).pair(0)

# --- The probabilistic set-up (tests/solvers/test_probabilistic.py, bench_probabilistic.py) -----

HORIZON, TOLERANCE = 100.0, 0.1  # the SPEC's mission: 100 s, 10 % change of the pattern


def mission_loss_model(net: Network, pair: Pair, samples: int, seed: int = 0,
                       distribution: ErrorLaw = "uniform") -> LossModel:
    """The seeded loss model of ``samples`` draws for the mission."""
    from gtp.solvers.probabilistic import loss_model

    return loss_model(net, pair, HORIZON, TOLERANCE, distribution, seed, samples)


def mission_margin(net: Network, pair: Pair) -> float:
    """The attained margin eps* for the mission (what eps_q is compared with)."""
    from gtp.solvers.margin import margin

    return margin(net, pair, HORIZON, TOLERANCE, guaranteed=False).bound


def mission_probabilistic(net: Network, pair: Pair, bound: float, eps_star: float,
                          **options: Any) -> Probabilistic:
    """The loss probability at ``bound`` (every agent), the curve and eps_q for the mission."""
    from gtp.solvers.probabilistic import probabilistic

    return probabilistic(net, pair, np.full(net.n, bound), HORIZON, TOLERANCE, eps_star,
                         **options)

# --- Generated designs -------------------------------------------------------------------------


def random_design(seed: int, n: int) -> tuple[np.ndarray, Pair]:
    """The first random weighted digraph from ``seed`` with a Hamiltonian cycle (so a spanning
    tree) and a feasible pair."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        adj = np.where(rng.random((n, n)) < 0.3, rng.uniform(0.2, 2.0, (n, n)), 0.0)
        adj[np.arange(n), (np.arange(n) + 1) % n] = rng.uniform(0.5, 2.0, n)
        np.fill_diagonal(adj, 0.0)
        lap = np.diag(adj.sum(axis=1)) - adj
        pairs = feasible_pairs(spectrum(lap)).pairs
        if pairs:
            return lap, pairs[0]
    raise AssertionError("no random digraph with a feasible pair")


def cycle_laplacian(n: int) -> np.ndarray:
    """Agent i pursues agent i+1 (mod n): L = I - P, a circulant."""
    return np.eye(n) - np.roll(np.eye(n), 1, axis=1)


def ring_design(n: int, skew: float = 0.0) -> dict[str, Any]:
    """A directed ring of n agents (agent i pursues i+1), optionally with one heavier edge.

    As an edge list, so large rings stay small request bodies."""
    edges = [{"from": (i + 1) % n, "to": i, "weight": 1.0 + (skew if i == 0 else 0.0)}
             for i in range(n)]
    return {"graph": {"edges": edges, "n": n}, "dimension": 3, "axis": [1, 2, 3]}


def mode_rates_on(net: Network, pair: Pair, deltas: np.ndarray, steps: int = 4) -> np.ndarray:
    """Re(lambda_k) of both critical modes at each row of ``deltas`` (plain numpy on full A),
    following each mode from the nominal eigenvalue along the segment from 0: ``steps`` equal
    steps, each one halved (to 1/256) while the pick is not clearly the branch (another
    eigenvalue within 2x its distance, or a move longer than half the gap to its neighbours at
    the step's start: a near-degenerate cluster, where a coarse step jumps between branches)."""
    out = np.empty((len(deltas), 2))
    nominal = full_eigenvalues(net, pair, np.zeros(net.n))  # every row starts there
    for row, delta in enumerate(deltas):
        targets = np.array([1j * pair.omega_a, 1j * pair.omega_b])
        before = nominal
        t, h = 0.0, 1.0 / steps
        while t < 1.0:
            h = min(h, 1.0 - t)
            end = 1.0 if t + h >= 1.0 - 1e-12 else t + h
            ev = full_eigenvalues(net, pair, end * delta)
            dist = np.sort(np.abs(ev[None, :] - targets[:, None]), axis=1)
            gap = np.sort(np.abs(before[None, :] - targets[:, None]), axis=1)[:, 1]
            if np.all((dist[:, 0] <= 0.5 * dist[:, 1]) & (dist[:, 0] <= 0.5 * gap)) \
                    or h <= 1.0 / 256:
                targets = np.array([ev[np.argmin(np.abs(ev - t0))] for t0 in targets])
                t, h, before = end, min(2.0 * h, 1.0 / steps), ev
            else:
                h /= 2.0
        out[row] = targets.real
    return out


def rotation_basis(axis: np.ndarray, dimension: int) -> np.ndarray:
    """Unitary d x d with columns r, conj r (and the axis in 3-D), r = (e1 + i e2) / sqrt 2 for an
    orthonormal e1, e2 orthogonal to the axis (from numpy's SVD, not gtp's frame): every rotation
    about the axis is diagonal in it."""
    if dimension == 2:
        e1, e2 = np.eye(2)
    else:
        e1, e2 = np.linalg.svd(np.asarray(axis)[None, :])[2][1:]
    r = (e1 + 1j * e2) / np.sqrt(2.0)
    return np.array([r, r.conj(), *([axis] if dimension == 3 else [])]).T


def full_eigenvalues(net: Network, pair: Pair, delta: np.ndarray) -> np.ndarray:
    """Every eigenvalue of the full dn x dn A(theta_f + delta) (net.system_matrix). A's d x d
    blocks are -g_i delta_ij I - L_ij R(theta_i): in the test's own rotation basis (above) A is
    block diagonal, which is asserted on every A (so a model without that structure fails here
    rather than being split wrongly), and spec A is the union of the n x n diagonal blocks'
    spectra; the second plane block is the first one's conjugate (A is real). The same numbers
    as numpy on the whole A (tests/solvers/test_corpus.py checks it), 4-6x cheaper at n = 60."""
    th = pair.theta_f + delta
    a = net.system_matrix(th, gain_for_angle(pair.mu_a, th))
    n, d = net.n, net.dimension
    u = rotation_basis(net.axis, d)
    blocks = np.einsum("ap,iajb,bq->pqij", u.conj(), a.reshape(n, d, n, d), u)
    off = max(np.abs(blocks[p, q]).max() for p in range(d) for q in range(d) if p != q)
    assert off <= 1e-12 * np.abs(a).max(), f"A is not block diagonal in the rotation basis: {off}"
    plane = np.linalg.eigvals(blocks[0, 0])
    axis = [np.linalg.eigvals(blocks[2, 2].real)] if d == 3 else []
    return np.concatenate([plane, plane.conj(), *axis])


def all_mode_rates_on(net: Network, pair: Pair, deltas: np.ndarray) -> np.ndarray:
    """Largest real part over EVERY eigenvalue of the full dn x dn A at each row of ``deltas``
    (plain numpy, no use of gtp's block split: the independent all-mode brute force)."""
    return np.array([full_eigenvalues(net, pair, delta).real.max() for delta in deltas])


# --- A fresh interpreter -----------------------------------------------------------------------


def modules_loaded_by(statements: str, modules: tuple[str, ...]) -> tuple[list[str], str]:
    """Run ``statements`` in a fresh interpreter: which of ``modules`` it imported, and what it
    printed on stdout (keeps the CLI's start-up light, import by import)."""
    code = (f"import sys\n{statements}\n"
            f"sys.stderr.write(repr([m for m in {modules!r} if m in sys.modules]))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded: list[str] = ast.literal_eval(run.stderr.strip().splitlines()[-1])
    return loaded, run.stdout


# --- A real server -----------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@dataclass
class Server:
    process: subprocess.Popen[bytes]
    url: str
    log: Path

    def client(self, **kwargs: Any) -> httpx.Client:
        return httpx.Client(base_url=self.url, **{"timeout": 30, **kwargs})

    def output(self) -> str:
        return self.log.read_text(errors="replace")


def _wait_ready(server: Server, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if server.process.poll() is not None:
            raise RuntimeError(f"server exited during start-up:\n{server.output()}")
        try:
            if httpx.get(server.url + "/readyz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"server not ready after {timeout} s:\n{server.output()}")


def kill_group(process: subprocess.Popen[bytes]) -> None:
    """SIGKILL the server's whole session (server and its worker processes)."""
    with suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=10)


@contextmanager
def serve(db: Path, workers: int = 2, env: dict[str, str] | None = None,
          timeout: float = 60, http_workers: int = 1) -> Iterator[Server]:
    """A running server on ``db``; always killed (with its workers) on exit."""
    port = free_port()
    log = db.with_name(f"{db.name}.{port}.log")
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    with log.open("wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "gtp", "serve", "--port", str(port), "--db", str(db),
             "--workers", str(workers), "--http-workers", str(http_workers)],
            cwd=ROOT, env=full_env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
        )
    server = Server(process, f"http://127.0.0.1:{port}", log)
    try:
        _wait_ready(server, timeout)
        yield server
    finally:
        kill_group(process)


def session_processes(session: int) -> list[int]:
    """Live (not zombie) processes of a session: the server started with its own session and
    everything it started, however deep."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        state, _ppid, _group, sid = stat[stat.rindex(")") + 2:].split()[:4]
        if int(sid) == session and state != "Z":
            found.append(int(entry.name))
    return found


def session_cpu_seconds(session: int) -> float:
    """User + system CPU time of the session's live processes so far."""
    ticks = 0
    for pid in session_processes(session):
        with suppress(OSError):
            stat = Path(f"/proc/{pid}/stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            ticks += int(fields[11]) + int(fields[12])
    return ticks / os.sysconf("SC_CLK_TCK")


def wait_job(client: httpx.Client, job_id: str, timeout: float = 120,
             until: tuple[str, ...] = ("succeeded", "failed", "cancelled")) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        doc: dict[str, Any] = client.get(f"/v1/jobs/{job_id}",
                                         params={"results": "false"}).json()
        if doc["status"] in until:
            return doc
        time.sleep(0.1)
    raise TimeoutError(f"job {job_id} still {doc['status']} after {timeout} s")


# --- Headless Chromium -------------------------------------------------------------------------

CHROMIUM = "/usr/bin/chromium"
# Chromium's own background traffic is off, so every request left is the page's.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


def ensure_chromium() -> str:
    """Debian's chromium, installed from the OS packages when missing (CI runs as root)."""
    if not Path(CHROMIUM).exists():
        if os.geteuid() != 0 or shutil.which("apt-get") is None:
            pytest.skip("chromium is not installed and cannot be installed here")
        for step in (["apt-get", "update", "-q"], ["apt-get", "install", "-y", "-q", "chromium"]):
            subprocess.run(step, check=True, capture_output=True, timeout=600)
    return CHROMIUM


@dataclass
class BrowserPage:
    """A Playwright page of headless Chromium with what it logged: console errors and uncaught
    page errors (``errors``) and every URL it requested (``requests``)."""

    page: Any
    errors: list[str]
    requests: list[str]

    def requests_elsewhere(self, *allowed: str) -> list[str]:
        """Requests to anything but ``allowed`` URL prefixes."""
        return [u for u in self.requests if not u.startswith(allowed)]


@contextmanager
def headless_page(width: int, height: int) -> Iterator[BrowserPage]:
    """A fresh page of Debian's Chromium (installed when missing), closed on exit."""
    from playwright.sync_api import sync_playwright

    executable = ensure_chromium()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            seen = BrowserPage(page, [], [])
            page.on("console", lambda m: seen.errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: seen.errors.append(str(e)))
            page.on("request", lambda r: seen.requests.append(r.url))
            yield seen
        finally:
            browser.close()


# --- The Dockerfile and wheels -----------------------------------------------------------------

DOCKERFILE = ROOT / "Dockerfile"
SITE = Path(next(p for p in sys.path if p.endswith("site-packages")))

Instruction = tuple[str, str]


def instructions(text: str) -> list[Instruction]:
    """(INSTRUCTION, arguments) with continuation lines joined and comments dropped."""
    joined = re.sub(r"\\\n\s*", " ", "\n".join(
        line for line in text.splitlines() if not line.lstrip().startswith("#")
    ))
    out = []
    for line in joined.splitlines():
        if line.strip():
            word, _, rest = line.strip().partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def stages() -> list[list[Instruction]]:
    """The Dockerfile's instructions, one list per FROM."""
    found: list[list[Instruction]] = []
    for ins in instructions(DOCKERFILE.read_text()):
        if ins[0] == "FROM":
            found.append([])
        found[-1].append(ins)
    return found


def args(stage: list[Instruction], word: str) -> list[str]:
    return [rest for ins, rest in stage if ins == word]


def run(cmd: list[str] | str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run a command (a string goes through the shell) and require exit 0."""
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=cwd,
                          shell=isinstance(cmd, str))
    assert done.returncode == 0, f"{cmd}\n{done.stdout}\n{done.stderr}"
    return done


def build_image_wheels(target: Path) -> Path:
    """Stage 1 of the Dockerfile without dependencies: its build context (the COPY lines) in
    ``target/src``, then its `pip wheel` command into ``target/wheels``, which is returned."""
    build = stages()[0]
    context, wheels = target / "src", target / "wheels"
    context.mkdir()
    for copy in args(build, "COPY"):
        *sources, dest = copy.split()
        for source in sources:
            into = context / dest / source if dest.endswith("/") else context / dest
            if (ROOT / source).is_dir():
                shutil.copytree(ROOT / source, into, ignore=shutil.ignore_patterns("__pycache__"))
            else:
                shutil.copy(ROOT / source, into)
    [wheel_cmd] = [r for r in args(build, "RUN") if "pip wheel" in r]
    run(wheel_cmd.replace("/wheels", str(wheels))
        .replace("pip wheel", f"{sys.executable} -m pip wheel --no-deps"), cwd=context)
    assert len(list(wheels.glob("gtp-*.whl"))) == 1, "stage 1 builds one gtp wheel"
    return wheels


def base_distributions() -> set[str]:
    """gtp's dependencies without any extra, and theirs, as installed here (canonical names)."""
    found: set[str] = set()
    todo = [(req, frozenset[str]()) for req in _requires(distribution("gtp"))]
    while todo:
        req, extras = todo.pop()
        if req.marker is not None and not any(req.marker.evaluate({"extra": e})
                                              for e in extras or {""}):
            continue
        name = canonicalize_name(req.name)
        if name in found:
            continue
        found.add(name)
        todo += [(sub, frozenset(req.extras)) for sub in _requires(distribution(name))]
    return found


def _requires(dist: Distribution) -> list[Requirement]:
    return [Requirement(line) for line in dist.requires or []]


def dependency_overlay(target: Path, only: Iterable[str] | None = None) -> Path:
    """A folder of links to what .venv's site-packages holds: everything but gtp itself, or only
    the files of the distributions named in ``only``. It stands in for the dependency downloads
    (the tests do not reach a package index)."""
    target.mkdir()
    if only is None:
        entries = {e.name for e in SITE.iterdir()
                   if not e.name.startswith(("gtp-", "__editable__", "__pycache__"))}
    else:
        entries = {Path(f).parts[0] for name in only for f in distribution(name).files or []
                   if not str(f).startswith("..")}  # scripts live outside site-packages
    for name in sorted(entries):
        (target / name).symlink_to(SITE / name)
    return target


def fresh_venv(path: Path, overlay: Path) -> Path:
    """A new virtualenv that sees ``overlay`` as a site directory; its bin/ folder. It has no pip
    of its own (bootstrapping one costs seconds): install into it with :func:`pip_into`."""
    run([sys.executable, "-m", "venv", "--without-pip", str(path)])
    (site_packages(path) / "_gtp_deps.pth").write_text(
        f"import site; site.addsitedir({str(overlay)!r})\n")
    return path / "bin"


def pip_into(venv: Path) -> str:
    """The command that stands for `pip` inside ``venv``: this pip, aimed at that interpreter."""
    return f"{sys.executable} -m pip --python {venv / 'bin' / 'python'}"


def site_packages(venv: Path) -> Path:
    [site] = list((venv / "lib").glob("python3*/site-packages"))
    return site

# The schema fuzzers' servers: a sync analysis gets TASK_TIMEOUT seconds, and the client waits
# longer than that (schemathesis's own 10 s read timeout cut off cold design solves).
FUZZ_TASK_TIMEOUT = 20.0
FUZZ_READ_TIMEOUT = FUZZ_TASK_TIMEOUT + 10.0
