"""The governed 3-D path's cost (issue 25, helper armbreadth2), paired in one process: arm7 on
``circle3:0.08,2,30`` at 22.5 % governed with the kernel's 3-D rows (arm_kernel._gov_path3),
the same run with ``arm_compiled._path3_params`` off (every slowed sample's row GOV_ROW,
Python's p(s)), and the same circle ungoverned; each the CPU slope between a 0.5 s and a 3 s
compiled run over a bare ``mj_step(nstep=N)`` from the start, ROUNDS interleaved rounds, the
load beside each. Writes /tmp/bench_arm_gov3.json (docs/compiled.md has the figures).

Usage: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD python
scripts/bench_arm_gov3.py ROUNDS``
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

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references_3d import parse_reference_nd


def _rounds(text: str) -> int:
    """ROUNDS: a positive integer (argparse's type)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1: {n}")
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description="arm7's governed 3-D circle: the kernel's rows, "
                                 "Python's rows and no governor, each over a bare mj_step")
    ap.add_argument("rounds", type=_rounds, help="interleaved rounds")
    rounds = ap.parse_args().rounds
    robot = from_mjcf(ARM7_XML, ee="ee")
    ref = parse_reference_nd("circle3:0.08,2,30", 3)
    own = arm_compiled._path3_params
    cases: dict[str, tuple[bool, Any]] = {"kernel_rows": (True, own),
                                          "gov_row_python": (True, lambda b: None),
                                          "ungoverned": (False, own)}

    def run(name: str, dur: float) -> tuple[float, Any]:
        gov, fn = cases[name]
        arm_compiled._path3_params = fn
        s = ArmSettings(duration=dur, reference=ref, torque_share=0.225, governor=gov)
        t0 = time.process_time()
        res = simulate_arm(robot, s, compiled=True)
        t = time.process_time() - t0
        if res.meta["loop"] != "compiled":
            raise RuntimeError(res.meta["loop"])
        return t, res

    def bare(n: int) -> float:
        m = copy.copy(robot.model)
        d = mujoco.MjData(m)
        robot.set_start(d)
        t0 = time.process_time()
        mujoco.mj_step(m, d, nstep=n)
        return (time.process_time() - t0) / n

    for name in cases:  # one-time costs out of the rounds
        run(name, 0.3)
    out: dict[str, list[tuple[float, float, float, float]]] = {k: [] for k in cases}
    n = round(2.5 / robot.model.opt.timestep)
    for rd in range(rounds):
        for name in cases:
            lo, _ = run(name, 0.5)
            hi, res = run(name, 3.0)
            st = (hi - lo) / n
            b = bare(n)
            load = os.getloadavg()[0]
            out[name].append((st / b, 1e6 * st, 1e6 * b, load))
            gov = res.meta.get("governor")
            print(rd, name, f"{st / b:.2f}x {1e6 * st:.2f} us bare {1e6 * b:.2f} us load "
                  f"{load:.1f} r_min {gov['r_min'] if gov else None}", flush=True)
    arm_compiled._path3_params = own
    for name in cases:
        print(name, "median", f"{np.median([o[0] for o in out[name]]):.2f}x")
    with open("/tmp/bench_arm_gov3.json", "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
