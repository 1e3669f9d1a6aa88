"""The probe's leak allowance with a payload under a stated bound on a redundant ``--model``
arm (``--detect-payload KG``; clfadapt/taskspace/preload_nd.py ``leak_bound_payload``,
``payload_rows``, ``payload_weights``, ``payload_middle_bound``, ``ProbeLeak(payload_bound=)``):
the payload's inertia is G^T W G, its Woodbury middle factor within K at every corner of the
error box, the bound must hold against the true plant's leak (the loop's payload, and an
independent MuJoCo model with the payload's body added) for every mass up to the bound, with
and without a model error, and stay within a small factor of the heaviest payload's; healthy
runs isolate nothing, dead motors are still found; no bound, a bound below the payload and
bad values are refused in one line."""

from __future__ import annotations

import copy
import itertools

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.run.cli import main
from clfadapt.sim import arm_compiled, arm_loop
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.fault_detect_nd import ArmDetector
from clfadapt.taskspace.preload_nd import (
    body_inertias,
    choose_signs,
    leak_bound_bodies,
    leak_bound_payload,
    leak_split,
    null_vector_nd,
    payload_middle_bound,
    payload_rows,
    payload_weights,
)
from tests.test_arm_probe_leak import _with_model


@pytest.fixture(scope="module")
def arm7():
    return from_mjcf(ARM7_XML, ee="ee")


def _pose(arm7, rng):
    d = mujoco.MjData(arm7.model)
    arm7.set_start(d)
    d.qpos[arm7.qpos_adr] += rng.uniform(-0.3, 0.3, len(arm7.qpos_adr))
    d.qvel[arm7.dofs] = rng.uniform(-0.5, 0.5, len(arm7.dofs))
    mujoco.mj_forward(arm7.model, d)
    return d


def _at(model: mujoco.MjModel, d: mujoco.MjData) -> mujoco.MjData:
    out = mujoco.MjData(model)
    out.qpos[:], out.qvel[:] = d.qpos, d.qvel
    mujoco.mj_forward(model, out)
    return out


def _loop_plant(arm7, kg: float, f: np.ndarray | None = None) -> mujoco.MjModel:
    """The loop's plant: the file's bodies (over ``f``: the model = f x the plant) with the
    payload attached as arm_loop does."""
    pm = copy.copy(arm7.model)
    if f is not None:
        pm.body_mass[:] /= f
        pm.body_inertia[:] /= f[:, None]
    arm_loop._attach_payload(pm, arm7, kg)
    return pm


def _point_mass_plant(arm7, kg: float) -> mujoco.MjModel:
    """An independent plant: the file with a body added at the EE site holding a 0.1 mm
    sphere of mass ``kg`` (a point mass, compiled by MuJoCo itself)."""
    spec = mujoco.MjSpec.from_file(str(ARM7_XML))
    site = arm7.model.site(arm7.ee_site)
    parent = spec.body(arm7.model.body(int(arm7.model.site_bodyid[arm7.ee_site])).name)
    b = parent.add_body(name="payload_test", pos=site.pos.copy())
    b.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1e-4, 0, 0], mass=kg, contype=0,
               conaffinity=0)
    pm = spec.compile()
    assert pm.nv == arm7.model.nv and pm.nbody == arm7.model.nbody + 1
    return pm


def _probe_torque(st, amp: float = 0.05) -> np.ndarray:
    n = null_vector_nd(st.J, np.ones(7), choose_signs(st.J, np.ones(7)))
    assert n is not None
    return st.B.T @ (2.0 * amp * n)


def _thr(arm7, st) -> np.ndarray:
    _, det = arm_loop._make_detector(ArmSettings(), st, arm7, float(arm7.model.opt.timestep))
    return det.thr


def _rows(robot, d):
    return payload_rows(robot.model, d, robot._ee_body_id(), robot.ee_point(d))


def _ee_mass(model, arm7) -> float:
    return float(model.body_mass[arm7._ee_body_id()])


# -- the payload's inertia --------------------------------------------------------------------
@pytest.mark.parametrize("kg", [0.3, 1.0])
def test_the_rows_give_the_loops_payload_inertia_exactly(arm7, kg: float) -> None:
    """G^T W G is the loop's payload's M_q change (to rounding); the point-mass plant's
    change is its first three rows' kg Jp^T Jp, below it (the loop's is conservative)."""
    rng = np.random.default_rng(2)
    m0 = _ee_mass(arm7.model, arm7)
    for _ in range(5):
        d = _pose(arm7, rng)
        M0, Ml, Mp = (np.zeros((7, 7)) for _ in range(3))
        mujoco.mj_fullM(arm7.model, d, M0)
        mujoco.mj_fullM(pl := _loop_plant(arm7, kg), _at(pl, d), Ml)
        mujoco.mj_fullM(pp := _point_mass_plant(arm7, kg), _at(pp, d), Mp)
        G, w = _rows(arm7, d), payload_weights(kg, m0)
        P = G.T @ (w[:, None] * G)
        assert np.max(np.abs(Ml - M0 - P)) < 1e-12 * np.abs(M0).max()
        Pp = kg * G[:3].T @ G[:3]
        assert np.max(np.abs(Mp - M0 - Pp)) < 1e-6 * np.abs(Pp).max()
        assert np.min(np.linalg.eigvalsh(P - Pp)) > -1e-12
        assert w[3] > 0.0 and np.abs(G[3]).max() > 0.0  # the rotational row is not empty


# -- the bound --------------------------------------------------------------------------------
@pytest.mark.parametrize("m_bar", [0.5, 1.0])
def test_the_bound_holds_for_every_payload_within_it(arm7, m_bar: float) -> None:
    """On 20 random states, payloads of mass 0 < m <= m_bar (m_bar itself and a uniform
    draw), both plants (the loop's and the point-mass model), the true leak of a probe switch
    into the detector's scaled residual and into the task is within the bound; the heaviest
    payload's residual leak within 2.5x of it (measured 1.8-2.0x). The point mass alone leaks
    (almost) nothing: at the task point of a 3-D task the probe accelerates it by nothing
    (Jx Minv tau = 0, so (M + m Jx^T Jx) Minv tau = tau); the loop's leak is its rotational
    row's."""
    rng = np.random.default_rng(5)
    m0 = _ee_mass(arm7.model, arm7)
    d0 = mujoco.MjData(arm7.model)
    arm7.set_start(d0)
    thr = _thr(arm7, arm7.state(d0))
    ratios = []
    for _ in range(20):
        d = _pose(arm7, rng)
        st = arm7.state(d)
        tau = _probe_torque(st)
        Q = leak_split(st.Minv)
        G = _rows(arm7, d)
        for kg in (m_bar, float(rng.uniform(0.05, m_bar))):
            for pm in (_loop_plant(arm7, kg), _point_mass_plant(arm7, kg)):
                true_minv = _with_model(arm7, pm).state(_at(pm, d)).Minv
                for A in (st.Mq / thr[:, None], st.Jx):
                    true = float(np.linalg.norm(A @ (true_minv - st.Minv) @ tau))
                    bound = leak_bound_payload(A, st.Minv, Q, [], G,
                                               payload_weights(m_bar, m0), tau, 0.0)
                    assert true <= bound, (kg, true, bound)
                    if pm.nbody > arm7.model.nbody:  # the point mass (a 0.1 mm sphere)
                        assert true < 1e-4 * bound, (kg, true, bound)
                    elif kg == m_bar and A is not st.Jx:
                        ratios.append(bound / true)
    assert max(ratios) < 2.5, ratios


@pytest.mark.parametrize("eps", [0.1, 0.2])
def test_the_bound_with_a_model_error_holds_over_the_error_box(arm7, eps: float) -> None:
    """A model error and the heaviest payload (the loop's) together: over all 256 corners of
    the error box (every body f = 1 +- e), and the payload at m_bar and m_bar / 2, the plant's
    leak into the residual is within the sum of the two bounds (the model's: the bodies'
    masses f x the plant's), and the worst within 3x of it (measured 2.2x at 10%, 2.6x at
    20%)."""
    rng = np.random.default_rng(13)
    m_bar = 0.5
    d = _pose(arm7, rng)
    st = arm7.state(d)  # the controller's model: the file
    A = st.Mq / _thr(arm7, st)[:, None]
    tau = _probe_torque(st)
    Q, parts, G = leak_split(st.Minv), body_inertias(arm7.model, d), _rows(arm7, d)
    wts = payload_weights(m_bar, _ee_mass(arm7.model, arm7) / (1.0 - eps))
    bound = (leak_bound_bodies(A, st.Minv, Q, parts, tau, eps)
             + leak_bound_payload(A, st.Minv, Q, parts, G, wts, tau, eps))
    worst = 0.0
    for sg in itertools.product((1.0 - eps, 1.0 + eps), repeat=arm7.model.nbody - 1):
        f = np.array((1.0, *sg))
        for kg in (m_bar, 0.5 * m_bar):
            pm = _loop_plant(arm7, kg, f)
            true = float(np.linalg.norm(A @ (_with_model(arm7, pm).state(_at(pm, d)).Minv
                                             - st.Minv) @ tau))
            assert true <= bound, (true, bound)
            worst = max(worst, true)
    assert bound < 3.0 * worst, (worst, bound)


def _middle_factor(arm7, d, G, kg: float, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The loop's plant's Woodbury middle factor C (4, 4) [kg] of a payload ``kg`` on the
    bodies over ``f``, read off MuJoCo's own inverse inertias without and with the payload:
    M^-1 - (M + P)^-1 = L C L^T, L = M^-1 G^T (nv, 4) of full column rank; and the plant's
    W (4,) (its payload body's mass m_0_hat / f_b)."""
    bare = _loop_plant(arm7, 0.0, f)
    Mi = _with_model(arm7, bare).state(_at(bare, d)).Minv
    pm = _loop_plant(arm7, kg, f)
    Mp = _with_model(arm7, pm).state(_at(pm, d)).Minv
    L = np.linalg.pinv(Mi @ G.T)
    C = L @ (Mi - Mp) @ L.T
    W = payload_weights(kg, _ee_mass(bare, arm7))
    Cw = np.linalg.inv(np.diag(1.0 / W) + G @ Mi @ G.T)  # the Woodbury form, a cross-check
    assert np.abs(C - Cw).max() < 1e-10 * np.abs(Cw).max()
    return 0.5 * (C + C.T), W


@pytest.mark.parametrize("eps", [0.1, 0.2])
def test_the_middle_factors_bound_dominates_every_corner_of_the_error_box(
        arm7, eps: float) -> None:
    """payload_middle_bound's K against the true middle factor C of every plant of the error
    box (all 256 corners, every body f = 1 +- e, the model f x the plant) carrying m_bar and
    m_bar / 2, on 2 random states: K - C >= 0 in the Loewner order (its least eigenvalue
    measured +0.96e-3 to +2.2e-3 |K|_2, the armature's), and not loose: the worst corner (all
    f = 1 - e, m_bar) reaches 0.998-0.999 of K along its worst direction (the largest
    eigenvalue of K^-1/2 C K^-1/2). K at the box's other side, (1 + e) in place of (1 - e),
    is below that corner's C (there 1.07 at 10%, 1.15 at 20%). At e = 0, K is the model's
    heaviest payload's own C."""
    rng = np.random.default_rng(17)
    m_bar = 0.5
    m0 = _ee_mass(arm7.model, arm7)
    for _ in range(2):
        d = _pose(arm7, rng)
        st = arm7.state(d)
        G = _rows(arm7, d)
        C0, W0 = _middle_factor(arm7, d, G, m_bar, np.ones(arm7.model.nbody))
        K0 = payload_middle_bound(st.Minv, G, W0, 0.0)
        assert np.abs(K0 - C0).max() < 1e-10 * np.abs(C0).max()
        K = payload_middle_bound(st.Minv, G, payload_weights(m_bar, m0 / (1.0 - eps)), eps)
        wk, Vk = np.linalg.eigh(K)
        assert wk[0] > 0.0
        Kis = (Vk / np.sqrt(wk)) @ Vk.T  # K^-1/2
        nK = float(wk[-1])
        least, reach = np.inf, 0.0
        for sg in itertools.product((1.0 - eps, 1.0 + eps), repeat=arm7.model.nbody - 1):
            f = np.array((1.0, *sg))
            for kg in (m_bar, 0.5 * m_bar):
                C, W = _middle_factor(arm7, d, G, kg, f)
                assert np.all(W <= payload_weights(m_bar, m0 / (1.0 - eps)) * (1 + 1e-15))
                gap = float(np.linalg.eigvalsh(K - C)[0])
                assert gap >= -1e-12 * nK, (sg, kg, gap / nK)
                least = min(least, gap / nK)
                reach = max(reach, float(np.linalg.eigvalsh(Kis @ C @ Kis)[-1]))
        assert -1e-12 <= least < 5e-3, least
        assert 0.99 < reach <= 1.0 + 1e-12, reach


def test_no_payload_bound_no_payload_term(arm7) -> None:
    """m_bar = 0: the payload's term is 0, and the model error's allowance is the round's."""
    d = _pose(arm7, np.random.default_rng(1))
    st = arm7.state(d)
    tau = _probe_torque(st)
    assert leak_bound_payload(st.Jx, st.Minv, leak_split(st.Minv), [], _rows(arm7, d),
                              payload_weights(0.0, 0.5), tau, 0.0) == 0.0


# -- the closed loop on arm7 ------------------------------------------------------------------
def _run(arm7, probe, faults=(), duration=2.0, **kw):
    return simulate_arm(arm7, ArmSettings(duration=duration,
                                          reference=parse_reference("circle:0.03,0.5"),
                                          fault_mode="detect", faults=parse_faults(
                                              list(faults), 7), detect_probe=probe, **kw))


def _detected(res) -> list[tuple[float, str]]:
    return [(t, txt) for t, kind, txt in res.meta["events"] if kind == "detected"]


@pytest.mark.parametrize(("bound", "eps"), [(0.5, 0.0), (1.0, 0.0), (0.5, 0.1)])
def test_healthy_runs_with_a_payload_isolate_nothing(
        arm7, bound: float, eps: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """3-s healthy circles carrying 0.5 kg from the start under a bound of 0.5 or 1 kg (and
    10% model error): nothing isolated, an allowance on every sample that grows with the
    bound's mass."""
    seen: list[tuple[float, ...] | None] = []
    real = ArmDetector.check

    def spy(self, r, J, excluded, allow=None, q=None):  # type: ignore[no-untyped-def]
        seen.append(allow)
        return real(self, r, J, excluded, allow, q=q)

    monkeypatch.setattr(ArmDetector, "check", spy)
    res = _run(arm7, (0.05, 10.0), duration=3.0, model_error=eps, payload=(0.5, 0.0),
               detect_payload=bound)
    assert res.status == "completed" and _detected(res) == []
    assert all(a is not None for a in seen) and len(seen) == res.t.size
    assert res.meta["detect_payload"] == bound
    peak = max(a[0] for a in seen if a is not None)
    assert peak > (3.0 if bound == 1.0 else 1.5), peak


@pytest.mark.parametrize(("motor", "by_ms"), [(7, 40), (3, 60), (6, 40)])
def test_a_dead_motor_is_still_found_with_a_payload(arm7, motor: int, by_ms: float) -> None:
    """Motor 7 / 3 / 6 off at 1.5 s carrying 0.5 kg under its bound: found (measured +16 /
    +20 / +16 ms; without the probe 7 and 3 are not found)."""
    res = _run(arm7, (0.05, 10.0), (f"motor{motor}:off@1.5",), payload=(0.5, 0.0),
               detect_payload=0.5)
    det = _detected(res)
    assert len(det) == 1 and det[0][1].startswith(f"motor{motor} ")
    assert 1.5 <= det[0][0] <= 1.5 + by_ms * 1e-3, det


# -- refusals ---------------------------------------------------------------------------------
def test_refusals(arm7) -> None:
    s = {"duration": 0.01, "fault_mode": "detect", "detect_probe": (0.05, 10.0)}
    with pytest.raises(ConfigurationError, match=r"reaches -1.*give --detect-payload KG"):
        simulate_arm(arm7, ArmSettings(**s, payload=(0.5, 0.0)))
    with pytest.raises(ConfigurationError,
                       match=r"--detect-payload 0.4 kg is below the payload's 0.5 kg"):
        simulate_arm(arm7, ArmSettings(**s, payload=(0.5, 0.0), detect_payload=0.4))
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigurationError, match=r"non-negative finite mass"):
            simulate_arm(arm7, ArmSettings(**s, detect_payload=bad))
    with pytest.raises(ConfigurationError, match=r"it needs --detect-probe"):
        simulate_arm(arm7, ArmSettings(duration=0.01, fault_mode="detect",
                                       detect_payload=0.5))
    # a bound without a payload is taken (the arm may carry up to m_bar)
    assert simulate_arm(arm7, ArmSettings(**s, detect_payload=0.5)).status == "completed"


@pytest.mark.parametrize(("extra", "want"), [
    (["--payload", "0.5@0"], "give --detect-payload KG"),
    (["--payload", "0.5@0", "--detect-payload", "0.25"], "is below the payload's 0.5 kg"),
    (["--detect-payload", "-1"], "non-negative finite mass"),
    (["--detect-payload", "nan"], "non-negative finite mass"),
    (["--detect-payload", "x"], "malformed number"),
])
def test_the_command_line_refuses_in_one_line(capsys, extra: list[str], want: str) -> None:
    base = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.02", "--no-record",
            "--fault-mode", "detect", "--detect-probe", "0.05"]
    try:
        rc = main([*base, *extra])
    except SystemExit as exc:  # argparse's own refusal (a usage line, then the error)
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and want in err[-1], err
    assert len([line for line in err if not line.startswith("usage")]) == 1, err


def test_the_command_line_takes_a_payload_within_its_bound(capsys) -> None:
    base = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.02", "--no-record",
            "--fault-mode", "detect"]
    assert arm_compiled.ready(True) is None  # built (the loop row below is the kernel's)
    assert main([*base, "--detect-probe", "0.05", "--payload", "0.5@0",
                 "--detect-payload", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "| loop | compiled |" in out  # the kernel's since round 40
    assert main([*base, "--detect-payload", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "it needs --detect-probe" in err[0], err


def test_the_kernel_takes_it_now(arm7, monkeypatch: pytest.MonkeyPatch) -> None:
    """The probe with a payload bound is the compiled step's since round 40 (with or without
    a payload, with a model error besides): ``unsupported`` names none of them
    (tests/test_arm_compiled_probe_payload.py compares the loops)."""
    monkeypatch.setattr(arm_compiled.cache, "available", lambda: None)
    for kw in ({"payload": (0.5, 0.0), "detect_payload": 0.5}, {"detect_payload": 0.5},
               {"payload": (0.5, 0.0), "detect_payload": 0.5, "model_error": 0.1}):
        s = ArmSettings(duration=1.0, fault_mode="detect", detect_probe=(0.05, 10.0), **kw)
        assert arm_compiled.unsupported(arm7, s) is None, kw
