"""A sum of floats whose bits do not depend on the Python version.

CPython 3.11's ``sum()`` of floats adds left to right; from 3.12 on it compensates
(Neumaier's algorithm), so the same list can sum to different bits. The compiled kernels
(:mod:`clfadapt.taskspace.law_compiled`, :mod:`clfadapt.taskspace.detect_compiled`,
:mod:`clfadapt.sim.compiled_kernel`) add left to right; the readable Python code they mirror
calls :func:`fsum_lr` instead of ``sum()`` wherever it adds floats, so both agree on every
version (``tests/test_compiled_more.py`` checks that no such ``sum()`` is left).
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["fsum_lr"]


def fsum_lr(xs: Iterable[float]) -> float:
    """The floats ``xs`` added left to right, from the int 0 as ``sum()`` starts:
    ``((0 + x0) + x1) + ...``, rounded after each addition (Python 3.11's ``sum()``, bit for
    bit; 0 for an empty iterable)."""
    s: float = 0
    for x in xs:
        s = s + x
    return s
