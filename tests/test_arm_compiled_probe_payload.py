"""The probe's leak allowance with a payload bound (``--detect-payload KG``) and on a closed
chain in the arm kernel (issue 25, round 40; ``clfadapt/taskspace/probe_leak_compiled.py``'s
``pay_*`` in ``clfadapt/sim/arm_kernel.py``) against the Python arm loop's
:class:`~clfadapt.taskspace.preload_nd.ProbeLeak`, the readable reference.

- **The kernel's functions** (plain Python on numpy arrays, MuJoCo's ``mj_jac`` and
  ``mj_jacBodyCom`` through the bindings where the kernel calls them by address) against
  ``ProbeLeak(payload_bound=)`` on random states of arm7: rho per lag within 1e-13 (measured
  6.6e-15) at 0, 10 % and 20 % model error and bounds of 0.5 and 1 kg. The kernel forms
  neither K = (W_bar^-1 + (1 - e) G Minv G^T)^-1 nor K^1/2 (numpy's ``inv`` and ``eigh`` in
  the loop): with K^-1 = R R^T (Cholesky), R^-T = K^1/2 U for an orthogonal U, so every
  norm of the bound is the same with R^-T in K^1/2's place.
- **A closed chain** (the planar manipulator through the arm path, Minv_c of rank 2 with six
  rounding eigenvalues): rho within 1e-13 of the loop's Q = Minv_c^1/2 form (measured
  9.1e-16) on states along its motion; whole runs are refused since round 40 (the arm
  detector on a closed chain: tests/test_arm_detect_closed.py).
- **Runs** on the frictionless arm7 (3 cm circle, ``--detect-probe 0.05``, 0.5 kg from 0 s)
  with the bound and with and without a model error, compiled with no fallback: healthy
  runs isolate nothing, motors off at 1.5 s are isolated at the same sample in both loops.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest

from clfadapt.robots.base import MODELS_DIR
from clfadapt.robots.mjcf import from_mjcf
from clfadapt.sim import arm_compiled, arm_loop
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace import probe_leak_compiled as lc
from clfadapt.taskspace.preload_nd import ProbeLeak, body_inertias, payload_rows
from tests.test_arm_compiled import _both, _frictionless
from tests.test_arm_compiled_guards import assert_same
from tests.test_arm_compiled_probe_leak import _agree_to_the_fault, _same_leak, _spied

CIRCLE = "circle:0.03,0.5"
PROBE = (0.05, 10.0)
PM_XML = MODELS_DIR / "planar_pm" / "scene.xml"


@pytest.fixture(scope="module")
def pm_smooth() -> Any:
    return _frictionless(from_mjcf(PM_XML, ee="ee", axes="xy"))


# == the kernel's functions against ProbeLeak ==================================================

def _compare(robot: Any, eps: float, bound: float, states: Any, seed: int,
             cases: int = 3, samples: int = 40) -> tuple[float, int]:
    """rho per lag of the kernel's functions against ProbeLeak.allowance on ``states``
    (a callable setting a MjData's state from a generator) with random probe torques; the
    largest relative difference and the number of nonzero rho compared (a zero rho must be
    zero in both)."""
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(robot.model)
    robot.set_start(d)
    dt = float(robot.model.opt.timestep)
    kf, det = arm_loop._make_detector(ArmSettings(), robot.state(d), robot, dt)
    nv, k = robot.model.nv, robot.k
    dofs = np.asarray(robot.dofs, dtype=np.int64)
    ndof = dofs.size
    thr = np.concatenate([np.broadcast_to(t, (ndof,)) for t in det.thrs]).astype(float)
    body = robot._ee_body_id()
    worst, seen = 0.0, 0
    for _ in range(cases):
        pl = ProbeLeak(eps, kf.K, dt, nv, det.lags[-1] + 1, payload_bound=bound,
                       body_mass=float(robot.model.body_mass[body]))
        lk = lc.pack(pl, robot.model, ndof, k, body)
        assert lk[lc.LK_PR] == (4 if bound > 0.0 else 0)
        o = lc.offsets(nv, ndof, int(lk[lc.LK_NB]), int(lk[lc.LK_DEPTH]), k)
        for i in range(samples):
            states(d, rng)
            st = robot.state(d)
            pl.step()
            G = payload_rows(robot.model, d, body, robot.ee_point(d)) if bound > 0.0 else None
            want = pl.allowance(st.Minv, st.Mq[np.ix_(dofs, dofs)], dofs, det.lags, det.thrs,
                                body_inertias(robot.model, d) if eps > 0.0 else [], G)
            lc.step(lk, nv, ndof, k)
            lc.fill_bodies(lk, robot.model, d, ndof, k)
            if bound > 0.0:
                lc.fill_payload(lk, robot.model, d, robot.ee_point(d), ndof, k)
            assert lc.allowance(lk, st.Minv.ravel().copy(), st.Mq.ravel().copy(), dofs, thr,
                                0, nv, ndof, k, len(det.lags), det.lags[0], det.lags[-1])
            for a, b in zip(want, lk[o[23]:o[23] + len(det.lags)], strict=True):
                if a == 0.0:
                    assert b == 0.0
                else:
                    worst = max(worst, abs(a - b) / a)
                    seen += 1
            tau = st.B.T @ rng.normal(0.0, 1.0, k) * (0.0 if i < 3 else 1.0)
            pl.push(tau)
            lk[o[10]:o[10] + nv] = tau
            lc.commit(lk, nv, ndof, k)
    return worst, seen


def _arm7_states(arm7: Any) -> Any:
    def put(d: mujoco.MjData, rng: np.random.Generator) -> None:
        arm7.set_start(d)
        d.qpos[arm7.qpos_adr] += rng.uniform(-1.0, 1.0, len(arm7.qpos_adr))
        mujoco.mj_forward(arm7.model, d)

    return put


@pytest.mark.parametrize(("eps", "bound"), [(0.0, 0.5), (0.0, 1.0), (0.1, 0.5), (0.2, 1.0)])
def test_the_kernels_payload_allowance_equals_probe_leak(arm7: Any, eps: float,
                                                         bound: float) -> None:
    """3 payload bounds' ProbeLeak x 40 random arm7 states: rho per lag within 1e-13 (the
    model error's body bound plus the payload's, B and c through R^-T for K^1/2)."""
    worst, seen = _compare(arm7, eps, bound, _arm7_states(arm7), int(100 * eps + 10 * bound))
    assert worst < 1e-13, worst
    assert seen > 200  # rho > 0 on nearly every sample


def test_the_payloads_middle_factor_without_a_square_root(arm7: Any) -> None:
    """pay_prep's R (K^-1 = R R^T) against preload_nd.payload_middle_bound's K: R^-T R^-1 = K
    to 1e-13, and |K^1/2 G Q|_2 (the kernel's Jacobi on R^-1 S R^-T) equals numpy's SVD of
    Q G^T K^1/2 with the loop's Q and K^1/2, to 1e-13."""
    from clfadapt.taskspace.preload_nd import _sym_sqrt, leak_split, payload_middle_bound

    rng = np.random.default_rng(3)
    d = mujoco.MjData(arm7.model)
    nv, k = arm7.model.nv, arm7.k
    dofs = np.asarray(arm7.dofs, dtype=np.int64)
    ndof = dofs.size
    body = arm7._ee_body_id()
    pl = ProbeLeak(0.2, np.zeros((3, 2)), 2e-3, nv, 5, payload_bound=1.0,
                   body_mass=float(arm7.model.body_mass[body]))
    lk = lc.pack(pl, arm7.model, ndof, k, body)
    o = lc.offsets(nv, ndof, int(lk[lc.LK_NB]), int(lk[lc.LK_DEPTH]), k)
    for _ in range(20):
        _arm7_states(arm7)(d, rng)
        st = arm7.state(d)
        lc.fill_payload(lk, arm7.model, d, arm7.ee_point(d), ndof, k)
        assert lc.pay_prep(lk, st.Minv.ravel().copy(), st.Mq.ravel().copy(), dofs, nv, ndof, k)
        G = payload_rows(arm7.model, d, body, arm7.ee_point(d))
        assert np.max(np.abs(lk[o[26]:o[26] + 4 * nv].reshape(4, nv) - G)) < 1e-15
        K = payload_middle_bound(st.Minv, G, pl.wts, 0.2)
        Ri = np.linalg.inv(lk[o[28]:o[28] + 16].reshape(4, 4))
        assert np.max(np.abs(Ri.T @ Ri - K)) < 1e-13 * np.max(np.abs(K))
        want = np.linalg.norm(leak_split(st.Minv) @ (_sym_sqrt(K) @ G).T, 2)
        assert abs(lk[o[35]] - want) < 1e-13 * want


def test_a_closed_chains_allowance_equals_probe_leak(pm_smooth: Any) -> None:
    """The planar manipulator through the arm path (3 connect loops: Minv_c of rank 2, its six
    other eigenvalues rounding, 1e-15 of the largest), states along its motion under random
    commands: the kernel's form without Q within 1e-13 of ProbeLeak's Q = Minv_c^1/2 (numpy's
    eigh, the null directions' rounding taken in at sqrt(eps)), with and without a payload
    bound."""
    pm = pm_smooth
    w = np.linalg.eigvalsh(_start_minv(pm))
    assert np.sum(np.abs(w) < 1e-12 * w[-1]) == pm.model.nv - 2  # rank 2: mobility 2

    def put(d: mujoco.MjData, rng: np.random.Generator) -> None:
        d.ctrl[:] = rng.uniform(-0.3, 0.3, pm.model.nu)
        mujoco.mj_step(pm.model, d, nstep=5)

    for eps, bound in ((0.2, 0.0), (0.1, 0.5)):
        worst, seen = _compare(pm, eps, bound, put, 7, cases=2)
        assert worst < 1e-13, (eps, bound, worst)
        assert seen > 100


def _start_minv(robot: Any) -> np.ndarray:
    d = mujoco.MjData(robot.model)
    robot.set_start(d)
    mujoco.mj_forward(robot.model, d)
    Minv: np.ndarray = robot.state(d).Minv
    return 0.5 * (Minv + Minv.T)


# == runs ======================================================================================

def _settings(duration: float, faults: tuple[str, ...] = (), k: int = 7,
              **kw: Any) -> ArmSettings:
    base: dict[str, Any] = {"duration": duration, "reference": parse_reference(CIRCLE),
                            "fault_mode": "detect", "detect_probe": PROBE}
    return ArmSettings(**{**base, "faults": parse_faults(list(faults), k), **kw})


def _detected(res: Any) -> list[tuple[float, str]]:
    return [(t, txt) for t, kind, txt in res.meta["events"] if kind == "detected"]


def test_the_payload_and_the_closed_chain_are_compiled_now(arm7: Any, pm_smooth: Any) -> None:
    """Neither a payload bound (with or without a model error) nor a closed chain's allowance
    is refused by the compiled step any longer."""
    if arm_compiled.cache.available() is not None:
        pytest.fail(f"no compiled step here: {arm_compiled.cache.available()}")
    for kw in ({"detect_payload": 0.5}, {"detect_payload": 1.0, "payload": (0.5, 0.0)},
               {"detect_payload": 0.5, "payload": (0.5, 0.0), "model_error": 0.1}):
        assert arm_compiled.unsupported(arm7, _settings(0.1, **kw)) is None, kw
    assert arm_compiled.unsupported(pm_smooth, _settings(0.1, k=3, model_error=0.2)) is None


PAY = {"payload": (0.5, 0.0)}


@pytest.mark.parametrize(("eps", "bound"), [(0.0, 0.5), (0.1, 1.0)])
def test_a_healthy_run_with_a_payload_bound_equals_the_loop(
        arm7_smooth: Any, eps: float, bound: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """2-s healthy probed circles carrying 0.5 kg from 0 s, bounds 0.5 and 1 kg, 0 and 10 %
    model error: within the tolerances, nothing isolated in either loop, Python stepping
    only sample 0 (the pattern's) and, without a model error, sample 12 (the start's "not
    isolated" change, as without the probe), the leak's state handed back the loop's."""
    stepped, made = _spied(monkeypatch)
    py, cc = _both(arm7_smooth, _settings(2.0, model_error=eps, detect_payload=bound, **PAY))
    assert stepped == ([0, 12] if eps == 0.0 else [0]), stepped
    assert_same(py, cc)
    assert py.status == "completed" and _detected(py) == []
    assert len(made) == 2 and made[0].payload_bound == bound
    _same_leak(made[0], made[1])


@pytest.mark.slow
@pytest.mark.parametrize(("eps", "bound", "motor", "after"),
                         [(0.0, 0.5, 7, 18), (0.1, 0.5, 3, 74), (0.1, 1.0, 6, 22)])
def test_the_isolations_with_a_payload_bound_come_at_the_same_sample(
        arm7_smooth: Any, eps: float, bound: float, motor: int, after: int,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Motor 7 / 3 / 6 off at 1.5 s carrying 0.5 kg: the same events in both loops, the motor
    found at the measured delay, Python stepping only the pattern's, the start's change
    (without a model error), the fault's and the declaration's samples. The whole run within
    the tolerances for motors 7 and 3 (measured x 1.2-1.3e-13); after motor 6's loss the
    loops' rounding grows (x 2.0e-9 by 1.62 s, as without the payload,
    tests/test_arm_compiled_probe_leak.py): there the rows up to the fault."""
    stepped, made = _spied(monkeypatch)
    s = _settings(1.62, (f"motor{motor}:off@1.5",), model_error=eps, detect_payload=bound,
                  **PAY)
    py, cc = _both(arm7_smooth, s)
    dt = cc.meta["dt"]
    _agree_to_the_fault(py, cc, made, motor, 1.5)
    det = _detected(cc)
    assert len(det) == 1 and det[0][1].startswith(f"motor{motor} "), det
    assert round((det[0][0] - 1.5) * 1000) == after, det
    at = round(det[0][0] / dt)
    assert stepped == [0, *([12] if eps == 0.0 else []), round(1.5 / dt), at], (stepped, at)


@pytest.mark.parametrize("kg", [0.0, 0.5])
def test_a_closed_chain_with_a_model_error_is_refused_by_both_loops(pm_smooth: Any,
                                                                   kg: float) -> None:
    """The frictionless planar manipulator through the arm path, the 3 cm circle probed at
    20 % model error (with and without a 0.5-kg bound): ``--fault-mode detect`` is refused
    on a closed chain by arm_loop before either loop runs (tests/test_arm_detect_closed.py;
    before the refusal these runs isolated nothing in 1 s and motor 2 off at 0.5 s at +17 ms
    in both loops, but a 3-s healthy run isolated motor 3 at 2.63 s). The kernel's allowance
    on a closed chain stays tested above (test_a_closed_chains_allowance_equals_probe_leak)."""
    from clfadapt.errors import ConfigurationError

    pay = {"payload": (kg, 0.0), "detect_payload": kg} if kg else {}
    for compiled in (False, "wait"):
        with pytest.raises(ConfigurationError, match=r"^--fault-mode detect on a closed chain"):
            simulate_arm(pm_smooth, _settings(1.0, k=3, model_error=0.2, **pay),
                         compiled=compiled)
