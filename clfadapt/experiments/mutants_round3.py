"""The third mutant list: one-line bugs in the modules the one-law unification brought
(``taskspace/law.py`` beyond the retargeted first-round ones, ``io/metrics.py``,
``sim/estimator_stage.py``, ``taskspace/estimator.py``, the run layer's builder in
``run/scenarios.py`` and ``run/imperfections.py``, the compiled law's feedforward form in
``taskspace/law_compiled.py``), each run against its own fast killers.

Plain tuples ``(name, file, original, replacement, tests, description)`` like
:mod:`clfadapt.experiments.mutants_modules`; a snippet must occur exactly once in its file
(``scripts/mutation.py --list`` shows the stale ones).
"""

from __future__ import annotations

__all__ = ["ROUND3_MUTANTS"]

_C = "clfadapt/"
_T = "tests/"
_LAWF = _C + "taskspace/law.py"
_LAWT = (_T + "test_law.py",)
_MET = (_T + "test_summary_modes.py",)
_STAGE = (_T + "test_estimator_stage.py",)
_KF = (_T + "test_estimator.py",)
_RUN = (_T + "test_estimator_stage.py", _T + "test_cli_realism.py")
_LAWC = _C + "taskspace/law_compiled.py"
_COMP = (_T + "test_compiled.py",)

Row = tuple[str, str, str, str, tuple[str, ...], str]

ROUND3_MUTANTS: tuple[Row, ...] = (
    # == taskspace/law_compiled.py: the feedforward (tracking) form (rebuilds the kernel) ==
    ("lc-ff-alloc-sign", _LAWC,
     "            y2 = (g11 * fy - g12 * fx) / gdet\n",
     "            y2 = (g11 * fy + g12 * fx) / gdet\n", _COMP,
     "the compiled feedforward's (J^T J)^-1 with its off-diagonal sign flipped in y2"),
    ("lc-ff-friction-sign", _LAWC,
     "                fx += jx * t\n", "                fx -= jx * t\n", _COMP,
     "the compiled feedforward subtracts the nominal friction in x instead of adding it"),
    ("lc-ff-regressor-x2", _LAWC,
     "return r1 * ux, r1 * uy, r2 * ux, r2 * uy, V, a, beta, saturated, True",
     "return r1 * x2x, r1 * uy, r2 * ux, r2 * uy, V, a, beta, saturated, True", _COMP,
     "the compiled Chat'_11 with the regression X2 (regulation's) instead of xdot = X2 + xdot_d"),
    # == taskspace/law.py: the disturbance feedforward, the stuck term, the ball, the guard ==
    ("law-dob-sign", _LAWF,
     "            fdx = -(m11 * dhx + m12 * dhy)\n", "            fdx = (m11 * dhx + m12 * dhy)\n",
     _LAWT, "the disturbance feedforward adds +M d^ in x (doubles the disturbance)"),
    ("law-dob-M-dropped", _LAWF,
     "            fdy = -(m21 * dhx + m22 * dhy)\n", "            fdy = -dhy\n", _LAWT,
     "the disturbance feedforward's y force -d^_y, not -(M d^)_y (an acceleration as a force)"),
    ("law-ff-stuck-sign", _LAWF,
     "                fx -= sx\n", "                fx += sx\n", _LAWT,
     "the feedforward adds the stuck force J^T s in x instead of cancelling it"),
    ("law-ff-alloc-weight", _LAWF,
     "                e2 = e * e\n                g11 += e2 * jx * jx\n",
     "                e2 = e\n                g11 += e2 * jx * jx\n", _LAWT,
     "the feedforward's allocation J^T D^2 J with D instead of D^2 (a partly effective motor)"),
    ("law-ball-room-squared", _LAWF,
     "room = self.bound - math.sqrt(sum(v * v for v in tau_ff))",
     "room = self.bound - sum(v * v for v in tau_ff)", _LAWT,
     "the ball's room B - |tau_ff|^2 instead of B - |tau_ff|"),
    ("law-ball-room-full", _LAWF,
     "            if room > 0.0:\n                tau, saturated = lin_sontag_ball(a, lgv, room)\n",
     "            if room > 0.0:\n                tau, saturated = lin_sontag_ball(a, lgv, "
     "self.bound)\n", _LAWT,
     "the room is checked but the feedback still gets the whole ball B"),
    ("law-guard-chat-transposed", _LAWF,
     "rates(x1x, x1y, x2x, x2y, c11, c12, c21, c22,",
     "rates(x1x, x1y, x2x, x2y, c11, c21, c12, c22,", _LAWT,
     "the guard hook is handed Chat^T"),
    ("law-set-guard-stale", _LAWF,
     "        self.guard = guard\n        self._rates = None if guard is None or guard.kind == "
     "\"none\" else guard.rates\n",
     "        self.guard = guard\n", _LAWT,
     "set_guard (the run's guard, set once the sensor is known) never reaches the kernel"),
    # == io/metrics.py: RunningFigures and _LastAbove ========================================
    ("metrics-window-start", _C + "io/metrics.py",
     "inw = (t >= T0) & (t <= T1)", "inw = (t > T0) & (t <= T1)", _MET,
     "the RMS window without its first sample (t = T0)"),
    ("metrics-window-end", _C + "io/metrics.py",
     "inw = (t >= T0) & (t <= T1)", "inw = (t >= T0) & (t < T1)", _MET,
     "the RMS window without its last sample (t = T1)"),
    ("metrics-tv-boundary", _C + "io/metrics.py",
     "        if self._tau_prev is not None:\n            tau = np.vstack((self._tau_prev, tau))\n",
     "", _MET, "the torque TV drops the pair across each chunk boundary"),
    ("metrics-resettle-absolute", _C + "io/metrics.py",
     "                resettle = self._after.t_after - T\n",
     "                resettle = self._after.t_after\n", _MET,
     "the resettling time reported from t = 0, not from the fault"),
    ("metrics-resettle-last", _C + "io/metrics.py",
     "            elif self._after.last < self.n_after - 2:",
     "            elif self._after.last < self.n_after - 1:", _MET,
     "resettled when only the final sample after the fault is inside the band"),
    ("metrics-pending-dropped", _C + "io/metrics.py",
     "            self.t_after, self._pending = float(t[0]), False\n",
     "            self._pending = False\n", _MET,
     "a band exit on a chunk's last sample never takes the next chunk's first time"),
    # == sim/estimator_stage.py ===============================================================
    ("stage-clamp-sign", _C + "sim/estimator_stage.py",
     "tau = [lim if u > lim else (-lim if u < -lim else u) for u in tau]",
     "tau = [lim if u > lim else (lim if u < -lim else u) for u in tau]", _STAGE,
     "the prediction clamps a command below -limit to +limit"),
    ("stage-clamp-dropped", _C + "sim/estimator_stage.py",
     "        if lim is not None:\n            tau = [", "        if False:\n            tau = [",
     _STAGE, "the prediction ignores the motors' limit (predicts torque that is not delivered)"),
    ("stage-minv-offdiag", _C + "sim/estimator_stage.py",
     "        self.ay = (m11 * fy - m21 * fx) / det\n",
     "        self.ay = (m11 * fy + m21 * fx) / det\n",
     _STAGE, "a = M^-1 F_pred with the wrong off-diagonal sign in y"),
    ("stage-model-ignored", _C + "sim/estimator_stage.py",
     "            self._pf = pf if pf is not None and getattr(controller, "
     "\"keep_mismatch\", False) \\\n",
     "            self._pf = pf if False and getattr(controller, \"keep_mismatch\", False) "
     "\\\n", _STAGE,
     "the CLF law's model (friction, Chat, health) left out: the rigid-body prediction only"),
    ("stage-residual-M-dropped", _C + "sim/estimator_stage.py",
     "        return m11 * dx + m12 * dy, m21 * dx + m22 * dy\n", "        return dx, dy\n",
     _STAGE, "the residual d^ [m/s^2] instead of M d^ [N]"),
    ("stage-residual-slow", _C + "sim/estimator_stage.py",
     "        dx, dy = (self.kalman if self.detect_kalman is None else self.detect_kalman\n",
     "        dx, dy = (self.kalman if True else self.detect_kalman\n", _STAGE,
     "the residual from the controller's slow filter though a fast one exists"),
    # == taskspace/estimator.py ===============================================================
    ("kf-F-half", _C + "taskspace/estimator.py",
     "F = np.array([[1.0, dt, dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])",
     "F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])", _KF,
     "the gain's model with dt^2/2 while the step integrates v first (p += dt v+)"),
    ("kf-pos-old-v", _C + "taskspace/estimator.py",
     "        px = self._px + dt * vx\n", "        px = self._px + dt * self._vx\n", _KF,
     "the x position predicted with the old velocity (not the gain's model)"),
    ("kf-dist-gain", _C + "taskspace/estimator.py",
     "            dy += k20 * ey + k21 * fy\n", "            dy += k20 * ey + k11 * fy\n", _KF,
     "d_y corrected with the velocity row's gain"),
    ("kf-posterior-prior", _C + "taskspace/estimator.py",
     "    Pp = IKH @ P\n", "    Pp = P\n", _KF,
     "the stated (posterior) std is the prior's"),
    # == run/: the builder ====================================================================
    ("run-ff-reference", _C + "run/scenarios.py",
     "feedforward=self.reference_profile() is not None, **kwargs)",
     "feedforward=False, **kwargs)", _RUN,
     "a reference tracked by the Proposition-1 form (no feedforward)"),
    ("run-fast-filter", _C + "run/imperfections.py",
     "                                   or getattr(sc, \"reference\", \"point\") != \"point\")",
     "                                   )", _RUN,
     "a tracking run's disturbance feedforward from the slow (50 ms) filter"),
    ("run-attach-model", _C + "run/imperfections.py",
     "    ctrl.keep_mismatch = True\n", "    ctrl.keep_mismatch = False\n", _RUN,
     "attach_estimator leaves the estimator on the rigid-body prediction"),
    ("run-attach-dob", _C + "run/imperfections.py",
     "        ctrl.disturbance = stage.residual_filter().disturbance\n",
     "        ctrl.disturbance = None\n", _RUN,
     "attach_estimator never hands the tracking law the estimated disturbance"),
    # == taskspace/fault_tolerant.py and tracking.py: what is left of them beside law.py ====
    ("ftc-cond-weight", _C + "taskspace/fault_tolerant.py",
     "        e2 = e * e\n", "        e2 = e\n",
     (_T + "test_mut_faults.py", _T + "test_fault_tolerant.py"),
     "effective_cond of J^T D J instead of J^T D^2 J"),
    ("ftc-cond-offdiag", _C + "taskspace/fault_tolerant.py",
     "        a01 += e2 * jx * jy\n", "        a01 += e2 * jx * jx\n",
     (_T + "test_mut_faults.py", _T + "test_fault_tolerant.py"),
     "effective_cond with a wrong off-diagonal entry"),
    ("ftc-keep-mismatch", _C + "taskspace/fault_tolerant.py",
     "        self.keep_mismatch = True\n", "        self.keep_mismatch = False\n",
     (_T + "test_mut_faults.py", _T + "test_fault_tolerant.py"),
     "the fault-tolerant law keeps no known force for its supervisor"),
    ("trk-kernel-regulation", _C + "taskspace/tracking.py",
     "    if getattr(controller, \"feedforward\", True) is False:\n",
     "    if False:\n", (_T + "test_tracking.py", _T + "test_mut_laws.py"),
     "the regulation form is handed the reference as if it were the tracking form"),
    ("trk-kernel-none", _C + "taskspace/tracking.py",
     "    return law if callable(law) else None\n", "    return None\n",
     (_T + "test_tracking.py", _T + "test_mut_laws.py"),
     "no controller has a tracking kernel (the loops regulate to the reference's start)"),
    ("trk-controller-form", _C + "taskspace/tracking.py",
     "    feedforward: bool = True\n", "    feedforward: bool = False\n",
     (_T + "test_tracking.py", _T + "test_mut_laws.py"),
     "TrackingController is the Proposition-1 form"),
    # == the detector's |C|_F bound from the scenario (--chat-bound) ==
    ("cb-estimator-dropped", _C + "run/imperfections.py",
     "                                       c_bound=det.c_bound, identify=identify)\n",
     "                                       identify=identify)\n",
     (_T + "test_detect_c_bound.py",),
     "the detector seen through the estimator falls back to the default |C|_F bound"),
    ("cb-scenario-dropped", _C + "run/fault_runs.py",
     "                                c_bound=sc.chat_bound, **common)\n",
     "                                **common)\n", (_T + "test_detect_c_bound.py",),
     "the scenario's --chat-bound never reaches the fault-aware controller's detector"),
    ("cb-default-detector", _C + "taskspace/fault_aware.py",
     "                                             c_bound=float(self.c_bound))\n",
     "                                             )\n", (_T + "test_detect_c_bound.py",),
     "the controller's own detector ignores its c_bound"),
    ("fa-limit-unclamped", _C + "taskspace/fault_aware.py",
     "                    tau if lim is None else [lim if u > lim else (-lim if u < -lim else u)\n",
     "                    tau if True else [lim if u > lim else (-lim if u < -lim else u)\n",
     (_T + "test_detect_c_bound.py",),
     "the detector predicts with the raw command where the plant delivers it clamped"),
    ("motor-over-count", _C + "sim/faults.py",
     "                if v > lim or v < -lim:\n", "                if v > lim:\n",
     (_T + "test_detect_c_bound.py",),
     "the share of commands beyond the limit counts only the positive side"),
    ("motor-keep-every", _C + "sim/faults.py",
     "            if self.n_commands % self.keep_every == 0:\n",
     "            if self.n_commands % self.keep_every == 1:\n",
     (_T + "test_summary_modes.py",),
     "a thinned log's commands are those of the samples after the kept ones"),
)
