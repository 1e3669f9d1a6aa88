"""sims/paper.py with the sensing and model flags: bad specs get one line and exit 2 before any
file is written; a good run writes x_meas and says what it ran with."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def paper() -> Any:
    spec = importlib.util.spec_from_file_location("paper_cli", ROOT / "sims" / "paper.py")
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def _main(paper: Any, argv: list[str]) -> int:
    try:
        return int(paper.main(argv))
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code)  # type: ignore[arg-type]


@pytest.mark.parametrize(("args", "match"), [
    (["--noise=-1e-5,1e-3"], "noise stds must be >= 0"),
    (["--noise", "1e-5"], "malformed --noise '1e-5'"),
    (["--noise", "a,b"], "malformed --noise"),
    (["--noise", "1e-5,1e-3", "--plant", "ode"], "needs an engine plant"),
    (["--payload=-0.5@2"], "payload mass must be >= 0 kg"),
    (["--payload", "0.5@-2"], "payload time must be >= 0 s"),
    (["--payload", "0.5"], "malformed payload"),
    (["--payload", "kg@2"], "malformed payload"),
    (["--encoder", "12.5"], "malformed --encoder"),
    (["--encoder", "2"], "must be >= 4"),
    (["--encoder", "4096,-1"], "TAU must be >= 0"),
    (["--encoder", "4096", "--plant", "mujoco"], "plant manipulator"),
    (["--noise", "0,1e-3", "--encoder", "4096"], "two sensor models"),
    (["--model-error", "100"], "in [0, 100) percent"),
    (["--model-error=-1"], "in [0, 100) percent"),
    (["--adapt-guard", "leak"], "invalid choice"),
    (["--adapt-guard", "deadzone"], "give --noise, --encoder or --deadzone D"),
    (["--adapt-guard", "projection", "--chat-bound", "0"], "--chat-bound must be positive"),
    (["--sigma=-0.1"], "--sigma must be positive"),
    (["--boundary-layer", "0"], "--boundary-layer must be positive"),
    (["--seed", "x"], "--seed: expected an integer >= 0"),
    (["--adapt-guard", "sigma", "--peer", "pd"], "not a peer's"),
    (["--estimator", "kalman"], "give --noise or --encoder"),
    (["--estimator", "kalman", "--noise", "0,1e-3"], "both noise stds > 0"),
    (["--estimator", "ukf"], "invalid choice"),
    (["--rms-window", "5"], "malformed --rms-window"),
    (["--rms-window", "5,2"], "0 <= T0 < T1"),
    (["--fault-mode", "detect", "--plant", "ode"], "sampled-data supervisor"),
])
def test_bad_specs_exit_2_with_one_line_and_no_file(
        paper: Any, args: list[str], match: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    plant = [] if "--plant" in args else ["--plant", "manipulator"]
    rc = _main(paper, [*plant, *args, "--duration", "0.01", "--npz", "r.npz"])
    err = capsys.readouterr().err
    assert rc == 2
    assert match in err and err.startswith("paper.py: error: ")
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # nothing written, not even runs/


def test_a_noisy_guarded_run_writes_x_meas(paper: Any, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    npz = tmp_path / "r.npz"
    rc = _main(paper, ["--plant", "manipulator", "--duration", "0.5", "--noise", "1e-5,1e-3",
                       "--seed", "4", "--adapt-guard", "deadzone", "--payload", "0.2@0.1",
                       "--model-error", "10", "--boundary-layer", "1e-3", "--no-record",
                       "--npz", str(npz)])
    out = capsys.readouterr().out
    assert rc == 0
    for words in ("2% settling |X1|", "torque TV", "noise P=1e-05 m, V=0.001 m/s, seed 4",
                  "dead zone, |X| < 0.00424", "0.2 kg at 0.1 s", "10% (masses, inertias)",
                  "0.001 m on s = X1 + 3 X2", "largest |Chat|_F"):
        assert words in out, words
    assert re.search(r"^  status +completed$", out, re.M)
    with np.load(npz) as z:
        assert z["x_meas"].shape == z["x"].shape == (501, 4)
        noise = z["x_meas"] - z["x"]
        assert 5e-6 < noise[:, :2].std() < 2e-5 and 5e-4 < noise[:, 2:].std() < 2e-3


def test_the_default_run_has_no_x_meas(paper: Any, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    npz = tmp_path / "r.npz"
    assert _main(paper, ["--plant", "mujoco", "--duration", "0.05", "--no-record",
                         "--npz", str(npz)]) == 0
    out = capsys.readouterr().out
    assert "sensor" not in out and "adapt guard" not in out
    with np.load(npz) as z:
        assert "x_meas" not in z.files


def test_the_recording_draws_x_meas_beside_x(paper: Any, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    from clfadapt.io.recording import read_recording

    rrd, npz = tmp_path / "r.rrd", tmp_path / "r.npz"
    assert _main(paper, ["--plant", "mujoco", "--duration", "0.3", "--noise", "0.01,0.05",
                         "--out", str(rrd), "--npz", str(npz)]) == 0
    capsys.readouterr()
    data = read_recording(rrd)
    with np.load(npz) as z:
        xm, x = z["x_meas"], z["x"]
    for k, path in enumerate(("state/position/x", "state/position/y", "state/velocity/x",
                              "state/velocity/y")):
        np.testing.assert_array_equal(data[path][1], x[:, k])
        np.testing.assert_array_equal(data[path + "_meas"][1], xm[:, k])
    # without a sensor there is no such entity
    assert _main(paper, ["--plant", "mujoco", "--duration", "0.05", "--out", str(rrd)]) == 0
    assert "state/position/x_meas" not in read_recording(rrd)


def test_sensing_stages_combine_with_a_motor_fault(paper: Any, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """A dead motor (the motors stage of the fault work) and noise (the sensor stage) in one
    run: both act, and x_meas is logged."""
    npz = tmp_path / "r.npz"
    assert _main(paper, ["--plant", "manipulator", "--duration", "1.5", "--noise", "1e-5,1e-3",
                         "--fault", "motor1:off@1", "--model-error", "5", "--no-record",
                         "--npz", str(npz)]) == 0
    capsys.readouterr()
    with np.load(npz) as z:
        t, tau, noise = z["t"], z["tau"], z["x_meas"] - z["x"]
    assert np.all(tau[t > 1.0 + 1e-9, 0] == 0.0) and np.any(tau[t < 1.0, 0] != 0.0)
    assert 5e-4 < noise[:, 2:].std() < 2e-3
