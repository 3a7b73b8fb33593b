"""The seeded disturbance of eq. 49: reproducible, held on its own clock, independent of dt."""

from __future__ import annotations

import numpy as np
import pytest

from gtp.analysis.disturbance import Disturbance
from gtp.errors import InvalidDesign


def _dist(seed: int = 0, noise_std: float = 0.01, t_sim: float = 10.0) -> Disturbance:
    return Disturbance(
        delta=np.array([-0.08, 0.115]), omega=np.array([14.8, 25.0]),
        step_times=np.array([4.292, 2.632]), step_sizes=np.array([0.1, -0.2]),
        noise_std=noise_std, noise_rate=100.0, seed=seed, t_sim=t_sim,
    )


def test_same_seed_same_values_and_other_seed_differs() -> None:
    t = np.linspace(0.0, 10.0, 777)
    assert np.array_equal(_dist(3)(t), _dist(3)(t))
    assert not np.allclose(_dist(3)(t), _dist(4)(t))


def test_noise_is_held_on_its_own_clock() -> None:
    dist = _dist()
    fine = dist.piecewise(np.arange(0.0, 1.0, 1e-4) + 5e-5)
    coarse = dist.piecewise(np.arange(0.0, 1.0, 1e-3) + 5e-4)
    # Every value seen on the fine grid is the one seen on the coarse grid in the same hold slot.
    assert np.array_equal(fine[::10], coarse)
    slots = np.unique(fine, axis=0)
    assert slots.shape[0] == 100  # 100 Hz over 1 s, steps not yet active


def test_noise_statistics() -> None:
    dist = _dist(noise_std=0.02, t_sim=200.0)
    table = dist.noise_table
    assert table.shape == (20001, 2)
    assert table.std() == pytest.approx(0.02, rel=0.02)
    assert abs(table.mean()) < 0.001


def test_step_and_sine_parts() -> None:
    dist = _dist(noise_std=0.0)
    before, after = dist.piecewise(np.array([4.2919, 4.2921]))[:, 0]
    assert (before, after) == (0.0, 0.1)
    assert dist.smooth(np.array([0.3]))[0, 1] == pytest.approx(0.115 * np.sin(25.0 * 0.3))
    assert np.array_equal(dist.switch_times(), np.array([2.632, 4.292]))


def test_switch_times_include_the_noise_clock() -> None:
    times = _dist().switch_times()
    assert times.size == 999 + 2  # 100 Hz over 10 s, plus the two (off-clock) step times
    assert np.all(np.diff(times) > 0)


def test_rejects_wrong_lengths_and_bad_noise() -> None:
    with pytest.raises(InvalidDesign, match=r"^omega: "):  # the parameter, not the field
        Disturbance(np.zeros(2), np.zeros(3), np.zeros(2), np.zeros(2), 0.0, 1.0, 0, 1.0)
    with pytest.raises(InvalidDesign, match="noise_rate"):
        Disturbance(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.0, 0.0, 0, 1.0)
