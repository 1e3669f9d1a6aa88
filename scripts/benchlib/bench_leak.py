"""The probe's leak allowance alone, per sample (``scripts/bench_arm_probe_leak.py
--per-sample``): ``probe_leak_compiled.allowance`` jitted as the arm kernel jits it (its
one-sided Jacobi bound from ``sim/jacobi_compiled.py``), driven by a jitted loop over
1000 samples of a smooth arm7 trajectory (q = q0 + 0.3 sin(pi t + phi_j) rad at the run's
dt) with 20 % model error and a probe torque that switches every 10 samples; the loop with
the allowance less the loop without it, best of ``reps`` process times. And
(``--bounds``) cheaper upper bounds on |A Q|_2 against the exact one, and what they make
of rho, on the Python loop's samples."""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np
from numba import njit

from clfadapt.robots.mjcf import MjcfRobot
from clfadapt.sim import arm_loop, jacobi_compiled
from clfadapt.sim.arm_loop import ArmSettings
from clfadapt.sim.compiled_kernel import _jit_law
from clfadapt.taskspace import probe_leak_compiled as lc
from clfadapt.taskspace.preload_nd import ProbeLeak

__all__ = ["allowance_us", "bound_looseness"]

SAMPLES = 1000


@njit
def _drive(lks: Any, minv: Any, mq: Any, dofs: Any, thr: Any, nv: int, ndof: int, k: int,
           lag0: int, lag1: int, work: bool, allow: Any, at: int) -> float:
    lk = lks[0].copy()
    out = 0.0
    for i in range(lks.shape[0]):
        lk[:] = lks[i]
        if work:
            allow(lk, minv[i], mq[i], dofs, thr, 0, nv, ndof, k, 2, lag0, lag1)
        out += lk[at]  # (rho, so that nothing is optimised away)
    return out


def allowance_us(robot: MjcfRobot, reps: int, payload: float = 0.0) -> float:
    """The allowance's time [us] a sample on ``robot`` (arm7), best of ``reps``; with a
    ``payload`` bound [kg] (``--detect-payload``) its bound too, G filled per sample as the
    kernel's ``mj_jac`` does."""
    allow = _jit_law(lc, jacobi=_jit_law(jacobi_compiled)["jacobi"])["allowance"]
    d = mujoco.MjData(robot.model)
    robot.set_start(d)
    dt = float(robot.model.opt.timestep)
    kf, det = arm_loop._make_detector(ArmSettings(), robot.state(d), robot, dt)
    nv, k = robot.model.nv, robot.k
    dofs = np.asarray(robot.dofs, dtype=np.int64)
    ndof = dofs.size
    thr = np.concatenate([np.broadcast_to(t, (ndof,)) for t in det.thrs]).astype(float)
    cm = arm_loop._controller_model(robot, ArmSettings(model_error=0.2, seed=3))
    ctl = MjcfRobot.__new__(MjcfRobot)
    ctl.__dict__.update(robot.__dict__)
    ctl.model = cm
    cd = mujoco.MjData(cm)
    body = robot._ee_body_id()
    lk = lc.pack(ProbeLeak(0.2, kf.K, dt, nv, det.lags[-1] + 1, payload_bound=payload,
                           body_mass=float(cm.body_mass[body])), cm, ndof, k, body)
    o = lc.offsets(nv, ndof, int(lk[lc.LK_NB]), int(lk[lc.LK_DEPTH]), k)
    rng = np.random.default_rng(0)
    phi = rng.uniform(0.0, 2.0 * np.pi, len(robot.qpos_adr))
    lks, minv, mq = [], [], []
    for i in range(SAMPLES):
        t = i * dt
        cd.qpos[:] = d.qpos
        cd.qpos[robot.qpos_adr] += 0.3 * np.sin(np.pi * t + phi)
        cd.qvel[robot.dofs] = 0.3 * np.pi * np.cos(np.pi * t + phi)
        st = ctl.state(cd)
        lc.step(lk, nv, ndof, k)
        lc.fill_bodies(lk, cm, cd, ndof, k)
        if payload > 0.0:
            lc.fill_payload(lk, cm, cd, ctl.ee_point(cd), ndof, k)
        lks.append(lk.copy())
        minv.append(st.Minv.ravel().copy())
        mq.append(st.Mq.ravel().copy())
        lk[o[10]:o[10] + nv] = rng.normal(0.0, 0.05, nv) * (1.0 if (i // 10) % 2 else -1.0)
        lc.commit(lk, nv, ndof, k)
    args = (np.array(lks), np.array(minv), np.array(mq), dofs, thr, nv, ndof, k, det.lags[0],
            det.lags[-1])
    at = o[23]  # rho's first lag
    best = {True: np.inf, False: np.inf}
    for w in (True, False):
        _drive(*args, w, allow, at)  # compiled before the timing
    for _ in range(reps):
        for w in (True, False):
            t0 = time.process_time()
            _drive(*args, w, allow, at)
            best[w] = min(best[w], time.process_time() - t0)
    return 1e6 * (best[True] - best[False]) / SAMPLES


Looseness = tuple[tuple[float, float], tuple[float, float], int]


def bound_looseness(robot: MjcfRobot, duration: float) -> dict[str, Looseness]:
    """Cheaper upper bounds on |A Q|_2 (G = A Minv A^T: Gershgorin sqrt(max_i sum_j
    |G_ij|), Frobenius sqrt(tr G)) against the exact one on each sample the Python loop's
    ``ProbeLeak.allowance`` ran in a probed circle (``duration`` [s], 20 % model error):
    {name: (the bound over |A Q|_2 (min, max), rho with it over the exact rho (min, max),
    the lag samples)}."""
    from clfadapt.sim.arm_loop import simulate_arm
    from clfadapt.sim.references import parse_reference
    from clfadapt.taskspace import preload_nd

    got: dict[str, list[tuple[float, float]]] = {"gershgorin": [], "frobenius": []}
    real = preload_nd.ProbeLeak.allowance

    def spy(self: Any, Minv: Any, Mqd: Any, dofs: Any, lags: Any, thrs: Any, parts: Any,
            G: Any = None) -> Any:
        Q = preload_nd.leak_split(Minv)
        A = np.zeros((Mqd.shape[0], Minv.shape[0]))
        A[:, dofs] = Mqd
        for lag, th in zip(lags, thrs, strict=True):
            At = A / np.broadcast_to(th, (Mqd.shape[0],))[:, None]
            df = self._hist[-1] - self._hist[-1 - lag]
            w = Minv @ df
            if not float(np.max(np.abs(w))) > 0.0:
                continue
            aq = float(np.linalg.norm(At @ Q, 2))
            first = sum(float(np.linalg.norm(At @ Minv @ (Mb @ w))) for Mb in parts)
            second = sum(float(np.linalg.norm(Q @ (Mb @ w))) for Mb in parts)
            e = self.eps
            exact = first + e * aq * second
            Gm = At @ Minv @ At.T
            for name, b in (("gershgorin", np.sqrt(np.max(np.sum(np.abs(Gm), axis=1)))),
                            ("frobenius", np.sqrt(np.trace(Gm)))):
                got[name].append((float(b) / aq, (first + e * float(b) * second) / exact))
        return real(self, Minv, Mqd, dofs, lags, thrs, parts, G)

    preload_nd.ProbeLeak.allowance = spy  # type: ignore[method-assign]
    try:
        s = ArmSettings(duration=duration, reference=parse_reference("circle:0.03,0.5"),
                        fault_mode="detect", detect_probe=(0.05, 10.0), model_error=0.2)
        simulate_arm(robot, s, compiled=False)
    finally:
        preload_nd.ProbeLeak.allowance = real  # type: ignore[method-assign]
    out: dict[str, Looseness] = {}
    for name, v in got.items():
        a = np.array(v)
        out[name] = ((float(a[:, 0].min()), float(a[:, 0].max())),
                     (float(a[:, 1].min()), float(a[:, 1].max())), len(v))
    return out
