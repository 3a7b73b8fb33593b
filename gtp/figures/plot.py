"""``plot()`` of the Python API's results: matplotlib Figures built from the result alone (no
solver runs here: a margin curve is drawn from the sweep the result carries).

Figures are made with ``matplotlib.figure.Figure`` (no pyplot state, no display needed), so they
work in scripts, servers and notebooks alike (Jupyter shows a returned Figure). matplotlib is
the ``plots`` extra, imported only here and only when a plot is asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from gtp.core.results import FIGURES
from gtp.core.schemas.delay import DelayResponse
from gtp.core.schemas.margins import MarginsResponse, SweepPointOut
from gtp.core.schemas.probabilistic import ProbabilisticResponse
from gtp.core.schemas.simulation import AnalyzeResponse, ControllerOut, SimulateResponse
from gtp.core.schemas.spectrum import SpectrumResponse
from gtp.core.schemas.synthesis import DesignResponse
from gtp.figures.style import system_color, system_label

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from gtp.core.design import Design



MU_RE, MU_IM = r"$\mathrm{Re}\,\mu$ (1/s)", r"$\mathrm{Im}\,\mu$ (1/s)"


def new_figure(columns: int = 1, width: float = 5.5) -> tuple[Figure, list[Axes]]:
    """A Figure with ``columns`` side-by-side axes; a one-line ImportError without matplotlib."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError("plot() needs matplotlib: pip install 'gtp[plots]'") from None
    fig = Figure(figsize=(width * columns, 4.2), layout="constrained")
    axes = fig.subplots(1, columns, squeeze=False)[0]
    return fig, list(axes)


def _legend_below(ax: Axes, ncol: int = 2, handles: list[Any] | None = None) -> None:
    """The legend under the axes, outside the data (it used to cover bars and points)."""
    extra = {} if handles is None else {"handles": handles}
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=ncol, fontsize=7,
              frameon=False, **extra)


def _spectrum(ax: Axes, s: SpectrumResponse) -> None:
    mu = s.eigenvalues
    for r in s.rejected:
        ax.plot([r.mu_a.real, r.mu_b.real], [r.mu_a.imag, r.mu_b.imag], color="grey",
                linestyle=":", linewidth=1)
    for p in s.pairs:
        ax.plot([p.mu_a.real, p.mu_b.real], [p.mu_a.imag, p.mu_b.imag], linewidth=2,
                label=rf"pair {p.index}: $\theta_f$ = {p.theta_f:.4f} rad, "
                      rf"$g_f$ = {p.g_f:.4f} 1/s")
    ax.scatter(mu.real, mu.imag, color="tab:blue", zorder=3,
               label=r"$\mu_i$ (eigenvalues of $-L$)")
    ax.axhline(0, color="grey", linewidth=0.5)
    ax.axvline(0, color="grey", linewidth=0.5)
    ax.set(xlabel=MU_RE, ylabel=MU_IM,
           title=rf"Spectrum of $-L$ ({len(s.pairs)} feasible pair(s); dotted: rejected)")
    _legend_below(ax, ncol=1)


def _sensitivity(ax: Axes, m: MarginsResponse) -> None:
    rates = m.sensitivity  # (n, 2)
    agents = np.arange(rates.shape[0])
    ax.bar(agents - 0.2, rates[:, 0], width=0.4, label="mode a")
    ax.bar(agents + 0.2, rates[:, 1], width=0.4, label="mode b", hatch="//")
    ax.axhline(0, color="grey", linewidth=0.5)
    ax.set(xlabel="agent $i$",
           ylabel=r"$\partial\,\mathrm{Re}\,\lambda_k / \partial\theta_i$ (1/(s rad))",
           xticks=agents,
           title=rf"Sensitivities (pair {m.pair}): $\alpha$ = {m.worst_case.alpha:.4g} 1/s, "
                 rf"$\varepsilon^*$ = {m.margin.bound:.3g} rad")
    _legend_below(ax)


def _metrics(ax: Axes, sim: SimulateResponse) -> None:
    ran = {n: c for n, c in sim.controllers.items() if isinstance(c, ControllerOut)}
    names = list(ran)
    x = np.arange(len(names))
    effort = [c.relative_effort for c in ran.values()]
    error = [c.max_error for c in ran.values()]
    bars = ax.bar(x - 0.2, effort, width=0.4, label="relative effort")
    twin = ax.twinx()
    errors = twin.bar(x + 0.2, error, width=0.4, color="tab:red", hatch="//",
                      label="max position error (m)")
    ax.set(xticks=x, xticklabels=[f"{system_label(n)}\n({'kept' if c.kept else 'lost'})"
                                  for n, c in ran.items()],
           ylabel="relative control effort", title="Controllers against the reference")
    twin.set_ylabel(r"max $|p_i - p_{\mathrm{ref},i}|$ (m)")
    _legend_below(ax, handles=[bars, errors])


def _paths(ax: Axes, sim: SimulateResponse) -> None:
    """Every agent's path in the pattern plane (xi, eta: the plane orthogonal to the rotation
    axis that the steady motion turns in), the reference dashed on top."""
    from gtp.analysis.rotation import pattern_plane

    series = sim.series
    assert series is not None  # drawn only when the result has them
    names = [n for n in series if n not in ("t", "reference")] + ["reference"]
    basis = pattern_plane(np.asarray(sim.info.axis, dtype=np.float64),
                          series["reference"].shape[2])
    for name in names:
        plane = series[name] @ basis.T  # (time, agent, 2)
        dashed = name == "reference"
        for i in range(plane.shape[1]):
            ax.plot(plane[:, i, 0], plane[:, i, 1], label=system_label(name) if i == 0
                    else None, color=system_color(name), linestyle="--" if dashed else "-",
                    linewidth=1.0 if dashed else 1.4, alpha=1.0 if dashed else 0.75)
    ax.set(xlabel=r"$\xi$ (m)", ylabel=r"$\eta$ (m)", aspect="equal",
           title="Agents' paths in the pattern plane")
    _legend_below(ax, ncol=3)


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
                    label=(f"{system_label(name)}: drift {c.drift:.2g} 1/s, "
                           f"{'holds' if c.holds else 'drifts'}"
                           if k == 0 and c.drift is not None else None))
            line = modes.fit[name][k]
            if line is not None:
                ax.plot([modes.window_start, t[-1]], line, color=color, linewidth=2.5,
                        alpha=0.6)
        if c.transient_end is not None:
            ax.axvline(c.transient_end, color=color, linestyle=":", linewidth=1)
    limits = {float(c.drift_limit) for n, c in sim.controllers.items()
              if isinstance(c, ControllerOut) and n in modes.log_ratio}
    ax.set(xlabel="t (s)", ylabel=r"$\ln r_k$ ($a$ solid, $b$ dashed)",
           title=r"$\ln r_k(t)$, drift limit " + ", ".join(f"{v:.2g}" for v in limits) + " 1/s")
    _legend_below(ax, ncol=1)


def _sweep(ax: Axes, points: Sequence[SweepPointOut], label: str = "",
           color: str | None = None) -> None:
    """The margin curve of a sweep: max(alpha, beta) and alpha_upper against eps (log-log)."""
    eps = [q.bound for q in points]
    upper = [np.nan if q.alpha_upper is None else q.alpha_upper for q in points]
    ax.loglog(eps, [max(q.alpha, q.beta) for q in points], color=color, marker="o",
              markersize=3, label=rf"{label}$\max(\alpha, \beta)$")
    ax.loglog(eps, upper, color=color, linestyle="--",
              label=rf"{label}$\alpha_{{upper}}$ (certified)")
    ax.set(xlabel=r"uniform bound $\varepsilon$ (rad)", ylabel="rate (1/s)")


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
                  label=rf"rate limit $\ln(1 + \tau) / T$ = {m.margin.rate_limit:.3g} 1/s")
    right.set(title=rf"Margin curve; $\varepsilon^*$ = {m.margin.bound:.3g} rad")
    _legend_below(right)
    return fig


def probabilistic_figure(p: ProbabilisticResponse) -> Figure:
    """The degradation curve: P_lost against eps with its Clopper-Pearson band, eps* and eps_q."""
    fig, (ax,) = new_figure(width=6.5)
    eps = np.array([c.eps for c in p.curve])
    ax.fill_between(eps, [c.lower for c in p.curve], [c.upper for c in p.curve], alpha=0.3,
                    color="tab:blue", label=f"{p.confidence:g} confidence band")
    ax.plot(eps, [c.estimate for c in p.curve], marker=".", color="tab:blue",
            label=f"P lost ({p.samples} {p.distribution} samples)")
    ax.axvline(p.eps_star, color="tab:red", linestyle="--",
               label=f"eps* = {p.eps_star:.3g} (worst case)")
    if p.eps_q is not None:
        ax.axvline(p.eps_q, color="tab:green", linestyle="-.",
                   label=f"eps_q = {p.eps_q:.3g} (upper bound <= {p.risk:g})")
    ax.axhline(p.risk, color="grey", linewidth=0.7, linestyle=":")
    ax.set_xscale("log")
    ax.set(xlabel="eps (rad)", ylabel="P(pattern lost)", ylim=(-0.02, 1.02),
           title=f"Degradation curve (pair {p.pair}): P = {p.loss_probability.estimate:.3g} "
                 f"at the bound")
    ax.legend(loc="best", fontsize=8)
    return fig


def simulation_figure(sim: SimulateResponse) -> Figure:
    if sim.series is None:
        fig, (ax,) = new_figure()
        _metrics(ax, sim)
        return fig
    if sim.modes is None:
        fig, (left, right) = new_figure(2)
    else:
        fig, (left, right, drift) = new_figure(3, width=5.6)
        _mode_drift(drift, sim)
    _paths(left, sim)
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
    ax.scatter(mu.real, mu.imag, color=color, zorder=3, s=18, label=rf"{label}: $\mu_i$")
    ax.plot([p.mu_a.real, p.mu_b.real], [p.mu_a.imag, p.mu_b.imag], color=color, linewidth=2,
            label=rf"{label}: pair {p.index}, $\omega$ = [{p.omega_a:.4g}, {p.omega_b:.4g}] "
                  "rad/s")


def design_figure(r: DesignResponse) -> Figure:
    """Left: the spectra of -L before and after, with the pair's hull edge. Right: the margins
    eps* of both designs, attained and guaranteed (the numbers the result reports)."""
    fig, (left, right) = new_figure(2, width=6.0)
    _designed_spectrum(left, r.before_design, "before", "tab:blue")
    _designed_spectrum(left, r.after_design, "after", "tab:orange")
    left.axhline(0, color="grey", linewidth=0.5)
    left.axvline(0, color="grey", linewidth=0.5)
    left.set(xlabel=MU_RE, ylabel=MU_IM,
             title=rf"Spectrum of $-L$, slow $|\omega|$ = {min(np.abs(r.after.omega)):.4g} "
                   "rad/s kept")
    _legend_below(left, ncol=1)
    x = np.arange(2)
    for k, (name, color) in enumerate((("before", "tab:blue"), ("after", "tab:orange"))):
        marg = (r.before if name == "before" else r.after).margin
        values = [marg.bound, np.nan if marg.guaranteed_bound is None else marg.guaranteed_bound]
        right.bar(x + (k - 0.5) * 0.4, values, width=0.4, color=color, label=name)
    basis = "guaranteed" if r.improvement_basis == "guaranteed_bound" else "attained"
    improved = "" if r.improvement is None else f" (×{r.improvement:.3g})"
    # The margins the improvement compares (guaranteed or attained), not a mix of both.
    shown = [getattr(p.margin, r.improvement_basis) for p in (r.before, r.after)]
    right.set(xticks=x, xticklabels=[r"$\varepsilon^*$ attained", r"$\varepsilon^*$ guaranteed"],
              yscale="log", ylabel=r"margin $\varepsilon^*$ (rad)",
              title=rf"{basis.capitalize()} $\varepsilon^*$ {shown[0]:.3g} → {shown[1]:.3g} rad"
                    f"{improved}\nfrequency ratio {r.before.ratio:.3g} → {r.after.ratio:.3g}")
    _legend_below(right)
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
    ax.axhline(limit, color="tab:red", lw=1, label=rf"$\ln(1 + \tau) / T$ = {limit:.3g} 1/s")
    if h_star is not None:
        ax.axvline(h_star, color="tab:red", ls=":", label=rf"$h^*$ = {h_star:.4g} s")
    ax.set_xscale("log")
    growths = [r.growth, *(p.growth for p in r.curve or [])]
    if min(growths) > 0 and min(r.slope) > 0:  # all growing: straight lines on log-log axes
        ax.set_yscale("log")
    ax.set_xlim(low, high)
    ax.set_xlabel(r"uniform delay $h$ (s)")
    ax.set_ylabel(r"growth: $\max\,\mathrm{Re}\,s$ (1/s)")
    ax.set_title(f"communication delay ({r.model} model), pair {r.pair}")
    ax.legend(fontsize=7)
    return fig


def register() -> None:
    """Make these the ``plot()`` of the results (:data:`gtp.core.results.FIGURES`)."""
    FIGURES.update({SpectrumResponse: spectrum_figure, MarginsResponse: margins_figure,
                    SimulateResponse: simulation_figure, AnalyzeResponse: analysis_figure,
                    DesignResponse: design_figure, DelayResponse: delay_figure,
                    ProbabilisticResponse: probabilistic_figure})
