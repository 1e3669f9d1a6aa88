"""Issue 25, the compiled step (clfadapt.sim.compiled) with the detector's probe
(``--detect-probe``: clfadapt.taskspace.preload_compiled in the kernel) against the Python
loop, its reference: np.array_equal on every logged row and extra, the same statuses,
messages, events, detections and detector figures (tests/compiled_compare.py), and the
supervisor left as its own calls leave it (its probe level among the rest).

The configurations: preload_compiled's source run as Python, then jitted as the kernel jits
it, against preload.py's square / null_vector / clamp and FaultAwareController._probe on
random commands, rows, health vectors and limits (no kernel: every bit of the probed command
and its level); a pairwise covering of the probe (amplitude and frequency) with the sensor,
the estimator, the identification of C, the path, the governor, model error, a payload, the
torque limit (its headroom rule) and dead, stuck and weakened motors, checked complete; the
real-robot table's probed rows (the whole robot with motor 1 off, at rest through encoders,
a stuck motor on the circle); the probe's stop below three healthy motors; and a probed run
that differs from the unprobed one (the kernel does apply it).
"""

from __future__ import annotations

import dataclasses
import math
import random
import types as pytypes
from typing import Any

import compiled_compare
import numpy as np
import pairwise
import pytest

from clfadapt.run.scenarios import Scenario, run_engine
from clfadapt.taskspace import law_compiled as lc
from clfadapt.taskspace import preload as pl
from clfadapt.taskspace import preload_compiled as pc

META = ("faults", "torque_limit", "anti_windup", "commanded_over_limit", "over_after",
        "infeasible", "fault_events", "detections", "detectability", "loss_crossing",
        "detector_max_ratio", "detector_inconsistent", "detector_c_bound", "estimator",
        "payload", "model_error", "detector_ident_emptied", "governor", "reference")


def _same(py: Any, cc: Any) -> None:
    """The same bits: every row, every extra, the status, message, events and figures."""
    compiled_compare.same(py, cc, META)


# == the probe's source, run as Python and jitted, against preload.py =======================

class _Sup:
    """What preload_compiled.pack reads of a FaultAwareController."""

    def __init__(self, amp: float, freq: float, dt: float, limit: float | None) -> None:
        self.probe_amp, self.probe_freq, self.dt, self.limit = amp, freq, dt, limit
        self.probe_level = 0.0


def _cases(seed: int, n: int) -> list[tuple[Any, ...]]:
    """Random (k, J, eff, tau, limit, amp, freq, sample): three or four motors, rows that are
    sometimes parallel, health vectors with dead and weakened motors (or none), commands near
    and beyond the limit (the headroom binds), -0.0 entries."""
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        k = rng.choice([3, 3, 4])
        J = [[rng.gauss(0.0, 8.0), rng.gauss(0.0, 8.0)] for _ in range(k)]
        if rng.random() < 0.05:
            J[2] = [2.0 * J[0][0], 2.0 * J[0][1]]
            J[1] = [-J[0][0], -J[0][1]]
        eff = ([rng.choice([1.0, 1.0, 1.0, 0.0, 0.4]) for _ in range(k)]
               if rng.random() < 0.6 else None)
        tau = [rng.gauss(0.0, 0.3) for _ in range(k)]
        if rng.random() < 0.1:
            tau[rng.randrange(k)] = -0.0
        limit = rng.choice([None, 0.5, 0.3, 0.45])
        out.append((k, J, eff, tau, limit, rng.choice([0.2, 0.4, 0.5]),
                    rng.choice([10.0, 7.3, 500.0]), rng.randrange(200_000)))
    return out


def _want(k: int, J: list, eff: Any, tau: list, limit: Any, amp: float, freq: float,
          n: int) -> tuple[list[float], float]:
    """FaultAwareController._probe's command and level, from preload.py."""
    nv = pl.null_vector(J, eff)
    if nv is None:
        return list(tau), 0.0
    p = pl.clamp(pl.square(n, 1e-3, amp, freq), tau, nv, limit)
    if p == 0.0:
        return list(tau), p
    return [u + p * v for u, v in zip(tau, nv, strict=True)], p


def _check(probe: Any, seed: int, n: int) -> dict[str, int]:
    seen = {"off": 0, "clamped": 0, "zero": 0, "full": 0}
    for k, J, eff, tau, limit, amp, freq, i in _cases(seed, n):
        want, lvl = _want(k, J, eff, tau, limit, amp, freq, i)
        lp = np.zeros(lc.LP_VEC + 5 * k)
        lp[lc.LP_VEC + 3 * k:lc.LP_VEC + 4 * k] = 1.0 if eff is None else eff
        pr = pc.pack(_Sup(amp, freq, 1e-3, limit))
        pr[pc.PR_LEVEL] = math.nan  # written on every call
        t = np.array(tau)
        probe(pr, t, np.array(J).reshape(-1), lp, lc.LP_VEC + 3 * k, eff is not None, k, i)
        assert repr(t.tolist()) == repr(want), (k, J, eff, tau, limit, amp, freq, i)
        assert repr(float(pr[pc.PR_LEVEL])) == repr(lvl)
        if pl.null_vector(J, eff) is None:
            seen["off"] += 1
        elif lvl == 0.0:
            seen["zero"] += 1
        elif abs(lvl) < amp:
            seen["clamped"] += 1
        else:
            seen["full"] += 1
    return seen


def test_the_kernels_probe_is_the_python_one_on_random_commands() -> None:
    """preload_compiled.probe as plain Python: the same command bits and level as preload.py
    on 6000 random cases, which go through every branch (the probe off, a level clamped by
    the headroom, no headroom at all, the full level)."""
    seen = _check(pc.probe, 0, 6000)
    assert min(seen.values()) >= 50, seen


def test_the_jitted_probe_is_the_python_one() -> None:
    """The same functions jitted as compiled_kernel._jit_law jits them (numba, the numpy
    error model), without building the whole kernel: the same bits."""
    from numba import njit

    ns = dict(vars(pc))
    for name in pc.COMPILED:
        f = vars(pc)[name]
        ns[name] = njit(error_model="numpy")(
            pytypes.FunctionType(f.__code__, ns, name, f.__defaults__))
    seen = _check(ns["probe"], 1, 3000)
    assert min(seen.values()) >= 20, seen


def test_pack_is_off_without_a_probe() -> None:
    """Amplitude 0 (the kernel's flag) for a supervisor without a probe and for none."""
    assert pc.pack(None)[pc.PR_AMP] == 0.0
    assert pc.pack(_Sup(0.0, 10.0, 1e-3, 0.5))[pc.PR_AMP] == 0.0
    pr = pc.pack(_Sup(0.4, 10.0, 2e-3, None))
    assert pr.tolist() == [0.4, 10.0, 2e-3, 0.0, 0.0, 0.0] and pr.size == pc.PR_N


# == a pairwise covering =====================================================================

FACTORS: dict[str, list[str]] = {
    "probe": ["0.4,10", "0.2,25"],
    "sensor": ["none", "noise", "encoder"],
    "estimator": ["none", "kalman"],
    "identify": ["off", "on"],
    "reference": ["point", "circle:0.03,0.5", "lissajous:0.02,0.015,1,2",
                  "minjerk:0.02,0.01,0.5"],
    "governor": ["off", "on"],
    "model_error": ["0", "20"],
    "payload": ["none", "0.5@0.15"],
    "torque_limit": ["none", "0.5"],
    "fault": ["none", "motor1:off@0.2", "motor2:stuck@0.25", "motor3:off@0.3",
              "motor1:gain=0.3@0.2"],
}


def _valid(c: dict[str, str]) -> bool:
    """An estimator needs a sensor; the identification of C reads the estimator's residual;
    the governor needs a path and a limit (scenarios.py's refusals)."""
    return (not (c["estimator"] == "kalman" and c["sensor"] == "none")
            and not (c["identify"] == "on" and c["estimator"] != "kalman")
            and not (c["governor"] == "on" and (c["reference"] == "point"
                                                or c["torque_limit"] == "none")))


ROWS = pairwise.covering(FACTORS, _valid, seed=5, tries=40)


def scenario(c: dict[str, str], duration: float = 0.6) -> Scenario:
    a, f = (float(v) for v in c["probe"].split(","))
    kw: dict[str, Any] = {"plant": "manipulator", "duration": duration, "seed": 4,
                          "fault_mode": "detect", "detect_probe": (a, f)}
    if c["sensor"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensor"] == "encoder":
        kw["encoder"] = 65536
    if c["estimator"] == "kalman":
        kw.update(estimator="kalman", detect_identify=c["identify"] == "on")
    if c["reference"] != "point":
        kw.update(reference=c["reference"], x0=np.zeros(4))
    else:
        kw["x0"] = np.array([0.004, -0.003, 0.0, 0.0])
    if c["governor"] == "on":
        kw["governor"] = True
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
    assert len(ROWS) <= 30


@pytest.mark.usefixtures("built")
@pytest.mark.parametrize("row", ROWS, ids=lambda c: ",".join(
    f"{k}={v}" for k, v in c.items() if v not in ("none", "point", "0", "off")) or "plain")
def test_the_covering_runs_alike(row: dict[str, str]) -> None:
    py, cc = compiled_compare.pair(scenario(row), chunk=97)
    _same(py, cc)


@pytest.mark.usefixtures("built")
def test_the_covering_probes_and_isolates() -> None:
    """The covering's runs isolate the faulty motor (exact and through the estimator), and
    their probed commands differ from the unprobed ones' (so the comparisons above see the
    kernel's probe, not its absence)."""
    iso: set[str] = set()
    moved = 0
    for row in ROWS:
        sc = scenario(row)
        cc = run_engine(sc, compiled="wait")
        assert cc.meta["loop"] == "compiled"
        got = [m for _, m in cc.meta["detections"]]
        if got and row["fault"] != "none" and got[0] == int(row["fault"][5]):
            iso.add("kalman" if row["estimator"] == "kalman" else "exact")
        bare = run_engine(dataclasses.replace(sc, detect_probe=None), compiled="wait")
        moved += not np.array_equal(cc.tau, bare.tau)
    assert iso == {"exact", "kalman"}, iso
    assert moved == len(ROWS)


# == the real-robot table's probed rows ======================================================

MEASURED_ON = "4.1.0"  # the mujoco the detection times below were measured on


def _detected(res: Any, want: list[tuple[float, int]]) -> None:
    """The isolations ``want`` [(t [s], motor)]: exactly on MEASURED_ON; elsewhere the same
    motors in the same order, each within 20 ms."""
    import mujoco

    got = [(round(t, 6), k) for t, k in res.meta["detections"]]
    if mujoco.__version__ == MEASURED_ON:
        assert got == want
    else:
        assert [k for _, k in got] == [k for _, k in want], got
        assert all(abs(t - tw) <= 0.02 for (t, _), (tw, _) in zip(got, want, strict=True)), got


@pytest.mark.usefixtures("built")
def test_the_probed_whole_robot_alike() -> None:
    """The real-robot table's whole robot (encoders, the Kalman filters, 20 % model error,
    0.5 kg at 3 s, the 0.5 N m limit, the projection guard, the identification of C) with
    ``--detect-probe 0.4``, motor 1 off at 5 s on the circle: the same bits to 6 s, motor 1
    isolated at 5.027 s (+27 ms)."""
    from clfadapt.experiments.real_robot import PROBE_WHOLE, WHOLE

    kw = {**WHOLE, "plant": "manipulator", "detect_probe": PROBE_WHOLE, "duration": 6.0,
          "rms_window": (5.0, 6.0)}
    py, cc = compiled_compare.pair(Scenario(**kw), chunk=2048)
    _same(py, cc)
    _detected(cc, [(5.027, 1)])


@pytest.mark.usefixtures("built")
@pytest.mark.parametrize(("what", "kw", "want"), [
    ("at rest through encoders, --detect-probe 0.5", {"faults": ("motor2:off@5",),
                                                      "detect_probe": (0.5, 10.0)},
     [(5.043, 2)]),
    ("a stuck motor on the circle, --detect-probe 0.2",
     {"reference": "circle:0.03,0.5", "x0": (0.0, 0.0, 0.0, 0.0),
      "faults": ("motor3:stuck@5",), "detect_probe": (0.2, 10.0)}, [(5.028, 3)])],
    ids=["rest", "stuck"])
def test_the_probed_encoder_rows_alike(what: str, kw: dict[str, Any],
                                       want: list[tuple[float, int]]) -> None:
    """The table's probed encoder + Kalman rows, 5.3 s (the fault at 5 s): the same bits."""
    sc = Scenario(plant="manipulator", duration=5.3, encoder=65536, estimator="kalman",
                  fault_mode="detect", **kw)
    py, cc = compiled_compare.pair(sc, chunk=1024)
    _same(py, cc)
    _detected(cc, want)


# == the supervisor left alike; the stop below three healthy motors ==========================

@pytest.mark.usefixtures("built")
def test_the_supervisor_is_left_alike_and_the_probe_stops_after_an_isolation() -> None:
    """After a run whose motor 1 is isolated the probe is off (two healthy motors: no null
    space), and the supervisor holds what its own calls leave (the probe's level 0, its last
    command, clock, events); in a healthy run the level is the last sample's, +-a or a
    clamped share of it."""
    from clfadapt.run.scenarios import friction_model, prepare_view

    for faults, off in ((("motor1:off@0.2",), True), ((), False)):
        sc = Scenario(plant="manipulator", duration=0.5, reference="circle:0.03,0.5",
                      x0=np.zeros(4), faults=faults, fault_mode="detect", torque_limit=0.5,
                      detect_probe=(0.4, 10.0))
        left = []
        for how in (False, "wait"):
            view = prepare_view(sc)
            ctrl = sc.controller(friction=friction_model(sc, view))
            res = run_engine(sc, view=view, controller=ctrl, compiled=how)
            assert res.meta.get("loop", "python") == ("compiled" if how else "python")
            left.append(repr((ctrl.probe_level, ctrl._n, ctrl._last_cmd, ctrl.events,
                              ctrl._eff)))
            if off:
                assert res.meta["detections"][:1] and res.meta["detections"][0][1] == 1
                assert ctrl.probe_level == 0.0
            else:
                assert 0.0 < abs(ctrl.probe_level) <= 0.4
        assert left[0] == left[1]
