"""The engine loop's step, compiled: one numba ``@njit`` loop that calls MuJoCo's ``mj_step1``
and ``mj_step2`` through their C addresses and does everything between them in machine code.

It is :func:`clfadapt.sim.engine_loop._steps` for the runs it supports (:func:`unsupported`
says which), step for step and in the same order::

    mj_step1 -> the manipulator's task-space state (ManipulatorView._update's arithmetic)
    -> cond(J) and divergence checks -> the law (clfadapt.taskspace.law_compiled) -> W
    -> the geometry probe's rows -> one row of the Buffers table -> [chunk: back to Python]
    -> non-finite tau check -> the hidden force (C, delta(t), NaN fault) -> ctrl,
    qfrc_applied -> mj_step2 -> MuJoCo's warning counters -> Chat += dt Chat'

It returns to Python at every chunk boundary of the table (where the Python loop commits:
the probe's loop-closure check, the sink, the signals) and at every stop; the stop's message
is then worded by the same Python code as in the Python loop (a singular configuration is
raised by ``view.state()`` itself on the same engine state), so the statuses, the times and
the messages are the Python loop's. Why this mechanism and what it measures:
``docs/compiled.md``.

numba is a dependency on the platforms it has wheels for; where it cannot be imported the
engine loop runs the Python step and says so in ``meta["loop"]``. The compiled code is
cached (numba's ``cache=True``: next to the package, or in the user's cache directory when
the package's is read-only).
"""

from __future__ import annotations

import ctypes
import os
from typing import Any

import numpy as np

__all__ = ["available", "run_steps", "unsupported"]

# codes the kernel returns with
DONE, COMMIT, STATE_FAIL, DIVERGED, LAW_FAIL, TAU_BAD, ENGINE_BAD = range(7)

_KERNEL: list[Any] = []  # the compiled loop, imported on first use (numba takes ~0.3 s)


def _kernel() -> Any:
    """clfadapt.sim.compiled_kernel.run; ImportError where numba is missing."""
    if not _KERNEL:
        from clfadapt.sim.compiled_kernel import run

        _KERNEL.append(run)
    return _KERNEL[0]


def available() -> str | None:
    """None when the compiled step can run here, else why not."""
    try:
        _kernel()
    except ImportError as exc:  # pragma: no cover - numba has wheels where the package runs
        return f"numba cannot be imported ({exc})"
    try:
        _engine()
    except (OSError, LookupError) as exc:
        return f"libmujoco is not usable from ctypes ({exc})"
    return None


_ENGINE: tuple[int, int] | None = None
_EFC_OFFSET: dict[int, int] = {}


def _engine() -> tuple[int, int]:
    """(address of mj_step1, of mj_step2) in the libmujoco the bindings use."""
    global _ENGINE
    if _ENGINE is None:
        import mujoco

        folder = os.path.dirname(mujoco.__file__)
        names = sorted(n for n in os.listdir(folder) if n.startswith("libmujoco.so"))
        if not names:
            raise LookupError(f"no libmujoco.so in {folder}")
        lib = ctypes.CDLL(os.path.join(folder, names[-1]))
        _ENGINE = (ctypes.cast(lib.mj_step1, ctypes.c_void_p).value or 0,
                   ctypes.cast(lib.mj_step2, ctypes.c_void_p).value or 0)
    return _ENGINE


def _efc_offset(d: Any) -> int:
    """Offset [bytes] of the ``efc_J`` pointer inside the ``mjData`` struct.

    The constraint arrays live in the arena and are placed by each step, so the kernel reads
    the pointer every step. Its place in the struct is where the struct holds the address of
    ``d.efc_J``'s memory (found once per process, checked for uniqueness).
    """
    key = id(type(d))
    if key not in _EFC_OFFSET:
        p = d.efc_J.ctypes.data
        size = 1 << 18
        words = np.frombuffer(ctypes.string_at(d._address, size), dtype=np.uint64)
        hits = np.flatnonzero(words == np.uint64(p))
        if hits.size != 1:
            raise LookupError(f"efc_J's pointer found {hits.size} times in mjData")
        _EFC_OFFSET[key] = int(hits[0]) * 8
    return _EFC_OFFSET[key]


def unsupported(view: Any, controller: Any, stages: Any, W_fn: Any, probe: Any,
                c_hat: np.ndarray) -> str | None:
    """None when :func:`run_steps` reproduces this run, else what it does not take yet
    (the words of ``meta["loop"]``'s note)."""
    from clfadapt.paper.deltas import ConstantDelta, SinusoidDelta
    from clfadapt.robots.planar_pm import ManipulatorView, PlanarPMProbe
    from clfadapt.sim.stages import HiddenForce
    from clfadapt.taskspace.law_compiled import Unsupported, pack_law

    why = available()
    if why is not None:
        return why
    if type(view) is not ManipulatorView:
        return f"the {type(view).__name__} view"
    if type(probe) is not PlanarPMProbe:
        return "this geometry probe"
    for name, what in (("sensor", "a sensor stage (--noise, --encoder)"),
                       ("reference", "a reference (--reference)"),
                       ("actuator", "an actuator stage (--fault, --torque-limit)"),
                       ("model", "a controller model (--model-error, --payload)")):
        if getattr(stages, name) is not None:
            return what
    if type(stages.plant) is not HiddenForce:
        return f"the plant stage {type(stages.plant).__name__}"
    delta = stages.plant.delta
    if type(delta) not in (ConstantDelta, SinusoidDelta) or delta.time_only() is None:
        return f"the delta profile {type(delta).__name__}"
    if c_hat.shape != (2, 2):
        return f"an estimate of shape {c_hat.shape}"
    if W_fn is not None and not (isinstance(W_fn, ControllerW) and W_fn.ctrl is controller):
        return "this W function"
    try:
        pack_law(controller, view.k)
    except Unsupported as exc:
        return str(exc)
    return None


class ControllerW:
    """``(V, Chat) -> ctrl.W(V, Chat, C)``: a W the compiled step can compute itself."""

    __slots__ = ("C", "ctrl")

    def __init__(self, ctrl: Any, C: np.ndarray) -> None:
        self.ctrl, self.C = ctrl, C

    def __call__(self, V: float, c_hat: np.ndarray) -> float:
        return float(self.ctrl.W(V, c_hat, self.C))


def _hidden_params(plant: Any) -> np.ndarray:
    """[kind (0 constant, 1 sinusoid), C (4), a (2), omega (2), phase (2), nan_from]."""
    from clfadapt.paper.deltas import ConstantDelta

    hp = np.zeros(12)
    hp[1:5] = plant._k
    delta = plant.delta
    if type(delta) is ConstantDelta:
        hp[5:7] = delta.constant()
    else:
        hp[0] = 1.0
        hp[5:7], hp[7:9], hp[9:11] = delta.amplitude, delta.omega, delta.phase
    hp[11] = plant.nan_from
    return hp


def _geometry(view: Any) -> tuple[np.ndarray, np.ndarray]:
    """The view's hot-path indices (int64) and constants (float64) for the kernel."""
    gi = np.zeros(42, dtype=np.int64)
    gf = np.zeros(8)
    gi[0:12] = view._gidx
    for c, (o, ia, ip, ka, kb, kc, sg) in enumerate(view._chains):
        gi[12 + 6 * c:18 + 6 * c] = (o, ia, ip, ka, kb, kc)
        gf[c] = sg
    gi[30:37] = view._ee_idx
    gi[37:40] = view._actuator_ids
    gi[40:42] = view._ee_dofs
    gf[3:5] = view._off
    gf[5], gf[6] = view._tx, view._ty
    gf[7] = view.cond_max
    return gi, gf


def run_steps(view: Any, controller: Any, stages: Any, buf: Any, probe: Any, end: Any,
              engine_said: list[str], steps: int, dt: float, limit: float,
              c_hat0: np.ndarray | None, W_fn: Any, bad_idx: tuple[int, ...],
              step1_bad: tuple[int, ...]) -> None:
    """:func:`clfadapt.sim.engine_loop._steps` compiled (for a run :func:`unsupported`
    accepts): the same rows, commits, stops and messages."""
    from clfadapt.sim.buffers import divergence_message
    from clfadapt.taskspace.law_compiled import pack_law

    m, d = view.model, view.data
    c_hat = np.zeros((2, 2)) if c_hat0 is None else np.array(c_hat0, dtype=float)
    lim2 = limit * limit * (1.0 - 1e-9) if limit > 0.0 else -1.0
    k = view.k
    lp = pack_law(controller, k)
    has_w = W_fn is not None
    Cw = (np.asarray(W_fn.C, dtype=float).reshape(4).copy() if has_w else np.zeros(4))
    hp = _hidden_params(stages.plant)
    gi, gf = _geometry(view)
    fn1, fn2 = _engine()
    efc = _efc_offset(d)
    st = np.zeros(13 + k)
    st[0:4] = c_hat.reshape(-1)
    warnings = d.warning.number  # live view of the counters
    wl = warnings.astype(np.int64)
    masks = np.zeros((2, wl.size), dtype=np.int64)  # [bad, step1 bad]
    masks[0, list(bad_idx)] = 1
    masks[1, list(step1_bad)] = 1
    warn0 = int(np.sum(wl * masks[0]))
    snap_rows, snap_src = probe.snapshot
    draw = probe.step is not None
    anchor_rows = probe.anchor_rows if draw else np.zeros((1, 1))
    anchor_src = probe.anchor_src if draw else np.zeros(1)
    every = probe.every if draw else 0
    commit_at = buf.commit(0)
    table = buf.table
    run = _kernel()
    i, resume = 0, False
    while True:
        code, i = run(fn1, fn2, m._address, d._address, efc, i, commit_at, resume, steps, dt,
                       lim2, limit, d.M, d.qvel, d.qpos, d.qfrc_bias, d.ctrl, d.qfrc_applied,
                       warnings, wl, masks, warn0, gi, gf, lp, hp, Cw, has_w, table,
                       snap_rows, snap_src, anchor_rows, anchor_src, every, st)
        t = end.t = i * dt
        view.last_cond = float(st[8])
        if code == COMMIT:
            end.samples = i + 1
            probe.sync(i + 1)
            if probe.cut(end, dt):
                return
            commit_at = buf.commit(i + 1)
            resume = True
            continue
        if code == DONE:
            end.samples = steps + 1
            return
        if code == STATE_FAIL:  # the view raises it itself, in its own words
            end.samples = i
            view.state()
            raise RuntimeError(f"compiled step: state() at t = {t:.4f} s did not fail")
        x = st[4:8].copy()
        if code == DIVERGED:
            end.samples = i
            msg = divergence_message(x, t, limit) or (
                f"state diverged: |x| = {float(np.sqrt(x @ x)):.3g} > {limit:.3g} at "
                f"t = {t:.4f} s")
            end.stop("diverged", msg)
            return
        if code == LAW_FAIL:  # the reference raises it (det M = 0)
            end.samples = i
            s = view.state()
            controller.law_floats(*x.tolist(), s.M.tolist(), s.J.tolist(), s.bias.tolist(),
                                  *st[0:4].tolist())
            raise RuntimeError(f"compiled step: the law at t = {t:.4f} s did not fail")
        if code == TAU_BAD:
            end.samples = i + 1
            end.stop("diverged", f"controller returned non-finite tau at t = {t:.4f} s")
            return
        if code == ENGINE_BAD:
            end.samples = i + 1
            new = warnings.astype(np.int64)
            if np.any((new != wl) * masks[1]):
                end.samples = i  # sample i is MuJoCo's reset state, not the run's
            said = f" ({engine_said[-1]})" if engine_said else ""
            end.stop("diverged", f"MuJoCo found a bad state (NaN/Inf or huge qacc) in the "
                     f"step from t = {t:.4f} s and reset it; stopped there{said}")
            return
        raise RuntimeError(f"compiled step: unknown code {code}")  # pragma: no cover
