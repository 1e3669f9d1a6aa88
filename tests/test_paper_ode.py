"""The paper's example on the exact ODE plant: convergence and the theorem's W' <= 0."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from clfadapt.io.result import SimulationResult
from clfadapt.paper.constants import PAPER_C, PAPER_X0
from clfadapt.paper.deltas import ConstantDelta
from clfadapt.paper.ode_plant import PaperODEPlant
from clfadapt.run.scenarios import Scenario, run_ode
from clfadapt.taskspace.controller import TaskSpaceController

EPS = np.finfo(float).eps
FAST = {"0,0": 20.0, "0.5,1": 20.0}  # delta = 0 and delta = +N: within 20 s
SLOW = {"-0.5,-1": 60.0, "-0.5,1": 60.0, "0.5,-1": 60.0, "adversarial": 60.0}  # within 60 s
CASES = [(c, d, T) for c in ("C1", "C2") for d, T in {**FAST, **SLOW}.items()]

_cache: dict[tuple[str, str], SimulationResult] = {}


def _run(case: str, delta: str, duration: float) -> SimulationResult:
    key = (case, delta)
    if key not in _cache:
        _cache[key] = run_ode(
            Scenario(case=case, delta=delta, duration=duration), error_estimate=True
        )
    return _cache[key]


@pytest.mark.parametrize(("case", "delta", "limit"), CASES)
def test_converges_to_two_percent(case: str, delta: str, limit: float) -> None:
    res = _run(case, delta, limit)
    assert res.completed, res.message
    settle = res.metrics().settle_2pct_s
    assert settle <= limit, f"{case} delta={delta}: 2% time {settle} s > {limit} s"


@pytest.mark.parametrize(("case", "delta", "limit"), CASES)
def test_W_non_increasing_up_to_integration_error(case: str, delta: str, limit: float) -> None:
    """W(t+dt) <= W(t) + (Richardson estimate of RK4's local error of W) + round-off."""
    res = _run(case, delta, limit)
    dW = np.diff(res.W)
    tol = res.extras["w_err"][:-1] + 16 * EPS * np.abs(res.W[:-1])
    bad = np.flatnonzero(dW > tol)
    assert bad.size == 0, f"W rose by {dW[bad].max():.3e} at t = {res.t[bad[0]]:.3f} s"


def test_W_error_estimate_shrinks_with_dt() -> None:
    """The tolerance is RK4's error: its 90th percentile over steps falls by >= 16x per
    halving of dt (h^5 for a smooth step). The maximum falls more slowly (about 3x): it sits
    where w_i X2_i changes sign and the worst-case term |w_i| N_i |X2_i| has a kink, which
    lowers the local order of any Runge-Kutta step that straddles it."""
    p90, top = [], []
    for dt in (4e-3, 2e-3, 1e-3):
        res = run_ode(Scenario(case="C1", duration=3.0, dt=dt), error_estimate=True,
                      guard=np.inf)
        err = res.extras["w_err"][:-1]
        p90.append(float(np.percentile(err, 90)))
        top.append(float(np.max(err)))
        assert np.max(np.diff(res.W)) < 0
    assert p90[0] > 16 * p90[1] > 256 * p90[2] > 0
    assert top[0] > 2 * top[1] > 4 * top[2] > 0


def test_paper_robust_term_with_minus_N_makes_W_rise() -> None:
    """The notes' counter-example to (7) is real: W rises on many steps, far above the
    integration error, while the worst-case term keeps W non-increasing on the same run."""
    bad = run_ode(Scenario(case="C1", robust="paper", delta="-0.5,-1", duration=5.0),
                  error_estimate=True)
    dW = np.diff(bad.W)
    tol = bad.extras["w_err"][:-1] + 16 * EPS * np.abs(bad.W[:-1])
    assert np.sum(dW > tol) > 100
    assert dW.max() > 1e3 * tol[np.argmax(dW)]
    good = run_ode(Scenario(case="C1", robust="worst-case", delta="-0.5,-1", duration=5.0))
    assert np.max(np.diff(good.W)) < 0


def test_rk4_agrees_with_solve_ivp() -> None:
    """Our fixed-step RK4 against scipy's adaptive DOP853 on the same closed loop."""
    C = PAPER_C["C1"]
    plant = PaperODEPlant(C=C, delta=ConstantDelta(np.array([0.2, -0.4])))
    ctrl = TaskSpaceController()
    res = run_ode(Scenario(case="C1", delta="0.2,-0.4", duration=5.0, dt=1e-3))

    def f(t: float, z: np.ndarray) -> np.ndarray:
        x, c = z[:4], z[4:].reshape(2, 2)
        out = ctrl(plant.state(x), c)
        return np.concatenate((plant.rhs(t, x, out.tau), out.c_hat_dot.ravel()))

    z0 = np.concatenate((PAPER_X0, np.zeros(4)))
    sol = solve_ivp(f, (0.0, 5.0), z0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=res.t[::500])
    ref_x = sol.y[:4].T
    ref_c = sol.y[4:].T.reshape(-1, 2, 2)
    np.testing.assert_allclose(res.x[::500], ref_x, atol=1e-8)
    np.testing.assert_allclose(res.c_hat[::500], ref_c, atol=1e-8)


def test_sinusoidal_delta_converges() -> None:
    res = run_ode(Scenario(case="C1", delta="sin", duration=60.0))
    assert res.metrics().settle_2pct_s <= 60.0
    assert np.max(np.diff(res.W)) <= 1e-9


def test_divergence_stops_cleanly_with_time() -> None:
    """An unstable 'controller' (positive feedback) diverges; the run stops and says when."""
    C = PAPER_C["C1"]
    plant = PaperODEPlant(C=-50 * np.eye(2), delta=ConstantDelta(np.zeros(2)))
    ctrl = TaskSpaceController()
    from clfadapt.sim.ode_loop import simulate_ode

    res = simulate_ode(plant, ctrl, PAPER_X0, C, duration=20.0, dt=1e-2, limit=1e3)
    assert res.status == "diverged"
    assert "diverged" in res.message and "t = " in res.message
    assert res.t[-1] < 20.0
    assert np.all(np.isfinite(res.x))


def test_controller_exception_stops_cleanly_and_keeps_the_run() -> None:
    """An exception inside the controller ends the run with status 'error' and its time;
    everything before it is kept (and was flushed to the sink)."""
    from clfadapt.sim.ode_loop import simulate_ode

    C = PAPER_C["C1"]
    plant = PaperODEPlant(C=C, delta=ConstantDelta(np.zeros(2)))
    inner = TaskSpaceController()
    calls = {"n": 0}

    def flaky(st, c):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] > 4 * 500:  # four RK4 stages per step: fails during step 500
            raise RuntimeError("boom")
        return inner(st, c)

    class Sink:
        n = 0

        def log_columns(self, t, *args, **kwargs):  # type: ignore[no-untyped-def]
            Sink.n += len(t)

    res = simulate_ode(plant, flaky, PAPER_X0, C, duration=5.0, dt=1e-3,
                       W_fn=lambda V, c: inner.W(V, c, C), sink=Sink())
    assert res.status == "error"
    assert "RuntimeError: boom" in res.message and "t = 0.49" in res.message
    assert res.t.size == 500 and Sink.n == 500
    assert np.all(np.isfinite(res.x))
