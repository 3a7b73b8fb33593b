"""`--format table` of margins and simulate: the numbers of the JSON, one row per agent or
controller; the job lines of `gtp jobs` and `gtp submit --wait`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gtp.core.schemas.margins import MarginsResponse
from gtp.service.cli import tables
from gtp.service.cli.main import main
from tests.helpers import PAPER_JSON


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(list(argv)) == 0
    return capsys.readouterr().out


@pytest.mark.xdist_group("paper_margins")  # with test_margins_cli_api: one session solve
def test_margins_table(paper_margins: dict[str, Any]) -> None:
    """The table of the session's paper margins (no solve of its own)."""
    doc = paper_margins
    lines = tables.margins(MarginsResponse.model_validate(doc)).splitlines()
    assert lines[0] == f"pair 0, bound eps = {doc['bound']} rad"
    assert f"alpha = {doc['worst_case']['alpha']:.6g} 1/s" in lines[1]
    assert f"eps* = {doc['margin']['bound']:.6g} rad attained" in lines[3]
    assert "normalised eps*/bound" in lines[4] and "binds: " in lines[4]
    assert lines[5].split()[-3:] == ["other", "eps_i*", "(rad)"]
    rows = lines[6:11]
    assert rows[0].endswith("<- most sensitive")
    assert [float(r.split()[2]) for r in rows] == pytest.approx(
        [s[0] for s in doc["sensitivity"]], rel=1e-5, abs=1e-12)
    assert [float(r.split()[5]) for r in rows] == pytest.approx(
        doc["margin"]["per_agent"], rel=1e-3)
    assert lines[11].startswith("  other: the slowest non-critical mode")


@pytest.mark.slow  # 9 s CPU
def test_margins_table_prints_the_sweep(capsys: pytest.CaptureFixture[str]) -> None:
    doc = json.loads(_run(capsys, "margins", str(PAPER_JSON), "--sweep", "1e-3", "1e-2", "2"))
    lines = _run(capsys, "margins", str(PAPER_JSON), "--sweep", "1e-3", "1e-2", "2",
                 "--format", "table").splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith("sweep:"))
    rows = [line.split() for line in lines[start + 1:start + 3]]
    assert [float(r[0]) for r in rows] == pytest.approx([p["bound"] for p in doc["sweep"]],
                                                        rel=1e-3)
    assert [float(r[1]) for r in rows] == pytest.approx([p["alpha"] for p in doc["sweep"]],
                                                        rel=1e-4)
    assert [r[2] for r in rows] == [p["mode"] for p in doc["sweep"]]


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
    for name in ("dob", "fixed"):
        c = doc["controllers"][name]
        assert rows[name][-3] == ("yes" if c["kept"] else "NO")
        assert float(rows[name][-2]) == pytest.approx(c["drift"], rel=1e-2)
        assert rows[name][-1] == ("yes" if c["holds"] else "NO")


def _job(status: str, done: int, cancelled: int, total: int) -> dict[str, Any]:
    return {"id": "f" * 32, "status": status, "tasks": ["spectrum", "margins"],
            "created": "2026-01-02T03:04:05.678+00:00",
            "progress": {"done": done, "cancelled": cancelled, "total": total}}


def test_jobs_table_counts_cancelled_items_apart() -> None:
    """A job cancelled before anything ran is not "12/12 done" (issue 21)."""
    from gtp.service.cli.jobs import table

    page = {"jobs": [_job("cancelled", 0, 12, 12), _job("succeeded", 4, 0, 4)], "offset": 0,
            "total": 5, "next_offset": 2}
    lines = table(page).splitlines()
    assert "0/12 done, 12 cancelled" in lines[1] and "12/12" not in lines[1]
    assert "4/4 done" in lines[2] and "cancelled" not in lines[2]
    assert lines[-1] == "jobs 1-2 of 5, newest first; next page: --offset 2"
    assert table({"jobs": [], "offset": 0, "total": 0}).splitlines()[-1] == "no jobs"
    assert (table({"jobs": [], "offset": 40, "total": 5}).splitlines()[-1]
            == "no jobs from number 41 on (5 in all)")


def test_submit_wait_line_counts_cancelled_items_apart(capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    from gtp.service.cli.submit import show_progress

    show_progress(_job("cancelled", 3, 9, 12)["progress"], "cancelled", None, terminal=False)
    assert capsys.readouterr().err == "job cancelled: 3/12 done, 9 cancelled\n"
    show_progress(_job("running", 3, 0, 12)["progress"], "running", None, terminal=True)
    assert capsys.readouterr().err.endswith("] 3/12 done running")
