"""Helpers for the tests that build gtp's wheel and install it in fresh virtualenvs without
downloading anything: the Dockerfile's stages and commands, and overlays of the packages already
installed in .venv that stand in for the wheelhouse."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from collections.abc import Iterable
from importlib.metadata import Distribution, distribution
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from tests.conftest import ROOT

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
