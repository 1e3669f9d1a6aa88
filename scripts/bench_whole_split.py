"""Where the compiled whole robot's step goes beyond a bare ``mj_step`` (issue 25, round 39;
the logic is ``benchlib.bench_whole``'s): docs/real-robot.md's whole robot (encoders, the
Kalman filter, 20 % model error, a payload, a 0.5 N m limit, motor 1 off at 5 s detected with
the identification of C) and the same with one stage off (``benchlib.bench_whole.STAGES``),
and with the friction cover's boundary layer EPS [m] (``--layers``; not the documented
configuration: its RMS |X1| and detection are printed beside).

Table 1, MuJoCo's solver along each run's own motion (its ``ctrl`` and ``qfrc_applied``
replayed from its first state, the joint positions bit for bit) from SHORT s on, and along the
bare step (home, zero torque): Newton iterations a step, the share with >= 5, constraint rows,
friction rows sticking, |ctrl change| a step [N m] and the share of steps where some motor's
change reverses sign (chatter). Table 2, per step, ROUNDS interleaved rounds in one process
(medians): the compiled run's CPU slope between a SHORT and a DURATION run over the bare
step, the engine alone along its own motion (its replay by ``mujoco.rollout`` less the
rollout's own overhead) and the controller (the step less that), in us and in bare steps,
and the controller's two parts: inside the kernel's calls (less the engine) and Python's (the
step less the kernel's calls: the run's set-up and end, the chunks' commits, the reports).

Usage: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD:$PWD/scripts python
scripts/bench_whole_split.py [--rounds 5] [--duration 30] [--short 10] [--layers 1e-4,1e-3]
[--no-stages]`` (docs/compiled.md, "Round 39", has the figures).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402

from benchlib import bench_whole as bw  # noqa: E402
from benchlib.args import positive  # noqa: E402


def _widths(text: str) -> list[float]:
    """--layers: positive numbers, comma-separated (argparse's type)."""
    return [positive(float)(w) for w in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description="the compiled whole robot's step: the engine "
                                 "along its own motion and the controller, over a bare mj_step")
    ap.add_argument("--rounds", type=positive(int), default=5, help="interleaved rounds")
    ap.add_argument("--duration", type=positive(float), default=30.0, help="long run [s]")
    ap.add_argument("--short", type=positive(float), default=10.0, help="short run [s]")
    ap.add_argument("--layers", type=_widths, default=[], metavar="EPS[,EPS...]",
                    help="the whole robot with the cover's boundary layer EPS [m] too")
    ap.add_argument("--no-stages", action="store_true",
                    help="the whole robot (and --layers) only, no stage switched off")
    args = ap.parse_args()
    if not args.duration > args.short:
        ap.error(f"--duration must exceed --short: {args.duration} <= {args.short}")
    cases = {"whole robot": {}} if args.no_stages else dict(bw.STAGES)
    cases.update({f"boundary layer {w:g} m": {"boundary_layer": w} for w in args.layers})
    dt = 1e-3
    try:
        recs = {c: (kw, bw.recorded_run(args.duration, **kw)) for c, kw in cases.items()}
        start = round(args.short / dt)
        walks = {"bare step": bw.bare_walk(recs["whole robot"][1]["inputs"].shape[0] - start)}
        walks.update({c: bw.replay_walk(rec, start) for c, (_, rec) in recs.items()})
        timed = bw.timed_split(recs, args.short, args.duration, args.rounds)
    except (RuntimeError, ValueError) as e:
        raise SystemExit(f"bench_whole_split.py: error: {e}") from None
    print(f"MuJoCo's solver along each run's own motion, {args.short:g}-{args.duration:g} s")
    print(f"{'case':32s} {'Newton':>6s} {'>=5':>5s} {'nefc':>5s} {'stick':>5s} {'|du| Nm':>8s} "
          f"{'reversals':>9s}")
    for c, w in walks.items():
        print(f"{c:32s} {w['newton']:6.2f} {w['ge5']:5.2f} {w['nefc']:5.1f} {w['stick']:5.2f} "
              f"{w['du']:8.2e} {w['flips']:9.2f}")
    tab = bw.split_table(timed)
    loads = timed["loads"]
    bare = next(iter(tab.values()))["bare"]
    print(f"\n{args.rounds} rounds, load {min(loads):.2f}-{max(loads):.2f}; bare mj_step "
          f"{bare:.2f} us a step")
    print(f"{'case':32s} {'step us':>7s} {'/bare':>5s} {'engine us':>9s} {'/bare':>5s} "
          f"{'ctrl us':>7s} {'bare steps':>10s} {'kernel us':>9s} {'Python us':>9s} "
          f"{'RMS mm':>7s}  detected")
    for c, r in tab.items():
        o = bw.outcome(recs[c][1])
        det = ", ".join(f"motor {m} at {t:.3f} s" for t, m in o["detections"]) or "none"
        print(f"{c:32s} {r['step']:7.2f} {r['over_bare']:5.2f} {r['engine']:9.2f} "
              f"{r['engine_over_bare']:5.2f} {r['controller']:7.2f} "
              f"{r['controller_over_bare']:10.2f} {r['in_kernel']:9.2f} {r['python']:9.2f} "
              f"{o['rms_x1_mm']:7.4f}  {det}")


if __name__ == "__main__":
    main()
