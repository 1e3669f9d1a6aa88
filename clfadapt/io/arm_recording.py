"""A Rerun recording of a run on any MJCF robot (:func:`clfadapt.sim.arm_loop.simulate_arm`).

Entities (time line ``sim_time``):

    world/bodies/<body>             rr.Transform3D: the body's xpos and xquat, every sample
                                    drawn (at most ``DRAW_HZ`` per second of sim time)
    world/bodies/<body>/g<i>        the body's geoms, static, in its frame: boxes, capsules,
                                    cylinders, spheres, ellipsoids and meshes
    world/ee                        rr.Points3D: the end effector
    world/ee_path                   rr.LineStrips3D: its whole path (static)
    world/target                    the target (regulation) or the reference path (tracking)
    error/<axis>                    X1 per task axis [mm of the model's length unit x 1000]
    error/norm                      |X1|
    velocity/<axis>                 X2 per axis [unit/s]
    u/<actuator>                    the normalised command u_j (1 = the actuator's limit)
    chat/<ij>                       Chat entries; chat_true/<ij> the true C (dashed level)
    lyapunov/V, lyapunov/W          V and W
    cond                            cond(J_u) along the run
    events                          rr.TextLog: faults, payload, joint limits, the stop
    run                             rr.TextDocument: the command line and the summary

The recording is written to ``PATH.partial`` and renamed onto PATH when it is complete, so
a reader never sees a half-written file under the final name (a run that diverged is
recorded up to its stop, with the stop in ``events``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from clfadapt.io.outputs import commit_partial, partial_path
from clfadapt.io.recording import tee_to_viewer

__all__ = ["DRAW_HZ", "body_ids", "write_arm_recording"]

TIMELINE = "sim_time"
DRAW_HZ = 100.0
"""Largest rate [1/s of sim time] at which the 3-D bodies are recorded."""

_AXES = "xyz"


def body_ids(model: mujoco.MjModel) -> list[int]:
    """The bodies that carry a drawable geom (not the world)."""
    out = []
    for b in range(1, model.nbody):
        g0, n = int(model.body_geomadr[b]), int(model.body_geomnum[b])
        if n > 0 and any(int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_PLANE)
                         for g in range(g0, g0 + n)):
            out.append(b)
    return out


def _name(model: mujoco.MjModel, b: int) -> str:
    nm = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in nm)


def _time(t: np.ndarray) -> rr.TimeColumn:
    ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate((q[..., 1:], q[..., :1]), axis=-1)


def _rgba(model: mujoco.MjModel, g: int) -> list[int]:
    mat = int(model.geom_matid[g])
    c = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return [round(255 * float(v)) for v in c]


def _geom_archetype(model: mujoco.MjModel, g: int) -> Any:
    """The geom's shape in its own frame, or None (planes, height fields)."""
    T = mujoco.mjtGeom
    typ = int(model.geom_type[g])
    size = model.geom_size[g]
    col = [_rgba(model, g)]
    if typ == int(T.mjGEOM_BOX):
        return rr.Boxes3D(half_sizes=[size], colors=col, fill_mode="solid")
    if typ == int(T.mjGEOM_SPHERE):
        r = float(size[0])
        return rr.Ellipsoids3D(half_sizes=[[r, r, r]], colors=col, fill_mode="solid")
    if typ == int(T.mjGEOM_ELLIPSOID):
        return rr.Ellipsoids3D(half_sizes=[size], colors=col, fill_mode="solid")
    if typ == int(T.mjGEOM_CAPSULE):  # MuJoCo: centred, along z; Rerun: from its origin
        r, h = float(size[0]), float(size[1])
        return rr.Capsules3D(lengths=[2 * h], radii=[r], translations=[[0.0, 0.0, -h]],
                             colors=col, fill_mode="solid")
    if typ == int(T.mjGEOM_CYLINDER):
        r, h = float(size[0]), float(size[1])
        return rr.Cylinders3D(lengths=[2 * h], radii=[r], colors=col, fill_mode="solid")
    if typ == int(T.mjGEOM_MESH):
        mid = int(model.geom_dataid[g])
        va, vn = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        fa, fn = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
        return rr.Mesh3D(vertex_positions=model.mesh_vert[va:va + vn],
                         triangle_indices=model.mesh_face[fa:fa + fn],
                         albedo_factor=col[0])
    return None


def _scalars(rec: rr.RecordingStream, path: str, t: rr.TimeColumn, v: np.ndarray) -> None:
    rec.send_columns(path, indexes=[t], columns=rr.Scalars.columns(scalars=np.asarray(v, float)))


def blueprint(m: int, events: bool = True) -> rrb.Blueprint:
    """3-D view and text on the left, the time series on the right (legends in a corner,
    off the curves where the panel has few series)."""
    corner = rrb.PlotLegend(corner=rrb.Corner2D.RightTop)
    hidden = rrb.PlotLegend(visible=False)
    series = rrb.Grid(
        rrb.TimeSeriesView(origin="error", name="Position error X1 [mm] (black: norm)",
                           plot_legend=corner),
        rrb.TimeSeriesView(origin="velocity", name="Velocity error X2 [unit/s]",
                           plot_legend=corner),
        rrb.TimeSeriesView(origin="u", name="Normalised command u (grey: the limit)",
                           plot_legend=hidden),
        rrb.TimeSeriesView(origin="chat", name="Chat entries (grey: the true C)",
                           plot_legend=hidden),
        rrb.TimeSeriesView(origin="lyapunov", name="V, W", plot_legend=corner),
        rrb.TimeSeriesView(origin="cond", name="cond(J_u)", plot_legend=hidden),
        grid_columns=2, name="Time series")
    left: list[Any] = [rrb.Spatial3DView(origin="world", name="Robot")]
    shares = [5]
    if events:
        left.append(rrb.TextLogView(origin="events", name="Events"))
        shares.append(1)
    left.append(rrb.TextDocumentView(origin="run", name="Run"))
    shares.append(2)
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*left, row_shares=shares), series,
                                        column_shares=[2, 3]), collapse_panels=True)


def write_arm_recording(path: str | os.PathLike[str], model: mujoco.MjModel, res: Any,
                        text: str = "", *, spawn: bool = False, port: int = 9876) -> Path:
    """Write ``res`` (a run of :func:`~clfadapt.sim.arm_loop.simulate_arm`) on ``model``
    to ``path`` (module docstring); returns the path.

    ``spawn``: also send it to a Rerun viewer started for it (``--spawn``,
    :func:`clfadapt.io.recording.tee_to_viewer`): the arm's recording is made after the run
    from its arrays, so the viewer receives the whole run at once, not sample by sample; where
    no viewer starts, a warning says so and only the file is written."""
    path = Path(path)
    part = partial_path(path)
    m = int(res.meta["m"])
    names = res.meta["actuators"]
    rec = rr.RecordingStream("clfadapt-arm")
    if not (spawn and tee_to_viewer(rec, part, port)):
        rec.save(str(part))
    has_events = bool(res.meta.get("events")) or res.status != "completed"
    rec.send_blueprint(blueprint(m, events=has_events))
    t = np.asarray(res.t)
    tc = _time(t)
    # the robot: static geoms per body, moving body frames
    bids = res.extras["body_ids"]
    dt_draw = 1.0 / DRAW_HZ
    if t.size:
        keep = np.unique(np.concatenate((np.searchsorted(t, np.arange(0.0, t[-1], dt_draw)),
                                         [t.size - 1])))
    else:
        keep = np.zeros(0, dtype=int)
    tk = _time(t[keep])
    for j, b in enumerate(bids):
        bp = f"world/bodies/{_name(model, b)}"
        g0, n = int(model.body_geomadr[b]), int(model.body_geomnum[b])
        for g in range(g0, g0 + n):
            arch = _geom_archetype(model, g)
            if arch is None:
                continue
            gp = f"{bp}/g{g}"
            rec.log(gp, rr.Transform3D(translation=model.geom_pos[g],
                                       quaternion=rr.Quaternion(xyzw=_xyzw(model.geom_quat[g]))),
                    static=True)
            rec.log(gp, arch, static=True)
        if keep.size:
            rec.send_columns(bp, indexes=[tk], columns=rr.Transform3D.columns(
                translation=res.extras["body_pos"][keep, j],
                quaternion=_xyzw(res.extras["body_quat"][keep, j])))
    ee = np.asarray(res.extras["ee"])
    if ee.shape[0]:
        rec.send_columns("world/ee", indexes=[tk], columns=rr.Points3D.columns(
            positions=ee[keep], radii=np.full(keep.size, 0.006),
            colors=np.tile([230, 60, 60, 255], (keep.size, 1))))
        rec.log("world/ee_path", rr.LineStrips3D([ee[keep]], colors=[[230, 60, 60, 255]],
                                                 radii=[0.001]), static=True)
    xr = np.asarray(res.extras["x_ref3"])
    if xr.shape[0]:
        if res.meta.get("reference"):
            rec.log("world/target", rr.LineStrips3D([xr[keep]], colors=[[60, 160, 60, 255]],
                                                    radii=[0.0015]), static=True)
        else:
            rec.log("world/target", rr.Points3D([xr[0]], radii=[0.008],
                                                colors=[[60, 160, 60, 255]],
                                                labels=["target"]), static=True)
    # time series
    axes = res.meta["axes"]
    x = np.asarray(res.x)
    for i, a in enumerate(axes):
        rec.log(f"error/{a}", rr.SeriesLines(names=[f"X1 {a}"]), static=True)
        _scalars(rec, f"error/{a}", tc, 1e3 * x[:, i])
        rec.log(f"velocity/{a}", rr.SeriesLines(names=[f"X2 {a}"]), static=True)
        _scalars(rec, f"velocity/{a}", tc, x[:, m + i])
    rec.log("error/norm", rr.SeriesLines(names=["|X1|"], colors=[[0, 0, 0]], widths=[2.0]),
            static=True)
    _scalars(rec, "error/norm", tc, 1e3 * np.linalg.norm(x[:, :m], axis=1))
    u = np.asarray(res.tau)
    for j, nm in enumerate(names):
        p = f"u/{j + 1}_{_safe(nm)}"
        rec.log(p, rr.SeriesLines(names=[f"u{j + 1} {nm}"]), static=True)
        _scalars(rec, p, tc, u[:, j])
    share = float(res.meta.get("torque_share", 1.0))
    for lim in ((1.0, -1.0) if t.size else ()):
        p = f"u/limit_{'p' if lim > 0 else 'm'}"
        rec.log(p, rr.SeriesLines(names=["limit"], colors=[[120, 120, 120]], widths=[1.0]),
                static=True)
        _scalars(rec, p, _time(t[[0, -1]]), np.full(2, lim * share))
    ch = np.asarray(res.c_hat)
    for i in range(m):
        for j in range(m):
            p = f"chat/{_AXES[i]}{_AXES[j]}"
            rec.log(p, rr.SeriesLines(names=[f"Chat {_AXES[i]}{_AXES[j]}"]), static=True)
            _scalars(rec, p, tc, ch[:, i, j])
            if t.size:
                q = f"chat/true_{_AXES[i]}{_AXES[j]}"
                rec.log(q, rr.SeriesLines(names=[f"C {_AXES[i]}{_AXES[j]}"], widths=[0.5],
                                          colors=[[120, 120, 120]]), static=True)
                _scalars(rec, q, _time(t[[0, -1]]), np.full(2, float(res.c_true[i, j])))
    for nm in ("V", "W"):
        _scalars(rec, f"lyapunov/{nm}", tc, getattr(res, nm))
    _scalars(rec, "cond", tc, res.extras["cond"])
    ev = list(res.meta.get("events", []))
    if res.status != "completed" and res.message:
        ev.append((float(t[-1]) if t.size else 0.0, "stop", res.message))
    for te, kind, txt in ev:
        rec.set_time(TIMELINE, duration=float(te))
        rec.log("events", rr.TextLog(f"{kind}: {txt}",
                                     level="ERROR" if kind == "stop" else "WARN"))
    rec.log("run", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    rec.disconnect()
    commit_partial(part, path)
    return path


def _safe(s: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in s)
