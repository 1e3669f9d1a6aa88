"""Tests for the gaps that the uncurated mutation samples of the generic-robot modules found
(docs/mutation.md, "Uncurated sample", seeds 30 and 31; scripts/mutation_uncurated.py with
``--target`` on the arm's modules): each against an independent reference (the same arm in
other units, the Python loop beside the compiled one, the run's own event times, the law
without its robust term or its guard, the model as MuJoCo compiles it), not against the
code's own arithmetic."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_fault, parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.sim.references_3d import parse_reference_nd
from clfadapt.taskspace.law_nd import TaskSpaceLawND
from tests.test_arm_compiled import assert_same_faulted_run
from tests.test_mjcf import _millimetre_model, _write


# -- sim/arm_loop.py: a task of zero size takes the robot's scale ------------------------------
def test_holding_the_start_pose_is_the_same_run_in_millimetres(tmp_path: Path) -> None:
    """A task of zero size (the start pose held, an unknown 0.5 kg payload pulling it away)
    has no length of its own: its scale, which sets Gamma and the runaway stop, must come
    from the robot. The same arm with every length x 1000 (its extent too, as a model
    written in millimetres compiles to) therefore gives the same run in scaled units, and
    both complete."""
    robot_m = from_mjcf(ARM7_XML, ee="ee", axes="xyz")
    robot_m.model.dof_frictionloss[:] = 0.0
    robot_m.model.opt.tolerance = 0.0
    robot_m.model.opt.iterations = 200
    mm = _millimetre_model(robot_m.model)
    mm.stat.extent *= 1000.0  # mj_setConst keeps the extent; a compiled mm model has it x 1000
    p = tmp_path / "arm7_mm.mjb"
    mujoco.mj_saveModel(mm, str(p))
    robot_mm = from_mjcf(p, ee="ee", axes="xyz")
    assert robot_mm.model.stat.extent == pytest.approx(1000.0 * robot_m.model.stat.extent)
    s = ArmSettings(duration=0.5, target_offset=(0.0, 0.0, 0.0), payload=(0.5, 0.0))
    a, b = simulate_arm(robot_m, s), simulate_arm(robot_mm, s)
    assert a.status == b.status == "completed", (a.message, b.message)
    assert a.t.shape == b.t.shape
    assert np.abs(a.x[:, :3]).max() > 1e-3  # the payload moves it: Gamma matters
    err = np.abs(b.x / 1000.0 - a.x) / np.abs(a.x).max(axis=0)
    assert err.max() <= 1e-9, err.max()
    np.testing.assert_allclose(b.tau, a.tau, rtol=0, atol=1e-9)


# -- sim/arm_loop.py: how long after its fault a motor was found -------------------------------
def test_a_detected_motor_says_how_long_after_its_fault_it_was_found(arm7_smooth: Any) -> None:
    """Motor 5 off at 1 s on the circle, the detector on: the "detected" event's delay in ms
    is its own time less the "fault" event's time."""
    res = simulate_arm(arm7_smooth, ArmSettings(
        duration=1.3, reference=parse_reference("circle:0.03,0.5"),
        faults=parse_faults(["motor5:off@1"], 7), fault_mode="detect"))
    ev = res.meta["events"]
    (t_f,) = [t for t, kind, _ in ev if kind == "fault"]
    det = [(t, txt) for t, kind, txt in ev if kind == "detected"]
    assert len(det) == 1 and det[0][1].startswith("motor5 ")
    t_d, txt = det[0]
    assert t_f == pytest.approx(1.0) and t_d > t_f
    got = re.search(r", (\d+) ms after its fault$", txt)
    assert got is not None, txt
    assert int(got.group(1)) == round(1e3 * (t_d - t_f))


# -- sim/arm_compiled.py: a Python-stepped sample with filtered encoders -----------------------
def test_a_fault_sample_with_filtered_encoders_equals_the_python_loop(arm7_smooth: Any
                                                                       ) -> None:
    """Encoders whose velocity is their positions' difference through a filter, and a
    fault mid-run (its sample stepped in Python by the compiled loop, the encoders' state
    handed over): the compiled run equals the Python loop, within the tolerances of
    tests/test_arm_compiled.py."""
    s = ArmSettings(duration=0.6, encoder=(65536, 0.005),
                    faults=(parse_fault("motor2:off@0.3", 7),), fault_mode="known")
    assert arm_compiled.unsupported(arm7_smooth, s) is None  # a run the kernel takes
    py = simulate_arm(arm7_smooth, s)
    cc = simulate_arm(arm7_smooth, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert [e[1] for e in py.meta["events"]] == ["fault"]
    assert not np.array_equal(py.x, py.extras["x_meas"])  # the encoders do something
    assert_same_faulted_run(py, cc)


# -- taskspace/law_nd.py: N is non-negative, and a zero bound is a bound --------------------
def test_a_zero_uncertainty_bound_on_an_axis_is_taken_and_covers_nothing() -> None:
    """N_i = 0 says the axis has no velocity-proportional uncertainty: the law takes it. N = 0
    then gives the law without a robust term, and the worst-case term is a sum over the
    axes, so a(N) - a(0) adds up over N's axes taken one at a time. A negative N is
    refused."""
    rng = np.random.default_rng(30)
    m, k = 3, 7

    def law(N: Any, args: tuple[Any, ...], robust: str = "worst-case") -> Any:
        return TaskSpaceLawND(m=m, N=N, robust=robust, gamma=2.0)(*args)

    for _ in range(20):
        A = rng.normal(size=(m, m))
        args = (rng.normal(size=m) * 0.05, rng.normal(size=m) * 0.1, rng.normal(size=m) * 0.1,
                rng.normal(size=m), A @ A.T + m * np.eye(m), rng.normal(size=(k, m)) * 3.0,
                rng.normal(size=m), rng.normal(size=(m, m)))
        n1, n3 = rng.uniform(0.1, 2.0, size=2)
        none, zero = law(None, args, "none"), law(np.zeros(m), args)
        np.testing.assert_array_equal(zero.tau, none.tau)
        assert zero.a == none.a
        both = law(np.array([n1, 0.0, n3]), args).a - zero.a
        one = law(np.array([n1, 0.0, 0.0]), args).a - zero.a
        three = law(np.array([0.0, 0.0, n3]), args).a - zero.a
        assert one > 0.0 and three > 0.0
        assert both == pytest.approx(one + three, rel=1e-12)
    with pytest.raises(ConfigurationError, match="non-negative"):
        TaskSpaceLawND(m=2, N=np.array([1.0, -0.1]))


# -- robots/mjcf.py: no keyframe asked for is qpos0, whatever keyframes the model has --------
BENT_ARM = """<mujoco><option timestep="0.002"/><worldbody>
<body name="b0" pos="0 0 0.1"><joint name="j0" axis="0 0 1" damping="0.1"/>
 <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.03" mass="1"/>
 <body name="b1" pos="0 0 0.2"><joint name="j1" axis="0 1 0" damping="0.1"/>
  <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
  <body name="b2" pos="0.3 0 0"><joint name="j2" axis="0 1 0" damping="0.1"/>
   <geom type="capsule" fromto="0 0 0 0 0 0.25" size="0.03" mass="0.5"/>
   <site name="tip" pos="0 0 0.25"/></body></body></body></worldbody>
<actuator><motor joint="j0" gear="10" ctrlrange="-1 1"/><motor joint="j1" gear="10"
 ctrlrange="-1 1"/><motor joint="j2" gear="10" ctrlrange="-1 1"/></actuator>
<keyframe><key name="first" qpos="0.4 -0.7 1.1"/><key name="second" qpos="-0.3 0.5 0.9"/>
</keyframe></mujoco>"""


@pytest.mark.parametrize(("keyframe", "want"), [(None, "qpos0"), ("", "qpos0"),
                                                ("second", "second"), ("absent", "qpos0")])
def test_the_start_pose_is_the_named_keyframe_or_qpos0(tmp_path: Path, keyframe: Any,
                                                       want: str) -> None:
    """A 3-dof arm, L-shaped at qpos0 = 0, with two keyframes, neither the default "home":
    without a name (None or "") and with a name the model lacks, the start is qpos0 (as
    MuJoCo compiled it, a pose that neither key holds); with a name, that key's qpos as
    written."""
    keys = {"first": (0.4, -0.7, 1.1), "second": (-0.3, 0.5, 0.9)}
    p = _write(tmp_path, BENT_ARM)
    model = mujoco.MjModel.from_xml_path(str(p))
    np.testing.assert_array_equal(model.qpos0, np.zeros(3))
    np.testing.assert_array_equal(model.key_qpos, [keys["first"], keys["second"]])
    robot = from_mjcf(p, ee="tip", keyframe=keyframe)
    assert robot.start_source == want
    np.testing.assert_array_equal(robot.q_start, np.zeros(3) if want == "qpos0"
                                  else keys[want])


# -- taskspace/law_nd.py: the guard on ||Chat||_F -----------------------------------------------
def test_the_chat_guard_takes_no_outward_step_on_its_sphere_and_nothing_else() -> None:
    """Chat on or past the guard's radius with an update that points outward: the guarded
    update has no component along Chat (the norm cannot grow) and differs from the free
    update by a multiple of Chat alone; an update that points inward, and any Chat inside
    the radius, are left as they are. The free update is the law's without a guard."""
    rng = np.random.default_rng(31)
    m, k = 3, 7
    seen = {"out": 0, "in": 0}
    for _ in range(60):
        A = rng.normal(size=(m, m))
        c_hat = rng.normal(size=(m, m))
        args = (rng.normal(size=m) * 0.05, rng.normal(size=m) * 0.1, rng.normal(size=m) * 0.1,
                rng.normal(size=m), A @ A.T + m * np.eye(m), rng.normal(size=(k, m)) * 3.0,
                rng.normal(size=m), c_hat)
        free = TaskSpaceLawND(m=m, gamma=2.0)(*args).c_hat_dot
        nrm = float(np.linalg.norm(c_hat))
        for cb in (0.5 * nrm, nrm):
            g = TaskSpaceLawND(m=m, gamma=2.0, chat_bound=cb)(*args).c_hat_dot
            if float(np.sum(free * c_hat)) > 0.0:
                seen["out"] += 1
                assert abs(float(np.sum(g * c_hat))) <= 1e-12 * nrm * np.linalg.norm(free)
                d = (free - g).ravel()
                along = float(d @ c_hat.ravel()) / nrm ** 2
                np.testing.assert_allclose(d, along * c_hat.ravel(), rtol=0,
                                           atol=1e-12 * np.linalg.norm(free))
                assert along > 0.0
            else:
                seen["in"] += 1
                np.testing.assert_array_equal(g, free)
        inside = TaskSpaceLawND(m=m, gamma=2.0, chat_bound=2.0 * nrm)(*args).c_hat_dot
        np.testing.assert_array_equal(inside, free)
    assert seen["out"] > 10 and seen["in"] > 10


@pytest.mark.parametrize("cb", [0.0, -0.5, -1.0, float("nan"), float("inf")])
def test_a_chat_guard_radius_must_be_positive_and_finite(cb: float) -> None:
    with pytest.raises(ConfigurationError, match="chat_bound must be positive"):
        TaskSpaceLawND(m=3, chat_bound=cb)
    assert TaskSpaceLawND(m=3, chat_bound=1e-300).chat_bound == 1e-300


# -- sim/arm_compiled.py: the law told of faults on every motor at once -----------------------
def test_every_motor_weakened_at_once_equals_the_python_loop(arm7_smooth: Any) -> None:
    """All seven motors lose part of their gain at the same sample (told: ``known``), so no
    motor is whole any more: the compiled run, whose fault sample is stepped in Python,
    equals the Python loop within the tolerances of tests/test_arm_compiled.py, and the
    told law allocates otherwise than an untold one from that sample on."""
    faults = tuple(parse_fault(f"motor{j + 1}:gain={g}@0.3", 7)
                   for j, g in enumerate((0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)))
    s = ArmSettings(duration=0.6, faults=faults, fault_mode="known")
    assert arm_compiled.unsupported(arm7_smooth, s) is None
    py = simulate_arm(arm7_smooth, s)
    cc = simulate_arm(arm7_smooth, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert [e[1] for e in py.meta["events"]] == ["fault"] * 7
    assert_same_faulted_run(py, cc)
    untold = simulate_arm(arm7_smooth, ArmSettings(duration=0.6, faults=faults,
                                                   fault_mode="none"))
    i = int(np.searchsorted(py.t, 0.3 - 1e-12))
    np.testing.assert_array_equal(py.tau[:i], untold.tau[:i])
    assert np.max(np.abs(py.tau[i] - untold.tau[i])) > 1e-3 * np.max(np.abs(py.tau[i]))


# -- sim/arm_compiled.py: a Python-stepped last sample is kept ---------------------------------
@pytest.mark.parametrize("duration", [0.3, 0.302])  # the last sample: 150 and 151 (dt 2 ms)
def test_a_fault_at_the_last_sample_keeps_every_sample(arm7_smooth: Any, duration: float
                                                       ) -> None:
    """A fault at the run's last sample (stepped in Python by the compiled loop): the run has
    its round(duration / dt) + 1 samples, the last at t = duration, the fault's event there,
    and equals the Python loop."""
    dt = float(arm7_smooth.model.opt.timestep)
    s = ArmSettings(duration=duration, faults=(parse_fault(f"motor2:off@{duration}", 7),),
                    fault_mode="known")
    py = simulate_arm(arm7_smooth, s)
    cc = simulate_arm(arm7_smooth, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    for res in (py, cc):
        assert res.t.shape == (round(duration / dt) + 1,)
        assert res.t[-1] == pytest.approx(duration, abs=1e-12)
        assert res.meta["events"] == [(pytest.approx(duration), "fault", "motor2 (motor2) off")]
    assert_same_faulted_run(py, cc)


# -- sim/references_3d.py: a 3-D spec with a word for a number ---------------------------------
@pytest.mark.parametrize("spec", ["circle3:0.03,fast,60", "minjerk3:0.1,0,0,x", "circle3:,"])
def test_a_3d_reference_with_a_word_for_a_number_is_one_configuration_error(spec: str
                                                                            ) -> None:
    """The documented refusal (one line, a ConfigurationError naming the form), not a
    ValueError of float()."""
    with pytest.raises(ConfigurationError, match=r"expected .* with numbers") as info:
        parse_reference_nd(spec, 3)
    assert "\n" not in str(info.value) and info.value.__cause__ is None
