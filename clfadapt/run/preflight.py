"""What ``sims/paper.py`` checks before the first run writes anything.

Every run of the command line is checked before any of them starts, so a bad path or a run
that cannot fit fails at once (exit 2, one line) and not after an hour, and ``--case all``
never loses its second run to the first one's bad path:

- the outputs (:mod:`clfadapt.io.outputs`): ``--out`` ends in ``.rrd``, ``--npz`` gets numpy's
  ``.npz`` (the path printed is the file written), each folder is writable, no path is a
  directory or a device, no two outputs share a file;
- the time grid: dt divides the duration (see :func:`clfadapt.sim.buffers.check_timing`);
- the start: on the MuJoCo plants x0 must be reachable and inside what MuJoCo accepts;
- the disk: the recording needs about :func:`rrd_bytes` (measured: 18.2 bytes per scalar
  channel and sample, plus the mechanism), the npz :func:`npz_bytes`; together they must fit
  in the free space of their filesystem;
- the memory: a run that keeps its samples for ``--npz`` needs :func:`memory_bytes`, which
  must fit in the available memory. Without ``--npz`` a run streams (bounded memory).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.io.memory import available_bytes
from clfadapt.io.outputs import (
    check_distinct,
    check_output,
    check_space,
    fmt_bytes,
    npz_path,
)
from clfadapt.run.runner import Outputs, needs_all_samples
from clfadapt.run.scenarios import Scenario, count_steps, default_x0, prepare_view

__all__ = ["MUJOCO_MAX", "check_runs", "check_x0", "memory_bytes", "npz_bytes", "rrd_bytes"]

MUJOCO_MAX = 1e10  # mjMAXVAL: MuJoCo resets any qpos or qvel beyond this
RRD_BYTES_PER_VALUE = 21.0  # [B] per scalar channel and logged sample (measured 18.2-20.2)
RRD_BYTES_MECHANISM = 200.0  # [B] per drawn mechanism sample (3 chains, joints, ee, trail)
MEMORY_MARGIN = 0.9  # a run may plan on this share of the available memory
DRAW_EVERY = 10  # the runner draws the mechanism every this many samples


def _k(sc: Scenario) -> int:
    spec = sc.robot()
    return 2 if spec is None else int(spec.view.k)


def logged_samples(n: int, every: int) -> int:
    """Samples kept of ``n`` with ``--log-every`` ``every``: 0, every, ... and the last."""
    return n if every <= 1 else -(-n // every) + (1 if (n - 1) % every else 0)


def rrd_bytes(sc: Scenario, n: int, every: int = 1) -> float:
    """About the size [B] of the recording of ``n`` samples."""
    k = _k(sc)
    rows = logged_samples(n, every)
    spec = sc.robot()
    per = RRD_BYTES_PER_VALUE * (16 + k)
    if spec is not None and spec.mechanism:
        per += RRD_BYTES_MECHANISM / max(1, DRAW_EVERY // max(1, every))
    return rows * per + 1e5


def _row_bytes(sc: Scenario, draw: bool) -> float:
    """Bytes of one kept sample: the table row and the per-sample extras."""
    k = _k(sc)
    extra = 0.0
    if sc.faults:  # the commanded torque, the true and the believed health
        extra += 8.0 * 3 * k
    elif sc.torque_limit is not None or sc.law == "prop1-bounded":  # the commanded torque
        extra += 8.0 * k
    spec = sc.robot()
    if spec is not None:
        extra += 8.0  # loop_residual
        if draw and spec.mechanism:  # chains (m chains x 3 points x 2) + ee
            extra += 8.0 * (int(getattr(spec.view, "n_chains", 3)) * 3 * 2 + 2)
    return 8.0 * (14 + k) + extra


def npz_bytes(sc: Scenario, n: int, every: int = 1, draw: bool = False) -> float:
    """About the size [B] of the npz of ``n`` samples."""
    return logged_samples(n, every) * _row_bytes(sc, draw) + 1e4


def memory_bytes(sc: Scenario, n: int, every: int = 1, draw: bool = False,
                 probe_bytes: float = 0.0) -> float:
    """About the memory [B] a run needs to keep its samples (for ``--npz``): the table and
    extras (every sample while it runs when ``every`` is 1), the probe's own per-sample rows
    (``probe_bytes`` per sample), and the copy the result is made of."""
    row = _row_bytes(sc, draw)
    if every <= 1:
        return n * (2 * row + probe_bytes)
    return logged_samples(n, every) * 3 * row + 1e7


def _probe_bytes(view: Any, draw: bool) -> float:
    """Bytes per sample of a view's geometry probe's own rows."""
    m = 4 * DRAW_EVERY
    probe = view.geometry_probe(m, DRAW_EVERY, draw)
    return sum(arr.nbytes for arr, _ in probe.private()) / m


def check_x0(sc: Scenario, view: Any) -> None:
    """ConfigurationError unless x0 is a state MuJoCo keeps (IK reachable, |qpos|, |qvel|
    within mjMAXVAL): MuJoCo would reset it, and the run would report its reset state."""
    x0 = default_x0(sc.plant) if sc.x0 is None else np.asarray(sc.x0, dtype=float)
    text = ",".join(f"{v:g}" for v in x0)
    if not np.all(np.abs(x0) < MUJOCO_MAX):
        raise ConfigurationError(f"--x0 {text}: MuJoCo resets any state beyond "
                                 f"{MUJOCO_MAX:g} (mjMAXVAL)")
    view.reset("home")
    view.set_task_state(view.target + x0[:2], x0[2:])  # unreachable: SingularConfigurationError
    d = view.data
    if not (np.all(np.abs(d.qpos) < MUJOCO_MAX) and np.all(np.abs(d.qvel) < MUJOCO_MAX)):
        raise ConfigurationError(f"--x0 {text}: puts the model's joints beyond {MUJOCO_MAX:g} "
                                 "(mjMAXVAL), which MuJoCo resets")


def _as_given(path: Path, what: str, suffix: str | None = None,
              given: Path | None = None, kind: str | None = None, force: bool = False) -> Path:
    """The checked path as the user wrote it (the file it points to if it is a symlink: that
    file is written, under its own name). ``given``: the name before numpy's ``.npz`` was
    appended, which must not be a device. ``kind``: what the file holds (an existing file
    that is not one is refused unless ``force``)."""
    if given is not None and given != path:
        check_output(given, what, force=True)  # e.g. --npz /dev/full: not /dev/full.npz
    real = check_output(path, what, suffix, kind=kind, force=force)
    return real if path.is_symlink() else path


def check_runs(runs: Sequence[tuple[Scenario, Outputs]], model_path: str | None = None,
               force: bool = False) -> list[Outputs]:
    """Check every run's outputs, time grid, start, disk and memory; the outputs with their
    real paths (absolute, ``.npz`` appended to a name that lacks it; a link's target as it
    is). Raises ConfigurationError (OutputError) on the first problem; ``force``: replace an
    existing file that is not a recording (npz) too."""
    outs: list[Outputs] = []
    labels: list[tuple[str, Any]] = []
    space: list[tuple[str, Any, float]] = []
    avail = available_bytes()
    for sc, out in runs:
        n = count_steps(sc.duration, sc.dt) + 1
        every = out.log_every
        tag = f" ({sc.case} on {sc.plant})" if len(runs) > 1 else ""
        rrd = None if out.rrd is None else _as_given(out.rrd, "--out", ".rrd", kind="rrd",
                                                     force=force)
        npz = None if out.npz is None else _as_given(npz_path(out.npz), "--npz", None, out.npz,
                                                     kind="npz", force=force)
        outs.append(replace(out, rrd=rrd, npz=npz))
        labels += [(f"--out{tag}", rrd), (f"--npz{tag}", npz)]
        draw = rrd is not None
        probe = 0.0
        if sc.plant != "ode":
            view = prepare_view(sc, model_path)
            check_x0(sc, view)
            probe = _probe_bytes(view, draw)
        if rrd is not None:
            space.append((f"--out{tag}", rrd, rrd_bytes(sc, n, every)))
        if npz is not None:
            space.append((f"--npz{tag}", npz, npz_bytes(sc, n, every, draw)))
        if npz is not None or needs_all_samples(sc):
            need = memory_bytes(sc, n, every, draw, probe)
            if avail is not None and need > MEMORY_MARGIN * avail:
                rows = max(1.0, MEMORY_MARGIN * avail / max(need / n, 1.0))
                hint = max(2, math.ceil(n / rows) * 2)
                raise ConfigurationError(
                    f"{sc.case} on {sc.plant}: keeping {n} samples in memory needs about "
                    f"{fmt_bytes(need)} of memory, {fmt_bytes(avail)} is available; use "
                    f"--log-every {hint} or more, a shorter --duration, or no --npz (the "
                    "recording alone streams in bounded memory)")
    check_distinct(labels)
    check_space(space)
    return outs
