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
    from clfadapt.paper.scenarios import Scenario, run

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
