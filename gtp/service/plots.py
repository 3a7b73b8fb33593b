"""The paper's figures regenerated from one simulation run (matplotlib, Agg backend, PNG).

Imported only when figures are asked for (matplotlib is slow to import).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from gtp.analysis.errors import InvalidDesign
from gtp.analysis.metrics import gain_matrices, positions
from gtp.service.tasks.context import DesignContext
from gtp.solvers.comparison import SimulationRun, gain_angles

STYLE: dict[str, dict[str, Any]] = {
    "reference": {"color": "black", "linestyle": "--", "label": "reference"},
    "dob": {"color": "tab:blue", "label": "DOB"},
    "isc": {"color": "tab:orange", "label": "ISC"},
    "mrac": {"color": "tab:green", "label": "MRAC"},
    "fixed": {"color": "tab:red", "label": "fixed gains"},
}
EIGEN_SAMPLES = 300  # time samples of the eigenvalue migration (Fig. 11)


def _save(fig: Figure, directory: Path, name: str) -> str:
    fig.savefig(directory / name, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return name


def _spectrum(ctx: DesignContext, run: SimulationRun) -> Figure:
    """Fig. 2/5: eigenvalues of -L with their convex hull and the chosen pair; eigenvalues of
    A(theta_f) with the four on the imaginary axis."""
    mu = ctx.spectrum.eigenvalues
    pair = run.pair
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax1.scatter(mu.real, mu.imag, color="tab:blue", zorder=3, label="mu_i (eigenvalues of -L)")
    ax1.plot([pair.mu_a.real, pair.mu_b.real], [pair.mu_a.imag, pair.mu_b.imag], color="tab:red",
             linewidth=2, label=f"pair {pair.index}: (mu_a, mu_b)")
    ax1.axhline(0, color="grey", linewidth=0.5)
    ax1.axvline(0, color="grey", linewidth=0.5)
    ax1.set(xlabel="Re mu (1/s)", ylabel="Im mu (1/s)", title="Spectrum of -L")
    ax1.legend(loc="best", fontsize=8)
    net = ctx.network
    n = net.n
    lam = np.linalg.eigvals(net.system_matrix(np.full(n, pair.theta_f), np.full(n, pair.g_f)))
    critical = np.abs(lam.real) < 1e-6 * max(1.0, float(np.abs(lam).max()))
    ax2.scatter(lam.real[~critical], lam.imag[~critical], color="tab:blue", s=18,
                label="eigenvalues of A(theta_f)")
    ax2.scatter(lam.real[critical], lam.imag[critical], color="tab:red", marker="x", s=60,
                label="+-i omega_a, +-i omega_b")
    ax2.axvline(0, color="grey", linewidth=0.8)
    ax2.set(xlabel="Re lambda (1/s)", ylabel="Im lambda (rad/s)",
            title=f"Eigenvalue placement: theta_f = {pair.theta_f:.4f} rad, g_f = {pair.g_f:.4f}")
    ax2.legend(loc="best", fontsize=8)
    return fig


def _reference_patterns(run: SimulationRun) -> Figure:
    """Fig. 5 (left): every agent's reference pattern."""
    traj = run.trajectory
    ref = positions(traj.states, traj.layout, "reference")  # (T, n, d)
    fig = plt.figure(figsize=(6.5, 5.5))
    ax: Any = fig.add_subplot(projection="3d" if traj.layout.dimension == 3 else None)
    for i in range(ref.shape[1]):
        ax.plot(*ref[:, i, :].T, linewidth=0.8, label=f"agent {i}")
    ax.set(xlabel="x", ylabel="y", title="Reference patterns (theta_i = theta_f, no disturbance)")
    if traj.layout.dimension == 3:
        ax.set_zlabel("z")
    ax.legend(loc="upper left", fontsize=7)
    return fig


def _agent0_3d(run: SimulationRun) -> Figure:
    """Fig. 7: agent 0's pattern under each controller, against the reference."""
    traj, lay = run.trajectory, run.trajectory.layout
    systems = lay.systems[1:]
    fig = plt.figure(figsize=(4.2 * max(1, len(systems)), 4.2))
    ref = positions(traj.states, lay, "reference")[:, 0, :]
    three = lay.dimension == 3
    for k, system in enumerate(systems):
        ax: Any = fig.add_subplot(1, max(1, len(systems)), k + 1,
                                  projection="3d" if three else None)
        path = positions(traj.states, lay, system)[:, 0, :]
        ax.plot(*ref.T, **STYLE["reference"], linewidth=0.8)
        ax.plot(*path.T, color=STYLE[system]["color"], linewidth=0.8, label=STYLE[system]["label"])
        ax.set(title=f"agent 0: {STYLE[system]['label']}", xlabel="x", ylabel="y")
        if three:
            ax.set_zlabel("z")
        ax.legend(loc="upper left", fontsize=7)
    return fig


def _agent0_xyz(run: SimulationRun) -> Figure:
    """Fig. 8: agent 0's x, y, z components over time."""
    traj, lay = run.trajectory, run.trajectory.layout
    fig, axes = plt.subplots(lay.dimension, 1, figsize=(10, 2.4 * lay.dimension), sharex=True)
    for system in lay.systems:
        path = positions(traj.states, lay, system)[:, 0, :]
        for c, ax in enumerate(np.atleast_1d(axes)):
            ax.plot(traj.times, path[:, c], linewidth=0.8, **STYLE[system])
    for c, ax in enumerate(np.atleast_1d(axes)):
        ax.set_ylabel("xyz"[c])
    np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=7, ncol=5)
    np.atleast_1d(axes)[0].set_title("Agent 0: position components")
    np.atleast_1d(axes)[-1].set_xlabel("t (s)")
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
    fig, axes = plt.subplots(d, d, figsize=(11, 8), sharex=True)
    for system in lay.systems[1:]:
        mats = agent0_gain_matrix(run, system)
        for r in range(d):
            for c in range(d):
                axes[r, c].plot(traj.times, mats[:, r, c], linewidth=0.7, **STYLE[system])
    for r in range(d):
        for c in range(d):
            axes[r, c].set_title(f"A_0[{r}][{c}]", fontsize=9)
    for c in range(d):
        axes[-1, c].set_xlabel("t (s)")
    axes[0, 0].legend(loc="best", fontsize=7)
    fig.suptitle("Agent 0's gain matrix A_0 = -g(theta_0) I - L_00 R(theta_0) (+ dK_p for MRAC)")
    return fig


def _theta_effort(run: SimulationRun) -> Figure:
    """Fig. 10: theta_0(t) and the accumulated control effort of the robust controllers."""
    traj, lay = run.trajectory, run.trajectory.layout
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    top.axhline(float(run.params.theta_f), **STYLE["reference"])
    for system in lay.systems[1:]:
        top.plot(traj.times, gain_angles(run, system, traj.times)[:, 0], linewidth=0.8,
                 color=STYLE[system]["color"], label=STYLE[system]["label"])
        if system in ("dob", "isc"):
            effort = traj.states[lay.slices[(system, "effort")]][0]
            bottom.plot(traj.times, effort, **STYLE[system])
    top.set(ylabel="theta_0 (rad)", title="Agent 0's gain angle (theta_f dashed)")
    top.legend(loc="best", fontsize=7)
    bottom.set(xlabel="t (s)", ylabel="int_0^t u_0^2 dt (rad^2/s^3)",
               title="Agent 0's accumulated control effort")
    bottom.legend(loc="best", fontsize=7)
    return fig


def _eigen_migration(ctx: DesignContext, run: SimulationRun) -> Figure:
    """Fig. 11: the two rightmost upper-half-plane eigenvalues of A(theta(t)) under DOB and ISC
    (circle: start, cross: end)."""
    traj = run.trajectory
    net, prm = ctx.network, run.params
    pick = np.unique(np.linspace(0, traj.times.size - 1, EIGEN_SAMPLES).astype(int))
    fig, ax = plt.subplots(figsize=(7, 5))
    for system in (s for s in ("dob", "isc") if s in traj.layout.systems):
        theta = gain_angles(run, system, traj.times[pick])
        paths = []
        for th in theta:
            gains = np.real(complex(prm.mu_re, prm.mu_im) * np.exp(1j * th))
            lam = np.linalg.eigvals(net.system_matrix(th, gains))
            upper = lam[lam.imag > 1e-9]
            chosen = upper[np.argsort(-upper.real)[:2]]
            paths.append(chosen[np.argsort(chosen.imag)])  # by frequency: keeps each mode's path
        path = np.array(paths)
        for k in range(path.shape[1]):
            ax.plot(path[:, k].real, path[:, k].imag, color=STYLE[system]["color"],
                    linewidth=0.9, label=STYLE[system]["label"] if k == 0 else None)
            ax.plot(path[0, k].real, path[0, k].imag, "o", color=STYLE[system]["color"],
                    fillstyle="none")
            ax.plot(path[-1, k].real, path[-1, k].imag, "x", color=STYLE[system]["color"])
    ax.axvline(0, color="grey", linewidth=0.8)
    ax.set(xlabel="Re lambda (1/s)", ylabel="Im lambda (rad/s)",
           title="Critical eigenvalues of A(theta(t)) (o start, x end)")
    ax.legend(loc="best", fontsize=8)
    return fig


def prepare_directory(directory: Path) -> None:
    """Create the figures' directory up front, so a bad path fails before the simulation."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidDesign("--plots", f"cannot create {directory}: {err.strerror}") from None


def write_figures(ctx: DesignContext, run: SimulationRun, directory: Path) -> list[str]:
    """Write every figure into ``directory`` (created); returns the file names."""
    prepare_directory(directory)
    systems = run.trajectory.layout.systems
    files = [
        _save(_spectrum(ctx, run), directory, "fig02_05_spectrum.png"),
        _save(_reference_patterns(run), directory, "fig05_reference_patterns.png"),
    ]
    if len(systems) > 1:
        files += [
            _save(_agent0_3d(run), directory, "fig07_agent0_pattern.png"),
            _save(_agent0_xyz(run), directory, "fig08_agent0_components.png"),
            _save(_gain_matrix(run), directory, "fig09_agent0_gain_matrix.png"),
            _save(_theta_effort(run), directory, "fig10_theta_effort.png"),
        ]
    if "dob" in systems or "isc" in systems:
        files.append(_save(_eigen_migration(ctx, run), directory, "fig11_eigen_migration.png"))
    return files
