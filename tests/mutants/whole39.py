"""Mutants of issue 25's split of the compiled whole robot's step (helper whole, round 39):
``scripts/benchlib/bench_whole.py``'s record, replay, counts and table. Rows as
``MODULE_MUTANTS`` in tests/mutants/modules.py."""

from __future__ import annotations

__all__ = ["WHOLE39_MUTANTS"]

_B = "scripts/benchlib/bench_whole.py"
_T = ("tests/test_bench_sweep.py",)

Row = tuple[str, str, str, str, tuple[str, ...], str]

WHOLE39_MUTANTS: tuple[Row, ...] = (
    ("w39-switch-step1-early", _B,
     '        mujoco.mj_step1(m0 if i <= rec["switch"] else m1, d)\n',
     '        mujoco.mj_step1(m0 if i < rec["switch"] else m1, d)\n', _T,
     "the payload's step replayed with its mj_step1 on the changed model: the run did not"),
    ("w39-switch-never", _B,
     "    switch = next((i for i, c in enumerate(changed) if c), n)\n",
     "    switch = n\n", _T, "the payload's model never switched to in the replay"),
    ("w39-flips-zero-counts", _B,
     "np.sign(du[1:]) * np.sign(du[:-1]) < 0", "np.sign(du[1:]) * np.sign(du[:-1]) <= 0", _T,
     "a constant command counted as reversing on every step"),
    ("w39-engine-with-overhead", _B,
     '        engine = own - (rb - bare)\n', '        engine = own\n', _T,
     "the engine's share with the rollout's own overhead in it"),
    ("w39-span-across-switch", _B,
     "    if lo < sw < hi:\n", "    if lo < sw < lo:\n", _T,
     "a rollout across the payload's step on one model, timed as the run's own motion"),
    ("w39-script-short-unchecked", "scripts/bench_whole_split.py",
     "    if not args.duration > args.short:\n", "    if False:\n", _T,
     "a long run not past the short one recorded and timed before anything refuses it"),
)
