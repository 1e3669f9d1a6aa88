"""Adaptation guards (clfadapt.taskspace.guard): the float map is the numpy reference, each
guard's claim about W holds on the vector field, and the noisy 300 s runs of issue 10."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.paper.constants import PAPER_C
from clfadapt.run.scenarios import Scenario, make_view, run_engine, run_ode
from clfadapt.taskspace.controller import TaskSpaceController
from clfadapt.taskspace.guard import AdaptGuard, GuardedController, deadzone_threshold
from clfadapt.taskspace.state import TaskSpaceState

G2 = np.array([[2.0, 0.5], [0.5, 1.0]])  # a matrix Gamma: the projection's Gamma Chat matters
M2 = np.array([[1.4, 0.3], [0.3, 0.9]])
J3 = np.array([[0.9, -0.4], [-0.1, 1.0], [-0.8, -0.6]])


@pytest.mark.parametrize("kind", ["none", "projection", "sigma", "deadzone"])
@pytest.mark.parametrize("gamma", [1e4, G2])
@pytest.mark.parametrize("dt", [None, 1e-3])
def test_float_map_equals_the_numpy_reference(kind: str, gamma: Any, dt: float | None,
                                              rng: np.random.Generator) -> None:
    g = AdaptGuard(kind, gamma=gamma, bound=3.0, sigma=0.3, deadzone=1.0, dt=dt)
    changed = 0
    for _ in range(800):
        x = rng.normal(size=4) * 0.6
        C = rng.normal(size=(2, 2)) * 1.6
        R = rng.normal(size=(2, 2)) * rng.choice([1e-3, 1.0, 1e3])
        fast = g.rates(*x.tolist(), *C.reshape(-1).tolist(), *R.reshape(-1).tolist())
        ref = g.rates_numpy(x, C, R)
        assert list(fast) == ref.reshape(-1).tolist()
        changed += not np.array_equal(ref, R)
    assert (changed == 0) == (kind == "none")  # each guard acts somewhere in the sample


@pytest.mark.parametrize("kind", ["projection", "sigma", "deadzone"])
def test_guarded_loop_float_path_equals_the_call_path(kind: str) -> None:
    """simulate_engine through the law's kernel with its guard vs through GuardedController's
    __call__ (the guard's numpy reference), with noise and a guard that acts: the same bits."""
    kw = {"projection": {"chat_bound": 0.05}, "sigma": {"sigma": 2.0},
          "deadzone": {"deadzone": 5.0}}[kind]  # |x0| = 5.39: it enters the zone
    sc = Scenario(plant="mujoco", duration=1.5, noise=(0.01, 0.05), seed=2, adapt_guard=kind,
                  **kw)
    fast = run_engine(sc)
    from clfadapt.run import imperfections
    from clfadapt.sim.sensors import GaussianNoise

    # the one law carries the guard in its kernel; the reference wraps the same law, without
    # it, in GuardedController, whose __call__ applies the guard's numpy map
    law = imperfections.guard_controller(sc, sc.controller(), GaussianNoise(0.01, 0.05), sc.dt)
    assert law.guard is not None and not isinstance(law, GuardedController)
    guarded = GuardedController(sc.controller(), law.guard)
    slow = run_engine(sc, controller=lambda st, c: guarded(st, c))
    for f in ("x", "tau", "c_hat", "V", "a", "beta"):
        np.testing.assert_array_equal(getattr(fast, f), getattr(slow, f), err_msg=f)
    plain = run_engine(Scenario(plant="mujoco", duration=1.5, noise=(0.01, 0.05), seed=2))
    assert not np.array_equal(fast.c_hat, plain.c_hat)  # the guard changed Chat'


def _W_dot(ctrl: Any, x: np.ndarray, c_hat: np.ndarray, C: np.ndarray, M: np.ndarray,
           J: np.ndarray, h: float = 1e-6) -> tuple[float, float, np.ndarray]:
    """(W' by central differences along the true closed loop, -sqrt(a^2 + beta^2), Chat')."""
    st = TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2))
    out = ctrl(st, c_hat)
    xdot = np.concatenate((x[2:], np.linalg.solve(M, J.T @ out.tau - C @ x[2:])))
    cdot = out.c_hat_dot

    def W(xx: np.ndarray, cc: np.ndarray) -> float:
        return ctrl.W(float(xx @ ctrl.P @ xx), cc, C)

    wdot = (W(x + h * xdot, c_hat + h * cdot) - W(x - h * xdot, c_hat - h * cdot)) / (2 * h)
    return wdot, -math.hypot(out.a, out.beta), cdot


def test_projection_keeps_W_non_increasing_iff_C_is_in_the_ball(
        rng: np.random.Generator) -> None:
    """On the boundary, leaving: W' <= -sqrt(a^2 + beta^2) for every C in the ball, the rate is
    tangent; with C outside the ball the bound fails at some states (the hypothesis matters)."""
    B = 4.0
    base = TaskSpaceController(gamma=G2, robust="none")
    ctrl = GuardedController(base, AdaptGuard("projection", gamma=G2, bound=B))
    active = violated = 0
    for _ in range(400):
        x = rng.normal(size=4)
        c_hat = rng.normal(size=(2, 2))
        c_hat *= B * (1 + 1e-12) / np.linalg.norm(c_hat)  # on the boundary, not 1 ulp inside
        st = TaskSpaceState(x[:2], x[2:], M2, J3, np.zeros(2))
        R = base(st, c_hat).c_hat_dot
        if float(np.sum(c_hat * R)) <= 0.0:
            continue
        active += 1
        C_in = rng.normal(size=(2, 2))
        C_in *= rng.uniform(0, B) / np.linalg.norm(C_in)
        wdot, bound, cdot = _W_dot(ctrl, x, c_hat, C_in, M2, J3)
        assert wdot <= bound + 1e-7 * (1 + abs(bound))
        assert abs(float(np.sum(c_hat * cdot))) < 1e-9 * np.linalg.norm(R)  # tangent
        C_out = 3.0 * c_hat  # outside: <Chat - C, Chat> < 0, the extra term is positive
        wdot, bound, _ = _W_dot(ctrl, x, c_hat, C_out, M2, J3)
        violated += wdot > bound + 1e-7 * (1 + abs(bound))
    assert active > 100 and violated > 0.5 * active


def test_sigma_and_deadzone_bounds_on_the_vector_field(rng: np.random.Generator) -> None:
    """sigma: W' <= -S - sigma |E|_G^2 / 2 + sigma |C|_G^2 / 2; dead zone: Chat' = 0 inside,
    Theorem 1 untouched outside."""
    base = TaskSpaceController(gamma=G2)
    sig = GuardedController(base, AdaptGuard("sigma", gamma=G2, sigma=0.7))
    dz = GuardedController(base, AdaptGuard("deadzone", gamma=G2, deadzone=1.5))
    Gi = np.linalg.inv(G2)
    inside = 0
    for _ in range(300):
        x = rng.normal(size=4)
        c_hat, C = rng.normal(size=(2, 2)) * 3, PAPER_C["C1"]
        E = c_hat - C
        wdot, S, _ = _W_dot(sig, x, c_hat, C, M2, J3)
        bound = S - 0.35 * np.sum(E * (Gi @ E)) + 0.35 * np.sum(C * (Gi @ C))
        assert wdot <= bound + 1e-7 * (1 + abs(bound))
        wdot, S, cdot = _W_dot(dz, x, c_hat, C, M2, J3)
        if np.linalg.norm(x) < 1.5:
            inside += 1
            assert np.all(cdot == 0.0)
        else:
            assert wdot <= S + 1e-7 * (1 + abs(S))
    assert 30 < inside < 270


def test_projection_run_keeps_W_falling_and_Chat_in_the_ball() -> None:
    """C1 (|C1|_F = 5.48) with B = 6, below the unguarded run's largest |Chat|_F (6.73): the
    projection is active on most samples, Chat stays in the ball, W falls on every step; on the
    reduced MuJoCo plant (Euler projection) and on the exact ODE (rate projection, RK4)."""
    # RK4 over the projected (discontinuous) field crosses B by a first-order step error at
    # the switch: 1e-6 of B here; the engine loop's Euler step is projected exactly
    for plant, tol in (("mujoco", 1e-12), ("ode", 2e-6)):
        free = run_engine(Scenario(plant=plant, duration=20.0)) if plant == "mujoco" else \
            run_ode(Scenario(duration=20.0))
        sc = Scenario(plant=plant, duration=20.0, adapt_guard="projection", chat_bound=6.0)
        res = run_engine(sc) if plant == "mujoco" else run_ode(sc)
        n_free = np.linalg.norm(free.c_hat.reshape(-1, 4), axis=1)
        n = np.linalg.norm(res.c_hat.reshape(-1, 4), axis=1)
        assert n_free.max() > 6.5
        assert n.max() <= 6.0 * (1 + tol)
        assert np.mean(n >= 6.0 * (1 - 1e-9)) > 0.5
        assert np.max(np.diff(res.W)) < 0.0, plant
        assert res.metrics().settle_2pct_s < 12.0


def test_deadzone_rule_and_bad_guards() -> None:
    assert deadzone_threshold(1e-5, 1e-3) == pytest.approx(3 * math.sqrt(2e-10 + 2e-6))
    with pytest.raises(ConfigurationError, match="unknown adapt guard 'leak'"):
        AdaptGuard("leak")
    with pytest.raises(ConfigurationError, match="--chat-bound must be positive"):
        AdaptGuard("projection", bound=0.0)
    with pytest.raises(ConfigurationError, match="the dead zone must be positive"):
        AdaptGuard("deadzone")
    with pytest.raises(ConfigurationError, match="float kernel"):
        GuardedController(lambda st, c: None, AdaptGuard("sigma"))


# -- the noisy 300 s runs of issue 10 (std 1e-5 m on X1, 1e-3 m/s on X2) ------------------

NOISE = (1e-5, 1e-3)
# The runs step at 2 ms, not the manipulator's 1 ms: half the steps (and half of what was the
# suite's costliest fixture) for the same test. The drift E[R] = -6 Gamma sigma_v^2 M^-1 is a
# rate per second whatever the step (each step adds dt times the per-sample mean), and every
# figure below agrees with the 1 ms runs to about 1 % (drift -0.0410 against -0.0407 per s
# predicted, Chat(300 s) -9.70 and -12.03 against -9.6 and -11.9, sigma's equilibrium -0.818
# against -0.814, the projection at its bound 44 % of the time).
DT = 2e-3
STEPS_PER_S = round(1 / DT)


@pytest.fixture(scope="module")
def noisy() -> dict[str, Any]:
    """One 300 s run per guard on the manipulator (C1), the same noise stream (seed 1), at 2 ms.

    The projection runs with B = 8: the default B = 50 is never reached in 300 s (the drift
    takes the unguarded |Chat|_F to 15.3), so it would test nothing."""
    runs = {}
    for kind, kw in (("none", {}), ("projection", {"chat_bound": 8.0}), ("sigma", {}),
                     ("deadzone", {})):
        sc = Scenario(plant="manipulator", duration=300.0, dt=DT, noise=NOISE, seed=1,
                      adapt_guard=kind, **kw)
        runs[kind] = run_engine(sc)
        assert runs[kind].completed, runs[kind].message
    return runs


def _minv11() -> float:
    view = make_view("manipulator")
    view.reset("home")
    return float(np.linalg.inv(view.state().M)[0, 0])


def test_unguarded_chat_drifts_at_the_predicted_rate(noisy: dict[str, Any]) -> None:
    """Documents the failure: Chat's diagonal falls linearly, at E[R] = -6 Gamma sigma_v^2
    M^-1 (clfadapt.taskspace.guard), without bound."""
    c = noisy["none"].c_hat
    i150, i300 = 150 * STEPS_PER_S, 300 * STEPS_PER_S
    rate = (c[i300] - c[i150]) / 150.0
    predicted = -6 * 1e4 * NOISE[1] ** 2 * _minv11()  # M ~ 1.47 I at home
    np.testing.assert_allclose(np.diag(rate), [predicted, predicted], rtol=0.1)
    assert c[i300, 0, 0] < -8.0 and c[i300, 1, 1] < -10.0  # issue: -9.6 and -11.9
    assert c[10 * STEPS_PER_S, 0, 0] > 1.5  # it had been 2.2 at 10 s


def test_projection_holds_chat_in_the_ball(noisy: dict[str, Any]) -> None:
    n_free = np.linalg.norm(noisy["none"].c_hat.reshape(-1, 4), axis=1)
    n = np.linalg.norm(noisy["projection"].c_hat.reshape(-1, 4), axis=1)
    assert n_free.max() > 12.0
    assert n.max() <= 8.0 * (1 + 1e-12)
    assert np.mean(n >= 8.0 * (1 - 1e-9)) > 0.2  # it was active


def test_sigma_holds_chat_at_its_predicted_equilibrium(noisy: dict[str, Any]) -> None:
    """Chat' = E[R] - sigma Chat = 0 at Chat = E[R] / sigma = -6 Gamma sigma_v^2 M^-1 / sigma."""
    c = noisy["sigma"].c_hat
    tail = c[200 * STEPS_PER_S:].mean(axis=0)
    predicted = -6 * 1e4 * NOISE[1] ** 2 * _minv11() / 0.05
    np.testing.assert_allclose(np.diag(tail), [predicted, predicted], rtol=0.1)
    assert np.max(np.linalg.norm(c.reshape(-1, 4), axis=1)) < 3.0


def test_deadzone_freezes_chat(noisy: dict[str, Any]) -> None:
    res = noisy["deadzone"]
    c = res.c_hat
    i150 = 150 * STEPS_PER_S
    assert np.max(np.linalg.norm((c[i150:] - c[i150]).reshape(-1, 4), axis=1)) <= 0.5
    assert res.meta["adapt_guard"] == f"dead zone, |X| < {deadzone_threshold(*NOISE):.3g}"
    moved = np.linalg.norm((c[-1] - c[0]).reshape(-1))
    assert moved > 1.0  # it did adapt during the transient


@pytest.mark.parametrize("kind", ["none", "projection", "sigma", "deadzone"])
def test_every_guard_keeps_the_position_error_small(noisy: dict[str, Any], kind: str) -> None:
    x = noisy[kind].x
    assert np.mean(np.linalg.norm(x[-10 * STEPS_PER_S:, :2], axis=1)) < 2e-4
