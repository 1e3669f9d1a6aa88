"""Composite adaptation (issue 24, "Chat learns nothing once the estimator is on"): Chat' is
driven by the estimator's prediction error M d^ as well as by the tracking error
(``--composite KAPPA``, :mod:`clfadapt.taskspace.law`, "Composite adaptation").

Its sign against an independent computation (the prediction error of the law's own model on a
plant with the true C), what Theorem 1 keeps (the extra term of W' is -kappa |Ctilde u|^2), its
composition with the guards and the anti-windup, the refusals, and the measurement: on the 3 cm
circle through encoders and the Kalman filter Chat ends ~96% off with the gradient law alone
and within a few % with the composite term, the tracking no worse; on the whole robot the
fault is still found within 100 ms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.run.scenarios import Scenario, run
from clfadapt.taskspace.guard import AdaptGuard
from clfadapt.taskspace.law import COMPOSITE_RATE, TaskSpaceLaw, composite_kappa

CIRCLE = {"reference": "circle:0.03,0.5", "x0": np.zeros(4), "duration": 20.0,
          "rms_window": (10.0, 20.0), "encoder": 65536, "estimator": "kalman"}
WHOLE = {"reference": "circle:0.03,0.5", "x0": np.zeros(4), "faults": ("motor1:off@5",),
         "fault_mode": "detect", "duration": 20.0, "rms_window": (6.0, 20.0),
         "encoder": 65536, "estimator": "kalman", "model_error": 20.0, "seed": 3,
         "payload": (0.5, 3.0), "torque_limit": 0.5, "adapt_guard": "projection"}

# one sample of the kernel: a non-trivial error state, a reference, an SPD M, 3 motors
X = (0.004, -0.003, 0.02, 0.05)
REF_V, REF_A = (0.03, -0.07), (0.2, 0.1)
M = [[1.3, 0.2], [0.2, 0.9]]
J = [[0.3, 0.1], [-0.2, 0.4], [0.1, -0.3]]
BIAS = [0.05, -0.02]
CHAT = (1.5, 0.5, 2.0, 3.0)
C_TRUE = np.array([[1.0, 2.0], [3.0, 4.0]])
GAMMA = np.array([[2.0, 0.5], [0.5, 1.0]])


def _rates(law: TaskSpaceLaw) -> tuple[list[float], np.ndarray]:
    tau, d11, d12, d21, d22, *_ = law.track_floats(*X, *REF_V, *REF_A, M, J, BIAS, *CHAT)
    return tau, np.array([[d11, d12], [d21, d22]])


def _prediction_error(law: TaskSpaceLaw, tau: list[float]) -> np.ndarray:
    """M xdd of a plant with the true C minus the law's prediction, in numpy from the module
    docstring's plant (no friction, healthy): J^T tau - bias - C xdot - F_pred."""
    u = np.array(X[2:]) + np.array(REF_V)
    true = np.array(J).T @ np.array(tau) - np.array(BIAS) - C_TRUE @ u
    return true - np.array(law.predicted_force(tau, *CHAT))


@pytest.mark.parametrize("feedforward", [True, False])
def test_one_step_is_minus_kappa_gamma_e_u_against_numpy(feedforward: bool) -> None:
    """Chat' = (the gradient law's) - kappa Gamma e u^T, e the prediction error; and e is
    (Chat - C) u, so the extra rate descends |Ctilde u|^2 / 2 and adds -kappa |Ctilde u|^2
    to W' (Theorem 1's extra term, computed here by hand)."""
    kappa = 0.07
    plain = TaskSpaceLaw(gamma=GAMMA, feedforward=feedforward)
    plain.keep_mismatch = True
    tau, grad = _rates(plain)
    e = _prediction_error(plain, tau)
    u = np.array(X[2:]) + np.array(REF_V)
    Ct = np.array(CHAT).reshape(2, 2) - C_TRUE
    np.testing.assert_allclose(e, Ct @ u, rtol=1e-12, atol=1e-15)  # e = Ctilde u
    comp = TaskSpaceLaw(gamma=GAMMA, feedforward=feedforward, composite=kappa)
    comp.residual = lambda: (float(e[0]), float(e[1]))
    tau2, rate = _rates(comp)
    assert tau2 == tau  # the command is the gradient law's, bit for bit
    expect = grad - kappa * GAMMA @ np.outer(e, u)
    np.testing.assert_allclose(rate, expect, rtol=1e-12, atol=1e-15)
    extra = rate - grad
    dW = float(np.sum(Ct * (np.linalg.inv(GAMMA) @ extra)))  # tr(Ctilde^T Gamma^-1 extra)
    assert dW == pytest.approx(-kappa * float(Ct @ u @ (Ct @ u)), rel=1e-10)
    assert dW < 0.0
    # a small step of the extra rate alone lowers the prediction error |Ctilde u|
    Ct2 = Ct + 1e-3 * extra
    assert np.linalg.norm(Ct2 @ u) < np.linalg.norm(Ct @ u)


def test_a_zero_residual_leaves_the_gradient_law_bit_for_bit() -> None:
    plain = TaskSpaceLaw(gamma=GAMMA, feedforward=True)
    comp = TaskSpaceLaw(gamma=GAMMA, feedforward=True, composite=0.01)
    comp.residual = lambda: (0.0, 0.0)
    assert comp.track_floats(*X, *REF_V, *REF_A, M, J, BIAS, *CHAT) \
        == plain.track_floats(*X, *REF_V, *REF_A, M, J, BIAS, *CHAT)


def test_the_guards_and_the_anti_windup_map_the_sum() -> None:
    e = (0.3, -0.2)
    kw = {"gamma": GAMMA, "feedforward": True}
    comp = TaskSpaceLaw(composite=0.05, **kw)
    comp.residual = lambda: e
    _, raw = _rates(comp)
    c = np.array(CHAT).reshape(2, 2)
    for guard in (AdaptGuard("sigma", gamma=GAMMA, sigma=0.1),
                  AdaptGuard("projection", gamma=GAMMA, bound=float(np.linalg.norm(c))),
                  AdaptGuard("deadzone", gamma=GAMMA, deadzone=1.0)):
        comp.set_guard(guard)
        _, got = _rates(comp)
        np.testing.assert_array_equal(got, guard.rates_numpy(np.array(X), c, raw))
    # the projection at its bound removes the outward part of the composite rate too
    comp.set_guard(AdaptGuard("projection", gamma=GAMMA, bound=float(np.linalg.norm(c))))
    _, got = _rates(comp)
    assert float(np.sum(c * got)) <= 1e-12
    # anti-windup: a command beyond the motors' limit freezes both terms
    aw = TaskSpaceLaw(composite=0.05, anti_windup=1e-6, **kw)
    aw.residual = lambda: e
    tau, got = _rates(aw)
    assert max(abs(v) for v in tau) > 1e-6 and not got.any()


def test_the_law_refuses_a_bad_kappa_and_a_missing_residual() -> None:
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ConfigurationError, match="kappa must be positive"):
            TaskSpaceLaw(composite=bad)
    with pytest.raises(ConfigurationError, match="needs the estimator's residual"):
        _rates(TaskSpaceLaw(feedforward=True, composite=0.01))


def test_the_scenario_refuses_it_without_the_estimator() -> None:
    with pytest.raises(ConfigurationError, match="--composite needs --estimator kalman"):
        Scenario(plant="manipulator", encoder=65536, composite=0.01).validate()
    with pytest.raises(ConfigurationError, match="--composite needs --estimator kalman"):
        Scenario(plant="ode", composite=0.01).validate()
    with pytest.raises(ConfigurationError, match="--composite KAPPA must be positive"):
        Scenario(plant="manipulator", encoder=65536, estimator="kalman",
                 composite=-0.1).validate()
    Scenario(plant="manipulator", encoder=65536, estimator="kalman",
             composite=0.01).validate()
    with pytest.raises(ConfigurationError, match="give a moving --reference or --composite KAP"):
        Scenario(plant="manipulator", encoder=65536, estimator="kalman",
                 composite="auto").validate()


def test_the_default_kappa_is_a_rate() -> None:
    """kappa = COMPOSITE_RATE / (Gamma v^2), v the path's top speed: 0.0113 on the
    manipulator's 3 cm circle (Gamma 1e4), the same for a short run (its ramp-in does not make
    it large), and in the reduced plant's paper units (Gamma 1) 1e4 times larger for the same
    speed."""
    sc = Scenario(plant="manipulator", composite="auto", **CIRCLE)
    v = 0.03 * math.pi  # R omega, reached after the first period's ramp
    k = sc.composite_kappa()
    assert k == pytest.approx(COMPOSITE_RATE / (1e4 * v * v), rel=1e-3)
    assert k == pytest.approx(0.0113, abs=5e-5)
    short = Scenario(plant="manipulator", composite="auto", **{**CIRCLE, "duration": 0.05})
    assert short.composite_kappa() == k
    assert composite_kappa(1.0, v * v) == pytest.approx(1e4 * composite_kappa(1e4, v * v))
    assert Scenario(plant="manipulator", composite=0.02, **CIRCLE).composite_kappa() == 0.02
    assert Scenario(plant="manipulator", **CIRCLE).composite_kappa() is None
    with pytest.raises(ConfigurationError, match="positive Gamma"):
        composite_kappa(0.0, 1.0)


def test_the_rate_rule_serves_the_reduced_plant() -> None:
    """The reduced plant (paper units, Gamma = 1): a kappa tuned for the manipulator (0.01)
    learns nothing in 20 s, the rate rule's learns C."""
    kw = {"noise": (1e-4, 1e-3), "estimator": "kalman", "reference": "circle:0.5,0.2",
          "x0": np.zeros(4), "duration": 20.0}
    err = {c: _chat_err(run(Scenario(plant="mujoco", composite=c, **kw)))
           for c in (None, 0.01, "auto")}
    assert err[None] > 0.9 and err[0.01] > 0.9
    assert err["auto"] < 0.05


@pytest.mark.parametrize(("args", "match"), [
    (["--composite", "0.01"], "--composite needs --estimator kalman"),
    (["--composite"], "--composite needs --estimator kalman"),
    (["--composite", "-1", "--encoder", "65536", "--estimator", "kalman"],
     "must be positive"),
    (["--composite", "0.01", "--encoder", "65536", "--estimator", "kalman", "--peer", "pd"],
     "--composite is the CLF law's adaptation, not a peer's"),
    (["--composite", "--encoder", "65536", "--estimator", "kalman"],
     "give a moving --reference or --composite KAPPA"),
    (["--composite", "x", "--encoder", "65536", "--estimator", "kalman"],
     "argument --composite: malformed number 'x'"),
])
def test_the_cli_refuses_with_one_line_and_exit_2(
        args: list[str], match: str, tmp_path, capsys, monkeypatch) -> None:
    from clfadapt.run.cli import main

    monkeypatch.chdir(tmp_path)
    try:
        rc = main(["--plant", "manipulator", *args, "--duration", "0.01", "--npz", "r.npz"])
    except SystemExit as exc:
        rc = int(exc.code)  # type: ignore[arg-type]
    err = capsys.readouterr().err
    assert rc == 2 and match in err and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_the_cli_default_kappa_and_the_arm_needs_the_estimator(capsys) -> None:
    from clfadapt.robots.mjcf import ARM7_XML
    from clfadapt.run.cli import build_parser, main

    p = build_parser()
    assert p.parse_args([]).composite is None
    assert p.parse_args(["--composite"]).composite == "auto"
    assert p.parse_args(["--composite", "0.2"]).composite == 0.2
    assert p.parse_args(["--composite", "auto"]).composite == "auto"
    rc = main(["--model", str(ARM7_XML), "--ee", "ee", "--composite", "--duration", "0.01",
               "--no-record"])
    err = capsys.readouterr().err  # an arm takes it (tests/test_arm_composite.py), not alone
    assert rc == 2 and "it needs --estimator kalman" in err, err
    assert len(err.strip().splitlines()) == 1, err


def test_the_compiled_step_names_it() -> None:
    """A run with the option never takes the compiled step with it ignored: the compiled law
    refuses it by name without the estimator stage's residual, and with it the compiled run
    is the Python loop's, bit for bit."""
    from clfadapt.run.scenarios import run_engine
    from clfadapt.taskspace.law_compiled import Unsupported, pack_law

    with pytest.raises(Unsupported, match="the composite adaptation"):
        pack_law(TaskSpaceLaw(feedforward=True, composite=0.01), 3)
    sc = Scenario(plant="manipulator", duration=0.05, encoder=65536, estimator="kalman",
                  composite=0.01, reference="circle:0.03,0.5", x0=np.zeros(4))
    res = run_engine(sc, compiled="wait")
    if res.meta["loop"] == "compiled":  # the compiled step is built here
        py = run_engine(sc)
        assert np.array_equal(res.c_hat, py.c_hat) and np.array_equal(res.tau, py.tau)
    else:
        assert res.meta["loop"].startswith("python (")


def _chat_err(res) -> float:
    ch = res.c_hat.reshape(-1, 4)[-1]
    return float(np.linalg.norm(ch - res.c_true.reshape(-1)) / np.linalg.norm(res.c_true))


def _rms(res, t0: float, t1: float) -> float:
    sel = (res.t >= t0) & (res.t <= t1)
    return float(np.sqrt(np.mean(res.x[sel, 0] ** 2 + res.x[sel, 1] ** 2)))


def test_chat_learns_through_the_estimator_only_with_the_composite_term() -> None:
    """The issue's measurement: C1 on the 3 cm circle through encoders + the Kalman filter,
    |Chat - C| / |C| at 20 s ~96% with the gradient law (the disturbance feedforward has
    absorbed (C - Chat) xdot), within 5% with the composite term; the RMS over 10-20 s no
    worse, and W at 20 s lower."""
    grad = run(Scenario(plant="manipulator", **CIRCLE))
    comp = run(Scenario(plant="manipulator", composite="auto", **CIRCLE))
    assert grad.status == comp.status == "completed"
    assert _chat_err(grad) > 0.9
    assert _chat_err(comp) < 0.05
    assert _rms(comp, 10.0, 20.0) <= _rms(grad, 10.0, 20.0)
    assert comp.W[-1] < grad.W[-1]


def test_the_whole_robot_still_finds_the_fault() -> None:
    """The whole robot with the composite term: motor 1 found within 100 ms, no wrong
    isolation, RMS <= 0.3 mm, Chat closer to C than the gradient law's; without the payload
    (which the circle cannot tell from a skew C, law.py) within 20% of C."""
    from clfadapt.io.fault_summary import fault_figures

    errors = []
    for kw, bound in ((WHOLE, 0.6), ({k: v for k, v in WHOLE.items() if k != "payload"}, 0.2)):
        res = run(Scenario(plant="manipulator", composite="auto", **kw))
        ff = fault_figures(res)
        assert res.status == "completed"
        assert ff.detected_motor == 1 and not ff.wrong_isolation
        assert 0.0 < ff.detection_time - ff.fault_time <= 0.1
        assert _rms(res, 6.0, 20.0) <= 0.3e-3
        assert _chat_err(res) < bound
        errors.append(res.c_hat.reshape(-1, 2, 2)[-1] - res.c_true)
    # with the payload, Chat - C is the skew m omega R (R the rotation by +90 degrees, m the
    # 0.5 kg, omega = pi on the 0.5 Hz circle) and little else
    E = errors[0]
    assert 0.5 * (E[1, 0] - E[0, 1]) == pytest.approx(0.5 * math.pi, rel=0.15)
    assert abs(E[0, 0]) + abs(E[1, 1]) + abs(E[0, 1] + E[1, 0]) < 0.5


def test_the_summary_says_so() -> None:
    from clfadapt.io.summary import _realism_rows

    res = run(Scenario(plant="manipulator", composite=0.02, duration=0.05, **{
        k: v for k, v in CIRCLE.items() if k not in ("duration", "rms_window")}))
    rows = dict(_realism_rows(res))
    assert rows["adaptation"].startswith("composite, kappa 0.02: Chat' = -Gamma (w + kappa")
    auto = run(Scenario(plant="manipulator", composite="auto", duration=0.05, **{
        k: v for k, v in CIRCLE.items() if k not in ("duration", "rms_window")}))
    assert dict(_realism_rows(auto))["adaptation"].startswith(
        "composite, kappa 0.0113 (rate rule") and "rate rule" in auto.meta["adaptation"]
    plain = run(Scenario(plant="manipulator", duration=0.05, **{
        k: v for k, v in CIRCLE.items() if k not in ("duration", "rms_window")}))
    assert "adaptation" not in dict(_realism_rows(plain)) and "adaptation" not in plain.meta


def test_the_whole_robot_on_a_path_that_tells_mass_from_c() -> None:
    """On the Lissajous figure (acceleration uncorrelated with velocity) the payload no longer
    looks like C: the whole robot's Chat ends within 20% of C (the issue's target), the
    faulty motor believed off at the end, RMS <= 0.3 mm. On mujoco 4.1.0 (measured) the right
    motor is isolated first (the gradient law isolates motor 2 first, in error); mujoco 4.0.1
    (the oldest pin) isolates motor 2 at 5.111 s and swaps it for motor 1 at 5.141 s."""
    import mujoco

    from clfadapt.io.fault_summary import fault_figures

    kw = {**WHOLE, "reference": "lissajous:0.02,0.02,0.5,1"}
    res = run(Scenario(plant="manipulator", composite="auto", **kw))
    ff = fault_figures(res)
    assert res.status == "completed"
    assert res.extras["health_believed"][-1].tolist() == [0.0, 1.0, 1.0]
    if mujoco.__version__ == "4.1.0":
        assert ff.detected_motor == 1 and not ff.wrong_isolation
    assert _chat_err(res) < 0.2
    assert _rms(res, 6.0, 20.0) <= 0.3e-3
