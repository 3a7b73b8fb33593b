"""`gtp analyze --plots DIR`: the paper's figures as PNG files, and the data behind Fig. 9."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gtp.analysis.metrics import gain_matrices
from gtp.core.loading import validate_design
from gtp.core.tasks.context import DesignContext
from gtp.core.tasks.simulate import run_simulation
from gtp.service.cli.main import main
from tests.helpers import PAPER_JSON

FIGURES = ["fig02_05_spectrum.png", "fig05_reference_patterns.png", "fig07_agent0_pattern.png",
           "fig08_agent0_components.png", "fig09_agent0_gain_matrix.png",
           "fig10_theta_effort.png", "fig11_eigen_migration.png"]


def _short(tmp_path: Path) -> str:
    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 3.0, "dt": 1e-3}
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    return str(path)


@pytest.mark.slow
def test_analyze_writes_every_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "out" / "plots"
    assert main(["analyze", _short(tmp_path), "--plots", str(out_dir)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["plots"] == FIGURES
    for name in FIGURES:
        data = (out_dir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert set(doc) >= {"spectrum", "simulate", "plots"}
    assert "series" not in doc["simulate"]


def test_plots_directory_that_cannot_be_created(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["analyze", _short(tmp_path), "--plots", str(blocker / "sub")]) == 2
    assert "--plots" in capsys.readouterr().err


def test_agent0_gain_matrix_series() -> None:
    """Fig. 9's data: A_0(theta_0(t)) for DOB; for MRAC A_0(theta_u(t)) + dK_p (dK_p(0) = 0)."""
    from gtp.figures.paper import agent0_gain_matrix

    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 0.5, "dt": 1e-3, "controllers": ["dob", "mrac"]}
    run = run_simulation(DesignContext(validate_design(doc)), 5)
    dob = agent0_gain_matrix(run, "dob")
    theta = run.trajectory.states[run.trajectory.layout.slices[("dob", "theta")]][0]
    mu = complex(run.params.mu_re, run.params.mu_im)
    expected = gain_matrices(theta[:, None], mu, np.full((6, 1), 1.5), run.params.axis, 3)[:, 0]
    assert np.allclose(dob, expected)
    mrac = agent0_gain_matrix(run, "mrac")
    theta_u0 = run.params.theta0[0] + run.disturbance(np.array([0.0]))[0, 0] / 10.0
    assert np.allclose(mrac[0], gain_matrices(np.array([theta_u0]), mu, np.array([1.5]),
                                              run.params.axis, 3)[0])
    assert not np.allclose(mrac[-1], gain_matrices(np.array([theta_u0]), mu, np.array([1.5]),
                                                   run.params.axis, 3)[0], atol=1e-6)


def _labels(ax: Any) -> list[str]:
    return [str(line.get_label()) for line in ax.get_lines()]


@pytest.mark.slow  # 1.4 s CPU
def test_figures_draw_every_series() -> None:
    """The spectrum draws the whole hull (chosen pair, mirror, each rejected edge); every
    controller has its line in every overlay and error panel, MRAC its own effort panel."""
    from gtp.figures.paper import build_figures

    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 0.5, "dt": 1e-3}
    ctx = DesignContext(validate_design(doc))
    figures = build_figures(ctx, run_simulation(ctx, 20))
    assert list(figures) == FIGURES
    hull = _labels(figures["fig02_05_spectrum.png"].axes[0])
    assert "chosen pair 0: $(\\mu_a, \\mu_b)$" in hull and "mirror (pair 1)" in hull
    assert [label for label in hull if label.startswith("rejected edge")] == [
        "rejected edge 1: touches the origin", "rejected edge 2: touches the origin"]
    controllers = ["DOB", "ISC", "MRAC", "fixed gains"]
    pattern = figures["fig07_agent0_pattern.png"].axes
    for k, name in enumerate(controllers):
        # The reference beneath, the controller above it (a DOB on the reference stays seen).
        assert _labels(pattern[k]) == ["reference", name]
        ref, own = pattern[k].get_lines()
        assert own.get_zorder() > ref.get_zorder() and (own.get_alpha() or 1.0) < 1
        assert _labels(pattern[len(controllers) + k]) == [name]  # its error below
    # Shared limits: every overlay shows the same window.
    assert len({ax.get_xlim() for ax in pattern[:len(controllers)]}) == 1
    components = figures["fig08_agent0_components.png"].axes
    assert set(_labels(components[0])) == {*controllers, "reference"}
    # The difference column on a log axis, every system in its own dash (as in the legend).
    from gtp.figures.style import style

    for ax in components[1::2]:
        assert ax.get_yscale() == "log"
        fixed = next(line for line in ax.get_lines() if line.get_label() == "fixed gains")
        assert fixed.get_linestyle() != "-"
        assert fixed.get_color() == style("fixed").color
    effort = figures["fig10_theta_effort.png"].axes
    assert _labels(effort[2]) == ["DOB", "ISC"] and _labels(effort[3]) == ["MRAC"]
    migration_figure = figures["fig11_eigen_migration.png"]
    migration = migration_figure.axes
    assert [ax.get_lines()[0].get_color() for ax in migration] == [
        style(s).color for s in ("dob", "isc", "dob", "isc")]
    # One legend for the figure, and the times marked along every path.
    assert len(migration_figure.legends) == 1 and all(ax.get_legend() is None
                                                      for ax in migration)
    legend = [t.get_text() for t in migration_figure.legends[0].get_texts()]
    assert legend[:2] == ["DOB", "ISC"] and "t = 0.1, 1, 10, ... s" in legend
    assert all("0.1 s" in [t.get_text() for t in ax.texts] for ax in migration)
    for fig in figures.values():  # units on every labelled axis
        for ax in fig.axes:
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert not label or label.endswith(")"), label


def test_plot_draws_the_pattern_plane_with_mathtext_labels() -> None:
    """SimulationResult.plot() draws the paths in the pattern plane (xi, eta), not x-y; every
    plot() labels its axes in mathtext with units, and its legends sit below the data."""
    import gtp
    from gtp.analysis.rotation import pattern_plane

    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"] = {"t_sim": 0.5, "dt": 1e-3, "controllers": ["dob", "fixed"]}
    sim = gtp.simulate(doc, series=10)
    fig = sim.plot()
    paths = fig.axes[0]
    basis = pattern_plane(np.asarray(sim.info.axis), 3)
    first = paths.get_lines()[0]
    assert first.get_label() == "DOB"
    assert sim.series is not None
    np.testing.assert_allclose(np.c_[first.get_xdata(), first.get_ydata()],
                               sim.series["dob"][:, 0, :] @ basis.T)
    assert (paths.get_xlabel(), paths.get_ylabel()) == (r"$\xi$ (m)", r"$\eta$ (m)")
    spectrum = gtp.spectrum(doc).plot().axes[0]
    assert spectrum.get_xlabel() == r"$\mathrm{Re}\,\mu$ (1/s)"
    hull_legend = spectrum.get_legend()
    assert hull_legend is not None
    assert any(r"$\theta_f$" in t.get_text() for t in hull_legend.get_texts())
    for ax in (paths, spectrum, fig.axes[1]):
        legend = ax.get_legend()
        assert legend is not None and legend.get_bbox_to_anchor().y1 < ax.bbox.y0 + 1
