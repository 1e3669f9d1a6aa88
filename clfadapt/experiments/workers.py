"""Worker processes that end with their parent (sweeps, comparisons).

A cluster scheduler or ``timeout`` sends SIGTERM to the parent only; before, the pool's workers
were then orphaned (PPID 1) and slept for good on their task queue. Now:

- :func:`end_with_parent` (in the worker initializer): the kernel sends the worker SIGTERM when
  its parent dies, however it dies (``prctl(PR_SET_PDEATHSIG)``, Linux), and the worker's
  SIGTERM handler interrupts a running case (KeyboardInterrupt: it stops cleanly and is handed
  back) while the parent lives, and exits at once when it is gone or the worker is idle.
- :func:`stop_workers` (in the parent, on a signal): SIGTERM to every worker of the pool.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

__all__ = ["WorkerPool", "descendants", "end_with_parent", "kill_descendants", "stop_workers"]

_PR_SET_PDEATHSIG = 1
_PARENT: int | None = None
_BUSY: Callable[[], bool] | None = None


def _on_sigterm(signum: int, frame: Any) -> None:
    if _BUSY is not None and os.getppid() == _PARENT and _BUSY():
        raise KeyboardInterrupt  # the case stops cleanly and goes back to the parent
    os._exit(128 + signum)  # idle, or the parent is gone: nothing to hand back


def end_with_parent(busy: Callable[[], bool] | None = None) -> None:
    """In a worker: die with the parent, and stop a running case on SIGTERM (``busy()``:
    a case is running and can be interrupted; None: SIGTERM always exits at once)."""
    global _PARENT, _BUSY
    _PARENT, _BUSY = os.getppid(), busy
    signal.signal(signal.SIGTERM, _on_sigterm)
    with contextlib.suppress(OSError, ValueError):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)  # a hang-up is the parent's to handle
    if sys.platform == "linux":
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != _PARENT:  # pragma: no cover - the parent died before prctl
        os._exit(128 + signal.SIGTERM)


def _ignore(exc: BaseException) -> None:
    """``set_exception`` of a cancelled future (see :func:`stop_workers`)."""


def stop_workers(executor: Any, signum: int = signal.SIGTERM) -> None:
    """In the parent: cancel the tasks not started yet, then send ``signum`` to every live
    worker of a ProcessPoolExecutor.

    The pool's manager thread marks every pending task failed once a worker dies; on a task
    that was cancelled (by ``Executor.map`` when Ctrl-C or SIGTERM interrupted it) Python
    3.11 then raised InvalidStateError in that thread, a traceback after the one-line
    message. A cancelled future's ``set_exception`` is made a no-op first."""
    pending = getattr(executor, "_pending_work_items", None) or {}
    for item in list(pending.values()):
        fut = getattr(item, "future", None)
        if fut is not None and (fut.cancel() or fut.cancelled()):
            fut.set_exception = _ignore
    procs = getattr(executor, "_processes", None) or {}
    for proc in list(procs.values()):
        with contextlib.suppress(OSError, AttributeError, ValueError):
            if proc.is_alive() and proc.pid:
                os.kill(proc.pid, signum)


def descendants(pid: int | None = None) -> list[int]:
    """The process ids of every descendant of ``pid`` (default: this process), from /proc
    (Linux; elsewhere none)."""
    pid = os.getpid() if pid is None else pid
    children: dict[int, list[int]] = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return []
    for name in entries:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                ppid = int(f.read().rsplit(b")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        children.setdefault(ppid, []).append(int(name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _is_tracker(pid: int) -> bool:
    """multiprocessing's resource tracker: killed, it is relaunched and prints tracebacks."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return b"resource_tracker" in f.read()
    except OSError:
        return False


def kill_descendants(signum: int = signal.SIGKILL) -> None:
    """Send ``signum`` to every descendant of this process but multiprocessing's resource
    tracker (a LocalCluster's workers on SIGTERM: their own shutdown took 2-3 s)."""
    for pid in descendants():
        if not _is_tracker(pid):
            with contextlib.suppress(OSError):
                os.kill(pid, signum)


class WorkerPool(ProcessPoolExecutor):
    """A ProcessPoolExecutor whose workers end with their parent (:func:`end_with_parent`),
    and which, left by an exception (Ctrl-C, SIGTERM), stops its running workers at once
    instead of waiting for their tasks."""

    def __init__(self, max_workers: int | None = None, **kwargs: Any) -> None:
        super().__init__(max_workers=max_workers, initializer=end_with_parent, initargs=(None,),
                         **kwargs)

    def __exit__(self, et: Any, exc: Any, tb: Any) -> Any:
        if et is not None:
            stop_workers(self)
            self.shutdown(wait=False, cancel_futures=True)
        return super().__exit__(et, exc, tb)
