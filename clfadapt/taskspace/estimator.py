"""A model-based Kalman filter on the task-space error state, one axis at a time.

**The model.** Per task axis the state is (p, v, d): p the X1 component [m], v the X2
component [m/s], d the *unmodelled* acceleration [m/s^2], everything the controller's model
does not predict: (C - Chat) xdot, delta xdot, the friction mismatch, a payload, the model
error, a faulty motor. Over one step dt, as MuJoCo integrates (semi-implicit Euler)::

    v+ = v + dt (a + d)        a: the acceleration the controller's model predicted for the
    p+ = p + dt v+                torque it commanded over the step [m/s^2] (given each step)
    d+ = d + w                 w white, variance q dt

i.e. x+ = F x + B a + G w with F = [[1, dt, dt^2], [0, 1, dt], [0, 0, 1]], B = (dt^2, dt, 0),
G = (0, 0, 1). The measurement is z = (p, v) + n with n ~ N(0, diag(sigma_p^2, sigma_v^2))
(:class:`~clfadapt.sim.sensors.GaussianNoise`), or z = p + n, n ~ N(0, sigma_p^2) (encoders,
:class:`~clfadapt.sim.sensors.EncoderSensor`: its velocity is a filtered difference of the
same positions, correlated with them, so only the position is measured). Both sensors state
isotropic noise, independent per axis, so the two axes decouple and share one gain. R comes
from the sensor's :meth:`noise_level`, never from tuning per run.

**The gain.** F, H, Q = diag(0, 0, q dt) and R are constant, so the filter runs on the
steady-state gain K = P H^T (H P H^T + R)^-1, P the prior covariance, the solution of the
discrete algebraic Riccati equation (solved once, :func:`scipy.linalg.solve_discrete_are`).
A step is then a few multiply-adds on Python floats (no numpy per step): predict with a, then
correct with the innovation z - H x-. The posterior covariance is (I - K H) P.

**The process noise q: a bandwidth rule.** d is a random walk only as a model of "it can
change"; what matters is how fast the estimate follows a change. The changes that matter
most are steps: a motor that goes off or sticks, a payload picked up, dry friction
reversing, and a step has no rate bound to derive q from. So q is set by the one requirement
on that speed: the residual detector (:mod:`clfadapt.taskspace.fault_detect`) must isolate a
motor fault within 50 ms, of which DETECT_PERSIST = 10 ms is its persistence rule, and its
change test compares residuals DETECT_LAG = 15 ms apart. The rule: **q is the smallest
process noise for which the estimate of d reaches 90 % of a step in d within**
:data:`KALMAN_SETTLE` **= 25 ms** (half the detection deadline, leaving the other half to the
persistence and margin). A larger q only adds noise to every estimate (the posterior std of
v and d grow with q: the table below); a smaller one lets a fault's step arrive too late.
Because the filter is the minimum-variance one for its model, at that bandwidth it is also
the least noisy. q follows from the sensor's noise and dt by bisection (monotone: the step
response speeds up with q). Measured at dt = 1 ms (``tests/test_estimator.py`` pins the
rule, not these numbers)::

    sensor                     q [m^2/s^5]  std p [m]  std v [m/s]  std d [m/s^2]  (noise part)
    noise 1e-5 m, 1e-3 m/s     0.084        3.0e-6     3.2e-4       0.034          0.017
    encoder 65536 (p only)     0.099        2.3e-6     3.5e-4       0.039          0.016

    the Gaussian sensor at other settling times (the price of speed):
    settle 50 ms: q 0.0034, std v 1.9e-4, d 0.0099;  10 ms: q 3.7, std v 5.3e-4, d 0.15

(against the raw sensors' 1e-5 m, 1e-3 m/s; the encoder's 50 ms dirty derivative has a
smaller std but 50 ms of lag, the filter's v has none: it is predicted from the model.)

**Assumptions.** The noise is white and Gaussian with the stated std (the encoder's rounding
is white only while the joints move by many counts per sample; at rest it is a constant bias
of up to half a count, which no filter removes). The model's a is the acceleration of the
torque actually delivered except for d; the task-space M, J, bias that produce a are those
of the previous sample (constant over the step). With these the estimate is unbiased for a
constant d and its error has the stated covariance (:meth:`std`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
import scipy.linalg as sl
import scipy.optimize as so

from clfadapt.errors import ConfigurationError

__all__ = ["KALMAN_SETTLE", "KalmanGain", "TaskSpaceKalman", "bandwidth_q", "steady_gain",
           "step_response"]

KALMAN_SETTLE: float = 0.025
"""[s] the estimate of d reaches 90 % of a step in d within this time: the rule that sets q
(module docstring)."""


class KalmanGain(NamedTuple):
    """The steady state of the per-axis filter.

    Attributes:
        K: the gain  # (3, m), m = 2 (p, v measured) or 1 (p only)
        P_prior: the prior covariance (DARE solution)  # (3, 3)
        P_post: the posterior covariance (I - K H) P_prior  # (3, 3)
        A: the error dynamics e+ = A e + ..., A = (I - K H) F  # (3, 3)
    """

    K: np.ndarray
    P_prior: np.ndarray
    P_post: np.ndarray
    A: np.ndarray


def _matrices(dt: float, noise: tuple[float, float], velocity_measured: bool, q: float,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    F = np.array([[1.0, dt, dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    sp, sv = noise
    if velocity_measured:
        H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        R = np.diag([sp * sp, sv * sv])
    else:
        H = np.array([[1.0, 0.0, 0.0]])
        R = np.array([[sp * sp]])
    Q = np.diag([0.0, 0.0, q * dt])
    return F, H, Q, R


def steady_gain(dt: float, noise: tuple[float, float], velocity_measured: bool,
                q: float) -> KalmanGain:
    """The steady-state gain and covariances for step dt [s], sensor noise (sigma_p [m],
    sigma_v [m/s]) and process noise intensity q [m^2/s^5] (module docstring); a pure
    function of its numbers, solved once for the last 64 of them (a sweep's cases share
    them: 3 ms of the DARE each) and handed out as copies."""
    g = _steady_gain(float(dt), (float(noise[0]), float(noise[1])), bool(velocity_measured),
                     float(q))
    return KalmanGain(*(a.copy() for a in g))


@functools.lru_cache(maxsize=64)
def _steady_gain(dt: float, noise: tuple[float, float], velocity_measured: bool,
                 q: float) -> KalmanGain:
    F, H, Q, R = _matrices(dt, noise, velocity_measured, q)
    P = sl.solve_discrete_are(F.T, H.T, Q, R)
    P = 0.5 * (P + P.T)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    IKH = np.eye(3) - K @ H
    Pp = IKH @ P
    return KalmanGain(K, P, 0.5 * (Pp + Pp.T), IKH @ F)


def _doubling_gain(dt: float, noise: tuple[float, float], velocity_measured: bool,
                   q: float) -> np.ndarray:
    """The error dynamics A = (I - K H) F of the steady state by the structured doubling
    algorithm (quadratic convergence, a few 3 x 3 products per iteration: ~100 times
    faster than the Schur-based DARE solver, for the root finder of :func:`bandwidth_q`;
    agrees with it to ~1e-9 relative)."""
    F, H, Q, R = _matrices(dt, noise, velocity_measured, q)
    eye = np.eye(3)
    Ak, G, X = F.T.copy(), H.T @ np.linalg.solve(R, H), Q.copy()
    for _ in range(100):
        W = np.linalg.inv(eye + G @ X)
        X1 = X + Ak.T @ X @ W @ Ak
        Ak, G = Ak @ W @ Ak, G + Ak @ W @ G @ Ak.T
        done = np.max(np.abs(X1 - X)) <= 1e-14 * np.max(np.abs(X1))
        X = X1
        if done:
            break
    K = X @ H.T @ np.linalg.inv(H @ X @ H.T + R)
    return (eye - K @ H) @ F


def step_response(A: np.ndarray, n: int) -> np.ndarray:
    """The estimate of d after a unit step in the true d (exact model, no noise), samples
    1..n after the step  # (n,): 1 - e_d with the error e+ = A e, e_0 = (0, 0, 1)."""
    e = np.array([0.0, 0.0, 1.0])
    out = np.empty(n)
    for i in range(n):
        e = A @ e
        out[i] = 1.0 - e[2]
    return out


def _settle_time(A: np.ndarray, dt: float, horizon: int) -> float:
    """First time [s] the step response reaches 0.9, interpolated between samples (the
    horizon's end when it does not: a continuous function of q for the root finder)."""
    s = step_response(A, horizon)
    above = np.nonzero(s >= 0.9)[0]
    if above.size == 0:
        return dt * horizon
    i = int(above[0])
    lo = 0.0 if i == 0 else s[i - 1]
    return dt * (i + (0.9 - lo) / (s[i] - lo))


@functools.lru_cache(maxsize=64)
def bandwidth_q(dt: float, noise: tuple[float, float], velocity_measured: bool,
                settle: float = KALMAN_SETTLE) -> float:
    """The q [m^2/s^5] whose d estimate reaches 90 % of a step in exactly ``settle`` [s]
    (the rule of the module docstring: any smaller q is slower), by Brent's method on
    log10 q; ConfigurationError when no q in [1e-8, 1e12] reaches it."""
    horizon = math.ceil(4.0 * settle / dt) + 2

    def late(logq: float) -> float:
        A = _doubling_gain(dt, noise, velocity_measured, 10.0 ** logq)
        return _settle_time(A, dt, horizon) - settle

    lo, hi = -8.0, 12.0
    if late(hi) > 0.0 or late(lo) < 0.0:
        raise ConfigurationError(f"no process noise makes the disturbance estimate settle in "
                                 f"{settle} s at dt = {dt} s")
    return 10.0 ** float(so.brentq(late, lo, hi, xtol=1e-6))


class TaskSpaceKalman:
    """The filter of the module docstring, on Python floats.

    Args:
        dt: the sample time [s] (the loop's physics step).
        noise: the sensor's stated (sigma_p [m], sigma_v [m/s]) per axis
            (``sensor.noise_level()``); sigma_p > 0, and sigma_v > 0 when measured.
        velocity_measured: True for a sensor that measures X2 independently of X1
            (GaussianNoise); False for encoders (position only).
        q: process noise intensity [m^2/s^5]; None = the bandwidth rule (:func:`bandwidth_q`).
    """

    def __init__(self, dt: float, noise: tuple[float, float], *, velocity_measured: bool,
                 q: float | None = None) -> None:
        dt = float(dt)
        sp, sv = (float(v) for v in noise)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigurationError(f"the Kalman filter needs dt > 0, got {dt}")
        if not (math.isfinite(sp) and sp > 0.0
                and (not velocity_measured or (math.isfinite(sv) and sv > 0.0))):
            raise ConfigurationError(
                f"the Kalman filter needs the sensor's stated noise > 0 (got sigma_p = {sp:g} m, "
                f"sigma_v = {sv:g} m/s); with exact measurements run without an estimator")
        if q is not None and not (math.isfinite(q) and q > 0.0):
            raise ConfigurationError(f"the Kalman filter's q must be > 0, got {q}")
        self.dt, self.noise, self.velocity_measured = dt, (sp, sv), bool(velocity_measured)
        self._rule = q is None
        self.q = bandwidth_q(dt, (sp, sv), self.velocity_measured) if q is None else float(q)
        self.gain = steady_gain(dt, (sp, sv), self.velocity_measured, self.q)
        K = self.gain.K.tolist()
        if self.velocity_measured:
            (self._k00, self._k01), (self._k10, self._k11), (self._k20, self._k21) = K
        else:
            (self._k00,), (self._k10,), (self._k20,) = K
            self._k01 = self._k11 = self._k21 = 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the state: the next :meth:`step` initialises from its measurement."""
        self._started = False
        self._px = self._py = self._vx = self._vy = self._dx = self._dy = 0.0

    def step(self, z1x: float, z1y: float, z2x: float, z2y: float, ax: float, ay: float,
             ) -> tuple[float, float, float, float]:
        """One sample: predict with the model's acceleration (ax, ay) [m/s^2] over the step
        that ended here (ignored at the first call), correct with the measurement z1 [m]
        (and z2 [m/s] when measured; ignored otherwise). Returns the estimate
        (X1x, X1y, X2x, X2y) at this sample. The first call initialises p = z1,
        v = z2 (or 0 for encoders: the runs start at rest), d = 0."""
        if not self._started:
            self._started = True
            self._px, self._py = z1x, z1y
            if self.velocity_measured:
                self._vx, self._vy = z2x, z2y
            else:
                self._vx = self._vy = 0.0
            self._dx = self._dy = 0.0
            return self._px, self._py, self._vx, self._vy
        dt = self.dt
        k00, k10, k20 = self._k00, self._k10, self._k20
        dx, dy = self._dx, self._dy
        vx = self._vx + dt * (ax + dx)
        vy = self._vy + dt * (ay + dy)
        px = self._px + dt * vx
        py = self._py + dt * vy
        ex = z1x - px
        ey = z1y - py
        if self.velocity_measured:
            k01, k11, k21 = self._k01, self._k11, self._k21
            fx = z2x - vx
            fy = z2y - vy
            px += k00 * ex + k01 * fx
            py += k00 * ey + k01 * fy
            vx += k10 * ex + k11 * fx
            vy += k10 * ey + k11 * fy
            dx += k20 * ex + k21 * fx
            dy += k20 * ey + k21 * fy
        else:
            px += k00 * ex
            py += k00 * ey
            vx += k10 * ex
            vy += k10 * ey
            dx += k20 * ex
            dy += k20 * ey
        self._px, self._py, self._vx, self._vy, self._dx, self._dy = px, py, vx, vy, dx, dy
        return px, py, vx, vy

    def disturbance(self) -> tuple[float, float]:
        """The estimate of d per axis [m/s^2]."""
        return self._dx, self._dy

    def std(self) -> tuple[float, float, float]:
        """Steady-state posterior std of p [m], v [m/s], d [m/s^2] per axis."""
        s = np.sqrt(np.diag(self.gain.P_post))
        return float(s[0]), float(s[1]), float(s[2])

    def std_under(self, noise: tuple[float, float]) -> tuple[float, float, float]:
        """Steady-state std of the estimate's error per axis (p [m], v [m/s], d [m/s^2]) when
        the sensor's noise is ``noise`` (sigma_p, sigma_v) and not necessarily the one the
        filter weighs: with this gain K the error obeys e+ = A e + (I - K H) w - K n, so its
        covariance solves P = A P A^T + (I - K H) Q (I - K H)^T + K R K^T. For the filter's
        own noise that is :meth:`std`'s P_post (the Joseph form of the optimal gain)."""
        F, H, Q, R = _matrices(self.dt, noise, self.velocity_measured, self.q)
        K = self.gain.K
        IKH = np.eye(3) - K @ H
        P = sl.solve_discrete_lyapunov(IKH @ F, IKH @ Q @ IKH.T + K @ R @ K.T)
        s = np.sqrt(np.diag(0.5 * (P + P.T)))
        return float(s[0]), float(s[1]), float(s[2])

    def noise_cov(self) -> np.ndarray:
        """Covariance of the part of the estimate that the *measurement* noise makes  # (3, 3)

        The error obeys e+ = A e + (I - K H) G w - K n+; its part driven by n alone has
        S = A S A^T + K R K^T (a discrete Lyapunov equation). S <= P_post: the posterior
        also carries the random walk's share, which for a bounded true d is not noise.
        """
        _, _, _, R = _matrices(self.dt, self.noise, self.velocity_measured, self.q)
        K = self.gain.K
        S = sl.solve_discrete_lyapunov(self.gain.A, K @ R @ K.T)
        return 0.5 * (S + S.T)

    def noise_autocov(self, lag: int) -> np.ndarray:
        """Cov(e_{n+lag}, e_n) of the measurement-noise part  # (3, 3): A^lag S."""
        return np.linalg.matrix_power(self.gain.A, int(lag)) @ self.noise_cov()

    def disturbance_l1(self, horizon: int | None = None) -> float:
        """The l1 norm of the impulse response from the true d to its estimate (exact model,
        no noise): how much a bounded d can grow in the estimate (>= 1, its step response
        ends at 1; the overshoot adds the rest)."""
        n = int(horizon or math.ceil(40.0 * KALMAN_SETTLE / self.dt))
        s = step_response(self.gain.A, n)
        h = np.diff(np.concatenate(([0.0], s)))
        return float(np.sum(np.abs(h)))

    def settle_time(self) -> float:
        """[s] when the estimate of d first reaches 90 % of a step in d (exact model, no
        noise; KALMAN_SETTLE under the bandwidth rule)."""
        return _settle_time(self.gain.A, self.dt, math.ceil(40.0 * KALMAN_SETTLE / self.dt))

    def describe(self) -> str:
        sp, sv = self.noise
        what = (f"p, v measured (sigma_p {sp:.3g} m, sigma_v {sv:.3g} m/s)"
                if self.velocity_measured else f"p measured (sigma_p {sp:.3g} m)")
        s = self.std()
        rule = f" (d settles in {1e3 * KALMAN_SETTLE:g} ms)" if self._rule else ""
        return (f"kalman: steady-state gain, {what}, q {self.q:.3g} m^2/s^5{rule}; posterior "
                f"std p {s[0]:.2g} m, v {s[1]:.2g} m/s, d {s[2]:.2g} m/s^2")
