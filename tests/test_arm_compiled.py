"""The compiled arm step (:mod:`clfadapt.sim.arm_compiled`) against the Python arm loop, the
readable reference (:func:`clfadapt.sim.arm_loop.simulate_arm` with ``compiled=False``).

**Why a tolerance, not the same bits.** The kernel factors and solves with its own Cholesky,
Householder and Jacobi steps; numpy calls LAPACK (an LU inverse, gesv, gesdd, geqrf), which
orders its sums otherwise and cannot be reproduced cheaply. The two loops therefore differ
by rounding (1e-16 relative) at each step. Where the engine is smooth that stays at rounding
over 1 s: the trajectory (joint positions, bodies, end effector) agrees to ``RTOL = 1e-12``
relative (the largest difference over the largest value), the law's quantities (the error
X = x - x_d, the command, Chat, V, W, a, beta, cond) to ``RTOL_LAW = 1e-9``: they are
differences of nearly equal numbers (a 0.1 mm error of a 0.5 m pose: 1e-4 of the pose's
scale), and the law's solves and Sontag's p amplify rounding by about cond(J_u)^2, so the
arms compared here have cond(J_u) <= 20 (a random 3-dof arm at cond 100 differs by 1e-10 in
a). MuJoCo's dry friction (``frictionloss``) is a
constraint whose solver stops at its tolerance (1e-8 on arm7): at a stick-slip transition it
turns a rounding difference into one of that size (on arm7 at 0.65 s, from 1e-14 to 1e-7
rad). The runs that compare to RTOL therefore either have no dry friction (``_frictionless``)
or stop before the first transition (0.5 s on the shipped arm7).

The kernel is built here (``compiled="wait"``), into the user's cache folder, once.
"""

from __future__ import annotations

import os
import types
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.robots.base import MODELS_DIR
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_fault
from clfadapt.sim.references import parse_reference
from clfadapt.sim.references_3d import parse_reference_nd
from clfadapt.taskspace.fault_detect_nd import FIT_TOL, ISOLATE_MARGIN, ArmDetector
from tests.test_mjcf import random_arm, well_posed

RTOL = 1e-12
RTOL_LAW = 1e-9
FIELDS = ("x", "tau", "c_hat", "V", "W", "a", "beta")  # RTOL_LAW
EXTRAS = ("force", "cond", "x_meas")  # RTOL_LAW
PATH = ("ee", "x_ref", "qpos", "body_pos", "body_quat", "x_ref3")  # RTOL


def _gym(name: str) -> Path:
    import gymnasium as gym

    return Path(gym.__file__).parent / "envs" / "mujoco" / "assets" / name


def _frictionless(robot: Any) -> Any:
    robot.model.dof_frictionloss[:] = 0.0
    return robot


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(float(np.max(np.abs(a))), 1e-300) if a.size else 1.0
    return float(np.max(np.abs(a - b))) / scale if a.size else 0.0


def _both(robot: Any, s: ArmSettings, **kw: Any) -> tuple[Any, Any]:
    py = simulate_arm(robot, s, **kw)
    cc = simulate_arm(robot, s, compiled="wait", **kw)
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert "loop" not in py.meta
    return py, cc


def assert_same_run(py: Any, cc: Any) -> None:
    """The same samples, status, message and events; the trajectory within RTOL, the law's
    quantities within RTOL_LAW."""
    assert (py.status, py.message) == (cc.status, cc.message)
    assert py.t.shape == cc.t.shape
    assert np.array_equal(py.t, cc.t)
    assert np.array_equal(py.saturated, cc.saturated)
    assert py.meta["events"] == cc.meta["events"]
    for f in FIELDS:
        assert _rel(getattr(py, f), getattr(cc, f)) <= RTOL_LAW, f
    for f in EXTRAS:
        assert _rel(py.extras[f], cc.extras[f]) <= RTOL_LAW, f
    for f in PATH:
        assert _rel(py.extras[f], cc.extras[f]) <= RTOL, f


def test_arm7_regulation_equals_the_python_loop(arm7_smooth: Any) -> None:
    """Gravity, the posture, the actuators' limit at half their range (it saturates at the
    start), no dry friction: 1 s, within RTOL."""
    py, cc = _both(arm7_smooth, ArmSettings(duration=1.0, torque_share=0.5))
    assert py.saturated.any()  # the limit's branch is taken
    assert_same_run(py, cc)


def test_arm7_with_dry_friction_equals_it_before_the_first_stick_slip(arm7: Any) -> None:
    """The shipped arm7 (frictionloss on every joint, the law's friction cover): 0.5 s."""
    py, cc = _both(arm7, ArmSettings(duration=0.5))
    assert_same_run(py, cc)


def test_arm7_tracking_a_tilted_circle(arm7_smooth: Any) -> None:
    ref = parse_reference_nd("circle3:0.03,0.5,60", 3)
    py, cc = _both(arm7_smooth, ArmSettings(duration=1.0, reference=ref))
    assert np.ptp(py.extras["x_ref"][:, 2]) > 0.0
    assert_same_run(py, cc)


def test_arm7_tracking_a_planar_circle_paper_robust_term_and_guard(arm7_smooth: Any) -> None:
    """The Gamma-weighted projection binds (B = 0.5; with B = 0.05 the sampled map on the
    sphere amplifies rounding: tests/test_arm_compiled_guards.py's docstring)."""
    s = ArmSettings(duration=1.0, reference=parse_reference("circle:0.03,0.5"),
                    robust="paper", chat_bound=0.5, case="C2")
    py, cc = _both(arm7_smooth, s)
    assert np.max(np.linalg.norm(py.c_hat.reshape(len(py.t), -1), axis=1)) >= 0.5 * (1 - 1e-9)
    assert_same_run(py, cc)


def test_arm7_without_posture_meets_its_joint_limits_as_events(arm7_smooth: Any) -> None:
    """No posture: the null space drifts into two joint limits; the kernel hands those
    samples to Python, which words the events at the same times."""
    py, cc = _both(arm7_smooth, ArmSettings(duration=1.0, posture=0.0, robust="none",
                                            friction_cover=False, torque_limit=False))
    kinds = [e[1] for e in py.meta["events"]]
    assert len(kinds) >= 2 and set(kinds) == {"joint-limit"}
    assert_same_run(py, cc)


def test_a_runaway_stops_at_the_same_sample_with_the_same_message(arm7_smooth: Any) -> None:
    py, cc = _both(arm7_smooth, ArmSettings(duration=1.0, stop_error=0.049))
    assert py.status == "diverged" and "runaway" in py.message
    assert_same_run(py, cc)


def test_progress_is_reported_at_the_same_times(arm7_smooth: Any) -> None:
    seen: dict[str, list[float]] = {"py": [], "cc": []}
    s = ArmSettings(duration=5.0)
    simulate_arm(arm7_smooth, s, progress=seen["py"].append)
    simulate_arm(arm7_smooth, s, progress=seen["cc"].append, compiled="wait")
    assert seen["py"] == seen["cc"] and len(seen["py"]) >= 2


def _cond_cap(py: Any) -> float:
    """The largest cond(J_u) a compared random run may pass: 20, and 80 where the default
    (``feedback_metric`` auto) took the acceleration metric (cond(G) > 16 at the start: the
    5-dof seed 2, cond(G) 4274, and the 6-dof seed 5, 480); that metric's path crosses
    poses up to cond(J_u) 72.1 and 45.6 (measured), its rows still within RTOL / RTOL_LAW
    of the Python loop's (x within 1.8e-13 there)."""
    auto = py.meta["metric_auto"]
    assert (auto["chose"] == "acceleration") == (auto["cond_G"] > auto["cap"])
    return 80.0 if auto["chose"] == "acceleration" else 20.0


@pytest.mark.parametrize(("n", "axes", "seed"), [(3, "xyz", 11), (5, "xyz", 2), (6, "xyz", 5),
                                                  (4, "xy", 3)])
def test_random_serial_arms(tmp_path: Path, n: int, axes: str, seed: int) -> None:
    """Random hinge/slide chains (joint damping: Euler's implicit damping in M_q)."""
    rng = np.random.default_rng(seed)
    p = tmp_path / "arm.xml"
    p.write_text(random_arm(rng, n))
    robot = well_posed(p, rng, n, axes)
    py, cc = _both(robot, ArmSettings(duration=1.0))
    assert py.extras["cond"].max() <= _cond_cap(py)
    assert_same_run(py, cc)


@pytest.mark.parametrize("seed", [8, 9])
def test_random_arm_under_implicitfast_with_position_servos(tmp_path: Path, seed: int) -> None:
    """Position servos (their bias -kp q - kv qd undone in ctrl; kv implicit in M_q); seed 9
    runs away (the same sample, the same message)."""
    rng = np.random.default_rng(seed)
    p = tmp_path / "arm.xml"
    p.write_text(random_arm(rng, 4, integrator="implicitfast", actuator="position",
                            act_extra='kp="30" kv="2"', ctrlrange="-3 3"))
    robot = well_posed(p, rng, 4, "xyz")
    assert np.any(robot._kv != 0.0)
    py, cc = _both(robot, ArmSettings(duration=1.0))
    assert (py.status == "completed") == (seed == 8), py.message
    assert_same_run(py, cc)


def test_gymnasium_reacher_reads_its_own_data(tmp_path: Path) -> None:
    """reacher.xml (its RK4 falls back: the next test) under Euler: the target's two slide
    joints are not the mechanism's, so the controller reads its own MjData (the q, qd copied
    in, its forward run there)."""
    p = tmp_path / "reacher.xml"
    p.write_text(_gym("reacher.xml").read_text().replace('integrator="RK4"',
                                                          'integrator="Euler"'))
    robot = from_mjcf(p, ee="fingertip", axes="xy", q0=[0.3, 1.5])
    assert robot.model.nq > len(robot.qpos_adr)
    py, cc = _both(robot, ArmSettings(duration=1.0,
                                      reference=parse_reference("circle:0.02,0.25")))
    assert_same_run(py, cc)


def test_shipped_reacher_runs_compiled_under_its_rk4() -> None:
    """reacher.xml as shipped (RK4: the kernel's engine slots are mj_forward and mj_step, the
    loop's calls; tests/test_arm_compiled_breadth.py compares RK4 runs)."""
    robot = from_mjcf(_gym("reacher.xml"), ee="fingertip", axes="xy", q0=[0.3, 1.5])
    py, cc = _both(robot, ArmSettings(duration=0.3))
    assert_same_run(py, cc)


@pytest.mark.parametrize("estimator", [False, True])
def test_each_unsupported_setting_falls_back_and_says_why(
        estimator: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """A setting the kernel does not take falls back, with or without the estimator, and the
    loop row says why. Since round 40 (the probe's payload bound and a closed chain's
    allowance compiled) no setting the arm loop accepts is refused by ``unsupported`` (its
    checks are a peer outside the loop's list and a joint refused at load), so the refusal
    is stood in for here: the probe beside a payload under its bound, named as it was."""
    robot = _frictionless(from_mjcf(ARM7_XML, ee="ee"))
    s = ArmSettings(duration=0.02, fault_mode="detect", detect_probe=(0.05, 10.0),
                    payload=(0.5, 0.0), detect_payload=0.5, estimator=estimator,
                    noise=(1e-5, 1e-3) if estimator else (0.0, 0.0),
                    reference=parse_reference("circle:0.02,0.5"))
    assert arm_compiled.unsupported(robot, s) is None
    words = "the detector's probe's leak allowance (--detect-probe with --detect-payload)"
    real = arm_compiled.unsupported
    monkeypatch.setattr(arm_compiled, "unsupported",
                        lambda r, st: real(r, st) or words)
    res = simulate_arm(robot, s, compiled="wait")
    assert res.meta["loop"] == f"python (compiled step does not take {words} yet)"
    ref = simulate_arm(robot, s)
    assert np.array_equal(res.x, ref.x)  # it is the Python loop


def _faults(*specs: str, k: int = 7) -> tuple[Any, ...]:
    return tuple(parse_fault(f, k) for f in specs)


def assert_same_faulted_run(py: Any, cc: Any) -> None:
    """:func:`assert_same_run` and the faults' meta (their specs, the mode)."""
    assert_same_run(py, cc)
    for key in ("faults", "fault_mode"):
        assert py.meta[key] == cc.meta[key], key


@pytest.mark.parametrize(("specs", "mode"), [
    (("motor2:off@0.3",), "known"),
    (("motor2:off@0.3",), "none"),
    (("motor5:stuck@0.3",), "known"),
    (("motor3:stuck@0.3",), "none"),
    (("motor4:gain=0.4@0.3",), "known"),
    (("motor6:gain=0.3@0.2",), "none"),
    (("motor6:gain=0.5@0.2", "motor5:stuck@0.5", "motor1:off@0.5"), "known"),
])
def test_arm7_motor_faults_equal_the_python_loop(arm7_smooth: Any, specs: tuple[str, ...],
                                                 mode: str) -> None:
    """Motor faults, the controller not told (``none``: only what the motors give changes)
    or told at their time (``known``: the law allocates over the healthy motors, a stuck
    torque cancelled, the posture in the healthy motors' null space): 1 s, within RTOL; the
    fault events the loop's (a stuck motor's held command in its words)."""
    py, cc = _both(arm7_smooth, ArmSettings(duration=1.0, faults=_faults(*specs),
                                            fault_mode=mode))
    faults = [e for e in py.meta["events"] if e[1] == "fault"]
    assert len(faults) == len(specs)
    for f, e in zip(sorted(_faults(*specs), key=lambda f: (f.t, f.motor)), faults,
                    strict=True):  # in the loop's order, at their sample
        assert e[2].startswith(f"motor{f.motor} (") and f.kind.value in e[2], e
        assert abs(e[0] - f.t) < 1e-9
    for spec in specs:  # the faulted motor's force is what it gave: 0 for off
        if ":off@" in spec:
            j, t_f = int(spec[5:spec.index(":")]) - 1, float(spec.split("@")[1])
            after = py.t >= t_f - 1e-12
            assert np.all(py.extras["force"][after, j] == 0.0)
            assert np.all(cc.extras["force"][after, j] == 0.0)
            assert np.any(py.tau[after, j] != 0.0) == (mode == "none")
    assert_same_faulted_run(py, cc)


def test_arm7_a_fault_at_the_start_and_one_beyond_the_run(arm7_smooth: Any) -> None:
    """A stuck motor at t = 0 holds the command before the first (0); a fault past the run's
    end never comes: no event, the healthy run's rows."""
    py, cc = _both(arm7_smooth, ArmSettings(duration=0.5, faults=_faults("motor3:stuck@0"),
                                            fault_mode="known"))
    assert py.meta["events"][0] == (0.0, "fault", "motor3 (motor3) stuck at u = 0")
    assert_same_faulted_run(py, cc)
    s = ArmSettings(duration=0.5, faults=_faults("motor2:off@5", "motor4:gain=0.5@0.5001"))
    py, cc = _both(arm7_smooth, s)
    assert not [e for e in py.meta["events"] if e[1] == "fault"]
    assert cc.meta["faults"] == ["motor4:gain=0.5@0.5001", "motor2:off@5"]  # by time
    assert_same_faulted_run(py, cc)
    healthy = simulate_arm(arm7_smooth, ArmSettings(duration=0.5), compiled="wait")
    assert np.array_equal(healthy.extras["qpos"], cc.extras["qpos"])


@pytest.mark.parametrize(("n", "axes", "seed", "specs", "mode"), [
    (4, "xy", 3, ("motor3:off@0.3",), "known"),
    (4, "xy", 3, ("motor1:off@0.3",), "none"),
    (4, "xy", 3, ("motor2:stuck@0.3",), "known"),
    (4, "xy", 3, ("motor4:stuck@0.3",), "none"),
    (4, "xy", 3, ("motor1:gain=0.4@0.3",), "known"),
    (4, "xy", 3, ("motor2:gain=0.4@0.3",), "none"),
    (5, "xyz", 2, ("motor3:stuck@0.3",), "known"),
    (6, "xyz", 5, ("motor4:gain=0.5@0.3", "motor6:gain=0.7@0.3"), "known"),
])
def test_random_serial_arm_motor_faults(tmp_path: Path, n: int, axes: str, seed: int,
                                        specs: tuple[str, ...], mode: str) -> None:
    """Random chains, one motor more than the task needs (4 dofs in xy) or more: a fault
    leaves the task drivable. (A faulted loop can be unstable, its rounding then grows: on
    the 5-dof arm a motor off and told of runs away; those are not compared here.)"""
    rng = np.random.default_rng(seed)
    p = tmp_path / "arm.xml"
    p.write_text(random_arm(rng, n))
    robot = well_posed(p, rng, n, axes)
    py, cc = _both(robot, ArmSettings(duration=1.0, faults=_faults(*specs, k=n),
                                      fault_mode=mode))
    assert py.status == "completed" and py.extras["cond"].max() <= _cond_cap(py)
    assert len([e for e in py.meta["events"] if e[1] == "fault"]) == len(specs)
    assert_same_faulted_run(py, cc)


PAYLOAD_EVENT = "0.5 kg attached at the end effector"


def assert_same_modelled_run(py: Any, cc: Any) -> None:
    """:func:`assert_same_faulted_run` and the plant's and the controller's models' meta."""
    assert_same_faulted_run(py, cc)
    for key in ("payload", "model_error"):
        assert py.meta[key] == cc.meta[key], key


@pytest.mark.parametrize("seed", [4, 7])
def test_arm7_controller_model_error_equals_the_python_loop(arm7_smooth: Any,
                                                            seed: int) -> None:
    """Every mass and inertia of the controller's own model off by up to 20% (drawn with the
    seed): the kernel's readout works on that model and its data, the plant on the file's;
    1 s, within RTOL; the error changes the run."""
    s = ArmSettings(duration=1.0, model_error=0.2, seed=seed)
    py, cc = _both(arm7_smooth, s)
    assert_same_modelled_run(py, cc)
    exact = simulate_arm(arm7_smooth, ArmSettings(duration=1.0, seed=seed), compiled="wait")
    assert _rel(exact.tau, cc.tau) > 1e-3  # the controller's model is not the plant's


def test_random_serial_arm_controller_model_error(tmp_path: Path) -> None:
    """A random 4-dof chain in xy (joint damping), 20% model error: 1 s, within RTOL."""
    rng = np.random.default_rng(3)
    p = tmp_path / "arm.xml"
    p.write_text(random_arm(rng, 4))
    robot = well_posed(p, rng, 4, "xy")
    py, cc = _both(robot, ArmSettings(duration=1.0, model_error=0.2, seed=1))
    assert py.status == "completed" and py.extras["cond"].max() <= _cond_cap(py)
    assert_same_modelled_run(py, cc)


@pytest.mark.parametrize("t_on", [0.3, 0.0])
def test_arm7_payload_equals_the_python_loop(arm7_smooth: Any, t_on: float) -> None:
    """0.5 kg at the end effector from t_on on, unknown to the controller: the kernel hands
    that sample to Python, which attaches it to the plant's model (the loop's own
    ``_attach_payload``, before the sample's mj_step1) and words its event; 1 s, within
    RTOL; the run is the payload-free one's before t_on and differs after it."""
    py, cc = _both(arm7_smooth, ArmSettings(duration=1.0, payload=(0.5, t_on)))
    assert py.meta["events"] == [(t_on, "payload", PAYLOAD_EVENT)]
    assert_same_modelled_run(py, cc)
    free = simulate_arm(arm7_smooth, ArmSettings(duration=1.0), compiled="wait")
    before, after = cc.t < t_on - 1e-12, cc.t >= t_on - 1e-12
    assert _rel(free.extras["qpos"][before], cc.extras["qpos"][before]) <= RTOL
    assert _rel(free.tau[after], cc.tau[after]) > 1e-3  # the payload is felt


def test_arm7_a_payload_beyond_the_run_never_comes(arm7_smooth: Any) -> None:
    """A payload due after the run's end: no event, the payload-free run's rows."""
    py, cc = _both(arm7_smooth, ArmSettings(duration=1.0, payload=(0.5, 1.5)))
    assert py.meta["events"] == []
    assert_same_modelled_run(py, cc)
    free = simulate_arm(arm7_smooth, ArmSettings(duration=1.0), compiled="wait")
    assert np.array_equal(free.extras["qpos"], cc.extras["qpos"])


def test_arm7_payload_model_error_and_a_known_fault_together(arm7_smooth: Any) -> None:
    """A 20% model error, 0.5 kg at 0.3 s and motor2 off at 0.3 s, told (``known``): the
    fault's event, then the payload's, in the same sample, as the loop words them; then a
    joint limit; 1 s, within RTOL."""
    s = ArmSettings(duration=1.0, payload=(0.5, 0.3), model_error=0.2, seed=4,
                    faults=_faults("motor2:off@0.3"), fault_mode="known")
    py, cc = _both(arm7_smooth, s)
    ev = py.meta["events"]
    assert ev[:2] == [(0.3, "fault", "motor2 (motor2) off"), (0.3, "payload", PAYLOAD_EVENT)]
    assert_same_modelled_run(py, cc)


def test_arm7_payload_with_dry_friction(arm7: Any) -> None:
    """The shipped arm7 (dry friction), 0.5 kg at 0.2 s and a 10% model error: 0.5 s."""
    s = ArmSettings(duration=0.5, payload=(0.5, 0.2), model_error=0.1, seed=2)
    py, cc = _both(arm7, s)
    assert [e[1] for e in py.meta["events"]] == ["payload"]
    assert_same_modelled_run(py, cc)


@pytest.mark.parametrize(("noise", "encoder"), [((2e-5, 2e-3), (0, None)),
                                               ((0.0, 0.0), (65536, 0.005)),
                                               ((1e-5, 0.0), (4096, None)),
                                               ((0.0, 1e-3), (0, None))])
def test_sensor_noise_and_encoders(arm7_smooth: Any, noise: Any, encoder: Any) -> None:
    """The sensors: Gaussian noise on the positions and/or velocities (the loop's own draws,
    made before the run), encoders' quantised positions with or without their filtered
    velocity; the controller then reads its own MjData. A circle, 1 s."""
    s = ArmSettings(duration=1.0, noise=noise, encoder=encoder, seed=3,
                    reference=parse_reference("circle:0.03,0.5"))
    py, cc = _both(arm7_smooth, s)
    assert not np.array_equal(py.x, py.extras["x_meas"])  # the sensors do something
    assert_same_run(py, cc)


def test_sensor_noise_with_dry_friction_and_a_stop(arm7: Any) -> None:
    """The shipped arm7 with noisy sensors and encoders, 0.5 s; then a runaway stop."""
    s = ArmSettings(duration=0.5, noise=(1e-5, 1e-3), encoder=(16384, 0.004), seed=5)
    assert_same_run(*_both(arm7, s))
    s = ArmSettings(duration=0.5, noise=(1e-5, 1e-3), seed=5, stop_error=0.0495)
    py, cc = _both(arm7, s)
    assert "runaway" in py.message
    assert_same_run(py, cc)


def test_rk4_and_closed_chains_are_compiled(tmp_path: Path) -> None:
    """(tests/test_arm_compiled_breadth.py compares them with the Python loop.)"""
    rng = np.random.default_rng(4)
    p = tmp_path / "arm.xml"
    p.write_text(random_arm(rng, 3, integrator="RK4"))
    robot = well_posed(p, rng, 3, "xyz")
    assert arm_compiled.unsupported(robot, ArmSettings()) is None
    res = simulate_arm(robot, ArmSettings(duration=0.01), compiled="wait")
    assert res.meta["loop"] == "compiled"
    pm = from_mjcf(MODELS_DIR / "planar_pm" / "scene.xml", ee="ee", axes="xy")
    assert pm.loops and arm_compiled.unsupported(pm, ArmSettings()) is None


def test_no_built_kernel_takes_the_python_loop_and_says_so(
        arm7: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A fresh cache folder and no build allowed: the Python loop, with the reason."""
    monkeypatch.setenv("CLFADAPT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CLFADAPT_NO_BUILD", "1")
    monkeypatch.setattr(arm_compiled, "SPEC", arm_compiled.SPEC._replace(loaded=[], damage=[]))
    res = simulate_arm(arm7, ArmSettings(duration=0.02), compiled=True)
    assert res.meta["loop"].startswith("python (the compiled step is disabled")
    assert not os.path.exists(tmp_path / "cache" / "build-arm.lock")


def test_the_kernel_has_its_own_cache_files(arm7: Any) -> None:
    simulate_arm(arm7, ArmSettings(duration=0.01), compiled="wait")
    from clfadapt.sim import compiled as cache

    obj, meta = cache._paths(None, arm_compiled.SPEC)
    assert os.path.basename(obj).startswith("arm-kernel-") and os.path.isfile(obj)
    assert os.path.isfile(meta)
    assert cache._paths(None, arm_compiled.SPEC) != cache._paths()


def test_the_arm_cli_runs_compiled_and_says_which_loop_ran(
        arm7: Any, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """``sims/paper.py --model ...``: the summary's loop row; CLFADAPT_COMPILED=0 (or a run
    the kernel does not take) is the Python loop and says why."""
    from clfadapt.run.cli import main

    simulate_arm(arm7, ArmSettings(duration=0.01), compiled="wait")  # built
    argv = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.05"]
    assert main(argv) == 0
    assert "| loop | compiled |" in capsys.readouterr().out
    assert main([*argv, "--model-error", "5"]) == 0  # a model error is the kernel's
    assert "| loop | compiled |" in capsys.readouterr().out
    assert main([*argv, "--fault-mode", "detect"]) == 0  # the detector is the kernel's
    assert "| loop | compiled |" in capsys.readouterr().out
    assert main([*argv, "--boundary-layer", "0.001"]) == 0  # the layer is the kernel's
    assert "| loop | compiled |" in capsys.readouterr().out
    assert main([*argv, "--reference", "circle:0.03,0.5", "--governor"]) == 0
    assert "| loop | compiled |" in capsys.readouterr().out  # the governor is the kernel's
    pm = str(MODELS_DIR / "planar_pm" / "scene.xml")  # a Coriolis peer on a closed chain
    assert main(["--model", pm, "--ee", "ee", "--axes", "xy", "--duration", "0.02",
                 "--peer", "slotine-li", "--reference", "circle:0.02,0.5"]) == 0
    assert "| loop | compiled |" in capsys.readouterr().out  # the kernel's (armbreadth2)
    monkeypatch.setenv("CLFADAPT_COMPILED", "0")
    assert main(argv) == 0
    assert "| loop |" not in capsys.readouterr().out


def test_a_detect_runs_summary_rows_are_the_python_loops(
        arm7: Any, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """``--fault-mode detect`` on the command line (motor 2 off at 0.2 s on a circle, the
    shipped arm7, 0.5 s: before its first stick-slip): the summary's rows, the events'
    included, are the Python loop's but for the loop's and the wall time's."""
    from clfadapt.run.cli import main

    simulate_arm(arm7, ArmSettings(duration=0.01), compiled="wait")  # built
    argv = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.5", "--reference",
            CIRCLE, "--fault", "motor2:off@0.2", "--fault-mode", "detect", "--no-record"]

    def rows(loop: str | None) -> list[str]:
        assert main(argv) == 0
        out = capsys.readouterr().out
        assert (f"| loop | {loop} |" in out) if loop else ("| loop |" not in out)
        return [ln for ln in out.splitlines() if ln.startswith("| ")
                and not ln.startswith(("| loop |", "| wall time |"))]

    cc = rows("compiled")
    monkeypatch.setenv("CLFADAPT_COMPILED", "0")
    py = rows(None)
    assert cc == py
    assert any(ln.startswith("| event at 0.212 s | detected: motor2 ") for ln in cc)


def test_a_first_run_builds_the_kernel_in_the_background(
        arm7: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No kernel in a fresh cache folder: the run takes the Python loop and starts the build
    (its lock names it, its log is build-arm.log); once the build is done a run is
    compiled."""
    import time

    cache = tmp_path / "cache"
    monkeypatch.setenv("CLFADAPT_CACHE_DIR", str(cache))
    monkeypatch.delenv("CLFADAPT_NO_BUILD", raising=False)
    monkeypatch.setattr(arm_compiled, "SPEC", arm_compiled.SPEC._replace(loaded=[], damage=[]))
    s = ArmSettings(duration=0.02)
    res = simulate_arm(arm7, s, compiled=True)
    assert res.meta["loop"] == ("python (the compiled step is being built for the next runs; "
                                f"log {cache / 'build-arm.log'})")
    assert np.array_equal(res.x, simulate_arm(arm7, s).x)
    t0 = time.monotonic()
    while (cache / "build-arm.lock").exists() and time.monotonic() - t0 < 600:
        time.sleep(0.5)
    assert not (cache / "build-arm.lock").exists(), (cache / "build-arm.log").read_text()
    assert simulate_arm(arm7, s, compiled=True).meta["loop"] == "compiled"


def assert_same_estimated_run(py: Any, cc: Any) -> None:
    """:func:`assert_same_modelled_run` and the estimate (x_est) within RTOL_LAW; the
    estimator's meta."""
    assert_same_modelled_run(py, cc)
    assert _rel(py.extras["x_est"], cc.extras["x_est"]) <= RTOL_LAW
    assert py.meta["estimator"] == cc.meta["estimator"]
    assert not np.array_equal(py.extras["x_est"], py.extras["x_meas"])  # it filters


@pytest.mark.parametrize(("noise", "encoder", "measured"), [
    ((2e-5, 2e-3), (0, None), "p, v measured"),
    ((0.0, 0.0), (65536, 0.005), "p measured"),
    ((1e-5, 0.0), (4096, None), "p measured"),
])
def test_the_estimator_with_noise_and_encoders(arm7_smooth: Any, noise: Any, encoder: Any,
                                               measured: str) -> None:
    """The estimator (KalmanND between the sensed error and the law, the law's feedforward
    cancelling its d^) in the kernel: Gaussian noise on both (its velocity measured: a
    2-column gain) or encoders (position only); a circle, 1 s, within the tolerances; the
    estimator changes the run."""
    s = ArmSettings(duration=1.0, noise=noise, encoder=encoder, seed=3, estimator=True,
                    reference=parse_reference("circle:0.03,0.5"))
    py, cc = _both(arm7_smooth, s)
    assert f"kalman ({measured}" in py.meta["estimator"]
    assert_same_estimated_run(py, cc)
    raw = simulate_arm(arm7_smooth, replace(s, estimator=False), compiled="wait")
    assert _rel(raw.tau, cc.tau) > 1e-3


def test_arm7_whole_robot_through_the_estimator(arm7_smooth: Any) -> None:
    """arm7's whole-robot row less the detector: encoders 65536, a 20% model error, 0.5 kg
    from the start, motor5 off at 0.5 s (told: ``known``), the estimator, a circle; 1 s. The
    payload's and the fault's samples are Python's (the filter's state handed over)."""
    s = ArmSettings(duration=1.0, encoder=(65536, None), model_error=0.2, payload=(0.5, 0.0),
                    faults=_faults("motor5:off@0.5"), fault_mode="known", seed=4,
                    estimator=True, reference=parse_reference("circle:0.03,0.5"))
    py, cc = _both(arm7_smooth, s)
    assert py.meta["events"][:2] == [(0.0, "payload", PAYLOAD_EVENT),
                                     (0.5, "fault", "motor5 (motor5) off")]
    assert_same_estimated_run(py, cc)


def test_the_estimator_with_dry_friction_and_a_fault(arm7: Any) -> None:
    """The shipped arm7 (dry friction), noise, the estimator, motor2 off at 0.2 s (known):
    0.5 s."""
    s = ArmSettings(duration=0.5, noise=(1e-5, 1e-3), seed=5, estimator=True,
                    faults=_faults("motor2:off@0.2"), fault_mode="known")
    py, cc = _both(arm7, s)
    assert [e[1] for e in py.meta["events"]][:1] == ["fault"]
    assert_same_estimated_run(py, cc)


def _square_case(rng: np.random.Generator, nv: int = 7, m: int = 3) -> dict[str, Any]:
    """A random readout of an arm with one motor per dof (B^T D square: a permutation times
    gains), for the kernel's square posture: M_q SPD, Jx, B, the law's health D > 0, u."""
    A = rng.normal(size=(nv, nv))
    Mq = A @ A.T + nv * np.eye(nv)
    Jx = rng.normal(size=(m, nv))
    perm = rng.permutation(nv)  # motor a drives dof perm[a]
    B = np.zeros((nv, nv))
    B[np.arange(nv), perm] = rng.choice([-1.0, 1.0], nv) * rng.uniform(0.5, 50.0, nv)
    d = rng.uniform(0.2, 1.0, nv)
    Minv = np.linalg.inv(Mq)
    JM = Jx @ Minv
    Lam = np.linalg.inv(JM @ Jx.T)
    return {"nv": nv, "m": m, "Mq": Mq, "Jx": Jx, "B": B, "perm": perm, "d": d,
            "Minv": Minv, "JM": JM, "Lam": Lam, "Jbar": JM.T @ Lam,
            "bq": rng.normal(size=nv), "u": rng.normal(size=nv), "e": rng.normal(size=nv),
            "qd": rng.normal(size=nv), "om": 5.0}


def _loop_null_space(c: dict[str, Any]) -> np.ndarray:
    """Z y of arm_loop._null_space for this readout (numpy: QR, the SVD's least squares)."""
    nv, B, d = c["nv"], c["B"], c["d"]
    DJ = d[:, None] * (B @ c["Jbar"])
    q_full, _ = np.linalg.qr(DJ, mode="complete")
    Z = q_full[:, np.linalg.matrix_rank(DJ):]
    Nn = np.eye(nv) - c["Jbar"] @ c["Jx"]
    BD = B.T * d
    ABD = Nn @ c["Minv"] @ BD
    a_post = c["om"] ** 2 * c["e"] - 2.0 * c["om"] * c["qd"]
    rhs = Nn @ a_post + Nn @ c["Minv"] @ c["bq"] - ABD @ c["u"]
    y = np.linalg.lstsq(ABD @ Z, rhs, rcond=None)[0]
    return Z @ y


def _square(c: dict[str, Any], B: np.ndarray | None = None, d: np.ndarray | None = None,
            nnz: np.ndarray | None = None) -> tuple[bool, np.ndarray]:
    """The kernel's ``_posture_square`` on this readout: (taken, Z y)."""
    from clfadapt.sim import arm_kernel as ak

    nv, m = c["nv"], c["m"]
    B = c["B"] if B is None else B
    d = c["d"] if d is None else d
    hl = np.concatenate([np.ones(nv), np.zeros(nv), d, np.zeros(nv)])
    nnz = np.ones(nv, dtype=np.int32) if nnz is None else nnz
    radr = np.arange(nv, dtype=np.int32)
    J3 = np.zeros((3, nv))
    J3[:m] = c["Jx"]
    zy = np.zeros(nv)
    ok = ak._posture_square(nv, nv, m, np.arange(nv, dtype=np.int64), nnz, radr,
                            c["perm"].astype(np.int32), B.ravel().copy(), hl,
                            c["Mq"].ravel().copy(), c["Minv"].ravel().copy(),
                            c["JM"].ravel().copy(), c["Lam"].ravel().copy(), J3.ravel().copy(),
                            np.arange(m, dtype=np.int64), c["bq"].copy(), c["u"].copy(),
                            c["e"].copy(), c["qd"].copy(), c["om"], np.zeros(nv),
                            np.zeros(2 * m), zy)
    return bool(ok), zy


@pytest.mark.parametrize("seed", range(6))
def test_the_square_posture_is_the_loops_least_squares(seed: int) -> None:
    """Where B^T D is square (one motor per dof, none told dead), the kernel's posture
    (B^T D)^-1 Nn^T h is the loop's least squares over null((D J_u)^T), to rounding; it is
    a command the law's task force does not see: (D J_u)^T Z y = 0."""
    c = _square_case(np.random.default_rng(seed), nv=[7, 4, 6][seed % 3], m=[3, 2, 3][seed % 3])
    ok, zy = _square(c)
    ref = _loop_null_space(c)
    assert ok
    assert np.max(np.abs(zy - ref)) <= 1e-11 * np.max(np.abs(ref))
    DJ = c["d"][:, None] * (c["B"] @ c["Jbar"])
    assert np.max(np.abs(DJ.T @ zy)) <= 1e-11 * np.max(np.abs(DJ)) * np.max(np.abs(zy))


def test_the_square_posture_leaves_the_other_cases_to_the_least_squares() -> None:
    """A motor told dead (D = 0), a moment row of two nonzeros, two motors on one dof, or
    B^T D too ill-conditioned for the trace bound to clear the loop's cut-off: not taken."""
    c = _square_case(np.random.default_rng(7))
    d0 = c["d"].copy()
    d0[2] = 0.0
    assert not _square(c, d=d0)[0]
    nnz = np.ones(c["nv"], dtype=np.int32)
    nnz[1] = 2
    assert not _square(c, nnz=nnz)[0]
    twice = dict(c, perm=c["perm"].copy())
    twice["perm"][1] = twice["perm"][0]
    assert not _square(twice)[0]
    ill = c["B"].copy()
    ill[3, c["perm"][3]] = 1e-9  # cond(B^T D) 1e10: the loop may cut that direction
    assert not _square(c, B=ill)[0]
    assert _square(c)[0]


def test_cond_from_the_gram_is_the_svds() -> None:
    """The kernel's cond(J) from J^T J (3x3 Jacobi rotations) against numpy's SVD: to
    eps cond^2 (its stated precision), down to 1e-15 for a well-conditioned J."""
    from clfadapt.sim import arm_kernel as ak

    rng = np.random.default_rng(0)
    for _ in range(300):
        k, m = int(rng.integers(3, 8)), int(rng.integers(1, 4))
        J = rng.normal(size=(k, m)) * rng.uniform(0.01, 100.0, size=m)
        sv = np.linalg.svd(J, compute_uv=False)
        want = sv[0] / sv[-1]
        got = ak._cond_gram((J.T @ J).ravel().copy(), m, np.zeros(m * m))
        assert abs(got - want) <= 1e-15 * want * (1.0 + want * want)
    assert ak._cond_gram(np.array([1.0, 1.0, 1.0, 1.0]), 2, np.zeros(4)) == np.inf


# ----- the fault detector and its supervisor (fault_mode detect) -------------------------
WHOLE = {"encoder": (2 ** 16, 0.005), "model_error": 0.2, "payload": (0.5, 0.0), "seed": 0}
CIRCLE = "circle:0.03,0.5"


def _detect_run(**kw: Any) -> ArmSettings:
    return ArmSettings(**{"duration": 1.0, "reference": parse_reference(CIRCLE),
                          "fault_mode": "detect", **kw})


def assert_same_detected_run(py: Any, cc: Any) -> None:
    """:func:`assert_same_faulted_run` (the events: the declarations, the not-isolated and
    not-found ones, at the same samples in the same words), the detector's residual M_q d^
    of every sample within RTOL_LAW, and the estimate where there is one."""
    assert_same_faulted_run(py, cc)
    assert py.extras["residual"].shape == cc.extras["residual"].shape
    assert _rel(py.extras["residual"], cc.extras["residual"]) <= RTOL_LAW
    assert ("x_est" in py.extras) == ("x_est" in cc.extras)
    if "x_est" in py.extras:
        assert _rel(py.extras["x_est"], cc.extras["x_est"]) <= RTOL_LAW


def _kinds(res: Any) -> list[str]:
    return [e[1] for e in res.meta["events"]]


@pytest.mark.parametrize(("robot", "kw", "kinds", "at"), [
    # exact sensing, no dry friction: motor 5 off mid-circle, found 52 ms after
    ("smooth", {"faults": _faults("motor5:off@0.5")}, ["fault", "detected"], 0.552),
    # the shipped arm7 (dry friction) before its first stick-slip: motor 2 found in 12 ms,
    # then a change no single motor explains (the allocation's transient): reported once
    ("arm7", {"duration": 0.5, "faults": _faults("motor2:off@0.2")},
     ["fault", "detected", "not-isolated"], 0.212),
    # noise and the controller's estimator on the shipped arm7
    ("arm7", {"duration": 0.5, "noise": (1e-5, 1e-3), "seed": 5, "estimator": True,
              "faults": _faults("motor2:off@0.2")}, ["fault", "detected"], 0.212),
    # the whole robot's sensing, model error and payload, through the estimator: motor 7
    # (the flange roll) carries nothing here: not found, said at the end
    ("smooth", {**WHOLE, "estimator": True, "faults": _faults("motor7:off@0.5")},
     ["payload", "fault", "not-found"], None),
    # a 10% loss of motor 5's gain: a change of 0.074 thresholds at most, not found
    ("smooth", {"faults": _faults("motor5:gain=0.9@0.5")}, ["fault", "not-found"], None),
    # and motor 5, whose lost torque builds up slowly through the estimator: not found
    # within the 0.5 s left, said at the end with how far its loss got
    ("smooth", {**WHOLE, "estimator": True, "faults": _faults("motor5:off@0.5")},
     ["payload", "fault", "not-found"], None),
])
def test_the_detector_declares_what_the_python_loop_declares(
        arm7: Any, arm7_smooth: Any, robot: str, kw: dict[str, Any], kinds: list[str],
        at: float | None) -> None:
    """``--fault-mode detect`` runs compiled: the fast filter and the change test's
    statistic in the kernel, the fit and the supervisor in Python on the samples where the
    test has failed for its persistence (the detector's state handed over): the same
    declarations (motor, sample, words), the same trajectory within the tolerances."""
    py, cc = _both(arm7_smooth if robot == "smooth" else arm7, _detect_run(**kw))
    assert _kinds(py) == kinds
    det = [e for e in py.meta["events"] if e[1] == "detected"]
    if at is not None:
        assert len(det) == 1 and abs(det[0][0] - at) < 1e-9
        j = int(det[0][2][5:det[0][2].index(" ")]) - 1
        after = py.t > at + 1e-9
        assert np.all(cc.tau[after, j] == 0.0)  # treated as off: the law allocates without it
        assert np.any(cc.tau[~after, j] != 0.0)
    else:
        assert det == [] and "changed by at most" in py.meta["events"][-1][2]
    assert_same_detected_run(py, cc)


def test_a_healthy_detect_run_raises_no_alarm(arm7: Any, arm7_smooth: Any) -> None:
    """The whole robot through the estimator, healthy: 1 s within the tolerances of the
    Python loop (the residual included), and 20 s compiled on the shipped arm7 (its dry
    friction) without an alarm or a not-isolated change."""
    py, cc = _both(arm7_smooth, _detect_run(**WHOLE, estimator=True))
    assert _kinds(py) == ["payload"]
    assert np.max(np.abs(py.extras["residual"])) > 0.0
    assert_same_detected_run(py, cc)
    long = simulate_arm(arm7, _detect_run(**WHOLE, estimator=True, duration=20.0),
                        compiled="wait")
    assert long.meta["loop"] == "compiled" and long.status == "completed"
    assert _kinds(long) == ["payload"]


def test_the_whole_robot_finds_motor_5_compiled_as_in_python(arm7: Any) -> None:
    """``docs/own-robot.md``'s whole robot through the estimator (the shipped arm7, encoders
    2^16, 20% model error, 0.5 kg, motor 5 off at 10 s on a circle; 20 s): the compiled run
    declares what the Python loop declares, motor 5 at 10.048 s (48 ms); dry friction
    amplifies rounding after the first stick-slip (the module docstring), so the trajectory
    is compared by its tracking after the fault (<= 1 mm RMS in both), not sample by
    sample."""
    s = _detect_run(**WHOLE, estimator=True, duration=20.0, faults=_faults("motor5:off@10"))
    py, cc = _both(arm7, s)
    assert cc.meta["events"] == py.meta["events"]
    det = [e for e in cc.meta["events"] if e[1] == "detected"]
    assert len(det) == 1 and det[0][2].startswith("motor5 ") and abs(det[0][0] - 10.048) < 1e-9
    for r in (py, cc):
        e = np.linalg.norm(r.x[r.t >= 10.0, :3], axis=1)
        assert np.sqrt(np.mean(e ** 2)) <= 1e-3


def test_the_detectors_state_is_handed_over_both_ways() -> None:
    """The kernel's ``det`` array and the Python detector (its filter, counters and
    residual history, a ring the kernel writes with wrap-around) give each other the same
    state: store, load, and the next checks of both agree."""
    from clfadapt.sim import arm_abi
    from clfadapt.taskspace.estimator_nd import KalmanND
    from clfadapt.taskspace.fault_detect_nd import ArmDetector

    rng = np.random.default_rng(3)
    n = 4
    kf = KalmanND(n, 0.002, (1e-7, 1e-4), velocity_measured=True, settle=0.025)
    det = ArmDetector(0.002, np.full(n, 0.1), np.full(n, 0.01), hold_s=0.025, lag_s=0.015,
                      long_lag_s=0.05, confirm_s=0.025)
    J = rng.normal(size=(3, n))
    for _ in range(det.lags[-1] + 7):  # past a full history
        kf.step(rng.normal(size=n), rng.normal(size=n), rng.normal(size=n))
        det.check(rng.normal(size=n) * 0.01, J, np.zeros(3, dtype=bool))
    det._quiet, det._bad, det._run, det._run_j = 2, 1, 3, 1
    det.refused = {(2, 0), (1,), ()}
    par = arm_compiled._det_params((kf, det, np.zeros((1, 0, n)), [], []), n, 6, 3)
    a, o = par["a"], par["o"]
    assert par["cap"] == det.lags[-1] + 1 and par["nlags"] == 2
    arm_compiled._det_store(kf, det, a, o, np.arange(n, dtype=float))
    # the kernel pushes 3 more residuals (slot c % cap for push number c)
    ring, ctr, cap = o[16], o[6], par["cap"]
    pushed = [rng.normal(size=n) for _ in range(3)]
    for r in pushed:
        c = int(a[ctr + 4])
        a[ring + (c % cap) * n:ring + (c % cap + 1) * n] = r
        a[ctr + 4] = c + 1
    want = [*list(det._hist)[3:], *pushed]
    kf2 = KalmanND(n, 0.002, (1e-7, 1e-4), velocity_measured=True, settle=0.025)
    det2 = ArmDetector(0.002, np.full(n, 0.1), np.full(n, 0.01), hold_s=0.025, lag_s=0.015,
                       long_lag_s=0.05, confirm_s=0.025)
    aq = arm_compiled._det_load(kf2, det2, a, o)
    assert np.array_equal(aq, np.arange(n, dtype=float))
    assert (det2._quiet, det2._bad, det2._run, det2._run_j) == (2, 1, 3, 1)
    assert len(det2._hist) == cap
    assert all(np.array_equal(x, y) for x, y in zip(det2._hist, want, strict=True))
    for f in ("p", "v", "d"):
        assert np.array_equal(getattr(kf2, f), getattr(kf, f))
    assert kf2._started and a[o[3]] == 1.0
    assert o[-1] == arm_abi.det_offsets(n, 6, 0, cap, 3, arm_compiled.REFUSED_KEYS)[-1]
    keys = o[21]  # the refused keys mirrored, each its length and its motors in order
    held = [tuple(int(x) for x in a[keys + 2 + c * 4:keys + 2 + c * 4 + int(a[keys + 1 + c * 4])])
            for c in range(int(a[keys]))]
    assert sorted(held) == sorted(det.refused)


def _kernel_fit(det: Any, r: np.ndarray, h: np.ndarray, excl: np.ndarray, Mq: np.ndarray,
                Minv: np.ndarray, B: np.ndarray, q: np.ndarray | None = None
                ) -> tuple[bool, float, float] | None:
    """The kernel's ``_det_fit`` on the state ``det`` has before its check of r (and the
    sensed joint positions q, read against the detector's limits): None where the kernel
    would not reach the fit on this sample (held, a short history, |dr| <= 1, not yet P
    samples), else (hand to Python, the new run, the new run_j); a stop's torque changing on
    the rows of joints at their limits hands the sample to Python (its restart): (True, 0,
    -1). The rows' new ages are the kernel's ``_det_unsettle``'s (a row at the end of its
    memory released only once settled)."""
    from clfadapt.sim import arm_kernel as ak

    n, k = r.size, h.shape[0]
    hist = [*det._hist, r][-(det.lags[-1] + 1):]
    if det._quiet > 0 or len(hist) <= det.L:
        return None
    kf = types.SimpleNamespace(m=n, p=np.zeros(n), v=np.zeros(n), d=np.zeros(n),
                               _started=True, K=np.zeros((3, 2)), velocity_measured=True)
    par = arm_compiled._det_params((kf, det, np.zeros((1, 0, n)), [], []), n, n, k)
    a, o = par["a"], par["o"]
    cap = par["cap"]
    cnt = int(a[o[6] + 4]) + 1
    a[o[12]:o[12] + n] = r
    # the kernel's new ages (fault_detect_nd, "A joint at its limit"; none: never at one)
    age = det._age.copy() if det.limits is not None else np.full(n, det.limit_memory + 1)
    a[o[23]:o[23] + n] = age
    if det.limits is not None and q is not None:
        at = (q <= det.limits[0]) | (q >= det.limits[1])
        age = np.where(at, 0, np.minimum(age + 1, det.limit_memory + 1))
    a[o[24]:o[24] + n] = age
    ak._det_unsettle(a, o[23], o[24], o[12], o[16], o[7], n, cap, cnt, min(cnt, cap),
                     len(det.lags), det.lags[0], det.lags[-1], float(det.limit_memory))
    age = a[o[24]:o[24] + n].copy()
    held = age <= det.limit_memory if det.limits is not None else np.zeros(n, dtype=bool)
    nmax, lsel, stop = -1.0, 0, 0.0
    for li, (lag, th) in enumerate(zip(det.lags, det.thrs, strict=True)):
        if len(hist) <= lag:
            break
        d = (hist[-1] - hist[-1 - lag]) / th
        stop = max(stop, float(np.sqrt(np.sum(d[held] ** 2))))
        d[held] = 0.0
        nd = float(np.sqrt(np.sum(d ** 2)))
        if nd > nmax:
            nmax, lsel = nd, li
    if nmax <= 1.0 or det._bad + 1 < det.P:
        return None
    if stop > 1.0:
        return True, 0.0, -1.0
    a[o[13] + 4] = det._run_j
    hl = np.concatenate([np.ones(k), np.zeros(k), np.where(excl, 0.0, 1.0), np.zeros(k)])
    go = ak._det_fit(a, 0, n, k, n, cap, cnt, lsel, nmax, det.lags[0], det.lags[-1],
                     np.arange(n, dtype=np.int64), Mq.ravel().copy(), Minv.ravel().copy(),
                     B.ravel().copy(), hl, o[7], o[16], o[12], o[13], o[6], o[14], o[17],
                     o[18], o[19], o[20], o[21], par["kc"], det.confirm, FIT_TOL,
                     ISOLATE_MARGIN, 0.0,  # cut: no leak allowance here
                     int(held.sum()), o[24], float(det.limit_memory))
    return bool(go), float(a[o[13] + 2]), float(a[o[13] + 4])


@pytest.mark.parametrize("seed", range(4))
def test_the_kernels_fit_decides_as_the_detectors_check(seed: int) -> None:
    """On sequences of residuals with steps along one motor's direction (above and below
    the isolation margin), along two at once, and noise, every sample whose change test has
    failed for its persistence is fitted by the kernel as by ``ArmDetector.check``: handed
    to Python exactly where the check declares a motor or reports a new change, and
    otherwise the same confirmation counters (run, run_j); each outcome occurs. The steps
    along one motor with a healthy part beyond FIT_TOL |dr| (fault_detect_nd, "The healthy
    rest") are declared by the healthy rest after a calm stretch: at least once per seed."""
    rng = np.random.default_rng(seed)
    n, k = 5, 4
    A = rng.normal(size=(n, n))
    Mq = A @ A.T + n * np.eye(n)
    Minv = np.linalg.inv(Mq)
    B = rng.normal(size=(k, n))
    h = (Minv @ B.T).T @ Mq
    det = ArmDetector(0.002, rng.uniform(0.005, 0.02, n), 1e-3, hold_s=0.025, lag_s=0.015,
                      long_lag_s=0.05, confirm_s=0.025)
    excl = np.zeros(k, dtype=bool)
    if seed % 2:
        excl[1] = True
    base = np.zeros(n)
    seen = {"declared": 0, "note": 0, "kernel": 0, "healthy rest": 0}
    th = det.thrs[0]

    def unit(j: int) -> np.ndarray:  # motor j's direction, one threshold long
        return h[j] / np.linalg.norm(h[j] / th)  # type: ignore[no-any-return]

    def off(j: int) -> np.ndarray:  # a direction off motor j's, one threshold long
        g = h[j] / th
        v = rng.normal(size=n)
        v -= (v @ g) / (g @ g) * g
        return v / np.linalg.norm(v) * th  # type: ignore[no-any-return]

    kind, j = 0, 0
    for t in range(1500):
        if t % 100 == 30:  # a step: one motor above or below the margin, two at once, or
            # below the margin along one motor and then another (the confirmation restarts)
            # (every fifth step the healthy rest's kind 4)
            kind, j = 4 if t // 100 % 5 == 4 else int(rng.integers(4)), int(rng.integers(k))
            if kind == 0:
                base = base + rng.uniform(2.5, 4.0) * unit(j)
            elif kind == 4:  # along one motor with a healthy part beyond FIT_TOL |dr|
                base = base + rng.uniform(2.5, 3.5) * unit(j) + rng.uniform(0.7, 0.9) * off(j)
            elif kind == 1:
                base = base + rng.uniform(1.2, 1.8) * unit(j)
            elif kind == 2:
                base = base + 2.5 * (unit(j) + unit((j + 1) % k))
            else:
                base = base + 1.5 * unit(j)
        if kind == 3 and t % 100 == 36:
            base = base + 1.5 * (unit((j + 1) % k) - unit(j))
        r = base + rng.normal(0.0, 0.02, n) * th
        want = _kernel_fit(det, r, h, excl, Mq, Minv, B)
        jd, _, note = det.check(r, h, excl)  # (excl kept: a motor may be declared again)
        if want is None:
            assert jd is None and note is None
            continue
        go, run, run_j = want
        assert go == (jd is not None or note is not None), t
        if jd is not None:
            seen["declared"] += 1
            # (rest 0.7-0.9 of |dr| 2.6-3.6: 0.19-0.35 |dr|, beyond FIT_TOL |dr|)
            seen["healthy rest"] += kind == 4 and jd == j
        elif note is not None:
            seen["note"] += 1
        else:
            seen["kernel"] += 1
            assert (run, run_j) == (det._run, det._run_j), t
    assert min(seen.values()) > 0, seen

