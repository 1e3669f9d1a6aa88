"""Metrics of a SimulationResult."""

from __future__ import annotations

import math

import numpy as np

from clfadapt.io.result import settling_time


def test_settling_time() -> None:
    t = np.arange(6.0)
    assert settling_time(t, np.array([1.0, 0.5, 0.01, 0.01, 0.01, 0.01])) == 2.0
    assert settling_time(t, np.array([1.0, 0.5, 0.01, 0.5, 0.01, 0.01])) == 4.0
    assert math.isnan(settling_time(t, np.array([1.0, 0.5, 0.4, 0.3, 0.2, 0.01])))
    assert math.isnan(settling_time(t, np.array([1.0, 0.5, 0.4, 0.3, 0.2, 0.1])))
    assert settling_time(t, np.zeros(6)) == 0.0
