"""What compiled solvers print goes into the result's reason, never to the terminal (issue 22,
finding 6: `gtp design` on extreme synthesis blocks printed 48-240 CasADi `NaN detected` lines)."""

from __future__ import annotations

import ctypes
import json
import os
from pathlib import Path
from typing import Any

import pytest

import gtp.solvers.synthesis as synthesis
from gtp.service.cli.main import main
from gtp.solvers.native import captured_native_output, summary
from tests.helpers import PAPER_JSON

NAN = "NaN detected for output g, at (row 3, col 0)."


def test_native_writes_are_captured_not_shown(capfd: pytest.CaptureFixture[str]) -> None:
    with captured_native_output() as printed:
        os.write(2, b"from C++ std::cerr\n")
        ctypes.CDLL(None).printf(b"from C printf (buffered)\n")
        os.write(1, b"\n")
    assert printed == ["from C++ std::cerr", "from C printf (buffered)"]
    assert capfd.readouterr() == ("", "")
    assert summary(printed) == "; the solver printed 2 line(s), e.g. 'from C++ std::cerr'"
    assert summary([]) == ""


@pytest.mark.slow  # 7 s CPU
def test_design_reports_the_solver_messages_in_its_reason(
        tmp_path: Path, capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every IPOPT run of the synthesis prints CasADi's warning (as CasADi does from C++): the
    JSON's reason counts and quotes it, stderr stays empty."""
    solve = synthesis._solve

    def noisy(*args: Any) -> Any:
        os.write(2, (NAN + "\n").encode())
        return solve(*args)

    monkeypatch.setattr(synthesis, "_solve", noisy)
    doc = json.loads(PAPER_JSON.read_text())
    doc["synthesis"] = {"starts": 1, "seed": 0}
    path = tmp_path / "d.json"
    path.write_text(json.dumps(doc))
    assert main(["design", str(path)]) == 0
    out, err = capfd.readouterr()
    assert err == ""
    result = json.loads(out)
    assert f"line(s), e.g. {NAN!r}" in result["reason"]
