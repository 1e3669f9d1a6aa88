"""The m-axis Kalman filter (:mod:`clfadapt.taskspace.estimator_nd`) against the 2-D one and
against a simulated exact plant."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.taskspace.estimator import TaskSpaceKalman
from clfadapt.taskspace.estimator_nd import KalmanND, task_noise


@pytest.mark.parametrize("vel", [True, False])
def test_two_axes_are_the_planar_filter_step_for_step(vel: bool) -> None:
    rng = np.random.default_rng(3)
    noise = (1e-5, 1e-3)
    a = TaskSpaceKalman(1e-3, noise, velocity_measured=vel, q=0.1)
    b = KalmanND(2, 1e-3, noise, velocity_measured=vel, q=0.1)
    for _ in range(300):
        z1, z2, acc = rng.normal(size=2) * 1e-3, rng.normal(size=2) * 1e-2, rng.normal(size=2)
        ra = a.step(*z1, *z2, *acc)
        p, v = b.step(z1, z2, acc)
        np.testing.assert_allclose([*p, *v], ra, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(b.disturbance(), a.disturbance(), rtol=1e-12, atol=1e-18)


def test_a_constant_disturbance_is_estimated_on_three_axes() -> None:
    """An exact plant p'' = a + d with d constant and noisy positions: d^ -> d."""
    dt, d = 1e-3, np.array([0.3, -0.2, 0.5])
    kf = KalmanND(3, dt, (1e-6, 0.0), velocity_measured=False, settle=0.05)
    rng = np.random.default_rng(0)
    p, v = np.zeros(3), np.zeros(3)
    a = np.zeros(3)
    for _ in range(2000):
        kf.step(p + rng.normal(0, 1e-6, 3), v, a)
        a = -4.0 * p - 4.0 * v  # any known command
        v = v + dt * (a + d)
        p = p + dt * v
    np.testing.assert_allclose(kf.disturbance(), d, atol=0.02)


def test_task_noise_by_hand() -> None:
    Jx = np.array([[1.0, 2.0], [0.0, 3.0], [2.0, 2.0]])
    # per axis: sqrt(1 + 4) s, sqrt(9) s, sqrt(8) s -> the largest is 3 s
    assert task_noise(Jx, 0.1) == pytest.approx(0.3)
    assert task_noise(Jx, np.array([0.1, 0.0])) == pytest.approx(0.2)


def test_refusals() -> None:
    with pytest.raises(ConfigurationError, match="stated noise > 0"):
        KalmanND(3, 1e-3, (0.0, 0.0), velocity_measured=False)
    with pytest.raises(ConfigurationError, match="dt > 0"):
        KalmanND(3, 0.0, (1e-5, 0.0), velocity_measured=False)
