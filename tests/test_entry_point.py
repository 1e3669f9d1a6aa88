"""The command in the wheel (issue 26): ``python -m clfadapt`` and the ``clfadapt`` console
command run exactly what ``sims/paper.py`` runs, and ``sims/paper.py`` stays a thin wrapper.

Reference: ``sims/paper.py`` itself, run as a user runs it, in a subprocess; each other way of
starting the program must print the same bytes (stdout and stderr) and exit with the same code.
The console command is what pip's generated script does: import the entry point named in
pyproject's ``[project.scripts]`` and call it with ``argv[0] = "clfadapt"``.
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, COLUMNS="100", PYTHONUNBUFFERED="1",
           PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))


def _entry_point() -> str:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["clfadapt"]


def _console(argv: list[str]) -> list[str]:
    """What pip's ``clfadapt`` script does: argv[0] is the command's name, then the entry
    point is called."""
    mod, _, func = _entry_point().partition(":")
    code = (f"import sys; sys.argv = ['clfadapt', *sys.argv[1:]]; import {mod} as m; "
            f"m.{func}()")
    return [sys.executable, "-c", code, *argv]


WAYS = {
    "python -m clfadapt": lambda argv: [sys.executable, "-m", "clfadapt", *argv],
    "clfadapt": _console,
}


def _run(cmd: list[str], cwd: Path) -> tuple[int, str, str]:
    p = subprocess.run(cmd, cwd=cwd, env=ENV, capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


def _paper(argv: list[str], cwd: Path) -> tuple[int, str, str]:
    return _run([sys.executable, str(ROOT / "sims" / "paper.py"), *argv], cwd)


def test_the_entry_point_is_the_scripts_own() -> None:
    """pyproject names run_as_script of clfadapt.run.cli, and sims/paper.py and
    clfadapt/__main__.py call that same function (no second copy of the program)."""
    mod, _, func = _entry_point().partition(":")
    from clfadapt.run import cli

    assert getattr(importlib.import_module(mod), func) is cli.run_as_script
    for path in (ROOT / "sims" / "paper.py", ROOT / "clfadapt" / "__main__.py"):
        src = path.read_text()
        assert "from clfadapt.run.cli import" in src and "run_as_script()" in src, path
        # no second copy of the program: no parser, and no function but the early Ctrl-C
        # stub (issue 27: one line while the imports run, before the package can say it)
        defs = re.findall(r"^def (\w+)", src, re.MULTILINE)
        assert "argparse" not in src and set(defs) <= {"_interrupted"}, \
            f"{path} is not a thin wrapper"


@pytest.mark.parametrize("way", list(WAYS))
@pytest.mark.parametrize("argv", [["--help"], ["--dt", "0.3"], ["--plant", "nope"]],
                         ids=["help", "bad-dt", "bad-plant"])
def test_help_and_errors_are_those_of_sims_paper(way: str, argv: list[str],
                                                 tmp_path: Path) -> None:
    want = _paper(argv, tmp_path)
    got = _run(WAYS[way](argv), tmp_path)
    assert got == want
    if argv == ["--help"]:
        assert want[0] == 0 and want[1].startswith("usage: paper.py ") and "--fault-mode" in want[1]
    else:
        assert want[0] == 2 and want[2].startswith("paper.py: error: ")


@pytest.mark.parametrize("way", list(WAYS))
def test_a_short_run_prints_and_writes_the_same(way: str, tmp_path: Path) -> None:
    """A 0.2 s run with its recording and npz: the same summary, the same files."""
    argv = ["--case", "C2", "--duration", "0.2", "--delta", "0.1,-0.2", "--npz", "a.npz"]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    want = _paper(argv, tmp_path / "a")
    got = _run(WAYS[way](argv), tmp_path / "b")
    assert want[0] == 0, want
    assert got == want
    assert re.search(r"^  status +completed$", want[1], re.M) and "C2 / ode" in want[1]
    for d in ("a", "b"):
        assert (tmp_path / d / "a.npz").is_file()
        assert (tmp_path / d / "runs" / "paper_C2_ode_d0.1-m0.2_dur0.2.rrd").is_file()


def test_the_own_robot_table_finds_the_shipped_models_from_any_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """arm_table (in the wheel) names the shipped models as a checkout types them
    (``models/arm7/scene.xml``) and finds them in the package, not beside the repository or
    in the working folder; a user's own relative path stays the user's."""
    from clfadapt.experiments.arm_table import arm_cases, model_path
    from clfadapt.robots.base import MODELS_DIR

    monkeypatch.chdir(tmp_path)  # no models/ here
    rows = arm_cases()
    shipped = [r.argv[r.argv.index("--model") + 1] for r in rows
               if r.argv[r.argv.index("--model") + 1].startswith("models/")]
    assert {"models/arm7/scene.xml", "models/planar_pm/scene.xml"} <= set(shipped)
    for name in shipped:
        p = model_path(name)
        assert p.is_file() and p.is_relative_to(MODELS_DIR)
    assert model_path("mine/arm.xml") == Path("mine/arm.xml")
    assert model_path("models") == Path("models")  # a file named models, not the folder


def test_a_shipped_models_path_from_another_folder_names_the_shipped_file(
        tmp_path: Path) -> None:
    """``--model models/arm7/scene.xml`` typed outside a checkout: one line, exit 2, and the
    message names where the shipped model is (not a guess: only when that file exists)."""
    from clfadapt.robots.base import MODELS_DIR

    rc, out, err = _paper(["--model", "models/arm7/scene.xml", "--ee", "ee",
                           "--duration", "0.01"], tmp_path)
    assert rc == 2 and out == ""
    assert err.strip().count("\n") == 0, err
    assert f"the shipped model is {MODELS_DIR / 'arm7' / 'scene.xml'}" in err
    rc, _, err = _paper(["--model", "models/nope/scene.xml", "--ee", "ee",
                         "--duration", "0.01"], tmp_path)
    assert rc == 2 and "MJCF file not found: models/nope/scene.xml" in err
    assert "shipped" not in err
