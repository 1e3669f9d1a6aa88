"""SIGINT, SIGTERM and SIGHUP: one clean stop, never in the middle of a write.

A cluster scheduler or ``timeout`` sends SIGTERM, a closed terminal SIGHUP, Ctrl-C SIGINT; all
three end a run the same way: the loop stops at the step it is in, the recording is finalized,
the summary printed, and the exit status is 128 + the signal (130, 143, 129).

:func:`handling` installs the handler (main thread only). The handler records the first signal
and raises :class:`Interrupted` (a KeyboardInterrupt) where that is safe:

- inside :func:`critical` (a chunk being written to the recording) the raise waits until the
  section ends, so a chunk is written whole or not at all (no duplicate or half rows);
- with ``defer=True`` (the run command), only while a simulation loop runs (:func:`arm`, which
  :class:`~clfadapt.sim.epilogue.RunEnd` calls): a signal during the setup, the npz or the
  summary is kept, and the caller reads it with :func:`received` when it is done. One that came
  during the setup is raised at the loop's first :func:`checkpoint` (each chunk).

Without :func:`handling` (a library caller), :func:`critical` still holds off Python's default
SIGINT (KeyboardInterrupt) for the length of the section.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

__all__ = ["HANDLED", "Interrupted", "arm", "armed", "checkpoint", "critical", "disarm",
           "exit_code", "handling", "received", "signal_name"]

HANDLED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:  # pragma: no cover
        return f"signal {signum}"


def exit_code(signum: int) -> int:
    """128 + the signal: 130 SIGINT, 143 SIGTERM, 129 SIGHUP."""
    return 128 + int(signum)


class Interrupted(KeyboardInterrupt):
    """A handled signal stopped the run; ``signum`` says which."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal_name(signum))
        self.signum = int(signum)


class _State:
    def __init__(self) -> None:
        self.installed = False
        self.defer = False
        self.received: int | None = None
        self.pending = False
        self.armed = 0
        self.critical = 0


_S = _State()


def _may_raise() -> bool:
    return _S.critical == 0 and (not _S.defer or _S.armed > 0)


def _handler(signum: int, frame: FrameType | None) -> None:
    if _S.received is None:
        _S.received = signum
    if _may_raise():
        _S.pending = False
        raise Interrupted(signum)
    _S.pending = True


def _raise_pending() -> None:
    if _S.pending and _may_raise():
        _S.pending = False
        raise Interrupted(_S.received or signal.SIGINT)


def received() -> int | None:
    """The first handled signal since :func:`handling` began, or None."""
    return _S.received


@contextlib.contextmanager
def handling(defer: bool = False) -> Iterator[None]:
    """Handle SIGINT, SIGTERM and SIGHUP for the length of the block (then restore, and
    forget what was received: read :func:`received` inside the block).

    ``defer``: raise only while a loop is armed; elsewhere just record the signal."""
    if threading.current_thread() is not threading.main_thread():  # pragma: no cover
        yield
        return
    previous = {s: signal.getsignal(s) for s in HANDLED}
    _S.__init__()
    _S.installed, _S.defer = True, defer
    try:
        for s in HANDLED:
            if previous[s] is not signal.SIG_IGN:  # nohup, `cmd &`: an ignored signal stays so
                signal.signal(s, _handler)
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        _S.__init__()


def arm() -> None:
    """A simulation loop starts: a signal may stop it from now on (one that came before is
    raised at its next :func:`checkpoint`)."""
    _S.armed += 1


def disarm() -> None:
    """The loop has ended."""
    _S.armed = max(0, _S.armed - 1)


@contextlib.contextmanager
def armed() -> Iterator[None]:
    """:func:`arm` for the length of the block."""
    arm()
    try:
        yield
    finally:
        disarm()


def checkpoint() -> None:
    """Raise a signal that was held, if it may be raised here (e.g. at each chunk)."""
    if _S.pending:
        _raise_pending()


@contextlib.contextmanager
def critical() -> Iterator[None]:
    """A write that must not be cut: a signal is held until the block ends, then raised."""
    if _S.installed:
        _S.critical += 1
        try:
            yield
        finally:
            _S.critical -= 1
        _raise_pending()
        return
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    got: list[int] = []
    signal.signal(signal.SIGINT, lambda s, f: got.append(s))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if got:
        raise KeyboardInterrupt
