"""Shared fixtures."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import Phase
from hypothesis import settings as hypothesis_settings

ROOT = Path(__file__).resolve().parents[1]

# scripts/mutation.py sets CLFADAPT_MUTATION=1: a failing example is a kill, shrinking it to
# the smallest one would only cost time
hypothesis_settings.register_profile(
    "mutation", phases=(Phase.explicit, Phase.reuse, Phase.generate), database=None)
if os.environ.get("CLFADAPT_MUTATION") == "1":
    hypothesis_settings.load_profile("mutation")


@pytest.fixture(scope="module")
def arm7() -> object:
    """The shipped 7-dof arm (gravity, joint friction), ee site ``ee``; one per test module."""
    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf

    return from_mjcf(ARM7_XML, ee="ee")


@pytest.fixture(scope="module")
def arm7_smooth() -> object:
    """arm7 without its dry friction (``dof_frictionloss`` 0): the runs where the two loops'
    rounding would part at the first stick-slip; one per test module."""
    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf

    robot = from_mjcf(ARM7_XML, ee="ee")
    robot.model.dof_frictionloss[:] = 0.0
    return robot


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def strict_rerun() -> Iterator[None]:
    """Make rerun raise instead of logging a warning on bad input, so tests fail loudly."""
    import rerun as rr

    old = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(old)


@pytest.fixture(scope="module")
def built() -> None:
    """The planar compiled kernel, built once into the user's cache (seconds, the first
    time only); skips where the compiled step cannot run here (which CI fails on)."""
    from clfadapt.sim import compiled

    why = compiled.available() or compiled.ready(wait=True)
    if why is not None:
        pytest.skip(f"no compiled step here: {why}")


# Process-wide flags of the package that a test may set by calling a worker's or a background
# build's entry in-process. One left set leaks into whichever test this worker runs next (the
# stop-35 CI failure: test_kernel_cache's in-process background build left
# compiled._IN_BACKGROUND_BUILD True, and test_docs's settle-kernel test, later in the same
# xdist worker, then never waited). Checked after every test, so the test that leaks is the
# one that fails, whatever the order.
_PROCESS_FLAGS = (
    ("clfadapt.sim.compiled", "_IN_BACKGROUND_BUILD"),
    ("clfadapt.experiments.sweep", "_IN_CASE"),
    ("clfadapt.experiments.sweep", "_STOP"),
    ("clfadapt.experiments.engines", "_IN_TASK"),
    ("clfadapt.experiments.workers", "_PARENT"),
    ("clfadapt.experiments.workers", "_BUSY"),
)
_MISSING = object()


def _flags() -> dict[str, object]:
    import importlib

    # imported here (once per worker; then a lookup): a flag set by the test that first
    # imports its module is caught by that test, not by the next one
    return {f"{mod}.{name}": getattr(importlib.import_module(mod), name, _MISSING)
            for mod, name in _PROCESS_FLAGS}


@pytest.fixture(autouse=True)
def _no_leaked_process_flags() -> Iterator[None]:
    """Fail the test that leaves one of the package's process-wide flags changed."""
    before = _flags()
    yield
    after = _flags()
    leaked = sorted(k for k in before if after[k] is not before[k] and after[k] != before[k])
    for key in leaked:  # put back, so that the next test runs as it would alone
        mod, name = key.rsplit(".", 1)
        setattr(sys.modules[mod], name, before[key])
    if leaked:
        pytest.fail(f"this test left process-wide state changed: {', '.join(leaked)} "
                    "(restore it, e.g. with monkeypatch.setattr)", pytrace=False)
