"""The paper's figures regenerated from one simulation run (matplotlib, Agg, PNG), drawn so that
every series stays visible: errors against the reference beside the overlays, distinct colours
*and* line styles, shared limits across panels, mathtext labels with units, legends outside the
data.

Imported only when figures are asked for (matplotlib is slow to import). Figures are built with
``matplotlib.figure.Figure`` (no pyplot state).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from numpy.typing import NDArray

from gtp.analysis.metrics import gain_matrices, positions
from gtp.analysis.network import gain_for_angle
from gtp.analysis.rotation import pattern_plane
from gtp.analysis.simulation import angle_state, uncorrected
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign
from gtp.figures.style import draw_order, matplotlib_style
from gtp.figures.style import style as system_style
from gtp.solvers.comparison import SimulationRun, gain_angles

EIGEN_SAMPLES = 300  # time samples of the eigenvalue migration (Fig. 11)
DPI = 110
POS = "(m)"  # positions are in the design's length unit


def _figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), layout="constrained")


def _save(fig: Figure, directory: Path, name: str) -> str:
    path = directory / name
    try:
        fig.savefig(path, dpi=DPI)
    except OSError as err:  # a directory or a full device there, a dangling link, /proc/self
        raise InvalidDesign("--plots", f"cannot write {path} ({err.strerror or err})") from None
    return name


def _legend_below(fig: Figure, axes: Axes | None = None, ncol: int = 5) -> None:
    """One legend for the whole figure, outside (below) every panel."""
    source = axes if axes is not None else fig.axes[0]
    handles, labels = source.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    fig.legend(unique.values(), unique.keys(), loc="outside lower center", ncol=ncol,
               fontsize=8, frameon=False)


def _line(ax: Axes, system: str, *data: Any, **extra: Any) -> None:
    style = {k: v for k, v in matplotlib_style(system).items() if k not in extra}
    ax.plot(*data, linewidth=extra.pop("linewidth", system_style(system).width), **style, **extra)


def _drawn(systems: tuple[str, ...]) -> list[str]:
    return draw_order(s for s in systems if s != "reference")


def _edge(ax: Axes, a: complex, b: complex, **style: Any) -> None:
    ax.plot([a.real, b.real], [a.imag, b.imag], **style)


def _spectrum(ctx: DesignContext, run: SimulationRun) -> Figure:
    """Fig. 2/5: eigenvalues of -L with every convex-hull edge (chosen pair, its mirror, other
    feasible pairs, rejected edges numbered with their reason); eigenvalues of A(theta_f) with
    the four on the imaginary axis."""
    mu = ctx.spectrum.eigenvalues
    pairs, pair = ctx.pairs, run.pair
    fig = _figure(11.5, 5.6)
    ax1, ax2 = fig.subplots(1, 2)
    for k, rej in enumerate(pairs.rejected):
        _edge(ax1, rej.mu_a, rej.mu_b, color="grey", linestyle=":", linewidth=1.6,
              label=f"rejected edge {k + 1}: {rej.reason.split(':')[0]}")
        mid = (rej.mu_a + rej.mu_b) / 2
        ax1.annotate(str(k + 1), (mid.real, mid.imag), fontsize=8, color="dimgrey",
                     xytext=(3, 3), textcoords="offset points")
    others = [p.index for p in pairs.pairs if p.index not in (pair.index, pair.mirror_of)]
    for p in pairs.pairs:
        if p.index == pair.index:
            style = {"color": "tab:red", "linewidth": 3.0, "label": f"chosen pair {p.index}: "
                     r"$(\mu_a, \mu_b)$"}
        elif p.index == pair.mirror_of:
            style = {"color": "tab:purple", "linewidth": 2.0, "linestyle": "--",
                     "label": f"mirror (pair {p.index})"}
        else:
            # one legend entry for all the other pairs
            label = f"other feasible pairs ({len(others)})" if p.index == others[0] else None
            style = {"color": "tab:green", "linewidth": 1.6, "label": label}
        _edge(ax1, p.mu_a, p.mu_b, **style)
    ax1.scatter(mu.real, mu.imag, color="tab:blue", zorder=3, s=30,
                label=r"$\mu_i$ (eigenvalues of $-L$)")
    ax1.axhline(0, color="grey", linewidth=0.5)
    ax1.axvline(0, color="grey", linewidth=0.5)
    ax1.set(xlabel=r"$\mathrm{Re}\,\mu$ (1/s)", ylabel=r"$\mathrm{Im}\,\mu$ (1/s)",
            title=r"Spectrum of $-L$ and its convex hull", aspect="equal")
    ax1.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8, frameon=False)
    net = ctx.network
    n = net.n
    lam = np.linalg.eigvals(net.system_matrix(np.full(n, pair.theta_f), np.full(n, pair.g_f)))
    critical = np.abs(lam.real) < 1e-6 * max(1.0, float(np.abs(lam).max()))
    # The four critical eigenvalues ringed (open circles, beneath): a cross used to hide the dots
    # of eigenvalues close to them.
    ax2.scatter(lam.real[critical], lam.imag[critical], s=110, facecolors="none",
                edgecolors="tab:red", linewidths=1.6, zorder=2,
                label=r"$\pm i\omega_a$, $\pm i\omega_b$ (critical)")
    ax2.scatter(lam.real, lam.imag, color="tab:blue", s=18, zorder=3,
                label=r"eigenvalues of $A(\theta_f)$")
    ax2.axvline(0, color="grey", linewidth=0.8)
    ax2.set(xlabel=r"$\mathrm{Re}\,\lambda$ (1/s)", ylabel=r"$\mathrm{Im}\,\lambda$ (rad/s)",
            title=rf"Eigenvalues of $A$: $\theta_f$ = {pair.theta_f:.4f} rad, "
                  rf"$g_f$ = {pair.g_f:.4f} 1/s")
    ax2.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8, frameon=False)
    return fig


def _plane(run: SimulationRun, system: str, agent: int | None = None) -> NDArray[np.float64]:
    """Positions in the pattern plane (xi, eta), (T, n, 2) or (T, 2) for one agent."""
    traj, prm = run.trajectory, run.params
    basis = pattern_plane(np.asarray(prm.axis), traj.layout.dimension)
    path = positions(traj.states, traj.layout, system) @ basis.T
    return path if agent is None else path[:, agent, :]


def _reference_patterns(run: SimulationRun) -> Figure:
    """Fig. 5 (left): every agent's reference pattern, in the plane it turns in."""
    ref = _plane(run, "reference")
    fig = _figure(6.5, 6.2)
    ax = fig.subplots()
    for i in range(ref.shape[1]):
        ax.plot(ref[:, i, 0], ref[:, i, 1], linewidth=0.8, label=f"agent {i}")
    ax.set(xlabel=rf"$\xi$ {POS}", ylabel=rf"$\eta$ {POS}", aspect="equal",
           title=r"Reference patterns ($\theta_i = \theta_f$, no disturbance)")
    _legend_below(fig, ax, ncol=min(ref.shape[1], 6))
    return fig


def _distance(run: SimulationRun, system: str, agent: int) -> NDArray[np.float64]:
    traj = run.trajectory
    ref = positions(traj.states, traj.layout, "reference")[:, agent, :]
    path = positions(traj.states, traj.layout, system)[:, agent, :]
    distance = np.linalg.norm(path - ref, axis=1)
    return np.where(distance > 0.0, distance, np.nan)  # x(0) is shared: nothing on a log axis


def _agent0_pattern(run: SimulationRun) -> Figure:
    """Fig. 7: agent 0 under each controller against the reference (pattern plane, shared limits),
    and below each the distance to the reference over time (shared log axis)."""
    systems = run.trajectory.layout.systems[1:]
    cols = len(systems)
    fig = _figure(3.6 * cols, 7.2)
    axes = fig.subplots(2, cols, squeeze=False, height_ratios=[1.4, 1.0], sharey="row")
    ref = _plane(run, "reference", 0)
    paths = {s: _plane(run, s, 0) for s in systems}
    every = np.concatenate([ref, *paths.values()])
    low, high = every.min(axis=0), every.max(axis=0)
    pad = 0.05 * float((high - low).max())
    for k, system in enumerate(systems):
        top, bottom = axes[0, k], axes[1, k]
        # The reference beneath, the controller above it half transparent: where they coincide
        # (DOB on a ring of 12) both stay visible instead of the dashes burying the controller.
        _line(top, "reference", ref[:, 0], ref[:, 1], zorder=2)
        _line(top, system, paths[system][:, 0], paths[system][:, 1], linewidth=2.0, alpha=0.7,
              zorder=3)
        top.set(xlim=(low[0] - pad, high[0] + pad), ylim=(low[1] - pad, high[1] + pad),
                aspect="equal", title=f"agent 0: {system_style(system).label}",
                xlabel=rf"$\xi$ {POS}", ylabel=rf"$\eta$ {POS}" if k == 0 else None)
        _line(bottom, system, run.trajectory.times, _distance(run, system, 0), linewidth=1.0)
        bottom.set(yscale="log", xlabel="t (s)",
                   ylabel=r"$|p_0 - p_{\mathrm{ref},0}|$ " + POS if k == 0 else None)
        bottom.grid(True, which="major", alpha=0.3)
    _legend_below(fig, _handles_axes(fig, ["reference", *systems]), ncol=cols + 1)
    return fig


def _handles_axes(fig: Figure, systems: list[str]) -> Axes:
    """An invisible axes holding one line per system, for a figure-wide legend."""
    ax = fig.add_axes((0, 0, 0.01, 0.01), in_layout=False)
    ax.set_axis_off()
    for system in systems:
        _line(ax, system, [], [])
    return ax


def _agent0_xyz(run: SimulationRun) -> Figure:
    """Fig. 8: agent 0's x, y, z over time (reference dashed on top), and beside each the
    size of the difference to the reference on a log axis (what the overlay cannot show: fixed
    gains drift by metres while DOB, ISC and MRAC stay within centimetres)."""
    traj, lay = run.trajectory, run.trajectory.layout
    d = lay.dimension
    fig = _figure(12, 2.3 * d + 0.8)
    axes = fig.subplots(d, 2, sharex=True, squeeze=False)
    ref = positions(traj.states, lay, "reference")[:, 0, :]
    for system in _drawn(lay.systems):
        path = positions(traj.states, lay, system)[:, 0, :]
        for c in range(d):
            _line(axes[c, 0], system, traj.times, path[:, c])
            gap = np.abs(path[:, c] - ref[:, c])
            _line(axes[c, 1], system, traj.times, np.where(gap > 0.0, gap, np.nan),
                  linewidth=system_style(system).width * 0.6)
    for c in range(d):
        _line(axes[c, 0], "reference", traj.times, ref[:, c])
        axes[c, 0].set_ylabel(f"${'xyz'[c]}_0$ {POS}")
        axes[c, 1].set_ylabel(f"$|{'xyz'[c]}_0 - {'xyz'[c]}_{{\\mathrm{{ref}},0}}|$ {POS}")
        axes[c, 1].set_yscale("log")
        low, high = axes[c, 1].get_ylim()  # four decades: the zero crossings' dips cut short
        axes[c, 1].set_ylim(max(low, high * 1e-4), high)
        axes[c, 1].grid(True, which="major", alpha=0.3)
    axes[0, 0].set_title("Agent 0: position components")
    axes[0, 1].set_title("Agent 0: size of the difference to the reference (log scale)")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    _legend_below(fig, _handles_axes(fig, list(lay.systems)), ncol=len(lay.systems))
    return fig


def agent0_gain_matrix(run: SimulationRun, system: str) -> NDArray[np.float64]:
    """Agent 0's own gain matrix over the series times, (T, d, d): ``A_0(theta_0(t))``, plus
    ``dK_p`` for MRAC."""
    traj, lay, prm = run.trajectory, run.trajectory.layout, run.params
    theta = gain_angles(run, system, traj.times)[:, 0]
    lii = np.full(theta.size, float(prm.lii[0]))
    mats = gain_matrices(theta[:, None], complex(prm.mu_re, prm.mu_im), lii[:, None],
                         np.asarray(prm.axis), lay.dimension)[:, 0]
    if system == "mrac":
        d, n = lay.dimension, lay.n
        # entry (r, c) of agent i sits at row (r d + c) n + i
        block = traj.states[lay.slices[("mrac", "k_p")]]
        mats = mats + block[0::n].T.reshape(-1, d, d)
    return np.asarray(mats)


def _gain_matrix(run: SimulationRun) -> Figure:
    """Fig. 9: the entries of agent 0's gain matrix over time."""
    traj, lay = run.trajectory, run.trajectory.layout
    d = lay.dimension
    fig = _figure(12, 2.6 * d + 1.2)
    axes = fig.subplots(d, d, sharex=True, squeeze=False)
    for system in _drawn(lay.systems):
        mats = agent0_gain_matrix(run, system)
        for r in range(d):
            for c in range(d):
                _line(axes[r, c], system, traj.times, mats[:, r, c],
                      linewidth=system_style(system).width * 0.7)
    for r in range(d):
        for c in range(d):
            ax = axes[r, c]
            ax.set_title(f"$A_0[{r},{c}]$ (1/s)", fontsize=9)
            ax.yaxis.set_major_locator(MaxNLocator(4))  # few ticks: no colliding labels
            ax.tick_params(labelsize=8)
    for c in range(d):
        axes[-1, c].set_xlabel("t (s)")
    fig.suptitle(r"Agent 0's gain matrix $A_0 = -g(\theta_0)\,I - L_{00}\,R(\theta_0)$ "
                 r"($+\,\Delta K_p$ for MRAC)")
    _legend_below(fig, _handles_axes(fig, list(lay.systems[1:])), ncol=len(lay.systems) - 1)
    return fig


def _theta_effort(run: SimulationRun) -> Figure:
    """Fig. 10: theta_0(t), its distance to theta_f (log scale: DOB and ISC apart), and the
    accumulated control effort: angle input for DOB and ISC, corrective velocity for MRAC (other
    units, its own panel). MRAC corrects the motion, not the angle: its theta_0 is the uncorrected
    one, the same as fixed gains', so the two are drawn once."""
    traj, lay = run.trajectory, run.trajectory.layout
    theta_f = float(run.params.theta_f)
    fig = _figure(12, 7.4)
    axes = fig.subplots(2, 2, sharex=True)
    (angle, distance), (effort, velocity) = axes
    angle.axhline(theta_f, **{**matplotlib_style("reference"), "label": r"$\theta_f$"},
                  linewidth=1.0)
    # MRAC's angle is fixed gains' (both theta_u): drawn once, as fixed gains when both ran.
    angle_systems = [s for s in _drawn(lay.systems) if s != "mrac" or "fixed" not in lay.systems]
    for system in angle_systems:
        theta = gain_angles(run, system, traj.times)[:, 0]
        label = system_style(system).label
        if system in uncorrected() and set(uncorrected()) <= set(lay.systems):
            label = r"fixed gains and MRAC (uncorrected $\theta_u$)"
        _line(angle, system, traj.times, theta, label=label,
              linewidth=system_style(system).width * 0.6)
        gap = np.abs(theta - theta_f)
        _line(distance, system, traj.times, np.where(gap > 0, gap, np.nan), label=label,
              linewidth=system_style(system).width * 0.6)
    angle.set(ylabel=r"$\theta_0$ (rad)", title=r"Agent 0's gain angle $\theta_0$")
    distance.set(ylabel=r"$|\theta_0 - \theta_f|$ (rad)", yscale="log",
                 title=r"Distance to $\theta_f$ (log scale)")
    for system in (s for s in angle_state() if s in lay.systems):
        _line(effort, system, traj.times, traj.states[lay.slices[(system, "effort")]][0])
    effort.set(xlabel="t (s)", ylabel=r"$\int_0^t u_0^2\,dt$ (rad$^2$/s$^3$)",
               title="Accumulated angle input (DOB, ISC)")
    if "mrac" in lay.systems:
        _line(velocity, "mrac", traj.times, traj.states[lay.slices[("mrac", "effort")]][0])
        velocity.set(title="Accumulated corrective velocity (MRAC)",
                     ylabel=r"$\int_0^t |u_0|^2\,dt$ (m$^2$/s)")
    else:
        velocity.set_axis_off()
    velocity.set_xlabel("t (s)")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    handles, labels = [], []
    for ax in (angle, effort, velocity):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8,
               frameon=False)
    return fig


def _critical_path(ctx: DesignContext, run: SimulationRun, system: str,
                   times: NDArray[np.float64]) -> NDArray[np.complex128]:
    """The two rightmost upper-half-plane eigenvalues of A(theta(t)), (T, 2) by frequency."""
    net, prm = ctx.network, run.params
    theta = gain_angles(run, system, times)
    paths = []
    for th in theta:
        gains = gain_for_angle(complex(prm.mu_re, prm.mu_im), th)
        lam = np.linalg.eigvals(net.system_matrix(th, gains))
        upper = lam[lam.imag > 1e-9]
        chosen = upper[np.argsort(-upper.real)[:2]]
        paths.append(chosen[np.argsort(chosen.imag)])  # by frequency: keeps each mode's path
    return np.array(paths)


def _time_marks(times: NDArray[np.float64]) -> list[float]:
    """Times worth marking on an eigenvalue path: 0.1, 1, 10, ... s within the run, and its end."""
    t_end = float(times[-1])
    marks = [10.0 ** k for k in range(-1, 7) if times[1] < 10.0 ** k < 0.95 * t_end]
    return [*marks, t_end]


def _eigen_migration(ctx: DesignContext, run: SimulationRun) -> Figure:
    """Fig. 11: the critical eigenvalues of A(theta(t)) under DOB and ISC, one column each
    (shared limits), one row per mode (o start, x end, + the target i omega), with the times
    0.1, 1, 10, ... s marked along each path and one legend for the figure."""
    from matplotlib.lines import Line2D

    traj = run.trajectory
    last = traj.times.size - 1
    # Half the samples log-spaced from the start, where the angles converge fast.
    pick = np.unique(np.concatenate([np.linspace(0, last, EIGEN_SAMPLES // 2),
                                     np.geomspace(1, last, EIGEN_SAMPLES // 2)]).astype(int))
    times = traj.times[pick]
    marks = _time_marks(times)
    at = [int(np.argmin(np.abs(times - t))) for t in marks]
    systems = [s for s in angle_state() if s in traj.layout.systems]
    fig = _figure(4.8 * len(systems) + 0.6, 7.6)
    axes = fig.subplots(2, len(systems), squeeze=False, sharex="row", sharey="row")
    targets = sorted(abs(w) for w in (run.pair.omega_a, run.pair.omega_b))
    for k, system in enumerate(systems):
        path = _critical_path(ctx, run, system, times)
        color = system_style(system).color
        for mode in range(path.shape[1]):
            ax = axes[1 - mode, k]  # faster mode on top
            z = path[:, mode]
            ax.plot(z.real, z.imag, color=color, linewidth=1.0)
            ax.plot(z[0].real, z[0].imag, "o", color=color, fillstyle="none")
            ax.plot(z[-1].real, z[-1].imag, "x", color=color)
            ax.plot(z[at].real, z[at].imag, ".", color="black", markersize=5, zorder=3)
            for j, t in zip(at[:-1], marks[:-1], strict=True):
                ax.annotate(f"{t:g} s", (z[j].real, z[j].imag), fontsize=7, color="dimgrey",
                            xytext=(4, -8), textcoords="offset points")
            ax.plot(0.0, targets[mode], "+", color="black", markersize=12)
            ax.axvline(0, color="grey", linewidth=0.8)
            ax.set(title=rf"{system_style(system).label}: mode at $|\omega|$ = {targets[mode]:.4g} "
                         "rad/s",
                   xlabel=r"$\mathrm{Re}\,\lambda$ (1/s)",
                   ylabel=r"$\mathrm{Im}\,\lambda$ (rad/s)" if k == 0 else None)
            ax.xaxis.set_major_locator(MaxNLocator(5))
    handles = [Line2D([], [], color=system_style(s).color, label=system_style(s).label)
               for s in systems]
    handles += [Line2D([], [], color="grey", marker="o", fillstyle="none", linestyle="",
                       label="start (t = 0)"),
                Line2D([], [], color="grey", marker="x", linestyle="",
                       label=f"end (t = {marks[-1]:g} s)"),
                Line2D([], [], color="black", marker=".", linestyle="",
                       label="t = 0.1, 1, 10, ... s"),
                Line2D([], [], color="black", marker="+", markersize=10, linestyle="",
                       label=r"target $i|\omega|$")]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8,
               frameon=False)
    fig.suptitle(r"Critical eigenvalues of $A(\theta(t))$ as the gain angles converge")
    return fig


def prepare_directory(directory: Path) -> None:
    """Create the figures' directory up front, so a bad path fails before the simulation."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidDesign("--plots", f"cannot create {directory} ({err.strerror or err})"
                            ) from None


def build_figures(ctx: DesignContext, run: SimulationRun) -> dict[str, Figure]:
    """Every figure the run supports, by file name."""
    systems = run.trajectory.layout.systems
    figures = {"fig02_05_spectrum.png": _spectrum(ctx, run),
               "fig05_reference_patterns.png": _reference_patterns(run)}
    if len(systems) > 1:
        figures |= {"fig07_agent0_pattern.png": _agent0_pattern(run),
                    "fig08_agent0_components.png": _agent0_xyz(run),
                    "fig09_agent0_gain_matrix.png": _gain_matrix(run),
                    "fig10_theta_effort.png": _theta_effort(run)}
    if set(angle_state()) & set(systems):
        figures["fig11_eigen_migration.png"] = _eigen_migration(ctx, run)
    return figures


def write_figures(ctx: DesignContext, run: SimulationRun, directory: Path) -> list[str]:
    """Write every figure into ``directory`` (created); returns the file names."""
    prepare_directory(directory)
    return [_save(fig, directory, name) for name, fig in build_figures(ctx, run).items()]
