"""Simulation stages pinned by hand (issue 19): the motor stage (which torque a stuck motor
holds, a gain, an off motor, the limit), the true health series, the payload's pick-up (mass
and MuJoCo's constant mass matrix, at t >= t_on, on both paths), and how a run's end is told
from an exception."""

from __future__ import annotations

import copy
import math
import signal

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.io.signals import Interrupted
from clfadapt.run.scenarios import make_view
from clfadapt.sim.epilogue import RunEnd
from clfadapt.sim.faults import MotorStage, health_series, parse_faults
from clfadapt.sim.payload import Payload


def test_the_motor_stage_by_hand() -> None:
    """motor2 gain 0.5 from 1 ms, motor1 stuck from 2 ms (it holds what it delivered at
    1 ms), motor3 off from 3 ms, all clipped to 1 N m."""
    faults = parse_faults(["motor1:stuck@0.002", "motor2:gain=0.5@0.001", "motor3:off@0.003"])
    m = MotorStage(3, faults, limit=1.0)
    cmds = [[0.2, 0.4, -0.6], [0.7, 3.0, -2.0], [0.1, -1.0, 0.5], [-0.9, 0.8, 0.9]]
    got = [m.deliver(i * 1e-3, list(c)) for i, c in enumerate(cmds)]
    assert got[0] == [0.2, 0.4, -0.6]
    assert got[1] == [0.7, 1.0, -1.0]  # 0.5 * 3.0 = 1.5 -> 1.0; -2.0 -> -1.0
    assert got[2] == [0.7, -0.5, 0.5]  # motor1 holds 0.7 (its delivered torque at 1 ms)
    assert got[3] == [0.7, 0.4, 0.0]
    np.testing.assert_array_equal(m.commanded(), cmds)
    np.testing.assert_array_equal(m.commanded(2), cmds[:2])
    with pytest.raises(ConfigurationError, match="no motor 4"):
        MotorStage(3, parse_faults(["motor4:off@0"], k=4))


def test_a_stuck_motor_holds_the_clipped_torque() -> None:
    m = MotorStage(2, parse_faults(["motor2:stuck@0.001"], k=2), limit=0.5)
    m.deliver(0.0, [0.0, -3.0])
    assert m.deliver(1e-3, [0.0, 2.0]) == [0.0, -0.5]
    assert m.deliver(2e-3, [0.0, 2.0]) == [0.0, -0.5]


def test_health_series_by_hand() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0])
    faults = parse_faults(["motor1:gain=0.25@1", "motor3:stuck@2", "motor2:off@3"])
    np.testing.assert_array_equal(health_series(t, faults, 3), [[1.0, 1.0, 1.0],
                                                                [0.25, 1.0, 1.0],
                                                                [0.25, 1.0, 0.0],
                                                                [0.25, 0.0, 0.0]])


class _Inner:
    def __init__(self) -> None:
        self.calls: list[float] = []

    def force(self, t: float, *args: object) -> tuple[float, float]:
        self.calls.append(t)
        return 1.5, -2.5

    def hot(self) -> object:
        def f(t: float, *args: object) -> tuple[float, float]:
            self.calls.append(t)
            return 1.5, -2.5
        return f


@pytest.mark.parametrize("path", ["force", "hot"])
def test_the_payload_is_picked_up_at_t_on(path: str) -> None:
    view = make_view("manipulator")
    model = copy.copy(view.model)
    body = model.nbody - 1
    m0 = float(model.body_mass[body])
    d = mujoco.MjData(model)
    mujoco.mj_setConst(model, d)
    M0 = model.dof_M0.copy()
    inner = _Inner()
    p = Payload(inner, model, body, 0.3, 0.01)
    f = p.force if path == "force" else p.hot()
    assert f(0.005, 0, 0, 0, 0, None) == (1.5, -2.5)
    assert model.body_mass[body] == m0
    f(0.01, 0, 0, 0, 0, None)  # t == t_on: picked up
    assert model.body_mass[body] == pytest.approx(m0 + 0.3, abs=1e-15)
    if model.body_simple[body]:
        assert not np.allclose(model.dof_M0, M0)  # mj_setConst ran
    f(0.02, 0, 0, 0, 0, None)
    assert model.body_mass[body] == pytest.approx(m0 + 0.3, abs=1e-15)
    assert inner.calls == [0.005, 0.01, 0.02]
    with pytest.raises(ConfigurationError):
        Payload(inner, model, body, -0.1, 0.0)


@pytest.mark.parametrize(("exc", "status", "words"), [
    (FloatingPointError("overflow"), "diverged", "floating-point error at t = 0.2500 s"),
    (ConfigurationError("bad"), "error", "bad (at t = 0.2500 s)"),
    (OSError(28, "No space"), "error", "write error at t = 0.2500 s"),
    (KeyboardInterrupt(), "interrupted", "interrupted by the user at t = 0.2500 s"),
    (Interrupted(signal.SIGTERM), "interrupted", "interrupted by SIGTERM at t = 0.2500 s"),
    (ValueError("x"), "error", "ValueError: x (at t = 0.2500 s)"),
])
def test_a_run_end_tells_its_causes_apart(exc: BaseException, status: str, words: str) -> None:
    end = RunEnd()
    end.t = 0.25
    assert end.absorb(exc)
    assert end.status == status and words in end.message
    assert not RunEnd().absorb(SystemExit(1))


def test_a_first_stop_keeps_its_status() -> None:
    end = RunEnd()
    end.t = 1.0
    end.stop("diverged", "state diverged")
    assert end.absorb(ValueError("later"))
    assert end.status == "diverged"
    assert end.message == "state diverged; then ValueError: later (at t = 1.0000 s)"
    with RunEnd() as e2:
        raise FloatingPointError("nan")
    assert e2.status == "diverged" and math.isfinite(e2.t)
