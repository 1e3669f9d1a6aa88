"""The arm kernel's last ports (issue 25) over a bare mj_step of the same model: the bench's
method (scripts/benchlib/bench_manipulator.arm7_over_bare: this process's CPU slope between
a SHORT and a LONG compiled run, over mj_step(nstep=N) from the start pose), ROUNDS
interleaved rounds, the load average beside each; the Python arm loop's step once.

Usage (from the checkout's root, a built arm kernel or time to build it)::

    PYTHONPATH=$PWD:$PWD/tests python scripts/bench_arm_breadth.py SHORT LONG ROUNDS [NAMES]

e.g. ``0.5 3.0 3``; NAMES a comma-separated subset of the cases below. Writes
/tmp/armbreadth-bench.json (docs/compiled.md has the figures it gave).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

import tests.test_arm_compiled_breadth as B
import tests.test_arm_compiled_breadth2 as B2
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference
from clfadapt.sim.references_3d import parse_reference_nd


def main() -> None:
    ap = argparse.ArgumentParser(description="the arm kernel's ported configurations over a "
                                 "bare mj_step")
    ap.add_argument("short", type=float, help="[s] the short run")
    ap.add_argument("long", type=float, help="[s] the long run")
    ap.add_argument("rounds", type=int, help="interleaved rounds")
    ap.add_argument("names", nargs="?", default=None, help="a comma-separated subset of cases")
    a = ap.parse_args()
    short, long_, rounds = a.short, a.long, a.rounds
    if not (0.0 < short < long_) or rounds < 1:
        ap.error(f"needs 0 < SHORT < LONG and ROUNDS >= 1: {short:g} {long_:g} {rounds}")
    d = Path(tempfile.mkdtemp())
    circle = parse_reference("circle:0.03,0.5")
    fast = {"reference": parse_reference("circle:0.08,2"), "torque_share": 0.225}
    cases: dict[str, tuple[Any, dict[str, Any]]] = {
        "governor_arm7": (lambda: from_mjcf(ARM7_XML, ee="ee"), {**fast, "governor": True}),
        "ungoverned_arm7_same": (lambda: from_mjcf(ARM7_XML, ee="ee"), fast),
        "others_servo": (lambda: B._servo_arm(d, False), {"reference": circle}),
        "others_finger": (lambda: B._servo_arm(d, True), {"reference": circle}),
        "fmodel_layer_arm7": (lambda: from_mjcf(ARM7_XML, ee="ee", friction="model"),
                              {"boundary_layer": 1e-4}),
        "closed_chain_pm": (lambda: B._robot("pm", d),
                            {"reference": parse_reference("circle:0.02,0.5")}),
        "six_motors_3dof": (lambda: B._six(d), {"reference": circle}),
        "rk4_4dof": (lambda: B._robot("rk4", d), {"reference": circle}),
        # armbreadth2: the Coriolis peers on the closed chain and beside a servo, a governed
        # 3-D path
        "closed_chain_pm_pd": (lambda: B._robot("pm", d),
                               {"reference": parse_reference("circle:0.02,0.5"), "peer": "pd"}),
        "closed_chain_pm_slotine": (lambda: B._robot("pm", d),
                                    {"reference": parse_reference("circle:0.02,0.5"),
                                     "peer": "slotine-li"}),
        "servo2_law": (lambda: B2._servo2(d), {"reference": circle}),
        "servo2_slotine": (lambda: B2._servo2(d), {"reference": circle, "peer": "slotine-li"}),
        "governor_arm7_circle3": (lambda: from_mjcf(ARM7_XML, ee="ee"),
                                  {**fast, "governor": True,
                                   "reference": parse_reference_nd("circle3:0.08,2,30", 3)}),
    }
    only = a.names.split(",") if a.names else list(cases)
    unknown = [k for k in only if k not in cases]
    if unknown:
        ap.error(f"unknown case {', '.join(unknown)}; one of {', '.join(cases)}")
    robots = {k: cases[k][0]() for k in only}

    def run(name: str, dur: float, how: Any) -> tuple[float, Any]:
        t0 = time.process_time()
        res = simulate_arm(robots[name], ArmSettings(duration=dur, **cases[name][1]),
                           compiled=how)
        took = time.process_time() - t0
        if how and res.meta.get("loop") != "compiled":
            raise RuntimeError(f"{name}: {res.meta.get('loop')}")
        return took, res

    def bare(name: str, n: int) -> float:
        r = robots[name]
        m = copy.copy(r.model)
        dd = mujoco.MjData(m)
        r.set_start(dd)
        t0 = time.process_time()
        mujoco.mj_step(m, dd, nstep=n)
        return (time.process_time() - t0) / n

    for name in only:  # one-time costs out of the rounds
        run(name, 0.3, "wait")
        run(name, 0.1, False)
    out: dict[str, dict[str, Any]] = {k: {"ratio": [], "step_us": [], "bare_us": [], "load": []}
                                      for k in only}
    for rd in range(rounds):
        for name in only:
            n = round((long_ - short) / float(robots[name].model.opt.timestep))
            lo, _ = run(name, short, True)
            hi, res = run(name, long_, True)
            st = (hi - lo) / n
            b = bare(name, n)
            o = out[name]
            load = os.getloadavg()[0]
            o["ratio"].append(st / b)
            o["step_us"].append(1e6 * st)
            o["bare_us"].append(1e6 * b)
            o["load"].append(load)
            o["status"] = res.status
            if res.meta.get("governor") is not None:
                o["governor"] = res.meta["governor"]
            print(rd, name, f"{st / b:.2f}x {1e6 * st:.2f} us, bare {1e6 * b:.2f} us, "
                  f"load {load:.1f}, {res.status}", flush=True)
    for name in only:
        dt = float(robots[name].model.opt.timestep)
        lo, _ = run(name, 0.05, False)
        hi, _ = run(name, 0.25, False)
        out[name]["python_step_us"] = 1e6 * (hi - lo) / round(0.2 / dt)
        out[name]["median_ratio"] = float(np.median(out[name]["ratio"]))
        print(name, f"median {out[name]['median_ratio']:.2f}x, the Python loop "
              f"{out[name]['python_step_us']:.1f} us", flush=True)
    with open(os.environ.get("BENCH_ARM_BREADTH_JSON", "/tmp/armbreadth-bench.json"), "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
