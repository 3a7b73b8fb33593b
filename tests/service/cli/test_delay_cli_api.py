"""`gtp delay`, `POST /v1/delay`, the job task `delay` and `gtp check`'s `min_delay_margin`:
the paper's numbers, the JSON keys of SPEC section 10, overrides, and every refusal."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.core.loading import validate_design
from gtp.core.tasks import run_task
from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON

KEYS = {"pair", "model", "bound", "growth", "mode", "slope", "margin", "curve", "worst_case",
        "nominal"}


def _check_paper(doc: dict[str, Any], model: str = "neighbours") -> None:
    assert set(doc) == KEYS
    assert (doc["pair"], doc["model"], doc["bound"], doc["mode"]) == (0, model, 1e-3, "a")
    slope_a = {"neighbours": 1.5327, "relative": 1.3266}[model]
    assert doc["slope"][0] == pytest.approx(slope_a, abs=1e-4)
    assert doc["growth"] == pytest.approx(slope_a * 1e-3, rel=0.01)
    margin = doc["margin"]
    assert {"h_star", "horizon", "tolerance"} <= set(margin)
    assert (margin["horizon"], margin["tolerance"]) == (100.0, 0.1)
    h_star = {"neighbours": 0.6224e-3, "relative": 0.7213e-3}[model]
    assert margin["h_star"] == pytest.approx(h_star, rel=1e-3)


def _write(tmp_path: Path, doc: dict[str, Any]) -> str:
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    return str(path)


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app())


def test_cli_paper(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["delay", str(PAPER_JSON)]) == 0
    doc = json.loads(capsys.readouterr().out)
    _check_paper(doc)
    assert doc["curve"] is None and doc["worst_case"] is None and doc["nominal"] is None


def test_cli_overrides_sweep_edges_and_nominal(tmp_path: Path, paper_document: dict[str, Any],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    paper_document["delay"] = {"model": "relative", "nominal": 0.05,
                               "edges": [{"from": 1, "to": 0, "bound": 2e-3}]}
    path = _write(tmp_path, paper_document)
    assert main(["delay", path, "--bound", "2e-3", "--sweep", "1e-4", "1e-2", "3"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["bound"] == 2e-3 and doc["model"] == "relative"
    assert [p["h"] for p in doc["curve"]] == pytest.approx([1e-4, 1e-3, 1e-2])
    assert all(p["mode"] == "a" and p["growth"] > 0 for p in doc["curve"])
    worst = doc["worst_case"]
    assert {"delays", "growth"} <= set(worst)
    edge = next(d for d in worst["delays"] if (d["from"], d["to"]) == (1, 0))
    assert 0 <= edge["h"] <= 2e-3
    assert all(0 <= d["h"] <= 1e-3 for d in worst["delays"] if (d["from"], d["to"]) != (1, 0))
    assert worst["growth"] >= 1.3266 * 1e-3 * 0.99  # at least every edge at the 1 ms bound
    nominal = doc["nominal"]
    assert set(nominal) == {"h", "theta_f", "g_f", "omega", "feasible", "reason"}
    assert nominal["h"] == 0.05 and nominal["feasible"] and nominal["reason"] is None
    assert nominal["theta_f"] == pytest.approx(3.130545, abs=1e-5)


@pytest.mark.parametrize(("delay", "needle"), [
    ({"model": "late"}, "delay.model"),
    ({"bound": 0}, "delay.bound"),
    ({"nominal": -1}, "delay.nominal"),
    ({"edges": [{"from": 4, "to": 0, "bound": 1e-3}]}, "delay.edges[0]"),
    ({"edges": [{"from": 1, "to": 0, "bound": 1e-3}, {"from": 1, "to": 0, "bound": 2e-3}]},
     "delay.edges[1]"),
    ({"edges": [{"from": 1, "to": 9, "bound": 1e-3}]}, "delay.edges[0]"),
    ({"edges": [{"from": 1, "to": 0}]}, "delay.edges[0].bound"),
    ({"delay": 1}, "delay.delay"),
])
def test_cli_refusals_name_the_field(delay: dict[str, Any], needle: str, tmp_path: Path,
                                     paper_document: dict[str, Any],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    paper_document["delay"] = delay
    assert main(["delay", _write(tmp_path, paper_document)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "Traceback" not in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("extra", [["--sweep", "1e-3"], ["--sweep", "1e-2", "1e-3"],
                                   ["--sweep", "1e-3", "1e-2", "2.5"], ["--bound", "-1"],
                                   ["--bound", "nan"]])
def test_cli_option_refusals(extra: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["delay", str(PAPER_JSON), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert ("--sweep" in err or "--bound" in err or "sweep" in err) and "Traceback" not in err


def test_api_paper_and_refusal(client: TestClient, paper_document: dict[str, Any]) -> None:
    response = client.post("/v1/delay", json=paper_document)
    assert response.status_code == 200, response.text
    _check_paper(response.json())
    relative = {**paper_document, "delay": {"model": "relative"}}
    _check_paper(client.post("/v1/delay", json=relative).json(), "relative")
    swept = client.post("/v1/delay", params={"sweep": [1e-4, 1e-2, 2]}, json=paper_document)
    assert len(swept.json()["curve"]) == 2
    bad = client.post("/v1/delay", json={**paper_document, "delay": {"bound": -1}})
    assert bad.status_code == 422 and "delay.bound" in bad.text


def test_job_task_matches_the_sync_answer(tmp_path: Path,
                                          paper_document: dict[str, Any]) -> None:
    app = create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1))
    with TestClient(app) as jobs:
        response = jobs.post("/v1/jobs", json={"designs": [paper_document], "tasks": ["delay"],
                                               "options": {"delay": {"sweep": [1e-4, 1e-3]}}})
        assert response.status_code == 202, response.text
        job_id = response.json()["id"]
        deadline = time.monotonic() + 120
        while (doc := jobs.get(f"/v1/jobs/{job_id}").json())["status"] not in (
                "succeeded", "failed", "cancelled"):
            assert time.monotonic() < deadline
            time.sleep(0.1)
    assert doc["status"] == "succeeded", doc
    expected = run_task("delay", validate_design(paper_document),
                        sweep=[1e-4, 1e-3]).model_dump(mode="json")
    assert doc["results"][0]["result"] == expected


def test_check_min_delay_margin(tmp_path: Path, paper_document: dict[str, Any],
                                capsys: pytest.CaptureFixture[str]) -> None:
    paper_document["requirements"] = {"min_delay_margin": 5e-4}
    assert main(["check", _write(tmp_path, paper_document)]) == 0
    capsys.readouterr()
    paper_document["requirements"] = {"min_delay_margin": 1e-3}
    assert main(["check", _write(tmp_path, paper_document)]) == 1
    out = capsys.readouterr().out
    assert "min_delay_margin FAILS" in out and "h* = 0.0006224 s" in out
