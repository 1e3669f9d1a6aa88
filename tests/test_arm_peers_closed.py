"""PD+ and Slotine-Li on a closed chain whose mobility equals the task axes, and Slotine-Li
with the regressor xdot (``slotine-li-x2``) on arms.

The planar manipulator read by the generic path (``from_mjcf(planar_pm, ee="ee",
axes="xy")``: 8 dofs, 3 connect loops, mobility 2 = m) has x as independent coordinates, so
its task-space dynamics are Lagrangian in x and :func:`~clfadapt.robots.coriolis.christoffel_nd`
polarizes its constrained bias (qdot = S xdot, S = Nc (Jx Nc)^-1). The independent reference
is the dedicated path: :class:`~clfadapt.robots.planar_pm.ManipulatorView` with its own
:class:`~clfadapt.robots.coriolis.CoriolisProbe` and the dedicated peers
(:class:`~clfadapt.taskspace.tracking_peers.AugmentedPD`, ``TrackingSlotineLi``) through
``run_engine``: the generic arm loop's closed loop follows it to the accuracy the two
readouts agree (tests/test_generic_oracle.py: 1e-12)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.coriolis import christoffel_nd, coriolis_nd
from clfadapt.robots.mjcf import from_mjcf
from clfadapt.robots.oracle import planar_robot
from clfadapt.robots.planar_pm import PLANAR_PM_XML
from clfadapt.run.cli import main
from clfadapt.run.scenarios import Scenario, prepare_view, run_engine
from clfadapt.sim import arm_loop
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.tracking_peers import PDPlusND, SlotineLiND, make_tracking_peer

CHAIN3 = """<mujoco><option timestep="0.002" gravity="0 0 0"><flag contact="disable"/></option>
<worldbody><body name="a1" pos="-0.15 0 0"><joint name="ja1" type="hinge" axis="0 0 1"/>
<geom type="capsule" fromto="0 0 0 0.15 0 0" size="0.01" mass="0.3"/>
<body name="a2" pos="0.15 0 0"><joint name="ja2" type="hinge" axis="0 0 1"/>
<geom type="capsule" fromto="0 0 0 0.12 0 0" size="0.01" mass="0.2"/>
<body name="a3" pos="0.12 0 0"><joint name="ja3" type="hinge" axis="0 0 1"/>
<geom type="capsule" fromto="0 0 0 0.12 0 0" size="0.01" mass="0.2"/>
<site name="tip" pos="0.12 0 0"/></body></body></body>
<body name="b1" pos="0.15 0 0"><joint name="jb1" type="hinge" axis="0 0 1"/>
<geom type="capsule" fromto="0 0 0 0 0.2 0" size="0.01" mass="0.3"/>
<body name="b2" pos="0 0.2 0"><joint name="jb2" type="hinge" axis="0 0 1"/>
<geom type="capsule" fromto="0 0 0 -0.1 0 0" size="0.01" mass="0.2"/>
<site name="btip" pos="-0.1 0 0"/></body></body></worldbody>
<equality><connect site1="tip" site2="btip"/></equality>
<actuator><motor joint="ja1" ctrlrange="-5 5"/><motor joint="ja2" ctrlrange="-5 5"/>
<motor joint="jb1" ctrlrange="-5 5"/><motor joint="ja3" ctrlrange="-5 5"/></actuator>
</mujoco>"""
"""A planar closed chain of mobility 3 (a 3-link and a 2-link arm joined at the tip) for a
2-axis task: Lambda depends on the configuration inside the task's fibre."""
CHAIN3_Q0 = [1.5916907216802008, -0.8380311494084788, -1.0243246304381919, 0.0, 0.0]

X0 = np.array([0.01, -0.005, 0.0, 0.0])  # the start's offset from the path [m, m/s]
REF = "circle:0.03,0.5"


def _dedicated(peer: str, k: float, duration: float, gamma: float) -> object:
    """The dedicated planar path: its peer at gain scale k on the manipulator (friction
    off), C1, the circle from X0 off the path."""
    sc = Scenario(plant="manipulator", case="C1", duration=duration, reference=REF, x0=X0,
                  friction=False)
    ctrl = make_tracking_peer(peer, k, c_true=sc.c_true(), friction=None, gamma=gamma)
    return run_engine(sc, controller=ctrl)


def _generic(peer: str, k: float, duration: float, gamma: float,
             monkeypatch: pytest.MonkeyPatch) -> object:
    """The generic arm loop on the same start and path, its peer given the dedicated gains
    (Kp = k^2 I, Kd = 2 k I; L = K_D = k I, Gamma = gamma I: lambda0 = I) instead of the arm
    rule's (Lambda0-scaled)."""
    sc = Scenario(plant="manipulator", reference=REF, x0=X0, friction=False)
    view = prepare_view(sc)
    view.set_task_state(view.target + X0[:2], X0[2:])
    robot = from_mjcf(PLANAR_PM_XML, ee="ee", axes="xy", friction="model",
                      q0=view.data.qpos[planar_robot().qpos_adr].copy())
    robot.model.dof_damping[:] = 0.0
    robot.model.dof_frictionloss[:] = 0.0
    assert robot.loops and robot.mobility == robot.m == 2

    def make(robot, s, C, omega, st0, size, path):  # the dedicated gains
        arm_loop.check_peer(robot, s)
        if s.peer == "pd":
            return None, PDPlusND(np.eye(2), k)
        return None, SlotineLiND(np.eye(2), k, gamma * np.eye(2),
                                 regressor="xdot" if s.peer == "slotine-li-x2" else "qr")

    monkeypatch.setattr(arm_loop, "_make_peer", make)
    s = ArmSettings(duration=duration, peer=peer, case="C1", reference=parse_reference(REF),
                    reference_origin=-X0[:2])
    return simulate_arm(robot, s)


@pytest.mark.parametrize("peer", ["pd", "slotine-li", "slotine-li-x2"])
def test_the_closed_chains_peers_follow_the_dedicated_ones(
        peer: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """1 s of the circle at k = 20 /s (Gamma = 30): the generic loop's error equals the
    dedicated run's to 1e-12 m and 1e-10 m/s (measured over 2 s: X1 1.3e-16 m, X2 3.5e-14
    m/s of 0.07 m/s; Chat 6.5e-16 of 0.065), both converge, and Slotine-Li's W never rises
    (measured: strictly falling on every sample, the largest step -3e-8 of W(0))."""
    k, g, dur = 20.0, 30.0, 1.0
    res = _dedicated(peer, k, dur, g)
    ra = _generic(peer, k, dur, g, monkeypatch)
    assert res.status == ra.status == "completed", ra.message
    assert ra.meta["peer"] == peer
    np.testing.assert_array_equal(ra.t, res.t)
    d = np.abs(ra.x - res.x)
    assert d[:, :2].max() <= 1e-12 and d[:, 2:].max() <= 1e-10, d.max(axis=0)
    assert np.abs(res.x[:, 2:]).max() > 0.03  # it moved: the agreement is not trivial
    e = np.linalg.norm(ra.x[:, :2], axis=1)
    assert e[-1] < 0.3 * e[0]
    if peer == "pd":
        assert np.all(ra.c_hat == 0.0)
        return
    cmax = float(np.abs(res.c_hat).max())
    assert cmax > 1e-3 and float(np.abs(ra.c_hat - res.c_hat).max()) <= 1e-12 * max(cmax, 1.0)
    np.testing.assert_allclose(ra.W, res.W, rtol=1e-10)
    assert ra.W[0] > 0.0 and np.max(np.diff(ra.W)) <= 1e-9 * ra.W[0]


def _lam(robot: object, q: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(robot.model)
    d.qpos[:] = q
    return robot.state(d).M


def _velocity_map(robot: object, d: mujoco.MjData) -> np.ndarray:
    """S (nv, m): qdot = S xdot on the loops' constraint."""
    Jc, _ = robot._loop_rows(d)
    _, sv, vt = np.linalg.svd(Jc)
    Nc = vt[int(np.sum(sv > 1e-9 * sv[0])):].T
    return Nc @ np.linalg.inv(robot.state(d).Jx @ Nc)


@pytest.mark.parametrize("damped", [True, False])
def test_the_closed_chains_polarization_and_skew(rng: np.random.Generator,
                                                 damped: bool) -> None:
    """At states along the circle: C_cor(x, v) v is the quadratic part of the constrained
    bias at qdot = S v ((bias(v) + bias(-v)) / 2 - bias(0), the loops' centripetal term
    included), the symbols are symmetric in (j, k), and N = Lambda' - 2 C_cor is skew (its
    symmetric part under 1e-6 of |Lambda'|) with Lambda' by central differences along
    q +- h S v (damping off for the skew: dt D would shift Lambda)."""
    r = from_mjcf(PLANAR_PM_XML, ee="ee", axes="xy")  # friction "engine": damping in bias
    if not damped:
        r.model.dof_damping[:] = 0.0
    res = simulate_arm(r, ArmSettings(duration=0.4, reference=parse_reference(REF)))
    assert res.status == "completed"
    for i in (50, 120, 199):
        d = mujoco.MjData(r.model)
        d.qpos[r.qpos_adr] = res.extras["qpos"][i]
        mujoco.mj_forward(r.model, d)
        c = christoffel_nd(r, d)
        np.testing.assert_allclose(c, np.swapaxes(c, 1, 2), atol=1e-12)
        S = _velocity_map(r, d)
        v = rng.normal(0.0, 0.3, 2)

        def bias(w: np.ndarray, d: mujoco.MjData = d, S: np.ndarray = S) -> np.ndarray:
            dd = mujoco.MjData(r.model)
            dd.qpos[:] = d.qpos
            dd.qvel[:] = S @ w
            return r.state(dd).bias

        b0, bv, bm = bias(np.zeros(2)), bias(v), bias(-v)
        quad = 0.5 * (bv + bm) - b0
        np.testing.assert_allclose(coriolis_nd(c, v) @ v, quad, rtol=1e-9,
                                   atol=1e-9 * np.abs(quad).max())
        if damped:
            assert np.abs((bv - b0) - quad).max() > 1e-3 * np.abs(quad).max()
            continue
        h = 1e-6
        q = d.qpos.copy()
        Ldot = (_lam(r, q + h * (S @ v)) - _lam(r, q - h * (S @ v))) / (2.0 * h)
        N = Ldot - 2.0 * coriolis_nd(c, v)
        assert np.abs(N + N.T).max() <= 1e-6 * np.abs(Ldot).max(), (N + N.T, Ldot)
        # not trivially: Lambda' and C_cor are of the same size (on this mechanism N itself
        # is small, 1.5e-7 of |Lambda'| = 2.4 at the last sample: Lambda' = C_cor + C_cor^T
        # with C_cor nearly symmetric)
        assert np.abs(Ldot).max() > 0.1 and np.abs(coriolis_nd(c, v)).max() > 0.1 * np.abs(
            Ldot).max()


def test_a_closed_chain_of_higher_mobility_is_refused(tmp_path: Path, capsys) -> None:
    """Mobility 3 > m = 2: PD+ and both Slotine-Li refused in one line with the reason
    (exit 2 on the command line); computed torque runs there."""
    p = tmp_path / "chain3.xml"
    p.write_text(CHAIN3)
    r = from_mjcf(p, ee="tip", axes="xy", q0=CHAIN3_Q0)
    assert r.loops and r.mobility == 3 and r.m == 2
    for name in ("pd", "slotine-li", "slotine-li-x2"):
        with pytest.raises(ConfigurationError, match="closed chain of mobility 3 > m = 2"):
            simulate_arm(r, ArmSettings(duration=0.01, peer=name))
    base = ["--model", str(p), "--ee", "tip", "--axes", "xy", "--q0",
            ",".join(map(str, CHAIN3_Q0)), "--duration", "0.05", "--no-record"]
    assert main([*base, "--peer", "pd"]) == 2
    _, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "null-space configuration" in err
    assert main([*base, "--peer", "computed-torque"]) == 0
    pm = ["--model", str(PLANAR_PM_XML), "--ee", "ee", "--axes", "xy", "--duration", "0.2",
          "--no-record", "--reference", REF]
    for name in ("pd", "slotine-li", "slotine-li-x2"):  # mobility 2 = m: it runs
        assert main([*pm, "--peer", name]) == 0
        out, _ = capsys.readouterr()
        assert f"peer {name}" in out


@pytest.mark.parametrize("regressor", ["qr", "xdot"])
def test_slotine_li_identity_with_a_hidden_c(regressor: str, rng: np.random.Generator) -> None:
    """On the closed chain with a hidden C (its force -C xdot): Lambda s' = F - bias -
    Lambda qr'' - C xdot, and W = 1/2 s^T Lambda s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) has
    W' = -s^T (K_D + C) s with r = qr' and W' = -s^T K_D s with r = xdot (for any C: the
    regressor of slotine-li-x2 is C's own), Lambda' by central differences."""
    r = from_mjcf(PLANAR_PM_XML, ee="ee", axes="xy")
    r.model.dof_damping[:] = 0.0
    d = mujoco.MjData(r.model)
    r.set_start(d)
    mujoco.mj_forward(r.model, d)
    S = _velocity_map(r, d)
    for _ in range(3):
        X1, X2, vd, ad = (rng.normal(0.0, s_, 2) for s_ in (0.01, 0.1, 0.1, 0.5))
        C = rng.normal(0.0, 2.0, (2, 2))
        v = X2 + vd
        dd = mujoco.MjData(r.model)
        dd.qpos[:] = d.qpos
        dd.qvel[:] = S @ v
        st = r.state(dd)
        c = christoffel_nd(r, dd)
        h = 1e-6
        Ldot = (_lam(r, d.qpos + h * (S @ v)) - _lam(r, d.qpos - h * (S @ v))) / (2.0 * h)
        G = np.diag([2.0, 3.0])
        sl = SlotineLiND(st.M, 5.0, G, regressor=regressor)
        Chat = rng.normal(size=(2, 2))
        F, Cdot, _ = sl.step(X1, X2, vd, ad, st.M, st.bias, coriolis_nd(c, v), Chat)
        w = sl.omega
        sv, ar = X2 + w * X1, ad - w * X2
        sdot = np.linalg.solve(st.M, F - st.bias - st.M @ ar - C @ v)
        Ct = Chat - C
        Wdot = (sv @ st.M @ sdot + 0.5 * sv @ Ldot @ sv
                + float(np.sum(Ct * (np.linalg.inv(G) @ Cdot))))
        want = -sv @ sl.K @ sv - (sv @ C @ sv if regressor == "qr" else 0.0)
        assert Wdot == pytest.approx(want, rel=1e-6, abs=1e-9 * abs(sv @ sl.K @ sv))
