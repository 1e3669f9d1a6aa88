"""clfadapt.io.plots: reading runs for figures, and the figures (skipped without matplotlib)."""

from __future__ import annotations

import importlib.util
import io
from pathlib import Path

import numpy as np
import pytest

from clfadapt.io import plots
from clfadapt.io.plots import InputError, Run
from clfadapt.io.result import SimulationResult
from clfadapt.run.scenarios import Scenario, run

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    return run(Scenario(case="C2", duration=0.5))


@pytest.fixture
def mpl() -> None:
    pytest.importorskip("matplotlib", reason="matplotlib (the 'plot' extra) is not installed")
    plots.use_agg()


def test_read_npz_of_a_saved_result(tmp_path: Path, result: SimulationResult) -> None:
    path = tmp_path / "r.npz"
    result.save_npz(path)
    r = plots.read_npz(path)
    np.testing.assert_array_equal(r.x, result.x)
    np.testing.assert_array_equal(r.c_true, result.c_true)
    assert r.position_unit == ""
    minimal = tmp_path / "m.npz"
    np.savez(minimal, t=result.t, x=result.x, c_hat=result.c_hat)
    assert plots.read_npz(minimal).c_true is None


def test_bad_inputs(tmp_path: Path, result: SimulationResult) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, t=result.t, x=result.x[:, :2], c_hat=result.c_hat)
    with pytest.raises(InputError, match="'x' must have shape"):
        plots.load(bad)
    np.savez(bad, t=result.t, x=result.x)
    with pytest.raises(InputError, match="missing key"):
        plots.load(bad)
    junk = tmp_path / "junk.npz"
    junk.write_text("no zip")
    with pytest.raises(InputError, match=r"not a \.npz archive"):
        plots.load(junk)
    with pytest.raises(InputError, match="no such file"):
        plots.load(tmp_path / "none.rrd")
    (tmp_path / "x.csv").write_text("")
    with pytest.raises(InputError, match="unsupported"):
        plots.load(tmp_path / "x.csv")


def test_parse_c_true_and_out_names() -> None:
    np.testing.assert_array_equal(plots.parse_c_true("1,2;3,4"), [[1, 2], [3, 4]])
    with pytest.raises(ValueError, match="4 numbers"):
        plots.parse_c_true("1,2")
    with pytest.raises(ValueError, match="not numbers"):
        plots.parse_c_true("a,b,c,d")
    names = plots.out_names([Path("a/r.npz"), Path("b/r.rrd"), Path("s.npz")], Path("o"))
    assert names == [Path("o/r_npz.png"), Path("o/r_rrd.png"), Path("o/s.png")]


def test_plot_run_writes_a_png(tmp_path: Path, result: SimulationResult, mpl: None) -> None:
    out = tmp_path / "sub" / "fig.png"
    plots.plot_run(Run.from_result(result, position_unit="m"), out, title="C2", dpi=40)
    data = out.read_bytes()
    assert data[:8] == PNG and len(data) > 1000


def test_plot_inputs(tmp_path: Path, result: SimulationResult, mpl: None) -> None:
    good = tmp_path / "good.npz"
    result.save_npz(good)
    minimal = tmp_path / "minimal.npz"
    np.savez(minimal, t=result.t, x=result.x, c_hat=result.c_hat)
    out, err = io.StringIO(), io.StringIO()
    status = plots.plot_inputs([good, tmp_path / "missing.npz", minimal], tmp_path / "figs",
                               dpi=40, stdout=out, stderr=err)
    assert status == 2
    assert out.getvalue().split() == [str(tmp_path / "figs" / n) for n in
                                      ("good.png", "minimal.png")]
    assert err.getvalue().splitlines() == [
        f"plot_paper: {tmp_path / 'missing.npz'}: no such file",
        f"plot_paper: {minimal}: no true C (use --c-true); plotting without it"]
    assert (tmp_path / "figs" / "minimal.png").read_bytes()[:8] == PNG


def test_cli_in_process(tmp_path: Path, result: SimulationResult, mpl: None,
                        capsys: pytest.CaptureFixture[str]) -> None:
    spec = importlib.util.spec_from_file_location("plot_paper", ROOT / "scripts" / "plot_paper.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    npz = tmp_path / "run.npz"
    np.savez(npz, t=result.t, x=result.x, c_hat=result.c_hat)
    assert mod.main([str(npz), "--out", str(tmp_path / "o"), "--c-true", "1,2,3,4",
                     "--dpi", "40"]) == 0
    assert capsys.readouterr().err == ""  # --c-true given: no warning
    assert (tmp_path / "o" / "run.png").read_bytes()[:8] == PNG
    with pytest.raises(SystemExit):
        mod.main([str(npz), "--out", str(tmp_path), "--c-true", "1,2"])
    assert "4 numbers" in capsys.readouterr().err
