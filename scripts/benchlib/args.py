"""argparse types the benchmark scripts share."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

__all__ = ["positive"]


def positive(kind: type) -> Callable[[str], Any]:
    """An argparse ``type``: ``kind(text)`` (int or float), refused in one line unless it is a
    number and > 0."""
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be positive: {text}")
        return v
    return parse
