"""The probe's leak allowance on a redundant ``--model`` arm with a model error
(clfadapt/taskspace/preload_nd.py ``ProbeLeak``, ``leak_bound_bodies``; the arm detector's
``allow``): the probe lies in null((D J_u)^T) of the controller's model, so with masses off
by up to e it accelerates the plant, and the detector widens its change test by a bound on
that leak. The bound must hold against the plant's true leak on random states and model
errors and stay within a small factor of the worst plant the error box holds; the filter run
on the probe's torque must be the detector's own; healthy runs isolate nothing and dead motors
are still found (arm7's 3 cm circle, ``--detect-probe 0.05``); a payload stays refused."""

from __future__ import annotations

import copy
import itertools
from pathlib import Path

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, MjcfRobot, from_mjcf
from clfadapt.run.cli import main
from clfadapt.sim import arm_loop
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.estimator_nd import KalmanND
from clfadapt.taskspace.fault_detect_nd import ArmDetector
from clfadapt.taskspace.preload_nd import (
    ProbeLeak,
    body_inertias,
    choose_signs,
    leak_bound,
    leak_bound_bodies,
    leak_split,
    null_vector_nd,
)


@pytest.fixture(scope="module")
def arm7():
    return from_mjcf(ARM7_XML, ee="ee")


def _with_model(robot: MjcfRobot, model: mujoco.MjModel) -> MjcfRobot:
    out = MjcfRobot.__new__(MjcfRobot)
    out.__dict__.update(robot.__dict__)
    out.model = model
    return out


def _pose(arm7, rng):
    d = mujoco.MjData(arm7.model)
    arm7.set_start(d)
    d.qpos[arm7.qpos_adr] += rng.uniform(-0.3, 0.3, len(arm7.qpos_adr))
    d.qvel[arm7.dofs] = rng.uniform(-0.5, 0.5, len(arm7.dofs))
    return d


def _plant_minv(arm7, d, f: np.ndarray) -> np.ndarray:
    """The inverse inertia of a plant whose bodies are the model's / f (the model = f x the
    plant, as arm_loop._controller_model makes it), at d's state."""
    pm = copy.copy(arm7.model)
    pm.body_mass[:] /= f
    pm.body_inertia[:] /= f[:, None]
    dp = mujoco.MjData(pm)
    dp.qpos[:], dp.qvel[:] = d.qpos, d.qvel
    return _with_model(arm7, pm).state(dp).Minv


def _probe_torque(st, amp: float = 0.05) -> np.ndarray:
    """A switch of the probe, +a to -a: its joint torque B^T (2 a n) [N m]."""
    n = null_vector_nd(st.J, np.ones(7), choose_signs(st.J, np.ones(7)))
    assert n is not None
    return st.B.T @ (2.0 * amp * n)


def _thr(arm7, st) -> np.ndarray:
    _, det = arm_loop._make_detector(ArmSettings(), st, arm7, float(arm7.model.opt.timestep))
    return det.thr


# -- the bound ---------------------------------------------------------------------------------
def test_the_body_parts_sum_to_the_inertia_less_the_armature(arm7) -> None:
    d = _pose(arm7, np.random.default_rng(1))
    st = arm7.state(d)
    parts = body_inertias(arm7.model, d)
    M = np.zeros((arm7.model.nv, arm7.model.nv))
    mujoco.mj_fullM(arm7.model, d, M)  # the engine's M_q (st.Mq adds dt D, the implicit part)
    want = M - np.diag(arm7.model.dof_armature)
    assert np.max(np.abs(sum(parts) - want)) < 1e-12 * np.abs(st.Mq).max()
    assert np.max(np.abs(st.Mq - M)) > 0.0  # the implicit damping: in neither's scaled part
    assert len(parts) == 8 and all(np.min(np.linalg.eigvalsh(P)) > -1e-12 for P in parts)


@pytest.mark.parametrize("eps", [0.1, 0.2])
def test_the_bound_holds_against_the_plants_true_leak(arm7, eps: float) -> None:
    """On 30 random states and model errors (uniform in +-e per body, the loop's draw) the
    plant's true leak of a probe switch, into the detector's scaled residual T^-1 M_qd qdd
    and into the task acceleration Jx qdd, is within both bounds; and the body-by-body bound
    is no looser than the whole-E one where that matters (median)."""
    rng = np.random.default_rng(7)
    d0 = mujoco.MjData(arm7.model)
    arm7.set_start(d0)
    thr = _thr(arm7, arm7.state(d0))  # the detector's thresholds at the start (a scaling)
    ratios = []
    for trial in range(30):
        s = ArmSettings(model_error=eps, seed=int(rng.integers(1 << 30)))
        cm = arm_loop._controller_model(arm7, s)
        ctl = _with_model(arm7, cm)
        d = _pose(arm7, rng)
        dc = mujoco.MjData(cm)
        dc.qpos[:], dc.qvel[:] = d.qpos, d.qvel
        st = ctl.state(dc)
        true_minv = arm7.state(d).Minv  # the plant: the file's masses
        tau = _probe_torque(st)
        Q, parts = leak_split(st.Minv), body_inertias(cm, dc)
        for A in (st.Mq / thr[:, None], st.Jx):
            true = float(np.linalg.norm(A @ (true_minv - st.Minv) @ tau))
            body = leak_bound_bodies(A, st.Minv, Q, parts, tau, eps)
            whole = leak_bound(A, Q, tau, eps)
            assert 0.0 < true <= body and true <= whole, (trial, true, body, whole)
            ratios.append((body / true, whole / true))
    r = np.array(ratios)
    assert np.median(r[:, 0]) < np.median(r[:, 1])
    assert np.median(r[:, 0]) < 15.0  # random draws cancel in part (measured 6-8)


@pytest.mark.parametrize("eps", [0.1, 0.2])
def test_the_bound_is_within_a_factor_of_the_worst_plant(arm7, eps: float) -> None:
    """Not vacuous: over all 256 corners of the error box (every body's f = 1 +- e) the worst
    plant's leak into the detector's residual comes within 2.5x of the body-by-body bound
    (measured 1.5-1.9x), and none exceeds it."""
    rng = np.random.default_rng(11)
    d = _pose(arm7, rng)
    st = arm7.state(d)
    A = st.Mq / _thr(arm7, st)[:, None]
    tau = _probe_torque(st)
    bound = leak_bound_bodies(A, st.Minv, leak_split(st.Minv), body_inertias(arm7.model, d),
                              tau, eps)
    worst = 0.0
    for sg in itertools.product((1.0 - eps, 1.0 + eps), repeat=arm7.model.nbody - 1):
        f = np.array((1.0, *sg))
        worst = max(worst, float(np.linalg.norm(A @ (_plant_minv(arm7, d, f) - st.Minv)
                                                @ tau)))
    assert worst <= bound < 2.5 * worst, (worst, bound)


@pytest.mark.parametrize("vel", [True, False])
def test_the_leak_filter_is_the_detectors_filter(vel: bool) -> None:
    """ProbeLeak runs the detector's own filter: its d^ equals KalmanND's on a double
    integrator driven by the same signal (the torque standing in for the acceleration), on
    exact sensing's velocity-measured filter and on an encoder's position-only one."""
    dt = 2e-3
    noise = (1e-7, 1e-4) if vel else (1e-5, 0.0)
    kf = KalmanND(3, dt, noise, velocity_measured=vel, settle=0.025)
    pl = ProbeLeak(0.2, kf.K, dt, 3, 10)
    rng = np.random.default_rng(4)
    p, v, x = np.zeros(3), np.zeros(3), np.zeros(3)
    kf.step(p, v, np.zeros(3))
    pl.step()
    for i in range(400):
        x = rng.normal(0.0, 1.0, 3) if i % 50 == 0 else x  # a square-ish wave
        pl.push(x)
        v = v + dt * x
        p = p + dt * v
        kf.step(p, v, np.zeros(3))
        pl.step()
        assert np.allclose(pl.f, kf.d, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(kf.d).max()))
    assert np.abs(kf.d).max() > 0.1  # it did move


def test_the_detector_takes_the_allowance() -> None:
    """|dr| - rho <= 1 is healthy: a residual step of 5 thresholds with rho = 4.5 passes, the
    same step with rho = 2.5 is tested (and fitted to its motor), rho = 0 is the test without
    an allowance."""
    dt = 1e-3
    J = np.eye(3)

    def run(allow):
        det = ArmDetector(dt, np.ones(3) / (6.0 * np.sqrt(2.0)), 0.0)
        r = np.zeros(3)
        out = []
        for i in range(80):
            if i == 30:
                r = np.array([5.0, 0.0, 0.0])
            out.append(det.check(r, J, np.zeros(3, dtype=bool),
                                 None if allow is None else (allow,) * len(det.lags)))
        return [o for o in out if o[0] is not None]

    assert run(4.5) == []
    hit = run(2.5)
    assert len(hit) == 1 and hit[0][0] == 0
    assert run(0.0) == run(None) and run(None)[0][0] == 0


# -- the closed loop on arm7 -------------------------------------------------------------------
def _run(arm7, probe, faults=(), duration=2.0, **kw):
    return simulate_arm(arm7, ArmSettings(duration=duration,
                                          reference=parse_reference("circle:0.03,0.5"),
                                          fault_mode="detect", faults=parse_faults(
                                              list(faults), 7), detect_probe=probe, **kw))


def _detected(res) -> list[tuple[float, str]]:
    return [(t, txt) for t, kind, txt in res.meta["events"] if kind == "detected"]


@pytest.mark.parametrize("eps", [0.1, 0.2])
def test_healthy_runs_isolate_nothing_and_the_allowance_covers_every_switch(
        arm7, eps: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """3-s healthy circles at 10% and 20% model error, with and without the probe: nothing
    isolated. With the probe rho is given on every sample; the short lag's follows each switch
    through the filter (measured at 20%: 5.3 thresholds 24 ms after a switch, 0.07 at 48 ms)."""
    seen: list[tuple[float, tuple[float, ...] | None]] = []
    real = ArmDetector.check

    def spy(self, r, J, excluded, allow=None, q=None):  # type: ignore[no-untyped-def]
        seen.append((len(seen), allow))
        return real(self, r, J, excluded, allow, q=q)

    monkeypatch.setattr(ArmDetector, "check", spy)
    on = _run(arm7, (0.05, 10.0), duration=3.0, model_error=eps)
    assert on.status == "completed" and _detected(on) == []
    assert all(a is not None for _, a in seen) and len(seen) == on.t.size
    rho = np.array([a[0] for _, a in seen])  # the short lag's
    ms = np.round(np.arange(rho.size) * on.meta["dt"] * 1e3) % 50.0  # since the last switch
    late = rho[100:][ms[100:] >= 46.0]
    peak = rho[100:][(ms[100:] >= 20.0) & (ms[100:] <= 28.0)]
    assert np.median(late) < 0.05 * np.median(peak) and np.median(peak) > 1.0
    seen.clear()
    off = _run(arm7, None, duration=3.0, model_error=eps)
    assert off.status == "completed" and _detected(off) == []
    assert all(a is None for _, a in seen)  # no probe: the detector as before


@pytest.mark.parametrize(("eps", "motor", "by_ms"), [
    (0.1, 7, 40), (0.1, 3, 40), (0.1, 6, 40), (0.2, 7, 100), (0.2, 3, 100), (0.2, 6, 40)])
def test_a_dead_motor_is_still_found(arm7, eps: float, motor: int, by_ms: float) -> None:
    """Motor 7 / 3 / 6 off at 1.5 s on the circle with model error: with the probe found
    (measured: at 10% +18 / +20 / +16 ms, at 20% +64 / +70 / +18 ms); without it motors 7 and
    3 are never found (a not-found event), motor 6 at +16 ms."""
    spec = (f"motor{motor}:off@1.5",)
    on = _run(arm7, (0.05, 10.0), spec, model_error=eps)
    det = _detected(on)
    assert len(det) == 1 and det[0][1].startswith(f"motor{motor} ")
    assert 1.5 <= det[0][0] <= 1.5 + by_ms * 1e-3, det
    if motor != 6:
        off = _run(arm7, None, spec, model_error=eps)
        assert _detected(off) == []
        assert [k for _, k, _ in off.meta["events"] if k != "not-isolated"] == [
            "fault", "not-found"]


# -- a payload, refused --------------------------------------------------------------------
def test_a_payload_is_refused_with_its_reason(arm7, tmp_path: Path, capsys) -> None:
    with pytest.raises(ConfigurationError, match=r"reaches -1"):
        simulate_arm(arm7, ArmSettings(duration=0.01, fault_mode="detect",
                                       detect_probe=(0.05, 10.0), payload=(0.5, 0.0)))
    base = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.02", "--no-record",
            "--fault-mode", "detect", "--detect-probe", "0.05"]
    assert main([*base, "--model-error", "20"]) == 0
    capsys.readouterr()
    assert main([*base, "--payload", "0.5@0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--payload" in err[0] and "reaches -1" in err[0], err
