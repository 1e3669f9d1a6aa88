"""The batched ODE loop against the single-run loop (a second implementation: the plant's
rhs and the controller's float kernel, one case at a time) for random case mixes (issue 19):
cases that share a group but not their Gamma, torque bound, delta or fault time, with NaN
faults that make cases leave the batch while sinusoidal deltas (whose values are memoised per
step) run on; every case's outcome, metrics and final state must be its single run's."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from clfadapt.paper.deltas import ConstantDelta, SinusoidDelta
from clfadapt.run.scenarios import Scenario, run
from clfadapt.sim.batch_ode import simulate_scenarios

T, DT = 0.15, 0.01  # 15 RK4 steps


def _case(draw: st.DrawFn) -> Scenario:
    sin = draw(st.booleans())
    amp = np.array([draw(st.floats(-0.5, 0.5)), draw(st.floats(-1.0, 1.0))])
    delta = (SinusoidDelta(amplitude=amp, omega=np.array([3.0, 5.0]),
                           phase=np.array([0.1, draw(st.floats(0.0, 3.0))]))
             if sin else ConstantDelta(amp))
    x0 = np.array([draw(st.floats(-2.0, 2.0)) for _ in range(2)] + [0.0, 0.0])
    if not np.any(x0):
        x0[0] = 1.0
    fault = draw(st.sampled_from([None, 1e9, 0.03, 0.07, 0.12]))
    return Scenario(case=draw(st.sampled_from(["C1", "C2"])), delta=delta, x0=x0,
                    gamma=draw(st.sampled_from([0.5, 1.0, 4.0])),
                    robust=draw(st.sampled_from(["worst-case", "paper"])),
                    torque_bound=draw(st.sampled_from([None, None, 3.0, 8.0])),
                    fault_nan_at=fault, duration=T, dt=DT)


@st.composite
def mixes(draw: st.DrawFn) -> list[Scenario]:
    return [_case(draw) for _ in range(draw(st.integers(3, 6)))]


def _check(scs: list[Scenario]) -> None:
    outs, _ = simulate_scenarios(scs)
    for sc, out in zip(scs, outs, strict=True):
        res = run(sc)
        assert (out.status, out.message) == (res.status, res.message)
        assert out.samples == res.t.size
        assert out.z_end == (*res.x[-1], *res.c_hat[-1].reshape(-1))
        for name, mine, ref in zip(res.metrics()._fields, out.metrics, res.metrics(),
                                   strict=True):
            tol = 1e-12 * max(1.0, abs(ref)) if name in ("iae", "effort") else 0.0
            assert abs(mine - ref) <= tol or (math.isnan(mine) and math.isnan(ref)), name


@given(mixes())
@settings(max_examples=20, deadline=None, derandomize=True)
def test_random_mixes_equal_their_single_runs(scs: list[Scenario]) -> None:
    _check(scs)


def test_a_group_of_sinusoids_with_own_gammas_and_bounds_loses_cases_midway() -> None:
    """One group (prop1, worst-case, sin, scalar bound, NaN faults): four Gammas, two bounds,
    two cases leaving at different steps; the survivors' numbers are their single runs'."""
    scs = []
    for i, (g, b, tf) in enumerate([(0.5, 3.0, 1e9), (4.0, 8.0, 0.03), (1.0, 3.0, 1e9),
                                    (2.0, 8.0, 0.09), (4.0, 3.0, 1e9)]):
        scs.append(Scenario(case="C2", delta=SinusoidDelta(
            amplitude=np.array([0.3, -0.6]), omega=np.array([4.0, 2.0]),
            phase=np.array([0.2 * i, 1.0])), x0=np.array([1.0 + i, -1.0, 0.0, 0.0]),
            gamma=g, torque_bound=b, fault_nan_at=tf, duration=T, dt=DT))
    outs, _ = simulate_scenarios(scs)
    assert [o.status for o in outs] == ["completed", "diverged", "completed", "diverged",
                                        "completed"]
    assert len({o.metrics.saturated_fraction for o in outs}) > 1
    _check(scs)


def test_cases_that_settle_have_their_single_runs_settling_times() -> None:
    """A long, coarse run (15 s at 0.05 s: 300 steps) in which the cases settle, so the 2%
    band and the settling time are compared too."""
    scs = [Scenario(case=c, delta=d, gamma=g, duration=15.0, dt=0.05)
           for c, d, g in (("C1", "0,0", 1.0), ("C1", "0.3,-0.5", 2.0), ("C1", "sin", 0.5))]
    outs, _ = simulate_scenarios(scs)
    assert all(math.isfinite(o.metrics.settle_2pct_s) for o in outs)
    _check(scs)
