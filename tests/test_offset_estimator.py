"""The adaptive offset b_hat (``--adapt-offset``) beside the Kalman estimator's d^
(``--estimator kalman``) on an arm: both model a constant force, and they split it.

The derivation (:mod:`clfadapt.taskspace.law_nd`, "The offset under the estimator"): the
filter predicts the error's acceleration with the law's own model (Chat, b_hat), so its d^
estimates d = Lambda^-1 (Ctilde u + btilde), btilde = b_hat - b. At rest (u = xdot = 0) and
with the filter settled, Lambda d^ = b_hat - b: whatever b_hat holds, d^ holds the rest,
b_hat - Lambda d^ = b whatever b_hat is, and nothing drives b_hat once the feedforward's
- Lambda d^ has taken the error away (b_hat' = -Gamma_b w, w -> 0). A payload of mass m_p
at the end effector is b = m_p g along z."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_loop
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm

G = 9.81


def _run(monkeypatch: pytest.MonkeyPatch, offset: str | None, duration: float = 4.0):
    """arm7 without dry friction, 0.5 kg at 1 s, encoders 2^16, the estimator: (run, d^ of
    every sample (N, m) [m/s^2], the robot)."""
    hist: list[np.ndarray] = []
    real = arm_loop._make_estimator

    def make(*a, **k):
        kf = real(*a, **k)
        step = kf.step

        def recorded(*aa, **kk):
            out = step(*aa, **kk)
            hist.append(kf.disturbance())
            return out

        kf.step = recorded
        return kf

    monkeypatch.setattr(arm_loop, "_make_estimator", make)
    r = from_mjcf(ARM7_XML, ee="ee")
    r.model.dof_frictionloss[:] = 0.0
    res = simulate_arm(r, ArmSettings(duration=duration, payload=(0.5, 1.0),
                                      encoder=(65536, None), estimator=True,
                                      adapt_offset=offset))
    return res, np.array(hist)[: res.t.size], r


def _lambda_end(r, res) -> np.ndarray:
    d = mujoco.MjData(r.model)
    d.qpos[r.qpos_adr] = res.extras["qpos"][-1]
    return r.state(d).M


def test_the_offset_and_the_estimator_split_the_weight(monkeypatch: pytest.MonkeyPatch) -> None:
    """4 s: W stays below its start (its largest value is W(0), 0.0155, here and over 10 s),
    b_hat finite, and over 2.5-4 s the mean of b_hat - Lambda d^ is m_p g = 4.905 N along z
    to 0.05 N (measured (-0.0002, -0.0037, 4.891) N; over 5-10 s of a 10 s run 4.918 N, with
    dry friction 4.943 N, robosuite's Panda 4.904 N), while b_hat alone is not (it keeps the
    start's transient, (-4.20, -0.69, -1.65) N, and Lambda d^ holds the rest, (-4.20, -0.68,
    -6.55) N). Without the offset Lambda d^ alone is -m_p g (measured -4.905 N)."""
    res, dh, r = _run(monkeypatch, "auto")
    assert res.status == "completed", res.message
    bh = res.extras["b_hat"]
    assert np.all(np.isfinite(bh)) and np.all(np.isfinite(res.W))
    assert res.W[0] > 0.0 and np.max(res.W) <= 1.01 * res.W[0]
    late = res.t >= 2.5
    L = _lambda_end(r, res)
    Ld = (L @ dh[late].T).T.mean(axis=0)
    split = bh[late].mean(axis=0) - Ld
    want = np.array([0.0, 0.0, 0.5 * G])
    assert np.abs(split - want).max() <= 0.05, split
    assert np.abs(bh[late].mean(axis=0) - want).max() > 0.5  # b_hat is not m g by itself
    # nor driven to 0: a filter blind to b_hat (d^ = -Lambda^-1 b whatever b_hat) would
    # cancel b_hat + b - b and the error would drive b_hat to 0 (seen: |b_hat| < 0.15 N)
    assert float(np.linalg.norm(bh[late].mean(axis=0))) > 1.0
    assert np.abs(Ld).max() > 0.5  # d^ holds a share
    res0, dh0, r0 = _run(monkeypatch, None)
    assert res0.status == "completed"
    Ld0 = (_lambda_end(r0, res0) @ dh0[res0.t >= 2.5].T).T.mean(axis=0)
    assert np.abs(Ld0 + want).max() <= 0.05, Ld0
