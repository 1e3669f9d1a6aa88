"""The fast paths of the loops give the same bits as the plain formulation.

``simulate_engine`` evaluates a :class:`TaskSpaceController` through its float core
(``law_floats``), computes the hidden force on floats, writes it, the loop residual, chain
points and
EE positions from raw engine arrays, and records one struct row per sample. Any other
controller, or a view subclass that overrides what the fast path replicates, takes the generic
path (``controller(st, c_hat)``, ``view.apply_task_force``, ``view.loop_residual()``, ...). The
two must agree exactly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from independent import GeneralLaw, numpy_law

from clfadapt.paper.constants import PAPER_N, PAPER_X0
from clfadapt.paper.deltas import AdversarialDelta, SinusoidDelta
from clfadapt.paper.ode_plant import PaperODEPlant
from clfadapt.robots.base import TaskSpaceView
from clfadapt.robots.planar_pm import ManipulatorView
from clfadapt.run.scenarios import Scenario, W_function, default_x0, make_view
from clfadapt.sim.buffers import Buffers
from clfadapt.sim.engine_loop import simulate_engine
from clfadapt.sim.ode_loop import simulate_ode
from clfadapt.taskspace.controller import TaskSpaceController
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState

FIELDS = ("t", "x", "tau", "c_hat", "V", "W", "a", "beta", "saturated")


class Capture:
    """A sink that keeps copies of everything it is given."""

    def __init__(self) -> None:
        self.calls: list[tuple[list[np.ndarray], dict[str, np.ndarray]]] = []

    def log_columns(self, *args: Any, **kwargs: Any) -> None:
        self.calls.append(([np.array(a) for a in args],
                           {k: np.array(v) for k, v in kwargs.items()}))

    def joined(self, j: int | str) -> np.ndarray:
        if isinstance(j, int):
            return np.concatenate([c[0][j] for c in self.calls])
        return np.concatenate([c[1][j] for c in self.calls])


class SlowManipulatorView(ManipulatorView):
    """Overrides (with the same code) everything simulate_engine replicates on raw arrays."""

    def loop_residual(self) -> float:
        return super().loop_residual()

    def chain_points(self) -> np.ndarray:
        return super().chain_points()

    def ee_position(self) -> np.ndarray:
        return super().ee_position()

    def apply_task_force(self, f: Any) -> None:
        super().apply_task_force(f)


def _unused(*args: Any, **kwargs: Any) -> Any:
    raise AssertionError("the fast path should not call this")


def _setup(plant: str, view_cls: type | None = None, **sc_kw: Any) -> dict[str, Any]:
    sc = Scenario(plant=plant, **sc_kw)
    view = make_view(plant)
    if view_cls is not None:
        view = view_cls(view.model, view.data)
    friction = None
    if plant == "manipulator":
        fp = view.friction_params()
        friction = FrictionModel(fp.coulomb, fp.viscous, sc.v_eps)
    ctrl = sc.controller(friction=friction)
    C = sc.c_true()
    return dict(view=view, ctrl=ctrl, C=C, delta=sc.delta_profile(), x0=default_x0(plant),
                duration=sc.duration, dt=sc.dt, W_fn=W_function(ctrl, C))


def _run(s: dict[str, Any], controller: Any = None, **kw: Any) -> Any:
    ctrl = s["ctrl"] if controller is None else controller
    return simulate_engine(s["view"], ctrl, s["C"], s["delta"], s["x0"], duration=s["duration"],
                           dt=s["dt"], W_fn=s["W_fn"], **kw)


class Shadow:
    """Calls the controller, and beside it the independent numpy law on the same input; keeps
    the largest gap (a plain callable: the loops take their generic path with it)."""

    def __init__(self, ctrl: TaskSpaceController) -> None:
        self.ctrl, self.calls, self.gap, self.sat_diff = ctrl, 0, 0.0, 0

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray) -> Any:
        out = TaskSpaceController.__call__(self.ctrl, st, c_hat)
        ref = numpy_law(self.ctrl, st, c_hat)
        self.calls += 1
        for got, want in zip(out[:5], ref[:5], strict=True):
            want = np.asarray(want)
            gap = np.max(np.abs(np.asarray(got) - want) / (1e-3 + np.abs(want)))
            self.gap = max(self.gap, float(gap))
        self.sat_diff += out.saturated != ref.saturated
        return out

    def check(self) -> None:
        assert self.calls > 0 and self.gap < 1e-9 and self.sat_diff == 0, (self.gap,
                                                                            self.sat_diff)


def _assert_close(a: Any, b: Any, rtol: float = 1e-9, atol: float = 1e-11) -> None:
    """The same run up to round-off: an independent reference gives other last bits."""
    assert (a.status, a.message) == (b.status, b.message)
    for f in FIELDS:
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=rtol, atol=atol,
                                   err_msg=f)
    assert a.extras.keys() == b.extras.keys()
    for k in a.extras:
        np.testing.assert_allclose(a.extras[k], b.extras[k], rtol=rtol, atol=atol, err_msg=k)


def _assert_same(a: Any, b: Any) -> None:
    assert (a.status, a.message) == (b.status, b.message)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
        assert getattr(a, f).dtype == getattr(b, f).dtype
    assert a.extras.keys() == b.extras.keys()
    for k in a.extras:
        np.testing.assert_array_equal(a.extras[k], b.extras[k], err_msg=k)


@pytest.mark.parametrize(
    ("plant", "kw"),
    [
        ("manipulator", {}),
        ("manipulator", {"delta": "sin", "law": "paper-B"}),
        ("manipulator", {"delta": "adversarial", "robust": "paper"}),
        ("manipulator", {"robust": "none", "torque_bound": 0.05}),
        ("mujoco", {"delta": "0.3,-0.5"}),
        ("mujoco", {"case": "C2", "delta": "sin", "torque_bound": 5.0}),
        ("mujoco", {"delta": "adversarial", "fault_nan_at": 0.5}),
    ],
)
def test_float_core_equals_the_controller_call(
    plant: str, kw: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """TaskSpaceController through law_floats vs the same controller behind a plain callable
    (the same bits); along that run, every output is checked against the law written out
    again in numpy (tests/independent.py), which does not run the kernel at all."""
    fault = kw.pop("fault_nan_at", None)
    s = _setup(plant, duration=1.0, **kw)
    ctrl = s["ctrl"]
    shadow = Shadow(ctrl)
    slow = _run(s, shadow, fault_nan_at=fault)
    monkeypatch.setattr(TaskSpaceController, "__call__", _unused)  # the fast path skips it
    fast = _run(s, fault_nan_at=fault)
    _assert_same(fast, slow)
    assert shadow.calls == fast.t.size
    shadow.check()
    if fault is None:
        assert fast.completed, fast.message
    else:
        assert fast.status == "diverged"


def test_raw_geometry_equals_the_view_methods(monkeypatch: pytest.MonkeyPatch) -> None:
    """Residual, chain points, EE and the task force from raw arrays vs the view's methods."""
    fast_sink, slow_sink = Capture(), Capture()
    slow = _run(_setup("manipulator", SlowManipulatorView, duration=1.5, delta="sin"),
                sink=slow_sink, chunk=331)  # chunks end on mechanism samples (330, ...)
    s = _setup("manipulator", duration=1.5, delta="sin")
    for cls, name in ((ManipulatorView, "loop_residual"), (ManipulatorView, "chain_points"),
                      (TaskSpaceView, "ee_position"), (TaskSpaceView, "apply_task_force")):
        monkeypatch.setattr(cls, name, _unused)  # the fast path skips them
    fast = _run(s, sink=fast_sink, chunk=331)
    # the residual is computed for all samples at once (numpy may round the last bit of
    # |tip - EE| differently from np.linalg.norm's dot product)
    np.testing.assert_allclose(fast.extras.pop("loop_residual"),
                               slow.extras.pop("loop_residual"), rtol=1e-14, atol=0.0)
    _assert_same(fast, slow)
    assert np.any(fast.extras["chains"][::10] != 0.0)
    assert len(fast_sink.calls) == len(slow_sink.calls) == 5  # 331 x 4 + 177
    for key in ("chains", "ee"):
        np.testing.assert_array_equal(fast_sink.joined(key), slow_sink.joined(key))
        # every mechanism sample the sink gets is filled, also the last of a chunk
        assert np.all(np.any(fast_sink.joined(key)[::10] != 0.0, axis=tuple(
            range(1, fast_sink.joined(key).ndim))))
    for j in range(8):
        np.testing.assert_array_equal(fast_sink.joined(j), slow_sink.joined(j))


def test_law_matches_call_and_W_matches_numpy(rng: np.random.Generator) -> None:
    """law_floats against the law written out in numpy (tests/independent.py: M != I, a 3x2
    J, a random bias, friction, each robust term, paper-B, a torque bound), and __call__
    against law_floats bit for bit (the FloatKernel promise)."""
    fr = FrictionModel(np.array([0.05, 0.02, 0.0]), np.array([0.01, 0.0, 0.03]), 1e-2)
    ctrls = [TaskSpaceController(gamma=np.array([[2.0, 0.5], [0.5, 1.0]]), friction=fr),
             TaskSpaceController(robust="paper"),
             TaskSpaceController(robust="none", torque_bound=3.0, friction=fr),
             TaskSpaceController(law="paper-B", torque_bound=[1.0, 2.0, 0.5])]
    n_saturated = 0
    C = np.array([[1.0, 2.0], [3.0, 4.0]])
    for ctrl in ctrls:
        for _ in range(200):
            x = rng.normal(size=4)
            A = rng.normal(size=(2, 2))
            st = TaskSpaceState(x[:2], x[2:], A @ A.T + np.eye(2), rng.normal(size=(3, 2)),
                                rng.normal(size=2))
            c_hat = rng.normal(size=(2, 2))
            out = ctrl(st, c_hat)
            tau, d11, d12, d21, d22, V, a, beta, sat = ctrl.law_floats(
                *x.tolist(), st.M.tolist(), st.J.tolist(), st.bias.tolist(),
                *c_hat.reshape(-1).tolist())
            ref = numpy_law(ctrl, st, c_hat)
            np.testing.assert_allclose(tau, ref.tau, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose([[d11, d12], [d21, d22]], ref.c_hat_dot, rtol=1e-12,
                                       atol=1e-14)
            assert V == pytest.approx(ref.V, rel=1e-12, abs=1e-14)
            assert a == pytest.approx(ref.a, rel=1e-10, abs=1e-12)
            assert beta == pytest.approx(ref.beta, rel=1e-12, abs=1e-14)
            assert sat == ref.saturated
            n_saturated += sat
            assert out.tau.tolist() == tau
            assert out.c_hat_dot.tolist() == [[d11, d12], [d21, d22]]
            r1, r2 = -ctrl.gamma_matrix @ np.linalg.solve(st.M, 2.0 * (ctrl.P[2:] @ x))
            np.testing.assert_allclose([[d11, d12], [d21, d22]], np.outer([r1, r2], x[2:]),
                                       rtol=1e-12, atol=1e-14)
            assert (out.V, out.a, out.beta, out.saturated) == (V, a, beta, sat)
            E = c_hat - C
            ref = V + 0.5 * float(np.sum(E * (ctrl.gamma_inv @ E)))
            assert ctrl.W(V, c_hat, C) == pytest.approx(ref, rel=1e-14, abs=1e-14)
        # other shapes still take the numpy formula
        E = np.ones((2, 2, 1))
        assert ctrl.W(0.0, E, np.zeros((2, 2, 1))) == pytest.approx(
            0.5 * float(np.sum(E * (ctrl.gamma_inv @ E))))
    assert 50 < n_saturated < 350  # both branches of the bound were taken


def test_math_sin_equals_numpy_sin(rng: np.random.Generator) -> None:
    """The SinusoidDelta fast path relies on it (d(t) on floats)."""
    x = rng.uniform(-50.0, 50.0, 20_000)
    assert np.array_equal(np.sin(x), np.array([math.sin(v) for v in x.tolist()]))
    d = SinusoidDelta(PAPER_N.copy())
    for t in (0.0, 0.123, 7.5, 19.999):
        a1, a2 = d.amplitude.tolist()
        (o1, o2), (p1, p2) = d.omega.tolist(), d.phase.tolist()
        assert d(t, np.zeros(4), np.eye(2)).tolist() == [a1 * math.sin(o1 * t + p1),
                                                        a2 * math.sin(o2 * t + p2)]


@pytest.mark.parametrize("plant", ["mujoco", "manipulator"])
def test_divergence_limit_is_exact(plant: str) -> None:
    """The sum-of-squares test defers to divergence_message near the limit."""
    s = _setup(plant, duration=0.01)
    r0 = float(np.linalg.norm(s["x0"]))
    res = _run(s, limit=r0)  # |x0| == limit is not > limit: sample 0 is kept
    assert res.t.size >= 1 and "t = 0.0000 s" not in res.message
    res = _run(s, limit=math.nextafter(r0, 0.0))
    assert res.status == "diverged" and "t = 0.0000 s" in res.message
    assert res.t.size == 0


def test_generic_controller_outputs() -> None:
    """A controller returning a list tau works; a wrong shape stops with numpy's message."""
    s = _setup("mujoco", duration=0.2)
    ctrl = s["ctrl"]

    def as_list(st: TaskSpaceState, c: np.ndarray) -> Any:
        out = ctrl(st, c)
        return out._replace(tau=out.tau.tolist())

    _assert_same(_run(s, as_list), _run(s))

    def bad(st: TaskSpaceState, c: np.ndarray) -> Any:
        out = ctrl(st, c)
        return out._replace(tau=np.zeros(3))

    res = _run(s, bad)
    assert res.status == "error"
    assert "could not broadcast input array from shape (3,) into shape (2,)" in res.message
    assert res.t.size == 0


def test_buffers_writer_equals_record() -> None:
    sink_a, sink_b = Capture(), Capture()
    n, k = 22, 3
    a = Buffers(n, k, np.eye(2), sink_a, 5)
    b = Buffers(n, k, np.eye(2), sink_b, 5)
    pack, mem, row = b.writer()
    due = b.commit(0)
    rng = np.random.default_rng(3)
    for i in range(n):
        x, c, tau = rng.normal(size=4), rng.normal(size=(2, 2)), rng.normal(size=k)
        V, W, aa, beta, sat = *rng.normal(size=4).tolist(), bool(i % 3)
        a.record(i, i * 0.1, x, c, _Out(tau, V, aa, beta, sat), W)
        pack(mem, i * row, i * 0.1, *x.tolist(), *c.reshape(-1).tolist(), *tau.tolist(), V, W,
             aa, beta, 1.0 if sat else 0.0)
        if i == due:
            due = b.commit(i + 1)
    b.commit(n)
    a.flush()
    b.flush()
    ra, rb = a.result("completed", "", {}), b.result("completed", "", {})
    _assert_same(ra, rb)
    assert [len(c[0][0]) for c in sink_a.calls] == [len(c[0][0]) for c in sink_b.calls] == [
        5, 5, 5, 7]  # the tail of 2 < 5 / 2 rows goes with the last chunk


class _Out:
    def __init__(self, tau: np.ndarray, V: float, a: float, beta: float, sat: bool) -> None:
        self.tau, self.V, self.a, self.beta, self.saturated = tau, V, a, beta, sat


@pytest.mark.parametrize(
    ("delta", "kw", "ode_kw"),
    [
        ("adversarial", {}, {"error_estimate": True}),
        ("sin", {"law": "paper-B", "torque_bound": 5.0}, {"error_estimate": True, "guard": 1e-3}),
        ("0.3,-0.5", {"robust": "paper", "gamma": 2.0}, {"chunk": 77}),
        ("0,0", {}, {"fault": 0.5}),
        ("0,0", {"robust": "none"}, {"limit": 5.5}),
    ],
)
def test_ode_float_path_equals_the_controller_call(
    delta: str, kw: dict[str, Any], ode_kw: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    from clfadapt.run.scenarios import NaNFault, parse_delta

    sc = Scenario(delta=delta, **kw)
    C = sc.c_true()
    plant: Any = PaperODEPlant(C=C, delta=parse_delta(delta))
    fault = ode_kw.pop("fault", None)
    if fault is not None:
        plant = NaNFault(plant, fault)
    ctrl = sc.controller()
    W_fn = W_function(ctrl, C)
    sinks = Capture(), Capture()

    def go(c: Any, sink: Capture) -> Any:
        return simulate_ode(plant, c, PAPER_X0, C, duration=1.0, dt=1e-3, W_fn=W_fn, sink=sink,
                            **ode_kw)

    slow = go(lambda st, c: ctrl(st, c), sinks[1])
    # Theorem 1 in its general form (CLFAdaptiveController on paper_uncertain_system, M = I,
    # the paper's J): an independent reference for the whole run
    ref = go(GeneralLaw(ctrl, plant.state(PAPER_X0).J), Capture())
    monkeypatch.setattr(TaskSpaceController, "__call__", _unused)  # the fast path skips it
    fast = go(ctrl, sinks[0])
    _assert_same(fast, slow)
    _assert_close(fast, ref, atol=1e-10)
    assert len(sinks[0].calls) == len(sinks[1].calls) >= 1
    for j in range(8):
        np.testing.assert_array_equal(sinks[0].joined(j), sinks[1].joined(j))
    if "guard" in ode_kw:  # the half steps ran
        assert np.any(fast.extras["w_err"] > 0.0)


def test_ode_adversarial_runs_and_stops() -> None:
    """simulate_ode with the shared Buffers: W from the controller, a clean divergence stop."""
    C = np.array([[1.0, 2.0], [3.0, 4.0]])
    plant = PaperODEPlant(C=C, delta=AdversarialDelta(PAPER_N))
    ctrl = TaskSpaceController()
    res = simulate_ode(plant, ctrl, PAPER_X0, C, duration=1.0, dt=1e-3)
    assert res.completed and np.all(np.diff(res.W) < 1e-9)
    res = simulate_ode(plant, ctrl, PAPER_X0, C, duration=1.0, dt=1e-3, limit=1.0)
    assert res.status == "diverged" and res.t.size == 1


def test_float_kernel_is_the_bound_law_floats_or_none() -> None:
    """float_kernel: the controller's own bound law_floats; None where it offers none, opts
    out (law_floats = None) or has a law_floats that cannot be called."""
    from clfadapt.taskspace.kernel import float_kernel

    ctrl = TaskSpaceController()
    law = float_kernel(ctrl)
    assert law is not None and law.__self__ is ctrl
    assert law.__func__ is type(ctrl).law_floats

    class OptsOut(TaskSpaceController):
        law_floats = None

    class NotCallable:
        law_floats = 3.0

    assert [float_kernel(c) for c in (OptsOut(), NotCallable(), object())] == [None] * 3
