"""`gtp design`, `POST /v1/design` and the `design` job task: SPEC section 7 keys, the numbers
checked against `gtp margins` on the input and the output document, and every refusal."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.core.loading import validate_design
from gtp.core.tasks import run_task
from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from tests.helpers import PAPER_JSON

# One process (pytest-xdist) for this module: the paper's design is synthesised once.
pytestmark = pytest.mark.xdist_group("paper_design")

FAST = {"seed": 0}  # the default starts


def _paper(**synthesis: Any) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(PAPER_JSON.read_text())
    doc["synthesis"] = {**FAST, **synthesis}
    return doc


@pytest.fixture(scope="module")
def paper_result(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    folder = tmp_path_factory.mktemp("design")
    src, out = folder / "paper.json", folder / "new.json"
    src.write_text(json.dumps(_paper()))
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["design", str(src), "--out", str(out)]) == 0
    return json.loads(buffer.getvalue()), out


@pytest.mark.slow  # paper_result: one synthesis (~10 s CPU) for its four readers, all slow
def test_output_keys_and_paper_improvement(paper_result: tuple[dict[str, Any], Path]) -> None:
    doc, out = paper_result
    assert set(doc) >= {"design", "before", "after", "improvement", "status", "constraints"}
    for side in ("before", "after"):
        assert set(doc[side]) >= {"pair", "omega", "ratio", "settling", "margin"}
        assert set(doc[side]["margin"]) >= {"bound", "guaranteed_bound"}
    assert doc["status"] == "optimal"
    assert doc["improvement_basis"] == "guaranteed_bound"
    assert doc["improvement"] == pytest.approx(
        doc["after"]["margin"]["guaranteed_bound"] / doc["before"]["margin"]["guaranteed_bound"])
    # The pattern keeps its character (sense, fast frequency within [0.5, 2] x): 1.65x; the old
    # unconstrained default flipped the sense for 3.3x (test_character_can_be_released).
    assert doc["improvement"] >= 1.5
    assert all(c["holds"] for c in doc["constraints"])
    assert {c["name"] for c in doc["constraints"]} >= {"omega_slow", "settling", "weights",
                                                       "sense", "omega_fast"}
    slow = [min(abs(w) for w in doc[side]["omega"]) for side in ("before", "after")]
    assert slow[1] == pytest.approx(slow[0], rel=1e-6)
    assert json.loads(out.read_text()) == doc["design"]


@pytest.mark.slow  # paper_result: one synthesis (~10 s CPU) for its four readers, all slow
def test_it_says_what_changed(paper_result: tuple[dict[str, Any], Path]) -> None:
    doc, _ = paper_result
    changes = {c["name"]: c for c in doc["changes"]}
    assert set(changes) == {"ratio", "omega_fast", "annulus", "weights_on_bound"}
    before, after = doc["before"]["ratio"], doc["after"]["ratio"]
    assert changes["ratio"]["before"] == before and changes["ratio"]["after"] == after
    assert before < 0 and after < 0 and "same sense" in changes["ratio"]["summary"]
    fast = changes["omega_fast"]
    assert fast["before"] == pytest.approx(1.151784, rel=1e-6)
    assert 0.5 * fast["before"] * (1 - 1e-6) <= fast["after"] <= 2.0 * fast["before"]
    assert f"{fast['after']:.4g}" in fast["summary"]
    # Annulus radii from the modal decomposition of each design (SPEC section 3).
    assert len(changes["annulus"]["before"]) == len(changes["annulus"]["after"]) == 5
    weights = [e["weight"] for e in doc["after"]["weights"]]
    on_bound = sum(w <= 0.2 * (1 + 1e-6) or w >= 20.0 * (1 - 1e-6) for w in weights)
    assert changes["weights_on_bound"]["after"] == on_bound
    assert changes["weights_on_bound"]["summary"].startswith(f"{on_bound} of 7 free weight(s)")


@pytest.mark.slow
def test_character_can_be_released() -> None:
    """keep_sense false and a wide band: the weights may flip the sense for a larger margin."""
    doc = run_task("design", validate_design(_paper(
        keep_sense=False, omega_fast={"min": 0.01, "max": 100.0}))).model_dump(mode="json")
    assert doc["status"] == "optimal" and all(c["holds"] for c in doc["constraints"])
    assert "sense" not in {c["name"] for c in doc["constraints"]}
    assert doc["improvement"] >= 3.0
    band = next(c for c in doc["constraints"] if c["name"] == "omega_fast")
    assert band["required"] == [0.01, 100.0]


@pytest.mark.slow  # 5 s CPU
def test_before_and_after_are_what_margins_reports(
        paper_result: tuple[dict[str, Any], Path]) -> None:
    doc, out = paper_result
    for side, document in (("before", _paper()), ("after", json.loads(out.read_text()))):
        margins = run_task("margins", validate_design(document)).model_dump(mode="json")
        assert doc[side]["margin"] == margins["margin"]
        assert doc[side]["pair"] == margins["pair"]


@pytest.mark.slow  # paper_result: one synthesis (~10 s CPU) for its four readers, all slow
def test_the_output_keeps_the_input_document(paper_result: tuple[dict[str, Any], Path]) -> None:
    doc, _ = paper_result
    new = doc["design"]
    assert new["synthesis"] == FAST and new["axis"] == [1.0, 2.0, 3.0]
    assert "name" not in new  # the file name labels reports; it is not written into the output
    lap = new["graph"]["laplacian"]
    old = json.loads(PAPER_JSON.read_text())["graph"]["laplacian"]
    assert [[x != 0 for x in row] for row in lap] == [[x != 0 for x in row] for row in old]
    weights = {(e["from"], e["to"]): e["weight"] for e in doc["after"]["weights"]}
    assert all(lap[t][s] == -w for (s, t), w in weights.items())


@pytest.mark.slow  # 9 s CPU
def test_edges_form_keeps_zero_weight_edges_allowed() -> None:
    edges = [{"from": s, "to": t, "weight": w} for s, t, w in
             ((1, 0, 1.0), (2, 0, 0.5), (2, 1, 1.5), (3, 2, 1.5), (0, 3, 1.0), (1, 3, 1.0),
              (3, 4, 2.0), (4, 2, 0.0))]
    doc = {"graph": {"edges": edges, "n": 5}, "axis": [1, 2, 3], "synthesis": {"starts": 2}}
    result = run_task("design", validate_design(doc)).model_dump(mode="json")
    out = result["design"]["graph"]["edges"]
    assert [(e["from"], e["to"]) for e in out] == [(e["from"], e["to"]) for e in edges]
    assert out[-1]["weight"] >= 0.2  # the allowed edge 4 -> 2 now has a weight in the bounds
    assert all(c["holds"] for c in result["constraints"])


@pytest.mark.slow  # 7 s CPU
def test_infeasible_ratio_is_a_status_not_an_error() -> None:
    result = run_task("design", validate_design(_paper(ratio=[1000, 1], starts=0)))
    doc = result.model_dump(mode="json")
    assert doc["status"] == "infeasible" and "closest" in doc["reason"]
    assert next(c for c in doc["constraints"] if c["name"] == "ratio")["required"] == 1000.0
    assert not all(c["holds"] for c in doc["constraints"])
    assert doc["after"]["margin"]["bound"] > 0  # the closest weights, analysed


@pytest.mark.parametrize(("synthesis", "message"), [
    ({"fixed": [[0, 4]]}, "synthesis.fixed[0]: edge 0 -> 4 is not an edge of the graph"),
    ({"ratio": [1, 2]}, "|p| > q > 0"),
    ({"weights": {"min": 2.0, "max": 1.0}}, "min = 2.0 is above max = 1.0"),
    ({"omega_fast": {"min": 2.0, "max": 1.0}}, "min = 2.0 is above max = 1.0"),
    ({"keep_sense": 1}, "synthesis.keep_sense"),
    ({"starts": -1}, "synthesis.starts"),
])
def test_bad_synthesis_blocks_name_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                             synthesis: dict[str, Any], message: str) -> None:
    src = tmp_path / "bad.json"
    src.write_text(json.dumps(_paper(**synthesis)))
    assert main(["design", str(src)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err


@pytest.mark.slow
def test_http_route_and_its_refusal() -> None:
    with TestClient(create_app()) as client:
        bad = client.post("/v1/design", json=_paper(fixed=[[0, 4]]))
        assert bad.status_code == 422
        assert "synthesis.fixed[0]" in bad.json()["detail"]
        good = client.post("/v1/design", json=_paper())
        assert good.status_code == 200
        assert good.json()["improvement"] >= 1.5


@pytest.mark.slow
def test_check_suggest_turns_a_failing_check_into_a_passing_one(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src, new = tmp_path / "failing.json", tmp_path / "new.json"
    # The paper's eps* is 7.4e-4; weights that keep the pattern's character (the sense of the
    # frequency ratio, the fast frequency within its band) reach about 1.3e-3.
    src.write_text(json.dumps({**_paper(), "requirements": {"min_margin": 0.0012}}))
    assert main(["check", str(src)]) == 1
    capsys.readouterr()
    assert main(["check", "--suggest", str(src)]) == 1  # still the check's verdict
    out, err = capsys.readouterr()
    suggestion = json.loads(out)["designs"][0]["suggestion"]
    assert suggestion["passes"] and suggestion["margin"]["bound"] >= 0.0012
    assert f"SUGGEST {src}: weights 1->0: " in err and "passes" in err
    assert main(["design", str(src), "--out", str(new)]) == 0
    capsys.readouterr()
    assert main(["check", str(new)]) == 0


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "n", "dim"), [(21, 6, 3), (22, 7, 2)])
def test_seeded_design_is_never_worse_and_meets_its_constraints(seed: int, n: int,
                                                                 dim: int) -> None:
    from gtp.analysis.pattern import feasible_pairs
    from gtp.analysis.spectrum import spectrum
    from gtp.analysis.timescale import time_scale
    from tests.helpers import random_design

    lap, pair = random_design(seed, n)
    doc = {"graph": {"laplacian": lap.tolist()}, "dimension": dim, "pair": pair.index,
           "synthesis": {"starts": 1}}
    result = run_task("design", validate_design(doc)).model_dump(mode="json")
    assert result["improvement"] >= 1.0
    new = validate_design(result["design"])
    spec = spectrum(new.network.laplacian)
    scale = time_scale(spec, feasible_pairs(spec).pair(new.pair))  # re-checked from scratch
    before = time_scale(spectrum(lap), pair)
    assert scale.slow_frequency == pytest.approx(before.slow_frequency, rel=1e-6)
    assert scale.settling >= before.settling * (1 - 1e-6)
    assert all(c["holds"] for c in result["constraints"])


@pytest.mark.slow
def test_design_job_sweeps_topologies(tmp_path: Path) -> None:
    import time

    from gtp.service.settings import Settings
    from tests.helpers import random_design

    other = random_design(5, 5)[0].tolist()
    designs = [_paper(starts=1), {"graph": {"laplacian": other}, "synthesis": {"starts": 1}}]
    app = create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1))
    with TestClient(app) as client:
        created = client.post("/v1/jobs", json={"designs": designs, "tasks": ["design"]})
        assert created.status_code == 202
        job = created.json()["id"]
        deadline = time.monotonic() + 300
        while (doc := client.get(f"/v1/jobs/{job}").json())["status"] not in (
                "succeeded", "failed", "cancelled") and time.monotonic() < deadline:
            time.sleep(0.2)
    assert doc["status"] == "succeeded", doc
    assert [r["task"] for r in doc["results"]] == ["design", "design"]
    for item in doc["results"]:
        assert item["result"]["improvement"] >= 1.0
