"""The estimator stage: a model-based filter between the sensor and the controller.

One step of :func:`clfadapt.sim.engine_loop.simulate_engine` with this stage::

    sensor    z_n = what the sensor reports at t_n (X1, X2 relative to the target)
    estimate  X^_n = kalman.step(z_n, a_{n-1})             (clfadapt.taskspace.estimator)
    reference, controller on X^_n -> tau_n
    predict   a_n = M^-1 F_pred(tau_n)                      the model's acceleration over the step

F_pred is what the controller's own model predicts for M xdd under the command (clamped to the
motors' known limit): for the CLF law its
:meth:`~clfadapt.taskspace.law.TaskSpaceLaw.predicted_force`, J^T (D tau + s) - bias -
J^T f_nom - Chat xdot, with the health it believes; for any other controller (the peers) the
rigid-body part J^T tau - bias. What the model leaves out (the rest of C xdot, delta, the
friction mismatch, a payload, a fault not yet known) is the filter's disturbance state d, and
M d is the residual the detector tests (:mod:`clfadapt.taskspace.fault_detect`).

The estimate is logged as ``x_est`` (N, 4) beside ``x_meas``.
"""

from __future__ import annotations

import math
from typing import Any

from clfadapt.errors import ConfigurationError
from clfadapt.taskspace.estimator import TaskSpaceKalman, bandwidth_q

__all__ = ["KALMAN_RECOVERY", "KALMAN_SETTLE_CONTROL", "EstimatorStage", "make_estimator"]

KALMAN_SETTLE_CONTROL: float = 0.05
"""[s] the bandwidth rule of the controller's filter: its d estimate reaches 90 % of a step in
50 ms (the detector's filter: :data:`~clfadapt.taskspace.estimator.KALMAN_SETTLE`, 25 ms).

Measured on the manipulator (C1, 30 s, mean |X1| over the last 5 s / torque TV; the rule's
q scaled by a factor): encoders 65536 CPR, factor 1 (25 ms) 0.134 mm / 199 N m/s, 0.1 (37 ms)
0.028 / 241, 0.03 (46 ms) 0.012 / 256, 0.003 0.012 / 267; noise 1e-5, 1e-3: factor 0.1 (42 ms)
0.020 / 272, 0.01 (66 ms) 0.018 / 265. A slow d lets the velocity estimate follow the model
(the torque) instead of the noise; the detector needs the fast one, to see a fault's jump within
its deadline. Two filters on the same measurement and prediction cost a few multiply-adds."""


KALMAN_SETTLE_DETECT: float = 0.025
"""[s] the bandwidth rule of the detector's filter (:data:`~clfadapt.taskspace.estimator.
KALMAN_SETTLE`)."""


KALMAN_RECOVERY: float = 0.3
"""With a sensor that measures the velocity too (``--noise``), the controller's filter weighs
the position as if its noise were this share of the stated sigma_p (its velocity's stays the
stated one; the bandwidth rule then sets q for the same 50 ms). Issue 24: "the noise row holds
for one seed".

Why. The filter is the minimum-variance one for its noise, but the closed loop is not: at the
stated noise (1e-5 m, 1e-3 m/s, C1, 30 s) the arm wanders around the target by 0.01-0.04 mm,
several times the sensor's own position noise, although the estimate follows it within
2.8 um (its posterior std) and with exact sensing the same law ends at 0.0011 mm. Each error
alone is harmless (measured, seeds 1 and 6: the controller fed the true position and the
estimated velocity ends at 0.0011 mm, the estimated position and the true velocity at
0.002-0.004 mm); together they are not. Neither the adaptation (Chat ends the same to three
digits on every seed, and a zero gain or Chat(0) = C keep the wander), the friction (the same
without it) nor the filter's bandwidth (d settling in 25, 35, 100 or 200 ms: worst |X1| at
30 s over seeds 0-7 0.061, 0.046, 0.083, 0.29 mm against 0.037 at 50 ms) is the cause.
Weighing the position more, the classical loop-transfer recovery (Doyle and Stein, 1979:
letting the observer-based loop approach the state-feedback one by trusting the
measurement beyond its noise), removes most of it. Measured (|X1| at 30 s, worst / median;
seeds 0-7, then the fresh seeds 8-19): this share 1 (the stated noise) 0.037 / 0.023, then
0.049 / 0.021; 0.5: 0.017 / 0.013, 0.019 / 0.009; 0.3: 0.013 / 0.008, 0.012 / 0.009; 0.2:
0.018 / 0.014; 0.1: 0.020 / 0.013 (more noise passes). The encoders' filter (position only)
keeps its stated noise: its rows are measured with it."""


def make_estimator(dt: float, noise: tuple[float, float], velocity_measured: bool,
                   limit: float | None = None, detect: bool = False,
                   recovery: float = KALMAN_RECOVERY) -> EstimatorStage:
    """The stage for a sensor of stated ``noise`` (sigma_p, sigma_v): the controller's filter
    at :data:`KALMAN_SETTLE_CONTROL`, and with ``detect`` the fast one at
    :data:`KALMAN_SETTLE_DETECT` (25 ms), for the detector's residual and the tracking
    law's disturbance feedforward. Measured on the whole-robot run (tracking, motor 1 off,
    encoders, 20 % model error, 0.5 kg payload; RMS |X1| over 6-20 s): feedforward of the
    50 ms filter's d^ 0.387 mm, of the 25 ms filter's 0.308 mm (15 ms: 0.299, 35 ms:
    0.336), none 1.53 mm. With a measured velocity the controller's filter weighs the
    position at ``recovery`` times its stated noise (:data:`KALMAN_RECOVERY`); the
    detector's keeps the stated noise (its thresholds are set by it)."""
    if not (math.isfinite(recovery) and 0.0 < recovery <= 1.0):
        raise ConfigurationError(f"the recovery share must be in (0, 1], got {recovery}")
    ctl = (float(noise[0]) * recovery, float(noise[1])) if velocity_measured else noise
    q = bandwidth_q(dt, ctl, velocity_measured, settle=KALMAN_SETTLE_CONTROL)
    kf = TaskSpaceKalman(dt, ctl, velocity_measured=velocity_measured, q=q)
    fast = None
    if detect:
        qd = bandwidth_q(dt, noise, velocity_measured, settle=KALMAN_SETTLE_DETECT)
        fast = TaskSpaceKalman(dt, noise, velocity_measured=velocity_measured, q=qd)
    stage = EstimatorStage(kf, limit, fast)
    stage.stated = (float(noise[0]), float(noise[1]))
    return stage


class EstimatorStage:
    """A :class:`TaskSpaceKalman` fed by the loop.

    Args:
        kalman: the controller's filter (its noise from the sensor's ``noise_level()``).
        limit: the motors' known per-motor limit [N m] (the prediction clamps the command to
            it); None = none.
        detect_kalman: a faster filter for the detector's residual (None: the residual comes
            from ``kalman``).
    """

    def __init__(self, kalman: TaskSpaceKalman, limit: float | None = None,
                 detect_kalman: TaskSpaceKalman | None = None) -> None:
        self.kalman = kalman
        self.detect_kalman = detect_kalman
        self.limit = None if limit is None else float(limit)
        self.ax = self.ay = 0.0
        self.M: list[list[float]] = [[1.0, 0.0], [0.0, 1.0]]  # the model's M at the last step
        self._ctrl: Any = None  # the controller whose model predicts, and its predicted_force
        self._pf: Any = None
        self.stated = kalman.noise  # the sensor's stated noise (the filter may weigh p more)

    def reset(self) -> None:
        self.kalman.reset()
        self._ctrl = self._pf = None
        if self.detect_kalman is not None:
            self.detect_kalman.reset()
        self.ax = self.ay = 0.0

    def estimate(self, z1x: float, z1y: float, z2x: float, z2y: float,
                 ) -> tuple[float, float, float, float]:
        """The estimate at this sample from the measurement and the last prediction."""
        fast = self.detect_kalman
        if fast is not None:
            fast.step(z1x, z1y, z2x, z2y, self.ax, self.ay)
        return self.kalman.step(z1x, z1y, z2x, z2y, self.ax, self.ay)

    def predict(self, controller: Any, tau: list[float], M: list[list[float]],
                J: list[list[float]], bias: list[float], c: tuple[float, float, float, float],
                ) -> None:
        """The model's acceleration over the coming step for the command ``tau`` (k,)."""
        lim = self.limit
        if lim is not None:
            tau = [lim if u > lim else (-lim if u < -lim else u) for u in tau]
        if controller is not self._ctrl:  # resolved once per controller, not every step
            pf = getattr(controller, "predicted_force", None)
            self._ctrl = controller
            self._pf = pf if pf is not None and getattr(controller, "keep_mismatch", False) \
                else None
        pf = self._pf
        if pf is not None:
            fx, fy = pf(tau, *c)
        else:
            fx, fy = -bias[0], -bias[1]
            for (jx, jy), u in zip(J, tau, strict=True):
                fx += jx * u
                fy += jy * u
        (m11, m12), (m21, m22) = M
        det = m11 * m22 - m12 * m21
        self.ax = (m22 * fx - m12 * fy) / det
        self.ay = (m11 * fy - m21 * fx) / det
        self.M = M

    def residual(self) -> tuple[float, float]:
        """M d^ [N]: the force the model misses, as the (detector's) filter estimates it."""
        dx, dy = (self.kalman if self.detect_kalman is None else self.detect_kalman
                  ).disturbance()
        (m11, m12), (m21, m22) = self.M
        return m11 * dx + m12 * dy, m21 * dx + m22 * dy

    def acceleration(self) -> tuple[float, float]:
        """The task acceleration over the last step as the (detector's) filter sees it
        [m/s^2]: the model's prediction plus d^ (the detector's payload generator)."""
        dx, dy = self.residual_filter().disturbance()
        return self.ax + dx, self.ay + dy

    def noise_level(self) -> tuple[float, float]:
        """(sigma_p [m], sigma_v [m/s]) of the estimate per axis: its steady-state error std
        under the sensor's *stated* noise (:meth:`TaskSpaceKalman.std_under`; the filter's
        own posterior where it weighs the stated noise). What the controller sees, for the
        dead-zone rule: a filter that weighs the position more (loop-transfer recovery,
        :data:`KALMAN_RECOVERY`) believes a smaller error than it makes."""
        sp, sv, _ = self.kalman.std_under(self.stated)
        return sp, sv

    def residual_filter(self) -> TaskSpaceKalman:
        """The filter whose d^ the detector tests."""
        return self.kalman if self.detect_kalman is None else self.detect_kalman

    def describe(self) -> str:
        sp, sv = self.noise_level()
        d = self.kalman.noise
        st = self.stated
        what = (f"p, v measured ({st[0]:.3g} m, {st[1]:.3g} m/s)" if self.kalman.velocity_measured
                else f"p measured ({st[0]:.3g} m)")
        std = "std of the estimate"
        if d[0] != st[0]:
            what += f", p weighed as {d[0]:.3g} m (loop-transfer recovery)"
        out = (f"kalman on {what}, d settles in {1e3 * KALMAN_SETTLE_CONTROL:g} ms; {std} "
               f"{sp:.2g} m, {sv:.2g} m/s")
        if self.detect_kalman is not None:
            out += f"; detector's filter {1e3 * KALMAN_SETTLE_DETECT:g} ms"
        return out
