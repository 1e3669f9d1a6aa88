"""What a run with motor faults adds to its Rerun recording (after the run, from its result).

Entities (timeline ``sim_time``)::

    events                                  the fault (error), the controller told / an
                                            isolation / a motor taken back / a declaration
                                            refused / cond warnings (warn, info); an isolation
                                            of a motor without an injected fault (or before
                                            it), flagged WRONG right after it (error);
                                            where the path became infeasible under the
                                            torque limit (warn)
    health/motorK                           motor K's true health: 1 healthy, G under a gain
                                            fault, 0 off or stuck (its torque no longer follows)
    health/believed/motorK                  what the controller believes: markers in a
                                            lighter motor colour (every ``_BELIEVED_EVERY``
                                            of the run, staggered by motor, and at each
                                            change), over the true line, never hidden by it
    tau/commanded/tauK                      what the controller commanded to motor K, where it
                                            differs from what was delivered (thin, light)
    tau/limit/{upper,lower}                 the per-motor torque limit +-B (grey)
    mechanism/world/dead_chains             the chain of a failed motor from its fault time on:
                                            grey, thicker, drawn over its normal colour
    mechanism/world/dead_motors             a red mark on the base joint of a failed motor

The time-series grid gets a "Motor health" panel (``Recorder.add_series_panel``). Its true
lines are drawn wider for lower motor numbers (motor 1 widest), so that motors of equal
health (all 1 before a fault) show as nested lines of their colours, not one line.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from clfadapt.io.fault_summary import isolations, wrong
from clfadapt.io.recording import motor_color, motor_color_light
from clfadapt.io.result import SimulationResult

__all__ = ["log_faults"]

_BELIEVED_EVERY = 1 / 80
"""Believed health: a marker every this fraction of the run (and at each change)."""

_EVENT_LEVEL = {"told": "info", "detected": "warn", "reversed": "warn", "not-isolated": "warn",
                "cond-warning": "warn", "cond-clear": "info", "infeasible": "warn",
                "governor": "info"}


def log_faults(rec: Any, res: SimulationResult, mechanism_every: int = 10) -> None:
    """Log the fault entities of ``res`` into the open ``rec`` (a Recorder); nothing when the
    run had no faults, fault mode or limit. ``mechanism_every``: the engine loop's drawing
    decimation (rows of ``extras["chains"]`` with i % every == 0 hold the chains)."""
    from clfadapt.sim.faults import FaultKind, parse_fault

    meta = res.meta
    if "faults" not in meta or res.t.size == 0:
        return
    faults = [parse_fault(s, 99) for s in meta.get("faults") or []]
    for f in faults:
        rec.log_event(f.t, f"fault: {f.spec()} (injected)", "error")
    iso = iter(isolations(meta))  # one per "detected" event, in the same order
    for e in meta.get("fault_events") or []:
        rec.log_event(float(e[0]), str(e[3]), _EVENT_LEVEL.get(str(e[1]), "info"))
        if str(e[1]) == "detected":
            i = next(iso)
            if wrong(i, meta):  # judged against the injected faults
                was = ", ".join(f.spec() for f in faults) or "none"
                fate = ("never reversed" if i.reversed_at is None else
                        f"reversed at {i.reversed_at:.3f} s")
                rec.log_event(i.t, f"summary: the isolation of motor {i.motor} at {i.t:.3f} s "
                              f"was WRONG (injected: {was}); {fate}", "error")
    t = res.t
    cmd = res.extras.get("tau_cmd")
    if cmd is not None and hasattr(rec, "log_commanded_torque"):
        rec.log_commanded_torque(t, cmd, res.tau)
    limit = meta.get("torque_limit")
    if limit is not None and hasattr(rec, "log_torque_limit"):
        rec.log_torque_limit(t, float(limit))
    health = res.extras.get("health")
    believed = res.extras.get("health_believed")
    if health is not None:
        # legend bottom left: empty until the first fault (every motor healthy at 1 before)
        rec.add_series_panel("health", "Motor health (1 healthy, 0 dead; lines: true, "
                             "wider for motor 1; markers: believed)", rrb.Corner2D.LeftBottom)
        k = health.shape[1]
        for j in range(k):
            color = motor_color(j)  # chain j's and tau_j's colour
            path = f"health/motor{j + 1}"
            rec.log_static(path, rr.SeriesLines(names=f"motor {j + 1}", colors=[color],
                                                widths=2.0 + 3.0 * (k - 1 - j)))
            rec.send_columns(path, t, rr.Scalars.columns(scalars=health[:, j]))
            if believed is not None:
                bpath = f"health/believed/motor{j + 1}"
                keep = _believed_rows(t, believed[:, j], j, k)
                # the same name: one legend entry per motor, not two; lighter, so that the
                # markers show on the motor's own true line where the two agree
                rec.log_static(bpath, rr.SeriesPoints(names=f"motor {j + 1}",
                                                      colors=[motor_color_light(j)],
                                                      markers=["circle"], marker_sizes=[3.5]))
                rec.send_columns(bpath, t[keep],
                                 rr.Scalars.columns(scalars=believed[keep, j]))
    chains = res.extras.get("chains")
    if chains is None or not getattr(rec, "mechanism", False):
        return
    dead = [f for f in faults if f.kind is not FaultKind.GAIN or f.gain == 0.0]
    if not dead:
        return
    every = max(1, int(mechanism_every))
    drawn = np.arange(0, t.size, every)
    rec.log_static("mechanism/world/dead_chains", rr.LineStrips2D.from_fields(
        colors=[(115, 115, 115)], radii=rr.Radius.ui_points(4.0), draw_order=25.0,
        labels=[f"chain {f.motor}: motor {f.motor} {f.kind.value}" for f in dead],
        show_labels=True))
    rows, times = [], []
    for i in drawn:
        on = [f for f in dead if t[i] >= f.t]
        if on:
            rows.append(np.stack([chains[i, f.index] for f in on]).astype(np.float32))
            times.append(t[i])
    if rows:
        sizes = [r.shape[0] for r in rows]
        strips = rr.LineStrips2D.columns(strips=np.concatenate(rows)).partition(sizes)
        rec.send_columns("mechanism/world/dead_chains", np.array(times), strips)
        rec.log_static("mechanism/world/dead_motors", rr.Points2D.from_fields(
            colors=[(220, 30, 30)], radii=rr.Radius.ui_points(7.0), draw_order=45.0))
        k0 = drawn[0]  # the bases A_j do not move: any drawn row has them
        mt, marks = [], []
        for T in sorted({f.t for f in dead}):
            after = drawn[t[drawn] >= T]
            if after.size == 0:
                continue
            mt.append(t[after[0]])
            marks.append(np.stack([chains[k0, f.index, 0] for f in dead if f.t <= T]))
        if marks:
            pts = np.concatenate(marks).astype(np.float32)
            rec.send_columns("mechanism/world/dead_motors", np.array(mt),
                             rr.Points2D.columns(positions=pts).partition(
                                 [m.shape[0] for m in marks]))


def _believed_rows(t: np.ndarray, b: np.ndarray, j: int = 0, k: int = 1) -> np.ndarray:
    """Indices of motor j's (of k) believed-health markers: evenly spaced (``_BELIEVED_EVERY``
    of the run, shifted by j / k of that step, so that the markers of motors of equal belief
    alternate instead of covering each other), the last sample, and each change (the sample
    before it and the one at it)."""
    n = t.size
    if n == 0:
        return np.zeros(0, dtype=int)
    step = max(1, round(n * _BELIEVED_EVERY))
    change = np.flatnonzero(np.diff(b) != 0)
    rows = np.concatenate([np.arange(j * step // max(1, k), n, step), [n - 1], change,
                           change + 1])
    return np.unique(rows)
