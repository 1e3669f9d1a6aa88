"""The encoder's quantization in the law (clfadapt.taskspace.quantized, issue 24: less chatter
through encoders): on only with an encoder, its widths against independent computations, and
the torque's TV falling on the encoder run while |X1| stays within its target."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.run.scenarios import Scenario, make_view, run
from clfadapt.sim.sensors import EncoderSensor
from clfadapt.taskspace.law import TaskSpaceLaw
from clfadapt.taskspace.law_compiled import Unsupported, pack_law
from clfadapt.taskspace.quantized import cell_radius, known_sign, sign_width
from clfadapt.taskspace.state import TaskSpaceState

FC, B, VEPS = 0.05, 0.02, 1e-2


def _law(**kw: Any) -> TaskSpaceLaw:
    from clfadapt.taskspace.friction import FrictionModel

    return TaskSpaceLaw(gamma=1e4, friction=FrictionModel([FC] * 3, [B] * 3, VEPS), **kw)


def _a_reference(x: np.ndarray, M: np.ndarray, J: np.ndarray, sigma_v: float | None,
                 cover: bool) -> float:
    """a of Proposition 1 (worst case, Chat = 0, bias = 0) in numpy, written out from the
    docstrings: th_j = sgn tanh((|qd| - s_j) / s_j) beyond s_j = sigma_v |J_j|, else 0."""
    P = np.array([[2, 0, 1, 0], [0, 2, 0, 1], [1, 0, 3, 0], [0, 1, 0, 3]], float)
    vx = 2.0 * P @ x
    w = np.linalg.solve(M, vx[2:])
    qd = J @ x[2:]
    if sigma_v is None:
        th = np.tanh(qd / VEPS)
    else:
        s = sigma_v * np.linalg.norm(J, axis=1)
        th = np.where(np.abs(qd) > s, np.sign(qd) * np.tanh((np.abs(qd) - s) / s), 0.0)
    f = FC * th + B * qd
    g = J @ w
    rho_f = float(np.sum(np.abs(g) * FC * (1.0 - np.abs(th)))) if cover else 0.0
    u = x[2:]
    return float(vx[:2] @ x[2:] - w @ (J.T @ f) + 0.5 * abs(w[0] * u[0]) + abs(w[1] * u[1])
                 + rho_f)


def test_known_sign_is_zero_in_its_band_odd_and_tanh_beyond() -> None:
    s = 6e-4
    assert known_sign(0.0, s) == 0.0 and known_sign(0.99 * s, s) == 0.0
    assert known_sign(-s, s) == 0.0
    assert known_sign(2 * s, s) == pytest.approx(math.tanh(1.0), rel=1e-12)
    assert known_sign(-3 * s, s) == pytest.approx(-math.tanh(2.0), rel=1e-12)
    assert known_sign(1.0, s) == pytest.approx(1.0, abs=1e-12)
    # continuous at the band's edge, Lipschitz with 1 / s
    q = np.linspace(-5 * s, 5 * s, 4001)
    th = np.array([known_sign(v, s) for v in q])
    assert np.max(np.abs(np.diff(th)) / np.diff(q)) <= 1.0 / s * (1 + 1e-9)
    assert sign_width(1.3e-4, 3.0, 4.0) == pytest.approx(5.0 * 1.3e-4, rel=1e-15)


@pytest.mark.parametrize("sigma_v, gated", [(None, False), (1.3e-4, False), (1.3e-4, True)])
def test_the_law_matches_its_formula(sigma_v: float | None, gated: bool) -> None:
    rng = np.random.default_rng(5)
    law = _law(velocity_std=sigma_v)
    if gated:
        law.set_quantization(sigma_v, lambda: True)
    for _ in range(40):
        x = np.concatenate((rng.normal(0, 1e-4, 2), rng.normal(0, 4e-4, 2)))
        J = rng.normal(0, 5.0, (3, 2))
        A = rng.normal(0, 1, (2, 2))
        M = A @ A.T + np.eye(2)
        out = law(TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2)), np.zeros((2, 2)))
        assert out.a == pytest.approx(_a_reference(x, M, J, sigma_v, not gated),
                                      rel=1e-9, abs=1e-15)


def test_off_without_the_option_and_refused_by_the_compiled_law() -> None:
    with pytest.raises(ConfigurationError, match="std must be > 0"):
        _law(velocity_std=0.0)
    plain, quiet = _law(), _law()
    quiet.set_quantization(None, lambda: False)  # a gate that never fires: the same law
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = rng.normal(0, 1e-3, 4)
        st = TaskSpaceState(x[:2], x[2:], np.eye(2) * 0.6, rng.normal(0, 5, (3, 2)),
                            rng.normal(0, 0.1, 2))
        a, b = plain(st, np.eye(2)), quiet(st, np.eye(2))
        assert a.tau.tolist() == b.tau.tolist() and a.a == b.a
    from clfadapt.taskspace.controller import TaskSpaceController

    c = TaskSpaceController(gamma=1.0)
    pack_law(c, 3)  # packs
    c.set_quantization(1e-4)
    pack_law(c, 3)  # the known sign alone is compiled (tests/test_compiled_estimator.py)
    c.set_quantization(1e-4, lambda: False)  # a gate that is not the kernel's encoders'
    with pytest.raises(Unsupported, match="quantized friction"):
        pack_law(c, 3)


def _arrays(sc: Scenario) -> tuple[Any, Any]:
    res = run(sc)
    return res, np.concatenate((res.x, res.tau), axis=1)


def test_only_encoder_runs_change_and_tracking_has_no_gate() -> None:
    """The option changes nothing without an encoder (bit for bit, noise + the filter, and
    exact sensing); with an encoder it changes the run, and only regulation gets the gate."""
    for kw in ({"noise": (1e-5, 1e-3), "estimator": "kalman"}, {}):
        _, a = _arrays(Scenario(plant="manipulator", duration=0.5, **kw))
        _, b = _arrays(Scenario(plant="manipulator", duration=0.5, quantized_friction=False,
                                **kw))
        assert a.tobytes() == b.tobytes()
    enc = {"encoder": 65536, "estimator": "kalman", "duration": 0.5}
    res_on, a = _arrays(Scenario(plant="manipulator", **enc))
    _, b = _arrays(Scenario(plant="manipulator", quantized_friction=False, **enc))
    assert a.tobytes() != b.tobytes()
    assert "target's count cell" in res_on.meta["quantization"]
    track = run(Scenario(plant="manipulator", reference="circle:0.03,0.5",
                         x0=np.zeros(4), **enc))
    assert "friction sign" in track.meta["quantization"]
    assert "count cell" not in track.meta["quantization"]


def test_sigma_v_is_the_filters_velocity_error_under_uniform_rounding() -> None:
    """sigma_v (the stage's noise_level: a Lyapunov equation on the steady gain) against a
    Monte Carlo run of the same filter on its own model (d a random walk of intensity q) seen
    through uniform white rounding of the stated variance dq^2 / 12 (through the LS map), and
    sigma_j = sigma_v |J_j| against the std of J_j e over the two axes' errors."""
    from clfadapt.sim.estimator_stage import make_estimator

    dt, sp = 1e-3, 4.88e-6
    stage = make_estimator(dt, (sp, 0.0), velocity_measured=False)
    sv = stage.noise_level()[1]
    kf = stage.kalman
    rng = np.random.default_rng(0)
    n_s = 80_000
    h = math.sqrt(3.0) * sp  # uniform on [-h, h]: variance sp^2
    noise = rng.uniform(-h, h, (n_s, 2))
    w = rng.normal(0.0, math.sqrt(kf.q * dt), (n_s, 2))
    p = np.zeros(2)
    v = np.zeros(2)
    d = np.zeros(2)
    err = np.empty((n_s, 2))
    for i in range(n_s):
        d = d + w[i]
        v = v + dt * d
        p = p + dt * v
        est = kf.step(p[0] + noise[i, 0], p[1] + noise[i, 1], 0.0, 0.0, 0.0, 0.0)
        err[i] = (est[2] - v[0], est[3] - v[1])
    err = err[5000:]
    assert np.std(err[:, 0]) == pytest.approx(sv, rel=0.06)
    assert np.std(err[:, 1]) == pytest.approx(sv, rel=0.06)
    Jj = np.array([3.1, -3.4])
    assert np.std(err @ Jj) == pytest.approx(sign_width(sv, *Jj), rel=0.06)
    assert 1.0e-4 < sv < 1.6e-4  # 1.3e-4 m/s at 65536 CPR, the stated 4.88e-6 m


def test_cell_radius_against_the_exact_counts() -> None:
    """R_cell (first order) against the farthest sampled point whose exact counts (the
    analytic IK, rounded) are the target's; and the sensor's gate on the real mechanism."""
    view = make_view("manipulator")
    view.reset("home")
    sensor = EncoderSensor(view, 65536)
    R = sensor.target_cell_radius()
    dq = sensor.dq
    tgt = np.asarray(view.target, dtype=float)
    nt = np.round(view.inverse_kinematics(tgt)[0] / dq)
    g = np.linspace(-30e-6, 30e-6, 121)
    best = 0.0
    for gx in g:
        for gy in g:
            q = view.inverse_kinematics(tgt + np.array((gx, gy)))[0]
            if np.array_equal(np.round(q / dq), nt):
                best = max(best, math.hypot(gx, gy))
    assert best <= R * (1 + 1e-3) and best >= R - 0.5e-6 * math.sqrt(2)  # grid 0.5 um
    assert 15e-6 < R < 25e-6  # a cell of 20.7 um strips
    f = view.inverse_kinematics(tgt)[0] / dq - nt
    assert cell_radius(sensor._jacobian_at(tuple(tgt)), f, dq) == R
    assert cell_radius(sensor._jacobian_at(tuple(tgt)), f + 0.25, dq) != pytest.approx(R)
    view.set_task_state(tgt)
    sensor.reset()
    sensor.measure(0.0, 0.0, 0.0, 0.0, 0.0)
    assert sensor.at_target_cell()
    view.set_task_state(tgt + np.array((3.0 * R, 0.0)))
    sensor.measure(1e-3, 0.0, 0.0, 0.0, 0.0)
    assert not sensor.at_target_cell()


def test_tv_drops_on_the_encoder_run_and_x1_stays_within_target() -> None:
    """The table's encoder row (C1 from home + (5, -2) cm, 65536 CPR + the Kalman filter,
    30 s): measured 260.2 N m/s / 0.0105 mm with the old treatment, 152.5 / 0.0083 with the
    new. The test asks TV <= 200 and a third less than the old, and the mean |X1| over the
    last 5 s <= 0.02 mm (the issue's target; R_cell = 20.0 um bounds it while gated)."""
    out = {}
    for on in (True, False):
        res = run(Scenario(plant="manipulator", encoder=65536, estimator="kalman",
                           duration=30.0, quantized_friction=on))
        tv = float(np.abs(np.diff(res.tau, axis=0)).sum() / 30.0)
        sel = res.t >= 25.0
        out[on] = (tv, float(np.mean(np.hypot(res.x[sel, 0], res.x[sel, 1]))))
    assert out[True][0] <= 200.0 and out[True][0] <= (2.0 / 3.0) * out[False][0]
    assert out[True][1] <= 0.02e-3
    assert out[False][0] > 200.0  # the old treatment misses the target (260)


@pytest.mark.parametrize("extra, noted", [([], True), (["--encoder", "65536"], False)])
def test_the_flag_turns_it_off_and_says_where_it_does_nothing(
        extra: list[str], noted: bool, capsys: pytest.CaptureFixture[str]) -> None:
    """``--quantized-friction off``: the summary loses its quantization row; without an
    encoder the flag is a note (it changes nothing there)."""
    from clfadapt.run.cli import main

    base = ["--plant", "manipulator", "--duration", "0.05", "--no-record", *extra]
    assert main([*base, "--quantized-friction", "off"]) == 0
    out, err = capsys.readouterr()
    assert ("note: --quantized-friction off changes nothing" in err) is noted
    assert "quantization" not in out
    assert main(base) == 0
    out, _ = capsys.readouterr()
    assert ("friction sign beyond" in out) is not noted
