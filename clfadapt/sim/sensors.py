"""Sensor stages: what the controller sees instead of the true (X1, X2).

Two models of a real robot's sensing, both :class:`~clfadapt.sim.stages.Sensor` stages of
:func:`clfadapt.sim.engine_loop.simulate_engine` (the true state stays in the log as ``x``;
what the controller saw is logged as ``x_meas``):

- :class:`GaussianNoise` (``--noise P,V``): X1_meas = X1 + n1, X2_meas = X2 + n2 with
  n1 ~ N(0, P^2 I2) [m] and n2 ~ N(0, V^2 I2) [m/s], white: independent per sample and per
  axis, and independent of the state. Seeded, so a run is reproducible.
- :class:`EncoderSensor` (``--encoder CPR``): the three active joints are read by encoders
  of CPR counts per revolution (the angle is rounded to the nearest count); the EE position
  is the least-squares forward kinematics of the quantized angles (three chains for two
  coordinates, :func:`clfadapt.robots.planar_pm.planar_pm_fk`), the velocity a filtered
  backward difference of that position (below).

Each sensor states its noise level (:meth:`noise_level`, per-sample std of X1 and X2 per axis),
which is what the dead-zone rule of :mod:`clfadapt.taskspace.guard` is set from.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.sim.stages import Sensor, State4

__all__ = ["EncoderSensor", "GaussianNoise", "NoiseLevel"]

NoiseLevel = tuple[float, float]
"""(sigma_p [m], sigma_v [m/s]): per-sample std of each component of X1 and of X2."""


class GaussianNoise(Sensor):
    """White Gaussian noise on what the controller sees.

    Args:
        p_std: std of the noise on each component of X1 [m], >= 0.
        v_std: std of the noise on each component of X2 [m/s], >= 0.
        seed: seed of the noise stream (``numpy.random.default_rng``); sample i of a run gets
            row i of the stream, so the same seed gives the same noise.
        block: normals drawn at a time (a numpy call per sample costs more than the loop step).
    """

    def __init__(self, p_std: float, v_std: float, seed: int = 0, block: int = 4096) -> None:
        p, v = float(p_std), float(v_std)
        if not (math.isfinite(p) and math.isfinite(v) and p >= 0.0 and v >= 0.0):
            raise ConfigurationError(f"noise std must be finite and >= 0, got P={p_std}, V={v_std}")
        self.p_std, self.v_std, self.seed = p, v, int(seed)
        self._rng = np.random.default_rng(self.seed)
        self._block = int(block)
        self._rows: list[list[float]] = []
        self._next = 0
        self._left: np.ndarray | None = None  # the rest of a block :meth:`take` began

    def noise_level(self) -> NoiseLevel:
        return self.p_std, self.v_std

    def _draw(self) -> np.ndarray:
        """The stream's next block of rows (block, 4) [m, m, m/s, m/s]."""
        z = self._rng.standard_normal((self._block, 4))
        z[:, :2] *= self.p_std
        z[:, 2:] *= self.v_std
        return z

    def _refill(self) -> None:
        z = self._draw() if self._left is None else self._left
        self._left = None
        self._rows = z.tolist()
        self._next = 0

    def take(self, n: int) -> np.ndarray:
        """The noise rows (n, 4) [m, m, m/s, m/s] of the next n samples, as an array: the
        rows n calls of :meth:`measure` would add, in order, and the stream left where they
        would leave it (the compiled step reads them; no list of each block is made)."""
        parts: list[np.ndarray] = []
        if self._next < len(self._rows):  # the rest of a block measure began
            k = min(n, len(self._rows) - self._next)
            parts.append(np.array(self._rows[self._next:self._next + k], dtype=np.float64))
            self._next += k
            n -= k
        if n > 0:
            self._rows, self._next = [], 0
        while n > 0:
            z = self._draw() if self._left is None else self._left
            k = min(n, z.shape[0])
            parts.append(z[:k])
            self._left = z[k:] if k < z.shape[0] else None
            n -= k
        return np.concatenate(parts) if parts else np.zeros((0, 4))

    def measure(self, t: float, x1x: float, x1y: float, x2x: float, x2y: float) -> State4:
        if self._next >= len(self._rows):
            self._refill()
        n0, n1, n2, n3 = self._rows[self._next]
        self._next += 1
        return x1x + n0, x1y + n1, x2x + n2, x2y + n3


class EncoderSensor(Sensor):
    """Quantized joint encoders, least-squares forward kinematics and a filtered difference.

    Per sample, at sim time t:

    1. q_i = round(qpos_i / dq) dq - o_i on each active joint: the joint reading rounded to a
       count, dq = 2 pi / CPR [rad], then turned into the world angle of the proximal link
       (o_i: :meth:`~clfadapt.robots.planar_pm.ManipulatorView.active_angle_offsets`). A
       perfect encoder otherwise: no offset error, no missed counts.
    2. p = argmin_C sum_i (|C - B_i(q_i)| - l2_i)^2, with B_i the elbow the quantized angle
       puts at A_i + l1_i (cos q_i, sin q_i): Gauss-Newton from the previous estimate
       (:func:`~clfadapt.robots.planar_pm.planar_pm_fk`). X1_meas = p - target.
    3. X2_meas: the backward difference of p through a first-order low-pass (the "dirty
       derivative" s / (tau s + 1), backward Euler):
       v_k = v_{k-1} + h / (tau + h) ((p_k - p_{k-1}) / h - v_{k-1}), h = t_k - t_{k-1};
       v_0 = 0 (the runs start at rest). tau = 0 gives the raw difference.

    The reading also says where the arm cannot be: :meth:`at_target_cell` is True while the
    counts are the target's own, the target then lying in the cell the arm is known to be in
    (within :meth:`target_cell_radius` of it; the law drops its friction cover there,
    :mod:`clfadapt.taskspace.quantized`).

    Noise level (:meth:`noise_level`), modelling the rounding error as uniform and white
    (true while the joints move by many counts per sample; at rest it is a constant bias of
    up to dq / 2 per joint instead): sigma_q = dq / sqrt(12) per joint,
    sigma_p = sigma_q sqrt(lambda_max((J^T J)^-1)) at the home pose (the least-squares map of
    joint errors to the EE), and sigma_v = sigma_p sqrt(2 / (1 + alpha)) / (tau + h) with
    alpha = tau / (tau + h): the std of the filter's output for white position noise
    (sum of its squared impulse response, ``2 / (1 + alpha)``).

    Args:
        view: the manipulator's view (:class:`~clfadapt.robots.planar_pm.ManipulatorView`):
            its geometry, target and the live joint positions of its ``data``.
        cpr: counts per revolution, an integer >= 4.
        tau: time constant of the velocity filter [s], >= 0 (default 50 ms: the best of
            0, 2, 20 and 50 ms in the README's measurements; the loop's bandwidth, about
            0.5 rad/s, hardly sees its lag, while the one-count velocity spikes it smooths
            shake the friction robust term).
        dt: the sample time [s] the noise level is stated for (the run's dt).
    """

    def __init__(self, view: Any, cpr: int, tau: float = 0.05, dt: float = 1e-3) -> None:
        from clfadapt.robots.planar_pm import ManipulatorView

        if not isinstance(view, ManipulatorView):
            raise ConfigurationError(
                "an encoder sensor needs revolute active joints: plant 'manipulator' only")
        if type(cpr) is not int or cpr < 4:
            raise ConfigurationError(f"encoder counts per revolution must be an integer >= 4, "
                                     f"got {cpr!r}")
        if not (math.isfinite(tau) and tau >= 0.0):
            raise ConfigurationError(f"encoder velocity filter tau must be >= 0 s, got {tau}")
        self.view, self.cpr, self.tau, self.dt = view, cpr, float(tau), float(dt)
        self.dq = 2.0 * math.pi / cpr
        m = view.model
        self._qadr = [int(m.jnt_qposadr[m.joint(f"active_{i}").id]) for i in (1, 2, 3)]
        self._off = [float(v) for v in view.active_angle_offsets()]
        self._geom = ([tuple(map(float, b)) for b in view.bases],
                      [float(v) for v in view.l1], [float(v) for v in view.l2])
        self._target = tuple(float(v) for v in view.target)
        home = view.home_position()
        self._home = (float(home[0]), float(home[1]))
        qa, _ = view.inverse_kinematics(np.array(self._target))  # the target's joints [rad]
        self._qt = [float(v) for v in qa]
        self._nt = [round(v / self.dq) for v in self._qt]  # ... and their counts
        self._in_cell = False
        self.reset()

    def at_target_cell(self) -> bool:
        """True while the last reading is the target's own counts: the target lies in the
        cell the arm is known to be in (:mod:`clfadapt.taskspace.quantized`, part 2)."""
        return self._in_cell

    def _jacobian_at(self, pos: tuple[float, float]) -> np.ndarray:
        """J (3, 2) [rad/m] of the active joints at the EE position ``pos``, qdot = J xdot."""
        from clfadapt.robots.planar_pm import planar_pm_ik

        bases, l1, l2 = (np.array(g) for g in self._geom)
        th, ph = planar_pm_ik(np.array(pos), bases, l1, l2, self.view.branch)
        u = np.column_stack((np.cos(th + ph), np.sin(th + ph)))
        return u / (l1 * np.sin(ph))[:, None]

    def target_cell_radius(self) -> float:
        """R_cell [m]: how far from the target the arm can be while the reading is the
        target's counts (:func:`~clfadapt.taskspace.quantized.cell_radius`, first order)."""
        from clfadapt.taskspace.quantized import cell_radius

        frac = np.array(self._qt) / self.dq - np.array(self._nt)
        return cell_radius(self._jacobian_at(self._target), frac, self.dq)

    def reset(self) -> None:
        """Forget the previous sample (the filter state and the warm start)."""
        self._p: tuple[float, float] | None = None
        self._t = 0.0
        self._v = (0.0, 0.0)

    def noise_level(self) -> NoiseLevel:
        J = self._jacobian_at(self._home)  # qdot_active = J xdot at home
        sq = self.dq / math.sqrt(12.0)
        sp = sq * math.sqrt(float(np.max(np.linalg.eigvalsh(np.linalg.inv(J.T @ J)))))
        h = self.dt
        alpha = self.tau / (self.tau + h)
        return sp, sp * math.sqrt(2.0 / (1.0 + alpha)) / (self.tau + h)

    def position(self) -> tuple[float, float]:
        """The EE position [m] (absolute) from the quantized joints, warm-started."""
        from clfadapt.robots.planar_pm import planar_pm_fk

        qp = self.view.data.qpos.tolist()
        dq = self.dq
        self._in_cell = [round(qp[a] / dq) for a in self._qadr] == self._nt
        q = [round(qp[a] / dq) * dq - o for a, o in zip(self._qadr, self._off, strict=True)]
        bases, l1, l2 = self._geom
        guess = self._home if self._p is None else self._p
        return planar_pm_fk(q, bases, l1, l2, guess)

    def measure(self, t: float, x1x: float, x1y: float, x2x: float, x2y: float) -> State4:
        px, py = self.position()
        prev = self._p
        if prev is None or t <= self._t:
            vx, vy = 0.0, 0.0
        else:
            h = t - self._t
            k = h / (self.tau + h)
            vx, vy = self._v
            vx += k * ((px - prev[0]) / h - vx)
            vy += k * ((py - prev[1]) / h - vy)
        self._p, self._t, self._v = (px, py), t, (vx, vy)
        tx, ty = self._target
        return px - tx, py - ty, vx, vy
