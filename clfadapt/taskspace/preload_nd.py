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

**The leak of a model error** (``--model-error e``; :class:`ProbeLeak`). The probe changes no
task acceleration in the controller's model only. The controller's model scales each body's
mass and rotational inertia by f_b in [1 - e, 1 + e] (``arm_loop._controller_model``), and
M_q is linear in each body's spatial inertia about its centre of mass, which that scales by
f_b; what the scaling leaves (the armature, an implicit damping) is the same in both and
>= 0. So (1 - e) M <= M_hat <= (1 + e) M in the Loewner order, and so for the constrained
mechanism's reduced inertia Nc^T M Nc. With S = R_hat^-1/2 R R_hat^-1/2 (R = Nc^T M Nc)
between 1 / (1 + e) and 1 / (1 - e), S^-1 - I lies in [-e, e], and with Q = Minv_hat^1/2 the
symmetric square root of the model's (constrained) inverse inertia Minv_c:

    Minv - Minv_hat = Q E Q,   E symmetric, |E|_2 <= e          (f(e) = e)

(tight: E = +-e I where every body of the model is 1 +- e times the plant's and there is no
armature). The probe's command u_p, its joint torque tau_p = B^T D u_p
(n in null((D J_u)^T) means Jx Minv_hat tau_p = 0), therefore gives in the plant

- the **task acceleration** Jx Minv tau_p = Jx (Minv - Minv_hat) tau_p, with
  |Jx Minv tau_p| <= e |Jx Q|_2 |Q tau_p| (<= e |Jx Minv_hat^1/2|_2 |Minv_hat|_2^1/2 |tau_p|;
  the probe moves the end effector by this much per switch, and the law holds it);
- a **joint acceleration the detector's model misses**, (Minv - Minv_hat) tau_p, which the
  detector's filter (:class:`~clfadapt.taskspace.estimator_nd.KalmanND`, linear, the same
  gain on every joint) turns into d^ and its residual r = M_qd d^. At a switch, its change
  over a lag of the change test, in the test's units (T = diag(thr), the lag's thresholds):

      dr_leak = T^-1 M_qd [Q E Q Delta f]_dofs,
      |dr_leak| <= rho = e |T^-1 M_qd Q_dofs|_2 |Q Delta f|

  with Delta f the change over the lag of tau_p passed through the detector's filter
  (:class:`ProbeLeak` runs the filter's own gain on the probe's torque: it follows each
  switch over the filter's settling time and fades before the next). E is taken as frozen
  over the lag: it moves with q, a smooth change the test's drift term holds.

**Body by body** (the bound the detector uses: :func:`leak_bound_bodies`; on arm7 within
1.5-1.9x of the worst plant of the error box, all 256 corners f_b = 1 +- e tried, against
3.6-5.5x for the bound above). The plant's inertia is M = M_hat + sum_b delta_b M_hat_b,
M_hat_b = m_b Jp_b^T Jp_b + Jr_b^T R_b I_b R_b^T Jr_b body b's part of the model's M_q (the
armature is in no body's), delta_b = 1 / f_b - 1 in [-e / (1 + e), e / (1 - e)]. Exactly
(no first order), Minv - Minv_hat = -Minv (M - M_hat) Minv_hat = -(Minv_hat + Q E Q) sum_b
delta_b M_hat_b Minv_hat, so with v_b = M_hat_b Minv_hat tau:

    |A (Minv - Minv_hat) tau| <= e / (1 - e) sum_b (|A Minv_hat v_b| + e |A Q|_2 |Q v_b|)

the first term aligned with each body's own direction (no Cauchy-Schwarz over all of E), the
second of order e^2.

The detector (:meth:`~clfadapt.taskspace.fault_detect_nd.ArmDetector.check`, ``allow``) tests
|dr| - rho <= 1: by the triangle inequality a healthy switch passes whenever the rest of dr
passes the unprobed test. A lost motor j is still found where its step 2 a n_j h_j exceeds
that widened threshold: a motor carrying little of the probe next to a large leak bound is
found later or not at all (measured on arm7: docs/own-robot.md).

**A payload under a stated bound** (``--detect-payload KG``: m_bar, the most the arm may
carry; ``--payload`` is the plant's and stays unknown). Without it a payload is refused: an
unknown inertia P >= 0 of any size makes M_hat (M + P)^-1 - I reach -1 along the payload's
directions, a leak as large as the whole switch, never below one motor's share of it. With
it: the plant's payload (``arm_loop._attach_payload``) is a point mass m at the end-effector
point p, added to its body b (mass m_0, centre of mass c_0) with the parallel-axis terms
taken on the principal diagonal (|d|^2 I for each of the two masses, a conservative
rotational inertia: |d|^2 I >= |d|^2 I - d d^T). Its joint-space inertia is then exactly
(pinned in the tests to 1e-15)

    P(m) = m Jp^T Jp + mu(m) (w^T Jr)^T (w^T Jr) = G^T W(m) G,
    G = [Jp; w^T Jr] (4, nv),  W(m) = diag(m, m, m, mu(m)),  mu(m) = m_0 m / (m_0 + m)

with Jp the Jacobian of the point p, Jr body b's rotational Jacobian and w = p - c_0 (world);
the first term is the physical point mass, the second (rank one, the reduced mass mu <= m)
the simulator's conservative extra inertia. W(m) grows with m and with m_0, so every payload
of mass m <= m_bar on a body of mass m_0 <= m_0_bar = m_0_hat / (1 - e) has
0 <= W(m) <= W_bar = W(m_bar) at m_0_bar (:func:`payload_weights`, :func:`payload_rows`).

Exactly (Woodbury; no first order), with M the plant's inertia without the payload:

    M^-1 - (M + P)^-1 = M^-1 G^T C G M^-1,   C = (W^-1 + G M^-1 G^T)^-1 (4, 4)

and C grows with W, and shrinks as G M^-1 G^T grows: with M^-1 >= (1 - e) M_hat^-1 (the model
error's box above), 0 <= C <= K = (W_bar^-1 + (1 - e) G M_hat^-1 G^T)^-1 for every payload
within the bound (:func:`payload_middle_bound`; at e = 0 the exact middle factor of the
heaviest payload; on arm7 the worst corner of the error box reaches 0.998-0.999 of K).
For a PSD C <= K and C = K^1/2 X K^1/2 with 0 <= X <= I. With B = A M^-1 G^T K^1/2 and
c = K^1/2 G M^-1 tau the payload's leak is B X c, and for a unit z (b = B^T z) the largest
z^T B X c = tr(X sym(c b^T)) over 0 <= X <= I is the positive eigenvalue of the rank-two
sym(c b^T), (b.c + |b| |c|) / 2. So, exactly over every such X, then bounding the sup over z:

    |A (M^-1 - (M + P)^-1) tau| <= (|B c| + |B|_2 |c|) / 2

the mean of the heaviest payload's own leak |B c| (X = I: at e = 0 exactly its C = K) and the
Cauchy-Schwarz bound |B|_2 |c| (sqrt(|A D_bar A^T|_2) sqrt(tau^T D_bar tau) at e = 0, D_bar
= M_hat^-1 - (M_hat + P_bar)^-1, every payload's D in [0, D_bar]). It holds for any added
inertia G^T W G with 0 <= W <= W_bar, a rigid payload's coupled rows included. With a model
error besides, M^-1 = M_hat^-1 + Q E Q (|E|_2 <= e) in B and c: B = B_hat + dB with
|dB|_2 <= e |A Q|_2 |Q G^T K^1/2|_2, c = c_hat + dc with |dc| <= the body-by-body bound of
the read-out K^1/2 G, and |B c| <= |B_hat c_hat| + |dB| |c| + |B_hat| |dc|
(:func:`leak_bound_payload`). The plant's whole leak is
A ((M + P)^-1 - M_hat^-1) tau = A (M^-1 - M_hat^-1) tau - A (M^-1 - (M + P)^-1) tau, so the
allowance is the sum of the model error's body-by-body bound and the payload's
(:class:`ProbeLeak`, ``payload_bound``). A point mass exactly at the task point of a 3-D
task leaks nothing with exact masses: Jx Minv_hat tau = 0 makes (M + m Jx^T Jx) Minv_hat tau
= tau; on arm7 the loop's payload leaks through its rotational row alone. Measured on arm7
(``tests/test_arm_probe_payload.py``, 20 random states): the payload's bound is 1.8-2.0x the
heaviest payload's true leak into the residual (0.5 and 1 kg; 2.6-3.0x with the
Cauchy-Schwarz bound alone). A stated bound below the simulated payload's mass is refused
(the allowance would be false).
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from typing import Any

import mujoco
import numpy as np

from clfadapt.taskspace.preload import clamp, square

__all__ = ["ArmProbe", "ProbeLeak", "body_inertias", "choose_signs", "leak_bound",
           "leak_bound_bodies", "leak_bound_payload", "leak_split", "null_vector_nd",
           "payload_middle_bound", "payload_rows", "payload_weights", "probe_refusal"]

_SIGN_CAP = 12  # the sign patterns tried: 2^min(k - 1, 12)


def probe_refusal(fault_mode: str, payload: float, k: int, m: int, amp: float,
                  share: float, payload_bound: float = 0.0) -> str | None:
    """Why an arm run cannot take the probe of amplitude ``amp`` (a share of each actuator's
    range), or None: ``fault_mode`` the run's, ``payload`` the mass [kg] of the plant's payload
    that the controller does not know (0: none), ``k`` motors for ``m`` task axes, ``share``
    the torque share (1 without a limit), ``payload_bound`` the detector's stated bound on the
    payload's mass [kg] (``--detect-payload``; 0: none). The one wording of the arm loop and
    the command line. A model error is taken, and a payload within a stated bound: the
    detector widens its test by the leak's bound (module docstring, "The leak of a model
    error", "A payload under a stated bound"); a payload without a bound, or above it, is
    refused there, with its reason."""
    if fault_mode != "detect":
        return "--detect-probe needs --fault-mode detect: the probe is the detector's test signal"
    if payload > 0.0 and not payload_bound > 0.0:
        return ("--detect-probe with --payload on an arm: the probe accelerates the arm's "
                "self-motion, and a payload the model does not know, of any mass, adds an "
                "inertia P >= 0 with no bound the detector is told, so the plant's "
                "M_hat (M + P)^-1 - I reaches -1: the probe's leak into the joint residual at a "
                "switch can be as large as the whole switch, more than any one motor's share "
                "of it that a lost motor takes away (a model error alone leaks at most e, "
                "its --model-error level); give --detect-payload KG, a bound on the payload's "
                "mass, and the detector widens its test by the leak's bound")
    if payload > payload_bound > 0.0:
        return (f"--detect-payload {payload_bound:g} kg is below the payload's {payload:g} kg "
                "(--payload): the detector's bound on the probe's leak would be false")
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


def leak_split(Minv: np.ndarray) -> np.ndarray:
    """Q = Minv^1/2 (nv, nv), the symmetric square root of the model's (constrained) inverse
    inertia ``Minv`` (nv, nv) [1/(kg m^2)], from its eigen-decomposition (rounding's negative
    eigenvalues, the constrained directions', taken as 0): Q Q = Minv (module docstring, "The
    leak of a model error")."""
    w, V = np.linalg.eigh(0.5 * (Minv + Minv.T))
    out: np.ndarray = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
    return out


def leak_bound(A: np.ndarray, Q: np.ndarray, tau: np.ndarray, eps: float) -> float:
    """The bound e |A Q|_2 |Q tau| on |A (Minv - Minv_hat) tau| for every plant whose masses
    and inertias are within a relative ``eps`` of the model's (module docstring, "The leak of
    a model error"): ``A`` (p, nv) any linear read-out of the joint acceleration (Jx: the task
    acceleration [m/s^2 per rad/s^2]; T^-1 M_qd: the detector's scaled residual), ``Q`` =
    :func:`leak_split` of the model's Minv, ``tau`` (nv,) a joint torque [N m]."""
    s = float(np.linalg.norm(Q @ tau))
    if not s > 0.0:
        return 0.0
    return float(eps) * float(np.linalg.norm(A @ Q, 2)) * s


def body_inertias(model: mujoco.MjModel, data: mujoco.MjData) -> list[np.ndarray]:
    """Each massive body's part M_b (nv, nv) [kg m^2] of the joint-space inertia at ``data``'s
    state (its kinematics computed): m_b Jp_b^T Jp_b + Jr_b^T R_b diag(I_b) R_b^T Jr_b, Jp_b
    at its centre of mass; their sum is M_q less the armature (module docstring, "Body by
    body")."""
    out = []
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for b in range(1, model.nbody):
        mass = float(model.body_mass[b])
        if not mass > 0.0 and not np.any(model.body_inertia[b] > 0.0):
            continue
        mujoco.mj_jacBodyCom(model, data, jp, jr, b)
        R = data.ximat[b].reshape(3, 3)
        out.append(mass * jp.T @ jp + jr.T @ ((R * model.body_inertia[b]) @ R.T) @ jr)
    return out


def leak_bound_bodies(A: np.ndarray, Minv: np.ndarray, Q: np.ndarray,
                      parts: list[np.ndarray], tau: np.ndarray, eps: float) -> float:
    """The body-by-body bound on |A (Minv - Minv_hat) tau| (module docstring, "Body by
    body"): e / (1 - e) sum_b (|A Minv_hat v_b| + e |A Q|_2 |Q v_b|), v_b = M_b Minv_hat tau;
    ``A`` (p, nv) a read-out of the joint acceleration, ``Minv`` (nv, nv) the model's, ``Q``
    its :func:`leak_split`, ``parts`` its :func:`body_inertias`, ``tau`` (nv,) [N m], ``eps``
    the bound e in [0, 1)."""
    w = Minv @ tau
    if not float(np.max(np.abs(w), initial=0.0)) > 0.0:
        return 0.0
    AM, AQ = A @ Minv, float(np.linalg.norm(A @ Q, 2))
    e = float(eps)
    total = 0.0
    for Mb in parts:
        v = Mb @ w
        total += float(np.linalg.norm(AM @ v)) + e * AQ * float(np.linalg.norm(Q @ v))
    return e / (1.0 - e) * total


def payload_rows(model: mujoco.MjModel, data: mujoco.MjData, body: int,
                 point: np.ndarray) -> np.ndarray:
    """G (4, nv) of a payload at ``point`` (3,) [world, model length] on ``body`` at
    ``data``'s state (its kinematics computed): the point's Jacobian Jp (3 rows) and
    w^T Jr (1 row), w = point - the body's centre of mass, Jr its rotational Jacobian
    (module docstring, "A payload under a stated bound")."""
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    pt = np.asarray(point, dtype=float)
    mujoco.mj_jac(model, data, jp, jr, pt, int(body))
    w = pt - data.xipos[int(body)]
    out: np.ndarray = np.vstack((jp, (w @ jr)[None]))
    return out


def payload_weights(m_bar: float, m0: float) -> np.ndarray:
    """W_bar (4,) [kg]: diag(m, m, m, mu), mu = m_0 m / (m_0 + m) the reduced mass, of the
    heaviest payload ``m_bar`` [kg] on a body of mass at most ``m0`` [kg] (module docstring,
    "A payload under a stated bound"); zeros where m_bar is 0."""
    mb, b0 = float(m_bar), float(m0)
    mu = b0 * mb / (b0 + mb) if b0 + mb > 0.0 else 0.0
    return np.array((mb, mb, mb, mu))


def _sym_sqrt(K: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (K + K.T))
    out: np.ndarray = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
    return out


def payload_middle_bound(Minv: np.ndarray, G: np.ndarray, wts: np.ndarray,
                         eps: float) -> np.ndarray:
    """K (r, r) [kg] = (W_bar^-1 + (1 - e) G Minv G^T)^-1 on the r rows of ``G`` (4, nv)
    (:func:`payload_rows`) whose ``wts`` (4,) [kg] (:func:`payload_weights`, W_bar) are
    positive: the Loewner-order bound on the Woodbury middle factor C = (W^-1 + G M^-1
    G^T)^-1 of every payload 0 <= W <= W_bar on every plant whose M^-1 >= (1 - ``eps``)
    ``Minv`` (nv, nv) [1/(kg m^2)], the model's (module docstring, "A payload under a stated
    bound"); at ``eps`` = 0 the heaviest payload's own C. Empty (0, 0) where no weight is
    positive."""
    wv = np.asarray(wts, dtype=float)
    keep = wv > 0.0
    Gk = G[keep]
    e = float(eps)
    out: np.ndarray = np.linalg.inv(np.diag(1.0 / wv[keep])
                                    + (1.0 - e) * (Gk @ Minv @ Gk.T))
    return out


def leak_bound_payload(A: np.ndarray, Minv: np.ndarray, Q: np.ndarray,
                       parts: list[np.ndarray], G: np.ndarray, wts: np.ndarray,
                       tau: np.ndarray, eps: float) -> float:
    """The bound on the payload's part |A (M^-1 - (M + P)^-1) tau| of the leak, for every
    payload G^T W G with 0 <= W <= diag(``wts``) and every plant within ``eps`` of the model
    (module docstring, "A payload under a stated bound"): (|B c| + |B|_2 |c|) / 2 with
    B = A Minv G^T K^1/2, c = K^1/2 G Minv tau, K = (W_bar^-1 + (1 - e) G Minv G^T)^-1
    (:func:`payload_middle_bound`), each widened by the model error where e > 0; ``A``
    (p, nv) a read-out, ``Minv`` (nv, nv) the model's, ``Q`` its :func:`leak_split`,
    ``parts`` its :func:`body_inertias` (used where e > 0), ``G`` (4, nv)
    :func:`payload_rows`, ``wts`` (4,) :func:`payload_weights` [kg], ``tau`` (nv,) [N m],
    ``eps`` the bound e in [0, 1)."""
    keep = np.asarray(wts, dtype=float) > 0.0
    w = Minv @ tau
    if not np.any(keep) or not float(np.max(np.abs(w), initial=0.0)) > 0.0:
        return 0.0
    Gk = G[keep]
    e = float(eps)
    K = payload_middle_bound(Minv, G, wts, e)
    Kh = _sym_sqrt(K)
    KG = Kh @ Gk  # (r, nv)
    B, c = A @ Minv @ KG.T, KG @ w  # (p, r), (r,): the model's
    nB, nc = float(np.linalg.norm(B, 2)), float(np.linalg.norm(c))
    dB = dc = 0.0  # the model error's widening of B and c
    if e > 0.0:
        dB = e * float(np.linalg.norm(A @ Q, 2)) * float(np.linalg.norm(Q @ KG.T, 2))
        dc = leak_bound_bodies(KG, Minv, Q, parts, tau, e)
    own = float(np.linalg.norm(B @ c)) + dB * (nc + dc) + nB * dc  # >= |B c| (X = I)
    return 0.5 * (own + (nB + dB) * (nc + dc))


class ProbeLeak:
    """The detector's allowance rho for the probe's leak under a model error and a payload
    within a stated bound (module docstring, "The leak of a model error", "A payload under a
    stated bound"): the probe's joint torque run through the detector's filter (its own
    steady gain: the filter is linear), its change over each lag, and the bound on what a
    plant within ``eps`` carrying a payload of at most ``payload_bound`` makes of it.

    Args:
        eps: the model error's bound e (the run's ``--model-error``) [-], in [0, 1).
        K: the detector filter's steady gain (3, 1) or (3, 2) (:class:`~clfadapt.taskspace.
            estimator_nd.KalmanND` ``K``; two columns where the velocity is measured).
        dt: the sample time [s].
        nv: the model's dofs.
        depth: samples of history kept (the detector's longest lag + 1).
        payload_bound: the stated bound m_bar on the payload's mass [kg] (0: no payload).
        body_mass: the model's mass m_0_hat [kg] of the payload's body (its reduced mass's
            bound takes m_0_hat / (1 - eps)).
    """

    def __init__(self, eps: float, K: np.ndarray, dt: float, nv: int, depth: int,
                 payload_bound: float = 0.0, body_mass: float = 0.0) -> None:
        self.eps, self.dt = float(eps), float(dt)
        self.payload_bound = float(payload_bound)
        self.wts = payload_weights(self.payload_bound, float(body_mass) / (1.0 - self.eps))
        self.K = np.asarray(K, dtype=float)
        nv = int(nv)
        # the filter's error in p and v against a plant driven by tau alone, and its d^
        self._ep, self._ev, self.f = np.zeros(nv), np.zeros(nv), np.zeros(nv)
        self._tau = np.zeros(nv)  # the probe's joint torque over the coming step [N m]
        self._hist: deque[np.ndarray] = deque((np.zeros(nv) for _ in range(int(depth))),
                                              maxlen=int(depth))

    def push(self, tau: np.ndarray) -> None:
        """The probe's joint torque B^T D (u - u_law) (nv,) [N m] of the command just sent."""
        self._tau = np.array(tau, dtype=float)

    def step(self) -> None:
        """One sample: the filter's d^ (nv,) after the step the last pushed torque drove (as
        the detector's filter steps on the sensed state with the model's acceleration; the
        torque stands in for the acceleration: the leak's matrix is applied afterwards)."""
        dt, K = self.dt, self.K
        ev = self._ev + dt * (self._tau - self.f)
        ep = self._ep + dt * ev
        if K.shape[1] == 2:  # the velocity measured
            self._ep = ep - (K[0, 0] * ep + K[0, 1] * ev)
            self._ev = ev - (K[1, 0] * ep + K[1, 1] * ev)
            self.f = self.f + K[2, 0] * ep + K[2, 1] * ev
        else:
            self._ep = ep - K[0, 0] * ep
            self._ev = ev - K[1, 0] * ep
            self.f = self.f + K[2, 0] * ep
        self._hist.append(self.f.copy())

    def allowance(self, Minv: np.ndarray, Mqd: np.ndarray, dofs: np.ndarray,
                  lags: tuple[int, ...], thrs: tuple[np.ndarray, ...],
                  parts: list[np.ndarray], G: np.ndarray | None = None) -> tuple[float, ...]:
        """rho per lag [thresholds] at this sample: :func:`leak_bound_bodies` (and, with a
        ``payload_bound``, :func:`leak_bound_payload`) of A = T^-1 M_qd (the detector's
        scaled residual) and Delta f, the filtered torque's change over the lag; ``Minv``
        (nv, nv) the model's, ``Mqd`` (n, n) its inertia on the mechanism's ``dofs``,
        ``lags``, ``thrs`` the detector's, ``parts`` the model's :func:`body_inertias`, ``G``
        the payload's :func:`payload_rows` (needed with a ``payload_bound``)."""
        pay = self.payload_bound > 0.0
        if not self.eps > 0.0 and not pay:
            return tuple(0.0 for _ in lags)
        Q = leak_split(Minv)
        A = np.zeros((Mqd.shape[0], Minv.shape[0]))
        A[:, dofs] = Mqd  # r = M_qd qdd_dofs
        out = []
        for lag, th in zip(lags, thrs, strict=True):
            At, df = A / th[:, None], self._hist[-1] - self._hist[-1 - lag]
            rho = leak_bound_bodies(At, Minv, Q, parts, df, self.eps) if self.eps > 0.0 else 0.0
            if pay:
                assert G is not None
                rho += leak_bound_payload(At, Minv, Q, parts, G, self.wts, df, self.eps)
            out.append(rho)
        return tuple(out)
