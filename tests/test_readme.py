"""The README's first command: it must show the manipulator, not only the ODE."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

from clfadapt.paper.cli import default_paths

ROOT = Path(__file__).resolve().parents[1]


def _setup_command() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- command:setup -->\s*```sh\n(.*?)\n```", text, re.S)
    assert m, "README has no setup command"
    return m.group(1)


def test_the_main_job_runs_the_ode_and_the_manipulator(tmp_path: Path) -> None:
    cmd = _setup_command()
    job = cmd.split("&&")[-1].strip()
    args = shlex.split(job)
    assert args[1] == "sims/paper.py", job
    # the README's own arguments, shortened, from another directory
    p = subprocess.run([sys.executable, str(ROOT / args[1]), *args[2:], "--duration", "0.2"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    # the README's command names the four files the README (and .ci/run) name; the shortened
    # run has --duration in its names (clfadapt.paper.names)
    assert [str(f) for f in default_paths(args[2:])] == [
        f"runs/paper_{case}_{plant}.rrd" for plant in ("ode", "manipulator")
        for case in ("C1", "C2")]
    for f in default_paths([*args[2:], "--duration", "0.2"]):
        assert f is not None and f.name.endswith("_dur0.2.rrd"), f
        assert (tmp_path / f).is_file() and (tmp_path / f).stat().st_size > 1000, f
        assert str(f) in p.stdout  # the run prints its name
    assert p.stdout.count("status             completed") == 4
