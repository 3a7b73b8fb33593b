"""Seeded gain-angle disturbance (paper eq. 49).

``d_i(t) = delta_i sin(omega_i t) + s_i U(t - t_i) + w_i(t)``: a sine, a step at ``t_i`` and white
noise ``w_i`` held piecewise constant for ``1 / noise_rate`` seconds. The noise table is drawn from
``numpy.random.default_rng(seed)`` on the noise clock, never on the integration grid, so the same
seed gives the same disturbance at every ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from gtp.errors import InvalidDesign


@dataclass(frozen=True)
class Disturbance:
    """Per-agent parameters (length n arrays) of eq. 49 over ``[0, t_sim]``; ``step_times`` in s."""

    delta: NDArray[np.float64]
    omega: NDArray[np.float64]
    step_times: NDArray[np.float64]
    step_sizes: NDArray[np.float64]
    noise_std: float
    noise_rate: float
    seed: int
    t_sim: float

    def __post_init__(self) -> None:
        n = self.delta.size
        for name in ("omega", "step_times", "step_sizes"):
            if getattr(self, name).shape != (n,):
                raise InvalidDesign(name, f"needs one value per agent ({n})")
        if self.noise_std < 0 or not math.isfinite(self.noise_std):
            raise InvalidDesign("noise_std", "must be a finite number >= 0")
        if self.noise_rate <= 0 or not math.isfinite(self.noise_rate):
            raise InvalidDesign("noise_rate", "must be a finite number > 0 (Hz)")

    @property
    def n(self) -> int:
        return int(self.delta.size)

    @cached_property
    def noise_table(self) -> NDArray[np.float64]:
        """Held noise values, row k for ``t in [k / rate, (k + 1) / rate)``; shape (m, n)."""
        m = math.floor(self.t_sim * self.noise_rate + 1e-9) + 1
        rng = np.random.default_rng(self.seed)
        return self.noise_std * rng.standard_normal((m, self.n))

    def noise_switches(self) -> NDArray[np.float64]:
        """Times in (0, t_sim) at which the held noise changes value."""
        if self.noise_std == 0.0:
            return np.zeros(0)
        k = np.arange(1, self.noise_table.shape[0])
        times = k / self.noise_rate
        return times[times < self.t_sim]

    def switch_times(self) -> NDArray[np.float64]:
        """Every time in (0, t_sim) at which the piecewise-constant part jumps."""
        steps = self.step_times[(self.step_times > 0) & (self.step_times < self.t_sim)]
        return np.unique(np.concatenate([steps, self.noise_switches()]))

    def piecewise(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Step plus held noise at times ``t`` (right-continuous), shape (len(t), n)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        step = self.step_sizes[None, :] * (t[:, None] >= self.step_times[None, :])
        k = np.clip(np.floor(t * self.noise_rate + 1e-9).astype(np.int64), 0,
                    self.noise_table.shape[0] - 1)
        return step + self.noise_table[k]

    def smooth(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The sine part ``delta_i sin(omega_i t)``, shape (len(t), n)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return self.delta[None, :] * np.sin(self.omega[None, :] * t[:, None])

    def __call__(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """``d_i(t)`` (eq. 49), shape (len(t), n)."""
        return self.smooth(t) + self.piecewise(t)
