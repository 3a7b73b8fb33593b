"""The HTML report (SPEC section 9): self-contained, and opened in a real headless Chromium
(Debian's package, driven by Playwright): no console error, no network request, the hull, the
rejected edges, the margin curve and every controller drawn; a screenshot is kept as a test
artifact."""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON, ROOT, headless_page

# One process (pytest-xdist) for this module: the report is rendered once.
pytestmark = pytest.mark.xdist_group("report")
ARTIFACTS = Path(os.environ.get("GTP_TEST_ARTIFACTS", ROOT / "test-artifacts"))


def short_paper(tmp_path: Path, name: str = "paper-short.json", samples: int | None = None
                ) -> Path:
    """The paper's design on a 4 s run; with ``samples``, a probabilistic block (the report
    then shows the probabilistic margin)."""
    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 4.0, "dt": 1e-3}
    if samples is not None:
        doc["probabilistic"] = {"samples": samples}
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`gtp analyze --html` on a 4 s run of the paper's design."""
    tmp = tmp_path_factory.mktemp("report")
    out = tmp / "nested" / "report.html"
    assert main(["analyze", str(short_paper(tmp, samples=500)), "--html", str(out)]) == 0
    return out


@pytest.mark.slow
def test_report_is_one_self_contained_file(report: Path) -> None:
    text = report.read_text(encoding="utf-8")
    # No external script, style sheet, image or font: everything is inline.
    assert not re.search(r"""<(script|link|img|iframe)[^>]+(src|href)\s*=\s*["']?(https?:)?//""",
                         text)
    assert text.count("<script") >= 6 and "Plotly.newPlot" in text
    for section in ("Requirements", "The weighted digraph", "Spectrum and feasible pairs",
                    "Annuli and trajectories", "Robustness margin", "Sensitivities",
                    "Controller comparison", "Communication delay", "Probabilistic margin"):
        assert f"<h2>{section}</h2>" in text
    # what binds (the margin's side, the worst case's mode) and eps_i* of every agent
    binding = text.split('<div id="binding">')[1].split("</div>")[0]
    assert "growth of mode b" in binding and "critical mode b" in binding
    per_agent = text.split('<div id="per-agent">')[1].split("</div>")[0]
    assert per_agent.count("<tr>") == 1 + 5  # the header and the paper's five agents
    assert "ε_q / ε*" in text and "500 seeded samples" in text
    assert "paper-short.json" in text  # the design's label titles the report
    # ln r_k(t) with the transient and the drift lines, and the holds column beside kept.
    assert 'id="mode-drift"' in text and "holds the pattern" in text


def test_analyze_html_path_that_cannot_be_written(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    code = main(["analyze", str(short_paper(tmp_path)), "--html", str(blocker / "r.html")])
    assert code == 2 and "--html" in capsys.readouterr().err


def _traces(page: Any, div: str) -> list[dict[str, Any]]:
    traces: list[dict[str, Any]] = page.evaluate(
        f"""() => document.getElementById({div!r}).data.map(
            t => ({{name: t.name, x: Array.from(t.x || []), hover: t.hovertemplate || ""}}))""")
    return traces


@pytest.mark.slow
@pytest.mark.integration
def test_report_in_headless_chromium(report: Path) -> None:
    with headless_page(1400, 900) as browser:
        page = browser.page
        page.goto(report.as_uri())
        page.wait_for_function("document.querySelectorAll('.main-svg').length >= 14")
        spectrum = _traces(page, "spectrum")
        margin = _traces(page, "margin-curve")
        errors_plot = _traces(page, "errors")
        digraph = _traces(page, "digraph")
        arrows = page.evaluate("document.getElementById('digraph').layout.annotations"
                               ".filter(a => a.showarrow).length")
        witness = _traces(page, "witness")
        motion = _traces(page, "eigen-motion")
        titles = page.evaluate("Array.from(document.querySelectorAll('#trajectories "
                               ".gtitle, #trajectories .annotation-text')).map(e => e.textContent)")
        texts = {k: page.inner_text(f"#{k}") for k in ("requirements", "pairs", "meta")}
        drawn_paths = page.evaluate("document.querySelectorAll('#spectrum .scatterlayer path')"
                                    ".length")
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "report.png"), full_page=True)
    assert browser.errors == []
    assert browser.requests_elsewhere("file:", "data:", "blob:") == []
    names = [t["name"] for t in spectrum]
    # The paper's hull: the chosen pair, its mirror, two rejected edges touching the origin.
    assert names.count("rejected hull edge") == 2
    assert "chosen pair 0" in names and "mirror (pair 1)" in names
    assert all("touches the origin" in t["hover"] for t in spectrum
               if t["name"] == "rejected hull edge")
    assert drawn_paths >= 4
    curve = {t["name"].split(" ")[0]: t for t in margin}
    assert {"α", "β", "α_upper", "ε*"} <= set(curve)
    assert len(curve["α"]["x"]) >= 5
    assert {t["name"] for t in errors_plot} == {"DOB", "ISC", "MRAC", "fixed gains"}
    assert (ARTIFACTS / "report.png").stat().st_size > 50_000
    # A sign-off's items (issue 21): the requirements as gtp check evaluates them, ...
    assert "min_margin" in texts["requirements"] and "yes" in texts["requirements"]
    # ... the digraph with its 7 weighted edges, the worst case's witness, the eigenvalue
    # motion across the box, every feasible pair side by side, version, hash and date, ...
    assert len(digraph[0]["x"]) == 5 and arrows == 7
    assert witness[0]["name"].startswith("Δθ_i of the worst case") and len(witness[0]["x"]) == 5
    assert {t["name"] for t in motion} >= {"0 → witness", "nominal (Δθ = 0)"}
    assert "0 (chosen)" in texts["pairs"] and "\n1\t" in texts["pairs"]
    assert re.search(r"gtp \d+\.\d+\.\d+ · design hash [0-9a-f]{16}", texts["meta"])
    assert re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC", texts["meta"])
    # ... the most sensitive agent's panel first, and the gap panel beside the margin curve.
    # The paper's largest |d Re lambda_k / d theta_i| per agent: 0.82, 0.32, 0.30, 0.04, 0.
    panels = [t for t in titles if t.startswith("agent ")]
    assert panels == ["agent 0", "agent 3", "agent 1", "agent 2", "agent 4"]
    assert curve["gap"]["name"] == "gap α_upper / α"


@pytest.fixture
def jobs_client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1))) as c:
        yield c


@pytest.mark.slow
def test_job_report_route(jobs_client: TestClient, tmp_path: Path) -> None:
    design = json.loads(short_paper(tmp_path).read_text())
    design["name"], design["simulation"]["t_sim"] = "short paper run", 1.0
    job = jobs_client.post("/v1/jobs", json={"designs": [design], "tasks": ["analyze"]}).json()
    deadline = time.monotonic() + 120
    while jobs_client.get(f"/v1/jobs/{job['id']}").json()["status"] != "succeeded":
        assert time.monotonic() < deadline
        time.sleep(0.1)
    url = f"/v1/jobs/{job['id']}/results/0/report.html"
    page = jobs_client.get(url)
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "gtp report: short paper run" in page.text and "Plotly.newPlot" in page.text
    assert jobs_client.get(url).text == page.text  # rendered once, then served from disk
    assert jobs_client.get(f"/v1/jobs/{job['id']}/results/1/report.html").status_code == 404
    assert jobs_client.get("/v1/jobs/nope/results/0/report.html").status_code == 404
