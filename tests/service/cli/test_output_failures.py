"""Every output that cannot be written is exit 2 with one line naming the path and the OS error
(figures, stdout, files); a closed stdout pipe exits quietly (issue 22, finding 5)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gtp.service.cli.main import main
from tests.helpers import PAPER_JSON, ROOT

FIGURE = "fig02_05_spectrum.png"  # the first figure written


def _gtp(*argv: str, stdout: int) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gtp", *argv], stdout=stdout,
                          stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=120, check=False)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("argv", [
    ["spectrum", str(PAPER_JSON)],
    pytest.param(["spectrum", str(PAPER_JSON), "--format", "table"], marks=pytest.mark.slow),
    pytest.param(["check", str(PAPER_JSON)], marks=pytest.mark.slow)])
def test_a_full_stdout_is_exit_2_naming_it(argv: list[str]) -> None:
    with open("/dev/full", "w") as full:
        run = _gtp(*argv, stdout=full.fileno())
    assert run.returncode == 2, run.stderr
    assert run.stderr == "error: <stdout>: cannot write (No space left on device)\n"


def test_a_closed_pipe_exits_quietly() -> None:
    """`gtp spectrum d.json | head -c0`: the reader is gone before gtp writes."""
    read, write = os.pipe()
    os.close(read)
    try:
        run = _gtp("spectrum", str(PAPER_JSON), stdout=write)
    finally:
        os.close(write)
    assert (run.returncode, run.stderr) == (141, "")


def _quick_design(tmp_path: Path) -> Path:
    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 0.5, "controllers": ["dob"]}
    path = tmp_path / "quick.json"
    path.write_text(json.dumps(doc))
    return path


def _plots_fail(tmp_path: Path, plots: Path, capsys: pytest.CaptureFixture[str]) -> str:
    assert main(["analyze", str(_quick_design(tmp_path)), "--plots", str(plots)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1
    return err


@pytest.mark.slow  # 6 s CPU
def test_a_figure_path_that_is_a_directory(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    plots = tmp_path / "plots"
    (plots / FIGURE).mkdir(parents=True)
    err = _plots_fail(tmp_path, plots, capsys)
    assert err == f"error: --plots: cannot write {plots / FIGURE} (Is a directory)\n"


@pytest.mark.slow
@pytest.mark.parametrize(("target", "reason"), [("/dev/full", "No space left on device"),
                                                ("/nonexistent/dir/x.png",
                                                 "No such file or directory")])
def test_a_figure_path_that_is_a_bad_link(tmp_path: Path, target: str, reason: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    if not Path(target).parent.exists() and target == "/dev/full":
        pytest.skip("needs /dev/full")
    plots = tmp_path / "plots"
    plots.mkdir()
    (plots / FIGURE).symlink_to(target)
    err = _plots_fail(tmp_path, plots, capsys)
    assert err == f"error: --plots: cannot write {plots / FIGURE} ({reason})\n"


@pytest.mark.slow
def test_plots_into_proc_self(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = _plots_fail(tmp_path, Path("/proc/self"), capsys)
    assert err.startswith(f"error: --plots: cannot write /proc/self/{FIGURE} (")
