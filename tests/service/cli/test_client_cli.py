"""`gtp submit` and `gtp status` against a real server."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gtp.service.cli.main import main
from tests.helpers import PAPER_JSON, Server, free_port, serve, wait_job

# xdist_group: one process for this module, so one server is started.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(180), pytest.mark.xdist_group("cli_server")]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with serve(tmp_path_factory.mktemp("cli") / "jobs.sqlite3") as running:
        yield running


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_submit_prints_the_id_and_status_prints_the_job(server: Server,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "submit", str(PAPER_JSON), "--url", server.url)
    assert code == 0
    job_id = out.strip()
    assert len(job_id) == 32
    with server.client() as client:
        wait_job(client, job_id)
    code, out, _ = _run(capsys, "status", job_id, "--url", server.url)
    doc = json.loads(out)
    assert code == 0 and doc["id"] == job_id and doc["status"] == "succeeded"
    assert doc["results"][0]["result"]["n"] == 5
    code, out, _ = _run(capsys, "status", job_id, "--url", server.url, "--no-results")
    assert json.loads(out)["results"] == []


def test_submit_wait_shows_progress_and_prints_results(server: Server, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"graph": {}}))
    code, out, err = _run(capsys, "submit", str(PAPER_JSON), str(bad), "--wait",
                          "--interval", "0.1", "--url", server.url)
    assert code == 0
    # stderr is not a terminal here: one plain line per change of progress, no bar, no \r.
    lines = err.splitlines()
    assert "\r" not in err and lines[-1] == "job succeeded: 2/2 done"
    assert len(lines) == len(set(lines))
    doc: dict[str, Any] = json.loads(out)
    assert [r["status"] for r in doc["results"]] == ["done", "error"]
    # Designs are labelled with their file names.
    assert [r.get("label") for r in doc["results"]] == ["paper.json", None]
    assert doc["results"][1]["error"].startswith("designs[1] (bad.json): graph")


@pytest.mark.parametrize(("argv", "message"), [
    (["submit", str(PAPER_JSON), "--tasks", "nope"], "server answered 422: tasks: unknown"),
    (["status", "0123"], "server answered 404: job '0123' not found"),
    (["submit", "missing.json"], "missing.json: no such file"),
    (["submit", str(PAPER_JSON), "--tasks", ","], "--tasks: give at least one task"),
])
def test_client_errors_exit_2(server: Server, capsys: pytest.CaptureFixture[str],
                              argv: list[str], message: str) -> None:
    code, out, err = _run(capsys, *argv, "--url", server.url)
    assert code == 2 and out == ""
    assert err.startswith("error: ") and message in err


def test_unreachable_server_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    url = f"http://127.0.0.1:{free_port()}"
    code, _, err = _run(capsys, "status", "abc", "--url", url)
    assert code == 2 and err.startswith(f"error: --url: cannot reach the server at {url}")


def test_jobs_and_cancel(server: Server, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "submit", str(PAPER_JSON), "--tasks", "spectrum,margins",
                        "--url", server.url)
    job_id = out.strip()
    code, out, _ = _run(capsys, "cancel", job_id, "--url", server.url)
    assert code == 0 and json.loads(out)["id"] == job_id
    assert json.loads(out)["status"] in ("cancelled", "succeeded")  # it may have finished first
    code, out, _ = _run(capsys, "jobs", "--url", server.url)
    page = json.loads(out)
    assert code == 0 and page["jobs"][0]["id"] == job_id and page["total"] >= 1
    code, out, _ = _run(capsys, "jobs", "--format", "table", "--limit", "1", "--url", server.url)
    lines = out.splitlines()
    assert lines[0].split() == ["id", "status", "items", "created", "(UTC)", "tasks"]
    assert lines[1].startswith(job_id) and lines[1].endswith("spectrum,margins")
    assert re.fullmatch(r"jobs 1-1 of \d+, newest first(; next page: --offset 1)?", lines[-1])
    code, _, err = _run(capsys, "cancel", "nope", "--url", server.url)
    assert code == 2 and "404" in err


def test_gtp_port_sets_the_default_url(server: Server, monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("GTP_URL", raising=False)
    monkeypatch.setenv("GTP_PORT", server.url.rsplit(":", 1)[1])
    code, out, _ = _run(capsys, "jobs")
    assert code == 0 and "jobs" in json.loads(out)
    monkeypatch.setenv("GTP_URL", server.url)
    monkeypatch.setenv("GTP_PORT", "1")  # GTP_URL wins
    assert _run(capsys, "jobs")[0] == 0
