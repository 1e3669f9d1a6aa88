"""The step's stages (clfadapt.sim.stages): defaults cost nothing and change nothing; each stage
that is given is used, and where it is used is checked against what it must do."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from clfadapt.errors import ClfadaptError, SingularConfigurationError
from clfadapt.paper.deltas import AdversarialDelta, ConstantDelta, SinusoidDelta
from clfadapt.run.scenarios import Scenario, run_engine
from clfadapt.sim.epilogue import RunEnd
from clfadapt.sim.stages import Actuator, HiddenForce, Reference, Sensor, Stages
from clfadapt.taskspace.state import TaskSpaceState

FIELDS = ("t", "x", "tau", "c_hat", "V", "W", "a", "beta", "saturated")


def _same(a: Any, b: Any) -> None:
    assert (a.status, a.message) == (b.status, b.message)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


def _stages(sc: Scenario, **kw: Any) -> Stages:
    return Stages(plant=HiddenForce(sc.c_true(), sc.delta_profile()), **kw)


@pytest.mark.parametrize("plant", ["mujoco", "manipulator"])
def test_explicit_default_stages_give_the_same_bits(plant: str) -> None:
    sc = Scenario(plant=plant, duration=0.5, delta="sin")
    _same(run_engine(sc), run_engine(sc, stages=_stages(sc)))


@pytest.mark.parametrize("delta", [ConstantDelta(np.array([0.3, -0.7])),
                                   SinusoidDelta(np.array([0.5, 1.0])),
                                   AdversarialDelta(np.array([0.5, 1.0]))])
def test_hidden_force_closure_equals_force(delta: Any, rng: np.random.Generator) -> None:
    C = rng.normal(size=(2, 2))
    h = HiddenForce(C, delta, nan_from=3.0)
    fast = h.hot()
    st = TaskSpaceState(np.zeros(2), np.zeros(2), np.array([[2.0, 0.3], [0.3, 1.0]]),
                        np.eye(2), np.zeros(2))
    for _ in range(50):
        t = float(rng.uniform(0, 2.9))
        x = rng.normal(size=4).tolist()
        fx, fy = fast(t, *x, st)
        assert (fx, fy) == h.force(t, *x, st)
        d = delta(t, np.array(x), np.linalg.inv(st.M))
        expect = -C @ np.array(x[2:]) + d * np.array(x[2:])
        np.testing.assert_allclose((fx, fy), expect, rtol=1e-12, atol=1e-15)
    assert all(np.isnan(fast(3.0, 1.0, 1.0, 1.0, 1.0, st)))


class Bias(Sensor):
    """X1 read 1 unit too far in x."""

    def measure(self, t: float, a: float, b: float, c: float, d: float) -> tuple[float, ...]:
        return a + 1.0, b, c, d


class Offset(Reference):
    def at(self, t: float) -> tuple[float, float, float, float]:
        return 1.0, -0.5, 0.0, 0.0


def test_a_biased_sensor_moves_the_equilibrium_by_the_bias() -> None:
    """The controller drives what it sees to 0, so the true X1 settles at -bias."""
    sc = Scenario(plant="mujoco", duration=40.0)
    res = run_engine(sc, stages=_stages(sc, sensor=Bias()))
    assert res.completed
    np.testing.assert_allclose(res.x[-1, :2], [-1.0, 0.0], atol=0.01)


def test_a_reference_is_reached() -> None:
    sc = Scenario(plant="mujoco", duration=40.0)
    res = run_engine(sc, stages=_stages(sc, reference=Offset()))
    np.testing.assert_allclose(res.x[-1, :2], [1.0, -0.5], atol=0.02)


def test_a_plain_controller_sees_the_measured_state() -> None:
    sc = Scenario(plant="mujoco", duration=0.05)
    inner = sc.controller()
    seen: list[tuple[float, float]] = []

    def ctrl(st: TaskSpaceState, c: np.ndarray) -> Any:
        seen.append((float(st.x1[0]), float(st.x1[1])))
        return inner(st, c)

    res = run_engine(sc, controller=ctrl, stages=_stages(sc, sensor=Bias()))
    np.testing.assert_array_equal(np.array(seen)[:, 0], res.x[:, 0] + 1.0)
    np.testing.assert_array_equal(np.array(seen)[:, 1], res.x[:, 1])


class DeadMotor1(Actuator):
    def deliver(self, t: float, tau: list[float]) -> list[float]:
        return [0.0, *tau[1:]]


def test_a_dead_motor_delivers_nothing_and_changes_the_run() -> None:
    sc = Scenario(plant="manipulator", duration=2.0)
    res = run_engine(sc, stages=_stages(sc, actuator=DeadMotor1()))
    ideal = run_engine(sc)
    assert res.completed
    assert np.all(res.tau[:, 0] == 0.0) and np.any(ideal.tau[:, 0] != 0.0)
    assert np.any(res.tau[:, 1:] != 0.0)
    assert not np.array_equal(res.x, ideal.x)


@pytest.mark.parametrize(("exc", "status", "words"), [
    (KeyboardInterrupt(), "interrupted", "interrupted by the user at t = 1.2500 s"),
    (FloatingPointError("overflow"), "diverged",
     "floating-point error at t = 1.2500 s: overflow"),
    (SingularConfigurationError("near-singular"), "error", "near-singular (at t = 1.2500 s)"),
    (ZeroDivisionError("x"), "error", "ZeroDivisionError: x (at t = 1.2500 s)"),
])
def test_run_end_turns_exceptions_into_a_status(exc: BaseException, status: str,
                                                words: str) -> None:
    end = RunEnd()
    with end:
        end.t = 1.25
        raise exc
    assert (end.status, end.message) == (status, words)


def test_run_end_lets_system_exit_through() -> None:
    with pytest.raises(SystemExit), RunEnd():
        raise SystemExit(3)
    assert issubclass(SingularConfigurationError, ClfadaptError)
