"""The noise row over seeds, not a seed (issue 24): ``--noise 1e-5,1e-3 --estimator kalman``
for 30 s must end within 0.02 mm of the target for every seed, not only the default one.

At the stated noise the arm wandered around the target by 0.01-0.04 mm, and a seed decided
where it was at 30 s (seed 0 0.004 mm, seed 1 0.037 mm, seed 12 0.049 mm). The controller's
filter now weighs the position at 0.3 of its stated noise (loop-transfer recovery,
:data:`clfadapt.sim.estimator_stage.KALMAN_RECOVERY`; measured over seeds 0-19: 0.004-0.013 mm
at 30 s)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.run.scenarios import Scenario, run
from clfadapt.sim import estimator_stage
from clfadapt.sim.estimator_stage import KALMAN_RECOVERY, make_estimator

TARGET = 0.02e-3  # [m] |X1| at the end
NOISE = (1e-5, 1e-3)


def _end(seed: int) -> tuple[float, float]:
    """(|X1| at 30 s [m], the 2% settling time of |X1| [s])."""
    from clfadapt.io.metrics import figures_of

    res = run(Scenario(plant="manipulator", noise=NOISE, estimator="kalman", duration=30.0,
                       seed=seed))
    assert res.status == "completed"
    return float(np.hypot(*res.x[-1, :2])), figures_of(res).settle_x1_s


@pytest.mark.parametrize("seed", [1, 5, 12])  # the worst of seeds 0-19 at the stated noise
def test_the_noise_row_holds_for_the_seeds_that_failed_it(seed: int) -> None:
    end, settle = _end(seed)
    assert end <= TARGET
    assert settle <= 20.0


def test_at_the_stated_noise_a_seed_fails_the_target(monkeypatch) -> None:
    """The same run with the filter weighing the position at its stated noise (the code before
    the fix): seed 12 ends 0.049 mm from the target."""
    monkeypatch.setattr(estimator_stage, "make_estimator",
                        functools.partial(make_estimator, recovery=1.0))
    end, _ = _end(12)
    assert end > 2.0 * TARGET


def test_only_the_controllers_filter_with_a_measured_velocity_weighs_the_position_more() -> None:
    assert KALMAN_RECOVERY == 0.3
    st = make_estimator(1e-3, NOISE, True, detect=True)
    assert st.kalman.noise == pytest.approx((0.3e-5, 1e-3))
    assert st.detect_kalman.noise == NOISE  # the detector's thresholds: the stated noise
    assert "p weighed as 3e-06 m (loop-transfer recovery)" in st.describe()
    assert "p, v measured (1e-05 m, 0.001 m/s)" in st.describe()
    enc = make_estimator(1e-3, (4.9e-6, 0.0), False)  # encoders: position only, as stated
    assert enc.kalman.noise == (4.9e-6, 0.0) and "weighed" not in enc.describe()
    same = make_estimator(1e-3, NOISE, True, recovery=1.0)
    assert same.kalman.noise == NOISE and "std of the estimate" in same.describe()
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ConfigurationError, match="recovery"):
            make_estimator(1e-3, NOISE, True, recovery=bad)
