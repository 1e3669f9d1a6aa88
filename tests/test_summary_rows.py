"""The summary's rows say what they are (issue 26): the Euclidean peak of tau named so, beside
the largest single motor torque; the law's torque bound only when it has one; one row per
quantity; no settling row on a tracking run; a view command that works from a fresh shell.

References: results built by hand, whose torques have a Euclidean peak and a per-motor peak
known in closed form (3-4-5 triangles), and a real short run of the manipulator with every
feature that adds rows, read label by label.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from clfadapt.io.metrics import FigureSpec, RunningFigures
from clfadapt.io.outputs import view_command
from clfadapt.io.result import SimulationResult
from clfadapt.io.summary import summary

# tau rows: |tau| = 0.5 (0.3, 0.4, 0) then 0.45 (0, 0, 0.45): Euclidean peak 0.5, motor 0.45
TAU = np.array([[0.3, 0.4, 0.0], [0.0, 0.0, -0.45], [0.1, 0.0, 0.0]])


def _result(meta: dict | None = None, tau: np.ndarray = TAU) -> SimulationResult:
    n = len(tau)
    t = 0.1 * np.arange(n)
    x = np.array([[1.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.01, 0.0, 0.0, 0.0]])[:n]
    return SimulationResult(
        t=t, x=x, tau=tau, c_hat=np.ones((n, 2, 2)), V=np.zeros(n), W=np.zeros(n),
        a=np.zeros(n), beta=np.zeros(n), saturated=np.zeros(n, bool), c_true=np.eye(2),
        meta={"case": "C1", "plant": "manipulator", "law": "prop1", "robust": "worst-case",
              "dt": 0.1, "duration": 0.1 * (n - 1), "gamma": 1.0, "torque_bound": None,
              **(meta or {})})


def _rows(text: str) -> list[tuple[str, str]]:
    """(label, value) of each row: two spaces of indent, the label, two or more spaces."""
    out = []
    for line in text.splitlines():
        m = re.match(r"^  (\S.*?)  +(\S.*)$", line)
        if m:
            out.append((m.group(1), m.group(2)))
    return out


def test_the_euclidean_peak_is_named_and_the_motor_peak_is_beside_it() -> None:
    rows = dict(_rows(summary(_result())))
    assert "peak |tau|" not in rows
    assert rows["peak |tau| (2-norm)"].startswith("0.5000 ")
    assert "Euclidean" in rows["peak |tau| (2-norm)"]
    assert rows["largest motor |tau_j|"] == "0.4500"


@pytest.mark.parametrize("cuts", [[], [1], [1, 2], [2]])
def test_the_motor_peak_of_a_streamed_run_is_that_of_the_arrays(cuts: list[int]) -> None:
    """The loop feeds the figures chunk by chunk: any cut gives max |tau_j| over every
    sample."""
    k = TAU.shape[1]
    rows = np.zeros((len(TAU), 14 + k))
    rows[:, 0] = 0.1 * np.arange(len(TAU))
    rows[:, 9:9 + k] = TAU
    acc = RunningFigures(k, FigureSpec((0.0, 1.0)))
    for chunk in np.split(rows, cuts):
        acc.add(chunk)
    assert acc.figures().peak_tau_motor == 0.45
    assert np.isnan(RunningFigures(k, FigureSpec((0.0, 1.0))).figures().peak_tau_motor)


def test_the_law_bound_row_only_when_the_law_has_a_bound() -> None:
    none = [k for k, _ in _rows(summary(_result()))]
    assert not any("bound" in k for k in none), none
    rows = dict(_rows(summary(_result({"torque_bound": [1.0, 2.0, 2.0]}))))
    assert rows["law torque bound"] == "2 (saturated 0.0% of samples)"
    # a plant limit alone: its own row, no "bound none" beside it
    lim = dict(_rows(summary(_result({"faults": [], "fault_mode": "none",
                                      "torque_limit": 0.5}))))
    assert lim["torque limit"].startswith("0.5 N m per motor, enforced by the plant")
    assert not any("bound" in k for k in lim)


def test_each_quantity_has_one_row() -> None:
    """Faults and a sensor both asked for the size of Chat: it is printed once."""
    meta = {"faults": ["motor1:off@0.1"], "fault_mode": "known", "sensor": "noise",
            "adapt_guard": "projection", "torque_limit": 0.5}
    labels = Counter(k for k, _ in _rows(summary(_result(meta))))
    assert labels["largest |Chat|_F"] == 1
    assert [k for k, c in labels.items() if c > 1] == []
    assert dict(_rows(summary(_result(meta))))["largest |Chat|_F"] == "2"
    exact = Counter(k for k, _ in _rows(summary(_result({"faults": ["motor1:off@0.1"],
                                                         "fault_mode": "known"}))))
    assert exact["largest |Chat|_F"] == 1  # exact sensing: the fault rows' figure, once


@pytest.mark.parametrize("faults", [[], ["motor1:off@0.1"]])
def test_a_tracking_run_has_no_settling_row(faults: list[str]) -> None:
    meta = {"faults": faults, "fault_mode": "known" if faults else "none"}
    reg = [k for k, _ in _rows(summary(_result(meta)))]
    assert "2% settling time" in reg and "2% settling |X1|" in reg
    assert ("re-settle time" in reg) == bool(faults)
    track = _rows(summary(_result({**meta, "reference": "circle:0.03,0.5"})))
    assert not [k for k, _ in track if "settl" in k], track
    assert "RMS |X1| 2nd half" in dict(track)


def test_the_view_command_works_from_a_fresh_shell(tmp_path: Path) -> None:
    """No venv activated (PATH without the venv's bin/): the printed command still finds the
    viewer, and it names the file, quoted for the shell."""
    rrd = tmp_path / "a dir" / "run's.rrd"
    argv = shlex.split(view_command(rrd))
    assert argv[0] == sys.executable and os.path.isabs(argv[0])
    assert argv[1:] == ["-m", "rerun", str(rrd)]
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONHOME")}
    env["PATH"] = "/usr/bin:/bin"
    p = subprocess.run([*argv[:3], "--version"], env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0 and "rerun" in (p.stdout + p.stderr).lower(), p


def test_a_real_run_prints_each_row_once_and_its_view_command(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from clfadapt.run.cli import main

    monkeypatch.chdir(tmp_path)
    argv = ["--plant", "manipulator", "--duration", "0.3", "--reference", "circle:0.03,0.5",
            "--x0", "0,0,0,0", "--fault", "motor1:off@0.1", "--fault-mode", "known",
            "--torque-limit", "0.5", "--noise", "1e-5,1e-3", "--adapt-guard", "sigma",
            "--npz", "a.npz"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    rows = _rows(out)
    labels = Counter(k for k, _ in rows)
    assert [k for k, c in labels.items() if c > 1 and k != "event"] == []
    assert not [k for k in labels if "settl" in k or "bound" in k], labels
    got = dict(rows)
    assert "largest motor |tau_j|" in got and "largest |Chat|_F" in got
    peak = float(got["peak |tau| (2-norm)"].split()[0])
    motor = float(got["largest motor |tau_j|"])
    assert motor <= peak + 5e-5 and motor <= 0.5 + 5e-5  # the plant's limit holds per motor
    rec, view = got["recording"].split("  (view: ")
    assert view.endswith(")") and shlex.split(view[:-1]) == [sys.executable, "-m", "rerun", rec]
    assert (tmp_path / rec).is_file() and got["npz"] == "a.npz"
    starts = {m.start(2) for m in (re.match(r"^  (\S.*?)  +(\S.*)$", line)
                                    for line in out.splitlines()[1:]) if m}
    assert len(starts) == 1, "every row's value starts in the same column"
