"""The tracking law (clfadapt.taskspace.tracking) against Theorem 1's bound, both loops on a
moving reference, and the issue's numbers on the manipulator."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from clfadapt.errors import ConfigurationError
from clfadapt.io.result import SimulationResult
from clfadapt.io.tracking_metrics import tracking_metrics
from clfadapt.paper.constants import PAPER_C, PAPER_J, PAPER_N
from clfadapt.paper.deltas import ConstantDelta
from clfadapt.run.scenarios import Scenario, make_view, run, run_engine, run_ode
from clfadapt.sim.engine_loop import simulate_engine
from clfadapt.sim.references import parse_reference
from clfadapt.sim.stages import HiddenForce, Stages
from clfadapt.taskspace.controller import TaskSpaceController
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.tracking import TrackingController

EPS = np.finfo(float).eps
J3 = np.array([[0.9, -0.4], [-0.1, 1.0], [-0.8, -0.6]])  # a redundant 3x2 Jacobian
M2 = np.array([[1.4, 0.3], [0.3, 0.9]])
FRICTION = FrictionModel(coulomb=np.array([0.3, 0.2, 0.4]), viscous=np.array([0.1, 0.0, 0.2]),
                         v_eps=0.05)
ZERO4 = np.zeros(4)

_cache: dict[tuple[Any, ...], SimulationResult] = {}


def _run(**kw: Any) -> SimulationResult:
    key = tuple(sorted((k, str(v)) for k, v in kw.items()))
    if key not in _cache:
        _cache[key] = run(Scenario(**kw))
    return _cache[key]


# -- the law against the theorem -------------------------------------------------------------
def _true_field(ctrl: TrackingController, X: np.ndarray, c_hat: np.ndarray, C: np.ndarray,
                d: np.ndarray, M: np.ndarray, J: np.ndarray, bias: np.ndarray,
                vd: np.ndarray, ad: np.ndarray, fr: FrictionModel | None) -> tuple[Any, ...]:
    """(X', Chat', a, beta) of the TRUE closed loop: the plant with the true (sign) friction,
    the unknown C and delta acting on the full velocity xdot = X2 + xdot_d."""
    from clfadapt.taskspace.state import TaskSpaceState

    out = ctrl(TaskSpaceState(X[:2], X[2:], M, J, bias), c_hat, tuple(vd), tuple(ad))
    v = X[2:] + vd
    force = J.T @ out.tau - bias - C @ v + d * v
    if fr is not None:
        qd = J @ v
        force -= J.T @ (fr.coulomb * np.sign(qd) + fr.viscous * qd)
    Xdot = np.concatenate((X[2:], np.linalg.solve(M, force) - ad))
    return Xdot, out.c_hat_dot, out.a, out.beta


def _W_dot(ctrl: TrackingController, X: np.ndarray, c_hat: np.ndarray, C: np.ndarray,
           *args: Any, h: float = 1e-6) -> tuple[float, float]:
    """dW/dt along the true closed loop by central differences, and -sqrt(a^2 + beta^2)."""
    Xdot, cdot, a, beta = _true_field(ctrl, X, c_hat, C, *args)

    def W(xx: np.ndarray, cc: np.ndarray) -> float:
        return ctrl.W(float(xx @ ctrl.P @ xx), cc, C)

    wdot = (W(X + h * Xdot, c_hat + h * cdot) - W(X - h * Xdot, c_hat - h * cdot)) / (2 * h)
    return wdot, -math.hypot(a, beta)


def _samples(rng: np.random.Generator, n: int) -> list[tuple[Any, ...]]:
    out = []
    for _ in range(n):
        X = rng.normal(size=4) * 0.5
        c_hat = rng.normal(size=(2, 2)) * 4
        bias = rng.normal(size=2)
        vd, ad = rng.normal(size=2) * 2, rng.normal(size=2) * 5
        for d in [np.array([s1, s2]) * PAPER_N for s1 in (-1, 1) for s2 in (-1, 1)]:
            out.append((X, c_hat, d, bias, vd, ad))
    return out


@pytest.mark.parametrize(("M", "J", "fr"), [(np.eye(2), PAPER_J, None), (M2, J3, FRICTION)])
def test_tracking_law_keeps_theorem_1_bound_along_the_true_closed_loop(
    M: np.ndarray, J: np.ndarray, fr: FrictionModel | None, rng: np.random.Generator
) -> None:
    """W' <= -sqrt(a^2 + beta^2) for every delta in the box (its corners, where V' is
    largest), with the reference moving and, on the redundant plant, true Coulomb friction
    against the nominal tanh model."""
    ctrl = TrackingController(gamma=np.array([[2.0, 0.5], [0.5, 1.0]]), friction=fr)
    C = PAPER_C["C2"]
    for X, c_hat, d, bias, vd, ad in _samples(rng, 100):
        wdot, bound = _W_dot(ctrl, X, c_hat, C, d, M, J, bias, vd, ad, fr)
        assert wdot <= bound + 1e-6 * (1 + abs(bound))


class RegressorX2(TrackingController):
    """A wrong law: the regulation regressor Chat' = -Gamma w X2^T on a moving reference."""

    def track_floats(self, x1x, x1y, x2x, x2y, vdx, vdy, *rest):  # type: ignore[no-untyped-def]
        out = super().track_floats(x1x, x1y, x2x, x2y, vdx, vdy, *rest)
        r1 = out[1] / (x2x + vdx)
        r2 = out[3] / (x2x + vdx)
        return (out[0], r1 * x2x, r1 * x2y, r2 * x2x, r2 * x2y, *out[5:])


def test_the_W_test_fails_for_the_regulation_regressor(rng: np.random.Generator) -> None:
    """The oracle has teeth: with X2 in place of xdot, W' exceeds the bound."""
    ctrl = RegressorX2()
    C = PAPER_C["C1"]
    excess = [w - b for X, c, d, bias, vd, ad in _samples(rng, 25)
              for w, b in [_W_dot(ctrl, X, c, C, d, np.eye(2), PAPER_J, bias, vd, ad, None)]]
    assert max(excess) > 1.0


def test_tau_is_the_minimum_norm_torque(rng: np.random.Generator) -> None:
    from clfadapt.taskspace.state import TaskSpaceState

    ctrl = TrackingController(friction=FRICTION)
    for _ in range(20):
        X = rng.normal(size=4)
        st = TaskSpaceState(X[:2], X[2:], M2, J3, rng.normal(size=2))
        tau = ctrl(st, rng.normal(size=(2, 2)), tuple(rng.normal(size=2)),
                   tuple(rng.normal(size=2))).tau
        np.testing.assert_allclose(tau, np.linalg.lstsq(J3.T, J3.T @ tau, rcond=None)[0],
                                   atol=1e-10)


# -- the loops ---------------------------------------------------------------------------------
def test_ode_plant_integrates_the_true_dynamics() -> None:
    """The ODE loop in error coordinates against solve_ivp on the TRUE state (x, xdot, Chat),
    with the controller fed x - x_d, xdot - xdot_d: the two agree to RK4's accuracy."""
    ref = parse_reference("lissajous:2,1.5,0.5,0.3")
    assert ref is not None
    C, d = PAPER_C["C2"], np.array([0.3, -0.4])
    sc = Scenario(case="C2", delta="0.3,-0.4", reference=ref, duration=4.0)
    res = run_ode(sc)
    ctrl = sc.controller()
    from clfadapt.taskspace.state import TaskSpaceState

    def f(t: float, z: np.ndarray) -> np.ndarray:
        x, v, c = z[:2], z[2:4], z[4:].reshape(2, 2)
        r = np.array(ref.full(t))
        out = ctrl(TaskSpaceState(x - r[:2], v - r[2:4], np.eye(2), PAPER_J, np.zeros(2)), c,
                   tuple(r[2:4]), tuple(r[4:]))
        return np.concatenate((v, PAPER_J.T @ out.tau - C @ v + d * v,
                               out.c_hat_dot.ravel()))

    z0 = np.concatenate((res.x[0] + res.extras["x_ref"][0], np.zeros(4)))
    sol = solve_ivp(f, (0.0, 4.0), z0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=res.t[::400])
    # RK4 at 1 ms across the kinks of the worst-case term: ~1e-6 here; a plant that used X2
    # for C xdot or dropped xdd_d would be off by O(1)
    np.testing.assert_allclose(res.x[::400] + res.extras["x_ref"][::400], sol.y[:4].T,
                               atol=1e-5)
    np.testing.assert_allclose(res.c_hat[::400].reshape(-1, 4), sol.y[4:].T, atol=1e-5)


@pytest.mark.parametrize(("case", "delta"), [("C1", "0,0"), ("C2", "0.5,1"), ("C1", "-0.5,1")])
def test_W_non_increasing_along_ode_tracking_runs(case: str, delta: str) -> None:
    """W(t+dt) <= W(t) + RK4's error estimate, on the circle from today's initial error."""
    res = run_ode(Scenario(case=case, delta=delta, reference="circle:3,0.5", duration=8.0),
                  error_estimate=True)
    assert res.completed
    dW = np.diff(res.W)
    tol = res.extras["w_err"][:-1] + 16 * EPS * np.abs(res.W[:-1])
    assert np.all(dW <= tol), f"W rose by {np.max(dW - tol):.3e}"
    assert res.W[-1] < (0.01 if delta == "0,0" else 0.1) * res.W[0]


def test_W_rises_from_rest_on_the_reference_are_integration_error() -> None:
    """From X = 0 the worst-case robust term acts like a sliding mode (a ~ |X|, beta ~ |X|^2)
    and W rises on some RK4 steps; the rises shrink with dt (at least 3x per halving, the
    order RK4 keeps across the kinks), so they are the integrator's, not the law's."""
    top = []
    for dt in (2e-3, 1e-3, 5e-4):
        res = run_ode(Scenario(reference="circle:3,0.5", x0=ZERO4, duration=4.0, dt=dt))
        top.append(float(np.max(np.diff(res.W))))
    assert top[0] > 3 * top[1] > 9 * top[2]


def test_engine_logs_the_error_and_the_reference() -> None:
    """x is the error, x_ref is x_d and xdot_d relative to home, and x + x_ref is the EE."""
    sc = Scenario(plant="manipulator", reference="circle:0.03,0.5", duration=1.5)
    view = make_view("manipulator")
    res = run_engine(sc, view=view)
    assert res.completed and res.meta["reference"] == "circle:0.03,0.5"
    xr = res.extras["x_ref"]
    assert xr.shape == (res.t.size, 4)
    np.testing.assert_array_equal(xr[0], 0.0)
    np.testing.assert_allclose(res.x[0], [0.05, -0.02, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(xr, parse_reference(sc.reference).sample(res.t)[:, :4])
    st = view.state()  # the data holds the last sample's state
    np.testing.assert_allclose(res.x[-1, :2] + xr[-1, :2], st.x1, atol=1e-15)
    np.testing.assert_allclose(res.x[-1, 2:] + xr[-1, 2:], st.x2, atol=1e-15)


def test_mujoco_plant_tracks_like_the_exact_ode() -> None:
    """The reduced MuJoCo plant against the exact ODE on the same circle: O(dt) apart."""
    gaps = []
    for dt in (2e-3, 1e-3):
        kw = dict(case="C1", delta="0.3,-0.5", reference="circle:3,0.5", duration=6.0, dt=dt)
        a, b = run(Scenario(plant="mujoco", **kw)), run(Scenario(plant="ode", **kw))
        assert a.completed and b.completed
        gaps.append(float(np.max(np.abs(a.x - b.x))))
    assert gaps[1] < 0.02 * 5.39
    assert 1.6 < gaps[0] / gaps[1] < 2.6


def test_a_regulation_controller_cannot_track() -> None:
    view = make_view("mujoco")
    ref = parse_reference("circle:1,0.5")
    stages = Stages(plant=HiddenForce(PAPER_C["C1"], ConstantDelta(np.zeros(2))), reference=ref)
    with pytest.raises(ConfigurationError, match="TaskSpaceLaw cannot track"):
        simulate_engine(view, TaskSpaceController(), PAPER_C["C1"], None, ZERO4,
                        duration=0.1, stages=stages)
    with pytest.raises(ConfigurationError, match="cannot track a reference"):
        run_ode(Scenario(reference="circle:1,0.5", duration=0.1), controller=TaskSpaceController())


@pytest.mark.parametrize("plant", ["ode", "manipulator"])
def test_point_is_todays_regulation_exactly(plant: str) -> None:
    a = run(Scenario(plant=plant, duration=1.0, delta="sin"))
    b = run(Scenario(plant=plant, duration=1.0, delta="sin", reference="point"))
    for f in ("t", "x", "tau", "c_hat", "V", "W", "a", "beta", "saturated"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.extras.keys() == b.extras.keys() and "x_ref" not in b.extras
    assert "reference" not in b.meta
    assert type(Scenario(reference="point").controller()) is TaskSpaceController


# -- the numbers (manipulator, 3 cm circle at 0.5 Hz, from the reference) ------------
@pytest.mark.parametrize("case", ["C1", "C2"])
def test_circle_is_tracked_within_half_a_millimetre(case: str) -> None:
    res = _run(plant="manipulator", case=case, reference="circle:0.03,0.5", x0=ZERO4,
               duration=20.0)
    assert res.completed, res.message
    m = tracking_metrics(res, since=10.0)
    assert m.rms_x1 <= 0.5e-3, f"RMS |X1| over 10-20 s = {m.rms_x1 * 1e3:.3f} mm"
    assert m.c_err_rel < 0.1  # the circle excites xdot: Chat converges to C


def test_adaptation_helps_on_the_circle() -> None:
    """Gamma = 1 (C not learned) against the default 1e4, C1."""
    slow = _run(plant="manipulator", case="C1", reference="circle:0.03,0.5", x0=ZERO4,
                duration=20.0, gamma=1.0)
    fast = _run(plant="manipulator", case="C1", reference="circle:0.03,0.5", x0=ZERO4,
                duration=20.0)
    ms, mf = tracking_metrics(slow, 10.0), tracking_metrics(fast, 10.0)
    assert ms.rms_x1 > 5 * mf.rms_x1
    assert ms.c_err_rel > 0.9 > 0.1 > mf.c_err_rel


def test_minjerk_move_ends_within_a_tenth_of_a_millimetre() -> None:
    res = _run(plant="manipulator", reference="minjerk:0.04,-0.03,2", x0=ZERO4, duration=3.0)
    assert res.completed, res.message
    np.testing.assert_allclose(res.extras["x_ref"][-1], [0.04, -0.03, 0.0, 0.0], atol=1e-15)
    at_T = np.flatnonzero(res.t >= 2.0)[0]
    assert np.linalg.norm(res.x[at_T, :2]) < 1e-4
    assert np.linalg.norm(res.x[-1, :2]) < 1e-4


def test_tracking_takes_faults_and_a_torque_limit_is_kept() -> None:
    """Tracking composes with a detected fault (the one law) and the plant's torque limit."""
    sc = Scenario(plant="manipulator", reference="circle:0.03,0.5", x0=ZERO4, duration=1.0,
                  faults=("motor1:off@0.5",), fault_mode="detect", torque_limit=0.2)
    sc.validate()
    res = run(sc)
    assert res.completed and "x_ref" in res.extras
    assert np.max(np.abs(res.tau)) <= 0.2 + 1e-12
    assert res.meta["fault_mode"] == "detect"
