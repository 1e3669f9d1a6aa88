"""A motor-fault detector for any robot: a change test on the joint-space residual torque.

**The residual.** A fast Kalman filter per joint (:class:`~clfadapt.taskspace.estimator_nd.
KalmanND`, d settling in 25 ms, or 8 samples where the step is coarse) estimates the joint
acceleration d that the controller's model did not predict for its command (the model: the
engine's M_q, bias and moment, the believed health, and the joints' dry friction as
-fl tanh(qd / v_eps)); r = M_q d^ is the joint torque the model misses. A motor j that goes
off while commanded u_j takes the torque u_j h_j away, h_j = M_q Minv_c B_j^T (for a serial
arm B_j^T itself: its own joint), so r jumps by -u_j h_j; a gain fault by -(1 - G) u_j h_j;
a stuck motor's r moves along h_j as the command leaves the stuck value. Everything else the
model misses (the hidden C, the model error, a payload, the friction's mismatch) changes
smoothly with the motion.

**The change test**, in units of a threshold per joint: dr = (r(t) - r(t - L dt)) / thr,
L dt = max(15 ms, 0.6 x the filter's settling time). Healthy while |dr| <= 1, with

    thr_i = K_SIGMA sqrt(2) sigma_i + DRIFT_SHARE max_j |h_ji|

sigma_i the std of (M_q d^)_i from the filter's posterior std of d (the difference of two
estimates L apart; K_SIGMA = 6), and the second term a bound on how much the smooth mismatch
changes over the lag (a share of the largest torque a motor can put on that joint; set by
the loop, ``arm_loop.DRIFT_SHARE``).

**A second, longer lag** (``long_lag_s``; the loop uses the controller's filter's settling
time, 50 ms). A motor that dies while commanded u_j(t) takes away -u_j(t) h_j from then on;
if u_j was small at the fault, the lost torque grows only as the controller, which is not
told, asks more of the dead motor, and a change test over L sees only what changed within
L: through the controller's Kalman filter the command builds up over the filter's settling
time, and on arm7 the short lag saw motor 5's loss at 1-1.8 thresholds for 280 ms (below
ISOLATE_MARGIN). The same test over L' = 50 ms sees the whole build-up. Its threshold keeps
the noise term (two estimates L' apart are no more correlated than L apart: the sqrt(2) bound
holds) and scales the drift term by L'/L (the drift bound is a rate: so much per L). Each
sample tests every lag the history holds and fits the one with the most thresholds.

After |dr| > 1 for P = 10 ms of samples, each motor not already out is fitted in the
scaled coordinates, alpha_j = (h_j . dr) / |h_j|^2; a motor is consistent if
|dr - alpha_j h_j| <= FIT_TOL |dr|, and the fit is unique if it is the only consistent one
and fits at least twice as well as the next. Once |dr| >= ISOLATE_MARGIN = 2 a unique fit is
declared at once; otherwise the change is reported once (``not isolated``). Below the margin
(near 1 the noise's share of one sample is too large to tell directions apart) a motor is
declared only once it has been the unique fit on every sample for ``confirm_s`` (the loop:
the detector's filter's settling time, 25 ms, over which the noise of d^ is correlated: the
direction has held beyond one look). On arm7 this is what finds a lost torque that grows
slowly and sits between 1 and 2 thresholds for a long time along its own motor alone
(motor 6 off at 11 s on the whole robot: 1068 ms without it, 64 ms with it). After a
declaration the test holds for the filter's settling time: the model changed, and d^
relaxes from the jump it had learnt while the allocation moves.

**The healthy rest.** The relative tolerance alone made a real loss's isolation a matter of
rounding. A lost torque leaves dr = alpha_j g_j + e with e what is no fault, and the rest
of motor j's fit, |dr - alpha_j g_j| <= |e| (the projection off g_j does not lengthen e),
is e's size, which does not grow with the loss: on the shipped arm7 (dry friction) with the
probe, motor 3 off at 3 s made dr 2.0-2.5 thresholds along joint 3 with 0.35-0.6 elsewhere,
rests of 0.15-0.25 |dr| (every other motor's: 0.99 |dr|). The Python loop's rest came to
0.15 |dr| at 3.022 s (declared), the compiled step's to 0.16 (its history parted from the
loop's by rounding at the first stick-slip: "no single motor explains it"), and the kernel
found it only at 3.064 s. The change test's own premise is that what is no fault keeps
|dr| <= 1 (HEALTHY_REST); so the hypothesis "motor j, and the rest healthy" holds where j's
rest is at most 1, and fails for a motor whose rest exceeds both that and FIT_TOL |dr|. A
motor that is the only one passing either is declared (the rule above, or this one; with
the probe's leak allowance rho, max(FIT_TOL |dr|, 1) + rho). The premise is observed, not
given: at a run's start, through the controller's first transient, or after another
failing stretch, a healthy change can be large along one joint with a rest in proportion
(the whole robot's regulation, 20 % model error and 0.5 kg: 15 thresholds along joint 6 in
the first 20 ms, rests 0.26-0.38 |dr| and 0.9-1.2 thresholds as it decays, which this rule
alone would declare). So the healthy rest applies only where the test held on the long
lag's samples in a row before the failing stretch began (the history dr is measured
against passed it); elsewhere the relative tolerance alone decides, as before. And it asks
the separation the relative rule asks, the next motor's rest above twice its own: near the
threshold a rest within 1 is weak evidence (the planar manipulator by the generic path,
computed torque, motor 2 off at 0.4 s: at |dr| = 2.0 motor 3's rest 0.81 and motor 2's 1.18
declared motor 3, and the later, right declaration of motor 2 left one motor for two task
axes; the arm loop refuses this detector on a closed chain since: ``arm_loop``'s
``_closed_chain_refusal``). Measured
on the shipped arm7's circle, motors 1-7 off at 3 s, with and without the probe, the Python
loop and the compiled step: motor 3 probed at +20 ms in both (was +22 / +64 ms), motor 6
unprobed at +24 / +26 ms (+30 / +28); the other 12 unchanged; the whole robot's motor 5 off
at 10 s at +24 ms (+34 ms); no healthy run of the tests isolates a motor.

**When a fault is found (the stated bound).** The filter's response to a step of d is the
same on every joint, so a lost torque -u_j h_j shows in dr along h_j from its first sample,
and |dr| grows to |u_j h_j / thr| within the settling time. A fault is therefore declared
within L dt + P dt (25 ms at dt = 1-2 ms) of the moment its lost torque exceeds
ISOLATE_MARGIN thresholds along its joint, or within L' dt + P dt of the moment its change
over L' exceeds ISOLATE_MARGIN long-lag thresholds, or confirm_s after its change has
exceeded one threshold of a lag with its motor alone fitting, if no other motor's direction
fits as well. A motor whose lost torque changes by less than one threshold over every lag
(it carried little of the task) cannot be seen by this test, in principle; it is harmless
while it stays so, and the loop says at the end how far its lost torque got in the test's
units (a ``not-found`` event). Measured on arm7 (``tests/test_fault_detect_nd.py``): motor 5
or 6 off at 4 s is found in 14 ms with exact sensing; with the whole robot (encoders 2^16,
20% model error, 0.5 kg) motor 5 off at 10 s in 24 ms (34 ms before the healthy rest), and
through the controller's Kalman filter in 48 ms (284 ms with the short lag alone); motor 6
off at 5 s, where its command crosses zero (|u_6| < 0.04 at first: its loss stays under one
threshold for about 80 ms), in 56 ms, and 104 ms through the filter; motors 1, 3, 7 (roll
joints carrying almost no torque there) are not (their loss changes by at most 0.82, 0.97
and 0.0017 thresholds), and the tracking is the healthy one's (0.108-0.115 mm); no healthy
run of the tests isolates a motor.

**A joint at its limit.** MuJoCo's limit of a joint with range [lo, hi] and margin mu
(``jnt_margin``) is a constraint row that exists while dist < mu, dist = q - lo or hi - q
(its solref / solimp shape the force once it exists, and there is none outside); its force
acts on that joint's own row of the joint torque, is unmodelled here and not measured (the
controller may read its joint positions and the model's ranges, not the engine's
constraint force). While it acts, row i of the residual carries the stop's torque s_i, any
size: that row says nothing about the motors. So the test and the fit drop it (in the
scaled coordinates its entry of dr and of every h_j / thr set to zero: the orthogonal
projection off e_i); |dr|, the lag chosen, the rests and the healthy rest are the other
rows'. The stop's torque enters the residual with the filter's response and leaves it the
same way, and dr compares residuals up to the longest lag apart: a row is dropped from the
sample its joint is seen at the limit until the longest lag plus the filter's settling
time (``hold_s``) after the last such sample (``limit_memory``). Seen at the limit: the
sensed q within mu + K_SIGMA sigma_q of the range's end (sigma_q the joints' stated
position noise, an encoder's rounding included, so the true q is within mu of the end
wherever the engine's row exists; with exact sensing the filter's nominal 1e-7 rad). The
torque over the step t - dt -> t is the constraint's at q(t - dt) (MuJoCo's Euler and
implicit integrators build the constraints once, at the step's start): that sample was
tested and is held. A motor whose h_j keeps at most FIT_TOL of its length on the rows left
is unobservable there (the stop may take up its loss: a motor holding its joint against
the stop dies and nothing moves): it is still fitted, so that it can make a fit ambiguous,
but never declared ("held" in the note); on a serial arm h_j lies on its own joint alone,
so a motor whose joint sits at its limit is not fitted at all while it does: its lost
torque and the stop's act on the same row and cannot be told apart.

The other rows are clean only while the stop's torque is steady. It accelerates every
joint (Minv e_i s_i), and r = M_q d^ returns it to row i only as far as M_q(t) Minv(t')
= I over the filter's memory: a changing stop leaks its change into the other rows. So
while the dropped rows' own change exceeds one threshold over a lag (|dr| on those rows),
a failing test declares nothing (held: the run's joint-limit event says why); a joint
resting on its limit leaves the other rows to the test. Measured on the shipped arm7's
circle, motor 4 off at 3 s (the arm falls; joint 6 reaches its limit at 3.170 s, 0.1 rad
into it): its row's change peaked at 424 thresholds, and the other rows' at 6.4 (1.5 %);
motor 4 is declared at +12 ms as before, motor 6 no longer at +180 ms (a false alarm; +182 ms
with the probe), and with the row dropped alone motor 2 at +242 ms instead (the leak). Motors
1-7 off at 3 s there, with and without the probe, in the Python loop and the compiled step:
every other detection at the same time as before (measured; the motor-4 run is a test:
``tests/test_arm_detect_limits.py``).

Two more consequences of the same filter. A row's memory lets a stop's torque of a few
thresholds leave the residual; a large one leaves a tail of its own size times the filter's
late response: on arm7's circle with motor 2 off at 3 s (the arm falls, joint 6 reaches its
limit at 3.456 s, its row's change up to 134 thresholds, and leaves it at 3.662 s), the row
still changed by 2.3 thresholds 88 ms after (its memory: 74 ms), and motor 6 was declared
at +750 ms. So a row returns to the test only after its own change over every lag the
history holds has been within the test (|dr_i| <= 1) on every sample of the memory's last
settling time (``hold`` samples; where it is not, or the test does not run, the row goes
back to the start of that stretch). And a changing stop's torque does more than leak
through the filter: it jumps the velocities, and with them what the model misses that
depends on them (the hidden -C xdot at the end effector); such a change's effect outlasts
the samples on which the stop's own change exceeds a threshold (the same run, the arm
bouncing on joint 2's limit: the dropped row's change dipped below one threshold for a
sample while joint 6's row moved by 3.3, and motor 6 was declared at +1008 ms, under the
boundary-layer cover). So a failing test while the dropped rows change by more than a
threshold restarts the test as a declaration does (held for the filter's settling time, the
history forgotten); while a stop keeps changing nothing is declared.

**A loss is a step.** A dead motor takes away -u_j(t) h_j from its fault on, so every lag
whose span holds the fault sees the same lost torque along h_j (on arm7's circle, every
declaration of motors 1-7 off at 3 s: the same alpha on both lags, the long lag's rest
0.01-0.21 of its |dr|). What is no fault but large can change along one motor over one lag
and not over another: arm7's circle, motor 2 off at 3 s, 356 ms into the fall (the end
effector at 3 m/s; the hidden -C xdot at the end effector, not in the model, changed by up
to 16 thresholds over the short lag along joint 6's row, the wrist pitch, where a threshold
is 0.036 N m): the short lag's change of 9.7 thresholds fitted motor 6 with a rest of 1.17,
and the long lag's 5.1 left 3.65 after motor 6 (0.71 of it); motor 6 was declared, a false
alarm. So a motor fitted uniquely on the tested lag is declared only where every other lag
the history holds whose change exceeds ISOLATE_MARGIN (less its allowance) is fitted by it
too, within max(FIT_TOL |dr|, HEALTHY_REST) (plus that lag's allowance); otherwise the
change is reported once ("motor j explains it over 16 ms, not over 50 ms (no step)"). A
smaller change says nothing about a direction (the margin's reason). Motors 1-7 off at 3 s
on the circle, with and without the probe, in the Python loop and the compiled step, exact
and boundary-layer cover: every declaration at the same sample as before; motor 2 off: motor
2 alone (the fall is now the plant's: a runaway at 8.08 s instead of 3.42 s, the false
motor 6 having taken a healthy motor away from the law). The tests:
``tests/test_arm_detect_fall.py``.

**An active remedy: the probe** (``--detect-probe``, :mod:`clfadapt.taskspace.preload_nd`).
A square wave along the null space of the task force makes every motor carry a share of a
signal whatever the law asks of it, so a dead motor's loss steps at every switch: on arm7's
circle with exact sensing, ``--detect-probe 0.05`` finds motor 7 off at 4 s at +14 ms and
motor 3 off at 3 s at +20 ms (neither is found without it), motor 6 at 5 s at +24 ms (+32
ms without). Its prediction is exact only where the model's masses are (the probe moves the
self-motion): with a payload it is refused unless its mass is bounded
(``--detect-payload``: the test is then widened by the payload's leak bound, as below).

**The probe's leak** under a model error (``check``'s ``allow``). With masses off by up to e
the probe's switch leaks into dr a part of at most rho (in thresholds; its derivation:
:mod:`clfadapt.taskspace.preload_nd`, "The leak of a model error"), computed per lag and
sample by the loop. The test is |dr| - rho <= 1 (the triangle inequality: the rest of dr is
then within the healthy test), |dr| - rho in place of |dr| against ISOLATE_MARGIN, and a motor
is consistent if |dr - alpha_j h_j| <= FIT_TOL (|dr| - rho) + rho (the leak may point
anywhere). rho follows the switches through the filter: on arm7 at 10 Hz (dt 2 ms) the short
lag's peaks at 5.3 thresholds 24 ms after a switch at 20% and falls to 0.07 by the next one;
the 50-ms lag, as long as the half period, always spans a switch (2-2.8 thresholds).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

__all__ = ["DETECT_LAG_S", "DETECT_PERSIST_S", "FIT_TOL", "K_SIGMA", "ArmDetector"]

DETECT_LAG_S = 0.015
"""[s] between the two residuals of the change test."""
DETECT_PERSIST_S = 0.01
"""[s] the test must fail this long before a motor is declared."""
K_SIGMA = 6.0
FIT_TOL = 0.15
"""Relative tolerance of the direction fit (the filter's response is along the jump; the
rest comes from noise and the smooth mismatch)."""
ISOLATE_MARGIN = 2.0
"""A motor is fitted only once |dr| is this many thresholds: near the threshold the noise's
share of dr is too large to tell directions apart."""
HEALTHY_REST = 1.0
"""[thresholds] a fit's rest that the change test itself passes as healthy (|dr| <= 1): a
motor whose rest is within it, or within FIT_TOL |dr|, explains dr; one that is the only
such motor is declared where the test held before the change (module docstring, "The
healthy rest")."""


class ArmDetector:
    """The detector of the module docstring.

    Args:
        dt: sample time [s].
        sigma_d: the std of the residual r per coordinate (n,) or scalar.
        drift: the smooth mismatch's largest change over the lag per coordinate (same units).
        hold_s: after a declaration, test nothing for this long [s].
        lag_s: the change test's lag [s] (at least DETECT_LAG_S).
        long_lag_s: a second, longer lag [s] (module docstring); None: the one lag only.
        confirm_s: below ISOLATE_MARGIN, how long one motor must be the only consistent one
            before it is declared [s]; None: ``hold_s`` (the filter's settling time).
        limits: per coordinate (lo, hi) [rad or m], each (n,): the sensed q at or beyond
            them is at its joint's limit (the range's ends moved in by the margin and the
            sensing band, module docstring "A joint at its limit"; -inf / inf where the joint
            has no limit); None: no joint limit is watched.
    """

    def __init__(self, dt: float, sigma_d: np.ndarray | float, drift: np.ndarray | float,
                 hold_s: float = 0.05, lag_s: float = DETECT_LAG_S,
                 long_lag_s: float | None = None, confirm_s: float | None = None,
                 limits: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.dt = float(dt)
        self.L = max(2, round(max(lag_s, DETECT_LAG_S) / dt))
        self.P = max(1, round(DETECT_PERSIST_S / dt))
        if self.P >= self.L:
            self.P = self.L - 1
        self.hold = max(0, round(hold_s / dt))
        # the lags tested: L, and a longer one where the lost torque builds up with the
        # command (module docstring)
        lags = {self.L}
        if long_lag_s is not None:
            lags.add(max(self.L, round(long_lag_s / dt)))
        self.lags = tuple(sorted(lags))
        # below ISOLATE_MARGIN a motor must be the only consistent one this many samples in
        # a row (module docstring)
        self.confirm = max(self.P, round((hold_s if confirm_s is None else confirm_s) / dt))
        # per coordinate and lag: the test and the fit are made in units of the threshold;
        # the noise term is the same at every lag, the drift bound grows with the lag
        noise = K_SIGMA * math.sqrt(2.0) * np.asarray(sigma_d, float)
        dft = np.asarray(drift, float)
        self.thrs = tuple(noise + dft * (lag / self.L) for lag in self.lags)
        self.thr = self.thrs[0]  # the threshold at the lag L
        self.refused: set[tuple[int, ...]] = set()
        self._quiet = 0
        # the joints seen at their limit: a row is dropped this many samples after the last
        # such sample (the longest lag and the filter's settling; module docstring)
        self.limit_memory = self.lags[-1] + self.hold
        self.limits = (None if limits is None else
                       (np.asarray(limits[0], float), np.asarray(limits[1], float)))
        # per coordinate: samples since it was last seen at its limit (at most memory + 1)
        self._age = np.full(0 if self.limits is None else len(self.limits[0]),
                            self.limit_memory + 1, dtype=int)
        self.restart()

    def restart(self, hold: bool = False) -> None:
        """Forget the residual history; with ``hold`` also test nothing for the filter's
        settling time (after an isolation the model changed: its transient is not a fault)."""
        self._hist: deque[np.ndarray] = deque(maxlen=self.lags[-1] + 1)
        self._bad = 0
        self._quiet = self.hold if hold else 0
        self._run, self._run_j = 0, -1  # below the margin: the same unique motor, in a row
        # samples in a row the test held, up to the current failing stretch (module
        # docstring, "The healthy rest")
        self._calm = 0

    def check(self, r: np.ndarray, J: np.ndarray, excluded: np.ndarray,
              allow: Sequence[float] | None = None, q: np.ndarray | None = None
              ) -> tuple[int | None, float, str | None]:
        """One sample: the residual r (n,) and the motors' directions J (k, n); returns (the
        declared motor (0-based) or None, its fitted alpha (dr = alpha J_j), a one-off note
        or None). ``allow`` (one per lag of ``lags``, in that lag's thresholds, >= 0): a
        known bound on a part of dr that is no fault (the probe's leak under a model error,
        :class:`~clfadapt.taskspace.preload_nd.ProbeLeak`): the test is then
        |dr| - allow <= 1, and a motor's fit may leave allow more (module docstring, "The
        probe's leak"); None: every earlier number. ``q`` (n,): the sensed joint positions
        [rad or m], read against ``limits`` (module docstring, "A joint at its limit")."""
        last = None  # rows in the memory's last settling time: they must be settled there
        if self.limits is not None and q is not None:  # before the hold: the plant moves on
            at = (q <= self.limits[0]) | (q >= self.limits[1])
            last = ~at & (self._age <= self.limit_memory) & (
                self._age >= self.limit_memory - self.hold)
            self._age = np.where(at, 0, np.minimum(self._age + 1, self.limit_memory + 1))
        if self._quiet > 0:
            self._quiet -= 1
            self._unsettle(last, None)
            return None, 0.0, None
        self._hist.append(np.array(r, dtype=float))
        if len(self._hist) <= self.L:
            self._unsettle(last, None)
            return None, 0.0, None
        self._unsettle(last, self._settled())
        # the rows of joints at their limit are dropped (None: none is)
        free = self.free_rows()
        # every lag the history holds; the one with the most thresholds is tested and fitted
        n, dr, thr = -1.0, self._hist[-1], self.thr
        stop = 0.0  # the held rows' largest change over a lag, in thresholds
        for lag, th in zip(self.lags, self.thrs, strict=True):
            if len(self._hist) <= lag:
                break
            d = (self._hist[-1] - self._hist[-1 - lag]) / th
            if free is not None:
                stop = max(stop, float(np.linalg.norm(np.where(free, 0.0, d))))
                d = np.where(free, d, 0.0)
            nd = float(np.linalg.norm(d))
            if nd > n:
                n, dr, thr = nd, d, th
        cut = 0.0  # the allowance of the lag tested (in its thresholds)
        if allow is not None:  # the lag that exceeds its allowance most
            n, dr, thr, cut = self._allowed(allow, free)
        if n <= 1.0:
            self._calm = self._calm + 1 if self._bad == 0 else 1
            self._bad = 0
            self._run = 0
            return None, 0.0, None
        self._bad += 1
        if self._bad < self.P:
            return None, 0.0, None  # above the noise, not yet for long enough
        if stop > 1.0:  # a stop's torque changing: held (module docstring, "A joint at ...")
            self._stop_changed()
            return None, 0.0, None
        rests: list[tuple[float, int, float]] = []
        held: list[int] = []  # motors unobservable on the rows left
        for j in range(J.shape[0]):
            if excluded[j]:
                continue
            g = J[j] / thr
            if free is not None:
                whole = float(g @ g)
                g = np.where(free, g, 0.0)
            gg = float(g @ g)
            if free is not None and gg <= FIT_TOL * FIT_TOL * whole:
                held.append(j)  # fitted (it may make the fit ambiguous), never declared
            if gg <= 0.0:
                continue
            alpha = float(g @ dr) / gg
            rests.append((float(np.linalg.norm(dr - alpha * g)), j, alpha))
        rests.sort()
        ok = [j for rest, j, _ in rests if rest <= FIT_TOL * n + cut]
        unique = (len(ok) == 1 and (len(rests) == 1 or rests[1][0] > 2.0 * rests[0][0]))
        if self._calm >= self.lags[-1]:  # or the only motor within the healthy rest
            tol = max(FIT_TOL * n, HEALTHY_REST) + cut
            unique = unique or (sum(rest <= tol for rest, _, _ in rests) == 1
                                and (len(rests) == 1 or rests[1][0] > 2.0 * rests[0][0]))
        if unique and rests[0][1] in held:  # unobservable on the rows left: held
            unique = False
        lags_off = None  # a lag the declared motor does not explain (module docstring)
        if unique:
            lags_off = self._step_off(J[rests[0][1]], thr, free, allow)
            unique = lags_off is None
        if n < ISOLATE_MARGIN:  # near the threshold: one sample's fit is not enough
            j = rests[0][1] if unique else -1
            self._run = self._run + 1 if (j >= 0 and j == self._run_j) else int(j >= 0)
            self._run_j = j
            if self._run < self.confirm:
                return None, 0.0, None
        if unique:
            self.restart(hold=True)
            return rests[0][1], rests[0][2], None
        key = tuple(ok)
        if key in self.refused:
            return None, 0.0, None
        self.refused.add(key)
        why = ("no single motor explains it" if not ok else
               f"motor {rests[0][1] + 1} explains it over {lags_off[0]:g} ms, not over "
               f"{lags_off[1]:g} ms (no step)" if lags_off is not None else
               f"motors {', '.join(str(j + 1) for j in ok)} all explain it")
        if free is not None:
            why += (f" (joints {', '.join(str(i + 1) for i in np.flatnonzero(~free))} at their"
                    " limit: their rows not tested"
                    + (f"; motors {', '.join(str(j + 1) for j in held)} held, unobservable"
                       if held else "") + ")")
        return None, 0.0, f"residual change {n:.3g} thresholds: {why}"

    def _step_off(self, h: np.ndarray, thr: np.ndarray, free: np.ndarray | None,
                  allow: Sequence[float] | None) -> tuple[float, float] | None:
        """Whether the motor of direction h (n,), the unique fit of the lag whose thresholds
        are ``thr``, leaves a step's signature on every other lag the history holds (module
        docstring, "A loss is a step"): None where it does, else (the tested lag, the other
        lag) [ms]. A lag whose change exceeds ISOLATE_MARGIN thresholds (less its allowance)
        must leave a rest within max(FIT_TOL |dr|, HEALTHY_REST) of it (plus the allowance);
        a smaller change says nothing about a direction."""
        tested = next(lag for lag, th in zip(self.lags, self.thrs, strict=True) if th is thr)
        for li, (lag, th) in enumerate(zip(self.lags, self.thrs, strict=True)):
            if len(self._hist) <= lag:
                break
            if th is thr:
                continue
            d = (self._hist[-1] - self._hist[-1 - lag]) / th
            g = h / th
            if free is not None:
                d, g = np.where(free, d, 0.0), np.where(free, g, 0.0)
            a = 0.0 if allow is None else float(allow[li])
            n = float(np.linalg.norm(d)) - a
            if n < ISOLATE_MARGIN:
                continue
            rest = float(np.linalg.norm(d - (float(g @ d) / float(g @ g)) * g))
            if rest > max(FIT_TOL * n, HEALTHY_REST) + a:
                return 1e3 * tested * self.dt, 1e3 * lag * self.dt
        return None

    def _stop_changed(self) -> None:
        """A failing test while the held rows change by more than a threshold: the test
        restarts as after a declaration (module docstring, "A joint at its limit")."""
        self.restart(hold=True)

    def _unsettle(self, last: np.ndarray | None, settled: np.ndarray | None) -> None:
        """The rows of ``last`` (in the last settling time of their memory) that are not
        ``settled`` (None: none is, the test did not run) go back to its start (module
        docstring, "A joint at its limit")."""
        if last is not None and last.any():
            back = last if settled is None else last & ~settled
            self._age[back] = self.limit_memory - self.hold

    def _settled(self) -> np.ndarray:
        """Per row (n,) bool: its own change over every lag the history holds is within the
        test (at most one threshold; module docstring, "A joint at its limit")."""
        ok = np.ones(len(self._hist[-1]), dtype=bool)
        for lag, th in zip(self.lags, self.thrs, strict=True):
            if len(self._hist) <= lag:
                break
            ok &= np.abs((self._hist[-1] - self._hist[-1 - lag]) / th) <= 1.0
        return ok

    def free_rows(self) -> np.ndarray | None:
        """The rows (n,) bool the test and the fit use now: False for a joint seen at its
        limit within ``limit_memory`` samples (module docstring, "A joint at its limit");
        None where every row is used."""
        if self.limits is None:
            return None
        free = self._age > self.limit_memory
        return None if bool(free.all()) else free

    def _allowed(self, allow: Sequence[float], free: np.ndarray | None
                 ) -> tuple[float, np.ndarray, np.ndarray, float]:
        """(|dr| - allow, dr, the thresholds, allow) of the lag whose |dr| exceeds its
        allowance most, among the lags the history holds (module docstring, "The probe's
        leak"); ``free``: the rows used (None: all)."""
        best, dr, thr, cut = -math.inf, self._hist[-1], self.thr, 0.0
        for lag, th, a in zip(self.lags, self.thrs, allow, strict=True):
            if len(self._hist) <= lag:
                break
            d = (self._hist[-1] - self._hist[-1 - lag]) / th
            if free is not None:
                d = np.where(free, d, 0.0)
            over = float(np.linalg.norm(d)) - float(a)
            if over > best:
                best, dr, thr, cut = over, d, th, float(a)
        return best, dr, thr, cut
