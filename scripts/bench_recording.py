"""What recording costs: ``sims/paper.py``-equivalent runs with and without the Rerun sink.

Usage::

    python scripts/bench_recording.py [--repeats 5] [--plants ode,mujoco,manipulator]
                                      [--duration 20] [--dt 1e-3] [--case C1] [--json PATH]

For each plant, ``scenarios.run`` on the seed scenario (case C1, 20 s at dt = 1e-3 by
default) with a :class:`clfadapt.io.recording.Recorder` sink built exactly as ``sims/paper.py``
builds it (``mechanism`` and ``mechanism_every=10`` on the manipulator), against the same run
with ``sink=None``. The recorded run is timed from the Recorder's construction to its
``close()`` (blueprint, static entities, every chunk, the final flush and footer), the plain run
from ``run()`` to its return; both include building the scenario (model loading). Runs are
interleaved (plain and recorded back to back, in alternating order, plants in turn); the
overhead is the median over repeats of recorded / plain - 1 of each such pair, so a slow phase
of a shared machine hits both alike (times in the table are medians). Wall clock, and CPU
time of the process (which includes the Recorder's writer thread). The target is <= 15%.

Also printed: the wall time of the file writer (``rec.close()``) and the size of the file.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from clfadapt.io.recording import Recorder
from clfadapt.paper.scenarios import PLANTS, Scenario, run

TARGET_PCT = 15.0


def recorder_for(sc: Scenario, path: Path) -> Recorder:
    """The Recorder of sims/paper.py (run_one) for this scenario."""
    pm = sc.plant == "manipulator"
    return Recorder(path, recording_name=f"paper {sc.case} {sc.plant} {sc.law}",
                    c_true=np.asarray(sc.c_true()), n_act=3 if pm else 2,
                    position_unit="m" if pm else "", mechanism=pm, mechanism_every=10,
                    spawn=False)


def plain(sc: Scenario, **kwargs: Any) -> dict[str, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    res = run(sc, **kwargs)
    out = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
    if not res.completed:
        raise SystemExit(f"bench_recording: {sc.plant}: {res.status}: {res.message}")
    return out


def recorded(sc: Scenario, path: Path, **kwargs: Any) -> dict[str, float]:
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
    if not res.completed:
        raise SystemExit(f"bench_recording: {sc.plant}: {res.status}: {res.message}")
    return {"wall_s": t2 - t0, "cpu_s": time.process_time() - c0, "close_s": t2 - t1,
            "file_mb": path.stat().st_size / 1e6}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--plants", default=",".join(PLANTS))
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--case", default="C1")
    p.add_argument("--chunk", type=int, default=None,
                   help="samples per sink call (default: simulate_ode's / simulate_engine's)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    kw: dict[str, Any] = {} if args.chunk is None else {"chunk": args.chunk}
    plants = [s for s in args.plants.split(",") if s]
    scs = {pl: Scenario(case=args.case, plant=pl, duration=args.duration, dt=args.dt)
           for pl in plants}
    samples: dict[str, dict[str, list[dict[str, float]]]] = {
        pl: {"plain": [], "recorded": []} for pl in plants}
    with tempfile.TemporaryDirectory() as tmp:
        for pl in plants:  # warm-up (imports, first-call costs), not counted
            short = Scenario(case=args.case, plant=pl, duration=0.5, dt=args.dt)
            plain(short)
            recorded(short, Path(tmp) / "warm.rrd")
        for rep in range(args.repeats):
            for pl in plants:
                order = ("plain", "recorded") if rep % 2 == 0 else ("recorded", "plain")
                for kind in order:
                    r = (plain(scs[pl], **kw) if kind == "plain"
                         else recorded(scs[pl], Path(tmp) / f"{pl}.rrd", **kw))
                    samples[pl][kind].append(r)
    out: dict[str, Any] = {"repeats": args.repeats, "duration": args.duration, "dt": args.dt,
                           "case": args.case, "chunk": args.chunk, "target_pct": TARGET_PCT,
                           "plants": {}}
    lines = [
        f"recording overhead, {args.case}, {args.duration:g} s at dt = {args.dt:g}, chunk "
        f"{args.chunk or 'default'}, medians of {args.repeats} interleaved repeats (wall clock)",
        "",
        "| plant | run [s] | recorded [s] | overhead | cpu overhead | close [s] | file [MB] |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    worst = 0.0
    for pl in plants:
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
                             "cpu_overhead_pct": cpu_pct,
                             "samples": samples[pl]}
        lines.append(f"| {pl} | {med['wall_s']:.3f} | {medr['wall_s']:.3f} | {pct:.1f}% | "
                     f"{cpu_pct:.1f}% | {medr['close_s']:.3f} | {medr['file_mb']:.2f} |")
    out["max_overhead_pct"] = worst
    lines += ["", f"max overhead {worst:.1f}% (target <= {TARGET_PCT:g}%): "
              f"{'OK' if worst <= TARGET_PCT else 'OVER'}"]
    print("\n".join(lines))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
