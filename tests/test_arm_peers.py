"""The peers on an MJCF arm (``simulate_arm(peer=...)``, ``sims/paper.py --model ... --peer``):
computed torque (the oracle that knows C) on any arm, its linear closed loop as the oracle,
and the refusals of PD+ and Slotine-Li where their proofs have no Coriolis matrix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clfadapt.control.synthesis import lyapunov_solve
from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.run.cli import main
from clfadapt.sim.arm_loop import ArmSettings, arm_c_true, simulate_arm
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.tracking_peers import ComputedTorqueND, arm_peer_refusal


def _arm7(axes: str = "xyz") -> object:
    r = from_mjcf(ARM7_XML, ee="ee", axes=axes)
    r.model.dof_frictionloss[:] = 0.0  # frictionless: the oracle's model is then exact
    return r


def _linear_residual(res) -> tuple[float, float]:
    """(max |X2' - (-Kp X1 - Kd X2)|, max |Kp X1 + Kd X2|) along the run, X2' by forward
    differences of the sampled error (semi-implicit Euler: the step's own acceleration), on
    the samples whose command the actuators' limit did not scale (there the loop is not the
    linear one: arm7 xy at the omega rule's 64/s clips its first 4 samples)."""
    m, dt = res.meta["m"], res.meta["dt"]
    g = res.meta["peer_gains"]
    x = np.asarray(res.x)
    acc = (x[1:, m:] - x[:-1, m:]) / dt
    pred = -g["kp"] * x[:-1, :m] - g["kd"] * x[:-1, m:]
    held = ~np.asarray(res.saturated[:-1])
    assert held.sum() > 0.9 * held.size
    return float(np.max(np.abs(acc - pred)[held])), float(np.max(np.abs(pred)))


@pytest.mark.parametrize("axes", ["xyz", "xy"])
def test_computed_torque_regulates_on_the_linear_loop(axes: str) -> None:
    """arm7 (n = 7 > m, the law's null-space posture), hidden C1: X1'' = -Kp X1 - Kd X2 to
    the integration error (omega dt = 0.05: under 1% of the loop's acceleration), W = X^T P X
    never rises, and the error converges by ten decades in 2 s."""
    res = simulate_arm(_arm7(axes), ArmSettings(duration=2.0, peer="computed-torque"),
                       compiled=True)
    assert res.status == "completed", res.message
    assert res.meta["peer"] == "computed-torque"
    assert res.meta["loop"].startswith("python (") and "computed-torque" in res.meta["loop"]
    err, scale = _linear_residual(res)
    assert err <= 0.01 * scale, (err, scale)
    e = np.linalg.norm(res.x[:, : res.meta["m"]], axis=1)
    assert e[-1] <= 1e-10 * e[0]
    m = res.meta["m"]
    ct = ComputedTorqueND(arm_c_true(m), res.meta["omega"])
    for i in (0, 100):  # W = X^T P X of the recorded error
        assert res.W[i] == pytest.approx(ct.W(res.x[i, :m], res.x[i, m:]), rel=1e-9)
    assert res.W[0] > 0.0 and np.max(np.diff(res.W)) <= 1e-12 * res.W[0]
    assert np.all(res.c_hat == 0.0)  # the oracle adapts nothing


def test_computed_torque_tracks_a_circle_on_the_linear_loop() -> None:
    """A 3 cm circle at 0.5 Hz on arm7 with the hidden C2: the error dynamics stay the
    linear loop (the reference's acceleration is fed forward) and the error falls to the
    sampling lag of a held command."""
    s = ArmSettings(duration=4.0, peer="computed-torque", case="C2",
                    reference=parse_reference("circle:0.03,0.5"), reference_origin=(0.01, 0, 0))
    res = simulate_arm(_arm7(), s)
    assert res.status == "completed", res.message
    err, scale = _linear_residual(res)
    assert err <= 0.01 * scale, (err, scale)
    e = np.linalg.norm(res.x[:, :3], axis=1)
    # from 1 cm off the path to its sampling lag (measured 2.3e-5 m after 2 s)
    assert e[0] > 5e-3 and np.max(e[res.t >= 2.0]) <= 5e-5


def test_the_hidden_c_is_what_the_oracle_cancels(monkeypatch: pytest.MonkeyPatch) -> None:
    """The oracle's C is the plant's (C1, then C2: the linear loop either way); a peer told
    C = 0 leaves the force -C xdot in the loop and the identity fails (the test can fail)."""
    from clfadapt.taskspace import tracking_peers

    for case in ("C1", "C2"):
        ok = simulate_arm(_arm7(), ArmSettings(duration=1.0, peer="computed-torque", case=case))
        e_ok, scale = _linear_residual(ok)
        assert e_ok <= 0.01 * scale, (case, e_ok, scale)
    real = tracking_peers.ComputedTorqueND.__init__

    def blind(self, c_true, omega):  # the peer without its knowledge of C
        real(self, np.zeros_like(np.asarray(c_true, dtype=float)), omega)

    monkeypatch.setattr(tracking_peers.ComputedTorqueND, "__init__", blind)
    bad = simulate_arm(_arm7(), ArmSettings(duration=1.0, peer="computed-torque", case="C2"))
    e_bad, scale = _linear_residual(bad)
    assert e_bad > 0.05 * scale, (e_bad, scale)


def test_command_is_the_least_norm_one_over_the_healthy_motors(rng: np.random.Generator) -> None:
    """u gives J^T (D u + s) = F, lies in range(D J) (least norm), and P solves the
    Lyapunov equation of the linear loop."""
    ct = ComputedTorqueND(arm_c_true(3), 3.0)
    J = rng.normal(size=(7, 3))
    F = rng.normal(size=3)
    D = np.array([1.0, 1.0, 0.0, 1.0, 0.5, 1.0, 1.0])
    st = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0])
    u = ct.command(F, J, D, st)
    np.testing.assert_allclose(J.T @ (D * u + st), F, atol=1e-12)
    DJ = D[:, None] * J
    np.testing.assert_allclose(DJ @ np.linalg.lstsq(DJ, u, rcond=None)[0], u, atol=1e-12)
    assert u[2] == 0.0  # the dead motor gets nothing
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-9.0 * np.eye(3), -6.0 * np.eye(3)]])
    np.testing.assert_allclose(A.T @ ct.P + ct.P @ A, -np.eye(6), atol=1e-10)
    np.testing.assert_allclose(ct.P, lyapunov_solve(A, np.eye(6)), atol=1e-12)
    X = rng.normal(size=6)
    assert ct.W(X[:3], X[3:]) == pytest.approx(float(X @ ct.P @ X), rel=1e-12)


def test_refusals_name_their_reason() -> None:
    assert arm_peer_refusal("computed-torque", 3, 7) is None
    for name in ("pd", "slotine-li"):
        why = arm_peer_refusal(name, 3, 7)
        assert "redundant" in why and "null-space" in why and "skew" in why
        assert "not written yet" in arm_peer_refusal(name, 2, 2)
    assert "no arm form" in arm_peer_refusal("ref10", 3, 7)
    with pytest.raises(ConfigurationError, match="redundant"):
        simulate_arm(_arm7(), ArmSettings(duration=0.01, peer="slotine-li"))
    with pytest.raises(ConfigurationError, match="replaces the law"):
        simulate_arm(_arm7(), ArmSettings(duration=0.01, peer="computed-torque",
                                          adapt_offset="auto"))
    with pytest.raises(ConfigurationError, match="positive"):
        ComputedTorqueND(arm_c_true(3), 0.0)


def test_the_command_line_runs_and_refuses_peers(tmp_path: Path, capsys) -> None:
    npz = tmp_path / "p.npz"
    base = ["--model", str(ARM7_XML), "--ee", "ee", "--no-friction", "--duration", "0.5",
            "--no-record"]
    assert main([*base, "--peer", "computed-torque", "--npz", str(npz)]) == 0
    out, _ = capsys.readouterr()
    assert "peer computed-torque" in out
    x = np.load(npz)["x"]
    assert np.linalg.norm(x[-1, :3]) < 1e-3 * np.linalg.norm(x[0, :3])
    for name in ("pd", "slotine-li", "nonsense"):
        before = set(tmp_path.iterdir())
        assert main([*base, "--peer", name, "--npz", str(tmp_path / "q.npz")]) == 2
        _, err = capsys.readouterr()
        assert len(err.strip().splitlines()) == 1 and "--model arm" not in err
        assert set(tmp_path.iterdir()) == before
