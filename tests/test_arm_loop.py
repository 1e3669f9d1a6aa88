"""The closed loop on MJCF arms (:mod:`clfadapt.sim.arm_loop`): regulation and tracking on
every shipped and pip-available arm, Theorem 1 along the sampled trajectories, the scale
rules, faults, payload, sensors and the recording."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim.arm_loop import (
    ArmSettings,
    arm_c_true,
    clf_scale,
    gamma_rule,
    omega_rule,
    simulate_arm,
)
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.law_nd import paper_P


def _gym(name: str) -> Path:
    gym = pytest.importorskip("gymnasium")
    return Path(gym.__file__).parent / "envs" / "mujoco" / "assets" / name


def _err(res) -> np.ndarray:
    return np.linalg.norm(res.x[:, : res.meta["m"]], axis=1)


def _settle(res) -> float:
    e = _err(res)
    out = np.nonzero(e > 0.02 * e[0])[0]
    return 0.0 if out.size == 0 else float(res.t[min(out[-1] + 1, e.size - 1)])


@pytest.fixture(scope="module")
def arm7():
    return from_mjcf(ARM7_XML, ee="ee")


# arms: (path, ee, axes, q0); the gymnasium arms start off their stretched qpos0
ARMS = {
    "arm7": (ARM7_XML, "ee", "xyz", None),
    "reacher": ("reacher.xml", "fingertip", "xy", [0.3, 1.5]),
    "pusher": ("pusher_v5.xml", "tips_arm", "xyz", [0.3, 0.4, -0.5, -1.2, 0.3, -0.5, 0.2]),
}


def _robot(name: str):
    path, ee, axes, q0 = ARMS[name]
    if not os.path.isabs(str(path)):
        path = _gym(str(path))
    return from_mjcf(path, ee=ee, axes=axes, q0=q0)


@pytest.mark.parametrize("name", list(ARMS))
def test_regulation_settles_and_w_never_rises_without_dry_friction(name: str) -> None:
    """From the 5 cm offset: 2% settling within 20 s and, with the joints' frictionloss off
    (MuJoCo's dry friction is a soft constraint the sampled cover cannot bound exactly),
    W non-increasing on every step: Theorem 1 along the sampled trajectory."""
    robot = _robot(name)
    robot.model.dof_frictionloss[:] = 0.0
    res = simulate_arm(robot, ArmSettings(duration=20.0))
    assert res.status == "completed", res.message
    assert _settle(res) < 20.0
    dW = np.diff(res.W)
    assert dW.max() <= 1e-12 * res.W.max(), (dW.max(), res.W.max())


def test_regulation_with_friction_settles_fast_on_arm7(arm7) -> None:
    res = simulate_arm(arm7, ArmSettings(duration=4.0))
    assert res.status == "completed"
    assert _settle(res) < 1.0  # the time-scaled CLF: omega / 3 ~ 9 1/s on arm7
    assert _err(res)[-1] < 1e-4  # 0.1 mm


def test_circle_on_arm7_tracks_within_target(arm7) -> None:
    """A 3 cm circle at 0.5 Hz, gravity on: <= 0.3 mm RMS over the second half."""
    res = simulate_arm(arm7, ArmSettings(duration=8.0,
                                         reference=parse_reference("circle:0.03,0.5")))
    e = _err(res)
    half = res.t >= 4.0
    assert res.status == "completed"
    assert np.sqrt(np.mean(e[half] ** 2)) <= 0.3e-3
    # the reference lies in the horizontal plane through the start
    xr = res.extras["x_ref"]
    assert np.ptp(xr[:, 2]) == 0.0 and np.ptp(xr[:, 0]) > 0.05


def test_reacher_tracks_a_circle() -> None:
    robot = _robot("reacher")
    res = simulate_arm(robot, ArmSettings(duration=8.0,
                                          reference=parse_reference("circle:0.02,0.25")))
    e = _err(res)
    assert res.status == "completed"
    assert np.sqrt(np.mean(e[res.t >= 4.0] ** 2)) <= 2e-3


def test_without_null_space_posture_the_redundant_arm_drifts(arm7) -> None:
    """The posture is what holds a 7-DOF arm's null space: without it the joints drift
    (a test that the null-space allocation does something)."""
    a = simulate_arm(arm7, ArmSettings(duration=2.0))
    b = simulate_arm(arm7, ArmSettings(duration=2.0, posture=0.0))
    qa = np.abs(a.extras["qpos"][-1] - arm7.q_start).max()
    qb = np.abs(b.extras["qpos"][-1] - arm7.q_start).max()
    assert qb > 3 * qa


def test_roll_motor_off_is_survived_when_known(arm7) -> None:
    """Motor 7 (the flange roll, no gravity torque) off mid-circle, told: the remaining
    six motors track; not told, the least-norm command still uses it."""
    ref = parse_reference("circle:0.03,0.5")
    s = ArmSettings(duration=8.0, reference=ref, faults=parse_faults(["motor7:off@4"], 7),
                    fault_mode="known")
    res = simulate_arm(arm7, s)
    e = _err(res)
    assert res.status == "completed"
    assert np.sqrt(np.mean(e[res.t >= 5.0] ** 2)) <= 0.5e-3
    assert np.all(res.extras["force"][res.t >= 4.0, 6] == 0.0)  # it delivers nothing
    assert any(kind == "fault" and abs(t - 4.0) < 1e-9 for t, kind, _ in res.meta["events"])


def test_stuck_motor_delivers_its_last_command(arm7) -> None:
    s = ArmSettings(duration=1.0, faults=parse_faults(["motor2:stuck@0.5"], 7),
                    fault_mode="known")
    res = simulate_arm(arm7, s)
    i = int(np.searchsorted(res.t, 0.5))
    f = res.extras["force"][:, 1]
    assert np.all(f[i:] == f[i])
    assert f[i] == pytest.approx(arm7.force_range[1] * res.tau[i - 1, 1], rel=1e-12)


def test_whole_robot_on_arm7(arm7) -> None:
    """Encoders of 2^16 counts, 20% model error, a 0.5 kg payload and motor 1 off
    mid-circle (told): <= 1 mm RMS after the fault."""
    s = ArmSettings(duration=8.0, reference=parse_reference("circle:0.03,0.5"),
                    encoder=(2 ** 16, 0.005), model_error=0.2, payload=(0.5, 0.0),
                    faults=parse_faults(["motor1:off@4"], 7), fault_mode="known")
    res = simulate_arm(arm7, s)
    e = _err(res)
    assert res.status == "completed"
    assert np.sqrt(np.mean(e[res.t >= 4.5] ** 2)) <= 1e-3
    kinds = [k for _, k, _ in res.meta["events"]]
    assert kinds[:2] == ["payload", "fault"]


def test_payload_is_felt_by_the_plant_only(arm7) -> None:
    """A payload the controller does not know pulls the end effector down at first."""
    a = simulate_arm(arm7, ArmSettings(duration=0.3, target_offset=(0, 0, 0)))
    b = simulate_arm(arm7, ArmSettings(duration=0.3, target_offset=(0, 0, 0),
                                       payload=(2.0, 0.1)))
    i = int(np.searchsorted(b.t, 0.1))
    np.testing.assert_array_equal(a.x[:i], b.x[:i])
    assert b.x[-1, 2] < a.x[-1, 2] - 1e-5  # z: down


def test_encoder_quantises_what_the_controller_sees(arm7) -> None:
    """A coarse encoder (256 counts) makes the measured start error the quantised pose's;
    the logged x is the true error, the same in both runs at t = 0."""
    a = simulate_arm(arm7, ArmSettings(duration=0.01))
    b = simulate_arm(arm7, ArmSettings(duration=0.01, encoder=(256, 0.005)))
    np.testing.assert_array_equal(a.x[0], b.x[0])
    np.testing.assert_array_equal(a.extras["x_meas"][0], a.x[0])
    xm = b.extras["x_meas"][0]
    assert not np.allclose(xm, b.x[0])
    np.testing.assert_allclose(xm[:3], b.x[0, :3], atol=0.05)
    # the quantised pose, through the kinematics, by hand
    import mujoco
    d = mujoco.MjData(arm7.model)
    res = 2 * np.pi / 256
    d.qpos[arm7.qpos_adr] = np.round(arm7.q_start / res) * res
    mujoco.mj_kinematics(arm7.model, d)
    target = arm7.ee_point(d)  # the quantised EE point
    np.testing.assert_allclose(xm[:3], target - (b.extras["x_ref"][0]), atol=1e-12)


def test_joint_limit_reached_is_an_event(tmp_path: Path) -> None:
    """A joint limit inside the motion is reported once, with its time."""
    xml = ARM7_XML.parent.joinpath("arm7.xml").read_text()
    assert 'range="-3.0718 -0.0698"' in xml
    p = tmp_path / "arm7_limited.xml"
    p.write_text(xml.replace('range="-3.0718 -0.0698"', 'range="-1.62 -1.45"'))
    robot = from_mjcf(p, ee="ee")
    res = simulate_arm(robot, ArmSettings(duration=1.0, target_offset=(0.05, 0, -0.1)))
    hits = [(t, txt) for t, kind, txt in res.meta["events"] if kind == "joint-limit"]
    assert hits and "joint4" in hits[0][1]
    assert len(hits) == len({txt for _, txt in hits})


def test_runaway_stops_cleanly_with_its_time(arm7) -> None:
    """Motor 4 (the elbow, under gravity) off: the arm falls; the run stops with the time."""
    s = ArmSettings(duration=3.0, faults=parse_faults(["motor4:off@0.2"], 7),
                    fault_mode="known")
    res = simulate_arm(arm7, s)
    assert res.status == "diverged" and "runaway" in res.message and "t = " in res.message
    assert res.t[-1] < 3.0


# ----- the scale rules ------------------------------------------------------------------
def test_clf_scale_keeps_the_velocity_step_contractive() -> None:
    """2 sigma P0_22 dt lambda_max(G) = kappa."""
    G = np.diag([4.0, 1.0, 0.25])
    s = clf_scale(G, 0.002, 0.5)
    assert 2 * s * 3.0 * 0.002 * 4.0 == pytest.approx(0.5)
    w = omega_rule(G, 0.002, 0.5)
    assert w == pytest.approx(0.3 * 0.5 * (0.25 / 4.0) / 0.002)


def test_gamma_rule_is_scale_free() -> None:
    Ju = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 3.0], [1.0, 0.0, 1.0], [2.0, 1.0, 1.0]])
    a = gamma_rule(Ju, 0.1)
    b = gamma_rule(1000.0 * Ju, 100.0)  # force x1000 per unit, speed x1000
    np.testing.assert_allclose(a, b)


def test_time_scaled_P_is_a_clf_for_every_omega() -> None:
    for w in (0.1, 1.0, 7.0, 300.0):
        P = paper_P(3, w)
        assert np.linalg.eigvalsh(P).min() > 0
    np.testing.assert_array_equal(paper_P(2, 1.0), np.kron([[2, 1], [1, 3]], np.eye(2)))


def test_c_true_of_the_cases() -> None:
    np.testing.assert_array_equal(arm_c_true(2, "C2"), [[5, 10], [15, 20]])
    assert arm_c_true(3, "C1")[2, 2] == 2.5
    with pytest.raises(ConfigurationError, match="unknown case"):
        arm_c_true(3, "C3")


def test_bad_settings_are_refused(arm7) -> None:
    with pytest.raises(ConfigurationError, match="target offset needs 3"):
        simulate_arm(arm7, ArmSettings(duration=0.1, target_offset=(0.1, 0.0)))
    with pytest.raises(ConfigurationError, match="no motor 9"):
        simulate_arm(arm7, ArmSettings(duration=0.1, faults=parse_faults(["motor9:off@0"], 9)))
    with pytest.raises(ConfigurationError, match="torque share"):
        simulate_arm(arm7, ArmSettings(duration=0.1, torque_share=1.5))


# ----- 3-D references --------------------------------------------------------------------
def test_tilted_circle_lies_in_its_plane_and_starts_at_rest() -> None:
    from clfadapt.sim.references_3d import parse_reference_nd
    ref = parse_reference_nd("circle3:0.03,0.5,60", 3)
    x0, v0, a0 = ref.full_nd(0.0)
    assert np.all(x0 == 0) and np.all(v0 == 0) and np.all(a0 == 0)
    n = np.array([0.0, -np.sin(np.radians(60)), np.cos(np.radians(60))])  # the plane's normal
    h = 1e-6
    for t in np.linspace(0.1, 5.0, 23):
        x, v, a = ref.full_nd(t)
        assert abs(x @ n) < 1e-15 and abs(v @ n) < 1e-15
        xp, vp, _ = ref.full_nd(t + h)
        xm, vm, _ = ref.full_nd(t - h)
        np.testing.assert_allclose((xp - xm) / (2 * h), v, atol=1e-8)
        np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=1e-6)
    # TILT = 0 is the planar circle
    c2 = parse_reference("circle:0.03,0.5")
    x, v, a = parse_reference_nd("circle3:0.03,0.5,0", 3).full_nd(1.7)
    np.testing.assert_allclose(x[:2], c2.full(1.7)[:2], atol=1e-15)


def test_minjerk3_moves_by_its_offset_and_refusals() -> None:
    from clfadapt.sim.references_3d import parse_reference_nd
    ref = parse_reference_nd("minjerk3:0.05,-0.05,0.1,1", 3)
    x, v, a = ref.full_nd(1.0)
    np.testing.assert_allclose(x, [0.05, -0.05, 0.1])
    assert np.all(v == 0) and np.all(a == 0)
    h = 1e-6
    ref = parse_reference_nd("minjerk3:0.05,-0.05,0.1,0.5", 3)  # T != 1: its time scale
    for t in (0.1, 0.25, 0.4):
        xp, vp, _ = ref.full_nd(t + h)
        xm, vm, _ = ref.full_nd(t - h)
        _, v, a = ref.full_nd(t)
        np.testing.assert_allclose((xp - xm) / (2 * h), v, atol=1e-8)
        np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=1e-6)
    with pytest.raises(ConfigurationError, match="needs --axes xyz"):
        parse_reference_nd("circle3:0.03,0.5,60", 2)
    with pytest.raises(ConfigurationError, match="expected minjerk3:DX,DY,DZ,T"):
        parse_reference_nd("minjerk3:1,2,3", 3)
    with pytest.raises(ConfigurationError, match="at least 1 ms"):
        parse_reference_nd("minjerk3:0.01,0,0,1e-300", 3)
    with pytest.raises(ConfigurationError, match="on a 3-D task also"):
        parse_reference_nd("spiral:1", 3)


def test_arm7_tracks_a_tilted_circle(arm7) -> None:
    from clfadapt.sim.references_3d import parse_reference_nd
    res = simulate_arm(arm7, ArmSettings(duration=6.0,
                                         reference=parse_reference_nd("circle3:0.03,0.5,60", 3)))
    e = _err(res)
    assert res.status == "completed"
    assert np.sqrt(np.mean(e[res.t >= 3.0] ** 2)) <= 0.3e-3
    assert np.ptp(res.extras["x_ref"][:, 2]) > 0.04  # it does leave the horizontal plane


def test_the_null_space_returns_to_the_posture_on_a_periodic_path(arm7) -> None:
    """On the circle the task is periodic; the null-space posture pulls the self-motion back,
    so the joints are periodic too (without the pull-back they drift by ~0.15 rad in 6 s)."""
    res = simulate_arm(arm7, ArmSettings(duration=10.0,
                                         reference=parse_reference("circle:0.03,0.5")))
    q, t = res.extras["qpos"], res.t
    i4, i10 = np.searchsorted(t, 4.0), np.searchsorted(t, 10.0)
    assert np.abs(q[i10] - q[i4]).max() < 0.01


def test_a_dead_motor_not_told_is_still_commanded_and_delivers_nothing(arm7) -> None:
    s = ArmSettings(duration=1.0, faults=parse_faults(["motor7:off@0.5"], 7), fault_mode="none")
    res = simulate_arm(arm7, s)
    i = int(np.searchsorted(res.t, 0.5))
    assert np.abs(res.tau[i:, 6]).max() > 0.0  # the law still uses it
    assert np.all(res.extras["force"][i:, 6] == 0.0)


def test_the_estimator_on_the_whole_robot(arm7) -> None:
    """Encoders, 20% model error and a payload: the filter's d^ in the feedforward lowers
    the tracking error (0.48 -> 0.38 mm measured), and its estimate follows the truth."""
    base = dict(duration=8.0, reference=parse_reference("circle:0.03,0.5"),
                encoder=(2 ** 16, 0.005), model_error=0.2, payload=(0.5, 0.0))
    a = simulate_arm(arm7, ArmSettings(**base))
    b = simulate_arm(arm7, ArmSettings(**base, estimator=True))
    h = a.t >= 4.0
    ra = np.sqrt(np.mean(_err(a)[h] ** 2))
    rb = np.sqrt(np.mean(_err(b)[h] ** 2))
    assert b.status == "completed" and rb < ra and rb <= 1e-3
    est = b.extras["x_est"]
    # within about two encoder counts at the tool (2 pi / 65536 rad x ~0.6 m = 0.06 mm)
    assert np.abs(est[h, :3] - b.x[h, :3]).max() < 1.5e-4
    assert "kalman (p measured" in b.meta["estimator"]


def test_the_estimator_needs_a_sensor(arm7) -> None:
    with pytest.raises(ConfigurationError, match="needs a sensor"):
        simulate_arm(arm7, ArmSettings(duration=0.1, estimator=True))


@pytest.mark.parametrize("name", ["arm7 regulation", "arm7 circle 3 cm, 0.5 Hz",
                                  "arm7 whole robot through the estimator"])
def test_the_own_robot_page_holds_what_the_table_measures(name: str) -> None:
    """docs/own-robot.md's table rows (all but the speed column) are what
    scripts/arm_table.py measures, on the mujoco the page names; on another one (CI's
    oldest pins differ in the third digit of the dry-friction rows) its targets hold."""
    import re

    import mujoco

    from clfadapt.experiments.arm_table import arm_cases, measure, render

    PAGE = Path(__file__).resolve().parents[1] / "docs" / "own-robot.md"
    case = next(c for c in arm_cases() if c.name == name)
    r = measure(case)
    text = PAGE.read_text()
    made_with = re.search(r"Measured here.*?\(mujoco ([0-9.]+)", text, re.S).group(1)
    if mujoco.__version__ == made_with:  # the versions the page says: to the digit
        row = render([r]).splitlines()[2]
        page = next(ln for ln in text.splitlines() if ln.startswith(f"| {name} |"))
        assert row.rsplit("|", 2)[0] == page.rsplit("|", 2)[0]
    else:  # other versions (the oldest pins): the page's targets still hold
        assert r["status"] == "completed"
        if r["faulted"]:  # found within 100 ms, <= 1 mm RMS after
            assert r["found_ms"] is not None and r["found_ms"] <= 100.0
            assert r["rms_mm"] <= 1.0
        elif r["tracking"]:
            assert r["rms_mm"] <= 0.3
        else:
            assert r["settle_s"] < 20.0 and r["final_mm"] < 0.1
