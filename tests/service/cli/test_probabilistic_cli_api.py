"""`gtp probabilistic`, `POST /v1/probabilistic`, the job task and `gtp.probabilistic`: one
answer, the SPEC's JSON keys exactly, and every refusal in one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

import gtp
from gtp.errors import InvalidDesign
from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from tests.helpers import PAPER_JSON

KEYS = {"pair", "bound", "distribution", "samples", "confidence", "seed", "loss_probability",
        "risk", "eps_q", "eps_star", "curve"}
SAMPLES = 700  # enough for q = 0.01 at c = 0.99 (no loss: upper bound 7.5e-3)


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app())


def _write(tmp_path: Path, doc: dict[str, Any]) -> str:
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    return str(path)


def _check(doc: dict[str, Any], samples: int = SAMPLES) -> None:
    assert set(doc) == KEYS
    assert set(doc["loss_probability"]) == {"estimate", "lower", "upper"}
    assert all(set(p) == {"eps", "estimate", "lower", "upper"} for p in doc["curve"])
    assert (doc["pair"], doc["bound"], doc["distribution"]) == (0, 0.01, "uniform")
    assert (doc["samples"], doc["confidence"], doc["risk"], doc["seed"]) == (samples, 0.99,
                                                                             0.01, 0)
    assert doc["eps_star"] == pytest.approx(7.4e-4, rel=0.01)
    assert doc["eps_q"] >= doc["eps_star"]
    loss = doc["loss_probability"]
    assert 0.9 < loss["lower"] <= loss["estimate"] <= loss["upper"]  # 0.01 rad: nearly lost


@pytest.mark.slow  # 4 s CPU
def test_cli_rest_python_and_job_agree(capsys: pytest.CaptureFixture[str], client: TestClient,
                                       paper_document: dict[str, Any]) -> None:
    assert main(["probabilistic", str(PAPER_JSON), "--samples", str(SAMPLES)]) == 0
    printed = json.loads(capsys.readouterr().out)
    _check(printed)
    response = client.post(f"/v1/probabilistic?samples={SAMPLES}", json=paper_document)
    assert response.status_code == 200, response.text
    assert response.json() == printed
    result = gtp.probabilistic(PAPER_JSON, samples=SAMPLES)
    assert result.to_dict() == printed
    assert isinstance(result.eps_q, float) and result.loss_probability.upper <= 1.0
    assert isinstance(result.curve[0].eps, float)


@pytest.mark.slow  # 1.6 s CPU
def test_document_settings_and_overrides(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         paper_document: dict[str, Any]) -> None:
    doc = paper_document | {"probabilistic": {"samples": 300, "seed": 5, "confidence": 0.9},
                            "uncertainty": {"bound": 0.001, "distribution": "normal"}}
    assert main(["probabilistic", _write(tmp_path, doc), "--risk", "0.05"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["samples"], out["seed"], out["confidence"], out["risk"]) == (300, 5, 0.9, 0.05)
    assert (out["bound"], out["distribution"]) == (0.001, "normal")
    assert out["loss_probability"]["estimate"] > 0  # normal errors reach past the box


@pytest.mark.slow  # 2 s CPU
def test_chernoff_count_when_samples_not_given(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               paper_document: dict[str, Any]) -> None:
    doc = paper_document | {"probabilistic": {"accuracy": 0.05}}
    assert main(["probabilistic", _write(tmp_path, doc)]) == 0
    assert json.loads(capsys.readouterr().out)["samples"] == 1060  # ln(200) / (2 * 0.05^2)


@pytest.mark.parametrize(("args", "field"), [
    (["--samples", "0"], "--samples"),
    (["--confidence", "1.5"], "--confidence"),
    (["--risk", "0"], "--risk"),
])
def test_bad_options_are_one_line(args: list[str], field: str,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["probabilistic", str(PAPER_JSON), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and field in err


@pytest.mark.parametrize(("section", "field"), [
    ({"probabilistic": {"samples": 2.5}}, "probabilistic.samples"),
    ({"probabilistic": {"confidence": 1}}, "probabilistic.confidence"),
    ({"probabilistic": {"risk": -0.1}}, "probabilistic.risk"),
    ({"probabilistic": {"accuracy": 0}}, "probabilistic.accuracy"),
    ({"probabilistic": {"seed": "x"}}, "probabilistic.seed"),
    ({"probabilistic": {"sample": 10}}, "probabilistic.sample"),
    ({"uncertainty": {"distribution": "cauchy"}}, "uncertainty.distribution"),
    ({"requirements": {"max_loss_probability": 1.5}}, "requirements.max_loss_probability"),
])
def test_bad_document_fields_are_one_line(section: dict[str, Any], field: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str],
                                          client: TestClient,
                                          paper_document: dict[str, Any]) -> None:
    doc = paper_document | section
    assert main(["probabilistic", _write(tmp_path, doc)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and err.count("\n") == 0 and field in err
    response = client.post("/v1/probabilistic", json=doc)
    assert response.status_code == 422 and field in response.text
    with pytest.raises(InvalidDesign, match=field.replace(".", r"\.")):
        gtp.probabilistic(doc)


def test_rest_refuses_bad_query(client: TestClient, paper_document: dict[str, Any]) -> None:
    response = client.post("/v1/probabilistic?confidence=2", json=paper_document)
    assert response.status_code == 422 and "confidence" in response.text


@pytest.mark.slow  # 4 s CPU
def test_check_max_loss_probability(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                    paper_document: dict[str, Any]) -> None:
    base = paper_document | {"uncertainty": {"bound": 5e-4},
                             "probabilistic": {"samples": SAMPLES}}
    holds = base | {"requirements": {"max_loss_probability": 0.01}}
    assert main(["check", _write(tmp_path, holds)]) == 0  # inside eps*: nothing lost
    capsys.readouterr()
    fails = base | {"uncertainty": {"bound": 0.01},
                    "requirements": {"max_loss_probability": 0.5}}
    assert main(["check", _write(tmp_path, fails)]) == 1
    out = capsys.readouterr().out
    assert "max_loss_probability" in out and "FAILS" in out


@pytest.mark.slow  # 1.6 s CPU
def test_plot_marks_eps_star_and_eps_q() -> None:
    pytest.importorskip("matplotlib")
    result = gtp.probabilistic(PAPER_JSON, samples=SAMPLES)
    fig = result.plot()
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("eps*" in t for t in labels) and any("eps_q" in t for t in labels)
    assert np.isclose(ax.lines[0].get_xdata()[0], result.curve[0].eps)
