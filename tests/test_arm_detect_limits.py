"""The arm detector and the joint limits (:mod:`clfadapt.taskspace.fault_detect_nd`, "A joint
at its limit"): a stop's torque on a joint at its limit is not a motor's fault; the limits'
bands from the model (``arm_loop._limit_bands``); the arm kernel's fit with joints at their
limits against ``ArmDetector.check`` (``tests/test_arm_compiled._kernel_fit``); and on the
shipped arm7, motor 4 off (the arm falls, joint 6 onto its limit) in the Python loop and the
compiled step alike."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, _limit_bands, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.fault_detect_nd import FIT_TOL, K_SIGMA, ArmDetector
from tests.test_arm_compiled import _kernel_fit

H = np.eye(4) * np.array([2.0, 1.0, 3.0, 0.5])  # a serial arm: motor j on joint j
LIMITS = (np.full(4, -1.0), np.full(4, 1.0))


def _det(limits=LIMITS) -> ArmDetector:
    return ArmDetector(1e-3, sigma_d=np.full(4, 1e-4), drift=0.0, limits=limits)


def _feed(det: ArmDetector, rs: np.ndarray, qs: np.ndarray | None, h: np.ndarray = H,
          excluded: np.ndarray | None = None) -> tuple[list[tuple[int, int]], list[str]]:
    ex = np.zeros(h.shape[0], dtype=bool) if excluded is None else excluded
    got, notes = [], []
    for i, r in enumerate(rs):
        j, _, note = det.check(r, h, ex, q=None if qs is None else qs[i])
        if j is not None:
            got.append((i, j))
        if note:
            notes.append(note)
    return got, notes


def test_a_stop_torque_on_a_joint_at_its_limit_is_not_declared() -> None:
    """Joint 3 reaches its upper limit at sample 200 and its stop takes 0.3 N m on that row
    (exactly motor 3's signature on a serial arm): declared as motor 3 by a detector that
    is not told the joint positions, and by none that reads them; nor when the joint sits
    within the band inside its range (0.9999 against a band at 0.9999)."""
    rs = np.zeros((500, 4))
    rs[200:] += -0.3 * H[2]
    qs = np.zeros((500, 4))
    qs[200:, 2] = 1.02  # the soft limit lets it in a little
    blind, _ = _feed(_det(), rs, None)
    assert [j for _, j in blind] == [2]
    assert _feed(_det(), rs, qs) == ([], [])
    band = (LIMITS[0] + 1e-4, LIMITS[1] - 1e-4)  # the margin and the sensing band
    qs[200:, 2] = 0.9999
    assert _feed(_det(band), rs, qs) == ([], [])
    qs[200:, 2] = 0.9998  # short of the band: the row is the motor's again
    assert [j for _, j in _feed(_det(band), rs, qs)[0]] == [2]


def test_the_row_stays_dropped_for_the_longest_lag_and_the_filters_settling() -> None:
    """The stop acts for 10 samples and lets go (the joint leaves its limit at 210): the
    residual's return is a change over the lag for 15 samples more; the row is held for
    ``limit_memory`` = lag + hold samples after the joint was last at its limit, so
    nothing is declared. A motor 2 loss after that is declared as usual."""
    rs = np.zeros((600, 4))
    rs[200:210] += -0.3 * H[2]
    rs[400:] += -0.2 * H[1]
    qs = np.zeros((600, 4))
    qs[200:210, 2] = 1.0
    det = _det()
    assert det.limit_memory == det.lags[-1] + det.hold == 65
    got, _ = _feed(det, rs, qs)
    assert [(i, j) for i, j in got] == [(400 + det.P - 1, 1)]


def test_a_joint_resting_on_its_limit_leaves_the_other_rows_to_the_test() -> None:
    """Joint 3 at its limit throughout with a steady stop torque: motor 2's loss is found on
    the other rows at the same sample as without the limit; a stop torque that changes
    (joint 3's row moves by more than a threshold) holds every declaration while it does,
    here a motor 4 loss at the same time."""
    rs = np.zeros((400, 4))
    rs[:, 2] = 5.0  # the stop's steady torque
    rs[200:] += -0.2 * H[1]
    qs = np.zeros((400, 4))
    qs[:, 2] = 1.0
    det = _det()
    assert [(i, j) for i, j in _feed(det, rs, qs)[0]] == [(200 + det.P - 1, 1)]
    rs = np.zeros((400, 4))
    rs[200:] += -0.2 * H[3]
    rs[200:, 2] += 0.05  # the stop's torque changes with it
    assert _feed(_det(), rs, qs) == ([], [])
    assert [j for _, j in _feed(_det(), rs, None)[0]] == []  # (two rows: not one motor)


def test_a_motor_unobservable_on_the_rows_left_is_held_not_declared() -> None:
    """Motor 5 lies on joint 3 with 7 % of its length on joints 1 and 4 (below FIT_TOL):
    with joint 3 at its limit (steady), a change along its free part (joints 1 and 4 alike)
    fits motor 5 alone; it is not declared ("held" in the note, with motor 3, which has
    nothing left); without the limit the same change is no motor's."""
    g5 = H[2] + 0.05 * np.array([2.0, 0.0, 0.0, 0.5])
    h5 = np.vstack((H, g5))
    share = np.linalg.norm(np.delete(g5, 2)) / np.linalg.norm(g5)
    assert share < FIT_TOL
    rs = np.zeros((400, 4))
    rs[200:] += -2.0 * (g5 - H[2])  # motor 5's loss as the free rows see it
    qs = np.zeros((400, 4))
    qs[:, 2] = 1.0
    got, notes = _feed(_det(), rs, qs, h5)
    assert got == [] and len(notes) == 1
    assert "motors 3, 5 held, unobservable" in notes[0] and "joints 3 at their limit" in notes[0]
    assert _feed(_det(), rs, None, h5)[0] == []


def test_the_limit_bands_come_from_the_range_the_margin_and_the_sensing() -> None:
    """arm7: per joint (lo + mu + K_SIGMA sigma_q, hi - mu - K_SIGMA sigma_q); with a margin
    set on joint 6 the band moves in by it; a model without limits gives None."""
    robot = from_mjcf(ARM7_XML, ee="ee")
    mdl = robot.model
    jid = mdl.dof_jntid[robot.dofs]
    lo, hi = _limit_bands(robot, 1e-4)
    assert np.array_equal(lo, mdl.jnt_range[jid, 0] + K_SIGMA * 1e-4)
    assert np.array_equal(hi, mdl.jnt_range[jid, 1] - K_SIGMA * 1e-4)
    mdl.jnt_margin[jid[5]] = 0.01
    lo2, hi2 = _limit_bands(robot, 1e-4)
    assert lo2[5] == pytest.approx(lo[5] + 0.01) and hi2[5] == pytest.approx(hi[5] - 0.01)
    assert np.array_equal(np.delete(lo2, 5), np.delete(lo, 5))
    mdl.jnt_limited[:] = 0
    assert _limit_bands(robot, 1e-4) is None


@pytest.mark.parametrize("seed", range(3))
def test_the_kernels_fit_with_joints_at_their_limits_decides_as_the_check(seed: int) -> None:
    """Joints entering and leaving their limits (fault_detect_nd, "A joint at its limit"):
    steps along a held row (a stop's torque changing), losses along motors while a joint
    rests on its limit (one below the margin while the held row moves by less than a
    threshold: the held row is out of the rests), motor 1 mostly on joint 1 (unobservable
    while it is held, with motor 4 out the only motor on joint 4); every sample decided by
    the kernel as by ``ArmDetector.check`` (with q): handed to Python exactly where the check
    declares or reports, the stop's hold and the counters alike; each outcome occurs, a
    declaration with a row held among them."""
    rng = np.random.default_rng(10 + seed)
    n, k = 5, 4
    A = rng.normal(size=(n, n))
    Mq = A @ A.T + n * np.eye(n)
    Minv = np.linalg.inv(Mq)
    B = np.eye(k, n) + 0.05 * rng.normal(size=(k, n))
    B[0] = np.eye(n)[0] + 0.05 * np.eye(n)[3]  # motor 1: 5 % of it off joint 1
    h = (Minv @ B.T).T @ Mq
    det = ArmDetector(0.002, rng.uniform(0.005, 0.02, n), 1e-3, hold_s=0.025, lag_s=0.015,
                      long_lag_s=0.05, confirm_s=0.025,
                      limits=(np.full(n, -1.0), np.full(n, 1.0)))
    excl = np.array([False, False, False, True])  # motor 4 out: joint 4 is motor 1's alone
    th = det.thrs[0]
    base = np.zeros(n)
    seen = {"declared": 0, "held row declared": 0, "note": 0, "kernel": 0, "stop": 0}
    for t in range(2000):
        q = np.zeros(n)
        if 200 <= t % 700 < 500:  # joint 1 on its upper limit, then joint 3 on its lower
            q[0] = 1.0
        if 560 <= t % 700 < 640:
            q[2] = -1.0
        if t % 100 == 30:
            kind, j = int(rng.integers(3)), int(rng.integers(k))
            if kind == 0:  # a stop's torque (or a loss) along joint 1 or 3, with a loss
                row = 0 if j % 2 == 0 else 2
                base = base + rng.uniform(2.0, 6.0) * th[row] * np.eye(n)[row]
                base = base + 2.5 * h[j] / np.linalg.norm(h[j] / th)
            elif kind == 1:  # one motor's loss
                base = base + rng.uniform(2.5, 4.0) * h[j] / np.linalg.norm(h[j] / th)
            else:  # along joint 4 alone: motor 1's free part (with motors 2-4 close)
                base = base + 3.0 * th[3] * np.eye(n)[3]
        if t % 700 == 250:  # joint 1's stop changes as motor 2 loses its torque
            base = base + 4.0 * th[0] * np.eye(n)[0] + 2.5 * h[1] / np.linalg.norm(h[1] / th)
        if t % 700 == 350:  # motor 3 lost (declared: the healthy rest off for a while) ...
            base = base + 3.0 * h[2] / np.linalg.norm(h[2] / th)
        if t % 700 == 385:  # ... then below the margin motor 3, joint 1's stop moving by 0.8
            base = base + 0.8 * th[0] * np.eye(n)[0] + 1.5 * h[2] / np.linalg.norm(h[2] / th)
        if t % 700 == 470:  # below the margin along joint 4: motor 1 alone, unobservable
            base = base + 1.5 * th[3] * np.eye(n)[3]
        r = base + rng.normal(0.0, 0.02, n) * th
        want = _kernel_fit(det, r, h, excl, Mq, Minv, B, q)
        jd, _, note = det.check(r, h, excl, q=q)
        if want is None:
            assert jd is None and note is None, t
            continue
        go, run, run_j = want
        # a stop's torque changing: the test restarts, as after a declaration
        restart = jd is None and note is None and det._quiet == det.hold and not det._hist
        assert go == (jd is not None or note is not None or restart), t
        if jd is not None:
            seen["declared"] += 1
            seen["held row declared"] += bool(np.any(det._age <= det.limit_memory))
        elif note is not None:
            seen["note"] += 1
        elif restart:
            seen["stop"] += 1
        else:
            seen["kernel"] += 1
            assert (run, run_j) == (det._run, det._run_j), t
    assert min(seen.values()) > 0, seen


@pytest.fixture(scope="module")
def arm7():
    return from_mjcf(ARM7_XML, ee="ee")


def _motor4(compiled: bool | str, arm7) -> list[tuple[float, str, str]]:
    s = ArmSettings(duration=3.4, reference=parse_reference("circle:0.03,0.5"),
                    fault_mode="detect", faults=parse_faults(["motor4:off@3"], 7))
    res = simulate_arm(arm7, s, compiled=compiled)
    return [(t, kind, txt) for t, kind, txt in res.meta["events"] if kind != "fault"]


def test_arm7_motor_4_off_declares_motor_4_and_not_joint_6s_stop(arm7) -> None:
    """The shipped arm7's circle, motor 4 off at 3 s: the arm falls and joint 6 reaches its
    limit at 3.170 s (0.1 rad into it); motor 4 is declared at +12 ms, and nothing after
    (before: motor 6 at +180 ms, its joint's stop taken for its loss; with the row dropped
    alone, motor 2 at +242 ms, the stop's leak into the other rows). The Python loop and
    the compiled step alike."""
    py = _motor4(False, arm7)
    det = [(round(t, 3), txt) for t, kind, txt in py if kind == "detected"]
    assert det == [(3.012, det[0][1])] and det[0][1].startswith("motor4 ")
    assert any(kind == "joint-limit" and "joint6" in txt for _, kind, txt in py)
    if arm_compiled.cache.available() is None:
        cc = _motor4("wait", arm7)
        assert [e for e in cc if e[1] == "detected"] == [e for e in py if e[1] == "detected"]
