"""Issue 25, the compiled step (clfadapt.sim.compiled) with the supervisor's residual detector
(--fault-mode detect; clfadapt.taskspace.detect_compiled in the kernel, the supervisor's
decisions in Python at the kernel's DECLARE) against the Python loop, its reference:
np.array_equal on every logged row and extra, the same statuses and messages, the same events
(isolations, reversals, refusals, cond warnings: their times, motors and words), the same
detections, detectability and loss-crossing rows and the detector's figures (meta), and the
detector's Python object left as its own calls leave it.

The configurations: the detector's source code run as Python against ResidualDetector on
random residual sequences (no kernel: the thresholds, counts and declarations at every
sample), with the identification of C too (its polygons grown from slots of 4 vertices, the
queue, restarts, quarantine, frozen set: the Python objects handed back); a pairwise
covering of sensor x estimator x reference x model error x payload x torque limit x fault x
the detector's |C|_F bound (a small bound makes the healthy set fail: wrong isolations,
swaps and refusals) x its payload bound (--detect-payload) x the identification of C
(--detect-identify, through the estimator), checked complete; each fault kind on each motor;
a healthy run; a wrong isolation taken back (exact and through the estimator); the
real-robot table's whole robot with the identification; polygon slots that grow in the
kernel; and what still falls back by name.
"""

from __future__ import annotations

import math
import random
from typing import Any

import compiled_compare
import numpy as np
import pairwise
import pytest

from clfadapt.run.scenarios import Scenario, run_engine

pytestmark = pytest.mark.usefixtures("built")  # the kernel (tests/conftest.py)

META = ("faults", "torque_limit", "anti_windup", "commanded_over_limit", "over_after",
        "infeasible", "fault_events", "detections", "detectability", "loss_crossing",
        "detector_max_ratio", "detector_inconsistent", "detector_c_bound", "estimator",
        "payload", "model_error", "detector_ident_emptied")


_pair = compiled_compare.pair


def _same(py: Any, cc: Any) -> None:
    """The same bits: every row, every extra, the status, message, events and figures."""
    assert "detector_max_ratio" in py.meta
    compiled_compare.same(py, cc, META)


def _kinds(res: Any) -> list[tuple[float, str, int]]:
    return [(round(e[0], 6), e[1], e[2]) for e in res.meta["fault_events"]
            if e[1] in ("detected", "reversed", "not-isolated")]


# == the detector's source, run as Python, against ResidualDetector ==========================

def _feed(det: Any, seed: int, n: int = 400) -> None:
    """Random predictions and residuals into ``det`` and into detect_compiled's check/store
    on numpy vectors: the same declarations, thresholds and figures at every sample."""
    from clfadapt.taskspace import detect_compiled as dc

    rng = random.Random(seed)
    k = 3
    dp, ds = dc.pack(det, 0.4 if seed % 2 else None, k)
    _, t0, t1, *_ = dc._sizes(k, det.lag)
    noisy = det.noise is not None
    eff = np.ones(k)
    declared = 0
    vx = vy = 0.0
    J = [[1.0, 0.0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]]
    for n_ in range(n):
        t = n_ * det.dt
        vx += rng.gauss(0.0, 1e-5)  # a velocity that wanders (exact: its difference quotient
        vy += rng.gauss(0.0, 1e-5)  # is the acceleration)
        x2x, x2y = vx, vy  # (its joint speeds cross zero: the creeping friction's branch)
        rx, ry = rng.gauss(0.0, 0.3), rng.gauss(0.0, 0.3)
        fault = 150 <= n_ < 220  # a fault along motor 2's row (of the last prediction)
        if fault:
            rx, ry = rx + 3.0 * J[1][0], ry + 3.0 * J[1][1]
        excl = [e == 0.0 for e in eff]
        acc = (rng.gauss(0.0, 0.2), rng.gauss(0.0, 0.2))  # the estimate of the acceleration
        if noisy:
            want = det.check_residual(t, rx, ry, x2x, x2y, excl,
                                      acc if det.payload_bound > 0.0 else None)
        else:
            want = det.check(t, x2x, x2y, excl)
        got = dc.check(dp, ds, True, eff, 0, k, x2x, x2y, rx, ry, *acc)
        assert got == (-1 if want is None else want), n_
        if ds[dc.DS_TESTED]:
            assert ds[t0:t0 + k].tolist() == det.last_static_thr
            assert ds[t1:t1 + k].tolist() == det.last_change_thr or (
                not det.last_change_thr and ds[dc.DS_THR1] == 0.0)
        assert (ds[dc.DS_MAXR], ds[dc.DS_INC]) == (det.max_ratio, det.inconsistent)
        if want is not None:
            declared += 1
            if rng.random() < 0.5:  # a swap's restart, or an isolation
                det.restart()
                dc.restart(ds)
            else:
                eff[want] = 0.0
        M = [[1.4 + rng.random(), 0.1 * rng.random()], [0.0, 1.3 + rng.random()]]
        M[1][0] = M[0][1]
        J = [[1.0, 0.0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]]
        J = [[a + rng.gauss(0.0, 0.05), b + rng.gauss(0.0, 0.05)] for a, b in J]
        fx, fy = (0.0, 0.0) if noisy else (rng.gauss(0.0, 0.01), rng.gauss(0.0, 0.01))
        if 149 <= n_ < 219 and not noisy:  # the prediction misses the lost force
            fx, fy = fx - 3.0 * J[1][0], fy - 3.0 * J[1][1]
        chat = tuple(rng.gauss(0.0, 2.0) for _ in range(4))
        mis = [abs(rng.gauss(0.0, 0.05)) for _ in range(k)]
        det.store(M, J, fx, fy, x2x, x2y, chat, mis)
        dc.store(dp, ds, M[0][0], M[0][1], M[1][1], np.array(J).reshape(-1), k, fx, fy, x2x,
                 x2y, *chat, np.array(mis), 0)
    assert declared > 0, (det.max_ratio, det.inconsistent, det._count, det._cand)  # found
    back = det.fresh()  # the state handed back (sync) as the Python detector holds it
    dc.sync(back, ds, k)
    for name in ("max_ratio", "inconsistent", "_cand", "_count", "_prev"):
        assert repr(getattr(back, name)) == repr(getattr(det, name)), name
    assert repr(list(back._hist)) == repr(list(det._hist))
    assert repr(list(back._ahist)) == repr(list(det._ahist))
    assert len(det._ahist) == (2 * det.lag + 1 if det.payload_bound > 0.0 else 0)


@pytest.mark.parametrize("pbar", [0.0, 1.0])
@pytest.mark.parametrize("seed", range(4))
def test_the_kernels_detector_is_the_python_one_on_random_sequences(seed: int,
                                                                    pbar: float) -> None:
    """Exact (seeds 0, 1) and through the estimator's noise terms (2, 3), without and with
    a payload bound (--detect-payload: its generators, the noisy margins over the deque of
    accelerations)."""
    from clfadapt.taskspace.fault_detect import DetectorNoise, ResidualDetector

    coulomb = (0.05, 0.04, 0.06)
    if seed < 2:  # exact measurements: the difference quotient
        det = ResidualDetector(1e-3, (0.5, 1.0), coulomb=coulomb, c_bound=5.0,
                               payload_bound=pbar)
    else:  # the estimator's noise terms (the numbers of the encoders' filter, about)
        nz = DetectorNoise(0.02, 0.025, 1e-4, 6.34, 1.2, lag=35)
        det = ResidualDetector(1e-3, (0.5, 1.0), coulomb=coulomb, c_bound=5.0, lag=35,
                               noise=nz, payload_bound=pbar)
    _feed(det, seed)


def _feed_ident(det: Any, seed: int, n: int = 500, vcap: int = 4) -> dict[str, int]:
    """As :func:`_feed` with the identification of C: a residual the identified model
    explains (r = h~ - C u~ plus noise, filtered as the detector filters), a jump along
    motor 2's row (samples 150-220, in half the seeds), a loss that grows along motor 3's
    from sample 280 and a change of the true C at 360; the polygon slots start at ``vcap``
    vertices and grow where check says so. Returns what the run went through."""
    from clfadapt.taskspace import detect_compiled as dc
    from clfadapt.taskspace.c_ident import FilteredSignal

    rng = random.Random(seed)
    k = 3
    dp, ds = dc.pack(det, None, k, vcap)
    _, t0, t1, *_ = dc._sizes(k, det.lag)
    eff = np.ones(k)
    seen = {"declared": 0, "grows": 0, "frozen": 0, "frozen_declared": 0, "verts": 0}
    filt = FilteredSignal(det.filter_A, 4)
    C = [[rng.uniform(-3.0, 3.0) for _ in range(2)] for _ in range(2)]
    chat = [rng.gauss(0.0, 2.0) for _ in range(4)]
    ph = rng.uniform(0.0, 6.0)
    wx = wy = 0.0
    J = [[1.0, 0.0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]]
    prev = None
    for n_ in range(n):
        t = n_ * det.dt
        wx += rng.gauss(0.0, 2e-4)
        wy += rng.gauss(0.0, 2e-4)
        x2x = 0.05 * math.sin(20.0 * t + ph) + wx  # u~ turns: slabs of every direction
        x2y = 0.05 * math.cos(13.0 * t + ph) + wy
        rx = ry = 0.0
        if prev is not None:
            px, py, c = prev
            f = filt.step([px, py, c[0] * px + c[1] * py, c[2] * px + c[3] * py])
            rx = f[2] - (C[0][0] * f[0] + C[0][1] * f[1]) + rng.gauss(0.0, 0.01)
            ry = f[3] - (C[1][0] * f[0] + C[1][1] * f[1]) + rng.gauss(0.0, 0.01)
        if 150 <= n_ < 220 and seed % 4 < 2:
            rx, ry = rx + 3.0 * J[1][0], ry + 3.0 * J[1][1]
        if n_ >= 280:
            g = 0.01 * (n_ - 280)
            rx, ry = rx + g * J[2][0], ry + g * J[2][1]
        if n_ == 360:
            C = [[v + 2.0 for v in row] for row in C]
        excl = [e == 0.0 for e in eff]
        acc = (rng.gauss(0.0, 0.2), rng.gauss(0.0, 0.2))
        frozen = det._iso_set is not None
        want = det.check_residual(t, rx, ry, x2x, x2y, excl,
                                  acc if det.payload_bound > 0.0 else None)
        while True:  # the kernel's GROW: nothing changed, wider slots, the check again
            got = dc.check(dp, ds, True, eff, 0, k, x2x, x2y, rx, ry, *acc)
            if got != dc.GROW:
                break
            ds = dc.grow(dp, ds, k)
            seen["grows"] += 1
        assert got == (-1 if want is None else want), n_
        if ds[dc.DS_TESTED]:
            assert ds[t0:t0 + k].tolist() == det.last_static_thr, n_
            assert ds[t1:t1 + k].tolist() == det.last_change_thr or (
                not det.last_change_thr and ds[dc.DS_THR1] == 0.0), n_
        assert (ds[dc.DS_MAXR], ds[dc.DS_INC]) == (det.max_ratio, det.inconsistent), n_
        seen["frozen"] += det._iso_set is not None
        seen["verts"] = max(seen["verts"], *(len(p.v) for r in det._ident._poly for p in r))
        if want is not None:
            seen["declared"] += 1
            seen["frozen_declared"] += frozen and det._iso_set is None  # its own test's
            if rng.random() < 0.5:
                det.restart()
                dc.restart(ds)
            else:
                eff[want] = 0.0
        M = [[1.4 + 0.1 * rng.random(), 0.05 * rng.random()], [0.0, 1.3 + 0.1 * rng.random()]]
        M[1][0] = M[0][1]
        J = [[a + rng.gauss(0.0, 0.02), b + rng.gauss(0.0, 0.02)] for a, b in
             ([1.0, 0.0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2])]
        chat = [c + rng.gauss(0.0, 0.01) for c in chat]
        mis = [abs(rng.gauss(0.0, 0.02)) for _ in range(k)]
        det.store(M, J, 0.0, 0.0, x2x, x2y, tuple(chat), mis)
        dc.store(dp, ds, M[0][0], M[0][1], M[1][1], np.array(J).reshape(-1), k, 0.0, 0.0, x2x,
                 x2y, *chat, np.array(mis), 0)
        prev = (x2x, x2y, list(chat))
    back = det.fresh()  # the state handed back (sync) as the Python detector holds it
    dc.sync(back, ds, k)
    for name in ("max_ratio", "inconsistent", "_cand", "_count", "_prev", "_fcand", "_fcount",
                 "_nid", "_iso_set", "_iso_until", "_last_uf"):
        assert repr(getattr(back, name)) == repr(getattr(det, name)), name
    for name in ("_hist", "_ahist", "_fhist", "_snaps"):
        assert repr(list(getattr(back, name))) == repr(list(getattr(det, name))), name
    a, b = back._ident, det._ident
    for name in ("_age", "_n", "emptied", "dropped"):
        assert repr(getattr(a, name)) == repr(getattr(b, name)), name
    assert repr(list(a._pend)) == repr(list(b._pend))
    assert repr([[p.v for p in r] for r in a._poly]) == repr([[p.v for p in r] for r in b._poly])
    assert repr((a.filt._e, a.filt._s)) == repr((b.filt._e, b.filt._s))
    seen.update(emptied=b.emptied, dropped=b.dropped, vcap=int(dp[dc.DP_VCAP]))
    return seen


def test_the_kernels_identification_is_the_python_one_on_random_sequences() -> None:
    """The identification of C (c_ident through ResidualDetector) against detect_compiled's
    port on 8 sequences (the filter of the encoders' Kalman filter, with and without a
    payload bound, one slab in 1 or 2, the quarantine on and off, short restarts, delays and
    windows): the same declarations, thresholds and figures at every sample, the same
    objects handed back; the runs go through grown slots, emptied polygons, quarantined
    slabs, the frozen set's window and its own declarations."""
    from clfadapt.taskspace.estimator import TaskSpaceKalman
    from clfadapt.taskspace.fault_detect import noisy_detector

    kf = TaskSpaceKalman(1e-3, (1e-5, 1e-3), velocity_measured=True)
    total: dict[str, int] = {}
    for seed in range(8):
        det = noisy_detector(kf, (0.5, 1.0), (0.05, 0.04, 0.06), c_bound=10.0,
                             payload_bound=1.0 if seed % 2 else 0.0, identify=True,
                             ident_period=120, ident_delay=20, ident_every=1 + (seed // 2) % 2,
                             iso_back=30, iso_snap=5, iso_hold=60,
                             ident_quarantine=None if seed < 4 else seed % 4 == 0)
        seen = _feed_ident(det, seed)
        assert seen["declared"] > 0 and seen["grows"] >= 2 and seen["vcap"] >= 4 * seen["verts"]
        for key, v in seen.items():
            total[key] = total.get(key, 0) + v
    assert total["emptied"] > 0 and total["dropped"] > 0 and total["frozen"] > 0, total
    assert total["frozen_declared"] > 0 and total["verts"] > 8 * 4, total


# == a pairwise covering =====================================================================

FACTORS: dict[str, list[str]] = {
    "sensor": ["none", "noise", "encoder"],
    "estimator": ["none", "kalman"],
    "reference": ["point", "circle:0.03,0.5", "lissajous:0.02,0.015,1,2"],
    "model_error": ["0", "20"],
    "payload": ["none", "0.5@0.15"],
    "torque_limit": ["none", "0.3"],
    "fault": ["none", "motor1:off@0.2", "motor2:stuck@0.25", "motor3:gain=0.3@0.2"],
    "c_bound": ["50", "0.3"],
    "detect_payload": ["0", "1"],
    "identify": ["off", "on"],
}


def _valid(c: dict[str, str]) -> bool:
    """An estimator needs a sensor (with exact measurements its gain is the identity); the
    identification of C reads the estimator's residual (it has no effect without)."""
    return (not (c["estimator"] == "kalman" and c["sensor"] == "none")
            and not (c["identify"] == "on" and c["estimator"] != "kalman"))


ROWS = pairwise.covering(FACTORS, _valid, seed=26, tries=40)  # (25 before the
# identification's factor: its rows lost an exact wrong isolation, which
# test_the_covering_isolates asks for; 26 holds one, 15 rows)


def scenario(c: dict[str, str], duration: float = 0.6) -> Scenario:
    kw: dict[str, Any] = {"plant": "manipulator", "duration": duration, "seed": 4,
                          "fault_mode": "detect", "chat_bound": float(c["c_bound"]),
                          "detect_payload": float(c["detect_payload"])}
    if c["sensor"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensor"] == "encoder":
        kw.update(encoder=65536, quantized_friction=False)
    if c["estimator"] == "kalman":
        kw.update(estimator="kalman", detect_identify=c["identify"] == "on")
    if c["reference"] != "point":
        kw.update(reference=c["reference"], x0=np.zeros(4))
    else:
        kw["x0"] = np.array([0.004, -0.003, 0.0, 0.0])
    if c["model_error"] != "0":
        kw["model_error"] = float(c["model_error"])
    if c["payload"] != "none":
        kg, t = c["payload"].split("@")
        kw["payload"] = (float(kg), float(t))
    if c["torque_limit"] != "none":
        kw["torque_limit"] = float(c["torque_limit"])
    if c["fault"] != "none":
        kw["faults"] = (c["fault"],)
    return Scenario(**kw)


def test_the_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in ROWS))
    assert covered == pairwise.feasible(FACTORS, _valid) and all(_valid(c) for c in ROWS)
    assert len(ROWS) < 26


@pytest.mark.parametrize("row", ROWS, ids=lambda c: ",".join(
    f"{k}={v}" for k, v in c.items() if v not in ("none", "point", "0", "50")) or "plain")
def test_the_covering_runs_alike(row: dict[str, str]) -> None:
    py, cc = _pair(scenario(row), chunk=97)
    _same(py, cc)


def test_the_covering_isolates() -> None:
    """The covering's runs hold isolations, exact and through the estimator, right and
    wrong ones, and healthy runs: its comparisons see the kernel's declarations (the swaps:
    test_a_wrong_isolation_is_taken_back_alike)."""
    seen: set[tuple[str, bool]] = set()
    healthy = 0
    for row in ROWS:
        res = run_engine(scenario(row), compiled="wait")
        path = "kalman" if row["estimator"] == "kalman" else "exact"
        got = [m for _, kind, m in _kinds(res) if kind == "detected"]
        seen |= {(path, row["fault"] == f"motor{m}" or row["fault"].startswith(f"motor{m}:"))
                 for m in got}
        healthy += row["fault"] == "none" and not got
    assert {("exact", True), ("exact", False), ("kalman", True)} <= seen, seen
    assert healthy >= 2


# == each fault kind on each motor, a healthy run, a wrong isolation ==========================

@pytest.mark.parametrize("kind", ["off", "stuck", "gain=0.2"])
@pytest.mark.parametrize("motor", [1, 2, 3])
def test_each_fault_on_each_motor_alike(kind: str, motor: int) -> None:
    """Tracking the circle, exact measurements, the fault at 0.6 s: the same bits, and the
    detector isolates the motor (a stuck motor's loss grows: motor 2's is found at +488 ms,
    motors 1 and 3 not within the run)."""
    sc = Scenario(plant="manipulator", duration=1.2, reference="circle:0.03,0.5",
                  x0=np.zeros(4), faults=(f"motor{motor}:{kind}@0.6",), fault_mode="detect",
                  torque_limit=0.5)
    py, cc = _pair(sc)
    _same(py, cc)
    if kind != "stuck" or motor == 2:
        assert [m for _, k, m in _kinds(cc) if k == "detected"][:1] == [motor]


def test_each_fault_through_the_estimator_alike() -> None:
    """Encoders and the Kalman filter (the noise terms, the residual M d^): each kind on a
    motor of its own, found, on the Lissajous figure and the circle; the loss-crossing rows
    (the supervisor's _crossing on the kernel's log) with their crossings found."""
    crossed = 0
    for ref in ("lissajous:0.02,0.02,0.5,1", "circle:0.03,0.5"):
        for spec in ("motor1:off@0.4", "motor2:stuck@0.4", "motor3:gain=0.2@0.4"):
            sc = Scenario(plant="manipulator", duration=1.0, reference=ref, x0=np.zeros(4),
                          faults=(spec,), fault_mode="detect", torque_limit=0.5,
                          encoder=65536, estimator="kalman", detect_identify=False,
                          chat_bound=2.0)
            py, cc = _pair(sc)
            _same(py, cc)
            assert [m for _, k, m in _kinds(cc) if k == "detected"][:1] == [int(spec[5])], spec
            crossed += sum(not math.isnan(c[2]) for c in cc.meta["loss_crossing"])
    assert crossed >= 3


def test_a_healthy_run_alike() -> None:
    """No fault, the detector on (noise and the filter, then exact): no isolation, the same
    figures (its largest ratio to the bound below 1)."""
    for kw in ({"noise": (1e-5, 1e-3), "estimator": "kalman", "detect_identify": False},
               {}):
        sc = Scenario(plant="manipulator", duration=1.0, reference="circle:0.03,0.5",
                      x0=np.zeros(4), fault_mode="detect", **kw)
        py, cc = _pair(sc)
        _same(py, cc)
        assert _kinds(cc) == [] and 0.0 < cc.meta["detector_max_ratio"] < 1.0


MEASURED_ON = "4.1.0"  # the mujoco the detection times below were measured on (4.0.1: +1 to +10 ms)


def _detected(res: Any, want: list[tuple[float, int]]) -> None:
    """The isolations ``want`` [(t [s], motor)]: exactly on MEASURED_ON; on another mujoco
    the same motors in the same order, each within 20 ms (its solver's rounding
    moves a slow crossing by up to ten samples)."""
    import mujoco

    got = res.meta["detections"]
    if mujoco.__version__ == MEASURED_ON:
        assert got == want
    else:
        assert [k for _, k in got] == [k for _, k in want], got
        assert all(abs(t - tw) <= 0.02 for (t, _), (tw, _) in zip(got, want, strict=True)), got


def test_the_whole_robot_detecting_with_the_ball_alike() -> None:
    """The real-robot table's whole robot (encoders, the Kalman filters, 20 % model error,
    0.5 kg at 3 s, the 0.5 N m limit, the projection guard, motor 1 off at 5 s on the circle)
    detecting with the ball (--detect-identify off) and the table's told bound |C|_F <= 10:
    the same bits to 6 s, motor 1 isolated at 5.121 s."""
    from clfadapt.experiments.real_robot import TOLD_C_BOUND, WHOLE

    kw = {**WHOLE, "plant": "manipulator", "detect_identify": False,
          "chat_bound": TOLD_C_BOUND, "duration": 6.0, "rms_window": (5.0, 6.0)}
    py, cc = _pair(Scenario(**kw), chunk=2048)
    _same(py, cc)
    _detected(cc, [(5.121, 1)])


def test_the_whole_robot_detecting_with_identification_alike() -> None:
    """The real-robot table's whole-robot row as the table runs it (the identification of C,
    on by default through the estimator): the same bits to 6 s, motor 1 isolated at
    5.046 s, 5 polygons emptied."""
    from clfadapt.experiments.real_robot import WHOLE

    kw = {**WHOLE, "plant": "manipulator", "duration": 6.0, "rms_window": (5.0, 6.0)}
    py, cc = _pair(Scenario(**kw), chunk=2048)
    _same(py, cc)
    _detected(cc, [(5.046, 1)])
    import mujoco

    emptied = cc.meta["detector_ident_emptied"]
    assert emptied == 5 if mujoco.__version__ == MEASURED_ON else emptied > 0


def test_the_governed_whole_robot_identifying_alike() -> None:
    """The real-robot table's every-path rows: governed (--governor, gov25's kernel path),
    identifying C with --detect-payload 1, on the Lissajous figure (motor 1 at 5.187 s) and
    on the minimum-jerk move told |C|_F <= 10 (motor 2 off, at 5.065 s): the same bits to
    6 s."""
    from clfadapt.experiments.real_robot import TOLD_C_BOUND, WHOLE

    for ref, more, want in (("lissajous:0.02,0.02,0.5,1", {}, [(5.187, 1)]),
                            ("minjerk:0.03,0.02,8", {"chat_bound": TOLD_C_BOUND,
                                                     "faults": ("motor2:off@5",)},
                             [(5.065, 2)])):
        kw = {**WHOLE, "plant": "manipulator", "duration": 6.0, "rms_window": (5.0, 6.0),
              "governor": True, "reference": ref, "detect_payload": 1.0, **more}
        py, cc = _pair(Scenario(**kw), chunk=2048)
        _same(py, cc)
        _detected(cc, want)


def test_the_polygon_slots_grow_in_the_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    """Slots of 4 vertices at the start: the kernel returns GROW before its check whenever 4
    times a polygon's vertices exceed its slot, Python doubles the slots and the kernel checks
    the sample again; the run is the Python loop's, bit for bit (the Lissajous figure, a
    wrong isolation taken back: 3 declarations and 38 emptied polygons over 20 s; here 6 s)."""
    from clfadapt.experiments.real_robot import WHOLE
    from clfadapt.sim import compiled
    from clfadapt.taskspace import detect_compiled as dc

    grown: list[int] = []
    real = compiled._grow

    def count(prep: Any) -> None:
        real(prep)
        grown.append(int(prep.ds[1][dc.DP_VCAP]))

    monkeypatch.setattr(dc, "VCAP0", 4)
    monkeypatch.setattr(compiled, "_grow", count)
    kw = {**WHOLE, "plant": "manipulator", "duration": 6.0, "rms_window": (5.0, 6.0),
          "reference": "lissajous:0.02,0.02,0.5,1"}
    py, cc = _pair(Scenario(**kw), chunk=2048)
    _same(py, cc)
    assert grown[:2] == [8, 16] and len(grown) >= 3 and grown == sorted(set(grown)), grown
    assert [m for _, k, m in _kinds(cc) if k == "detected"][:1] == [2]


def test_the_payload_bound_alike_and_it_changes_the_run() -> None:
    """--detect-payload 1 (the payload's generator, the centred residual, through the
    estimator its margins): the same bits as the Python loop, exact and through the filter,
    and a run other than the one without the bound (its thresholds are larger)."""
    for kw in ({}, {"encoder": 65536, "estimator": "kalman", "detect_identify": False,
                    "chat_bound": 2.0, "model_error": 20.0, "seed": 3}):
        base = dict(plant="manipulator", duration=1.2, reference="lissajous:0.02,0.02,0.5,1",
                    x0=np.zeros(4), faults=("motor1:off@0.6",), fault_mode="detect",
                    torque_limit=0.5, payload=(0.5, 0.3), **kw)
        py, cc = _pair(Scenario(**base, detect_payload=1.0))
        _same(py, cc)
        none = run_engine(Scenario(**base), compiled="wait")
        assert none.meta["detector_max_ratio"] != cc.meta["detector_max_ratio"]
        assert [m for _, k, m in _kinds(cc) if k == "detected"][:1] == [1]


@pytest.mark.parametrize("through", ["exact", "kalman"])
def test_a_wrong_isolation_is_taken_back_alike(through: str) -> None:
    """A |C|_F bound below the true C's (0.2 N s/m against 5.5): the healthy set fails, a
    wrong motor is isolated and taken back (a swap restarts the windows, in the kernel as in
    Python); through the estimator a swap back and a refusal follow."""
    kw: dict[str, Any] = {}
    if through == "kalman":
        kw = {"encoder": 65536, "estimator": "kalman", "detect_identify": False,
              "model_error": 20.0, "seed": 3, "payload": (0.5, 0.3)}
    sc = Scenario(plant="manipulator", duration=1.5, reference="lissajous:0.02,0.02,0.5,1",
                  x0=np.zeros(4), faults=("motor1:off@0.6",), fault_mode="detect",
                  torque_limit=0.5, chat_bound=0.2, **kw)
    py, cc = _pair(sc)
    _same(py, cc)
    kinds = [k for _, k, _ in _kinds(cc)]
    assert "reversed" in kinds
    if through == "kalman":
        assert kinds.count("reversed") >= 2 and "not-isolated" in kinds


def test_the_detector_is_left_alike() -> None:
    """After the run, the Python detector as its own calls leave it: the declarations, the
    figures, the last prediction, the change test's history, the counts and thresholds."""
    from clfadapt.run.scenarios import friction_model, prepare_view

    sc = Scenario(plant="manipulator", duration=0.8, reference="lissajous:0.02,0.02,0.5,1",
                  x0=np.zeros(4), faults=("motor1:off@0.5",), fault_mode="detect",
                  torque_limit=0.5, chat_bound=0.2)
    left = []
    for how in (False, "wait"):
        view = prepare_view(sc)
        ctrl = sc.controller(friction=friction_model(sc, view))
        res = run_engine(sc, view=view, controller=ctrl, compiled=how)
        assert res.meta.get("loop", "python") == ("compiled" if how else "python")
        d = ctrl.detector
        left.append(repr((d.declared, d.max_ratio, d.inconsistent, d._prev, list(d._hist),
                          d._cand, d._count, d.last_static_thr, d.last_change_thr, d._last_J,
                          ctrl._n, ctrl._last_cmd, ctrl.events, ctrl.detectability,
                          ctrl.loss_crossing)))
    assert left[0] == left[1]
    assert "reversed" in left[0]


def test_the_identifying_detector_is_left_alike(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same with the identification of C through the estimator (the whole robot's
    sensors, a payload bound: the quarantine on): its filter, queue, polygons, snapshots,
    frozen set and counts too, and the detector's own figures."""
    from clfadapt.taskspace import fault_detect

    made: list[Any] = []
    real = fault_detect.noisy_detector

    def keep(*a: Any, **kw: Any) -> Any:
        made.append(real(*a, **kw))
        return made[-1]

    monkeypatch.setattr(fault_detect, "noisy_detector", keep)
    sc = Scenario(plant="manipulator", duration=1.5, reference="lissajous:0.02,0.02,0.5,1",
                  x0=np.zeros(4), faults=("motor1:off@0.6",), fault_mode="detect",
                  torque_limit=0.5, encoder=65536, estimator="kalman", model_error=20.0,
                  seed=3, payload=(0.5, 0.3), detect_payload=1.0)
    left = []
    for how in (False, "wait"):
        res = run_engine(sc, compiled=how)
        assert res.meta.get("loop", "python") == ("compiled" if how else "python")
        d = made[-1]
        i = d._ident
        assert i is not None
        left.append(repr((
            d.declared, d.max_ratio, d.inconsistent, d._prev, list(d._hist), d._cand,
            d._count, d.last_static_thr, d.last_change_thr, d._last_J, d._fcand, d._fcount,
            list(d._fhist), list(d._snaps), d._iso_set, d._iso_until, d._nid, d._last_uf,
            list(d._ahist), i._age, i._n, i.emptied, i.dropped, list(i._pend),
            [[p.v for p in r] for r in i._poly], i.filt._e, i.filt._s)))
    assert left[0] == left[1]
    assert made[-1].declared and made[-1]._ident.dropped > 0


# == what still falls back, by name ==========================================================

@pytest.mark.parametrize(("change", "what"), [
    ({"ident_delay": (1 << 16) + 1}, "an identification delay of 65537 samples (the kernel "
     "keeps 65536)"),
    ({"iso_snap": 1, "iso_back": 5000}, "5002 snapshots of the identified set (iso_back / "
     "iso_snap; the kernel keeps 4096)")])
def test_what_it_does_not_take_falls_back_by_name(change: dict, what: str,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """An identification whose queue or snapshots exceed the kernel's: the Python loop, by
    name, with its numbers (the default settings run compiled: above)."""
    from clfadapt.taskspace import fault_detect

    real = fault_detect.noisy_detector
    monkeypatch.setattr(fault_detect, "noisy_detector",
                        lambda *a, **kw: real(*a, **{**kw, **change}))
    sc = Scenario(plant="manipulator", duration=0.1, reference="circle:0.03,0.5",
                  x0=np.zeros(4), faults=("motor1:off@0.05",), fault_mode="detect",
                  encoder=65536, estimator="kalman")
    py = run_engine(sc)
    cc = run_engine(sc, compiled="wait")
    assert cc.meta["loop"] == f"python (compiled step does not take {what} yet)"
    assert np.array_equal(cc.x, py.x) and np.array_equal(cc.tau, py.tau)
