"""``plot()`` of the Python API's results: matplotlib Figures built from the result alone (no
solver runs here: a margin curve is drawn from the sweep the result carries).

Figures are made with ``matplotlib.figure.Figure`` (no pyplot state, no display needed), so they
work in scripts, servers and notebooks alike (Jupyter shows a returned Figure). matplotlib is
the ``plots`` extra, imported only here and only when a plot is asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gtp.core.results import FIGURES
from gtp.core.schemas.delay import DelayResponse
from gtp.core.schemas.margins import MarginsResponse, SweepPointOut
from gtp.core.schemas.simulation import AnalyzeResponse, ControllerOut, SimulateResponse
from gtp.core.schemas.spectrum import SpectrumResponse
from gtp.core.schemas.synthesis import DesignResponse
from gtp.figures.style import system_color

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from gtp.core.design import Design



def new_figure(columns: int = 1, width: float = 5.5) -> tuple[Figure, list[Axes]]:
    """A Figure with ``columns`` side-by-side axes; a one-line ImportError without matplotlib."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError("plot() needs matplotlib: pip install 'gtp[plots]'") from None
    fig = Figure(figsize=(width * columns, 4.2), layout="constrained")
    axes = fig.subplots(1, columns, squeeze=False)[0]
    return fig, list(axes)


def _spectrum(ax: Axes, s: SpectrumResponse) -> None:
    mu = s.eigenvalues
    for r in s.rejected:
        ax.plot([r.mu_a.real, r.mu_b.real], [r.mu_a.imag, r.mu_b.imag], color="grey",
                linestyle=":", linewidth=1)
    for p in s.pairs:
        ax.plot([p.mu_a.real, p.mu_b.real], [p.mu_a.imag, p.mu_b.imag], linewidth=2,
                label=f"pair {p.index}: theta_f = {p.theta_f:.4f}, g_f = {p.g_f:.4f}")
    ax.scatter(mu.real, mu.imag, color="tab:blue", zorder=3, label="eigenvalues of -L")
    ax.axhline(0, color="grey", linewidth=0.5)
    ax.axvline(0, color="grey", linewidth=0.5)
    ax.set(xlabel="Re mu (1/s)", ylabel="Im mu (1/s)",
           title=f"Spectrum of -L ({len(s.pairs)} feasible pair(s); dotted: rejected)")
    ax.legend(loc="best", fontsize=7)


def _sensitivity(ax: Axes, m: MarginsResponse) -> None:
    rates = m.sensitivity  # (n, 2)
    agents = np.arange(rates.shape[0])
    ax.bar(agents - 0.2, rates[:, 0], width=0.4, label="mode a")
    ax.bar(agents + 0.2, rates[:, 1], width=0.4, label="mode b")
    ax.axhline(0, color="grey", linewidth=0.5)
    ax.set(xlabel="agent", ylabel="d Re(lambda_k) / d theta_i (1/s/rad)", xticks=agents,
           title=f"Sensitivities (pair {m.pair}); alpha = {m.worst_case.alpha:.4g}, "
                 f"eps* = {m.margin.bound:.3g}")
    ax.legend(loc="best", fontsize=8)


def _metrics(ax: Axes, sim: SimulateResponse) -> None:
    ran = {n: c for n, c in sim.controllers.items() if isinstance(c, ControllerOut)}
    names = list(ran)
    x = np.arange(len(names))
    effort = [c.relative_effort for c in ran.values()]
    error = [c.max_error for c in ran.values()]
    ax.bar(x - 0.2, effort, width=0.4, label="relative effort")
    twin = ax.twinx()
    twin.bar(x + 0.2, error, width=0.4, color="tab:red", label="max error")
    ax.set(xticks=x, xticklabels=[f"{n} ({'kept' if c.kept else 'lost'})"
                                  for n, c in ran.items()],
           ylabel="relative control effort", title="Controllers against the reference")
    twin.set_ylabel("max position error")
    ax.legend(loc="upper left", fontsize=8)
    twin.legend(loc="upper right", fontsize=8)


def _paths(ax: Axes, series: dict[str, NDArray[np.float64]]) -> None:
    for name, xs in series.items():
        if name == "t":
            continue
        dashed = name == "reference"
        for i in range(xs.shape[1]):
            ax.plot(xs[:, i, 0], xs[:, i, 1], label=name if i == 0 else None,
                    color=system_color(name), linestyle="--" if dashed else "-",
                    linewidth=1.2 if dashed else 0.8)
    ax.set(xlabel="x", ylabel="y", title="Agents' paths (x-y plane)", aspect="equal")
    ax.legend(loc="best", fontsize=8)


def _mode_drift(ax: Axes, sim: SimulateResponse) -> None:
    """ln r_k(t) per controller (a solid, b dashed), the transient's end (dotted), the drift
    window (shaded) and its least-squares lines (thick)."""
    modes = sim.modes
    assert modes is not None  # drawn only when the result has them
    t = modes.t
    ax.axvspan(modes.window_start, t[-1], color="0.92", label="drift window")
    for name, values in modes.log_ratio.items():
        c = sim.controllers[name]
        assert isinstance(c, ControllerOut)  # only simulated controllers have mode ratios
        color = system_color(name)
        rows = values  # NaN: mode not excited
        for k, style in ((0, "-"), (1, "--")):
            ax.plot(t, rows[:, k], color=color, linestyle=style, linewidth=0.9,
                    label=(f"{name}: drift {c.drift:.2g} 1/s, {'holds' if c.holds else 'drifts'}"
                           if k == 0 and c.drift is not None else None))
            line = modes.fit[name][k]
            if line is not None:
                ax.plot([modes.window_start, t[-1]], line, color=color, linewidth=2.5,
                        alpha=0.6)
        if c.transient_end is not None:
            ax.axvline(c.transient_end, color=color, linestyle=":", linewidth=1)
    limits = {float(c.drift_limit) for n, c in sim.controllers.items()
              if isinstance(c, ControllerOut) and n in modes.log_ratio}
    ax.set(xlabel="t (s)", ylabel="ln r_k (a solid, b dashed)",
           title="ln r_k(t), drift limit " + ", ".join(f"{v:.2g}" for v in limits) + " 1/s")
    ax.legend(loc="best", fontsize=7)


def _sweep(ax: Axes, points: Sequence[SweepPointOut], label: str = "",
           color: str | None = None) -> None:
    """The margin curve of a sweep: max(alpha, beta) and alpha_upper against eps (log-log)."""
    eps = [q.bound for q in points]
    upper = [np.nan if q.alpha_upper is None else q.alpha_upper for q in points]
    ax.loglog(eps, [max(q.alpha, q.beta) for q in points], color=color, marker="o",
              markersize=3, label=f"{label}max(alpha, beta)")
    ax.loglog(eps, upper, color=color, linestyle="--", label=f"{label}alpha_upper (certified)")
    ax.set(xlabel="uniform bound eps (rad)", ylabel="rate (1/s)")


def spectrum_figure(s: SpectrumResponse) -> Figure:
    fig, (ax,) = new_figure()
    _spectrum(ax, s)
    return fig


def margins_figure(m: MarginsResponse) -> Figure:
    """The sensitivities; with a sweep (``--sweep``) also its margin curve and the rate limit."""
    if m.sweep is None:
        fig, (ax,) = new_figure()
        _sensitivity(ax, m)
        return fig
    fig, (left, right) = new_figure(2)
    _sensitivity(left, m)
    _sweep(right, m.sweep)
    right.axhline(m.margin.rate_limit, color="black", linewidth=0.8,
                  label=f"rate limit ln(1 + tau) / T = {m.margin.rate_limit:.3g} 1/s")
    right.set(title=f"Margin curve; eps* = {m.margin.bound:.3g} rad")
    right.legend(loc="best", fontsize=7)
    return fig


def simulation_figure(sim: SimulateResponse) -> Figure:
    if sim.series is None:
        fig, (ax,) = new_figure()
        _metrics(ax, sim)
        return fig
    if sim.modes is None:
        fig, (left, right) = new_figure(2)
    else:
        fig, (left, right, drift) = new_figure(3, width=5.0)
        _mode_drift(drift, sim)
    _paths(left, sim.series)
    _metrics(right, sim)
    return fig


def analysis_figure(a: AnalyzeResponse) -> Figure:
    fig, (ax1, ax2, ax3) = new_figure(3, width=5.0)
    _spectrum(ax1, a.spectrum)
    _sensitivity(ax2, a.margins)
    _metrics(ax3, a.simulate)
    return fig


def _designed_spectrum(ax: Axes, design: Design, label: str, color: str) -> None:
    mu = design.context.spectrum.eigenvalues  # eigenvalues of the design's -L (numpy)
    p = design.context.pair()
    ax.scatter(mu.real, mu.imag, color=color, zorder=3, s=18, label=f"{label}: eigenvalues")
    ax.plot([p.mu_a.real, p.mu_b.real], [p.mu_a.imag, p.mu_b.imag], color=color, linewidth=2,
            label=f"{label}: pair {p.index}, omega = [{p.omega_a:.4g}, {p.omega_b:.4g}]")


def design_figure(r: DesignResponse) -> Figure:
    """Left: the spectra of -L before and after, with the pair's hull edge. Right: the margins
    eps* of both designs, attained and guaranteed (the numbers the result reports)."""
    fig, (left, right) = new_figure(2, width=6.0)
    _designed_spectrum(left, r.before_design, "before", "tab:blue")
    _designed_spectrum(left, r.after_design, "after", "tab:orange")
    left.axhline(0, color="grey", linewidth=0.5)
    left.axvline(0, color="grey", linewidth=0.5)
    left.set(xlabel="Re mu (1/s)", ylabel="Im mu (1/s)",
             title=f"Spectrum of -L, slow |omega| = {min(np.abs(r.after.omega)):.4g} rad/s kept")
    left.legend(loc="best", fontsize=7)
    x = np.arange(2)
    for k, (name, color) in enumerate((("before", "tab:blue"), ("after", "tab:orange"))):
        marg = (r.before if name == "before" else r.after).margin
        values = [marg.bound, np.nan if marg.guaranteed_bound is None else marg.guaranteed_bound]
        right.bar(x + (k - 0.5) * 0.4, values, width=0.4, color=color, label=name)
    basis = "guaranteed" if r.improvement_basis == "guaranteed_bound" else "attained"
    improved = "" if r.improvement is None else f" ({basis} x{r.improvement:.3g})"
    right.set(xticks=x, xticklabels=["eps* attained", "eps* guaranteed"], yscale="log",
              ylabel="margin eps* (rad)",
              title=f"Margins: eps* {r.before.margin.bound:.3g} -> {r.after.margin.bound:.3g} "
                    f"rad{improved}")
    right.legend(loc="best", fontsize=7)
    return fig


def delay_figure(r: DelayResponse) -> Figure:
    """Growth of the rightmost root against the uniform delay h (log axis): the computed curve
    (with ``sweep``), the point at ``bound``, the first-order lines ``Re(ds_k/dh) h`` of both
    critical modes, the rate limit ln(1 + tau) / T and h* marked."""
    fig, (ax,) = new_figure()
    h_star, limit = r.margin.h_star, r.margin.rate_limit
    hs = [p.h for p in r.curve] if r.curve else []
    known = [r.bound, *hs] + ([h_star] if h_star is not None else [])
    low, high = min(known) / 10.0, max(known) * 3.0
    grid = np.geomspace(low, high, 100)
    for k, (name, slope) in enumerate(zip("ab", r.slope, strict=True)):
        ax.plot(grid, slope * grid, ls="--", lw=1, color=f"C{k}",
                label=f"first order, mode {name}: {slope:.4g} h")
    if r.curve:
        ax.plot(hs, [p.growth for p in r.curve], "o-", color="black", ms=3,
                label="rightmost root (computed)")
    ax.plot([r.bound], [r.growth], "s", color="black", label=f"at bound: mode {r.mode}")
    ax.axhline(limit, color="tab:red", lw=1, label=f"ln(1 + tau) / T = {limit:.3g} 1/s")
    if h_star is not None:
        ax.axvline(h_star, color="tab:red", ls=":", label=f"h* = {h_star:.4g} s")
    ax.set_xscale("log")
    growths = [r.growth, *(p.growth for p in r.curve or [])]
    if min(growths) > 0 and min(r.slope) > 0:  # all growing: straight lines on log-log axes
        ax.set_yscale("log")
    ax.set_xlim(low, high)
    ax.set_xlabel("uniform delay h (s)")
    ax.set_ylabel("growth: max Re s (1/s)")
    ax.set_title(f"communication delay ({r.model} model), pair {r.pair}")
    ax.legend(fontsize=7)
    return fig


def register() -> None:
    """Make these the ``plot()`` of the results (:data:`gtp.core.results.FIGURES`)."""
    FIGURES.update({SpectrumResponse: spectrum_figure, MarginsResponse: margins_figure,
                    SimulateResponse: simulation_figure, AnalyzeResponse: analysis_figure,
                    DesignResponse: design_figure, DelayResponse: delay_figure})
