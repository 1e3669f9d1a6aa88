"""The closed loop with MuJoCo in it: the controller reads M, J and bias from the engine at
every step and computes tau (sample-and-hold over one physics step).

One step::

    mj_step1                         positions, velocities, M, constraint Jacobian, bias
    st = view.state()                TaskSpaceState from the engine (clfadapt.engine)
    out = controller(st, Chat)       tau and Chat'
    view.apply(out.tau)              data.ctrl
    view.apply_task_force(f_hidden)  the plant's hidden truth -C X2 + delta X2 (qfrc_applied)
    mj_step2                         actuation, constraint solve, integration
    Chat += dt Chat'                 explicit Euler, the same sample-and-hold as the torque

The state MuJoCo integrates and the adaptation state are thus advanced by the same first-order
step; against the exact RK4 plant the trajectories agree to O(dt) (measured in the tests).

The step runs on Python floats: for a 2-DOF task space every numpy call costs more than the
arithmetic it would do. A :class:`~clfadapt.taskspace.TaskSpaceController` is evaluated through
its float core (``_law``, the arithmetic of its ``__call__``); any other controller is called
as above. Measured with ``scripts/bench_speed.py --clock cpu`` (2-core Xeon VM, Python 3.11,
MuJoCo 4.0.1), manipulator, per step: mj_step 4.7-5.1 us, mj_step1 + mj_step2 the same,
view.state() 5.5-5.9 (~6.8 inside the loop, after mj_step1), the float core 3.0-3.4 (~4.5 inside
the loop); the same step without any bookkeeping (recording, W, checks, residual) 17 us = 3.7x
mj_step, this loop 20 us = ~4.2x (the former numpy formulation: 68-76 us, ~15x).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from clfadapt.engine import ManipulatorView, TaskSpaceView
from clfadapt.errors import ClfadaptError
from clfadapt.loop import Buffers, Sink, check_timing, divergence_message
from clfadapt.plant import TaskSpaceState
from clfadapt.plants.paper_ode import ConstantDelta, DeltaProfile, SinusoidDelta
from clfadapt.result import SimulationResult
from clfadapt.taskspace import TaskSpaceController, TaskSpaceOutput

_BAD = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)
_BAD_IDX = tuple(int(w) for w in _BAD)


def _as_row(value: Any, shape: tuple[int, ...]) -> list[float]:
    """``value`` as flat floats; raises what writing it into a float array of ``shape`` (the
    sample's slot in a log) raises."""
    if type(value) is np.ndarray and value.shape == shape and value.dtype == np.float64:
        return value.reshape(-1).tolist()
    row = np.empty(shape)
    row[...] = value
    return row.reshape(-1).tolist()


def _fast_delta(delta: DeltaProfile) -> Callable[[float], tuple[float, float]] | None:
    """d(t) on floats for the profiles that ignore x and M^-1 (same values); None otherwise."""
    if type(delta) is ConstantDelta:
        return lambda t: delta.d.tolist()  # type: ignore[return-value]
    if type(delta) is SinusoidDelta:
        parts = (delta.amplitude, delta.omega, delta.phase)
        if all(isinstance(p, np.ndarray) and p.shape == (2,) and p.dtype == np.float64
               for p in parts):
            (a1, a2), (o1, o2), (p1, p2) = (p.tolist() for p in parts)
            sin = math.sin  # == np.sin on float64 (checked in tests/test_hot_path.py)
            return lambda t: (a1 * sin(o1 * t + p1), a2 * sin(o2 * t + p2))
    return None


class _Sites:
    """The manipulator's per-step geometry, kept raw and turned into results in bulk.

    Per step one slice copy (``tip_rows[i] = tip_src``) of the site positions that cover tips
    1-3 and the EE; per mechanism step (with a sink) one of the joint anchors. From them, the
    loop-closure residual (max over chains of |tip_i - EE|, as
    ``ManipulatorView.loop_residual``) and the chain points and EE position (as
    ``chain_points`` / ``ee_position``) of many samples at once.
    """

    def __init__(self, view: ManipulatorView, n: int, every: int, anchors: bool) -> None:
        m, d = view.model, view.data
        ids = [m.site(f"tip_{i}").id for i in (1, 2, 3)] + [m.site("ee").id]
        lo, hi = min(ids), max(ids) + 1
        self.tip_src = d.site_xpos[lo:hi].reshape(-1)  # live views of the engine's arrays
        self.tip_rows = np.zeros((n, 3 * (hi - lo)))
        self._tips = [s - lo for s in ids]
        jnt = [int(m.dof_jntid[q]) for q in (*view.active_dofs, *view.passive_dofs)]
        lo, hi = min(jnt), max(jnt) + 1
        self.anchor_src = d.xanchor[lo:hi].reshape(-1)
        self.anchor_rows = np.zeros((n // every + 1 if anchors else 0, 3 * (hi - lo)))
        self._anchors = [j - lo for j in jnt]  # A_1..3 (active), B_1..3 (passive)
        self.every = every

    def _tip_points(self, rows: slice | np.ndarray) -> np.ndarray:
        r = self.tip_rows[rows]
        return r.reshape(len(r), r.shape[1] // 3, 3)[:, self._tips]  # (n, 4, 3): tips, EE

    def residual(self, n: int) -> np.ndarray:
        p = self._tip_points(slice(0, n))
        dd = p[:, :3] - p[:, 3:]
        return np.sqrt(np.max((dd * dd).sum(axis=-1), axis=-1))

    def fill(self, chains: np.ndarray, ee: np.ndarray, lo: int, hi: int) -> None:
        """chains[i] and ee[i] for the mechanism samples i in [lo, hi)."""
        every = self.every
        idx = np.arange(lo + (-lo) % every, hi, every)
        if idx.size == 0:
            return
        tips = self._tip_points(idx)
        a = self.anchor_rows[idx // every]
        anchors = a.reshape(idx.size, a.shape[1] // 3, 3)[:, self._anchors]  # A_1..3, B_1..3
        chains[idx, :, 0] = anchors[:, :3, :2]
        chains[idx, :, 1] = anchors[:, 3:, :2]
        chains[idx, :, 2] = tips[:, :3, :2]
        ee[idx] = tips[:, 3, :2]


def simulate_engine(
    view: TaskSpaceView,
    controller: Callable[[TaskSpaceState, np.ndarray], TaskSpaceOutput],
    c_true: np.ndarray,
    delta: DeltaProfile,
    x0: np.ndarray,
    *,
    duration: float = 20.0,
    dt: float | None = None,
    c_hat0: np.ndarray | None = None,
    W_fn: Callable[[float, np.ndarray], float] | None = None,
    sink: Sink | None = None,
    chunk: int = 10_000,
    limit: float | None = None,
    mechanism_every: int = 10,
    fault_nan_at: float | None = None,
    meta: dict[str, Any] | None = None,
) -> SimulationResult:
    """Run ``controller`` on the engine plant behind ``view`` for ``duration`` [s].

    Args:
        view: task-space view of the model (its target defines X1 = 0).
        controller: (TaskSpaceState, Chat (2, 2)) -> TaskSpaceOutput.
        c_true: the hidden C  # (2, 2), applied as the task force -C X2.
        delta: the hidden delta profile, applied as the task force diag(d) X2.
        x0: initial (X1, X2)  # (4,), relative to the target, in [m] and [m/s].
        dt: physics and control step [s]; None keeps the model's timestep.
        mechanism_every: keep chain points every this many steps (manipulator, with a sink).
        fault_nan_at: from this sim time [s] on, the hidden force is NaN (fault injection).

    Returns:
        SimulationResult; ``extras["loop_residual"]`` holds the loop-closure residual [m] per
        sample for the manipulator. A NaN, a runaway state, a MuJoCo bad-state warning, a
        singular configuration or any exception stops the run cleanly with a message.

    The step is written on Python floats (see the module docstring of
    :mod:`clfadapt.taskspace`): a :class:`TaskSpaceController` is evaluated through its float
    core (``_law``, the arithmetic of its ``__call__``), samples are appended as one flat row
    (:class:`~clfadapt.loop.Buffers`), the divergence test is a sum of squares, the MuJoCo
    warning counters are read as one list. Results are the same bits as the plain numpy
    formulation (``tests/test_hot_path.py``).
    """
    m, d = view.model, view.data
    if dt is not None:
        check_timing(duration, dt)
        m.opt.timestep = dt
    dt = float(m.opt.timestep)
    steps = check_timing(duration, dt)
    C = np.asarray(c_true, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    view.reset("home")
    view.set_task_state(view.target + x0[:2], x0[2:])
    c_hat = np.zeros((2, 2)) if c_hat0 is None else np.array(c_hat0, dtype=float)
    if W_fn is None:
        W_fn = lambda V, c: float("nan")  # noqa: E731
    limit = 1e3 * max(1.0, float(np.linalg.norm(x0))) if limit is None else limit
    # |x|^2 below lim2 proves |x| <= limit and x finite (margin >> round-off); anything else
    # (also NaN) goes to divergence_message, which decides exactly as before.
    lim2 = limit * limit * (1.0 - 1e-9) if limit > 0.0 else -1.0
    is_pm = isinstance(view, ManipulatorView)
    extras: dict[str, tuple[int, ...]] = {"loop_residual": ()}
    static: dict[str, Any] = {}
    draw = is_pm and sink is not None
    if draw:
        extras.update(chains=(3, 3, 2), ee=(2,))
        static["target"] = view.target
    buf = Buffers(steps + 1, view.k, C, sink, chunk, extras, static)
    residual = buf.extras["loop_residual"]
    pack, table, row_bytes = buf.writer()
    commit_at = buf.commit(0)
    n_rows = 0
    chains = buf.extras.get("chains")
    ee = buf.extras.get("ee")
    k = view.k
    (k11, k12), (k21, k22) = C.tolist()
    # the controller's float core, where its __call__ is TaskSpaceController's
    law = (controller._law if isinstance(controller, TaskSpaceController)
           and type(controller).__call__ is TaskSpaceController.__call__
           and c_hat.shape == (2, 2) else None)
    fast_delta = _fast_delta(delta)
    # residual, chain points and EE from kept site positions (unless a subclass computes
    # them differently)
    raw = is_pm and type(view).loop_residual is ManipulatorView.loop_residual
    fast_draw = (raw and draw and type(mechanism_every) is int and mechanism_every >= 1
                 and type(view).chain_points is ManipulatorView.chain_points
                 and type(view).ee_position is TaskSpaceView.ee_position)
    sites = (_Sites(view, steps + 1, mechanism_every if fast_draw else 1, fast_draw) if raw
             else None)
    tip_rows = tip_src = anchor_rows = anchor_src = None
    if sites is not None:
        tip_rows, tip_src = sites.tip_rows, sites.tip_src
    pm_slow = is_pm and sites is None
    if fast_draw:
        anchor_rows, anchor_src = sites.anchor_rows, sites.anchor_src
    slow_draw = draw and not fast_draw
    filled = 0  # chains / ee are filled for the samples below this
    c_flat = memoryview(c_hat.reshape(-1))  # writes go to c_hat (C-contiguous)
    c11 = c12 = c21 = c22 = math.nan  # the floats of c_hat (read per step without law)
    if law is not None:
        (c11, c12), (c21, c22) = c_hat.tolist()
    warnings = d.warning.number  # a live view of MuJoCo's warning counters
    warn_list = warnings.tolist()
    warn0 = sum(warn_list[w] for w in _BAD_IDX)
    nan_from = math.inf if fault_nan_at is None else fault_nan_at
    step1, step2, state = mujoco.mj_step1, mujoco.mj_step2, view.state
    apply, apply_force = view.apply, view.apply_task_force
    # TaskSpaceView.apply_task_force writes data.qfrc_applied[view.ee_dofs]: do it in place
    qfrc = None
    if type(view).apply_task_force is TaskSpaceView.apply_task_force:
        qfrc_arr = d.qfrc_applied  # a live view; keep it referenced while qfrc is used
        qfrc = memoryview(qfrc_arr)
        dof_x, dof_y = view.ee_dofs
    status, message = "completed", ""
    t = 0.0
    # MuJoCo's warnings go into the run's message instead of stderr and MUJOCO_LOG.TXT
    engine_said: list[str] = []
    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(engine_said.append)
    try:
        for i in range(steps + 1):
            step1(m, d)
            t = i * dt  # d.time accumulates round-off; the sample grid is exact
            st = state()
            x1x, x1y = st.x1.tolist()
            x2x, x2y = st.x2.tolist()
            if not x1x * x1x + x1y * x1y + x2x * x2x + x2y * x2y < lim2:
                msg = divergence_message(np.array((x1x, x1y, x2x, x2y)), t, limit)
                if msg is not None:
                    status, message = "diverged", msg
                    break
            if law is not None:
                tau, r1, r2, V, a, beta, sat = law(
                    x1x, x1y, x2x, x2y, st.M.tolist(), st.J.tolist(), st.bias.tolist(),
                    c11, c12, c21, c22,
                )
                W = float(W_fn(V, c_hat))
                u = tau
            else:
                out = controller(st, c_hat)
                W = float(W_fn(out.V, c_hat))
                u = out.tau
                c11, c12, c21, c22 = _as_row(c_hat, (2, 2))
                tau = _as_row(u, (k,))
                V, a, beta, sat = float(out.V), float(out.a), float(out.beta), out.saturated
            if tip_rows is not None:
                tip_rows[i] = tip_src
            elif pm_slow:
                residual[i] = view.loop_residual()
            pack(table, i * row_bytes, t, x1x, x1y, x2x, x2y, c11, c12, c21, c22, *tau, V, W,
                 a, beta, 1.0 if sat else 0.0)
            n_rows = i + 1
            if draw and i % mechanism_every == 0:
                if anchor_rows is not None:
                    anchor_rows[i // mechanism_every] = anchor_src
                elif slow_draw:
                    chains[i] = view.chain_points()
                    ee[i] = view.ee_position()
            if i == commit_at:
                if fast_draw:
                    sites.fill(chains, ee, filled, n_rows)
                    filled = n_rows
                commit_at = buf.commit(n_rows)
            if i == steps:
                break
            finite = True
            for v in tau:
                if v - v != 0.0:  # NaN or +-Inf
                    finite = False
            if not finite:
                status, message = "diverged", f"controller returned non-finite tau at t = {t:.4f} s"
                break
            if fast_delta is not None:
                d1, d2 = fast_delta(t)
            else:
                x = np.array((x1x, x1y, x2x, x2y))
                d1, d2 = delta(t, x, np.linalg.inv(st.M)).tolist()
            if t >= nan_from:
                fx = fy = math.nan
            else:
                fx = -(k11 * x2x + k12 * x2y) + d1 * x2x
                fy = -(k21 * x2x + k22 * x2y) + d2 * x2y
            apply(u)
            if qfrc is not None:
                qfrc[dof_x] = fx
                qfrc[dof_y] = fy
            else:
                apply_force((fx, fy))
            step2(m, d)
            wl = warnings.tolist()
            if wl != warn_list:
                if sum(wl[w] for w in _BAD_IDX) != warn0:
                    status = "diverged"
                    said = f" ({engine_said[-1]})" if engine_said else ""
                    message = (f"MuJoCo found a bad state (NaN/Inf or huge qacc) in the step "
                               f"from t = {t:.4f} s and reset it; stopped there{said}")
                    break
                warn_list = wl
            if law is not None:
                c11 += dt * (r1 * x2x)
                c12 += dt * (r1 * x2y)
                c21 += dt * (r2 * x2x)
                c22 += dt * (r2 * x2y)
                c_flat[0] = c11
                c_flat[1] = c12
                c_flat[2] = c21
                c_flat[3] = c22
            else:
                c_hat += dt * out.c_hat_dot
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted by the user at t = {t:.4f} s"
    except ClfadaptError as exc:
        status, message = "error", f"{exc} (at t = {t:.4f} s)"
    except Exception as exc:  # a controller bug must not lose the recording
        status, message = "error", f"{type(exc).__name__}: {exc} (at t = {t:.4f} s)"
    finally:
        mujoco.set_mju_user_warning(previous_handler)
        if fast_draw:
            sites.fill(chains, ee, filled, n_rows)
        buf.commit(n_rows)
        buf.flush()
        if sites is not None:
            residual[: buf.count] = sites.residual(buf.count)
    info = {"dt": dt, "duration": duration, **(meta or {})}
    return buf.result(status, message, info)
