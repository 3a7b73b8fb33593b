"""Packaging: every dependency is pinned in constraints.txt, the environment is installed from it,
and the version is single-sourced."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from importlib.metadata import PackageNotFoundError, version

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

import gtp
from gtp.service.cli.main import main
from tests.helpers import ROOT

CONSTRAINTS = ROOT / "constraints.txt"


def _pins() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in CONSTRAINTS.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            match = re.fullmatch(r"([A-Za-z0-9._-]+)==(\S+)", line.strip())
            assert match, f"constraints.txt: {line!r} is not an exact pin"
            pins[canonicalize_name(match[1])] = match[2]
    return pins


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    lines = [*project["dependencies"], *(r for extra in project["optional-dependencies"].values()
                                         for r in extra)]
    return [Requirement(line) for line in lines]


def test_every_dependency_is_pinned_in_the_lock() -> None:
    pins = _pins()
    assert "gtp" not in pins, "the lock pins dependencies, not gtp itself"
    missing = sorted({str(r) for r in _requirements()
                      if canonicalize_name(r.name) != "gtp"
                      and canonicalize_name(r.name) not in pins})
    assert not missing, f"not in constraints.txt (run `make lock`): {missing}"


def test_every_pin_satisfies_pyproject() -> None:
    pins = _pins()
    for req in _requirements():
        name = canonicalize_name(req.name)
        if name != "gtp":
            assert req.specifier.contains(pins[name], prereleases=True), (req, pins[name])


def test_the_environment_is_installed_from_the_lock() -> None:
    wrong = {}
    for name, pinned in _pins().items():
        try:
            installed = version(name)
        except PackageNotFoundError:
            continue  # an environment marker left it out on this platform
        if installed != pinned:
            wrong[name] = (installed, pinned)
    assert not wrong, f"installed vs constraints.txt (rerun make): {wrong}"


def test_version_flag_prints_the_single_sourced_version() -> None:
    done = subprocess.run([sys.executable, "-m", "gtp", "--version"], capture_output=True,
                          text=True, timeout=60, check=True)
    assert done.stdout.strip() == f"gtp {gtp.__version__}"
    assert version("gtp") == gtp.__version__, "pyproject reads the version from gtp.__version__"
    assert re.fullmatch(r"\d+\.\d+\.\d+", gtp.__version__)


def _readme_dependency_table() -> set[str]:
    install = (ROOT / "README.md").read_text().split("## Install\n", 1)[1].split("\n## ", 1)[0]
    names: set[str] = set()
    for line in install.splitlines():
        if line.startswith("| ") and not line.startswith(("| package", "|---")):
            names |= {canonicalize_name(Requirement(n.strip()).name)
                      for n in line.split("|")[1].split(",")}
    return names


def test_the_readme_says_why_each_dependency_is_there() -> None:
    table = _readme_dependency_table()
    missing = sorted({r.name for r in _requirements()
                      if canonicalize_name(r.name) not in table | {"gtp"}})
    assert not missing, f"add a row to the README's Install table: {missing}"


def test_a_missing_extra_is_named(monkeypatch: pytest.MonkeyPatch,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "uvicorn", None)  # `import uvicorn` now fails as if absent
    code = main(["serve"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.startswith("error: `gtp serve` needs the 'server' extra: "
                          "pip install 'gtp[server]' (")
