"""The arm's motor-fault detector (:mod:`clfadapt.taskspace.fault_detect_nd`): its change
test on synthetic residuals with known answers, and its stated bound on arm7."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.fault_detect_nd import ArmDetector

H = np.eye(4) * np.array([2.0, 1.0, 3.0, 0.5])  # a serial arm: motor j on joint j


def _feed(det: ArmDetector, rs: np.ndarray, excluded=None) -> list[tuple[int, int, float]]:
    ex = np.zeros(H.shape[0], dtype=bool) if excluded is None else excluded
    out = []
    for i, r in enumerate(rs):
        j, alpha, _note = det.check(r, H, ex)
        if j is not None:
            out.append((i, j, alpha))
    return out


def test_a_step_along_one_motor_is_declared_within_lag_and_persistence() -> None:
    dt = 1e-3
    det = ArmDetector(dt, sigma_d=np.full(4, 1e-3), drift=np.full(4, 0.01))
    rng = np.random.default_rng(0)
    rs = rng.normal(0, 1e-3, (400, 4))
    rs[200:] += -0.3 * H[2]  # motor 3 (0-based 2) loses its command 0.3: r jumps by -u h
    got = _feed(det, rs)
    assert len(got) == 1
    i, j, alpha = got[0]
    assert j == 2 and alpha == pytest.approx(-0.3, rel=0.05)
    assert 200 <= i <= 200 + det.P + 2  # the jump is whole in dr at once here


def test_noise_alone_is_never_declared() -> None:
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-3), drift=0.0)
    rs = np.random.default_rng(1).normal(0, 1e-3, (20000, 4))
    assert _feed(det, rs) == []


def test_a_change_no_single_motor_explains_is_reported_once_and_not_declared() -> None:
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0)
    rs = np.zeros((300, 4))
    rs[100:] += 0.1 * (H[0] + H[1])  # two motors at once
    notes = []
    ex = np.zeros(4, dtype=bool)
    for r in rs:
        j, _, note = det.check(r, H, ex)
        assert j is None
        if note:
            notes.append(note)
    assert len(notes) == 1 and "no single motor explains it" in notes[0]


def test_an_excluded_motor_is_not_fitted_and_the_hold_after_a_declaration() -> None:
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0, hold_s=0.05)
    rs = np.zeros((400, 4))
    rs[100:] += -0.2 * H[1]
    rs[130:] += -0.2 * H[3]  # inside the hold after the first declaration: not tested
    got = _feed(det, rs)
    assert [j for _, j, _ in got] == [1]
    det2 = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0)
    ex2 = np.array([False, True, False, False])  # motor 2 already out: not a candidate
    assert _feed(det2, np.where(np.arange(400)[:, None] >= 100, -0.2 * H[1], 0.0), ex2) == []


def test_two_motors_on_one_joint_cannot_be_told_apart() -> None:
    """A second motor on joint 1 (a parallel direction): a step there fits both, so neither
    is declared."""
    H2 = np.vstack((H, 0.5 * H[0]))
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0)
    ex = np.zeros(5, dtype=bool)
    notes = []
    for i in range(300):
        r = -0.2 * H[0] if i >= 100 else np.zeros(4)
        j, _, note = det.check(r, H2, ex)
        assert j is None
        notes += [note] if note else []
    assert notes and "motors 1, 5 all explain it" in notes[0]


def test_two_nearly_parallel_motors_within_the_tolerance_are_not_declared() -> None:
    """Motor 5 on joint 1 with a small lean towards joint 2: a step along motor 1 fits both
    within FIT_TOL, so it is ambiguous and not declared, though motor 1 fits better."""
    H2 = np.vstack((H, H[0] + 0.1 * H[1] / 2.0))
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0)
    ex = np.zeros(5, dtype=bool)
    for i in range(300):
        r = -0.2 * H[0] if i >= 100 else np.zeros(4)
        j, _, _ = det.check(r, H2, ex)
        assert j is None


def test_a_lost_torque_that_builds_up_is_seen_by_the_long_lag_only() -> None:
    """A dead motor whose command ramps up (the controller asking more of it): the lost
    torque -u(t) h_j changes by 1.5 short-lag thresholds per 15 ms, below the isolation
    margin, but by 2.2 long-lag thresholds per 50 ms (the drift bound grows with the lag,
    the noise term does not): found by the long lag about 50 ms after the ramp starts,
    never by the short one alone."""
    dt = 1e-3
    rs = np.random.default_rng(0).normal(0, 1e-3, (600, 4))
    t = np.arange(600) * dt
    rs += -np.clip(0.6 * (t - 0.2), 0.0, None)[:, None] * H[2]
    # (no confirmation below the margin here: the lags alone)
    short = ArmDetector(dt, sigma_d=np.full(4, 1e-3), drift=np.full(4, 0.01), confirm_s=10.0)
    assert short.lags == (15,) and _feed(short, rs) == []
    det = ArmDetector(dt, sigma_d=np.full(4, 1e-3), drift=np.full(4, 0.01), long_lag_s=0.05,
                      confirm_s=10.0)
    assert det.lags == (15, 50)
    got = _feed(det, rs)
    i, j, alpha = got[0]
    assert j == 2 and 200 + 40 <= i <= 200 + 60
    assert alpha == pytest.approx(-0.6 * (t[i] - 0.2), rel=0.1)  # the command lost then


def _ramp(det: ArmDetector, dirs: list[int], n: int = 600) -> np.ndarray:
    """A residual that from sample 100 on ramps by 1.5 short-lag thresholds per lag along the
    joint of ``dirs[(i - 100) // 30]`` (a lost torque growing with the command)."""
    rs = np.zeros((n, 4))
    for i in range(100, n):
        j = dirs[((i - 100) // 30) % len(dirs)]
        rs[i] = rs[i - 1]
        rs[i, j] -= 1.5 * det.thr[j] / det.L
    return rs


def test_below_the_margin_one_motor_alone_for_the_confirmation_time_is_declared() -> None:
    """A loss growing by 1.5 thresholds per lag along motor 3 (over 1, under
    ISOLATE_MARGIN, at both lags): declared once it has been the unique fit for confirm_s,
    not before, and not at all without the confirmation."""
    dt = 1e-3
    kw = dict(sigma_d=np.full(4, 1e-4), drift=np.full(4, 0.01), long_lag_s=0.05)
    det = ArmDetector(dt, hold_s=0.025, **kw)
    assert det.confirm == 25
    got = _feed(det, _ramp(det, [2]))
    i, j, _alpha = got[0]
    # |dr| > 1 from 2/3 of the lag on, then P samples to fail, then confirm in a row
    assert j == 2 and 100 + det.L * 2 // 3 + det.P + det.confirm - 3 <= i <= 100 + det.L + \
        det.P + det.confirm
    never = ArmDetector(dt, hold_s=0.025, confirm_s=10.0, **kw)
    assert _feed(never, _ramp(never, [2])) == []


def test_below_the_margin_a_direction_that_changes_motor_is_not_declared() -> None:
    """A change of 1.5 thresholds whose direction alternates between motor 1's and motor 2's
    joints from sample to sample: every sample has a unique fit, never the same motor twice
    in a row, so nothing is declared (the confirmation is of one motor)."""
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=np.full(4, 0.01), hold_s=0.025)
    rs = np.zeros((600, 4))
    for i in range(100, 600):  # r(t) - r(t - L) is exactly 1.5 thresholds along joint i % 2
        rs[i] = rs[i - det.L]
        rs[i, i % 2] -= 1.5 * det.thr[i % 2]
    assert _feed(det, rs) == []
    for i in range(100, 600):  # the same change, always along joint 1: declared
        rs[i] = rs[i - det.L]
        rs[i, 0] -= 1.5 * det.thr[0]
    again = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=np.full(4, 0.01), hold_s=0.025)
    assert [j for _, j, _ in _feed(again, rs)][:1] == [0]


def test_a_smooth_drift_within_its_rate_bound_is_not_declared_at_the_long_lag() -> None:
    """The smooth mismatch may change by ``drift`` per short lag: over the long lag that is
    drift x 50/15, inside the long lag's threshold (which scales its drift term), though
    three times the short lag's."""
    rs = np.zeros((2000, 4))
    rs[:, 2] = 0.9 * 0.01 * np.arange(2000) / 15.0  # 0.9 of the bound per 15 samples
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-5), drift=np.full(4, 0.01), long_lag_s=0.05)
    assert _feed(det, rs) == []


def _healthy_rest_change(det: ArmDetector, at: int, n: int = 400) -> np.ndarray:
    """A residual that at sample ``at`` steps by 2.5 thresholds along motor 3's joint and 0.5
    along joint 1 (a healthy part that does not grow with the loss): |dr| = 2.55, motor 3's
    rest 0.5 = 0.196 |dr|, beyond FIT_TOL |dr| but within the healthy rest (1); every other
    motor's rest 2.5 or more."""
    rs = np.zeros((n, 4))
    rs[at:, 2] += 2.5 * det.thr[2]
    rs[at:, 0] += 0.5 * det.thr[0]
    return rs


def test_a_loss_with_a_healthy_rest_is_declared_after_the_test_held() -> None:
    """The healthy rest (module docstring): after 200 samples that passed the test the step
    is declared as motor 3 at the persistence; the same step at the start of the history
    (16 samples tested, under the lag's 15 + 1 in a row) only reported ("no single motor
    explains it", the relative tolerance alone); and after a failing stretch (two motors at
    once) that ended only 10 samples before it, the same."""
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0)
    assert det.lags == (15,)
    got = _feed(det, _healthy_rest_change(det, 200))
    assert [(i, j) for i, j, _ in got] == [(200 + det.P - 1, 2)]
    assert got[0][2] == pytest.approx(2.5 * det.thr[2] / H[2, 2])
    early = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0)
    notes = []
    for r in _healthy_rest_change(early, 20):
        j, _, note = early.check(r, H, np.zeros(4, dtype=bool))
        assert j is None
        notes += [note] if note else []
    assert len(notes) == 1 and "no single motor explains it" in notes[0]
    late = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0)
    rs = _healthy_rest_change(late, 225)
    rs[200:, :2] += 3.0 * late.thr[:2]  # motors 1 and 2 at once: failing 200..215
    got = _feed(late, rs)
    assert got == []


def test_two_motors_within_the_healthy_rest_are_not_declared() -> None:
    """A change of 0.9 thresholds along joints 1 and 3 each (|dr| = 1.27), held: both rests
    0.9, within the healthy rest, so neither is the only one, and nothing is declared."""
    det = ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0)
    rs = np.zeros((600, 4))
    for i in range(200, 600):  # r(t) - r(t - L) = 0.9 thresholds on joints 1 and 3
        rs[i] = rs[i - det.L]
        rs[i, [0, 2]] += 0.9 * det.thr[[0, 2]]
    assert _feed(det, rs) == []


# ----- on arm7: the stated bound --------------------------------------------------------
@pytest.fixture(scope="module")
def arm7():
    return from_mjcf(ARM7_XML, ee="ee")


def _run(arm7, **kw):
    return simulate_arm(arm7, ArmSettings(duration=kw.pop("duration", 8.0),
                                          reference=parse_reference("circle:0.03,0.5"),
                                          fault_mode="detect", **kw))


def _detected(res) -> list[tuple[float, str]]:
    return [(t, txt) for t, kind, txt in res.meta["events"] if kind == "detected"]


WHOLE = dict(encoder=(2 ** 16, 0.005), model_error=0.2, payload=(0.5, 0.0))


@pytest.mark.parametrize("sensing", ["exact", "whole robot", "whole robot, estimator"])
def test_no_healthy_run_isolates_a_motor(arm7, sensing: str) -> None:
    kw = ({} if sensing == "exact" else dict(WHOLE, estimator=True) if "estimator" in sensing
          else WHOLE)
    res = _run(arm7, duration=20.0, **kw)
    assert res.status == "completed" and _detected(res) == []
    if "estimator" in sensing:  # not even a change that no motor explains, over the 20 s
        assert [e for e in res.meta["events"] if e[1] != "payload"] == []
    reg = simulate_arm(arm7, ArmSettings(duration=10.0, fault_mode="detect", **kw))
    assert _detected(reg) == []


@pytest.mark.parametrize(("motor", "within"), [(5, 0.03), (6, 0.05)])
def test_a_motor_that_matters_is_found_within_the_bound(arm7, motor: int, within: float
                                                       ) -> None:
    res = _run(arm7, faults=parse_faults([f"motor{motor}:off@4"], 7))
    det = _detected(res)
    assert len(det) == 1 and f"motor{motor} " in det[0][1]
    assert 4.0 <= det[0][0] <= 4.0 + within
    not_told = simulate_arm(arm7, ArmSettings(
        duration=8.0, reference=parse_reference("circle:0.03,0.5"),
        faults=parse_faults([f"motor{motor}:off@4"], 7), fault_mode="none"))
    h = res.t >= 5.0
    e = np.linalg.norm(res.x[h, :3], axis=1)
    e0 = np.linalg.norm(not_told.x[h, :3], axis=1)
    assert np.sqrt(np.mean(e ** 2)) < np.sqrt(np.mean(e0 ** 2))  # finding it helps


def test_the_whole_robot_finds_motor_5_and_tracks(arm7) -> None:
    """Encoders 2^16, 20% model error, 0.5 kg payload, motor 5 off mid-circle: found within
    100 ms, <= 1 mm RMS after (measured: 26 ms; 42 ms before the detector's healthy rest)."""
    res = _run(arm7, duration=10.0, encoder=(2 ** 16, 0.005), model_error=0.2,
               payload=(0.5, 0.0), faults=parse_faults(["motor5:off@5"], 7))
    det = _detected(res)
    assert len(det) == 1 and "motor5 " in det[0][1] and det[0][0] - 5.0 <= 0.1
    e = np.linalg.norm(res.x[res.t >= 5.5, :3], axis=1)
    assert np.sqrt(np.mean(e ** 2)) <= 1e-3


def test_a_harmless_fault_may_stay_unseen(arm7) -> None:
    """Motor 7 (the flange roll) carries almost nothing on this path: not found, and the
    tracking is the healthy one's."""
    res = _run(arm7, faults=parse_faults(["motor7:off@4"], 7))
    healthy = _run(arm7)
    h = res.t >= 5.0
    rms = np.sqrt(np.mean(np.linalg.norm(res.x[h, :3], axis=1) ** 2))
    rms0 = np.sqrt(np.mean(np.linalg.norm(healthy.x[h, :3], axis=1) ** 2))
    assert _detected(res) == [] and rms <= 1.2 * rms0


def test_the_whole_robot_through_the_estimator_finds_motor_5_within_100_ms(arm7) -> None:
    """The own-robot table's row (20 s, motor 5 off at 10 s, the controller's Kalman filter
    on): found within 100 ms (measured 48 ms; 284 ms with the short lag alone), the right
    motor, once, and <= 1 mm RMS after."""
    res = _run(arm7, duration=20.0, estimator=True, faults=parse_faults(["motor5:off@10"], 7),
               **WHOLE)
    det = _detected(res)
    assert res.status == "completed"
    assert len(det) == 1 and "motor5 " in det[0][1] and 10.0 <= det[0][0] <= 10.1
    assert not [e for e in res.meta["events"] if e[1] == "not-found"]
    e = np.linalg.norm(res.x[res.t >= 10.0, :3], axis=1)
    assert np.sqrt(np.mean(e ** 2)) <= 1e-3


@pytest.mark.parametrize("estimator", [False, True])
def test_motor_6_at_its_command_crossing_is_found_late_but_found(arm7, estimator: bool
                                                                ) -> None:
    """Motor 6 off at 5 s, where its command crosses zero (|u_6| < 0.04 for the first
    40 ms, through zero within 60 ms): it takes away almost nothing at first, so it cannot be
    found at once; it is found once its lost torque has grown (measured 56 ms, and 104 ms
    through the estimator, where its loss stays under one threshold for about 80 ms)."""
    res = _run(arm7, duration=5.5, estimator=estimator,
               faults=parse_faults(["motor6:off@5"], 7), **WHOLE)
    det = _detected(res)
    assert len(det) == 1 and "motor6 " in det[0][1]
    assert 5.0 <= det[0][0] <= 5.0 + (0.12 if estimator else 0.07)
    i = np.searchsorted(res.t, 5.0)
    u6 = res.tau[i:i + 30, 5]  # its first 60 ms: small, and through zero
    assert np.abs(u6[:20]).max() < 0.04 and u6.min() < 0.0 < u6.max()


def test_a_fault_not_found_says_how_little_it_took_away(arm7) -> None:
    """Motor 7 (the flange roll) off through the whole robot's sensing and the estimator:
    not found, and the summary's event says its lost torque stayed far below the isolation
    margin (measured 0.0017 thresholds)."""
    res = _run(arm7, duration=6.0, estimator=True, faults=parse_faults(["motor7:off@4"], 7),
               **WHOLE)
    nf = [txt for _, kind, txt in res.meta["events"] if kind == "not-found"]
    assert _detected(res) == [] and len(nf) == 1
    assert nf[0].startswith("motor7 (motor7) off at 4 s was not found")
    got = float(nf[0].split("changed by at most ")[1].split(" ")[0])
    assert 0.0 < got < 0.1 and "the test sees a change above 1" in nf[0]
