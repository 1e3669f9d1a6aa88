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
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from clfadapt.engine import ManipulatorView, TaskSpaceView
from clfadapt.errors import ClfadaptError
from clfadapt.loop import Buffers, Sink, check_timing, divergence_message
from clfadapt.plant import TaskSpaceState
from clfadapt.plants.paper_ode import DeltaProfile
from clfadapt.result import SimulationResult
from clfadapt.taskspace import TaskSpaceOutput

_BAD = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)


def _bad_warnings(data: mujoco.MjData) -> int:
    return sum(int(data.warning[w].number) for w in _BAD)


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
    chunk: int = 2000,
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
    is_pm = isinstance(view, ManipulatorView)
    extras: dict[str, tuple[int, ...]] = {"loop_residual": ()}
    static: dict[str, Any] = {}
    draw = is_pm and sink is not None
    if draw:
        extras.update(chains=(3, 3, 2), ee=(2,))
        static["target"] = view.target
    buf = Buffers(steps + 1, view.k, C, sink, chunk, extras, static)
    residual = buf.extras["loop_residual"]
    chains = buf.extras.get("chains")
    ee = buf.extras.get("ee")
    (c11, c12), (c21, c22) = C.tolist()
    warn0 = _bad_warnings(d)
    x = np.zeros(4)
    force = np.zeros(2)
    status, message = "completed", ""
    t = 0.0
    try:
        for i in range(steps + 1):
            mujoco.mj_step1(m, d)
            t = i * dt  # d.time accumulates round-off; the sample grid is exact
            st = view.state()
            x[:2] = st.x1
            x[2:] = st.x2
            msg = divergence_message(x, t, limit)
            if msg is not None:
                status, message = "diverged", msg
                break
            out = controller(st, c_hat)
            buf.record(i, t, x, c_hat, out, W_fn(out.V, c_hat))
            if is_pm:
                residual[i] = view.loop_residual()
                if draw and i % mechanism_every == 0:
                    chains[i] = view.chain_points()
                    ee[i] = view.ee_position()
            if i == steps:
                break
            if not np.all(np.isfinite(out.tau)):
                status, message = "diverged", f"controller returned non-finite tau at t = {t:.4f} s"
                break
            v1, v2 = x[2], x[3]
            d1, d2 = delta(t, x, np.linalg.inv(st.M)).tolist()
            force[0] = -(c11 * v1 + c12 * v2) + d1 * v1
            force[1] = -(c21 * v1 + c22 * v2) + d2 * v2
            if fault_nan_at is not None and t >= fault_nan_at:
                force[:] = np.nan
            view.apply(out.tau)
            view.apply_task_force(force)
            mujoco.mj_step2(m, d)
            if _bad_warnings(d) != warn0:
                status = "diverged"
                message = (f"MuJoCo reported a bad state (NaN/Inf or huge qacc) and reset the "
                           f"simulation at t = {t + dt:.4f} s")
                break
            c_hat += dt * out.c_hat_dot
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted by the user at t = {t:.4f} s"
    except ClfadaptError as exc:
        status, message = "error", f"{exc} (at t = {t:.4f} s)"
    except Exception as exc:  # a controller bug must not lose the recording
        status, message = "error", f"{type(exc).__name__}: {exc} (at t = {t:.4f} s)"
    finally:
        buf.flush()
    info = {"dt": dt, "duration": duration, **(meta or {})}
    return buf.result(status, message, info)
