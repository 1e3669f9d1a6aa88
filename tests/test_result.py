"""Metrics of a SimulationResult; its npz round trip."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from clfadapt.io.result import ARRAY_KEYS, SimulationResult, load_npz, settling_time


def test_settling_time() -> None:
    t = np.arange(6.0)
    assert settling_time(t, np.array([1.0, 0.5, 0.01, 0.01, 0.01, 0.01])) == 2.0
    assert settling_time(t, np.array([1.0, 0.5, 0.01, 0.5, 0.01, 0.01])) == 4.0
    assert math.isnan(settling_time(t, np.array([1.0, 0.5, 0.4, 0.3, 0.2, 0.01])))
    assert math.isnan(settling_time(t, np.array([1.0, 0.5, 0.4, 0.3, 0.2, 0.1])))
    assert settling_time(t, np.zeros(6)) == 0.0
    # 3% of |x(0)| is outside the 2% band (inside a 5% one): the band matters
    assert settling_time(t, np.array([1.0, 0.5, 0.03, 0.01, 0.01, 0.01])) == 3.0


# -- save_npz / load_npz -----------------------------------------------------------------------
def _result(n: int = 50, k: int = 3) -> SimulationResult:
    rng = np.random.default_rng(7)
    t = np.arange(n) * 1e-2
    return SimulationResult(
        t=t, x=rng.normal(size=(n, 4)), tau=rng.normal(size=(n, k)),
        c_hat=rng.normal(size=(n, 2, 2)), V=rng.random(n), W=np.full(n, np.nan),
        a=rng.normal(size=n), beta=rng.random(n), saturated=rng.random(n) > 0.5,
        c_true=np.array([[1.0, 2.0], [3.0, 4.0]]), status="diverged",
        message="|x| > 1e6 at t = 0.49 s", extras={"loop_residual": rng.random(n)},
        meta={"case": "C2", "plant": "manipulator", "dt": 1e-2, "duration": 0.5,
              "torque_bound": None, "gamma": 1e4, "friction": True},
    )


def test_load_npz_round_trip(tmp_path: Path) -> None:
    res = _result()
    path = tmp_path / "r.npz"
    res.save_npz(path)
    back = SimulationResult.load_npz(path)
    for k in ARRAY_KEYS:
        a, b = getattr(res, k), getattr(back, k)
        assert a.dtype == b.dtype and a.shape == b.shape, k
        np.testing.assert_array_equal(a, b, err_msg=k)
    assert back.status == "diverged" and back.message == res.message
    assert back.meta == res.meta
    assert set(back.extras) == {"loop_residual"}
    np.testing.assert_array_equal(back.extras["loop_residual"], res.extras["loop_residual"])
    assert back.metrics() == pytest.approx(res.metrics(), nan_ok=True)
    assert load_npz(path).meta == res.meta  # the function and the classmethod agree


def test_load_npz_of_a_run(tmp_path: Path) -> None:
    from clfadapt.run.scenarios import Scenario, run

    res = run(Scenario(case="C2", delta="0.5,1", duration=0.2, torque_bound=np.array([3.0, 4.0])))
    res.save_npz(tmp_path / "run.npz")
    back = load_npz(tmp_path / "run.npz")
    np.testing.assert_array_equal(back.x, res.x)
    np.testing.assert_array_equal(back.tau, res.tau)
    assert back.status == res.status == "completed"
    assert back.meta["case"] == "C2" and back.meta["dt"] == res.meta["dt"]
    assert back.meta["torque_bound"] == [3.0, 4.0]  # arrays in meta come back as lists
    assert back.extras.keys() == res.extras.keys()


def test_load_npz_older_and_bad_files(tmp_path: Path) -> None:
    res = _result()
    old = tmp_path / "old.npz"  # written before status and meta were stored
    np.savez(old, **{k: getattr(res, k) for k in ARRAY_KEYS})
    back = load_npz(old)
    assert (back.status, back.message, back.meta, back.extras) == ("completed", "", {}, {})
    partial = tmp_path / "partial.npz"
    np.savez(partial, t=res.t, x=res.x, c_hat=res.c_hat)
    with pytest.raises(KeyError, match="tau"):
        load_npz(partial)
    res.extras["status"] = res.t
    with pytest.raises(ValueError, match="reserved"):
        res.save_npz(tmp_path / "clash.npz")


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
    from clfadapt.run.scenarios import Scenario, run_ode
    from clfadapt.sim.buffers import check_timing

    assert 0.7 / 1e-3 < 700
    assert check_timing(0.7, 1e-3) == 700 and check_timing(0.3, 0.1) == 3
    r = run_ode(Scenario(duration=0.7))
    assert r.t.size == 701 and r.t[-1] == pytest.approx(0.7, abs=1e-12)
