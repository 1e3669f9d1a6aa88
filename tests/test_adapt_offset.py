"""The adaptive constant task-space offset b_hat (``TaskSpaceLawND(gamma_b=)``,
``ArmSettings(adapt_offset=)``, ``--adapt-offset``) and the prediction of a motor loss the arm
cannot survive (``arm_loop.gravity_unheld``, in ``check_run``).

The theory is the oracle: along the plant M xdd = J^T tau - bias - C xdot - b, W_b = V +
1/2 tr(Ctilde^T Gamma^-1 Ctilde) + 1/2 btilde^T Gamma_b^-1 btilde has W_b' <= -sqrt(a^2 +
beta^2) (law_nd's module docstring), checked by central finite differences of the law's own
W along (X', Chat', b_hat'); on arm7 under ideal sensing the sampled W never rises beyond
rounding, b_hat converges to the hidden b and to a payload's weight m g, and the static
offset the payload leaves without it is removed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError, NotPositiveDefiniteError, ShapeError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, check_run, gravity_unheld, offset_gain, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.law_nd import TaskSpaceLawND
from tests.test_mjcf import random_arm, well_posed

G_EARTH = 9.81  # arm7's gravity [m/s^2]


def _draw(rng: np.random.Generator, m: int = 3, k: int = 5) -> dict[str, Any]:
    A = rng.normal(size=(m, m))
    return {"X1": rng.normal(0, 0.02, m), "X2": rng.normal(0, 0.05, m),
            "xdot_d": rng.normal(0, 0.1, m), "xdd_d": rng.normal(0, 0.3, m),
            "M": A @ A.T + m * np.eye(m), "J": rng.normal(size=(k, m)),
            "bias": rng.normal(0, 3, m), "c_hat": rng.normal(0, 2, (m, m))}


def _spd(rng: np.random.Generator, m: int = 3) -> np.ndarray:
    A = rng.normal(size=(m, m))
    return A @ A.T + 0.5 * np.eye(m)


# --- the law ---------------------------------------------------------------------------------

@pytest.mark.parametrize("feedforward", [True, False])
def test_a_zero_offset_is_the_law_without_it_and_its_rate_is_minus_gamma_b_w(
        feedforward: bool) -> None:
    """b_hat = 0 changes no number of the law (tau, Chat', V, a, beta bit for bit), and
    b_hat' = -Gamma_b w with w = M^-1 (2 P X)_2, computed here on its own."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        z = _draw(rng)
        Gb = _spd(rng)
        off = TaskSpaceLawND(m=3, scale=3.0, omega=2.0, feedforward=feedforward)
        on = TaskSpaceLawND(m=3, scale=3.0, omega=2.0, feedforward=feedforward, gamma_b=Gb)
        a = off(**z)
        b = on(**z, b_hat=np.zeros(3))
        for f in ("tau", "c_hat_dot"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
        assert (a.V, a.a, a.beta) == (b.V, b.a, b.beta)
        assert a.b_hat_dot is None
        X = np.concatenate((z["X1"], z["X2"]))
        w = np.linalg.solve(z["M"], (2.0 * on.P @ X)[3:])
        assert np.allclose(b.b_hat_dot, -Gb @ w, rtol=1e-12, atol=0)


def test_the_feedforward_cancels_b_hat() -> None:
    """In the feedforward form b_hat changes only the feedforward, by exactly the force b_hat:
    J^T (tau(b_hat) - tau(0)) = b_hat (a, beta and Sontag's gain do not see it)."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        z = _draw(rng)
        law = TaskSpaceLawND(m=3, scale=2.0, gamma_b=1.0, robust="none")
        bh = rng.normal(0, 5, 3)
        t0, t1 = law(**z, b_hat=np.zeros(3)), law(**z, b_hat=bh)
        assert t0.a == t1.a and t0.beta == t1.beta
        assert np.allclose(z["J"].T @ (t1.tau - t0.tau), bh, rtol=0, atol=1e-12 * 5)


def _w_dot(law: TaskSpaceLawND, z: dict[str, Any], C: np.ndarray, b: np.ndarray,
           b_hat: np.ndarray, h: float = 1e-6) -> tuple[float, Any]:
    """W_b' along the plant M xdd = J^T tau - bias - C xdot - b (x_d moving with xdot_d,
    xdd_d), by central differences of the law's own W in (X, Chat, b_hat) along (X', Chat',
    b_hat'); and the law's output."""
    out = law(**z, b_hat=b_hat)
    u = z["X2"] + z["xdot_d"]
    xdd = np.linalg.solve(z["M"], z["J"].T @ out.tau - z["bias"] - C @ u - b)
    X1d, X2d = z["X2"], xdd - z["xdd_d"]
    bd = np.zeros(3) if out.b_hat_dot is None else out.b_hat_dot

    def W(s: float) -> float:
        X = np.concatenate((z["X1"] + s * X1d, z["X2"] + s * X2d))
        V = float(X @ law.P @ X)
        return law.W(V, z["c_hat"] + s * out.c_hat_dot, C, b_hat + s * bd, b)

    return (W(h) - W(-h)) / (2.0 * h), out


@pytest.mark.parametrize("feedforward", [True, False])
def test_theorem_1_holds_with_the_offset(feedforward: bool) -> None:
    """W_b' <= -sqrt(a^2 + beta^2) along the plant with a hidden constant b (finite
    differences of W_b); with the robust term off it is that value (the cross terms w .
    Ctilde u and w . btilde cancel exactly). The worst-case robust term and the projection
    guard (||C||_F inside its bound) keep the inequality."""
    rng = np.random.default_rng(3)
    for trial in range(40):
        z = _draw(rng)
        if not feedforward:  # Proposition 1 is regulation: a fixed target
            z["xdot_d"], z["xdd_d"] = np.zeros(3), np.zeros(3)
        C, b, bh = rng.normal(0, 1, (3, 3)), rng.normal(0, 4, 3), rng.normal(0, 4, 3)
        Gb = _spd(rng)
        law = TaskSpaceLawND(m=3, scale=2.0, omega=1.5, gamma=_spd(rng), robust="none",
                             feedforward=feedforward, gamma_b=Gb)
        wd, out = _w_dot(law, z, C, b, bh)
        bound = -math.hypot(out.a, out.beta)
        assert wd == pytest.approx(bound, rel=1e-6, abs=1e-9), trial
        guarded = TaskSpaceLawND(m=3, scale=2.0, gamma_b=Gb,
                                 chat_bound=0.5 * float(np.linalg.norm(z["c_hat"])) + 1e-9,
                                 feedforward=feedforward)
        C_in = C * (0.4 * float(np.linalg.norm(z["c_hat"])) / float(np.linalg.norm(C)))
        wd, out = _w_dot(guarded, z, C_in, b, bh)
        assert wd <= -math.hypot(out.a, out.beta) + 1e-9 * (1.0 + abs(wd)), trial


def test_without_the_offset_a_hidden_b_breaks_the_bound() -> None:
    """The oracle can fail: the same plant with b_hat not adapted (and b_hat's error left
    out of W) violates W' <= -sqrt(a^2 + beta^2) on some draws (w . b has either sign)."""
    rng = np.random.default_rng(4)
    bad = 0
    for _ in range(40):
        z = _draw(rng)
        C, b = rng.normal(0, 1, (3, 3)), rng.normal(0, 4, 3)
        law = TaskSpaceLawND(m=3, scale=2.0, robust="none")
        wd, out = _w_dot(law, z, C, b, np.zeros(3))
        bad += wd > -math.hypot(out.a, out.beta) + 1e-6
    assert bad >= 5


def test_the_anti_windup_holds_b_hat() -> None:
    """A command beyond the anti-windup limit holds b_hat with Chat (b_hat' = 0)."""
    rng = np.random.default_rng(5)
    z = _draw(rng)
    law = TaskSpaceLawND(m=3, scale=2.0, gamma_b=1.0, anti_windup=1e-6)
    out = law(**z, b_hat=np.ones(3))
    assert law.winds_up(out.tau)
    assert np.array_equal(out.b_hat_dot, np.zeros(3))
    assert np.array_equal(out.c_hat_dot, np.zeros((3, 3)))


def test_bad_gains_and_shapes_are_refused() -> None:
    with pytest.raises(NotPositiveDefiniteError, match="Gamma_b"):
        TaskSpaceLawND(m=3, gamma_b=-1.0)
    with pytest.raises(ShapeError, match="Gamma_b"):
        TaskSpaceLawND(m=3, gamma_b=np.eye(2))
    z = _draw(np.random.default_rng(6))
    with pytest.raises(ShapeError, match="b_hat"):
        TaskSpaceLawND(m=3, gamma_b=1.0)(**z, b_hat=np.zeros(2))


# --- the arm loop -----------------------------------------------------------------------------

def test_w_never_rises_on_arm7_with_a_hidden_offset(arm7_smooth: Any) -> None:
    """Ideal sensing, no dry friction, a hidden constant task force b = (2, -1, 3) N and C1:
    the sampled W_b falls or holds on every step up to rounding (largest rise <= 1e-14 of
    max W; measured 1.1e-19 / 1.6e-2), and b_hat converges to b (3 s); without the offset
    the same run ends 2.5 mm off."""
    b = np.array([2.0, -1.0, 3.0])
    res = simulate_arm(arm7_smooth, ArmSettings(duration=3.0, adapt_offset="auto", b_true=b))
    assert res.status == "completed"
    dW = np.diff(res.W)
    assert float(dW.max()) <= 1e-14 * float(res.W.max())
    assert np.allclose(res.extras["b_hat"][-1], b, rtol=0, atol=1e-6)
    assert res.meta["b_true"] == b.tolist() and res.meta["adapt_offset"] == res.meta["omega"]
    without = simulate_arm(arm7_smooth, ArmSettings(duration=3.0, b_true=b))
    e = [float(np.linalg.norm(r.x[-1, :3])) for r in (res, without)]
    assert e[1] > 1e-3 and e[0] < 1e-6 * e[1]


def test_a_payloads_static_offset_is_removed(arm7_smooth: Any) -> None:
    """0.5 kg from 0.5 s: without the offset the arm settles 2.7 mm off (its weight held by
    the feedback's stiffness), with it to rounding, b_hat = (0, 0, m g)."""
    s = ArmSettings(duration=6.0, payload=(0.5, 0.5))
    off = simulate_arm(arm7_smooth, s)
    s.adapt_offset = "auto"
    on = simulate_arm(arm7_smooth, s)
    e_off = float(np.linalg.norm(off.x[-1, :3]))
    e_on = float(np.linalg.norm(on.x[-1, :3]))
    assert e_off > 1e-3 and e_on < 1e-6 * e_off
    assert np.allclose(on.extras["b_hat"][-1], [0.0, 0.0, 0.5 * G_EARTH], rtol=0, atol=1e-6)
    assert "b_hat" not in off.extras and off.meta["adapt_offset"] is None


def test_a_given_rate_is_the_gain_rule(arm7_smooth: Any) -> None:
    """adapt_offset = g_b gives Gamma_b = g_b J_u^T J_u at the start; a rate <= 0 is refused."""
    res = simulate_arm(arm7_smooth, ArmSettings(duration=0.01, adapt_offset=2.5))
    d = mujoco.MjData(arm7_smooth.model)
    arm7_smooth.set_start(d)
    Ju = arm7_smooth.state(d).J
    assert np.allclose(res.meta["gamma_b"], offset_gain(Ju, 2.5), rtol=1e-12)
    assert np.allclose(offset_gain(Ju, 2.5), 2.5 * Ju.T @ Ju, rtol=1e-12)
    paper = simulate_arm(arm7_smooth, ArmSettings(duration=0.01, adapt_offset="auto",
                                                  clf="paper"))
    Jf = Ju / arm7_smooth.force_range[:, None]  # the paper's law: J in force units, omega 1
    assert paper.meta["adapt_offset"] == 1.0
    assert np.allclose(paper.meta["gamma_b"], Jf.T @ Jf, rtol=1e-12)
    with pytest.raises(ConfigurationError, match="rate"):
        simulate_arm(arm7_smooth, ArmSettings(duration=0.01, adapt_offset=0.0))
    with pytest.raises(ConfigurationError, match="hidden offset"):
        simulate_arm(arm7_smooth, ArmSettings(duration=0.01, b_true=[1.0, 2.0]))


def test_the_shipped_arm7_with_dry_friction_learns_a_payload(arm7: Any) -> None:
    """The shipped arm7 (joint frictionloss 0.1-0.3 N m), 0.5 kg from 0.5 s, 6 s: the static
    offset falls by more than 100 times (measured 1.77 mm -> 0.0014 mm), b_hat's z within
    2% of m g (4.896 N measured: the friction shares the load)."""
    s = ArmSettings(duration=6.0, payload=(0.5, 0.5))
    off = simulate_arm(arm7, s)
    s.adapt_offset = "auto"
    on = simulate_arm(arm7, s)
    assert off.status == on.status == "completed"
    e_off = float(np.linalg.norm(off.x[-1, :3]))
    e_on = float(np.linalg.norm(on.x[-1, :3]))
    assert e_off > 1e-3 and e_on < 0.01 * e_off
    assert on.extras["b_hat"][-1][2] == pytest.approx(0.5 * G_EARTH, rel=2e-2)


# --- the compiled arm step ---------------------------------------------------------------------

def _cases() -> list[tuple[str, ArmSettings]]:
    circle = parse_reference("circle:0.03,0.5")
    return [
        ("payload and a hidden b", ArmSettings(duration=1.0, payload=(0.5, 0.3),
                                               adapt_offset="auto", b_true=[0.3, -0.2, 1.0])),
        ("circle, limit, anti-windup", ArmSettings(
            duration=1.0, reference=circle, robust="none", payload=(0.5, 0.2),
            adapt_offset="auto", torque_share=0.22, anti_windup=True)),
        ("encoders and the estimator", ArmSettings(
            duration=1.0, adapt_offset="auto", payload=(0.5, 0.2), encoder=(65536, 0.005),
            estimator=True)),
        ("noise, model error, a known fault", ArmSettings(
            duration=1.0, adapt_offset=5.0, payload=(0.5, 0.2), noise=(1e-5, 1e-3),
            faults=parse_faults(["motor5:off@0.4"], 7), fault_mode="known", model_error=0.1,
            seed=2)),
        ("the detector on a circle", ArmSettings(
            duration=1.0, adapt_offset="auto", payload=(0.5, 0.1), robust="none",
            reference=parse_reference("circle:0.03,0.5"),
            faults=parse_faults(["motor5:off@0.5"], 7), fault_mode="detect")),
    ]


@pytest.mark.parametrize("case", range(5))
def test_the_compiled_arm_step_equals_the_python_loop_with_the_offset(
        arm7_smooth: Any, case: int) -> None:
    """b_hat in the kernel (its feedforward, rate, anti-windup, W term, the hidden b) against
    the Python arm loop: 1 s, the same tolerances as tests/test_arm_compiled.py."""
    from tests.test_arm_compiled import RTOL_LAW, _both, _rel, assert_same_run

    name, s = _cases()[case]
    py, cc = _both(arm7_smooth, s)
    assert py.status == "completed", name
    if s.anti_windup:
        assert 0.0 < float(np.mean(py.saturated)) < 1.0  # the limit binds on some samples
    assert_same_run(py, cc)
    assert _rel(py.extras["b_hat"], cc.extras["b_hat"]) <= RTOL_LAW
    assert float(np.max(np.abs(py.extras["b_hat"]))) > 1e-3  # it learns something


# --- the command line ----------------------------------------------------------------------------

def test_the_command_line_runs_it_and_reports_b_hat(tmp_path: Path, capsys: Any) -> None:
    from clfadapt.run.cli import main

    npz, rrd = tmp_path / "r.npz", tmp_path / "r.rrd"
    base = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.5", "--payload",
            "0.5@0.1"]
    rc = main([*base, "--adapt-offset", "--out", str(rrd), "--npz", str(npz)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "offset b_hat at end" in out
    with np.load(npz) as z:
        assert z["b_hat"].shape == (251, 3) and z["b_hat"][-1, 2] > 0.5
    assert b"offset/z" in rrd.read_bytes()  # the .rrd's offset panel
    plain = tmp_path / "p.rrd"
    assert main([*base, "--out", str(plain), "--npz", str(tmp_path / "p.npz")]) == 0
    assert "offset b_hat" not in capsys.readouterr().out
    assert b"offset/z" not in plain.read_bytes()
    with np.load(tmp_path / "p.npz") as z:
        assert "b_hat" not in z.files


@pytest.mark.parametrize(("argv", "words"), [
    (["--plant", "manipulator", "--adapt-offset"], "no constant force"),
    (["--adapt-offset", "2"], "no constant force"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--adapt-offset", "-1"], "positive rate"),
])
def test_the_refusals_are_one_line_and_exit_2(argv: list[str], words: str,
                                              capsys: Any) -> None:
    from clfadapt.run.cli import main

    assert main([*argv, "--duration", "0.1", "--no-record"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]


def test_the_sweep_takes_it_on_arms_only() -> None:
    from clfadapt.experiments import sweep
    from clfadapt.experiments.sweep_arm import settings
    from clfadapt.experiments.sweep_cli import main as sweep_main

    cfg = sweep.make_config("model", model=str(ARM7_XML), ee="ee", adapt_offset="auto")
    params = {"C": np.zeros((3, 3)).tolist(), "offset": [0.01, 0.0, 0.0]}
    assert settings(params, cfg, None, 0, 7).adapt_offset == "auto"
    assert sweep.config_dict(cfg)["adapt_offset"] == "auto"
    assert "adapt_offset" not in sweep.config_dict(sweep.make_config("model",
                                                                     model=str(ARM7_XML),
                                                                     ee="ee"))
    with pytest.raises(ConfigurationError, match="--model arm"):
        sweep.make_config("ode", adapt_offset=1.0)
    assert sweep_main(["--adapt-offset", "--n", "1"]) == 2


# --- a motor the arm cannot lose ------------------------------------------------------------------

def _gravity_at_rest(robot: Any) -> np.ndarray:
    """qfrc_bias at the start pose at rest, on every dof (the engine's own)."""
    d = mujoco.MjData(robot.model)
    robot.set_start(d)
    d.qvel[:] = 0.0
    mujoco.mj_forward(robot.model, d)
    return d.qfrc_bias.copy()


def test_arm7_shoulder_and_elbow_losses_are_predicted(arm7: Any) -> None:
    """arm7: one motor per joint, so the load left by motor j's loss is joint j's own gravity
    torque (the engine's qfrc_bias at rest); motors 2 and 4 carry more than their joints'
    frictionloss can hold, the others do not (the wrist: less than its 0.1 N m)."""
    g = _gravity_at_rest(arm7)
    predicted = {}
    for j in range(1, 8):
        falls = gravity_unheld(arm7, parse_faults([f"motor{j}:off@1"], 7))
        dof = int(arm7.dofs[j - 1])
        holds = abs(g[dof]) <= arm7.fric[dof] or abs(g[dof]) <= 1e-9 * np.linalg.norm(g)
        assert (not falls) == holds, j
        if falls:
            predicted[j] = falls[0]
            assert falls[0].residual == pytest.approx(abs(g[dof]), rel=1e-9)
            assert falls[0].joint == arm7.joint_name(int(arm7.joints[j - 1]))
    assert sorted(predicted) == [2, 4]
    w = check_run(arm7, ArmSettings(faults=parse_faults(["motor2:off@3"], 7))).warnings
    assert len(w) == 1 and "motor2" in w[0] and "will fall" in w[0] and "joint2" in w[0]
    assert "\n" not in w[0]
    with pytest.raises(ConfigurationError, match="will fall"):
        check_run(arm7, ArmSettings(faults=parse_faults(["motor4:off@3"], 7)), strict=True)
    assert not check_run(arm7, ArmSettings(faults=parse_faults(["motor7:off@3"], 7))).warnings
    for spec in ("motor2:stuck@3", "motor2:gain=0.5@3"):  # the motor still gives a torque
        assert gravity_unheld(arm7, parse_faults([spec], 7)) == []
    assert len(gravity_unheld(arm7, parse_faults(["motor2:gain=0@3"], 7))) == 1


def test_dry_friction_that_holds_the_load_is_no_fall(tmp_path: Path) -> None:
    """A joint whose frictionloss exceeds its gravity torque holds the pose: not predicted."""
    rng = np.random.default_rng(11)
    p = tmp_path / "arm.xml"
    p.write_text(random_arm(rng, 3, joint_extra='frictionloss="200"'))
    robot = well_posed(p, rng, 3, "xyz")
    assert gravity_unheld(robot, parse_faults(["motor1:off@0"], 3)) == []


@pytest.mark.parametrize("seed", [0, 2])
def test_random_serial_arm_falls_as_predicted(tmp_path: Path, seed: int) -> None:
    """A random 4-dof arm without joint limits: each motor's loss is predicted with its
    joint's gravity torque; the run with motor 2 off falls (runaway) after the fault and its
    message names the prediction (the Python loop and the compiled step alike)."""
    rng = np.random.default_rng(seed)
    p = tmp_path / "arm.xml"
    p.write_text(random_arm(rng, 4))
    robot = well_posed(p, rng, 4, "xyz")
    g = _gravity_at_rest(robot)
    for j in range(1, 5):
        falls = gravity_unheld(robot, parse_faults([f"motor{j}:off@0.5"], 4))
        assert len(falls) == 1 and falls[0].limit is None
        assert falls[0].residual == pytest.approx(abs(g[int(robot.dofs[j - 1])]), rel=1e-9)
    s = ArmSettings(duration=3.0, faults=parse_faults(["motor2:off@0.5"], 4),
                    fault_mode="known")
    for compiled in (False, "wait"):
        res = simulate_arm(robot, s, compiled=compiled)
        assert res.status == "diverged" and res.t[-1] > 0.5
        assert "predicted at the start: motor2" in res.message
        assert "the arm fell" in res.message


def test_a_closed_chain_with_a_spare_motor_survives() -> None:
    """The planar manipulator (3 motors, 2 dofs, closed by connect loops) read by from_mjcf,
    with gravity turned into its plane: no single motor's loss leaves a load (the loops and
    the other two motors carry it), although its passive joints carry gravity torque that no
    motor drives directly (the loops' rows count); two motors lost leave one, which cannot
    hold a 2-dof mechanism."""
    from clfadapt.robots.base import MODELS_DIR

    pm = from_mjcf(MODELS_DIR / "planar_pm" / "scene.xml", ee="ee", axes="xy")
    pm.model.opt.gravity[:] = (0.0, -9.81, 0.0)
    g = _gravity_at_rest(pm)[pm.dofs]
    assert float(np.linalg.norm(g)) > 0.1
    for j in range(1, pm.k + 1):
        assert gravity_unheld(pm, parse_faults([f"motor{j}:off@1"], pm.k)) == []
    two = gravity_unheld(pm, parse_faults(["motor1:off@1", "motor2:off@2"], pm.k))
    assert [f.fault.motor for f in two] == [2]


def test_the_command_line_warns_of_the_fall_and_the_summary_says_so(capsys: Any) -> None:
    """sims/paper.py with arm7's motor 2 off: one warning line on stderr before the run, the
    summary's "predicted at the start" row, and the run goes on (exit 0 over 0.2 s)."""
    from clfadapt.run.cli import main

    rc = main(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.2", "--fault",
               "motor2:off@0.1", "--fault-mode", "known", "--no-record"])
    cap = capsys.readouterr()
    assert rc == 0
    lines = [ln for ln in cap.err.splitlines() if "will fall" in ln]
    assert len(lines) == 1 and lines[0].startswith("paper.py: warning: ")
    assert "predicted at the start" in cap.out and "motor2" in cap.out
