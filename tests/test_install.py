"""What a user gets from the wheel: only the `gtp` package lands in site-packages, and the plain
install (no extras) imports gtp and computes spectrum and margins without the service's
dependencies. Fresh virtualenvs see only the needed packages already installed in .venv."""

from __future__ import annotations

import json
import os
import subprocess
import zipfile
from pathlib import Path

import pytest

import gtp
from gtp.solvers.certificate import REL_TOL
from tests.helpers import (
    PAPER_JSON,
    ROOT,
    base_distributions,
    dependency_overlay,
    fresh_venv,
    pip_into,
    run,
    site_packages,
)

# With the Docker test on the process that built the session's wheel (pytest-xdist), built once.
pytestmark = [pytest.mark.slow, pytest.mark.integration, pytest.mark.xdist_group("image_wheels")]

DIST_INFO = f"gtp-{gtp.__version__}.dist-info"
# Import names of every optional dependency; none may be importable on the plain install.
EXTRAS_ONLY = ("fastapi", "starlette", "uvicorn", "uvloop", "httptools", "prometheus_client",
               "pydantic_settings", "fastapi_offline", "dask", "distributed", "matplotlib",
               "plotly", "httpx", "pytest")

PROBE = f"""
import importlib.util, json, sys
import gtp
present = [m for m in {EXTRAS_ONLY!r} if importlib.util.find_spec(m) is not None]
spectrum, margins = gtp.spectrum(sys.argv[1]), gtp.margins(sys.argv[1])
print(json.dumps({{"file": gtp.__file__, "present": present,
                  "spectrum": spectrum.to_dict(), "margins": margins.to_dict()}}))
"""


def test_the_wheel_holds_the_gtp_package_only(image_wheels: Path) -> None:
    [wheel] = list(image_wheels.glob("gtp-*.whl"))
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
        top_level = archive.read(f"{DIST_INFO}/top_level.txt").decode().split()
        record = archive.read(f"{DIST_INFO}/RECORD").decode().splitlines()
    assert top_level == ["gtp"]
    assert {name.split("/")[0] for name in names} == {"gtp", DIST_INFO}
    assert {row.split(",")[0].split("/")[0] for row in record} == {"gtp", DIST_INFO}
    assert "gtp/py.typed" in names
    # Every module of the source tree, and nothing else (no stale build/ leftovers).
    sources = {p.relative_to(ROOT).as_posix() for p in (ROOT / "gtp").rglob("*.py")}
    assert {name for name in names if name.endswith(".py")} == sources


def test_plain_install_computes_without_the_extras(image_wheels: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    bin_ = fresh_venv(venv, dependency_overlay(tmp_path / "deps", base_distributions()))
    before = set(os.listdir(site_packages(venv)))
    # --no-index: the base requirements must be met by the base packages alone.
    run(f"{pip_into(venv)} install --no-index --find-links={image_wheels} gtp")
    added = set(os.listdir(site_packages(venv))) - before
    assert added == {"gtp", DIST_INFO}, "nothing but gtp and its dist-info lands in site-packages"

    probe = json.loads(run([str(bin_ / "python"), "-c", PROBE, str(PAPER_JSON)],
                           cwd=tmp_path).stdout)
    assert probe["file"].startswith(str(venv)) and probe["present"] == []
    assert probe["spectrum"] == gtp.spectrum(PAPER_JSON).to_dict()
    here = gtp.margins(PAPER_JSON).to_dict()
    assert probe["margins"]["worst_case"]["alpha"] == pytest.approx(here["worst_case"]["alpha"],
                                                                    rel=1e-6)
    # The certificate is a bisection that stops within REL_TOL; two runs stopped at different
    # points of the bracket once (5e-4 apart, under heavy load). Both are valid upper bounds.
    upper = probe["margins"]["certified"]["alpha_upper"]
    assert upper == pytest.approx(here["certified"]["alpha_upper"], rel=REL_TOL)
    assert upper >= probe["margins"]["worst_case"]["alpha"]

    version = run([str(bin_ / "gtp"), "--version"], cwd=tmp_path).stdout
    assert version.strip() == f"gtp {gtp.__version__}"
    serve = subprocess.run([str(bin_ / "gtp"), "serve"], capture_output=True, text=True,
                           timeout=60, cwd=tmp_path)
    assert serve.returncode == 2 and serve.stdout == ""
    assert serve.stderr.startswith("error: `gtp serve` needs the 'server' extra: "
                                   "pip install 'gtp[server]'")
