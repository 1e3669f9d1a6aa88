"""A tracking run's recording: the reference path in the mechanism view, x_d beside x."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from clfadapt.io.recording import Recorder, _chunks, read_recording
from clfadapt.run.runner import Outputs, run_case
from clfadapt.run.scenarios import Scenario


def _origins(container: object) -> list[str]:
    out = []
    for c in getattr(container, "contents", []):
        out += [str(c.origin)] if hasattr(c, "origin") else _origins(c)
    return out


def test_layout_has_the_tracking_panel_only_when_tracking(tmp_path: Path) -> None:
    for mech in (True, False):
        with Recorder(tmp_path / f"a{mech}.rrd", recording_name="a", c_true=np.eye(2),
                      n_act=3, mechanism=mech, tracking=True) as rec:
            assert "tracking" in _origins(rec.blueprint().root_container)
        with Recorder(tmp_path / f"b{mech}.rrd", recording_name="b", c_true=np.eye(2),
                      n_act=3, mechanism=mech) as rec:
            assert "tracking" not in _origins(rec.blueprint().root_container)


def test_a_tracking_run_records_x_d_and_the_path(tmp_path: Path) -> None:
    sc = Scenario(plant="manipulator", reference="circle:0.03,0.5", duration=1.0)
    out = tmp_path / "c.rrd"
    res, code = run_case(sc, Outputs(rrd=out), stdout=open(tmp_path / "o.txt", "w"))
    assert code == 0
    d = read_recording(out)
    xr = res.extras["x_ref"]
    for j, axis in enumerate("xy"):
        t, v = d[f"tracking/{axis}_d"]
        np.testing.assert_allclose(t, res.t, atol=1e-9)  # ns resolution
        np.testing.assert_allclose(v, xr[:, j])
        np.testing.assert_allclose(d[f"tracking/{axis}"][1], res.x[:, j] + xr[:, j])
    path = [c for c in _chunks(out) if c.entity_path == "/mechanism/world/reference"]
    assert len(path) == 1 and path[0].is_static
    pts = np.asarray(path[0].to_record_batch().column("LineStrips2D:strips").to_pylist()[0][0])
    np.testing.assert_allclose(np.hypot(pts[:, 0] + 0.03, pts[:, 1]), 0.03, atol=1e-6)
