"""The arm kernel's last fallbacks, compiled (issue 25), each against the Python arm loop (the
readable reference) within the tolerances of ``tests/test_arm_compiled.py`` (RTOL 1e-12 on
the trajectory, RTOL_LAW 1e-9 on the law's quantities, the same samples, statuses, messages
and events), pairwise with the options the kernel already takes:

- **a governed reference** (``--governor``): the kernel steps the timing (s, r, r', c) of
  :class:`~clfadapt.sim.governor.TimeScaledND` itself, term by term; where the timing is the
  given one (s = i dt, r = 1, r' = 0) the sample's row is the precomputed path's, elsewhere
  the kernel returns ``GOV_ROW`` before the sample's ``mj_step1`` and Python evaluates p(s)
  with the loop's own arithmetic. The governor's history, summary and events are the loop's;
  it slows the path where the command clips (the rate falls below 1), and the run differs
  from the ungoverned one;
- **actuators the law does not drive**: their force at the controller's data (its ctrl as
  the loop leaves it, 0) leaves b_q, through ``mj_fwdActuation`` on that data, as
  ``MjcfRobot._other_force`` does; on the mechanism's own dofs (a second servo on a chain
  joint) and off it (a finger below the end effector, whose dof is not the mechanism's:
  the controller reads its own MjData);
- **the boundary layer over the law's friction model**: the mismatch's smooth cover fl (1 -
  |tanh|) g tanh(g / e);
- **closed chains** (the planar manipulator read by the generic path, its connect loops:
  Minv_c and the loops' centripetal term from a one-sided Jacobi SVD of J_c) and **more
  motors than dofs** (the posture's least squares by the SVD's cut where its matrix has
  fewer rows than columns);
- **RK4**: mj_forward and mj_step in the kernel's two engine slots (the loop's own calls:
  RK4 has no step1 / step2 split).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pairwise
import pytest

from clfadapt.robots.base import MODELS_DIR
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_fault
from clfadapt.sim.references import parse_reference
from tests.test_arm_compiled import _both, _frictionless, _rel
from tests.test_arm_compiled_guards import assert_same
from tests.test_mjcf import random_arm

CIRCLE = "circle:0.03,0.5"
PM_XML = MODELS_DIR / "planar_pm" / "scene.xml"


def _start(path: Path, n: int, seed: int, **kw: Any) -> Any:
    """from_mjcf at the first random start that is not refused (tests/test_mjcf well_posed,
    with from_mjcf's keywords)."""
    from clfadapt.errors import SingularConfigurationError

    rng = np.random.default_rng(seed)
    for _ in range(50):
        try:
            return from_mjcf(path, ee="tip", q0=rng.uniform(-1.2, 1.2, n), **kw)
        except SingularConfigurationError:
            continue
    raise AssertionError("no well-posed start in 50 draws")


# == the governor ============================================================================

GOV = {"duration": 1.5, "reference": parse_reference("circle:0.08,2"), "governor": True,
       "torque_share": 0.225}


def test_the_governor_is_compiled_now(arm7_smooth: Any) -> None:
    assert arm_compiled.unsupported(arm7_smooth, ArmSettings(**GOV)) is None


def test_a_governed_circle_equals_the_python_loop(arm7_smooth: Any) -> None:
    """arm7 on a fast 8 cm circle at 22.5 % of each actuator's range (tests/test_governor.py's
    case): the command clips, the path slows (the
    rate below 1, off the given timing: rows Python evaluates at the kernel's s), and the
    governed run equals the loop's, its timing's summary and events included; the same run
    without the governor differs."""
    py, cc = _both(arm7_smooth, ArmSettings(**GOV))
    assert py.status == "completed", py.message
    assert_same(py, cc)
    gov = py.meta["governor"]
    assert gov == cc.meta["governor"]
    assert gov["slowed"] and gov["r_min"] < 0.9 and gov["lag_max_s"] > 0.01, gov
    free = simulate_arm(arm7_smooth, ArmSettings(**{**GOV, "governor": False}),
                        compiled="wait")
    assert _rel(free.extras["x_ref"], cc.extras["x_ref"]) > 1e-3


def test_a_planar_governed_path_and_a_3d_one_are_the_kernels(
        arm7_smooth: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """The governed circle's rows off the given timing: a planar Circle's are the kernel's
    (governor_compiled.path at the kernel's s; no GOV_ROW), and so are the same circle's as
    a 3-D one (circle3 at tilt 0: arm_kernel._gov_path3; tests/test_arm_compiled_breadth2.py)."""
    from clfadapt.sim.references_3d import parse_reference_nd

    calls: list[int] = []
    row = arm_compiled._gov_row
    monkeypatch.setattr(arm_compiled, "_gov_row", lambda *a: (calls.append(a[3]), row(*a)))
    cc = simulate_arm(arm7_smooth, ArmSettings(**GOV), compiled="wait")
    assert cc.meta["loop"] == "compiled" and cc.meta["governor"]["r_min"] < 0.9
    assert calls == []
    s3 = ArmSettings(**{**GOV, "reference": parse_reference_nd("circle3:0.08,2,0", 3)})
    c3 = simulate_arm(arm7_smooth, s3, compiled="wait")
    assert calls == []
    assert c3.meta["governor"] == cc.meta["governor"]  # the same path (tilt 0), the same timing
    assert _rel(c3.x, cc.x) <= 1e-9


def test_a_governor_that_never_clips_is_the_given_timing(arm7_smooth: Any) -> None:
    """Without clipping the governor is the identity: the compiled governed run is the
    ungoverned compiled run bit for bit."""
    s = {**GOV, "torque_share": 1.0, "duration": 0.4}
    gov = simulate_arm(arm7_smooth, ArmSettings(**s), compiled="wait")
    free = simulate_arm(arm7_smooth, ArmSettings(**{**s, "governor": False}), compiled="wait")
    assert gov.meta["loop"] == "compiled" and not np.any(gov.saturated)
    assert gov.meta["governor"]["r_min"] == 1.0
    assert np.array_equal(gov.x, free.x) and np.array_equal(gov.tau, free.tau)


def test_a_governed_3d_reference_through_the_sensors_and_a_fault(arm7_smooth: Any) -> None:
    """A tilted 3-D circle (full_nd), encoders and the estimator, a motor told off at 0.5 s."""
    from clfadapt.sim.references_3d import parse_reference_nd

    s = ArmSettings(**{**GOV, "reference": parse_reference_nd("circle3:0.08,2,30", 3)},
                    encoder=(65536, 0.005), estimator=True,
                    faults=(parse_fault("motor7:off@0.5", 7),), fault_mode="known")
    py, cc = _both(arm7_smooth, s)
    assert_same(py, cc)
    assert py.meta["governor"] == cc.meta["governor"]
    assert py.meta["governor"]["r_min"] < 1.0


# == actuators the law does not drive ========================================================

def _servo_arm(tmp_path: Path, off_chain: bool) -> Any:
    """A random 4-dof chain with a position servo the law does not drive: on chain joint j1
    (``off_chain`` False), or on a finger's slide below the tip (its dof off the
    mechanism)."""
    seed = 4 if off_chain else 5  # (seed 5's finger arm runs away in both loops)
    rng = np.random.default_rng(seed)
    xml = random_arm(rng, 4)
    if off_chain:
        xml = xml.replace('<site name="tip"', '<body name="finger" pos="0 0 0.02"><joint '
                          'name="fj" type="slide" axis="1 0 0" damping="0.5"/><geom '
                          'type="box" size="0.02 0.01 0.01" mass="0.2"/></body><site '
                          'name="tip"')
        servo = '<position name="servo" joint="fj" kp="40" kv="1" ctrlrange="-0.5 0.5"/>'
    else:
        servo = '<position name="servo" joint="j1" kp="8" kv="0.5"/>'
    xml = xml.replace("</actuator>", servo + "</actuator>")
    p = tmp_path / "servo.xml"
    p.write_text(xml)
    return _start(p, 4, seed, actuators=[f"a{i}" for i in range(4)])


@pytest.mark.parametrize("off_chain", [False, True])
def test_actuators_the_law_does_not_drive(tmp_path: Path, off_chain: bool) -> None:
    """The servo's force at the controller's data leaves b_q (the loop's _other_force):
    compiled and within the tolerances, regulating and tracking; the servo acts (the run
    without it in b_q, its kp at 0, differs)."""
    robot = _servo_arm(tmp_path, off_chain)
    assert robot._others.size == 1 and robot.k == 4
    assert (robot.model.nq > len(robot.qpos_adr)) == off_chain
    for kw in ({}, {"reference": parse_reference(CIRCLE)}):
        py, cc = _both(robot, ArmSettings(duration=0.8, **kw))
        assert py.status == "completed", py.message
        assert_same(py, cc)
    robot.model.actuator_gainprm[robot._others[0], 0] = 0.0
    robot.model.actuator_biasprm[robot._others[0], :3] = 0.0
    free = simulate_arm(robot, ArmSettings(duration=0.8, reference=parse_reference(CIRCLE)),
                        compiled="wait")
    assert _rel(free.tau, cc.tau) > 1e-6


# == the boundary layer over the law's friction model =======================================

@pytest.mark.parametrize(("kw", "duration"), [
    ({}, 0.5), ({"reference": parse_reference(CIRCLE)}, 0.3),
    ({"noise": (1e-5, 1e-3), "estimator": True, "seed": 2}, 0.5)])
def test_the_boundary_layer_over_the_friction_model(kw: dict[str, Any], duration: float) -> None:
    """arm7 read with friction="model" (its dry friction: before its first stick-slip, which
    on the circle comes before 0.5 s: 1.8e-8 there, 6e-14 at 0.3 s), the layer 1e-4 m wide:
    compiled, within the tolerances; the layer changes the run (against the |g| cover)."""
    robot = from_mjcf(ARM7_XML, ee="ee", friction="model")
    s = ArmSettings(duration=duration, boundary_layer=1e-4, **kw)
    assert arm_compiled.unsupported(robot, s) is None
    py, cc = _both(robot, s)
    assert py.status == "completed", py.message
    assert_same(py, cc)
    hard = simulate_arm(robot, ArmSettings(duration=duration, **kw), compiled="wait")
    assert _rel(hard.a, cc.a) > 1e-6


# == closed chains and more motors than dofs ================================================

@pytest.fixture(scope="module")
def pm() -> Any:
    robot = from_mjcf(PM_XML, ee="ee", axes="xy")
    robot.model.dof_frictionloss[:] = 0.0
    return robot


def test_the_planar_manipulator_by_the_generic_path(pm: Any,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """Its three connect loops, three motors on eight dofs: regulating and on the circle,
    compiled (no sample handed to Python: a kernel that handed every sample back would
    equal the loop trivially; the survivor arm-kernel-loop-full-minv), within the
    tolerances."""
    assert len(pm.loops) == 3 and pm.k == 3 and pm.model.nv == 8
    assert arm_compiled.unsupported(pm, ArmSettings()) is None
    calls: list[int] = []
    step = arm_compiled._py_step
    monkeypatch.setattr(arm_compiled, "_py_step",
                        lambda r, i, *a, **k: (calls.append(i), step(r, i, *a, **k))[1])
    for kw in ({}, {"reference": parse_reference("circle:0.02,0.5")}):
        py, cc = _both(pm, ArmSettings(duration=1.0, **kw))
        assert calls == []
        assert py.status == "completed", py.message
        assert_same(py, cc)


_SIX = """<mujoco><option timestep="0.002" gravity="0 0 -9.81"/><worldbody>
<body name="l1"><joint name="j0" type="hinge" axis="0 0 1" damping="0.1"/>
<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1.0"/>
<body name="l2" pos="0.3 0 0"><joint name="j1" type="hinge" axis="0 0 1" damping="0.1"/>
<geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02" mass="0.6"/>
<body name="l3" pos="0.25 0 0"><joint name="j2" type="hinge" axis="0 0 1" damping="0.05"/>
<geom type="capsule" fromto="0 0 0 0.15 0 0" size="0.02" mass="0.3"/>
<site name="tip" pos="0.15 0 0"/></body></body></body></worldbody><actuator>
<motor name="m0" joint="j0" gear="2" ctrlrange="-5 5"/>
<motor name="m1" joint="j1" gear="1" ctrlrange="-4 4"/>
<motor name="m2" joint="j2" gear="1" ctrlrange="-2 2"/>
<motor name="m3" joint="j0" gear="0.5" ctrlrange="-6 6"/>
<motor name="m4" joint="j1" gear="3" ctrlrange="-2 2"/>
<motor name="m5" joint="j2" gear="1.5" ctrlrange="-1 1"/>
</actuator></mujoco>"""


def _six(tmp_path: Path) -> Any:
    """A planar 3-link arm (xy task) with two motors on each joint: k = 6 > nv = 3."""
    p = tmp_path / "six.xml"
    p.write_text(_SIX)
    return from_mjcf(p, ee="tip", axes="xy", q0=[0.4, 1.2, -0.8])


@pytest.mark.parametrize("kw", [{}, {"reference": parse_reference(CIRCLE)},
                                {"faults": (parse_fault("motor2:off@0.3", 6),),
                                 "fault_mode": "known", "torque_share": 0.5}])
def test_more_motors_than_dofs(tmp_path: Path, kw: dict[str, Any]) -> None:
    """Six motors on three dofs in a planar task (k - m = 4 null directions on 3 dofs: the
    posture's least squares has fewer rows than unknowns; three of them are internal forces,
    one moves the null space), regulating, tracking, and with a motor told off under half
    the range: compiled, within the tolerances."""
    robot = _six(tmp_path)
    assert robot.k == 6 and robot.model.nv == 3
    py, cc = _both(robot, ArmSettings(duration=1.0, **kw))
    assert py.status == "completed", py.message
    assert_same(py, cc)
    if not kw:  # the posture acts in the motors' null space (the run without it differs)
        bare = simulate_arm(robot, ArmSettings(duration=1.0, posture=0.0), compiled="wait")
        assert _rel(bare.tau, cc.tau) > 1e-6


# == RK4 =====================================================================================

@pytest.mark.parametrize("kw", [{"torque_limit": False}, {"reference": parse_reference(CIRCLE)},
                                {"reference": parse_reference(CIRCLE), "noise": (1e-5, 1e-3),
                                 "estimator": True}])
def test_rk4(tmp_path: Path, kw: dict[str, Any]) -> None:
    """A random 3-dof chain under RK4: mj_forward, then mj_step (the loop's own calls), 0.8
    s. (Regulating with the limit, its first command is at the limit by authority_kappa's
    design, so whether sample 0 counts as clipped is rounding's: off here. On the circle the
    two loops' x agree to 1.3e-12 relative up to 0.8 s, and a sample near 0.9 s amplifies
    that rounding to 1.1e-8 at 1 s, 1.3e-6 at 1 s with exact sensing: measured.)"""
    p = tmp_path / "rk4.xml"
    p.write_text(random_arm(np.random.default_rng(4), 3, integrator="RK4"))
    robot = _start(p, 3, 4)
    assert robot.rk4 and arm_compiled.unsupported(robot, ArmSettings()) is None
    py, cc = _both(robot, ArmSettings(duration=0.8, **kw))
    assert py.status == "completed", py.message
    assert_same(py, cc)


def test_rk4_is_not_euler(tmp_path: Path) -> None:
    """The same chain under Euler runs otherwise (the kernel steps with RK4's calls)."""
    xml = random_arm(np.random.default_rng(4), 3, integrator="RK4")
    runs = []
    for integ in ("RK4", "Euler"):
        p = tmp_path / f"{integ}.xml"
        p.write_text(xml.replace('integrator="RK4"', f'integrator="{integ}"'))
        runs.append(simulate_arm(_start(p, 3, 4), ArmSettings(duration=0.5), compiled="wait"))
    assert all(r.meta["loop"] == "compiled" for r in runs)
    assert _rel(runs[0].extras["qpos"], runs[1].extras["qpos"]) > 1e-9


# == a pairwise covering of the new stages with the options already taken ==================

FACTORS: dict[str, list[str]] = {
    "robot": ["arm7", "servo", "six", "pm", "rk4"],
    "control": ["law", "projection", "computed-torque"],
    "sensing": ["exact", "noise", "encoders"],
    "estimator": ["off", "kalman"],
    "fault": ["none", "told", "detected"],
    "reference": ["regulation", "circle", "governed"],
}


def _valid(c: dict[str, str]) -> bool:
    """The estimator needs a sensor; the governor a limit (the planar manipulator's motors
    have none: arm_loop refuses it); the detector an open chain (arm_loop refuses it on the
    planar manipulator's loops: tests/test_arm_detect_closed.py)."""
    return not ((c["estimator"] == "kalman" and c["sensing"] == "exact")
                or (c["robot"] == "pm" and c["reference"] == "governed")
                or (c["robot"] == "pm" and c["fault"] == "detected"))


ROWS = pairwise.covering(FACTORS, _valid, seed=25, tries=60)


def _robot(name: str, tmp_path: Path) -> Any:
    if name == "arm7":
        return _frictionless(from_mjcf(ARM7_XML, ee="ee"))
    if name == "servo":
        return _servo_arm(tmp_path, True)
    if name == "six":
        return _six(tmp_path)
    if name == "pm":
        robot = from_mjcf(PM_XML, ee="ee", axes="xy")
        robot.model.dof_frictionloss[:] = 0.0
        return robot
    # RK4 on a redundant 4-dof chain (a motor off leaves the others every task axis: on a
    # chain of m dofs the told fault's J^T D^2 J is singular, and whether a factorisation
    # of it fails is rounding's, in either loop)
    p = tmp_path / "rk4.xml"
    p.write_text(random_arm(np.random.default_rng(4), 4, integrator="RK4"))
    return _start(p, 4, 4)


def _settings(c: dict[str, str], robot: Any) -> ArmSettings:
    kw: dict[str, Any] = {"duration": 0.8, "case": "C2", "seed": 3}
    if c["control"] == "projection":
        kw["chat_bound"] = 5.0
    elif c["control"] == "computed-torque":
        kw["peer"] = "computed-torque"
    if c["sensing"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensing"] == "encoders":
        kw["encoder"] = (65536, 0.005)
    kw["estimator"] = c["estimator"] == "kalman"
    if c["fault"] != "none":
        kw["faults"] = (parse_fault("motor2:off@0.4", robot.k),)
        kw["fault_mode"] = "known" if c["fault"] == "told" else "detect"
    if c["reference"] != "regulation":
        kw["reference"] = parse_reference("circle:0.02,1.0")
    if c["reference"] == "governed":
        kw["governor"] = True
        kw["torque_share"] = 0.3
    return ArmSettings(**kw)


def test_the_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in ROWS))
    assert covered == pairwise.feasible(FACTORS, _valid) and all(_valid(c) for c in ROWS)


@pytest.mark.parametrize("c", ROWS, ids=lambda c: "-".join(c.values()))
def test_the_pairwise_covering_equals_the_python_loop(tmp_path: Path, c: dict[str, str]) -> None:
    """Each row, 0.8 s: compiled (no fallback) and within the tolerances of the Python loop
    (a stop at the same sample with the same message counts: a told fault on a mechanism
    without redundancy may make the arm fall)."""
    robot = _robot(c["robot"], tmp_path)
    s = _settings(c, robot)
    py, cc = _both(robot, s)
    assert_same(py, cc)
    assert py.meta.get("governor") == cc.meta.get("governor")


def test_mj_forward_and_mj_step_are_the_engines() -> None:
    """The kernel's RK4 slots are MuJoCo's own functions (the addresses the cache resolves)."""
    from clfadapt.sim import compiled as cache

    if cache.available() is not None:  # pragma: no cover - no llvmlite
        pytest.skip(cache.available())
    assert cache.c_address("mj_forward") != cache.c_address("mj_step1")
    assert cache.c_address("mj_step") != cache.c_address("mj_step2")
    assert cache.c_address("mj_fwdActuation") > 0
    assert mujoco.mj_forward is not None
