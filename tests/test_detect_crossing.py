"""When a loss that grows must be found (issue 24, every motor on every path).

A motor that dies while its command is small makes a small jump; the law, not told, then
commands it more, and the force it takes from the task, L = u_j J_j, grows. The detector's
stated bound (``taskspace/fault_detect.py``, "A loss that grows"): from the *crossing*, the
first of ``persist`` consecutive samples at which L's component across every other row
exceeds that row's static threshold, the motor is declared within ``bound_samples`` samples
(36 through the estimator). The run records the crossing (``meta["loss_crossing"]``) and
the summary states the bound and whether it held.

The cases are the whole robot's every-path rows (``--governor``, seed 3) with the payload
bound, where the rules for a growing loss are on by default (fault_detect, "Where the rules
apply"; without the bound the detector is the one before them, bit for bit). Each must
keep the bound; the crossing and the detection are compared to the sample on the mujoco they
were measured on. Before the rules for a growing loss (slabs 45 samples late, no quarantine)
the bound failed on three of these: the Lissajous figure's motor 2 (+199 ms, crossing +69), the
minimum-jerk move's motor 2 (never found with the bound, crossing +90; +146 ms without it,
crossing +89); the two with the bound are checked to fail it (the test can fail)."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
import pytest

import clfadapt.taskspace.fault_detect as fd
from clfadapt.experiments.real_robot import WHOLE
from clfadapt.io.fault_summary import fault_figures, fault_rows
from clfadapt.run.scenarios import Scenario, run

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore")]
MEASURED_ON = "4.1.0"
PAY = {"detect_payload": 1.0}
# (path, motor, detector options): (crossing [ms after the fault], detection [ms]); None =
# never crossed / not detected. Measured on mujoco 4.1.0 (every-path cases, seed 3).
CASES: dict[tuple[str, int, str], tuple[int | None, int | None]] = {
    ("circle:0.03,0.5", 3, "pay"): (232, 249),
    ("lissajous:0.02,0.02,0.5,1", 1, "pay"): (170, 187),
    ("lissajous:0.02,0.02,0.5,1", 2, "pay"): (None, 146),  # found by the change test
    ("lissajous:0.02,0.02,0.5,1", 3, "pay"): (193, 225),
    ("minjerk:0.03,0.02,8", 1, "pay"): (111, 122),
    ("minjerk:0.03,0.02,8", 2, "pay"): (None, None),  # hovers at its row-3 threshold
}


def _scenario(path: str, k: int, opts: str, T: float = 5.3, **kw: Any) -> Scenario:
    base = {key: v for key, v in WHOLE.items() if key != "rms_window"}
    base.update(reference=path, faults=(f"motor{k}:off@5",), governor=True, duration=T,
                x0=np.zeros(4), **(PAY if opts == "pay" else {}), **kw)
    return Scenario(plant="manipulator", **base)


def _crossing_and_detection(res: Any, k: int) -> tuple[int | None, int | None, int]:
    (tf, motor, tc, n), = res.meta["loss_crossing"]
    assert motor == k and tf == 5.0
    ff = fault_figures(res)
    det = (None if ff.detected_motor is None else round(1e3 * (ff.detection_time - tf)))
    if det is not None:
        assert ff.detected_motor == k and not ff.wrong_isolation  # the right motor first
    return (None if math.isnan(tc) else round(1e3 * (tc - tf))), det, int(n)


@pytest.mark.parametrize("case", list(CASES), ids=lambda c: f"{c[0][:9]}-m{c[1]}-{c[2]}")
def test_a_growing_loss_is_found_within_the_bound_of_its_crossing(
        case: tuple[str, int, str]) -> None:
    path, k, opts = case
    res = run(_scenario(path, k, opts))
    cross, det, n = _crossing_and_detection(res, k)
    row = [v for key, v in fault_rows(res) if key == "loss crossing"]
    assert len(row) == 1
    if cross is not None:  # the bound: declared within n samples of the crossing
        assert n == 36
        assert det is not None and det <= cross + n, (cross, det)
        assert "to be isolated within 36 samples" in row[0] and "NOT" not in row[0]
    else:
        assert "stayed inside the other rows' static thresholds" in row[0]
    if mujoco.__version__ == MEASURED_ON:
        assert (cross, det) == CASES[case]
    assert res.meta["detections"] == [] or res.meta["detections"][0][1] == k  # no false alarm


def _before(monkeypatch: pytest.MonkeyPatch) -> None:
    """The detector before the rules for a growing loss: slabs lag + persist samples late,
    no quarantine."""
    post = fd.ResidualDetector.__post_init__

    def old(self: fd.ResidualDetector) -> None:
        self.ident_delay, self.ident_quarantine = self.lag + self.persist, False
        post(self)

    monkeypatch.setattr(fd.ResidualDetector, "__post_init__", old)


@pytest.mark.parametrize(("path", "k", "opts"), [
    ("lissajous:0.02,0.02,0.5,1", 2, "pay"), ("minjerk:0.03,0.02,8", 2, "pay")])
def test_before_the_rules_the_bound_failed(monkeypatch: pytest.MonkeyPatch, path: str, k: int,
                                           opts: str) -> None:
    """The identification learnt the growing loss into its set (slabs 45 samples late): the
    crossing came, and the declaration not within 36 samples of it (the summary says NOT)."""
    _before(monkeypatch)
    res = run(_scenario(path, k, opts))
    (tf, motor, tc, n), = res.meta["loss_crossing"]
    assert (tf, motor) == (5.0, k)
    ff = fault_figures(res)
    row = dict(fault_rows(res))["loss crossing"]
    if mujoco.__version__ != MEASURED_ON:  # measured on 4.1.0; elsewhere the row's verdict
        late = ff.detected_motor is None or ff.detection_time > tc + (n - 0.5) * 1e-3
        assert math.isnan(tc) or row.endswith("NOT within the bound") == late, row
        return  # agrees with its numbers (the late verdict is 4.1.0's measurement)
    cross, det, n = _crossing_and_detection(res, k)
    assert cross is not None and (det is None or det > cross + n), (cross, det)
    assert row.endswith("NOT within the bound")


@pytest.mark.parametrize(("path", "opts"), [
    ("circle:0.03,0.5", "pay"), ("lissajous:0.02,0.02,0.5,1", "pay"),
    ("minjerk:0.03,0.02,8", "pay"), ("circle:0.03,0.5", "none"),
    ("minjerk:0.03,0.02,8", "none")])
def test_a_healthy_run_isolates_nothing(path: str, opts: str) -> None:
    """The whole robot without a fault, governed, on every path (the payload picked up at 3 s
    and 20 % model error): no declaration over 10 s, the healthy residual inside its bound."""
    base = {key: v for key, v in WHOLE.items() if key != "rms_window"}
    base.update(reference=path, faults=(), governor=True, duration=10.0, x0=np.zeros(4),
                **(PAY if opts == "pay" else {}))
    res = run(Scenario(plant="manipulator", **base))
    assert res.meta["detections"] == [] and res.meta["detector_inconsistent"] == 0
    assert res.meta["detector_max_ratio"] < 1.0
    assert res.meta["loss_crossing"] == []  # nothing injected, nothing watched


def test_the_crossing_row_on_hand_made_meta() -> None:
    from clfadapt.io.fault_summary import _crossing_rows

    meta = {"dt": 1e-3, "fault_events": [(5.25, "detected", 3, "x")],
            "loss_crossing": [(5.0, 3, 5.2, 36)]}
    assert _crossing_rows(meta) == [
        "motor 3 lost at 5.000 s: its lost force left the other rows' static thresholds at "
        "5.200 s (+200 ms): to be isolated within 36 samples (by 5.236 s); isolated at "
        "5.250 s, NOT within the bound"]
    meta["fault_events"] = [(5.23, "detected", 3, "x")]
    assert _crossing_rows(meta)[0].endswith("(by 5.236 s); isolated at 5.230 s")
    meta["loss_crossing"] = [(5.0, 3, float("nan"), 0)]
    assert _crossing_rows(meta) == [
        "motor 3 lost at 5.000 s: its lost force stayed inside the other rows' static "
        "thresholds until then: no bound applies; isolated at 5.230 s"]
    meta["fault_events"] = []
    assert _crossing_rows(meta)[0].endswith("throughout: no bound applies; not isolated")


@pytest.mark.parametrize("drop", [False, True])
def test_dropped_slabs_never_clip(drop: bool) -> None:
    """CIdentifier.drop_pending: the slabs still waiting their delay are discarded (counted),
    the set stays what the older data made it; without the drop the first one clips."""
    from clfadapt.taskspace.c_ident import CIdentifier

    idn = CIdentifier(np.zeros((3, 3)), 50.0, delay=3, period=10**6)
    box = [list(v) for v in idn.current().rows]
    for _ in range(3):  # C_a . (1, 0) in [-1, 1]: a slab per row, waiting
        idn.push([1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 1.0, 1.0)
    assert [list(v) for v in idn.current().rows] == box
    if drop:
        assert idn.drop_pending() == 3 and idn.dropped == 3
    idn.push([1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 1.0, 1.0)
    xs = sorted({round(v[0], 9) for v in idn.current().rows[0]})
    assert xs == ([-50.0, 50.0] if drop else [-1.0, 1.0])


def test_a_stuck_motor_is_watched_by_the_command_less_what_it_holds() -> None:
    """Stuck motor 2 on the circle through encoders and the filter (no payload bound: the
    detector without the rules for a growing loss): its loss (u_2 - s_2) J_2 crosses at
    +101 ms and it is declared at +124 ms, within the bound; the row names it stuck."""
    res = run(Scenario(plant="manipulator", encoder=65536, estimator="kalman",
                       reference="circle:0.03,0.5", x0=np.zeros(4), faults=("motor2:stuck@5",),
                       fault_mode="detect", duration=5.2))
    cross, det, n = _crossing_and_detection(res, 2)
    assert cross is not None and det is not None and det <= cross + n == cross + 36
    row = dict(fault_rows(res))["loss crossing"]
    assert row.startswith("motor 2 stuck at 5.000 s: its lost force left") and "NOT" not in row
    if mujoco.__version__ == MEASURED_ON:
        assert (cross, det) == (101, 124)
