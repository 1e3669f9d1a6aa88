"""The closed loop on the exact ODE plant: fixed-step RK4 over the plant and the adaptation
states together. It stops cleanly on divergence."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.io.metrics import spec_from_meta
from clfadapt.io.result import SimulationResult
from clfadapt.sim.buffers import Buffers, Sink, check_timing, divergence_message
from clfadapt.sim.epilogue import RunEnd
from clfadapt.taskspace.controller import TaskSpaceController, TaskSpaceOutput, float_kernel
from clfadapt.taskspace.state import TaskSpaceState
from clfadapt.taskspace.tracking import tracking_kernel

if TYPE_CHECKING:
    from clfadapt.sim.references import Trajectory


class ODEPlant(Protocol):
    def state(self, x: np.ndarray) -> TaskSpaceState: ...
    def rhs(self, t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray: ...


def simulate_ode(
    plant: ODEPlant,
    controller: TaskSpaceController | Callable[[TaskSpaceState, np.ndarray], TaskSpaceOutput],
    x0: np.ndarray,
    c_true: np.ndarray,
    *,
    duration: float = 20.0,
    dt: float = 1e-3,
    c_hat0: np.ndarray | None = None,
    W_fn: Callable[[float, np.ndarray], float] | None = None,
    sink: Sink | None = None,
    chunk: int = 5000,
    limit: float | None = None,
    error_estimate: bool = False,
    guard: float = 0.0,
    meta: dict[str, Any] | None = None,
    reference: Trajectory | None = None,
    keep: bool = True,
    log_every: int = 1,
) -> SimulationResult:
    """Classical RK4 at fixed ``dt`` [s] over z = (X, vec Chat), for ``duration`` [s].

    With ``error_estimate``, every step on which W fell by less than ``guard * max(1, |W|)``
    (by default: every step on which W rose) is also taken as two half steps; the difference
    of W, times 16/15 (Richardson), estimates the local integration error of W and is kept in
    ``extras["w_err"]``: the tolerance of the check W(t+dt) <= W(t) + tol. On the other steps
    W fell, the check holds for any tol >= 0, and the estimate is left 0.

    With a ``reference`` (the plant must integrate the error dynamics of the same one, as
    :class:`~clfadapt.paper.ode_plant.PaperODEPlant` does with it), the state is the error
    X = (x - x_d, xdot - xdot_d), the controller must be a
    :class:`~clfadapt.taskspace.tracking.TrackingKernel` (it gets xdot_d, xddot_d at each RK4
    stage's time), and ``extras["x_ref"]`` (N, 4) holds x_d, xdot_d at the samples.

    ``keep=False`` streams the run in bounded memory, ``log_every`` N keeps every N-th sample
    (:class:`~clfadapt.sim.buffers.Buffers`).
    """
    steps = check_timing(duration, dt)
    x0 = np.asarray(x0, dtype=float)
    c0 = np.zeros((2, 2)) if c_hat0 is None else np.asarray(c_hat0, dtype=float)
    if W_fn is None:
        if not isinstance(controller, TaskSpaceController):
            raise ConfigurationError("W_fn is required for a controller without W()")
        W_fn = lambda V, c: controller.W(V, c, c_true)  # noqa: E731
    limit = 1e6 * max(1.0, float(np.linalg.norm(x0))) if limit is None else limit
    k = plant.state(x0).J.shape[0]
    extras: dict[str, tuple[int, ...]] = {"w_err": ()} if error_estimate else {}
    if reference is not None:
        extras["x_ref"] = (4,)
    buf = Buffers(steps + 1, k, np.asarray(c_true, dtype=float), sink, chunk, extras or None,
                  keep=keep, every=log_every, figures=spec_from_meta(meta or {}, duration))
    if reference is not None:
        track = tracking_kernel(controller)
        if track is None:
            raise ConfigurationError(
                f"{type(controller).__name__} cannot track a reference: it has no track_floats "
                "(a TaskSpaceLaw needs feedforward=True: the error system's drift does not "
                "vanish at X = 0)")
        buf.extras["x_ref"][:] = reference.sample(np.arange(steps + 1) * dt)[:, :4]
        return _ode_floats(plant, track, np.concatenate((x0, c0.reshape(-1))).tolist(), c0,
                           steps, dt, W_fn, buf, limit, guard,
                           {"plant": "ode", "dt": dt, "duration": duration, **(meta or {})},
                           reference)

    def field(t: float, z: np.ndarray) -> tuple[np.ndarray, TaskSpaceOutput]:
        x, c = z[:4], z[4:].reshape(2, 2)
        out = controller(plant.state(x), c)
        return np.concatenate((plant.rhs(t, x, out.tau), out.c_hat_dot.reshape(-1))), out

    def rk4(t: float, z: np.ndarray, h: float, k1: np.ndarray) -> np.ndarray:
        k2 = field(t + 0.5 * h, z + 0.5 * h * k1)[0]
        k3 = field(t + 0.5 * h, z + 0.5 * h * k2)[0]
        k4 = field(t + h, z + h * k3)[0]
        return z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def W_of(t: float, z: np.ndarray) -> float:
        return W_fn(field(t, z)[1].V, z[4:].reshape(2, 2))

    z = np.concatenate((x0, c0.reshape(-1)))
    kernel = float_kernel(controller)
    if kernel is not None and z.shape == (8,):
        return _ode_floats(plant, kernel, z.tolist(), c0, steps, dt, W_fn, buf, limit,
                           guard, {"plant": "ode", "dt": dt, "duration": duration,
                                   **(meta or {})})
    end = RunEnd()
    k1, out = field(0.0, z)
    W_i = W_fn(out.V, c0)
    try:
        with end:
            for i in range(steps + 1):
                t = end.t = i * dt
                buf.record(i, t, z[:4], z[4:].reshape(2, 2), out, W_i)
                if i == steps:
                    break
                z_next = rk4(t, z, dt, k1)
                msg = divergence_message(z_next, t + dt, limit)
                if msg is not None:
                    end.stop("diverged", msg)
                    break
                k1_next, out_next = field(t + dt, z_next)
                W_next = W_fn(out_next.V, z_next[4:].reshape(2, 2))
                if error_estimate and W_next - W_i > -guard * max(1.0, abs(W_i)):
                    z_half = rk4(t, z, 0.5 * dt, k1)
                    z_half = rk4(t + 0.5 * dt, z_half, 0.5 * dt, field(t + 0.5 * dt, z_half)[0])
                    buf.extras["w_err"][i] = (16.0 / 15.0) * abs(W_next - W_of(t + dt, z_half))
                z, k1, out, W_i = z_next, k1_next, out_next, W_next
    finally:
        buf.finish(end, buf.count)
    info = {"plant": "ode", "dt": dt, "duration": duration, **(meta or {})}
    return buf.result(end.status, end.message, info)


def _ode_floats(
    plant: ODEPlant, law: Callable[..., Any], z: list[float], c0: np.ndarray, steps: int,
    dt: float, W_fn: Callable[[float, np.ndarray], float], buf: Buffers, limit: float,
    guard: float, info: dict[str, Any], reference: Trajectory | None = None,
) -> SimulationResult:
    """simulate_ode for a TaskSpaceController: the same RK4, with z as 8 Python floats.

    The controller's float core (``law_floats``) replaces ``__call__`` and the RK4 combinations are
    written out per component, in numpy's order of operations, so every number is the one the
    numpy formulation gives (``tests/test_hot_path.py``); the plant is called as before. The
    error estimate is on iff ``buf`` has the ``w_err`` extra. With a ``reference``, ``law``
    is a tracking kernel and gets the reference's xdot_d, xddot_d at each stage's time.
    """
    asarray = np.array

    def field(t: float, z: list[float]) -> tuple[list[float], tuple[Any, ...]]:
        x1x, x1y, x2x, x2y, c11, c12, c21, c22 = z
        x = asarray(z[:4])
        st = plant.state(x)
        out = law(x1x, x1y, x2x, x2y, st.M.tolist(), st.J.tolist(), st.bias.tolist(),
                  c11, c12, c21, c22)
        tau = out[0]
        xd = plant.rhs(t, x, asarray(tau)).tolist()
        xd += out[1:5]  # Chat'
        return xd, out

    if reference is not None:
        full = reference.full

        def field(t: float, z: list[float]) -> tuple[list[float], tuple[Any, ...]]:
            x1x, x1y, x2x, x2y, c11, c12, c21, c22 = z
            x = asarray(z[:4])
            st = plant.state(x)
            _, _, vdx, vdy, adx, ady = full(t)
            out = law(x1x, x1y, x2x, x2y, vdx, vdy, adx, ady, st.M.tolist(), st.J.tolist(),
                      st.bias.tolist(), c11, c12, c21, c22)
            xd = plant.rhs(t, x, asarray(out[0])).tolist()
            xd += out[1:5]  # Chat'
            return xd, out

    def rk4(t: float, z: list[float], h: float, k1: list[float]) -> list[float]:
        hh = 0.5 * h
        k2 = field(t + hh, [a + hh * b for a, b in zip(z, k1, strict=True)])[0]
        k3 = field(t + hh, [a + hh * b for a, b in zip(z, k2, strict=True)])[0]
        k4 = field(t + h, [a + h * b for a, b in zip(z, k3, strict=True)])[0]
        h6 = h / 6.0
        return [a + h6 * (((p + 2.0 * q) + 2.0 * r) + s)
                for a, p, q, r, s in zip(z, k1, k2, k3, k4, strict=True)]

    def c_of(z: list[float]) -> np.ndarray:
        return asarray(z[4:]).reshape(2, 2)

    lim2 = limit * limit * (1.0 - 1e-9) if limit > 0.0 else -1.0  # as in simulate_engine
    pack, table, row_bytes = buf.writer()
    commit_at = buf.commit(0)
    n_rows = 0
    w_err = buf.extras.get("w_err")
    end = RunEnd()
    k1, out = field(0.0, z)
    W_i = W_fn(out[5], c0)
    try:
        with end:
            for i in range(steps + 1):
                t = end.t = i * dt
                tau, _, _, _, _, V, a, beta, sat = out
                pack(table, i * row_bytes, t, *z, *tau, V, W_i, a, beta, 1.0 if sat else 0.0)
                n_rows = i + 1
                if i == commit_at:
                    commit_at = buf.commit(n_rows)
                if i == steps:
                    break
                z_next = rk4(t, z, dt, k1)
                ss = 0.0
                for v in z_next:
                    ss += v * v
                if not ss < lim2:
                    msg = divergence_message(asarray(z_next), t + dt, limit)
                    if msg is not None:
                        end.stop("diverged", msg)
                        break
                k1_next, out_next = field(t + dt, z_next)
                W_next = W_fn(out_next[5], c_of(z_next))
                if w_err is not None and W_next - W_i > -guard * max(1.0, abs(W_i)):
                    z_half = rk4(t, z, 0.5 * dt, k1)
                    z_half = rk4(t + 0.5 * dt, z_half, 0.5 * dt, field(t + 0.5 * dt, z_half)[0])
                    W_half = W_fn(field(t + dt, z_half)[1][5], c_of(z_half))
                    w_err[i] = (16.0 / 15.0) * abs(W_next - W_half)
                z, k1, out, W_i = z_next, k1_next, out_next, W_next
    finally:
        buf.finish(end, n_rows)
    return buf.result(end.status, end.message, info)
