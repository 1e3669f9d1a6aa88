"""argparse types the benchmark scripts share."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

__all__ = ["layer", "positive"]


def positive(kind: type) -> Callable[[str], Any]:
    """An argparse ``type``: ``kind(text)`` (int or float), refused in one line unless it is a
    finite number > 0 (``inf`` and ``nan`` too: a benchmark's length or count)."""
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"must be positive and finite: {text}")
        return v
    return parse


def layer(text: str) -> float | str:
    """An argparse ``type`` for an arm's boundary layer: ``auto`` (the width rule), ``rest``
    (the rest rule) or a positive width [m]."""
    return text if text in ("auto", "rest") else positive(float)(text)
