"""The one way every loop ends: what stopped it, when, and in which words.

Each loop runs its steps inside ``with RunEnd() as end:``, sets ``end.t`` as it goes and
calls :meth:`RunEnd.stop` for a stop it detects itself (a divergence, a bad engine state).
An exception ends the run too, with a status the result keeps; nothing recorded is lost,
because the loop's own ``finally`` flushes its buffers after the ``with`` block:

- ``KeyboardInterrupt`` -> ``interrupted``;
- ``FloatingPointError`` -> ``diverged``;
- a :class:`~clfadapt.errors.ClfadaptError` (e.g. a singular configuration) -> ``error``;
- any other ``Exception`` (a controller bug) -> ``error``, naming the exception type.

``SystemExit`` and other ``BaseException`` pass through.
"""

from __future__ import annotations

from types import TracebackType

from clfadapt.errors import ClfadaptError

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
        return self

    def __exit__(self, et: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        if et is None or exc is None:
            return False
        at = f"at t = {self.t:.4f} s"
        if isinstance(exc, KeyboardInterrupt):
            self.stop("interrupted", f"interrupted by the user {at}")
        elif isinstance(exc, FloatingPointError):
            self.stop("diverged", f"floating-point error {at}: {exc}")
        elif isinstance(exc, ClfadaptError):
            self.stop("error", f"{exc} ({at})")
        elif isinstance(exc, Exception):  # a controller or plant bug must not lose the log
            self.stop("error", f"{type(exc).__name__}: {exc} ({at})")
        else:
            return False
        return True
