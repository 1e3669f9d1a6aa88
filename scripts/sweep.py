#!/usr/bin/env python
"""Monte-Carlo robustness sweep: a thin wrapper over :mod:`clfadapt.experiments.sweep_cli`.

    python scripts/sweep.py [--n 100] [--seed 0] [--workers K] [--plant P] [--batch]
        [--scheduler ...] [--parquet PATH [--resume]] [--realism] [--json PATH]
    python scripts/sweep.py --replay SEED [--out FILE.rrd] [--npz PATH]
    (``--help`` lists every option)
"""

import os
import signal


def _interrupted(signum: int, frame: object) -> None:  # Ctrl-C while importing: one line
    os.write(2, b"sweep.py: interrupted\n")
    os._exit(130)


signal.signal(signal.SIGINT, _interrupted)  # before the imports (0.3 s of them)
# No OpenGL context: `import mujoco` would otherwise start pyGLFW's library probe, a child
# Python that a Ctrl-C (its process group's) or this process's exit ends with a traceback of
# its own; nothing here renders. MUJOCO_GL set by the user wins.
os.environ.setdefault("MUJOCO_GL", "disable")

# Scalar loops and 2x2 algebra: BLAS threads only compete with the workers (before numpy loads)
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from clfadapt.experiments.sweep_cli import (  # noqa: E402
    build_parser,
    main,
    parse_args,
    run_as_script,
)

signal.signal(signal.SIGINT, signal.default_int_handler)  # run_as_script says it from here

__all__ = ["build_parser", "main", "parse_args"]

if __name__ == "__main__":
    run_as_script()
