"""`gtp check`: exit codes on passing, failing and broken designs; JUnit XML with the right
failures (measured and required values), markdown summary."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gtp.service.cli.main import main
from tests.helpers import PAPER_JSON, PAPER_L, ROOT

FRAGILE_JSON = ROOT / "examples" / "fragile.json"
CYCLE3 = {"graph": {"laplacian": [[1, -1, 0], [0, 1, -1], [-1, 0, 1]]}}  # no feasible pair
PAPER = {"graph": {"laplacian": PAPER_L.tolist()}}  # two feasible pairs


def _write(tmp_path: Path, name: str, doc: dict[str, Any] | str) -> str:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return str(path)


def _check(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict[str, Any], str]:
    code = main(["check", *argv])
    out, err = capsys.readouterr()
    return code, json.loads(out), err


def _cases(junit: Path) -> dict[tuple[str, str], ET.Element]:
    root = ET.parse(junit).getroot()
    assert root.tag == "testsuites"
    return {(c.get("classname", ""), c.get("name", "")): c for c in root.iter("testcase")}


def test_passing_design_exits_0(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = _write(tmp_path, "paper.json",
                    {**PAPER, "requirements": {"min_feasible_pairs": 2}})
    junit = tmp_path / "report.xml"
    code, doc, err = _check(capsys, design, "--junit", str(junit))
    assert code == 0 and err == ""
    assert doc["passed"] is True
    [check] = doc["designs"][0]["checks"]
    assert check == {"requirement": "min_feasible_pairs", "passed": True, "measured": 2,
                     "required": 2, "detail": check["detail"]}
    case = _cases(junit)[(design, "min_feasible_pairs")]
    assert list(case) == []  # no failure, error or skipped child


def test_failing_design_exits_1_with_numbers(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    design = _write(tmp_path, "cycle3.json", {**CYCLE3, "requirements": {
        "min_feasible_pairs": 1, "min_margin": 1e-3, "controllers_keep_formation": ["dob"]}})
    junit, md = tmp_path / "out" / "report.xml", tmp_path / "out" / "summary.md"
    code, doc, err = _check(capsys, design, "--junit", str(junit), "--markdown", str(md))
    assert code == 1
    checks = {c["requirement"]: c for c in doc["designs"][0]["checks"]}
    assert set(checks) == {"min_feasible_pairs", "min_margin", "controllers_keep_formation[dob]"}
    assert not any(c["passed"] for c in checks.values())
    assert (checks["min_feasible_pairs"]["measured"], checks["min_feasible_pairs"]["required"]) \
        == (0, 1)
    # Without a feasible pair there is no margin to measure: a failure that says why.
    assert checks["min_margin"]["measured"] is None
    assert "not available" in checks["min_margin"]["detail"]
    lines = err.splitlines()
    assert len(lines) == 3 and all(line.startswith(f"FAIL {design}: ") for line in lines)
    assert "measured 0 feasible pair(s), required >= 1" in lines[0]

    root = ET.parse(junit).getroot()
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("3", "3", "0")
    failure = _cases(junit)[(design, "min_feasible_pairs")].find("failure")
    assert failure is not None and failure.get("type") == "RequirementNotMet"
    assert "measured 0 feasible pair(s), required >= 1" in failure.get("message", "")
    assert "measured: 0 feasible pair(s)" in (failure.text or "")
    summary = md.read_text()
    assert summary.startswith("### ❌ gtp check: 3 of 3 requirement(s) failed")
    assert "| min_feasible_pairs | 0 feasible pair(s) | >= 1 | ❌ **fail** |" in summary


BROKEN: list[tuple[str, str, str]] = [
    ("missing file", "", "no such file"),
    ("not JSON or YAML", "{graph: [", "neither valid JSON"),
    ("bad graph", json.dumps({"graph": {"laplacian": [[1, -1], [0, 0, 1]]}}), "graph.laplacian"),
    ("bad requirement", json.dumps({**PAPER, "requirements": {"min_margin": -1}}),
     "requirements.min_margin"),
    ("unknown controller",
     json.dumps({**PAPER, "requirements": {"controllers_keep_formation": ["pid"]}}),
     "requirements.controllers_keep_formation"),
]


@pytest.mark.parametrize(("label", "text", "expect"), BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_design_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], label: str,
                               text: str, expect: str) -> None:
    design = str(tmp_path / "absent.json") if label == "missing file" else \
        _write(tmp_path, "broken.json", text)
    junit = tmp_path / "report.xml"
    code, doc, err = _check(capsys, design, "--junit", str(junit))
    assert code == 2
    assert err.startswith("error: ") and expect in err and "Traceback" not in err
    assert doc["designs"][0]["error"] is not None
    error = _cases(junit)[(design, "design")].find("error")
    assert error is not None and expect in error.get("message", "")


def test_every_file_is_checked_and_invalid_wins(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    good = _write(tmp_path, "good.json", {**PAPER, "requirements": {"min_feasible_pairs": 1}})
    failing = _write(tmp_path, "failing.json", {**CYCLE3, "requirements": {
        "min_feasible_pairs": 1}})
    broken = _write(tmp_path, "broken.json", {"graph": {}})
    junit = tmp_path / "r.xml"
    code, doc, err = _check(capsys, good, failing, broken, "--junit", str(junit))
    assert code == 2
    assert [d["passed"] for d in doc["designs"]] == [True, False, False]
    assert doc["summary"] == {"designs": 3, "checks": 2, "failed": 1, "errors": 1}
    assert f"FAIL {failing}: " in err and f"error: {broken}" in err
    suites = ET.parse(junit).getroot().findall("testsuite")
    assert [s.get("name") for s in suites] == [good, failing, broken]
    assert [s.get("failures") for s in suites] == ["0", "1", "0"]
    assert [s.get("errors") for s in suites] == ["0", "0", "1"]


def test_design_without_requirements(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = _write(tmp_path, "plain.json", PAPER)
    junit = tmp_path / "r.xml"
    code, doc, _ = _check(capsys, design, "--junit", str(junit))
    assert code == 0 and doc["designs"][0]["checks"] == []
    skipped = _cases(junit)[(design, "requirements")].find("skipped")
    assert skipped is not None and "no requirements" in skipped.get("message", "")


def test_unwritable_report_is_invalid_input(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    design = _write(tmp_path, "plain.json", PAPER)
    blocker = tmp_path / "file"
    blocker.write_text("")
    code = main(["check", design, "--junit", str(blocker / "r.xml")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: --junit: cannot write")


def test_requires_a_file(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["check"])
    assert exc.value.code == 2 and capsys.readouterr().err.startswith("error: ")


@pytest.mark.slow
def test_paper_passes_and_fragile_loses_its_margin(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """The examples/ pair a CI pipeline runs: the paper design holds (margin ~7.4e-4 rad >= 5e-4,
    DOB keeps the formation); fragile.json asks for 1e-3 rad and for fixed gains to keep it."""
    junit, md = tmp_path / "report.xml", tmp_path / "summary.md"
    code, doc, err = _check(capsys, str(PAPER_JSON), str(FRAGILE_JSON), "--junit", str(junit),
                            "--markdown", str(md))
    assert code == 1
    paper, fragile = ({c["requirement"]: c for c in d["checks"]} for d in doc["designs"])
    assert all(c["passed"] for c in paper.values()) and len(paper) == 3
    assert paper["min_margin"]["measured"] == pytest.approx(7.4e-4, rel=0.02)
    assert fragile["min_margin"]["measured"] == pytest.approx(paper["min_margin"]["measured"])
    assert not fragile["min_margin"]["passed"] and fragile["min_margin"]["required"] == 1e-3
    assert fragile["controllers_keep_formation[dob]"]["passed"]
    kept = fragile["controllers_keep_formation[fixed]"]
    assert not kept["passed"] and kept["required"] == pytest.approx([1 / 1.1, 1.1])
    assert max(kept["measured"]) > 1.1  # fixed gains: the pattern grows out of the band

    cases = _cases(junit)
    for name in ("min_margin", "controllers_keep_formation[fixed]"):
        failure = cases[(str(FRAGILE_JSON), name)].find("failure")
        assert failure is not None
        assert "measured" in (failure.text or "") and "required" in (failure.text or "")
    assert "eps* = 0.000736" in (cases[(str(FRAGILE_JSON), "min_margin")].find("failure")
                                 .get("message", ""))  # type: ignore[union-attr]
    assert all(list(cases[(str(PAPER_JSON), n)]) == [] for n in paper)
    assert err.count("FAIL ") == 2
    assert "2 of 7 requirement(s) failed" in md.read_text()


def _ci_commands(doc: Any) -> list[str]:
    """Every shell line of a CI file that runs `gtp check`."""
    if isinstance(doc, dict):
        return [c for v in doc.values() for c in _ci_commands(v)]
    if isinstance(doc, list):
        return [c for v in doc for c in _ci_commands(v)]
    return [doc] if isinstance(doc, str) and "gtp check $GTP_DESIGNS" in doc else []


@pytest.mark.parametrize("name", ["github-actions.yml", "gitlab-ci.yml"])
def test_ci_examples_run_gtp_check_on_the_examples(name: str) -> None:
    import shlex

    import yaml

    from gtp.service.cli.main import build_parser

    doc = yaml.safe_load((ROOT / "examples" / "ci" / name).read_text())
    designs = doc.get("env", doc.get("variables"))["GTP_DESIGNS"]
    assert sorted(p.name for p in ROOT.glob(designs)) == ["fragile.json", "paper.json"]
    commands = _ci_commands(doc)
    assert len(commands) == 2  # via pip and via the container
    for command in commands:
        argv = shlex.split(command[command.index("gtp check"):].replace("$GTP_DESIGNS", designs))
        args = build_parser().parse_args(argv[1:])
        assert (args.junit, args.markdown) == ("gtp-report.xml", "gtp-summary.md")
    if name == "gitlab-ci.yml":
        assert doc[".gtp-check"]["artifacts"]["reports"]["junit"] == "gtp-report.xml"
        assert doc[".gtp-check"]["artifacts"]["when"] == "always"


def test_controller_not_applicable_fails_with_the_reason() -> None:
    from gtp.core.requirements import _kept
    from gtp.core.schemas.simulation import NotApplicableOut

    check = _kept("mrac", NotApplicableOut(reason="A_ref_2 is not Hurwitz"),
                  [1 / 1.1, 1.1], "within band", "t_sim = 100 s")
    assert not check.passed and check.measured is None
    assert "not applicable: A_ref_2 is not Hurwitz" in check.detail


def test_a_named_design_names_its_junit_suite(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    design = _write(tmp_path, "named.json", {**PAPER, "name": "paper, 5 agents",
                                             "requirements": {"min_feasible_pairs": 1}})
    junit = tmp_path / "report.xml"
    code, doc, _ = _check(capsys, design, "--junit", str(junit))
    assert code == 0 and doc["designs"][0]["name"] == "paper, 5 agents"
    [suite] = ET.parse(junit).getroot().findall("testsuite")
    assert suite.get("name") == "paper, 5 agents"
    assert [(p.get("name"), p.get("value")) for p in suite.iter("property")] == [("file", design)]
    assert _cases(junit)[(design, "min_feasible_pairs")] is not None


def test_hold_and_keep_are_judged_apart_with_the_shortfall(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One simulation for both requirements; DOB holds the pattern (drift far under
    ln(1.1)/100), fixed gains drift (and say how many times the limit); the keep check of fixed
    gains says how far outside the band it ended."""
    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 20.0, "dt": 2e-3, "controllers": ["dob"]}
    doc["requirements"] = {"controllers_keep_formation": ["fixed"],
                           "controllers_hold_formation": ["dob", "fixed"]}
    code, out, err = _check(capsys, _write(tmp_path, "hold.json", doc))
    assert code == 1
    checks = {c["requirement"]: c for c in out["designs"][0]["checks"]}
    assert list(checks) == ["controllers_keep_formation[fixed]",
                            "controllers_hold_formation[dob]", "controllers_hold_formation[fixed]"]
    dob = checks["controllers_hold_formation[dob]"]
    fixed = checks["controllers_hold_formation[fixed]"]
    limit = pytest.approx(np.log(1.1) / 100.0)
    assert dob["passed"] and dob["measured"] < 1e-5 and dob["required"] == limit
    assert not fixed["passed"] and fixed["measured"] > 5e-3
    assert f"{fixed['measured'] / fixed['required']:.4g}x the limit" in fixed["detail"]
    assert "beyond the band" in checks["controllers_keep_formation[fixed]"]["detail"]
    assert err.count("FAIL ") == 2


@pytest.mark.slow  # 3 s CPU
def test_guaranteed_margin_gates_beside_the_attained_one(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    """The paper's design: attained eps* ~7.4e-4 >= 5e-4 holds; the certified margin (below
    the attained one) fails a 7.3e-4 requirement; both details name what binds at eps*."""
    design = _write(tmp_path, "paper.json", {**PAPER, "requirements": {
        "min_margin": 5e-4, "min_guaranteed_margin": 7.3e-4}})
    code, doc, err = _check(capsys, design)
    assert code == 1
    checks = {c["requirement"]: c for c in doc["designs"][0]["checks"]}
    attained, guaranteed = checks["min_margin"], checks["min_guaranteed_margin"]
    assert attained["passed"] and not guaranteed["passed"]
    assert guaranteed["measured"] < attained["measured"]
    assert guaranteed["required"] == 7.3e-4
    for check in (attained, guaranteed):
        assert "binds: growth of mode b" in check["detail"] or \
            "binds: decay of mode" in check["detail"], check["detail"]
    assert err.count("FAIL ") == 1 and "min_guaranteed_margin" in err
