"""Issue 26: the whole robot's view reads at a glance. The error panels plot errors (what the
sensor and the estimator gave minus x_d) in mm and mm/s, the torque panel has the limit and
the commanded torque, the believed health is drawn over the true one, the command line and
the summary are inside the file, and the legends are off the curves."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun as rr

from clfadapt.io.recording import Recorder, _chunks, read_recording
from clfadapt.run.runner import Outputs, run_case
from clfadapt.run.scenarios import Scenario

COMMAND = "paper.py --plant manipulator --reference circle:0.03,0.5 --encoder 65536"


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, str]:
    """A short whole-robot run: tracking, encoders and the filter, a limit, a dead motor."""
    out = tmp_path_factory.mktemp("whole") / "w.rrd"
    sc = Scenario(case="C1", plant="manipulator", reference="circle:0.03,0.5",
                  x0=np.zeros(4), encoder=65536, estimator="kalman", torque_limit=0.1,
                  faults=("motor1:off@0.3",), fault_mode="known", duration=0.6)
    text = io.StringIO()
    res, rc = run_case(sc, Outputs(rrd=out), stdout=text, stderr=io.StringIO(),
                       command=COMMAND)
    assert rc == 0
    return out, res, text.getvalue()


def _static(path: Path, entity: str, component: str) -> Any:
    for chunk in _chunks(path):
        if chunk.is_static and chunk.entity_path == "/" + entity:
            batch = chunk.to_record_batch()
            if component in batch.schema.names:
                return batch.column(component).to_pylist()[-1]
    raise KeyError((entity, component))


def test_error_panels_plot_the_sensor_and_estimate_minus_x_d_in_mm(whole: Any) -> None:
    out, res, _ = whole
    d = read_recording(out)
    xr, xm, xe = res.extras["x_ref"], res.extras["x_meas"], res.extras["x_est"]
    for k, axis in enumerate("xy"):
        np.testing.assert_allclose(d[f"state/position_mm/{axis}"][1], 1e3 * res.x[:, k])
        np.testing.assert_allclose(d[f"state/velocity_mm/{axis}"][1], 1e3 * res.x[:, 2 + k])
        for tag, src in (("meas", xm), ("est", xe)):
            np.testing.assert_allclose(d[f"state/position_mm/{axis}_{tag}"][1],
                                       1e3 * (src[:, k] - xr[:, k]), atol=1e-9)
            np.testing.assert_allclose(d[f"state/velocity_mm/{axis}_{tag}"][1],
                                       1e3 * (src[:, 2 + k] - xr[:, 2 + k]), atol=1e-9)
            np.testing.assert_allclose(d[f"state/position/{axis}_{tag}"][1],
                                       src[:, k] - xr[:, k])
    # errors: of the order of X1 (sub-mm), not the circle's 30 mm
    assert np.max(np.abs(d["state/position_mm/x_meas"][1])) < 2.0
    assert np.max(np.abs(d["state/position_mm/x_est"][1])) < 2.0


def test_the_torque_panel_has_the_limit_and_the_commanded_torque(whole: Any) -> None:
    out, res, _ = whole
    d = read_recording(out)
    for side, sign in (("upper", 1.0), ("lower", -1.0)):
        t, v = d[f"tau/limit/{side}"]
        np.testing.assert_array_equal(v, [sign * 0.1, sign * 0.1])
        np.testing.assert_allclose(t, [res.t[0], res.t[-1]], atol=1e-9)
    cmd = res.extras["tau_cmd"]
    differ = [j for j in range(3) if not np.array_equal(cmd[:, j], res.tau[:, j])]
    assert differ  # the limit clips what some motor is told
    for j in range(3):
        path = f"tau/commanded/tau{j + 1}"
        if j in differ:
            np.testing.assert_array_equal(d[path][1], cmd[:, j])
        else:
            assert path not in d


def test_the_torque_panel_title_says_what_its_extra_lines_are(tmp_path: Path) -> None:
    with Recorder(tmp_path / "t.rrd", recording_name="t", c_true=np.eye(2), n_act=2,
                  position_unit="m") as rec:
        def title() -> str:
            return {str(v.origin): str(v.name)
                    for v in _views(rec.blueprint().root_container)}["tau"]

        assert title() == "Torques τ [N·m]"
        t = np.linspace(0.0, 1.0, 5)
        tau = np.ones((5, 2))
        assert rec.log_commanded_torque(t, tau, tau) == []  # nothing differs: nothing drawn
        assert title() == "Torques τ [N·m]"
        cmd = tau.copy()
        cmd[3, 1] = 2.0
        assert rec.log_commanded_torque(t, cmd, tau) == [2]
        rec.log_torque_limit(t, 1.0)
        assert title() == "τ [N·m] by motor · thin: commanded, grey: ±limit"


def test_the_command_line_and_the_summary_are_in_the_file(whole: Any) -> None:
    out, _, printed = whole
    doc = _static(out, "run/summary", "TextDocument:text")
    doc = str(doc[0] if isinstance(doc, list) else doc)
    assert COMMAND in doc
    assert _static(out, "run/summary", "TextDocument:media_type") in ("text/markdown",
                                                                      ["text/markdown"])
    for row in printed.splitlines()[1:]:  # every row of the printed summary but the view
        if row.strip().startswith(("recording", "npz")):
            continue
        assert row in doc, row


def test_believed_health_is_drawn_as_markers_over_the_true_lines(whole: Any) -> None:
    out, res, _ = whole
    d = read_recording(out)
    widths = [_static(out, f"health/motor{j}", "SeriesLines:widths")[0] for j in (1, 2, 3)]
    assert widths[0] > widths[1] > widths[2]
    assert _static(out, "health/believed/motor1", "SeriesPoints:markers") is not None
    t, b = d["health/believed/motor1"]
    believed = res.extras["health_believed"][:, 0]
    np.testing.assert_array_equal(b, believed[np.searchsorted(res.t, t)])
    change = np.flatnonzero(np.diff(believed))[0]
    assert res.t[change] in t and res.t[change + 1] in t  # the step is where it happened


def _views(part: Any) -> list[Any]:
    out = []
    for c in getattr(part, "contents", None) or ():
        if hasattr(c, "origin"):
            out.append(c)
        out += _views(c)
    return out


def test_legends_are_off_the_error_panels_and_the_events_panel_is_tall(tmp_path: Path) -> None:
    with Recorder(tmp_path / "l.rrd", recording_name="l", c_true=np.eye(2), n_act=3,
                  position_unit="m", plot_position_unit="mm", mechanism=True,
                  tracking=True) as rec:
        rec.log_event(0.0, "fault", "error")
        rec.log_run_text("paper.py", "row  1")
        root = rec.blueprint().root_container
        views = {str(v.origin): v for v in _views(root)}
        for origin in ("state/position_mm", "state/velocity_mm", "tracking"):
            legend = views[origin].properties["PlotLegend"]
            # to_pylist: rerun 0.41's batch indexes to a pyarrow scalar, which is truthy
            assert legend.visible is not None
            assert not legend.visible.as_arrow_array().to_pylist()[0]
        assert "state/velocity" not in views  # the velocity panel plots mm/s
        assert "run" in views and "events" in views
        names = {origin: str(v.name) for origin, v in views.items()}
        assert names["state/position_mm"] == "X1 = x − x_d [mm]"
        assert names["state/velocity_mm"] == "X2 = ẋ − ẋ_d [mm/s]"
        # the Events log and the mechanism: at least 3 / 8 of the column for the events
        left = root.contents[0].contents[0]
        shares = [float(s) for s in left.row_shares]
        assert shares[1] / sum(shares) >= 0.3


def test_the_recording_is_readable_by_the_installed_rerun(whole: Any) -> None:
    out, _, _ = whole
    assert rr.chunk.RrdReader(out).stream().collect() is not None


def test_every_event_is_marked_on_the_time_series_panels(whole: Any) -> None:
    """Issue 26: markers for the fault and every event on the time-series panels. The fault
    at 0.3 s (an error: a red cross) is on the error, velocity, C, torque, Lyapunov, path
    and health panels, at y = 0, at the fault's own time; the Sontag panel (symlog, no zero
    line) has none."""
    out, _, _ = whole
    d = read_recording(out)
    panels = ["state/position_mm", "state/velocity_mm", "c_hat", "tau", "lyapunov",
              "tracking", "health"]
    for origin in panels:
        t, y = d[f"{origin}/event_error"]
        assert list(t) == [pytest.approx(0.3)] and list(y) == [0.0], origin
        style = _static(out, f"{origin}/event_error", "SeriesPoints:markers")
        assert style == [rr.components.MarkerShape.Cross.value], style
        assert _static(out, f"{origin}/event_error", "SeriesPoints:names") == ["event (error)"]
    assert not any(k.startswith("sontag") and "event" in k for k in d)
    told = [k for k in d if k.endswith("/event_info")]
    assert "tau/event_info" in told  # the controller was told of the fault: an info event
