"""The Python API (SPEC section 8): the same answers as the CLI, numpy in, typed results out."""

from __future__ import annotations

import doctest
import json
import sys
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest

import gtp
import gtp.api
import gtp.core.design
from gtp.service.cli.main import main
from tests.helpers import PAPER_AXIS, PAPER_JSON, PAPER_L, ROOT, modules_loaded_by, random_design

EXAMPLES = sorted((ROOT / "examples").glob("*.json"))


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, Any, str]:
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, json.loads(out) if out else None, err


@pytest.mark.slow  # 22 s CPU
def test_doctests(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)  # the examples read examples/paper.json as a checkout has it
    result = doctest.testmod(gtp.api, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 10 and result.failed == 0
    moved = doctest.testmod(gtp.core.design, optionflags=doctest.ELLIPSIS)  # load_design's
    assert moved.attempted >= 2 and moved.failed == 0


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_spectrum_equals_the_cli_for_every_example(
    path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, doc, _ = _cli(capsys, "spectrum", str(path))
    assert code == 0 and EXAMPLES
    assert gtp.spectrum(gtp.load_design(path)).to_dict() == doc
    assert gtp.spectrum(str(path)).to_dict() == doc


@pytest.mark.parametrize(("seed", "n", "dimension"), [(0, 4, 3), (1, 7, 2), (2, 12, 3)])
def test_spectrum_of_generated_laplacians_equals_the_cli(
    seed: int, n: int, dimension: Literal[2, 3], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    lap, _ = random_design(seed, n)
    axis = np.random.default_rng(seed).normal(size=3)
    path = tmp_path / "generated.json"
    path.write_text(json.dumps({"graph": {"laplacian": lap.tolist()}, "axis": axis.tolist(),
                                "dimension": dimension}))
    code, doc, _ = _cli(capsys, "spectrum", str(path))
    assert code == 0 and doc["pairs"]
    assert gtp.spectrum(lap, axis=axis, dimension=dimension).to_dict() == doc


@pytest.mark.slow  # two margin runs (IPOPT multi-start + SDP): about 5 s
def test_margins_equal_the_cli_on_the_paper_design(paper_margins_mirror: dict[str, Any]) -> None:
    doc = paper_margins_mirror  # `gtp margins ... --bound 0.02 --pair 1`, solved once per run
    m = gtp.margins(PAPER_JSON, bound=0.02, pair=1)
    assert m.to_dict() == doc
    assert m.worst_case.alpha == doc["worst_case"]["alpha"] and m.pair == 1


def test_simulate_equals_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = json.loads(PAPER_JSON.read_text())
    design["simulation"] = {"t_sim": 0.5, "controllers": ["dob", "mrac"]}
    path = tmp_path / "short.json"
    path.write_text(json.dumps(design))
    code, doc, _ = _cli(capsys, "simulate", str(path), "--series", "5")
    assert code == 0
    sim = gtp.simulate(design, series=5)
    assert sim.to_dict() == doc
    assert sim.series is not None and sim.series["reference"].shape == (6, 5, 3)
    np.testing.assert_array_equal(sim.series["t"], doc["series"]["t"])


def test_a_numpy_laplacian_is_a_design() -> None:
    by_matrix = gtp.spectrum(PAPER_L, axis=PAPER_AXIS)
    by_document = gtp.spectrum({"graph": {"laplacian": PAPER_L.tolist()},
                                "axis": PAPER_AXIS.tolist()})
    assert by_matrix.to_dict() == by_document.to_dict()
    planar = gtp.spectrum(PAPER_L.tolist(), dimension=2)
    assert planar.dimension == 2 and len(planar.pairs) == 2
    with pytest.raises(TypeError, match="bare Laplacian"):
        gtp.spectrum(gtp.load_design(PAPER_JSON), dimension=2)
    with pytest.raises(gtp.InvalidDesign, match=r"^laplacian: must be a square matrix"):
        gtp.spectrum([[1.0, -1.0], [0.0]])
    with pytest.raises(gtp.InvalidDesign, match=r"^graph\.laplacian: row 0 sums to 1"):
        gtp.spectrum(np.eye(3))


def test_typed_results() -> None:
    s = gtp.spectrum(PAPER_L, axis=PAPER_AXIS)
    p = s.pairs[0]
    assert isinstance(p.mu_a, complex) and isinstance(p.theta_f, float)
    assert s.eigenvalues.dtype == np.complex128 and s.eigenvalues.shape == (5,)
    assert p.mu_a == pytest.approx(complex(-2.138940, -1.291887), abs=1e-6)
    assert isinstance(p.omega, np.ndarray) and p.pattern.closed is False
    assert "theta_f=3.0773" in repr(p) and "2 feasible pair(s)" in repr(s)
    assert "<table>" in s._repr_html_() and "3.077295" in s._repr_html_()
    with pytest.raises(AttributeError, match="theta_f"):
        _ = p.theta  # type: ignore[attr-defined]  # mypy sees the declared attributes too


def test_load_design_errors_are_the_cli_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = {"graph": {"laplacian": [[1, -1, 0], [0, 1, -1], [0, 0, 0]]}, "axis": [0, 0, 0],
           "simulation": {"k_p": [1, 2]}}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    code, _, err = _cli(capsys, "spectrum", str(path))
    assert code == 2
    with pytest.raises(gtp.InvalidDesign) as exc:
        gtp.load_design(path)
    assert err == f"error: {exc.value}\n"
    # A missing file: the command says so in one line (exit 2), Python raises what Python
    # users expect (issue 21).
    missing = tmp_path / "missing.json"
    code, _, err = _cli(capsys, "spectrum", str(missing))
    assert code == 2 and err == f"error: {missing}: no such file\n"
    with pytest.raises(FileNotFoundError) as not_found:
        gtp.load_design(missing)
    assert not isinstance(not_found.value, gtp.InvalidDesign)
    assert not_found.value.filename == str(missing)


def test_simulation_entries_change_for_one_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    design = gtp.load_design(PAPER_JSON)
    sim = gtp.simulate(design, t_sim=0.2, controllers=["fixed"], k_p=[5.0] * 5)
    assert sim.info.t_sim == 0.2 and list(sim.controllers) == ["fixed"]
    assert design.document.simulation.t_sim == 100.0  # the design itself is unchanged
    changed = json.loads(PAPER_JSON.read_text())
    changed["simulation"] = {**changed.get("simulation", {}), "t_sim": 0.2, "k_p": [5.0] * 5,
                             "controllers": ["fixed"]}
    path = tmp_path / "changed.json"
    path.write_text(json.dumps(changed))
    code, doc, _ = _cli(capsys, "simulate", str(path))
    assert code == 0 and sim.to_dict() == doc
    with pytest.raises(gtp.InvalidDesign, match=r"simulation\.k_p: needs one value per agent"):
        gtp.simulate(design, t_sim=0.2, k_p=[1.0, 2.0])


def test_check_equals_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = json.loads(PAPER_JSON.read_text())
    design["simulation"] = {"t_sim": 0.5, "controllers": ["dob", "fixed"]}
    design["requirements"] = {"min_feasible_pairs": 3, "controllers_keep_formation": ["dob"]}
    path = tmp_path / "requirements.json"
    path.write_text(json.dumps(design))
    code, doc, _ = _cli(capsys, "check", str(path))
    assert code == 1
    report = gtp.check(path)
    assert report.to_dict() == doc["designs"][0] and not report.passed
    assert [c.passed for c in report.checks] == [False, True]
    assert "1 of 2" in repr(report) and "FAILS" in report._repr_html_()


def test_options_are_checked_like_the_cli() -> None:
    with pytest.raises(gtp.InvalidDesign, match=r"^bound: "):
        gtp.margins(PAPER_JSON, bound=-0.01)
    with pytest.raises(gtp.InvalidDesign, match=r"^series: "):
        gtp.simulate(PAPER_JSON, series=0)


def test_import_gtp_stays_light() -> None:
    loaded, _ = modules_loaded_by("import gtp", ("numpy", "pydantic", "casadi", "fastapi"))
    assert loaded == []
    loaded, out = modules_loaded_by(
        f"import gtp; print(len(gtp.spectrum({str(PAPER_JSON)!r}).pairs))",
        ("casadi", "cvxpy", "fastapi", "matplotlib"),
    )
    assert loaded == [] and out.strip() == "2"


@pytest.mark.slow  # 5 s CPU
def test_analysis_parts_reprs_and_plots() -> None:
    from matplotlib.figure import Figure

    design = json.loads(PAPER_JSON.read_text())
    design["simulation"] = {"t_sim": 0.5, "controllers": ["dob", "fixed"]}
    a = gtp.analyze(design, series=4)
    assert a.to_dict()["margins"] == a.margins.to_dict() and a.margins.pair == 0
    assert a.simulate.series is not None and a.simulate.series["dob"].shape == (5, 5, 3)
    assert "alpha=0.012945" in repr(a) and "dob: kept" in repr(a)
    assert "MarginsResult" in a._repr_html_() and "relative_effort" in a._repr_html_()
    fig = a.spectrum.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 1
    assert np.shape(fig.axes[0].collections[0].get_offsets()) == (5, 2)  # every eigenvalue
    # simulate: paths, metrics (with its twin axis) and ln r_k(t) with the drift lines.
    sim_fig = a.simulate.plot()
    assert [len(f.axes) for f in (a.margins.plot(), sim_fig, a.plot())] == [1, 4, 4]
    drift_ax = sim_fig.axes[2]
    assert drift_ax.get_xlabel() == "t (s)" and "ln r_k" in drift_ax.get_title()
    assert a.simulate.modes is not None and set(a.simulate.modes.log_ratio) == {"dob", "fixed"}


def test_plot_without_matplotlib_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    message = r"^plot\(\) needs matplotlib: pip install 'gtp\[plots\]'$"
    with pytest.raises(ImportError, match=message):
        gtp.spectrum(PAPER_L, axis=PAPER_AXIS).plot()
