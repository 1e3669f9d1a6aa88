"""Motor-fault detection and isolation from the controller's own residual (set membership).

**The residual.** At sample n-1 the controller knows M, J, bias, its nominal friction f_nom,
its estimate Chat, the health it believes (D, s) and its command tau. Its model predicts the
task force::

    F_pred = J^T (D tau + s) - bias - J^T f_nom(J X2) - Chat X2          [N]

It measures the acceleration over the step by a finite difference of what it sees,
a_meas = (X2_n - X2_{n-1}) / dt (exact for MuJoCo's Euler integrator, whose velocity update
is X2_n = X2_{n-1} + dt X2'_{n-1}), and forms r = M a_meas - F_pred. For the true plant
(:mod:`clfadapt.taskspace.fault_tolerant`)::

    r = (Chat - C) X2 + delta X2 - J^T (f_true - f_nom)  [healthy]
        + J^T e_j (delivered_j - believed_j)            [a fault on motor j]

**The healthy set.** A healthy residual lies in Z + B(rho), with

    rho = (c_bound + |Chat|_F) |X2| + |N X2| + floor                         [N]
    Z   = { sum_j J_j m_j : |m_j| <= mbar_j }   (J_j = row j of J, as a task-space vector)

term by term: |(Chat - C) X2| <= (|C|_F + |Chat|_F) |X2| with the *assumption* |C|_F <=
``c_bound`` (default :data:`DETECT_C_BOUND` = 50 N s/m: C1 has 5.5, C2 27.4, the sweeps'
random C at most 40); |delta X2| <= |N X2| (the box of eq. (17)); the friction mismatch of
joint j acts along J_j, with mbar_j = fc_j (1 - |tanh(qd_j / v_eps)|) while the joint keeps its
direction over the step, and fc_j (1 + |tanh|) where it reverses or creeps (end-of-step
speed below :data:`DETECT_V_CREEP`): MuJoCo's dry friction is implicit, it acts with the sign
of the velocity at the *end* of the step, which the law's robust term (written for the
sampled velocity) does not see; ``floor`` (:data:`DETECT_FLOOR`, 0.02 N) covers the rest:
the O(dt) of the difference quotient, the implicit damping and the soft loop closure
(measured: at most 4e-3 N once the friction is accounted exactly, on C1).

**The hypotheses.** "Motor j lost torque" adds J_j eps for an unknown scalar eps: the set
line(J_j) + Z + B(rho) is the strip |n_j . r| <= rho + sum_{i != j} |n_j . J_i| mbar_i
(n_j the unit normal of J_j). The healthy set lies in the intersection of the three strips,
so: the healthy hypothesis fails when r leaves some strip, and motor j is isolated when r is
in strip j and outside the other two. The direction of r isolates the motor because the rows
J_j point three different ways (about 60 degrees apart as lines, at home).

**Two tests, one rule.** The *static test* applies the strips to r_n. The *change test*
applies them to r_n - r_{n-L} (L = :data:`DETECT_LAG` samples) with the healthy change
bounded by (c_bound + |Chat_n|_F) |X2_n - X2_{n-L}| + |Chat_n - Chat_{n-L}|_F |X2_{n-L}| +
|N X2_n| + |N X2_{n-L}| + 2 floor and the friction generators of both samples: the part of r
that (Chat - C) X2 contributes moves only as fast as X2 does, while a fault is a jump. The
static test finds faults at rest or slow ones; the change test finds them while the mechanism
moves, when (c_bound + |Chat|) |X2| makes the static bound large. A fault is declared on
motor j when one test isolates j on :data:`DETECT_PERSIST` consecutive samples (10 ms at
1 kHz; the change test sees a jump for L >= that many samples).

**Why a healthy run never raises an alarm.** Both bounds hold for every healthy residual
while the assumptions hold (|C|_F <= c_bound, delta in the box, exact measurements), so the
healthy hypothesis never fails; the persistence is a guard against single-sample artefacts,
not part of that argument. Measured on the manipulator's healthy runs (C1, C2 x delta 0, +N,
sin, adversarial, -N, and random plants: ``tests/test_faults.py``): the largest ratio of
residual to bound is 0.956-0.963, at stiction, where the friction of two joints sits at
+-fc, a vertex of Z. A fault whose effect stays inside the bounds (a small torque on the dead
motor, a gain close to 1) is not detected, and need not be: its effect is no larger than the
uncertainty the law already covers. The detector sees what the controller sees: with
measurement noise the bounds above no longer hold (the difference quotient's noise is about
sqrt(2) sigma_v |M| / dt: with ``--noise 1e-5,1e-3`` the healthy residual is 70-83x its
bound). Hence the noise terms below.

**Through noise** (``noise``: :class:`DetectorNoise`; None keeps everything above, bit for
bit). With a state estimator (:mod:`clfadapt.taskspace.estimator`) between the sensor and the
controller, the residual is taken from it: its d_hat is the unmodelled acceleration, so
r = M d_hat (:meth:`ResidualDetector.check_residual`) is the residual above, seen through the
filter, plus the filter's noise. Split d_hat = G * d + n_d: G the filter's response from the
true d to d_hat (no noise), n_d the part the measurement noise makes (Gaussian, zero mean,
covariance S_dd per axis, from the Lyapunov equation of the steady-state error dynamics A,
:meth:`~clfadapt.taskspace.estimator.TaskSpaceKalman.noise_cov`). The thresholds grow by:

- *the filter's spread*: |G * r| <= |G|_1 max |r| over the filter's memory; the healthy
  bounds (rho and the friction generators) are multiplied by ``spread`` = |G|_1 (1.13 for the
  Gaussian sensor, 1.20 for encoders: the step response overshoots by a few percent).
  Assumption: the bounds move little over the filter's memory (~25 ms).
- *the residual's noise*: n . r has std d_std |M n| on strip n (M the model's M, symmetric;
  per-axis noise independent and equal: isotropic sensors); strip j gains
  k d_std |M n_j|, the disc k d_std |M|_2 sqrt(2) (both axes within k stds). The change
  test's noise is n_d(n) - n_d(n - lag), of std dchange_std = sqrt(2 (S - (A^lag S))_dd).
- *the velocity's noise*: the bounds use the X2 the detector sees, X2_hat = X2 + e_v. The
  healthy residual gains C e_v - delta e_v, so rho gains (c_bound + max N) sqrt(2) k v_std
  (the change test twice, once per sample); and a joint counts as creeping unless both
  end speeds exceed v_creep + k v_std |J_j| (the sign of a joint speed is known only beyond
  its noise).

*The change test's lag.* The filter spreads a jump of the residual over its settling time
(90 % after KALMAN_SETTLE = 25 ms), so the exact-measurement lag (15 samples, for a jump
that is there at once) would see it for fewer than ``persist`` samples. With the estimator
the lag is the filter's 90 % time plus ``persist`` (:func:`estimator_noise`: 35 samples):
from 25 ms after a jump until the lag runs out, r_n - r_{n-lag} holds >= 90 % of it, for
``persist`` samples. A jump along J_j is thus isolated within 35 ms when 0.9 times its
component across each other row exceeds that row's change threshold. The healthy change
bound grows with the lag ((c_bound + |Chat|) |X2_n - X2_{n-lag}|), the price of seeing
through the filter.

**The false-alarm rate.** Healthy, the residual leaves its bound only if one of 13 scalar
Gaussian noise events exceeds k of its stds at some sample: the 3 strips and the 2 disc
axes of the static test, the 3 strips of the change test, the 2 axes of e_v and the 3 joint
speeds. Every alarm needs an excursion of at least one of them to begin (it then needs
``persist`` samples of the same motor), so (union bound) the rate of false alarms is at
most 3600 / dt sum_events 2 P(X_n > k, X_{n-1} <= k) per hour, X_n the event's normalised
noise with lag-1 correlation rho1 (from A and S: 0.85 for d, 0.87 for its change, 0.89 for
v, Gaussian sensor), two-sided (:func:`false_alarm_rate`). k is set so that this is
:data:`DETECT_FALSE_ALARMS_PER_HOUR` = 0.01 per hour (:func:`noise_k`): k = 6.34 at 1 kHz for
both sensors. The persistence is credited only through that "begin" (a correlated excursion
counts once, not once per sample); an excursion must also *last* ``persist`` = 10 samples,
and the noise's correlation at lag 9 is ~0 (d_hat forgets in ~10 ms), so a lasting one is
about as rare as two independent ones: the true rate is far below the stated bound.
Assumptions: the healthy part stays inside the exact-measurement bounds above (the same
|C|_F <= c_bound, delta in the box); the noise is Gaussian with the covariance the sensor
states (true for ``--noise``; for encoders, only while the joints move by many counts per
sample, see :mod:`clfadapt.sim.sensors`).

**Identifying C** (``identify``, through the estimator only,
:mod:`clfadapt.taskspace.c_ident`; the field's default False keeps the ball, and the
scenarios turn it on by default on the estimator path: ``Scenario.detect_identify``). While
the mechanism moves, (c_bound + |Chat|_F) |X2| dominates both tests. With ``identify`` the
detector identifies C by set membership from the same residual (per row of C a polygon,
clipped by one slab per sample, ``ident_delay`` samples late, default lag + persist (with a
payload bound the larger of that and :data:`DETECT_IDENT_DELAY`: "A loss that grows" below),
so that a fault is in view before its data reach the set) and replaces the ball: the predicted
healthy residual is h~ - C_c u~ (u~ = G * X2 and h~ = G * (Chat X2) filtered as the filter
filters, C_c the polygon's vertex mean), the term (Chat - C) X2 becomes the box max over the
polygon of |(C_a - C_c,a) . u~| per axis (the change test: the same with u~_n - u~_{n-lag},
and h~ absorbs Chat's change), and the velocity margin uses the largest |C_a| over the
polygon (at most c_bound) instead of c_bound. Two staggered polygons per row restart from
the box every ``ident_period`` samples (the older is used): the apparent C moves with a
payload or model error. An empty polygon means the healthy model failed; it restarts from
the box (counted in ``ident_emptied``). The assumption |C|_F <= c_bound stays (the start box
holds the ball); the slabs add two noise events per sample (each at k stds of d), and
the stated rate counts them: k is set over 15 events instead of 13 (6.36 instead of 6.34
for the Gaussian sensor, 6.37 instead of 6.34 for encoders, at 1 kHz: :func:`estimator_noise`
with ``identify``). Measured
on the whole-robot run (default c_bound 50): motor 1 isolated at +44 to +48 ms over
model-error seeds 0-9 (the ball alone: not detected), no false alarm on 10 healthy
whole-robot runs (largest ratio to the bound 0.43) nor on the 40 healthy noise / encoder
runs of 30 s; 125 us per sample against 29 us without. A slow fault whose effect on a
periodic motion looks like C X2 can be learnt into the set once the polygons restart after
it.

**When the set empties** (``iso_emptied``, with ``identify`` only; default on). A slow fault
(a stuck motor whose lost torque, held - commanded, grows as the path moves on) is learnt
into the identified set: its centre follows the residual, the tests above stay inside, and
then the polygons come out empty again and again (measured: 8 times in the 2 s after a stuck
fault on the circle through encoders, none in the healthy runs). An empty polygon says that no
constant C fits the data: the healthy model failed. Then the detector freezes the set in use
as it was ``iso_back`` samples (:data:`DETECT_ISO_BACK`) before the emptying (snapshots every
``iso_snap`` samples), and for ``iso_hold`` samples after the last emptying runs the static
strips with C in the frozen set instead of the current one: centre, radius along u~ and |C|
bound from the frozen polygons, all else as in the static test. "Motor j's torque is off by
an unknown, arbitrarily varying amount" leaves strip j exactly as healthy: its n_j removes
J_j eps, so if the fault began after the frozen set's data (the snapshot holds slabs up to
``iso_back + ident_delay`` samples before the emptying is seen), the true C is in the frozen
set and strip j holds while the fault's share across the other rows leaves theirs: motor j
is declared on ``persist`` samples of it as the unique consistent hypothesis with the healthy
one failed (the static test's rule). The window opens only while nothing is declared and
closes on a declaration.

*The guarantee stays.* While the assumptions hold the true C is in every polygon, so a
polygon empties only when a slab misses the true C, one of the two slab noise events per
sample already counted in the rate; the frozen test runs only after one, so it adds no false
alarm beyond the stated rate, and a healthy run where no polygon empties is bit for bit the
run without it. The isolation is right under one more assumption: the fault began within
``iso_back + ident_delay`` samples of the emptying (else the frozen set may hold the fault's
data), and the apparent C did not move since the snapshot (a payload picked up since: the
frozen strips may then fail for the true motor too, and nothing is declared, or, if only
across other rows, a wrong motor is; the window is short for that reason).

**A payload** (``payload_bound`` = pbar [kg], ``--detect-payload``; 0 keeps everything above,
bit for bit). A point mass m at the task point that the model lacks adds -m a to the healthy
residual (a the task acceleration). On a circle a = omega R(90 deg) xdot is a fixed linear map
of the velocity, so -m a looks like a skew C xdot and the identified set absorbs it; on a path
of two frequencies it cannot (measured, the healthy whole robot on lissajous:0.02,0.02,0.5,1
with its 0.5 kg: the static residual at 1.11 of its bound at 5.16 s, 0.15 without the payload,
0.21 with the 20 % model error alone), and then the fault's share plus the payload's can land
in another motor's strip: motor 1's loss was isolated as motor 2. With pbar the healthy set
holds -m a for every m in [0, pbar]: the residual is centred, r + pbar a / 2, and a zonotope
generator (a, pbar / 2) joins the friction's, so every strip grows by
pbar / 2 |n_j x a| and the slabs of the identification by pbar / 2 |a_axis|; the change test
takes the generator (a_n - a_{n-lag}, pbar / 2) (m is constant across the lag). The
acceleration is the one the residual sees: exactly the step's difference quotient with
exact measurements; through the estimator with the identification, a~ = (u~_n - u~_{n-1}) / dt,
the filtered regressor differenced (G * du/dt = d(G * u)/dt for the filter's linear response
G: the payload's part of M d_hat is exactly -m a~, up to the velocity estimate's noise);
through the estimator without it, the model's acceleration plus d_hat, with margins for the
filter's memory (pbar |G|_1 times a's spread over the settling time) and for d_hat's noise
(pbar k d_std sqrt(2)). *Assumption* (with the identification): pbar times the noise of a~
stays within the floor's share (measured through encoders: |a~| at rest at most 0.016 m/s^2,
the high-pass part while tracking at most 0.0045 m/s^2: 0.016 N at 1 kg, under the 0.024 N of
the floor through the filter). Measured on the whole robot, every motor on every path
(--governor, pbar = 1 kg): no wrong isolation (motor 1 on the Lissajous path at +190 ms, where
motor 2 was isolated at +130 ms without it), no false alarm on the healthy paths; the price
is the bigger threshold: motor 2 on the Lissajous path +85 -> +199 ms, motor 2 on the
minimum-jerk move no longer found (not for the payload's share, 0.001 N across its rows at
the fault there, but for the set's spread: "What holds a loss back" below).

**A loss that grows** (issue 24, every motor on every path). :meth:`~ResidualDetector.
needed_jump` bounds a jump: a motor that dies while its command is small takes little from
the task at the fault, and more as the law, not told, commands it more. Its lost force at the
step the residual at sample n covers is L_n = (1 - g) u_j J_j (u_j the previous sample's
command clamped to the known limit, g the gain left: 0 for a motor off), and r_n = (G * L)_n
+ h_n: the filter passes 90 % of a step within its settling time, h is the healthy part. The
*crossing* is the first sample of the first ``persist`` consecutive samples at which L's
component across every other row exceeds that row's static threshold (|n_i . L_n| > thr_i,
i != j); a loss that never crosses need not be found (it stays within what the healthy set
holds). **The bound: a loss is declared within** :attr:`~ResidualDetector.bound_samples`
**samples of its crossing** (36 through the estimator: the settling time plus ``persist``,
plus one). It is a measured bound, not a proof: with the healthy part anywhere in its set the
guarantee needs 2 / 0.9 times the threshold (h may sit a threshold the other way, G passes
0.9 of a step), and no every-path loss reaches that before it is found. Measured on the whole
robot (``--governor``, seed 3, motor j off at 5 s on the circle, the Lissajous figure and the
minimum-jerk move, without and with ``--detect-payload 1``: 18 cases): every loss that
crossed was declared 11-32 ms after its crossing (on the Lissajous figure without the payload
bound after a false isolation of motor 2 at 4.03 s: see below); the late ones cross late (the
circle's motor 3 at +206 ms and +232 ms, the Lissajous figure's motor 1 at +170 ms with the
payload bound, motor 3 at +193 ms, the minimum-jerk move's motor 1 at +109 / +111 ms), so
what delays them is the size of the loss, not the detector; the Lissajous figure's motor 2
with the payload bound never crossed the static thresholds and was found by the change test
(+146 ms), the minimum-jerk move's motor 2 hovers at its row-3 threshold (0.94-1.00 of it)
and is found without the bound (+146 ms) and not with it. The summary's "loss crossing" row
states the bound per run and whether it held (``tests/test_detect_crossing.py``).

*What holds a loss back* (measured, ``tests/test_detect_limits.py``). The static threshold
across row i is the residual's noise margin k d_std |M n_i| (0.14-0.17 N), the velocity-noise
margin, the delta box and the floor through the filter (0.1-0.2 N together), the payload's
share (up to 0.38 N on the Lissajous figure, 0.001 N on the minimum-jerk move at 5 s) and the
identified set's spread along u~ (0.15-0.45 N; 0.86 N just after a polygon restarts). Held
against the same samples' thresholds with C known exactly (the spread removed), the circle's
motor 3 crosses at +203 ms and the Lissajous figure's motor 1 at +141 ms (the noise margins
alone: +52 and +108 ms): **no strip test with these noise margins and this delta box finds
them within 100 ms**, however well C is identified. The minimum-jerk move is a straight line,
so C's component across it is never excited: the set keeps |C_a| at ``c_bound`` (50 N s/m),
the velocity-noise margin is 0.117 N, and with C known exactly its losses cross within 35 ms.
Told the robot's bound (``--chat-bound 10``; C1 has 5.5) its motors 1, 2, 3 are found at
+77, +65 and +42 ms (+122, never, +72 at 50), the right ones, RMS 0.028, 0.033, 0.026 mm over
6-20 s (seeds 0-9: the right motor first in 10 of 10, worst +80, +76, +45 ms), and the
healthy runs on the three paths isolate nothing (30 runs); the circle's and the Lissajous
figure's rows are within 1 ms of the default's (their paths excite C in every direction: the
set's |C_a| is 4-12 N s/m there already).

*An active remedy: the probe* (``--detect-probe AMP[,FREQ]``, :mod:`clfadapt.taskspace.
preload`). A passive detector cannot see a loss below its thresholds; the actuation
redundancy lets the supervisor make one. A square wave p n in the null space of J^T D moves
nothing while the motors are as believed, and a dead or stuck motor i then loses n_i p along
its own row, whatever the law commands (the hypotheses above hold it: "motor i lost torque"
is any eps along J_i; the predicted force carries the probe exactly, J^T D n = 0). The
detector is told of its leak (the floor grows by PROBE_LEAK a). Measured, seed 3, through
encoders and the filter: the whole robot with 0.4 N m at 10 Hz (the 1 kg bound, the path
governed) finds the circle's motor 3 at +30 ms (+249 without), the Lissajous figure's motors 1
and 3 at +35 and +41 ms (+187, +225), every motor on every path within 82 ms; a stuck motor 1
on the circle at +28 ms with 0.2 N m (+683); in regulation motors 1, 2, 3 at +45, +43, +46 ms
with 0.5 N m (+202, never, never). The price: torque TV at rest (the probe's switches set
the friction term chattering: 220-250 N m/s against 136 on the minimum-jerk move's end), and
a stuck motor holds the probe's level of the fault's sample as well.

Two rules keep the identified set from learning a loss before it crosses. Without them the
bound failed in 6 of the 18 cases (the set absorbs the growing loss into its centre, e.g. the
residual was 0.75 of the loss on the minimum-jerk move's motor 2, then empties, and the
thresholds grow 2-20 fold): the Lissajous figure's motor 2 declared 130 ms after its
crossing with the payload bound and 53 ms after it without, its motor 3 168 ms after it
without, the minimum-jerk move's motor 2 57 ms after it without the bound and never with it,
and motor 1 on the Lissajous figure without the payload bound isolated as motor 2 first.

- *The slabs wait longer*: :data:`DETECT_IDENT_DELAY` = 100 samples (was lag + persist = 45),
  the time a growing loss is given to leave a strip before its data may clip the set (the
  minimum-jerk move's motor 2 left its first strip 88 ms after the fault). The price: the set
  follows a change of the apparent C (a payload picked up, model error the path excites
  differently) 55 samples later.
- *Quarantine* (``ident_quarantine``): at every sample where the healthy hypothesis fails
  before a declaration, and at each declaration, the slabs still waiting are dropped
  (:meth:`~clfadapt.taskspace.c_ident.CIdentifier.drop_pending`): the data since the fault
  may be in them. Fewer slabs leave the set larger, so every healthy bound still holds (the
  stated false-alarm rate is unchanged); a run where the healthy hypothesis never fails keeps
  every slab.

*A stuck motor* is watched the same way, its loss the command less the torque it holds:
(u_j - s_j) J_j. Measured (encoders and the filter, circle:0.03,0.5, stuck at 5 s): motor 2
crosses at +109 ms and is declared at +126 ms; motor 3 crosses at +92 ms and is declared at
+130 ms, two samples beyond the bound (the summary says NOT); motor 1's loss never leaves the
other rows' thresholds for ``persist`` samples before the frozen set's test finds it at
+646 ms (+683 ms before the rules above): the law commands it within 0.07 N m of what it holds
until +600 ms (its share across the other two rows at most 0.73 and 0.47 of their
thresholds), and both are first exceeded at +644 ms. The issue's 0.5 s is not reached,
because its loss stays small across them. **It is out of reach for any strip test with these
noise margins**: against the thresholds with C known exactly its loss crosses at +607 ms (the
noise margins alone would let it be seen from +238 ms; the rest is the delta box, 0.05-0.09 N,
and the floor).

Healthy runs (the whole robot, 20 s, model-error seeds 0-9, ``--governor``): no isolation on
the circle and the minimum-jerk move, without or with the payload bound, nor on the Lissajous
figure with it (50 runs). Without the payload bound the Lissajous figure's healthy set does not
hold (see "A payload"): motor 2 was isolated in 9 of 10 healthy runs before these rules (at
3.3-14.7 s), and in 10 of 10 with them (at 4.0-4.7 s, about a second after the payload is
picked up: where the healthy hypothesis fails because the model is wrong, the quarantine stops
the set from following the apparent C, and the longer delay slows it too). The every-path rows
there without the bound were luck before and are false alarms now: motor 2 off is "not
detected" in 10 of 10 seeds (motor 2 is already believed off), motors 1 and 3 are isolated
first in 9 and 10 of 10 at +32-44 ms, but every run has false declarations and the worst
ends 31 mm RMS (motor 1 seed 2, motor 3 seed 8; 3.05 and 2.20 mm before). Use the payload
bound there.

*Where the rules apply.* Both rest on the healthy set holding until the fault: the quarantine
reads a failed healthy test as a fault. So they are on by default only with a payload bound
(``payload_bound`` > 0, ``--detect-payload``), with which the healthy set held in every
healthy run above; without it the detector is the one before them, bit for bit, and a
robot that carries a payload its model lacks keeps its measured rows (``ident_quarantine`` and
``ident_delay`` set them explicitly).

Thresholds at rest (M = 1.47 I, Gaussian sensor 1e-5 m, 1e-3 m/s): strip noise margin
k d_std |M| = 0.15 N, velocity margin 0.12 N, against the 0.02 N floor: a fault is seen once
its force along the motor's row leaves ~0.3 N (static) or changes by ~0.6 N within the lag
(change test).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, NamedTuple

from clfadapt.control.floatsum import fsum_lr
from clfadapt.errors import ConfigurationError

if TYPE_CHECKING:
    from clfadapt.taskspace.estimator import TaskSpaceKalman

__all__ = ["DETECT_C_BOUND", "DETECT_FALSE_ALARMS_PER_HOUR", "DETECT_FLOOR", "DETECT_IDENT_DELAY",
           "DETECT_LAG", "DETECT_PERSIST", "DETECT_V_CREEP", "DetectorNoise", "ResidualDetector",
           "estimator_noise", "false_alarm_rate", "noise_k", "noisy_detector"]

_SQRT2 = math.sqrt(2.0)

DETECT_C_BOUND: float = 50.0
"""Assumed bound on |C|_F [N s/m] in the detector's threshold (contains C1, C2 and the sweeps'
random C)."""

DETECT_FLOOR: float = 0.02
"""Floor of the threshold [N]: discretisation, implicit damping, soft loop closure."""

DETECT_V_CREEP: float = 1e-4
"""Joint speed [rad/s] below which a joint's dry friction counts as creeping (any force in
[-fc, fc]). MuJoCo's soft friction on models/planar_pm stays below fc only under 2.3e-5 rad/s
(measured); 1e-4 keeps a margin of four."""

DETECT_PERSIST: int = 10
"""Consecutive samples of the same unique consistent motor before a fault is declared."""

DETECT_LAG: int = 15
"""Samples between the two residuals of the change test (>= DETECT_PERSIST: a jump stays in
view for this many samples)."""


DETECT_IDENT_PERIOD: int = 2000
"""Samples between restarts of each identified polygon (:mod:`clfadapt.taskspace.c_ident`)."""

DETECT_IDENT_DELAY: int = 100
"""Samples a slab of the identification waits at least before it clips (the default
``ident_delay`` is the larger of this and lag + persist): the time a loss that grows after
the fault is given to leave a strip before its data may enter the set (module docstring, "A
loss that grows"; measured on the whole robot's every-path cases: with 45, the set learnt the
minimum-jerk move's motor-2 loss, which left its first strip 88 ms after the fault)."""

DETECT_ISO_BACK: int = 500
"""Samples the frozen set is older than the sample whose slab emptied the identified set
(module docstring, "When the set empties")."""

DETECT_ISO_HOLD: int = 1000
"""Samples the frozen set's test stays on after the last emptying."""

DETECT_ISO_SNAP: int = 25
"""Samples between the snapshots of the identified set the frozen one is taken from."""

DETECT_FALSE_ALARMS_PER_HOUR: float = 1e-2
"""The stated false-alarm rate [1/h] the noise margin k is set for (at most one false alarm
in 100 hours of healthy running; an upper bound, see the module docstring)."""


class DetectorNoise(NamedTuple):
    """The noise terms of the thresholds (module docstring, "Through noise").

    Attributes:
        d_std: std per axis of the noise part of the residual's acceleration [m/s^2]
            (the residual is M times it).
        dchange_std: the same for its change over ``lag`` samples [m/s^2].
        v_std: std per axis of the noise in the X2 the detector sees [m/s].
        k: the margin in stds (:func:`noise_k`).
        spread: the l1 gain from the true residual to the one seen (>= 1; 1 = unfiltered).
        rho1: lag-1 correlations (d, its change, v) the rate was computed with.
        rate: the false-alarm bound [1/h] at this k.
        lag: the change test's lag [samples] these terms are for (the detector's ``lag``).
    """

    d_std: float
    dchange_std: float
    v_std: float
    k: float
    spread: float = 1.0
    rho1: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate: float = math.nan
    lag: int = DETECT_LAG


def _both_above(k: float, rho: float) -> float:
    """P(X > k, Y > k) for standard normals of correlation rho (a 1-D integral, accurate
    in relative terms far in the tail, where bivariate CDF routines are not)."""
    from scipy import integrate

    if rho >= 1.0 - 1e-12:
        return _sf(k)
    s = math.sqrt(1.0 - rho * rho)
    c = 1.0 / math.sqrt(2.0 * math.pi)
    val, _ = integrate.quad(lambda x: c * math.exp(-0.5 * x * x) * _sf((k - rho * x) / s),
                            k, k + 12.0, epsabs=0.0, epsrel=1e-10, limit=200)
    return float(val)


def _sf(x: float) -> float:
    """P(X > x), X standard normal."""
    return 0.5 * math.erfc(x / _SQRT2)


# the scalar noise events of one sample and which correlation each has (module docstring):
# (how many, 0 = d / 1 = its change / 2 = v); identifying C adds the two slabs' d noise
_EVENTS = ((5, 0), (3, 1), (2, 2), (3, 2))
_EVENTS_IDENT = ((7, 0), (3, 1), (2, 2), (3, 2))


@functools.lru_cache(maxsize=256)  # a pure function of its numbers (5 ms of quadrature)
def false_alarm_rate(k: float, dt: float, rho1: tuple[float, float, float],
                     identify: bool = False) -> float:
    """The bound on false alarms per hour at margin k [stds], sample time dt [s] and the
    lag-1 correlations (d, its change, v) of the noise: 3600 / dt times the sum over the
    13 scalar events of one sample (15 with ``identify``: the two slabs of the identified C,
    each at k stds of d) of 2 P(X_n > k, X_{n-1} <= k), the probability that an excursion of
    |X| beyond k starts at sample n (module docstring)."""
    tail = _sf(k)
    events = _EVENTS_IDENT if identify else _EVENTS
    per = fsum_lr(n * 2.0 * max(tail - _both_above(k, rho1[i]), 0.0) for n, i in events)
    return 3600.0 / dt * per


@functools.lru_cache(maxsize=64)  # a pure function of its numbers; a sweep's cases share them
def noise_k(dt: float, rho1: tuple[float, float, float],
            per_hour: float = DETECT_FALSE_ALARMS_PER_HOUR, identify: bool = False) -> float:
    """The margin k [stds] whose :func:`false_alarm_rate` is ``per_hour`` (16 ms of root
    finding; remembered for the last 64 arguments)."""
    from scipy import optimize

    if not (math.isfinite(per_hour) and per_hour > 0.0):
        raise ConfigurationError(f"the false-alarm rate must be > 0 per hour, got {per_hour}")
    target = math.log(per_hour)
    return float(optimize.brentq(
        lambda k: math.log(false_alarm_rate(k, dt, rho1, identify)) - target, 0.5, 30.0,
        xtol=1e-9))


def estimator_noise(kf: TaskSpaceKalman, lag: int | None = None,
                    per_hour: float = DETECT_FALSE_ALARMS_PER_HOUR,
                    identify: bool = False) -> DetectorNoise:
    """The noise terms for a detector that sees the estimator ``kf``: r = M d_hat and its X2.

    ``lag`` [samples]: None = the filter's settling time (90 %) in samples plus
    DETECT_PERSIST (35 at 1 ms under the bandwidth rule): then r_n - r_{n-lag} holds at
    least 90 % of a jump for ``persist`` samples (module docstring).

    From the measurement noise's part of the estimation error (its covariance S and
    autocovariance A^l S, :meth:`~clfadapt.taskspace.estimator.TaskSpaceKalman.noise_cov`):
    d_std = sqrt(S_dd), dchange_std = sqrt(2 (S_dd - (A^lag S)_dd)), v_std = sqrt(S_vv);
    the lag-1 correlations of the three; k for ``per_hour`` (with ``identify``, over the 15
    events that identifying C makes); spread = the l1 gain of the filter from the true d to
    d_hat.
    """
    import numpy as np

    S, A = kf.noise_cov(), kf.gain.A

    def c(m: int, i: int) -> float:
        return float((np.linalg.matrix_power(A, m) @ S)[i, i])

    L = math.ceil(kf.settle_time() / kf.dt - 1e-9) + DETECT_PERSIST if lag is None else int(lag)
    c0 = c(0, 2)
    var_ch = 2.0 * (c0 - c(L, 2))
    rho_ch = (2.0 * c(1, 2) - c(L + 1, 2) - c(L - 1, 2)) / var_ch
    rho1 = (c(1, 2) / c0, rho_ch, c(1, 1) / c(0, 1))
    k = noise_k(kf.dt, rho1, per_hour, identify)
    return DetectorNoise(math.sqrt(c0), math.sqrt(var_ch), math.sqrt(c(0, 1)), k,
                         kf.disturbance_l1(), rho1, false_alarm_rate(k, kf.dt, rho1, identify),
                         L)


def noisy_detector(kf: TaskSpaceKalman, N: tuple[float, float] = (0.5, 1.0),
                   coulomb: tuple[float, ...] = (), *,
                   per_hour: float = DETECT_FALSE_ALARMS_PER_HOUR, **kw: object,
                   ) -> ResidualDetector:
    """A detector for the residual r = M d_hat of ``kf`` (:meth:`ResidualDetector.
    check_residual`): the noise terms of :func:`estimator_noise` and their lag; ``kw``: any
    other :class:`ResidualDetector` setting."""
    nz = estimator_noise(kf, kw.pop("lag", None), per_hour,  # type: ignore[arg-type]
                         bool(kw.get("identify")))
    if kw.get("identify"):
        kw.setdefault("filter_A", tuple(tuple(float(v) for v in row) for row in kf.gain.A))
    return ResidualDetector(kf.dt, N, coulomb=coulomb, lag=nz.lag, noise=nz, **kw)


def _strips(rx: float, ry: float, rho: float, J: list[list[float]],
            gens: list[tuple[float, float, float]],
            extra: list[float] | None = None,
            thr_out: list[float] | None = None) -> tuple[float, int]:
    """The strip tests of one residual r against the healthy set Z + B(rho), Z the zonotope
    of the friction generators ``gens`` (g_x, g_y, m): returns (the largest
    |n_i . r| / threshold_i over the hypotheses i (> 1: the healthy hypothesis fails),
    the unique consistent hypothesis, or -1 for none, -2 for several). ``extra``: a
    margin per strip added to its threshold (the noise term). ``thr_out``: gets each
    strip's threshold [N]."""
    worst = 0.0
    cand = -1
    for i, (jx, jy) in enumerate(J):
        ni = math.sqrt(jx * jx + jy * jy)
        thr = rho if extra is None else rho + extra[i]
        for gx, gy, m in gens:
            if m != 0.0:
                c = jx * gy - jy * gx
                thr += (c if c >= 0.0 else -c) / ni * m
        if thr_out is not None:
            thr_out.append(thr)
        c = rx * jy - ry * jx
        q = (c if c >= 0.0 else -c) / ni / thr
        if q > worst:
            worst = q
        if q <= 1.0:
            cand = i if cand == -1 else -2
    return worst, cand


@dataclass
class ResidualDetector:
    """The set-membership detector of the module docstring; one :meth:`check` and one
    :meth:`store` per control sample (the fault-aware controller calls both).

    Attributes:
        dt: the control period [s].
        N: box bounds of delta (2,).
        c_bound: assumed |C|_F bound [N s/m].
        floor: threshold floor [N].
        persist: samples of persistence.
        lag: samples between the two residuals of the change test.
        coulomb: the nominal Coulomb friction per joint (k,) [N m]; () = none.
        v_creep: joint speed below which friction may creep [rad/s].
        noise: the noise terms of the thresholds (:class:`DetectorNoise`,
            :func:`estimator_noise`); None = exact measurements (the thresholds as before,
            bit for bit).
        identify: identify C by set membership (module docstring; needs ``noise`` and
            ``filter_A``; False = the ball |C|_F <= c_bound, bit for bit).
        filter_A: the residual filter's error dynamics (3, 3) (``kf.gain.A``;
            :func:`noisy_detector` fills it in).
        ident_period: samples between restarts of each polygon.
        ident_delay: samples a slab waits before it clips; None = the larger of lag +
            persist and :data:`DETECT_IDENT_DELAY` with a ``payload_bound``, lag + persist
            without (module docstring, "A loss that grows": where the rules apply).
        ident_every: clip with one slab in this many.
        iso_emptied: after the identified set empties (nothing declared yet), run the
            static strips with C in a set frozen from before (module docstring, "When the
            set empties"); False = never (bit for bit as before).
        iso_back: samples the frozen set is older than the emptying.
        iso_hold: samples the frozen set's test stays on after the last emptying.
        iso_snap: samples between the snapshots of the set in use.
        ident_quarantine: drop the identification's waiting slabs at every sample where the
            healthy hypothesis fails before a declaration, and at each declaration (module
            docstring, "A loss that grows"); False = keep them (as before); None (default)
            = on with a ``payload_bound``, off without.
        payload_bound: the largest point mass the model may lack at the task point [kg]
            (a payload the robot picks up: its rated payload); 0 = none (bit for bit as
            before). Module docstring, "A payload".
        max_ratio: largest (residual / its healthy bound) seen before any declaration, over
            both tests (below 1: the bound held at every sample).
        inconsistent: samples where the healthy hypothesis failed (before any declaration).
        declared: (t [s], 0-based motor) of every declaration.
    """

    dt: float
    N: tuple[float, float] = (0.5, 1.0)
    c_bound: float = DETECT_C_BOUND
    floor: float = DETECT_FLOOR
    persist: int = DETECT_PERSIST
    lag: int = DETECT_LAG
    coulomb: tuple[float, ...] = ()
    v_creep: float = DETECT_V_CREEP
    noise: DetectorNoise | None = None
    identify: bool = False
    filter_A: tuple[tuple[float, float, float], ...] | None = None
    ident_period: int = DETECT_IDENT_PERIOD
    ident_delay: int | None = None
    ident_every: int = 1
    iso_emptied: bool = True
    iso_back: int = DETECT_ISO_BACK
    iso_hold: int = DETECT_ISO_HOLD
    iso_snap: int = DETECT_ISO_SNAP
    ident_quarantine: bool | None = None
    payload_bound: float = 0.0
    max_ratio: float = 0.0
    inconsistent: int = 0
    declared: list[tuple[float, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.dt > 0.0:
            raise ValueError(f"dt must be positive, got {self.dt}")
        if self.noise is not None and self.noise.lag != self.lag:
            raise ValueError(f"the noise terms are for lag {self.noise.lag}, the detector's "
                             f"is {self.lag}")
        if not 1 <= self.persist <= self.lag:
            raise ValueError(f"need 1 <= persist <= lag, got {self.persist}, {self.lag}")
        self._prev: tuple | None = None
        self._hist: deque[tuple] = deque(maxlen=self.lag)
        self._cand = [-1, -1]  # per test: static, change
        self._count = [0, 0]
        self._inv_dt = 1.0 / self.dt
        self._ident = None
        self.last_change_thr: list[float] = []  # of the last sample's change test [N]
        self.last_static_thr: list[float] = []  # of the last sample's static test [N]
        self._last_J: list[list[float]] = []
        if self.identify:
            from clfadapt.taskspace.c_ident import CIdentifier

            if self.noise is None or self.filter_A is None:
                raise ValueError("identify needs the noise terms and the filter's A "
                                 "(noisy_detector(..., identify=True))")
            delay = self.ident_delay
            if delay is None:  # the longer wait only where the healthy set is complete
                delay = (max(self.lag + self.persist, DETECT_IDENT_DELAY) if self._complete()
                         else self.lag + self.persist)
            self._ident = CIdentifier(self.filter_A, self.c_bound, delay, self.ident_period,
                                      self.ident_every)
            self._fhist: deque[list[float]] = deque(maxlen=self.lag)
            if not (self.iso_snap >= 1 and self.iso_back >= 0 and self.iso_hold >= 1):
                raise ValueError(f"need iso_snap >= 1, iso_back >= 0, iso_hold >= 1, got "
                                 f"{self.iso_snap}, {self.iso_back}, {self.iso_hold}")
            # the frozen set's test (module docstring, "When the set empties")
            self._snaps: deque[tuple[int, tuple]] = deque(
                maxlen=self.iso_back // self.iso_snap + 2)
            self._nid = 0  # samples pushed to the identification
        self._iso_set: tuple | None = None  # the frozen set in use, or None
        self._iso_until = -1  # the last sample it is used at
        self._fcand = -1
        self._fcount = 0
        pb = self.payload_bound
        if not (math.isfinite(pb) and pb >= 0.0):
            raise ValueError(f"payload_bound must be a non-negative mass, got {pb}")
        # the task acceleration of the last samples (the payload generator's direction)
        self._ahist: deque[tuple[float, float]] = deque(maxlen=2 * self.lag + 1)
        self._last_uf: tuple[float, float] | None = None

    def check(self, t: float, x2x: float, x2y: float, excluded: list[bool]) -> int | None:
        """The 0-based motor newly isolated at sample time t [s], or None, from the
        difference quotient of what the controller sees (X2 at this sample [m/s]).

        ``excluded``: motors already believed failed (they remain hypotheses, so a residual
        they explain, e.g. a stuck torque, isolates nothing new).
        """
        prev = self._prev
        if prev is None:
            return None
        m00, m01, m11, fpx, fpy = prev[:5]
        ax = (x2x - prev[5]) * self._inv_dt
        ay = (x2y - prev[6]) * self._inv_dt
        rx = m00 * ax + m01 * ay - fpx
        ry = m01 * ax + m11 * ay - fpy
        return self._test(t, rx, ry, x2x, x2y, excluded, prev, (ax, ay))

    def check_residual(self, t: float, rx: float, ry: float, x2x: float, x2y: float,
                       excluded: list[bool], acc: tuple[float, float] | None = None,
                       ) -> int | None:
        """As :meth:`check`, for a residual r = (rx, ry) [N] given directly: with a state
        estimator, r = M d_hat (the model's M of the previous sample times the estimate of
        the unmodelled acceleration at this one) and X2 its estimate [m/s]. The prediction
        of :meth:`store` still supplies M, J, Chat, X2 and the friction bounds of the
        previous sample (its F_pred is not used: the estimator has it already).
        ``acc``: the estimate of the task acceleration over the step [m/s^2] (the model's
        prediction plus d_hat), needed with a ``payload_bound``."""
        prev = self._prev
        if prev is None:
            return None
        if self.payload_bound > 0.0 and acc is None:
            raise ValueError("a payload bound needs the acceleration estimate (acc)")
        return self._test(t, rx, ry, x2x, x2y, excluded, prev, acc)

    def _test(self, t: float, rx: float, ry: float, x2x: float, x2y: float,
              excluded: list[bool], prev: tuple,
              acc: tuple[float, float] | None = None) -> int | None:
        m00, m01, m11, _, _, px, py, chat, J, mism0 = prev
        nz = self.noise
        pb = self.payload_bound
        pg = pgc = None  # the payload's generators: static (a_n), change (a_n - a_{n-lag})
        pmar = pmar1 = 0.0  # and their margins [N]: the filter's memory and noise
        if pb > 0.0 and acc is not None and self._ident is None:
            pg, pgc, pmar, pmar1 = self._payload(acc)
            rx += 0.5 * pb * acc[0]  # centred: the payload's -m a with m in [0, pbar]
            ry += 0.5 * pb * acc[1]
        # friction mismatch per joint over the step: fc (1 - |tanh|) while the joint keeps
        # its direction, fc (1 + |tanh|) where it reverses or creeps (module docstring)
        mism = list(mism0)
        vc = self.v_creep
        kv = 0.0 if nz is None else nz.k * nz.v_std  # joint speed noise margin per |J_j|
        for j, ((jx, jy), fc) in enumerate(zip(J, self.coulomb or [0.0] * len(J),
                                               strict=True)):
            if fc > 0.0:
                qa = jx * px + jy * py
                qb = jx * x2x + jy * x2y
                if nz is not None:
                    vc = self.v_creep + kv * math.sqrt(jx * jx + jy * jy)
                    if not (qa * qb > 0.0 and (qa if qa >= 0.0 else -qa) > vc
                            and (qb if qb >= 0.0 else -qb) > vc):
                        mism[j] = 2.0 * fc - mism0[j]
                elif not (qa * qb > 0.0 and (qb if qb >= 0.0 else -qb) > vc):
                    mism[j] = 2.0 * fc - mism0[j]
        n1, n2 = self.N
        c11, c12, c21, c22 = chat
        cn = math.sqrt(c11 * c11 + c12 * c12 + c21 * c21 + c22 * c22)
        ux = n1 * px
        uy = n2 * py
        nd = math.sqrt(ux * ux + uy * uy)  # |N X2|
        rho = (self.c_bound + cn) * math.sqrt(px * px + py * py) + nd + self.floor
        gens = [(jx, jy, m) for (jx, jy), m in zip(J, mism, strict=True)]
        ident = None
        ratio2, cand2 = 0.0, -1  # the frozen set's test (module docstring)
        thr0: list[float] = []  # the static test's threshold per strip [N]
        self.last_static_thr = thr0
        if nz is None:
            # the static test: r against the healthy set
            sg = gens if pg is None else [*gens, pg]
            ratio, cand0 = _strips(rx, ry, rho, J, sg, thr_out=thr0)
            # the disc test (a looser outer bound, for the margin): |r| <= rho + sum |J_j| m_j
            rdisc = rho + fsum_lr(math.sqrt(gx * gx + gy * gy) * m for gx, gy, m in sg)
        elif self._ident is not None:  # noise, and C from the identified set (c_ident)
            sp = nz.spread
            idn = self._ident
            fl = idn.filtered(px, py, c11 * px + c12 * py, c21 * px + c22 * py)
            ufx, ufy = fl[0], fl[1]
            if pb > 0.0:  # the payload's acceleration as the filter filters it
                lu = self._last_uf
                af = ((0.0, 0.0) if lu is None else
                      ((ufx - lu[0]) * self._inv_dt, (ufy - lu[1]) * self._inv_dt))
                self._last_uf = (ufx, ufy)
                pg, pgc, pmar, pmar1 = self._payload(af, filtered=True)
                rx += 0.5 * pb * af[0]
                ry += 0.5 * pb * af[1]
            crows = idn.current().rows  # the polygons' vertex lists (clip makes new ones)
            cen, rad, cmax = self._set_terms(crows, ufx, ufy)
            ke = nz.k * nz.v_std
            vmar = (min(math.sqrt(cmax[0] ** 2 + cmax[1] ** 2), self.c_bound)
                    + (n1 if n1 >= n2 else n2)) * _SQRT2 * ke
            rho = sp * (nd + self.floor) + vmar + pmar
            mnorm = [math.sqrt((m00 * jy - m01 * jx) ** 2 + (m01 * jy - m11 * jx) ** 2)
                     / math.sqrt(jx * jx + jy * jy) for jx, jy in J]  # |M n_j|
            ks = nz.k * nz.d_std
            unit = [(abs(jy) / math.sqrt(jx * jx + jy * jy), abs(jx) / math.sqrt(jx * jx + jy * jy))
                    for jx, jy in J]  # |n_j| per axis, n_j the unit normal of J_j
            # the slabs of this sample (clip later): w_a covers e_a (module c_ident)
            fx_ = fsum_lr((gx if gx >= 0.0 else -gx) * m for gx, gy, m in gens)
            fy_ = fsum_lr((gy if gy >= 0.0 else -gy) * m for gx, gy, m in gens)
            if pg is not None:  # the slabs hold the payload's force too
                fx_ += abs(pg[0]) * pg[2] + pmar / sp
                fy_ += abs(pg[1]) * pg[2] + pmar / sp
            wx = (sp * (n1 * abs(px) + fx_ + self.floor) + (cmax[0] * _SQRT2 + n1) * ke
                  + ks * math.sqrt(m00 * m00 + m01 * m01))
            wy = (sp * (n2 * abs(py) + fy_ + self.floor) + (cmax[1] * _SQRT2 + n2) * ke
                  + ks * math.sqrt(m01 * m01 + m11 * m11))
            gens = [(gx, gy, sp * m) for gx, gy, m in gens]
            sg = gens if pg is None else [*gens, (pg[0], pg[1], sp * pg[2])]
            cx = fl[2] - cen[0][0] * ufx - cen[0][1] * ufy
            cy = fl[3] - cen[1][0] * ufx - cen[1][1] * ufy
            ratio, cand0 = _strips(rx - cx, ry - cy, rho, J, sg,
                                   [ks * v + rad[0] * ax + rad[1] * ay
                                    for v, (ax, ay) in zip(mnorm, unit, strict=True)], thr0)
            h = 0.5 * (m00 + m11)
            m2 = h + math.sqrt((0.5 * (m00 - m11)) ** 2 + m01 * m01)  # |M|_2
            rdisc = (rho + fsum_lr(math.sqrt(gx * gx + gy * gy) * m for gx, gy, m in sg)
                     + ks * m2 * _SQRT2 + math.sqrt(rad[0] ** 2 + rad[1] ** 2))
            qx, qy = rx - cx, ry - cy
            if self._iso_set is not None:  # the strips with C in the frozen set
                fcen, frad, fcmax = self._set_terms(self._iso_set, ufx, ufy)
                fvmar = (min(math.sqrt(fcmax[0] ** 2 + fcmax[1] ** 2), self.c_bound)
                         + (n1 if n1 >= n2 else n2)) * _SQRT2 * ke
                ratio2, cand2 = _strips(
                    rx - fl[2] + fcen[0][0] * ufx + fcen[0][1] * ufy,
                    ry - fl[3] + fcen[1][0] * ufx + fcen[1][1] * ufy,
                    sp * (nd + self.floor) + fvmar + pmar, J, sg,
                    [ks * v + frad[0] * ax + frad[1] * ay
                     for v, (ax, ay) in zip(mnorm, unit, strict=True)])
            e0 = idn.emptied
            idn.push(fl, rx, ry, wx, wy)
            self._iso_arm(idn.emptied != e0, crows)
            ident = (fl, cen, mnorm, unit, vmar, crows)
        else:  # the healthy set grown by the filter's l1 gain, plus the noise margins
            sp = nz.spread
            vmar = (self.c_bound + (n1 if n1 >= n2 else n2)) * _SQRT2 * nz.k * nz.v_std
            rho = sp * rho + vmar + pmar
            gens = [(gx, gy, sp * m) for gx, gy, m in gens]
            sg = gens if pg is None else [*gens, (pg[0], pg[1], sp * pg[2])]
            mnorm = [math.sqrt((m00 * jy - m01 * jx) ** 2 + (m01 * jy - m11 * jx) ** 2)
                     / math.sqrt(jx * jx + jy * jy) for jx, jy in J]  # |M n_j|
            ks = nz.k * nz.d_std
            ratio, cand0 = _strips(rx, ry, rho, J, sg, [ks * v for v in mnorm], thr0)
            h = 0.5 * (m00 + m11)
            m2 = h + math.sqrt((0.5 * (m00 - m11)) ** 2 + m01 * m01)  # |M|_2
            rdisc = (rho + fsum_lr(math.sqrt(gx * gx + gy * gy) * m for gx, gy, m in sg)
                     + ks * m2 * _SQRT2)
        if ident is None:
            qx, qy = rx, ry
        ratio = max(ratio, math.sqrt(qx * qx + qy * qy) / rdisc)
        # the change test: r_n - r_{n-lag} against the healthy change
        hist = self._hist
        cand1, ratio1 = -1, 0.0
        thr1: list[float] = []  # the change test's threshold per strip [N]
        self.last_change_thr = thr1
        self._last_J = J
        if len(hist) == self.lag:
            brx, bry, bpx, bpy, bchat, bgens, bnd = hist[0]
            if pgc is not None:  # the payload's force changes along a_n - a_{n-lag}
                bgens = [*bgens, pgc]
            b11, b12, b21, b22 = bchat
            e11, e12, e21, e22 = c11 - b11, c12 - b12, c21 - b21, c22 - b22
            dvx, dvy = px - bpx, py - bpy
            rho1 = ((self.c_bound + cn) * math.sqrt(dvx * dvx + dvy * dvy)
                    + math.sqrt(e11 * e11 + e12 * e12 + e21 * e21 + e22 * e22)
                    * math.sqrt(bpx * bpx + bpy * bpy) + nd + bnd + 2.0 * self.floor)
            if nz is None:
                ratio1, cand1 = _strips(rx - brx, ry - bry, rho1 + pmar1, J, gens + bgens,
                                        thr_out=thr1)
            elif ident is not None:  # the change of the identified prediction
                fl, cen, mnorm, unit, vmar, crows = ident
                bf = self._fhist[0]
                dux, duy = fl[0] - bf[0], fl[1] - bf[1]
                dcx = fl[2] - bf[2] - cen[0][0] * dux - cen[0][1] * duy
                dcy = fl[3] - bf[3] - cen[1][0] * dux - cen[1][1] * duy
                rad1 = []
                for (ccx, ccy), verts in zip(cen, crows, strict=True):
                    big = 0.0
                    for vx, vy in verts:
                        q = (vx - ccx) * dux + (vy - ccy) * duy
                        if q < 0.0:
                            q = -q
                        if q > big:
                            big = q
                    rad1.append(big)
                kc = nz.k * nz.dchange_std
                ratio1, cand1 = _strips(
                    rx - brx - dcx, ry - bry - dcy,
                    nz.spread * (nd + bnd + 2.0 * self.floor) + 2.0 * vmar + pmar1, J,
                    gens + bgens,
                    [kc * v + rad1[0] * ax + rad1[1] * ay
                     for v, (ax, ay) in zip(mnorm, unit, strict=True)], thr1)
            else:
                kc = nz.k * nz.dchange_std
                ratio1, cand1 = _strips(rx - brx, ry - bry,
                                        nz.spread * rho1 + 2.0 * vmar + pmar1,
                                        J, gens + bgens, [kc * v for v in mnorm], thr1)
        hist.append((rx, ry, px, py, chat, gens, nd))
        if ident is not None:
            self._fhist.append(ident[0])
        if not self.declared and max(ratio, ratio1) > self.max_ratio:
            self.max_ratio = max(ratio, ratio1)
        outside = (ratio > 1.0, ratio1 > 1.0)
        if not (outside[0] or outside[1]):
            self._count[0] = self._count[1] = 0
            return self._iso_decide(t, ratio2, cand2, excluded)
        if not self.declared:
            self.inconsistent += 1
            self._quarantine()
        for test, cand in ((0, cand0), (1, cand1)):
            if not outside[test] or cand < 0:
                self._count[test] = 0
                continue
            if cand != self._cand[test]:
                self._cand[test] = cand
                self._count[test] = 0
            self._count[test] += 1
            if self._count[test] >= self.persist and not excluded[cand]:
                self._count[0] = self._count[1] = 0
                self.declared.append((t, cand))
                self._quarantine()
                return cand
        return self._iso_decide(t, ratio2, cand2, excluded)

    def _quarantine(self) -> None:
        """With ``ident_quarantine``: drop the identification's slabs not yet clipped (this
        sample's included): the healthy hypothesis failed, or a motor was declared, so the
        data since the slabs last clipped may hold a fault (module docstring, "A slow
        loss")."""
        on = self._complete() if self.ident_quarantine is None else self.ident_quarantine
        if on and self._ident is not None:
            self._ident.drop_pending()

    def _complete(self) -> bool:
        """Whether the rules of a loss that grows apply by default: with a payload bound
        (module docstring, "A loss that grows", where they apply)."""
        return self.payload_bound > 0.0

    def _payload(self, acc: tuple[float, float], filtered: bool = False,
                 ) -> tuple[tuple[float, float, float], tuple[float, float, float],
                            float, float]:
        """The payload's part of the healthy set at this sample (module docstring, "A
        payload"): the generators (a_x, a_y, pbar / 2) of the static test and
        (a_x - a'_x, a_y - a'_y, pbar / 2) of the change test (about the centre the caller
        adds, pbar a / 2) (a' the acceleration ``lag``
        samples back), and their margins [N]: through a filter, the spread of a over the
        filter's memory (``lag - persist`` samples: its settling) times pbar, and the noise
        of the acceleration estimate, pbar k d_std sqrt(2) (d_hat's, per sample)."""
        ah = self._ahist
        ah.append(acc)
        pb = self.payload_bound
        ax, ay = acc
        n = len(ah)
        bx, by = ah[max(0, n - 1 - self.lag)]
        pg = (ax, ay, 0.5 * pb)
        pgc = (ax - bx, ay - by, 0.5 * pb)
        nz = self.noise
        if nz is None or filtered:  # exact: r holds -m a over the step itself
            return pg, pgc, 0.0, 0.0
        s = self.lag - self.persist  # the filter's settling [samples]

        def spread(i: int) -> float:  # max |a_i - a_{i-j}| over j <= s
            cx, cy = ah[i]
            big = 0.0
            for j in range(max(0, i - s), i):
                qx, qy = ah[j]
                q = (cx - qx) * (cx - qx) + (cy - qy) * (cy - qy)
                if q > big:
                    big = q
            return math.sqrt(big)

        noise = pb * nz.k * nz.d_std * _SQRT2
        pmar = nz.spread * pb * spread(n - 1) + noise
        pmar1 = pmar + nz.spread * pb * spread(max(0, n - 1 - self.lag)) + noise
        return pg, pgc, pmar, pmar1

    def _set_terms(self, crows: tuple[list[tuple[float, float]], ...], ufx: float,
                   ufy: float) -> tuple[list[tuple[float, float]], list[float], list[float]]:
        """Per row of C, from its polygon's vertices ``crows``: the vertex mean C_c,a, the
        radius max |(C_a - C_c,a) . u~| over the polygon along the filtered regressor u~, and
        the largest |C_a| over it (at most ``c_bound``: the set lies in the ball too)."""
        cen, rad, cmax = [], [], []
        for verts in crows:
            ccx = ccy = 0.0
            for vx, vy in verts:
                ccx += vx
                ccy += vy
            ccx /= len(verts)
            ccy /= len(verts)
            hi = lo = ccx * ufx + ccy * ufy
            big = 0.0
            for vx, vy in verts:
                q = vx * ufx + vy * ufy
                if q > hi:
                    hi = q
                elif q < lo:
                    lo = q
                q = vx * vx + vy * vy
                if q > big:
                    big = q
            c0 = ccx * ufx + ccy * ufy
            cen.append((ccx, ccy))
            rad.append(max(hi - c0, c0 - lo))
            cmax.append(min(math.sqrt(big), self.c_bound))
        return cen, rad, cmax


    def _iso_arm(self, emptied: bool, crows: tuple) -> None:
        """After this sample's slab: keep a snapshot of the set in use every ``iso_snap``
        samples; when the set emptied and nothing is declared, freeze the newest snapshot at
        least ``iso_back`` samples old (if the window is not open already) and hold the
        window open ``iso_hold`` samples from here; close it when it runs out."""
        n = self._nid
        self._nid = n + 1
        if n % self.iso_snap == 0:
            self._snaps.append((n, crows))
        if emptied and self.iso_emptied and not self.declared:
            if self._iso_set is None:
                old = [c for m, c in self._snaps if m <= n - self.iso_back]
                if old:
                    self._iso_set = old[-1]
                    self._fcand, self._fcount = -1, 0
            if self._iso_set is not None:
                self._iso_until = n + self.iso_hold
        elif self._iso_set is not None and n >= self._iso_until:
            self._iso_set = None

    def _iso_decide(self, t: float, ratio2: float, cand2: int, excluded: list[bool]
                    ) -> int | None:
        """The frozen set's test: motor ``cand2`` declared after ``persist`` samples of it
        as the unique consistent hypothesis with the healthy one failed (ratio2 > 1)."""
        if self._iso_set is None:
            return None
        if self.declared:  # a declaration closes the window
            self._iso_set = None
            return None
        if not (ratio2 > 1.0 and cand2 >= 0):
            self._fcount = 0
            return None
        if cand2 != self._fcand:
            self._fcand, self._fcount = cand2, 0
        self._fcount += 1
        if self._fcount >= self.persist and not excluded[cand2]:
            self._count[0] = self._count[1] = 0
            self._fcount = 0
            self._iso_set = None
            self.declared.append((t, cand2))
            self._quarantine()
            return cand2
        return None

    def needed_jump(self, j: int) -> float:
        """The smallest jump [N] of the residual along motor j's row (0-based; a motor lost
        with torque tau_j: |tau_j| |J_j|) that the change test isolates at the last sample's
        thresholds: max over the other rows i of thr_i / (f |sin(J_i, J_j)|), f the share
        of a jump that r_n - r_{n-lag} holds from the filter's 90 % time on (0.9 through the
        estimator, 1 for exact measurements; module docstring, "The change test's lag").
        inf before the change test has ``lag`` samples of history, or where another row is
        parallel to J_j.

        **The bound.** A jump whose size exceeds this, and stays above the thresholds while
        the lag runs, is declared within :attr:`bound_samples` samples of it: it is in
        r_n - r_{n-lag} from the filter's settling on, for at least ``persist`` samples."""
        thr = self.last_change_thr
        J = self._last_J
        if len(thr) != len(J) or not J:
            return math.inf
        f = 1.0 if self.noise is None else 0.9
        jx, jy = J[j]
        nj = math.sqrt(jx * jx + jy * jy)
        need = 0.0
        for i, (ix, iy) in enumerate(J):
            if i == j:
                continue
            sin = abs(ix * jy - iy * jx) / (math.sqrt(ix * ix + iy * iy) * nj)
            if not sin > 0.0:
                return math.inf
            need = max(need, thr[i] / (f * sin))
        return need

    @property
    def bound_samples(self) -> int:
        """The samples within which a jump above :meth:`needed_jump` is declared: the
        change test's lag (the filter's 90 % time plus ``persist`` through the estimator,
        ``lag`` >= ``persist`` for exact measurements), plus one (the residual sees the
        step's torque one sample late)."""
        return self.lag + 1

    @property
    def ident_emptied(self) -> int | None:
        """How often an identified polygon of C came out empty (the healthy model failed,
        :mod:`clfadapt.taskspace.c_ident`); None without identification."""
        return None if self._ident is None else self._ident.emptied

    def restart(self) -> None:
        """Restart the windows (the supervisor's belief changed under them: a swap,
        :mod:`clfadapt.taskspace.fault_aware`): the change test's history and both tests'
        persistence counts start again, so the next declaration needs ``persist`` samples of
        the new belief and the change test compares no residual of the old belief with one
        of the new. The last prediction (:meth:`store`), the identified set of C and the
        figures (``max_ratio``, ``inconsistent``, ``declared``) are kept."""
        self._hist.clear()
        if self._ident is not None:
            self._fhist.clear()
        self._cand = [-1, -1]
        self._count = [0, 0]
        self._fcand, self._fcount = -1, 0

    def fresh(self) -> ResidualDetector:
        """The same detector (every setting, the noise terms included), with no history."""
        return replace(self, max_ratio=0.0, inconsistent=0, declared=[])

    def store(self, M: list[list[float]], J: list[list[float]], fpx: float, fpy: float,
              x2x: float, x2y: float, chat: tuple[float, float, float, float],
              mismatch: list[float]) -> None:
        """What sample n-1 predicts: M (2, 2), J (k, 2), F_pred (2,) [N], X2 (2,) [m/s],
        Chat's entries (row-major) and the friction mismatch bound per joint (k,) [N m]."""
        (m00, m01), (_, m11) = M
        self._prev = (m00, m01, m11, fpx, fpy, x2x, x2y, chat, J, mismatch)
