"""Issue 25, every configuration at engine speed (helper planar25): what the planar compiled
step took last.

- The sums of the readable reference no longer depend on the Python version: the Python law,
  the detector, the delta and the peers add floats with ``fsum_lr`` (left to right, as
  3.11's ``sum()``), which the kernels mirror; so the bounded law and the detector are no
  longer refused on Python >= 3.12. The helper against a left-to-right loop and against a
  compensated (Neumaier, 3.12's) sum on a crafted input; an AST scan that no ``sum()`` of
  floats is left in the modules the kernels mirror; the refusals gone.
- The adversarial delta (``AdversarialDelta``: d_i = N_i sign(w_i X2_i), state-dependent) in
  the kernel (:mod:`clfadapt.sim.hidden_compiled`): its source, run as Python, against
  ``np.linalg.inv`` and ``AdversarialDelta.__call__`` on random inputs (its runs against the
  Python loop: tests/test_compiled_adversarial.py).
- The peers (:mod:`clfadapt.taskspace.peers_compiled`): their source, run as Python, against
  each peer's own code on random states; what they do not take; a pairwise covering of the
  ten peers with sensing, model, actuators and delta, compiled and equal to the Python loop
  bit for bit; the Coriolis probe run only for the peers that read it.
"""

from __future__ import annotations

import ast
import math
import pathlib
import random
import sys
from typing import Any

import compiled_compare
import numpy as np
import pairwise
import pytest

from clfadapt.control.floatsum import fsum_lr
from clfadapt.run.scenarios import Scenario, run_engine

ROOT = pathlib.Path(__file__).resolve().parents[1]
pytest_built = pytest.mark.usefixtures("built")  # the kernel (tests/conftest.py)


def _valid(c: dict[str, str]) -> bool:
    return True

# == the left-to-right sum ======================================================================


def _loop(xs: list[float]) -> float:
    s: float = 0
    for x in xs:
        s += x
    return s


def _neumaier(xs: list[float]) -> float:
    """Python 3.12's sum() of floats: Neumaier's compensated sum."""
    s, comp = 0.0, 0.0
    for x in xs:
        t = s + x
        comp += (s - t) + x if abs(s) >= abs(x) else (x - t) + s
        s = t
    return s + comp


def test_fsum_lr_adds_left_to_right() -> None:
    rng = random.Random(25)
    for n in range(0, 12):
        for _ in range(300):
            xs = [rng.uniform(-1, 1) * 10.0 ** rng.randint(-8, 8) for _ in range(n)]
            assert fsum_lr(xs) == _loop(xs)
            assert fsum_lr(iter(xs)) == _loop(xs)  # a generator, as the callers pass
            if sys.version_info < (3, 12):
                assert fsum_lr(xs) == sum(xs)
    crafted = [1e16, 1.0, -1e16]  # 1e16 + 1 rounds to 1e16
    assert fsum_lr(crafted) == 0.0 and _neumaier(crafted) == 1.0 == math.fsum(crafted)
    assert fsum_lr([]) == 0 and type(fsum_lr([])) is int  # sum()'s start
    assert math.copysign(1.0, fsum_lr([-0.0])) == 1.0  # 0 + -0.0, as sum() gives


# the modules whose float arithmetic a kernel reproduces bit for bit
MIRRORED = ("clfadapt/taskspace/law.py", "clfadapt/control/bounded.py",
            "clfadapt/taskspace/fault_detect.py", "clfadapt/taskspace/c_ident.py",
            "clfadapt/taskspace/fault_aware.py", "clfadapt/taskspace/estimator.py",
            "clfadapt/taskspace/quantized.py", "clfadapt/taskspace/guard.py",
            "clfadapt/taskspace/friction.py", "clfadapt/taskspace/baselines.py",
            "clfadapt/taskspace/tracking_peers.py", "clfadapt/taskspace/fault_tolerant.py",
            "clfadapt/paper/deltas.py", "clfadapt/sim/governor.py", "clfadapt/sim/sensors.py",
            "clfadapt/sim/faults.py", "clfadapt/sim/stages.py", "clfadapt/sim/references.py",
            "clfadapt/sim/estimator_stage.py", "clfadapt/robots/planar_pm.py",
            "clfadapt/control/saturation.py", "clfadapt/control/feedback.py")


def _bare_sums(src: str) -> list[int]:
    """Lines of ``sum(...)`` calls that may add floats (all but ``sum(<int> for ...)``)."""
    lines = []
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id == "sum":
            arg = node.args[0] if node.args else None
            if (isinstance(arg, ast.GeneratorExp) and isinstance(arg.elt, ast.Constant)
                    and type(arg.elt.value) is int):
                continue  # a count
            lines.append(node.lineno)
    return lines


def test_no_sum_of_floats_is_left_where_a_kernel_mirrors_the_code() -> None:
    assert _bare_sums("a = sum(x * x for x in v)\nb = sum(1 for e in v if e)\n") == [1]
    found = {f: _bare_sums((ROOT / f).read_text()) for f in MIRRORED}
    assert {f: ls for f, ls in found.items() if ls} == {}
    assert "fsum_lr" in (ROOT / "clfadapt/taskspace/fault_detect.py").read_text()


def test_the_bounded_law_and_the_detector_are_taken_on_any_python(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Nothing reads the version any more: as if on 3.12, both are packed."""
    from clfadapt.taskspace import detect_compiled
    from clfadapt.taskspace.fault_detect import ResidualDetector
    from clfadapt.taskspace.law import TaskSpaceLaw
    from clfadapt.taskspace.law_compiled import LP_BALL, pack_law

    monkeypatch.setattr(sys, "version_info", (3, 12, 0, "final", 0))
    assert pack_law(TaskSpaceLaw(bound=0.3), 3)[LP_BALL] == 0.3
    assert detect_compiled.unsupported(ResidualDetector(dt=1e-3), 3) is None


# == the adversarial delta's source against numpy and AdversarialDelta ========================


def test_inv2_is_numpys_inverse() -> None:
    from clfadapt.sim.hidden_compiled import inv2

    rng = np.random.default_rng(25)
    bad = 0
    for n in range(30_000):
        A = rng.standard_normal((2, 2))
        if n % 3 == 0:  # symmetric positive definite, as M
            A = A @ A.T + 1e-3 * np.eye(2)
        elif n % 3 == 1:  # the manipulator's scale (kg): small off-diagonal
            A = np.array([[0.1 + rng.random(), 0.02 * rng.standard_normal()], [0.0, 0.0]])
            A[1, 0], A[1, 1] = A[0, 1], 0.1 + rng.random()
        ref = np.linalg.inv(A).reshape(-1).tolist()
        bad += list(inv2(*A.reshape(-1).tolist())) != ref
    assert bad == 0
    swap = np.array([[1e-3, 2.0], [3.0, 0.5]])  # pivots on the second row
    assert list(inv2(*swap.reshape(-1).tolist())) == np.linalg.inv(swap).reshape(-1).tolist()


def test_the_kernels_adversarial_delta_is_the_python_one() -> None:
    from clfadapt.paper.deltas import AdversarialDelta
    from clfadapt.sim import hidden_compiled as hc
    from clfadapt.sim.stages import HiddenForce

    rng = np.random.default_rng(7)
    signs = set()
    for n in range(4000):
        P = rng.standard_normal((4, 4))
        P = P @ P.T + np.eye(4)
        delta = AdversarialDelta(np.abs(rng.standard_normal(2)) + 0.1, P)
        hp = hc.pack(HiddenForce(rng.standard_normal((2, 2)), delta))
        A = rng.standard_normal((2, 2))
        M = A @ A.T + 0.05 * np.eye(2)
        hp[hc.HP_M:hc.HP_M + 3] = M[0, 0], M[0, 1], M[1, 1]
        x = rng.standard_normal(4)
        if n % 10 == 0:
            x[2 + n % 20 // 10] = 0.0  # a zero velocity: d_i = 0
        if n % 50 == 5:
            x[2:] = 0.0
        want = delta(0.0, x, np.linalg.inv(M)).tolist()
        got = hc.adversarial(hp, *x.tolist())
        assert list(got) == want
        signs.add(tuple(np.sign(want)))
    assert len(signs) == 9  # every sign pattern, zeros included


def test_an_adversarial_delta_of_another_kind_falls_back() -> None:
    from clfadapt.paper.deltas import AdversarialDelta
    from clfadapt.sim.hidden_compiled import unsupported

    assert unsupported(AdversarialDelta(np.array([1.0, 2.0]))) is None
    assert "adversarial delta" in unsupported(AdversarialDelta(np.array([1, 2])))

    class Other(AdversarialDelta):
        pass

    assert unsupported(Other(np.array([1.0, 2.0]))) == "the delta profile Other"


# == the peers: their source against their own code, then in the kernel ======================

REG_PEERS = ("pd", "computed-torque", "slotine-li", "slotine-li-x2", "ref10", "ref10-raw")


def _peer(name: str, friction: Any = None, reference: bool = False) -> Any:
    from clfadapt.paper.constants import PAPER_C
    from clfadapt.taskspace.baselines import make_peer
    from clfadapt.taskspace.tracking_peers import make_tracking_peer

    make = make_tracking_peer if reference else make_peer
    return make(name, c_true=np.asarray(PAPER_C["C2"], dtype=float), friction=friction,
                gamma=1e4)


def test_the_peers_source_is_their_own_code() -> None:
    """peers_compiled.peer run as Python (math.hypot for CPython's) against each peer's
    __call__ / track_floats on random states, estimates, M and J: the same bits, and W
    against the peer's own."""
    from clfadapt.taskspace import peers_compiled as pc
    from clfadapt.taskspace.friction import FrictionModel
    from clfadapt.taskspace.state import TaskSpaceState

    rng = np.random.default_rng(25)
    fr = FrictionModel(np.array([0.01, 0.02, 0.015]), np.array([1e-3, 2e-3, 5e-4]), 1e-2)
    class Probe:  # the sample's Christoffel symbols, as the kernel writes them into lp
        sym: tuple = (0.0,) * 6

        def symbols(self) -> tuple:
            return self.sym

    probe = Probe()
    ctrls = [(n, _peer(n, f), False) for n in REG_PEERS for f in (fr, None)] + [
        (n, _peer(n, f, True), True) for n in ("computed-torque", "pd", "slotine-li",
                                                "slotine-li-x2") for f in (fr, None)]
    for _, ctrl, track in ctrls:
        if track and hasattr(ctrl, "bind_engine"):
            ctrl._probe = probe
    sats = 0
    for _ in range(600):
        x = rng.standard_normal(4) * np.array([0.01, 0.01, 0.1, 0.1])
        A = rng.standard_normal((2, 2))
        M = A @ A.T + 0.2 * np.eye(2)
        J = rng.standard_normal((3, 2)) * 20.0
        bias = rng.standard_normal(2) * 0.1
        ch = rng.standard_normal((2, 2))
        ref = rng.standard_normal(4)
        probe.sym = tuple(rng.standard_normal(6).tolist())
        for name, ctrl, track in ctrls:
            lp = pc.pack(ctrl, 3)
            lp[pc.lc.LP_VEC + 15 + pc.PV_SYM:pc.lc.LP_VEC + 21 + pc.PV_SYM] = probe.sym
            tau = np.zeros(3)
            got = pc.peer(*x.tolist(), *(ref.tolist() if track else (0.0,) * 4), M[0, 0],
                          M[0, 1], M[1, 1], J.reshape(-1), *bias.tolist(),
                          *ch.reshape(-1).tolist(), lp, tau)
            if track:
                want_t, *rest = ctrl.track_floats(*x.tolist(), *ref.tolist(), M.tolist(),
                                                  J.tolist(), bias.tolist(),
                                                  *ch.reshape(-1).tolist())
                want = (*rest[:-1], rest[-1], True)
            else:
                out = ctrl(TaskSpaceState(x[:2], x[2:], M, J, bias), ch)
                want_t = out.tau.tolist()
                want = (*out.c_hat_dot.reshape(-1).tolist(), out.V, out.a, out.beta,
                        out.saturated, True)
            assert tau.tolist() == list(want_t), name
            np.testing.assert_array_equal(np.array(got[:7]), np.array(want[:7]), err_msg=name)
            assert got[7:] == want[7:], name
            sats += got[7]
            if hasattr(ctrl, "W"):
                C = rng.standard_normal((2, 2))
                assert pc.peer_w(got[4], *ch.reshape(-1).tolist(), C.reshape(-1), lp) == \
                    ctrl.W(got[4], ch, C), name
    assert sats > 0  # ref10's bound binds on some samples


def test_what_the_peers_do_not_take() -> None:
    from clfadapt.taskspace import peers_compiled as pc
    from clfadapt.taskspace.baselines import SlotineLi
    from clfadapt.taskspace.friction import FrictionModel

    fr = FrictionModel(np.array([0.01, 0.02, 0.015]), np.array([1e-3, 2e-3, 5e-4]), 1e-2)
    two = FrictionModel(np.array([0.01, 0.02]), np.array([1e-3, 2e-3]), 1e-2)
    for name in REG_PEERS:  # the friction compensation is taken, regulating too (issue 25)
        assert pc.unsupported(_peer(name, fr), 3, False) is None, name
        assert pc.unsupported(_peer(name, two), 3, False) == \
            "a friction model of 2 joints for 3 motors", name
    assert pc.unsupported(_peer("computed-torque", two, True), 3, False) == \
        "a friction model of 2 joints for 3 motors"
    assert pc.unsupported(_peer("computed-torque", fr, True), 3, True) is None
    assert "without a Coriolis probe" in pc.unsupported(_peer("pd", None, True), 3, False)
    full = SlotineLi(gamma=np.array([[2.0, 0.5], [0.5, 1.0]]))
    assert "full Gamma" in pc.unsupported(full, 3, True)
    assert pc.unsupported(full, 3, False) is None  # no W logged: nothing to round

    class Own(SlotineLi):
        pass

    assert not pc.is_peer(Own()) and pc.is_peer(SlotineLi())


PEER_FACTORS: dict[str, list[str]] = {
    "peer": [*REG_PEERS, "computed-torque-tracking", "pd-tracking", "slotine-li-tracking",
             "slotine-li-x2-tracking"],
    "sensor": ["none", "noise", "encoder+kalman"],
    "model": ["none", "error+payload"],
    "actuators": ["none", "limit", "stuck"],
    "delta": ["0,0", "sin", "adversarial"],
    "friction": ["compensated", "not compensated"],
}
PEER_ROWS = pairwise.covering(PEER_FACTORS, _valid, seed=25, tries=40)


def peer_run(c: dict[str, str], compiled: bool, duration: float = 0.5) -> Any:
    track = c["peer"].endswith("-tracking")
    kw: dict[str, Any] = {"plant": "manipulator", "duration": duration, "seed": 2,
                          "case": "C2", "delta": c["delta"],
                          "compensate": c.get("friction", "compensated") == "compensated"}
    if c["sensor"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensor"] == "encoder+kalman":
        kw.update(encoder=65536, estimator="kalman")
    kw.update({"reference": "circle:0.03,0.5", "x0": np.zeros(4)} if track else
              {"x0": np.array([0.004, -0.003, 0.01, 0.0])})
    if c["model"] != "none":
        kw.update(model_error=20.0, payload=(0.5, 0.2))
    if c["actuators"] == "limit":
        kw["torque_limit"] = 0.05
    elif c["actuators"] == "stuck":
        kw.update(torque_limit=0.5, faults=("motor2:stuck@0.25",))
    sc = Scenario(**kw)
    from clfadapt.run.runner import make_peer_for

    name = c["peer"].removesuffix("-tracking")
    return run_engine(sc, controller=make_peer_for(name, sc), compiled="wait" if compiled
                      else False)


def same_nan(py: Any, cc: Any) -> None:
    """compiled_compare.same, NaN equal to NaN (the peers' V, a, beta where they have none)."""
    assert (cc.status, cc.message) == (py.status, py.message)
    for name in ("t", "x", "c_hat", "tau", "V", "a", "beta", "saturated", "W"):
        assert np.array_equal(getattr(cc, name), getattr(py, name), equal_nan=True), name
    assert set(cc.extras) == set(py.extras)
    for name, arr in py.extras.items():
        assert np.array_equal(cc.extras[name], arr, equal_nan=True), name
    for key in compiled_compare.META_BASE:
        assert repr(cc.meta.get(key)) == repr(py.meta.get(key)), key


def test_the_peer_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in PEER_ROWS))
    assert covered == pairwise.feasible(PEER_FACTORS, _valid)
    assert len(PEER_ROWS) < 40


@pytest_built
@pytest.mark.parametrize("row", PEER_ROWS, ids=lambda c: ",".join(
    f"{k}={v}" for k, v in c.items() if v not in ("none", "0,0")))
def test_the_peers_run_alike(row: dict[str, str]) -> None:
    py, cc = peer_run(row, False), peer_run(row, True)
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    same_nan(py, cc)
    assert py.status == "completed"


@pytest_built
def test_only_the_peers_that_read_c_cor_run_the_probe() -> None:
    """Every tracking peer is bound to a CoriolisProbe; the kernel runs it (four engine calls
    a step) for PD+ and Slotine-Li only, as their track_floats call it."""
    import unittest.mock

    from clfadapt.sim import compiled
    from clfadapt.sim.compiled_abi import IP

    seen = {}
    real = compiled.prepare

    def spy(*a: Any, **kw: Any) -> Any:
        prep = real(*a, **kw)
        seen[type(a[1]).__name__] = int(prep.ip[IP.cor])
        return prep

    with unittest.mock.patch.object(compiled, "prepare", spy):
        for name in ("computed-torque", "pd"):
            row = {"peer": f"{name}-tracking", "sensor": "none", "model": "none",
                   "actuators": "none", "delta": "0,0"}
            peer_run(row, True, duration=0.02)
    assert seen == {"TrackingComputedTorque": 0, "AugmentedPD": 1}


@pytest_built
@pytest.mark.parametrize("name", REG_PEERS)
def test_a_regulation_peer_with_friction_compensation_runs_compiled(name: str) -> None:
    """``--peer NAME`` regulating with its friction compensation (the default): the
    compiled step, bit for bit with the Python loop (the known force bias + J^T f_nom(J X2)
    with libm's tanh in both), and the compensation is felt: the run differs from one
    without it."""
    row = {"peer": name, "sensor": "none", "model": "none", "actuators": "none",
           "delta": "0,0", "friction": "compensated"}
    py, cc = peer_run(row, False, duration=0.3), peer_run(row, True, duration=0.3)
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    same_nan(py, cc)
    off = peer_run({**row, "friction": "not compensated"}, True, duration=0.3)
    assert off.meta["loop"] == "compiled"
    assert not np.array_equal(off.tau, cc.tau)


def test_the_known_force_is_the_sum_of_products_with_libm_tanh() -> None:
    """baselines._known_force against its formula written out (qd_j = J_j . X2 as a sum of
    two products, f_j = fc_j tanh(qd_j / v_eps) + b_j qd_j with math.tanh, added to the
    bias joint by joint) on random states: the same bits; and against the numpy form it
    replaced (numpy's tanh, J @ X2) to a few ulps, which on this machine differ on some."""
    from clfadapt.taskspace.baselines import _known_force
    from clfadapt.taskspace.friction import FrictionModel
    from clfadapt.taskspace.state import TaskSpaceState

    rng = np.random.default_rng(7)
    fr = FrictionModel(np.array([0.01, 0.02, 0.015]), np.array([1e-3, 2e-3, 5e-4]), 1e-2)
    for _ in range(2000):
        J = rng.standard_normal((3, 2)) * 20.0
        st = TaskSpaceState(rng.standard_normal(2) * 0.01, rng.standard_normal(2) * 1e-3,
                            np.eye(2), J, rng.standard_normal(2))
        bx, by = st.bias.tolist()
        x2x, x2y = st.x2.tolist()
        for (r0, r1), fc, b in zip(J.tolist(), fr._coulomb, fr._viscous, strict=True):
            qd = r0 * x2x + r1 * x2y
            t = fc * math.tanh(qd / fr.v_eps) + b * qd
            bx, by = bx + r0 * t, by + r1 * t
        got = _known_force(st, J.tolist(), fr)
        assert got == (bx, by)
        old = st.bias + J.T @ fr.torque(J @ st.x2)
        np.testing.assert_allclose(got, old, rtol=1e-12, atol=1e-15)
