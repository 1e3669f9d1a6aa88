"""Per-sample logs (one flat float table), the sink protocol, timing and divergence checks:
what every loop shares."""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.io.result import SimulationResult
from clfadapt.taskspace.controller import TaskSpaceOutput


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


SINK_EXTRAS = ("chains", "ee", "x_ref", "x_meas")  # per-sample extras a sink is given (the
# rest stay in memory); x_meas only exists with a sensor stage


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
