"""The batched ODE loop against the single-run loop (``scenarios.run``), case by case and bit
for bit: mixed laws, robust terms, deltas, bounds and gains, with cases that diverge (a
runaway state, a NaN fault) among them; a diverging case leaves the others' numbers untouched
and stops costing steps."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep as S
from clfadapt.paper.deltas import ConstantDelta, SinusoidDelta
from clfadapt.run.scenarios import Scenario, run
from clfadapt.sim.batch_ode import BatchCase, simulate_batch, simulate_scenarios

T, DT = 5.0, 5e-3  # 1,000 RK4 steps: paper-B on C2 at b = 10.2 diverges at 4.8 s
UNSTABLE = np.array([[-20.0, 5.0], [3.0, -20.0]])  # negative damping


def _scenarios() -> list[Scenario]:
    cfg = S.make_config("ode", duration=T, dt=DT)
    swept = [S.scenario(S.draw_params(s, cfg), cfg) for s in S.case_seeds(0, 4)]  # const, sin
    return [
        *swept,
        Scenario(case="C1", duration=T, dt=DT),
        Scenario(case="C2", duration=T, dt=DT, law="paper-B", torque_bound=10.2),  # diverges
        Scenario(case="C1", duration=T, dt=DT, law="paper-B",
                 torque_bound=np.array([3.0, 5.0])),  # per-actuator bound
        Scenario(case="C1", duration=T, dt=DT, robust="paper", delta="sin", gamma=2.5),
        Scenario(case="C2", duration=T, dt=DT, delta="adversarial"),
        Scenario(case="C1", duration=T, dt=DT, robust="none", delta="adversarial", C=UNSTABLE,
                 torque_bound=5.0),  # diverges: |x| > 1e6 |x0|
        Scenario(case="C1", duration=T, dt=DT, fault_nan_at=1.0),  # NaN from 1 s on
    ]


@pytest.fixture(scope="module")
def both() -> tuple[list[Scenario], list, list, list]:
    scs = _scenarios()
    singles = [run(sc) for sc in scs]
    outs, trajs = simulate_scenarios(scs, trajectories=True)
    return scs, singles, outs, trajs  # type: ignore[return-value]


def test_every_case_is_its_single_run_bit_for_bit(both: tuple) -> None:
    scs, singles, outs, trajs = both
    statuses = [r.status for r in singles]
    assert statuses.count("diverged") == 3, statuses  # the mix really has diverging cases
    for sc, res, out, tr in zip(scs, singles, outs, trajs, strict=True):
        label = f"{sc.law}/{sc.robust}/{sc.delta}"
        assert (out.status, out.message) == (res.status, res.message), label
        assert out.samples == res.t.size == tr.t.size, label
        for name in ("t", "x", "c_hat", "tau", "V", "W", "a", "beta", "saturated"):
            np.testing.assert_array_equal(getattr(tr, name), getattr(res, name),
                                          err_msg=f"{label}: {name}")
        assert out.t_end == res.t[-1]
        assert out.z_end == (*res.x[-1], *res.c_hat[-1].reshape(-1))
        for name, mine, ref in zip(res.metrics()._fields, out.metrics, res.metrics(),
                                   strict=True):
            if name in ("iae", "effort"):  # summed in another order than np.trapezoid
                assert abs(mine - ref) <= 1e-12 * max(1.0, abs(ref)), (label, name)
            else:
                assert mine == ref or (math.isnan(mine) and math.isnan(ref)), (label, name)


def test_the_bound_was_active_where_it_should_be(both: tuple) -> None:
    """The mix exercises the torque bound (else the saturated path was never compared)."""
    _, singles, outs, _ = both
    fractions = [o.metrics.saturated_fraction for o in outs]
    assert fractions[5] > 0.0 and fractions[6] > 0.0 and fractions[9] > 0.0
    assert fractions == [r.metrics().saturated_fraction for r in singles]


def test_a_diverging_case_leaves_the_others_untouched() -> None:
    """Diverging cases in the same group (the same arrays) as healthy ones."""
    cfg = S.make_config("ode", duration=1.0, dt=DT)
    params = [S.draw_params(s, S.make_config("ode", delta="const")) for s in S.case_seeds(3, 6)]

    def case(p: dict, **kw: object) -> BatchCase:
        return BatchCase(C=np.array(p["C"]), delta=ConstantDelta(np.array(p["delta"]["d"])),
                         x0=np.array(p["x0"]), **kw)  # type: ignore[arg-type]

    healthy = [case(p) for p in params]
    alone, _ = simulate_batch(healthy, duration=cfg.duration, dt=DT)
    # the same cases in a group with NaN faults (a fault far beyond T changes nothing)
    late = [case(p, fault_nan_at=1e9) for p in params]
    nan_at = [case(params[0], fault_nan_at=0.1), case(params[1], fault_nan_at=0.5)]
    clock: dict[str, float] = {}
    mixed, _ = simulate_batch([nan_at[0], *late[:3], nan_at[1], *late[3:]],
                              duration=cfg.duration, dt=DT, clock=clock)
    assert [o.status for o in mixed] == (["diverged"] + ["completed"] * 3 + ["diverged"]
                                         + ["completed"] * 3)
    assert mixed[0].samples == 20 and mixed[4].samples == 100  # the step before the NaN
    assert mixed[1:4] + mixed[5:] == alone  # bit for bit: nothing leaked
    # a case that diverged took its last (diverging) step, and none after it
    assert clock["case_steps"] == sum(o.samples - 1 for o in mixed) + 2
    # runaway states among healthy ones (prop1, no robust term, a torque bound)
    runaway = BatchCase(C=UNSTABLE, delta=ConstantDelta(np.zeros(2)),
                        x0=np.array(params[0]["x0"]), robust="none", torque_bound=5.0)
    tame = [case(p, robust="none", torque_bound=50.0) for p in params[:3]]
    ref, _ = simulate_batch(tame, duration=cfg.duration, dt=DT)
    got, _ = simulate_batch([tame[0], runaway, *tame[1:]], duration=cfg.duration, dt=DT)
    assert got[1].status == "diverged" and "state diverged" in got[1].message
    assert [got[0], *got[2:]] == ref


def test_what_the_batch_refuses() -> None:
    with pytest.raises(ConfigurationError, match="ode plant only"):
        BatchCase.from_scenario(Scenario(plant="manipulator"))
    with pytest.raises(ConfigurationError, match=r"does not support Scenario.extra"):
        BatchCase.from_scenario(Scenario(extra={"noise": 0.1}))
    with pytest.raises(ConfigurationError, match="share duration and dt"):
        simulate_scenarios([Scenario(duration=1.0), Scenario(duration=2.0)])

    @dataclass(frozen=True)
    class Doubled(SinusoidDelta):
        def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
            return 2.0 * super().__call__(t, x, M_inv)

    case = BatchCase(C=np.eye(2), delta=Doubled(np.array([0.1, 0.1])), x0=np.ones(4))
    with pytest.raises(ConfigurationError, match="supports ConstantDelta"):
        simulate_batch([case], duration=0.01)
    far = BatchCase(C=np.eye(2), delta=ConstantDelta(np.array([0.9, 0.0])), x0=np.ones(4))
    with pytest.raises(ConfigurationError, match="outside the bounds"):
        simulate_batch([far], duration=0.01)
    assert simulate_batch([], duration=1.0) == ([], None)
