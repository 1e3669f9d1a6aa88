#!/usr/bin/env python
"""The paper's section-4 example, headless: a thin wrapper over :mod:`clfadapt.run.cli`.

    python sims/paper.py --case {C1,C2,all} --plant {ode,mujoco,manipulator}[,...]
        --law {prop1,paper-B} --robust {worst-case,paper,none} --delta d1,d2
        --duration S --dt S --npz PATH --out PATH.rrd   (``--help`` lists every option)
"""

from clfadapt.run.cli import build_parser, main, run_as_script

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    run_as_script()
