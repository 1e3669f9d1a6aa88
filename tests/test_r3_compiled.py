"""Issue 28, the compiled step: a per-motor torque bound with unequal entries, and which runs
it must hand back to the Python loop.

References:

- the bound's definition (scale tau by max_j |tau_j| / b_j when that exceeds 1), applied by
  hand to the unbounded law's torque, for the compiled law's Python form
  (``law_compiled.law``) and for the one law;
- per-sample facts of a run that need no loop: |tau_j| <= b_j for every motor, and where the
  bound acted, some motor sits exactly at its own b_j;
- a single Python run of the same scenario, for every stage the compiled step does not take:
  the run asked to be compiled must say so in ``meta["loop"]`` and give the Python run's
  numbers, and the stage must change the run (so a compiled loop that took it anyway, and
  ignored it, would show).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clfadapt.paper.constants import PAPER_N
from clfadapt.paper.deltas import AdversarialDelta
from clfadapt.run.scenarios import Scenario, friction_model, prepare_view, run_engine
from clfadapt.sim import compiled
from clfadapt.taskspace import law_compiled as LC
from clfadapt.taskspace.controller import TaskSpaceController

BOUND = (0.02, 0.09, 0.05)  # [N m] per motor: unequal, in no order
RUN_BOUND = (0.3, 0.05, 0.2)  # [N m] for the run below: binds on part of it, on two motors


# -- the bound on the law's Python form (no build needed) ----------------------------------

def _bounded_by_hand(tau: list[float], b: tuple[float, ...]) -> tuple[list[float], bool]:
    r = max(abs(t) / bj for t, bj in zip(tau, b, strict=True))
    return ([t / r for t in tau], True) if r > 1.0 else (list(tau), False)


def test_per_motor_bound_by_hand() -> None:
    """tau = (0.3, 0.3, 0.3) against (0.1, 0.6, 0.3): ratios 3, 0.5, 1, so tau / 3."""
    from clfadapt.control.saturation import TorqueBound

    tb = TorqueBound.parse(np.array([0.1, 0.6, 0.3]))
    out, sat = tb.scale([0.3, 0.3, 0.3])
    assert sat and out == pytest.approx([0.1, 0.1, 0.1], rel=1e-15)
    out, sat = tb.scale([-0.05, 0.6, 0.0])  # motor 2 exactly at its bound: untouched
    assert not sat and out == [-0.05, 0.6, 0.0]
    lp = LC.pack_law(TaskSpaceController(torque_bound=np.array([0.1, 0.6, 0.3])), 3)
    assert lp[LC.LP_BOUND] == 2.0
    assert list(lp[LC.LP_VEC:LC.LP_VEC + 3]) == [0.1, 0.6, 0.3]


@st.composite
def _state(draw):
    f = st.floats(-1.0, 1.0, allow_nan=False)
    x = [draw(f) * 0.05, draw(f) * 0.05, draw(f) * 0.2, draw(f) * 0.2]
    m11, m22, m12 = 1.0 + draw(f) * 0.3, 1.2 + draw(f) * 0.3, 0.2 * draw(f)
    J = [[5.0 + draw(f), 1.0 + draw(f)], [-3.0 + draw(f), 4.0 + draw(f)],
         [-2.0 + draw(f), -5.0 + draw(f)]]
    bias = [draw(f) * 0.1, draw(f) * 0.1]
    C = [draw(f) * 5 for _ in range(4)]
    ff = draw(st.booleans())
    ref = [draw(f) * 0.1 for _ in range(4)] if ff else [0.0] * 4
    scale = draw(st.sampled_from([0.1, 1.0, 10.0, 100.0]))
    order = draw(st.permutations(range(3)))
    return x, (m11, m12, m22), J, bias, C, ff, ref, tuple(scale * BOUND[i] for i in order)


def _fma(a: float, b: float, c: float) -> float:
    """a b + c rounded once (exact rationals; the kernel's llvm.fma)."""
    return float(Fraction(a) * Fraction(b) + Fraction(c))


@pytest.fixture(scope="module")
def python_fma():
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(LC, "_fma", _fma)
        yield


@settings(max_examples=120, deadline=None, derandomize=True)
@given(case=_state())
def test_compiled_law_applies_each_motors_own_bound(python_fma, case) -> None:
    """law_compiled.law (the source the kernel compiles, run as Python) with the bound (b_j)
    equals the unbounded law's tau scaled by hand, for bounds that bind on different motors."""
    x, (m11, m12, m22), J, bias, C, ff, ref, b = case
    free = TaskSpaceController(feedforward=ff)
    tau0 = free.track_floats(*x, *ref, [[m11, m12], [m12, m22]], J, bias, *C)[0]
    want, want_sat = _bounded_by_hand(tau0, b)
    lp = LC.pack_law(TaskSpaceController(feedforward=ff, torque_bound=np.array(b)), 3)
    tau = [0.0, 0.0, 0.0]
    out = LC.law(*x, *ref, m11, m12, m22, [v for row in J for v in row], *bias, *C, lp, tau,
                 [0.0] * 4)
    assert out[-1] is True
    assert bool(out[-2]) is want_sat
    np.testing.assert_allclose(tau, want, rtol=1e-12, atol=1e-300)
    # and the one law with the same bound, by the same definition
    one = TaskSpaceController(feedforward=ff, torque_bound=np.array(b))
    tau1, *_rest, sat1 = one.track_floats(*x, *ref, [[m11, m12], [m12, m22]], J, bias, *C)
    assert bool(sat1) is want_sat
    np.testing.assert_allclose(tau1, want, rtol=1e-12, atol=1e-300)


# -- the compiled kernel itself ------------------------------------------------------------

def _bounded_controller(sc: Scenario, b) -> TaskSpaceController:
    view = prepare_view(sc)
    base = sc.controller(friction=friction_model(sc, view))
    from dataclasses import replace

    return replace(base, torque_bound=np.array(b, dtype=float))


def test_unequal_per_motor_bound_runs_compiled_within_each_entry(built) -> None:
    sc = Scenario(plant="manipulator", duration=0.4, x0=np.array([0.05, -0.03, 0.1, 0.0]))
    py = run_engine(sc, controller=_bounded_controller(sc, RUN_BOUND))
    cc = run_engine(sc, controller=_bounded_controller(sc, RUN_BOUND), compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta.get("loop")
    assert py.completed and cc.completed
    b = np.array(RUN_BOUND)
    for res in (py, cc):
        ratio = np.abs(res.tau) / b
        assert np.all(ratio <= 1.0 + 1e-12)
        sat = res.saturated.astype(bool)
        assert 0.1 < sat.mean() < 1.0  # the bound acts on part of the run
        np.testing.assert_allclose(ratio[sat].max(axis=1), 1.0, rtol=1e-12)
        assert np.all(ratio[~sat].max(axis=1) <= 1.0)
        # two motors bind, each at its own entry: an entry read for another shows
        assert len(set(np.argmax(ratio[sat], axis=1).tolist())) >= 2
    np.testing.assert_allclose(cc.tau, py.tau, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(cc.x, py.x, rtol=1e-9, atol=1e-12)
    assert np.array_equal(cc.saturated, py.saturated)


# -- the runs it hands back ------------------------------------------------------------------

_BASE = dict(plant="manipulator", duration=0.1, x0=np.array([0.04, -0.02, 0.05, 0.0]))

class _OwnDelta(AdversarialDelta):  # a subclass may change the profile (the adversarial
    pass  # delta itself runs compiled since planar25: tests/test_compiled_adversarial.py)


FALLBACKS = [
    ({"delta": _OwnDelta(PAPER_N.copy())}, "the delta profile _OwnDelta"),
]


@pytest.mark.parametrize(("change", "what"), FALLBACKS,
                         ids=[",".join(c) for c, _ in FALLBACKS])
def test_a_stage_it_does_not_take_runs_python_with_the_python_numbers(
        built, change: dict, what: str) -> None:
    sc = Scenario(**_BASE, **change)
    py = run_engine(sc)
    cc = run_engine(sc, compiled="wait")
    assert cc.meta["loop"] == f"python (compiled step does not take {what} yet)"
    assert (cc.status, cc.message) == (py.status, py.message)
    for name in ("t", "x", "tau", "c_hat"):
        np.testing.assert_array_equal(getattr(cc, name), getattr(py, name), err_msg=name)
    # the stage changes the run: a loop that ignored it would not give these numbers
    plain = run_engine(Scenario(**_BASE), compiled="wait")
    assert plain.meta["loop"] == "compiled"
    n = min(plain.t.size, py.t.size)
    assert not np.array_equal(plain.tau[:n], py.tau[:n])


def test_a_w_function_of_its_own_runs_python(built) -> None:
    sc = Scenario(**_BASE)
    mine = lambda V, c: 2.0 * V + float(c[0, 0])  # noqa: E731
    py = run_engine(sc, W_fn=mine)
    cc = run_engine(sc, W_fn=mine, compiled="wait")
    assert cc.meta["loop"] == "python (compiled step does not take this W function yet)"
    np.testing.assert_array_equal(cc.W, py.W)
    np.testing.assert_allclose(cc.W, 2.0 * cc.V + cc.c_hat[:, 0, 0], rtol=1e-15)



# -- the cache key against the machine it was built on --------------------------------------

_MACHINE = {  # what each fingerprint field is read from, and another machine's answer
    "cpu": ("llvmlite.binding", "get_host_cpu_name", lambda: "other-cpu"),
    "features": ("llvmlite.binding", "get_host_cpu_features", None),
    "triple": ("llvmlite.binding", "get_process_triple", lambda: "aarch64-unknown-linux-gnu"),
    "platform": ("platform", "machine", lambda: "aarch64"),
    "abi": ("sysconfig", "get_config_var", lambda name: "cpython-399-other"),
}


@pytest.mark.parametrize("field", [*_MACHINE, "python", "numba", "llvmlite"])
def test_the_cache_key_changes_with_each_property_of_the_machine(
        field: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A kernel is bound to the CPU (name and features: an AVX-512 kernel on a machine
    without it is an illegal instruction), the target, the platform, the Python ABI and
    the compiler's versions. Each one changed alone gives another key, so a cache copied to
    another machine (or shared over NFS) is never loaded there, and the .json records it."""
    import importlib
    import sys
    from importlib import metadata

    here = compiled._fingerprint()
    key = compiled._key()
    if field in _MACHINE:
        mod, name, other = _MACHINE[field]
        if field == "features":
            class _F:
                @staticmethod
                def flatten() -> str:
                    return "-avx512f,+sse2"
            other = lambda: _F()  # noqa: E731
        monkeypatch.setattr(importlib.import_module(mod), name, other)
    elif field == "python":
        monkeypatch.setattr(sys, "version", sys.version + " (another build)")
    else:
        real = metadata.version
        monkeypatch.setattr(metadata, "version",
                            lambda d: "0.0.1" if d == field else real(d))
    there = compiled._fingerprint()
    changed = {k for k in here if here[k] != there[k]}
    assert changed == {field}
    assert compiled._key() != key
    monkeypatch.undo()
    assert compiled._key() == key
