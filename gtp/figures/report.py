"""The self-contained HTML report of one design (SPEC section 9), drawn with Plotly.

Everything the page needs is inlined (plotly.js ships inside the ``plotly`` package), so it opens
offline and makes no network request. Sections: design summary; spectrum of -L with the convex
hull, every rejected edge (reason on hover), the chosen pair and its mirror; per agent the
annulus and the trajectories in the pattern plane, then the distance to the reference over time;
the margin curve (alpha, beta, alpha_upper against eps, eps* marked), what binds and the
per-agent tolerances eps_i*; the sensitivities; the controller table; the delay and the
probabilistic margin when the analysis has them. Plotly is imported only here (it is slow to
import and an optional extra).
"""

from __future__ import annotations

import html
import importlib.util
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.metrics import positions
from gtp.analysis.pattern import annulus_radii, critical_modes
from gtp.analysis.rotation import pattern_plane
from gtp.core.schemas.design import DesignDocument
from gtp.core.schemas.margins import MarginOut, MarginsResponse
from gtp.core.schemas.probabilistic import ProbabilisticResponse
from gtp.core.schemas.simulation import ControllerOut, NotApplicableOut
from gtp.core.schemas.spectrum import SpectrumResponse
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign
from gtp.figures.style import style as system_style
from gtp.figures.style import system_color, system_label, systems
from gtp.solvers.comparison import SimulationRun

REPORT_SEGMENTS = 1000  # trajectory samples in the report (positions move at |omega| ~ 1 rad/s)
REPORT_AGENTS = 8  # per-agent panels drawn; larger designs show the first ones and say so
CURVE_POINTS = 9  # bounds of the margin curve
PLOT_CONFIG = {"displaylogo": False, "responsive": True,
               "toImageButtonOptions": {"format": "png", "scale": 2}}


@dataclass(frozen=True)
class MarginCurve:
    """alpha, beta and alpha_upper (None where not certified) at log-spaced bounds eps."""

    eps: list[float]
    alpha: list[float]
    beta: list[float]
    alpha_upper: list[float | None]


def margin_curve(ctx: DesignContext, eps_star: float, points: int = CURVE_POINTS) -> MarginCurve:
    """The curve a designer reads eps* from: bounds from eps*/10 to 10 eps* (within 1e-6..1)."""
    from gtp.solvers.margin import sweep

    low, high = max(eps_star / 10.0, 1e-6), min(eps_star * 10.0, 1.0)
    # an uncertifiable bound is a None in alpha_upper (a gap in the curve), never an error
    curve = sweep(ctx.network, ctx.pair(), low, max(high, 10.0 * low), points)
    return MarginCurve([p.bound for p in curve], [p.alpha for p in curve],
                       [p.beta for p in curve], [p.alpha_upper for p in curve])


# --- figures ---------------------------------------------------------------------------------


def _fmt(z: complex) -> str:
    return f"{z.real:.5g} {'+' if z.imag >= 0 else '−'} {abs(z.imag):.5g}i"


def _edge(go: Any, a: complex, b: complex, name: str, hover: str, style: dict[str, Any],
          legend: bool) -> Any:
    mid = (a + b) / 2
    return go.Scatter(x=[a.real, mid.real, b.real], y=[a.imag, mid.imag, b.imag],
                      mode="lines+markers", marker={"size": [0, 9, 0], "symbol": "diamond"},
                      line=style, name=name, legendgroup=name, showlegend=legend,
                      hovertemplate=html.escape(hover) + "<extra></extra>")


def spectrum_figure(spectrum: SpectrumResponse, chosen: int) -> Any:
    """Eigenvalues of -L, every hull edge: feasible pairs (chosen thick, mirror dashed), rejected
    edges dotted with the reason on hover."""
    import plotly.graph_objects as go

    fig = go.Figure()
    pairs = spectrum.pairs
    mirror = pairs[chosen].mirror_of if chosen < len(pairs) else None
    for k, rej in enumerate(spectrum.rejected):
        a, b = rej.mu_a, rej.mu_b
        fig.add_trace(_edge(go, a, b, "rejected hull edge",
                            f"rejected: {_fmt(a)} → {_fmt(b)}<br>{rej.reason}",
                            {"color": "#7f7f7f", "dash": "dot", "width": 2}, k == 0))
    others = [p.index for p in pairs if p.index not in (chosen, mirror)]
    for p in pairs:
        a, b = p.mu_a, p.mu_b
        if p.index == chosen:
            name, style = f"chosen pair {chosen}", {"color": "#d62728", "width": 4}
        elif p.index == mirror:
            name, style = f"mirror (pair {mirror})", {"color": "#9467bd", "width": 3,
                                                      "dash": "dash"}
        else:
            name, style = "other feasible pairs", {"color": "#2ca02c", "width": 2}
        hover = (f"pair {p.index}: μ_a = {_fmt(a)}, μ_b = {_fmt(b)}<br>"
                 f"θ_f = {p.theta_f:.7g} rad, g_f = {p.g_f:.7g} 1/s<br>"
                 f"ω = {p.omega[0]:.7g}, {p.omega[1]:.7g} rad/s")
        first = p.index not in others or p.index == others[0]  # one legend entry each
        fig.add_trace(_edge(go, a, b, name, hover, style, first))
    mu = spectrum.eigenvalues
    fig.add_trace(go.Scatter(x=mu.real, y=mu.imag, mode="markers", name="μ_i (eigenvalues of −L)",
                             marker={"size": 10, "color": "#1f77b4", "line": {"width": 1}},
                             hovertemplate="μ = %{x:.6g} %{y:+.6g}i<extra></extra>"))
    fig.update_layout(title="Spectrum of −L and its convex hull (hover an edge for its verdict)",
                      xaxis_title="Re μ (1/s)", yaxis_title="Im μ (1/s)", height=460,
                      yaxis={"scaleanchor": "x", "zeroline": True},
                      legend={"orientation": "h", "y": -0.2}, margin={"t": 50})
    return fig


def _grid(count: int) -> tuple[int, int]:
    cols = min(count, 3)
    return math.ceil(count / cols), cols


def sensitive_first(rates: NDArray[np.float64], count: int) -> list[int]:
    """The ``count`` agents whose gain moves a critical mode most (max |d Re lambda_k / d
    theta_i|), most sensitive first: with many agents the panels show those that matter."""
    order = np.argsort(-np.abs(rates).max(axis=1), kind="stable")
    return [int(i) for i in order[:count]]


def trajectory_figures(ctx: DesignContext, run: SimulationRun,
                       agents: list[int] | None = None) -> tuple[Any, Any, int]:
    """Per agent (``agents``, default the first ones): the annulus and every trajectory in the
    pattern plane; and the distance to the reference over time (log scale: the controllers
    differ by orders of magnitude)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    traj, lay, net = run.trajectory, run.trajectory.layout, ctx.network
    agents = list(range(min(lay.n, REPORT_AGENTS))) if agents is None else agents
    shown = len(agents)
    basis = pattern_plane(net.axis, net.dimension)
    x0 = positions(traj.states[:, 0], lay, "reference")
    radii = annulus_radii(critical_modes(net.laplacian, run.pair, net.axis, net.dimension), x0)
    rows, cols = _grid(shown)
    titles = [f"agent {i}" for i in agents]
    plane = make_subplots(rows=rows, cols=cols, subplot_titles=titles,
                          horizontal_spacing=0.09, vertical_spacing=0.12)
    error = make_subplots(rows=rows, cols=cols, subplot_titles=titles, shared_yaxes="all",
                          shared_xaxes="all", horizontal_spacing=0.04, vertical_spacing=0.12)
    ref = positions(traj.states, lay, "reference")
    circle = np.exp(1j * np.linspace(0.0, 2.0 * math.pi, 121))
    # Drawn from the worst (fixed gains) to the reference, so the closest lines end on top.
    drawn = [s for s in reversed(systems()) if s in lay.systems]
    for panel, i in enumerate(agents):
        row, col = panel // cols + 1, panel % cols + 1
        for radius, edge in ((radii.outer[i], "outer"), (radii.inner[i], "inner")):
            plane.add_trace(go.Scatter(
                x=radius * circle.real, y=radius * circle.imag, mode="lines",
                line={"color": "#bbbbbb", "width": 6}, opacity=0.6, name="annulus (predicted)",
                legendgroup="annulus", showlegend=panel == 0 and edge == "outer",
                hovertemplate=f"{edge} radius {radius:.4g} m<extra>agent {i}</extra>"),
                row=row, col=col)
        for system in drawn:
            style = system_style(system)
            path = positions(traj.states, lay, system)[:, i, :] @ basis.T
            plane.add_trace(go.Scatter(
                x=path[:, 0], y=path[:, 1], mode="lines", name=style.label,
                legendgroup=system, showlegend=panel == 0,
                line={"color": style.color, "width": 1.0 if system == "reference" else 1.3,
                      "dash": "dot" if system == "reference" else "solid"},
                hovertemplate="ξ = %{x:.4g} m, η = %{y:.4g} m<extra>" + style.label
                              + f", agent {i}</extra>"), row=row, col=col)
            if system == "reference":
                continue
            distance = np.linalg.norm(positions(traj.states, lay, system)[:, i, :] - ref[:, i, :],
                                      axis=1)
            distance[distance <= 0.0] = np.nan  # x(0) is shared: no point on a log axis
            error.add_trace(go.Scatter(
                x=traj.times, y=distance, mode="lines", name=style.label,
                legendgroup=system, showlegend=panel == 0,
                line={"color": style.color, "dash": style.dash, "width": style.error_width},
                hovertemplate="t = %{x:.4g} s, |p − p_ref| = %{y:.3g} m<extra>" + style.label
                              + f", agent {i}</extra>"), row=row, col=col)
        plane.update_xaxes(title_text="ξ (m)", row=row, col=col)
        plane.update_yaxes(title_text="η (m)", scaleanchor=f"x{panel + 1 if panel else ''}",
                           row=row, col=col)
        error.update_xaxes(title_text="t (s)", row=row, col=col)
    error.update_yaxes(type="log", exponentformat="power")
    error.update_yaxes(title_text="|p_i − p_ref,i| (m)", title_standoff=4, col=1)
    height = 330 * rows + 90
    plane.update_layout(title="Trajectories in the pattern plane (ξ, η ⟂ axis) with the "
                              "predicted annulus", height=height,
                        legend={"orientation": "h", "y": -0.08}, margin={"t": 70})
    error.update_layout(title="Distance to the reference trajectory over time (log scale)",
                        height=height, legend={"orientation": "h", "y": -0.08},
                        margin={"t": 70})
    return plane, error, shown


def margin_figure(curve: MarginCurve, margin: MarginOut) -> Any:
    """Top: alpha, beta and alpha_upper against eps (log-log) with the rate limit ln(1 + tau)/T;
    eps* (attained, where max(alpha, beta) meets the limit) and the guaranteed margin (where
    alpha_upper meets it) marked and labelled at those points. Bottom: the gap alpha_upper /
    alpha, which the parallel lines of a log-log plot hide."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, row_heights=[0.68, 0.32],
                        vertical_spacing=0.06)
    # beta often equals alpha: drawn first and wider, so both stay visible.
    series = (("β (worst-case decay)", curve.beta, "#8fbbe0", "solid", 6, "square"),
              ("α (worst-case growth)", curve.alpha, "#d62728", "solid", 2, "circle"),
              ("α_upper (certified growth bound)", curve.alpha_upper, "#9467bd", "dash", 2,
               "diamond"))
    for name, values, color, dash, width, symbol in series:
        fig.add_trace(go.Scatter(x=curve.eps, y=values, mode="lines+markers", name=name,
                                 line={"color": color, "dash": dash, "width": width},
                                 marker={"symbol": symbol, "size": 7},
                                 hovertemplate="ε = %{x:.3g} rad<br>" + name.split(" ")[0]
                                               + " = %{y:.4g} 1/s<extra></extra>"), row=1, col=1)
    limit = margin.rate_limit
    fig.add_trace(go.Scatter(x=[curve.eps[0], curve.eps[-1]], y=[limit, limit], mode="lines",
                             name=f"rate limit ln(1+τ)/T = {limit:.3g} 1/s",
                             line={"color": "#555555", "width": 1}), row=1, col=1)
    marks = [("ε* attained", margin.bound, "#d62728", -40),
             ("ε* guaranteed", margin.guaranteed_bound, "#9467bd", 40)]
    for name, eps, color, dy in marks:
        if eps is None:
            continue
        # On the rate limit, where the curve crosses it: the label points at its own marker.
        fig.add_trace(go.Scatter(x=[eps], y=[limit], mode="markers", name=f"{name} = "
                                 f"{eps:.3g} rad", marker={"size": 13, "color": color,
                                                           "symbol": "x"},
                                 hovertemplate=f"{name}: {eps:.4g} rad<extra></extra>"),
                      row=1, col=1)
        fig.add_annotation(x=math.log10(eps), y=math.log10(limit), text=f"{name}<br>{eps:.3g} rad",
                           showarrow=True, arrowhead=2, arrowcolor=color, ax=0, ay=dy,
                           font={"color": color, "size": 12}, row=1, col=1)
    gap = [None if u is None or a <= 0 else u / a for u, a in
           zip(curve.alpha_upper, curve.alpha, strict=True)]
    fig.add_trace(go.Scatter(x=curve.eps, y=gap, mode="lines+markers", name="gap α_upper / α",
                             line={"color": "#444444"}, marker={"size": 6},
                             hovertemplate="ε = %{x:.3g} rad<br>gap = %{y:.4g}<extra></extra>"),
                  row=2, col=1)
    fig.add_hline(y=1.0, line={"color": "#aaaaaa", "dash": "dot"}, row=2, col=1)
    fig.update_xaxes(type="log", exponentformat="power", row=1, col=1)
    fig.update_xaxes(type="log", exponentformat="power", title="uniform bound ε on |Δθ_i| (rad)",
                     row=2, col=1)
    fig.update_yaxes(title="rate (1/s)", type="log", exponentformat="power", row=1, col=1)
    fig.update_yaxes(title="gap (α_upper / α)", row=2, col=1)
    fig.update_layout(title=f"Margin curve (T = {margin.horizon:g} s, τ = "
                            f"{margin.tolerance:g}) and the certificate's gap",
                      height=620, legend={"orientation": "h", "y": -0.14},
                      margin={"l": 90})
    return fig


def sensitivity_figure(rates: NDArray[np.float64], omega: NDArray[np.float64]) -> Any:
    import plotly.graph_objects as go

    agents = [f"agent {i}" for i in range(rates.shape[0])]
    fig = go.Figure([
        go.Bar(x=agents, y=rates[:, k], name=f"mode {m} (ω = {omega[k]:.4g} rad/s)",
               marker={"color": c, "pattern": {"shape": p}},
               hovertemplate="%{x}: ∂Re λ/∂θ_i = %{y:.4g} 1/(s·rad)<extra></extra>")
        for k, (m, c, p) in enumerate((("a", "#1f77b4", ""), ("b", "#ff7f0e", "/")))
    ])
    fig.update_layout(title="Sensitivity of the critical modes to each agent's gain angle",
                      barmode="group", yaxis={"title": "∂Re λ_k / ∂θ_i (1/(s·rad))",
                                              "automargin": True},
                      height=380, margin={"l": 90}, legend={"orientation": "h", "y": -0.2})
    return fig


def digraph_figure(ctx: DesignContext, rates: NDArray[np.float64]) -> Any:
    """The weighted digraph: agents on a circle (shaded by their largest sensitivity), an arrow
    j -> i for every edge (agent i pursues agent j) labelled with its weight a_ij."""
    import plotly.graph_objects as go

    lap = ctx.network.laplacian
    n = lap.shape[0]
    angle = 2.0 * math.pi * np.arange(n) / n
    xy = np.c_[np.cos(angle), np.sin(angle)]
    weight = np.abs(rates).max(axis=1)
    fig = go.Figure()
    targets, sources = np.nonzero(-lap * (1 - np.eye(n)) > 0)
    for i, j in zip(targets.tolist(), sources.tolist(), strict=True):
        start, end = xy[j], xy[i]
        fig.add_annotation(x=end[0] * 0.93 + start[0] * 0.07, y=end[1] * 0.93 + start[1] * 0.07,
                           ax=start[0], ay=start[1], xref="x", yref="y", axref="x", ayref="y",
                           showarrow=True, arrowhead=3, arrowsize=1.2, arrowwidth=1.4,
                           arrowcolor="#666666", text="")
        mid = (start + end) / 2 + 0.06 * np.array([-(end - start)[1], (end - start)[0]])
        fig.add_annotation(x=mid[0], y=mid[1], text=f"{-lap[i, j]:.3g}", showarrow=False,
                           font={"size": 11, "color": "#333333"}, bgcolor="rgba(255,255,255,0.7)")
    fig.add_trace(go.Scatter(
        x=xy[:, 0].tolist(), y=xy[:, 1].tolist(), mode="markers+text",
        text=[str(i) for i in range(n)],
        textfont={"color": "white"}, name="agents",
        marker={"size": 26, "color": weight, "colorscale": "Reds", "cmin": 0,
                "line": {"color": "#333333", "width": 1},
                "colorbar": {"title": "max |∂Re λ/∂θ_i|", "thickness": 12}},
        hovertemplate="agent %{text}<br>max |∂Re λ_k/∂θ_i| = %{marker.color:.3g} 1/(s·rad)"
                      "<extra></extra>"))
    fig.update_layout(title="The weighted digraph: an arrow j → i means agent i pursues agent j "
                            "with weight a_ij", height=480, showlegend=False,
                      xaxis={"visible": False}, yaxis={"visible": False, "scaleanchor": "x"})
    return fig


def witness_figure(margins: MarginsResponse) -> Any:
    """The worst case's gain errors per agent inside the box |dtheta_i| <= eps_i."""
    import plotly.graph_objects as go

    wc = margins.worst_case
    witness = np.asarray(wc.delta_theta, dtype=np.float64)
    bound = np.broadcast_to(np.asarray(margins.bound, dtype=np.float64), witness.shape)
    agents = [f"agent {i}" for i in range(witness.size)]
    fig = go.Figure([
        go.Bar(x=agents, y=witness, name="Δθ_i of the worst case (witness)",
               marker={"color": "#d62728"},
               hovertemplate="%{x}: Δθ = %{y:.4g} rad<extra></extra>"),
        go.Scatter(x=agents, y=bound, mode="lines", name="+ε_i", line={"color": "#555555",
                                                                        "dash": "dot"}),
        go.Scatter(x=agents, y=-bound, mode="lines", name="−ε_i", line={"color": "#555555",
                                                                         "dash": "dot"}),
    ])
    fig.update_layout(title=f"Worst case: α = {wc.alpha:.4g} 1/s (mode {wc.mode}) at these "
                            "gain errors", yaxis={"title": "Δθ_i (rad)", "automargin": True},
                      height=360, margin={"l": 90}, legend={"orientation": "h", "y": -0.2})
    return fig


MOTION_SAMPLES = 120  # random points of the box whose eigenvalues the motion view draws
MOTION_STEPS = 21  # points on the straight path from the nominal gains to the witness
MOTION_AGENTS = 200  # the view's dense eigenvalue problems (3n x 3n) are drawn up to this size


def _followed(steps: list[NDArray[np.complex128]]) -> NDArray[np.complex128]:
    """Eigenvalues of successive small steps, (steps, n), each column one eigenvalue followed by
    matching every step's to the previous one (least total distance), so a line is one mode."""
    from scipy.optimize import linear_sum_assignment

    out = [steps[0]]
    for lam in steps[1:]:
        _, order = linear_sum_assignment(np.abs(out[-1][:, None] - lam[None, :]))
        out.append(lam[order])
    return np.array(out)


def eigenvalue_motion_figure(ctx: DesignContext, margins: MarginsResponse) -> Any:
    """Root-locus-like: the eigenvalues of A(theta_f + dtheta) near the imaginary axis as dtheta
    moves from 0 to the witness (lines), and for seeded random points of the box (dots)."""
    import plotly.graph_objects as go

    net, pair = ctx.network, ctx.pair(margins.pair)
    witness = np.asarray(margins.worst_case.delta_theta, dtype=np.float64)
    bound = np.broadcast_to(np.asarray(margins.bound, dtype=np.float64), witness.shape)
    nominal = np.linalg.eigvals(net.uncertain_system_matrix(pair.mu_a, pair.theta_f,
                                                            np.zeros_like(witness)))
    # The slow part of the spectrum: the critical modes and whatever else is near the axis.
    keep = nominal.real >= 5.0 * float(np.sort(nominal.real)[-min(8, nominal.size)])
    rng = np.random.default_rng(0)
    samples = min(MOTION_SAMPLES, max(10, 40_000 // max(1, witness.size) ** 2))
    cloud = np.concatenate([np.linalg.eigvals(net.uncertain_system_matrix(
        pair.mu_a, pair.theta_f, rng.uniform(-bound, bound))) for _ in range(samples)])
    window = cloud.real >= nominal.real[keep].min() - 1e-9
    path = _followed([np.linalg.eigvals(net.uncertain_system_matrix(
        pair.mu_a, pair.theta_f, s * witness)).astype(np.complex128)
        for s in np.linspace(0.0, 1.0, MOTION_STEPS)])
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=cloud.real[window], y=cloud.imag[window], mode="markers",
                             name=f"{samples} random points of the box", opacity=0.35,
                             marker={"size": 4, "color": "#1f77b4"},
                             hovertemplate="λ = %{x:.4g} %{y:+.4g}i<extra>box</extra>"))
    near = [k for k in range(path.shape[1]) if path[0, k].real >= nominal.real[keep].min() - 1e-9]
    for n_line, k in enumerate(near):
        fig.add_trace(go.Scatter(x=path[:, k].real, y=path[:, k].imag, mode="lines",
                                 line={"color": "#d62728", "width": 2}, name="0 → witness",
                                 showlegend=n_line == 0, legendgroup="path",
                                 hovertemplate="λ = %{x:.4g} %{y:+.4g}i<extra>path</extra>"))
    fig.add_trace(go.Scatter(x=nominal.real[keep], y=nominal.imag[keep], mode="markers",
                             name="nominal (Δθ = 0)", marker={"size": 10, "symbol": "circle-open",
                                                              "color": "#000000"}))
    fig.add_vline(x=0.0, line={"color": "#888888", "width": 1})
    fig.update_layout(title="Eigenvalue motion across the uncertainty box (the slow part of the "
                            "spectrum of A(θ_f + Δθ))",
                      xaxis_title="Re λ (1/s)", yaxis={"title": "Im λ (rad/s)",
                                                       "automargin": True},
                      height=480, legend={"orientation": "h", "y": -0.2})
    return fig


def pairs_table(ctx: DesignContext, spectrum: SpectrumResponse, chosen: int,
                margins: MarginsResponse) -> str:
    """Every feasible pair side by side: its gains and frequencies, and its margins (the other
    pairs' margins computed here, up to :data:`PAIR_MARGINS` pairs)."""
    from gtp.core.tasks import run_task

    header = ["pair", "μ_a", "μ_b", "θ_f (rad)", "g_f (1/s)", "ω_a, ω_b (rad/s)", "ratio",
              "mirror of", "ε* attained (rad)", "ε* guaranteed (rad)"]
    rows = []
    for p in spectrum.pairs:
        if p.index == chosen:
            m: MarginsResponse | None = margins
        elif p.index < PAIR_MARGINS and ctx.network.n <= PAIR_MARGINS_AGENTS:
            result = run_task("margins", ctx, pair=p.index)
            m = result if isinstance(result, MarginsResponse) else None
        else:
            m = None
        eps = "—" if m is None else f"{m.margin.bound:.4g}"
        guaranteed = ("—" if m is None or m.margin.guaranteed_bound is None
                      else f"{m.margin.guaranteed_bound:.4g}")
        label = f"<b>{p.index} (chosen)</b>" if p.index == chosen else str(p.index)
        rows.append([label, _fmt(p.mu_a), _fmt(p.mu_b), f"{p.theta_f:.6g}", f"{p.g_f:.6g}",
                     f"{p.omega[0]:.5g}, {p.omega[1]:.5g}", f"{p.pattern.ratio:.4g}",
                     "—" if p.mirror_of is None else str(p.mirror_of), eps, guaranteed])
    return _table(header, rows)


PAIR_MARGINS = 6  # pairs whose margins the per-pair table computes ...
PAIR_MARGINS_AGENTS = 50  # ... up to this size (a margins run is seconds there, a minute at 1000)


def requirements_table(ctx: DesignContext) -> str:
    """The design's requirements evaluated as `gtp check` does."""
    from gtp.core.requirements import check_design

    req = ctx.design.requirements
    if not any(v for v in req.model_dump().values()):
        return '<p class="note">The design states no requirements.</p>'
    report = check_design(ctx.design, ctx.design.name or "design")
    if report.error is not None:
        return f'<p class="bad">{html.escape(report.error)}</p>'
    rows = [[html.escape(c.requirement), _verdict(c.passed), html.escape(c.measured_text),
             html.escape(c.required_text)] for c in report.checks]
    return _table(["requirement", "holds", "measured", "required"], rows)


def _binding_mode(margins: MarginsResponse) -> str:
    """The worst case's mode: a or b (with its frequency), or another mode's nominal
    eigenvalue."""
    wc = margins.worst_case
    if wc.mode == "other":
        return f"another mode (nominal eigenvalue {_fmt(wc.nominal)})"
    omega = "" if wc.omega is None else f", ω = {wc.omega:.5g} rad/s"
    return f"critical mode {wc.mode}{omega}"


def binding_table(margins: MarginsResponse) -> str:
    """What limits the design: the side that reaches the rate limit at eps*, the mode reaching
    alpha at the analysed bound, and the cluster note when there is one."""
    m, wc = margins.margin, margins.worst_case
    rows = [["binds at ε*", m.binding or "nothing reaches the rate limit below the largest "
                                         "bound searched"],
            ["reaches α at the bound", _binding_mode(margins)],
            ["reaches β at the bound", f"critical mode {wc.beta_mode}"]]
    if wc.reason:
        rows.append(["near-degenerate cluster", wc.reason])
    return _table(None, [[f"<b>{html.escape(a)}</b>", html.escape(b)] for a, b in rows])


def per_agent_table(margins: MarginsResponse) -> str:
    """eps_i* per agent (only agent i perturbed), hardest to maintain first, beside its
    sensitivities; a null tolerance says why."""
    m = margins.margin
    tol = np.asarray(m.per_agent, dtype=np.float64)
    rates = np.asarray(margins.sensitivity, dtype=np.float64)
    order = sorted(range(tol.size), key=lambda i: (math.isnan(tol[i]), tol[i]))
    rows = []
    for i in order:
        value = ("—" if math.isnan(tol[i]) else f"{tol[i]:.4g}")
        ratio = ("" if math.isnan(tol[i]) or m.bound <= 0 else f"{tol[i] / m.bound:.3g}")
        rows.append([str(i), value, ratio, f"{rates[i, 0]:.4g}", f"{rates[i, 1]:.4g}",
                     html.escape(m.per_agent_reason[i] or "")])
    note = ('<p class="note">ε_i*: the largest |Δθ_i| with only agent i perturbed that keeps '
            "the pattern, smallest first (the gain that must be maintained hardest); ε_i*/ε* "
            "compares it with the uniform margin.</p>")
    return note + _table(["agent", "ε_i* (rad)", "ε_i* / ε*", "∂Re λ_a/∂θ_i", "∂Re λ_b/∂θ_i",
                          "note"], rows)


def probabilistic_section(p: ProbabilisticResponse) -> str:
    """The loss probability at the bound, the probabilistic margin eps_q beside eps*, and the
    degradation curve's numbers."""
    loss = p.loss_probability
    bound = p.bound if isinstance(p.bound, float) else max(p.bound)
    ratio = ("—" if p.eps_q is None or p.eps_star <= 0 else f"{p.eps_q / p.eps_star:.3g}")
    rows = [["errors", f"{p.distribution}, spread {bound:.4g} rad, {p.samples} seeded samples "
                       f"(seed {p.seed})"],
            ["loss probability at the bound", f"{loss.estimate:.4g} (Clopper-Pearson "
             f"[{loss.lower:.4g}, {loss.upper:.4g}] at confidence {p.confidence:g})"],
            ["probabilistic margin ε_q", "none found" if p.eps_q is None else
             f"{p.eps_q:.4g} rad (upper bound of the loss probability ≤ {p.risk:g})"],
            ["worst-case margin ε*", f"{p.eps_star:.4g} rad"],
            ["ε_q / ε*", ratio]]
    curve = _table(["ε (rad)", "P lost", "lower", "upper"],
                   [[f"{c.eps:.4g}", f"{c.estimate:.4g}", f"{c.lower:.4g}", f"{c.upper:.4g}"]
                    for c in p.curve])
    return (_table(None, [[f"<b>{html.escape(a)}</b>", html.escape(b)] for a, b in rows])
            + "<h3>Degradation curve</h3>" + curve)


def probabilistic_for(ctx: DesignContext) -> ProbabilisticResponse | None:
    """The probabilistic margin when the design asks for one (a ``probabilistic`` block or a
    ``max_loss_probability`` requirement): the report shows it then."""
    from gtp.core.tasks import run_task

    design = ctx.design
    if ("probabilistic" not in design.model_fields_set
            and design.requirements.max_loss_probability is None):
        return None
    result = run_task("probabilistic", ctx)
    assert isinstance(result, ProbabilisticResponse)
    return result


def delay_section(delay: Any) -> str:
    """The communication-delay result, when the analysis has one."""
    m = delay.margin
    h_star = "none found" if m.h_star is None else f"{m.h_star:.4g} s"
    rows = [["model", html.escape(str(delay.model))],
            ["growth at h = " + f"{delay.bound:.3g} s", f"{delay.growth:.4g} 1/s (mode "
                                                         f"{html.escape(str(delay.mode))})"],
            ["first-order slope Re(ds/dh), modes a, b",
             ", ".join(f"{v:.4g}" for v in np.asarray(delay.slope).ravel()) + " 1/s²"],
            ["delay margin h*", h_star]]
    return _table(None, [[f"<b>{html.escape(a)}</b>", b] for a, b in rows])


def _meta(ctx: DesignContext) -> str:
    """gtp's version, the design's content hash and the date: what a sign-off cites."""
    import datetime
    import hashlib

    import gtp
    from gtp.core.content import canonical_json

    digest = hashlib.sha256(canonical_json(ctx.design).encode()).hexdigest()[:16]
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (f'<p class="meta" id="meta">gtp {html.escape(gtp.__version__)} · design hash '
            f'<code>{digest}</code> (SHA-256 of the document with its defaults) · {now}</p>')


# --- page ------------------------------------------------------------------------------------


def _table(header: list[str] | None, rows: list[list[str]]) -> str:
    head = "" if header is None else \
        "<thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr></thead>"
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table>{head}<tbody>{body}</tbody></table>"


def mode_drift_figure(run: SimulationRun) -> Any:
    """ln r_k(t) per controller and mode, the drift window with its least-squares lines and the
    end of each controller's transient (dotted)."""
    import plotly.graph_objects as go

    fig = go.Figure()
    end = float(run.trajectory.times[-1])
    for name, m in run.metrics.items():
        drift = m.overall.drift
        if drift is None:
            continue
        color = system_color(name)
        for k, (mode, dash) in enumerate((("a", "solid"), ("b", "dash"))):
            fig.add_trace(go.Scatter(
                x=drift.times, y=drift.log_ratio[:, k], mode="lines",
                name=f"{system_label(name)}, ln r_{mode}",
                line={"color": color, "dash": dash, "width": 1.2}))
            line = drift.fit[k]
            if line is not None:
                fig.add_trace(go.Scatter(
                    x=[drift.window_start, end], y=list(line), mode="lines", showlegend=False,
                    line={"color": color, "width": 5}, opacity=0.45,
                    hovertemplate=f"slope {drift.slopes[k]:.3g} 1/s<extra></extra>"))
        if drift.transient_end is not None:
            fig.add_vline(x=drift.transient_end, line={"color": color, "dash": "dot",
                                                       "width": 1})
    first = next((m.overall.drift for m in run.metrics.values() if m.overall.drift), None)
    if first is not None:
        fig.add_vrect(x0=first.window_start, x1=end, fillcolor="#888888", opacity=0.1,
                      line_width=0)
    fig.update_layout(title="Critical mode ratios ln r_k(t): the transient (to the dotted "
                            "line), then the drift window (shaded, least-squares lines)",
                      xaxis_title="t (s)", yaxis_title="ln r_k", height=420,
                      legend={"orientation": "h", "y": -0.2})
    return fig


def controller_table(controllers: dict[str, ControllerOut | NotApplicableOut]) -> str:
    header = ["controller", "relative effort", "control effort", "max error (m)",
              "RMS error (m)", "radius ratio", "mode ratios r_a, r_b", "θ error at end (rad)",
              "gain variation", "keeps the formation", "drift (1/s)", "rescale r_a, r_b",
              "holds the pattern"]
    rows = []
    for name, m in controllers.items():
        label = html.escape(system_label(name))
        if isinstance(m, NotApplicableOut):
            rows.append([label, f"not applicable: {html.escape(m.reason)}"] + [""] * 11)
            continue
        ratios = ", ".join("—" if np.isnan(r) else f"{r:.4f}" for r in m.mode_amplitude_ratio)
        rows.append([label, f"{m.relative_effort:.3f}", f"{m.control_effort:.4g}",
                     f"{m.max_error:.4g}", f"{m.rms_error:.4g}",
                     f"{m.radius_ratio:.4f}", ratios, f"{m.theta_error_final:.3g}",
                     f"{m.gain_variation:.4g}", _verdict(m.kept),
                     "—" if m.drift is None else f"{m.drift:.3g}",
                     ", ".join("—" if np.isnan(r) else f"{r:.4f}" for r in m.rescale),
                     _verdict(m.holds) + ("" if not m.holds_reason else
                                          f"<br>{html.escape(m.holds_reason)}")])
    return _table(header, rows)


def _verdict(yes: bool) -> str:
    return '<b class="ok">yes</b>' if yes else '<b class="bad">no</b>'


def _summary(spectrum: SpectrumResponse, margins: MarginsResponse, pair: int) -> str:
    p = spectrum.pairs[pair]
    pattern = p.pattern
    shape = (f"closed curve, ratio {pattern.fraction[0]}/{pattern.fraction[1]}, period "
             f"{pattern.period:.4g} s" if pattern.closed and pattern.fraction
             and pattern.period is not None else
             f"ratio {pattern.ratio:.5g} (irrational: the pattern fills an annulus)")
    m, wc, cert = margins.margin, margins.worst_case, margins.certified
    upper = "not computed" if cert.alpha_upper is None else \
        f"{cert.alpha_upper:.4g} 1/s (gap {cert.gap:.3g})"
    bound = margins.bound.tolist() if isinstance(margins.bound, np.ndarray) else margins.bound
    rows = [
        ["agents, dimension", f"{spectrum.n}, {spectrum.dimension}-D"],
        ["feasible pairs", f"{len(spectrum.pairs)} (rejected hull edges: "
                           f"{len(spectrum.rejected)})"],
        ["chosen pair", f"{pair}: μ_a = {_fmt(p.mu_a)}, μ_b = {_fmt(p.mu_b)}"],
        ["critical gains", f"θ_f = {p.theta_f:.7g} rad, g_f = {p.g_f:.7g} 1/s"],
        ["frequencies", f"ω_a = {p.omega[0]:.7g} rad/s, ω_b = {p.omega[1]:.7g} rad/s; "
                        f"{shape}"],
        [f"worst case at ε = {html.escape(str(bound))} rad",
         f"α = {wc.alpha:.4g} 1/s, β = {wc.beta:.4g} 1/s, α_upper = {upper}"],
        ["margin ε*", f"{m.bound:.4g} rad attained"
         + ("" if m.guaranteed_bound is None else
            f", {m.guaranteed_bound:.4g} rad guaranteed")
         + f" (T = {m.horizon:g} s, τ = {m.tolerance:g})"],
        ["what binds", m.binding or "nothing below the largest bound searched"],
        ["most sensitive agent", str(margins.most_sensitive_agent)],
    ]
    return _table(None, [[f"<b>{html.escape(a)}</b>", html.escape(b)] for a, b in rows])


STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;
max-width:1200px;padding:1em 2em;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:0.2em}h2{border-bottom:2px solid #ddd;padding-bottom:0.2em;
margin-top:1.6em}
table{border-collapse:collapse;margin:0.6em 0;font-size:0.92em}
td,th{border:1px solid #ccc;padding:0.25em 0.6em;text-align:left;vertical-align:top}
th{background:#f2f2f2}.ok{color:#1a7f37}.bad{color:#b42318}.note{color:#555;font-size:0.9em}
.meta{color:#555;margin-top:0}
.plot{page-break-inside:avoid;break-inside:avoid}
@media print{body{max-width:none;padding:0}.modebar-container{display:none!important}
h2{page-break-after:avoid}section{page-break-inside:auto}}
"""


# Charts are laid out for the screen: fit them to the paper's width before printing, and back.
PRINT_SCRIPT = """
function gtpResize() {
  document.querySelectorAll('.js-plotly-plot').forEach(function (p) { Plotly.Plots.resize(p); });
}
window.addEventListener('beforeprint', gtpResize);
window.addEventListener('afterprint', gtpResize);
"""


def render_html(ctx: DesignContext, spectrum: SpectrumResponse, margins: MarginsResponse,
                curve: MarginCurve, run: SimulationRun, delay: Any = None,
                probabilistic: ProbabilisticResponse | None = None) -> str:
    """The whole page as one string (plotly.js inlined once), titled with the design's name."""
    import plotly.io as pio
    from plotly.offline import get_plotlyjs

    def plot(fig: Any, div: str) -> str:
        body = pio.to_html(fig, full_html=False, include_plotlyjs=False, config=PLOT_CONFIG,
                           div_id=div)
        return f'<div class="plot">{body}</div>'

    title = ctx.design.name or "design"
    pair = run.pair.index
    agents = sensitive_first(margins.sensitivity, REPORT_AGENTS)
    plane, error, shown = trajectory_figures(ctx, run, agents)
    more = (f'<p class="note">The {shown} most sensitive of {run.trajectory.layout.n} agents '
            f"are drawn, most sensitive first ({', '.join(map(str, agents))}).</p>"
            if shown < run.trajectory.layout.n else
            '<p class="note">Agents in order of sensitivity, most sensitive first.</p>')
    info = run.trajectory
    sim_note = (f"t_sim = {info.times[-1]:g} s, {info.steps} RK4 steps, positions sampled at "
                f"{info.times.size} times; initial positions: {html.escape(run.positions_source)}")
    from gtp.core.tasks.simulate import response  # the same metrics `gtp simulate` prints

    controllers = response(ctx, run, with_series=False).controllers
    sections = [
        f"<h1>gtp report: {html.escape(title)}</h1>", _meta(ctx),
        _summary(spectrum, margins, pair),
        '<section id="requirements"><h2>Requirements</h2>', requirements_table(ctx),
        "</section>",
        '<section id="digraph-section"><h2>The weighted digraph</h2>',
        plot(digraph_figure(ctx, margins.sensitivity), "digraph"), "</section>",
        "<section><h2>Spectrum and feasible pairs</h2>",
        plot(spectrum_figure(spectrum, pair), "spectrum"),
        '<div id="pairs">', pairs_table(ctx, spectrum, pair, margins), "</div></section>",
        "<section><h2>Annuli and trajectories</h2>", f'<p class="note">{sim_note}</p>', more,
        plot(plane, "trajectories"), plot(error, "errors"), "</section>",
        "<section><h2>Robustness margin</h2>", plot(margin_figure(curve, margins.margin),
                                                     "margin-curve"),
        '<h3>What binds</h3><div id="binding">', binding_table(margins), "</div>",
        '<h3>Per-agent tolerances</h3><div id="per-agent">', per_agent_table(margins),
        "</div>",
        '<h3 id="witness-title">The worst case</h3>', plot(witness_figure(margins), "witness"),
        '<h3>How the eigenvalues move across the box</h3>',
        plot(eigenvalue_motion_figure(ctx, margins), "eigen-motion")
        if ctx.network.n <= MOTION_AGENTS else
        f'<p class="note">Not drawn above {MOTION_AGENTS} agents (one dense eigenvalue '
        "problem per point).</p>",
        "</section><section><h2>Sensitivities</h2>",
        plot(sensitivity_figure(margins.sensitivity, spectrum.pairs[pair].omega),
             "sensitivity"),
        "</section><section><h2>Controller comparison</h2>", controller_table(controllers),
        '<p class="note">Errors are distances to the reference trajectory (θ_i = θ_f, no '
        "disturbance); relative effort is divided by the largest among the controllers; "
        "a formation is kept when both critical mode amplitudes end within "
        f"[1/(1+τ), 1+τ], τ = {ctx.design.uncertainty.tolerance:g}; it holds when their drift "
        f"(the slope of ln r_k over the last half) times T = {ctx.design.uncertainty.horizon:g} s"
        " stays within ln(1+τ): a one-time rescaling while the angle errors settle is "
        "allowed.</p>", plot(mode_drift_figure(run), "mode-drift"), "</section>",
    ]
    if delay is not None:
        sections += ['<section id="delay"><h2>Communication delay</h2>', delay_section(delay),
                     "</section>"]
    if probabilistic is not None:
        sections += ['<section id="probabilistic"><h2>Probabilistic margin</h2>',
                     probabilistic_section(probabilistic), "</section>"]
    return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>gtp report: {html.escape(title)}</title><style>{STYLE}</style>"
            f"<script>{get_plotlyjs()}</script></head><body>" + "".join(sections)
            + f"<script>{PRINT_SCRIPT}</script></body></html>")


def build_report(ctx: DesignContext, run: SimulationRun, spectrum: SpectrumResponse,
                 margins: MarginsResponse, delay: Any = None,
                 probabilistic: ProbabilisticResponse | None = None) -> str:
    """The report; ``delay`` and ``probabilistic``: the analysis's results, shown when given."""
    curve = margin_curve(ctx, margins.margin.bound)
    return render_html(ctx, spectrum, margins, curve, run, delay, probabilistic)


def report_html(design: DesignDocument | DesignContext) -> str:
    """The report of one design as HTML text, computing everything it shows (the Python API's
    entry point)."""
    from gtp.core.tasks import run_task
    from gtp.core.tasks.simulate import run_simulation

    ctx = design if isinstance(design, DesignContext) else DesignContext(design)
    spectrum, margins = run_task("spectrum", ctx), run_task("margins", ctx)
    assert isinstance(spectrum, SpectrumResponse) and isinstance(margins, MarginsResponse)
    return build_report(ctx, run_simulation(ctx, REPORT_SEGMENTS), spectrum, margins,
                        probabilistic=probabilistic_for(ctx))


def prepare_path(path: Path) -> None:
    """Create the report's folder up front, so a bad path (or a missing plotly) fails before the
    simulation."""
    if importlib.util.find_spec("plotly") is None:
        raise InvalidDesign("--html", "the report needs plotly: pip install 'gtp[report]'")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidDesign("--html", f"cannot create {path.parent} ({err.strerror or err})"
                            ) from None


def write_report(path: Path, text: str) -> None:
    try:
        prepare_path(path)
        path.write_text(text, encoding="utf-8")
    except OSError as err:
        raise InvalidDesign("--html", f"cannot write {path} ({err.strerror or err})") from None
