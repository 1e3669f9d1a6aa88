"""The arm kernel's last two Coriolis-peer fallbacks and its 3-D governed paths, compiled
(issue 25), each against the Python arm loop within the tolerances of
``tests/test_arm_compiled.py`` (RTOL 1e-12 on the trajectory, RTOL_LAW 1e-9 on the law's
quantities, the same samples, statuses, messages and events):

- **PD+ and Slotine-Li on a closed chain** (the planar manipulator read by the generic path:
  8 dofs, 3 connect loops, mobility 2 = m): christoffel_nd's readouts at qdot = S xdot with
  S = Nc (Jx Nc)^-1 over every dof, each readout's task bias with the loops' centripetal
  term Jx qdd_c at the readout's velocity (``arm_kernel._peer_coriolis_loop``), in both
  polarizations (one readout per direction; christoffel_nd's 1 + m (m + 1) where the model
  has a fluid);
  A five-bar linkage (both sides of its loop rotating) as well;
- **PD+ and Slotine-Li beside an actuator the law does not drive** (a position servo on a
  chain joint): its force at the readouts' shadow state is affine in qdot (ctrl 0: kp's and
  kv's bias), so it cancels in christoffel_nd's +-v pairs and the kernel, which leaves it
  out, is exact; beside a force-limited servo (a clamp: not affine) too, since
  christoffel_nd's readouts leave the actuators the law does not drive out (the symbols are
  Lambda(x)'s) and the kernel's match them;
- **3-D governed paths** (``circle3``, ``minjerk3``): p(s) in the kernel
  (``arm_kernel._gov_path3``, bit for bit with ``full_nd``), so a slowed sample's row is
  no longer handed to Python (no ``GOV_ROW``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.robots.mjcf import from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference
from clfadapt.sim.references_3d import Circle3, MinJerk3, parse_reference_nd
from tests.test_arm_compiled import _both, _rel
from tests.test_arm_compiled_breadth import GOV, PM_XML
from tests.test_arm_compiled_guards import assert_same

PEERS = ("pd", "slotine-li", "slotine-li-x2")


# == the Coriolis peers on a closed chain ====================================================

@pytest.fixture(scope="module")
def pm() -> Any:
    robot = from_mjcf(PM_XML, ee="ee", axes="xy")
    robot.model.dof_frictionloss[:] = 0.0
    assert len(robot.loops) == 3 and robot.mobility == robot.m == 2
    return robot


def _count_py_steps(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The samples the kernel hands to Python (arm_compiled._py_step), recorded: a run whose
    every sample Python stepped would equal the loop's trivially."""
    calls: list[int] = []
    step = arm_compiled._py_step
    monkeypatch.setattr(arm_compiled, "_py_step",
                        lambda r, i, *a, **k: (calls.append(i), step(r, i, *a, **k))[1])
    return calls


@pytest.mark.parametrize("peer", [None, *PEERS])
def test_the_coriolis_peers_on_a_closed_chain_are_compiled(
        pm: Any, peer: str | None, monkeypatch: pytest.MonkeyPatch) -> None:
    """0.6 s of a fast 2 cm circle (2 Hz: the end effector 4 cm across), the law (None) and
    the peers: the run is the kernel's, no sample handed to Python, and equals the loop's
    (measured: x 1.4e-11, tau 2.6e-12 relative for PD+)."""
    s = ArmSettings(duration=0.6, peer=peer, reference=parse_reference("circle:0.02,2"))
    assert arm_compiled.unsupported(pm, s) is None
    calls = _count_py_steps(monkeypatch)
    py, cc = _both(pm, s)
    assert calls == []
    assert py.status == "completed", py.message
    assert py.meta.get("peer") == cc.meta.get("peer") == peer
    assert_same(py, cc)
    assert float(np.ptp(py.extras["ee"], axis=0).max()) > 0.03  # the end effector moved


def test_the_closed_chains_full_polarization(pm: Any) -> None:
    """A model with a fluid (viscosity: its passive force is not only damping) takes
    christoffel_nd's 1 + m (m + 1) readouts in +-v pairs (not the single readouts): compiled,
    within the tolerances."""
    old = float(pm.model.opt.viscosity)
    pm.model.opt.viscosity = 0.02
    try:
        s = ArmSettings(duration=0.4, peer="slotine-li",
                        reference=parse_reference("circle:0.02,2"))
        py, cc = _both(pm, s)
    finally:
        pm.model.opt.viscosity = old
    assert py.status == "completed", py.message
    assert_same(py, cc)


@pytest.mark.parametrize(("peer", "kw"), [
    ("slotine-li", {"noise": (1e-5, 1e-3), "estimator": True, "seed": 2}),
    ("pd", {"encoder": (65536, 0.005)}),
    ("slotine-li-x2", {"encoder": (65536, 0.005), "estimator": True})])
def test_the_closed_chains_peers_through_the_sensors(pm: Any, peer: str, kw: dict[str, Any],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """The sensed joint state (noise, encoders) and the estimator's (X1, X2) into the closed
    chain's readouts: compiled, no sample handed to Python, within the tolerances."""
    s = ArmSettings(duration=0.4, peer=peer, reference=parse_reference("circle:0.02,2"), **kw)
    calls = _count_py_steps(monkeypatch)
    py, cc = _both(pm, s)
    assert calls == []
    assert py.status == "completed", py.message
    assert_same(py, cc)


def _five_bar(tmp_path: Path) -> Any:
    """A planar five-bar linkage (two 2-link arms from (-0.1, 0) and (0.1, 0), their tips
    joined by a connect at (0, 0.2); the bodies' frames put the assembled pose at qpos0, so
    q0 = 0): 4 dofs, mobility 2 = m, both sides of the loop rotating (unlike the planar
    manipulator, whose platform slides: its side's Jdot is exactly 0, so a readout's sign of
    that side never shows: the mutant arm-kernel-peer-loop-sides-added survived there)."""
    c2 = (0.05 - 0.045) / 0.045
    t2 = math.acos(c2)
    g = math.atan2(0.15 * math.sin(t2), 0.15 + 0.15 * c2)
    q = (math.atan2(0.2, 0.1) + g, -t2, math.atan2(0.2, -0.1) - g, t2)

    def arm(n: str, x: float, q1: float, q2: float, m2: float, site: str) -> str:
        return (f'<body name="{n}1" pos="{x} 0 0" euler="0 0 {q1!r}"><joint name="j{n}1" '
                'type="hinge" axis="0 0 1" damping="0.01"/><geom type="capsule" '
                'fromto="0 0 0 0.15 0 0" size="0.01" mass="0.3"/>'
                f'<body name="{n}2" pos="0.15 0 0" euler="0 0 {q2!r}"><joint name="j{n}2" '
                'type="hinge" axis="0 0 1" damping="0.01"/><geom type="capsule" '
                f'fromto="0 0 0 0.15 0 0" size="0.01" mass="{m2}"/>'
                f'<site name="{site}" pos="0.15 0 0"/></body></body>')

    xml = ('<mujoco><compiler angle="radian"/><option timestep="0.002" gravity="0 0 0">'
           '<flag contact="disable"/></option><worldbody>'
           + arm("a", -0.1, q[0], q[1], 0.2, "tip") + arm("b", 0.1, q[2], q[3], 0.25, "btip")
           + '</worldbody><equality><connect site1="tip" site2="btip"/></equality><actuator>'
           '<motor joint="ja1" ctrlrange="-5 5"/><motor joint="jb1" ctrlrange="-5 5"/>'
           '</actuator></mujoco>')
    p = tmp_path / "five_bar.xml"
    p.write_text(xml)
    robot = from_mjcf(p, ee="tip", axes="xy")
    assert len(robot.loops) == 1 and robot.mobility == robot.m == 2 and robot.k == 2
    return robot


@pytest.mark.parametrize("peer", ["pd", "slotine-li"])
def test_the_coriolis_peers_on_a_five_bar(tmp_path: Path, peer: str,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The five-bar on the fast circle, 0.6 s: compiled, no sample handed to Python, within
    the tolerances (measured: x 6.9e-14, tau 1.1e-13 relative for PD+). Its loop's two sides
    both carry a centripetal term: the same readouts with the sides added change
    christoffel_nd's symbols by 4.2 (of 0.95) at the start."""
    robot = _five_bar(tmp_path)
    s = ArmSettings(duration=0.6, peer=peer, reference=parse_reference("circle:0.02,2"))
    assert arm_compiled.unsupported(robot, s) is None
    calls = _count_py_steps(monkeypatch)
    py, cc = _both(robot, s)
    assert calls == []
    assert py.status == "completed", py.message
    assert_same(py, cc)
    assert float(np.ptp(py.extras["ee"], axis=0).max()) > 0.03


# == the Coriolis peers beside actuators the law does not drive =============================

_SERVO2 = """<mujoco><option timestep="0.002" gravity="0 0 -9.81"/><worldbody>
<body name="l1"><joint name="j0" type="hinge" axis="0 0 1" damping="0.05"/>
<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1.0"/>
<body name="l2" pos="0.3 0 0"><joint name="j1" type="hinge" axis="0 0 1" damping="0.05"/>
<geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02" mass="0.6"/>
<site name="tip" pos="0.25 0 0"/></body></body></worldbody><actuator>
<motor name="m0" joint="j0" ctrlrange="-8 8"/>
<motor name="m1" joint="j1" ctrlrange="-6 6"/>
<position name="servo" joint="j1" kp="3" kv="0.4"{extra}/>
</actuator></mujoco>"""


def _servo2(tmp_path: Path, extra: str = "") -> Any:
    """A planar 2-link arm (xy task, n = m = 2) with a position servo on its elbow that the
    law does not drive."""
    p = tmp_path / "servo2.xml"
    p.write_text(_SERVO2.format(extra=extra))
    robot = from_mjcf(p, ee="tip", axes="xy", q0=[0.3, 1.1], actuators=["m0", "m1"])
    assert robot._others.size == 1 and robot.k == 2
    return robot


@pytest.mark.parametrize("peer", PEERS)
def test_the_coriolis_peers_beside_a_servo_are_compiled(tmp_path: Path, peer: str,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The servo's force (-kp q - kv q' at the controller's data) is in b_q, and its part in
    the Coriolis readouts cancels: compiled, within the tolerances; the servo acts (the run
    with its gains at 0 differs)."""
    robot = _servo2(tmp_path)
    s = ArmSettings(duration=0.5, peer=peer, reference=parse_reference("circle:0.03,0.5"))
    assert arm_compiled.unsupported(robot, s) is None
    calls = _count_py_steps(monkeypatch)
    py, cc = _both(robot, s)
    assert calls == []
    assert py.status == "completed", py.message
    assert_same(py, cc)
    robot.model.actuator_gainprm[robot._others[0], 0] = 0.0
    robot.model.actuator_biasprm[robot._others[0], :3] = 0.0
    free = simulate_arm(robot, s, compiled="wait")
    assert _rel(free.tau, cc.tau) > 1e-6


# the servo's clamp bound at the live state and straddled at the readouts: ctrl 0 at q1 = 1.1
# gives -kp q1 = -3.3 N m, clamped to -3.2 along the run (the torque differs by 3% without
# the limit); a readout's kv qdot (qdot = Jx^-1 e_j: several rad/s) takes it off the clamp one
# way, not the other
CLAMP = ' forcerange="-3.2 3.2"'


def test_christoffel_nd_leaves_a_clamped_servo_out(tmp_path: Path) -> None:
    """The symbols are Lambda(x)'s: beside a force-limited servo the law does not drive they
    equal those of the same arm with the servo's gain and bias at 0 (no force at all), where
    the clamp's (f(v) + f(-v)) / 2 - f(0) at the shadow's ctrl would not cancel."""
    import mujoco

    from clfadapt.robots.coriolis import christoffel_nd

    robot = _servo2(tmp_path, extra=CLAMP)
    bare = _servo2(tmp_path, extra=CLAMP)
    bare.model.actuator_gainprm[bare._others[0], 0] = 0.0
    bare.model.actuator_biasprm[bare._others[0], :3] = 0.0
    d = mujoco.MjData(robot.model)
    for q in ([0.3, 1.1], [0.2, 1.12], [-0.4, 1.08]):
        d.qpos[:] = q
        c, c0 = christoffel_nd(robot, d), christoffel_nd(bare, d)
        assert np.abs(c - c0).max() <= 1e-12 * np.abs(c0).max()
        assert np.abs(c0).max() > 0.1
    # the servo's force is taken where the law needs it: b_q at the live state
    d.qpos[:], d.qvel[:] = [0.3, 1.1], [0.5, -2.0]
    st, st0 = robot.state(d), robot.state(d, others=False)
    assert _rel(st.bias, st0.bias) > 1e-3


@pytest.mark.parametrize("peer", PEERS)
def test_the_coriolis_peers_beside_a_force_limited_servo_are_compiled(
        tmp_path: Path, peer: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A clamp makes the servo's force not affine in qdot; the Coriolis readouts leave it out
    in both loops (christoffel_nd's symbols are the mechanism's), so the kernel takes the
    run: within the tolerances, no sample handed back; the clamp acts (the run without it
    differs)."""
    robot = _servo2(tmp_path, extra=CLAMP)
    s = ArmSettings(duration=0.5, peer=peer, reference=parse_reference("circle:0.03,0.5"))
    assert arm_compiled.unsupported(robot, s) is None
    calls = _count_py_steps(monkeypatch)
    py, cc = _both(robot, s)
    assert calls == []
    assert py.status == "completed", py.message
    assert_same(py, cc)
    robot.model.actuator_forcelimited[robot._others[0]] = 0
    free = simulate_arm(robot, s, compiled="wait")
    assert _rel(free.tau, cc.tau) > 1e-6


# == 3-D governed paths ======================================================================


@pytest.mark.parametrize("spec", ["circle3:0.08,2,0", "circle3:0.07,1.5,30",
                                  "circle3:0.05,3,-75", "minjerk3:0.1,-0.05,0.08,0.4"])
def test_the_kernels_3d_path_is_full_nd_bit_for_bit(spec: str) -> None:
    """arm_kernel._gov_path3 against the reference's own full_nd at 3,000 times (before the
    start, the ramp, the steady phase, a minimum-jerk move's end and hold): the same floats."""
    from clfadapt.sim.arm_kernel import _gov_path3

    ref = parse_reference_nd(spec, 3)
    gp = arm_compiled._path3_params(ref)
    assert gp is not None and gp[0] == (3.0 if isinstance(ref, Circle3) else 4.0)
    ts = np.concatenate([np.random.default_rng(3).uniform(-0.1, 3.0, 2990),
                         [0.0, 0.4, 1.0 / 3.0, 0.5, 2.0, 1e-9, 0.399999, 0.4000001, 1.0, 3.0]])
    for t in ts:
        x, v, a = ref.full_nd(float(t))
        got = np.array(_gov_path3(gp, float(t)))
        assert np.array_equal(got, np.concatenate([x, v, a])), (spec, t)


def test_only_the_3d_references_get_the_kernels_3d_path() -> None:
    assert arm_compiled._path3_params(parse_reference("circle:0.03,0.5")) is None
    assert arm_compiled._path3_params(None) is None
    c = arm_compiled._path3_params(Circle3(0.1, 2.0, 90.0))
    assert c is not None and c[3] == math.cos(math.pi / 2) and c[4] == 1.0
    mj = arm_compiled._path3_params(MinJerk3(0.1, 0.2, 0.3, 0.5))
    assert mj is not None and list(mj[1:5]) == [0.1, 0.2, 0.3, 0.5]


@pytest.mark.parametrize("spec", ["circle3:0.08,2,30", "minjerk3:0.12,-0.08,0.1,0.25"])
def test_a_governed_3d_path_is_the_kernels(arm7_smooth: Any, spec: str,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """arm7 governed at 22.5 % of each actuator's range on a tilted fast circle and a quick
    3-D minimum-jerk move: the path slows (rows off the given timing), the kernel evaluates
    each such row itself (no GOV_ROW: Python's row function is never called, and the kernel
    returns to Python only for what else it hands back), and the run equals the loop's, its
    governor's summary and events included."""
    calls: list[int] = []
    row = arm_compiled._gov_row
    monkeypatch.setattr(arm_compiled, "_gov_row", lambda *a: (calls.append(a[3]), row(*a)))
    s = ArmSettings(**{**GOV, "duration": 1.0, "reference": parse_reference_nd(spec, 3)})
    py, cc = _both(arm7_smooth, s)
    assert calls == []
    assert py.status == "completed", py.message
    assert py.meta["governor"] == cc.meta["governor"]
    assert py.meta["governor"]["slowed"] and py.meta["governor"]["r_min"] < 1.0
    assert_same(py, cc)


def test_a_governed_3d_path_with_the_kernels_rows_off_is_the_pythons(
        arm7_smooth: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same governed tilted circle with the kernel's 3-D path switched off (pk 0: every
    slowed sample's row GOV_ROW, Python's p(s)) gives the same run: the kernel's rows are the
    Python rows' floats."""
    s = ArmSettings(**{**GOV, "duration": 0.8,
                       "reference": parse_reference_nd("circle3:0.08,2,30", 3)})
    own = simulate_arm(arm7_smooth, s, compiled="wait")
    monkeypatch.setattr(arm_compiled, "_path3_params", lambda b: None)
    calls: list[int] = []
    row = arm_compiled._gov_row
    monkeypatch.setattr(arm_compiled, "_gov_row", lambda *a: (calls.append(a[3]), row(*a)))
    handed = simulate_arm(arm7_smooth, s, compiled="wait")
    assert len(calls) > 100
    assert own.meta["loop"] == handed.meta["loop"] == "compiled"
    for f in ("x", "tau", "c_hat"):
        assert np.array_equal(getattr(own, f), getattr(handed, f)), f
    assert np.array_equal(own.extras["x_ref"], handed.extras["x_ref"])
