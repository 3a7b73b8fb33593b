"""`gtp simulate` / `gtp analyze` and `POST /v1/simulate` / `/v1/analyze` (SPEC sections 5, 6)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.core.loading import validate_design
from gtp.core.tasks import TASKS, run_task
from gtp.core.tasks.context import DesignContext
from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from tests.helpers import PAPER_JSON, modules_loaded_by

METRIC_KEYS = {"control_effort", "relative_effort", "gain_variation", "max_error", "rms_error",
               "theta_error_final", "radius_ratio", "mode_amplitude_ratio", "kept"}


def _design(**simulation: Any) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 1.0, "dt": 1e-3, **simulation}
    return doc


def _write(tmp_path: Path, doc: dict[str, Any]) -> str:
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_cli_simulate_keys_and_series(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", _write(tmp_path, _design()), "--series", "4"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""  # no progress bar when stderr is not a terminal
    doc = json.loads(captured.out)
    assert list(doc["controllers"]) == ["dob", "isc", "mrac", "fixed"]
    for metrics in doc["controllers"].values():
        assert set(metrics) >= METRIC_KEYS and set(metrics["agent0"]) >= METRIC_KEYS
        assert len(metrics["mode_amplitude_ratio"]) == 2
    assert max(m["relative_effort"] for m in doc["controllers"].values()) == 1.0
    series = doc["series"]
    assert series["t"] == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0])
    for name in ("reference", "dob", "isc", "mrac", "fixed"):
        assert len(series[name]) == 5 and len(series[name][0]) == 5
        assert len(series[name][0][0]) == 3
    assert series["dob"][0] == json.loads(PAPER_JSON.read_text())["initial_positions"]


def test_cli_simulate_without_series(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", _write(tmp_path, _design(controllers=["fixed"]))]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert "series" not in doc and list(doc["controllers"]) == ["fixed"]
    assert doc["controllers"]["fixed"]["control_effort"] == 0.0
    assert doc["info"]["initial_positions"] == "design"


INVALID: list[tuple[str, dict[str, Any], str]] = [
    ("dt zero", {"dt": 0.0}, "simulation.dt"),
    ("dt negative", {"dt": -1e-3}, "simulation.dt"),
    ("step cap", {"t_sim": 100.0, "dt": 1e-5}, "steps exceed"),
    ("lowered step cap", {"t_sim": 1.0, "dt": 1e-3, "max_steps": 100}, "max_steps = 100"),
    ("delta length", {"delta": [0.1, 0.2]}, "simulation.delta: needs one value per agent (5)"),
    ("gamma length", {"gamma_p": [1.0] * 6}, "simulation.gamma_p"),
    ("theta0 length", {"theta0": [3.0]}, "simulation.theta0"),
    ("negative k_p", {"k_p": -1.0}, "simulation.k_p"),
    ("step time", {"step_times": 120.0}, "simulation.step_times"),
    ("unknown controller", {"controllers": ["pid"]}, "simulation.controllers"),
    ("unknown key", {"noise_sdt": 0.1}, "noise_sdt"),
]


@pytest.mark.parametrize(("name", "sim", "needle"), INVALID, ids=[c[0] for c in INVALID])
def test_cli_invalid(name: str, sim: dict[str, Any], needle: str, tmp_path: Path,
                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", _write(tmp_path, _design(**sim))]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and "Traceback" not in err


@pytest.mark.parametrize(("name", "sim", "needle"), INVALID, ids=[c[0] for c in INVALID])
def test_api_invalid(name: str, sim: dict[str, Any], needle: str) -> None:
    client = TestClient(create_app())
    for route in ("/v1/simulate", "/v1/analyze"):
        response = client.post(route, json=_design(**sim))
        assert response.status_code == 422
        assert needle in response.json()["detail"]


def test_series_option_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", _write(tmp_path, _design()), "--series", "0"]) == 2
    assert "--series" in capsys.readouterr().err
    response = TestClient(create_app()).post("/v1/simulate?series=0", json=_design())
    assert response.status_code == 422 and "series" in response.json()["detail"]


def test_raw_mrac_refused_beyond_stable_dt(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    doc = _design(dt=0.02, normalized=False, controllers=["mrac"])
    assert main(["simulate", _write(tmp_path, doc)]) == 2
    err = capsys.readouterr().err
    assert "simulation.dt" in err and "0.01224" in err and "normalized" in err


def test_mrac_not_applicable_is_reported_not_fatal(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    doc = _design(controllers=["dob", "mrac"])
    doc["graph"]["laplacian"][4] = [0, 0, 0, -3.0, 3.0]
    assert main(["simulate", _write(tmp_path, doc)]) == 0
    out = json.loads(capsys.readouterr().out)["controllers"]
    assert out["mrac"]["applicable"] is False and "agent 4" in out["mrac"]["reason"]
    assert out["dob"]["applicable"] is True


def test_two_dimensional_design_and_default_positions() -> None:
    doc = _design(controllers=["dob", "fixed"])
    doc["dimension"] = 2
    doc["initial_positions"] = [row[:2] for row in doc["initial_positions"]]
    result = run_task("simulate", validate_design(doc), series=2).model_dump()
    assert len(result["series"]["dob"][0][0]) == 2
    del doc["initial_positions"]
    seeded = run_task("simulate", validate_design(doc)).model_dump()
    assert "seeded" in seeded["info"]["initial_positions"]


def test_api_simulate_and_analyze() -> None:
    client = TestClient(create_app())
    response = client.post("/v1/simulate?series=2", json=_design(controllers=["dob", "isc"]))
    assert response.status_code == 200
    body = response.json()
    assert set(body["controllers"]) == {"dob", "isc"} and len(body["series"]["t"]) == 3
    response = client.post("/v1/analyze", json=_design(controllers=["dob"]))
    assert response.status_code == 200
    body = response.json()
    assert body["spectrum"]["pairs"][0]["theta_f"] == pytest.approx(3.0772951, abs=1e-7)
    assert set(body["simulate"]["controllers"]) == {"dob"}
    assert ("margins" in body) == ("margins" in TASKS)


@pytest.mark.slow  # 3 s CPU
def test_analyze_computes_the_spectrum_once(monkeypatch: pytest.MonkeyPatch) -> None:
    import gtp.core.tasks.context as context

    calls: list[int] = []
    real = context.spectrum  # type: ignore[attr-defined]  # the name the module looks up

    def counting(lap: Any) -> Any:
        calls.append(1)
        return real(lap)

    monkeypatch.setattr(context, "spectrum", counting)
    doc = run_task("analyze", DesignContext(validate_design(_design(controllers=["fixed"]))))
    assert calls == [1]
    assert doc.model_dump()["simulate"]["controllers"]["fixed"]["applicable"] is True


@pytest.mark.slow  # 3 s CPU
def test_simulate_command_stays_light(tmp_path: Path) -> None:
    path = _write(tmp_path, _design(t_sim=0.05, controllers=["dob"]))
    loaded, out = modules_loaded_by(
        f"from gtp.service.cli.main import main; assert main(['simulate', {path!r}]) == 0",
        ("cvxpy", "matplotlib", "fastapi"),
    )
    assert loaded == []
    assert json.loads(out)["controllers"]["dob"]["applicable"] is True


@pytest.mark.slow
def test_paper_scenario_conclusions() -> None:
    """The paper's experiment at full length (100 s, dt = 1e-3): DOB, ISC and MRAC keep the
    formation, fixed gains do not; DOB needs less effort than ISC, MRAC the most (Table 2)."""
    doc = json.loads(PAPER_JSON.read_text())
    first = run_task("simulate", validate_design(doc)).model_dump()
    out = first["controllers"]
    assert out["dob"]["kept"] and out["isc"]["kept"] and out["mrac"]["kept"]
    assert not out["fixed"]["kept"]
    # Issue 23: the same verdicts from the drift; DOB and ISC far inside the limit.
    assert out["dob"]["holds"] and out["isc"]["holds"] and out["mrac"]["holds"]
    assert not out["fixed"]["holds"] and "no gain maintenance" in out["fixed"]["holds_reason"]
    limit = out["dob"]["drift_limit"]
    assert max(out["dob"]["drift"], out["isc"]["drift"]) < 1e-3 * limit
    assert out["fixed"]["drift"] > 10 * limit
    assert all(out[c]["holds_reason"] is None for c in ("dob", "isc", "mrac"))
    assert out["dob"]["control_effort"] < out["isc"]["control_effort"]
    assert out["isc"]["control_effort"] < out["mrac"]["control_effort"]
    assert out["mrac"]["relative_effort"] == 1.0
    assert out["fixed"]["max_error"] > 10 * out["dob"]["max_error"]
    assert out["dob"]["theta_error_final"] < 1e-3 and out["isc"]["theta_error_final"] < 1e-3
    assert first["info"]["steps"] == 100_000
    again = run_task("simulate", validate_design(doc)).model_dump()
    assert again == first  # same seed -> identical output


def test_diverging_controller_is_its_result_not_a_failed_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # An adaptation gain far too stiff for dt: MRAC blows up within about 1.4 s.
    doc = _design(controllers=["dob", "mrac"], gamma_p=1e6, t_sim=3.0)
    assert main(["simulate", _write(tmp_path, doc)]) == 0
    out = json.loads(capsys.readouterr().out)["controllers"]
    assert out["mrac"]["applicable"] is False and "diverged" in out["mrac"]["reason"]
    # The systems are independent: DOB's numbers are those of a run without MRAC.
    assert main(["simulate", _write(tmp_path, _design(controllers=["dob"], t_sim=3.0))]) == 0
    alone = json.loads(capsys.readouterr().out)["controllers"]["dob"]
    assert out["dob"] == alone


def test_reference_diverging_names_the_step(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    doc = _design(controllers=["dob"])
    doc["graph"]["laplacian"] = [[1000.0 * v for v in row] for row in doc["graph"]["laplacian"]]
    assert main(["simulate", _write(tmp_path, doc)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: simulation.dt: the reference trajectory diverged")
    assert "\n" not in err
