"""The compiled arm step (:mod:`clfadapt.sim.arm_compiled`) against the Python arm loop for
what it took last (issue 25): the Coriolis peers PD+ and Slotine-Li (``--peer pd``,
``slotine-li``, ``slotine-li-x2``: :class:`~clfadapt.taskspace.tracking_peers.PDPlusND`,
:class:`SlotineLiND`), the friction cover's boundary layer, the composite adaptation and
the paper's law (``clf="paper"``).

The kernel needs C_cor(x, xdot) y only (y = X2 for PD+, s for Slotine-Li): with S = Jx^-1
(qdot = S xdot), on a private MjData at the controller's q, from two readouts of the bias
without the passive force, (bias(z + xdot) - bias(z - xdot)) / 4 alpha with z = alpha y (the
symmetric form of the quadratic bias, which :func:`~clfadapt.robots.coriolis.christoffel_nd`
polarizes into the symbols from 1 + m (m + 1) readouts); with fluid forces christoffel_nd's
own symbols. Its Gauss-Jordan inverse, the polarization's order and its Cholesky solves
round otherwise than the Python loop's numpy, so the rows are compared within
tests/test_arm_compiled.py's tolerances: RTOL = 1e-12 on the trajectory, RTOL_LAW = 1e-9 on
the law's quantities, the same samples, statuses, messages and events.

Three pairwise coverings (greedy, a fixed seed, checked complete):

- the peers: controller (PD+, Slotine-Li, slotine-li-x2) x sensing (exact, noise, encoders)
  x estimator x fault (none, motor 2 at half gain told, the detector on a healthy arm: on
  this square arm a motor the detector declares dead leaves two motors for three axes, J^T
  D^2 J singular, and both loops stop there) x reference (regulation, the circle) x limit
  (off, half the range, and with the anti-windup), 1 s each on tests/test_arm_peers.py's
  square arm (n = m = 3, gravity and damping, no dry friction);
- the law's terms: (boundary layer, composite, both) x sensing x estimator x fault (motor 5
  off at 0.2 s, told or detected) x reference x limit, 0.5 s on the shipped arm7 (its dry
  friction, before the first stick-slip);
- the paper's law: reference x sensing x estimator x fault x limit x (plain, layer,
  adaptive offset), 0.5 s on arm7 without friction and gravity.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pairwise
import pytest

from clfadapt.robots.mjcf import from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_fault
from clfadapt.sim.references import parse_reference
from tests.test_arm_compiled import RTOL_LAW, _rel
from tests.test_arm_compiled_guards import assert_same
from tests.test_arm_peers import ARM3, Q3

CIRCLE = "circle:0.03,0.5"


@pytest.fixture(scope="module")
def arm3(tmp_path_factory: pytest.TempPathFactory) -> Any:
    p = tmp_path_factory.mktemp("arm3c") / "arm3.xml"
    p.write_text(ARM3)
    return from_mjcf(p, ee="tip", q0=Q3)


def _both(robot: Any, s: ArmSettings) -> tuple[Any, Any]:
    py = simulate_arm(robot, s)
    cc = simulate_arm(robot, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert "loop" not in py.meta
    return py, cc


FACTORS: dict[str, list[str]] = {
    "control": ["pd", "slotine-li", "slotine-li-x2"],
    "sensing": ["exact", "noise", "encoders"],
    "estimator": ["off", "kalman"],
    "fault": ["none", "told", "detector"],
    "reference": ["regulation", "circle"],
    "limit": ["off", "half", "half+aw"],
}


def _valid(c: dict[str, str]) -> bool:
    """The estimator needs a sensor."""
    return not (c["estimator"] == "kalman" and c["sensing"] == "exact")


ROWS = pairwise.covering(FACTORS, _valid, seed=25, tries=60)


def settings(c: dict[str, str], duration: float = 1.0) -> ArmSettings:
    kw: dict[str, Any] = {"duration": duration, "case": "C2", "seed": 3, "peer": c["control"]}
    if c["sensing"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensing"] == "encoders":
        kw["encoder"] = (65536, 0.005)
    kw["estimator"] = c["estimator"] == "kalman"
    if c["fault"] == "told":
        kw["faults"] = (parse_fault("motor2:gain=0.5@0.3", 3),)
        kw["fault_mode"] = "known"
    elif c["fault"] == "detector":  # healthy: a motor declared dead leaves k = 2 < m = 3
        kw["fault_mode"] = "detect"
    if c["reference"] == "circle":
        kw["reference"] = parse_reference(CIRCLE)
    if c["limit"] != "off":
        kw["torque_share"] = 0.5
        kw["anti_windup"] = c["limit"] == "half+aw"
    return ArmSettings(**kw)


def test_the_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in ROWS))
    assert covered == pairwise.feasible(FACTORS, _valid) and all(_valid(c) for c in ROWS)
    assert len(ROWS) <= 16


@pytest.mark.parametrize("c", ROWS, ids=lambda c: "-".join(c.values()))
def test_the_pairwise_covering_equals_the_python_loop(arm3: Any, c: dict[str, str]) -> None:
    """Each row of the covering, 1 s on the square arm: compiled (no fallback) and within
    the tolerances of the Python loop; PD+ adapts nothing, Slotine-Li does."""
    py, cc = _both(arm3, settings(c))
    assert py.status == "completed", py.message
    assert_same(py, cc)
    assert py.meta["peer"] == cc.meta["peer"] == c["control"]
    moved = np.max(np.abs(cc.c_hat))
    assert moved == 0.0 if c["control"] == "pd" else moved > 0.0


@pytest.mark.parametrize("peer", ["pd", "slotine-li", "slotine-li-x2"])
def test_each_peer_changes_the_compiled_run(arm3: Any, peer: str) -> None:
    """The peers against each other and against the computed torque, all compiled: the
    commands differ far beyond the tolerance (the kernel runs the peer it is given)."""
    base = {"duration": 0.5, "case": "C2", "reference": parse_reference(CIRCLE)}
    runs = {p: simulate_arm(arm3, ArmSettings(**base, peer=p), compiled="wait")
            for p in ("computed-torque", "pd", "slotine-li", "slotine-li-x2")}
    for p, r in runs.items():
        assert r.meta["loop"] == "compiled", (p, r.meta["loop"])
        if p != peer:
            assert _rel(runs[peer].tau, r.tau) > 1e-6, (peer, p)


@pytest.mark.parametrize("peer", ["pd", "slotine-li"])
def test_with_fluid_forces_the_peers_take_christoffel_nds_pairs(tmp_path: Path,
                                                               peer: str) -> None:
    """The square arm in air (density 1.2, viscosity 2e-5: MuJoCo's fluid forces in the
    passive force, whose part even in qdot only christoffel_nd's +-v pairs remove): the
    kernel forms the symbols from the 1 + m (m + 1) readouts as christoffel_nd does, and
    the circle's 0.5 s equals the Python loop's within the tolerances."""
    p = tmp_path / "arm3_air.xml"
    p.write_text(ARM3.replace('<option timestep="0.002"',
                              '<option timestep="0.002" density="1.2" viscosity="2e-5"'))
    robot = from_mjcf(p, ee="tip", q0=Q3)
    assert robot.model.opt.density > 0.0
    py, cc = _both(robot, ArmSettings(duration=0.5, case="C2", peer=peer,
                                      reference=parse_reference(CIRCLE)))
    assert py.status == "completed", py.message
    assert_same(py, cc)


def _with_peer(robot: Any, s: ArmSettings, monkeypatch: pytest.MonkeyPatch) -> tuple[Any, Any]:
    """(the Python run, the peer object it built: arm_loop._make_peer's second value)."""
    from clfadapt.sim import arm_loop

    seen: dict[str, Any] = {}
    real = arm_loop._make_peer

    def spy(*a: Any, **k: Any) -> Any:
        out = real(*a, **k)
        seen["cp"] = out[1]
        return out

    monkeypatch.setattr(arm_loop, "_make_peer", spy)
    py = simulate_arm(robot, s)
    monkeypatch.setattr(arm_loop, "_make_peer", real)
    return py, seen["cp"]


@pytest.mark.parametrize("peer", ["slotine-li-x2", "slotine-li"])
def test_slotine_li_w_falls_along_the_compiled_run(arm3: Any, peer: str,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Slotine-Li's identities (SlotineLiND's docstring): W' = -s^T K_D s for r = xdot
    (slotine-li-x2, <= 0 for any C) and W' = -s^T (K_D + C) s for r = qr' (positive while
    K_D + sym(C) is). On the circle under C2, 2 s, the compiled run's W equals the Python
    loop's within RTOL_LAW, never rises beyond 1e-9 of W(0), and its fall W(0) - W(t) is the
    dissipation summed over the samples, sum dt s^T K s along the true error, within 5e-3 of
    its fall over the run at every sample (measured: 1.8e-3 and 2.0e-4 of it: the sampling's
    O(dt))."""
    from clfadapt.sim.arm_loop import arm_c_true

    s = ArmSettings(duration=2.0, case="C2", peer=peer, reference=parse_reference(CIRCLE))
    py, cp = _with_peer(arm3, s, monkeypatch)
    cc = simulate_arm(arm3, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert _rel(py.W, cc.W) <= RTOL_LAW
    W = np.asarray(cc.W)
    later_max = np.maximum.accumulate(W[::-1])[::-1]  # the largest W at or after each sample
    assert float(np.max(later_max - W)) <= 1e-9 * W[0]
    x = np.asarray(cc.x)
    sv = x[:, 3:] + cp.omega * x[:, :3]
    K = cp.K + (arm_c_true(3, "C2") if peer == "slotine-li" else 0.0)
    diss = np.einsum("ni,ij,nj->n", sv, K, sv)
    fall = W[0] - W
    pred = np.concatenate([[0.0], np.cumsum(diss[:-1]) * cc.meta["dt"]])
    assert fall[-1] > 1e-3 * W[0]
    assert float(np.max(np.abs(fall - pred))) <= 5e-3 * fall[-1]


def test_slotine_li_w_is_its_own_gamma(arm3: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """Slotine-Li's W = 1/2 s^T Lambda s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) with its own
    Gamma (not the law's): recomputed from the compiled rows and the peer's Gamma^-1."""
    from clfadapt.sim.arm_loop import arm_c_true

    s = ArmSettings(duration=0.3, case="C2", peer="slotine-li",
                    reference=parse_reference(CIRCLE))
    _, cp = _with_peer(arm3, s, monkeypatch)
    cc = simulate_arm(arm3, s, compiled="wait")
    assert cc.meta["loop"] == "compiled"
    E = np.asarray(cc.c_hat) - arm_c_true(3, "C2")
    tr = 0.5 * np.array([float(np.sum(e * (cp.gamma_inv @ e))) for e in E])
    assert _rel(np.asarray(cc.W), np.asarray(cc.V) + tr) <= 1e-12
    assert float(np.max(tr)) > 1e-6 * float(np.max(cc.W))  # the estimate's part is in W


def test_the_peers_through_the_cli_say_compiled(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """``sims/paper.py --model ARM3 --peer slotine-li``: the summary's loop row says
    compiled once the kernel is built."""
    from clfadapt.run.cli import main

    p = tmp_path / "arm3.xml"
    p.write_text(ARM3)
    robot = from_mjcf(p, ee="tip", q0=Q3)
    simulate_arm(robot, ArmSettings(duration=0.01), compiled="wait")  # built
    argv = ["--model", str(p), "--ee", "tip", "--q0", ",".join(map(str, Q3)), "--duration",
            "0.05", "--no-record"]
    for peer in ("pd", "slotine-li", "slotine-li-x2"):
        assert main([*argv, "--peer", peer]) == 0
        assert "| loop | compiled |" in capsys.readouterr().out, peer


# == the boundary layer and the composite adaptation (the law's terms) =======================

LAW_FACTORS: dict[str, list[str]] = {
    "term": ["layer", "composite", "layer+composite"],
    "sensing": ["exact", "noise", "encoders"],
    "estimator": ["off", "kalman"],
    "fault": ["none", "told", "detected"],
    "reference": ["regulation", "circle"],
    "limit": ["off", "half", "half+aw"],
}


def _law_valid(c: dict[str, str]) -> bool:
    """The estimator needs a sensor; the composite adaptation needs the estimator and a
    moving reference (arm_loop.composite_gain)."""
    if c["estimator"] == "kalman" and c["sensing"] == "exact":
        return False
    return not ("composite" in c["term"]
                and (c["estimator"] != "kalman" or c["reference"] != "circle"))


LAW_ROWS = pairwise.covering(LAW_FACTORS, _law_valid, seed=25, tries=60)


def law_settings(c: dict[str, str], duration: float = 0.5) -> ArmSettings:
    kw: dict[str, Any] = {"duration": duration, "case": "C2", "seed": 3}
    if "layer" in c["term"]:
        kw["boundary_layer"] = 1e-3
    if "composite" in c["term"]:
        kw["composite"] = "auto"
    if c["sensing"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensing"] == "encoders":
        kw["encoder"] = (65536, 0.005)
    kw["estimator"] = c["estimator"] == "kalman"
    if c["fault"] != "none":
        kw["faults"] = (parse_fault("motor5:off@0.2", 7),)
        kw["fault_mode"] = "known" if c["fault"] == "told" else "detect"
    if c["reference"] == "circle":
        kw["reference"] = parse_reference(CIRCLE)
    if c["limit"] != "off":
        kw["torque_share"] = 0.5
        kw["anti_windup"] = c["limit"] == "half+aw"
    return ArmSettings(**kw)


def test_the_law_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in LAW_ROWS))
    assert covered == pairwise.feasible(LAW_FACTORS, _law_valid)
    assert all(_law_valid(c) for c in LAW_ROWS) and len(LAW_ROWS) <= 16


@pytest.mark.parametrize("c", LAW_ROWS, ids=lambda c: "-".join(c.values()))
def test_the_law_covering_equals_the_python_loop(arm7: Any, c: dict[str, str]) -> None:
    """Each row, 0.5 s on the shipped arm7 (its dry friction: the friction cover that the
    boundary layer smooths and the composite error's nominal friction; before the first
    stick-slip, tests/test_arm_compiled.py): compiled and within the tolerances of the
    Python loop."""
    py, cc = _both(arm7, law_settings(c))
    assert py.status == "completed", py.message
    assert_same(py, cc)
    assert (py.meta["composite"] is None) == ("composite" not in c["term"])


@pytest.mark.parametrize("kw", [{"boundary_layer": 1e-3}, {"composite": "auto"}],
                         ids=["layer", "composite"])
def test_the_layer_and_the_composite_term_change_the_compiled_run(arm7: Any,
                                                                  kw: dict[str, Any]) -> None:
    """Compiled with and without the term (encoders, the estimator, the circle, 0.5 s): the
    commands (the layer) or Chat (the composite term) differ far beyond the tolerance, and
    the run with it equals the Python loop's."""
    base = {"duration": 0.5, "case": "C2", "encoder": (65536, 0.005), "estimator": True,
            "reference": parse_reference(CIRCLE)}
    plain = simulate_arm(arm7, ArmSettings(**base), compiled="wait")
    py, cc = _both(arm7, ArmSettings(**base, **kw))
    assert_same(py, cc)
    field = "tau" if "boundary_layer" in kw else "c_hat"
    assert _rel(getattr(plain, field), getattr(cc, field)) > 1e-3


def test_the_layer_lowers_the_cover_and_smooths_the_command(arm7: Any) -> None:
    """The boundary layer's cover fl g tanh(g / e) is below the exact fl |g| (law_nd's
    layer_bound): at the start (the same state in both runs) the compiled run's a with the
    layer is not above the exact cover's (at rest there |g| >> e: tanh = 1 to 1e-14), and
    1e-3 m of layer smooths the command: the mean step sum_i |tau_i(n+1) - tau_i(n)| over
    the last 0.25 s falls."""
    base = {"duration": 0.5, "case": "C2"}
    exact = simulate_arm(arm7, ArmSettings(**base), compiled="wait")
    layer = simulate_arm(arm7, ArmSettings(**base, boundary_layer=1e-3), compiled="wait")
    assert layer.meta["loop"] == exact.meta["loop"] == "compiled"
    assert layer.a[0] <= exact.a[0] * (1.0 + 1e-14)

    def chatter(res: Any) -> float:
        late = res.t >= 0.25
        return float(np.abs(np.diff(res.tau[late], axis=0)).sum(axis=1).mean())

    assert chatter(layer) < chatter(exact)


# == the paper's law (clf paper: J in force units; Proposition 1's form in regulation) ========

PAPER_FACTORS: dict[str, list[str]] = {
    "reference": ["regulation", "circle"],
    "sensing": ["exact", "noise", "encoders"],
    "estimator": ["off", "kalman"],
    "fault": ["none", "gain-told", "off-detected"],
    "limit": ["off", "half", "half+aw"],
    "term": ["plain", "layer", "offset"],
}


def _paper_valid(c: dict[str, str]) -> bool:
    """The estimator needs a sensor; and not the filter in regulation, nor with the Gaussian
    sensor's velocity: there Proposition 1's form with the paper's Sontag gain (no CLF scale)
    on the filter's estimate runs the arm away within 12-14 ms in both loops (the error
    growing by 1e3 a sample, measured, which amplifies their rounding into different
    stops), so those runs do not compare. (On the circle too the filter's runs stop at 12
    ms, the same stop in both loops: compared as such.)"""
    return _valid(c) and not (c["estimator"] == "kalman"
                              and (c["sensing"] == "noise" or c["reference"] == "regulation"))


PAPER_ROWS = pairwise.covering(PAPER_FACTORS, _paper_valid, seed=25, tries=60)


@pytest.fixture(scope="module")
def arm7_free() -> Any:
    """arm7 without dry friction and without gravity: the paper's law (Proposition 1 in
    regulation) dominates gravity, it does not cancel it; with gravity both loops run away
    within 1 s (measured: 0.59-0.75 s), and the runaway amplifies their rounding (stops 6-12
    samples apart)."""
    from clfadapt.robots.mjcf import ARM7_XML

    robot = from_mjcf(ARM7_XML, ee="ee")
    robot.model.dof_frictionloss[:] = 0.0
    robot.model.opt.gravity[:] = 0.0
    return robot


def paper_settings(c: dict[str, str], duration: float = 0.5) -> ArmSettings:
    kw: dict[str, Any] = {"duration": duration, "case": "C2", "seed": 3, "clf": "paper",
                          "stop_error": 0.3}  # regulation's 5 |X1(0)|, on the circle too
    if c["sensing"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensing"] == "encoders":
        kw["encoder"] = (65536, 0.005)
    kw["estimator"] = c["estimator"] == "kalman"
    if c["fault"] == "gain-told":
        kw["faults"] = (parse_fault("motor5:gain=0.3@0.2", 7),)
        kw["fault_mode"] = "known"
    elif c["fault"] == "off-detected":
        kw["faults"] = (parse_fault("motor5:off@0.2", 7),)
        kw["fault_mode"] = "detect"
    if c["reference"] == "circle":
        kw["reference"] = parse_reference(CIRCLE)
    if c["limit"] != "off":
        kw["torque_share"] = 0.5
        kw["anti_windup"] = c["limit"] == "half+aw"
    if c["term"] == "layer":
        kw["boundary_layer"] = 1e-3
    elif c["term"] == "offset":
        kw["adapt_offset"] = "auto"
        kw["b_true"] = (0.0, 0.0, -2.0)
    return ArmSettings(**kw)


def test_the_paper_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in PAPER_ROWS))
    assert covered == pairwise.feasible(PAPER_FACTORS, _paper_valid)
    assert all(_paper_valid(c) for c in PAPER_ROWS) and len(PAPER_ROWS) <= 16


@pytest.mark.parametrize("c", PAPER_ROWS, ids=lambda c: "-".join(c.values()))
def test_the_paper_covering_equals_the_python_loop(arm7_free: Any, c: dict[str, str]) -> None:
    """Each row, 0.5 s on arm7 without friction and gravity: the paper's law (its P, J / r,
    u = tau / r; Proposition 1's form in regulation, the feedforward form on the circle)
    compiled and within the tolerances of the Python loop."""
    py, cc = _both(arm7_free, paper_settings(c))
    assert_same(py, cc)
    assert py.meta["clf"] == cc.meta["clf"] == "paper"


def test_the_paper_law_changes_the_compiled_run(arm7_free: Any) -> None:
    """The paper's law and the scale-free one, both compiled, regulating: the commands differ
    far beyond the tolerance (the kernel runs the form it is given)."""
    paper = simulate_arm(arm7_free, ArmSettings(duration=0.3, clf="paper"), compiled="wait")
    free = simulate_arm(arm7_free, ArmSettings(duration=0.3), compiled="wait")
    assert paper.meta["loop"] == free.meta["loop"] == "compiled"
    assert _rel(paper.tau, free.tau) > 1e-3


@pytest.mark.parametrize("ref", [None, CIRCLE])
def test_the_paper_law_cancels_a_stuck_torque_as_the_loop_does(arm7_free: Any,
                                                              ref: str | None) -> None:
    """Motor 5 stuck at 0.2 s, told: Proposition 1's form (regulation) cancels the stuck
    torque by -D J (J^T D^2 J)^-1 J^T s, the feedforward form by F - J^T s. The command
    asks beyond the actuators' limit on every sample after it, and the radial scaling (its
    largest entry changing motor) amplifies rounding: the rows part by 1e-12 from 0.33 s
    (regulation) and 0.23 s (the circle), so they are compared up to 0.3 s and 0.22 s."""
    dur = 0.3 if ref is None else 0.22
    s = ArmSettings(duration=dur, case="C2", clf="paper", stop_error=0.3,
                    faults=(parse_fault("motor5:stuck@0.2", 7),), fault_mode="known",
                    reference=None if ref is None else parse_reference(ref))
    py, cc = _both(arm7_free, s)
    assert py.status == "completed", py.message
    assert_same(py, cc)
    assert any(e[1] == "fault" for e in py.meta["events"]) or py.meta["events"]
