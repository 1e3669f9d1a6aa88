"""Issue 28, the estimator: the spread that sets the detector's threshold, the l1 gain of the
residual filter from the true unmodelled acceleration d to its estimate d_hat.

References:

- the filter itself, run on a simulated exact plant (its own ``step``, not the matrix A that
  :meth:`TaskSpaceKalman.disturbance_l1` powers): the response of d_hat to a one-step impulse
  of d, whose absolute sum is the l1 gain; and the worst input of amplitude 1 (the signs of
  that response, reversed in time), which must drive d_hat to exactly the gain;
- the values the detector's docstring states (1.13 for the Gaussian sensor);
- the thresholds: with the noise margins at zero, every bound of the detector is the healthy
  one times the spread (the docstring's rule), so the largest ratio of a run falls by exactly
  that factor.
"""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.taskspace.estimator import KALMAN_SETTLE, TaskSpaceKalman
from clfadapt.taskspace.fault_detect import DetectorNoise, ResidualDetector, estimator_noise

DT = 1e-3
GAUSS = (1e-5, 1e-3)  # --noise 1e-5,1e-3: the sensor of the docstring's table


def _respond(kf: TaskSpaceKalman, d: np.ndarray) -> np.ndarray:
    """d_hat (x axis) after each step of an exact plant v+ = v + dt d, p+ = p + dt v+ from
    rest, measured without noise (the model's a = 0), fed through ``kf.step``."""
    kf.reset()
    p = v = 0.0
    kf.step(p, 0.0, v, 0.0, 0.0, 0.0)  # the first call initialises from the measurement
    out = np.empty(d.size)
    for n, dn in enumerate(d):
        v += DT * dn
        p += DT * v
        kf.step(p, 0.0, v, 0.0, 0.0, 0.0)
        out[n] = kf.disturbance()[0]
    return out


def _l1_by_simulation(kf: TaskSpaceKalman) -> tuple[float, np.ndarray]:
    n = int(np.ceil(40.0 * KALMAN_SETTLE / DT))
    imp = np.zeros(n)
    imp[0] = 1.0
    h = _respond(kf, imp)
    return float(np.sum(np.abs(h))), h


@pytest.mark.parametrize("velocity_measured", [True, False])
@pytest.mark.parametrize("settle", [0.025, 0.05])
def test_spread_is_the_l1_gain_of_the_simulated_filter(velocity_measured: bool,
                                                       settle: float) -> None:
    from clfadapt.taskspace.estimator import bandwidth_q

    noise = GAUSS if velocity_measured else (2.3e-6, 0.0)
    kf = TaskSpaceKalman(DT, noise, velocity_measured=velocity_measured,
                         q=bandwidth_q(DT, noise, velocity_measured, settle=settle))
    l1, h = _l1_by_simulation(kf)
    assert kf.disturbance_l1() == pytest.approx(l1, rel=1e-9)
    assert estimator_noise(kf).spread == pytest.approx(l1, rel=1e-9)
    # the step response ends at 1 and overshoots: the gain is above 1
    assert float(np.sum(h)) == pytest.approx(1.0, abs=1e-6) and l1 > 1.0 + 1e-3
    # the l1 gain is reached: |d| <= 1 with the signs of h reversed drives d_hat to it
    worst = np.sign(h[::-1])
    assert _respond(kf, worst)[-1] == pytest.approx(l1, rel=1e-9)


def test_the_documented_spread_of_the_gaussian_sensor() -> None:
    """fault_detect's docstring: spread = 1.13 for the Gaussian sensor (the 25 ms filter)."""
    kf = TaskSpaceKalman(DT, GAUSS, velocity_measured=True)
    assert round(_l1_by_simulation(kf)[0], 2) == 1.13
    assert round(estimator_noise(kf).spread, 2) == 1.13


def test_the_run_layers_detector_takes_the_spread_of_its_residual_filter() -> None:
    """A detecting supervisor behind the estimator: its threshold's spread is the l1 gain of
    the filter its residual comes from (the fast one), by simulation."""
    from clfadapt.run.imperfections import attach_estimator
    from clfadapt.sim.estimator_stage import make_estimator
    from clfadapt.taskspace.fault_aware import FaultAwareController

    stage = make_estimator(DT, GAUSS, True, detect=True)
    ctrl = FaultAwareController(mode="detect", dt=DT)
    attach_estimator(ctrl, stage, True)
    fast = stage.residual_filter()
    assert ctrl.residual_source is stage
    assert ctrl.detector.noise.spread == pytest.approx(_l1_by_simulation(fast)[0], rel=1e-9)
    slow = stage.kalman
    assert slow is not fast
    assert abs(_l1_by_simulation(slow)[0] - _l1_by_simulation(fast)[0]) > 1e-3


def _max_ratio(spread: float) -> float:
    """The largest ratio of a seeded run of the noisy detector with the noise margins at 0."""
    nz = DetectorNoise(d_std=0.0, dchange_std=0.0, v_std=0.0, k=6.0, spread=spread)
    det = ResidualDetector(DT, coulomb=(0.02, 0.03, 0.025), noise=nz)
    rng = np.random.default_rng(5)
    J = [[5.0, 1.0], [-3.0, 4.0], [-2.0, -5.0]]
    for n in range(60):
        x2 = rng.normal(scale=0.05, size=2)
        chat = tuple(rng.normal(scale=2.0, size=4))
        det.store([[1.0, 0.1], [0.1, 1.3]], J, 0.0, 0.0, float(x2[0]), float(x2[1]), chat,
                  [0.02, 0.01, 0.015])
        r = rng.normal(scale=0.05, size=2)
        det.check_residual(n * DT, float(r[0]), float(r[1]), float(x2[0]) * 0.9,
                           float(x2[1]) * 1.1, [False, False, False])
    assert not det.declared
    return det.max_ratio


@pytest.mark.parametrize("spread", [1.13, 2.5])
def test_the_spread_multiplies_every_healthy_bound(spread: float) -> None:
    base = _max_ratio(1.0)
    assert 0.05 < base < 1.0
    assert _max_ratio(spread) == pytest.approx(base / spread, rel=1e-12)
