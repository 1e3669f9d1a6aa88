"""Issue 25, the compiled step (clfadapt.sim.compiled) with the state estimator (--estimator
kalman: the controller's filter, the detector's fast one, the disturbance feedforward -M d^,
the prediction with the law's predicted_force or the rigid body's J^T tau - bias), the
controller's own model (NominalModel: --model-error, --payload) and the payload's pick-up,
against the Python loop, its reference: np.array_equal on every logged row and extra
(x_meas, x_est, tau_cmd, the health), the same statuses, messages and events, and the
stages' Python objects left as their own calls leave them (the filters' states, the model's
joints, the plant's mass).

The configurations: a pairwise covering of sensor x estimator x reference x model error x
payload x torque limit x told fault (every pair of values of any two factors in some run,
the covering built greedily with a fixed seed and checked complete), the whole robot told of
its fault (docs/real-robot.md's command with --fault-mode known), the stops (a NaN fault, the
model's own singular configuration), streaming, and what still falls back by name.
"""

from __future__ import annotations

import io
import math
from typing import Any

import compiled_compare
import numpy as np
import pairwise
import pytest

from clfadapt.paper.constants import PAPER_N
from clfadapt.paper.deltas import AdversarialDelta
from clfadapt.run import imperfections
from clfadapt.run.scenarios import Scenario, friction_model, prepare_view, run_engine
from clfadapt.sim.stages import HiddenForce

pytestmark = pytest.mark.usefixtures("built")  # the kernel (tests/conftest.py)


_pair = compiled_compare.pair


def _same(py: Any, cc: Any) -> None:
    """The same bits: every row, every extra, the status, message and the run's figures."""
    compiled_compare.same(py, cc)


# == a pairwise covering of the stages it now takes ==========================================

FACTORS: dict[str, list[str]] = {
    "sensor": ["none", "noise", "encoder"],
    "estimator": ["none", "kalman"],
    "reference": ["point", "circle:0.03,0.5", "lissajous:0.02,0.015,1,2"],
    "model_error": ["0", "20"],
    "payload": ["none", "0.5@0.15"],
    "torque_limit": ["none", "0.3"],
    "fault": ["none", "motor1:off@0.2", "motor2:stuck@0.25"],
}


def _valid(c: dict[str, str]) -> bool:
    """An estimator needs a sensor (with exact measurements its gain is the identity)."""
    return not (c["estimator"] == "kalman" and c["sensor"] == "none")


ROWS = pairwise.covering(FACTORS, _valid, seed=25, tries=40)


def scenario(c: dict[str, str], duration: float = 0.4) -> Scenario:
    kw: dict[str, Any] = {"plant": "manipulator", "duration": duration, "seed": 4}
    if c["sensor"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensor"] == "encoder":
        kw.update(encoder=65536, quantized_friction=False)
    if c["estimator"] == "kalman":
        kw["estimator"] = "kalman"
    if c["reference"] != "point":
        kw.update(reference=c["reference"], x0=np.zeros(4))
    else:
        kw["x0"] = np.array([0.004, -0.003, 0.0, 0.0])
    if c["model_error"] != "0":
        kw["model_error"] = float(c["model_error"])
    if c["payload"] != "none":
        kg, t = c["payload"].split("@")
        kw["payload"] = (float(kg), float(t))
    if c["torque_limit"] != "none":
        kw["torque_limit"] = float(c["torque_limit"])
    if c["fault"] != "none":
        kw.update(faults=(c["fault"],), fault_mode="known")
    return Scenario(**kw)


def test_the_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in ROWS))
    assert covered == pairwise.feasible(FACTORS, _valid) and all(_valid(c) for c in ROWS)
    assert len(ROWS) < 20


@pytest.mark.parametrize("row", ROWS, ids=lambda c: ",".join(
    f"{k}={v}" for k, v in c.items() if v not in ("none", "point", "0")) or "plain")
def test_the_covering_runs_alike(row: dict[str, str]) -> None:
    py, cc = _pair(scenario(row), chunk=97)
    _same(py, cc)
    assert py.status == "completed"


def test_each_stage_changes_the_run() -> None:
    """The estimator, the model error and the payload each change the run (so the covering's
    comparisons would see a kernel that ignored one), and the x_est the kernel wrote is not
    what the sensor measured."""
    base = {"sensor": "noise", "estimator": "kalman", "reference": "circle:0.03,0.5",
            "model_error": "20", "payload": "0.5@0.15", "torque_limit": "none",
            "fault": "none"}
    ref = run_engine(scenario(base), compiled="wait")
    assert ref.meta["loop"] == "compiled"
    assert not np.array_equal(ref.extras["x_est"], ref.extras["x_meas"])
    for change in ({"estimator": "none"}, {"model_error": "0"}, {"payload": "none"}):
        py, cc = _pair(scenario({**base, **change}))
        _same(py, cc)
        assert not np.array_equal(cc.tau, ref.tau), change
    i = 150  # the payload changes nothing before its pick-up
    other = run_engine(scenario({**base, "payload": "none"}), compiled="wait")
    assert np.array_equal(other.tau[:i + 1], ref.tau[:i + 1])


def test_the_whole_robot_told_of_its_fault_runs_compiled_alike() -> None:
    """docs/real-robot.md's whole robot (encoders, the Kalman filter, 20 % model error, the
    0.5 kg payload at 3 s, the 0.5 N m limit, motor 1 off at 5 s on the circle) with the
    fault told (--fault-mode known), its projection guard and the smooth friction sign: the
    same bits to 6 s, and with the composite adaptation."""
    from clfadapt.experiments.real_robot import WHOLE

    kw = {**WHOLE, "plant": "manipulator", "fault_mode": "known", "quantized_friction": False,
          "duration": 6.0, "rms_window": (5.0, 6.0)}
    py, cc = _pair(Scenario(**kw), chunk=2048)
    _same(py, cc)
    assert py.status == "completed"
    told = [e for e in cc.meta["fault_events"] if e[1] == "told"]
    assert [(e[0], e[2]) for e in told] == [(5.0, 1)]
    py, cc = _pair(Scenario(**{**kw, "composite": "auto"}), chunk=2048)
    _same(py, cc)


def test_the_whole_robot_command_says_compiled() -> None:
    from clfadapt.run.runner import Outputs, run_case

    sc = scenario({"sensor": "encoder", "estimator": "kalman", "reference": "circle:0.03,0.5",
                   "model_error": "20", "payload": "0.5@0.1", "torque_limit": "0.5",
                   "fault": "motor1:off@0.2"}, duration=0.3)
    out = io.StringIO()
    res, code = run_case(sc, Outputs(), stdout=out, stderr=io.StringIO())
    assert code == 0 and res.meta["loop"] == "compiled"
    assert any(line.split()[:2] == ["loop", "compiled"] for line in out.getvalue().splitlines())


# == the stages' Python objects after the run ================================================

def _stages(sc: Scenario, view: Any) -> Any:
    _, stages, _ = imperfections.engine_stages(
        sc, view, HiddenForce(sc.c_true(), sc.delta_profile(), math.inf))
    return stages


@pytest.mark.parametrize("ref", [None, "circle:0.03,0.5"])
def test_the_filters_the_model_and_the_mass_are_left_alike(ref: str | None) -> None:
    """After the run: both filters' states (p, v, d and started), the stage's last
    acceleration and M, the model's joints and the plant's mass (the payload picked up) as
    the Python loop leaves them."""
    sc = scenario({"sensor": "noise", "estimator": "kalman",
                   "reference": ref or "point", "model_error": "20", "payload": "0.5@0.1",
                   "torque_limit": "0.3", "fault": "none"}, duration=0.3)
    left = []
    for how in (False, "wait"):
        view = prepare_view(sc)
        stages = _stages(sc, view)
        ctrl = sc.controller(friction=friction_model(sc, view))
        imperfections.attach_estimator(ctrl, stages.estimator, True)
        res = run_engine(sc, view=view, stages=stages, controller=ctrl, compiled=how)
        assert res.meta.get("loop", "python") == ("compiled" if how else "python")
        est = stages.estimator
        filters = [est.kalman] + ([] if est.detect_kalman is None else [est.detect_kalman])
        assert len(filters) == (1 if ref is None else 2)
        left.append(([(f._started, f._px, f._py, f._vx, f._vy, f._dx, f._dy) for f in filters],
                     (est.ax, est.ay, est.M), stages.model.nominal.data.qpos.tolist(),
                     view.model.body_mass.tolist(), res.tau))
    (fa, sa, qa, ma, ta), (fb, sb, qb, mb, tb) = left
    assert fa == fb and fa[0][0] is True and sa == sb and qa == qb and ma == mb
    assert np.array_equal(ta, tb)
    assert ma != prepare_view(sc).model.body_mass.tolist()  # picked up


def test_the_rigid_body_prediction_alike() -> None:
    """A law the scenario did not build (no attach_estimator: no keep_mismatch, no
    feedforward of d^): the stage predicts J^T tau - bias; the same bits, and not the run
    with the law's own prediction."""
    for ref in ("point", "circle:0.03,0.5"):
        sc = scenario({"sensor": "encoder", "estimator": "kalman", "reference": ref,
                       "model_error": "20", "payload": "none", "torque_limit": "0.3",
                       "fault": "none"})
        ctrl = sc.controller(friction=friction_model(sc, prepare_view(sc)))
        assert not ctrl.keep_mismatch and ctrl.disturbance is None
        py, cc = _pair(sc, controller=ctrl)
        _same(py, cc)
        own = run_engine(sc, compiled="wait")
        assert not np.array_equal(own.tau, cc.tau)


def test_a_payload_stage_alone_alike() -> None:
    """A payload plant stage handed in directly (no controller model: the law reads the
    plant, and feels the payload): the pick-up in Python at the kernel's stop, the same bits;
    at t = 0 and past the end too."""
    from clfadapt.sim.payload import Payload
    from clfadapt.sim.stages import Stages

    sc = Scenario(plant="manipulator", duration=0.1, x0=np.array([0.04, -0.02, 0.05, 0.0]))
    plain = run_engine(sc, compiled="wait")
    for t_on in (0.0, 0.02, 1.0):
        runs = []
        for how in (False, "wait"):
            view = prepare_view(sc)
            body = int(view.model.dof_bodyid[view.ee_dofs[0]])
            plant = Payload(HiddenForce(sc.c_true(), sc.delta_profile(), math.inf),
                            view.model, body, 3.0, t_on)
            runs.append(run_engine(sc, view=view, stages=Stages(plant=plant), compiled=how))
        py, cc = runs
        assert cc.meta["loop"] == "compiled"
        _same(py, cc)
        assert np.array_equal(plain.x, py.x) == (t_on >= 1.0)


# == stops ===================================================================================

def test_a_nan_fault_with_every_stage_stops_alike() -> None:
    sc = Scenario(**{**scenario({"sensor": "encoder", "estimator": "kalman",
                                 "reference": "circle:0.03,0.5", "model_error": "20",
                                 "payload": "0.5@0.1", "torque_limit": "0.3",
                                 "fault": "motor1:off@0.1"}, duration=0.5).__dict__,
                     "fault_nan_at": 0.2})
    py, cc = _pair(sc)
    assert py.status == "diverged"
    _same(py, cc)


def test_the_models_singular_configuration_stops_alike() -> None:
    """The controller's model past its own cond_max (the plant's is the default): the
    model's view raises, in its words, at the same sample; the rows before it the same."""
    sc = scenario({"sensor": "noise", "estimator": "kalman", "reference": "point",
                   "model_error": "20", "payload": "none", "torque_limit": "none",
                   "fault": "none"}, duration=1.0)
    sc = Scenario(**{**sc.__dict__, "x0": np.array([0.0, 0.0, 0.2, 0.1])})
    runs = []
    for how in (False, "wait"):
        view = prepare_view(sc)
        stages = _stages(sc, view)
        stages.model.nominal.cond_max = 1.002
        ctrl = sc.controller(friction=friction_model(sc, view))
        imperfections.attach_estimator(ctrl, stages.estimator, True)
        runs.append(run_engine(sc, view=view, stages=stages, controller=ctrl, compiled=how))
    py, cc = runs
    assert cc.meta["loop"] == "compiled"
    assert py.status == "error" and "cond(J)" in py.message, py.message
    assert 0 < py.t.size < 1001
    _same(py, cc)


def test_streamed_and_every_nth_alike() -> None:
    sc = scenario({"sensor": "noise", "estimator": "kalman", "reference": "circle:0.03,0.5",
                   "model_error": "20", "payload": "0.5@0.1", "torque_limit": "0.3",
                   "fault": "motor2:stuck@0.2"})
    py = run_engine(sc, keep=False, log_every=7)
    cc = run_engine(sc, keep=False, log_every=7, compiled="wait")
    assert (cc.status, cc.message) == (py.status, py.message)
    assert cc.meta["samples"] == py.meta["samples"]
    np.testing.assert_equal(tuple(cc.metrics()), tuple(py.metrics()))


# == the adapt guards and the composite adaptation ============================================

GUARDED = [({"adapt_guard": "projection", "chat_bound": 0.002}, "point"),
           ({"adapt_guard": "projection", "chat_bound": 0.002}, "circle:0.03,0.5"),
           ({"adapt_guard": "sigma", "sigma": 50.0}, "point"),
           ({"adapt_guard": "deadzone", "deadzone": 6e-3}, "point"),
           ({"adapt_guard": "deadzone", "deadzone": 2e-3}, "circle:0.03,0.5")]


@pytest.mark.parametrize(("guard", "ref"), GUARDED, ids=lambda v: str(v))
def test_the_adapt_guards_alike(guard: dict, ref: str) -> None:
    """Each guard through the noise and the estimator, with the model error and a limit: the
    same bits, and the guard acts (the run differs from the unguarded one); the projection
    keeps |Chat|_F within its bound."""
    sc = scenario({"sensor": "noise", "estimator": "kalman", "reference": ref,
                   "model_error": "20", "payload": "none", "torque_limit": "0.5",
                   "fault": "none"}, duration=0.6)
    py, cc = _pair(Scenario(**{**sc.__dict__, **guard}))
    _same(py, cc)
    free = run_engine(sc, compiled="wait")
    assert not np.array_equal(free.c_hat, cc.c_hat)
    if guard["adapt_guard"] == "projection":
        n = np.sqrt(np.sum(cc.c_hat.reshape(-1, 4) ** 2, axis=1))
        B = guard["chat_bound"]
        assert n.max() <= B * (1 + 1e-12) < np.sqrt(np.sum(free.c_hat[-1] ** 2))


@pytest.mark.parametrize("sensor", ["noise", "encoder"])
def test_the_composite_adaptation_alike(sensor: str) -> None:
    """--composite (the rate rule's kappa and a given one), with the guard, the model error,
    the payload and a told fault: the same bits; its e = M d^ changes Chat."""
    sc = scenario({"sensor": sensor, "estimator": "kalman", "reference": "circle:0.03,0.5",
                   "model_error": "20", "payload": "0.5@0.15", "torque_limit": "0.5",
                   "fault": "motor1:off@0.3"}, duration=0.5)
    gradient = run_engine(sc, compiled="wait")
    for kw in ({"composite": "auto"}, {"composite": 0.03, "adapt_guard": "projection"}):
        py, cc = _pair(Scenario(**{**sc.__dict__, **kw}))
        _same(py, cc)
        assert not np.array_equal(gradient.c_hat, cc.c_hat)


def test_a_guard_or_residual_of_its_own_is_not_compiled() -> None:
    """A guard that is not an AdaptGuard's own rates, or a composite law whose residual is
    not the estimator stage's M d^, is refused by name."""
    from clfadapt.taskspace.guard import AdaptGuard
    from clfadapt.taskspace.law import TaskSpaceLaw
    from clfadapt.taskspace.law_compiled import LP_GUARD, LP_KAPPA, Unsupported, pack_law

    law = TaskSpaceLaw(guard=AdaptGuard("projection", bound=2.0, dt=1e-3))
    lp = pack_law(law, 3)
    assert lp[LP_GUARD] == 1.0 and lp[LP_GUARD + 1] == 2.0 and lp[LP_GUARD + 4] == 1e-3
    law._rates = lambda *a: a[-4:]
    with pytest.raises(Unsupported, match="an adapt guard"):
        pack_law(law, 3)
    comp = TaskSpaceLaw(feedforward=True, composite=0.01)
    mine = lambda: (0.0, 0.0)  # noqa: E731
    comp.residual = mine
    assert pack_law(comp, 3, None, mine)[LP_KAPPA] == 0.01
    for other in (None, lambda: (0.0, 0.0)):
        with pytest.raises(Unsupported, match="the composite adaptation"):
            pack_law(comp, 3, None, other)


# == the bounded law (Lin and Sontag's ball, the feedforward's share first) ====================

@pytest.mark.parametrize(("B", "ref", "more"), [
    (0.05, "point", {}), (0.1, "point", {"faults": ("motor2:stuck@0.1",), "fault_mode": "known"}),
    (0.05, "circle:0.03,1", {}), (0.02, "circle:0.03,1", {}),
    (0.2, "circle:0.03,0.5", {"encoder": 65536, "estimator": "kalman",
                              "quantized_friction": False, "model_error": 20.0,
                              "payload": (0.5, 0.1), "faults": ("motor1:off@0.2",),
                              "fault_mode": "known", "adapt_guard": "projection"})])
def test_the_bounded_law_alike(B: float, ref: str, more: dict) -> None:
    """--law prop1-bounded (the ball of the torque limit B): regulation (a stuck motor's
    cancellation as its feedforward), tracking with the feedforward's share taken first (at
    0.02 N m the feedforward leaves no room: tau_fb = 0), the whole robot; the same bits, and
    the ball binds on part of the run."""
    kw: dict[str, Any] = {"plant": "manipulator", "duration": 0.4, "law": "prop1-bounded",
                          "torque_limit": B, **more}
    kw.update({"reference": ref, "x0": np.zeros(4)} if ref != "point"
              else {"x0": np.array([0.05, -0.02, 0.1, 0.0])})
    py, cc = _pair(Scenario(**kw))
    _same(py, cc)
    assert 0.0 < float(np.mean(cc.saturated)) and py.status == "completed"


def test_the_bounded_law_is_packed() -> None:
    from clfadapt.taskspace.law import TaskSpaceLaw
    from clfadapt.taskspace.law_compiled import LP_BALL, pack_law

    assert pack_law(TaskSpaceLaw(), 3)[LP_BALL] == 0.0
    assert pack_law(TaskSpaceLaw(bound=0.3), 3)[LP_BALL] == 0.3  # on any Python (fsum_lr)


# == the encoder's quantized friction (on by default with --encoder) ==========================

@pytest.mark.parametrize(("ref", "est", "more"), [
    ("point", False, {}), ("point", True, {}), ("circle:0.03,0.5", False, {}),
    ("circle:0.03,0.5", True, {"model_error": 20.0, "payload": (0.5, 0.2),
                               "torque_limit": 0.5, "faults": ("motor1:off@0.3",),
                               "fault_mode": "known"})])
def test_the_quantized_friction_alike(ref: str, est: bool, more: dict) -> None:
    """The friction's sign only beyond sigma_v |J_j| (known_sign, CPython's hypot), and in
    regulation no friction cover while the encoders read the target's counts (the gate, the
    kernel's at_target_cell): the same bits as the Python loop, not those of the smooth sign;
    the gate fires in regulation (on 98 % of the samples from 0.2 mm at 4096 CPR) and the
    sensor's reading is handed back."""
    kw: dict[str, Any] = {"plant": "manipulator", "duration": 1.0,
                          "estimator": "kalman" if est else "none", **more}
    kw.update({"reference": ref, "x0": np.zeros(4), "encoder": 65536} if ref != "point"
              else {"x0": np.array([2e-4, 0.0, 0.0, 0.0]), "encoder": 4096})
    sc = Scenario(**kw)
    assert sc.quantized_friction
    left = []
    for how in (False, "wait"):
        view = prepare_view(sc)
        sensor, stages, _ = imperfections.engine_stages(
            sc, view, HiddenForce(sc.c_true(), sc.delta_profile(), math.inf))
        ctrl = sc.controller(friction=friction_model(sc, view))
        if stages.estimator is not None:
            imperfections.attach_estimator(ctrl, stages.estimator, True)
        imperfections.attach_quantization(sc, ctrl, sensor, stages.estimator or sensor, {})
        assert ctrl._qsv is not None and (ctrl.cover_gate is not None) == (ref == "point")
        gate: list[bool] = []
        if ref == "point" and not how:  # the gate's value at each law call (Python's loop)
            inner = ctrl.cover_gate
            ctrl.cover_gate = lambda g=gate, f=inner: g.append(f()) or g[-1]
        res = run_engine(sc, view=view, stages=stages, controller=ctrl, compiled=how)
        assert res.meta.get("loop", "python") == ("compiled" if how else "python")
        left.append((res, sensor._in_cell, gate))
    (py, cell_py, gate), (cc, cell_cc, _) = left
    _same(py, cc)
    assert cell_py == cell_cc
    if ref == "point" and not est:
        assert any(gate) and not all(gate)  # the cover dropped on part of the run
    smooth = run_engine(Scenario(**{**kw, "quantized_friction": False}), compiled="wait")
    assert not np.array_equal(smooth.tau, cc.tau)


def test_the_whole_robot_command_with_its_defaults_runs_compiled() -> None:
    """docs/real-robot.md's whole robot told of its fault, the encoder's quantized friction on
    (the default), from the command line: the loop row says compiled; its npz rows are the
    Python loop's."""
    from clfadapt.experiments.real_robot import WHOLE

    kw = {**WHOLE, "plant": "manipulator", "fault_mode": "known", "duration": 5.5,
          "rms_window": (5.0, 5.5)}
    py, cc = _pair(Scenario(**kw), chunk=4096)
    _same(py, cc)


# == the realism sweep, batched =================================================================

@pytest.mark.parametrize("remedies", [False, True])
def test_the_realism_sweep_batched_equals_the_pool(remedies: bool) -> None:
    """--realism (faults not told, noise, payloads, model errors drawn per case) and with
    --remedies (the Kalman filter, detection, the projection guard): --batch's records are
    the pool's (the Python loop's), and its cases run compiled, the detecting one too (its
    identification of C in the kernel since issue 25's ident25)."""
    from clfadapt.experiments import sweep, sweep_batch

    cfg = sweep.make_config("manipulator", duration=0.3, realism=True, remedies=remedies)
    items = list(enumerate(sweep.case_seeds(11, 6)))
    ref = sweep.run_chunk(cfg, items)
    assert sweep_batch.run_batch_chunk(cfg, items) == ref
    drawn = [{k for k, v in r["realism"].items() if v} for r in ref]
    assert {"noise", "payload", "model_error", "fault"} <= set().union(*drawn)
    loops = [sweep.simulate_case(i, s, cfg, compiled="wait")[1].meta["loop"] for i, s in items]
    for knobs, loop in zip(drawn, loops, strict=True):
        assert loop == "compiled", (knobs, loop)
    assert not remedies or any("fault" in knobs for knobs in drawn)


@pytest.mark.parametrize("change", [{}, {"detect_payload": 1.0}])
def test_with_the_estimator_the_identifying_detector_runs_compiled(change: dict) -> None:
    """Detecting with the identification of C (on by default through the estimator), with
    the projection guard and the composite adaptation: compiled, the same bits (it fell
    back by name before issue 25's ident25)."""
    sc = scenario({"sensor": "encoder", "estimator": "kalman", "reference": "circle:0.03,0.5",
                   "model_error": "20", "payload": "0.5@0.05", "torque_limit": "0.5",
                   "fault": "none"}, duration=0.3)
    sc = Scenario(**{**sc.__dict__, "adapt_guard": "projection", "composite": 0.01,
                     "faults": ("motor1:off@0.15",), "fault_mode": "detect", **change})
    py, cc = _pair(sc)
    _same(py, cc)
    assert cc.meta["detector_ident_emptied"] == py.meta["detector_ident_emptied"]
    assert repr(cc.meta["detections"]) == repr(py.meta["detections"])


# == what still falls back, by name ==========================================================

class _OwnDelta(AdversarialDelta):  # a subclass may change the profile
    pass


@pytest.mark.parametrize(("change", "what"), [
    ({"delta": _OwnDelta(PAPER_N.copy())}, "the delta profile _OwnDelta")])
def test_with_the_estimator_what_it_does_not_take_falls_back(change: dict, what: str) -> None:
    sc = scenario({"sensor": "encoder", "estimator": "kalman", "reference": "circle:0.03,0.5",
                   "model_error": "20", "payload": "0.5@0.05", "torque_limit": "0.5",
                   "fault": "none"}, duration=0.1)
    sc = Scenario(**{**sc.__dict__, "adapt_guard": "projection", "composite": 0.01, **change})
    py = run_engine(sc)
    cc = run_engine(sc, compiled="wait")
    assert cc.meta["loop"] == f"python (compiled step does not take {what} yet)"
    assert np.array_equal(cc.x, py.x) and np.array_equal(cc.tau, py.tau)


def test_a_disturbance_of_its_own_is_not_compiled() -> None:
    """The law's d^ must be the estimator's fast filter the kernel runs: another callable (or
    the controller's slow filter where a fast one exists) is refused by name."""
    from clfadapt.taskspace.law_compiled import Unsupported, pack_law

    sc = scenario({"sensor": "noise", "estimator": "kalman", "reference": "circle:0.03,0.5",
                   "model_error": "0", "payload": "none", "torque_limit": "none",
                   "fault": "none"})
    view = prepare_view(sc)
    stages = _stages(sc, view)
    ctrl = sc.controller(friction=friction_model(sc, view))
    imperfections.attach_estimator(ctrl, stages.estimator, True)
    fast = stages.estimator.residual_filter()
    assert fast is stages.estimator.detect_kalman is not None
    assert pack_law(ctrl, 3, fast.disturbance)[53] == 1.0
    for other in (None, stages.estimator.kalman.disturbance, lambda: (0.0, 0.0)):
        with pytest.raises(Unsupported, match="the disturbance feedforward"):
            pack_law(ctrl, 3, other)
