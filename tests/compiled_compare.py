"""The compiled step against the Python loop, the same bits: the run pair and the comparison
the compiled-step test files share (tests/test_compiled_estimator.py, test_compiled_detect.py,
test_compiled_governor.py)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from clfadapt.run.scenarios import Scenario, run_engine

META_BASE = ("faults", "torque_limit", "anti_windup", "commanded_over_limit", "over_after",
             "infeasible", "fault_events", "estimator", "payload", "model_error")
"""The meta rows every comparison holds equal (a file adds its own stage's)."""


def pair(sc: Scenario, **kw: Any) -> tuple[Any, Any]:
    """The Python loop's run and the compiled step's (which must run compiled)."""
    py = run_engine(sc, **kw)
    cc = run_engine(sc, compiled="wait", **kw)
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert py.meta.get("loop", "python") != "compiled"
    return py, cc


def same(py: Any, cc: Any, meta: Iterable[str] = META_BASE) -> None:
    """The same bits: every row, every extra, the status, message and the meta rows ``meta``."""
    assert (cc.status, cc.message) == (py.status, py.message)
    for name in ("t", "x", "c_hat", "tau", "V", "a", "beta", "saturated"):
        assert np.array_equal(getattr(cc, name), getattr(py, name)), name
    assert np.array_equal(cc.W, py.W, equal_nan=True)
    assert set(cc.extras) == set(py.extras)
    for name, arr in py.extras.items():
        assert np.array_equal(cc.extras[name], arr, equal_nan=True), name
    for key in meta:
        assert repr(cc.meta.get(key)) == repr(py.meta.get(key)), key
