"""What a run with faults, a fault mode, a torque limit or the bounded law adds to its summary.

Figures (:func:`fault_figures`), from the result alone:

- fault time: the first fault's T [s] (each fault is listed by its spec);
- detection time: the first declaration of the faulty motor at or after its T, or
  "not detected"; a declaration of a motor without a fault, or before its fault, is a false
  alarm (counted);
- peak |X1| after the fault [m]: the largest position error from T on;
- re-settle time [s after T]: from when on |X1| stays below 2% of |X1(0)| (the position part
  of the 2% criterion), nan if never;
- largest |Chat|_F over the run.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from clfadapt.io.result import SimulationResult

__all__ = ["FaultFigures", "fault_figures", "fault_rows"]


class FaultFigures(NamedTuple):
    """The fault figures of one run (nan / None where they do not apply)."""

    fault_time: float  # [s] of the first fault; nan without faults
    detection_time: float  # [s] first correct detection; nan if none
    detected_motor: int | None  # 1-based
    false_alarms: int  # declarations that name a healthy motor (or come before its fault)
    peak_x1_after: float  # [m] max |X1| from the fault on
    resettle_s: float  # [s after the fault]; nan if never
    max_chat_fro: float  # max over t of |Chat|_F
    x1_final: float  # |X1| at the end [m]


def _first_fault(meta: dict[str, Any]) -> tuple[float, int] | None:
    from clfadapt.sim.faults import parse_fault

    specs = meta.get("faults") or []
    if not specs:
        return None
    faults = sorted((parse_fault(s, 99) for s in specs), key=lambda f: f.t)
    return faults[0].t, faults[0].motor


def fault_figures(res: SimulationResult) -> FaultFigures:
    """The figures of the module docstring; the |X1| and Chat figures are the run's own, over
    every sample (:func:`clfadapt.io.metrics.figures_of`)."""
    from clfadapt.io.metrics import figures_of
    from clfadapt.sim.faults import parse_fault

    f = figures_of(res)
    faults = {g.motor: g for g in (parse_fault(s, 99) for s in res.meta.get("faults") or [])}
    det_t, det_m, false = math.nan, None, 0
    for td, motor in res.meta.get("detections") or []:
        g = faults.get(motor)
        if g is None or td < g.t:
            false += 1
        elif det_m is None:
            det_t, det_m = float(td), motor
    first = _first_fault(res.meta)
    T = math.nan if first is None or not res.t.size else first[0]
    return FaultFigures(T, det_t, det_m, false, f.peak_x1_after, f.resettle_s,
                        f.max_chat_fro, f.x1_final)


def fault_rows(res: SimulationResult) -> list[tuple[str, str]]:
    """Summary rows for a run with this module's features (empty for any other run)."""
    meta = res.meta
    if "faults" not in meta:
        return []
    rows: list[tuple[str, str]] = []
    f = fault_figures(res)
    specs = meta.get("faults") or []
    mode = meta.get("fault_mode", "none")
    limit = meta.get("torque_limit")
    if limit is not None:
        over = ""
        frac = meta.get("commanded_over_limit")  # counted at every sample by the motors
        cmd = res.extras.get("tau_cmd")
        if frac is None and cmd is not None and cmd.size:  # a result saved before that
            frac = float(np.mean(np.any(np.abs(cmd) > limit, axis=1)))
        if frac is not None and frac == frac:
            over = f" (commanded beyond it {100 * frac:.1f}% of samples)"
        rows.append(("torque limit", f"{limit:g} N m per motor, enforced by the plant{over}"))
    if meta.get("law") == "prop1-bounded" and res.t.size:
        rows.append(("bounded law", f"Lin-Sontag, saturated (outside the certified set) "
                     f"{100 * res.metrics().saturated_fraction:.1f}% of samples"))
    if meta.get("bounded_region"):
        rows.append(("bounded region", str(meta["bounded_region"])))
    if specs or mode != "none":
        rows.append(("faults / mode", f"{', '.join(specs) or 'none'} / {mode}"))
    if specs:
        rows.append(("fault time", f"{f.fault_time:g} s"))
        if mode == "detect":
            det = ("not detected" if f.detected_motor is None else
                   f"{f.detection_time:.3f} s (motor {f.detected_motor}, "
                   f"{1e3 * (f.detection_time - f.fault_time):.0f} ms after the fault)")
        elif mode == "known":
            det = f"told at {f.fault_time:g} s"
        else:
            det = "not told (mode none)"
        rows.append(("detection time", det))
        rows.append(("peak |X1| after it", f"{1e3 * f.peak_x1_after:.4g} mm"
                     if meta.get("plant") == "manipulator" else f"{f.peak_x1_after:.4g}"))
        rows.append(("|X1| at end", f"{1e3 * f.x1_final:.4g} mm"
                     if meta.get("plant") == "manipulator" else f"{f.x1_final:.4g}"))
        rows.append(("re-settle time", "not re-settled" if math.isnan(f.resettle_s)
                     else f"{f.resettle_s:.3f} s after the fault (|X1| < 2% of |X1(0)|)"))
    if mode == "detect":
        rows.append(("false alarms", f"{f.false_alarms} (largest |r| / bound before any "
                     f"declaration: {meta.get('detector_max_ratio', math.nan):.3f})"))
        if "detector_c_bound" in meta:
            rows.append(("assumed |C|_F", f"<= {meta['detector_c_bound']:g} (--chat-bound: "
                         "the detector's thresholds)"))
    rows.append(("largest |Chat|_F", f"{f.max_chat_fro:.4g}"))
    for e in meta.get("fault_events") or []:
        rows.append(("event", f"t = {e[0]:.3f} s: {e[3]}"))
    return rows
