"""Shared fixtures."""

from __future__ import annotations

import os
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
