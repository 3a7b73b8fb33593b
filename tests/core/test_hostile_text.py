"""Hostile text (issue 22, findings 2 and 7): control characters refused in every string field
(exit 2 / 422 naming the field), every JUnit and markdown report of `gtp check` parsed back
whatever the names, files and echoed keys hold, and echoed user text cut short."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from markdown_it import MarkdownIt

from gtp.service.cli.main import main
from gtp.service.http.app import create_app
from gtp.service.settings import Settings

PAPER: dict[str, Any] = json.loads((Path(__file__).parents[2] / "examples" /
                                    "paper.json").read_text())
CYCLE3 = {"graph": {"laplacian": [[1, -1, 0], [0, 1, -1], [-1, 0, 1]]}}
REQUIRE = {"requirements": {"min_feasible_pairs": 1}}

# Names a design may have (printable): each must survive JUnit and markdown intact.
NAMES = ["plain", 'quote " and \' apostrophe', "<script>alert(1)</script>", "a & b; &amp;",
         "]]> end of CDATA", "pipe | in | a | table", "back`tick` and ``two``", "tab\there",
         "new\nline", "émoji 🚀 and RTL \u202e txet", "*bold* _it_ [link](x) # h", "x" * 200,
         "\\ backslash \\|", "`", "non-character \ufffe"]
# Strings no string field accepts: C0 controls (but tab and newline) and lone surrogates.
CONTROLS = ["\x07\x01\x1b", "\x00", "bell\x07", "cr\r", "vt\x0b", "esc\x1b[31m", "\ud800",
            "low \udfff"]


def _json(doc: Any) -> str:
    return json.dumps(doc)  # ensure_ascii: a lone surrogate travels as \ud800, as over HTTP


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    db = tmp_path_factory.mktemp("text") / "jobs.sqlite3"
    return TestClient(create_app(Settings(db=str(db), workers=1)))


def _code_point(text: str) -> str:
    bad = next(c for c in text if (ord(c) < 0x20 and c not in "\t\n") or 0xD800 <= ord(c) <= 0xDFFF)
    return f"U+{ord(bad):04X}"


@pytest.mark.parametrize("name", CONTROLS, ids=[repr(c) for c in CONTROLS])
def test_control_characters_are_refused_in_the_cli(name: str, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "d.json"
    path.write_text(_json({**CYCLE3, "name": name}))
    assert main(["check", str(path), "--junit", str(tmp_path / "r.xml")]) == 2
    err = capsys.readouterr().err
    assert f"name: contains the control character {_code_point(name)} at position " in err
    assert err.count("\n") == 1
    ET.parse(tmp_path / "r.xml")  # the refusal itself is well-formed JUnit


@pytest.mark.parametrize("name", CONTROLS, ids=[repr(c) for c in CONTROLS])
def test_control_characters_are_refused_over_http(name: str, client: TestClient) -> None:
    body = _json({**CYCLE3, "name": name})
    r = client.post("/v1/spectrum", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["detail"].startswith(f"name: contains the control character "
                                         f"{_code_point(name)}")
    job = client.post("/v1/jobs", content=_json({"designs": [CYCLE3], "tasks": [name]}),
                      headers={"content-type": "application/json"})
    assert job.status_code == 422 and job.json()["detail"].startswith("tasks[0]: contains the")


def _markdown_rows(text: str) -> list[list[str]]:
    """The summary's table as rows of cell texts (markdown-it, GFM tables)."""
    tokens = MarkdownIt("commonmark").enable("table").parse(text)
    rows: list[list[str]] = []
    for k, token in enumerate(tokens):
        if token.type == "tr_open":
            rows.append([])
        elif token.type in ("th_open", "td_open"):  # its inline token: text and code spans
            rows[-1].append("".join(c.content for c in tokens[k + 1].children or []))
    return rows


def _check_reports(tmp_path: Path, files: list[Path]) -> tuple[ET.Element, list[list[str]], str]:
    junit, md = tmp_path / "r.xml", tmp_path / "r.md"
    main(["check", *map(str, files), "--junit", str(junit), "--markdown", str(md)])
    summary = md.read_text(encoding="utf-8")
    return ET.parse(junit).getroot(), _markdown_rows(summary), summary


def test_junit_and_markdown_parse_back_for_every_hostile_name(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    files = []
    for k, name in enumerate(NAMES):
        files.append(tmp_path / f"d{k}.json")
        files[-1].write_text(json.dumps({**CYCLE3, **REQUIRE, "name": name}))
    root, rows, _ = _check_reports(tmp_path, files)
    capsys.readouterr()
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == [n.replace("\ufffe", "\\ufffe") for n in NAMES]
    assert rows[0] == ["Design", "Requirement", "Measured", "Required", "Result"]
    assert [r[0] for r in rows[1:]] == [str(f) for f in files]  # one row each, 5 cells
    assert all(len(r) == 5 for r in rows)


@pytest.mark.parametrize("file_name", ["a|b.json", "back`tick.json", "bell\x07.json",
                                       "<b>bold<b>.json", "esc\x1b[31m.json"])
def test_file_names_and_echoed_keys_cannot_break_the_reports(
        file_name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good, bad = tmp_path / file_name, tmp_path / f"bad {file_name}"
    good.write_text(json.dumps({**CYCLE3, **REQUIRE}))
    bad.write_text(json.dumps({**CYCLE3, "\x07<key>|`": 1}))  # echoed in the error
    root, rows, summary = _check_reports(tmp_path, [good, bad])
    capsys.readouterr()
    assert [c.get("classname") for c in root.iter("testcase")] == \
        [str(p).replace("\x07", "\\x07").replace("\x1b", "\\x1b") for p in (good, bad)]
    error = root.find("testsuite/testcase/error")
    assert error is not None and "\\x07<key>|`: unknown key" in error.get("message", "")
    assert len(rows) == 3 and all(len(r) == 5 for r in rows)
    html = MarkdownIt("commonmark").enable("table").render(summary)
    assert "<b>" not in html and "<key>" not in html  # shown as text, never as markup
    assert "\x07" not in summary and "\x1b" not in summary


def test_an_unknown_key_of_2_mb_is_echoed_cut_short(client: TestClient, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    key = "k" * 2_000_000
    r = client.post("/v1/spectrum", json={**CYCLE3, key: 1})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert len(detail) < 300 and detail.startswith("k" * 80 + "... (2000000 characters): ")
    path = tmp_path / "d.json"
    path.write_text(json.dumps({**CYCLE3, key: 1}))
    assert main(["spectrum", str(path)]) == 2
    assert len(capsys.readouterr().err) < 300 + len(str(path))


def test_unknown_tasks_and_options_are_echoed_cut_short(client: TestClient) -> None:
    long = "t" * 10_000
    r = client.post("/v1/jobs", json={"designs": [CYCLE3], "tasks": [long]})
    assert r.status_code == 422 and len(r.json()["detail"]) < 300
    r = client.post("/v1/jobs", json={"designs": [CYCLE3], "tasks": ["spectrum"],
                                      "options": {"spectrum": {long: 1}}})
    assert r.status_code == 422 and len(r.json()["detail"]) < 300
