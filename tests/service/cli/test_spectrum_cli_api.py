"""`gtp spectrum` and `POST /v1/spectrum`: the paper's numbers, and every invalid class."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from tests.helpers import PAPER_JSON, modules_loaded_by


def _graph(**graph: Any) -> dict[str, Any]:
    return {"graph": graph}


CYCLE3 = [[1.0, -1.0, 0.0], [0.0, 1.0, -1.0], [-1.0, 0.0, 1.0]]
INVALID: list[tuple[str, dict[str, Any], str]] = [
    ("not square", _graph(laplacian=[[1, -1, 0], [0, 1, -1]]), "graph.laplacian"),
    ("ragged", _graph(adjacency=[[0, 1, 0], [0, 0], [1, 0, 0]]), "different lengths"),
    ("negative weight", _graph(adjacency=[[0, -1, 0], [0, 0, 1], [1, 0, 0]]), "negative"),
    ("row sum", _graph(laplacian=[[1, -1, 0], [0, 1, -0.5], [-1, 0, 1]]), "row 1 sums"),
    ("positive off-diagonal", _graph(laplacian=[[-1, 1, 0], [0, 1, -1], [-1, 0, 1]]),
     "off-diagonal"),
    ("edge out of range", _graph(edges=[{"from": 0, "to": 5}], n=3), "graph.edges[0].to"),
    ("negative edge weight", _graph(edges=[{"from": 0, "to": 1, "weight": -2}], n=3),
     "graph.edges[0].weight"),
    ("edges without n", _graph(edges=[{"from": 0, "to": 1}]), "'n' is required"),
    ("two forms", _graph(laplacian=CYCLE3, adjacency=CYCLE3), "exactly one"),
    ("n < 3", _graph(laplacian=[[1, -1], [-1, 1]]), "at least 3"),
    ("no spanning tree", _graph(edges=[{"from": 0, "to": 1}, {"from": 3, "to": 2}], n=4),
     "unreachable"),
    ("zero axis", {"graph": {"laplacian": CYCLE3}, "axis": [0, 0, 0]}, "axis: must not be"),
    ("dimension", {"graph": {"laplacian": CYCLE3}, "dimension": 4}, "dimension"),
    ("initial positions", {"graph": {"laplacian": CYCLE3}, "initial_positions": [[0, 0, 0]]},
     "initial_positions"),
    ("unknown key", {"graph": {"laplacian": CYCLE3}, "uncertainity": {}}, "uncertainity"),
]


def _check_paper(doc: dict[str, Any]) -> None:
    assert doc["n"] == 5 and doc["dimension"] == 3
    assert [p["index"] for p in doc["pairs"]] == [0, 1]
    d0, d1 = doc["pairs"]
    assert d0["theta_f"] == pytest.approx(3.0772951, abs=1e-7)
    assert d1["theta_f"] == pytest.approx(-3.0772951, abs=1e-7)
    assert d0["g_f"] == pytest.approx(2.2175282, abs=1e-7)
    assert d0["mu_a"] == pytest.approx({"re": -2.138940, "im": -1.291887}, abs=1e-6)
    assert d0["mu_b"] == pytest.approx({"re": -2.222120, "im": 0.0}, abs=1e-6)
    assert sorted(abs(w) for w in d0["omega"]) == pytest.approx([0.1427785, 1.1517840], abs=1e-7)
    assert (d0["mirror_of"], d1["mirror_of"]) == (1, 0)
    assert len(d0["annulus"]["outer"]) == 5
    assert {r["reason"].split(":")[0] for r in doc["rejected"]} == {"touches the origin"}


def test_cli_paper(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["spectrum", str(PAPER_JSON)]) == 0
    _check_paper(json.loads(capsys.readouterr().out))


def test_cli_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["spectrum", str(PAPER_JSON), "--format", "table"]) == 0
    out = capsys.readouterr().out
    assert "3.0772951" in out and "feasible pairs: 2" in out


def test_cli_yaml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = json.loads(PAPER_JSON.read_text())
    path = tmp_path / "paper.yaml"
    import yaml

    path.write_text(yaml.safe_dump(design))
    assert main(["spectrum", str(path)]) == 0
    _check_paper(json.loads(capsys.readouterr().out))


@pytest.mark.parametrize(("name", "doc", "needle"), INVALID, ids=[c[0] for c in INVALID])
def test_cli_invalid(name: str, doc: dict[str, Any], needle: str, tmp_path: Path,
                     capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    assert main(["spectrum", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and "Traceback" not in err


@pytest.mark.parametrize(("name", "doc", "needle"), INVALID, ids=[c[0] for c in INVALID])
def test_api_invalid(name: str, doc: dict[str, Any], needle: str) -> None:
    response = TestClient(create_app()).post("/v1/spectrum", json=doc)
    assert response.status_code == 422
    assert needle in response.json()["detail"]


def test_cli_missing_and_garbage_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["spectrum", str(tmp_path / "nope.json")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{graph: [unclosed")
    assert main(["spectrum", str(bad)]) == 2
    assert "neither valid JSON" in capsys.readouterr().err


def test_api_paper() -> None:
    client = TestClient(create_app())
    assert client.get("/healthz").json() == {"status": "ok"}
    response = client.post("/v1/spectrum", json=json.loads(PAPER_JSON.read_text()))
    assert response.status_code == 200
    _check_paper(response.json())


def test_undirected_graph_is_an_answer_not_an_error(capsys: pytest.CaptureFixture[str],
                                                    tmp_path: Path) -> None:
    path = tmp_path / "ring.json"
    ring = [[2, -1, 0, -1], [-1, 2, -1, 0], [0, -1, 2, -1], [-1, 0, -1, 2]]
    path.write_text(json.dumps({"graph": {"laplacian": ring}, "dimension": 2}))
    assert main(["spectrum", str(path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["pairs"] == [] and doc["rejected"]


def test_spectrum_command_does_not_import_heavy_solvers() -> None:
    loaded, _ = modules_loaded_by(
        f"from gtp.service.cli.main import main; main(['spectrum', {str(PAPER_JSON)!r}])",
        ("casadi", "cvxpy", "matplotlib", "fastapi"),
    )
    assert loaded == []
