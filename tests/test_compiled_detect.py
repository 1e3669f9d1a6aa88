"""Issue 25, the compiled step (clfadapt.sim.compiled) with the supervisor's residual detector
(--fault-mode detect; clfadapt.taskspace.detect_compiled in the kernel, the supervisor's
decisions in Python at the kernel's DECLARE) against the Python loop, its reference:
np.array_equal on every logged row and extra, the same statuses and messages, the same events
(isolations, reversals, refusals, cond warnings: their times, motors and words), the same
detections, detectability and loss-crossing rows and the detector's figures (meta), and the
detector's Python object left as its own calls leave it.

The configurations: the detector's source code run as Python against ResidualDetector on
random residual sequences (no kernel: the thresholds, counts and declarations at every
sample); a pairwise covering of sensor x estimator x reference x model error x payload x
torque limit x fault x the detector's |C|_F bound (a small bound makes the healthy set fail:
wrong isolations, swaps and refusals) x its payload bound (--detect-payload), checked
complete; each fault kind on each motor; a
healthy run; a wrong isolation taken back (exact and through the estimator); and what still
falls back by name (the identification of C, with or without the payload bound).
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np
import pairwise
import pytest

from clfadapt.run.scenarios import Scenario, run_engine

pytestmark = pytest.mark.usefixtures("built")  # the kernel (tests/conftest.py)

META = ("faults", "torque_limit", "anti_windup", "commanded_over_limit", "over_after",
        "infeasible", "fault_events", "detections", "detectability", "loss_crossing",
        "detector_max_ratio", "detector_inconsistent", "detector_c_bound", "estimator",
        "payload", "model_error")


def _pair(sc: Scenario, **kw: Any) -> tuple[Any, Any]:
    py = run_engine(sc, **kw)
    cc = run_engine(sc, compiled="wait", **kw)
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert py.meta.get("loop", "python") != "compiled"
    return py, cc


def _same(py: Any, cc: Any) -> None:
    """The same bits: every row, every extra, the status, message, events and figures."""
    assert (cc.status, cc.message) == (py.status, py.message)
    for name in ("t", "x", "c_hat", "tau", "V", "a", "beta", "saturated"):
        assert np.array_equal(getattr(cc, name), getattr(py, name)), name
    assert np.array_equal(cc.W, py.W, equal_nan=True)
    assert set(cc.extras) == set(py.extras)
    for name, arr in py.extras.items():
        assert np.array_equal(cc.extras[name], arr, equal_nan=True), name
    assert "detector_max_ratio" in py.meta
    for key in META:
        assert repr(cc.meta.get(key)) == repr(py.meta.get(key)), key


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
}


def _valid(c: dict[str, str]) -> bool:
    """An estimator needs a sensor (with exact measurements its gain is the identity)."""
    return not (c["estimator"] == "kalman" and c["sensor"] == "none")


ROWS = pairwise.covering(FACTORS, _valid, seed=25, tries=40)


def scenario(c: dict[str, str], duration: float = 0.6) -> Scenario:
    kw: dict[str, Any] = {"plant": "manipulator", "duration": duration, "seed": 4,
                          "fault_mode": "detect", "chat_bound": float(c["c_bound"]),
                          "detect_payload": float(c["detect_payload"])}
    if c["sensor"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensor"] == "encoder":
        kw.update(encoder=65536, quantized_friction=False)
    if c["estimator"] == "kalman":
        kw.update(estimator="kalman", detect_identify=False)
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
    assert cc.meta["detections"] == [(5.121, 1)]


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


# == what still falls back, by name ==========================================================

@pytest.mark.parametrize(("change", "what"), [
    ({}, "the detector's identification of C (--detect-identify)"),
    ({"detect_payload": 1.0}, "the detector's identification of C (--detect-identify)")])
def test_what_it_does_not_take_falls_back_by_name(change: dict, what: str) -> None:
    sc = Scenario(plant="manipulator", duration=0.1, reference="circle:0.03,0.5",
                  x0=np.zeros(4), faults=("motor1:off@0.05",), fault_mode="detect",
                  encoder=65536, estimator="kalman", **change)
    py = run_engine(sc)
    cc = run_engine(sc, compiled="wait")
    assert cc.meta["loop"] == f"python (compiled step does not take {what} yet)"
    assert np.array_equal(cc.x, py.x) and np.array_equal(cc.tau, py.tau)
