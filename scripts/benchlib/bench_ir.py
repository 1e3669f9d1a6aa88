"""Instructions per step under ``valgrind --tool=callgrind``: a deterministic cost figure.

Wall-clock ratios on a shared machine move by 5-10% from run to run; callgrind's instruction
count does not (the same binary, inputs and environment give the same count). Each figure is
the difference between a long and a short run of the same thing, divided by the extra steps, so
start-up (imports, model loading) cancels out. ``PYTHONHASHSEED=0`` fixes Python's string
hashing, which otherwise moves the start-up count by more than the steps' differences:

- ``mj_step``: a bare ``mujoco.mj_step`` of the manipulator from its home keyframe;
- ``closed loop``: ``run_engine(Scenario(plant="manipulator"))``, the seed scenario.

The ratio ``closed loop / mj_step`` is the instruction-count twin of bench_speed's
``closed_loop_over_bare_step``. A source tree other than the installed one can be measured
with ``root`` (it goes first on the child's ``PYTHONPATH``; both the old flat layout and this
one work).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["measure", "per_step"]

_CHILD = r"""
import sys
what, n = sys.argv[1], int(sys.argv[2])
if what == "mj_step":
    import mujoco
    try:
        from clfadapt.robots import PLANAR_PM_XML
    except ImportError:
        from clfadapt.engine import PLANAR_PM_XML
    m = mujoco.MjModel.from_xml_path(str(PLANAR_PM_XML))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for _ in range(n):
        mujoco.mj_step(m, d)
else:
    try:
        from clfadapt.run.scenarios import Scenario, run_engine
    except ImportError:
        from clfadapt.scenarios import Scenario, run_engine
    res = run_engine(Scenario(plant="manipulator", duration=n * 1e-3))
    assert res.completed, res.message
"""


def _child_env(root: str) -> dict[str, str]:
    """The child's environment: fixed string hashing, and ``root`` first on its path."""
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    if root:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return env


def _instructions(what: str, n: int, root: str) -> int:
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise RuntimeError("valgrind is not installed (Debian package valgrind)")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cg.out"
        p = subprocess.run([valgrind, "--tool=callgrind", f"--callgrind-out-file={out}",
                            sys.executable, "-c", _CHILD, what, str(n)],
                           capture_output=True, text=True, timeout=3600, check=False,
                           env=_child_env(root))
    m = re.search(r"Collected : (\d+)", p.stderr)
    if p.returncode != 0 or m is None:
        raise RuntimeError(f"callgrind run failed: {p.stderr.strip().splitlines()[-1:]}")
    return int(m.group(1))


def per_step(what: str, short: int = 200, long: int = 2200, root: str = "") -> float:
    """Instructions per step of ``what`` ("mj_step" or "closed loop")."""
    return (_instructions(what, long, root) - _instructions(what, short, root)) / (long - short)


def measure(roots: dict[str, str], short: int = 200, long: int = 2200) -> dict[str, dict]:
    """Per-step instructions and their ratio for each labelled source tree."""
    out: dict[str, dict] = {}
    for label, root in roots.items():
        step = per_step("mj_step", short, long, root)
        loop = per_step("closed loop", short, long, root)
        out[label] = {"mj_step": step, "closed_loop": loop, "ratio": loop / step}
    return out
