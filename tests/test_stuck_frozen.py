"""A stuck motor on a path, found through the identified set's emptying (issue 24).

The identification of C learns a slowly growing lost torque into its set, so the static and
change tests stay inside; the set then empties. After an emptying the detector runs the static
strips with C in the set frozen from before (``taskspace/fault_detect.py``, "When the set
empties"): strip j removes motor j's unknown torque, so the stuck motor's strip holds and the
others fail. Measured: on circle:0.03,0.5 through encoders and the Kalman filter, a stuck
motor 3 at +139 ms (+1.30 s before), motor 1 at +683 ms (never before), motor 2 at +124 ms (the
change test, as before); the whole robot: motor 3 at +109 ms (+1.41 s), motor 1 at +618 ms
(+1.84 s). A healthy run never empties the set, so it is the run without the new test, bit for
bit."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest

import clfadapt.taskspace.fault_detect as fd
from clfadapt.experiments.real_robot import WHOLE
from clfadapt.run.scenarios import Scenario, run

pytestmark = pytest.mark.filterwarnings("ignore")
MEASURED_ON = "4.1.0"  # the mujoco the detection times were measured on (the promises hold
# on the others: the right motor, within the window each test states)


def _enc(k: int, T: float = 5.8, **kw: Any) -> Scenario:
    return Scenario(plant="manipulator", encoder=65536, estimator="kalman",
                    reference="circle:0.03,0.5", x0=np.zeros(4),
                    faults=(f"motor{k}:stuck@5",), fault_mode="detect", duration=T, **kw)


def _whole(T: float, faults: tuple[str, ...], seed: int = 3) -> Scenario:
    kw = {k: v for k, v in WHOLE.items() if k != "rms_window"}
    kw.update(x0=np.array(kw["x0"]), faults=faults, duration=T, seed=seed)
    return Scenario(plant="manipulator", **kw)


def _off(monkeypatch: pytest.MonkeyPatch) -> None:
    """The detector without the frozen set's test (iso_emptied False)."""
    post = fd.ResidualDetector.__post_init__

    def no_iso(self: fd.ResidualDetector) -> None:
        self.iso_emptied = False
        post(self)

    monkeypatch.setattr(fd.ResidualDetector, "__post_init__", no_iso)


def test_stuck_motor3_on_the_circle_found_within_half_a_second() -> None:
    res = run(_enc(3))
    det = res.meta["detections"]
    assert det and det[0][1] == 3, det
    assert 5.0 < det[0][0] <= 5.5, det
    if mujoco.__version__ == MEASURED_ON:  # to the sample; 5.224 s on mujoco 4.0.1
        assert det[0][0] == pytest.approx(5.139, abs=1e-9)
    assert res.meta["detector_ident_emptied"] >= 1


def test_stuck_motor3_whole_robot_within_half_a_second() -> None:
    det = run(_whole(5.8, ("motor3:stuck@5",))).meta["detections"]
    assert det and det[0][1] == 3 and 5.0 < det[0][0] <= 5.5, det


def test_stuck_motor1_on_the_circle_found_right() -> None:
    """Motor 1's lost torque across the other rows stays under their strips until ~5.6 s even
    with the set frozen at the fault (the issue's 0.5 s is not reached: +683 ms)."""
    det = run(_enc(1, 6.0)).meta["detections"]
    assert det and det[0][1] == 1 and 5.0 < det[0][0] <= 5.8, det
    if mujoco.__version__ == MEASURED_ON:  # to the sample; 5.628 s on mujoco 4.0.1
        assert det[0][0] == pytest.approx(5.683, abs=1e-9)


def test_without_it_the_stuck_motor3_is_late(monkeypatch: pytest.MonkeyPatch) -> None:
    _off(monkeypatch)
    det = run(_enc(3)).meta["detections"]
    assert not det or det[0][0] > 5.5, det


def test_healthy_whole_robot_never_empties_and_is_bit_for_bit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    on = run(_whole(8.0, (), seed=0))
    assert on.meta["detections"] == [] and on.meta["detector_ident_emptied"] == 0
    _off(monkeypatch)
    off = run(_whole(8.0, (), seed=0))
    assert np.array_equal(on.x, off.x) and np.array_equal(on.u, off.u)


def test_the_window_needs_an_emptying() -> None:
    """Validation, and the window closed while the set never empties."""
    with pytest.raises(ValueError, match="iso_snap"):
        fd.ResidualDetector(1e-3, noise=fd.DetectorNoise(0.01, 0.5, 0.002, 5.0, 1.25, lag=15),
                            lag=15, identify=True, filter_A=((0.0,) * 3,) * 3, iso_snap=0)
    d = fd.ResidualDetector(1e-3, noise=fd.DetectorNoise(0.01, 0.5, 0.002, 5.0, 1.25, lag=15),
                            lag=15, identify=True, filter_A=((0.0,) * 3,) * 3)
    d._iso_arm(False, ([(0.0, 0.0)] * 3, [(0.0, 0.0)] * 3))
    assert d._iso_set is None and d._iso_decide(0.0, 5.0, 1, [False] * 3) is None


def test_motor3_off_on_the_lissajous_found_without_a_swap() -> None:
    """The every-path row (governed) whose motor 3 was isolated at +1421 ms and then swapped
    for motor 2: the frozen set finds it at +202 ms, and nothing is swapped."""
    kw = {k: v for k, v in WHOLE.items() if k != "rms_window"}
    kw.update(reference="lissajous:0.02,0.02,0.5,1", faults=("motor3:off@5",), governor=True,
              x0=np.zeros(4), duration=7.0)
    res = run(Scenario(plant="manipulator", **kw))
    ev = [(e[1], e[2]) for e in res.meta["fault_events"] if e[1] in ("detected", "reversed")]
    assert ev == [("detected", 3)]
    assert 5.0 < res.meta["detections"][0][0] <= 5.25
