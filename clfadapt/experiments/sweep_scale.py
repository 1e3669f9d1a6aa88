"""Sweeps at scale: the batched ODE loop, any engine (this process, a process pool, Dask), a
Parquet table that is checkpointed while the sweep runs and that ``resume`` goes on from.

:func:`run` returns the same report as :func:`clfadapt.experiments.sweep.run_sweep` (the
summary of every case's record, plus the ``RUN_KEYS``). What a case is and the records do not
depend on any of :class:`Plan`'s fields except ``batch``: the single-run and the batched loop
agree to rounding (about 1e-15), not bit for bit, so a table remembers which loop made it and
is only resumed by the same one. Every engine gives the same table for the same seed.
"""

from __future__ import annotations

import errno
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import engines, sweep, sweep_batch, sweep_table
from clfadapt.io.progress import ProgressBar

__all__ = ["Plan", "check", "loop_name", "run", "split_tasks", "vectorized"]

CHECKPOINT_S = 10.0  # [s] the table is rewritten at most this often while the sweep runs
# A batch's per-step cost hardly grows with its size (numpy's per-call overhead): below about
# this many cases a second worker on this machine only pays the same fixed cost again (and a
# process pool's start-up), so a small batched sweep runs in this process.
MIN_BATCH_PER_WORKER = 256


@dataclass(frozen=True)
class Plan:
    """How a sweep is run.

    Attributes:
        workers: processes (or, on ``scheduler="local"``, LocalCluster workers); a batched
            sweep of the ODE plant on this machine uses one per ``MIN_BATCH_PER_WORKER``
            cases at most (the manipulator's and an arm's, compiled case by case, all of them:
            :func:`vectorized`).
        scheduler: None (this machine: in-process for 1 worker, else a process pool),
            ``"local"``, an address such as ``tcp://host:port``, or ``""`` for the address in
            ``$DASK_SCHEDULER_ADDRESS``.
        batch: run the cases on the batched ODE loop.
        chunksize: cases per task; default n // (16 workers) single and on a batch run case
            by case (the manipulator, an arm), up to 4096 on the ODE's batch.
        parquet: write the table here (checkpointed every ``checkpoint_s`` seconds).
        resume: skip the cases already in ``parquet``.
        checkpoint_s: [s] the least time between two checkpoints (0: after every task).
        scheduler_timeout_s: [s] the deadline of connecting to a scheduler and of each
            exchange with it.
    """

    workers: int = 1
    scheduler: str | None = None
    batch: bool = False
    chunksize: int | None = None
    parquet: Path | None = None
    resume: bool = False
    checkpoint_s: float = CHECKPOINT_S
    scheduler_timeout_s: float = engines.CONNECT_TIMEOUT_S


def loop_name(plan: Plan) -> str:
    return "batch" if plan.batch else "single"


def check(cfg: sweep.Config, n: int, plan: Plan) -> None:
    """ConfigurationError (one line) for settings that cannot run."""
    if n < 1:
        raise ConfigurationError(f"the number of cases must be positive, got {n}")
    if plan.workers < 1:
        raise ConfigurationError(f"the number of workers must be positive, got {plan.workers}")
    if plan.chunksize is not None and plan.chunksize < 1:
        raise ConfigurationError(f"chunksize must be positive, got {plan.chunksize}")
    if not plan.checkpoint_s >= 0.0:
        raise ConfigurationError(f"checkpoint interval must be >= 0, got {plan.checkpoint_s}")
    if plan.batch:
        sweep_batch.check_plant(cfg)
    if plan.resume and plan.parquet is None:
        raise ConfigurationError("--resume needs --parquet PATH (the table to go on from)")
    if plan.parquet is not None:
        sweep_table.check_path(plan.parquet)
    if plan.scheduler is not None:
        engines.check_scheduler(plan.scheduler)


def vectorized(cfg: sweep.Config) -> bool:
    """Whether ``cfg``'s batched loop steps its cases together (the ODE plant's numpy batch,
    whose per-step cost hardly grows with the cases: :data:`MIN_BATCH_PER_WORKER`), rather
    than one compiled run after another (the manipulator and a ``--model`` arm: their cost
    grows with every case, so every worker the plan asks for is kept)."""
    return cfg.plant not in ("manipulator", "model")


def split_tasks(items: Sequence[tuple[int, int]], plan: Plan, workers: int,
                batched_together: bool = True) -> tuple[list[list[tuple[int, int]]], int]:
    """(the tasks, the cases per task): about 16 tasks per worker on the single-run loop and
    on a batched one that runs its cases one after another (``batched_together`` False:
    :func:`vectorized`; the cases' times vary, so many small tasks keep the tail short); on
    the ODE's numpy batch as few as keep every worker busy with at most ``DEFAULT_BATCH``
    cases each."""
    n = len(items)
    if n == 0:
        return [], plan.chunksize or 1
    if plan.chunksize is not None:
        size = plan.chunksize
    elif plan.batch and batched_together:
        per_worker = math.ceil(n / workers)
        size = math.ceil(per_worker / math.ceil(per_worker / sweep_batch.DEFAULT_BATCH))
    else:
        size = sweep.default_chunksize(n, workers)
    return [list(items[i:i + size]) for i in range(0, n, size)], size


def _save(path: Any, records: Any, meta: dict[str, Any]) -> OSError | None:
    """Write the table; the OSError if it could not be (a full disk, a folder in its
    place): the atomic write leaves the previous table as it was."""
    try:
        sweep_table.write_table(path, list(records), meta)
    except OSError as exc:
        return exc
    return None


def run(cfg: sweep.Config, n: int, seed: int, plan: Plan, worst: int = 5,
        progress: bool | None = None,
        on_task: Callable[[list[dict[str, Any]], engines.Engine], None] | None = None,
        ) -> dict[str, Any]:
    """Run cases 0..n-1 of master seed ``seed`` as ``plan`` says; the report of
    :func:`sweep.summarize` plus the ``RUN_KEYS``.

    ``on_task(records, engine)`` is called after each finished task (the tests kill a Dask
    worker from it). Raises KeyboardInterrupt when interrupted, after saving the table of the
    cases done so far.
    """
    check(cfg, n, plan)
    sweep.preload(cfg)
    if plan.batch:
        sweep_batch.prepare(cfg)
    meta = sweep_table.settings(cfg, n, seed, loop_name(plan))
    done: dict[int, dict[str, Any]] = {}
    if plan.resume:
        assert plan.parquet is not None
        done = {r["index"]: r for r in sweep_table.resume_records(plan.parquet, meta)}
    todo = [(i, s) for i, s in enumerate(sweep.case_seeds(seed, n)) if i not in done]
    fn = sweep_batch.run_batch_chunk if plan.batch else sweep.run_chunk
    t0 = time.perf_counter()
    workers = plan.workers
    if plan.batch and plan.scheduler is None and vectorized(cfg):
        workers = max(1, min(workers, -(-len(todo) // MIN_BATCH_PER_WORKER)))
    with engines.make_engine(workers, plan.scheduler,
                             plan.scheduler_timeout_s) as engine:
        c0 = engine.cpu_s()
        tasks, size = split_tasks(todo, plan, engine.workers, vectorized(cfg))
        bar = ProgressBar(n, "sweep", " cases", progress)
        bar.set(len(done))
        last_save = time.perf_counter()
        failed_once = False
        try:
            interrupted = False
            for recs in engine.run(fn, cfg, tasks):
                for rec in recs:
                    if rec["status"] == "interrupted":
                        interrupted = True
                    else:
                        done[rec["index"]] = rec
                bar.set(len(done))
                if interrupted:
                    raise KeyboardInterrupt
                if on_task is not None:
                    on_task(recs, engine)
                if (plan.parquet is not None and len(done) < n
                        and time.perf_counter() - last_save >= plan.checkpoint_s):
                    # a failed checkpoint (a full disk) does not stop the sweep: its cases
                    # are in memory, and the table is tried again at the next checkpoint
                    # and at the end (raising here, with tasks in the pool, could hang it)
                    err = _save(plan.parquet, done.values(), meta)
                    if err is not None and not failed_once:
                        failed_once = True
                        print(f"sweep.py: note: checkpoint of {len(done)} cases not written "
                              f"({err.strerror or err}); the sweep goes on and tries again",
                              file=sys.stderr)
                    last_save = time.perf_counter()
        except BaseException:
            if plan.parquet is not None and done:
                _save(plan.parquet, done.values(), meta)  # best effort: the cause is raised
            raise
        finally:
            bar.close()
        cpu = engine.cpu_s() - c0
        workers = engine.workers
    wall = time.perf_counter() - t0
    if len(done) != n:  # pragma: no cover - every task returns all its cases or raises
        raise RuntimeError(f"{n - len(done)} case(s) of the sweep came back from no task")
    records = [done[i] for i in range(n)]
    table_error = None
    if plan.parquet is not None:
        err = _save(plan.parquet, records, meta)
        if err is not None:
            if os.path.isfile(plan.parquet):
                kept = "the previous table is unchanged"
            elif os.path.exists(plan.parquet):
                kept = "something that is not a table is in its place"
            else:
                kept = "no table was written"
            fix = "free space" if err.errno in (errno.ENOSPC, errno.EDQUOT) else \
                "make the path writable"
            table_error = (f"the table {plan.parquet} was not written ({err.strerror or err}): "
                           f"{kept}; {fix} and run again with --resume")
    rep = sweep.summarize(records, cfg, seed, worst)
    if table_error is not None:
        rep["table_error"] = table_error
    rep.update(workers=workers, chunksize=size, wall_s=wall, cpu_s=cpu)
    return rep
