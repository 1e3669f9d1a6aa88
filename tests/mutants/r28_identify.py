"""Issue 28's mutants for identification and the detector, the guards' noise level and the
sweeps' remedies and tracking columns: one-line bugs of the kinds the hidden round-3 survivors
describe (an age at a restart, a clamp, a delay, a history out of step, the wrong noise level,
a remedy given to the wrong cases, a unit), each killed by the new tests named with it.

Plain tuples ``(name, file, original, replacement, tests, description)`` like
tests/mutants/round3.py; a snippet must occur exactly once in its file.
"""

from __future__ import annotations

__all__ = ["R28_MUTANTS"]

_C = "clfadapt/"
_T = "tests/"
_CI = _C + "taskspace/c_ident.py"
_FD = _C + "taskspace/fault_detect.py"
_ID = (_T + "test_r3_identify.py",)
_LG = (_T + "test_detect_crossing.py",)
_GN = (_T + "test_r3_guard_noise.py",)
_SW = (_T + "test_r3_sweeps.py",)
_SWF = _C + "experiments/sweep.py"

Row = tuple[str, str, str, str, tuple[str, ...], str]

R28_MUTANTS: tuple[Row, ...] = (
    # == identification: the polygons' ages ===================================================
    ("r28-age-restart-one", _CI,
     "        self._age[k] = 0\n", "        self._age[k] = 1\n", _ID,
     "a restarted polygon starts at age 1: it clips at once and restarts a sample early"),
    ("r28-age-stagger", _CI,
     "self._age = [0, -(self.period // 2)]", "self._age = [0, 1 - self.period // 2]", _ID,
     "the second polygon starts a sample less than half a period later"),
    ("r28-age-restart-late", _CI,
     "            if self._age[k] >= self.period:", "            if self._age[k] > self.period:",
     _ID, "a polygon restarts a sample late (it holds a period of data, one slab too many)"),
    ("r28-age-zero-clips", _CI,
     "                if self._age[k] <= 0:", "                if self._age[k] < 0:", _ID,
     "a polygon restarted at this push takes this push's slab (an age-0 set holds data)"),
    ("r28-empty-restarts-both", _CI,
     "                        self._restart(k)\n                        break\n",
     "                        self._restart(0)\n                        self._restart(1)\n"
     "                        break\n", _ID,
     "an empty polygon restarts its twin as well (the set in use falls back to the box)"),
    ("r28-use-younger", _CI,
     "k = 0 if self._age[0] >= self._age[1] else 1", "k = 0 if self._age[0] < self._age[1] else 1",
     _ID, "the younger polygon is used (the one with less data)"),
    ("r28-restart-keeps-row-x", _CI,
     "        self._poly[0][k] = Polygon(self.bound)\n", "", _ID,
     "a restart leaves row x's polygon with its old slabs"),
    ("r28-restart-keeps-row-y", _CI,
     "        self._poly[1][k] = Polygon(self.bound)\n", "", _ID,
     "a restart leaves row y's polygon with its old slabs"),
    # == identification: the delay ============================================================
    ("r28-delay-one-short", _CI,
     "if len(self._pend) > self.delay:", "if len(self._pend) >= self.delay:", _ID,
     "a slab enters the set one sample early"),
    ("r28-delay-lag-only", _FD,
     "delay = max(self.lag + self.persist, DETECT_IDENT_DELAY)",
     "delay = max(self.lag, DETECT_IDENT_DELAY)", _ID,
     "the default delay is the lag alone: a fault's data reach the set before persist ends "
     "(lag + persist above DETECT_IDENT_DELAY)"),
    ("r28-delay-ignored", _FD,
     "            delay = self.ident_delay\n", "            delay = None\n", _ID,
     "ident_delay is ignored"),
    # == issue 24: a loss that grows (fault_detect "A loss that grows") =======================
    ("lg-delay-old", _FD,
     "delay = max(self.lag + self.persist, DETECT_IDENT_DELAY)",
     "delay = self.lag + self.persist", _ID + _LG,
     "the slabs wait lag + persist (45) as before: the set learns a growing loss"),
    ("lg-no-quarantine", _FD,
     "            self._ident.drop_pending()\n", "            pass\n", _LG,
     "the waiting slabs are kept while the healthy hypothesis fails"),
    ("lg-drop-keeps", _CI,
     "        self._pend.clear()\n        self.dropped += n\n",
     "        self.dropped += n\n", _LG, "drop_pending counts the slabs and keeps them"),
    ("lg-crossing-one-sample", _C + "taskspace/fault_aware.py",
     "                if run[1] >= det.persist:\n", "                if run[1] >= 1:\n", _LG,
     "a loss's crossing is its first sample above the thresholds, not persist in a row"),
    ("lg-crossing-any-row", _C + "taskspace/fault_aware.py",
     "            if all(abs(lx * iy - ly * ix) / math.hypot(ix, iy) > thr[i]",
     "            if any(abs(lx * iy - ly * ix) / math.hypot(ix, iy) > thr[i]", _LG,
     "a loss crosses when it leaves one other row's strip, not every one"),
    ("lg-bound-not-checked", _C + "io/fault_summary.py",
     "        held = hit is not None and hit.t <= by + 1e-9\n",
     "        held = hit is not None\n", _LG,
     "a late isolation is not flagged against the crossing's bound"),
    # == the clamp on the identified C ========================================================
    ("r28-cmax-unclamped", _FD,
     "cmax.append(min(math.sqrt(big), self.c_bound))", "cmax.append(math.sqrt(big))", _ID,
     "the per-row |C_a| not clamped at c_bound (the box's corners widen the slabs)"),
    ("r28-cmax-no-sqrt", _FD,
     "cmax.append(min(math.sqrt(big), self.c_bound))", "cmax.append(min(big, self.c_bound))",
     _ID, "the per-row bound is |C_a|^2, not |C_a|"),
    ("r28-cmax-always-bound", _FD,
     "cmax.append(min(math.sqrt(big), self.c_bound))", "cmax.append(self.c_bound)", _ID,
     "the identified set never narrows the velocity margin (c_bound whatever the set)"),
    ("r28-vmar-unclamped", _FD,
     "vmar = (min(math.sqrt(cmax[0] ** 2 + cmax[1] ** 2), self.c_bound)",
     "vmar = (math.sqrt(cmax[0] ** 2 + cmax[1] ** 2)", _ID,
     "the velocity margin's |C| not clamped at c_bound (beyond the ball's)"),
    ("r28-slab-cmax-swapped", _FD,
     "wx = (sp * (n1 * abs(px) + fx_ + self.floor) + (cmax[0] * _SQRT2 + n1) * ke",
     "wx = (sp * (n1 * abs(px) + fx_ + self.floor) + (cmax[1] * _SQRT2 + n1) * ke", _ID,
     "row x's slab width with row y's |C_a|"),
    ("r28-rad-one-sided", _FD,
     "rad.append(max(hi - c0, c0 - lo))", "rad.append(hi - c0)", _ID,
     "the set's spread along u~ on one side of the centre only"),
    ("r28-unit-swapped", _FD,
     "unit = [(abs(jy) / math.sqrt(jx * jx + jy * jy), abs(jx) / math.sqrt(jx * jx + jy * jy))",
     "unit = [(abs(jx) / math.sqrt(jx * jx + jy * jy), abs(jy) / math.sqrt(jx * jx + jy * jy))",
     _ID, "the rows' radii weighted by the row direction instead of the strip's normal"),
    ("r28-ident-nd-dropped", _FD,
     "rho = sp * (nd + self.floor) + vmar", "rho = sp * self.floor + vmar", _ID,
     "the identified bound without the box term |N X2|"),
    # == the alignment of the filtered regressor's history ====================================
    ("r28-fhist-one-longer", _FD,
     "self._fhist: deque[list[float]] = deque(maxlen=self.lag)",
     "self._fhist: deque[list[float]] = deque(maxlen=self.lag + 1)", _ID,
     "the change test pairs r_{n-lag} with u~, h~ of sample n-lag-1"),
    ("r28-fhist-newest", _FD,
     "bf = self._fhist[0]", "bf = self._fhist[-1]", _ID,
     "the change test's regressor of the previous sample, not of n - lag"),
    ("r28-ident-u-current", _FD,
     "fl = idn.filtered(px, py, c11 * px + c12 * py, c21 * px + c22 * py)",
     "fl = idn.filtered(x2x, x2y, c11 * x2x + c12 * x2y, c21 * x2x + c22 * x2y)", _ID,
     "the regressor of the step's end, a sample ahead of the residual"),
    ("r28-restart-forgets-c", _FD,
     "        if self._ident is not None:\n            self._fhist.clear()\n",
     "        if self._ident is not None:\n            self._fhist.clear()\n"
     "            self._ident.reset()\n", _ID,
     "a restart of the windows also throws the identified set away"),
    ("r28-rad1-uncentred", _FD,
     "q = (vx - ccx) * dux + (vy - ccy) * duy", "q = vx * dux + vy * duy", _ID,
     "the change test's spread of the set along du~ measured from 0, not from the centre"),
    ("r28-change-vmar-once", _FD,
     "nz.spread * (nd + bnd + 2.0 * self.floor) + 2.0 * vmar + pmar1, J,\n",
     "nz.spread * (nd + bnd + 2.0 * self.floor) + vmar + pmar1, J,\n", _ID,
     "the identified change test's velocity margin for one sample, not two"),
    ("r28-change-centre-row", _FD,
     "dcx = fl[2] - bf[2] - cen[0][0] * dux - cen[0][1] * duy",
     "dcx = fl[2] - bf[2] - cen[1][0] * dux - cen[1][1] * duy", _ID,
     "the predicted change of row x with row y's centre"),
    # == the guards' noise level ==============================================================
    ("r28-guard-sensor-noise", _C + "run/scenarios.py",
     "sc, ctrl, sensor if stages is None or stages.estimator is None\n"
     "                else stages.estimator, sc.dt)",
     "sc, ctrl, sensor, sc.dt)", _GN,
     "through the estimator the dead zone is set from the raw sensor's noise"),
    ("r28-guard-detect-filter", _C + "sim/estimator_stage.py",
     "        sp, sv, _ = self.kalman.std_under(self.stated)\n        return sp, sv\n",
     "        sp, sv, _ = self.residual_filter().std_under(self.stated)\n        return sp, sv\n",
     _GN,
     "the dead zone from the detector's fast filter, not the controller's"),
    ("r28-guard-d-std", _C + "sim/estimator_stage.py",
     "        sp, sv, _ = self.kalman.std_under(self.stated)\n        return sp, sv\n",
     "        sp, _, sv = self.kalman.std_under(self.stated)\n        return sp, sv\n", _GN,
     "the dead zone from the std of d, not of v"),
    ("r28-enc-alpha", _C + "sim/sensors.py",
     "alpha = self.tau / (self.tau + h)", "alpha = h / (self.tau + h)", _GN,
     "the encoders' stated velocity noise with the filter's pole misplaced"),
    ("r28-enc-half-count", _C + "sim/sensors.py",
     "sq = self.dq / math.sqrt(12.0)", "sq = self.dq / 2.0", _GN,
     "the encoders' stated noise: the largest rounding error (half a count), not its std"),
    # == the sweeps ===========================================================================
    ("r28-remedy-noise-none", _SWF,
     '            sc.estimator = "kalman"', '            sc.estimator = "none"', _SW,
     "the noisy cases get no filter"),
    ("r28-remedy-noise-detect", _SWF,
     '            sc.estimator = "kalman"', '            sc.fault_mode = "detect"', _SW,
     "the noisy cases get detection instead of the filter"),
    ("r28-remedy-guard-noisy-only", _SWF,
     '    if remedies:\n        sc.adapt_guard = "projection"',
     '    if remedies and knobs["noise"] is not None:\n        sc.adapt_guard = "projection"',
     _SW, "only the noisy cases get the projection guard"),
    ("r28-remedies-dropped", _SWF,
     'apply_realism(sc, rec["realism"], seed, cfg.remedies)',
     'apply_realism(sc, rec["realism"], seed)', _SW,
     "simulate_case runs without the remedies"),
    ("r28-units-mm-everywhere", _SWF,
     'scale = 1e3 if cfg.plant == "manipulator" else 1.0',
     "scale = 1e3", _SW, "the ODE's and the point mass's columns multiplied by 1000"),
    ("r28-units-not-ode", _SWF,
     'scale = 1e3 if cfg.plant == "manipulator" else 1.0',
     'scale = 1e3 if cfg.plant != "ode" else 1.0', _SW,
     "the point mass (paper units) counted as metres"),
)
