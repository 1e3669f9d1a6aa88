"""The detector's one modelling assumption, |C|_F <= B, is the scenario's ``chat_bound``
(``--chat-bound``, the projection guard's ball): it reaches the detector on every path, sets
its threshold as the module docstring states, and a smaller true bound buys detection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.run.scenarios import Scenario, run
from clfadapt.taskspace.fault_aware import FaultAwareController
from clfadapt.taskspace.fault_detect import DETECT_C_BOUND, DETECT_FLOOR, ResidualDetector

DT = 1e-3
# three rows about 120 degrees apart (as vectors; 60 as lines), unit length
J = [[1.0, 0.0], [-0.5, math.sqrt(3) / 2], [-0.5, -math.sqrt(3) / 2]]
M = [[1.0, 0.0], [0.0, 1.0]]
N = (0.5, 1.0)


def _declare(c_bound: float, r_size: float, v: float = 0.1, n: int = 40) -> list[int]:
    """Motors declared when a residual of r_size [N] along row 0 stands while the mechanism
    moves at X2 = (v, 0) [m/s], exact measurements, no friction, Chat = 0."""
    det = ResidualDetector(DT, N, c_bound=c_bound)
    out: list[int] = []
    excl = [False, False, False]
    for i in range(n):
        j = det.check_residual(i * DT, r_size * J[0][0], r_size * J[0][1], v, 0.0, excl)
        if j is not None:
            out.append(j)
            excl[j] = True
        det.store(M, J, 0.0, 0.0, v, 0.0, (0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0])
    return out


def _static_threshold(c_bound: float, v: float = 0.1) -> float:
    """rho = (B + |Chat|_F) |X2| + |N X2| + floor, no friction generators [N]."""
    return c_bound * v + N[0] * v + DETECT_FLOOR


@pytest.mark.parametrize("c_bound", [50.0, 10.0, 3.0])
def test_the_threshold_is_the_bound_times_the_speed(c_bound: float) -> None:
    # across rows 1 and 2 a residual along row 0 shows sin(120 deg) of its size: it isolates
    # motor 0 once that exceeds rho, and not below
    rho = _static_threshold(c_bound)
    s = math.sin(2 * math.pi / 3)
    assert _declare(c_bound, 1.02 * rho / s) == [0]
    assert _declare(c_bound, 0.98 * rho / s) == []


def test_a_smaller_bound_sees_what_the_default_does_not() -> None:
    r = 2.0  # [N]: above the 10 N s/m threshold at 0.1 m/s, far below the default one
    assert _declare(10.0, r) == [0]
    assert _declare(DETECT_C_BOUND, r) == []


@pytest.mark.parametrize("sensor", [{}, {"encoder": 65536, "estimator": "kalman"}],
                         ids=["exact", "encoder+kalman"])
@pytest.mark.parametrize("bound", [None, 7.5])
def test_the_scenario_bound_reaches_the_detector(sensor: dict, bound: float | None) -> None:
    kw = {} if bound is None else {"chat_bound": bound}
    sc = Scenario(plant="manipulator", duration=0.05, faults=("motor1:off@0.02",),
                  fault_mode="detect", **sensor, **kw)
    res = run(sc)
    assert res.meta["detector_c_bound"] == (DETECT_C_BOUND if bound is None else bound)


def test_a_bound_that_is_not_positive_is_refused() -> None:
    with pytest.raises(ConfigurationError, match=r"bound on \|C\|_F must be positive"):
        FaultAwareController(dt=DT, mode="detect", c_bound=0.0)
    with pytest.raises(ConfigurationError, match="--chat-bound must be positive"):
        Scenario(plant="manipulator", chat_bound=-1.0, fault_mode="detect",
                 faults=("motor1:off@1",)).validate()


def test_the_whole_robot_is_detected_when_told_the_bound() -> None:
    """The real-robot table's extra row, shortened to 5.3 s: motor 1 dies at 5 s while the
    robot tracks a circle through encoders, model error, a payload and a torque limit. With
    the ball alone (detect_identify off) the default bound (50 N s/m) sees nothing by 5.3 s;
    told |C|_F <= 10 (C1's is 5.5) it isolates motor 1, and no other, after the fault and not
    before; with C identified (the default) the default bound isolates it within 50 ms."""
    from clfadapt.experiments.real_robot import TOLD_C_BOUND, WHOLE

    kw = {**WHOLE, "duration": 5.3, "rms_window": None, "x0": np.asarray(WHOLE["x0"], float)}
    dets = {}
    for b, ident in ((DETECT_C_BOUND, False), (TOLD_C_BOUND, False), (DETECT_C_BOUND, True)):
        res = run(Scenario(plant="manipulator", **{**kw, "chat_bound": b,
                                                   "detect_identify": ident}))
        dets[b, ident] = res.meta["detections"]
    assert dets[DETECT_C_BOUND, False] == []
    assert len(dets[TOLD_C_BOUND, False]) == 1
    t, motor = dets[TOLD_C_BOUND, False][0]
    assert motor == 1 and 5.0 < t < 5.3
    assert len(dets[DETECT_C_BOUND, True]) == 1
    t, motor = dets[DETECT_C_BOUND, True][0]
    assert motor == 1 and 5.0 < t <= 5.05


@pytest.mark.parametrize("fault", [(), ("motor1:off@0.3",)], ids=["healthy", "motor1-off"])
def test_a_saturating_command_is_not_a_fault(fault: tuple[str, ...]) -> None:
    """With --torque-limit the plant delivers the command clamped to it: the detector predicts
    with that clamp. It used to predict with the raw command, and a healthy run that starts
    saturated (0.1 N m, from the default start) isolated motor 1 at 10 ms."""
    sc = Scenario(plant="manipulator", duration=0.5, torque_limit=0.1, fault_mode="detect",
                  faults=fault)
    res = run(sc)
    cmd = res.extras["tau_cmd"]  # (N, 3): the share counted by the motors, against numpy
    assert res.meta["commanded_over_limit"] == pytest.approx(
        float(np.mean(np.any(np.abs(cmd) > 0.1, axis=1))), abs=1e-12)
    assert res.meta["commanded_over_limit"] > 0.0  # it does saturate
    want = [] if not fault else [1]
    assert [m for _, m in res.meta["detections"]] == want
    if fault:
        assert 0.3 < res.meta["detections"][0][0] < 0.35
