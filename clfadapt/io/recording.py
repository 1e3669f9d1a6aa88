"""Write a simulation to a Rerun ``.rrd`` file (and optionally a live viewer), and read it back.

Checked against rerun-sdk 0.41.0.

Layout of a recording (timeline ``sim_time``, a duration in seconds, stored in integer ns)::

    state/position/x, state/position/y     X1, position error          [position_unit]
    state/velocity/x, state/velocity/y     X2, velocity                [position_unit/s]
    state/position/x_meas, .../y_meas      X1 as the controller saw it (sensor stage only):
                                           the sensor's position minus x_d when tracking,
                                           an error like X1 (``_est``: the estimator's)
    state/position_mm/{x,y}[_meas|_est]    the same scaled for the X1 panel, with
    state/velocity_mm/{x,y}[_meas|_est]    ``plot_position_unit="mm"`` (e.g.; X2 in mm/s)
    state/velocity/x_meas, .../y_meas      X2 as the controller saw it (sensor stage only)
    tau/limit/{upper,lower}                +-B, the per-motor limit (:meth:`Recorder.
                                           log_torque_limit`)
    tau/commanded/tauK                     the commanded torque where it differs from the
                                           delivered tau_K (:meth:`Recorder.
                                           log_commanded_torque`)
    run/summary                            static rr.TextDocument (Markdown): the command
                                           line and the summary (:meth:`Recorder.log_run_text`)
    c_hat/c11 .. c_hat/c22                 adaptive estimate of C      [c_unit]
    c_hat/c11_true .. c_hat/c22_true       true C, constant reference  [c_unit]
    tau/tau1 .. tau/tauk                   actuator torques, any k >= 1 [tau_unit]
    lyapunov/V, lyapunov/W                 CLF V and Lyapunov function W of the theorem
    sontag/a, sontag/beta                  inputs of Sontag's formula, raw
    sontag/symlog/a, sontag/symlog/beta    the same through symlog10 (see :func:`symlog10`);
                                           these are what the a, β panel plots
    events                                 rr.TextLog (divergence messages, early stops, ...)

and, with ``mechanism=True`` (all in absolute plane coordinates [position_unit])::

    mechanism/world                        static Transform3D(scale=(1, -1, 1)): y points up
    mechanism/world/chains                 LineStrips2D, m strips (A_i -> B_i -> tip) per time,
                                           m = number of kinematic chains (any m >= 1)
    mechanism/world/joints                 Points2D, the 3 m points of the chains per time
    mechanism/world/ee                     Points2D, current end-effector position
    mechanism/world/ee_trail               Points2D, same positions; the blueprint shows this
                                           entity over [-inf, cursor] -> the path so far
    mechanism/world/target                 Points2D, static target position
    mechanism/world/target_label           Points2D, static: the word "target" just below it
    mechanism/world/motors                 Points2D, static: each base A_i, motor i's colour
    mechanism/world/motor_labels           Points2D, static: "motor i", outwards of A_i
    mechanism/world/scale                  LineStrips2D, static: a scale bar and its length
    mechanism/world/reference              LineStrips2D, static: the whole reference path
                                           (tracking runs, ``reference_path``)

and, for a tracking run (``tracking=True``; positions relative to the target)::

    tracking/x, tracking/y                 x = X1 + x_d, the position      [position_unit]
    tracking/x_d, tracking/y_d             x_d, the reference, thin lines  [position_unit]

Every scalar channel is its own entity with one scalar per row; names and units are in the
static ``rr.SeriesLines`` of each entity (legend). The true C entries are logged as a column at
the first and last time of every chunk: a constant line over the logged time range (SeriesLines
has no dash style, so the reference lines are thinner than the estimates). Each true line
has the name and colour of its estimate (``c11`` .. ``c22``; the unit is in the panel title):
the viewer's legend merges equal names into one entry, so it has 4 short entries, each in its
own colour (one "true C" entry for four lines of four colours was a bug). The same holds for
what a sensor saw (named as its axis, lighter) and for the believed motor health.

Colours: motor i's colour (:func:`motor_color`, tab10) is that of chain i in the mechanism
view, of tau_i and of its health line.

Viewer layout (:meth:`Recorder.blueprint`): the mechanism (if any) left, the time series right
in rows of 2 (3 without the mechanism; a last, shorter row shares the width, so no grid cell
stays empty); the a, β panel plots the symlog10 series (raw a, β one tab away) and its title
names the floor s; the Events log is added (the blueprint is sent again) only once an event is
logged, so an uneventful run gives all the room to the plots. The blueprint is also sent again
once the automatic floor is known (first chunk) and at the first sensor sample (the X1, X2
titles then say "light: as seen"). The time panel starts collapsed (play controls and time
slider only).

Rerun's 2-D views draw y downwards (rerun-io/rerun#1387: ViewCoordinates are ignored in 2-D
views), hence the mirror transform on ``mechanism/world``; the data themselves are stored
unmodified.

Bulk logging: everything goes through ``RecordingStream.send_columns``, one call per entity and
per :meth:`Recorder.log_columns` call. Line strips are sent as a partitioned column (m strips
per row), so per-time mechanism data cost about as much as the scalars. The cost is dominated
by the fixed cost of each call (~0.15 ms per entity), so call :meth:`Recorder.log_columns`
with chunks of many steps (>= 500); see :func:`bench_recording` for numbers.

Durability (measured with 0.41.0): the file sink writes from a background thread, and every
:meth:`Recorder.log_columns` / :meth:`Recorder.log_event` returns only after a blocking flush, so
what was logged is in the file (OS page cache) even if the process is then killed. (When teeing to
a live viewer the flush is only started, never waited for, so a stuck viewer cannot stall the
run.) :meth:`Recorder.close` (also run by ``with``, exception or not) flushes and writes the RRD
footer; the file then passes ``rerun rrd verify``. If ``close`` is never called but the
interpreter exits normally, Rerun's own finalizer still flushes and writes the footer. If the
process dies hard (SIGKILL, ``os._exit``, a segfault in the engine), the file has no footer:
:func:`read_recording` and the viewer read it anyway (RrdReader warns "no footer"), but
``rerun rrd verify`` rejects it; ``rerun rrd optimize -o FIXED.rrd FILE`` rewrites it with a
footer. If the kill hits in the middle of a write, the last message is partial: rerun-sdk 0.41's
``RrdReader`` refuses the whole file, 0.46's drops the partial message with only a log line.
:func:`read_recording` finds the cut from the message framing (:mod:`clfadapt.io.rrd_frames`),
warns, and reads the complete messages before it (or raises with ``repair=False``); any other
file ``RrdReader`` refuses is salvaged through ``rerun rrd optimize --continue-on-error``
(:func:`repair_recording`).

Write errors (measured with 0.41.0 on a full tmpfs): when the file sink's write fails (ENOSPC,
EIO), Rerun logs the error, its writer thread ends, and a flush without a timeout then waits for
ever (this hung runs for good); sometimes the writer hangs instead, and ``disconnect`` then waits
for ever too. So every flush waits at most 2 s at a time: a dead writer makes it raise at once;
after each wait the free space is checked (ENOSPC when the chunk cannot fit); a slow writer is
waited for while the file grows, and one that writes nothing for ``flush_timeout_s`` (5 s) is an
error (ETIMEDOUT). Closing is bounded the same way (:func:`stuck`). Before each chunk the free
space is checked as well (``os.statvfs``, ~2 us), and a chunk that would not fit stops the
recording before it is written. Either way :meth:`Recorder.log_columns` raises
:class:`RecordingWriteError` (an OSError naming the errno, found by a probe write beside the
file, and the last sim time the file holds), cuts the file back to the end of the last chunk
that was written whole (so ``RrdReader`` reads it without repair), and ignores every later call:
the loop stops with status ``error`` and the rest of the run (npz, summary) goes on. The
environment variable ``CLFADAPT_FAULT_WRITE=ERRNO@K`` (e.g. ``ENOSPC@3``) makes the K-th chunk
fail with that error, for tests: ``ENOSPC`` as the free-space check finds a full disk (the
chunk is not written, the footer is), any other errno as a write that failed (the file is cut
back to the last whole chunk, without a footer).

The footer (measured with 0.46.1: about 80 kB plus 0.5-2.5 kB per chunk) is written whenever
the disk lets it: the room it needs is reserved when the file is opened (:class:`_Reserve`,
an unlinked file of :func:`footer_reserve` bytes, grown as chunks are added) and given back
just before it is written, so a run stopped by a full disk ends with a file that ``rerun rrd
verify`` passes. Only a write that Rerun's own writer meets (the disk filled by another
process during the millisecond a chunk is written) still ends the file without one.

Signals: a chunk is logged inside :func:`clfadapt.io.signals.critical`, so Ctrl-C or SIGTERM
never leaves half a chunk (some entities logged, others not) that a retry would duplicate.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
import warnings
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.io import signals
from clfadapt.io.outputs import free_bytes, write_error
from clfadapt.io.rrd_frames import incomplete_tail

__all__ = [
    "TIMELINE",
    "Recorder",
    "RecordingWriteError",
    "bench_recording",
    "motor_color",
    "motor_color_light",
    "read_component",
    "read_recording",
    "repair_recording",
    "rerun_cli",
    "scalar_entity_paths",
    "scale_bar",
    "stuck",
    "tee_to_viewer",
]

_log = logging.getLogger(__name__)

TIMELINE = "sim_time"
"""Name of the (duration) timeline every temporal entity is logged on."""

APPLICATION_ID = "clfadapt"
APPLICATION_ID_MECHANISM = "clfadapt_mechanism"

_SCALARS_DESCRIPTOR = rr.Scalars.descriptor_scalars()
_LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")

# Colors (RGB): a qualitative palette (matplotlib tab10) for series, cycled for any number of
# series (_color), lighter variants for the measured (sensor) lines. Chain i, its motor's torque
# tau_i and its motor's health share colour i of this palette (_chain_color).
_TAB = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]
_TAB_LIGHT = [(174, 199, 232), (255, 187, 120), (152, 223, 138), (255, 152, 150)]


def _color(palette: Sequence[tuple[int, int, int]], i: int) -> tuple[int, int, int]:
    """The i-th colour of ``palette``, cycling: any number of series or chains gets a colour."""
    return palette[i % len(palette)]


def motor_color(i: int) -> tuple[int, int, int]:
    """Colour of motor i (0-based): its chain in the mechanism view, its torque tau_{i+1} and its
    health line all use it."""
    return _color(_TAB, i)


def motor_color_light(i: int) -> tuple[int, int, int]:
    """A lighter motor i colour (halfway to white): its commanded torque."""
    r, g, b = motor_color(i)
    return ((r + 255) // 2, (g + 255) // 2, (b + 255) // 2)


_LIMIT_COLOR = (170, 170, 170)
"""The torque limit's lines on the torque panel."""

_PLOT_UNITS = {("m", "mm"): 1e3, ("m", "cm"): 1e2, ("m", "um"): 1e6}
"""(position_unit, plot_position_unit) -> factor of the X1 series the viewer plots."""

_SCALE_BARS = (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1, 0.2, 0.5, 1.0)
"""Lengths [m] a mechanism scale bar may have: the largest at most a quarter of the span."""

_SYMLOG_DECADES = 6
"""Auto ``sontag_floor``: this many decades below the first chunk's peak of |a|, β."""

_SYMLOG_PATHS = ("sontag/symlog/a", "sontag/symlog/beta")

_C_ENTRIES = ("c11", "c12", "c21", "c22")


def scalar_entity_paths(n_act: int) -> list[str]:
    """All scalar entity paths a :class:`Recorder` with ``n_act`` actuators writes, in order."""
    return (
        ["state/position/x", "state/position/y", "state/velocity/x", "state/velocity/y"]
        + [f"c_hat/{c}" for c in _C_ENTRIES]
        + [f"c_hat/{c}_true" for c in _C_ENTRIES]
        + [f"tau/tau{j + 1}" for j in range(n_act)]
        + ["lyapunov/V", "lyapunov/W", "sontag/a", "sontag/beta", *_SYMLOG_PATHS]
    )


def symlog10(x: np.ndarray, floor: float) -> np.ndarray:
    """Signed log: ``sign(x) * log10(1 + |x| / floor)``, elementwise; NaN stays NaN.

    ``floor`` > 0 (same unit as ``x``) is where the scale turns linear: for |x| >> floor the
    result is ``sign(x) * (log10|x| - log10 floor)``, i.e. y = ±k means |x| ≈ floor * 10**k
    (k >= 1), and y = 0 means x = 0. Monotonic and odd, so sign changes and ordering survive.
    """
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        return np.sign(x) * np.log10(1.0 + np.abs(x) / floor)


def _auto_floor(a: np.ndarray, beta: np.ndarray) -> float:
    """``_SYMLOG_DECADES`` decades below the peak of the finite |a|, |β|, a power of ten.

    Falls back to 1e-6 when there is no finite non-zero value (e.g. a first chunk of zeros).
    """
    v = np.abs(np.concatenate([np.ravel(a), np.ravel(beta)]))
    v = v[np.isfinite(v) & (v > 0)]
    if v.size == 0:
        return 1e-6
    return float(10.0 ** (np.floor(np.log10(v.max())) - _SYMLOG_DECADES))


def _floor_label(floor: float) -> str:
    return f"{floor:.0e}".replace("e-0", "e-").replace("e+0", "e")


def _unit_suffix(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def _time_column(t: np.ndarray) -> rr.TimeColumn:
    """Seconds -> ``sim_time`` column, rounded to integer ns.

    (rerun's own float conversion truncates, so e.g. 0.003 s would become 2_999_999 ns.)
    """
    ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _scalar_column(values: np.ndarray) -> list[rr.ComponentColumn]:
    """One scalar per row, without the attrs/validation overhead of ``rr.Scalars.columns``."""
    return [rr.components.ScalarBatch(values).described(_SCALARS_DESCRIPTOR).partition()]


def _is_count(v: object) -> bool:
    """True for an integer >= 1 (bool excluded)."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1


def _port_open(port: int, timeout_s: float = 1.0) -> bool:
    """True if something accepts TCP connections on 127.0.0.1:port."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout_s):
            return True
    except OSError:
        return False


def tee_to_viewer(rec: rr.RecordingStream, path: str | os.PathLike[str], port: int = 9876,
                  stacklevel: int = 3) -> bool:
    """Spawn a Rerun viewer (the venv's ``rerun``, even if not on PATH) and send ``rec`` to it
    *and* to the file ``path`` (``set_sinks``). Where the viewer cannot be started (no
    display: it exits at once and nothing listens on ``port``), a warning says so and False is
    returned: the caller then writes the file only."""
    try:
        exe = Path(sys.executable).parent / "rerun"
        rr.spawn(
            port=port,
            connect=False,
            executable_path=str(exe) if exe.is_file() else None,
            recording=rec,
        )
        if not _port_open(port):  # e.g. no display: the viewer exited right away
            raise RuntimeError(f"no viewer is listening on port {port}")
        rec.set_sinks(rr.FileSink(str(path)), rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
    except Exception as exc:  # any failure: fall back to writing the file only
        warnings.warn(
            f"Recorder: could not spawn a Rerun viewer ({exc}); writing {path} only",
            RuntimeWarning,
            stacklevel=stacklevel,
        )
        return False
    return True


FAULT_ENV = "CLFADAPT_FAULT_WRITE"
"""``ERRNO@K``: the K-th chunk logged fails with that errno (tests of the write-error path)."""


def _parse_fault(text: str | None) -> tuple[int, int] | None:
    if not text:
        return None
    try:
        name, _, k = text.partition("@")
        code = getattr(errno, name.strip().upper()) if not name.strip().isdigit() else int(name)
        return int(code), max(1, int(k or 1))
    except (AttributeError, ValueError):
        raise ConfigurationError(f"{FAULT_ENV}={text!r}: expected ERRNO@K, e.g. ENOSPC@3"
                                 ) from None


_STUCK: list[rr.RecordingStream] = []  # streams whose close did not finish (see _disconnect)


def stuck() -> bool:
    """True if a recording's close did not finish (a dead writer): the process should then end
    with ``os._exit`` after flushing its output, or Rerun's exit handling may wait for ever."""
    return bool(_STUCK)


class RecordingWriteError(OSError):
    """The recording could not be written (ENOSPC, EIO, a writer that stopped or timed out).

    ``t_saved`` is the last sim time [s] the file holds (None: no chunk was saved)."""

    def __init__(self, code: int, text: str, path: str, t_saved: float | None) -> None:
        super().__init__(code, text, path)
        self.t_saved = t_saved

    def __str__(self) -> str:
        name = errno.errorcode.get(self.errno or 0, "error")
        held = ("nothing of the run" if self.t_saved is None
                else f"the run up to t = {self.t_saved:.4f} s")
        return (f"{name} ({self.strerror}) writing {self.filename}; the recording holds {held}")


_EVENT_MARKERS = {  # level -> (marker shape, colour, size) of its marker on the time series
    "CRITICAL": ("cross", (230, 40, 40), 12.0),
    "ERROR": ("cross", (230, 40, 40), 12.0),  # larger: a detection 10 ms later sits on it
    "WARN": ("diamond", (240, 200, 40), 6.0),
    "INFO": ("circle", (190, 190, 190), 4.0),
}


def footer_reserve(chunks: int) -> int:
    """Bytes [B] kept free for the footer of a file of ``chunks`` chunks (measured: 80 kB plus
    0.5-2.5 kB per chunk; twice that)."""
    return (256 << 10) + (8 << 10) * max(0, chunks)


class _Reserve:
    """Room held on the file system of ``folder``: an unlinked temporary file (``O_EXCL``:
    never a link) of ``size`` bytes allocated with ``posix_fallocate``. :meth:`grow` asks
    for more (False: the disk is full), :meth:`release` gives it back. A killed process
    gives it back too (the kernel frees an unlinked file with its last descriptor)."""

    def __init__(self, folder: Path, size: int) -> None:
        fd, name = tempfile.mkstemp(prefix=".clfadapt-reserve-", dir=folder)
        os.unlink(name)
        self._fd: int | None = fd
        self.size = 0
        if not self.grow(size):
            self.release()
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(folder))

    def grow(self, size: int) -> bool:
        if self._fd is None:
            return False
        if size <= self.size:
            return True
        try:
            os.posix_fallocate(self._fd, 0, size)
        except OSError as exc:
            if exc.errno in (errno.EOPNOTSUPP, errno.EINVAL):  # no fallocate: write zeros
                try:
                    os.pwrite(self._fd, b"\0" * (size - self.size), self.size)
                except OSError:
                    return False
            else:
                return False
        self.size = size
        return True

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
            self.size = 0

    def __del__(self) -> None:  # a Recorder whose setup failed after the reserve was made
        with contextlib.suppress(Exception):
            self.release()


def scale_bar(span: float, unit: str) -> tuple[float, str]:
    """A round scale-bar length for a drawing ``span`` wide (same unit) and its label: the
    largest of 1, 2, 5 x 10^k at most a quarter of the span; in mm when ``unit`` is "m"."""
    if unit == "m":
        fits = [b for b in _SCALE_BARS if b <= 0.25 * span] or [_SCALE_BARS[0]]
        b = fits[-1]
        return b, f"{b * 1e3:g} mm"
    k = np.floor(np.log10(max(0.25 * span, 1e-300)))
    cands = [m * 10.0 ** k for m in (1, 2, 5) if m * 10.0 ** k <= 0.25 * span] or [10.0 ** k]
    b = float(cands[-1])
    return b, f"{b:g}{(' ' + unit) if unit else ''}"


def _panels(views: list[rrb.View | rrb.Container], cols: int) -> rrb.Container:
    """``views`` in rows of ``cols``: a Grid when they fill it, else rows (a Vertical of
    Horizontals) whose last, shorter row shares the whole width: no empty cell."""
    if len(views) % cols == 0:
        return rrb.Grid(*views, grid_columns=cols, name="Time series")
    rows = [views[i:i + cols] for i in range(0, len(views), cols)]
    return rrb.Vertical(*[r[0] if len(r) == 1 else rrb.Horizontal(*r) for r in rows],
                        name="Time series")


class Recorder:
    """Records one simulation run into a Rerun ``.rrd`` file; use as a context manager.

    Args:
        path: Output ``.rrd`` file (overwritten; parent directories are created).
        recording_name: Name shown in the viewer's recording list.
        c_true: (2, 2) true damping matrix C, drawn as constant reference lines next to
            ``c_hat``.
        n_act: Number of actuators k >= 1: ``tau`` has shape (N, k).
        position_unit: Unit of positions, e.g. ``"m"``; ``""`` for the dimensionless paper
            example. Velocities are labelled ``position_unit/s``.
        mechanism: Also record and lay out the 2-D mechanism view (chains, end-effector,
            target).
        spawn: Also stream to a live viewer started with ``rerun`` (in addition to the file). If
            the viewer cannot be started, a warning is issued and only the file is written.
        tau_unit: Unit of the torques in the legend; default (None): ``"N·m"`` when
            ``position_unit`` is ``"m"``, else no unit.
        c_unit: Unit of C in the legend; default (None): ``"N·s/m"`` when ``position_unit`` is
            ``"m"``, else no unit.
        mechanism_every: Log the mechanism every this many steps (counted over the whole run,
            across chunks); 1 (default) logs every step, which is cheap enough at 20k steps (see
            module docstring).
        port: Port of the spawned viewer's gRPC server (only with ``spawn=True``).
        n_chains: Number m >= 1 of kinematic chains drawn in the mechanism view (``chains`` has
            shape (N, m, 3, 2)); default (None): taken from the first ``chains`` logged. Later
            chunks must keep it.
        sontag_floor: Linear threshold s > 0 of the symlog10 series of a and β (same unit as a,
            β); default (None): ``_SYMLOG_DECADES`` (6) decades below the first chunk's peak of
            |a|, |β|, rounded down to a power of ten. See :meth:`blueprint` for why.
        flush_timeout_s: The longest wait for a chunk to reach the file (and for the footer at
            close); a writer that takes longer is a write error (see the module docstring).
        tracking: The run tracks a reference: log x and x_d (``x_ref`` of :meth:`log_columns`)
            in a "Position x, reference x_d" panel (under the mechanism, or in the grid).
        reference_path: (n, 2) absolute points of the whole reference path [position_unit],
            drawn as a static line in the mechanism view (mechanism only).
        plot_position_unit: Unit the viewer plots X1 in, e.g. ``"mm"`` with
            ``position_unit="m"``: X1 (and what the sensor saw of it) is then also logged,
            scaled, as ``state/position_<unit>/{x,y}``, and the X1 panel plots those.
            ``state/position`` keeps ``position_unit`` (what :func:`read_recording` and the npz
            give stays SI). None (default): X1 is plotted as is.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        recording_name: str,
        c_true: np.ndarray,
        n_act: int,
        position_unit: str = "",
        mechanism: bool = False,
        spawn: bool = False,
        tau_unit: str | None = None,
        c_unit: str | None = None,
        mechanism_every: int = 1,
        port: int = 9876,
        n_chains: int | None = None,
        sontag_floor: float | None = None,
        flush_timeout_s: float = 5.0,
        tracking: bool = False,
        reference_path: np.ndarray | None = None,
        plot_position_unit: str | None = None,
    ) -> None:
        c_true = np.asarray(c_true, dtype=np.float64)
        if c_true.shape != (2, 2):
            raise ConfigurationError(f"Recorder: c_true must have shape (2, 2), got {c_true.shape}")
        if not _is_count(n_act):
            raise ConfigurationError(f"Recorder: n_act must be an integer >= 1, got {n_act!r}")
        if n_chains is not None and not _is_count(n_chains):
            raise ConfigurationError(
                f"Recorder: n_chains must be an integer >= 1 or None, got {n_chains!r}"
            )
        if sontag_floor is not None and not (np.isfinite(sontag_floor) and sontag_floor > 0):
            raise ConfigurationError(
                f"Recorder: sontag_floor must be finite and > 0 or None, got {sontag_floor!r}"
            )
        if plot_position_unit not in (None, position_unit) and (
                (position_unit, plot_position_unit) not in _PLOT_UNITS):
            raise ConfigurationError(f"Recorder: cannot plot {position_unit!r} positions in "
                                     f"{plot_position_unit!r}")
        if int(mechanism_every) < 1:
            raise ConfigurationError(
                f"Recorder: mechanism_every must be >= 1, got {mechanism_every}"
            )

        self.path = Path(path)
        self.recording_name = recording_name
        self.c_true = c_true
        self.n_act = int(n_act)
        self.position_unit = position_unit
        self.mechanism = bool(mechanism)
        self.mechanism_every = int(mechanism_every)
        self.n_chains: int | None = None if n_chains is None else int(n_chains)
        self.sontag_floor: float | None = None if sontag_floor is None else float(sontag_floor)
        self._floor_auto = sontag_floor is None
        metric = position_unit == "m"
        self.tau_unit = tau_unit if tau_unit is not None else ("N·m" if metric else "")
        self.c_unit = c_unit if c_unit is not None else ("N·s/m" if metric else "")
        self.velocity_unit = f"{position_unit}/s" if position_unit else ""
        self.plot_position_unit = (position_unit if plot_position_unit is None
                                   else plot_position_unit)
        self._pos_factor = _PLOT_UNITS.get((position_unit, self.plot_position_unit))
        self._pos_origin = ("state/position" if self._pos_factor is None
                            else f"state/position_{self.plot_position_unit}")
        self.plot_velocity_unit = (f"{self.plot_position_unit}/s" if self._pos_factor
                                   is not None else self.velocity_unit)
        self._vel_origin = ("state/velocity" if self._pos_factor is None
                            else f"state/velocity_{self.plot_position_unit}")
        self.tracking = bool(tracking)
        self.reference_path = (None if reference_path is None
                               else np.asarray(reference_path, dtype=np.float64))
        if self.reference_path is not None and (
                self.reference_path.ndim != 2 or self.reference_path.shape[1] != 2):
            raise ShapeError(f"Recorder: reference_path must have shape (n, 2), got "
                             f"{self.reference_path.shape}")

        self._closed = False
        self._n_logged = 0  # steps logged so far (for mechanism decimation)
        self._last_t: float | None = None
        self._target_logged: np.ndarray | None = None
        self._streaming = False
        self._has_events = False  # the blueprint shows the Events panel only once this is True
        self._chains_styled = False
        self._symlog_styled = False
        self.flush_timeout_s = float(flush_timeout_s)
        self.error: RecordingWriteError | None = None  # set once a write failed
        self._fault = _parse_fault(os.environ.get(FAULT_ENV))
        self._chunk_count = 0
        self._good_size = 0  # file size after the last chunk that reached the file whole
        self._good_t: float | None = None
        self._chunk_bytes = 0  # size of the largest chunk so far
        self._whole = False  # after an error: the file is still consistent (footer possible)
        self._pending_bytes = 0  # about the size of the chunk being written
        # (origin, name, legend corner): add_series_panel
        self._extra_panels: list[tuple[str, str, rrb.Corner2D | None]] = []
        self._event_marks: list[tuple[float, str]] = []  # (t, level): log_event's markers
        self._event_styled: set[str] = set()  # marker entities whose style is sent
        self._x_meas_styled = False
        self._x_meas_styled_plot = False
        self._styled: dict[str, bool] = {}  # x_meas / x_est series styled
        self._span: float | None = None  # the mechanism's size, from its first chains [unit]
        self._run_text = False  # log_run_text: the command line and the summary
        self._tau_commanded = False  # log_commanded_torque: commanded beside delivered
        self._tau_limit = False  # log_torque_limit: the per-motor limit

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._reserve: _Reserve | None = _Reserve(self.path.parent, footer_reserve(1))
        app_id = APPLICATION_ID_MECHANISM if self.mechanism else APPLICATION_ID
        self._rec = rr.RecordingStream(app_id, recording_id=uuid.uuid4())
        # Only sim_time: no wall-clock log_time timeline that the viewer could pick by default.
        self._rec.set_log_time_enabled(False)
        self._rec.set_log_tick_enabled(False)

        if spawn:
            self._streaming = self._start_tee(port)
        if not self._streaming:
            self._rec.save(self.path)

        self._rec.send_recording_name(recording_name)
        self._send_blueprint()
        self._log_static()
        self._flush_chunk(None, count=False)  # the header, layout and styles: what a cut keeps

    @property
    def has_events(self) -> bool:
        """True once :meth:`log_event` logged something (the layout then has the Events log)."""
        return self._has_events

    # ------------------------------------------------------------------ setup

    def _start_tee(self, port: int) -> bool:
        """Spawn a viewer and send to it *and* the file (``set_sinks``). False if it failed."""
        return tee_to_viewer(self._rec, self.path, port, stacklevel=4)

    def blueprint(self, *, events: bool | None = None) -> rrb.Blueprint:
        """The default layout: 2-D mechanism (if any) left, a grid of time-series panels right.

        ``events`` (default: :attr:`has_events`) adds the Events log (below the mechanism, or
        below the plots); without events it is left out, so it takes no room.

        The a, β panel is a pair of tabs. The first (shown) plots ``sontag/symlog/{a,beta}``,
        i.e. :func:`symlog10` of a and β with floor s = ``sontag_floor``: a and β fall by 3 to
        7 decades over a run (peak at t = 0, e.g. β: 0.17 -> 3e-8 in the manipulator run), so
        on a linear axis the whole run is one spike at t = 0 and a flat line after it. A
        clipped Y range (robust percentiles) was the other option; it only moves the problem
        (the tail, decades below the clip, is still flat, and the range is known only at the
        end of a run, too late for a live viewer). symlog10 shows every decade down to s at
        once, works live from the first chunk, keeps the sign of a (a < 0: the drift already
        decreases V), and reads simply: y = ±k means |value| ≈ s·10^k, y = 0 means 0; the
        legend names s. The second tab plots the raw a, β (linear, as stored).

        The title of the symlog tab says what s is (its value when given, else the rule: 6
        decades below the first chunk's peak, with the value in the legend entries).

        The C panel's legend has four entries, c11 .. c22, each in its own colour: the thin
        true-C line of an entry has the estimate's name and colour, and the viewer's legend
        merges equal names into one entry. The legends of X1 and X2 sit top right (over the
        settled part of a regulation run, not over the transient or the sensor's noise).
        Panels fill rows of 2 (3 without the mechanism; tall enough panels keep their Y tick
        labels); a last row with fewer panels shares the whole width, so no cell stays empty.
        The time panel starts collapsed (play controls and slider only).
        """
        events = self._has_events if events is None else bool(events)
        pos_u = _unit_suffix(self.plot_position_unit)
        vel_u = _unit_suffix(self.plot_velocity_unit)
        top_right = rrb.PlotLegend(corner=rrb.Corner2D.RightTop)
        hidden = rrb.PlotLegend(visible=False)  # the title says what each line is
        # short titles (a narrow panel cuts them): x blue, y orange as everywhere
        est = ", mid: estimate" if self._styled.get("est") else ""
        seen = f" · light: sensor{est}" if self._x_meas_styled else ""
        x1 = "X1 = x − x_d" if self.tracking else "Position error X1"
        x2 = "X2 = ẋ − ẋ_d" if self.tracking else "Velocity error X2"
        sontag = rrb.Tabs(
            rrb.TimeSeriesView(
                origin="sontag/symlog",
                name=self._sontag_title(),
                plot_legend=top_right,
            ),
            rrb.TimeSeriesView(
                origin="sontag",
                contents=["+ sontag/a", "+ sontag/beta"],
                name="a, β raw",
            ),
            active_tab=0,
            name="Sontag inputs a, β",
        )
        series = [
            rrb.TimeSeriesView(origin=self._pos_origin, name=f"{x1}{pos_u}{seen}",
                               plot_legend=hidden),
            rrb.TimeSeriesView(origin=self._vel_origin, name=f"{x2}{vel_u}{seen}",
                               plot_legend=hidden),
            rrb.TimeSeriesView(
                origin="c_hat",
                name=f"C estimate (thin: true C, same colour){_unit_suffix(self.c_unit)}",
                plot_legend=top_right,
            ),
            rrb.TimeSeriesView(origin="tau", name=self._tau_title(),
                               plot_legend=hidden if self._tau_commanded or self._tau_limit
                               else top_right),
            rrb.TimeSeriesView(origin="lyapunov", name="Lyapunov functions V, W"),
            sontag,
        ]
        series += [rrb.TimeSeriesView(origin=o, name=n, plot_legend=None if c is None else
                                      rrb.PlotLegend(corner=c))
                   for o, n, c in self._extra_panels]
        # Without the mechanism the plots have the whole window: 3 x 2 keeps them tall enough
        # for Y tick labels (the viewer drops them below ~20 px per tick).
        cols = 2 if self.mechanism else 3
        track = (rrb.TimeSeriesView(origin="tracking",
                                    name="Position x (x blue, y orange), reference x_d "
                                         f"(light, wide){_unit_suffix(self.position_unit)}",
                                    plot_legend=hidden)
                 if self.tracking else None)
        if track is not None and not self.mechanism:
            series.insert(0, track)
        plots = _panels(series, cols)
        log: rrb.View | rrb.Container = rrb.TextLogView(origin="events", name="Events")
        if self._run_text:  # the command line and the summary, one tab away
            log = rrb.Tabs(log, rrb.TextDocumentView(origin="run", name="Run: command, summary"),
                           active_tab=0, name="Events, run")
        if self.mechanism:
            trail_range = rrb.VisibleTimeRanges(
                timeline=TIMELINE,
                start=rrb.TimeRangeBoundary.infinite(),
                end=rrb.TimeRangeBoundary.cursor_relative(),
            )
            mech = rrb.Spatial2DView(
                origin="mechanism",
                name=f"Mechanism{_unit_suffix(self.position_unit)}, scale bar below",
                overrides={"mechanism/world/ee_trail": trail_range},
            )
            left: rrb.Container | rrb.View = (
                rrb.Vertical(mech, log, row_shares=[5, 3]) if events else mech
            )
            if track is not None:
                left = rrb.Vertical(left, track, row_shares=[2, 1])
            root: rrb.Container = rrb.Horizontal(left, plots, column_shares=[2, 3])
        else:
            root = rrb.Vertical(plots, log, row_shares=[4, 1]) if events else plots
        return rrb.Blueprint(
            root,
            rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
            rrb.BlueprintPanel(state="collapsed"),
        )

    def _tau_title(self) -> str:
        """Title of the torque panel: what its extra lines are, once they are logged."""
        what = [w for w, on in (("thin: commanded", self._tau_commanded),
                                ("grey: ±limit", self._tau_limit)) if on]
        if not what:
            return f"Torques τ{_unit_suffix(self.tau_unit)}"
        return f"τ{_unit_suffix(self.tau_unit)} by motor · {', '.join(what)}"

    def _sontag_title(self) -> str:
        """Title of the symlog a, β tab: it names the floor s, and for an automatic floor
        (known from the first chunk on) its rule: the first chunk's peak x 1e-6, rounded
        down to a power of ten."""
        s = self.sontag_floor
        if s is None:
            return f"Sontag a, β: symlog₁₀(1+|·|/s), s = peak × 1e-{_SYMLOG_DECADES}"
        rule = f" (peak × 1e-{_SYMLOG_DECADES})" if self._floor_auto else ""
        return f"Sontag a, β: symlog₁₀(1+|·|/s), s = {_floor_label(s)}{rule}"

    def _send_blueprint(self) -> None:
        self._rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)

    def _log_static(self) -> None:
        rec = self._rec
        pos_u = _unit_suffix(self.position_unit)
        vel_u = _unit_suffix(self.velocity_unit)
        tau_u = _unit_suffix(self.tau_unit)

        def style(path: str, name: str, color: tuple[int, ...], width: float = 1.5) -> None:
            rec.log(path, rr.SeriesLines(names=name, colors=[color], widths=width), static=True)

        for i, axis in enumerate("xy"):  # wider than the sensor's lines: seen around them
            style(f"state/position/{axis}", f"{axis}{pos_u}", _TAB[i], 2.5)
            style(f"state/velocity/{axis}", f"v{axis}{vel_u}", _TAB[i], 2.5)
            if self._pos_factor is not None:
                style(f"{self._pos_origin}/{axis}",
                      f"{axis}{_unit_suffix(self.plot_position_unit)}", _TAB[i], 2.5)
                style(f"{self._vel_origin}/{axis}",
                      f"v{axis}{_unit_suffix(self.plot_velocity_unit)}", _TAB[i], 2.5)
        for i, c in enumerate(_C_ENTRIES):
            style(f"c_hat/{c}", c, _TAB[i], 2.5)
            style(f"c_hat/{c}_true", c, _TAB[i], 1.0)  # same name: one legend entry per entry
        for j in range(self.n_act):
            style(f"tau/tau{j + 1}", f"τ{j + 1}{tau_u}", motor_color(j))
        style("lyapunov/V", "V", _TAB[0])
        style("lyapunov/W", "W", _TAB[1])
        style("sontag/a", "a", _TAB[0])
        style("sontag/beta", "β", _TAB[1])
        if self.sontag_floor is not None:
            self._style_symlog()
        if self.tracking:
            for i, axis in enumerate("xy"):
                style(f"tracking/{axis}", f"{axis}{pos_u}", _TAB[i], 2.0)
                # wide and half transparent: x_d shows around x, and x through it
                style(f"tracking/{axis}_d", f"{axis}_d{pos_u}", (*_TAB_LIGHT[i], 150), 5.0)
        if self.mechanism and self.reference_path is not None:
            rec.log(
                "mechanism/world/reference",
                rr.LineStrips2D(
                    [self.reference_path.astype(np.float32)],
                    colors=[(255, 215, 0, 140)],
                    radii=rr.Radius.ui_points(1.0),
                    labels=["reference"],
                    show_labels=False,
                    draw_order=15.0,
                ),
                static=True,
            )

        if self.mechanism:
            rec.log("mechanism/world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
            if self.n_chains is not None:
                self._style_chains()
            rec.log(
                "mechanism/world/joints",
                rr.Points2D.from_fields(
                    colors=[(230, 230, 230)], radii=rr.Radius.ui_points(3.5), draw_order=30.0
                ),
                static=True,
            )
            rec.log(
                "mechanism/world/ee",
                rr.Points2D.from_fields(
                    colors=[(255, 255, 255)],
                    radii=rr.Radius.ui_points(5.0),
                    labels=["end-effector"],
                    show_labels=False,
                    draw_order=40.0,
                ),
                static=True,
            )
            rec.log(
                "mechanism/world/ee_trail",
                rr.Points2D.from_fields(
                    colors=[(150, 150, 150)], radii=rr.Radius.ui_points(1.0), draw_order=10.0
                ),
                static=True,
            )

    def _style_chains(self) -> None:
        """Static colours (cycled; chain i in motor i's colour, as tau_i) and labels of the
        ``n_chains`` strips, once it is known."""
        m = self.n_chains
        assert m is not None
        self._rec.log(
            "mechanism/world/chains",
            rr.LineStrips2D.from_fields(
                colors=[motor_color(i) for i in range(m)],
                radii=rr.Radius.ui_points(2.5),
                labels=[f"chain {i + 1}" for i in range(m)],
                show_labels=False,
                draw_order=20.0,
            ),
            static=True,
        )
        self._chains_styled = True

    def _log_target_label(self, target: np.ndarray) -> None:
        """The word "target" on a dot-less point below the target, so that it never covers the
        end effector sitting on the target (its own label is hidden)."""
        span = self._span if self._span is not None else 0.1 * _SCALE_BARS[-1]
        self._rec.log(
            "mechanism/world/target_label",
            rr.Points2D([target - np.array([0.0, 0.12 * span])], colors=[(255, 215, 0)],
                        radii=0.0, labels=["target"], show_labels=True,
                        draw_order=36.0),
            static=True,
        )

    def _log_bases(self, chains0: np.ndarray) -> None:
        """Static from one row of chains (m, 3, 2): a label "motor i" at each base A_i (in
        chain i's colour) and a scale bar with its length, below the mechanism."""
        bases = np.asarray(chains0[:, 0], dtype=np.float64)
        pts = np.asarray(chains0, dtype=np.float64).reshape(-1, 2)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = float(max(hi - lo))
        self._span = span
        m = bases.shape[0]
        colors = [motor_color(i) for i in range(m)]
        self._rec.log(
            "mechanism/world/motors",
            rr.Points2D(bases.astype(np.float32), colors=colors, radii=rr.Radius.ui_points(4.5),
                        labels=[f"motor {i + 1}" for i in range(m)], show_labels=False,
                        draw_order=32.0),
            static=True,
        )
        # the labels sit outwards of the bases (away from their centroid), off the chains
        out = bases - bases.mean(axis=0)
        norm = np.linalg.norm(out, axis=1, keepdims=True)
        out = np.where(norm > 0, out / np.where(norm > 0, norm, 1.0), [[0.0, -1.0]])
        self._rec.log(
            "mechanism/world/motor_labels",
            rr.Points2D((bases + 0.07 * span * out).astype(np.float32), colors=colors,
                        radii=0.0,
                        labels=[f"motor {i + 1}" for i in range(m)], show_labels=True,
                        draw_order=33.0),
            static=True,
        )
        length, label = scale_bar(span, self.position_unit)
        y = lo[1] - 0.08 * span
        bar = np.array([[lo[0], y], [lo[0] + length, y]], dtype=np.float32)
        self._rec.log(
            "mechanism/world/scale",
            rr.LineStrips2D([bar], colors=[(230, 230, 230)], radii=rr.Radius.ui_points(1.5),
                            labels=[label], show_labels=True, draw_order=50.0),
            static=True,
        )
        if self._target_logged is not None:
            self._log_target_label(self._target_logged)

    def _style_symlog(self) -> None:
        """Static legend of the symlog10 a, β series (short names: a small legend); the
        panel's title names the floor s, so an automatic floor re-sends the layout once."""
        floor = self.sontag_floor
        assert floor is not None
        for path, name, color in ((_SYMLOG_PATHS[0], "a", _TAB[0]),
                                  (_SYMLOG_PATHS[1], "β", _TAB[1])):
            self._rec.log(path, rr.SeriesLines(names=name, colors=[color], widths=1.5), static=True)
        if self._floor_auto:
            self._send_blueprint()  # the title now names the floor chosen from this chunk
        self._symlog_styled = True

    # ------------------------------------------------------- extra entities

    def add_series_panel(self, origin: str, name: str,
                         legend_corner: rrb.Corner2D | None = None) -> None:
        """One more time-series panel in the grid (entities under ``origin``, its legend in
        ``legend_corner``, default the viewer's); re-sends the layout."""
        self._extra_panels.append((origin, name, legend_corner))
        self._send_blueprint()
        for t, lvl in self._event_marks:  # the events logged before the panel existed
            self._mark_event(origin, t, lvl)
        if self._event_marks:
            self._flush_chunk(self._good_t, count=False)

    def log_run_text(self, command: str | None, summary: str) -> None:
        """The run's command line and its summary as a static Markdown ``rr.TextDocument`` on
        ``run/summary`` (the "Run" tab beside the Events log); re-sends the layout."""
        if self._closed:
            raise ConfigurationError("Recorder.log_run_text called after close()")
        if self.error is not None:
            return
        parts = []
        if command:
            parts += ["## Command", "", "```", command, "```", ""]
        parts += ["## Summary", "", "```", summary.rstrip("\n"), "```", ""]
        self._rec.log("run/summary", rr.TextDocument("\n".join(parts),
                                                     media_type=rr.MediaType.MARKDOWN),
                      static=True)
        self._run_text = True
        self._send_blueprint()
        self._flush_chunk(self._good_t, count=False)

    def log_torque_limit(self, t: np.ndarray, limit: float) -> None:
        """The per-motor torque limit ±``limit`` as two grey lines (``tau/limit/upper``,
        ``tau/limit/lower``: one legend entry) over the times ``t`` [s] on the torque panel."""
        t = np.asarray(t, dtype=np.float64)
        if t.size == 0 or self.error is not None:
            return
        ends = t[[0, -1]]
        name = f"±limit {limit:g}{_unit_suffix(self.tau_unit)}"
        for side, sign in (("upper", 1.0), ("lower", -1.0)):
            path = f"tau/limit/{side}"
            self._rec.log(path, rr.SeriesLines(names=name, colors=[_LIMIT_COLOR], widths=1.5),
                          static=True)
            self.send_columns(path, ends, rr.Scalars.columns(scalars=np.full(2, sign * limit)))
        self._tau_limit = True
        self._send_blueprint()

    def log_commanded_torque(self, t: np.ndarray, commanded: np.ndarray,
                             delivered: np.ndarray) -> list[int]:
        """What the controller commanded (n, k) beside what the motors delivered (n, k), on
        ``tau/commanded/tauJ``, thin and light in motor J's colour, for the motors where the
        two differ (a fault, the limit); returns those motors (1-based)."""
        t = np.asarray(t, dtype=np.float64)
        cmd = np.asarray(commanded, dtype=np.float64)
        tau = np.asarray(delivered, dtype=np.float64)
        if self.error is not None or cmd.shape != tau.shape or cmd.ndim != 2 or (
                cmd.shape[0] != t.size):
            return []
        differ = [j for j in range(cmd.shape[1])
                  if not np.array_equal(cmd[:, j], tau[:, j], equal_nan=True)]
        tau_u = _unit_suffix(self.tau_unit)
        for j in differ:
            path = f"tau/commanded/tau{j + 1}"
            self._rec.log(path, rr.SeriesLines(names=f"τ{j + 1} commanded{tau_u}",
                                               colors=[motor_color_light(j)], widths=1.0),
                          static=True)
            self.send_columns(path, t, rr.Scalars.columns(scalars=cmd[:, j]))
        if differ:
            self._tau_commanded = True
            self._send_blueprint()
        return [j + 1 for j in differ]

    def log_static(self, path: str, archetype: object) -> None:
        """A static archetype (a style, a legend) on ``path``."""
        self._rec.log(path, archetype, static=True)  # type: ignore[arg-type]

    def send_columns(self, path: str, t: np.ndarray, columns: object) -> None:
        """Columns (e.g. ``rr.Scalars.columns(...)``) of n rows at sim times ``t`` (n,) [s] on
        ``path``, one ``send_columns``; made durable like :meth:`log_columns`."""
        if self._closed:
            raise ConfigurationError("Recorder.send_columns called after close()")
        self._rec.send_columns(path, indexes=[_time_column(np.asarray(t, dtype=np.float64))],
                               columns=columns)  # type: ignore[arg-type]
        self._flush_chunk()

    # ---------------------------------------------------------------- logging

    def log_columns(
        self,
        t: np.ndarray,
        x: np.ndarray,
        c_hat: np.ndarray,
        tau: np.ndarray,
        V: np.ndarray,
        W: np.ndarray,
        a: np.ndarray,
        beta: np.ndarray,
        *,
        chains: np.ndarray | None = None,
        ee: np.ndarray | None = None,
        target: np.ndarray | None = None,
        x_ref: np.ndarray | None = None,
        x_meas: np.ndarray | None = None,
        x_est: np.ndarray | None = None,
    ) -> None:
        """Log one chunk of n consecutive steps (one ``send_columns`` per entity).

        An empty chunk (n = 0) is a no-op. Raises :class:`~clfadapt.errors.ShapeError` on a
        shape mismatch (nothing of the chunk is logged then).

        Args:
            t: (n,) sim time [s].
            x: (n, 4) state (X1 x, X1 y [position_unit]; X2 x, X2 y [position_unit/s]).
            c_hat: (n, 2, 2) estimate of C.
            tau: (n, k) actuator torques, k = ``n_act``.
            V: (n,) the CLF.
            W: (n,) the Lyapunov function of Theorem 1.
            a: (n,) Sontag's input a (also logged through :func:`symlog10`, as
                ``sontag/symlog/a``).
            beta: (n,) Sontag's input beta (likewise, ``sontag/symlog/beta``).
            chains: (n, m, 3, 2) per chain i < m the points A_i, B_i, tip [position_unit]
                (mechanism only); m = ``n_chains``, fixed by the constructor or by the first
                chains logged.
            ee: (n, 2) absolute end-effector position [position_unit] (mechanism only).
            target: (2,) absolute target position [position_unit] (mechanism only; static,
                re-logged only when it changes).
            x_ref: (n, 4) x_d, xdot_d relative to the target (tracking runs): logged as
                ``tracking/{x,y}_d`` beside x = X1 + x_d (``tracking/{x,y}``).
            x_meas: (n, 4) what the controller saw (a sensor stage), drawn thin and light beside
                x in the position and velocity panels; None (no sensor): nothing. Like ``x_est``
                (the estimator's output) it is the measured position and velocity relative to
                the target; with ``x_ref`` (tracking, where x is the error x - x_d) what is
                logged is its error ``x_meas - x_ref``, the quantity x is, so the panels plot
                errors only.
        """
        if self._closed:
            raise ConfigurationError("Recorder.log_columns called after close()")
        if self.error is not None:  # the file is cut off already: the run is stopping
            return
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 1:
            raise ShapeError(f"Recorder.log_columns: t must have shape (n,), got {t.shape}")
        n = t.shape[0]
        x = self._check("x", x, (n, 4))
        c_hat = self._check("c_hat", c_hat, (n, 2, 2))
        tau = self._check("tau", tau, (n, self.n_act))
        V = self._check("V", V, (n,))
        W = self._check("W", W, (n,))
        a = self._check("a", a, (n,))
        beta = self._check("beta", beta, (n,))
        if not self.mechanism and any(v is not None for v in (chains, ee, target)):
            raise ConfigurationError(
                "Recorder.log_columns: mechanism data given to a Recorder made with mechanism=False"
            )
        chains_a = None if chains is None else self._check_chains(chains, n)
        ee_a = None if ee is None else self._check("ee", ee, (n, 2))
        target_a = None if target is None else self._check("target", target, (2,))
        x_ref_a = None if x_ref is None else self._check("x_ref", x_ref, (n, 4))
        xm = None if x_meas is None else self._check("x_meas", x_meas, (n, 4))
        xe = None if x_est is None else self._check("x_est", x_est, (n, 4))
        if chains_a is not None and self.n_chains is None:
            self.n_chains = int(chains_a.shape[1])  # fixed from now on
        if n == 0:
            return
        # about what the chunk takes in the file (21 B per scalar and row, measured)
        self._pending_bytes = 21 * n * (16 + self.n_act + (4 if self.mechanism else 0))
        self._check_space(float(t[0]))
        with signals.critical():  # a chunk goes out whole: a signal waits until it is written
            self._send_chunk(t, x, c_hat, tau, V, W, a, beta, chains_a, ee_a, target_a,
                             x_ref_a, xm, xe)

    def _send_chunk(self, t: np.ndarray, x: np.ndarray, c_hat: np.ndarray, tau: np.ndarray,
                    V: np.ndarray, W: np.ndarray, a: np.ndarray, beta: np.ndarray,
                    chains_a: np.ndarray | None, ee_a: np.ndarray | None,
                    target_a: np.ndarray | None, x_ref_a: np.ndarray | None,
                    xm: np.ndarray | None = None, xe: np.ndarray | None = None) -> None:
        n = t.shape[0]
        rec = self._rec
        idx = [_time_column(t)]
        send = rec.send_columns
        send("state/position/x", indexes=idx, columns=_scalar_column(x[:, 0]))
        send("state/position/y", indexes=idx, columns=_scalar_column(x[:, 1]))
        send("state/velocity/x", indexes=idx, columns=_scalar_column(x[:, 2]))
        send("state/velocity/y", indexes=idx, columns=_scalar_column(x[:, 3]))
        if self._pos_factor is not None:  # what the X1, X2 panels plot, e.g. in mm, mm/s
            for j, axis in enumerate("xy"):
                send(f"{self._pos_origin}/{axis}", indexes=idx,
                     columns=_scalar_column(x[:, j] * self._pos_factor))
                send(f"{self._vel_origin}/{axis}", indexes=idx,
                     columns=_scalar_column(x[:, 2 + j] * self._pos_factor))
        # x is the error (x - x_d when tracking); what the sensor and the estimator give is
        # the position itself: their errors, the same quantity as x, are what is drawn
        if xm is not None:
            self._log_x_meas(idx, xm if x_ref_a is None else xm - x_ref_a)
        if xe is not None:
            self._log_x_meas(idx, xe if x_ref_a is None else xe - x_ref_a, "est")
        ends = [_time_column(t[[0, -1]])]
        for k, c in enumerate(_C_ENTRIES):
            i, j = divmod(k, 2)
            send(f"c_hat/{c}", indexes=idx, columns=_scalar_column(c_hat[:, i, j]))
            true = np.full(2, self.c_true[i, j])
            send(f"c_hat/{c}_true", indexes=ends, columns=_scalar_column(true))
        for j in range(self.n_act):
            send(f"tau/tau{j + 1}", indexes=idx, columns=_scalar_column(tau[:, j]))
        send("lyapunov/V", indexes=idx, columns=_scalar_column(V))
        send("lyapunov/W", indexes=idx, columns=_scalar_column(W))
        send("sontag/a", indexes=idx, columns=_scalar_column(a))
        send("sontag/beta", indexes=idx, columns=_scalar_column(beta))
        if self.sontag_floor is None:
            self.sontag_floor = _auto_floor(a, beta)
        if not self._symlog_styled:
            self._style_symlog()
        s = self.sontag_floor
        send(_SYMLOG_PATHS[0], indexes=idx, columns=_scalar_column(symlog10(a, s)))
        send(_SYMLOG_PATHS[1], indexes=idx, columns=_scalar_column(symlog10(beta, s)))

        if x_ref_a is not None:
            for j, axis in enumerate("xy"):
                send(f"tracking/{axis}", indexes=idx,
                     columns=_scalar_column(x[:, j] + x_ref_a[:, j]))
                send(f"tracking/{axis}_d", indexes=idx, columns=_scalar_column(x_ref_a[:, j]))
        if self.mechanism:
            self._log_mechanism(t, chains_a, ee_a, target_a)
        self._n_logged += n
        self._last_t = float(t[-1])
        self._flush_chunk(float(t[-1]))

    def _log_x_meas(self, idx: list[rr.TimeColumn], xm: np.ndarray, tag: str = "meas") -> None:
        """``state/{position,velocity}/{x,y}_meas``: what the sensor gave (``tag`` "est": the
        estimator's output, ``..._est``); styled once (thin, light, named as x: one legend
        entry per axis; the panel titles say "light: as seen"; the estimate "x est")."""
        paths = (f"state/position/x_{tag}", f"state/position/y_{tag}",
                 f"state/velocity/x_{tag}", f"state/velocity/y_{tag}")
        word = "" if tag == "meas" else f" {tag}"
        width = 1.0 if tag == "meas" else 1.5
        if not self._styled.get(tag):
            pos_u = _unit_suffix(self.position_unit)
            vel_u = _unit_suffix(self.velocity_unit)
            # the names of x: one legend entry per axis (the light line is what was seen)
            names = (f"x{word}{pos_u}", f"y{word}{pos_u}", f"vx{word}{vel_u}",
                     f"vy{word}{vel_u}")
            for k, (path, name) in enumerate(zip(paths, names, strict=True)):
                self._rec.log(path, rr.SeriesLines(names=name, colors=[_TAB_LIGHT[k % 2]],
                                                   widths=width), static=True)
            self._styled[tag] = True
            if tag == "meas":
                self._x_meas_styled = True
                self._send_blueprint()  # the X1, X2 titles now say what the light lines are
        for k, path in enumerate(paths):
            self._rec.send_columns(path, indexes=idx, columns=_scalar_column(xm[:, k]))
        f = self._pos_factor
        if f is not None:
            if not self._styled.get(f"{tag}_plot"):
                for k, axis in enumerate("xy"):
                    self._rec.log(f"{self._pos_origin}/{axis}_{tag}", rr.SeriesLines(
                        names=f"{axis}{word}{_unit_suffix(self.plot_position_unit)}",
                        colors=[_TAB_LIGHT[k]], widths=width), static=True)
                    self._rec.log(f"{self._vel_origin}/{axis}_{tag}", rr.SeriesLines(
                        names=f"v{axis}{word}{_unit_suffix(self.plot_velocity_unit)}",
                        colors=[_TAB_LIGHT[k]], widths=width), static=True)
                self._styled[f"{tag}_plot"] = True
                self._x_meas_styled_plot = self._x_meas_styled_plot or tag == "meas"
            for k, axis in enumerate("xy"):
                self._rec.send_columns(f"{self._pos_origin}/{axis}_{tag}", indexes=idx,
                                       columns=_scalar_column(xm[:, k] * f))
                self._rec.send_columns(f"{self._vel_origin}/{axis}_{tag}", indexes=idx,
                                       columns=_scalar_column(xm[:, 2 + k] * f))

    def _log_mechanism(
        self,
        t: np.ndarray,
        chains: np.ndarray | None,
        ee: np.ndarray | None,
        target: np.ndarray | None,
    ) -> None:
        rec = self._rec
        if target is not None and (
            self._target_logged is None or not np.array_equal(target, self._target_logged)
        ):
            rec.log(
                "mechanism/world/target",
                rr.Points2D(
                    [target],
                    colors=[(255, 215, 0)],
                    radii=rr.Radius.ui_points(6.0),
                    labels=["target"],
                    show_labels=False,
                    draw_order=35.0,
                ),
                static=True,
            )
            self._target_logged = target.copy()
            self._log_target_label(target)
        if chains is None and ee is None:
            return
        n = t.shape[0]
        every = self.mechanism_every
        first = (-self._n_logged) % every  # first local index whose global index % every == 0
        sel = slice(first, n, every)
        m = len(range(first, n, every))
        if m == 0:
            return
        idx = [_time_column(t[sel])]
        if chains is not None:
            if not self._chains_styled:
                self._style_chains()
                self._log_bases(chains[0])
            k = chains.shape[1]  # chains per row
            pts = np.ascontiguousarray(chains[sel], dtype=np.float32)
            strips = rr.LineStrips2D.columns(strips=pts.reshape(m * k, 3, 2)).partition([k] * m)
            rec.send_columns("mechanism/world/chains", indexes=idx, columns=strips)
            joints = rr.Points2D.columns(positions=pts.reshape(m * k * 3, 2))
            rec.send_columns(
                "mechanism/world/joints", indexes=idx, columns=joints.partition([k * 3] * m)
            )
        if ee is not None:
            e = np.ascontiguousarray(ee[sel], dtype=np.float32)
            rec.send_columns(
                "mechanism/world/ee", indexes=idx, columns=rr.Points2D.columns(positions=e)
            )
            rec.send_columns(
                "mechanism/world/ee_trail", indexes=idx, columns=rr.Points2D.columns(positions=e)
            )

    @staticmethod
    def _check(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != shape:
            raise ShapeError(
                f"Recorder.log_columns: {name} must have shape {shape}, got {arr.shape}"
            )
        return arr

    def _check_chains(self, chains: np.ndarray, n: int) -> np.ndarray:
        """(n, m, 3, 2) float64, m = ``n_chains`` if fixed, else any m >= 1."""
        arr = np.asarray(chains, dtype=np.float64)
        if self.n_chains is not None:
            return self._check("chains", arr, (n, self.n_chains, 3, 2))
        if arr.ndim != 4 or arr.shape[0] != n or arr.shape[1] < 1 or arr.shape[2:] != (3, 2):
            raise ShapeError(
                f"Recorder.log_columns: chains must have shape ({n}, m, 3, 2) with m >= 1, "
                f"got {arr.shape}"
            )
        return arr

    def log_event(self, t: float, text: str, level: str = "warn") -> None:
        """Log a text message (``rr.TextLog`` on entity ``events``) at sim time ``t`` [s].

        ``level`` is one of trace, debug, info, warn, error, critical (case-insensitive).
        The first event also re-sends the blueprint, now with the Events panel (which is
        left out of the layout until then).
        """
        if self._closed:
            raise ConfigurationError("Recorder.log_event called after close()")
        if self.error is not None:
            return
        lvl = level.upper()
        if lvl == "WARNING":
            lvl = "WARN"
        if lvl not in _LEVELS:
            raise ConfigurationError(f"Recorder.log_event: unknown level {level!r}")
        if not self._has_events:
            self._has_events = True
            self._send_blueprint()
        with signals.critical():
            self._rec.send_columns(
                "events",
                indexes=[_time_column(np.array([t], dtype=np.float64))],
                columns=rr.TextLog.columns(text=[text], level=[lvl]),
            )
            if lvl in _EVENT_MARKERS:
                self._event_marks.append((float(t), lvl))
                for origin in self._marked_origins():
                    self._mark_event(origin, float(t), lvl)
            self._flush_chunk(self._good_t)

    def _marked_origins(self) -> list[str]:
        """The time-series panels that show a marker at each event: every panel whose zero
        line is in its range (not Sontag's symlog panel)."""
        origins = [self._pos_origin, self._vel_origin, "c_hat", "tau", "lyapunov"]
        if self.tracking:
            origins.append("tracking")
        return origins + [o for o, _, _ in self._extra_panels]

    def _mark_event(self, origin: str, t: float, lvl: str) -> None:
        """One marker at (t, 0) on the panel of ``origin``: a red cross for an error (a
        fault), a yellow diamond for a warning (a detection, a refused isolation), a grey
        circle for the rest; its legend entry names the level."""
        path = f"{origin}/event_{lvl.lower()}"
        if path not in self._event_styled:
            shape, color, size = _EVENT_MARKERS[lvl]
            self._rec.log(path, rr.SeriesPoints(colors=[color], markers=[shape],
                                                marker_sizes=[size],
                                                names=[f"event ({lvl.lower()})"]),
                          static=True)
            self._event_styled.add(path)
        self._rec.send_columns(path, indexes=[_time_column(np.array([t], dtype=np.float64))],
                               columns=rr.Scalars.columns(scalars=[0.0]))

    def _check_space(self, t: float) -> None:
        """Stop before a chunk that would not fit: less free space than twice the largest
        chunk so far (and 1 MiB) left on the file's filesystem."""
        try:
            free = free_bytes(self.path)
        except OSError:
            return
        fault = self._fault is not None and self._fault[0] == errno.ENOSPC and (
            self._chunk_count + 1 >= self._fault[1])  # as if this check found the disk full
        grown = self._reserve is not None and self._reserve.grow(
            footer_reserve(self._chunk_count + 1))
        if (fault or not grown
                or free < max(1 << 20, 2 * self._chunk_bytes, self._pending_bytes)):
            self._fail(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path)),
                       whole=True)

    def _flush_chunk(self, t: float | None = None, count: bool = True) -> None:
        """Make what was just logged durable before returning.

        File only: a blocking flush with a timeout (the data are in the file, i.e. survive a
        hard kill of the process, once this returns; ~1 ms per chunk); a writer that failed or
        does not finish in ``flush_timeout_s`` raises :class:`RecordingWriteError`. Teeing to
        a viewer: only start the flush, so that a slow or vanished viewer never stalls the
        simulation (the free-space check still guards the file).
        """
        self._chunk_count += count
        if (count and self._fault is not None and self._fault[0] != errno.ENOSPC
                and self._chunk_count >= self._fault[1]):
            code = self._fault[0]
            self._fail(OSError(code, os.strerror(code), str(self.path)))
        if not self._streaming:
            self._flush_or_fail()
        else:
            try:
                self._rec.flush(timeout_sec=0.0)
            except Exception as exc:  # a viewer that went away must not stop the run
                _log.debug("Recorder: non-blocking flush failed: %s", exc)
        try:
            size = os.path.getsize(self.path)
        except OSError:
            return
        self._chunk_bytes = max(self._chunk_bytes, size - self._good_size)
        self._good_size = size
        if t is not None:
            self._good_t = t

    def _flush_or_fail(self) -> None:
        """Wait for the writer: a dead one raises at once; a stuck one on a full disk is
        caught at the first 2 s wait (the free space is checked then); a slow one is waited
        for as long as the file keeps growing, and one that writes nothing for
        ``flush_timeout_s`` is an error (ETIMEDOUT)."""
        step = min(self.flush_timeout_s, 2.0)
        size, stalled = self._size(), 0.0
        while True:
            try:
                self._rec.flush(timeout_sec=step)
                return
            except Exception as exc:
                if "timed out" not in str(exc).lower():
                    self._fail(exc)  # the writer is gone (ENOSPC, EIO, ...)
            free = None
            with contextlib.suppress(OSError):  # Rerun 0.41's writer may hang on ENOSPC
                free = free_bytes(self.path)
            if free is not None and free < max(1 << 16, self._pending_bytes):
                self._fail(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path)))
            now = self._size()
            if now > size:
                size, stalled = now, 0.0
                continue
            stalled += step
            if stalled >= self.flush_timeout_s:  # no progress at all: a stuck disk or mount
                self._fail(OSError(errno.ETIMEDOUT, f"the recording's writer made no "
                                   f"progress in {stalled:g} s", str(self.path)))

    def _size(self) -> int:
        try:
            return os.path.getsize(self.path)
        except OSError:
            return -1

    def _fail(self, cause: BaseException, whole: bool = False) -> None:
        """A write failed: keep the file up to the last whole chunk, stop writing, raise.
        ``whole``: nothing was lost yet (stopped before the write), so :meth:`close` may still
        write the footer."""
        err = cause if isinstance(cause, OSError) else write_error(self.path, cause)
        self.error = RecordingWriteError(err.errno or errno.EIO, err.strerror or str(err),
                                         str(self.path), self._good_t)
        self._whole = whole
        if not whole:
            self._truncate()
        raise self.error

    def _disconnect(self) -> None:
        """``disconnect`` (footer, close the file) with a timeout. After a write error Rerun's
        disconnect can wait for ever on its dead file writer (seen with 0.41.0 on a full
        tmpfs); then the stream is left behind (:func:`stuck`), Rerun's exit handler is
        unregistered (it would wait the same way), and the command line ends with
        ``os._exit`` once its output is flushed."""
        done = threading.Event()

        def run() -> None:
            try:
                self._rec.disconnect()
            except Exception as exc:  # pragma: no cover
                _log.warning("Recorder: disconnect failed: %s", exc)
            finally:
                done.set()

        threading.Thread(target=run, name="clfadapt-rrd-close", daemon=True).start()
        wait = self.flush_timeout_s if self.error is None else min(2.0, self.flush_timeout_s)
        if not done.wait(wait):
            _STUCK.append(self._rec)  # never dropped: its destructor would block too
            with contextlib.suppress(Exception):
                rr.unregister_shutdown()
            _log.warning("Recorder: closing %s did not finish in %g s; left behind",
                         self.path, wait)

    def _truncate(self) -> None:
        """Cut the file back to the end of the last chunk that reached it whole."""
        try:
            if os.path.getsize(self.path) > self._good_size:
                os.truncate(self.path, self._good_size)
        except OSError as exc:  # pragma: no cover
            _log.warning("Recorder: could not cut %s back: %s", self.path, exc)

    # ---------------------------------------------------------------- closing

    @property
    def last_time(self) -> float | None:
        """Sim time [s] of the last step logged, None before the first chunk."""
        return self._last_t

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    def close(self, *, timeout_s: float = 10.0) -> None:
        """Flush everything, write the RRD footer and release the sinks. Idempotent.

        ``timeout_s`` bounds the wait for a live viewer (``spawn=True``) that does not take the
        data; the file is finalized in any case.
        """
        if self._closed:
            return
        self._closed = True
        if self._reserve is not None:  # the room kept for the footer: now it is needed
            self._reserve.release()
            self._reserve = None
        if self.error is not None and self._whole:  # stopped in time: try the footer
            try:  # the footer takes ~2.4 kB per chunk: leave it out unless it surely fits
                self._whole = free_bytes(self.path) > (64 << 10) + (8 << 10) * self._chunk_count
            except OSError:
                self._whole = False
        if self.error is not None and self._whole:
            with signals.critical():
                try:
                    self._rec.flush(timeout_sec=self.flush_timeout_s)
                except Exception:  # then without it
                    self._whole = False
                self._disconnect()
                if not self._whole:
                    self._truncate()
            return
        if self.error is not None:  # no footer: the file ends with the last whole chunk
            with signals.critical():
                try:
                    self._rec.flush(timeout_sec=0.0)
                except Exception:  # the writer is gone already
                    pass
                self._disconnect()
                self._truncate()
            return
        with signals.critical():
            try:
                self._rec.flush(timeout_sec=timeout_s if self._streaming
                                else self.flush_timeout_s)
            except Exception as exc:  # a stuck viewer or a dead file writer must not hang us
                _log.warning("Recorder.close: flush did not complete (%s)", exc)
                if not self._streaming:
                    err = write_error(self.path, exc)
                    self.error = RecordingWriteError(err.errno or errno.EIO,
                                                     err.strerror or str(err), str(self.path),
                                                     self._good_t)
            finally:
                self._disconnect()
            if self.error is not None:
                self._truncate()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close; on an exception also log it as an ``error`` event at the last logged time."""
        try:
            if exc_type is not None and not self._closed:
                t = self._last_t if self._last_t is not None else 0.0
                self.log_event(t, f"recording stopped early: {exc_type.__name__}: {exc}", "error")
        finally:
            self.close()


# ------------------------------------------------------------------------ reading


def rerun_cli() -> Path | None:
    """The ``rerun`` executable next to the interpreter (the venv's), else on PATH, else None."""
    exe = Path(sys.executable).parent / "rerun"
    if exe.is_file():
        return exe
    found = shutil.which("rerun")
    return Path(found) if found else None


def repair_recording(path: str | Path, out: str | Path) -> Path:
    """Rewrite a truncated/footerless ``.rrd`` (writer killed hard) into a complete file ``out``.

    Runs ``rerun rrd optimize --continue-on-error``, which keeps every complete message and
    drops a partially written last one. Raises FileNotFoundError if the CLI is missing and
    RuntimeError if it fails.
    """
    cli = rerun_cli()
    if cli is None:
        raise FileNotFoundError("the rerun CLI is needed to repair a recording, none found")
    out = Path(out)
    proc = subprocess.run(
        [str(cli), "rrd", "optimize", "-o", str(out), "--continue-on-error", str(path)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    if proc.returncode != 0 or not out.is_file():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["?"]
        raise RuntimeError(f"rerun rrd optimize could not repair {path}: {tail[0]}")
    return out


def _chunks(path: str | Path, *, repair: bool = True) -> list[rr.chunk.Chunk]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such recording: {path}")
    cut = incomplete_tail(path)
    if cut is not None:
        # The last message is incomplete (writer killed during a write). rerun-sdk 0.41 refused
        # such a file, 0.46 drops the partial message with only a log line from Rust: find the
        # cut from the framing and read the whole messages before it, the same with both.
        if not repair:
            raise RuntimeError(f"{path} is truncated: its last message (from byte {cut} of "
                               f"{path.stat().st_size}) is incomplete")
        with tempfile.TemporaryDirectory() as tmp:
            head = Path(tmp) / "complete_part.rrd"
            with path.open("rb") as src, head.open("wb") as dst:
                dst.write(src.read(cut))
            chunks = _chunks(head, repair=False)
        warnings.warn(
            f"{path} is truncated (an incomplete message from byte {cut} on); read the "
            f"complete part before it",
            RuntimeWarning,
            stacklevel=3,
        )
        return chunks
    with warnings.catch_warnings():
        # A file without footer (hard-killed writer) reads fine but warns.
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        try:
            store = rr.chunk.RrdReader(path).stream().collect()
        except RuntimeError as exc:
            # A hard-killed writer can leave a partial last message, which makes the whole
            # file unreadable for RrdReader; salvage the complete messages.
            if not repair or rerun_cli() is None:
                raise
            with tempfile.TemporaryDirectory() as tmp:
                fixed = repair_recording(path, Path(tmp) / "repaired.rrd")
                store = rr.chunk.RrdReader(fixed).stream().collect()
                chunks = list(store.stream())
            warnings.warn(
                f"{path} is truncated ({exc}); read the complete part via rerun rrd optimize",
                RuntimeWarning,
                stacklevel=3,
            )
            return chunks
    return list(store.stream())


def _times_s(batch: pa.RecordBatch) -> np.ndarray:
    col = batch.column(TIMELINE)
    return col.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9


def read_recording(
    path: str | Path, *, repair: bool = True
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read every temporal scalar entity of an ``.rrd`` file.

    Returns ``{entity_path: (times, values)}`` with the path without leading slash (e.g.
    ``"state/position/x"``), ``times`` (n,) in seconds on ``sim_time`` (ns resolution) and
    ``values`` (n,) float64 (or (n, m) for entities with m scalars per row), sorted by time.
    Static scalars and entities not on ``sim_time`` are left out.

    A file cut off mid-message by a hard kill: with ``repair`` (default) the complete messages
    before the cut are read, with a RuntimeWarning; without, RuntimeError. Another file that
    ``RrdReader`` refuses is read through :func:`repair_recording` (needs the ``rerun`` CLI).
    Channels of a cut file may end at slightly different times.
    """
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for chunk in _chunks(path, repair=repair):
        if chunk.is_static or TIMELINE not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        if "Scalars:scalars" not in batch.schema.names:
            continue
        col = batch.column("Scalars:scalars")
        times = _times_s(batch)
        valid = ~np.asarray(col.is_null().to_numpy(zero_copy_only=False), dtype=bool)
        lengths = np.diff(np.asarray(col.offsets.to_numpy()))
        flat = col.flatten().to_numpy(zero_copy_only=False).astype(np.float64)
        lengths = lengths[valid]
        times = times[valid]
        if lengths.size and np.all(lengths == lengths[0]) and lengths[0] > 1:
            values = flat.reshape(-1, int(lengths[0]))
        elif np.all(lengths == 1):
            values = flat
        else:  # ragged rows: keep the first scalar of each non-empty row
            keep = lengths > 0
            starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])[keep]
            values, times = flat[starts], times[keep]
        parts.setdefault(chunk.entity_path.lstrip("/"), []).append((times, values))
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for key, pieces in parts.items():
        times = np.concatenate([p[0] for p in pieces])
        values = np.concatenate([p[1] for p in pieces])
        order = np.argsort(times, kind="stable")
        out[key] = (times[order], values[order])
    return out


def read_component(
    path: str | Path, entity_path: str, component: str
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Read one component of one temporal entity, e.g. ``("mechanism/world/chains",
    "LineStrips2D:strips")`` or ``("mechanism/world/ee", "Points2D:positions")``.

    Returns (times (n,) [s], values: one array per row, e.g. float (3, 3, 2) for the chains,
    a string array for ``("events", "TextLog:text")``),
    sorted by time. Slow-ish (goes through Python lists): meant for tests and inspection.
    """
    want = "/" + entity_path.lstrip("/")
    rows: list[tuple[float, np.ndarray]] = []
    for chunk in _chunks(path):
        if chunk.entity_path != want or chunk.is_static or TIMELINE not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        times = _times_s(batch)
        for ti, v in zip(times, batch.column(component).to_pylist(), strict=True):
            if v is not None:
                rows.append((float(ti), np.asarray(v)))
    rows.sort(key=lambda r: r[0])
    return np.array([r[0] for r in rows]), [r[1] for r in rows]


# ---------------------------------------------------------------------- benchmark


def bench_recording(
    n_steps: int = 20_000,
    *,
    mechanism: bool = False,
    chunk_steps: int = 1000,
    dt: float = 1e-3,
    path: str | Path | None = None,
    seed: int = 0,
) -> dict[str, float]:
    """Time recording ``n_steps`` synthetic steps (k = 3) in chunks of ``chunk_steps``.

    Returns seconds: ``log`` (all ``log_columns`` calls), ``close`` (final flush + footer),
    ``total`` (construction to closed file), and ``file_mb``. Writes to a temporary file unless
    ``path`` is given.
    """
    rng = np.random.default_rng(seed)
    n = int(n_steps)
    t = np.arange(n) * dt
    data = {
        "x": rng.standard_normal((n, 4)),
        "c_hat": rng.standard_normal((n, 2, 2)),
        "tau": rng.standard_normal((n, 3)),
        "V": rng.random(n),
        "W": rng.random(n),
        "a": rng.standard_normal(n),
        "beta": rng.random(n),
    }
    chains = rng.standard_normal((n, 3, 3, 2)) if mechanism else None
    ee = rng.standard_normal((n, 2)) if mechanism else None
    target = np.array([0.1, 0.2]) if mechanism else None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(path) if path is not None else Path(tmp) / "bench.rrd"
        t0 = time.perf_counter()
        rec = Recorder(out, recording_name="bench", c_true=np.eye(2), n_act=3, mechanism=mechanism)
        t1 = time.perf_counter()
        for s in range(0, n, chunk_steps):
            sl = slice(s, s + chunk_steps)
            rec.log_columns(
                t[sl],
                *(data[k][sl] for k in ("x", "c_hat", "tau", "V", "W", "a", "beta")),
                chains=None if chains is None else chains[sl],
                ee=None if ee is None else ee[sl],
                target=target,
            )
        t2 = time.perf_counter()
        rec.close()
        t3 = time.perf_counter()
        size = out.stat().st_size / 1e6
    return {"setup": t1 - t0, "log": t2 - t1, "close": t3 - t2, "total": t3 - t0, "file_mb": size}


def _main(argv: Sequence[str] | None = None) -> None:  # pragma: no cover - manual benchmark
    import argparse

    p = argparse.ArgumentParser(description="Benchmark clfadapt.io.recording")
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--chunk", type=int, default=1000)
    args = p.parse_args(argv)
    bench_recording(200)  # warm-up (imports, first-call costs)
    for mech in (False, True):
        r = bench_recording(args.steps, mechanism=mech, chunk_steps=args.chunk)
        print(f"mechanism={mech}: " + ", ".join(f"{k}={v:.4f}" for k, v in r.items()))


if __name__ == "__main__":  # pragma: no cover
    _main()
