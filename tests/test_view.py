"""What the Rerun viewer gets from clfadapt.io.recording.Recorder: layout (blueprint), legends,
the a/β panel, and the generic sizes (any number of actuators and kinematic chains).

These tests inspect the blueprint object and the static/temporal data in the written file;
each one fails on the layout that a user saw misbehave in the viewer (see the comments).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
import rerun.blueprint as rrb

from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.io.recording import (
    Recorder,
    read_component,
    read_recording,
    scalar_entity_paths,
    symlog10,
)

C_TRUE = np.array([[1.0, 2.0], [3.0, 4.0]])


pytestmark = pytest.mark.usefixtures("strict_rerun")


def _run(n: int, n_act: int, *, n_chains: int = 3, seed: int = 0) -> dict[str, np.ndarray]:
    """Synthetic run shaped like the paper's manipulator run: over 20 s, |a| falls from 0.03
    to ~4e-5 (with a sign change at 12 s) and β from 0.17 to ~2e-9."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 20.0, n)
    decay = np.exp(-t)  # 1 -> 2e-9
    return {
        "t": t,
        "x": rng.standard_normal((n, 4)),
        "c_hat": rng.standard_normal((n, 2, 2)),
        "tau": rng.standard_normal((n, n_act)),
        "V": decay * 0.006,
        "W": 0.002 + decay * 0.005,
        # a: spike at t = 0, changes sign at t = 12 s; β >= 0
        "a": 0.03 * np.exp(-t / 3) * (1.0 + 0.3 * np.sin(3 * t)) * np.sign(12.0 - t + 1e-9),
        "beta": 0.17 * decay**1.1 * (1.0 + 0.5 * np.sin(2 * t) ** 2),
        "chains": rng.standard_normal((n, n_chains, 3, 2)),
        "ee": rng.standard_normal((n, 2)),
    }


_ARGS = ("t", "x", "c_hat", "tau", "V", "W", "a", "beta")


def _log(rec: Recorder, d: dict[str, np.ndarray], sl: slice = slice(None), **mech: bool) -> None:
    extra = {}
    if mech.get("mechanism"):
        extra = {"chains": d["chains"][sl], "ee": d["ee"][sl], "target": np.array([0.1, 0.2])}
    rec.log_columns(*(d[k][sl] for k in _ARGS), **extra)


def _static(path: Path, component: str) -> dict[str, list]:
    """{entity path: value} of one static component (e.g. "SeriesLines:names")."""
    out: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(path).stream().collect().stream():
        if not chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if component in batch.schema.names:
            out[chunk.entity_path.lstrip("/")] = batch.column(component).to_pylist()[-1]
    return out


def _file_views(path: Path) -> list[list[tuple[str, str]]]:
    """Per blueprint in the file: its views as (class identifier, origin)."""
    reader = rr.chunk.RrdReader(path)
    result = []
    for store in reader.blueprints():
        views: dict[str, dict[str, str]] = {}
        for chunk in reader.stream(store=store).collect().stream():
            batch = chunk.to_record_batch()
            for name in ("ViewBlueprint:class_identifier", "ViewBlueprint:space_origin"):
                if name in batch.schema.names and not pa.types.is_timestamp(
                    batch.schema.field(name).type
                ):
                    views.setdefault(chunk.entity_path, {})[name] = batch.column(name).to_pylist()[
                        -1
                    ][0]
        result.append(
            sorted(
                (
                    v.get("ViewBlueprint:class_identifier", ""),
                    v.get("ViewBlueprint:space_origin", ""),
                )
                for v in views.values()
            )
        )
    return result


def _walk(part: object) -> Iterator[object]:
    """Every container and view of a blueprint (depth first)."""
    yield part
    for child in getattr(part, "contents", None) or ():
        if isinstance(child, (rrb.Container, rrb.View)):
            yield from _walk(child)


def _views(bp: rrb.Blueprint) -> list[rrb.View]:
    return [p for p in _walk(bp.root_container) if isinstance(p, rrb.View)]


def _shown_sontag_view(bp: rrb.Blueprint) -> rrb.View:
    """The a/β view a user sees first: the active tab of a Tabs, else the view itself."""
    for part in _walk(bp.root_container):
        if isinstance(part, rrb.Container) and part.kind == rrb.components.ContainerKind.Tabs:
            views = [v for v in part.contents if isinstance(v, rrb.View)]
            if any(str(v.origin).startswith("sontag") for v in views):
                return views[int(part.active_tab or 0)]
    (view,) = [v for v in _views(bp) if str(v.origin).startswith("sontag")]
    return view


# ------------------------------------------------------------------- the a/β panel


def test_symlog10_properties() -> None:
    s = 1e-7
    x = np.array([-1e-2, -1e-5, 0.0, 1e-9, 1e-5, 1e-2, np.nan])
    y = symlog10(x, s)
    np.testing.assert_allclose(y[[0, 1]], -y[[5, 4]])  # odd
    assert y[2] == 0.0 and np.isnan(y[-1])
    assert np.all(np.diff(y[:-1]) > 0)  # monotonic: ordering and sign survive
    np.testing.assert_allclose(y[5], 5.0, atol=1e-4)  # |x| = s * 10**5 -> y = 5
    np.testing.assert_allclose(y[3], np.log10(1.01))  # linear below s


def test_sontag_panel_shows_the_late_time_part(tmp_path: Path) -> None:
    """Bug seen: a/β was one spike at t = 0, then flat. The shown view must plot a transform
    under which the second half of the run spans a good part of the plotted range."""
    n = 4000
    d = _run(n, 3)
    path = tmp_path / "ab.rrd"
    with Recorder(path, recording_name="ab", c_true=C_TRUE, n_act=3) as rec:
        for lo in range(0, n, 1000):
            _log(rec, d, slice(lo, lo + 1000))
        bp = rec.blueprint()
    view = _shown_sontag_view(bp)
    assert isinstance(view, rrb.TimeSeriesView)
    data = read_recording(path)
    # the entities the shown view plots: origin and below, honouring a "+ path" contents list
    origin = str(view.origin).strip("/")
    contents = view.contents
    if isinstance(contents, str) and contents != "$origin/**":
        contents = [contents]
    if isinstance(contents, (list, tuple)):
        plotted = [c.removeprefix("+ ").strip() for c in contents]
    else:
        plotted = [k for k in data if k == origin or k.startswith(origin + "/")]
    assert len(plotted) == 2, plotted
    late = d["t"] >= 10.0
    for key in plotted:
        _, y = data[key]
        late_span = np.ptp(y[late])
        assert late_span > 0.25 * np.ptp(y), f"{key}: the late half is flat in the view"
    # the raw values stay in the file, bit for bit
    np.testing.assert_array_equal(data["sontag/a"][1], d["a"])
    np.testing.assert_array_equal(data["sontag/beta"][1], d["beta"])


def test_symlog_series_values_floor_and_legend(tmp_path: Path) -> None:
    n = 1000
    d = _run(n, 2)
    path = tmp_path / "floor.rrd"
    with Recorder(path, recording_name="f", c_true=C_TRUE, n_act=2) as rec:
        _log(rec, d, slice(0, 500))
        _log(rec, d, slice(500, n))
    # auto floor: 6 decades below the first chunk's peak (β(0) = 0.17), a power of ten
    assert rec.sontag_floor == pytest.approx(1e-7)
    data = read_recording(path)
    np.testing.assert_allclose(data["sontag/symlog/a"][1], symlog10(d["a"], 1e-7))
    np.testing.assert_allclose(data["sontag/symlog/beta"][1], symlog10(d["beta"], 1e-7))
    assert set(data) == set(scalar_entity_paths(2))
    names = _static(path, "SeriesLines:names")
    assert (names["sontag/symlog/a"][0], names["sontag/symlog/beta"][0]) == ("a", "β")
    # bug seen: s changed from run to run (1e-7, 1e-9, 1e-5) without a word; the shown tab's
    # title names it and its rule
    title = str(_shown_sontag_view(rec.blueprint()).name)
    assert "s = 1e-7" in title and "peak × 1e-6" in title, title

    path2 = tmp_path / "fixed.rrd"
    with Recorder(path2, recording_name="f", c_true=C_TRUE, n_act=2, sontag_floor=1e-3) as rec2:
        _log(rec2, d)
    np.testing.assert_allclose(read_recording(path2)["sontag/symlog/a"][1], symlog10(d["a"], 1e-3))
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigurationError, match="sontag_floor"):
            Recorder(
                tmp_path / "x.rrd", recording_name="x", c_true=C_TRUE, n_act=2, sontag_floor=bad
            )


def test_raw_a_beta_view_is_one_tab_away(tmp_path: Path) -> None:
    with Recorder(tmp_path / "t.rrd", recording_name="t", c_true=C_TRUE, n_act=2) as rec:
        bp = rec.blueprint()
    (tabs,) = [
        p
        for p in _walk(bp.root_container)
        if isinstance(p, rrb.Container) and p.kind == rrb.components.ContainerKind.Tabs
    ]
    assert [str(v.origin) for v in tabs.contents] == ["sontag/symlog", "sontag"]
    assert int(tabs.active_tab) == 0  # symlog shown first
    raw = tabs.contents[1]
    assert sorted(raw.contents) == ["+ sontag/a", "+ sontag/beta"]  # not the symlog series


# ------------------------------------------------------------------------- C legend


def test_c_hat_legend_is_small(tmp_path: Path) -> None:
    """Bugs seen: 8 long legend entries (c11 estimate [N·s/m], c11 true [N·s/m], ...) covered a
    quarter of the plot; then one "true C" swatch stood for four lines of four colours. Now:
    4 short entries, each true-C line with its estimate's name and colour (the legend merges
    equal names into one entry), thinner."""
    d = _run(100, 3)
    path = tmp_path / "legend.rrd"
    with Recorder(path, recording_name="l", c_true=C_TRUE, n_act=3, position_unit="m") as rec:
        _log(rec, d)
        bp = rec.blueprint()
    names = {
        k: v[0] for k, v in _static(path, "SeriesLines:names").items() if k.startswith("c_hat/")
    }
    assert len(names) == 8
    entries = set(names.values())
    assert len(entries) == 4, entries
    assert max(len(e) for e in entries) <= 8, entries
    est = [f"c_hat/{c}" for c in ("c11", "c12", "c21", "c22")]
    colors = _static(path, "SeriesLines:colors")
    widths = _static(path, "SeriesLines:widths")
    assert len({names[k] for k in est}) == 4 and len({colors[k][0] for k in est}) == 4
    for k in est:  # one entry, one colour per entry: the true line is thinner
        assert names[k + "_true"] == names[k] and colors[k + "_true"] == colors[k]
        assert widths[k + "_true"][0] < widths[k][0]
    # the view puts the legend in a corner (not hidden)
    (c_view,) = [v for v in _views(bp) if str(v.origin) == "c_hat"]
    legend = c_view.properties["PlotLegend"]
    assert legend.visible is None or bool(legend.visible.as_arrow_array()[0].as_py())
    assert legend.corner is not None


# --------------------------------------------------------------------------- events


@pytest.mark.parametrize("mechanism", [False, True])
def test_events_panel_only_after_an_event(tmp_path: Path, mechanism: bool) -> None:
    """Bug seen: the empty Events panel took room. It is now added at the first event."""
    d = _run(200, 3)
    quiet, loud = tmp_path / "quiet.rrd", tmp_path / "loud.rrd"
    kw = {"c_true": C_TRUE, "n_act": 3, "mechanism": mechanism}
    with Recorder(quiet, recording_name="q", **kw) as rec:
        _log(rec, d, mechanism=mechanism)
        assert not any(isinstance(v, rrb.TextLogView) for v in _views(rec.blueprint()))
        assert not rec.has_events
    per_bp = _file_views(quiet)  # the layout, re-sent once with the auto Sontag floor
    assert len(per_bp) == 2
    assert all(cls != "TextLog" for views in per_bp for cls, _ in views), per_bp
    assert ("TimeSeries", "sontag/symlog") in per_bp[-1]

    with Recorder(loud, recording_name="l", **kw) as rec:
        _log(rec, d, slice(0, 100), mechanism=mechanism)
        rec.log_event(0.5, "something happened", "warn")
        _log(rec, d, slice(100, 200), mechanism=mechanism)
        assert any(isinstance(v, rrb.TextLogView) for v in _views(rec.blueprint()))
        assert rec.has_events
    per_bp = _file_views(loud)
    assert len(per_bp) == 3  # re-sent with the Sontag floor, then once at the first event
    assert sum(("TextLog", "events") in views for views in per_bp) == 1
    times, texts = read_component(loud, "events", "TextLog:text")
    assert times.tolist() == [0.5] and "happened" in str(texts[0])


def test_an_exception_adds_the_events_panel(tmp_path: Path) -> None:
    d = _run(100, 2)
    path = tmp_path / "exc.rrd"
    with pytest.raises(RuntimeError):
        with Recorder(path, recording_name="e", c_true=C_TRUE, n_act=2) as rec:
            _log(rec, d)
            raise RuntimeError("boom")
    assert any(("TextLog", "events") in views for views in _file_views(path))


# --------------------------------------------------------------- generic sizes


@pytest.mark.parametrize("n_act", [1, 4, 12])
def test_any_number_of_actuators(tmp_path: Path, n_act: int) -> None:
    n = 300
    d = _run(n, n_act)
    path = tmp_path / f"k{n_act}.rrd"
    with Recorder(path, recording_name="k", c_true=C_TRUE, n_act=n_act, position_unit="m") as rec:
        _log(rec, d, slice(0, 120))
        _log(rec, d, slice(120, n))
    data = read_recording(path)
    assert set(data) == set(scalar_entity_paths(n_act))
    for j in range(n_act):
        np.testing.assert_array_equal(data[f"tau/tau{j + 1}"][1], d["tau"][:, j])
    colors = _static(path, "SeriesLines:colors")
    names = _static(path, "SeriesLines:names")
    tau_colors = [colors[f"tau/tau{j + 1}"][0] for j in range(n_act)]
    assert all(c is not None for c in tau_colors)
    # neighbours differ; the palette cycles (10 colours)
    assert all(a != b for a, b in itertools.pairwise(tau_colors))
    if n_act > 10:
        assert tau_colors[10] == tau_colors[0]
    assert names[f"tau/tau{n_act}"] == [f"τ{n_act} [N·m]"]


@pytest.mark.parametrize("n_chains", [1, 2, 5, 8])
def test_any_number_of_chains(tmp_path: Path, n_chains: int) -> None:
    n = 200
    d = _run(n, 3, n_chains=n_chains)
    path = tmp_path / f"m{n_chains}.rrd"
    with Recorder(path, recording_name="m", c_true=C_TRUE, n_act=3, mechanism=True) as rec:
        _log(rec, d, slice(0, 90), mechanism=True)
        _log(rec, d, slice(90, n), mechanism=True)
    assert rec.n_chains == n_chains
    times, strips = read_component(path, "mechanism/world/chains", "LineStrips2D:strips")
    assert times.size == n
    np.testing.assert_array_equal(np.stack(strips), d["chains"].astype(np.float32))
    _, joints = read_component(path, "mechanism/world/joints", "Points2D:positions")
    assert np.stack(joints).shape == (n, 3 * n_chains, 2)
    colors = _static(path, "LineStrips2D:colors")["mechanism/world/chains"]
    labels = _static(path, "LineStrips2D:labels")["mechanism/world/chains"]
    assert len(colors) == n_chains and labels == [f"chain {i + 1}" for i in range(n_chains)]
    tau = _static(path, "SeriesLines:colors")
    # chain i in motor i's colour: the colour of tau_i (bug seen: chain 1 orange, tau1 blue)
    for i in range(min(n_chains, 3)):
        assert colors[i] == tau[f"tau/tau{i + 1}"][0]
    assert len(set(colors[: min(n_chains, 10)])) == min(n_chains, 10)


def test_n_chains_fixed_by_constructor_or_first_chunk(tmp_path: Path) -> None:
    d3, d4 = _run(50, 2, n_chains=3), _run(50, 2, n_chains=4)
    kw = {"recording_name": "c", "c_true": C_TRUE, "n_act": 2, "mechanism": True}
    with Recorder(tmp_path / "a.rrd", n_chains=4, **kw) as rec:
        with pytest.raises(ShapeError, match="chains"):
            _log(rec, d3, mechanism=True)
        _log(rec, d4, mechanism=True)
    with Recorder(tmp_path / "b.rrd", **kw) as rec:
        assert rec.n_chains is None
        _log(rec, d3, mechanism=True)
        assert rec.n_chains == 3
        with pytest.raises(ShapeError, match="chains"):
            _log(rec, d4, mechanism=True)  # the count cannot change mid-run
    with Recorder(tmp_path / "c.rrd", **kw) as rec:
        bad = d3["chains"][:, :, :2]  # two points per chain
        with pytest.raises(ShapeError, match="chains"):
            rec.log_columns(*(d3[k] for k in _ARGS), chains=bad)
        with pytest.raises(ShapeError, match="chains"):
            rec.log_columns(*(d3[k] for k in _ARGS), chains=np.zeros((50, 0, 3, 2)))
        assert rec.n_chains is None  # a rejected chunk fixes nothing
    for bad_m in (0, -2, 1.5, True):
        with pytest.raises(ConfigurationError, match="n_chains"):
            Recorder(tmp_path / "d.rrd", n_chains=bad_m, **kw)


def test_layout_without_mechanism_is_a_3x2_grid(tmp_path: Path) -> None:
    with Recorder(tmp_path / "g.rrd", recording_name="g", c_true=C_TRUE, n_act=2) as rec:
        bp = rec.blueprint()
    root = bp.root_container
    assert root.kind == rrb.components.ContainerKind.Grid  # just the plots, nothing else
    assert int(root.grid_columns) == 3 and len(root.contents) == 6
