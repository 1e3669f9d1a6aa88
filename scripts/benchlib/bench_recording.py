"""What recording costs: ``sims/paper.py``-equivalent runs with and without the Rerun sink.

``scripts/bench_recording.py`` is the command line over :func:`run_overhead` and :func:`table`.

For each plant, ``scenarios.run`` on the seed scenario (case C1, 20 s at dt = 1e-3 by
default) with a :class:`clfadapt.io.recording.Recorder` sink built as ``sims/paper.py``
builds it (from the robot's registry entry: its actuator count, position unit, and
``mechanism`` with ``mechanism_every=10`` where it draws the chains), against the same run
with ``sink=None``. The recorded run is timed from the Recorder's construction to its
``close()`` (blueprint, static entities, every chunk, the final flush and footer), the plain run
from ``run()`` to its return; both include building the scenario (model loading). Runs are
interleaved (plain and recorded back to back, in alternating order, plants in turn); the
overhead is the median over repeats of recorded / plain - 1 of each such pair, so a slow phase
of a shared machine hits both alike (times in the table are medians). Wall clock, and CPU
time of the process (which includes the Recorder's writer thread). The target is <= 15%.

Also reported: the wall time of the file writer (``rec.close()``) and the size of the file.
For the cost of the Recorder alone on synthetic data, see
:func:`clfadapt.io.recording.bench_recording`.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from clfadapt.errors import ClfadaptError
from clfadapt.io.recording import Recorder
from clfadapt.io.summary import markdown_table
from clfadapt.run.scenarios import Scenario, plants, run

__all__ = ["TARGET_PCT", "BenchError", "plain", "recorded", "recorder_for", "run_overhead",
           "table"]

TARGET_PCT = 15.0
WARMUP_S = 0.5  # [s] length of the warm-up runs (imports, first-call costs), not counted


class BenchError(ClfadaptError):
    """A benchmark run did not complete (its plant, status and message)."""


def recorder_for(sc: Scenario, path: Path) -> Recorder:
    """The Recorder of sims/paper.py (run_one) for this scenario."""
    spec = sc.robot()
    return Recorder(path, recording_name=f"paper {sc.case} {sc.plant} {sc.law}",
                    c_true=np.asarray(sc.c_true()), n_act=2 if spec is None else spec.view.k,
                    position_unit="" if spec is None else spec.position_unit,
                    mechanism=spec is not None and spec.mechanism, mechanism_every=10,
                    spawn=False,
                    plot_position_unit="mm" if spec is not None and spec.position_unit == "m"
                    else None)


def _check(sc: Scenario, res: Any) -> None:
    if not res.completed:
        raise BenchError(f"bench_recording: {sc.plant}: {res.status}: {res.message}")


def plain(sc: Scenario, **kwargs: Any) -> dict[str, float]:
    """One run without a sink: wall and CPU seconds."""
    t0, c0 = time.perf_counter(), time.process_time()
    res = run(sc, **kwargs)
    out = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
    _check(sc, res)
    return out


def recorded(sc: Scenario, path: Path, **kwargs: Any) -> dict[str, float]:
    """One run recorded to ``path``: wall and CPU seconds, close() seconds, file size [MB]."""
    t0, c0 = time.perf_counter(), time.process_time()
    rec = recorder_for(sc, path)
    try:
        res = run(sc, sink=rec, **kwargs)
        if not res.completed:
            rec.log_event(float(res.t[-1]), f"{res.status}: {res.message}", level="error")
    finally:
        t1 = time.perf_counter()
        rec.close()
    t2 = time.perf_counter()
    _check(sc, res)
    return {"wall_s": t2 - t0, "cpu_s": time.process_time() - c0, "close_s": t2 - t1,
            "file_mb": path.stat().st_size / 1e6}


def run_overhead(repeats: int = 5, plant_names: Sequence[str] | None = None,
                 duration: float = 20.0, dt: float = 1e-3, case: str = "C1",
                 chunk: int | None = None) -> dict[str, Any]:
    """Interleaved plain and recorded runs per plant (default: every plant); the figures
    (JSON-ready) that :func:`table` prints. Raises BenchError if a run does not complete."""
    kw: dict[str, Any] = {} if chunk is None else {"chunk": chunk}
    names = list(plants() if plant_names is None else plant_names)
    scs = {pl: Scenario(case=case, plant=pl, duration=duration, dt=dt) for pl in names}
    samples: dict[str, dict[str, list[dict[str, float]]]] = {
        pl: {"plain": [], "recorded": []} for pl in names}
    with tempfile.TemporaryDirectory() as tmp:
        for pl in names:  # warm-up (imports, first-call costs), not counted
            short = Scenario(case=case, plant=pl, duration=WARMUP_S, dt=dt)
            plain(short)
            recorded(short, Path(tmp) / "warm.rrd")
        for rep in range(repeats):
            for pl in names:
                order = ("plain", "recorded") if rep % 2 == 0 else ("recorded", "plain")
                for kind in order:
                    r = (plain(scs[pl], **kw) if kind == "plain"
                         else recorded(scs[pl], Path(tmp) / f"{pl}.rrd", **kw))
                    samples[pl][kind].append(r)
    out: dict[str, Any] = {"repeats": repeats, "duration": duration, "dt": dt, "case": case,
                           "chunk": chunk, "target_pct": TARGET_PCT, "plants": {}}
    worst = 0.0
    for pl in names:
        a = samples[pl]["plain"]
        b = samples[pl]["recorded"]
        med = {k: float(np.median([r[k] for r in a])) for k in ("wall_s", "cpu_s")}
        medr = {k: float(np.median([r[k] for r in b])) for k in b[0]}
        # median over repeats of recorded / plain, each pair run back to back
        pairs = list(zip(a, b, strict=True))
        pct = 100.0 * (float(np.median([rb["wall_s"] / ra["wall_s"] for ra, rb in pairs])) - 1)
        cpu_pct = 100.0 * (float(np.median([rb["cpu_s"] / ra["cpu_s"] for ra, rb in pairs])) - 1)
        worst = max(worst, pct)
        out["plants"][pl] = {"plain": med, "recorded": medr, "overhead_pct": pct,
                             "cpu_overhead_pct": cpu_pct, "samples": samples[pl]}
    out["max_overhead_pct"] = worst
    return out


def table(out: dict[str, Any]) -> str:
    """The figures of :func:`run_overhead` as text: a heading, a markdown table, the verdict."""
    rows = []
    for pl, r in out["plants"].items():
        med, medr = r["plain"], r["recorded"]
        rows.append([pl, f"{med['wall_s']:.3f}", f"{medr['wall_s']:.3f}",
                     f"{r['overhead_pct']:.1f}%", f"{r['cpu_overhead_pct']:.1f}%",
                     f"{medr['close_s']:.3f}", f"{medr['file_mb']:.2f}"])
    md = markdown_table(["plant", "run [s]", "recorded [s]", "overhead", "cpu overhead",
                         "close [s]", "file [MB]"], rows).splitlines()
    md[1] = "|---|" + "---:|" * 6  # numbers right-aligned
    worst, target = out["max_overhead_pct"], out["target_pct"]
    lines = [
        f"recording overhead, {out['case']}, {out['duration']:g} s at dt = {out['dt']:g}, chunk "
        f"{out['chunk'] or 'default'}, medians of {out['repeats']} interleaved repeats "
        "(wall clock)",
        "",
        *md,
        "",
        f"max overhead {worst:.1f}% (target <= {target:g}%): "
        f"{'OK' if worst <= target else 'OVER'}",
    ]
    return "\n".join(lines)
