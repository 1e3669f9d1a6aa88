"""The compiled step (clfadapt.sim.compiled) against the Python loop, its reference: the same
rows (X1 to 1e-9 m at every sample), statuses, times and messages, on the paper's cases, on
50 random sweep-like cases with and without each feature it takes, at stops of every kind;
tracking (the feedforward form with a reference) on each reference shape and 10 random
cases, bit for bit; the fallback notes; CPython's hypot; the cache key."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from clfadapt.paper.constants import PAPER_N
from clfadapt.paper.deltas import ConstantDelta, SinusoidDelta
from clfadapt.run.scenarios import Scenario, prepare_view, run_engine
from clfadapt.sim import compiled

TOL_X1 = 1e-9  # [m]


pytestmark = pytest.mark.usefixtures("built")  # the kernel (tests/conftest.py)


def _pair(sc: Scenario, **kw: Any) -> tuple[Any, Any]:
    py = run_engine(sc, **kw)
    cc = run_engine(sc, compiled="wait", **kw)
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    return py, cc


def _same(py: Any, cc: Any) -> float:
    """Asserts the two runs agree; returns max |X1| difference [m]."""
    assert (cc.status, cc.message) == (py.status, py.message)
    assert cc.t.shape == py.t.shape and np.array_equal(cc.t, py.t)
    err = float(np.max(np.abs(cc.x[:, :2] - py.x[:, :2]), initial=0.0))
    assert err <= TOL_X1
    for name in ("x", "c_hat", "tau", "V", "a", "beta"):
        np.testing.assert_allclose(getattr(cc, name), getattr(py, name), rtol=1e-9,
                                   atol=1e-12, err_msg=name)
    np.testing.assert_allclose(cc.W, py.W, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert np.array_equal(cc.saturated, py.saturated)
    np.testing.assert_allclose(cc.extras["loop_residual"], py.extras["loop_residual"],
                               rtol=1e-6, atol=1e-15)
    return err


@pytest.mark.parametrize("case", ["C1", "C2"])
def test_paper_cases(case: str) -> None:
    py, cc = _pair(Scenario(case=case, plant="manipulator", duration=3.0))
    assert py.status == "completed"
    _same(py, cc)
    assert np.array_equal(cc.x, py.x)  # in fact the same bits: same operations, same order


def _random_case(rng: np.random.Generator) -> Scenario:
    """A sweep-like case (C, delta, x0 as scripts/sweep.py draws them, and Gamma), with the
    compiled step's features switched on or off at random."""
    C = rng.uniform(-20.0, 20.0, size=(2, 2))
    if rng.uniform() < 0.5:
        delta: Any = ConstantDelta(rng.uniform(-PAPER_N, PAPER_N))
    else:
        delta = SinusoidDelta(rng.uniform(0.0, PAPER_N),
                              np.exp(rng.uniform(np.log(0.1), np.log(10.0), size=2)),
                              rng.uniform(0.0, 2.0 * np.pi, size=2))
    th, r = rng.uniform(0.0, 2.0 * np.pi), 0.08 * math.sqrt(rng.uniform(0.01, 1.0))
    law = "paper-B" if rng.uniform() < 0.25 else "prop1"
    bound = None if law == "prop1" and rng.uniform() < 0.6 else float(rng.uniform(0.2, 2.0))
    return Scenario(
        plant="manipulator", duration=0.4, C=C, delta=delta,
        x0=np.array([r * math.cos(th), r * math.sin(th), *rng.uniform(-0.05, 0.05, 2)]),
        gamma=float(10.0 ** rng.uniform(2.0, 5.0)), law=law,
        robust=str(rng.choice(["worst-case", "paper", "none"])), torque_bound=bound,
        compensate=bool(rng.uniform() < 0.7), friction=bool(rng.uniform() < 0.85),
        boundary_layer=float(rng.uniform(1e-4, 1e-2)) if rng.uniform() < 0.25 else None,
        fault_nan_at=0.25 if rng.uniform() < 0.1 else None)


@pytest.mark.parametrize("block", range(10))
def test_fifty_random_cases(block: int) -> None:
    rng = np.random.default_rng(2026 + block)
    statuses = set()
    for _ in range(5):
        sc = _random_case(rng)
        py, cc = _pair(sc)
        _same(py, cc)
        statuses.add(py.status)
    assert "completed" in statuses


def test_the_features_switch_something() -> None:
    """Each feature changes the run (so the random cases test it on and off)."""
    base = Scenario(plant="manipulator", duration=0.3, x0=np.array([0.05, -0.02, 0.1, 0.0]))
    ref = run_engine(base, compiled="wait")
    for change in ({"law": "paper-B"}, {"robust": "paper"}, {"robust": "none"},
                   {"torque_bound": 0.05}, {"compensate": False}, {"boundary_layer": 1e-3},
                   {"delta": "0.5,-1"}, {"delta": "sin"}, {"gamma": 10.0}):
        sc = Scenario(**{**base.__dict__, **change})
        py, cc = _pair(sc)
        _same(py, cc)
        assert not np.array_equal(cc.tau, ref.tau), change


def test_divergence_stops_alike() -> None:
    sc = Scenario(plant="manipulator", duration=1.0, x0=np.array([0.05, -0.02, 0.0, 0.0]))
    py, cc = _pair(sc, limit=0.055)  # |x| peaks at 0.0557 m at t = 26 ms
    assert py.status == "diverged" and "state diverged" in py.message
    assert 0.0 < py.t[-1] < 1.0
    _same(py, cc)


def test_nan_fault_stops_alike() -> None:
    py, cc = _pair(Scenario(plant="manipulator", duration=0.5, fault_nan_at=0.2))
    assert py.status == "diverged" and py.t[-1] < 0.25
    _same(py, cc)


def test_singular_stops_alike() -> None:
    runs = []
    for how in (False, "wait"):  # from home (cond(J) = 1) outwards, past cond_max = 1.002
        sc = Scenario(plant="manipulator", duration=1.0, x0=np.array([0.0, 0.0, 0.2, 0.1]))
        view = prepare_view(sc)
        view.cond_max = 1.002
        runs.append(run_engine(sc, view=view, compiled=how))
    py, cc = runs
    assert py.status == "error" and "cond(J)" in py.message, py.message
    _same(py, cc)


def test_bad_acceleration_stops_alike() -> None:
    """MuJoCo's bad qacc, found in mj_step2 (the NaN fault's bad qpos is found in the next
    mj_step1): the step's own time, the sample before it kept."""
    sc = Scenario(plant="manipulator", duration=0.05, delta=ConstantDelta(np.array([1e15, 1e15])),
                  x0=np.array([0.01, 0.0, 0.0, 0.0]))  # X2(0) = 0: the force comes in step 1
    py, cc = _pair(sc)
    assert py.status == "diverged" and "QACC" in py.message, py.message
    assert "from t = 0.0010 s" in py.message and py.t.size == 2
    _same(py, cc)


def test_initial_estimate_target_and_last_cond_alike() -> None:
    """A non-symmetric Chat(0) enters as itself, a target off the origin as itself; the view's
    cond(J) after the run is that of its final J (numpy's SVD), as after the Python loop."""
    sc = Scenario(plant="manipulator", duration=0.05, x0=np.array([0.05, -0.02, 0.1, 0.0]))
    conds = []
    runs = []
    for how in (False, "wait"):
        view = prepare_view(sc)
        view.target = (0.01, -0.02)  # [m]
        runs.append(run_engine(sc, view=view, compiled=how,
                               c_hat0=np.array([[1.0, 2.0], [-3.0, 4.0]])))
        conds.append(view.last_cond)
        ref = float(np.linalg.cond(view.state().J))
        assert conds[-1] == pytest.approx(ref, rel=1e-9) and conds[-1] > 1.0 + 1e-3
    py, cc = runs
    assert cc.meta["loop"] == "compiled"
    np.testing.assert_allclose(py.c_hat[0], [[1.0, 2.0], [-3.0, 4.0]])
    _same(py, cc)
    assert conds[1] == conds[0]


class _Sink:
    def __init__(self) -> None:
        self.calls: list[dict[str, np.ndarray]] = []

    def log_columns(self, t: np.ndarray, x: np.ndarray, c_hat: np.ndarray, tau: np.ndarray,
                    V: np.ndarray, W: np.ndarray, a: np.ndarray, beta: np.ndarray,
                    **extras: Any) -> None:
        self.calls.append({"t": t.copy(), "x": x.copy(), **{k: np.array(v) for k, v in
                                                             extras.items()}})


def test_chunks_sink_and_streaming_alike() -> None:
    sc = Scenario(plant="manipulator", duration=0.6)
    sinks = [_Sink(), _Sink()]
    py = run_engine(sc, sink=sinks[0], chunk=97)
    cc = run_engine(sc, sink=sinks[1], chunk=97, compiled="wait")
    assert cc.meta["loop"] == "compiled"
    _same(py, cc)
    assert [len(c["t"]) for c in sinks[0].calls] == [len(c["t"]) for c in sinks[1].calls]
    assert len(sinks[0].calls) > 3
    for a, b in zip(*(s.calls for s in sinks), strict=True):
        assert a.keys() == b.keys() and {"chains", "ee"} <= a.keys()  # the mechanism, drawn
        for k in a:
            np.testing.assert_allclose(b[k], a[k], rtol=1e-9, atol=1e-15, err_msg=k)
    py, cc = _pair(sc, keep=False, log_every=7)
    assert cc.meta["samples"] == py.meta["samples"] == 601
    np.testing.assert_equal(tuple(cc.metrics()), tuple(py.metrics()))  # NaN == NaN here


def test_what_it_does_not_take_falls_back_with_a_note() -> None:
    from clfadapt.paper.constants import PAPER_N
    from clfadapt.paper.deltas import AdversarialDelta

    class Own(AdversarialDelta):  # a subclass may change the profile
        pass

    res = run_engine(Scenario(plant="manipulator", duration=0.05, delta=Own(PAPER_N.copy())),
                     compiled="wait")
    assert res.meta["loop"] == "python (compiled step does not take the delta profile Own yet)"
    res = run_engine(Scenario(plant="manipulator", duration=0.05))
    assert "loop" not in res.meta  # not asked


@pytest.mark.parametrize(("kw", "what"), [
    ({"composite": 0.01}, "the composite adaptation"),
    ({"effectiveness": (1.0, 0.0)}, "a health vector of 2 entries for 3 motors"),
    ({"disturbance": lambda: (0.0, 0.0)}, "the disturbance feedforward")])
def test_the_one_laws_other_terms_are_not_compiled(kw: dict, what: str) -> None:
    from clfadapt.taskspace.law import TaskSpaceLaw
    from clfadapt.taskspace.law_compiled import Unsupported, pack_law

    pack_law(TaskSpaceLaw(), 3)  # Proposition 1 is, and the feedforward form
    assert pack_law(TaskSpaceLaw(feedforward=True), 3)[49] == 1.0 != pack_law(TaskSpaceLaw(), 3)[49]
    with pytest.raises(Unsupported, match=what):
        pack_law(TaskSpaceLaw(**kw), 3)


def test_a_subclass_of_the_law_is_not_compiled() -> None:
    """A subclass may change the law (its __call__ and law_floats): the compiled step refuses
    it, and the run takes the Python step with the note."""
    from clfadapt.taskspace.law import TaskSpaceLaw
    from clfadapt.taskspace.law_compiled import Unsupported, pack_law

    class Tweaked(TaskSpaceLaw):
        pass

    with pytest.raises(Unsupported, match="the controller Tweaked"):
        pack_law(Tweaked(), 3)
    sc = Scenario(plant="manipulator", duration=0.02)
    res = run_engine(sc, controller=Tweaked(), compiled="wait")
    assert res.meta["loop"].startswith("python (compiled step does not take the controller "
                                       "Tweaked"), res.meta["loop"]


def test_not_built_yet_runs_python_and_builds_in_the_background(
        monkeypatch: pytest.MonkeyPatch) -> None:
    started = []
    monkeypatch.setattr(compiled, "_load", lambda: None)
    monkeypatch.setattr(compiled, "warm_up_in_background", lambda: (
        started.append(1), "the compiled step is being built for the next runs; log L")[1])
    res = run_engine(Scenario(plant="manipulator", duration=0.05), compiled=True)
    assert res.meta["loop"].startswith("python (the compiled step is being built")
    assert res.completed and started == [1]


def test_the_paper_command_runs_compiled() -> None:
    import io

    from clfadapt.run.runner import Outputs, run_case

    res, code = run_case(Scenario(plant="manipulator", duration=0.2), Outputs(),
                         stdout=io.StringIO(), stderr=io.StringIO())
    assert code == 0 and res.meta["loop"] == "compiled"


def test_cpython_hypot_bit_for_bit() -> None:
    from clfadapt.sim.compiled_kernel import _py_hypot

    rng = np.random.default_rng(7)
    a = rng.normal(size=4000) * np.exp(rng.uniform(-700.0, 700.0, 4000))
    b = a * rng.normal(size=4000) * np.exp(rng.uniform(-5.0, 5.0, 4000))
    edge = [0.0, -0.0, 5e-324, 2.2250738585072014e-308, 1e-310, 1.7976931348623157e308,
            math.inf, -math.inf, math.nan, 3.0, 4.0, 1e-300]
    pairs = [*zip(a.tolist(), b.tolist(), strict=True), *((x, y) for x in edge for y in edge)]
    bad = [(x, y) for x, y in pairs
           if not (_py_hypot(x, y) == math.hypot(x, y)
                   or (math.isnan(_py_hypot(x, y)) and math.isnan(math.hypot(x, y))))]
    assert bad == []


def test_sweep_batch_on_the_manipulator_equals_the_pool() -> None:
    from clfadapt.experiments import sweep, sweep_batch

    cfg = sweep.make_config("manipulator", duration=0.3)
    items = list(enumerate(sweep.case_seeds(11, 3)))
    ref = sweep.run_chunk(cfg, items)
    got = sweep_batch.run_batch_chunk(cfg, items)
    assert got == ref and len(got) == 3
    assert {r["status"] for r in ref} == {"completed"}


def _same_bits(py: Any, cc: Any) -> None:
    """The two runs are the same bits (x, Chat, tau, W, status and message)."""
    _same(py, cc)
    for name in ("x", "c_hat", "tau", "V", "a", "beta"):
        assert np.array_equal(getattr(cc, name), getattr(py, name)), name
    assert np.array_equal(cc.W, py.W, equal_nan=True)


@pytest.mark.parametrize("ref", ["circle:0.02,1", "lissajous:0.02,0.015,1,2",
                                 "minjerk:0.03,-0.02,0.5"])
def test_tracking_runs_alike(ref: str) -> None:
    sc = Scenario(plant="manipulator", duration=1.0, reference=ref,
                  x0=np.array([0.004, -0.003, 0.0, 0.0]))
    py, cc = _pair(sc, chunk=293)  # several chunks: the reference is filled chunk by chunk
    assert py.status == "completed" and py.meta["reference"] == ref
    _same_bits(py, cc)
    x_ref = cc.extras["x_ref"]
    assert np.max(np.abs(x_ref[:, :2])) > 0.01  # it moved: the error is not the state
    assert not np.allclose(cc.x[:, :2] + x_ref[:, :2], cc.x[:, :2], atol=1e-3)
    assert np.max(np.abs(cc.x[:, :2])) < 8e-3  # and it followed (x0's error is 5 mm)


def _random_reference(rng: np.random.Generator) -> str:
    kind = rng.integers(3)
    if kind == 0:
        return f"circle:{rng.uniform(0.005, 0.03):.4f},{rng.uniform(0.3, 2.0):.3f}"
    if kind == 1:
        a = rng.uniform(0.005, 0.025, 2)
        f = rng.uniform(0.3, 2.0, 2)
        return f"lissajous:{a[0]:.4f},{a[1]:.4f},{f[0]:.3f},{f[1]:.3f}"
    d = rng.uniform(-0.03, 0.03, 2)
    return f"minjerk:{d[0]:.4f},{d[1]:.4f},{rng.uniform(0.2, 0.8):.3f}"


def test_ten_random_tracking_cases() -> None:
    """Random C, delta, x0, Gamma, law, robust term, bound, friction, boundary layer and NaN
    fault (as the regulation cases) with a random reference: the same bits."""
    rng = np.random.default_rng(4242)
    shapes = set()
    for _ in range(10):
        ref = _random_reference(rng)
        sc = Scenario(**{**_random_case(rng).__dict__, "reference": ref, "duration": 0.5})
        py, cc = _pair(sc)
        _same_bits(py, cc)
        shapes.add(ref.split(":")[0])
    assert shapes == {"circle", "lissajous", "minjerk"}


def test_a_tracking_run_it_does_not_take_falls_back_with_a_note(monkeypatch) -> None:
    from clfadapt.sim.references import Circle

    class Other(Circle):  # a path kind the kernel's governor does not port
        pass

    monkeypatch.setattr(Scenario, "reference_profile", lambda self: Other(0.02, 1.0))
    res = run_engine(Scenario(plant="manipulator", duration=0.05, reference="circle:0.02,1",
                              torque_limit=0.3, governor=True), compiled="wait")
    assert res.meta["loop"] == ("python (compiled step does not take a governed reference "
                                "on the path Other (--governor) yet)")
    assert res.completed


def test_a_plain_reference_is_not_compiled() -> None:
    """A Reference without the acceleration (not a Trajectory): the Python loop, with why."""
    from clfadapt.sim.stages import HiddenForce, Reference, Stages

    class Still(Reference):
        def at(self, t: float) -> tuple[float, float, float, float]:
            return 0.0, 0.0, 0.0, 0.0

    sc = Scenario(plant="manipulator", duration=0.02)
    stages = Stages(plant=HiddenForce(sc.c_true(), sc.delta_profile(), math.inf),
                    reference=Still())
    res = run_engine(sc, stages=stages, compiled="wait")
    assert res.meta["loop"] == ("python (compiled step does not take the reference Still "
                                "(a Trajectory is taken) yet)")


def test_the_tracking_command_runs_compiled_and_says_so() -> None:
    import io

    from clfadapt.run.runner import Outputs, run_case

    text = io.StringIO()
    res, code = run_case(Scenario(plant="manipulator", duration=0.2, reference="circle:0.02,1"),
                         Outputs(), stdout=text, stderr=io.StringIO())
    assert code == 0 and res.meta["loop"] == "compiled"
    rows = [line.split() for line in text.getvalue().splitlines()]
    assert ["loop", "compiled"] in [r[:2] for r in rows if r[:1] == ["loop"]], text.getvalue()


def test_sweep_batch_tracks_on_the_manipulator_as_the_pool() -> None:
    from clfadapt.experiments import sweep, sweep_batch

    cfg = sweep.make_config("manipulator", duration=0.3, reference="circle:0.01,1")
    items = list(enumerate(sweep.case_seeds(5, 2)))
    ref = sweep.run_chunk(cfg, items)
    got = sweep_batch.run_batch_chunk(cfg, items)
    assert got == ref and len(got) == 2
    _, cc = sweep.simulate_case(*items[0], cfg, compiled="wait")
    assert cc is not None and cc.meta["loop"] == "compiled" and "reference" in cc.meta


def test_the_cache_key_follows_every_kernel_source(monkeypatch: pytest.MonkeyPatch) -> None:
    """A kernel built from other sources is never loaded: the key hashes each file the kernel
    is compiled from (the law, the detector, the governor, the hidden force, the peers, the
    detector's probe, the kernel, the ABI), and those
    are all of them; since the
    key is of the code imported (each module's SOURCE_SHA256, tests/test_kernel_cache.py),
    a change of any one module's digest changes it."""
    import importlib
    import importlib.util
    import os

    here = os.path.dirname(compiled.__file__)
    srcs = {os.path.normpath(os.path.join(here, rel)) for rel in compiled.KERNEL_SOURCES}
    names = ("sim.compiled_abi", "sim.compiled_kernel", "taskspace.law_compiled",
             "taskspace.detect_compiled", "sim.governor_compiled", "sim.hidden_compiled",
             "taskspace.peers_compiled", "taskspace.preload_compiled")
    mods = {importlib.util.find_spec(f"clfadapt.{m}").origin for m in names}
    assert srcs == {os.path.normpath(m) for m in mods}
    key = compiled._key()
    for name in names:
        mod = importlib.import_module(f"clfadapt.{name}")
        digest = mod.SOURCE_SHA256
        monkeypatch.setattr(mod, "SOURCE_SHA256", digest[::-1])  # another source
        assert compiled._key() != key, name
        monkeypatch.setattr(mod, "SOURCE_SHA256", digest)
        assert compiled._key() == key


def test_the_sweep_cli_takes_batch_with_a_reference_on_the_manipulator_only() -> None:
    from clfadapt.experiments import sweep_cli

    args, cfg = sweep_cli.parse_args(["--plant", "manipulator", "--batch", "--reference",
                                      "circle:0.01,1", "--n", "2"])
    assert args.batch and cfg.reference == "circle:0.01,1"
    with pytest.raises(sweep_cli.ArgError, match="ode plant's regulation loop"):
        sweep_cli.parse_args(["--plant", "ode", "--batch", "--reference", "circle:0.1,1"])


def test_the_feedforward_form_regulating_alike() -> None:
    """The feedforward form without a reference (x_d = 0: the law gets zeros) is compiled too,
    and differs from Proposition 1's run."""
    from clfadapt.taskspace.law import TaskSpaceLaw

    sc = Scenario(plant="manipulator", duration=0.3, x0=np.array([0.03, -0.02, 0.05, 0.0]))
    gamma = sc.adaptation_gain()
    py, cc = _pair(sc, controller=TaskSpaceLaw(feedforward=True, gamma=gamma))
    _same_bits(py, cc)
    _, prop1 = _pair(sc, controller=TaskSpaceLaw(gamma=gamma))
    assert not np.array_equal(cc.tau, prop1.tau)


# == issue 25: the actuator stage (MotorStage: faults, the torque limit) and the anti-windup ==

def _same_stage(py: Any, cc: Any) -> None:
    """The same bits, and the actuator stage left alike: its commands, the health, the
    over-limit figures and the events the run layer reads from it."""
    _same_bits(py, cc)
    assert set(cc.extras) == set(py.extras)
    for name in ("tau_cmd", "health", "health_believed", "x_meas"):
        if name in py.extras:
            assert np.array_equal(cc.extras[name], py.extras[name]), name
    for key in ("faults", "torque_limit", "anti_windup", "commanded_over_limit", "over_after",
                "infeasible", "fault_events"):
        assert repr(cc.meta.get(key)) == repr(py.meta.get(key)), key  # exact, nan too


def _over(res: Any, B: float) -> np.ndarray:
    """Per sample, whether the command asked some motor beyond B  # (N,) bool."""
    return np.any(np.abs(res.extras["tau_cmd"]) > B, axis=1)


@pytest.mark.parametrize("ref", [None, "circle:0.03,0.5"])
@pytest.mark.parametrize("B", [0.05, 0.2, 0.4])
def test_the_torque_limit_and_the_anti_windup_alike(B: float, ref: str | None) -> None:
    """--torque-limit B: the stage clips the command to [-B, B] and the law's anti-windup
    holds Chat on every sample whose command asks a motor beyond B (law.py, "Anti-windup"):
    the same bits as the Python loop, and the theory's promises on the compiled run."""
    sc = Scenario(plant="manipulator", duration=1.0, torque_limit=B, reference=ref,
                  x0=None if ref is None else np.array([0.004, -0.003, 0.0, 0.0]))
    py, cc = _pair(sc, chunk=293)
    _same_stage(py, cc)
    assert np.max(np.abs(cc.tau)) <= B  # delivered within the limit
    over = _over(cc, B)
    assert cc.meta["commanded_over_limit"] == pytest.approx(np.mean(over))
    dc = np.diff(cc.c_hat.reshape(cc.t.size, 4), axis=0)
    assert np.all(dc[over[:-1]] == 0.0)  # Chat' = 0 where the limit binds
    assert np.any(dc[~over[:-1]] != 0.0) or not np.any(~over[:-1])
    if B < 0.1:
        assert np.all(over)  # the limit binds throughout: Chat never moves


def test_the_anti_windup_and_the_limit_switch_something() -> None:
    """Where the limit binds on some samples: the anti-windup changes Chat, the limit the
    torques (so the cases above test each on and off)."""
    base = Scenario(plant="manipulator", duration=1.0, torque_limit=0.2)
    py, cc = _pair(base)
    _same_stage(py, cc)
    assert 0.0 < cc.meta["commanded_over_limit"] < 1.0
    off_py, off = _pair(Scenario(**{**base.__dict__, "anti_windup": False}))
    _same_stage(off_py, off)
    assert not np.array_equal(off.c_hat, cc.c_hat)
    free = run_engine(Scenario(**{**base.__dict__, "torque_limit": None}), compiled="wait")
    assert not np.array_equal(free.tau, cc.tau)


def test_the_anti_windup_is_packed() -> None:
    from clfadapt.taskspace.law import TaskSpaceLaw
    from clfadapt.taskspace.law_compiled import LP_AW, pack_law

    assert pack_law(TaskSpaceLaw(anti_windup=0.7), 3)[LP_AW] == 0.7
    assert pack_law(TaskSpaceLaw(), 3)[LP_AW] == 0.0


@pytest.mark.parametrize("ref", [None, "circle:0.03,0.5"])
@pytest.mark.parametrize("B", [None, 0.3])
@pytest.mark.parametrize("fault", ["motor1:off@0.2", "motor2:stuck@0.2", "motor3:gain=0.4@0.2"])
def test_motor_faults_not_told_alike(fault: str, B: float | None, ref: str | None) -> None:
    """--fault with --fault-mode none (the law not told): the motor delivers 0, its torque of
    the step before T, or G times the command, from the first sample t_i >= T on."""
    sc = Scenario(plant="manipulator", duration=0.6, faults=(fault,), torque_limit=B,
                  reference=ref, x0=None if ref is None else np.array([0.004, -0.003, 0, 0]))
    py, cc = _pair(sc, chunk=293)
    _same_stage(py, cc)
    j, i0 = int(fault[5]) - 1, 200
    cmd, tau = cc.extras["tau_cmd"], cc.tau
    assert np.array_equal(tau[:i0], cmd[:i0] if B is None else np.clip(cmd[:i0], -B, B))
    if "off" in fault:
        assert np.all(tau[i0:, j] == 0.0)
    elif "stuck" in fault:
        assert np.all(tau[i0:, j] == tau[i0 - 1, j]) and tau[i0 - 1, j] != 0.0
    else:
        want = 0.4 * cmd[i0:, j]
        assert np.array_equal(tau[i0:, j], want if B is None else np.clip(want, -B, B))
    healthy = run_engine(Scenario(**{**sc.__dict__, "faults": ()}), compiled="wait")
    assert np.array_equal(healthy.tau[:i0], tau[:i0]) and not np.array_equal(healthy.tau, tau)


def test_faults_at_the_start_past_the_end_and_several_alike() -> None:
    for faults in (("motor2:stuck@0",), ("motor1:off@5",),
                   ("motor3:gain=0.3@0.1", "motor1:stuck@0.25")):
        py, cc = _pair(Scenario(plant="manipulator", duration=0.4, faults=faults,
                                torque_limit=0.3))
        _same_stage(py, cc)
    assert np.all(cc.tau[100:, 2] == np.clip(0.3 * cc.extras["tau_cmd"][100:, 2], -0.3, 0.3))


def test_the_stage_streamed_and_logged_every_nth_alike() -> None:
    """keep=False and log_every: the stage keeps every N-th command, as in the Python loop."""
    sc = Scenario(plant="manipulator", duration=0.5, faults=("motor2:stuck@0.2",),
                  torque_limit=0.2)
    py, cc = _pair(sc, chunk=97, log_every=7, keep=False)
    _same_stage(py, cc)
    py, cc = _pair(sc, chunk=97, log_every=7)
    _same_stage(py, cc)
    assert cc.extras["tau_cmd"].shape[0] == cc.t.size > 50
    assert not np.array_equal(cc.extras["tau_cmd"][1], cc.extras["tau_cmd"][2])


def test_stops_with_the_stage_alike() -> None:
    """A NaN force (MuJoCo's reset) and a divergence under a limit and a fault: the same
    stop, and the stage holds the commands up to it."""
    py, cc = _pair(Scenario(plant="manipulator", duration=0.5, fault_nan_at=0.2,
                            torque_limit=0.3, faults=("motor1:gain=0.5@0.1",)))
    assert py.status == "diverged" and py.t[-1] < 0.25
    _same_stage(py, cc)
    py, cc = _pair(Scenario(plant="manipulator", duration=1.0, torque_limit=0.3,
                            faults=("motor2:off@0.01",),
                            x0=np.array([0.05, -0.02, 0.0, 0.0])), limit=0.055)
    assert py.status == "diverged" and "state diverged" in py.message
    _same_stage(py, cc)


def test_ten_random_cases_with_limits_and_faults() -> None:
    """The regulation and tracking cases' random features with a random limit (or none), a
    random fault of each kind at a random time (or none), the anti-windup on or off."""
    rng = np.random.default_rng(2525)
    kinds = set()
    for n in range(10):
        base = _random_case(rng)
        B = None if rng.uniform() < 0.25 else float(rng.uniform(0.05, 0.8))
        kind = ["off", "stuck", "gain=0.5", None][n % 4]
        faults = () if kind is None else (
            f"motor{rng.integers(1, 4)}:{kind}@{rng.uniform(0.0, 0.3):.3f}",)
        change: dict[str, Any] = {"torque_limit": B, "faults": faults,
                                  "anti_windup": bool(rng.uniform() < 0.8),
                                  "fault_nan_at": None}
        if n % 2:
            change.update(reference=_random_reference(rng), duration=0.5)
        sc = Scenario(**{**base.__dict__, **change})
        py, cc = _pair(sc)
        _same_stage(py, cc)
        kinds.add(kind)
    assert kinds == {"off", "stuck", "gain=0.5", None}


def test_an_unknown_actuator_stage_and_a_told_law_fall_back() -> None:
    from clfadapt.sim.stages import Actuator, HiddenForce, Stages

    class Halved(Actuator):
        def deliver(self, t: float, tau: list[float]) -> list[float]:
            return [0.5 * v for v in tau]

    sc = Scenario(plant="manipulator", duration=0.02)
    stages = Stages(plant=HiddenForce(sc.c_true(), sc.delta_profile(), math.inf),
                    actuator=Halved())
    res = run_engine(sc, stages=stages, compiled="wait")
    assert res.meta["loop"] == ("python (compiled step does not take the actuator stage "
                                "Halved yet)")


# == issue 25: --fault-mode known, the fault-aware supervisor and its health vector ===========

@pytest.mark.parametrize("ref", [None, "circle:0.03,0.5"])
@pytest.mark.parametrize("B", [None, 0.3])
@pytest.mark.parametrize("fault", ["motor1:off@0.2", "motor2:stuck@0.2", "motor3:gain=0.4@0.2"])
def test_fault_mode_known_alike(fault: str, B: float | None, ref: str | None) -> None:
    """The supervisor is told at T (Python's own _told, at the kernel's TOLD stop): the law
    with its health D and stuck torque s compiled, the same bits, events and beliefs; the law
    commands a dead or stuck motor nothing from T on (d_j = 0)."""
    sc = Scenario(plant="manipulator", duration=0.6, faults=(fault,), fault_mode="known",
                  torque_limit=B, reference=ref,
                  x0=None if ref is None else np.array([0.004, -0.003, 0, 0]))
    py, cc = _pair(sc, chunk=293)
    _same_stage(py, cc)
    told = [e for e in cc.meta["fault_events"] if e[1] == "told"]
    assert [(e[0], e[2]) for e in told] == [(0.2, int(fault[5]))]
    j, i0 = int(fault[5]) - 1, 200
    cmd = cc.extras["tau_cmd"]
    if "gain" not in fault:
        assert np.all(cmd[i0:, j] == 0.0) and np.any(cmd[:i0, j] != 0.0)
    assert cc.extras["health_believed"][i0, j] == (0.4 if "gain" in fault else 0.0)
    blind = run_engine(Scenario(**{**sc.__dict__, "fault_mode": "none"}), compiled="wait")
    assert np.array_equal(blind.tau[:i0], cc.tau[:i0]) and not np.array_equal(blind.tau, cc.tau)


def test_fault_mode_known_with_two_faults_and_one_at_the_start_alike() -> None:
    for faults in (("motor2:stuck@0",), ("motor3:gain=0.3@0.1", "motor1:stuck@0.25"),
                   ("motor1:off@0.3", "motor3:gain=0.5@0.3")):
        sc = Scenario(plant="manipulator", duration=0.5, faults=faults, fault_mode="known",
                      torque_limit=0.3)
        py, cc = _pair(sc)
        _same_stage(py, cc)
        assert len([e for e in cc.meta["fault_events"] if e[1] == "told"]) == len(faults)


def _low_warn(sc: Scenario, warn: float) -> Any:
    from clfadapt.run.scenarios import friction_model

    ctrl = sc.controller(friction=friction_model(sc, prepare_view(sc)))
    ctrl.cond_warn = warn
    return ctrl


def test_the_cond_warnings_alike_beyond_one_buffer() -> None:
    """cond(D J) crosses a low warning level (3; it spans 1.3-4.4 along the path) about twice
    a second along a Lissajous figure with motor 1 off: more events than the kernel's buffer
    holds (its FLUSH returns), the same events."""
    from clfadapt.sim.compiled_abi import EV_CAP

    sc = Scenario(plant="manipulator", duration=18.0, faults=("motor1:off@0",),
                  fault_mode="known", reference="lissajous:0.05,0.03,1,2")
    py = run_engine(sc, controller=_low_warn(sc, 3.0))
    cc = run_engine(sc, controller=_low_warn(sc, 3.0), compiled="wait")
    assert cc.meta["loop"] == "compiled"
    _same_stage(py, cc)
    kinds = [e[1] for e in cc.meta["fault_events"]]
    assert kinds.count("cond-warning") + kinds.count("cond-clear") > EV_CAP
    assert "cond-warning" not in [e[1] for e in run_engine(sc, compiled="wait")
                                  .meta["fault_events"]]  # the shipped level: none here


def test_a_fixed_health_law_alike() -> None:
    """The one law with a health vector and a stuck torque set from the start (no
    supervisor): both forms, the same bits; and the health changes the run."""
    from clfadapt.taskspace.law import TaskSpaceLaw

    sc = Scenario(plant="manipulator", duration=0.4, x0=np.array([0.03, -0.02, 0.05, 0.0]))
    gamma = sc.adaptation_gain()
    runs = []
    for ff in (False, True):
        for health in ({}, {"effectiveness": (1.0, 0.0, 0.7)},
                       {"effectiveness": (0.0, 1.0, 1.0), "stuck": (0.05, 0.0, 0.0)},
                       {"stuck": (0.0, -0.03, 0.0)}):
            py, cc = _pair(sc, controller=TaskSpaceLaw(feedforward=ff, gamma=gamma, **health))
            _same_bits(py, cc)
            runs.append(cc.tau)
    assert all(not np.array_equal(runs[0], r) for r in runs[1:4])


def test_the_detector_runs_compiled_with_its_identification() -> None:
    """The detector (issue 25: tests/test_compiled_detect.py): compiled, the same bits and
    the same isolation; identifying C through the estimator too."""
    sc = Scenario(plant="manipulator", duration=0.05, faults=("motor1:off@0.02",),
                  fault_mode="detect")
    py, cc = run_engine(sc), run_engine(sc, compiled="wait")
    assert cc.meta["loop"] == "compiled"
    assert np.array_equal(cc.tau, py.tau) and np.array_equal(cc.x, py.x)
    assert cc.meta["detections"] == py.meta["detections"] == [(0.031, 1)]
    sc = Scenario(**{**sc.__dict__, "encoder": 65536, "estimator": "kalman"})
    py, cc = run_engine(sc), run_engine(sc, compiled="wait")
    assert cc.meta["loop"] == "compiled"
    assert np.array_equal(cc.tau, py.tau) and np.array_equal(cc.x, py.x)
    assert cc.meta["detector_ident_emptied"] == py.meta["detector_ident_emptied"]


def test_ten_random_cases_told_of_their_faults() -> None:
    rng = np.random.default_rng(2526)
    for n in range(10):
        base = _random_case(rng)
        kind = ["off", "stuck", "gain=0.5"][n % 3]
        change: dict[str, Any] = {
            "torque_limit": None if rng.uniform() < 0.3 else float(rng.uniform(0.1, 0.8)),
            "faults": (f"motor{rng.integers(1, 4)}:{kind}@{rng.uniform(0.0, 0.3):.3f}",),
            "fault_mode": "known", "fault_nan_at": None, "law": "prop1",
            "torque_bound": None if rng.uniform() < 0.5 else float(rng.uniform(0.2, 2.0))}
        if n % 2:
            change.update(reference=_random_reference(rng), duration=0.5)
        py, cc = _pair(Scenario(**{**base.__dict__, **change}))
        _same_stage(py, cc)


# == issue 25: the sensors' Gaussian noise (the Python sensor's own stream) ==================

@pytest.mark.parametrize("ref", [None, "circle:0.03,0.5"])
def test_gaussian_noise_alike(ref: str | None) -> None:
    """--noise P,V: the law sees x + n with the sensor's own rows (drawn in its blocks of
    4096, here across three of them and chunks of 293), the same bits and x_meas; the noise
    is what the stage says (x_meas - x is its stream) and changes the run."""
    from clfadapt.sim.sensors import GaussianNoise

    sc = Scenario(plant="manipulator", duration=10.0 if ref is None else 1.0,
                  noise=(1e-4, 1e-2), seed=7, reference=ref,
                  x0=None if ref is None else np.array([0.004, -0.003, 0.0, 0.0]))
    py, cc = _pair(sc, chunk=293)
    _same_stage(py, cc)
    seen = cc.extras["x_meas"]
    truth = cc.x if ref is None else cc.x + cc.extras["x_ref"]
    stream = GaussianNoise(1e-4, 1e-2, seed=7)
    want = np.array([stream.measure(0.0, 0.0, 0.0, 0.0, 0.0) for _ in range(cc.t.size)])
    np.testing.assert_allclose(seen - truth, want, rtol=0, atol=1e-15)
    exact = run_engine(Scenario(**{**sc.__dict__, "noise": None}), compiled="wait")
    assert not np.array_equal(exact.tau, cc.tau)


def test_gaussian_noise_with_faults_told_and_a_limit_alike() -> None:
    for seed, faults in ((1, ("motor2:stuck@0.3",)), (2, ("motor1:off@0.2",))):
        sc = Scenario(plant="manipulator", duration=0.6, noise=(1e-5, 1e-3), seed=seed,
                      faults=faults, fault_mode="known", torque_limit=0.3)
        py, cc = _pair(sc, chunk=101)
        _same_stage(py, cc)


def test_gaussian_noise_stops_alike() -> None:
    py, cc = _pair(Scenario(plant="manipulator", duration=0.5, noise=(1e-4, 1e-3),
                            fault_nan_at=0.2))
    assert py.status == "diverged"
    _same_stage(py, cc)


# == issue 25: the encoders (quantised joints, least-squares kinematics, the filter) ========
# with the smooth nominal friction (--quantized-friction off): the encoder's quantized
# friction (clfadapt.taskspace.quantized, on by default with --encoder) is not compiled yet,
# and such a run falls back by name (the last test of this block)

@pytest.mark.parametrize(("cpr", "tau"), [(512, 0.05), (4096, 0.05), (65536, 0.02)])
def test_encoders_alike(cpr: int, tau: float) -> None:
    """--encoder CPR: the joints rounded to a count (ties to even, as round()), the
    Gauss-Newton forward kinematics warm-started from the last estimate (cos, sin and
    CPython's hypot), the dirty derivative: the same bits and x_meas, and the sensor left
    as its own measure calls leave it."""
    from clfadapt.run import imperfections
    from clfadapt.sim.sensors import EncoderSensor
    from clfadapt.sim.stages import HiddenForce

    sc = Scenario(plant="manipulator", duration=2.0, encoder=cpr, encoder_tau=tau,
                  quantized_friction=False)
    py, cc = _pair(sc, chunk=293)
    _same_stage(py, cc)
    seen = cc.extras["x_meas"]
    assert not np.array_equal(seen[:, :2], cc.x[:, :2])  # quantised
    h = sc.dt  # the filter's recursion on the measured positions (the theory, to rounding)
    v = np.zeros((seen.shape[0], 2))
    for i in range(1, v.shape[0]):
        v[i] = v[i - 1] + h / (tau + h) * ((seen[i, :2] - seen[i - 1, :2]) / h - v[i - 1])
    np.testing.assert_allclose(seen[:, 2:], v, rtol=1e-9, atol=1e-12)
    left = []
    for how in (False, "wait"):  # the sensor object after each loop
        view = prepare_view(sc)
        sensor, stages, _ = imperfections.engine_stages(
            sc, view, HiddenForce(sc.c_true(), sc.delta_profile(), math.inf))
        assert type(sensor) is EncoderSensor
        res = run_engine(sc, view=view, stages=stages, compiled=how)
        assert res.meta.get("loop", "python") == ("compiled" if how else "python")
        left.append((sensor._p, sensor._t, sensor._v))
    assert left[0] == left[1] and left[0][0] is not None


def test_encoders_with_a_reference_faults_told_and_a_limit_alike() -> None:
    for kw in ({"reference": "circle:0.03,0.5", "torque_limit": 0.4},
               {"faults": ("motor2:stuck@0.3",), "fault_mode": "known", "torque_limit": 0.3},
               {"faults": ("motor1:off@0.2",), "reference": "lissajous:0.02,0.015,1,2"}):
        sc = Scenario(plant="manipulator", duration=0.8, encoder=4096,
                      x0=np.array([0.004, -0.003, 0.0, 0.0]), quantized_friction=False, **kw)
        py, cc = _pair(sc, chunk=157)
        _same_stage(py, cc)


def test_encoders_unfiltered_runaway_alike() -> None:
    """tau = 0 (the raw difference of one-count steps): the run diverges, at the same
    sample with the same message."""
    py, cc = _pair(Scenario(plant="manipulator", duration=1.0, encoder=4096, encoder_tau=0.0,
                            quantized_friction=False))
    assert py.status == "diverged"
    _same_stage(py, cc)


def test_the_encoders_quantized_friction_runs_compiled() -> None:
    """On by default with --encoder (tests/test_compiled_estimator.py compares it)."""
    py, cc = _pair(Scenario(plant="manipulator", duration=0.3, encoder=4096))
    _same_bits(py, cc)


def test_round_half_even_as_python() -> None:
    """The kernel's rounding (its Python source, run here) against round() on ties and
    random values."""
    import types

    from clfadapt.sim import compiled_kernel as ck

    f = types.FunctionType(ck._round_even.py_func.__code__, {"float": float, "int": int})
    rng = np.random.default_rng(5)
    xs = [*(k + 0.5 for k in range(-6, 6)), -0.0, 0.0, 0.49999999999999994, -2.5, 1e6 + 0.5,
          *rng.uniform(-5e4, 5e4, 2000).tolist()]
    for x in xs:
        assert f(x) == float(round(x)), x
