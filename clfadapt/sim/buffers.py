"""Per-sample logs (one flat float table), the sink protocol, timing and divergence checks:
what every loop shares."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.io import signals
from clfadapt.io.memory import lazy_zeros, release_rows
from clfadapt.io.metrics import FigureSpec, RunningFigures, RunningMetrics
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
    """Number of steps for ``duration`` [s] at ``dt`` [s]; non-positive values raise, and so
    does a dt that does not divide the duration (to 1e-9 of the step count): rounding it
    silently ran ``--dt 0.4 --duration 1`` for 0.8 s."""
    if not np.isfinite(dt) or dt <= 0.0:
        raise ConfigurationError(f"time step dt must be positive, got {dt}")
    if not np.isfinite(duration) or duration <= 0.0:
        raise ConfigurationError(f"duration must be positive, got {duration}")
    ratio = duration / dt
    steps = round(ratio)
    if steps < 1 or abs(ratio - steps) > 1e-9 * max(1.0, ratio):
        lo, hi = max(1, math.floor(ratio)), max(1, math.floor(ratio)) + 1
        raise ConfigurationError(
            f"duration {duration:g} s is not a whole number of steps of dt {dt:g} s "
            f"({ratio:.6g} steps); use e.g. duration {lo * dt:g} or {hi * dt:g} s")
    return steps


SINK_EXTRAS = ("chains", "ee", "x_ref", "x_meas", "x_est")  # per-sample extras a sink is given (the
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

    Streaming (``keep=False``, or ``every`` > 1): the run is handed out chunk by chunk even
    without a sink, its metrics are accumulated per chunk (:class:`RunningMetrics`, on every
    sample), and the pages of rows already handed out are given back
    (:func:`~clfadapt.io.memory.release_rows`): memory stays bounded however long the run. The
    sink then gets, and the result keeps (with ``keep``), only samples 0, every, 2 every, ...
    and the last one; without ``keep`` the result holds the last sample and the metrics only.

    A chunk is handed to the sink at most once: ``flushed`` moves before the sink is called,
    so a sink that raises (a write error) or a signal cannot make it go out twice.
    """

    def __init__(
        self, n: int, k: int, c_true: np.ndarray, sink: Sink | None, chunk: int,
        extras: dict[str, tuple[int, ...]] | None = None,
        sink_static: dict[str, Any] | None = None, *, keep: bool = True, every: int = 1,
        figures: FigureSpec | None = None,
    ) -> None:
        if type(every) is not int or every < 1:
            raise ConfigurationError(f"log every must be an integer >= 1, got {every!r}")
        ncols = 14 + k
        self.stream = (not keep) or every > 1
        zeros = lazy_zeros if self.stream else np.zeros
        self.table = zeros((n, ncols))
        tab = self.table
        self.t = tab[:, 0]
        self.x = tab[:, 1:5]
        self.c_hat = tab[:, 5:9].reshape(n, 2, 2)  # a view: only the last axis is split
        self.tau = tab[:, 9 : 9 + k]
        self.V, self.W, self.a, self.beta = (tab[:, 9 + k + j] for j in range(4))
        self.saturated = tab[:, 13 + k]  # 0 / 1 here; bool in the result
        self.extras = {name: zeros((n, *shape)) for name, shape in (extras or {}).items()}
        self.ncols = ncols
        self.k = k
        self.keep = keep
        self.every = every
        self._kept: list[np.ndarray] = []  # streaming with keep: the kept rows, per chunk
        self._kept_extras: dict[str, list[np.ndarray]] = {name: [] for name in self.extras}
        # every sample goes through both, at the same chunk boundaries in every mode
        self.running = RunningMetrics(k)
        self.figures = RunningFigures(k, figures or FigureSpec((float("nan"),) * 2))
        self._tracked: list[tuple[np.ndarray, int]] = [(tab, 1)] + [
            (v, 1) for v in self.extras.values()]
        self._released = 0  # rows below this are given back (streaming)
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
        of the current chunk, so the sink gets the same chunks as with :meth:`record`). Each
        commit is also where a signal that was held (:mod:`clfadapt.io.signals`) stops the
        loop.
        """
        self.count = count
        if self._chunk_full():
            self.flush()
        signals.checkpoint()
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
        if self._chunk_full():
            self.flush()

    def track(self, arr: np.ndarray, per: int = 1) -> None:
        """Also give back rows of ``arr`` (row j holds sample j * per) once streamed."""
        self._tracked.append((arr, per))

    def flush(self, final: bool = False) -> None:
        """Hand rows flushed..count-1 to the sink (each row at most once); ``final``: this is
        the last call of the run (streaming: the last sample goes out even off the grid)."""
        if self.count <= self.flushed:
            return
        with signals.critical():  # the bookkeeping and the sink call are one step
            lo, hi = self.flushed, self.count
            self.flushed = hi
            rows = self.table[lo:hi]
            self.running.add(rows)
            self.figures.add(rows)
            if not self.stream:
                if self.sink is not None:
                    self._send(slice(lo, hi))
                return
            try:
                e = self.every
                sel: slice | np.ndarray = slice(lo + (-lo) % e, hi, e)
                if final and (hi - 1) % e:
                    sel = np.r_[np.arange(hi)[sel], hi - 1]
                if self.keep:
                    self._kept.append(self.table[sel].copy())
                    for name, v in self.extras.items():
                        self._kept_extras[name].append(v[sel].copy())
                if self.sink is not None:
                    self._send(sel)
            finally:
                self._release(hi - 1)

    def _send(self, s: slice | np.ndarray) -> None:
        assert self.sink is not None
        if isinstance(s, slice) and len(range(*s.indices(self.count))) == 0:
            return
        self.sink.log_columns(
            self.t[s], self.x[s], self.c_hat[s], self.tau[s], self.V[s], self.W[s],
            self.a[s], self.beta[s],
            **{k: v[s] for k, v in self.extras.items() if k in SINK_EXTRAS},
            **self.sink_static,
        )

    def _release(self, upto: int) -> None:
        """Give back the pages of rows below ``upto`` (the last row stays: the next chunk's
        metrics start from it, and the result ends with it)."""
        lo = self._released
        if upto <= lo:
            return
        for arr, per in self._tracked:
            release_rows(arr, lo // per, upto // per)
        self._released = upto

    def finish(self, end: Any, n: int | None = None) -> None:
        """The loop ended after ``n`` samples (default ``end.samples``): hand out the rest.
        A sink that fails here (a write error) or a signal becomes part of the run's end
        (``end.absorb``), so the result is still returned."""
        self.count = end.samples if n is None else n
        try:
            self.flush(final=True)
        except BaseException as exc:
            if not end.absorb(exc):
                raise

    def result(self, status: str, message: str, meta: dict[str, Any]) -> SimulationResult:
        if self.stream:
            return self._streamed_result(status, message, meta)
        n = self.count
        return SimulationResult(
            t=self.t[:n].copy(), x=self.x[:n].copy(), tau=self.tau[:n].copy(),
            c_hat=self.c_hat[:n].copy(), V=self.V[:n].copy(), W=self.W[:n].copy(),
            a=self.a[:n].copy(), beta=self.beta[:n].copy(),
            saturated=self.saturated[:n] != 0.0, c_true=self.c_true, status=status,
            message=message, extras={k: v[:n].copy() for k, v in self.extras.items()},
            meta=meta, precomputed=self.running.metrics(), figures=self.figures.figures(),
        )

    def _streamed_result(self, status: str, message: str,
                         meta: dict[str, Any]) -> SimulationResult:
        n, k = self.count, self.k
        if self.keep and self._kept:
            rows = np.concatenate(self._kept)
            extras = {name: np.concatenate(v) for name, v in self._kept_extras.items()}
        else:
            rows = self.table[n - 1:n].copy() if n else self.table[:0].copy()
            extras = {name: v[n - 1:n].copy() if n else v[:0].copy()
                      for name, v in self.extras.items()}
        m = len(rows)
        info = {**meta, "samples": n, "log_every": self.every, "kept": m}
        return SimulationResult(
            t=rows[:, 0].copy(), x=rows[:, 1:5].copy(), c_hat=rows[:, 5:9].reshape(m, 2, 2),
            tau=rows[:, 9:9 + k].copy(), V=rows[:, 9 + k].copy(), W=rows[:, 10 + k].copy(),
            a=rows[:, 11 + k].copy(), beta=rows[:, 12 + k].copy(),
            saturated=rows[:, 13 + k] != 0.0, c_true=self.c_true, status=status,
            message=message, extras=extras, meta=info, precomputed=self.running.metrics(),
            figures=self.figures.figures(),
        )


def divergence_message(x: np.ndarray, t: float, limit: float) -> str | None:
    """None while x is finite and |x| <= limit, else what happened at time t [s]."""
    if not np.all(np.isfinite(x)):
        return f"state became non-finite (NaN/Inf) at t = {t:.4f} s"
    norm = float(np.linalg.norm(x))
    if norm > limit:
        return f"state diverged: |x| = {norm:.3g} > {limit:.3g} at t = {t:.4f} s"
    return None
