"""Arms the project never saw (issue 23): the failures found on robosuite's, gymnasium's and
dm_control's arms, each reproduced on a small synthetic MJCF built here (CI has none of
those packages):

- a light wrist (robosuite's Jaco, xArm7): G = Lambda^-1 J_u^T J_u Lambda^-1 is anisotropic
  by several hundred, the friction cover's unbounded Sontag gain made the sampled loop's
  fastest mode flip and grow (diverged), and the slowest mode cannot settle in 20 s;
- dry friction that the capped law cannot beat near the target (robosuite's UR5e, Jaco);
- a gripper's coupled fingers (dm_control's manipulator): a tendon equality off the chain
  was refused, and a tendon actuator whose tendon id equals a chain joint's id was taken
  for a driver of that joint.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.run.cli import main
from clfadapt.sim.arm_loop import (
    COND_G_CAP,
    SETTLE_LN,
    ArmSettings,
    check_run,
    friction_gain_cap,
    omega_rule,
    simulate_arm,
)
from clfadapt.taskspace.law_nd import TaskSpaceLawND

Q0 = [0.3, 0.6, 1.2, 0.4, 0.5]


def light_wrist(wrist_mass: float = 0.02, fl: float = 0.01, dt: float = 0.002) -> str:
    """A 5-dof arm: a heavy yaw-pitch-pitch shoulder and elbow (2, 1.5, 1 kg, 30 N m), a
    wrist of two short links of ``wrist_mass`` each (7 N m), every joint with
    ``frictionloss = fl``."""
    links = [("0 0 1", 0.10, 2.0, 0.1, 30), ("0 1 0", 0.30, 1.5, 0.1, 30),
             ("0 1 0", 0.25, 1.0, 0.1, 30), ("1 0 0", 0.04, wrist_mass, 0.01, 7),
             ("0 1 0", 0.04, wrist_mass, 0.01, 7)]
    body, close, prev = "", "", 0.1
    for i, (ax, L, mass, damp, _) in enumerate(links):
        body += (f'<body name="b{i}" pos="0 0 {prev}"><joint name="j{i}" axis="{ax}" '
                 f'damping="{damp}" frictionloss="{fl}" limited="true" range="-170 170"/>'
                 f'<geom type="capsule" fromto="0 0 0 0 0 {L}" size="0.02" mass="{mass}"/>')
        close += "</body>"
        prev = L
    body += f'<site name="tip" pos="0 0 {prev}"/>'
    acts = "".join(f'<motor name="a{i}" joint="j{i}" ctrlrange="-{lk[4]} {lk[4]}"/>'
                   for i, lk in enumerate(links))
    return (f'<mujoco><option timestep="{dt}"/><worldbody>{body}{close}</worldbody>'
            f'<actuator>{acts}</actuator></mujoco>')


def _robot(tmp_path: Path, name: str = "arm.xml", **kw: float):
    p = tmp_path / name
    p.write_text(light_wrist(**kw))
    return from_mjcf(p, ee="tip", q0=Q0)


def _G(robot) -> np.ndarray:
    st = robot.state(robot.data)
    Li = np.linalg.inv(st.M)
    return Li @ st.J.T @ st.J @ Li


def _cond(G: np.ndarray) -> float:
    ev = np.linalg.eigvalsh(0.5 * (G + G.T))
    return float(ev[-1] / ev[0])


def test_the_light_wrist_diverges_uncapped_and_stays_bounded_capped(tmp_path: Path) -> None:
    """cond(G) in the thousands: the friction cover's Sontag gain, left unbounded, flips the
    fastest mode every sample until the motors saturate (as on Jaco at 0.8 s); capped at
    1 / kappa the same run stays far from the limits (the input metric, which ``auto``
    would leave for the acceleration metric on this arm: tests/test_arm_metric.py)."""
    robot = _robot(tmp_path)
    robot.set_start(robot.data)
    assert _cond(_G(robot)) > 100 * COND_G_CAP
    s = ArmSettings(duration=0.5, feedback_metric="input")
    capped = simulate_arm(robot, s)
    assert capped.status == "completed", capped.message
    assert np.abs(capped.tau).max() < 0.5
    import clfadapt.sim.arm_loop as al

    orig = al.friction_gain_cap
    try:
        al.friction_gain_cap = lambda G, kappa=0.5: None  # the law before the cap
        free = simulate_arm(robot, s)
    finally:
        al.friction_gain_cap = orig
    assert free.status == "diverged"
    assert np.abs(free.tau).max() == pytest.approx(1.0)


def test_the_gain_cap_changes_nothing_without_friction_and_caps_with_it() -> None:
    rng = np.random.default_rng(3)
    m, k = 3, 5
    J = rng.normal(size=(k, m))
    M = np.diag([0.2, 1.0, 3.0])
    X1, X2 = 1e-6 * rng.normal(size=m), 1e-6 * rng.normal(size=m)
    z = np.zeros(m)
    args = (X1, X2, z, z, M, J, z, np.zeros((m, m)))
    kw = {"m": m, "scale": 1.0, "omega": 2.0, "robust": "none"}
    plain, capped = TaskSpaceLawND(**kw), TaskSpaceLawND(**kw, gain_cap=2.0)
    np.testing.assert_array_equal(plain(*args).tau, capped(*args).tau)
    fr = (rng.normal(size=(7, m)), np.full(7, 0.01))
    a, b = plain(*args, friction=fr), capped(*args, friction=fr)
    lgv = J @ np.linalg.solve(M, 2.0 * (capped.P @ np.concatenate((X1, X2)))[m:])
    # near the target the cover's gain grows like 1/|X|: far beyond the cap uncapped
    assert np.linalg.norm(a.tau) > 100 * np.linalg.norm(2.0 * lgv)
    np.testing.assert_allclose(b.tau, -2.0 * lgv, rtol=1e-12)  # p = cap exactly


def test_the_cap_is_on_only_where_G_is_anisotropic() -> None:
    assert friction_gain_cap(np.diag([1.0, 2.0, COND_G_CAP])) is None
    assert friction_gain_cap(np.diag([1.0, 2.0, 1.01 * COND_G_CAP]), 0.4) == 2.5
    robot = from_mjcf(ARM7_XML, ee="ee")  # cond(G) = 2.8: arm7's runs are those before
    robot.set_start(robot.data)
    assert friction_gain_cap(_G(robot)) is None
    t, r, w = check_run(robot, ArmSettings(duration=20.0))
    assert w == ()
    assert t == pytest.approx(3.0 * SETTLE_LN / omega_rule(_G(robot), 0.002))
    assert r == 0.0 and t < 0.5


def test_a_run_that_cannot_settle_is_warned_with_the_duration_that_would(
        tmp_path: Path, capsys) -> None:
    """The prediction is a warning (strict: a refusal): the command line says it in one
    line on stderr and in the summary, and runs (a short smoke test stays possible). The
    input metric's prediction (the default; the warning names the acceleration metric with
    its own 2% time, 78.2 dt, which ``auto`` takes here)."""
    robot = _robot(tmp_path, wrist_mass=1.0, fl=0.0)
    inp = {"feedback_metric": "input"}
    with pytest.raises(ConfigurationError, match=r"cannot settle in 20 s .* give --duration 23"):
        check_run(robot, ArmSettings(duration=5.0, **inp), strict=True)
    (w,) = check_run(robot, ArmSettings(duration=5.0, **inp)).warnings
    assert "give --duration 23" in w
    assert f"--feedback-metric acceleration (every direction at the fastest one's rate: 2% in " \
           f"78.2 dt = {3.0 * SETTLE_LN / omega_rule(np.eye(3), 0.002):.3g} s)" in w
    t, _, w = check_run(robot, ArmSettings(duration=23.0, **inp))
    assert 22.0 < t <= 23.0 and w == ()
    assert check_run(robot, ArmSettings(duration=5.0, feedback_metric="auto")).warnings == ()
    code = main(["--model", str(tmp_path / "arm.xml"), "--ee", "tip", "--q0",
                 ",".join(map(str, Q0)), "--no-record", "--duration", "0.2",
                 "--feedback-metric", "input"])
    out, err = capsys.readouterr()
    assert code == 0
    warn = [ln for ln in err.splitlines() if ": warning: " in ln]
    assert len(warn) == 1 and "3 ln 50 / omega" in warn[0] and "cond(G) = 1" in warn[0]
    assert "predicted at the start" in out and "cannot settle" in out


def test_the_settling_time_is_the_sliding_mode_s(tmp_path: Path) -> None:
    """At dt = 0.5 ms the same arm's bound is 5.9 s: the run settles to 2% just inside it
    (the Sontag gain exceeds 1 away from the target), and W never rises."""
    robot = _robot(tmp_path, wrist_mass=1.0, fl=0.0, dt=0.0005)
    t_settle, _, _ = check_run(robot, ArmSettings(duration=20.0, feedback_metric="input"))
    res = simulate_arm(robot, ArmSettings(duration=1.1 * t_settle, feedback_metric="input"))
    e = np.linalg.norm(res.x[:, :3], axis=1)
    out = np.nonzero(e > 0.02 * e[0])[0]
    settled = res.t[out[-1] + 1]
    assert 0.75 * t_settle < settled < t_settle
    assert np.diff(res.W).max() <= 0.0


def test_dry_friction_that_can_hold_the_arm_is_refused(tmp_path: Path) -> None:
    """The stall radius r = max over the friction zonotope's vertices of |K^-1 z| is linear
    in the frictionloss (the oracle); 0.01 N m on every joint holds the arm 1.7 mm away, more
    than 2% of the 5.4 cm offset: refused; 0.001 N m passes (the input metric's K;
    the acceleration metric's: tests/test_arm_metric.py)."""
    inp = ArmSettings(duration=20.0, feedback_metric="input")
    with pytest.raises(ConfigurationError, match=r"dry friction can hold the arm up to 0\.0017"):
        check_run(_robot(tmp_path, "a.xml", wrist_mass=1.0, fl=0.01, dt=0.0005), inp,
                  strict=True)
    _, r1, _ = check_run(_robot(tmp_path, "b.xml", wrist_mass=1.0, fl=0.001, dt=0.0005), inp)
    _, r2, _ = check_run(_robot(tmp_path, "c.xml", wrist_mass=1.0, fl=0.0005, dt=0.0005), inp)
    assert r1 == pytest.approx(2.0 * r2, rel=1e-9)
    assert 0.0 < r1 < 0.02 * math.hypot(0.05, 0.02)


GRIPPER = """<mujoco><option timestep="0.002" gravity="0 0 0"/><worldbody>
<body name="l1"><joint name="shoulder" axis="0 0 1"/>
 <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
 <body name="l2" pos="0.3 0 0"><joint name="elbow" axis="0 0 1"/>
  <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02" mass="0.7"/>
  <site name="tip" pos="0.25 0 0"/>
  <body name="f1" pos="0.25 0 0"><joint name="finger1" axis="0 1 0"/>
   <geom type="box" size="0.02 0.005 0.005" mass="0.01"/></body>
  <body name="f2" pos="0.25 0 0"><joint name="finger2" axis="0 1 0"/>
   <geom type="box" size="0.02 0.005 0.005" mass="0.01"/></body>
 </body></body></worldbody>
<tendon><fixed name="grasp"><joint joint="finger1" coef="0.5"/><joint joint="finger2" coef="0.5"/>
</fixed><fixed name="couple"><joint joint="finger1" coef="-0.5"/>
<joint joint="finger2" coef="0.5"/></fixed></tendon>
<equality><tendon tendon1="couple"/></equality>
<actuator><motor name="grasp" tendon="grasp" ctrlrange="-1 1"/>
<motor name="m1" joint="shoulder" ctrlrange="-5 5"/>
<motor name="m2" joint="elbow" ctrlrange="-5 5"/></actuator></mujoco>"""


def test_a_gripper_off_the_chain_is_left_to_the_engine(tmp_path: Path) -> None:
    """dm_control's manipulator: the fingers' coupling (a tendon equality on dofs off the
    chain) is not the chain's loop, and the grasp motor (tendon 0, while joint 0 is the
    shoulder) does not drive the shoulder."""
    p = tmp_path / "g.xml"
    p.write_text(GRIPPER)
    robot = from_mjcf(p, ee="tip", axes="xy", q0=[0.3, 1.2])
    assert robot.actuator_names() == ["m1", "m2"]
    assert robot.off_chain_equalities == [0] and robot.loops == []
    t_settle, _, _ = check_run(robot, ArmSettings(duration=20.0))
    res = simulate_arm(robot, ArmSettings(duration=1.5 * t_settle))
    assert res.status == "completed"
    assert np.linalg.norm(res.x[-1, :2]) < 0.02 * np.linalg.norm(res.x[0, :2])
    # an equality on a chain dof is still refused
    p2 = tmp_path / "g2.xml"
    p2.write_text(GRIPPER.replace('<tendon tendon1="couple"/>',
                                  '<joint joint1="elbow" joint2="finger1"/>'))
    from clfadapt.errors import ModelError

    with pytest.raises(ModelError, match="equality 0 is a joint constraint"):
        from_mjcf(p2, ee="tip", axes="xy", q0=[0.3, 1.2])


def test_a_joint_off_the_chain_at_its_limit_is_not_an_event(tmp_path: Path) -> None:
    """robosuite's Baxter: the other arm, whose motors this law does not drive, hangs onto
    its limits; only the controlled chain's joints make joint-limit events."""
    other = ('<body name="other" pos="0 0.5 0"><joint name="hang" axis="1 0 0" limited="true" '
             'range="-10 10"/><geom type="capsule" fromto="0 0 0 0 0.2 0" size="0.02" '
             'mass="1"/></body>')
    xml = GRIPPER.replace('gravity="0 0 0"', 'gravity="0 0 -9.81"').replace(
        "</worldbody>", other + "</worldbody>")
    p = tmp_path / "o.xml"
    p.write_text(xml)
    robot = from_mjcf(p, ee="tip", axes="xy", q0=[0.3, 1.2])
    res = simulate_arm(robot, ArmSettings(duration=0.5))
    assert res.status == "completed"
    import mujoco

    d = mujoco.MjData(robot.model)  # the other arm does reach its limit
    d.qpos[robot.model.jnt_qposadr[robot.model.joint("hang").id]] = -0.2
    mujoco.mj_forward(robot.model, d)
    assert d.nefc > 0 and robot.joint_limit_hits(d) == []
    assert not [e for e in res.meta["events"] if e[1] == "joint-limit"]


LIGHT_PLANAR = """<mujoco><option timestep="{dt}" gravity="0 0 0"/><worldbody>
<body name="a"><joint name="shoulder" axis="0 0 1" damping="0.01"/>
 <geom type="capsule" fromto="0 0 0 0.12 0 0" size="0.01" mass="0.02"/>
 <body name="b" pos="0.12 0 0"><joint name="wrist" axis="0 0 1" damping="0.01"/>
  <geom type="capsule" fromto="0 0 0 0.12 0 0" size="0.01" mass="0.02"/>
  <site name="tip" pos="0.12 0 0"/></body></body></worldbody>
<actuator><motor joint="shoulder" gear="0.05" ctrlrange="-1 1"/>
<motor joint="wrist" gear="0.05" ctrlrange="-1 1"/></actuator></mujoco>"""


def test_a_hidden_c_that_the_sampled_loop_cannot_hold_is_refused(tmp_path: Path) -> None:
    """dm_control's reacher: tens of grams of task inertia at dt = 20 ms; the paper's C1
    (up to 5.5 N s/m), applied explicitly before Chat has learnt it, makes the linearised
    sampled loop's step grow (spectral radius > 1): refused. At 2 ms it is below 1 and
    the run settles."""
    p = tmp_path / "r.xml"
    p.write_text(LIGHT_PLANAR.format(dt=0.02))
    robot = from_mjcf(p, ee="tip", axes="xy", q0=[0.3, 1.5])
    with pytest.raises(ConfigurationError, match=r"spectral radius 1\.\d+ > 1 at dt = 0\.02 s"):
        check_run(robot, ArmSettings(duration=20.0), strict=True)
    res = simulate_arm(robot, ArmSettings(duration=5.0))  # the warned run does fail
    e = np.linalg.norm(res.x[:, :2], axis=1)
    assert res.status != "completed" or e[-1] > 0.2 * e[0]
    p.write_text(LIGHT_PLANAR.format(dt=0.002))
    robot = from_mjcf(p, ee="tip", axes="xy", q0=[0.3, 1.5])
    assert check_run(robot, ArmSettings(duration=20.0)).warnings == ()
    res = simulate_arm(robot, ArmSettings(duration=10.0))  # (2% at about 6 s, C learnt)
    e = np.linalg.norm(res.x[:, :2], axis=1)
    assert res.status == "completed" and e[-1] < 0.02 * e[0]


def test_a_path_beyond_the_actuators_is_refused(tmp_path: Path) -> None:
    """The law's least-norm feedforward J_u (J_u^T J_u)^-1 (Lambda xdd_d + bias + C xdot_d)
    along the 3 cm circle at the start pose: computed here from the plant (the oracle), the
    run is refused where it exceeds the torque share and accepted below."""
    from clfadapt.sim.arm_loop import arm_c_true
    from clfadapt.sim.references import parse_reference

    p = tmp_path / "r.xml"
    p.write_text(LIGHT_PLANAR.format(dt=0.002))
    robot = from_mjcf(p, ee="tip", axes="xy", q0=[0.3, 1.5])
    ref = parse_reference("circle:0.03,0.5")
    robot.set_start(robot.data)
    st = robot.state(robot.data)
    A = st.J @ np.linalg.inv(st.J.T @ st.J)
    C = arm_c_true(2)
    need = 0.0
    for t in np.linspace(0.0, 20.0, 2001):
        _, _, vx, vy, ax, ay = ref.full(float(t))
        F = st.M @ np.array([ax, ay]) + st.bias + C @ np.array([vx, vy])
        need = max(need, float(np.max(np.abs(A @ F))))
    assert 0.1 < need < 1.0
    assert check_run(robot, ArmSettings(duration=20.0, reference=ref)).warnings == ()
    with pytest.raises(ConfigurationError, match=rf"asks \|u\| = {need:.3g} of motor"):
        check_run(robot, ArmSettings(duration=20.0, reference=ref, torque_share=0.9 * need),
                  strict=True)


def test_a_sweep_on_such_an_arm_is_warned_in_one_line(tmp_path: Path) -> None:
    """scripts/sweep.py checks the first case's settings as paper.py does, warns, runs (a
    1 kg wrist with 0.5 N m of frictionloss: under the default metric, auto, the
    acceleration metric's stall radius 12.8 mm is warned of; the input metric's settling
    warning is gone there)."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    xml = light_wrist(wrist_mass=1.0, fl=0.5).replace(
        "</mujoco>", f'<keyframe><key name="home" qpos="{" ".join(map(str, Q0))}"/>'
                     "</keyframe></mujoco>")
    p = tmp_path / "k.xml"
    p.write_text(xml)
    r = subprocess.run([sys.executable, str(root / "scripts" / "sweep.py"), "--model", str(p),
                        "--ee", "tip", "--n", "2", "--duration", "1", "--no-progress"],
                       capture_output=True, text=True, timeout=300, cwd=root)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "warning" in ln]
    assert lines and "dry friction can hold" in lines[0] and "Traceback" not in r.stderr
    assert not any("cannot settle" in ln for ln in lines)
    assert all(ln.startswith("sweep.py: warning: the first case: ") for ln in lines)
    assert "n = 2" in r.stdout
