"""The README: at most 200 lines, its two commands (which .ci/run reads), one picture, a feature
table and links that resolve; its first command must show the manipulator, not only the ODE."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

from clfadapt.run.cli import default_paths

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
_PENDING: set[str] = set()  # every linked page exists


def _command(name: str) -> str:
    """The ```sh block after ``<!-- command:NAME -->``, as .ci/run reads it."""
    m = re.search(rf"<!-- command:{name} -->\s*```sh\n(.*?)\n```", README.read_text(), re.S)
    assert m, f"README has no {name} command"
    return m.group(1)


def test_the_readme_is_short_with_both_commands_a_picture_and_a_feature_table() -> None:
    text = README.read_text()
    assert len(text.splitlines()) <= 200
    assert _command("setup").startswith("python3 -m venv .venv")
    assert "pytest" in _command("test")
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(pictures) == 1 and (ROOT / pictures[0]).is_file(), pictures
    table = [ln for ln in text.split("## Features", 1)[1].splitlines() if ln.startswith("| ")]
    assert len(table) >= 10 and table[0].startswith("| feature |")


def test_every_link_of_the_readme_resolves() -> None:
    text = README.read_text()
    links = [t.split("#", 1)[0] for t in re.findall(r"\]\(([^)]+)\)", text)]
    local = [t for t in links if t and not t.startswith(("http://", "https://"))]
    assert len(local) >= 15
    missing = {t for t in local if not (ROOT / t).is_file()}
    assert missing <= _PENDING, missing
    # the pages the README links to are those of the site's navigation
    nav = (ROOT / "mkdocs.yml").read_text()
    for t in local:
        if t.startswith("docs/") and t.endswith(".md"):
            assert t.removeprefix("docs/") in nav, t


def test_the_main_job_runs_the_ode_and_the_manipulator(tmp_path: Path) -> None:
    cmd = _command("setup")
    job = cmd.split("&&")[-1].strip()
    args = shlex.split(job)
    assert args[1] == "sims/paper.py", job
    # the README's own arguments, shortened, from another directory
    p = subprocess.run([sys.executable, str(ROOT / args[1]), *args[2:], "--duration", "0.2"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    # the README's command names the four files the README (and .ci/run) name; the shortened
    # run has --duration in its names (clfadapt.run.names)
    assert [str(f) for f in default_paths(args[2:])] == [
        f"runs/paper_{case}_{plant}.rrd" for plant in ("ode", "manipulator")
        for case in ("C1", "C2")]
    for f in default_paths([*args[2:], "--duration", "0.2"]):
        assert f is not None and f.name.endswith("_dur0.2.rrd"), f
        assert (tmp_path / f).is_file() and (tmp_path / f).stat().st_size > 1000, f
        assert str(f) in p.stdout  # the run prints its name
    assert len(re.findall(r"^  status +completed$", p.stdout, re.M)) == 4
    plants = re.findall(r"paper example, (C\d) on the (\w+) plant", p.stdout)
    assert sorted(plants) == [("C1", "manipulator"), ("C1", "ode"), ("C2", "manipulator"),
                              ("C2", "ode")]
    written = re.findall(r"^\s+recording\s+(\S+\.rrd)", p.stdout, re.M)  # as each summary says
    assert len(set(written)) == 4, p.stdout
    for f in written:
        assert (tmp_path / f).is_file() and (tmp_path / f).stat().st_size > 1000, f
