"""The one way every loop ends: what stopped it, when, and in which words.

Each loop runs its steps inside ``with RunEnd() as end:``, sets ``end.t`` as it goes and
calls :meth:`RunEnd.stop` for a stop it detects itself (a divergence, a bad engine state).
An exception ends the run too, with a status the result keeps; nothing recorded is lost,
because the loop's own ``finally`` flushes its buffers after the ``with`` block:

- ``KeyboardInterrupt`` -> ``interrupted`` (also SIGTERM and SIGHUP, through
  :mod:`clfadapt.io.signals`, which RunEnd arms for the length of the loop);
- ``FloatingPointError`` -> ``diverged``;
- a :class:`~clfadapt.errors.ClfadaptError` (e.g. a singular configuration) -> ``error``;
- an ``OSError`` (the recording could not be written: ENOSPC, EIO) -> ``error``, naming it;
- any other ``Exception`` (a controller bug) -> ``error``, naming the exception type.

``SystemExit`` and other ``BaseException`` pass through.
"""

from __future__ import annotations

from types import TracebackType

from clfadapt.errors import ClfadaptError
from clfadapt.io import signals

__all__ = ["RunEnd"]


class RunEnd:
    """Status and message of a run; a context manager that turns exceptions into a stop.

    Attributes:
        status: ``completed``, ``diverged``, ``interrupted`` or ``error``.
        message: what happened, with the sim time [s]; empty when completed.
        t: the sim time [s] of the step in progress (the loop keeps it current).
        samples: the number of samples the loop has written so far.
    """

    __slots__ = ("message", "samples", "status", "t")

    def __init__(self) -> None:
        self.status = "completed"
        self.message = ""
        self.t = 0.0
        self.samples = 0

    def stop(self, status: str, message: str) -> None:
        """Record a stop the loop detected itself (it then leaves its loop)."""
        self.status, self.message = status, message

    def __enter__(self) -> RunEnd:
        signals.arm()
        return self

    def __exit__(self, et: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        signals.disarm()
        if et is None or exc is None:
            return False
        return self.absorb(exc)

    def absorb(self, exc: BaseException) -> bool:
        """Turn ``exc`` into the run's end (True), or leave it to propagate (False). A stop
        that came first keeps its status; the new cause is added to its message."""
        first = (self.status, self.message) if self.status != "completed" else None
        if not self._classify(exc):
            return False
        if first is not None:
            self.status, self.message = first[0], f"{first[1]}; then {self.message}"
        return True

    def _classify(self, exc: BaseException) -> bool:
        at = f"at t = {self.t:.4f} s"
        if isinstance(exc, signals.Interrupted) and exc.signum != signals.signal.SIGINT:
            self.stop("interrupted", f"interrupted by {signals.signal_name(exc.signum)} {at}")
        elif isinstance(exc, KeyboardInterrupt):
            self.stop("interrupted", f"interrupted by the user {at}")
        elif isinstance(exc, FloatingPointError):
            self.stop("diverged", f"floating-point error {at}: {exc}")
        elif isinstance(exc, ClfadaptError):
            self.stop("error", f"{exc} ({at})")
        elif isinstance(exc, OSError):
            self.stop("error", f"write error {at}: {exc}")
        elif isinstance(exc, Exception):  # a controller or plant bug must not lose the log
            self.stop("error", f"{type(exc).__name__}: {exc} ({at})")
        else:
            return False
        return True
