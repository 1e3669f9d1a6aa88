"""The batched ODE loop against the single-run loop (``scenarios.run``), case by case: mixed
laws, robust terms, deltas, bounds and gains, with cases that diverge (a runaway state, a NaN
fault) among them; and that a diverging case leaves the others' numbers untouched."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep as S
from clfadapt.paper.deltas import SinusoidDelta
from clfadapt.paper.scenarios import Scenario, run
from clfadapt.sim.batch_ode import BatchCase, simulate_batch

T, DT = 5.0, 2e-3  # 2,500 RK4 steps: the paper-B case on C2 at b = 10.2 diverges at ~4.8 s


def _scenarios() -> list[Scenario]:
    cfg = S.make_config("ode", duration=T, dt=DT)
    swept = [S.scenario(S.draw_params(s, cfg), cfg) for s in S.case_seeds(0, 4)]  # const, sin
    unstable = np.array([[-20.0, 5.0], [3.0, -20.0]])
    return swept + [
        Scenario(case="C1", duration=T, dt=DT),
        Scenario(case="C2", duration=T, dt=DT, law="paper-B", torque_bound=10.2),  # diverges
        Scenario(case="C1", duration=T, dt=DT, law="paper-B",
                 torque_bound=np.array([3.0, 5.0])),  # per-actuator bound
        Scenario(case="C1", duration=T, dt=DT, robust="paper", delta="sin", gamma=2.5),
        Scenario(case="C2", duration=T, dt=DT, delta="adversarial"),
        Scenario(case="C1", duration=T, dt=DT, robust="none", delta="adversarial", C=unstable,
                 torque_bound=5.0),  # diverges: |x| > 1e6 |x0|
        Scenario(case="C1", duration=T, dt=DT, fault_nan_at=1.0),  # NaN at 1 s
    ]


@pytest.fixture(scope="module")
def both() -> tuple[list[Scenario], list, list, list]:
    scs = _scenarios()
    singles = [run(sc) for sc in scs]
    outs, trajs = simulate_batch([BatchCase.from_scenario(sc) for sc in scs], duration=T,
                                 dt=DT, trajectories=True)
    return scs, singles, outs, trajs  # type: ignore[return-value]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))) if a.size else 0.0


def test_every_case_follows_its_single_run(both: tuple) -> None:
    scs, singles, outs, trajs = both
    statuses = [r.status for r in singles]
    assert statuses.count("diverged") == 3, statuses  # the mix really has diverging cases
    for sc, res, out, tr in zip(scs, singles, outs, trajs, strict=True):
        label = f"{sc.law}/{sc.robust}/{sc.delta}"
        assert (out.status, out.message) == (res.status, res.message), label
        assert out.samples == res.t.size and tr.t.size == res.t.size, label
        np.testing.assert_array_equal(tr.t, res.t)
        for name in ("x", "c_hat", "tau", "V", "W", "a", "beta"):
            err = _rel(getattr(tr, name), getattr(res, name))
            assert err <= 1e-12, (label, name, err)
        np.testing.assert_array_equal(tr.saturated, res.saturated)
        assert out.t_end == res.t[-1]
        np.testing.assert_allclose(out.z_end[:4], res.x[-1], rtol=1e-12, atol=1e-12)
        for name, mine, ref in zip(res.metrics()._fields, out.metrics, res.metrics(),
                                   strict=True):
            if math.isnan(ref):
                assert math.isnan(mine), (label, name)
            else:
                assert abs(mine - ref) <= 1e-12 * max(1.0, abs(ref)), (label, name, mine, ref)


def test_the_bound_was_active_where_it_should_be(both: tuple) -> None:
    """The mix exercises the torque bound (else the saturated path was never compared)."""
    _, singles, outs, _ = both
    fractions = [o.metrics.saturated_fraction for o in outs]
    assert fractions[5] > 0.0 and fractions[6] > 0.0 and fractions[9] > 0.0
    assert fractions == [r.metrics().saturated_fraction for r in singles]


def test_a_diverging_case_leaves_the_others_untouched() -> None:
    cfg = S.make_config("ode", duration=2.0, dt=DT)
    healthy = [BatchCase.from_scenario(S.scenario(S.draw_params(s, cfg), cfg))
               for s in S.case_seeds(3, 6)]
    bad = [BatchCase.from_scenario(Scenario(duration=2.0, dt=DT, fault_nan_at=t))
           for t in (0.1, 0.5)]
    alone, _ = simulate_batch(healthy, duration=2.0, dt=DT)
    mixed, _ = simulate_batch([bad[0], *healthy[:3], bad[1], *healthy[3:]], duration=2.0,
                              dt=DT)
    assert [o.status for o in mixed] == ["diverged"] + ["completed"] * 3 + ["diverged"] + [
        "completed"] * 3
    assert mixed[0].samples == 50 and mixed[4].samples == 250  # the step before the NaN
    assert mixed[1:4] + mixed[5:] == alone  # bit for bit: nothing leaked


def test_what_the_batch_refuses() -> None:
    with pytest.raises(ConfigurationError, match="ode plant only"):
        BatchCase.from_scenario(Scenario(plant="manipulator"))

    @dataclass(frozen=True)
    class Doubled(SinusoidDelta):
        def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
            return 2.0 * super().__call__(t, x, M_inv)

    case = BatchCase(C=np.eye(2), delta=Doubled(np.array([0.1, 0.1])), x0=np.ones(4))
    with pytest.raises(ConfigurationError, match="supports ConstantDelta"):
        simulate_batch([case], duration=0.01)
    far = BatchCase(C=np.eye(2), delta=S.delta_profile({"kind": "const", "d": [0.9, 0.0]}),
                    x0=np.ones(4))
    with pytest.raises(ConfigurationError, match="outside the bounds"):
        simulate_batch([far], duration=0.01)
    assert simulate_batch([], duration=1.0) == ([], None)
