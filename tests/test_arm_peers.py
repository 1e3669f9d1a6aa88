"""The peers on an MJCF arm (``simulate_arm(peer=...)``, ``sims/paper.py --model ... --peer``):
computed torque (the oracle that knows C) on any arm, its linear closed loop as the oracle,
and the refusals of PD+ and Slotine-Li where their proofs have no Coriolis matrix."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from clfadapt.control.synthesis import lyapunov_solve
from clfadapt.errors import ConfigurationError
from clfadapt.robots.coriolis import christoffel_nd, coriolis_nd
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.run.cli import main
from clfadapt.sim.arm_loop import ArmSettings, arm_c_true, simulate_arm
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.tracking_peers import ComputedTorqueND, arm_peer_refusal

ARM3 = """<mujoco><option timestep="0.002" gravity="0 0 -9.81"/><worldbody>
<body name="base" pos="0 0 0.1"><joint name="yaw" type="hinge" axis="0 0 1" damping="0.1"/>
<geom type="cylinder" size="0.05 0.05" mass="2"/>
<body name="upper" pos="0 0 0.05"><joint name="shoulder" type="hinge" axis="0 1 0"
 damping="0.1"/><geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1.5"/>
<body name="fore" pos="0.3 0 0"><joint name="elbow" type="hinge" axis="0 1 0" damping="0.1"/>
<geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.025" mass="0.8"/>
<site name="tip" pos="0.25 0 0"/></body></body></body></worldbody>
<actuator><motor name="m_yaw" joint="yaw" gear="1" ctrlrange="-20 20"/>
<motor name="m_shoulder" joint="shoulder" gear="1" ctrlrange="-30 30"/>
<motor name="m_elbow" joint="elbow" gear="1" ctrlrange="-20 20"/></actuator></mujoco>"""
"""A square arm (n = m = 3, axes xyz): yaw, shoulder and elbow, gravity and damping on."""
Q3 = [0.2, -0.5, 1.2]


@pytest.fixture(scope="module")
def arm3_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("arm3") / "arm3.xml"
    p.write_text(ARM3)
    return p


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
    assert "does not take" not in res.meta["loop"], res.meta["loop"]  # the kernel takes it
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
    for name in ("pd", "slotine-li", "slotine-li-x2"):
        why = arm_peer_refusal(name, 3, 7)
        assert "redundant" in why and "null-space" in why and "skew" in why
        assert arm_peer_refusal(name, 3, 3) is None  # square: C_cor in x exists
        assert arm_peer_refusal(name, 2, 2, loops=True) is None  # mobility m: likewise
        why = arm_peer_refusal(name, 2, 3, loops=True)
        assert "closed chain of mobility 3" in why and "null-space" in why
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
    sq = tmp_path / "arm3.xml"
    sq.write_text(ARM3)
    for name in ("pd", "slotine-li"):  # a square arm takes them
        assert main(["--model", str(sq), "--ee", "tip", "--q0", ",".join(map(str, Q3)),
                     "--duration", "0.2", "--no-record", "--peer", name]) == 0
        out, _ = capsys.readouterr()
        assert f"peer {name}" in out


def _bias_at(robot, qpos: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The arm's task-space bias at qpos with the task velocity v (qdot = Jx^-1 v)."""
    d = mujoco.MjData(robot.model)
    d.qpos[:] = qpos
    Jx = robot.state(d).Jx[:, list(robot.dofs)]
    d.qvel[list(robot.dofs)] = np.linalg.solve(Jx, v)
    return robot.state(d).bias


@pytest.mark.parametrize("damped", [True, False])
def test_polarization_gives_the_bias(arm3_path: Path, rng: np.random.Generator,
                                     damped: bool) -> None:
    """C_cor(x, v) v is the bias's quadratic part at the same q: bias(v) - bias(0) without
    damping (gravity removed), (bias(v) + bias(-v)) / 2 - bias(0) with it; c symmetric in
    (j, k)."""
    r = from_mjcf(arm3_path, ee="tip", q0=Q3)
    if not damped:
        r.model.dof_damping[:] = 0.0
    for _ in range(3):
        d = mujoco.MjData(r.model)
        d.qpos[:] = np.asarray(Q3) + rng.uniform(-0.3, 0.3, 3)
        c = christoffel_nd(r, d)
        np.testing.assert_allclose(c, np.swapaxes(c, 1, 2), atol=1e-12)
        v = rng.normal(0.0, 0.5, 3)
        b0, bv, bm = (_bias_at(r, d.qpos, w) for w in (np.zeros(3), v, -v))
        quad = bv - b0 if not damped else 0.5 * (bv + bm) - b0
        np.testing.assert_allclose(coriolis_nd(c, v) @ v, quad, rtol=1e-9,
                                   atol=1e-9 * np.abs(bv - b0).max())
        if damped:  # the damping's linear part is what +-v removes
            assert np.abs((bv - b0) - quad).max() > 1e-3 * np.abs(quad).max()


def test_lambda_dot_minus_2_c_is_skew(arm3_path: Path, rng: np.random.Generator) -> None:
    """N = Lambda' - 2 C_cor is skew-symmetric, Lambda' by central differences along q + h
    qdot (damping off: M_q + dt D would shift Lambda by a constant's transform)."""
    r = from_mjcf(arm3_path, ee="tip", q0=Q3)
    r.model.dof_damping[:] = 0.0

    def lam(q: np.ndarray) -> np.ndarray:
        d = mujoco.MjData(r.model)
        d.qpos[:] = q
        return r.state(d).M

    for _ in range(3):
        d = mujoco.MjData(r.model)
        q = np.asarray(Q3) + rng.uniform(-0.3, 0.3, 3)
        d.qpos[:] = q
        v = rng.normal(0.0, 0.5, 3)
        qd = np.linalg.solve(r.state(d).Jx, v)
        h = 1e-6
        Ldot = (lam(q + h * qd) - lam(q - h * qd)) / (2.0 * h)
        N = Ldot - 2.0 * coriolis_nd(christoffel_nd(r, d), v)
        assert np.abs(N + N.T).max() <= 1e-6 * np.abs(Ldot).max(), (N + N.T, Ldot)
        assert np.abs(N).max() > 1e-3 * np.abs(Ldot).max()  # not trivially zero


@pytest.mark.parametrize("ref", [None, "circle:0.03,0.5"])
def test_pd_and_slotine_li_on_a_square_arm(arm3_path: Path, ref: str | None) -> None:
    """Both converge from 5.4 cm (regulation, 4 s: under 1.5 mm, measured 0.59 and 0.79);
    Slotine-Li's W = 1/2 s^T Lambda s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) never rises beyond
    1e-9 of its largest value (measured 5e-13 on the circle): K_D + sym(C1) > 0 here."""
    got = {}
    for peer in ("pd", "slotine-li"):
        r = from_mjcf(arm3_path, ee="tip", q0=Q3)
        res = simulate_arm(r, ArmSettings(duration=4.0, peer=peer, reference=None if ref is None
                                          else parse_reference(ref)))
        assert res.status == "completed", res.message
        assert res.meta["peer"] == peer
        e = np.linalg.norm(res.x[:, :3], axis=1)
        got[peer] = (e, res)
        if ref is None:
            assert e[-1] <= 1.5e-3 and e[-1] < 0.03 * e[0]
        else:
            assert np.sqrt(np.mean(e[res.t >= 2.0] ** 2)) <= 0.02
    e, res = got["slotine-li"]
    assert np.max(np.diff(res.W)) <= 1e-9 * np.max(res.W)
    assert np.any(res.c_hat[-1] != 0.0)  # Slotine-Li adapts
    assert np.all(got["pd"][1].c_hat == 0.0)


def test_the_peers_energy_identities_on_the_square_arm(arm3_path: Path,
                                                       rng: np.random.Generator) -> None:
    """The proofs' identities at random states of the 3-dof arm (the hidden C = 0), with
    Lambda' by central differences along the motion and C_cor from christoffel_nd:
    PD+'s E = 1/2 X2^T Lambda X2 + 1/2 X1^T Kp X1 has E' = -X2^T Kd X2, and Slotine-Li's
    W = 1/2 s^T Lambda s + 1/2 tr(Chat^T Gamma^-1 Chat) has W' = -s^T K_D s, where
    Lambda X2' = F - bias - Lambda xdd_d (Lambda s' = F - bias - Lambda qr'')."""
    from clfadapt.taskspace.tracking_peers import PDPlusND, SlotineLiND

    r = from_mjcf(arm3_path, ee="tip", q0=Q3)
    r.model.dof_damping[:] = 0.0
    for _ in range(3):
        d = mujoco.MjData(r.model)
        q = np.asarray(Q3) + rng.uniform(-0.3, 0.3, 3)
        X1, X2, vd, ad = (rng.normal(0.0, s, 3) for s in (0.02, 0.3, 0.3, 1.0))
        v = X2 + vd
        d.qpos[:] = q
        st = r.state(d)
        qd = np.linalg.solve(st.Jx, v)
        d.qvel[:] = qd
        st = r.state(d)  # bias at the velocity v
        h = 1e-6

        def lam(qq: np.ndarray) -> np.ndarray:
            dd = mujoco.MjData(r.model)
            dd.qpos[:] = qq
            return r.state(dd).M

        Ldot = (lam(q + h * qd) - lam(q - h * qd)) / (2.0 * h)
        Cc = coriolis_nd(christoffel_nd(r, d), v)
        L0 = st.M
        pd = PDPlusND(L0, 4.0)
        F, _, _ = pd.step(X1, X2, vd, ad, st.M, st.bias, Cc, np.zeros((3, 3)))
        X2dot = np.linalg.solve(st.M, F - st.bias - st.M @ ad)
        Edot = X2 @ st.M @ X2dot + 0.5 * X2 @ Ldot @ X2 + X1 @ pd.Kp @ X2
        assert Edot == pytest.approx(-X2 @ pd.Kd @ X2, rel=1e-6)
        G = np.diag([2.0, 3.0, 4.0])
        sl = SlotineLiND(L0, 4.0, G)
        Chat = rng.normal(size=(3, 3))
        F, Cdot, _ = sl.step(X1, X2, vd, ad, st.M, st.bias, Cc, Chat)
        w = sl.omega
        sv, ar = X2 + w * X1, ad - w * X2
        sdot = np.linalg.solve(st.M, F - st.bias - st.M @ ar)
        Wdot = (sv @ st.M @ sdot + 0.5 * sv @ Ldot @ sv
                + float(np.sum(Chat * (np.linalg.inv(G) @ Cdot))))
        assert Wdot == pytest.approx(-sv @ sl.K @ sv, rel=1e-6)


def test_a_told_fault_keeps_the_linear_loop() -> None:
    """Motor 2 at half gain from 0.1 s on arm7: told (fault mode known), the least-norm
    command over the believed health keeps X2' = -Kp X1 - Kd X2 after the fault (measured
    0.025 of 4.0 m/s^2) and the error converges (9e-10 m at 1 s); not told, the identity
    fails (9.8 of 10) and 16 mm remain."""
    from clfadapt.sim.faults import parse_faults

    late = {}
    for mode in ("known", "none"):
        s = ArmSettings(duration=1.0, peer="computed-torque", fault_mode=mode,
                        faults=parse_faults(["motor2:gain=0.5@0.1"], 7))
        res = simulate_arm(_arm7(), s)
        assert res.status == "completed", res.message
        m, dt, g = 3, res.meta["dt"], res.meta["peer_gains"]
        acc = (res.x[1:, m:] - res.x[:-1, m:]) / dt
        pred = -g["kp"] * res.x[:-1, :m] - g["kd"] * res.x[:-1, m:]
        after = res.t[:-1] >= 0.1
        late[mode] = (float(np.max(np.abs(acc - pred)[after])),
                      float(np.max(np.abs(pred)[after])), float(np.linalg.norm(res.x[-1, :m])))
    err, scale, final = late["known"]
    assert err <= 0.01 * scale and final <= 1e-8
    err, scale, final = late["none"]
    assert err > 0.3 * scale and final > 1e-3
