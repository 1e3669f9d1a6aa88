"""Where a sweep's tasks run: in this process, in a process pool on this machine, or on a Dask
cluster (one machine or many).

A task is ``fn(cfg, items)`` with ``items`` a list of (index, seed) cases; it returns their
records. An engine runs a list of tasks and yields each task's records as it finishes, in any
order: the sweep files them by index, so its table does not depend on the engine.

- :class:`InProcess`: one task after the other, here (the honest 1-worker baseline).
- :class:`ProcessPool`: ``workers`` forked processes; Ctrl-C interrupts the running cases.
- :class:`DaskEngine`: a ``distributed`` cluster: ``"local"`` starts a LocalCluster of
  ``workers`` single-threaded worker processes here; an address (``tcp://host:port``) joins a
  running scheduler (``dask scheduler`` and ``dask worker tcp://host:port`` on the machines).
  The workers need clfadapt installed. A worker that dies is Dask's to handle: the scheduler
  gives the tasks it held to the other workers (up to ``distributed.scheduler.allowed-failures``
  deaths per task), so nothing is lost. Needs the extra ``[cluster]``.

Deadlines: connecting to a scheduler, and each exchange with it, takes at most
``timeout_s`` (``--scheduler-timeout``, 3 s by default). Before Dask connects, a ``tcp://``
address is probed (:func:`probe_scheduler`), its whole handshake read within the deadline
and its frame table checked: a server that accepts and says nothing (it hung
for good before) or one that speaks another protocol (an HTTP server: Dask read its reply as a
3 EiB length and raised MemoryError) is a ConfigurationError, one line.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import struct
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep

__all__ = ["CONNECT_TIMEOUT_S", "DASK_ENV", "DaskEngine", "Engine", "InProcess", "ProcessPool",
           "check_scheduler", "make_engine", "probe_scheduler"]

Task = Callable[[Any, Sequence[tuple[int, int]]], list[dict[str, Any]]]
DASK_ENV = "DASK_SCHEDULER_ADDRESS"
CONNECT_TIMEOUT_S = 3.0  # [s] an unreachable scheduler is reported after this long
_ADDRESS = re.compile(r"^(tcp|tls|ws|wss|ucx)://[^\s/:]+:\d{1,5}/?$")


def _cpu_s() -> float:
    """CPU time of this process and its reaped children [s]."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class Engine:
    """Runs tasks; a context manager (``close`` frees its processes)."""

    name = "engine"
    workers = 1

    def run(self, fn: Task, cfg: Any,
            tasks: Sequence[Sequence[tuple[int, int]]]) -> Iterator[list[dict[str, Any]]]:
        raise NotImplementedError

    def cpu_s(self) -> float:
        """CPU time spent so far by this process and the engine's workers [s] (as far as the
        engine can see them)."""
        return _cpu_s()

    def describe(self) -> str:
        return f"{self.name}, {self.workers} worker(s)"

    def close(self) -> None:
        """Free the engine's resources."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InProcess(Engine):
    """Every task here, in order."""

    name = "in-process"

    def run(self, fn: Task, cfg: Any,
            tasks: Sequence[Sequence[tuple[int, int]]]) -> Iterator[list[dict[str, Any]]]:
        for items in tasks:
            yield fn(cfg, items)


# ------------------------------------------------------------------ process pool

_IN_TASK = False  # in a pool worker: a task is running (its SIGINT interrupts it)


def _on_sigint(signum: int, frame: Any) -> None:
    if _IN_TASK or sweep._IN_CASE:
        raise KeyboardInterrupt


def _init_pool_worker(stop: Any) -> None:
    sweep._init_worker(stop)  # the sweep's stop event (run_chunk reads it)
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _on_sigint)


def _pool_task(fn: Task, cfg: Any, items: Sequence[tuple[int, int]]) -> list[dict[str, Any]]:
    global _IN_TASK
    _IN_TASK = fn is not sweep.run_chunk  # run_chunk guards its own cases
    try:
        return fn(cfg, items)
    finally:
        _IN_TASK = False


class ProcessPool(Engine):
    """``workers`` forked processes on this machine (the sweep's default for workers > 1)."""

    name = "process pool"

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def run(self, fn: Task, cfg: Any,
            tasks: Sequence[Sequence[tuple[int, int]]]) -> Iterator[list[dict[str, Any]]]:
        import multiprocessing as mp

        ctx = mp.get_context("fork" if sys.platform == "linux" else None)
        stop = ctx.Event()
        with ProcessPoolExecutor(max(1, min(self.workers, len(tasks))), mp_context=ctx,
                                 initializer=_init_pool_worker, initargs=(stop,)) as ex:
            pending: set[Future[list[dict[str, Any]]]] = {
                ex.submit(_pool_task, fn, cfg, items) for items in tasks}
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        yield fut.result()
            except BaseException:  # Ctrl-C (or the consumer stopped): queued tasks end at once
                stop.set()
                from clfadapt.experiments.workers import stop_workers

                stop_workers(ex)  # running tasks stop too (SIGTERM reaches the parent only)
                ex.shutdown(wait=False, cancel_futures=True)
                raise


# ------------------------------------------------------------------ Dask

def check_scheduler(spec: str | None) -> str:
    """The scheduler to use for ``--scheduler [spec]``: ``local``, an address, or (no spec)
    the address in ``$DASK_SCHEDULER_ADDRESS``; ConfigurationError when malformed or unset."""
    if spec is None or spec == "":
        spec = os.environ.get(DASK_ENV, "")
        if not spec:
            raise ConfigurationError(f"--scheduler without an address needs ${DASK_ENV}")
    if spec.startswith(("tls://", "wss://")):
        raise ConfigurationError(
            f"scheduler {spec!r}: TLS needs a Dask security configuration (certificates), "
            "which --scheduler does not take; use tcp:// (over an SSH tunnel for a remote "
            "machine)")
    if spec == "local" or _ADDRESS.match(spec):
        port = None if spec == "local" else int(spec.rstrip("/").rsplit(":", 1)[1])
        if port is not None and not 0 < port < 65536:
            raise ConfigurationError(f"scheduler address {spec!r}: port {port} is out of range")
        return spec
    raise ConfigurationError(
        f"scheduler {spec!r}: expected 'local' or an address like tcp://HOST:PORT")


_MAX_HANDSHAKE = 1 << 24  # [B] a Dask handshake is a few hundred bytes


def probe_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """ConfigurationError unless a Dask scheduler answers at ``tcp://HOST:PORT`` within
    ``timeout_s``: it must accept, and send the start of its handshake (a Dask server writes
    first: an 8-byte length, then the frames). Other schemes are left to Dask's timeouts."""
    if not address.startswith("tcp://"):
        return
    host, _, port = address[len("tcp://"):].rstrip("/").rpartition(":")
    where = f"the Dask scheduler at {address}"
    try:
        sock = socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s)
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else type(exc).__name__
        raise ConfigurationError(f"cannot reach {where} within {timeout_s:g} s ({why})"
                                 ) from None
    with sock:
        head = b""
        try:
            while len(head) < 8:
                got = sock.recv(8 - len(head))
                if not got:
                    break
                head += got
        except TimeoutError:
            raise ConfigurationError(
                f"{where} accepted the connection but sent nothing in {timeout_s:g} s: not a "
                "Dask scheduler, or a hung one (--scheduler-timeout S waits longer)") from None
        except OSError as exc:
            raise ConfigurationError(f"{where}: {exc.strerror or type(exc).__name__}") from None
        if len(head) < 8:
            raise ConfigurationError(f"{where} closed the connection without a Dask "
                                     "handshake")
        (size,) = struct.unpack("<Q", head)
        if not 16 <= size <= _MAX_HANDSHAKE:
            raise ConfigurationError(f"{where} does not speak Dask's protocol (it sent "
                                     f"{head!r}: an HTTP or other server?)")
        # the whole handshake within the same deadline (Dask's own read of it has none):
        # a server that sends a valid length and then nothing, or garbage, is refused here
        body = b""
        deadline = time.monotonic() + timeout_s
        try:
            while len(body) < size:
                left = deadline - time.monotonic()
                if left <= 0.0:
                    raise TimeoutError
                sock.settimeout(left)
                got = sock.recv(min(65536, size - len(body)))
                if not got:
                    break
                body += got
        except TimeoutError:
            raise ConfigurationError(
                f"{where} sent the start of a handshake and then stopped: {len(body)} of "
                f"{size} bytes in {timeout_s:g} s (a hung scheduler, or not Dask; "
                "--scheduler-timeout S waits longer)") from None
        except OSError as exc:
            raise ConfigurationError(f"{where}: {exc.strerror or type(exc).__name__}") from None
    if len(body) < size or not _frames_ok(body):
        raise ConfigurationError(f"{where} sent {len(body)} bytes that are not a Dask "
                                 "handshake (its frame table does not add up)")


def _frames_ok(body: bytes) -> bool:
    """Dask's framing (``distributed.protocol.utils.unpack_frames``, partial): an 8-byte
    frame count n, n 8-byte frame lengths, then the first frames whole; the block ends on a
    frame boundary (large frames may follow it separately)."""
    if len(body) < 8:
        return False
    (n,) = struct.unpack_from("<Q", body, 0)
    if not 0 < n <= 1024 or len(body) < 8 + 8 * n:
        return False
    rest = len(body) - 8 - 8 * n
    total = 0
    for length in struct.unpack_from(f"<{n}Q", body, 8):
        if total == rest:
            return True
        total += length
    return total == rest


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigurationError(
            "--scheduler needs Dask: pip install 'clfadapt[cluster]'") from None
    return distributed


def _worker_cpu_s() -> float:
    """On a worker: its process's CPU time [s]."""
    return time.process_time()


class DaskEngine(Engine):
    """A Dask cluster: ``"local"`` (a LocalCluster of ``workers`` processes, one thread each)
    or the address of a running scheduler."""

    name = "dask"

    def __init__(self, scheduler: str, workers: int = 1,
                 connect_timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        distributed = _import_distributed()
        import dask

        if scheduler != "local":
            probe_scheduler(scheduler, connect_timeout_s)
        t = f"{connect_timeout_s:g}s"
        self._config = dask.config.set({"distributed.comm.timeouts.connect": t,
                                        "distributed.comm.retry.count": 0})
        self.timeout_s = connect_timeout_s
        self.scheduler = scheduler
        self.cluster = None
        try:
            self._connect(distributed, workers, connect_timeout_s)
        except KeyboardInterrupt:  # Ctrl-C, SIGTERM while it starts: no process is left
            if self.cluster is not None:
                self.abort()
            else:
                from clfadapt.experiments.workers import kill_descendants

                kill_descendants()
            raise

    def _connect(self, distributed: Any, workers: int, connect_timeout_s: float) -> None:
        import logging

        from clfadapt.io import signals

        scheduler = self.scheduler
        if scheduler == "local":
            # its semaphores are the tracker's to clean up after a kill (abort): quietly
            warn = "ignore::UserWarning:multiprocessing.resource_tracker"
            if warn not in sys.warnoptions:
                sys.warnoptions.append(warn)
            with signals.critical():  # a signal waits until the cluster is there to kill
                self.cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=":0",  # no clash on 8787
                    # a worker that outlives its killed scheduler by a heartbeat logs an
                    # ERROR of it; task errors still come back to the client as exceptions
                    silence_logs=logging.CRITICAL)
            address = self.cluster.scheduler_address
        else:
            address = scheduler
        try:
            self.client = distributed.Client(address, timeout=connect_timeout_s,
                                             set_as_default=False)
        except (OSError, TimeoutError, MemoryError, ValueError, TypeError,
                struct.error) as exc:  # garbage past the probe, a scheme Dask refuses
            self.close()
            raise ConfigurationError(
                f"cannot reach the Dask scheduler at {address} within "
                f"{connect_timeout_s:g} s ({type(exc).__name__})") from None
        try:
            info = self.client.sync(self.client._update_scheduler_info, n_workers=-1,
                                    callback_timeout=connect_timeout_s)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise ConfigurationError(
                f"the Dask scheduler at {address} did not answer within "
                f"{connect_timeout_s:g} s ({type(exc).__name__})") from None
        self.workers = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()) or 1
        self._cpu0 = self._workers_cpu()

    def _workers_cpu(self) -> dict[str, float]:
        try:
            return self.client.run(_worker_cpu_s)  # type: ignore[no-any-return]
        except Exception:  # a worker on its way out: its time is lost, nothing else
            return {}

    def cpu_s(self) -> float:
        now = self._workers_cpu()
        return _cpu_s() + sum(v - self._cpu0.get(k, 0.0) for k, v in now.items())

    def describe(self) -> str:
        where = "LocalCluster" if self.cluster is not None else self.scheduler
        return f"dask ({where}), {self.workers} worker thread(s)"

    def worker_pids(self) -> dict[str, int]:
        """The process id of each worker (the tests kill one)."""
        return self.client.run(os.getpid)  # type: ignore[no-any-return]

    def run(self, fn: Task, cfg: Any,
            tasks: Sequence[Sequence[tuple[int, int]]]) -> Iterator[list[dict[str, Any]]]:
        distributed = _import_distributed()
        tag = uuid.uuid4().hex[:8]
        futures = [self.client.submit(fn, cfg, list(items), key=f"clfadapt-sweep-{tag}-{i}",
                                      pure=False, retries=0)
                   for i, items in enumerate(tasks)]
        try:
            for fut in distributed.as_completed(futures, loop=self.client.loop):
                yield fut.result()
        except BaseException:
            if self.cluster is None:  # a LocalCluster's workers are killed (abort) instead
                with contextlib.suppress(Exception):
                    self.client.cancel(futures)
            raise

    def __exit__(self, et: object, exc: object, tb: object) -> None:
        if et is not None and self.cluster is not None:  # Ctrl-C, SIGTERM: at once
            self.abort()
        else:
            self.close()

    def abort(self) -> None:
        """Kill the LocalCluster's processes at once (Ctrl-C, SIGTERM): its nannies are told
        not to restart them, then they get SIGKILL (nothing of theirs is kept: the results
        came back already). Closing them the polite way took 2-3 s."""
        from distributed.core import Status

        from clfadapt.experiments.workers import kill_descendants

        for nanny in list(getattr(self.cluster, "workers", {}).values()):
            with contextlib.suppress(Exception):
                nanny.status = Status.closed  # a nanny restarts a worker that died
        kill_descendants()
        import logging

        logging.getLogger("distributed").setLevel(logging.CRITICAL)  # its news of the close
        self.close(0.05)

    def close(self, timeout_s: float | None = None) -> None:
        """Close the client (and the LocalCluster), each within ``timeout_s`` (default: the
        scheduler timeout, at least 1 s)."""
        wait = max(1.0, getattr(self, "timeout_s", 1.0)) if timeout_s is None else timeout_s
        client = getattr(self, "client", None)
        if client is not None:
            with contextlib.suppress(Exception):  # a scheduler that went away meanwhile
                client.close(timeout=wait)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=wait)
            self.cluster = None
        config = getattr(self, "_config", None)
        if config is not None:
            config.__exit__(None, None, None)
            self._config = None


def make_engine(workers: int, scheduler: str | None = None,
                timeout_s: float = CONNECT_TIMEOUT_S) -> Engine:
    """The engine for ``--workers`` and ``--scheduler`` (None: this machine's processes);
    ``timeout_s``: the deadline of each exchange with a scheduler."""
    if scheduler is not None:
        return DaskEngine(check_scheduler(scheduler), workers, timeout_s)
    return InProcess() if workers == 1 else ProcessPool(workers)
