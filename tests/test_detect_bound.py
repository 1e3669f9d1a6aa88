"""When a lost motor must be found (issue 24): the planar detector's stated bound.

A motor j lost with torque tau_j makes a jump of |tau_j| |J_j| in the residual along its row.
The change test isolates it when, across every other row i, f times the jump exceeds that
row's threshold (f = 0.9 through the estimator: the filter's 90 % point; 1 exactly):
``ResidualDetector.needed_jump``. Then it is declared within the change test's lag plus one
sample (``bound_samples``: 16 with exact measurements, 36 through the estimator). A loss below
that is not silently never found: the summary says it is undetectable at the fault (the
encoders' regulation rows: motors 2 and 3 lose 0.19 and 0.25 N against 1.8 N)."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.io.fault_summary import fault_rows
from clfadapt.run.scenarios import Scenario, run

ENC = {"encoder": 65536, "estimator": "kalman"}
MEASURED_ON = "4.1.0"  # the mujoco the cases' sides were measured on (4.0.1 puts the
# encoders' fast-circle loss at 1.13 N, below its 1.30 N: the promise checked is then the other)
CASES = {  # (scenario, must it be found within the bound?) measured
    "exact-reg-m1": ({"faults": ("motor1:off@0.5",), "duration": 0.7}, True),
    "exact-reg-m2": ({"faults": ("motor2:off@0.5",), "duration": 0.7}, True),
    "exact-track-m2": ({"reference": "circle:0.03,0.5", "x0": np.zeros(4),
                        "faults": ("motor2:off@5",), "duration": 5.2}, True),
    "enc-track-fast-m1": ({**ENC, "reference": "circle:0.03,1", "x0": np.zeros(4),
                           "faults": ("motor1:off@5",), "duration": 5.2}, True),
    "enc-reg-m2": ({**ENC, "faults": ("motor2:off@5",), "duration": 5.5}, False),
    "enc-reg-m3": ({**ENC, "faults": ("motor3:off@5",), "duration": 5.5}, False),
}


@pytest.fixture(scope="module")
def runs():
    return {name: run(Scenario(plant="manipulator", fault_mode="detect", **kw))
            for name, (kw, _) in CASES.items()}


@pytest.mark.parametrize("name", list(CASES))
def test_a_loss_above_the_threshold_is_found_within_the_bound(runs, name: str) -> None:
    res = runs[name]
    must = CASES[name][1]
    (t, motor, lost, need, n), = res.meta["detectability"]
    fault = res.meta["faults"][0]
    assert fault.startswith(f"motor{motor}:off@") and t == pytest.approx(
        float(fault.split("@")[1]))
    assert n == (36 if "encoder" in CASES[name][0] else 16)
    import mujoco

    if mujoco.__version__ == MEASURED_ON:  # each case on its side of the threshold, measured
        assert (lost >= need) is must
    rows = [v for k, v in fault_rows(res) if k == "detectability"]
    assert len(rows) == 1
    if lost >= need:  # the promise, on whichever side this engine's run puts the loss
        hits = [td for td, m in res.meta["detections"] if m == motor]
        assert hits and hits[0] <= t + n * 1e-3 + 1e-9  # the bound
        assert "to be isolated within" in rows[0] and "NOT" not in rows[0]
    else:
        assert "undetectable at the fault" in rows[0] or "no bound applies" in rows[0]
        if not must:
            assert lost < 0.5 * need  # well below, not on the edge


@pytest.mark.parametrize("name", ["enc-reg-m2", "enc-reg-m3"])
def test_an_undetectable_loss_is_said_so_not_silently_missed(runs, name: str) -> None:
    res = runs[name]
    assert res.meta["detections"] == []
    row = dict(fault_rows(res))["detection time"]
    assert row == "not detected (undetectable at the fault: see detectability)"


def test_a_missed_bound_is_flagged() -> None:
    """The row says NOT when a loss above the threshold is not isolated in time."""
    meta = {"faults": ["motor1:off@5"], "fault_mode": "detect", "dt": 1e-3,
            "fault_events": [(5.05, "detected", 1, "x")], "detections": [(5.05, 1)],
            "detectability": [(5.0, 1, 1.2, 1.0, 36)]}
    from clfadapt.io.fault_summary import _detectability_rows

    assert _detectability_rows(meta) == [
        "motor 1 at 5.000 s: a jump of 1.2 N along its row >= the 1 N the change test "
        "isolates: to be isolated within 36 samples (by 5.036 s); isolated at 5.050 s, NOT "
        "within the bound"]
    meta["fault_events"], meta["detections"] = [(5.02, "detected", 1, "x")], [(5.02, 1)]
    assert _detectability_rows(meta)[0].endswith("isolated at 5.020 s")
    meta["detectability"] = [(5.0, 1, 0.9, 1.0, 36)]  # below: no bound, found anyway
    assert _detectability_rows(meta) == [
        "motor 1 at 5.000 s: a jump of 0.9 N along its row, below the 1 N the change test "
        "isolates: no bound applies; isolated at 5.020 s"]


def test_needed_jump_is_the_largest_row_threshold_over_its_sine() -> None:
    import math

    from clfadapt.taskspace.fault_detect import ResidualDetector

    det = ResidualDetector(1e-3)
    assert det.needed_jump(0) == math.inf  # no change test yet
    det.last_change_thr = [0.3, 0.2, 0.5]
    det._last_J = [[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]]
    s45 = math.sqrt(0.5)
    assert det.needed_jump(0) == pytest.approx(max(0.2 / 1.0, 0.5 / s45))
    assert det.needed_jump(1) == pytest.approx(max(0.3, 0.5 / s45))
    det._last_J = [[1.0, 0.0], [2.0, 0.0], [1.0, 1.0]]
    assert det.needed_jump(0) == math.inf  # a parallel row: never isolated
    assert det.bound_samples == det.lag + 1 == 16
    from clfadapt.sim.estimator_stage import make_estimator
    from clfadapt.taskspace.fault_detect import noisy_detector

    nd = noisy_detector(make_estimator(1e-3, (1e-5, 1e-3), True, detect=True)
                        .residual_filter())
    nd.last_change_thr = [0.3, 0.2, 0.5]
    nd._last_J = [[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]]
    assert nd.needed_jump(0) == pytest.approx(0.5 / s45 / 0.9)  # the filter's 90 %
    assert nd.bound_samples == nd.lag + 1 == 36
