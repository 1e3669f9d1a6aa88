"""Mutants of issue 25's real-robot sweeps at engine speed and the honest first run (helper
sweep25): the sweep's parsed model and its preload, the bench's realism row, the build that a
waiting run waits for or does itself. Rows as ``MODULE_MUTANTS`` in tests/mutants/modules.py."""

from __future__ import annotations

__all__ = ["SWEEP25_MUTANTS"]

_C = "clfadapt/"
_T = "tests/"
_SRB = (_T + "test_sweep_realism_batched.py",)
_CACHE = (_T + "test_kernel_cache.py",)

Row = tuple[str, str, str, str, tuple[str, ...], str]

SWEEP25_MUTANTS: tuple[Row, ...] = (
    # == run/scenarios.py, experiments/sweep.py: a case's model, a copy of the parsed one ====
    ("s25-parsed-model-shared", _C + "run/scenarios.py",
     "        fresh = copy.copy(model)  # MjModel's copy is deep (mj_copyModel)\n",
     "        fresh = model\n", _SRB,
     "every case runs on the parsed model itself: a payload's masses stay for the next case"),
    ("s25-parsed-key-no-spec", _C + "experiments/sweep.py",
     "    key = (plant, id(spec), path, version)\n", "    key = (plant, 0, path, version)\n",
     _SRB, "a robot registered anew under the same name runs on the old one's model"),
    ("s25-preload-no-realism", _C + "experiments/sweep.py",
     "        for name in REALISM_MODULES if cfg.realism else ():\n",
     "        for name in ():\n", _SRB,
     "the realism stages imported by each worker on its first case, not once in the parent"),
    ("s25-preload-no-parse", _C + "experiments/sweep.py",
     "            importlib.import_module(name)\n        parsed_model(cfg.plant)\n",
     "            importlib.import_module(name)\n", _SRB,
     "the model parsed by each worker, not once in the parent before the fork"),
    # == scripts/benchlib/bench_manipulator.py: the realism row ==============================
    ("s25-bench-same-any", "scripts/benchlib/bench_manipulator.py",
     "all(x == y for x, y in zip(a, b, strict=True))",
     "any(x == y for x, y in zip(a, b, strict=True))", _SRB,
     "the tables called the same where one case agrees"),
    # == sim/compiled.py: the first run told as it is ========================================
    ("s25-await-not-waited", _C + "sim/compiled.py",
     "            break\n    return True\n", "            break\n    return False\n", _CACHE,
     "a waiting run builds the kernel again after waiting for another process's build"),
    ("s25-await-own-build", _C + "sim/compiled.py",
     "    if _IN_BACKGROUND_BUILD:\n        return False\n    lock = build_lock(spec)\n",
     "    lock = build_lock(spec)\n", _CACHE,
     "the background build waits for its own lock (up to 10 minutes)"),
    ("s25-build-here-no-lock", _C + "sim/compiled.py",
     '            held = _take_lock(lock)[0] == "taken"\n', "            held = False\n",
     _CACHE, "a run that builds the kernel holds no lock: another builds it too"),
    ("s25-other-build-being-built", _C + "sim/compiled.py",
     '        return (f"{who} is building the compiled step for the next runs; this run takes '
     'the "',
     '        return (f"the compiled step is being built for the next runs by {who}; this '
     'run takes the "', _CACHE,
     "another process's build told as 'being built', as if this run built it"),
    ("s25-manipulator-batch-one-worker", _C + "experiments/sweep_scale.py",
     "    if plan.batch and plan.scheduler is None and vectorized(cfg):",
     "    if plan.batch and plan.scheduler is None:", (_T + "test_sweep_scale.py",),
     "a small batched manipulator sweep runs on one worker (the ODE batch's floor)"),
    # == misc25: a realism case's overhead (sim/compiled.py, sim/sensors.py) ================
    ("m25-crossing-short-runs-whole", _C + "sim/compiled.py",
     "    whole = (hi - lo >= persist) | (hi >= n)  # run samples lo .. hi - 1\n",
     "    whole = hi >= n  # run samples lo .. hi - 1\n", _SRB,
     "every run of the relaxed test skipped but the last: a crossing of persist samples lost"),
    ("m25-crossing-no-resets", _C + "sim/compiled.py",
     "        add = hi[(cs[hi] > cs[lo]) & ~need[hi]]\n", "        add = hi[:0]\n", _SRB,
     "a short run with a needed sample not reset after it: its count carries into the next"),
    ("m25-noise-take-left-lost", _C + "sim/sensors.py",
     "            self._left = z[k:] if k < z.shape[0] else None\n",
     "            self._left = None\n", _SRB,
     "the rest of a block the compiled step began dropped: measure draws a new block"),
    ("m25-case-by-case-batch-few-tasks", _C + "experiments/sweep_scale.py",
     "        tasks, size = split_tasks(todo, plan, engine.workers, vectorized(cfg))\n",
     "        tasks, size = split_tasks(todo, plan, engine.workers)\n", _SRB,
     "a batched manipulator sweep in one large task per worker: the slow cases' tail"),
)
