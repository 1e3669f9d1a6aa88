"""Tests of clfadapt.io.recording: .rrd round trips, CLI verification, interrupted runs."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.io.recording import (
    Recorder,
    motor_color,
    read_component,
    read_recording,
    scalar_entity_paths,
    scale_bar,
)

C_TRUE = np.array([[2.0, 0.5], [-0.3, 1.5]])
RERUN_CLI = Path(sys.executable).parent / "rerun"


pytestmark = pytest.mark.usefixtures("strict_rerun")


def _synth(n: int, n_act: int, seed: int = 1, dt: float = 1e-3) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "t": np.arange(n) * dt,
        "x": rng.standard_normal((n, 4)),
        "c_hat": rng.standard_normal((n, 2, 2)),
        "tau": rng.standard_normal((n, n_act)),
        "V": rng.random(n),
        "W": rng.random(n) + 1.0,
        "a": rng.standard_normal(n),
        "beta": rng.random(n),
        "chains": rng.standard_normal((n, 3, 3, 2)),
        "ee": rng.standard_normal((n, 2)),
    }


_SCALAR_KEYS = ("t", "x", "c_hat", "tau", "V", "W", "a", "beta")


def _log(rec: Recorder, d: dict[str, np.ndarray], sl: slice, *, mechanism: bool = False) -> None:
    args = [d[k][sl] for k in _SCALAR_KEYS]
    if mechanism:
        rec.log_columns(*args, chains=d["chains"][sl], ee=d["ee"][sl], target=np.array([0.1, 0.2]))
    else:
        rec.log_columns(*args)


def _expected(d: dict[str, np.ndarray], n_act: int) -> dict[str, np.ndarray]:
    exp = {
        "state/position/x": d["x"][:, 0],
        "state/position/y": d["x"][:, 1],
        "state/velocity/x": d["x"][:, 2],
        "state/velocity/y": d["x"][:, 3],
        "c_hat/c11": d["c_hat"][:, 0, 0],
        "c_hat/c12": d["c_hat"][:, 0, 1],
        "c_hat/c21": d["c_hat"][:, 1, 0],
        "c_hat/c22": d["c_hat"][:, 1, 1],
        "lyapunov/V": d["V"],
        "lyapunov/W": d["W"],
        "sontag/a": d["a"],
        "sontag/beta": d["beta"],
    }
    for j in range(n_act):
        exp[f"tau/tau{j + 1}"] = d["tau"][:, j]
    return exp


@pytest.mark.parametrize("n_act", [2, 3])
def test_round_trip_scalars(tmp_path: Path, n_act: int) -> None:
    n = 2000
    d = _synth(n, n_act)
    path = tmp_path / "run.rrd"
    bounds = [0, 437, 1000, 1611, n]  # 4 chunks of unequal size
    with Recorder(path, recording_name="rt", c_true=C_TRUE, n_act=n_act, position_unit="m") as rec:
        for lo, hi in itertools.pairwise(bounds):
            _log(rec, d, slice(lo, hi))
    data = read_recording(path)

    assert set(data) == set(scalar_entity_paths(n_act))
    for key, want in _expected(d, n_act).items():
        times, values = data[key]
        np.testing.assert_allclose(times, d["t"], rtol=0, atol=1e-9, err_msg=key)  # ns resolution
        np.testing.assert_array_equal(values, want, err_msg=key)
    # true C: constant reference lines spanning the logged range
    for k, name in enumerate(("c11", "c12", "c21", "c22")):
        times, values = data[f"c_hat/{name}_true"]
        np.testing.assert_array_equal(values, C_TRUE.flat[k])
        assert times[0] == pytest.approx(d["t"][0]) and times[-1] == pytest.approx(d["t"][-1])


def test_times_are_rounded_to_ns_not_truncated(tmp_path: Path) -> None:
    n = 2000  # with dt = 1e-3, truncating i * dt * 1e9 first goes wrong at i = 1025
    d = _synth(n, 2)
    path = tmp_path / "ns.rrd"
    with Recorder(path, recording_name="ns", c_true=C_TRUE, n_act=2) as rec:
        _log(rec, d, slice(0, n))
    times, _ = read_recording(path)["lyapunov/V"]
    ns = np.round(times * 1e9).astype(np.int64)
    np.testing.assert_array_equal(ns, np.arange(n) * 1_000_000)


def test_rerun_cli_verifies_file(tmp_path: Path) -> None:
    if not RERUN_CLI.is_file():
        pytest.skip(f"rerun CLI not found next to the interpreter ({RERUN_CLI})")
    d = _synth(500, 3)
    path = tmp_path / "verify.rrd"
    with Recorder(path, recording_name="v", c_true=C_TRUE, n_act=3, mechanism=True) as rec:
        _log(rec, d, slice(0, 250), mechanism=True)
        rec.log_event(0.2, "a warning", "warn")
        _log(rec, d, slice(250, 500), mechanism=True)
    proc = subprocess.run(
        [str(RERUN_CLI), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_recording_contains_blueprint_and_name(tmp_path: Path) -> None:
    d = _synth(50, 2)
    path = tmp_path / "bp.rrd"
    with Recorder(path, recording_name="my run", c_true=C_TRUE, n_act=2) as rec:
        _log(rec, d, slice(0, 50))
    reader = rr.chunk.RrdReader(path)
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 2  # the layout, re-sent once with the Sontag floor
    summary = reader.stream().collect().summary()
    assert "RecordingInfo:name" in summary


def test_interrupted_run_keeps_data_up_to_the_exception(tmp_path: Path) -> None:
    n = 3000  # 3 s at dt = 1e-3; the "simulation" dies after 1 s
    d = _synth(n, 2)
    path = tmp_path / "interrupted.rrd"
    with pytest.raises(RuntimeError, match="boom"):
        with Recorder(path, recording_name="int", c_true=C_TRUE, n_act=2) as rec:
            _log(rec, d, slice(0, 400))
            _log(rec, d, slice(400, 1001))  # up to and including t = 1.000 s
            raise RuntimeError("boom")
    assert rec.closed
    data = read_recording(path)
    for key, want in _expected(d, 2).items():
        times, values = data[key]
        assert times[-1] == pytest.approx(1.0), key
        assert times.size == 1001, key
        np.testing.assert_array_equal(values, want[:1001], err_msg=key)
    assert max(times.max() for times, _ in data.values()) <= 1.0 + 1e-12
    # the early stop is recorded as an error event at the last logged time
    times, texts = read_component(path, "events", "TextLog:text")
    assert times.tolist() == pytest.approx([1.0])
    assert "boom" in str(texts[0])


def test_keyboard_interrupt_also_leaves_a_readable_file(tmp_path: Path) -> None:
    d = _synth(200, 2)
    path = tmp_path / "kbd.rrd"
    with pytest.raises(KeyboardInterrupt):
        with Recorder(path, recording_name="kbd", c_true=C_TRUE, n_act=2) as rec:
            _log(rec, d, slice(0, 120))
            raise KeyboardInterrupt
    times, _ = read_recording(path)["state/position/x"]
    assert times.size == 120


def test_mechanism_round_trip(tmp_path: Path) -> None:
    n = 1000
    d = _synth(n, 3, seed=7)
    path = tmp_path / "mech.rrd"
    with Recorder(
        path, recording_name="mech", c_true=C_TRUE, n_act=3, position_unit="m", mechanism=True
    ) as rec:
        for lo in range(0, n, 300):
            _log(rec, d, slice(lo, lo + 300), mechanism=True)

    times, strips = read_component(path, "mechanism/world/chains", "LineStrips2D:strips")
    np.testing.assert_allclose(times, d["t"], atol=1e-9)
    got = np.stack(strips)
    assert got.shape == (n, 3, 3, 2)
    np.testing.assert_allclose(got, d["chains"].astype(np.float32), rtol=0, atol=0)

    times, joints = read_component(path, "mechanism/world/joints", "Points2D:positions")
    assert times.size == n and np.stack(joints).shape == (n, 9, 2)
    # the joints are the chains' points, chain by chain (A_1, B_1, tip_1, A_2, ...)
    np.testing.assert_array_equal(np.stack(joints),
                                  d["chains"].reshape(n, 9, 2).astype(np.float32))

    times, ee_now = read_component(path, "mechanism/world/ee", "Points2D:positions")
    np.testing.assert_allclose(times, d["t"], atol=1e-9)
    np.testing.assert_array_equal(np.concatenate(ee_now), d["ee"].astype(np.float32))

    times, ee = read_component(path, "mechanism/world/ee_trail", "Points2D:positions")
    np.testing.assert_allclose(times, d["t"], atol=1e-9)
    np.testing.assert_allclose(np.concatenate(ee), d["ee"].astype(np.float32), rtol=0, atol=0)

    # scalar channels are still all there
    assert read_recording(path)["lyapunov/W"][0].size == n


def test_mechanism_decimation_is_global_across_chunks(tmp_path: Path) -> None:
    n = 1000
    d = _synth(n, 2)
    path = tmp_path / "dec.rrd"
    with Recorder(
        path, recording_name="dec", c_true=C_TRUE, n_act=2, mechanism=True, mechanism_every=10
    ) as rec:
        for lo in range(0, n, 333):  # chunk size not a multiple of 10
            _log(rec, d, slice(lo, lo + 333), mechanism=True)
    times, strips = read_component(path, "mechanism/world/chains", "LineStrips2D:strips")
    np.testing.assert_allclose(times, d["t"][::10], atol=1e-9)
    np.testing.assert_allclose(np.stack(strips), d["chains"][::10].astype(np.float32))
    times, ee = read_component(path, "mechanism/world/ee_trail", "Points2D:positions")
    np.testing.assert_allclose(times, d["t"][::10], atol=1e-9)
    np.testing.assert_array_equal(np.concatenate(ee), d["ee"][::10].astype(np.float32))


def test_bad_shapes_and_config_raise(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError):
        Recorder(tmp_path / "a.rrd", recording_name="a", c_true=np.eye(3), n_act=2)
    for bad_n_act in (0, -1, 2.0, True):  # any integer >= 1 is fine (see test_view.py)
        with pytest.raises(ConfigurationError, match="n_act"):
            Recorder(tmp_path / "b.rrd", recording_name="b", c_true=C_TRUE, n_act=bad_n_act)
    d = _synth(10, 2)
    with Recorder(tmp_path / "c.rrd", recording_name="c", c_true=C_TRUE, n_act=2) as rec:
        args = [d[k] for k in _SCALAR_KEYS]
        bad = list(args)
        bad[3] = np.zeros((10, 3))  # tau with k = 3 on an n_act = 2 recorder
        with pytest.raises(ShapeError, match="tau"):
            rec.log_columns(*bad)
        with pytest.raises(ConfigurationError):
            rec.log_columns(*args, chains=d["chains"])  # mechanism=False
        with pytest.raises(ConfigurationError):
            rec.log_event(0.0, "x", level="loud")
    with pytest.raises(ConfigurationError):
        rec.log_columns(*args)  # after close


def test_read_recording_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        read_recording(tmp_path / "nope.rrd")


def test_plot_paper_reads_a_recording(tmp_path: Path) -> None:
    """scripts/plot_paper.py, the consumer of read_recording, turns an .rrd into a PNG."""
    pytest.importorskip("matplotlib", reason="matplotlib (the 'plot' extra) is not installed")
    d = _synth(300, 2)
    path = tmp_path / "fig_run.rrd"
    with Recorder(path, recording_name="fig", c_true=C_TRUE, n_act=2, position_unit="m") as rec:
        _log(rec, d, slice(0, 300))
    script = Path(__file__).resolve().parents[1] / "scripts" / "plot_paper.py"
    out = tmp_path / "figs"
    proc = subprocess.run(
        [sys.executable, str(script), str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    png = out / "fig_run.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "missing.npz"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


_UNCLOSED = """
import os, sys
import numpy as np
from clfadapt.io.recording import Recorder
n = 1500
t = np.arange(n) * 1e-3
rng = np.random.default_rng(0)
rec = Recorder({path!r}, recording_name="unclosed", c_true=np.eye(2), n_act=2)
for lo in range(0, n, 500):
    sl = slice(lo, lo + 500)
    rec.log_columns(t[sl], rng.standard_normal((500, 4)), np.zeros((500, 2, 2)),
                    np.zeros((500, 2)), t[sl], t[sl], t[sl], t[sl])
if {hard!r}:
    os._exit(0)  # like SIGKILL / a segfault: no finalizers
"""


@pytest.mark.parametrize("hard", [False, True], ids=["normal-exit", "hard-kill"])
def test_unclosed_recorder(tmp_path: Path, hard: bool) -> None:
    """close() never called: a normal exit still finalizes; a hard kill keeps all logged data."""
    path = tmp_path / "unclosed.rrd"
    root = str(Path(__file__).resolve().parents[1])
    code = _UNCLOSED.format(root=root, path=str(path), hard=hard)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    # log_columns flushes to the file before returning: even a hard kill loses nothing logged
    # (only the footer is missing then); no repair needed.
    times, values = read_recording(path, repair=False)["lyapunov/V"]
    t = np.arange(1500) * 1e-3
    np.testing.assert_allclose(times, t, atol=1e-9)
    np.testing.assert_array_equal(values, t)
    if not hard and RERUN_CLI.is_file():  # (after a hard kill the footer is missing)
        verify = subprocess.run(
            [str(RERUN_CLI), "rrd", "verify", str(path)], capture_output=True, timeout=60
        )
        assert verify.returncode == 0, verify.stdout + verify.stderr


def test_truncated_file_is_salvaged(tmp_path: Path) -> None:
    """A file cut mid-message (writer killed during a write) still yields a correct prefix."""
    if not RERUN_CLI.is_file():
        pytest.skip(f"repair needs the rerun CLI, not found at {RERUN_CLI}")
    n = 4000
    d = _synth(n, 2)
    path = tmp_path / "full.rrd"
    with Recorder(path, recording_name="cut", c_true=C_TRUE, n_act=2) as rec:
        for lo in range(0, n, 500):
            _log(rec, d, slice(lo, lo + 500))
    blob = path.read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(blob[: int(len(blob) * 0.6) + 7])  # surely not on a message boundary
    with pytest.warns(RuntimeWarning, match="truncated"):
        data = read_recording(cut)
    with pytest.raises(RuntimeError):
        read_recording(cut, repair=False)
    sizes = []
    for key, want in _expected(d, 2).items():
        times, values = data[key]
        sizes.append(times.size)
        np.testing.assert_allclose(times, d["t"][: times.size], atol=1e-9, err_msg=key)
        np.testing.assert_array_equal(values, want[: times.size], err_msg=key)
    assert 0 < min(sizes) and max(sizes) < n


# -------------------------------------------------------------- the viewer's items (issue 17)


def _static_of(path: Path, entity: str, component: str) -> list:
    for chunk in rr.chunk.RrdReader(path).stream().collect().stream():
        if chunk.is_static and chunk.entity_path == "/" + entity:
            batch = chunk.to_record_batch()
            if component in batch.schema.names:
                return batch.column(component).to_pylist()[-1]
    raise KeyError(entity)


def _view_names(part: object) -> dict[str, str]:
    """{origin: title} of every view under a blueprint container."""
    out = {}
    for c in getattr(part, "contents", None) or ():
        if hasattr(c, "origin"):
            out[str(c.origin)] = str(c.name)
        out.update(_view_names(c))
    return out


def test_x1_is_plotted_in_mm_and_stays_in_m(tmp_path: Path) -> None:
    """Bug seen: X1 in m on the manipulator (0.05 ... 1e-7). The panel plots a mm copy; the
    entities read back (and the npz) stay SI."""
    n = 300
    d = _synth(n, 3)
    path = tmp_path / "mm.rrd"
    xm = d["x"] + 0.01
    with Recorder(path, recording_name="mm", c_true=C_TRUE, n_act=3, position_unit="m",
                  plot_position_unit="mm") as rec:
        rec.log_columns(*(d[k] for k in _SCALAR_KEYS), x_meas=xm)
        views = _view_names(rec.blueprint().root_container)
    data = read_recording(path)
    for j, axis in enumerate("xy"):
        np.testing.assert_array_equal(data[f"state/position/{axis}"][1], d["x"][:, j])
        np.testing.assert_allclose(data[f"state/position_mm/{axis}"][1], 1e3 * d["x"][:, j])
        np.testing.assert_allclose(data[f"state/position_mm/{axis}_meas"][1], 1e3 * xm[:, j])
        assert _static_of(path, f"state/position_mm/{axis}", "SeriesLines:names") == [
            f"{axis} [mm]"]
    assert views["state/position_mm"] == "Position error X1 [mm] · light: sensor"
    assert "state/position" not in views
    with pytest.raises(ConfigurationError, match="cannot plot"):
        Recorder(tmp_path / "bad.rrd", recording_name="b", c_true=C_TRUE, n_act=2,
                 position_unit="", plot_position_unit="mm")


@pytest.mark.parametrize(("span", "unit", "length", "label"), [
    (0.40, "m", 0.1, "100 mm"), (0.39, "m", 0.05, "50 mm"), (0.05, "m", 0.01, "10 mm"),
    (8.0, "", 2.0, "2"), (30.0, "cm", 5.0, "5 cm")])
def test_scale_bar_is_round_and_at_most_a_quarter(span: float, unit: str, length: float,
                                                  label: str) -> None:
    assert scale_bar(span, unit) == pytest.approx((length, label))


def test_mechanism_has_motor_labels_a_scale_and_the_target_label_off_the_ee(
        tmp_path: Path) -> None:
    """Bugs seen: no scale, no motor labels, "target" drawn over the end effector."""
    n = 50
    d = _synth(n, 3)
    path = tmp_path / "mech.rrd"
    target = np.array([0.1, 0.2])
    d["ee"][:] = target  # the end effector sits on the target
    with Recorder(path, recording_name="m", c_true=C_TRUE, n_act=3, position_unit="m",
                  mechanism=True) as rec:
        _log(rec, d, slice(0, n), mechanism=True)
    chains0 = d["chains"][0]
    bases = _static_of(path, "mechanism/world/motors", "Points2D:positions")
    np.testing.assert_allclose(bases, chains0[:, 0], atol=1e-6)
    labels = _static_of(path, "mechanism/world/motor_labels", "Points2D:labels")
    assert labels == ["motor 1", "motor 2", "motor 3"]
    label_colors = _static_of(path, "mechanism/world/motor_labels", "Points2D:colors")
    chain_colors = _static_of(path, "mechanism/world/chains", "LineStrips2D:colors")
    assert label_colors == chain_colors[:3]
    tau_colors = [_static_of(path, f"tau/tau{j}", "SeriesLines:colors")[0] for j in (1, 2, 3)]
    assert chain_colors == tau_colors  # chain i and tau_i: one colour
    r, g, b = motor_color(0)
    assert tau_colors[0] == (r << 24) | (g << 16) | (b << 8) | 0xFF
    span = float(np.ptp(chains0.reshape(-1, 2), axis=0).max())
    (bar,) = _static_of(path, "mechanism/world/scale", "LineStrips2D:strips")
    length, text = scale_bar(span, "m")
    assert np.linalg.norm(np.subtract(bar[1], bar[0])) == pytest.approx(length, rel=1e-6)
    assert _static_of(path, "mechanism/world/scale", "LineStrips2D:labels") == [text]
    assert max(np.asarray(bar)[:, 1]) < chains0[:, :, 1].min()  # below the mechanism
    assert _static_of(path, "mechanism/world/target", "Points2D:show_labels") == [False]
    (where,) = _static_of(path, "mechanism/world/target_label", "Points2D:positions")
    assert _static_of(path, "mechanism/world/target_label", "Points2D:labels") == ["target"]
    assert np.linalg.norm(np.subtract(where, target)) > 0.1 * span  # not on the ee


def test_no_grid_cell_stays_empty(tmp_path: Path) -> None:
    """Bug seen: with a 7th panel (Motor health) the cell beside it stayed empty. An odd last
    panel now takes the whole width of its row."""
    import rerun.blueprint as rrb

    for mech, cols in ((True, 2), (False, 3)):
        with Recorder(tmp_path / f"g{mech}.rrd", recording_name="g", c_true=C_TRUE, n_act=3,
                      mechanism=mech) as rec:
            rec.add_series_panel("health", "Motor health", rrb.Corner2D.LeftBottom)
            root = rec.blueprint().root_container
        plots = root.contents[-1] if mech else root
        assert plots.kind == rrb.components.ContainerKind.Vertical
        rows = list(plots.contents)
        sizes = [len(r.contents) if isinstance(r, rrb.Container) else 1 for r in rows]
        assert sum(sizes) == 7 and sizes[:-1] == [cols] * (len(sizes) - 1)
        assert isinstance(rows[-1], rrb.View) and str(rows[-1].origin) == "health"
