"""The probe's leak allowance's cost (issue 25, helper probek), paired in one process: arm7's
3 cm circle with ``--detect-probe 0.05`` and 20 % model error, compiled (the allowance in the
kernel: taskspace/probe_leak_compiled.py) and in the Python loop, and the same probed circle
compiled without the model error; each the CPU slope between a SHORT and a LONG run over a
bare ``mj_step(nstep=N)`` from the start, ROUNDS interleaved rounds, the load beside each,
and the samples the compiled runs handed to Python; with ``--payload KG`` also the three
carrying KG from 0 s under ``--detect-payload KG`` (round 40; the planar manipulator's closed
chain, once ``--planar``, is refused the detector since: docs/own-robot.md, "A closed
chain"); with ``--per-sample`` also
the allowance alone per sample, with ``--bounds`` cheaper bounds' looseness
(scripts/benchlib/bench_leak.py). Writes /tmp/bench_arm_probe_leak.json
(docs/compiled.md has the figures).

Usage: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD python
scripts/bench_arm_probe_leak.py ROUNDS [--short S] [--long S] [--frictionless]
[--payload KG] [--per-sample] [--bounds S]``
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import time
from typing import Any

import mujoco
import numpy as np
from benchlib.args import positive

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference

CASES: dict[str, tuple[bool, float, bool]] = {  # name: (compiled, model error, payload)
    "leak_compiled": (True, 0.2, False), "leak_python": (False, 0.2, False),
    "probe_compiled": (True, 0.0, False)}
PAY_CASES: dict[str, tuple[bool, float, bool]] = {  # with --payload KG (the bound KG too)
    "pay_compiled": (True, 0.2, True), "pay_python": (False, 0.2, True),
    "pay_exact_compiled": (True, 0.0, True)}
PAIRS = (("python / compiled (20 %)", "leak_python", "leak_compiled"),
         ("compiled 20 % / compiled exact", "leak_compiled", "probe_compiled"),
         ("payload: python / compiled (20 %)", "pay_python", "pay_compiled"),
         ("payload 20 % / leak 20 % (compiled)", "pay_compiled", "leak_compiled"),
         ("payload exact / probe exact (compiled)", "pay_exact_compiled", "probe_compiled"))


def main() -> None:
    ap = argparse.ArgumentParser(description="arm7's probed circle with 20 %% model error: "
                                 "the kernel's leak allowance against the Python loop's")
    ap.add_argument("rounds", type=positive(int), help="interleaved rounds")
    ap.add_argument("--short", type=positive(float), default=0.5, help="short run [s]")
    ap.add_argument("--long", type=positive(float), default=3.0, help="long run [s]")
    ap.add_argument("--frictionless", action="store_true", help="arm7 without dry friction")
    ap.add_argument("--payload", type=positive(float), metavar="KG",
                    help="also the runs carrying KG from 0 s with --detect-payload KG")
    ap.add_argument("--per-sample", action="store_true",
                    help="also the allowance alone per sample (best of 5 x ROUNDS)")
    ap.add_argument("--bounds", type=positive(float), metavar="S",
                    help="also cheaper bounds on |A Q|_2 against it, over an S-s Python run")
    a = ap.parse_args()
    if not a.short < a.long:
        ap.error(f"SHORT must be below LONG: {a.short} >= {a.long}")
    robot = from_mjcf(ARM7_XML, ee="ee")
    cases = {**CASES, **(PAY_CASES if a.payload else {})}
    if a.frictionless:
        robot.model.dof_frictionloss[:] = 0.0
    stepped: list[int] = []
    real = arm_compiled._py_step

    def spy(r: Any, i: int, *x: Any, **kw: Any) -> Any:
        stepped.append(i)
        return real(r, i, *x, **kw)

    arm_compiled._py_step = spy

    def run(name: str, dur: float) -> tuple[float, int]:
        comp, eps, pay = cases[name]
        kg = {"payload": (a.payload, 0.0), "detect_payload": a.payload} if pay else {}
        s = ArmSettings(duration=dur, reference=parse_reference("circle:0.03,0.5"),
                        fault_mode="detect", detect_probe=(0.05, 10.0), model_error=eps, **kg)
        stepped.clear()
        t0 = time.process_time()
        res = simulate_arm(robot, s, compiled=comp)
        t = time.process_time() - t0
        if comp and res.meta["loop"] != "compiled":
            raise RuntimeError(res.meta["loop"])
        return t, len(stepped)

    def bare(n: int) -> float:
        m = copy.copy(robot.model)
        d = mujoco.MjData(m)
        robot.set_start(d)
        t0 = time.process_time()
        mujoco.mj_step(m, d, nstep=n)
        return (time.process_time() - t0) / n

    for name in cases:  # one-time costs out of the rounds
        run(name, 0.2)
    out: dict[str, list[tuple[float, float, float, float, int]]] = {k: [] for k in cases}
    n = round((a.long - a.short) / robot.model.opt.timestep)
    for rd in range(a.rounds):
        for name in cases:
            lo, _ = run(name, a.short)
            hi, py = run(name, a.long)
            st = (hi - lo) / n
            b = bare(n)
            load = os.getloadavg()[0]
            out[name].append((st / b, 1e6 * st, 1e6 * b, load, py))
            print(rd, name, f"{st / b:.2f}x bare, {1e6 * st:.2f} us a step (bare "
                  f"{1e6 * b:.2f} us), load {load:.1f}, Python samples {py}", flush=True)
    arm_compiled._py_step = real
    med = {k: float(np.median([o[1] for o in v])) for k, v in out.items()}
    pairs = {what: [x[1] / y[1] for x, y in zip(out[p], out[q], strict=True)]
             for what, p, q in PAIRS if p in out and q in out}
    for name in cases:
        print(f"{name:18s} median {med[name]:.2f} us a step, "
              f"{np.median([o[0] for o in out[name]]):.2f}x bare")
    for what, r in pairs.items():
        print(f"{what}: median {np.median(r):.2f}x (rounds {min(r):.2f}-{max(r):.2f})")
    per = None
    if a.per_sample:
        from benchlib.bench_leak import SAMPLES, allowance_us

        per = {kg: allowance_us(robot, 5 * a.rounds, kg) for kg in sorted({0.0, a.payload or 0.0})}
        for kg, us in per.items():  # (20 % model error; with --payload its bound as well)
            print(f"the allowance alone, bound {kg:g} kg: {us:.2f} us a sample ({SAMPLES} "
                  f"smooth samples, best of {5 * a.rounds}), load {os.getloadavg()[0]:.1f}")
    loose = None
    if a.bounds:
        from benchlib.bench_leak import bound_looseness

        loose = bound_looseness(robot, a.bounds)
        for name, (b, r, n) in loose.items():
            print(f"{name:10s} over the exact |A Q|_2: {b[0]:.4f}-{b[1]:.4f}x, rho "
                  f"{r[0]:.4f}-{r[1]:.4f}x ({n} lag samples)")
    with open("/tmp/bench_arm_probe_leak.json", "w") as f:
        json.dump({"rounds": out, "pairs": pairs, "short": a.short, "long": a.long,
                   "frictionless": a.frictionless, "payload": a.payload,
                   "allowance_us_per_sample": per,
                   "bounds": loose}, f)


if __name__ == "__main__":
    main()
