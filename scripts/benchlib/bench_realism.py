"""What each sensing and model feature costs per step of the manipulator's closed loop.

Each item is a whole ``run_engine`` of the manipulator (C1, default start) with one feature on,
timed over ``duration`` seconds of sim time. The view is built outside the timed part; the rest
of the run's setup (the controller, a nominal model copy, the sensor: about 1 ms) is inside it,
as in what ``sims/paper.py`` does. The items run in turn, one run each per round,
``rounds`` times, so that slow phases of a shared machine hit them alike. Reported: the median
over rounds of us per step, and of the ratio to the feature-off run of the same round.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from clfadapt.run.scenarios import Scenario, prepare_view, run_engine

ITEMS: dict[str, dict[str, Any]] = {
    "off (today)": {},
    "noise": {"noise": (1e-5, 1e-3)},
    "encoder 2^16": {"encoder": 2**16},
    "noise + projection": {"noise": (1e-5, 1e-3), "adapt_guard": "projection"},
    "noise + sigma": {"noise": (1e-5, 1e-3), "adapt_guard": "sigma"},
    "noise + deadzone": {"noise": (1e-5, 1e-3), "adapt_guard": "deadzone"},
    "model error 10%": {"model_error": 10.0},
    "payload 0.5 kg": {"payload": (0.5, 0.5)},
    "boundary layer": {"boundary_layer": 1e-3},
}


def measure(duration: float = 2.0, rounds: int = 5,
            clock: Callable[[], float] = time.process_time) -> list[dict[str, Any]]:
    """[{item, us_per_step, ratio}] for every item of :data:`ITEMS`."""
    per: dict[str, list[float]] = {k: [] for k in ITEMS}
    ratio: dict[str, list[float]] = {k: [] for k in ITEMS}
    steps = round(duration / 1e-3) + 1
    for _ in range(rounds):
        this: dict[str, float] = {}
        for name, kw in ITEMS.items():
            sc = Scenario(plant="manipulator", duration=duration, **kw)
            view = prepare_view(sc)
            t0 = clock()
            res = run_engine(sc, view=view)
            this[name] = (clock() - t0) / steps * 1e6
            assert res.completed, res.message
        for name in ITEMS:
            per[name].append(this[name])
            ratio[name].append(this[name] / this["off (today)"])
    return [{"item": k, "us_per_step": float(np.median(per[k])),
             "ratio": float(np.median(ratio[k]))} for k in ITEMS]


def table(rows: list[dict[str, Any]]) -> str:
    lines = ["| feature | us/step | x off |", "|---|---:|---:|"]
    lines += [f"| {r['item']} | {r['us_per_step']:.1f} | {r['ratio']:.2f} |" for r in rows]
    return "\n".join(lines)
