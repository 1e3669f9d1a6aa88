"""Issue 25, the compiled step (clfadapt.sim.compiled) with a governed reference (--governor;
clfadapt.sim.governor_compiled in the kernel) against the Python loop, its reference:
np.array_equal on every logged row and extra (x_ref: the governed rows), the same statuses
and messages, the same events (the governor's among them), meta rows and the governor's
summary, and the TimeScaled object left as its own calls leave it.

The oracles: the given path's own ``full(s)`` (Circle, Lissajous, MinJerk) on random s,
against governor_compiled.path jitted as the kernel jits it (libm's sin and cos); the Python
governor (TimeScaled driven by random clip flags) against governor_compiled.row jitted, every
row, the history and the events; then whole runs (2-6 s): the circle, the Lissajous figure
and the minimum-jerk move under a limit that clips, the issue-24 case (C2, motor 2 off, 0.5 N
m), through the encoders and the Kalman filter, with the detector (without identification),
the whole robot, and a run that never clips, which is the ungoverned run bit for bit.
"""

from __future__ import annotations

import random
import types as pytypes
from typing import Any

import compiled_compare
import numpy as np
import pytest

from clfadapt.run.scenarios import Scenario, run_engine
from clfadapt.sim import governor_compiled as gc
from clfadapt.sim.governor import GOV_R_MIN, TimeScaled
from clfadapt.sim.references import Circle, Lissajous, MinJerk, parse_reference

SPECS = ("circle:0.03,0.5", "lissajous:0.02,0.02,0.5,1", "minjerk:0.02,-0.01,2")
META = ("faults", "torque_limit", "commanded_over_limit", "over_after", "infeasible",
        "fault_events", "detections", "governor", "reference", "estimator", "payload",
        "model_error")


def _jitted() -> dict[str, Any]:
    """governor_compiled's COMPILED functions jitted as compiled_kernel._jit_law does (its
    own globals, numba's numpy error model), without building the whole kernel."""
    from numba import njit

    ns = dict(vars(gc))
    for name in gc.COMPILED:
        f = vars(gc)[name]
        ns[name] = njit(error_model="numpy")(
            pytypes.FunctionType(f.__code__, ns, name, f.__defaults__))
    return ns


@pytest.fixture(scope="module")
def jit() -> dict[str, Any]:
    return _jitted()


def _gov(spec: str, dt: float = 1e-3, flags: list[bool] | None = None) -> tuple[Any, list]:
    box = {"i": 0}
    flags = flags or []

    def clipped() -> bool:
        j = box["i"] - 1
        return 0 <= j < len(flags) and flags[j]

    return TimeScaled(parse_reference(spec), clipped, dt), [box, flags]


# == the path and the timing, jitted, against the Python objects =============================

@pytest.mark.parametrize("spec", [*SPECS, "circle:0.05,1.7", "lissajous:0.01,0.03,0.3,0.7",
                                  "minjerk:-0.03,0.02,0.4"])
def test_the_path_is_the_trajectorys_full_bit_for_bit_on_random_s(jit, spec: str) -> None:
    """p(s), p'(s), p''(s) of the kernel's code equal the trajectory's own ``full(s)``
    exactly on 20 000 random s: in the ramp, around its end, long after it (large phases:
    sin and cos of large arguments), at 0 and before it."""
    traj = parse_reference(spec)
    gov, _ = _gov(spec)
    x_ref = np.zeros((2, 4))
    gov.bind_log(x_ref)
    gp, _, _ = gc.pack(gov, x_ref, 1)
    rng = random.Random(hash(spec) % 1000)
    f = 1.0 / traj.T if isinstance(traj, MinJerk) else (
        traj.F if isinstance(traj, Circle) else min(traj.FX, traj.FY))
    ss = [0.0, -0.5, 1.0 / f, 1e4]
    ss += [rng.uniform(0.0, 1.2 / f) for _ in range(8000)]
    ss += [rng.uniform(0.0, 60.0) for _ in range(8000)]
    ss += [rng.uniform(0.0, 1e4) for _ in range(3996)]
    path = jit["path"]
    got = np.array([path(gp, s) for s in ss])
    want = np.array([traj.full(s) for s in ss])
    assert np.array_equal(got, want)
    assert np.array_equal(np.array([gc.path(gp, s) for s in ss[:500]]), want[:500])
    assert np.abs(want[:, 4:]).max() > 0.0  # a path that moves


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("seed", [1, 2])
def test_the_timing_is_timescaleds_on_random_clip_flags(jit, spec: str, seed: int) -> None:
    """governor_compiled.row (jitted) against TimeScaled.full fed the same flags: every row
    (x_d, xdot_d, xddot_d), the x_ref log, and after ``absorb`` a fresh TimeScaled holds the
    same s, r, r', c, history, events and summary as the one that ran."""
    rng = random.Random(seed)
    n = 12000
    a = rng.randint(300, 800)
    b = a + rng.randint(500, 1200)
    flags = []  # clipped over [a, b) but for single flips (3%), else a flip on 0.5%
    for i in range(n):
        on = a <= i < b
        flags.append(on if rng.random() > (0.03 if on else 0.005) else not on)
    gov, (box, _) = _gov(spec, flags=flags)
    x_py = np.zeros((n, 4))
    gov.bind_log(x_py)
    rows_py = []
    for i in range(n):
        box["i"] = i
        rows_py.append(gov.full(i * 1e-3))
    fresh, _ = _gov(spec)
    x_cc = np.zeros((n, 4))
    fresh.bind_log(x_cc)
    gp, gs, gl = gc.pack(fresh, x_cc, n - 1)
    over = np.array(flags, dtype=float)
    out = np.zeros(6)
    row = jit["row"]
    rows_cc = []
    for i in range(n):
        row(gp, gs, gl, x_cc.reshape(-1), over, i, out)
        rows_cc.append(out.copy())
    assert np.array_equal(np.array(rows_cc), np.array(rows_py))
    assert np.array_equal(x_cc, x_py)
    gc.absorb(fresh, gs, gl)
    assert (fresh._i, fresh.s, fresh.r, fresh.rdot, fresh.c, fresh._slowed) == (
        gov._i, gov.s, gov.r, gov.rdot, gov.c, gov._slowed)
    assert fresh.history == gov.history
    assert fresh.events == gov.events and len(gov.events) >= 2
    assert fresh.summary() == gov.summary()
    assert gov.summary()["r_min"] < 0.9  # the flags slowed it


def test_the_timing_restarts_at_sample_0_and_a_repeated_sample_does_not_advance(jit) -> None:
    gov, _ = _gov(SPECS[0])
    x = np.zeros((10, 4))
    gov.bind_log(x)
    gp, gs, gl = gc.pack(gov, x, 9)
    over = np.ones(10)
    out = np.zeros(6)
    for i in (0, 1, 2, 3, 3):
        jit["row"](gp, gs, gl, x.reshape(-1), over, i, out)
    assert gs[gc.GS_I] == 3.0 and gs[gc.GS_R] < 1.0
    first = out.copy()
    jit["row"](gp, gs, gl, x.reshape(-1), over, 3, out)
    assert np.array_equal(out, first)
    jit["row"](gp, gs, gl, x.reshape(-1), over, 0, out)
    assert (gs[gc.GS_I], gs[gc.GS_S], gs[gc.GS_R]) == (0.0, 0.0, 1.0)


# == whole runs: the kernel against the Python loop ==========================================

_pair = compiled_compare.pair


def _same(py: Any, cc: Any) -> None:
    compiled_compare.same(py, cc, META)


_BASE = dict(plant="manipulator", x0=np.zeros(4), governor=True)

RUNS = {
    "circle-C2-motor2-off": dict(case="C2", reference="circle:0.03,0.5", duration=5.0,
                                 torque_limit=0.5, faults=("motor2:off@2",)),
    "lissajous-limit": dict(case="C1", reference="lissajous:0.03,0.03,0.6,1.2",
                            duration=4.0, torque_limit=0.3),
    "minjerk-limit-stuck": dict(case="C2", reference="minjerk:0.04,-0.03,0.6", duration=3.0,
                                torque_limit=0.3, faults=("motor1:stuck@0.3",)),
    "encoders-kalman": dict(case="C2", reference="circle:0.03,0.5", duration=4.0,
                            torque_limit=0.5, faults=("motor2:off@1.5",), encoder=65536,
                            estimator="kalman", seed=3),
    "detect-no-identify": dict(case="C2", reference="circle:0.03,0.5", duration=4.0,
                               torque_limit=0.5, faults=("motor2:off@1.5",),
                               fault_mode="detect", detect_identify=False),
    "whole-robot": dict(case="C2", reference="circle:0.03,0.5", duration=6.0,
                        rms_window=(4.0, 6.0), torque_limit=0.5, faults=("motor2:off@3",),
                        fault_mode="detect", detect_identify=False, encoder=65536,
                        estimator="kalman", model_error=20.0, seed=3, payload=(0.5, 1.0),
                        adapt_guard="projection"),
}


@pytest.mark.parametrize("name", list(RUNS))
def test_a_governed_run_is_the_python_loops_bit_for_bit(built, name: str) -> None:
    """Each run clips, so the path slows (the governor's event, r_min < 1, a lag): the kernel's
    rows, x_ref (the governed reference), events and summary are the Python loop's."""
    py, cc = _pair(Scenario(**_BASE, **RUNS[name]))
    _same(py, cc)
    g = py.meta["governor"]
    assert g["slowed"] and g["r_min"] < 1.0 and g["lag_max_s"] > 0.01, g
    assert any(e[1] == "governor" for e in py.meta["fault_events"])
    if "detect" in RUNS[name].get("fault_mode", ""):
        assert py.meta["detections"], py.meta.get("detections")
    # the governed reference is not the given one: a kernel reading the given rows differs
    given = parse_reference(RUNS[name]["reference"]).sample(py.t)[:, :4]
    assert not np.array_equal(cc.extras["x_ref"], given)


def test_the_issue_case_slows_to_the_floor_and_is_the_python_loops(built) -> None:
    """Issue 24's case, short: C2 on the circle, motor 2 off at 2 s, a 0.5 N m limit, the
    whole robot (detection without identification), 6 s."""
    sc = Scenario(**{**_BASE, **RUNS["whole-robot"], "faults": ("motor2:off@2",)})
    py, cc = _pair(sc)
    _same(py, cc)
    assert GOV_R_MIN <= py.meta["governor"]["r_min"] < 0.8


def test_a_governed_run_that_never_clips_is_the_ungoverned_run(built) -> None:
    kw = dict(plant="manipulator", case="C1", reference="circle:0.03,0.5", duration=3.0,
              x0=np.zeros(4), torque_limit=5.0)
    gov = run_engine(Scenario(governor=True, **kw), compiled="wait")
    plain = run_engine(Scenario(governor=False, **kw), compiled="wait")
    assert gov.meta["loop"] == plain.meta["loop"] == "compiled"
    for name in ("x", "c_hat", "tau", "V", "W"):
        assert np.array_equal(getattr(gov, name), getattr(plain, name)), name
    assert np.array_equal(gov.extras["x_ref"], plain.extras["x_ref"])
    assert gov.meta["governor"]["slowed"] is False
    assert gov.meta["governor"]["lag_max_s"] == 0.0


# == what falls back, by name ================================================================

class _Slower(Circle):
    """A trajectory kind the kernel does not port."""


def test_a_governed_path_it_does_not_port_falls_back_by_name(built, monkeypatch) -> None:
    kw = dict(case="C1", reference="circle:0.03,0.5", duration=0.3, torque_limit=0.2)
    monkeypatch.setattr(Scenario, "reference_profile", lambda self: _Slower(0.03, 0.5))
    py = run_engine(Scenario(**_BASE, **kw))
    cc = run_engine(Scenario(**_BASE, **kw), compiled="wait")
    assert cc.meta["loop"] == ("python (compiled step does not take a governed reference on "
                               "the path _Slower (--governor) yet)")
    assert np.array_equal(cc.x, py.x) and np.array_equal(cc.extras["x_ref"], py.extras["x_ref"])


def test_the_refusals_name_what_the_kernel_does_not_take() -> None:
    from clfadapt.sim.faults import MotorStage

    base = Circle(0.03, 0.5)
    stage = MotorStage(3, limit=0.5)
    assert gc.unsupported(TimeScaled(base, stage.last_over, 1e-3), stage) is None
    assert gc.unsupported(TimeScaled(Lissajous(0.01, 0.01, 1, 1), stage.last_over, 1e-3),
                          stage) is None
    assert "does not follow the actuator stage's limit" in gc.unsupported(
        TimeScaled(base, lambda: False, 1e-3), stage)
    assert "does not follow" in gc.unsupported(TimeScaled(base, stage.last_over, 1e-3), None)
    free = MotorStage(3)
    assert "does not follow" in gc.unsupported(TimeScaled(base, free.last_over, 1e-3), free)
    assert "_Slower" in gc.unsupported(TimeScaled(_Slower(0.03, 0.5), stage.last_over, 1e-3),
                                       stage)
