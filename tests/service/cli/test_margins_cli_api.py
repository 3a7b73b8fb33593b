"""`gtp margins` and `POST /v1/margins`: the paper's numbers, overrides, and every refusal."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from tests.helpers import PAPER_JSON, modules_loaded_by

RING = [[2, -1, 0, -1], [-1, 2, -1, 0], [0, -1, 2, -1], [-1, 0, -1, 2]]


def _check_paper(doc: dict[str, Any], eps: float = 0.01) -> None:
    assert {"pair", "bound", "worst_case", "certified", "margin", "sensitivity"} <= set(doc)
    assert doc["pair"] == 0 and doc["bound"] == eps
    wc = doc["worst_case"]
    assert {"alpha", "beta", "delta_theta"} <= set(wc)
    assert wc["alpha"] == pytest.approx(0.0129454, abs=1e-6)
    assert wc["mode"] == "b" and wc["status"] == "optimal"
    assert wc["delta_theta"][:4] == pytest.approx([eps] * 4, abs=1e-9)
    cert = doc["certified"]
    assert cert["alpha_upper"] >= wc["alpha"]
    assert cert["gap"] == pytest.approx(cert["alpha_upper"] / wc["alpha"])
    assert cert["gap"] <= 1.5
    marg = doc["margin"]
    assert {"bound", "horizon", "tolerance"} <= set(marg)
    assert (marg["horizon"], marg["tolerance"]) == (100.0, 0.1)
    assert marg["bound"] == pytest.approx(7.4e-4, rel=0.01)
    assert 0 < marg["guaranteed_bound"] < marg["bound"]
    assert len(doc["sensitivity"]) == 5 and doc["sensitivity"][4] == [0.0, 0.0]
    assert doc["most_sensitive_agent"] == 0


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app())


@pytest.fixture
def paper(paper_document: dict[str, Any]) -> dict[str, Any]:
    return paper_document


def _write(tmp_path: Path, doc: dict[str, Any]) -> str:
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    return str(path)


@pytest.mark.xdist_group("paper_margins")  # with test_tables: one session solve
def test_cli_paper(paper_margins: dict[str, Any]) -> None:
    _check_paper(paper_margins)


@pytest.mark.slow  # 6 s CPU
def test_cli_overrides(capsys: pytest.CaptureFixture[str],
                       paper_margins_mirror: dict[str, Any]) -> None:
    doc = paper_margins_mirror
    assert doc["pair"] == 1 and doc["bound"] == 0.02
    # The mirror design has the same rates (conjugate spectrum).
    assert doc["worst_case"]["alpha"] == pytest.approx(0.0259, rel=0.01)
    assert main(["margins", str(PAPER_JSON), "--bound", "0.01", "0.02", "0.01", "0.01",
                 "0.001"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["bound"] == [0.01, 0.02, 0.01, 0.01, 0.001]
    assert abs(doc["worst_case"]["delta_theta"][1]) <= 0.02


REFUSED: list[tuple[list[str], str]] = [
    (["--bound", "0"], "--bound"),
    (["--bound", "-0.01"], "--bound"),
    (["--bound", "nan"], "--bound"),
    (["--bound", "0.01", "0.02"], "one value per agent"),
    (["--pair", "2"], "out of range"),
    (["--pair", "-1"], "out of range"),
]


@pytest.mark.parametrize(("extra", "needle"), REFUSED)
def test_cli_refusals(extra: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["margins", str(PAPER_JSON), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and "Traceback" not in err


def test_cli_no_feasible_pair(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, {"graph": {"laplacian": RING}, "dimension": 2})
    assert main(["margins", path]) == 2
    assert "no feasible eigenvalue pair" in capsys.readouterr().err


def test_api_paper(client: TestClient, paper: dict[str, Any]) -> None:
    response = client.post("/v1/margins", json=paper)
    assert response.status_code == 200
    _check_paper(response.json())


@pytest.mark.parametrize(("change", "needle"), [
    ({"uncertainty": {"bound": 0.0}}, "uncertainty.bound"),
    ({"uncertainty": {"bound": -1}}, "uncertainty.bound"),
    ({"uncertainty": {"bound": [0.01, 0.01]}}, "uncertainty.bound"),
    ({"uncertainty": {"horizon": 0}}, "uncertainty.horizon"),
    ({"pair": 7}, "out of range"),
    ({"graph": {"laplacian": RING}, "initial_positions": None}, "no feasible eigenvalue pair"),
])
def test_api_refusals(client: TestClient, paper: dict[str, Any], change: dict[str, Any],
                      needle: str) -> None:
    response = client.post("/v1/margins", json={**paper, **change})
    assert response.status_code == 422
    assert needle in response.json()["detail"]


@pytest.mark.slow
def test_whole_process_and_light_imports() -> None:
    """The installed entry point end to end; casadi/cvxpy stay out of `gtp spectrum`."""
    run = subprocess.run([sys.executable, "-m", "gtp", "margins", str(PAPER_JSON)],
                         capture_output=True, text=True, check=True)
    _check_paper(json.loads(run.stdout))
    loaded, _ = modules_loaded_by("import gtp.service.cli.main, gtp.core.tasks.margins",
                                  ("casadi", "cvxpy"))
    assert loaded == []


@pytest.mark.slow  # 5 s CPU
def test_larger_design_is_certified_by_the_structured_bound(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gtp.solvers.certificate import SDP_MAX_AGENTS
    from tests.helpers import random_design

    lap, _ = random_design(3, SDP_MAX_AGENTS + 7)
    path = tmp_path / "big.json"
    path.write_text(json.dumps({"graph": {"laplacian": lap.tolist()}, "axis": [1, 2, 3],
                                "uncertainty": {"bound": 1e-3}}))
    assert main(["margins", str(path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    cert = doc["certified"]
    # no SDP above SDP_MAX_AGENTS: the structured bound, or the Riccati one where tighter
    assert cert["status"] == "certified" and cert["method"] in ("structured", "riccati")
    assert cert["alpha_upper"] >= doc["worst_case"]["alpha"] > 0 and cert["solves"] == 0
    assert 0 < doc["margin"]["guaranteed_bound"] <= doc["margin"]["bound"]


@pytest.mark.slow  # 5 s CPU
def test_cli_sweep(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["margins", str(PAPER_JSON), "--sweep", "1e-4", "1e-2", "3"]) == 0
    doc = json.loads(capsys.readouterr().out)
    _check_paper(doc)
    curve = doc["sweep"]
    assert [p["bound"] for p in curve] == pytest.approx([1e-4, 1e-3, 1e-2])
    for p in curve:
        assert {"bound", "alpha", "mode", "beta", "alpha_upper"} == set(p)
        assert p["alpha_upper"] >= p["alpha"] > 0
    # the rates grow about linearly in eps: a designer reads eps* off this curve
    assert curve[2]["alpha"] / curve[0]["alpha"] == pytest.approx(100.0, rel=0.01)
    assert curve[2]["alpha"] == pytest.approx(doc["worst_case"]["alpha"], rel=1e-9)


@pytest.mark.parametrize("extra", [["--sweep", "1e-3"], ["--sweep", "1e-3", "1e-2", "2.5"],
                                   ["--sweep", "1e-2", "1e-3"], ["--sweep", "0", "1e-2"]])
def test_cli_sweep_refusals(extra: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["margins", str(PAPER_JSON), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "sweep" in err and "Traceback" not in err
