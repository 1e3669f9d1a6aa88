"""A wrong isolation is taken back, and reported (issue 24).

The supervisor re-tests what it believes: with motor i believed off the law commands it
nothing, so "motor i off" and "motor i healthy" predict the same force, and a residual that
then implicates motor j says, under the single-fault hypotheses {motor m off}, "motor j
failed instead of i": motor i is restored and motor j isolated (a swap keeps two healthy
motors). The summary names the motor isolated first and flags a wrong one, from the run's
events."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from clfadapt.io.fault_summary import fault_figures, fault_rows, isolations
from clfadapt.io.result import SimulationResult
from clfadapt.taskspace.fault_aware import FaultAwareController
from clfadapt.taskspace.fault_detect import ResidualDetector

J60 = [[1.0, 0.0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]]  # lines 60 degrees apart
EYE = [[1.0, 0.0], [0.0, 1.0]]


class _Residuals:
    """A residual source (the estimator's role): the given residual at each sample."""

    def __init__(self, seq: list[tuple[float, float]]) -> None:
        self.seq, self.i = seq, 0

    def residual(self) -> tuple[float, float]:
        r = self.seq[min(self.i, len(self.seq) - 1)]
        self.i += 1
        return r


def _along(j: int, n: int, a: float = 0.5) -> list[tuple[float, float]]:
    return [(a * J60[j][0], a * J60[j][1])] * n


def _supervise(seq: list[tuple[float, float]], persist: int = 3,
              lag: int | None = None) -> FaultAwareController:
    """The supervisor at rest (X = 0: no command, no friction), its detector's threshold
    0.1 N, fed ``seq``: one residual per sample (the first sample has no prediction yet);
    the change test's lag is ``persist`` unless given."""
    det = ResidualDetector(1e-3, (0.0, 0.0), c_bound=0.0, floor=0.1, persist=persist,
                           lag=persist if lag is None else lag)
    ctrl = FaultAwareController(dt=1e-3, mode="detect", detector=det,
                                residual_source=_Residuals(seq))
    for _ in seq:
        ctrl.track_floats(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, EYE, J60, [0.0, 0.0],
                          0.0, 0.0, 0.0, 0.0)
    return ctrl


def _kinds(ctrl: FaultAwareController) -> list[tuple[float, str, int]]:
    return [(round(e.t, 6), e.kind, e.motor) for e in ctrl.events]


def test_residual_for_motor_2_then_motor_1_reverses_and_swaps() -> None:
    """Samples 1-5 along row 2: motor 2 isolated at the 3rd (3 ms). Samples 6- along row 1:
    with motor 2 believed off, 3 samples in a row say motor 1 (8 ms): motor 2 is taken back
    and motor 1 isolated, at the same sample; the data then fit the belief."""
    ctrl = _supervise([(0.0, 0.0), *_along(1, 5), *_along(0, 10)])
    assert _kinds(ctrl) == [(0.003, "detected", 2), (0.008, "reversed", 2),
                            (0.008, "detected", 1)]
    assert ctrl.effectiveness == (0.0, 1.0, 1.0) and ctrl.stuck == (0.0, 0.0, 0.0)
    assert "taken back" in ctrl.events[1].message
    assert ctrl.detections() == [(0.003, 2), (0.008, 1)]
    assert ctrl.reversals() == [(0.008, 2)]


def test_a_reversal_needs_the_persistence_of_an_isolation() -> None:
    """Two samples for motor 1 (persist 3) change nothing; the detector's windows restart
    after a swap, so the next decision needs persist samples again."""
    ctrl = _supervise([(0.0, 0.0)] + _along(1, 4) + _along(0, 2) + [(0.0, 0.0)] * 3)
    assert _kinds(ctrl) == [(0.003, "detected", 2)]
    assert ctrl.effectiveness == (1.0, 0.0, 1.0)
    # after the swap (8 ms): two samples for motor 2 then healthy data: no swap back. The
    # change test (r_n - r_{n-lag}) sees the return to zero as a jump for lag samples, so
    # both windows are at zero only lag samples into the healthy data: 6 of them, not 3
    ctrl = _supervise([(0.0, 0.0)] + _along(1, 5) + _along(0, 3) + _along(1, 2)
                      + [(0.0, 0.0)] * 6)
    assert [k for _, k, _ in _kinds(ctrl)] == ["detected", "reversed", "detected"]
    assert ctrl.effectiveness == (0.0, 1.0, 1.0)
    assert ctrl.detector is not None and ctrl.detector._count == [0, 0]


def test_the_change_test_compares_no_residual_of_the_old_belief() -> None:
    """Lag 6: at the swap (8 ms) the change test's window holds three residuals along row 2
    (3-5 ms, motor 2 believed healthy). The data then fit the new belief (r = 0), and
    r_n - r_{n-6} = -row 2 for 9-11 ms would declare motor 2 again: the swap restarts the
    windows, so nothing happens."""
    ctrl = _supervise([(0.0, 0.0)] + _along(1, 5) + _along(0, 3) + [(0.0, 0.0)] * 10, lag=6)
    assert _kinds(ctrl) == [(0.003, "detected", 2), (0.008, "reversed", 2),
                            (0.008, "detected", 1)]
    assert ctrl.detector is not None and len(ctrl.detector.declared) == 2


def test_a_motor_taken_back_is_never_isolated_again() -> None:
    """Motor 2, then 1 (swap), then 2 again: motor 2 was cleared by the data at 8 ms, and now
    the data contradict motor 1's isolation too, so no single-motor belief fits the run: the
    declaration is refused and the belief kept from then on. The change test's view of the
    residual's return to row 1 (r_n - r_{n-3} along row 3, 16-18 ms) then declares motor 3:
    refused too (one event each), motor 1 stays isolated. No oscillation: the issue's
    whole-robot run had motor 2 declared again 1 s after the swap, from a residual its healthy
    run has too, and swapping back ran the arm on one motor."""
    ctrl = _supervise([(0.0, 0.0), *_along(1, 5), *_along(0, 5), *_along(1, 5),
                       *_along(0, 20)])
    assert _kinds(ctrl) == [(0.003, "detected", 2), (0.008, "reversed", 2),
                            (0.008, "detected", 1), (0.013, "not-isolated", 2),
                            (0.018, "not-isolated", 3)]
    assert ctrl.effectiveness == (0.0, 1.0, 1.0)
    assert "taken back at 0.008 s" in ctrl.events[3].message
    assert "kept since 0.013 s" in ctrl.events[4].message
    assert ctrl.reversals() == [(0.008, 2)]
    assert ctrl.detector is not None  # the detector's raw declarations, every one
    assert [(round(t, 6), j) for t, j in ctrl.detector.declared] == [
        (0.003, 1), (0.008, 0), (0.013, 1), (0.018, 2)]
    # the same residuals over and over: still no second swap
    ctrl = _supervise([(0.0, 0.0)] + _along(1, 5) + _along(0, 5) + (_along(1, 5)
                      + _along(0, 5)) * 4)
    assert [k for _, k, _ in _kinds(ctrl)] == ["detected", "reversed", "detected",
                                               "not-isolated", "not-isolated"]
    assert ctrl.effectiveness == (0.0, 1.0, 1.0)


def test_reset_forgets_what_was_taken_back() -> None:
    """A reused supervisor (:meth:`reset`) starts with no motor taken back."""
    ctrl = _supervise([(0.0, 0.0), *_along(1, 5), *_along(0, 5)])
    assert ctrl.reversals() == [(0.008, 2)]
    ctrl.reset()
    ctrl.residual_source = _Residuals([(0.0, 0.0), *_along(1, 5)])
    for _ in range(6):
        ctrl.track_floats(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, EYE, J60, [0.0, 0.0],
                          0.0, 0.0, 0.0, 0.0)
    assert _kinds(ctrl) == [(0.003, "detected", 2)]


def test_a_swap_that_leaves_parallel_rows_is_refused() -> None:
    """Condition (8): the two motors left must have rows that are not parallel. Rows 2 and 3
    parallel: with motor 3 isolated, a motor-1 residual cannot be a swap (it would leave
    rows 2 and 3)."""
    ctrl = FaultAwareController(dt=1e-3, mode="detect")
    J = [[1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]
    ctrl._isolate(0.1, 2, 3)
    ctrl._decide(0.2, 0, J, [False, False, True])
    assert ctrl.effectiveness == (1.0, 1.0, 0.0)
    assert [e.kind for e in ctrl.events] == ["detected", "not-isolated"]
    assert "parallel" in ctrl.events[-1].message


# -- the report, from the run's events ------------------------------------------------------
def _result(events: list[tuple], faults: list[str], detections: list[tuple] | None = None,
            ) -> SimulationResult:
    """A result built by hand: only its meta matters here (the x rows: a small error)."""
    t = np.arange(0.0, 6.0, 0.5)
    x = np.zeros((t.size, 4))
    x[:, 0] = 1e-4
    meta: dict[str, Any] = {"plant": "manipulator", "faults": faults, "fault_mode": "detect",
                            "torque_limit": None, "fault_events": events,
                            "detections": detections or []}
    z = np.zeros(t.size)
    return SimulationResult(t=t, x=x, tau=np.zeros((t.size, 3)), c_hat=np.zeros((t.size, 2, 2)),
                            V=z, W=z, a=z, beta=z, saturated=np.zeros(t.size, bool),
                            c_true=np.eye(2), meta=meta)


WRONG = [(5.13, "detected", 2, "detector: motor 2 isolated, treated as off"),
         (5.149, "reversed", 2, "detector: motor 2 taken back"),
         (5.149, "detected", 1, "detector: motor 1 isolated, treated as off")]


def test_the_row_names_the_wrong_motor_and_the_reversal() -> None:
    res = _result(WRONG, ["motor1:off@5"], detections=[(5.13, 2), (5.149, 1)])
    f = fault_figures(res)
    assert (f.detection_time, f.detected_motor) == (5.13, 2)
    assert f.wrong_isolation and f.correct_time == 5.149 and f.reversals == 1
    assert f.false_alarms == 1
    rows = dict(fault_rows(res))
    assert rows["detection time"] == (
        "5.130 s (motor 2 isolated: WRONG, the fault was motor 1; reversed at 5.149 s, "
        "motor 1 isolated at 5.149 s, 149 ms after the fault)")
    assert rows["isolations"] == "motor 2 at 5.130 s, reversed at 5.149 s; motor 1 at 5.149 s"
    assert [(i.t, i.motor, i.reversed_at) for i in isolations(res.meta)] == [
        (5.13, 2, 5.149), (5.149, 1, None)]


def test_a_wrong_isolation_never_reversed_says_so() -> None:
    refused = (5.149, "not-isolated", 1, "detector: motor 1 inconsistent, not isolated")
    res = _result([*WRONG[:1], refused], ["motor1:off@5"], detections=[(5.13, 2), (5.149, 1)])
    rows = dict(fault_rows(res))
    assert rows["detection time"] == ("5.130 s (motor 2 isolated: WRONG, the fault was motor "
                                      "1; never reversed, motor 1 never isolated)")
    f = fault_figures(res)
    assert f.detected_motor == 2 and math.isnan(f.correct_time) and f.reversals == 0


def test_a_right_isolation_keeps_its_row() -> None:
    res = _result([(5.047, "detected", 1, "detector: motor 1 isolated, treated as off")],
                  ["motor1:off@5"], detections=[(5.047, 1)])
    rows = dict(fault_rows(res))
    assert rows["detection time"] == "5.047 s (motor 1, 47 ms after the fault)"
    assert rows["isolations"] == "motor 1 at 5.047 s"
    f = fault_figures(res)
    assert not f.wrong_isolation and f.correct_time == 5.047 and f.false_alarms == 0


def test_a_refused_declaration_is_no_detection() -> None:
    """The detector's raw declarations are not what the supervisor did: a declaration it
    refused names no isolated motor (the issue's summary named it)."""
    res = _result([(5.149, "not-isolated", 1, "detector: motor 1 inconsistent")],
                  ["motor1:off@5"], detections=[(5.149, 1)])
    f = fault_figures(res)
    assert f.detected_motor is None and math.isnan(f.detection_time)
    assert dict(fault_rows(res))["detection time"] == "not detected"


def test_a_right_isolation_taken_back_says_wrongly() -> None:
    res = _result([(5.047, "detected", 1, "detector: motor 1 isolated, treated as off"),
                   (5.5, "reversed", 1, "detector: motor 1 taken back"),
                   (5.5, "detected", 2, "detector: motor 2 isolated, treated as off")],
                  ["motor1:off@5"], detections=[(5.047, 1), (5.5, 2)])
    rows = dict(fault_rows(res))
    assert rows["detection time"] == ("5.047 s (motor 1, 47 ms after the fault; WRONGLY "
                                      "reversed at 5.500 s)")
    assert rows["isolations"] == "motor 1 at 5.047 s, reversed at 5.500 s; motor 2 at 5.500 s"
    f = fault_figures(res)
    assert not f.wrong_isolation and f.reversals == 1 and f.false_alarms == 1


def test_a_reversal_closes_its_own_motors_isolation() -> None:
    """Four motors: 1 then 2 isolated, 1 taken back: motor 2's isolation stays in force; the
    isolations row lists them in the order they were made."""
    meta = {"fault_events": [(5.1, "detected", 1, ""), (5.2, "detected", 2, ""),
                             (5.3, "reversed", 1, ""), (5.3, "detected", 4, "")]}
    assert isolations(meta) == [(5.1, 1, 5.3), (5.2, 2, None), (5.3, 4, None)]
    # a result saved before the events were kept: the declarations, none reversed
    assert isolations({"detections": [(5.1, 1)]}) == [(5.1, 1, None)]


class _Rec:
    """What log_faults calls on a Recorder, kept (no file)."""

    def __init__(self) -> None:
        self.events: list[tuple[float, str, str]] = []

    def log_event(self, t: float, text: str, level: str = "warn") -> None:
        self.events.append((t, text, level))


def test_the_recording_lists_each_isolation_and_reversal_and_flags_the_wrong_one() -> None:
    from clfadapt.io.fault_recording import log_faults

    rec = _Rec()
    log_faults(rec, _result(WRONG, ["motor1:off@5"], detections=[(5.13, 2), (5.149, 1)]))
    assert rec.events == [
        (5.0, "fault: motor1:off@5 (injected)", "error"),
        (5.13, WRONG[0][3], "warn"),
        (5.13, "summary: the isolation of motor 2 at 5.130 s was WRONG (injected: "
         "motor1:off@5); reversed at 5.149 s", "error"),
        (5.149, WRONG[1][3], "warn"),
        (5.149, WRONG[2][3], "warn")]  # motor 1's, right: not flagged
    # a healthy run's isolation is wrong too; a refusal is logged, not flagged
    rec = _Rec()
    log_faults(rec, _result([(3.0, "detected", 3, "detector: motor 3 isolated"),
                             (4.0, "not-isolated", 1, "detector: motor 1 inconsistent")], []))
    assert [(t, lv) for t, _, lv in rec.events] == [(3.0, "warn"), (3.0, "error"),
                                                   (4.0, "warn")]
    assert rec.events[1][1].endswith("WRONG (injected: none); never reversed")


# -- end to end: the reproduction -------------------------------------------------------
@pytest.mark.slow
def test_whole_robot_on_the_lissajous_path_recovers_from_the_wrong_motor() -> None:
    """The whole robot on lissajous:0.02,0.02,0.5,1, motor 1 off at 5 s, 20 s: before, motor 2
    was isolated at 5.130 s, motor 1 refused at 5.149 s and the arm ran on one motor (78 mm
    RMS). Now motor 2 is taken back and motor 1 isolated at 5.149 s; motor 2's declaration at
    6.125 s (a residual the healthy run has too) is refused, not swapped back (that ran the
    arm on one motor again, 41 mm RMS), and the arm tracks: 0.144 mm RMS over 6-20 s."""
    from clfadapt.experiments.real_robot import WHOLE
    from clfadapt.run.scenarios import Scenario, run
    from clfadapt.taskspace import fault_detect as fd

    post = fd.ResidualDetector.__post_init__

    def before(self: fd.ResidualDetector) -> None:  # the detector as the issue found it:
        self.ident_delay, self.ident_quarantine = self.lag + self.persist, False  # the rules
        post(self)  # for a growing loss isolate motor 1 at +38 ms here, motor 2 not first

    mp = pytest.MonkeyPatch()
    mp.setattr(fd.ResidualDetector, "__post_init__", before)
    kw = {**WHOLE, "reference": "lissajous:0.02,0.02,0.5,1", "duration": 20.0,
          "rms_window": (6.0, 20.0)}
    try:
        res = run(Scenario(plant="manipulator", **kw))
    finally:
        mp.undo()
    iso = isolations(res.meta)
    assert [i.motor for i in iso] == [2, 1] and iso[0].reversed_at == iso[1].t
    assert iso[-1].reversed_at is None  # motor 1, in force at the end
    assert res.extras["health_believed"][-1].tolist() == [0.0, 1.0, 1.0]
    f = fault_figures(res)
    assert f.wrong_isolation and f.reversals == 1 and f.correct_time - 5.0 < 0.3
    text = dict(fault_rows(res))["detection time"]
    assert "motor 2 isolated: WRONG, the fault was motor 1; reversed at" in text
    kinds = [e[1] for e in res.meta["fault_events"]]
    assert kinds[:3] == ["detected", "reversed", "detected"]
    assert set(kinds[3:]) <= {"not-isolated"}  # later declarations refused, the belief kept
    e = np.hypot(res.x[:, 0], res.x[:, 1])
    after = e[res.t >= f.correct_time + 0.2]
    assert math.sqrt(float(np.mean(after ** 2))) < 0.3e-3  # the whole robot's target
    win = e[res.t >= 6.0]
    assert math.sqrt(float(np.mean(win ** 2))) < 0.3e-3  # the row's window, 6-20 s
    assert e[-1] < 1e-3 and f.max_chat_fro < 10.0  # no wind-up to the guard's bound (50)


def _conflict(u3: float, r: tuple[float, float], limit: float | None = None
              ) -> FaultAwareController:
    """A supervisor in the state of the question: motor 3 isolated at 1 ms, taken back at
    2 ms for motor 2, and now declared again; its last command to motor 3 ``u3`` and this
    sample's residual ``r``."""
    from clfadapt.taskspace.fault_aware import FaultEvent

    ctrl = FaultAwareController(dt=1e-3, mode="detect", residual_source=_Residuals([]))
    ctrl.limit = limit
    ctrl.events += [FaultEvent(0.001, "detected", 3, ""), FaultEvent(0.002, "reversed", 3, ""),
                    FaultEvent(0.002, "detected", 2, "")]
    ctrl.set_health([1.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    ctrl._taken_back[2] = 0.002
    ctrl._last_cmd, ctrl._last_r = [0.0, 0.0, u3], r
    return ctrl


def test_which_belief_the_residual_fits_decides_a_second_declaration() -> None:
    """r + J_3 u_3 (u_3 clamped to the limit) against r, by hand: motor 3 dead under the held
    belief leaves r = -J_3 u_3, and the first belief (motor 3 off) fits: it comes back, frozen;
    a residual that motor 3's command does not explain keeps the held belief, as before."""
    j3 = J60[2]
    dead = (-j3[0] * 0.4 + 0.01, -j3[1] * 0.4 - 0.01)  # motor 3 lost its 0.4 N m
    ctrl = _conflict(0.4, dead)
    ctrl._decide(0.003, 2, J60, [False, True, False])
    assert _kinds(ctrl)[-2:] == [(0.003, "reversed", 2), (0.003, "detected", 3)]
    assert ctrl.effectiveness == (1.0, 1.0, 0.0)
    assert "kept from now on" in ctrl.events[-2].message
    ctrl._decide(0.004, 0, J60, [False, False, True])  # frozen: nothing moves any more
    assert ctrl.effectiveness == (1.0, 1.0, 0.0) and _kinds(ctrl)[-1][1] == "not-isolated"
    # the same residual, but motor 3 was asked for little: it does not explain it
    ctrl = _conflict(0.05, dead)
    ctrl._decide(0.003, 2, J60, [False, True, False])
    assert ctrl.effectiveness == (1.0, 0.0, 1.0) and _kinds(ctrl)[-1] == (0.003,
                                                                           "not-isolated", 3)
    # a command beyond the limit: the model predicted the clamped 0.4 (it fits), not 0.9
    ctrl = _conflict(0.9, dead, limit=0.4)
    ctrl._decide(0.003, 2, J60, [False, True, False])
    assert ctrl.effectiveness == (1.0, 1.0, 0.0)
    ctrl = _conflict(0.9, dead)  # unclamped, 0.9 overshoots: |r + J u| > |r| / 2
    ctrl._decide(0.003, 2, J60, [False, True, False])
    assert ctrl.effectiveness == (1.0, 0.0, 1.0)


def test_the_whole_robot_recovers_the_belief_the_data_fit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The whole robot on lissajous:0.02,0.02,0.5,1, motor 3 off at 5 s, governed, without the
    frozen set's test (with it motor 3 is isolated at +202 ms, and nothing is swapped:
    tests/test_stuck_frozen.py): motor 3 isolated, swapped for motor 2 (wrongly), then
    declared again; the residual fits motor 3 off, so it comes back and the arm ends on the
    two healthy motors (33 mm RMS over 6-20 s when the wrong belief was kept)."""
    from clfadapt.experiments.real_robot import WHOLE
    from clfadapt.run.scenarios import Scenario, run
    from clfadapt.taskspace import fault_detect as fd

    post = fd.ResidualDetector.__post_init__

    def no_iso(self: fd.ResidualDetector) -> None:  # and as before the rules for a loss
        self.iso_emptied = False  # that grows (fault_detect, "A loss that grows")
        self.ident_delay, self.ident_quarantine = self.lag + self.persist, False
        post(self)

    monkeypatch.setattr(fd.ResidualDetector, "__post_init__", no_iso)
    kw = {**WHOLE, "reference": "lissajous:0.02,0.02,0.5,1", "faults": ("motor3:off@5",),
          "governor": True, "x0": np.zeros(4)}
    res = run(Scenario(plant="manipulator", **kw))
    ev = [(e[1], e[2]) for e in res.meta["fault_events"] if e[1] in ("detected", "reversed")]
    assert ev[:2] == [("detected", 3), ("reversed", 3)]
    assert ev[-2:] == [("reversed", 2), ("detected", 3)]
    assert res.extras["health_believed"][-1].tolist() == [1.0, 1.0, 0.0]
    x1 = np.hypot(res.x[:, 0], res.x[:, 1])
    assert np.sqrt(np.mean(x1[res.t >= 6.0] ** 2)) < 5e-3
