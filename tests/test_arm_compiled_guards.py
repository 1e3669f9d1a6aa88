"""The compiled arm step (:mod:`clfadapt.sim.arm_compiled`) with the adaptation guards (the
Gamma-weighted projection, the sigma-modification, the dead zone) and the computed torque
(``--peer computed-torque``; PD+ and Slotine-Li: tests/test_arm_compiled_peers.py) against
the Python arm loop, and the projection's two
properties (:func:`clfadapt.taskspace.law_nd.project_chat`).

The arm kernel is compared within tests/test_arm_compiled.py's tolerances (its module
docstring: the kernel's own Cholesky and Householder steps order their sums otherwise than
numpy's LAPACK, so the rows agree to rounding, not bit for bit): RTOL = 1e-12 on the
trajectory, RTOL_LAW = 1e-9 on the law's quantities, the same samples, statuses, messages
and events. The configurations are a pairwise covering of controller (three guards, the
computed torque) x sensing x estimator x fault (none, told, detected) x adaptive offset x
reference x actuator limit (off, half the range, and with the anti-windup), built greedily
with a fixed seed and checked complete; the arms are frictionless (dry friction amplifies
rounding after its first stick-slip: tests/test_arm_compiled.py).

The projection's bound in the runs, ||Chat||_F <= 0.5 with case C2 (||C2||_F = 27.4), binds
on hundreds of samples. With B = 0.05 the sampled map on the sphere amplifies rounding (the
largest difference of a Chat entry between the two loops is 1.7e-16 at 0.6 s, 9.9e-14 at 0.8 s
and 2.7e-2 at 1 s: the Gamma-weighted step h lambda Gamma Chat is much larger than B there),
so no two implementations that round differently agree there sample by sample.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pairwise
import pytest

from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_fault
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.law_nd import ON_BALL, TaskSpaceLawND, project_chat
from tests.test_arm_compiled import RTOL_LAW, _rel, assert_same_run

CIRCLE = "circle:0.03,0.5"
BOUND = 0.5  # the projection's ||Chat||_F bound in the runs (binds with C2)


def _both(robot: Any, s: ArmSettings) -> tuple[Any, Any]:
    py = simulate_arm(robot, s)
    cc = simulate_arm(robot, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    return py, cc


def assert_same(py: Any, cc: Any) -> None:
    """tests/test_arm_compiled.py's comparison, and every extra the runs log (the
    estimate, b_hat, the detector's residual) within RTOL_LAW, NaN where the other is NaN
    (the computed torque's a and beta)."""
    assert set(py.extras) == set(cc.extras)
    for f in ("a", "beta"):
        a, b = getattr(py, f), getattr(cc, f)
        assert np.array_equal(np.isnan(a), np.isnan(b)), f
    if np.all(np.isnan(py.a)):  # the peer: a and beta are NaN, compare the rest
        py2, cc2 = (replace(r, a=np.zeros_like(r.a), beta=np.zeros_like(r.beta))
                    for r in (py, cc))
    else:
        py2, cc2 = py, cc
    assert_same_run(py2, cc2)
    for name in ("x_est", "b_hat", "residual"):
        if name in py.extras:
            assert _rel(py.extras[name], cc.extras[name]) <= RTOL_LAW, name
    for key in ("adapt_guard", "deadzone", "peer", "faults", "fault_mode", "estimator"):
        assert py.meta.get(key) == cc.meta.get(key), key


# == a pairwise covering ======================================================================

FACTORS: dict[str, list[str]] = {
    "control": ["projection", "sigma", "deadzone", "computed-torque"],
    "sensing": ["exact", "noise", "encoders"],
    "estimator": ["off", "kalman"],
    "fault": ["none", "told", "detected"],
    "offset": ["off", "on"],
    "reference": ["regulation", "circle"],
    "limit": ["off", "half", "half+aw"],
}


def _valid(c: dict[str, str]) -> bool:
    """The estimator needs a sensor; the computed torque adapts nothing (its offset is
    refused: arm_loop.check_peer)."""
    return not ((c["estimator"] == "kalman" and c["sensing"] == "exact")
                or (c["control"] == "computed-torque" and c["offset"] == "on"))


ROWS = pairwise.covering(FACTORS, _valid, seed=25, tries=60)


def settings(c: dict[str, str], duration: float = 1.0) -> ArmSettings:
    kw: dict[str, Any] = {"duration": duration, "case": "C2", "seed": 3}
    ctl = c["control"]
    if ctl == "projection":
        kw["chat_bound"] = BOUND
    elif ctl == "sigma":
        kw["adapt_leak"] = 0.5
    elif ctl == "deadzone":  # a width: the rule from the sensors (3e-3 here) holds it always
        kw["deadzone"] = 1e-3
    else:
        kw["peer"] = ctl
    if c["sensing"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensing"] == "encoders":
        kw["encoder"] = (65536, 0.005)
    kw["estimator"] = c["estimator"] == "kalman"
    if c["fault"] != "none":
        kw["faults"] = (parse_fault("motor5:off@0.5", 7),)
        kw["fault_mode"] = "known" if c["fault"] == "told" else "detect"
    if c["offset"] == "on":
        kw["adapt_offset"] = "auto"
        kw["b_true"] = (0.0, 0.0, -2.0)
    if c["reference"] == "circle":
        kw["reference"] = parse_reference(CIRCLE)
    if c["limit"] != "off":
        kw["torque_share"] = 0.5
        kw["anti_windup"] = c["limit"] == "half+aw"
    return ArmSettings(**kw)


def test_the_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in ROWS))
    assert covered == pairwise.feasible(FACTORS, _valid) and all(_valid(c) for c in ROWS)
    assert len(ROWS) <= 20


@pytest.mark.parametrize("c", ROWS, ids=lambda c: "-".join(c.values()))
def test_the_pairwise_covering_equals_the_python_loop(arm7_smooth: Any,
                                                      c: dict[str, str]) -> None:
    """Each row of the covering, 1 s on the frictionless arm7: compiled (no fallback) and
    within the tolerances of the Python loop; its guard or peer named in the meta."""
    py, cc = _both(arm7_smooth, settings(c))
    assert py.status == "completed", py.message
    assert_same(py, cc)
    if c["control"] == "computed-torque":
        assert py.meta["peer"] == "computed-torque" and np.all(py.c_hat == 0.0)
    else:
        word = {"projection": "projection", "sigma": "sigma", "deadzone": "dead zone"}
        assert word[c["control"]] in py.meta["adapt_guard"]


# == each guard and the peer changes the run (the kernel does not ignore it) =================

BASE = {"duration": 1.0, "case": "C2", "reference": parse_reference(CIRCLE),
        "noise": (1e-5, 1e-3), "seed": 3}


@pytest.mark.parametrize(("kw", "what"), [
    ({"chat_bound": BOUND}, "projection"),
    ({"adapt_leak": 0.5}, "sigma"),
    ({"deadzone": 1e-3}, "deadzone"),
    ({"peer": "computed-torque"}, "peer"),
])
def test_each_guard_and_the_peer_change_the_compiled_run(arm7_smooth: Any, kw: dict[str, Any],
                                                         what: str) -> None:
    """Compiled with and without the option: the rows differ beyond the tolerance (the
    kernel acts on it), and the option's run equals the Python loop's."""
    plain = simulate_arm(arm7_smooth, ArmSettings(**BASE), compiled="wait")
    py, cc = _both(arm7_smooth, ArmSettings(**BASE, **kw))
    assert_same(py, cc)
    assert _rel(plain.tau, cc.tau) > 1e-6, what
    n = len(cc.t)
    nrm = np.linalg.norm(cc.c_hat.reshape(n, -1), axis=1)
    if what == "projection":  # the bound binds and holds, sampled
        assert np.sum(nrm >= BOUND * (1.0 - 1e-9)) >= 50
        assert nrm.max() <= BOUND * (1.0 + 1e-12)
    if what == "deadzone":  # Chat held on some samples
        steps = np.linalg.norm(np.diff(cc.c_hat.reshape(n, -1), axis=0), axis=1)
        assert np.any(steps == 0.0) and np.any(steps > 0.0)


def test_the_coriolis_peers_are_compiled_on_a_random_arm(tmp_path: Any) -> None:
    """PD+ and Slotine-Li (square arms only; tests/test_arm_compiled_peers.py covers them)
    on a random 3-dof serial arm tracking the circle, 0.3 s: compiled, within the tolerances
    of the Python loop. (Regulating, this arm barely moves, |xdot| <= 4e-7 m/s, and Chat's
    rows relative to their largest entry differ by 1.7e-7 under slotine-li-x2, whose
    regressor is that velocity: rounding of x at 1e-13 m seen through a 4e-7 m/s speed.)"""
    from tests.test_mjcf import random_arm, well_posed

    rng = np.random.default_rng(3)
    p = tmp_path / "arm.xml"
    p.write_text(random_arm(rng, 3))
    robot = well_posed(p, rng, 3, "xyz")
    for peer in ("pd", "slotine-li", "slotine-li-x2"):
        py, cc = _both(robot, ArmSettings(duration=0.3, peer=peer,
                                          reference=parse_reference(CIRCLE)))
        assert py.status == "completed", py.message
        assert_same(py, cc)


# == the projection's two properties (law_nd.project_chat) ===================================


def _spd(rng: np.random.Generator, m: int, cond: float) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(m, m)))
    ev = np.exp(rng.uniform(0.0, math.log(cond), m))
    return (Q * ev) @ Q.T * 10.0 ** rng.uniform(-3, 7)


def _cases(n: int = 2000, seed: int = 1) -> list[tuple[Any, ...]]:
    """Random (m, Gamma SPD, B, Chat on the boundary, R leaving the ball, C in the ball)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        m = int(rng.integers(2, 4))
        G = _spd(rng, m, 10.0 ** rng.uniform(0, 4))
        B = 10.0 ** rng.uniform(-2, 2)
        Ch = rng.normal(size=(m, m))
        Ch *= B * rng.uniform(1.0, 1.001) / np.linalg.norm(Ch)
        R = rng.normal(size=(m, m)) * 10.0 ** rng.uniform(-3, 3)
        if np.sum(Ch * R) <= 0.0:
            R = -R
        C = rng.normal(size=(m, m))
        C *= B * rng.uniform(0.0, 1.0) / np.linalg.norm(C)
        out.append((m, G, B, Ch, R, C))
    return out


def _radial(Ch: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The arm law's former projection: D = -(<Chat, R> / ||Chat||^2) Chat."""
    return R - float(np.sum(Ch * R)) / float(np.sum(Ch * Ch)) * Ch


def test_the_projection_keeps_the_ball_and_the_sign_for_any_spd_gamma() -> None:
    """On the boundary with <Chat, R> > 0: d/dt ||Chat||^2 / 2 = <Chat, Chat'> = 0 (to
    rounding), and W's extra term tr(E^T Gamma^-1 D) <= 0 for every C in the ball
    (E = Chat - C); the radial form breaks the sign on some of the same cases."""
    radial_bad = 0
    for _m, G, B, Ch, R, C in _cases():
        out = project_chat(Ch, R, G, B)
        D = out - R
        scale = float(np.linalg.norm(Ch) * np.linalg.norm(R))
        assert abs(float(np.sum(Ch * out))) <= 1e-9 * scale  # the ball: tangent
        Gi = np.linalg.inv(G)
        E = Ch - C
        term = float(np.sum(E * (Gi @ D)))
        assert term <= 1e-9 * abs(float(np.sum(np.abs(E) * np.abs(Gi @ D)))) + 1e-300
        Dr = _radial(Ch, R) - R
        radial_bad += float(np.sum(E * (Gi @ Dr))) > 1e-9 * float(
            np.sum(np.abs(E) * np.abs(Gi @ Dr)))
    assert radial_bad >= 5  # the radial form's term is positive on some (10 of 2000 here)


def test_the_projection_leaves_the_inside_and_entering_rates_alone() -> None:
    for _m, G, B, Ch, R, _C in _cases(200, 2):
        assert np.array_equal(project_chat(Ch * 0.9, R, G, B), R)  # inside
        assert np.array_equal(project_chat(Ch, -R, G, B), -R)  # on it, entering


def test_the_projection_on_a_scalar_gamma_is_the_radial_one() -> None:
    for m, _G, B, Ch, R, _C in _cases(200, 3):
        g = 3.7e4
        assert np.allclose(project_chat(Ch, R, g * np.eye(m), B), _radial(Ch, R),
                           rtol=1e-12, atol=1e-12 * float(np.abs(R).max()))


def test_the_sampled_step_stays_in_the_ball() -> None:
    """With the loop's dt the Euler step Chat + dt Chat' lands in the ball (on it where it
    would leave), and a step that stays inside is not changed."""
    for m, G, B, Ch, R, _C in _cases(500, 4):
        dt = 10.0 ** np.random.default_rng(m).uniform(-4, -2)
        rate = project_chat(Ch, R, G, B, dt)
        assert np.linalg.norm(Ch + dt * rate) <= B * (1.0 + 1e-12)
        small = Ch * 0.5
        assert np.array_equal(project_chat(small, R * 1e-9, G, B, dt), R * 1e-9)


def test_the_boundary_tolerance_is_rounding_sized() -> None:
    """A Chat within rounding inside the sphere (where a retracted step lands) is on the
    boundary: its leaving rate is projected (tangent); one 1e-9 inside is not."""
    assert 0.0 < 1.0 - ON_BALL <= 1e-11
    for _m, G, B, Ch, R, _C in _cases(100, 6):
        on = Ch * (B / np.linalg.norm(Ch)) * (1.0 - 1e-13)
        out = project_chat(on, R, G, B)
        assert abs(float(np.sum(on * out))) <= 1e-9 * float(np.linalg.norm(on) *
                                                              np.linalg.norm(R))
        inside = on * (1.0 - 1e-9)
        assert np.array_equal(project_chat(inside, R, G, B), R)


def test_the_law_uses_the_gamma_weighted_projection() -> None:
    """TaskSpaceLawND's Chat' on the boundary is project_chat of its gradient rate."""
    rng = np.random.default_rng(7)
    m = 3
    G = _spd(rng, m, 100.0)
    law = TaskSpaceLawND(m=m, gamma=G, chat_bound=1.0, robust="none")
    law0 = TaskSpaceLawND(m=m, gamma=G, robust="none")
    M = np.diag([2.0, 3.0, 4.0])
    J = rng.normal(size=(7, m))
    args = (rng.normal(size=m), rng.normal(size=m), rng.normal(size=m), np.zeros(m), M, J,
            np.zeros(m))
    for _ in range(50):
        Ch = rng.normal(size=(m, m))
        Ch /= np.linalg.norm(Ch)
        R = law0(*args, Ch).c_hat_dot
        got = law(*args, Ch).c_hat_dot
        assert np.array_equal(got, project_chat(Ch, R, law.gamma_matrix, 1.0))
        if float(np.sum(Ch * R)) > 0.0:
            assert not np.allclose(got, _radial(Ch, R), rtol=1e-6)
