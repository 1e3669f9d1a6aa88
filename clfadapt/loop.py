"""Closed-loop runners. Plant-agnostic where they can be; they stop cleanly on divergence.

- :func:`simulate_ode`: fixed-step RK4 over the plant and adaptation states together.
- The engine loop (sample-and-hold, one torque per physics step) lives in
  :mod:`clfadapt.engine_loop`.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.plant import TaskSpaceState
from clfadapt.result import SimulationResult
from clfadapt.taskspace import TaskSpaceController, TaskSpaceOutput


class Sink(Protocol):
    """Receives the run in chunks of consecutive samples (e.g. a Rerun recorder)."""

    def log_columns(
        self,
        t: np.ndarray,
        x: np.ndarray,
        c_hat: np.ndarray,
        tau: np.ndarray,
        V: np.ndarray,
        W: np.ndarray,
        a: np.ndarray,
        beta: np.ndarray,
        **extras: Any,
    ) -> None: ...


def check_timing(duration: float, dt: float) -> int:
    """Number of steps for ``duration`` [s] at ``dt`` [s]; non-positive values raise."""
    if not np.isfinite(dt) or dt <= 0.0:
        raise ConfigurationError(f"time step dt must be positive, got {dt}")
    if not np.isfinite(duration) or duration <= 0.0:
        raise ConfigurationError(f"duration must be positive, got {duration}")
    return round(duration / dt)


SINK_EXTRAS = ("chains", "ee")  # per-sample extras a sink is given (the rest stay in memory)


class Buffers:
    """Preallocated per-sample logs, flushed to a sink in chunks.

    Every scalar of a sample sits in one row of a single C-contiguous ``(n, ncols)`` float
    table, columns ``t | x (4) | c_hat (4) | tau (k) | V | W | a | beta | saturated``; the
    attributes ``t``, ``x``, ``c_hat``, ``tau``, ... are views of its columns. A sample is
    written either field by field with :meth:`record`, or (the hot loops) as one row of
    Python floats with the :meth:`writer` (``struct.pack_into`` straight into the table's
    memory: one call per step instead of nine numpy writes), followed by :meth:`commit`.
    Extras are separate arrays, written by index.
    """

    def __init__(
        self, n: int, k: int, c_true: np.ndarray, sink: Sink | None, chunk: int,
        extras: dict[str, tuple[int, ...]] | None = None,
        sink_static: dict[str, Any] | None = None,
    ) -> None:
        ncols = 14 + k
        self.table = np.zeros((n, ncols))
        tab = self.table
        self.t = tab[:, 0]
        self.x = tab[:, 1:5]
        self.c_hat = tab[:, 5:9].reshape(n, 2, 2)  # a view: only the last axis is split
        self.tau = tab[:, 9 : 9 + k]
        self.V, self.W, self.a, self.beta = (tab[:, 9 + k + j] for j in range(4))
        self.saturated = tab[:, 13 + k]  # 0 / 1 here; bool in the result
        self.extras = {name: np.zeros((n, *shape)) for name, shape in (extras or {}).items()}
        self.ncols = ncols
        self.c_true = c_true
        self.sink = sink
        self.sink_static = sink_static or {}
        self.chunk = chunk
        self.count = 0
        self.flushed = 0

    def writer(self) -> tuple[Callable[..., None], memoryview, int]:
        """(pack, memory, row_bytes): ``pack(memory, i * row_bytes, *row)`` writes row i, the
        ``ncols`` floats in column order (saturated as 0.0 / 1.0). Then :meth:`commit`."""
        fmt = struct.Struct(f"{self.ncols}d")
        return fmt.pack_into, memoryview(self.table).cast("B"), fmt.size

    def commit(self, count: int) -> int:
        """Rows below ``count`` are written; flush a full chunk to the sink.

        Returns the index of the sample after whose row ``commit`` is due next (the last one
        of the current chunk, so the sink gets the same chunks as with :meth:`record`), -1
        without a sink (then only the final ``commit`` before :meth:`result` is needed).
        """
        self.count = count
        if self.sink is None:
            return -1
        if self._chunk_full():
            self.flush()
        return self.flushed + max(1, self.chunk) - 1

    def _chunk_full(self) -> bool:
        """A chunk is due; a tail of less than half a chunk is left to the final one (it is
        sent with the last full chunk: every sink call has a fixed cost)."""
        chunk = max(1, self.chunk)
        return (self.count - self.flushed >= chunk
                and self.table.shape[0] - self.count >= (chunk + 1) // 2)

    def record(
        self, i: int, t: float, x: np.ndarray, c_hat: np.ndarray, out: TaskSpaceOutput, W: float
    ) -> None:
        self.t[i] = t
        self.x[i] = x
        self.c_hat[i] = c_hat
        self.tau[i] = out.tau
        self.V[i] = out.V
        self.W[i] = W
        self.a[i] = out.a
        self.beta[i] = out.beta
        self.saturated[i] = bool(out.saturated)
        self.count = i + 1
        if self.sink is not None and self._chunk_full():
            self.flush()

    def flush(self) -> None:
        if self.sink is None or self.count <= self.flushed:
            return
        s = slice(self.flushed, self.count)
        self.sink.log_columns(
            self.t[s], self.x[s], self.c_hat[s], self.tau[s], self.V[s], self.W[s],
            self.a[s], self.beta[s],
            **{k: v[s] for k, v in self.extras.items() if k in SINK_EXTRAS},
            **self.sink_static,
        )
        self.flushed = self.count

    def result(self, status: str, message: str, meta: dict[str, Any]) -> SimulationResult:
        n = self.count
        return SimulationResult(
            t=self.t[:n].copy(), x=self.x[:n].copy(), tau=self.tau[:n].copy(),
            c_hat=self.c_hat[:n].copy(), V=self.V[:n].copy(), W=self.W[:n].copy(),
            a=self.a[:n].copy(), beta=self.beta[:n].copy(),
            saturated=self.saturated[:n] != 0.0, c_true=self.c_true, status=status,
            message=message, extras={k: v[:n].copy() for k, v in self.extras.items()},
            meta=meta,
        )


def divergence_message(x: np.ndarray, t: float, limit: float) -> str | None:
    """None while x is finite and |x| <= limit, else what happened at time t [s]."""
    if not np.all(np.isfinite(x)):
        return f"state became non-finite (NaN/Inf) at t = {t:.4f} s"
    norm = float(np.linalg.norm(x))
    if norm > limit:
        return f"state diverged: |x| = {norm:.3g} > {limit:.3g} at t = {t:.4f} s"
    return None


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
) -> SimulationResult:
    """Classical RK4 at fixed ``dt`` [s] over z = (X, vec Chat), for ``duration`` [s].

    With ``error_estimate``, every step on which W fell by less than ``guard * max(1, |W|)``
    (by default: every step on which W rose) is also taken as two half steps; the difference
    of W, times 16/15 (Richardson), estimates the local integration error of W and is kept in
    ``extras["w_err"]``: the tolerance of the check W(t+dt) <= W(t) + tol. On the other steps
    W fell, the check holds for any tol >= 0, and the estimate is left 0.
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
    buf = Buffers(steps + 1, k, np.asarray(c_true, dtype=float), sink, chunk,
                  {"w_err": ()} if error_estimate else None)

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
    if (isinstance(controller, TaskSpaceController) and z.shape == (8,)
            and type(controller).__call__ is TaskSpaceController.__call__):
        return _ode_floats(plant, controller._law, z.tolist(), c0, steps, dt, W_fn, buf, limit,
                           guard, {"plant": "ode", "dt": dt, "duration": duration,
                                   **(meta or {})})
    status, message = "completed", ""
    t = 0.0
    k1, out = field(0.0, z)
    W_i = W_fn(out.V, c0)
    try:
        for i in range(steps + 1):
            t = i * dt
            buf.record(i, t, z[:4], z[4:].reshape(2, 2), out, W_i)
            if i == steps:
                break
            z_next = rk4(t, z, dt, k1)
            msg = divergence_message(z_next, t + dt, limit)
            if msg is not None:
                status, message = "diverged", msg
                break
            k1_next, out_next = field(t + dt, z_next)
            W_next = W_fn(out_next.V, z_next[4:].reshape(2, 2))
            if error_estimate and W_next - W_i > -guard * max(1.0, abs(W_i)):
                z_half = rk4(t, z, 0.5 * dt, k1)
                z_half = rk4(t + 0.5 * dt, z_half, 0.5 * dt, field(t + 0.5 * dt, z_half)[0])
                buf.extras["w_err"][i] = (16.0 / 15.0) * abs(W_next - W_of(t + dt, z_half))
            z, k1, out, W_i = z_next, k1_next, out_next, W_next
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted by the user at t = {t:.4f} s"
    except FloatingPointError as exc:
        status, message = "diverged", f"floating-point error at t = {t:.4f} s: {exc}"
    except Exception as exc:  # a controller or plant bug must not lose what was recorded
        status, message = "error", f"{type(exc).__name__}: {exc} (at t = {t:.4f} s)"
    finally:
        buf.flush()
    info = {"plant": "ode", "dt": dt, "duration": duration, **(meta or {})}
    return buf.result(status, message, info)


def _ode_floats(
    plant: ODEPlant, law: Callable[..., Any], z: list[float], c0: np.ndarray, steps: int,
    dt: float, W_fn: Callable[[float, np.ndarray], float], buf: Buffers, limit: float,
    guard: float, info: dict[str, Any],
) -> SimulationResult:
    """simulate_ode for a TaskSpaceController: the same RK4, with z as 8 Python floats.

    The controller's float core (``_law``) replaces ``__call__`` and the RK4 combinations are
    written out per component, in numpy's order of operations, so every number is the one the
    numpy formulation gives (``tests/test_hot_path.py``); the plant is called as before. The
    error estimate is on iff ``buf`` has the ``w_err`` extra.
    """
    asarray = np.array

    def field(t: float, z: list[float]) -> tuple[list[float], tuple[Any, ...]]:
        x1x, x1y, x2x, x2y, c11, c12, c21, c22 = z
        x = asarray(z[:4])
        st = plant.state(x)
        out = law(x1x, x1y, x2x, x2y, st.M.tolist(), st.J.tolist(), st.bias.tolist(),
                  c11, c12, c21, c22)
        tau, r1, r2 = out[0], out[1], out[2]
        xd = plant.rhs(t, x, asarray(tau)).tolist()
        xd += (r1 * x2x, r1 * x2y, r2 * x2x, r2 * x2y)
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
    status, message = "completed", ""
    t = 0.0
    k1, out = field(0.0, z)
    W_i = W_fn(out[3], c0)
    try:
        for i in range(steps + 1):
            t = i * dt
            tau, _, _, V, a, beta, sat = out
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
                    status, message = "diverged", msg
                    break
            k1_next, out_next = field(t + dt, z_next)
            W_next = W_fn(out_next[3], c_of(z_next))
            if w_err is not None and W_next - W_i > -guard * max(1.0, abs(W_i)):
                z_half = rk4(t, z, 0.5 * dt, k1)
                z_half = rk4(t + 0.5 * dt, z_half, 0.5 * dt, field(t + 0.5 * dt, z_half)[0])
                W_half = W_fn(field(t + dt, z_half)[1][3], c_of(z_half))
                w_err[i] = (16.0 / 15.0) * abs(W_next - W_half)
            z, k1, out, W_i = z_next, k1_next, out_next, W_next
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted by the user at t = {t:.4f} s"
    except FloatingPointError as exc:
        status, message = "diverged", f"floating-point error at t = {t:.4f} s: {exc}"
    except Exception as exc:  # a controller or plant bug must not lose what was recorded
        status, message = "error", f"{type(exc).__name__}: {exc} (at t = {t:.4f} s)"
    finally:
        buf.commit(n_rows)
        buf.flush()
    return buf.result(status, message, info)
