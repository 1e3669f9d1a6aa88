"""What a run with faults, a fault mode, a torque limit or the bounded law adds to its summary.

Figures (:func:`fault_figures`), from the result alone:

- fault time: the first fault's T [s] (each fault is listed by its spec);
- detection time: the supervisor's first isolation at or after T (:func:`isolations`, from
  the run's events: a declaration the supervisor refused isolates nothing), the motor it
  isolated, and whether that was the wrong one (a motor without a fault, or before its
  fault); then when it was reversed and when a faulty motor was isolated (the correct time),
  and whether that one was taken back later (WRONGLY); "not detected" without an
  isolation. A declaration of the detector (refused or not) that names a motor without a
  fault, or comes before its fault, is a false alarm (counted);
- isolations: every isolation with its time, and its reversal's (a motor taken back);
- detectability (a detect run, per motor lost or weakened): the jump its loss makes in the
  residual at the fault against the smallest one the change test isolates along its row,
  and then the bound (isolated within the change test's lag, plus one sample) and whether it
  held; below it, "undetectable at the fault" (and "not detected" says so);
- loss crossing (the same faults): when the force the loss takes from the task first left
  the static thresholds of every other row (a loss that grows after the fault), and the
  bound from then (isolated within the change test's lag plus one sample) and whether it held;
- path feasibility (with a torque limit, where some window was infeasible): the spans where
  the command asked a motor beyond the limit on more than a third of the samples of each 1 s
  window aligned at the fault (:func:`clfadapt.sim.faults.infeasible_spans`, the threshold's
  reason there), and the share of the samples beyond it from the fault on;
- peak |X1| after the fault [m]: the largest position error from T on;
- re-settle time [s after T]: from when on |X1| stays below 2% of |X1(0)| (the position part
  of the 2% criterion), nan if never;
- largest |Chat|_F over the run (printed once, by :mod:`clfadapt.io.summary` with the
  other realism rows).

A tracking run (a reference) gets no re-settle row, as it gets no settling row.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from clfadapt.io.result import SimulationResult

__all__ = ["FaultFigures", "Isolation", "fault_figures", "fault_rows", "isolations",
           "wrong"]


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
    wrong_isolation: bool = False  # the first isolation named a motor without a fault
    correct_time: float = math.nan  # [s] first isolation of a faulty motor; nan if none
    reversals: int = 0  # motors taken back (the supervisor's "reversed" events)


class Isolation(NamedTuple):
    """One isolation of the supervisor: when, which motor, and when it was taken back."""

    t: float  # [s]
    motor: int  # 1-based
    reversed_at: float | None  # [s]; None: in force at the end


def isolations(meta: dict[str, Any]) -> list[Isolation]:
    """Every isolation of a run, in order, from its events (``meta["fault_events"]``: each
    "detected" one, closed by a later "reversed" one of its motor); a result without events
    (saved before they were kept) has the detector's declarations instead."""
    events = meta.get("fault_events")
    if events is None:
        return [Isolation(float(t), int(m), None) for t, m in meta.get("detections") or []]
    out: list[Isolation] = []
    for e in events:
        t, kind, motor = float(e[0]), str(e[1]), int(e[2])
        if kind == "detected":
            out.append(Isolation(t, motor, None))
        elif kind == "reversed":
            for i in range(len(out) - 1, -1, -1):
                if out[i].motor == motor and out[i].reversed_at is None:
                    out[i] = out[i]._replace(reversed_at=t)
                    break
    return out


def wrong(i: Isolation, meta: dict[str, Any]) -> bool:
    """Whether isolation ``i`` named a motor with no injected fault, or came before its fault
    (``meta["faults"]``: the run's fault specs)."""
    from clfadapt.sim.faults import parse_fault

    g = {f.motor: f for f in (parse_fault(s, 99) for s in meta.get("faults") or [])}.get(
        i.motor)
    return g is None or i.t < g.t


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
    false = 0
    for td, motor in res.meta.get("detections") or []:
        g = faults.get(motor)
        if g is None or td < g.t:
            false += 1
    first = _first_fault(res.meta)
    T = math.nan if first is None or not res.t.size else first[0]
    det_t, det_m, wrong, correct = math.nan, None, False, math.nan
    iso = isolations(res.meta)
    for i in iso:
        if first is None or i.t < first[0]:
            continue  # before any fault: a false alarm, no detection
        g = faults.get(i.motor)
        right = g is not None and i.t >= g.t
        if det_m is None:
            det_t, det_m, wrong = i.t, i.motor, not right
        if right:
            correct = i.t
            break
    return FaultFigures(T, det_t, det_m, false, f.peak_x1_after, f.resettle_s,
                        f.max_chat_fro, f.x1_final, wrong, correct,
                        sum(1 for i in iso if i.reversed_at is not None))


def _detection_row(res: SimulationResult, f: FaultFigures) -> str:
    """The "detection time" row of a detect run: the motor isolated first, and when that was
    the wrong one, what became of it; a right isolation taken back later says so (module
    docstring)."""
    if f.detected_motor is None:
        hidden = [d for d in res.meta.get("detectability") or [] if not d[2] >= d[3]]
        # (nothing isolated: every loss below its threshold is undetectable at its fault)
        return "not detected" + (" (undetectable at the fault: see detectability)"
                                 if hidden else "")
    from clfadapt.sim.faults import parse_fault

    faults = {g.motor: g for g in (parse_fault(s, 99) for s in res.meta.get("faults") or [])}
    iso = isolations(res.meta)
    ms = 1e3 * (f.correct_time - f.fault_time)
    right = next((i for i in iso if i.t == f.correct_time and i.motor in faults
                  and i.t >= faults[i.motor].t), None)
    undone = ("" if right is None or right.reversed_at is None else
              f"; WRONGLY reversed at {right.reversed_at:.3f} s")
    if not f.wrong_isolation:
        return (f"{f.detection_time:.3f} s (motor {f.detected_motor}, {ms:.0f} ms after the "
                f"fault{undone})")
    faulty = sorted(faults)
    was = (f"the fault was motor {faulty[0]}" if len(faulty) == 1 else
           "the faults were motors " + ", ".join(str(m) for m in faulty))
    first = next(i for i in iso if i.t == f.detection_time and i.motor == f.detected_motor)
    rev = ("never reversed" if first.reversed_at is None else
           f"reversed at {first.reversed_at:.3f} s")
    if right is None:
        then = (f"motor {faulty[0]} never isolated" if len(faulty) == 1 else
                "no faulty motor isolated")
    else:
        then = (f"motor {right.motor} isolated at {f.correct_time:.3f} s, {ms:.0f} ms after "
                f"the fault{undone}")
    return (f"{f.detection_time:.3f} s (motor {f.detected_motor} isolated: WRONG, {was}; "
            f"{rev}, {then})")


def _detectability_rows(meta: dict[str, Any]) -> list[str]:
    """Per injected motor loss of a detect run: its jump of the residual against what the
    change test isolates along its row, and the bound it must then meet
    (:meth:`~clfadapt.taskspace.fault_detect.ResidualDetector.needed_jump`)."""
    out = []
    iso = isolations(meta)
    for t, motor, lost, need, n in meta.get("detectability") or []:
        t, lost, need = float(t), float(lost), float(need)
        head = f"motor {int(motor)} at {t:.3f} s: a jump of {lost:.3g} N along its row"
        hit = next((i for i in iso if i.motor == int(motor) and t <= i.t), None)
        got = ("not isolated" if hit is None else f"isolated at {hit.t:.3f} s")
        if not lost >= need:
            out.append(f"{head}, below the {need:.3g} N the change test isolates: " + (
                "undetectable at the fault (found only if its loss grows past that)"
                if hit is None else f"no bound applies; {got}"))
            continue
        by = t + int(n) * float(meta.get("dt", 1e-3))
        ok = hit is not None and hit.t <= by + 1e-9
        out.append(f"{head} >= the {need:.3g} N the change test isolates: to be isolated "
                   f"within {int(n)} samples (by {by:.3f} s); {got}"
                   + ("" if ok else ", NOT within the bound"))
    return out


def _crossing_rows(meta: dict[str, Any]) -> list[str]:
    """Per injected motor fault of a detect run: when the force it takes from the task (for
    a stuck motor: the command less the torque it holds) first
    left the static thresholds of every other row (a loss that grows after the fault,
    :mod:`clfadapt.taskspace.fault_detect`, "A loss that grows"), and the bound it must then
    meet (isolated within the change test's lag plus one sample of that crossing)."""
    out = []
    iso = isolations(meta)
    dt = float(meta.get("dt", 1e-3))
    for tf, motor, tc, n in meta.get("loss_crossing") or []:
        tf, tc = float(tf), float(tc)
        stuck = any(str(sp).startswith(f"motor{int(motor)}:stuck@")
                    for sp in meta.get("faults") or [])
        head = (f"motor {int(motor)} {'stuck' if stuck else 'lost'} at {tf:.3f} s: its lost "
                "force")
        hit = next((i for i in iso if i.motor == int(motor) and tf <= i.t), None)
        got = "not isolated" if hit is None else f"isolated at {hit.t:.3f} s"
        if math.isnan(tc):
            out.append(f"{head} stayed inside the other rows' static thresholds" + (
                " throughout: no bound applies; not isolated" if hit is None else
                f" until then: no bound applies; {got}"))
            continue
        by = tc + int(n) * dt
        held = hit is not None and hit.t <= by + 1e-9
        out.append(f"{head} left the other rows' static thresholds at {tc:.3f} s "
                   f"(+{1e3 * (tc - tf):.0f} ms): to be isolated within {int(n)} samples "
                   f"(by {by:.3f} s); {got}" + ("" if held else ", NOT within the bound"))
    return out


def _isolations_row(meta: dict[str, Any]) -> str:
    """Every isolation and reversal with its time ("none" without one)."""
    return "; ".join(f"motor {i.motor} at {i.t:.3f} s" + (
        "" if i.reversed_at is None else f", reversed at {i.reversed_at:.3f} s")
        for i in isolations(meta)) or "none"


def _feasibility_row(meta: dict[str, Any]) -> str | None:
    """Where the path was infeasible under the torque limit (None where no window was: the
    "torque limit" row has the share of the whole run)."""
    spans = meta.get("infeasible")
    if not spans:
        return None
    from clfadapt.sim.faults import INFEASIBLE_SHARE, INFEASIBLE_WINDOW

    start, frac = meta.get("over_after", (0.0, math.nan))
    where = "; ".join(f"from t = {t0:.3f} s" + (" on" if end else f" to {t1:.3f} s")
                      for t0, t1, _, end in spans)
    frozen = ("; the adaptation frozen there (anti-windup)" if meta.get("anti_windup")
              else "")
    return (f"infeasible under the torque limit {where} (commanded beyond it on more than "
            f"{100 * INFEASIBLE_SHARE:.0f}% of each {INFEASIBLE_WINDOW:g} s window); beyond "
            f"it on {100 * frac:.1f}% of the samples from t = {start:g} s{frozen}")


def governor_row(meta: dict[str, Any]) -> str | None:
    """What the governor (``--governor``, :mod:`clfadapt.sim.governor`) did to the path's
    timing; None without it."""
    g = meta.get("governor")
    if g is None:
        return None
    if not g.get("slowed"):
        return "on, never slowed (the path ran on its own timing)"
    end = ("back on the given timing at the end" if g["lag_end_s"] < 1e-3 else
           f"{g['lag_end_s']:.2f} s behind the given timing at the end")
    return (f"the path slowed while clipped: slowest rate {g['r_min']:.2f} of the given speed "
            f"(at {g['r_min_t']:.3f} s); {end}; the same path, the error measured against "
            f"where the governed reference is")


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
        feas = _feasibility_row(meta)
        if feas is not None:
            rows.append(("path feasibility", feas))
        gov = governor_row(meta)
        if gov is not None:
            rows.append(("time scaling", gov))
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
            det = _detection_row(res, f)
        elif mode == "known":
            det = f"told at {f.fault_time:g} s"
        else:
            det = "not told (mode none)"
        rows.append(("detection time", det))
        rows.append(("peak |X1| after it", f"{1e3 * f.peak_x1_after:.4g} mm"
                     if meta.get("plant") == "manipulator" else f"{f.peak_x1_after:.4g}"))
        rows.append(("|X1| at end", f"{1e3 * f.x1_final:.4g} mm"
                     if meta.get("plant") == "manipulator" else f"{f.x1_final:.4g}"))
        if not meta.get("reference"):  # a tracking run: no settling row (its RMS rows)
            rows.append(("re-settle time", "not re-settled" if math.isnan(f.resettle_s)
                         else f"{f.resettle_s:.3f} s after the fault (|X1| < 2% of |X1(0)|)"))
    if mode == "detect":
        rows.append(("isolations", _isolations_row(meta)))
        rows.extend(("detectability", r) for r in _detectability_rows(meta))
        rows.extend(("loss crossing", r) for r in _crossing_rows(meta))
        rows.append(("false alarms", f"{f.false_alarms} (largest |r| / bound before any "
                     f"declaration: {meta.get('detector_max_ratio', math.nan):.3f})"))
        if "detector_c_bound" in meta:
            rows.append(("assumed |C|_F", f"<= {meta['detector_c_bound']:g} (--chat-bound: "
                         "the detector's thresholds)"))
    for e in meta.get("fault_events") or []:
        rows.append(("event", f"t = {e[0]:.3f} s: {e[3]}"))
    return rows
