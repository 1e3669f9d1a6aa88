"""The sampled stability of the adaptive offset (``--adapt-offset``, ``arm_loop.offset_rate_bound``
and ``offset_path_ratio``; ``clfadapt/sim/arm_loop.py``, "The offset's gain").

b_hat' = -Gamma_b w with Gamma_b = g_b J_fb^T J_fb fixed at the start sees, at each instant,
the feedback's gain G_fb(t) and its own Lambda(t)^-1 Gamma_b Lambda(t)^-1: per direction
(the generalised eigenvalues e of the two) the sampled loop is the cubic
``(z - 1)^3 + k ((1 + A) z - 1)(p (z - 1) + Q) = 0`` in Q = g_b e dt, stable iff Q < Q*. A
light wrist moves the path through its wrist, Lambda's heavy direction turns, and e grows
along the path (robosuite's UR5e: 70, Jaco: 20): ``g_b = omega`` runs away there.

The oracles: the Jury bound against the eigenvalues of the 3 x 3 sampled map; the
predicted path's e_max against the e along the run's own path; and the stable range
against simulation on a planar arm written here (a 0.5 kg wrist on 4 + 2 kg links, cond(G)
= 301 at the start: robosuite is not a test dependency), whose e grows to 26 on a 3 cm
circle: today's g_b = omega = 75 1/s swings b_hat to thousands of newtons.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, offset_rate_bound, simulate_arm
from clfadapt.sim.references import parse_reference

WRIST_XML = """<mujoco model="light_wrist">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="l1">
      <joint name="j1" type="hinge" axis="0 0 1" damping="0.01"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="4" contype="0"
            conaffinity="0"/>
      <body name="l2" pos="0.4 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" damping="0.01"/>
        <geom type="capsule" fromto="0 0 0 0.35 0 0" size="0.025" mass="2" contype="0"
              conaffinity="0"/>
        <body name="l3" pos="0.35 0 0">
          <joint name="j3" type="hinge" axis="0 0 1" damping="0.001"/>
          <geom type="capsule" fromto="0 0 0 0.08 0 0" size="0.01" mass="0.5" contype="0"
                conaffinity="0"/>
          <site name="ee" pos="0.08 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" ctrllimited="true" ctrlrange="-100 100"/>
    <motor joint="j2" ctrllimited="true" ctrlrange="-60 60"/>
    <motor joint="j3" ctrllimited="true" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
"""
Q0 = [0.3, 1.2, 0.8]
DURATION = 3.0  # [s]: the path's e peaks at 2.4 s


def sampled_map(Q: float, k: float, A: float, p: float) -> np.ndarray:
    """The per-direction sampled loop in (a X1, X2, dt z), written out: X2+ = X2 - k p s + y,
    (a X1)+ = a X1 + A X2+, y+ = y - Q k s, s = X2 + a X1 (semi-implicit Euler, the command
    of sample n held to n + 1, b_hat Euler)."""
    row2 = np.array([-k * p, 1.0 - k * p, 1.0])  # acting on (aX1, X2, y)
    M = np.zeros((3, 3))
    M[1] = row2
    M[0] = np.array([1.0, 0.0, 0.0]) + A * row2
    M[2] = np.array([-Q * k, -Q * k, 1.0])
    return M


def rho(M: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.mark.parametrize(("k", "A", "p"), [(0.5, 0.05, 1.0), (0.5, 0.05, 2.0),
                                           (0.25, 0.025, 1.0), (0.5, 0.01, 0.7),
                                           (0.1, 0.01, 1.0)])
def test_the_bound_is_the_jury_condition_of_the_sampled_loop(k: float, A: float,
                                                            p: float) -> None:
    """Q* from the closed form is where the sampled map's spectral radius crosses 1
    (0.99 Q* inside, 1.01 Q* outside), near p - A / k; k = 0.5, A = 0.05, p = 1 (the
    acceleration metric at kappa = 0.5): 0.9052 (452.6 1/s at 2 ms)."""
    q = offset_rate_bound(k, A, p)
    assert rho(sampled_map(0.99 * q, k, A, p)) < 1.0 < rho(sampled_map(1.01 * q, k, A, p))
    assert q == pytest.approx(p - A / k, abs=0.02 * p)
    if (k, A, p) == (0.5, 0.05, 1.0):
        assert q == pytest.approx(0.9052343, abs=1e-6)
    with pytest.raises(ConfigurationError, match="offset loop"):
        offset_rate_bound(0.0, A, p)


@pytest.fixture(scope="module")
def wrist(tmp_path_factory: Any) -> Any:
    path: Path = tmp_path_factory.mktemp("wrist") / "wrist.xml"
    path.write_text(WRIST_XML)
    return from_mjcf(path, ee="ee", axes="xy", q0=Q0)


def _run(robot: Any, rate: float | str) -> Any:
    s = ArmSettings(duration=DURATION, reference=parse_reference("circle:0.03,0.5"),
                    adapt_offset=rate)
    return simulate_arm(robot, s, compiled=False)


def _rms_mm(res: Any) -> float:
    e = np.linalg.norm(res.x[:, :2], axis=1)
    return 1e3 * float(np.sqrt(np.mean(e[len(e) // 2:] ** 2)))


@pytest.fixture(scope="module")
def auto(wrist: Any) -> Any:
    return _run(wrist, "auto")


def test_todays_rule_runs_the_offset_away_on_a_light_wrist(wrist: Any, auto: Any) -> None:
    """g_b = omega (the rule before the bound: 75 1/s) against the bounded auto (17.3 1/s):
    b_hat swings to thousands of N and the circle is lost (measured 3.4e3 N, 8.9 mm RMS),
    where auto keeps b_hat within 2 N (1.07) and tracks (0.092 mm)."""
    assert auto.meta["metric_auto"]["chose"] == "acceleration"
    assert 100.0 < auto.meta["metric_auto"]["cond_G"] < 1000.0
    omega = auto.meta["omega"]
    assert auto.meta["adapt_offset"] < 0.5 * omega  # the bound binds here
    old = _run(wrist, omega)
    assert float(np.max(np.abs(old.extras["b_hat"]))) > 1e3
    assert _rms_mm(old) > 2.0
    assert auto.status == "completed"
    assert float(np.max(np.abs(auto.extras["b_hat"]))) < 2.0
    assert _rms_mm(auto) < 0.2


def test_the_predicted_path_is_the_runs(wrist: Any, auto: Any) -> None:
    """e_max on the predicted path (the engine under an ideal law) against e along the
    run's own joint path, Lambda^-1 Lambda_0^2 Lambda^-1 (the acceleration metric), within
    5% (measured 26.2 and 26.3), and the rate is Q* / (dt e_max)."""
    ob = auto.meta["offset_bound"]
    d = mujoco.MjData(wrist.model)
    wrist.set_start(d)
    L0 = wrist.state(d).M
    es = []
    for q in auto.extras["qpos"][::10]:
        d.qpos[wrist.qpos_adr] = q
        Li = np.linalg.inv(wrist.state(d).M)
        es.append(float(np.linalg.eigvalsh(Li @ L0 @ L0 @ Li)[-1]))
    assert max(es) > 10.0  # the wrist turns Lambda along the circle
    assert ob["e_max"] == pytest.approx(max(es), rel=0.05)
    dt = auto.meta["dt"]
    assert ob["rate_bound"] == pytest.approx(ob["q_star"] / (dt * ob["e_max"]), rel=1e-12)
    assert auto.meta["adapt_offset"] == pytest.approx(ob["rate_bound"], rel=1e-12)
    assert ob["q_star"] == pytest.approx(offset_rate_bound(0.5, auto.meta["omega"] * dt / 3.0))


def test_the_stable_range_against_simulation(wrist: Any, auto: Any) -> None:
    """Below the bound the offset stays put (half of it: |b_hat| < 2 N); three times above
    it it runs away (measured: 51.8 1/s, 2.95e3 N; half: 1.26 N): the bound is sufficient,
    the robust term's relay holds the loop up to about 2.3 times it (40 1/s: swings of 41 N
    begin)."""
    g = auto.meta["offset_bound"]["rate_bound"]
    half = _run(wrist, 0.5 * g)
    assert half.status == "completed"
    assert float(np.max(np.abs(half.extras["b_hat"]))) < 2.0
    three = _run(wrist, 3.0 * g)
    assert float(np.max(np.abs(three.extras["b_hat"]))) > 100.0


def test_auto_keeps_omega_where_the_path_allows(wrist: Any) -> None:
    """Regulation on the same arm (Lambda barely turns on the way to the target): e_max
    stays below Q* / (omega dt), so auto is omega bit for bit, as on every arm whose path
    allows it (robosuite's Kinova3 5.97, xArm7 1.79 on the circle)."""
    res = simulate_arm(wrist, ArmSettings(duration=0.05, adapt_offset="auto"),
                       compiled=False)
    ob = res.meta["offset_bound"]
    assert ob["rate_bound"] > res.meta["omega"]
    assert res.meta["adapt_offset"] == res.meta["omega"]
    assert math.isfinite(ob["e_max"]) and ob["e_max"] >= 1.0
