"""Progress on a terminal: one carriage-return line on stderr, silent when stderr is not a tty.

- :class:`ProgressBar`: a bar over any count (sim seconds, finished cases).
- :class:`ProgressSink`: a run's sink that forwards every chunk to an inner sink (the
  recorder) and moves a bar to the chunk's last sim time.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

import numpy as np

__all__ = ["ProgressBar", "ProgressSink"]


class ProgressBar:
    """``label [#####     ] done / total unit  elapsed  eta`` on ``stream`` (stderr).

    Args:
        total: the count that means done (> 0).
        label: text before the bar.
        unit: unit of the count (" s" for sim seconds; "" for cases).
        enabled: draw it; default: only when the stream is a terminal.
    """

    def __init__(self, total: float, label: str = "", unit: str = "",
                 enabled: bool | None = None, stream: TextIO | None = None) -> None:
        self.total = float(total)
        self.label = label
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.done = 0.0
        self.t0 = time.perf_counter()
        self._width = 0

    def set(self, done: float) -> None:
        """Move the bar to ``done``."""
        self.done = float(done)
        if not self.enabled:
            return
        frac = min(1.0, self.done / self.total) if self.total > 0 else 1.0
        el = time.perf_counter() - self.t0
        eta = el / frac - el if frac > 0 else float("nan")
        bar = "#" * int(30 * frac)
        text = (f"\r  {self.label + ' ' if self.label else ''}[{bar:<30}] "
                f"{self.done:g} / {self.total:g}{self.unit}  {el:6.1f} s  eta {eta:6.1f} s ")
        self._width = max(self._width, len(text))
        self.stream.write(text)
        self.stream.flush()

    def add(self, k: float) -> None:
        """Move the bar on by ``k``."""
        self.set(self.done + k)

    def close(self) -> None:
        """Clear the line."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()


class ProgressSink:
    """A sink (``log_columns``) that shows a run's sim time and forwards to ``inner``."""

    def __init__(self, inner: Any | None, duration: float, label: str,
                 enabled: bool | None = None) -> None:
        self.inner = inner
        self.bar = ProgressBar(duration, label, " s", enabled)

    @property
    def active(self) -> bool:
        """Worth handing to a loop: it forwards to a recorder or draws a bar."""
        return self.inner is not None or self.bar.enabled

    def log_columns(self, t: np.ndarray, *args: Any, **kwargs: Any) -> None:
        if self.inner is not None:
            self.inner.log_columns(t, *args, **kwargs)
        if len(t):
            self.bar.set(float(t[-1]))

    def done(self) -> None:
        self.bar.close()
