"""Strict types beyond the design's core (issue 22, findings 7 and 8): the synthesis block, the
job options and the query parameters take JSON numbers and integers only (no "0.1", no true),
and every number option answers in one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON

PAPER: dict[str, Any] = json.loads(PAPER_JSON.read_text())

SYNTHESIS: list[tuple[dict[str, Any], str]] = [
    ({"weights": "0.1"}, "synthesis.weights: "),
    ({"weights": True}, "synthesis.weights: "),
    ({"weights": {"min": "0.1", "max": 1}}, "synthesis.weights.min: Input should be a valid "
                                            "number"),
    ({"weights": {"min": 0.1, "max": True}}, "synthesis.weights.max: Input should be a valid "
                                             "number"),
    ({"ratio": ["3", "1"]}, "synthesis.ratio[0]: Input should be a valid integer"),
    ({"ratio": [3.0, 1]}, "synthesis.ratio[0]: Input should be a valid integer"),
    ({"ratio": [True, 1]}, "synthesis.ratio[0]: Input should be a valid integer"),
    ({"fixed": [[True, False]]}, "synthesis.fixed[0][0]: Input should be a valid integer"),
    ({"fixed": [["1", 0]]}, "synthesis.fixed[0][0]: Input should be a valid integer"),
    ({"starts": True}, "synthesis.starts: Input should be a valid integer"),
    ({"starts": 2.0}, "synthesis.starts: Input should be a valid integer"),
    ({"seed": True}, "synthesis.seed: Input should be a valid integer"),
    ({"seed": "7"}, "synthesis.seed: Input should be a valid integer"),
    ({"omega_slow": "0.5"}, "synthesis.omega_slow: Input should be a valid number"),
    ({"settling": True}, "synthesis.settling: Input should be a valid number"),
    ({"separation": [0.5]}, "synthesis.separation: Input should be a valid number"),
]


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    db = tmp_path_factory.mktemp("strict") / "jobs.sqlite3"
    return TestClient(create_app(Settings(db=str(db), workers=1)))


@pytest.mark.parametrize(("synthesis", "message"), SYNTHESIS, ids=[str(s) for s, _ in SYNTHESIS])
def test_the_synthesis_block_is_strict(synthesis: dict[str, Any], message: str,
                                       client: TestClient, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    doc = {**PAPER, "synthesis": synthesis}
    r = client.post("/v1/spectrum", json=doc)
    assert r.status_code == 422 and r.json()["detail"].startswith(message), r.text
    path = tmp_path / "d.json"
    path.write_text(json.dumps(doc))
    assert main(["design", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


JOB_OPTIONS: list[tuple[str, dict[str, Any], str]] = [
    ("simulate", {"series": "5"}, "options.simulate.series: Input should be a valid integer"),
    ("simulate", {"series": True}, "options.simulate.series: Input should be a valid integer"),
    ("simulate", {"series": 5.0}, "options.simulate.series: Input should be a valid integer"),
    ("simulate", {"series": [5]}, "options.simulate.series: Input should be a valid integer"),
    ("margins", {"sweep": True}, "options.margins.sweep: must be EPS_MIN EPS_MAX [K]"),
    ("margins", {"sweep": ["0.01", "0.1"]}, "options.margins.sweep: must be EPS_MIN EPS_MAX"),
    ("margins", {"sweep": [True, 0.1]}, "options.margins.sweep: must be EPS_MIN EPS_MAX"),
    ("margins", {"sweep": "0.01 0.1"}, "options.margins.sweep: must be EPS_MIN EPS_MAX"),
]


@pytest.mark.parametrize(("task", "options", "message"), JOB_OPTIONS,
                         ids=[str(o) for _, o, _ in JOB_OPTIONS])
def test_job_options_are_strict(task: str, options: dict[str, Any], message: str,
                                client: TestClient) -> None:
    r = client.post("/v1/jobs", json={"designs": [PAPER], "tasks": [task],
                                      "options": {task: options}})
    assert r.status_code == 422 and r.json()["detail"].startswith(message), r.text


@pytest.mark.parametrize(("path", "query", "where"), [
    ("/v1/simulate", "series=true", "series"), ("/v1/simulate", "series=0.5", "series"),
    ("/v1/simulate", "series=", "series"), ("/v1/simulate", "series=1e3", "series"),
    ("/v1/margins", "sweep=true&sweep=0.1", "sweep"), ("/v1/margins", "sweep=inf&sweep=1", "sweep"),
    ("/v1/margins", "sweep=nan&sweep=0.1", "sweep"), ("/v1/margins", "sweep=-1&sweep=0.1", "sweep"),
    ("/v1/jobs?limit=true", "", "limit"), ("/v1/jobs?offset=1.5", "", "offset"),
])
def test_query_parameters_are_strict(path: str, query: str, where: str,
                                     client: TestClient) -> None:
    url = f"{path}?{query}" if query else path
    r = client.get(url) if path.startswith("/v1/jobs") else client.post(url, json=PAPER)
    assert r.status_code == 422, r.text[:200]
    detail = r.json()["detail"]
    assert detail.startswith(f"{where}") and "\n" not in detail, detail


@pytest.mark.parametrize("argv", [["--bound", "nan"], ["--bound", "-0.01"], ["--bound", "1e-400"],
                                  ["--bound", "inf"], ["--bound", "0.1", "nan"]])
def test_number_options_answer_in_one_line(argv: list[str],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["margins", str(PAPER_JSON), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --bound: must be a finite number > 0 (rad), or one per agent, "
                          "got "), err
    assert err.count("\n") == 1 and "constrained-float" not in err
