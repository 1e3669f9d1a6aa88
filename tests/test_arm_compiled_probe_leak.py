"""The probe's leak allowance under a model error in the arm kernel (issue 25;
``clfadapt/taskspace/probe_leak_compiled.py`` in ``clfadapt/sim/arm_kernel.py``) against the
Python arm loop's :class:`~clfadapt.taskspace.preload_nd.ProbeLeak`, the readable reference.

- **The kernel's functions** (run here as plain Python on numpy arrays, MuJoCo's
  ``mj_jacBodyCom`` through the bindings where the kernel calls it by address) against
  ``ProbeLeak`` on random states of arm7 with a random model error: the filtered torque bit
  for bit, rho per lag to 1e-13 (measured 7.1e-15: v^T Minv v and Jacobi's lambda_max(A Minv
  A^T) for numpy's |Q v| and |A Q|_2 with Q from eigh, each body's M_b w in factored form),
  the pushed torque to rounding.
- **Runs** on the frictionless arm7 (3 cm circle, ``--detect-probe 0.05``) with 10 % and 20 %
  model error within the tolerances of ``tests/test_arm_compiled.py``, compiled with no
  fallback: healthy runs isolate nothing and hand Python only the first sample (the probe's
  pattern); motors 7, 3 and 6 off at 1.5 s are isolated at the same sample in both loops,
  Python stepping only the pattern's, the fault's and the declaration's samples (after
  motor 6's loss the loops' rounding grows, as it does without the probe: the rows compare
  up to the fault there).
"""

from __future__ import annotations

import copy
from types import SimpleNamespace
from typing import Any

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import MjcfRobot
from clfadapt.sim import arm_compiled, arm_loop
from clfadapt.sim.arm_loop import ArmSettings
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace import probe_leak_compiled as lc
from clfadapt.taskspace.preload_nd import ProbeLeak, body_inertias, leak_split
from tests.test_arm_compiled import RTOL_LAW, _both, _rel
from tests.test_arm_compiled_guards import assert_same

CIRCLE = "circle:0.03,0.5"
PROBE = (0.05, 10.0)


# == the kernel's functions against ProbeLeak ==================================================

def _with_model(robot: MjcfRobot, model: mujoco.MjModel) -> MjcfRobot:
    out = MjcfRobot.__new__(MjcfRobot)
    out.__dict__.update(robot.__dict__)
    out.model = model
    return out


def _detector(arm7: Any) -> tuple[Any, Any]:
    d = mujoco.MjData(arm7.model)
    arm7.set_start(d)
    return arm_loop._make_detector(ArmSettings(), arm7.state(d), arm7,
                                   float(arm7.model.opt.timestep))


@pytest.mark.parametrize("eps", [0.1, 0.2])
def test_the_kernels_allowance_equals_probe_leak_on_random_cases(arm7: Any, eps: float) -> None:
    """6 model errors x 60 samples of random states and probe torques (a square-ish wave
    through the normalised B, a motor told dead in half the cases): the filter's d^ bit for
    bit, rho per lag within 1e-13, the torque B^T D (u - u_law) within 1e-15, zero where the
    torque never changed (Delta f = 0)."""
    rng = np.random.default_rng(int(eps * 100))
    kf, det = _detector(arm7)
    dt = float(arm7.model.opt.timestep)
    nv, k = arm7.model.nv, arm7.k
    dofs = np.asarray(arm7.dofs, dtype=np.int64)
    ndof = dofs.size
    thr = np.concatenate([np.broadcast_to(t, (ndof,)) for t in det.thrs]).astype(float)
    d0 = mujoco.MjData(arm7.model)
    arm7.set_start(d0)
    worst, worst_t, seen = 0.0, 0.0, 0
    for case in range(6):
        s = ArmSettings(model_error=eps, seed=int(rng.integers(1 << 30)))
        cm = arm_loop._controller_model(arm7, s)
        ctl = _with_model(arm7, cm)
        cd = mujoco.MjData(cm)
        pl = ProbeLeak(eps, kf.K, dt, nv, det.lags[-1] + 1)
        lk = lc.pack(pl, cm, ndof, k)
        o = lc.offsets(nv, ndof, int(lk[lc.LK_NB]), int(lk[lc.LK_DEPTH]), k)
        assert int(lk[lc.LK_NB]) == len(body_inertias(cm, cd)) == 8
        eff = np.ones(k)
        if case % 2:
            eff[int(rng.integers(k))] = 0.0
        hl = np.concatenate([np.ones(k), np.zeros(k), eff, np.zeros(k)])
        n = rng.normal(0.0, 1.0, k)
        for i in range(60):
            cd.qpos[:] = d0.qpos
            cd.qpos[arm7.qpos_adr] += rng.uniform(-0.4, 0.4, len(arm7.qpos_adr))
            cd.qvel[:] = rng.uniform(-1.0, 1.0, nv)
            st = ctl.state(cd)
            pl.step()
            want = pl.allowance(st.Minv, st.Mq[np.ix_(dofs, dofs)], dofs, det.lags, det.thrs,
                                body_inertias(cm, cd))
            lc.step(lk, nv, ndof, k)
            lc.fill_bodies(lk, cm, cd, ndof, k)
            lc.allowance(lk, st.Minv.ravel().copy(), st.Mq.ravel().copy(), dofs, thr, 0, nv,
                         ndof, k, len(det.lags), det.lags[0], det.lags[-1])
            assert np.array_equal(lk[o[9]:o[9] + nv], pl.f)
            got = lk[o[23]:o[23] + len(det.lags)]
            for a, b in zip(want, got, strict=True):
                if a == 0.0:
                    assert b == 0.0
                else:
                    worst = max(worst, abs(a - b) / a)
                    seen += 1
            u_law = rng.normal(0.0, 0.3, k)
            u = u_law + (0.0 if i < 3 else 0.05 if (i // 10) % 2 else -0.05) * n
            pl.push(st.B.T @ (eff * (u - u_law)))
            lc.save(lk, u_law, nv, ndof, k)
            lc.push(lk, u, st.B.ravel().copy(), hl, 2 * k, nv, ndof, k)
            if np.any(pl._tau != 0.0):
                worst_t = max(worst_t, float(np.max(np.abs(lk[o[10]:o[10] + nv] - pl._tau)
                                                    / np.max(np.abs(pl._tau)))))
            lc.commit(lk, nv, ndof, k)
    assert worst < 1e-13 and worst_t < 1e-15, (worst, worst_t)
    assert seen > 500  # rho > 0 on nearly every sample


def test_the_allowance_needs_no_square_root(arm7: Any) -> None:
    """The kernel forms neither Q = Minv^1/2 nor A Q: on random states of arm7 its G (ndof,
    ndof) is A Minv A^T to 1e-13 and the largest column of its Jacobi's matrix is
    lambda_max(G) = |A Q|_2^2 with Python's Q (leak_split) and numpy's SVD to 1e-13, per lag;
    |Q v|^2 = v^T Minv v for each body's v_b (the kernel's v, y) to 1e-13."""
    rng = np.random.default_rng(2)
    kf, det = _detector(arm7)
    nv, k = arm7.model.nv, arm7.k
    dofs = np.asarray(arm7.dofs, dtype=np.int64)
    ndof = dofs.size
    thr = np.concatenate([np.broadcast_to(t, (ndof,)) for t in det.thrs]).astype(float)
    pl = ProbeLeak(0.2, kf.K, 2e-3, nv, det.lags[-1] + 1)
    lk = lc.pack(pl, arm7.model, ndof, k)
    o = lc.offsets(nv, ndof, int(lk[lc.LK_NB]), int(lk[lc.LK_DEPTH]), k)
    lk[o[5]:o[5] + nv] = 1.0  # f: Delta f != 0 over both lags (the history is zeros)
    d = mujoco.MjData(arm7.model)
    for _ in range(20):
        arm7.set_start(d)
        d.qpos[arm7.qpos_adr] += rng.uniform(-1.0, 1.0, len(arm7.qpos_adr))
        mujoco.mj_forward(arm7.model, d)
        st = arm7.state(d)
        lc.step(lk, nv, ndof, k)
        lc.fill_bodies(lk, arm7.model, d, ndof, k)
        Q = leak_split(st.Minv)
        for li, th in enumerate(det.thrs):  # each lag alone: its G stays in the scratch
            lc.allowance(lk, st.Minv.ravel().copy(), st.Mq.ravel().copy(), dofs, thr,
                         li * ndof, nv, ndof, k, 1, det.lags[li], det.lags[li])
            A = st.Mq[np.ix_(dofs, dofs)] / np.broadcast_to(th, (ndof,))[:, None]
            G = lk[o[18]:o[18] + ndof * ndof].reshape(ndof, ndof)
            want = A @ st.Minv[np.ix_(dofs, dofs)] @ A.T
            assert np.max(np.abs(G - want)) < 1e-13 * np.max(np.abs(want))
            aq = np.linalg.norm(A @ Q[dofs], 2)
            lam = np.max(np.linalg.norm(lk[o[17]:o[17] + ndof * ndof].reshape(ndof, ndof),
                                        axis=0))
            assert abs(lam - aq * aq) < 1e-13 * aq * aq
            v, y = lk[o[21]:o[21] + nv], lk[o[22]:o[22] + nv]  # the last body's v_b, Minv v_b
            assert np.max(np.abs(y - st.Minv @ v)) < 1e-13 * np.max(np.abs(y))
            assert abs(v @ y - np.sum((Q @ v) ** 2)) < 1e-13 * (v @ y)


def test_the_state_goes_to_python_and_back(arm7: Any) -> None:
    """pack, absorb and sync carry the filter, the torque and the history (the ring's order)
    both ways: a ProbeLeak stepped by the kernel's functions equals one stepped by itself."""
    kf, det = _detector(arm7)
    nv, k, ndof = arm7.model.nv, arm7.k, len(arm7.dofs)
    rng = np.random.default_rng(5)
    a = ProbeLeak(0.2, kf.K, 2e-3, nv, det.lags[-1] + 1)
    b = copy.deepcopy(a)
    lk = lc.pack(b, arm7.model, ndof, k)
    o = lc.offsets(nv, ndof, int(lk[lc.LK_NB]), int(lk[lc.LK_DEPTH]), k)
    for i in range(3 * (det.lags[-1] + 1) + 1):
        tau = rng.normal(0.0, 1.0, nv)
        a.step()
        a.push(tau)
        if i % 7 == 3:  # a sample Python steps: the kernel's state to it and back
            lc.absorb(b, lk, ndof, k)
            b.step()
            b.push(tau)
            lc.sync(b, lk, ndof, k)
        else:
            lc.step(lk, nv, ndof, k)
            lk[o[10]:o[10] + nv] = tau
            lc.commit(lk, nv, ndof, k)
    lc.absorb(b, lk, ndof, k)
    assert np.array_equal(a.f, b.f) and np.array_equal(a._tau, b._tau)
    assert [h.tolist() for h in a._hist] == [h.tolist() for h in b._hist]


# == runs on the frictionless arm7 =============================================================

def _settings(duration: float, faults: tuple[str, ...] = (), **kw: Any) -> ArmSettings:
    base: dict[str, Any] = {"duration": duration, "reference": parse_reference(CIRCLE),
                            "fault_mode": "detect", "detect_probe": PROBE}
    return ArmSettings(**{**base, "faults": parse_faults(list(faults), 7), **kw})


def _detected(res: Any) -> list[tuple[float, str]]:
    return [(t, txt) for t, kind, txt in res.meta["events"] if kind == "detected"]


def test_the_leak_allowance_is_compiled_now(arm7: Any) -> None:
    """The probe with a model error is the kernel's on a serial arm, and so (round 40) with a
    --detect-payload bound and on a closed chain (tests/test_arm_compiled_probe_payload.py);
    without a bound a payload is refused before either loop (probe_refusal)."""
    if arm_compiled.cache.available() is not None:
        pytest.fail(f"no compiled step here: {arm_compiled.cache.available()}")
    assert arm_compiled.unsupported(arm7, _settings(0.1, model_error=0.2)) is None
    assert arm_compiled.unsupported(arm7, _settings(0.1, model_error=0.2, payload=(0.5, 0.0),
                                                    detect_payload=0.5)) is None
    with pytest.raises(ConfigurationError, match="--detect-payload KG"):
        arm_loop.simulate_arm(arm7, _settings(0.1, model_error=0.2, payload=(0.5, 0.0)))


def _spied(monkeypatch: pytest.MonkeyPatch) -> tuple[list[int], list[ProbeLeak]]:
    stepped: list[int] = []
    real = arm_compiled._py_step

    def spy(r: Any, i: int, *a: Any, **kw: Any) -> Any:
        stepped.append(i)
        return real(r, i, *a, **kw)

    made: list[ProbeLeak] = []
    init = ProbeLeak.__init__

    def record(self: ProbeLeak, *a: Any, **kw: Any) -> None:
        init(self, *a, **kw)
        made.append(self)

    monkeypatch.setattr(arm_compiled, "_py_step", spy)
    monkeypatch.setattr(ProbeLeak, "__init__", record)
    return stepped, made


def _same_leak(a: ProbeLeak, b: ProbeLeak, tol: float = 1e-9) -> None:
    """The two loops' ProbeLeak at the run's end: the filter and its history within ``tol``
    of their largest entry."""
    scale = max(float(np.max(np.abs(np.array(a._hist)))), 1e-300)
    assert float(np.max(np.abs(np.array(a._hist) - np.array(b._hist)))) <= tol * scale
    assert float(np.max(np.abs(a._tau - b._tau))) <= tol * max(
        float(np.max(np.abs(a._tau))), 1e-300)


def _agree_to_the_fault(py: Any, cc: Any, made: list[Any], motor: int, t_fault: float) -> None:
    """The two loops' runs agree within the tolerances, and so do their allowances; for motor
    6, whose loss makes the loops' rounding grow (measured x 7.7e-7 by 1.62 s at 10 %), the
    events and status, and the rows up to the fault at ``t_fault`` [s]."""
    if motor == 6:
        assert py.meta["events"] == cc.meta["events"] and py.status == cc.status
        n = round(t_fault / cc.meta["dt"])
        for f in ("x", "tau", "c_hat", "V", "W"):
            assert _rel(getattr(py, f)[:n], getattr(cc, f)[:n]) <= RTOL_LAW, f
        _same_leak(made[0], made[1], 1e-4)
    else:
        assert_same(py, cc)
        _same_leak(made[0], made[1])


@pytest.mark.parametrize("eps", [0.1, 0.2])
def test_a_healthy_run_with_model_error_equals_the_loop(
        arm7_smooth: Any, eps: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """2-s healthy probed circles at 10 % and 20 % model error: within the tolerances, no
    isolation in either loop, only the first sample (the pattern's) Python's, and the
    kernel's ProbeLeak state handed back equal to the loop's."""
    stepped, made = _spied(monkeypatch)
    py, cc = _both(arm7_smooth, _settings(2.0, model_error=eps))
    assert stepped == [0]
    assert_same(py, cc)
    assert py.status == "completed" and _detected(py) == [] and py.meta["events"] == []
    assert len(made) == 2
    _same_leak(made[0], made[1])


@pytest.mark.slow
@pytest.mark.parametrize(("eps", "motor"), [(0.1, 7), (0.1, 3), (0.1, 6), (0.2, 7), (0.2, 3),
                                            (0.2, 6)])
def test_the_isolations_come_at_the_same_sample(arm7_smooth: Any, eps: float, motor: int,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Motor 7 / 3 / 6 off at 1.5 s with 10 % and 20 % model error: the same events in both
    loops, the motor found within 100 ms (measured: 10 % +18 / +20 / +18 ms, 20 % +66 / +70 /
    +22 ms), Python stepping only the first sample, the fault's and the declaration's (where
    the loop's ArmProbe picks the new healthy set's pattern), and the leak's state the same
    at the end (the history in step after the Python samples). The whole run within the
    tolerances for motors 7 and 3 (measured x 2-4e-13); after motor 6's loss the two loops'
    rounding grows (x 7.7e-7 at 10 %, 1.8e-9 at 20 % by 1.62 s), and so it does without the
    probe (8.9e-8 and 1.4e-8, the kernel's detector alone): there the rows up to the fault."""
    stepped, made = _spied(monkeypatch)
    py, cc = _both(arm7_smooth, _settings(1.62, (f"motor{motor}:off@1.5",), model_error=eps))
    dt = cc.meta["dt"]
    _agree_to_the_fault(py, cc, made, motor, 1.5)
    det = _detected(cc)
    assert len(det) == 1 and det[0][1].startswith(f"motor{motor} "), det
    assert 1.5 < det[0][0] <= 1.6, det
    at = round(det[0][0] / dt)
    assert stepped == [0, round(1.5 / dt), at], (stepped, at)


# == the kernel's change test with the allowance ===============================================

def _kernel_fit_allowed(det: Any, r: np.ndarray, allow: tuple[float, ...], h: np.ndarray,
                        excl: np.ndarray, Mq: np.ndarray, Minv: np.ndarray, B: np.ndarray
                        ) -> tuple[bool, float, float] | None:
    """The kernel's statistic with the allowance (the lag exceeding its rho most) and its
    ``_det_fit`` with that rho as ``cut``, on the state ``det`` has before its check of r:
    None where the kernel would not reach the fit, else (hand to Python, run, run_j)."""
    from clfadapt.sim import arm_kernel as ak
    from clfadapt.taskspace.fault_detect_nd import FIT_TOL, ISOLATE_MARGIN

    n, k = r.size, h.shape[0]
    hist = [*det._hist, r][-(det.lags[-1] + 1):]
    if det._quiet > 0 or len(hist) <= det.L:
        return None
    nmax, lsel, cut = -np.inf, 0, 0.0
    for li, (lag, th) in enumerate(zip(det.lags, det.thrs, strict=True)):
        if len(hist) <= lag:
            break
        over = float(np.sqrt(np.sum(((hist[-1] - hist[-1 - lag]) / th) ** 2))) - allow[li]
        if over > nmax:
            nmax, lsel, cut = over, li, allow[li]
    if nmax <= 1.0 or det._bad + 1 < det.P:
        return None
    kf = SimpleNamespace(m=n, p=np.zeros(n), v=np.zeros(n), d=np.zeros(n), _started=True,
                         K=np.zeros((3, 2)), velocity_measured=True)
    par = arm_compiled._det_params((kf, det, np.zeros((1, 0, n)), [], []), n, n, k)
    a, o = par["a"], par["o"]
    cnt = int(a[o[6] + 4]) + 1
    a[o[12]:o[12] + n] = r
    a[o[13] + 4] = det._run_j
    hl = np.concatenate([np.ones(k), np.zeros(k), np.where(excl, 0.0, 1.0), np.zeros(k)])
    go = ak._det_fit(a, 0, n, k, n, par["cap"], cnt, lsel, nmax, det.lags[0], det.lags[-1],
                     np.arange(n, dtype=np.int64), Mq.ravel().copy(), Minv.ravel().copy(),
                     B.ravel().copy(), hl, o[7], o[16], o[12], o[13], o[6], o[14], o[17],
                     o[18], o[19], o[20], o[21], par["kc"], det.confirm, FIT_TOL,
                     ISOLATE_MARGIN, cut, 0, o[24], float(det.limit_memory),  # no limits
                     allow[1 - lsel] if len(det.lags) == 2 else 0.0)  # the other lag's
    return bool(go), float(a[o[13] + 2]), float(a[o[13] + 4])


@pytest.mark.parametrize("seed", range(3))
def test_the_kernels_fit_with_the_allowance_decides_as_the_check(seed: int) -> None:
    """Residual steps along one motor's direction with a part off it (0.4-0.7 thresholds,
    which only the allowance's cut makes consistent), above and below the margin, and two
    motors at once (the second 4 thresholds: past the healthy rest), under an allowance per
    lag that changes every 50 samples: on every sample
    whose test failed for its persistence the kernel's fit hands Python the sample exactly
    where ``ArmDetector.check(allow=)`` declares or reports, else the same counters; each
    outcome occurs."""
    from clfadapt.taskspace.fault_detect_nd import ArmDetector

    rng = np.random.default_rng(100 + seed)
    n, k = 5, 4
    Am = rng.normal(size=(n, n))
    Mq = Am @ Am.T + n * np.eye(n)
    Minv = np.linalg.inv(Mq)
    B = rng.normal(size=(k, n))
    h = (Minv @ B.T).T @ Mq
    det = ArmDetector(0.002, rng.uniform(0.005, 0.02, n), 1e-3, hold_s=0.025, lag_s=0.015,
                      long_lag_s=0.05, confirm_s=0.025)
    excl = np.zeros(k, dtype=bool)
    th = det.thrs[0]
    seen = {"declared": 0, "note": 0, "kernel": 0}

    def unit(j: int) -> np.ndarray:  # motor j's direction, one threshold long
        return h[j] / np.linalg.norm(h[j] / th)  # type: ignore[no-any-return]

    def off(j: int) -> np.ndarray:  # a direction off motor j's, one threshold long
        g = rng.normal(size=n) * th
        u = unit(j) / th
        g = g / th - (g / th @ u) / (u @ u) * u
        return g / np.linalg.norm(g) * th  # type: ignore[no-any-return]

    base = np.zeros(n)
    allow = (0.0, 0.0)
    for t in range(1500):
        if t % 50 == 0:
            allow = (float(rng.uniform(0.3, 1.5)), float(rng.uniform(0.3, 1.5)))
        if t % 100 == 30:
            kind, j = int(rng.integers(3)), int(rng.integers(k))
            size = (rng.uniform(3.5, 5.0), rng.uniform(2.0, 2.8), 2.5)[kind]
            base = base + size * unit(j) + rng.uniform(0.4, 0.7) * off(j)
            if kind == 2:
                base = base + 4.0 * unit((j + 1) % k)  # past the healthy rest too
        r = base + rng.normal(0.0, 0.02, n) * th
        want = _kernel_fit_allowed(det, r, allow, h, excl, Mq, Minv, B)
        jd, _, note = det.check(r, h, excl, allow)
        if want is None:
            assert jd is None and note is None, t
            continue
        go, run, run_j = want
        assert go == (jd is not None or note is not None), t
        if jd is not None:
            seen["declared"] += 1
        elif note is not None:
            seen["note"] += 1
        else:
            seen["kernel"] += 1
            assert (run, run_j) == (det._run, det._run_j), t
    assert min(seen.values()) > 0, seen
