"""What the law does with an encoder's known quantization (issue 24, "less chatter through
encoders"): the friction's sign only where the velocity is known, and no friction cover where
the counts cannot tell the arm from the target.

**What the chatter is made of** (measured: the manipulator, C1, ``--encoder 65536 --estimator
kalman``, 30 s; the law's inputs logged at every sample and its terms replayed). The torque
flips by about 0.1-0.2 N m per motor from one sample to the next (TV 260 N m/s; the first 5 s,
while the arm moves fast, 23 N m/s). Linearised shares of the TV, |dp_s/da da_term| sum_j
|g_j| per step: the friction cover rho_f 485 N m/s, the nominal friction's tanh(qd / v_eps)
113, every other term of a together below 3 (the torque's direction g = J w adds the rest).
It is the cover's sliding mode: at rest rho_f = sum_j fc_j |g_j| is of first order in X, beta =
|g|^2 of second, so tau = -p_s g has the size 2 fc |g|_1 / |g| ~ 0.1 N m in the direction of
g; from 5 s on the arm slides on s = X1 + 3 X2 = 0 (time constant 3 s) in stick-slip, one
sample's slip (2-3e-4 m/s) flips the sign of s, and the torque with it. It is not the
estimator's noise: the same law replayed on the true state along the same run has TV 250,
and with exact sensing the closed loop has 331 N m/s (0.0011 mm). The chatter is the dither
that carries the arm through the joints' stiction, which is why every smoothing tried
(boundary layers, a filter on the command, a smoother nominal friction) left the arm short of
the target: it takes away the peaks that break away.

**1. The friction's sign where the velocity is known** (:func:`known_sign`). The nominal
friction fc tanh(qd / v_eps) (v_eps = 0.01 rad/s) claims to know the sign of the joint speed
only above 0.01 rad/s, far above what the sliding needs (qd ~ 1e-3 rad/s at |X1| = 1 mm), so
the cover holds the full fc there and dithers. Through encoders the controller knows how well
it knows the velocity: its estimate's error has the std sigma_v per task axis that the
quantization sets (the count's uniform rounding, variance dq^2 / 12 per joint, through the
least-squares map and the filter: :meth:`~clfadapt.sim.estimator_stage.EstimatorStage.
noise_level`, or the encoder's own dirty derivative). The filter runs the two axes
independently with one gain on isotropic noise, so the error e of X2 has covariance
sigma_v^2 I and that of joint j's speed qd_j = J_j . X2 has the std::

    sigma_j = sigma_v |J_j|                                       (J_j: row j of J [rad/m])

The sign of qd_j is taken as known where |qd_j| exceeds that one std, and nowhere else::

    th_j = sgn(qd_j) tanh((|qd_j| - sigma_j) / sigma_j)  for |qd_j| > sigma_j,  0 otherwise
    f_nom,j = fc_j th_j + b_j qd_j,    m_j = 1 - |th_j|  (the cover's mismatch bound)

so inside the band the law compensates no Coulomb friction and covers all of it (the old law
at rest), and beyond it the compensation reaches tanh(1) = 76% of fc at 2 sigma_j and the
cover shrinks to what is left. Both widths are sigma_j: nothing is tuned, CPR and the filter
set them (65536 CPR + the Kalman filter: sigma_v = 1.3e-4 m/s, |J_j| = 4.63 rad/m at home,
sigma_j = 6.0e-4 rad/s). th_j is Lipschitz (constant 1 / sigma_j): solutions stay unique, and
the pointwise inequality below needs no more. What it costs: where the estimate's sign is
wrong beyond one std (about 16% of the samples at the band's edge, fewer further out) the
nominal force errs by up to 2 fc_j |th_j|, which the shrunken cover fc_j (1 - |th_j|) no
longer holds: an error of the estimate like the estimator's others (law.py, "What Theorem 1
still gives", 2), so W is ultimately bounded, not decreasing, by a margin that shrinks with
sigma_v. With exact sensing (sigma_v -> 0) the sign is the true one and (1) holds. This is
also why the detector (``--fault-mode detect``) keeps the smooth sign: its velocity-noise
margin is derived for the slope fc / v_eps, and this one is fc / sigma_j (17 times steeper).

**2. No cover where the counts cannot tell the arm from the target** (the encoder's
:meth:`~clfadapt.sim.sensors.EncoderSensor.at_target_cell`, regulation only). A reading n
(one count per active joint) says exactly that the true joint angles lie in [(n_i - 1/2) dq,
(n_i + 1/2) dq]: the end effector lies in the cell, a polygon of three strips of width
dq / |J_i| (a hexagon of 20.7 um strips at 65536 CPR). When the target's own counts are the
reading, the target lies in the same cell: the sensor cannot say the arm is anywhere else, and
|X1| <= R_cell, the distance from the target to the cell's farthest vertex
(:func:`cell_radius`: 20.0 um for the manipulator's target at 65536 CPR, to first order in
dq). There the cover, whose only task is to push the arm through stiction toward X1 = 0, is
dropped (rho_f = 0): the remaining law (Sontag's formula on a without rho_f) commands about
|g| << fc and the arm rests in the cell without dither. Outside that set the law is the one of
part 1. W' <= -sqrt(a^2 + beta^2) holds outside the gated set; inside it W' <= -sqrt(a^2 +
beta^2) + sum_j fc_j m_j |g_j|, and X1 stays within R_cell of the target for as long as the
reading does not change (it changes only when the arm leaves the cell, and then the cover is
back). Tracking keeps the cover: its reference moves through cells the sensor does not name.

**Measured** (C1 at home + (5, -2) cm and the table's encoder starts ``_x0(seed)`` of
:mod:`clfadapt.experiments.real_robot`, seeds 0-11, 13 starts; 65536 CPR + the Kalman filter,
30 s; torque TV over the run / mean |X1| over the last 5 s, worst / median): the old
treatment (``--quantized-friction off``) 295.0 / 263.3 N m/s, 0.0279 / 0.0104 mm; part 1
alone 200.5 / 183.0, 0.0175 / 0.0108; part 2 alone 255.5 / 200.7, 0.0279 / 0.0091; both (the
default with encoders) 159.6 / 149.8 N m/s, 0.0195 / 0.0086 mm (home: 260.2 -> 152.5 N m/s,
0.0105 -> 0.0083 mm). Tried and left out (worse): projecting the Kalman estimate into the
measured cell (set-membership, with and without the covariance-weighted correction of v and
d: the arm stalled 0.04-0.09 mm off), a dead zone on the nominal friction without the
sharper sign (TV 276-307), the gate on "within one count of the target's cell" (TV 194 at
0.024 mm). docs/noise.md has the table.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from clfadapt.errors import ConfigurationError

__all__ = ["cell_radius", "check_velocity_std", "known_sign", "sign_width"]


def check_velocity_std(sigma_v: float) -> float:
    """``sigma_v`` [m/s] as a float, or ConfigurationError unless finite and > 0."""
    s = float(sigma_v)
    if not (math.isfinite(s) and s > 0.0):
        raise ConfigurationError(f"the velocity estimate's std must be > 0 m/s, got {sigma_v}")
    return s


def sign_width(sigma_v: float, jx: float, jy: float) -> float:
    """sigma_j = sigma_v |J_j| [rad/s]: the std of joint j's speed estimate for an isotropic
    task-space velocity error of std ``sigma_v`` [m/s] per axis, J_j = (jx, jy) [rad/m]."""
    return sigma_v * math.hypot(jx, jy)


def known_sign(qd: float, width: float) -> float:
    """th in (-1, 1): sgn(qd) tanh((|qd| - width) / width) beyond ``width`` [rad/s], 0 within
    (module docstring, part 1); ``width`` > 0."""
    a = (qd if qd >= 0.0 else -qd) - width
    if a <= 0.0:
        return 0.0
    th = math.tanh(a / width)
    return th if qd > 0.0 else -th


def cell_radius(J: np.ndarray, frac: np.ndarray, dq: float) -> float:
    """R_cell [m]: the largest |X1| over the count's cell that holds the target, to first
    order: the polygon {X1 : -(1/2 + f_i) dq <= J_i X1 <= (1/2 - f_i) dq} with f_i =
    q_i / dq - round(q_i / dq) the target's place in its count (in [-1/2, 1/2]) and J (k, 2)
    [rad/m] the active joints' Jacobian there; its largest |X1| is at a vertex, the meeting
    of two strips' edges that satisfies every strip."""
    J = np.asarray(J, dtype=float)
    f = np.asarray(frac, dtype=float)
    lo, hi = (-0.5 - f) * dq, (0.5 - f) * dq
    tol = 1e-9 * dq
    best = 0.0
    for i, j in itertools.combinations(range(J.shape[0]), 2):
        A = J[[i, j]]
        if abs(np.linalg.det(A)) < 1e-12:
            continue
        for bi, bj in itertools.product((lo[i], hi[i]), (lo[j], hi[j])):
            x = np.linalg.solve(A, [bi, bj])
            c = J @ x
            if np.all(c >= lo - tol) and np.all(c <= hi + tol):
                best = max(best, float(np.hypot(x[0], x[1])))
    return best
