"""Metrics of a SimulationResult."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.io.result import SimulationResult, settling_time


def test_settling_time() -> None:
    t = np.arange(6.0)
    assert settling_time(t, np.array([1.0, 0.5, 0.01, 0.01, 0.01, 0.01])) == 2.0
    assert settling_time(t, np.array([1.0, 0.5, 0.01, 0.5, 0.01, 0.01])) == 4.0
    assert math.isnan(settling_time(t, np.array([1.0, 0.5, 0.4, 0.3, 0.2, 0.01])))
    assert math.isnan(settling_time(t, np.array([1.0, 0.5, 0.4, 0.3, 0.2, 0.1])))
    assert settling_time(t, np.zeros(6)) == 0.0
    # 3% of |x(0)| is outside the 2% band (inside a 5% one): the band matters
    assert settling_time(t, np.array([1.0, 0.5, 0.03, 0.01, 0.01, 0.01])) == 3.0


def test_settling_time_is_band_sensitive() -> None:
    """A sample between the 2% and 5% bands: inside 5%, outside 2%. The default is 2%."""
    t = np.arange(7.0)
    x = np.array([2.0, 0.5, 0.06, 0.03, 0.03, 0.01, 0.01])  # 0.03 / 2 = 1.5%, 0.06 / 2 = 3%
    assert settling_time(t, x) == 3.0  # 0.06 >= 0.04 is the last one outside 2%
    assert settling_time(t, x, 0.02) == 3.0
    assert settling_time(t, x, 0.05) == 2.0  # 0.5 >= 0.1 is the last one outside 5%
    assert settling_time(t, x, 0.01) == 5.0  # 0.03 >= 0.02
    # on the band is outside it ("below" is strict): 0.04 = 2% of 2 exactly
    assert settling_time(t, np.array([2.0, 0.04, 0.01, 0.01, 0.01, 0.01, 0.01])) == 2.0
    assert settling_time(t, np.array([2.0, 0.0399, 0.01, 0.01, 0.01, 0.01, 0.01])) == 1.0
    # below only at the last two samples is enough; at the last one alone is not
    assert settling_time(t, np.array([2.0, 1, 1, 1, 1, 0.01, 0.01])) == 5.0
    assert math.isnan(settling_time(t, np.array([2.0, 1, 1, 1, 1, 1, 0.01])))


def test_metrics_of_a_hand_made_result() -> None:
    """Every metric of a 3-sample result, by hand."""
    t = np.array([0.0, 1.0, 2.0])
    x = np.array([[3.0, 4.0, 0.0, 0.0], [0.0, 0.0, 0.6, 0.8], [0.0, 0.06, 0.0, 0.0]])
    tau = np.array([[3.0, 4.0], [0.0, 1.0], [0.0, 0.0]])
    W = np.array([5.0, 5.5, 1.0])
    res = SimulationResult(t=t, x=x, tau=tau, c_hat=np.zeros((3, 2, 2)), V=W, W=W,
                           a=np.zeros(3), beta=np.zeros(3),
                           saturated=np.array([True, False, False]), c_true=np.eye(2))
    m = res.metrics()
    assert math.isnan(m.settle_2pct_s)  # |x| = 5, 1, 0.06: below 0.1 at the last sample only
    assert m.iae == pytest.approx(0.5 * (5 + 1) + 0.5 * (1 + 0.06))
    assert m.effort == pytest.approx(0.5 * (25 + 1) + 0.5 * (1 + 0))
    assert m.peak_tau == 5.0
    assert m.final_norm == pytest.approx(0.06)
    assert m.max_w_rise == 0.5
    assert m.saturated_fraction == pytest.approx(1 / 3)


def test_summary_says_W_fell_only_if_it_fell_on_every_step() -> None:
    """'W fell on every step' needs max_w_rise < 0: a step on which W stayed equal is not a
    fall."""
    from clfadapt.io.summary import summary

    def res(W: list[float]) -> SimulationResult:
        n = len(W)
        return SimulationResult(t=np.arange(n) * 0.1, x=np.ones((n, 4)), tau=np.zeros((n, 2)),
                                c_hat=np.zeros((n, 2, 2)), V=np.array(W), W=np.array(W),
                                a=np.zeros(n), beta=np.zeros(n), saturated=np.zeros(n, bool),
                                c_true=np.eye(2), meta={"dt": 0.1, "duration": 0.2,
                                                        "gamma": 1.0})

    def rise_line(W: list[float]) -> str:
        return next(x for x in summary(res(W)).splitlines() if "largest rise of W" in x)

    assert rise_line([3.0, 2.0, 1.0]).endswith("-1.000e+00 (W fell on every step)")
    assert rise_line([3.0, 3.0, 1.0]).endswith("0.000e+00")
    assert rise_line([3.0, 3.5, 1.0]).endswith("5.000e-01")


def test_step_count_is_rounded_not_truncated() -> None:
    """0.7 / 1e-3 = 699.9999999999999 in floats: 700 steps, 701 samples ending at 0.7 s."""
    from clfadapt.paper.scenarios import Scenario, run_ode
    from clfadapt.sim.buffers import check_timing

    assert 0.7 / 1e-3 < 700
    assert check_timing(0.7, 1e-3) == 700 and check_timing(0.3, 0.1) == 3
    r = run_ode(Scenario(duration=0.7))
    assert r.t.size == 701 and r.t[-1] == pytest.approx(0.7, abs=1e-12)
