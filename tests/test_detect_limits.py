"""What holds the late detections back (issue 24: every motor on every path within 100 ms, a
stuck motor on a path within 0.5 s), measured against what a strip test could see.

The detector's static threshold across row i (``taskspace/fault_detect.py``) is the sum of
the residual's noise margin k d_std |M n_i|, the velocity-noise margin, the delta box and the
floor (seen through the filter), the payload's share, and the identified set's spread along
the filtered regressor. A loss is seen once its component across every other row exceeds
that row's threshold (its *crossing*, ``meta["loss_crossing"]``). Here each case's loss is
held against three thresholds of the same samples: the detector's own; the same with C known
exactly (the set's spread removed); and the noise alone (the residual's and the velocity's
margins). A crossing with C known exactly that comes after the target says that no strip test
with these noise margins and this delta box meets it, however well C were identified:

- the stuck motor 1 on the circle through encoders: its loss crosses the C-exact thresholds
  only at +607 ms (the noise alone: +238 ms): the 0.5 s is out of reach;
- the circle's motor 3 and the Lissajous figure's motor 1 (the whole robot, the payload
  bound): +203 and +141 ms with C exact: the 100 ms is out of reach;
- the minimum-jerk move's motors: +35 / +32 ms with C exact. There the path is a straight
  line, so C's component across it is never excited: the identified set keeps |C_a| at the
  assumed bound (50 N s/m) and the velocity-noise margin at 0.117 N. Told the robot's bound
  (``--chat-bound 10``; C1 has 5.5) every motor is found within 100 ms, the right one, and
  the healthy runs on the three paths isolate nothing.

Each number is compared to the sample on the mujoco it was measured on (4.1.0); elsewhere the
orderings that carry the argument are checked."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
import pytest

import clfadapt.taskspace.fault_aware as fa
import clfadapt.taskspace.fault_detect as fd
from clfadapt.experiments.real_robot import WHOLE
from clfadapt.io.fault_summary import fault_figures
from clfadapt.run.scenarios import Scenario, run
from clfadapt.sim.faults import FaultKind

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore")]
MEASURED_ON = "4.1.0"
TOLD = 10.0  # [N s/m] the |C|_F bound told (C1: 5.5)


def _whole(path: str, fault: str, T: float, **kw: Any) -> Scenario:
    base = {key: v for key, v in WHOLE.items() if key != "rms_window"}
    base.update(reference=path, faults=(fault,) if fault else (), governor=True, duration=T,
                x0=np.zeros(4), detect_payload=1.0, **kw)
    return Scenario(plant="manipulator", **base)


def _stuck() -> Scenario:
    return Scenario(plant="manipulator", encoder=65536, estimator="kalman",
                    reference="circle:0.03,0.5", x0=np.zeros(4), faults=("motor1:stuck@5",),
                    fault_mode="detect", duration=5.7)


class _Watch:
    """Per sample after the fault: the loss's component across each row [N] and the static
    test's threshold split into its parts (the detector's own static strips, read as they are
    computed)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.rows: list[tuple[float, list[float], list[float], list[float], list[float]]] = []
        self._calls: list[tuple[list[float], list[float]]] = []
        self._noise: list[float] = []
        self._vmar = 0.0
        strips, test, terms, cross = (fd._strips, fd.ResidualDetector._test,
                                      fd.ResidualDetector._set_terms,
                                      fa.FaultAwareController._crossing)
        watch = self

        def _strips(rx: float, ry: float, rho: float, J: Any, gens: Any, extra: Any = None,
                    thr_out: Any = None) -> Any:
            thr = [] if thr_out is None else thr_out
            out = strips(rx, ry, rho, J, gens, extra, thr)
            watch._calls.append((list(thr), [] if extra is None else list(extra)))
            return out

        def _set_terms(self: fd.ResidualDetector, crows: Any, ufx: float, ufy: float) -> Any:
            out = terms(self, crows, ufx, ufy)
            if not watch._vmar:  # the first call of a sample is the current set's
                nz = self.noise
                watch._vmar = ((min(math.hypot(*out[2]), self.c_bound) + max(self.N))
                               * math.sqrt(2.0) * nz.k * nz.v_std)
            return out

        def _test(self: fd.ResidualDetector, t: float, rx: float, ry: float, x2x: float,
                  x2y: float, excluded: Any, prev: Any, acc: Any = None) -> Any:
            watch._calls, watch._vmar = [], 0.0
            m00, m01, m11 = prev[:3]
            nz = self.noise
            watch._noise = [nz.k * nz.d_std * math.hypot(m00 * jy - m01 * jx,
                                                         m01 * jy - m11 * jx)
                            / math.hypot(jx, jy) for jx, jy in prev[8]]
            return test(self, t, rx, ry, x2x, x2y, excluded, prev, acc)

        def _crossing(self: fa.FaultAwareController, t: float, det: Any, excl: Any) -> None:
            if self._cross and self._last_cmd is not None and watch._calls:
                f, _, run_ = self._cross[0]
                J = det._last_J
                if t - self.dt >= f.t - 1e-9 and J:
                    j, lim = f.index, self.limit
                    u = self._last_cmd[j]
                    u = u if lim is None else max(-lim, min(lim, u))
                    if f.kind is FaultKind.STUCK:
                        u -= 0.0 if math.isnan(run_[2]) else run_[2]
                    loss = [abs(u * (J[j][0] * iy - J[j][1] * ix)) / math.hypot(ix, iy)
                            for ix, iy in J]
                    thr, extra = watch._calls[0]
                    spread = [x - v for x, v in zip(extra, watch._noise, strict=True)]
                    noise = [v + watch._vmar for v in watch._noise]
                    watch.rows.append((t - f.t, loss, thr, spread, noise))
            cross(self, t, det, excl)

        monkeypatch.setattr(fd, "_strips", _strips)
        monkeypatch.setattr(fd.ResidualDetector, "_test", _test)
        monkeypatch.setattr(fd.ResidualDetector, "_set_terms", _set_terms)
        monkeypatch.setattr(fa.FaultAwareController, "_crossing", _crossing)

    def crossing(self, j: int, level: str, persist: int = fd.DETECT_PERSIST) -> int | None:
        """[ms after the fault] the first of ``persist`` consecutive samples at which the
        loss of motor j (1-based) exceeds, across every other row, the threshold ``level``
        (own, c_exact, noise); None if never."""
        run_, start = 0, 0.0
        for dt, loss, thr, spread, noise in self.rows:
            lim = {"own": thr, "c_exact": [a - b for a, b in zip(thr, spread, strict=True)],
                   "noise": noise}[level]
            if all(loss[i] > lim[i] for i in range(len(loss)) if i != j - 1):
                start = dt if run_ == 0 else start
                run_ += 1
                if run_ >= persist:
                    return round(1e3 * start)
            else:
                run_ = 0
        return None


# case: (scenario, motor, the target [ms], measured on 4.1.0: (c_exact, noise) crossings)
LIMITS: dict[str, tuple[Any, int, int, tuple[int, int]]] = {
    "stuck1-encoders-circle": (_stuck, 1, 500, (607, 238)),
    "circle-m3": (lambda: _whole("circle:0.03,0.5", "motor3:off@5", 5.3), 3, 100, (203, 52)),
    "lissajous-m1": (lambda: _whole("lissajous:0.02,0.02,0.5,1", "motor1:off@5", 5.25), 1,
                     100, (141, 108)),
}


@pytest.mark.parametrize("case", list(LIMITS))
def test_even_with_c_known_exactly_the_loss_crosses_after_the_target(
        monkeypatch: pytest.MonkeyPatch, case: str) -> None:
    make, k, target, measured = LIMITS[case]
    w = _Watch(monkeypatch)
    res = run(make())
    assert res.meta["detections"][0][1] == k  # found, the right motor, but late
    c_exact, noise = w.crossing(k, "c_exact"), w.crossing(k, "noise")
    assert c_exact is not None and noise is not None
    assert c_exact > target  # no strip test with these noise margins meets the target
    assert noise < c_exact  # what the noise alone would allow comes earlier
    own = w.crossing(k, "own")
    assert own is None or own >= c_exact  # the set's spread only delays it further
    if mujoco.__version__ == MEASURED_ON:
        assert (c_exact, noise) == measured


# the default bound on the minimum-jerk move: (crossing with C exact, own crossing, detection)
# [ms after the fault], measured on 4.1.0
DEFAULT_BOUND: dict[int, tuple[int | None, ...]] = {1: (35, 111, 122), 2: (32, None, None),
                                                    3: (12, 51, 72)}


@pytest.mark.parametrize("k", [1, 2, 3])
def test_on_the_straight_move_c_across_it_stays_at_the_bound(
        monkeypatch: pytest.MonkeyPatch, k: int) -> None:
    """The minimum-jerk move with the default bound (50 N s/m): the set's largest |C_a| is
    the bound, the velocity-noise margin 0.117 N; with C known exactly each loss crosses
    within 40 ms, while the detector's own thresholds put it past 100 ms or never."""
    w = _Watch(monkeypatch)
    res = run(_whole("minjerk:0.03,0.02,8", f"motor{k}:off@5", 5.2))
    assert w._vmar == pytest.approx(0.117, abs=0.002)
    c_exact, own = w.crossing(k, "c_exact"), w.crossing(k, "own")
    assert c_exact is not None and c_exact < 40
    assert own is None or own > 40
    ff = fault_figures(res)
    assert ff.detected_motor in (None, k) and not ff.wrong_isolation
    det = None if ff.detected_motor is None else round(1e3 * (ff.detection_time - 5.0))
    if k != 3:  # motor 1 found after 100 ms, motor 2 not at all
        assert det is None or det > 100
    if mujoco.__version__ == MEASURED_ON:
        assert (c_exact, own, det) == DEFAULT_BOUND[k]


# told |C|_F <= 10: (detection [ms after the fault], measured on 4.1.0)
TOLD_MS = {1: 77, 2: 65, 3: 42}


@pytest.mark.parametrize("k", [1, 2, 3])
def test_told_the_bound_every_motor_on_the_straight_move_is_found_within_100_ms(
        k: int) -> None:
    res = run(_whole("minjerk:0.03,0.02,8", f"motor{k}:off@5", 5.2, chat_bound=TOLD))
    ff = fault_figures(res)
    assert ff.detected_motor == k and not ff.wrong_isolation and ff.false_alarms == 0
    det = round(1e3 * (ff.detection_time - ff.fault_time))
    assert det <= 100
    (_, motor, tc, n), = res.meta["loss_crossing"]
    assert motor == k and not math.isnan(tc) and ff.detection_time <= tc + n * 1e-3 + 1e-9
    if mujoco.__version__ == MEASURED_ON:
        assert det == TOLD_MS[k]


@pytest.mark.parametrize("path", ["circle:0.03,0.5", "lissajous:0.02,0.02,0.5,1",
                                  "minjerk:0.03,0.02,8"])
def test_told_the_bound_a_healthy_run_isolates_nothing(path: str) -> None:
    res = run(_whole(path, "", 10.0, chat_bound=TOLD))
    assert res.meta["detections"] == [] and res.meta["detector_inconsistent"] == 0
    assert res.meta["detector_max_ratio"] < 1.0
