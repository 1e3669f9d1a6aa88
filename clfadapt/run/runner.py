"""One run of the paper's example as ``sims/paper.py`` does it: the scenario, its recording, its
npz and its summary, and the exit code that says how it ended.

The command line is a thin wrapper over :func:`run_case`; tests and scripts call it directly.
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.io import signals
from clfadapt.io.outputs import (
    OutputError,
    commit_partial,
    fresh_file,
    partial_path,
    view_command,
)
from clfadapt.io.progress import ProgressSink
from clfadapt.io.result import SimulationResult
from clfadapt.io.summary import summary
from clfadapt.run.scenarios import Scenario, friction_model, prepare_view, run_engine, run_ode

__all__ = ["Outputs", "make_peer_for", "parse_x0", "recording_chunk", "run_case"]

EXIT_OK, EXIT_STOPPED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


@dataclass(frozen=True)
class Outputs:
    """Where one run writes: the recording (None: none) and the npz (None: none)."""

    rrd: Path | None = None
    npz: Path | None = None
    spawn: bool = False  # also stream to a live viewer
    log_every: int = 1  # record (and keep) every N-th sample only, and the last one
    keep: bool = True  # keep the run in memory (for the npz and the result); False: stream


def parse_x0(text: str | None) -> np.ndarray | None:
    """``x,y,vx,vy`` -> (4,) array; ConfigurationError if malformed."""
    if text is None:
        return None
    try:
        x0 = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ConfigurationError(f"malformed --x0 {text!r}: expected 'x,y,vx,vy'") from None
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise ConfigurationError(f"malformed --x0 {text!r}: expected four numbers x,y,vx,vy")
    return x0


def make_peer_for(name: str, sc: Scenario, model_path: str | None = None) -> Any:
    """A peer controller at its default gains, with the scenario's gain and the friction
    model of the plant it runs on (read from ``model_path`` when given)."""
    from clfadapt.taskspace.baselines import make_peer

    friction = None
    if sc.plant != "ode":
        friction = friction_model(sc, prepare_view(sc, model_path))
    if sc.reference_profile() is not None:  # tracking: the peers' tracking forms
        from clfadapt.taskspace.tracking_peers import make_tracking_peer

        return make_tracking_peer(name, c_true=sc.c_true(), friction=friction,
                                  gamma=sc.adaptation_gain())
    return make_peer(name, c_true=sc.c_true(), friction=friction, gamma=sc.adaptation_gain())


def needs_all_samples(sc: Scenario) -> bool:
    """Faults, fault modes, a torque limit and the bounded law annotate the result from its
    arrays after the run (``clfadapt.run.fault_runs.annotate``): such a run is kept in memory
    (with ``--log-every N``, its every N-th sample; the summary's figures still come from every
    sample)."""
    from clfadapt.run import fault_runs

    return fault_runs.active(sc)


def draw_every(log_every: int) -> tuple[int, int]:
    """(the loop's mechanism_every, the recorder's): the mechanism is drawn about every 10
    samples, on samples the recording keeps."""
    engine = log_every * max(1, round(10 / log_every))
    return engine, engine // log_every


def _recorder(sc: Scenario, out: Outputs, label: str, rrd: Path, view: Any = None) -> Any:
    from clfadapt.io.recording import Recorder

    spec = sc.robot()
    k = 2 if spec is None else spec.view.k
    ref = sc.reference_profile()
    path = None
    if ref is not None and view is not None:  # the whole path, for the mechanism view
        t = np.linspace(0.0, sc.duration, min(4001, round(sc.duration / sc.dt) + 1))
        path = view.target + ref.sample(t)[:, :2]
    return Recorder(rrd, recording_name=f"paper {sc.case} {sc.plant} {label}",
                    c_true=np.asarray(sc.c_true()), n_act=k,
                    position_unit="" if spec is None else spec.position_unit,
                    mechanism=spec is not None and spec.mechanism,
                    mechanism_every=draw_every(out.log_every)[1], spawn=out.spawn,
                    tracking=ref is not None,
                    reference_path=path if spec is not None and spec.mechanism else None,
                    plot_position_unit="mm" if spec is not None and spec.position_unit == "m"
                    else None)


ODE_CHUNK, ENGINE_CHUNK = 5000, 10_000  # steps per chunk of the loops (their defaults)
MIN_CHUNK = 500  # each chunk has a fixed cost (one send per entity, a flush)


def recording_chunk(steps: int, default: int) -> int:
    """Steps per chunk of a recorded run: the loop's ``default``, but at least 4 chunks for a
    short run (a 7 s run was one chunk: a full disk kept nothing of it) and not below
    :data:`MIN_CHUNK`."""
    return max(MIN_CHUNK, min(default, -(-steps // 4)))


def run_case(sc: Scenario, out: Outputs, *, peer: Any = None, peer_name: str | None = None,
             model_path: str | None = None, stdout: TextIO | None = None,
             stderr: TextIO | None = None,
             command: str | None = None) -> tuple[SimulationResult, int]:
    """Run one scenario, record it, print its summary; returns (result, exit code).

    Exit codes: 0 completed, 1 stopped early (divergence, NaN, singular, a write error),
    128 + the signal when interrupted (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP). A bad model
    raises :class:`~clfadapt.errors.ModelError` before any file is written.

    The recording is written to ``PATH.partial`` and renamed onto ``PATH`` when the run ends,
    however it ends; a run that raises before it starts removes the partial file, so an
    existing ``PATH`` stays as it was. The npz is written atomically.

    ``command`` (the command line, e.g. ``paper.py --case C1 ...``) and the summary go into
    the recording as a text document (``run/summary``).
    """
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    kwargs: dict[str, Any] = {}
    if sc.plant != "ode":
        kwargs["view"] = prepare_view(sc, model_path)  # a bad model fails before any file
        sc.check_reference(kwargs["view"])  # so does a reference path out of the workspace
    if peer is not None:
        kwargs["controller"] = peer
    keep = out.keep or needs_all_samples(sc)
    if out.log_every != 1 or not keep:
        kwargs.update(keep=keep, log_every=out.log_every)
    if sc.plant != "ode" and out.log_every != 1:
        kwargs["mechanism_every"] = draw_every(out.log_every)[0]
    if sc.plant == "manipulator" and os.environ.get("CLFADAPT_COMPILED", "1") != "0":
        kwargs["compiled"] = True  # the compiled step where it takes the run (meta["loop"])
    partial = None if out.rrd is None else partial_path(out.rrd)
    if partial is not None and out.log_every == 1:  # a short run in several chunks too
        kwargs["chunk"] = recording_chunk(round(sc.duration / sc.dt),
                                          ODE_CHUNK if sc.plant == "ode" else ENGINE_CHUNK)
    try:
        if partial is not None:  # never through a link left in its place
            fresh_file(partial)
        rec = None if partial is None else _recorder(sc, out, peer_name or sc.law, partial,
                                                     kwargs.get("view"))
    except OSError as exc:  # e.g. the disk is full already: nothing started
        if partial is not None:
            with contextlib.suppress(OSError):
                os.unlink(partial)
        raise OutputError(f"--out {out.rrd}: cannot write the recording: {exc}") from None
    progress = ProgressSink(rec, sc.duration, f"{sc.case} {sc.plant}")
    runner = run_ode if sc.plant == "ode" else run_engine
    started = False
    try:
        res = runner(sc, sink=progress if progress.active else None, **kwargs)
        started = True
        res.meta["peer"] = peer_name
        if sc.law == "prop1-bounded" and peer is None:  # where (8) holds under the bound
            if sc.reference_profile() is not None:
                res.meta["bounded_region"] = ("not estimated for tracking (the feedforward "
                                              "takes a share of the ball that moves with x_d)")
            else:  # the healthy law's set (a supervisor's health changes during the run)
                from dataclasses import replace

                from clfadapt.run.bounded_region import estimate_region

                healthy = replace(sc, faults=(), fault_mode="none")
                res.meta["bounded_region"] = estimate_region(
                    healthy, None if sc.plant == "ode" else prepare_view(healthy, model_path)
                ).describe() + (" (the healthy law)" if sc.faults else "")
        if rec is not None and not res.completed:
            t_end = float(res.t[-1]) if res.t.size else 0.0
            rec.log_event(t_end, f"{res.status}: {res.message}", level="error")
        if rec is not None and res.t.size:  # Theorem 1's promise, checked on this run
            rise = res.metrics().max_w_rise
            rec.log_event(float(res.t[-1]), f"largest rise of W over the run: {rise:.3e}"
                          + (" (W fell on every step)" if rise < 0 else
                             " (W rose: see the summary for why)"), level="info")
        if rec is not None and "faults" in res.meta:  # faults, health, the dead chain
            from clfadapt.io.fault_recording import log_faults

            log_faults(rec, res)
        if rec is not None:  # what ran and what it gave, inside the file
            planned = [("recording", str(out.rrd))]
            if out.npz is not None:
                planned.append(("npz", str(out.npz)))
            rec.log_run_text(command, summary(res, planned))
    finally:
        progress.done()
        if rec is not None:
            rec.close()
            assert partial is not None and out.rrd is not None
            if started:  # however the run ended: the file is what it recorded
                commit_partial(partial, out.rrd)
            else:  # it never started: leave PATH as it was
                with contextlib.suppress(OSError):
                    os.unlink(partial)
    failed: list[str] = []
    if rec is not None and rec.error is not None and res.completed:
        res.status, res.message = "error", f"write error: {rec.error}"
    print(f"clfadapt: paper example, {sc.case} on the {sc.plant} plant", file=stdout)
    where = [] if rec is None else [("recording",
                                     f"{out.rrd}  (view: {view_command(out.rrd)})")]
    if out.npz is not None:
        try:
            res.save_npz(out.npz, exact=True)  # the path the preflight resolved
            where.append(("npz", str(out.npz)))
        except OSError as exc:
            failed.append(f"could not write the npz: {exc}")
    print(summary(res, where), file=stdout)  # the rows of where it was written aligned
    sig = signals.received()
    if res.status == "interrupted" or sig is not None:
        why = res.message if res.status == "interrupted" else (
            f"{signals.signal_name(sig or 2)} received; the run had ended ({res.status})")
        stderr.write(f"paper.py: {sc.case}: {'; '.join([why, *failed])}\n")
        return res, EXIT_INTERRUPTED if sig is None else signals.exit_code(sig)
    if not res.completed or failed:
        what = [f"{res.status}: {res.message}"] if not res.completed else []
        stderr.write(f"paper.py: {sc.case}: {'; '.join(what + failed)}\n")
        return res, EXIT_STOPPED
    return res, EXIT_OK
