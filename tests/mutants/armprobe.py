"""Mutants of the detector's probe in the arm kernel (issue 25, helper armprobe):
``taskspace/preload_nd_compiled.py`` (the kernel's arithmetic, run as Python by the random
cases) and its use in ``sim/arm_kernel.py`` and ``sim/arm_compiled.py``, each against
``tests/test_arm_compiled_probe.py``.

Plain tuples ``(name, file, original, replacement, tests, description)`` as in
tests/mutants/modules.py; a snippet must occur exactly once in its file.
"""

from __future__ import annotations

__all__ = ["ARMPROBE_MUTANTS"]

_C = "clfadapt/"
_T = ("tests/test_arm_compiled_probe.py",)
_N = _C + "taskspace/preload_nd_compiled.py"
_K = _C + "sim/arm_kernel.py"
_P = _C + "sim/arm_compiled.py"

ARMPROBE_MUTANTS: tuple[tuple[str, str, str, str, tuple[str, ...], str], ...] = (
    # the kernel's arithmetic (preload_nd_compiled)
    ("apn-range-kept", _N,
     "    for c in range(m):  # the range's part out\n        pa[o_w + c] = 0.0",
     "    for c in range(m):  # the range's part out\n        pass", _T,
     "Q^T s keeps its range part: n = s / |s|, not in null((D J_u)^T) (the probe moves the "
     "task)"),
    ("apn-rank-always-clear", _N,
     "    return math.isfinite(b) and b < RANK_CLEAR",
     "    return math.isfinite(b) and b < 1e300", _T,
     "the rank decided by the kernel even at numpy's cut (a rank-deficient J's null space "
     "taken as k - m dimensional)"),
    ("apn-clamp-on-the-limit", _N,
     "    limit *= 1.0 - 1e-9  # strictly inside: u_j + p n_j rounds",
     "    limit *= 1.0  # strictly inside: u_j + p n_j rounds", _T,
     "the headroom up to the share itself, not 1e-9 inside (the clamped level differs)"),
    ("apn-clamp-all-motors", _N,
     "        if pa[o_l + j] == 0.0:\n            continue",
     "        if False:\n            continue", _T,
     "the headroom of every motor, the unlimited ones too"),
    ("apn-never-stale", _N,
     "    if pa[PA_VALID] == 0.0:\n        return True",
     "    if pa[PA_VALID] == 0.0:\n        return False", _T,
     "no pattern asked of Python at the first sample (the kernel probes with s = 0: off)"),
    ("apn-dead-motor-kept", _N,
     "        if (hl[e0 + j] != 0.0) != (pa[o_h + j] != 0.0):",
     "        if (hl[e0 + j] > 0.5) != (pa[o_h + j] != 0.0):", _T,
     "a weakened motor (d = 0.5) taken for a new healthy set (a new pattern at each weakened "
     "sample)"),
    # the kernel (a rebuild each)
    ("apk-sample-late", _K,
     "        if prb_on and _arm_probe(pra, tau, J, hl, 2 * k, k, m, i) == 2:",
     "        if prb_on and _arm_probe(pra, tau, J, hl, 2 * k, k, m, i + 1) == 2:", _T,
     "the kernel's square wave a sample late"),
    ("apk-pattern-not-asked", _K,
     "        if prb_on and _arm_probe_stale(pra, hl, 2 * k, k):",
     "        if False and _arm_probe_stale(pra, hl, 2 * k, k):", _T,
     "the kernel never hands the pattern's samples to Python"),
    # the run (arm_compiled)
    ("apc-pattern-not-synced", _P,
     "            _probe_sync(r.probe, pra, k)", "            pass", _T,
     "the pattern Python chose never handed to the kernel (every sample Python's)"),
    ("apc-py-step-unprobed", _P,
     "        u = r.probe.apply(i, u, st.J, eff_bel, r.lim, r.share)", "        pass", _T,
     "the samples Python steps without the probe"),
    ("apc-level-not-absorbed", _P,
     "        _probe_absorb(r.probe, pra)", "        pass", _T,
     "the ArmProbe left at the level of Python's last sample"),
)
