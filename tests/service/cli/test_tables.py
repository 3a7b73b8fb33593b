"""`--format table` of margins and simulate: the numbers of the JSON, one row per agent or
controller."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gtp.service.cli.main import main
from tests.helpers import PAPER_JSON


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(list(argv)) == 0
    return capsys.readouterr().out


@pytest.mark.slow  # two margins runs (IPOPT multi-start + SDP)
def test_margins_table(capsys: pytest.CaptureFixture[str]) -> None:
    doc = json.loads(_run(capsys, "margins", str(PAPER_JSON)))
    lines = _run(capsys, "margins", str(PAPER_JSON), "--format", "table").splitlines()
    assert lines[0] == f"pair 0, bound eps = {doc['bound']} rad"
    assert f"alpha = {doc['worst_case']['alpha']:.6g} 1/s" in lines[1]
    assert f"eps* = {doc['margin']['bound']:.6g} rad attained" in lines[3]
    rows = lines[5:]
    assert len(rows) == 5 and rows[0].endswith("<- most sensitive")
    assert [float(r.split()[2]) for r in rows] == pytest.approx(
        [s[0] for s in doc["sensitivity"]], rel=1e-5, abs=1e-12)


def test_simulate_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = json.loads(PAPER_JSON.read_text())
    design["simulation"] = {"t_sim": 1.0, "controllers": ["dob", "fixed"]}
    path = tmp_path / "short.json"
    path.write_text(json.dumps(design))
    doc = json.loads(_run(capsys, "simulate", str(path)))
    lines = _run(capsys, "simulate", str(path), "--format", "table").splitlines()
    assert lines[1].split()[:3] == ["controller", "rel.", "effort"]
    rows = {line.split()[0]: line.split() for line in lines[2:4]}
    assert set(rows) == {"dob", "fixed"}
    assert float(rows["dob"][3]) == pytest.approx(doc["controllers"]["dob"]["max_error"], rel=1e-3)
    assert rows["dob"][-1] == ("yes" if doc["controllers"]["dob"]["kept"] else "NO")
