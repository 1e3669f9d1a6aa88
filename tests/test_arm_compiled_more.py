"""The arm kernel's former small fallbacks, compiled and against the Python arm loop (the
readable reference), within the tolerances of ``tests/test_arm_compiled.py``.

**A NaN injected into the plant** (``--fault-nan-at``): from the first sample whose time
reaches it the hidden force is NaN. Every sample from that one on is the Python loop's own
code (``arm_compiled._py_step``, the injection there), with the loop's two checks of
MuJoCo's reset around it (the bad-state warnings after ``mj_step1`` and after
``mj_step2``), so the stop comes at the same sample with the same message, and the samples
before it are the kernel's.
"""

from __future__ import annotations

import math
import mmap
from typing import Any

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference
from tests.test_arm_compiled import _both, _frictionless
from tests.test_arm_compiled_guards import assert_same as assert_same_run


def test_a_nan_injection_is_compiled_now(arm7: Any) -> None:
    assert arm_compiled.unsupported(arm7, ArmSettings(fault_nan_at=0.3)) is None


@pytest.mark.parametrize("t_nan", [0.3, 0.0, 0.0031, 0.497])
def test_a_nan_injection_stops_at_the_loops_sample_with_its_message(arm7: Any,
                                                                    t_nan: float) -> None:
    """The shipped arm7 (its dry friction, 0.5 s: before its first stick-slip), regulating:
    the same stop, sample and words; the rows before it within the tolerances."""
    py, cc = _both(arm7, ArmSettings(duration=0.5, fault_nan_at=t_nan))
    assert py.status == "diverged" and "bad state" in py.message, py.message
    assert f"t = {math.ceil(t_nan / 0.002 - 1e-9) * 0.002:.4f} s" in py.message
    assert_same_run(py, cc)
    assert np.all(np.isfinite(cc.x)) and np.all(np.isfinite(cc.extras["qpos"]))


def test_a_nan_injection_at_the_last_sample_takes_no_step(arm7: Any) -> None:
    """Injected at the last sample: its row is written and no step follows, so both loops
    complete (the same rows)."""
    py, cc = _both(arm7, ArmSettings(duration=0.5, fault_nan_at=0.499))
    assert py.status == cc.status == "completed" and py.t.size == 251
    assert_same_run(py, cc)


@pytest.mark.parametrize("kw", [
    {"reference": parse_reference("circle:0.03,0.5")},
    {"noise": (1e-5, 1e-3), "encoder": (16384, 0.004), "estimator": True, "seed": 2},
    {"fault_mode": "detect"},
    {"torque_limit": True, "torque_share": 0.3, "anti_windup": True},
])
def test_a_nan_injection_through_the_other_stages(arm7_smooth: Any, kw: dict[str, Any]) -> None:
    """With a reference, the sensors and the estimator (the controller's own data), the
    detector, the actuators' limit: the same stop (frictionless arm7, 0.6 s)."""
    py, cc = _both(arm7_smooth, ArmSettings(duration=0.6, fault_nan_at=0.41, **kw))
    assert py.status == "diverged" and "t = 0.4100 s" in py.message, py.message
    assert_same_run(py, cc)


def test_a_nan_injection_after_the_end_changes_nothing(arm7_smooth: Any) -> None:
    """Due after the run's end it never comes: the run is the kernel's throughout, and the
    same as without it."""
    py, cc = _both(arm7_smooth, ArmSettings(duration=0.3, fault_nan_at=0.31))
    plain = simulate_arm(arm7_smooth, ArmSettings(duration=0.3), compiled="wait")
    assert py.status == cc.status == "completed"
    assert_same_run(py, cc)
    assert np.array_equal(cc.x, plain.x) and np.array_equal(cc.tau, plain.tau)


def test_the_nan_sample_is_the_loops_test() -> None:
    """_nan_sample against the loop's own test, i dt >= t_nan, over the first N samples
    (None and a time past the run: N)."""
    rng = np.random.default_rng(0)
    for dt in (0.002, 1e-3, 0.01, 1.0 / 3.0):
        N = 500
        for t in [*rng.uniform(0.0, N * dt, 200), *(dt * np.arange(0, N, 37)),
                  *(dt * np.arange(0, N, 41) * (1 + 1e-16)), 0.0, N * dt * 2]:
            want = next((i for i in range(N) if i * dt >= t), N)
            assert arm_compiled._nan_sample(float(t), dt, N) == want, (dt, t)
    assert arm_compiled._nan_sample(None, 0.002, 10) == 10


# -- the law's own friction model (a robot read with friction="model") -----------------------
# The readout leaves the dofs' damping to the law (M_q without dt D, b_q without the
# damper's force), and the law adds the nominal F^T (fl tanh(F u / v_eps) + b F u) on the
# friction dofs' rows F = Jbar[f] to its feedforward and covers the mismatch with
# fl (1 - |tanh|) |F w| (law_nd's friction_model; arm_kernel._fm_cover).


@pytest.fixture(scope="module")
def arm7_model() -> Any:
    return from_mjcf(ARM7_XML, ee="ee", friction="model")


@pytest.fixture(scope="module")
def arm7_model_smooth() -> Any:
    return _frictionless(from_mjcf(ARM7_XML, ee="ee", friction="model"))


def test_the_friction_model_is_compiled_now(arm7_model: Any) -> None:
    assert arm7_model.friction == "model" and arm7_model.friction_dofs().size == 7
    assert arm_compiled.unsupported(arm7_model, ArmSettings()) is None


def test_the_boundary_layer_over_the_friction_model_is_compiled_now(arm7_model: Any) -> None:
    """The smooth cover of the friction model's mismatch (law_nd: fl (1 - |tanh|) g tanh(g /
    e); arm_kernel._fm_layer) is the kernel's now, as the boundary layer on the engine's
    friction is (tests/test_arm_compiled_breadth.py compares the runs)."""
    assert arm_compiled.unsupported(arm7_model, ArmSettings(boundary_layer=1e-4)) is None
    run = simulate_arm(arm7_model, ArmSettings(duration=0.05, boundary_layer=1e-4),
                       compiled="wait")
    assert run.meta["loop"] == "compiled"


def test_the_friction_model_regulating_with_dry_friction(arm7_model: Any) -> None:
    """The shipped arm7 (its dry friction, 0.5 s), regulating; and the model changes the
    run (against the engine-friction reading of the same file)."""
    py, cc = _both(arm7_model, ArmSettings(duration=0.5))
    assert cc.meta["friction"] == "model"
    assert_same_run(py, cc)
    eng = simulate_arm(from_mjcf(ARM7_XML, ee="ee"), ArmSettings(duration=0.5),
                       compiled="wait")
    assert np.max(np.abs(eng.tau - cc.tau)) > 1e-3


@pytest.mark.parametrize("kw", [
    {"reference": parse_reference("circle:0.03,0.5")},
    {"reference": parse_reference("circle:0.03,0.5"), "v_eps": 0.05, "friction_cover": False},
    {"noise": (1e-5, 1e-3), "encoder": (16384, 0.004), "estimator": True, "seed": 2},
    {"fault_mode": "detect"},
    {"torque_limit": True, "torque_share": 0.3, "anti_windup": True},
    {"peer": "computed-torque"},
])
def test_the_friction_model_through_the_other_stages(arm7_model_smooth: Any,
                                                     kw: dict[str, Any]) -> None:
    """The frictionless arm7 (the model's friction dofs then its damping), 1 s: a circle,
    another v_eps without the cover, the sensors and the estimator, the detector, the
    actuators' limit, the computed torque (which reads the same readout)."""
    py, cc = _both(arm7_model_smooth, ArmSettings(duration=1.0, **kw))
    assert py.status == "completed", py.message
    assert_same_run(py, cc)


# -- the rows' fresh pages, populated ahead (arm_compiled._populate) -------------------------


def _faults_writing(a: np.ndarray) -> int:
    import resource

    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    a[::512] = 1.0  # one write in each 4 kB page
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0


def test_the_rows_pages_are_populated_ahead() -> None:
    """A fresh 32 MB array faults at its first writes; populated by _populate it does not
    (Linux >= 5.14; elsewhere _populate does nothing and this is skipped)."""
    import sys

    if not sys.platform.startswith("linux"):
        pytest.skip("MADV_POPULATE_WRITE is Linux's")
    # fresh anonymous pages (an mmap of its own: np.zeros may reuse memory glibc kept)
    plain = np.frombuffer(mmap.mmap(-1, 32 << 20), dtype=np.float64)
    assert _faults_writing(plain) >= 8
    a = np.frombuffer(mmap.mmap(-1, 32 << 20), dtype=np.float64)
    arm_compiled._populate([a])
    assert arm_compiled._madvise[0] is not None
    n = _faults_writing(a)
    if n > 8 and arm_compiled._madvise[0](int(a.ctypes.data) & ~4095, 4096, 23) != 0:
        pytest.skip("this kernel has no MADV_POPULATE_WRITE")
    assert n < 8, n
    small = np.zeros(1000)  # below POPULATE_BYTES: left alone (no system call)
    arm_compiled._populate([small])
    assert np.all(small == 0.0)
