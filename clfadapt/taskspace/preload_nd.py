"""The detector's probe on a redundant arm (``--model ... --detect-probe AMP[,FREQ]``): the
square wave of :mod:`clfadapt.taskspace.preload` along the null space of the arm's task
force, for any robot with more motors than task axes (k > m).

**The null space.** On an arm read from MJCF (:mod:`clfadapt.robots.mjcf`) the law's command
is the normalised u (k,) (u_j in units of actuator j's range r_j), and its task force is
J_u^T D u [N], J_u = B Jbar r (k, m), Jbar = Minv_c Jx^T Lambda the dynamically consistent
inverse, D the believed effectiveness. So J_u^T D du = Lambda Jx Minv_c B^T (r D du): a
command du with J_u^T D du = 0 gives no task acceleration, Jx qdd = 0 (the null space of the
task's dynamic projection, J Minv tau = 0). For k healthy motors and rank(D J_u) = m it has
k - m dimensions: 4 on a 7-dof arm with a 3-D task (5 on the planar 2-D task).

**What it moves.** Unlike the planar manipulator's closed chains, where the null space is an
internal preload that moves nothing at all, a serial arm's null space moves its joints: the
probe drives the self-motion (the null-space posture, the elbow's swivel on arm7), not the
end effector. To first order it changes no task acceleration; the task moves only through
what the self-motion changes in J and Jdot qd (second order, and the law holds it as any
other unmodelled force). The loop's null-space posture PD (``--posture``) pulls the joints
back toward the start pose meanwhile.

**The direction.** One unit vector n of null((D J_u)^T) on the healthy motors (n_j = 0 where
d_j = 0): the projection n = Z Z^T s / |Z Z^T s| of a fixed sign pattern s (k,) in {+-1}^k
(Z an orthonormal basis from the QR factorisation of D J_u). The pattern is chosen when the
healthy set changes: of the 2^(k-1) patterns (s_0 = +1; the first 2^12 where k > 13), the
one whose projection gives the smallest entry on a healthy motor the largest share, so that
every motor carries some of the probe. Between changes it stays, so n(t) follows the arm's
J_u continuously.

**What it buys the detector** (:mod:`clfadapt.taskspace.fault_detect_nd`). A motor j that
stops delivering loses n_j p(t) of its command, a joint torque -n_j p(t) h_j along its own
direction, whatever the law asks of it; a square wave makes that loss a step of 2 n_j a at
every switch, which the change test sees at once. The model's joint acceleration (the
detector's prediction) includes the probe exactly, so a healthy switch leaves no residual
with an exact model.

**The headroom and the stop.** As on the planar manipulator (:func:`~clfadapt.taskspace.
preload.clamp`), the level takes only the headroom the limited actuators leave,
|u_j + p n_j| <= share (1 - 1e-9), so it never makes the limit scale a command; it is 0 where
the command itself is beyond it. It is off where the healthy motors leave no null space
(k_healthy <= rank(D J_u)).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from clfadapt.taskspace.preload import clamp, square

__all__ = ["ArmProbe", "choose_signs", "null_vector_nd", "probe_refusal"]

_SIGN_CAP = 12  # the sign patterns tried: 2^min(k - 1, 12)


def probe_refusal(fault_mode: str, mass_error: bool, k: int, m: int, amp: float,
                  share: float) -> str | None:
    """Why an arm run cannot take the probe of amplitude ``amp`` (a share of each actuator's
    range), or None: ``fault_mode`` the run's, ``mass_error`` whether the controller's model
    has a mass error or the plant a payload, ``k`` motors for ``m`` task axes, ``share`` the
    torque share (1 without a limit). The one wording of the arm loop and the command line."""
    if fault_mode != "detect":
        return "--detect-probe needs --fault-mode detect: the probe is the detector's test signal"
    if mass_error:
        return ("--detect-probe with --model-error or --payload on an arm: the probe accelerates "
                "the arm's self-motion, so a mass the model has wrong (a relative error e leaks "
                "up to e / (1 - e) of the probe's torque; an unmodelled payload's inertia) "
                "enters the joint residual at every switch, a step of the same form as a lost "
                "motor's that the change test cannot tell apart (the planar manipulator's "
                "preload accelerates nothing)")
    if k <= m:
        return (f"--detect-probe needs more motors than task axes: with {k} motors for {m} "
                "axes the task force J_u^T u leaves no null space to put the probe in")
    if not amp < share:
        return (f"--detect-probe: on an arm AMP is a share of each actuator's range and must "
                f"be below the torque share {share:g} (the probe takes only the headroom the "
                f"law leaves), got {amp:g}")
    return None


def _basis(J: np.ndarray, eff: np.ndarray) -> np.ndarray | None:
    """An orthonormal basis Z (k_h, k_h - rank) of null((D J)^T) on the healthy motors
    (rows of ``J`` (k, m) with eff != 0), or None where it is empty."""
    h = eff != 0.0
    DJ = (eff[:, None] * J)[h]
    if DJ.shape[0] == 0:
        return None
    rank = int(np.linalg.matrix_rank(DJ))
    if DJ.shape[0] <= rank:
        return None
    q, _ = np.linalg.qr(DJ, mode="complete")
    return q[:, rank:]


def null_vector_nd(J: np.ndarray, eff: np.ndarray, signs: np.ndarray) -> np.ndarray | None:
    """The unit n (k,) of null((D J)^T) nearest the sign pattern ``signs`` (k,): Z Z^T s
    normalised on the healthy motors, 0 on the others; None where there is no null space or
    the pattern projects to nothing."""
    Z = _basis(J, eff)
    if Z is None:
        return None
    h = eff != 0.0
    v = Z @ (Z.T @ signs[h])
    s = float(np.linalg.norm(v))
    if not s > 1e-12 * math.sqrt(v.size):
        return None
    out = np.zeros(J.shape[0])
    out[h] = v / s
    return out


def choose_signs(J: np.ndarray, eff: np.ndarray) -> np.ndarray:
    """The sign pattern (k,) whose projection onto null((D J)^T) gives the smallest healthy
    entry the largest share (module docstring, "The direction"); all +1 where there is no
    null space."""
    k = J.shape[0]
    h = eff != 0.0
    best, best_min = np.ones(k), -1.0
    Z = _basis(J, eff)
    if Z is None:
        return best
    P = Z @ Z.T
    free = min(max(k - 1, 0), _SIGN_CAP)
    for tail in itertools.product((1.0, -1.0), repeat=free):
        s = np.ones(k)
        s[1:1 + free] = tail
        v = P @ s[h]
        nv = float(np.linalg.norm(v))
        if not nv > 0.0:
            continue
        lo = float(np.min(np.abs(v))) / nv
        if lo > best_min:
            best, best_min = s, lo
    return best


class ArmProbe:
    """The probe of one run (module docstring).

    Args:
        amp: the amplitude a, a share of each actuator's range (the normalised command's
            units) [-]; in (0, 1).
        freq: the square wave's frequency [Hz].
        dt: the control period [s].
    """

    def __init__(self, amp: float, freq: float, dt: float) -> None:
        self.amp, self.freq, self.dt = float(amp), float(freq), float(dt)
        self.level = 0.0  # the last level applied [-] (0: off)
        self._signs: np.ndarray | None = None
        self._healthy: tuple[bool, ...] | None = None

    def apply(self, n: int, u: np.ndarray, J: np.ndarray, eff: np.ndarray, lim: np.ndarray,
              share: float) -> np.ndarray:
        """The command u (k,) at sample n plus the level along the null vector of J^T D
        (J (k, m) the law's J_u, eff (k,) the believed effectiveness), within the headroom
        of the limited actuators ``lim`` (k,) bool, |u_j| <= ``share``; u itself where the
        probe is off (``level`` 0)."""
        healthy = tuple(bool(e != 0.0) for e in eff)
        if healthy != self._healthy:  # the healthy set changed: a new pattern
            self._healthy = healthy
            self._signs = choose_signs(J, eff)
        assert self._signs is not None
        nv = null_vector_nd(J, eff, self._signs)
        if nv is None:
            self.level = 0.0
            return u
        p = square(n, self.dt, self.amp, self.freq)
        if np.any(lim):
            p = clamp(p, u[lim].tolist(), nv[lim].tolist(), share)
        self.level = p
        if p == 0.0:
            return u
        out: np.ndarray = u + p * nv
        return out

    def summary(self) -> dict[str, Any]:
        """The probe's settings for the run's meta."""
        return {"amp": self.amp, "freq": self.freq}
