#!/usr/bin/env python
"""The paper's section-4 example, headless: a thin wrapper over :mod:`clfadapt.run.cli`.

    python sims/paper.py --case {C1,C2,all} --plant {ode,mujoco,manipulator}[,...]
        --law {prop1,paper-B} --robust {worst-case,paper,none} --delta d1,d2
        --duration S --dt S --npz PATH --out PATH.rrd   (``--help`` lists every option)
"""

import os
import signal


def _interrupted(signum: int, frame: object) -> None:  # Ctrl-C while importing: one line
    os.write(2, b"paper.py: interrupted\n")
    os._exit(130)


signal.signal(signal.SIGINT, _interrupted)  # before the imports (0.3 s of them)
# No OpenGL context: `import mujoco` would otherwise start pyGLFW's library probe, a child
# Python that a Ctrl-C (its process group's) or this process's exit ends with a traceback of
# its own; nothing here renders. MUJOCO_GL set by the user wins.
os.environ.setdefault("MUJOCO_GL", "disable")

from clfadapt.run.cli import build_parser, main, run_as_script  # noqa: E402

signal.signal(signal.SIGINT, signal.default_int_handler)  # run_as_script says it from here

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    run_as_script()
