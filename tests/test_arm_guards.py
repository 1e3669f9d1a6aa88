"""The sigma-modification and the dead zone on arms (``--adapt-guard sigma|deadzone`` with
``--model``): :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND` ``leak`` / ``deadzone``,
:func:`clfadapt.sim.arm_loop.arm_deadzone`, the CLI; m = 2 (arm7, axes xy) and m = 3.

The oracles: the leak's one step by hand at rest, the docstring's inequality for its extra
term tr(E^T Gamma^-1 D) on a run (D read off the law with and without the leak), the dead
zone's freeze sample by sample against the state the law saw, the rule's d0 recomputed from
Jx.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_loop
from clfadapt.sim.arm_loop import ArmSettings, arm_deadzone, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.taskspace.estimator_nd import task_noise
from clfadapt.taskspace.law_nd import TaskSpaceLawND

AXES = ["xyz", "xy"]


@pytest.fixture(scope="module", params=AXES)
def arm7(request: Any) -> Any:
    return from_mjcf(ARM7_XML, ee="ee", axes=request.param)


def _inputs(m: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, m))
    M = A @ A.T + m * np.eye(m)
    J = rng.normal(size=(m + 2, m))
    return (rng.normal(size=m) * 0.01, rng.normal(size=m) * 0.01, rng.normal(size=m) * 0.1,
            rng.normal(size=m), M, J, rng.normal(size=m), rng.normal(size=(m, m)))


# == the law ===============================================================================

@pytest.mark.parametrize("m", [2, 3])
def test_the_leak_at_rest_is_minus_sigma_chat_one_step_by_hand(m: int) -> None:
    """At rest (X = 0, xdot_d = 0: the regressor u = 0, so R = 0) Chat' = -sigma Chat, and one
    explicit-Euler step of dt gives (1 - sigma dt) Chat: towards 0 at rate sigma."""
    sigma, dt = 0.7, 2e-3
    _, _, _, _, M, J, bias, C0 = _inputs(m, 1)
    z = np.zeros(m)
    law = TaskSpaceLawND(m=m, gamma=3.0, leak=sigma)
    out = law(z, z, z, z, M, J, bias, C0)
    C1 = C0 + dt * out.c_hat_dot
    np.testing.assert_array_equal(C1, C0 + dt * (-sigma * C0))  # by hand
    np.testing.assert_allclose(C1, (1.0 - sigma * dt) * C0, rtol=1e-15, atol=1e-16)
    assert np.linalg.norm(C1) < np.linalg.norm(C0)
    bare = TaskSpaceLawND(m=m, gamma=3.0)(z, z, z, z, M, J, bias, C0)
    assert not np.any(bare.c_hat_dot)  # no leak: nothing moves at rest


@pytest.mark.parametrize("m", [2, 3])
def test_the_leak_adds_minus_sigma_chat_to_the_gradient_rate(m: int) -> None:
    X1, X2, xd, xdd, M, J, bias, Ch = _inputs(m, 2)
    sigma = 0.3
    with_leak = TaskSpaceLawND(m=m, gamma=2.0, leak=sigma)(X1, X2, xd, xdd, M, J, bias, Ch)
    bare = TaskSpaceLawND(m=m, gamma=2.0)(X1, X2, xd, xdd, M, J, bias, Ch)
    assert np.any(bare.c_hat_dot)
    np.testing.assert_allclose(with_leak.c_hat_dot - bare.c_hat_dot, -sigma * Ch, rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_array_equal(with_leak.tau, bare.tau)  # the command is untouched
    assert with_leak.V == bare.V and with_leak.a == bare.a


@pytest.mark.parametrize("m", [2, 3])
def test_the_law_dead_zone_freezes_inside_and_not_outside(m: int) -> None:
    X1, X2, xd, xdd, M, J, bias, Ch = _inputs(m, 3)
    nx = float(np.linalg.norm(np.concatenate((X1, X2))))
    bare = TaskSpaceLawND(m=m)(X1, X2, xd, xdd, M, J, bias, Ch)
    inside = TaskSpaceLawND(m=m, deadzone=1.001 * nx)(X1, X2, xd, xdd, M, J, bias, Ch)
    outside = TaskSpaceLawND(m=m, deadzone=0.999 * nx)(X1, X2, xd, xdd, M, J, bias, Ch)
    assert np.any(bare.c_hat_dot)
    assert not np.any(inside.c_hat_dot)
    np.testing.assert_array_equal(outside.c_hat_dot, bare.c_hat_dot)
    np.testing.assert_array_equal(inside.tau, bare.tau)


@pytest.mark.parametrize("kw", [{"leak": 0.0}, {"leak": -1.0}, {"deadzone": 0.0},
                                {"deadzone": math.inf}, {"leak": math.nan}])
def test_the_law_refuses_a_guard_that_is_not_positive(kw: dict) -> None:
    with pytest.raises(ConfigurationError, match="must be positive"):
        TaskSpaceLawND(m=3, **kw)


# == the arm loop ==========================================================================

class _Recording(TaskSpaceLawND):
    """The arm loop's law, recording per call (Chat, guarded Chat', Chat' without the leak)."""

    calls: ClassVar[list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = []

    def __call__(self, *args: Any, **kw: Any) -> Any:
        out = super().__call__(*args, **kw)
        leak, self.leak = self.leak, None
        try:
            bare = super().__call__(*args, **kw)
        finally:
            self.leak = leak
        self.calls.append((np.array(args[7]), out.c_hat_dot.copy(), bare.c_hat_dot.copy()))
        return out


def test_the_leaks_extra_term_is_non_positive_where_the_error_is_large(
        arm7: Any, monkeypatch: Any) -> None:
    """arm7, regulation, 1 s, ideal sensing, sigma = 5 /s: on every sample D = Chat' - R =
    -sigma Chat (read off the law), and its term tr(E^T Gamma^-1 D) of W' is <= 0 wherever
    ||E||_G >= ||C||_G, <= -sigma ||E||_G (||E||_G - ||C||_G) and <= sigma (||C||_G^2 -
    ||E||_G^2) / 2 everywhere (TaskSpaceLawND's docstring, "The guards"); the loop integrates
    the guarded rate. Measured: ||E||_G / ||C||_G in [1, 1.011] (xyz, every sample on the
    large side) and [0.9991, 1.0089] (xy, 32 samples there, the term up to 1.8e-5 > 0 off
    it)."""
    sigma = 5.0
    _Recording.calls = []
    monkeypatch.setattr(arm_loop, "TaskSpaceLawND", _Recording)
    res = simulate_arm(arm7, ArmSettings(duration=1.0, adapt_leak=sigma))
    assert res.status == "completed"
    calls = _Recording.calls
    assert len(calls) == res.t.size
    Gi = np.linalg.inv(np.asarray(res.meta["gamma"]))
    C = res.c_true
    nC = math.sqrt(float(np.sum(C * (Gi @ C))))
    dt = res.meta["dt"]
    big = 0
    for i, (ch, guarded, bare) in enumerate(calls):
        np.testing.assert_array_equal(ch, res.c_hat[i])
        D = guarded - bare
        np.testing.assert_allclose(D, -sigma * ch, rtol=1e-9, atol=1e-12)
        E = ch - C
        nE = math.sqrt(float(np.sum(E * (Gi @ E))))
        term = float(np.sum(E * (Gi @ D)))
        tol = 1e-9 * sigma * nC * nC
        assert term <= -sigma * nE * (nE - nC) + tol
        assert term <= 0.5 * sigma * (nC * nC - nE * nE) + tol
        if nE >= nC:
            big += 1
            assert term <= tol
        if i + 1 < res.t.size:
            np.testing.assert_allclose(res.c_hat[i + 1], ch + dt * guarded, rtol=0, atol=1e-14)
    assert big > 10
    assert float(np.linalg.norm(res.c_hat[-1])) > 0.0
    plain = simulate_arm(arm7, ArmSettings(duration=1.0))
    assert np.linalg.norm(res.c_hat[-1]) < np.linalg.norm(plain.c_hat[-1])  # the leak pulls


def _freeze_check(res: Any, X: np.ndarray, d0: float) -> tuple[int, int]:
    """(samples inside, outside): Chat held exactly on every sample whose law-seen |X| < d0,
    and moved on every sample outside whose regressor u = X2 (regulation) is not 0."""
    m = int(res.meta["m"])
    n_in = n_out = 0
    for i in range(res.t.size - 1):
        held = np.array_equal(res.c_hat[i + 1], res.c_hat[i])
        if float(np.linalg.norm(X[i])) < d0:
            n_in += 1
            assert held, f"Chat moved inside the zone at sample {i}"
        else:
            n_out += 1
            assert held != bool(np.any(X[i, m:])), f"Chat frozen outside the zone at {i}"
    return n_in, n_out


def test_the_dead_zone_freezes_chat_inside_and_not_outside(arm7: Any) -> None:
    """arm7, regulation from 5.4 cm, 1 s, d0 = 5 mm: Chat held on each sample inside, moved
    outside, and the run is the unguarded one bit for bit until it first enters the zone."""
    d0 = 5e-3
    res = simulate_arm(arm7, ArmSettings(duration=1.0, deadzone=d0))
    assert res.status == "completed" and res.meta["adapt_guard"] == f"dead zone, |X| < {d0:.3g}"
    assert res.meta["deadzone"] == d0
    n_in, n_out = _freeze_check(res, res.extras["x_meas"], d0)
    assert n_in > 10 and n_out > 10
    plain = simulate_arm(arm7, ArmSettings(duration=1.0))
    first = int(np.argmax(np.linalg.norm(res.extras["x_meas"], axis=1) < d0))
    np.testing.assert_array_equal(res.x[:first + 1], plain.x[:first + 1])
    np.testing.assert_array_equal(res.c_hat[:first + 1], plain.c_hat[:first + 1])
    assert not np.array_equal(res.c_hat[first + 1], plain.c_hat[first + 1])


def test_the_rule_is_three_times_the_task_noise_rms(arm7: Any) -> None:
    """d0 = 3 sqrt(m sp^2 + m sv^2), sp and sv the joints' stds through Jx at the start; the
    encoder's part of the velocity by the filtered difference's formula."""
    dt = float(arm7.model.opt.timestep)
    pd = arm_loop.mujoco.MjData(arm7.model)
    arm7.set_start(pd)
    Jx = arm7.state(pd).Jx[:, arm7.dofs]
    m = arm7.m
    s = ArmSettings(noise=(1e-4, 1e-3), deadzone="auto")
    sp, sv = task_noise(Jx, 1e-4), task_noise(Jx, 1e-3)
    assert arm_deadzone(s, arm7.state(pd), arm7, dt) == pytest.approx(
        3.0 * math.sqrt(m * sp * sp + m * sv * sv), rel=1e-14)
    cpr, tau = 4096, 0.005
    enc = 2.0 * math.pi / cpr / math.sqrt(12.0)
    alpha = tau / (tau + dt)
    ev = enc * math.sqrt(2.0 / (1.0 + alpha)) / (tau + dt)
    s = ArmSettings(encoder=(cpr, tau), deadzone="auto")
    sp, sv = task_noise(Jx, enc), task_noise(Jx, ev)
    assert arm_deadzone(s, arm7.state(pd), arm7, dt) == pytest.approx(
        3.0 * math.sqrt(m * sp * sp + m * sv * sv), rel=1e-14)
    assert arm_deadzone(ArmSettings(deadzone=2e-3), None, arm7, dt) == 2e-3
    with pytest.raises(ConfigurationError, match="exact sensing"):
        arm_deadzone(ArmSettings(deadzone="auto"), arm7.state(pd), arm7, dt)


@pytest.mark.parametrize("guard", ["sigma", "deadzone"])
def test_the_guards_compose_with_the_estimator_noise_and_a_fault(arm7: Any, guard: str) -> None:
    """arm7, 1.5 s, noise (1e-4 rad, 1e-3 rad/s), the Kalman filter, motor 2 off at 0.5 s
    (known): the run completes, the guard changes Chat, the compiled step takes the run
    (compiled, or the Python loop while the kernel is being built: never "does not take";
    tests/test_arm_compiled_guards.py compares the two); with the dead zone Chat is held on
    every sample whose estimate (what the law sees) lies inside the rule's zone."""
    kw = {"adapt_leak": 2.0} if guard == "sigma" else {"deadzone": "auto"}
    base = {"duration": 1.5, "noise": (1e-4, 1e-3), "estimator": True, "seed": 3,
            "faults": parse_faults(["motor2:off@0.5"], arm7.k), "fault_mode": "known"}
    res = simulate_arm(arm7, ArmSettings(**base, **kw), compiled=True)
    assert res.status == "completed", res.message
    assert np.all(np.isfinite(res.c_hat)) and np.all(np.isfinite(res.x))
    words = "sigma-modification" if guard == "sigma" else "dead zone"
    assert "does not take" not in res.meta["loop"], res.meta["loop"]
    assert res.meta["adapt_guard"].startswith(words)
    plain = simulate_arm(arm7, ArmSettings(**base))
    assert not np.array_equal(res.c_hat[-1], plain.c_hat[-1])
    if guard == "deadzone":
        n_in, n_out = _freeze_check(res, res.extras["x_est"], res.meta["deadzone"])
        assert n_in > 10 and n_out > 10


# == the command line ======================================================================

def _cli(argv: list[str], capsys: Any) -> tuple[int, str, str]:
    from clfadapt.run.cli import main

    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(("extra", "row"), [
    (["--adapt-guard", "sigma", "--sigma", "0.5"], "sigma-modification, sigma = 0.5 /s"),
    (["--adapt-guard", "deadzone", "--deadzone", "0.004", "--axes", "xy"],
     "dead zone, |X| < 0.004"),
    (["--adapt-guard", "deadzone", "--noise", "1e-4,1e-3"], "dead zone, |X| < 0.00319"),
])
def test_the_cli_takes_sigma_and_deadzone_on_an_arm(extra: list[str], row: str,
                                                    tmp_path: Path, capsys: Any) -> None:
    npz = tmp_path / "g.npz"
    code, out, err = _cli(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.4",
                           "--no-record", "--npz", str(npz), *extra], capsys)
    assert code == 0, err
    assert f"| adapt guard | {row} |" in out
    assert "| loop | " in out and "does not take" not in out  # the compiled step takes it
    assert np.load(npz)["c_hat"].shape[0] == 201


@pytest.mark.parametrize(("extra", "needle"), [
    (["--adapt-guard", "deadzone"], "exact sensing"),
    (["--deadzone", "1e-3"], "without that guard"),
    (["--adapt-guard", "deadzone", "--deadzone", "0"], "--deadzone must be a positive width"),
    (["--adapt-guard", "sigma", "--sigma", "0"], "--sigma must be a positive leak rate"),
])
def test_the_cli_refuses_a_guard_without_a_meaning(extra: list[str], needle: str,
                                                  tmp_path: Path, capsys: Any) -> None:
    out_path = tmp_path / "never.rrd"
    code, _, err = _cli(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.4",
                         "--out", str(out_path), *extra], capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert not out_path.exists()
