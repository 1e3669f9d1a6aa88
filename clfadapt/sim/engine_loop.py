"""The closed loop with MuJoCo in it: the controller reads M, J and bias from the engine at
every step and computes tau (sample-and-hold over one physics step).

One step, stage by stage (:mod:`clfadapt.sim.stages`)::

    mj_step1                        positions, velocities, M, constraint Jacobian, bias
    st = view.state()               the true TaskSpaceState (clfadapt.robots)
    [controller model]              M, J, bias from the controller's own model (default: st)
    sensors, reference              what the controller sees: X1 - x_d, X2 - xdot_d
    controller(st, Chat)            tau and Chat' (a FloatKernel runs on floats)
    actuators                       what the motors deliver -> data.ctrl
    plant                           the hidden truth, e.g. -C X2 + delta X2 -> qfrc_applied
    mj_step2                        actuation, constraint solve, integration
    Chat += dt Chat'                explicit Euler, the same sample-and-hold as the torque
    log                             one flat row per sample (Buffers), the geometry probe

The state MuJoCo integrates and the adaptation state are thus advanced by the same first-order
step; against the exact RK4 plant the trajectories agree to O(dt) (measured in the tests).

The step runs on Python floats: for a 2-DOF task space every numpy call costs more than the
arithmetic it would do. A controller that offers a float kernel
(:class:`~clfadapt.taskspace.controller.FloatKernel`) is evaluated through it; any other
controller is called with a TaskSpaceState. Either way the results are the same bits
(``tests/test_hot_path.py``).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.io.metrics import spec_from_meta
from clfadapt.io.result import SimulationResult
from clfadapt.paper.deltas import DeltaProfile
from clfadapt.robots.base import TaskSpaceView
from clfadapt.sim.buffers import Buffers, Sink, check_timing, divergence_message
from clfadapt.sim.epilogue import RunEnd
from clfadapt.sim.references import Trajectory
from clfadapt.sim.stages import HiddenForce, Stages
from clfadapt.taskspace.controller import TaskSpaceOutput, float_kernel
from clfadapt.taskspace.state import TaskSpaceState
from clfadapt.taskspace.tracking import tracking_kernel

# mj_step1 checks qpos and qvel (and resets a bad one before the sample is read)
_STEP1_BAD = (int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL))
_BAD_IDX = tuple(int(w) for w in (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
))


def _as_row(value: Any, shape: tuple[int, ...]) -> list[float]:
    """``value`` as flat floats; raises what writing it into a float array of ``shape`` (the
    sample's slot in a log) raises."""
    if type(value) is np.ndarray and value.shape == shape and value.dtype == np.float64:
        return value.reshape(-1).tolist()
    row = np.empty(shape)
    row[...] = value
    return row.reshape(-1).tolist()


def simulate_engine(
    view: TaskSpaceView,
    controller: Callable[[TaskSpaceState, np.ndarray], TaskSpaceOutput],
    c_true: np.ndarray,
    delta: DeltaProfile | None,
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
    draw: bool | None = None,
    fault_nan_at: float | None = None,
    stages: Stages | None = None,
    meta: dict[str, Any] | None = None,
    keep: bool = True,
    log_every: int = 1,
    compiled: bool | str = False,
) -> SimulationResult:
    """Run ``controller`` on the engine plant behind ``view`` for ``duration`` [s].

    Args:
        view: task-space view of the model (its target defines X1 = 0).
        controller: (TaskSpaceState, Chat (2, 2)) -> TaskSpaceOutput, or a FloatKernel.
        c_true: the true C  # (2, 2), for W and the log (and the default plant stage).
        delta: the hidden delta profile of the default plant stage (None with ``stages``).
        x0: initial (X1, X2)  # (4,), relative to the target, in [m] and [m/s].
        dt: physics and control step [s]; None keeps the model's timestep.
        mechanism_every: keep chain points every this many steps (when drawing).
        draw: keep chain points for the sink; default: with a sink, if the view has chains.
        fault_nan_at: from this sim time [s] on, the hidden force is NaN (fault injection).
        stages: the step's pipeline; default :class:`HiddenForce` (C, delta) and nothing else.
            A :class:`~clfadapt.sim.references.Trajectory` as the reference stage makes the
            run track it: ``x0`` and the logged ``x`` are then the error (x - x_d,
            xdot - xdot_d), the controller must be a
            :class:`~clfadapt.taskspace.tracking.TrackingKernel` (it gets xdot_d, xddot_d
            every step), the plant stage still sees the true state, and
            ``extras["x_ref"]`` (N, 4) holds x_d, xdot_d relative to the target.
        compiled: True: run the step compiled (:mod:`clfadapt.sim.compiled`) where it
            supports the run and is in numba's cache (else the Python step, and a background
            process compiles it for the next runs); ``"wait"``: compile it now if need be.
            ``meta["loop"]`` then says which ran, and why not compiled. Both give the same
            rows (``tests/test_compiled.py``).
        keep: what the result and the sink get (:class:`Buffers`): False streams the run in
            bounded memory.
        log_every: N keeps every N-th sample.

    Returns:
        SimulationResult; ``extras["loop_residual"]`` holds the loop-closure residual [m] per
        sample, and with a sensor stage ``extras["x_meas"]`` (N, 4) what the controller saw
        (``x`` is always the true state). With a controller model (``stages.model``) the
        controller gets M, J and bias from it; the log, the divergence check and the plant
        stage keep the true state. A NaN, a runaway state, a MuJoCo bad-state warning, a
        singular configuration or any exception stops the run cleanly with a message
        (:class:`RunEnd`), and so does a loop-closure residual above the view's
        ``loop_tolerance`` (checked at each chunk; the samples from the break on are dropped).
    """
    m = view.model
    if dt is not None:
        check_timing(duration, dt)
        m.opt.timestep = dt
    dt = float(m.opt.timestep)
    steps = check_timing(duration, dt)
    if type(mechanism_every) is not int or mechanism_every < 1:
        raise ConfigurationError(
            f"mechanism_every must be an integer >= 1, got {mechanism_every!r}")
    C = np.asarray(c_true, dtype=float)
    if stages is None:
        if delta is None:
            raise ConfigurationError("simulate_engine needs a delta profile or stages")
        nan_from = np.inf if fault_nan_at is None else float(fault_nan_at)
        stages = Stages(plant=HiddenForce(C, delta, nan_from))
    x0 = np.asarray(x0, dtype=float)
    track_ref = stages.reference if isinstance(stages.reference, Trajectory) else None
    x_start = x0
    if track_ref is not None:
        if tracking_kernel(controller) is None:
            raise ConfigurationError(
                f"{type(controller).__name__} cannot track a reference: it has no track_floats "
                "(a TaskSpaceLaw needs feedforward=True: the error system's drift does not "
                "vanish at X = 0)")
        x_start = x0 + np.array(track_ref.at(0.0))  # x0 is the error at t = 0
    view.reset("home")
    view.set_task_state(view.target + x_start[:2], x_start[2:])
    limit = 1e3 * max(1.0, float(np.linalg.norm(x0))) if limit is None else limit
    draw = (sink is not None and view.n_chains > 0) if draw is None else draw
    probe = view.geometry_probe(steps + 1, mechanism_every, draw)
    shapes = probe.shapes if track_ref is None else {**probe.shapes, "x_ref": (4,)}
    if stages.sensor is not None:
        shapes = {**shapes, "x_meas": (4,)}
    if stages.estimator is not None:
        if stages.sensor is None:
            raise ConfigurationError("an estimator needs a sensor stage: with exact "
                                     "measurements its gain is the identity")
        shapes = {**shapes, "x_est": (4,)}
        stages.estimator.reset()
    buf = Buffers(steps + 1, view.k, C, sink, chunk, shapes,
                  {"target": view.target} if draw else None, keep=keep, every=log_every,
                  figures=spec_from_meta(meta or {}, duration))
    if track_ref is not None:
        buf.extras["x_ref"][:] = track_ref.sample(np.arange(steps + 1) * dt)[:, :4]
        bind_log = getattr(track_ref, "bind_log", None)
        if bind_log is not None:  # a reference whose rows follow the run (the governor)
            bind_log(buf.extras["x_ref"])
    probe.bind(buf.extras)
    for arr, per in probe.private():
        buf.track(arr, per)
    end = RunEnd()
    prepared = None  # the compiled step's arguments, where it takes this run
    info_loop: dict[str, str] = {}
    if compiled:
        from clfadapt.sim import compiled as compiled_step

        why = compiled_step.unsupported(view, controller, stages, W_fn, probe,
                                        np.zeros((2, 2)) if c_hat0 is None
                                        else np.asarray(c_hat0, dtype=float))
        note = None if why is None else f"compiled step does not take {why} yet"
        if why is None:
            try:
                prepared = compiled_step.prepare(view, controller, stages, buf, probe, steps,
                                                 dt, limit, c_hat0, W_fn, _BAD_IDX, _STEP1_BAD)
                note = compiled_step.ready(wait=compiled == "wait")
            except (LookupError, ValueError) as exc:  # an engine it cannot bind
                note = f"compiled step cannot bind this run: {exc}"
            if note is not None:
                prepared = None
        info_loop["loop"] = "compiled" if note is None else f"python ({note})"
    # MuJoCo's warnings go into the run's message instead of stderr and MUJOCO_LOG.TXT
    engine_said: list[str] = []
    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(engine_said.append)
    try:
        with end:
            if prepared is not None:
                compiled_step.run_steps(prepared, view, controller, buf, probe, end,
                                        engine_said)
            else:
                _steps(view, controller, stages, buf, probe, end, engine_said, steps, dt,
                       limit, c_hat0, W_fn)
    finally:
        mujoco.set_mju_user_warning(previous_handler)
        probe.sync(end.samples)
        probe.cut(end, dt)
        buf.finish(end)
        probe.finish(buf.count)
    info = {"dt": dt, "duration": duration, **(meta or {}), **info_loop}
    return buf.result(end.status, end.message, info)


def _steps(view: TaskSpaceView, controller: Any, stages: Stages, buf: Buffers, probe: Any,
           end: RunEnd, engine_said: list[str], steps: int, dt: float, limit: float,
           c_hat0: np.ndarray | None, W_fn: Callable[[float, np.ndarray], float] | None,
           ) -> None:
    """The hot loop of :func:`simulate_engine`.

    ``end.samples`` counts the rows written; ``buf.count`` only moves at commits, and the
    caller commits the rest however the loop ends.
    """
    m, d = view.model, view.data
    c_hat = np.zeros((2, 2)) if c_hat0 is None else np.array(c_hat0, dtype=float)
    if W_fn is None:
        W_fn = lambda V, c: float("nan")  # noqa: E731
    # |x|^2 below lim2 proves |x| <= limit and x finite (margin >> round-off); anything else
    # (also NaN) goes to divergence_message, which decides exactly.
    lim2 = limit * limit * (1.0 - 1e-9) if limit > 0.0 else -1.0
    pack, table, row_bytes = buf.writer()
    commit_at = buf.commit(0)
    n_act = view.k
    kernel = float_kernel(controller) if c_hat.shape == (2, 2) else None
    sensor, reference, actuator = stages.sensor, stages.reference, stages.actuator
    if sensor is not None:  # what the controller saw, one struct row per sample
        xm_pack = struct.Struct("4d").pack_into
        xm_mem = memoryview(buf.extras["x_meas"]).cast("B")
    est = stages.estimator
    if est is not None:
        est_step, est_predict = est.estimate, est.predict
        xe_mem = memoryview(buf.extras["x_est"]).cast("B")
    model_state = None if stages.model is None else stages.model.hot()
    hidden = stages.plant.hot()
    track = full = None  # tracking: a Trajectory handed to a TrackingKernel
    if isinstance(reference, Trajectory) and c_hat.shape == (2, 2):
        track, full = tracking_kernel(controller), reference.full
        hidden = _on_true_state(hidden)
        kernel = None  # a law with both entries tracks through the full one
    on_floats = kernel is not None or track is not None
    c_flat = memoryview(c_hat.reshape(-1))  # writes go to c_hat (C-contiguous)
    (h11, h12), (h21, h22) = c_hat.tolist() if on_floats else ((0.0, 0.0), (0.0, 0.0))
    probe_step = probe.step
    snap_rows, snap_src = probe.snapshot or (None, None)
    warnings = d.warning.number  # a live view of MuJoCo's warning counters
    warn_list = warnings.tolist()
    warn0 = sum(warn_list[w] for w in _BAD_IDX)
    step1, step2, state, apply = mujoco.mj_step1, mujoco.mj_step2, view.state, view.apply
    qfrc, dof_x, dof_y = view.force_slots()
    for i in range(steps + 1):
        step1(m, d)
        t = end.t = i * dt  # d.time accumulates round-off; the sample grid is exact
        st = state()
        x1x, x1y = st.x1.tolist()
        x2x, x2y = st.x2.tolist()
        if not x1x * x1x + x1y * x1y + x2x * x2x + x2y * x2y < lim2:
            msg = divergence_message(np.array((x1x, x1y, x2x, x2y)), t, limit)
            if msg is not None:
                end.stop("diverged", msg)
                return
        e1x, e1y, e2x, e2y = x1x, x1y, x2x, x2y  # what the controller sees
        if sensor is not None:
            e1x, e1y, e2x, e2y = sensor.measure(t, e1x, e1y, e2x, e2y)
            xm_pack(xm_mem, 32 * i, e1x, e1y, e2x, e2y)
            if est is not None:
                e1x, e1y, e2x, e2y = est_step(e1x, e1y, e2x, e2y)
                xm_pack(xe_mem, 32 * i, e1x, e1y, e2x, e2y)
        cst = st if model_state is None else model_state()  # what the controller's model says
        if reference is not None:
            if track is None:
                rx, ry, rvx, rvy = reference.at(t)
            else:
                rx, ry, rvx, rvy, rax, ray = full(t)
                x1x, x1y, x2x, x2y = x1x - rx, x1y - ry, x2x - rvx, x2y - rvy  # logged: X
            e1x, e1y, e2x, e2y = e1x - rx, e1y - ry, e2x - rvx, e2y - rvy
        if kernel is not None or track is not None:  # the engine's quantities as floats,
            Ml, Jl, bl = cst.M.tolist(), cst.J.tolist(), cst.bias.tolist()  # once a step
        if kernel is not None:
            tau, d11, d12, d21, d22, V, a, beta, sat = kernel(
                e1x, e1y, e2x, e2y, Ml, Jl, bl, h11, h12, h21, h22,
            )
            W = float(W_fn(V, c_hat))
        elif track is not None:
            tau, d11, d12, d21, d22, V, a, beta, sat = track(
                e1x, e1y, e2x, e2y, rvx, rvy, rax, ray, Ml, Jl, bl, h11, h12, h21, h22,
            )
            W = float(W_fn(V, c_hat))
        else:
            seen = cst if (sensor is None and reference is None) else cst._replace(
                x1=np.array((e1x, e1y)), x2=np.array((e2x, e2y)))
            out = controller(seen, c_hat)
            W = float(W_fn(out.V, c_hat))
            h11, h12, h21, h22 = _as_row(c_hat, (2, 2))
            tau = _as_row(out.tau, (n_act,))
            V, a, beta, sat = float(out.V), float(out.a), float(out.beta), out.saturated
        if est is not None:  # the model's acceleration over the coming step
            if kernel is None and track is None:
                Ml, Jl, bl = cst.M.tolist(), cst.J.tolist(), cst.bias.tolist()
            est_predict(controller, tau, Ml, Jl, bl, (h11, h12, h21, h22))
        if actuator is not None:
            tau = actuator.deliver(t, tau)
        if snap_rows is not None:
            snap_rows[i] = snap_src
        if probe_step is not None:
            probe_step(i)
        pack(table, i * row_bytes, t, x1x, x1y, x2x, x2y, h11, h12, h21, h22, *tau, V, W,
             a, beta, 1.0 if sat else 0.0)
        end.samples = i + 1
        if i == commit_at:
            probe.sync(i + 1)
            if probe.cut(end, dt):
                return
            commit_at = buf.commit(i + 1)
        if i == steps:
            return
        for v in tau:
            if v - v != 0.0:  # NaN or +-Inf
                end.stop("diverged", f"controller returned non-finite tau at t = {t:.4f} s")
                return
        fx, fy = hidden(t, x1x, x1y, x2x, x2y, st)
        apply(tau)
        qfrc[dof_x] = fx
        qfrc[dof_y] = fy
        step2(m, d)
        wl = warnings.tolist()
        if wl != warn_list:
            if sum(wl[w] for w in _BAD_IDX) != warn0:
                t_bad = t
                if any(wl[w] != warn_list[w] for w in _STEP1_BAD):
                    # mj_step1 of this step found a bad qpos/qvel: the previous step made it,
                    # and sample i is MuJoCo's reset state, not the run's. (MuJoCo 4.1's
                    # constraint solver returns a finite qacc for a NaN applied force, so
                    # mj_step2's qacc check no longer fires in the step that took the NaN, as
                    # it did in 4.0; the NaN reaches qvel/qpos and the next mj_step1 finds it.)
                    end.samples = i
                    t_bad = max(i - 1, 0) * dt
                said = f" ({engine_said[-1]})" if engine_said else ""
                end.stop("diverged", f"MuJoCo found a bad state (NaN/Inf or huge qpos, qvel or "
                         f"qacc) in the step from t = {t_bad:.4f} s and reset it; stopped "
                         f"there{said}")
                return
            warn_list = wl
        if on_floats:
            h11 += dt * d11
            h12 += dt * d12
            h21 += dt * d21
            h22 += dt * d22
            c_flat[0] = h11
            c_flat[1] = h12
            c_flat[2] = h21
            c_flat[3] = h22
        else:
            c_hat += dt * out.c_hat_dot


def _on_true_state(hidden: Callable[..., tuple[float, float]],
                   ) -> Callable[..., tuple[float, float]]:
    """The plant stage's force from the true state in ``st``: a tracking run hands the loop's
    error coordinates on, and the hidden -C xdot + delta xdot acts on the true velocity."""

    def force(t: float, x1x: float, x1y: float, x2x: float, x2y: float,
              st: TaskSpaceState) -> tuple[float, float]:
        (a, b), (c, d) = st.x1.tolist(), st.x2.tolist()
        return hidden(t, a, b, c, d, st)

    return force
