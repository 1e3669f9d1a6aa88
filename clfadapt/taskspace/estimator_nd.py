"""The model-based Kalman filter of :mod:`clfadapt.taskspace.estimator` in m task axes.

The same per-axis model, gain and bandwidth rule (state (p, v, d) per axis: the error
position, the error velocity and the unmodelled acceleration; the steady-state gain of the
DARE; q from the settling time of d's step response), on m axes that share one gain: the
sensor's stated noise is isotropic in task space. On 2 axes it is
:class:`~clfadapt.taskspace.estimator.TaskSpaceKalman` step for step
(``tests/test_estimator_nd.py`` checks the two to rounding).

**Joint sensors seen in task space.** An arm's encoders and noise act on its joints; to
first order the task-space error is Jx dq, with covariance Jx Sigma_q Jx^T. The filter
states the largest per-axis standard deviation of that covariance at the start pose,
``sqrt(max_i sum_j Jx_ij^2 sigma_j^2)`` (:func:`task_noise`): conservative on the other
axes, and fixed over a run (the pose changes little on a task of a few centimetres).
"""

from __future__ import annotations

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.taskspace.estimator import KALMAN_SETTLE, bandwidth_q, steady_gain

__all__ = ["KalmanND", "task_noise"]


def task_noise(Jx: np.ndarray, sigma_q: float | np.ndarray) -> float:
    """The largest per-axis std [m] of Jx dq for joint noise of std ``sigma_q`` (per joint
    [rad or m], scalar or (n,)); Jx (m, n) restricted to the measured joints."""
    s = np.broadcast_to(np.asarray(sigma_q, dtype=float), (Jx.shape[1],))
    return float(np.sqrt(np.max((Jx * Jx) @ (s * s))))


class KalmanND:
    """The filter of the module docstring.

    Args:
        m: task axes.
        dt: the sample time [s].
        noise: the stated (sigma_p [m], sigma_v [m/s]) per axis; sigma_v only when measured.
        velocity_measured: the sensor measures X2 independently (Gaussian noise); False for
            encoders (position only).
        settle: the bandwidth rule's settling time of d [s]; or ``q`` directly.
    """

    def __init__(self, m: int, dt: float, noise: tuple[float, float], *,
                 velocity_measured: bool, settle: float = KALMAN_SETTLE,
                 q: float | None = None) -> None:
        sp, sv = (float(v) for v in noise)
        if not (np.isfinite(sp) and sp > 0.0
                and (not velocity_measured or (np.isfinite(sv) and sv > 0.0))):
            raise ConfigurationError(
                f"the Kalman filter needs the sensor's stated noise > 0 (got sigma_p = {sp:g}, "
                f"sigma_v = {sv:g}); with exact measurements run without an estimator")
        if not (np.isfinite(dt) and dt > 0.0):
            raise ConfigurationError(f"the Kalman filter needs dt > 0, got {dt}")
        self.m, self.dt = int(m), float(dt)
        self.noise, self.velocity_measured = (sp, sv), bool(velocity_measured)
        if q is None:
            # the gain depends on q / sigma_p^2 only (R and Q scale together): the rule is
            # solved on the noise scaled to sigma_p = 1, away from the search's range limits
            try:
                q = sp * sp * bandwidth_q(self.dt, (1.0, sv / sp), self.velocity_measured,
                                          settle=settle)
            except np.linalg.LinAlgError:
                raise ConfigurationError(f"no Kalman filter settles in {settle:g} s at dt = "
                                         f"{self.dt:g} s") from None
        self.q = float(q)
        self.gain = steady_gain(self.dt, (sp, sv), self.velocity_measured, self.q)
        self.K = np.asarray(self.gain.K, dtype=float)  # (3, 1 or 2)
        self.reset()

    def reset(self) -> None:
        self._started = False
        self.p = np.zeros(self.m)
        self.v = np.zeros(self.m)
        self.d = np.zeros(self.m)

    def step(self, z1: np.ndarray, z2: np.ndarray, a: np.ndarray) -> tuple[np.ndarray,
                                                                           np.ndarray]:
        """One sample: predict with the model's error acceleration ``a`` (m,) over the step
        that ended here, correct with z1 (and z2 when measured). Returns (X1^, X2^)."""
        if not self._started:
            self._started = True
            self.p = np.array(z1, dtype=float)
            self.v = np.array(z2, dtype=float) if self.velocity_measured else np.zeros(self.m)
            self.d = np.zeros(self.m)
            return self.p.copy(), self.v.copy()
        dt = self.dt
        v = self.v + dt * (a + self.d)
        p = self.p + dt * v
        e = z1 - p
        K = self.K
        if self.velocity_measured:
            f = z2 - v
            p = p + K[0, 0] * e + K[0, 1] * f
            v = v + K[1, 0] * e + K[1, 1] * f
            d = self.d + K[2, 0] * e + K[2, 1] * f
        else:
            p = p + K[0, 0] * e
            v = v + K[1, 0] * e
            d = self.d + K[2, 0] * e
        self.p, self.v, self.d = p, v, d
        return p.copy(), v.copy()

    def disturbance(self) -> np.ndarray:
        """The estimate of d per axis [m/s^2]  # (m,)."""
        return self.d.copy()

    def std(self) -> tuple[float, float, float]:
        """The posterior std of (p, v, d) per axis."""
        P = self.gain.P_post
        return tuple(float(np.sqrt(P[i, i])) for i in range(3))  # type: ignore[return-value]
