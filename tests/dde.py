"""An independent delay-equation integrator for the delay tests: the full real dn-dimensional
formation (Kronecker products with the real rotation, no block split, no characteristic matrix)
by the method of steps, RK4 with cubic Hermite interpolation of the stored history.

``x'(t) = F0 x(t) + F1 x(t - h)``:
neighbours ``F0 = -g I - D (x) R, F1 = A (x) R``; relative ``F0 = -g I, F1 = -L (x) R``.
The step divides h (``h = m dt``), so the delayed argument of the RK4 stages is a grid point or
a midpoint between two, where the Hermite cubic through (x, x') at both ends is fourth-order
accurate, like RK4 itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gtp.analysis.network import Network
from gtp.analysis.rotation import rotation

History = Callable[[float], NDArray[np.float64]]


@dataclass(frozen=True)
class Trajectory:
    times: NDArray[np.float64]
    states: NDArray[np.float64]  # (steps + 1, dn)


def delayed_system(network: Network, theta: float, gain: float, model: str
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(F0, F1) of the real delayed formation (module docstring)."""
    lap, d = network.laplacian, network.dimension
    rot = rotation(theta, network.axis, d)
    adjacency = -lap.copy()
    np.fill_diagonal(adjacency, 0.0)
    eye = np.eye(network.n * d)
    if model == "neighbours":
        f0 = -gain * eye - np.kron(np.diag(np.diag(lap)), rot)
        f1 = np.kron(adjacency, rot)
    else:
        f0, f1 = -gain * eye, -np.kron(lap, rot)
    return np.asarray(f0, dtype=np.float64), np.asarray(f1, dtype=np.float64)


def integrate(f0: NDArray[np.float64], f1: NDArray[np.float64], h: float, history: History,
              t_end: float, per_delay: int) -> Trajectory:
    """Method of steps with RK4, ``dt = h / per_delay``, history for t <= 0."""
    dt = h / per_delay
    steps = int(np.ceil(t_end / dt))
    past = np.array([history(-k * dt) for k in range(per_delay, -1, -1)])  # t = -h .. 0
    past_slope = np.array([_history_slope(history, -k * dt, dt) for k in range(per_delay, -1, -1)])
    x = np.empty((steps + per_delay + 1, f0.shape[0]))
    dx = np.empty_like(x)
    x[:per_delay + 1], dx[:per_delay + 1] = past, past_slope

    def delayed(k: int, half: bool) -> NDArray[np.float64]:
        """x at grid index k (- h already applied) or at the midpoint k + 1/2 (Hermite)."""
        if not half:
            return np.asarray(x[k])
        return np.asarray(0.5 * (x[k] + x[k + 1]) + dt / 8.0 * (dx[k] - dx[k + 1]))

    for step in range(steps):
        k = step + per_delay  # index of the current time
        lag = k - per_delay
        y = x[k]
        k1 = f0 @ y + f1 @ x[lag]
        mid = delayed(lag, True)
        k2 = f0 @ (y + 0.5 * dt * k1) + f1 @ mid
        k3 = f0 @ (y + 0.5 * dt * k2) + f1 @ mid
        k4 = f0 @ (y + dt * k3) + f1 @ x[lag + 1]
        x[k + 1] = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        dx[k + 1] = f0 @ x[k + 1] + f1 @ x[lag + 1]  # the slope the Hermite cubic uses
    times = dt * np.arange(-per_delay, steps + 1, dtype=np.float64)
    return Trajectory(np.asarray(times[per_delay:], dtype=np.float64), x[per_delay:])


def _history_slope(history: History, t: float, dt: float) -> NDArray[np.float64]:
    """The history's derivative (central difference on a smooth history)."""
    eps = 1e-4 * dt
    return (history(t + eps) - history(t - eps)) / (2.0 * eps)


def growth_rate(traj: Trajectory, start_fraction: float = 0.5) -> float:
    """Least-squares slope of ln ||x(t)|| over the last part of the run."""
    keep = traj.times >= start_fraction * traj.times[-1]
    logs = np.log(np.linalg.norm(traj.states[keep], axis=1))
    slope = np.polyfit(traj.times[keep], logs, 1)[0]
    return float(slope)
