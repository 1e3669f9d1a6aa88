#!/usr/bin/env python
"""A fair comparison of the paper's controller (prop1) with its peers: a thin wrapper over
:mod:`clfadapt.experiments.compare_cli` (``--help`` lists every option).

    python scripts/compare_controllers.py [--plants ode,mujoco,manipulator] [--cases C1,C2]
        [--deltas "0,0;0.5,1;adversarial"] [--json PATH] [--retune] [--gains PATH]
        [--workers 2] [--duration 20] [--dt 1e-3] [--tune-on {each,ode}]
"""

from __future__ import annotations

import os
import signal


def _interrupted(signum: int, frame: object) -> None:  # Ctrl-C while importing: one line
    os.write(2, b"compare_controllers.py: interrupted\n")
    os._exit(130)


signal.signal(signal.SIGINT, _interrupted)  # before the imports (0.3 s of them)
# No OpenGL context: `import mujoco` would otherwise start pyGLFW's library probe, a child
# Python that a Ctrl-C (its process group's) or this process's exit ends with a traceback of
# its own; nothing here renders. MUJOCO_GL set by the user wins.
os.environ.setdefault("MUJOCO_GL", "disable")

from clfadapt.experiments.compare_cli import main, run_as_script  # noqa: E402

signal.signal(signal.SIGINT, signal.default_int_handler)  # run_as_script says it from here

__all__ = ["main"]

if __name__ == "__main__":
    run_as_script()
