"""The closed loop on any robot read from MJCF (:mod:`clfadapt.robots.mjcf`), in m task axes.

Each step of the engine (dt = the model's timestep):

1. the sensors (encoders, noise, the encoders' filtered velocity) give the joints (q, qd)
   to the controller's own MjData (its own MjModel: the model error lives there, the payload
   only in the plant's), and the task-space plant (Lambda, J_u, bias, Jbar) is read from it;
   with ``estimator`` a Kalman filter turns the sensed task error into the law's (X1, X2);
2. the law (:class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`, feedforward form) gives the
   normalised command u (k,) and Chat'; a redundant arm's null space is then set
   (:func:`_null_space`: the task force J_u^T D u is unchanged) and the actuators' limit
   |u_j| <= share scales u radially;
3. the plant gets ``ctrl = (r u - f_bias) / gain`` (a dead motor gives nothing, a stuck one
   its last command), the hidden force -C xdot at the end effector, and steps;
4. Chat is integrated (Euler; with ``anti_windup`` held on a sample the limit scaled);
   W = V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) is recorded; with ``adapt_offset`` the law's
   constant task-force estimate b_hat is integrated alike (held with Chat) and W gains
   1/2 btilde^T Gamma_b^-1 btilde, btilde = b_hat - b_true.

**The offset's gain** (``adapt_offset`` = g_b [1/s]). With the first-order feedback below a
constant force error btilde is held by the feedback, J_u^T J_u w = btilde, so b_hat' =
-Gamma_b w gives ``btilde' = -Gamma_b (J_u^T J_u)^-1 btilde``: ``Gamma_b = g_b J_u^T J_u``
(at the start) learns it at the rate g_b, in any units (sigma cancels, as in Gamma's rule);
under the paper's law J_u is the law's own J in force units and ``"auto"`` its omega = 1.
``"auto"`` takes g_b = omega, three times the sliding mode's omega / 3, so the integral of
the offset does not wait for the slow sliding mode (measured in ``docs/own-robot.md``:
robosuite's Sawyer learns its payload's weight too slowly at g_b = 1 < omega / 3 = 0.92),
**within the sampled loop's bound on the law's path** (:func:`offset_rate_bound`,
:func:`offset_path_ratio`), which that quasi-steady rate leaves out:

- *The loop per direction.* Gamma_b is fixed at the start, the plant is not: at an instant
  the feedback gives the task acceleration ``-p G_fb v2`` (G_fb = c I in the acceleration
  metric, Lambda^-1 J_u^T J_u Lambda^-1 at t in the input metric) and the offset's error
  adds ``z = Lambda^-1 btilde`` with ``z' = -Lambda^-1 Gamma_b Lambda^-1 v2``. Along each
  generalised eigenvector of the pair (G_fb, Lambda^-1 Gamma_b Lambda^-1 / g_b), with
  eigenvalue e (1 at the start in either metric), the sliding variable s = X2 + (omega /
  3) X1 and v2 = 6 sigma s give ``X2' = -p k_v s + z``, ``z' = -g_b e k_v s``: the rate
  g_b e. Sampled as the loop runs it (the command of sample n held to n + 1, the engine's
  semi-implicit Euler X1+ = X1 + dt X2+, b_hat+ = b_hat + dt b_hat'), with k = k_v dt, A =
  (omega / 3) dt, Q = g_b e dt and y = dt z::

      X2+ = X2 - k p s + y,   (a X1)+ = a X1 + A X2+,   y+ = y - Q k s
      (z - 1)^3 + k ((1 + A) z - 1) (p (z - 1) + Q) = 0

  whose Jury conditions hold iff ``Q < Q* = p - u_-`` (:func:`offset_rate_bound`: the
  condition |a0^2 - 1| > |a0 a2 - a1| binds; about p - A / k, 0.9 under the omega rule,
  k = 0.5, A = 0.05: 0.9052, g_b e < 452.6 1/s at 2 ms; the continuous loop is stable for
  every g_b). In regulation on a fixed Lambda that is far above omega.
- *What moves e.* Lambda(t): a light wrist on a heavy shoulder (cond(Lambda) 36 on
  robosuite's UR5e) makes a 3 cm circle mostly with the wrist (the dynamically consistent
  allocation moves the light joints; the posture's null-space PD at 5 rad/s does not hold
  them at 0.5 Hz: wrist_1 swings 0.67 rad), Lambda's heavy direction turns, and Gamma_b's
  heavy share (cond(Lambda)^2 of its light one) is seen through Lambda(t)'s light
  direction: e reaches 70 on the UR5e, 20 on the Jaco, 6.0 on the Kinova3, 2.9 on the
  xArm7 (whose 1 N m frictionloss holds the wrist). Dry friction, damping, armature and the
  null space act through Lambda(t) (the law's own, of M_q + dt D) and the path; Sontag's
  p >= 1 wherever a >= 0 (the robust term and the friction cover keep a > 0 on a path),
  so p = 1 is the bound's case; the robust term's relay (p of 3-30 near the path) holds
  larger Q until an oscillation is big enough for p to fall to 1: measured, the UR5e's
  offset swings by 135 N at g_b = 15 (10 s, circle) and holds at 12, its bound being 6.4;
  the Jaco runs away at omega = 75 without a payload (bound 23) and holds at 60 (b_hat
  swung to 124 N with the 0.5 kg payload at 75).
- *The rule.* ``g_b = min(omega, Q* / (dt e_max))``, Q* at the slowest mode's k (kappa_e;
  kappa lambda_min / lambda_max of G in the input metric) and p = 1, e_max the largest e
  on the path the law aims at (:func:`offset_path_ratio`: the engine on the controller's
  model under an ideal law, predicted UR5e 70.6 / Jaco 19.4 / Kinova3 5.97 against 69.7 /
  20.1 / 5.99 along the runs). Where e_max < Q* / (omega dt) (6.0 at 2 ms) it is omega, bit
  for bit (every arm of ``docs/own-robot.md``'s table but robosuite's UR5e 6.39, Jaco 23.2
  and Sawyer 31.5 1/s on the 3 cm circle, 10 s). A given RATE is taken as given.

**The CLF scale rule.** The paper's P in the robot's own units gives a sampled loop whose
gain depends on the units and on dt (on the planar example it happens to fit). Near the
target the law is, to first order, u = -p L_g V with p -> 1 where beta dominates a (the
feedback regime), so the task acceleration is ``xdd = -2 sigma G (P0_21 X1 + P0_22 X2)``,
G = Lambda^-1 J_u^T J_u Lambda^-1 (m, m), for P = sigma P0. Held over a sample dt, the
velocity error obeys ``X2+ = (I - 2 sigma P0_22 dt G) X2 + ...``, which contracts every mode
iff ``2 sigma P0_22 dt lambda_max(G) < 1``; with a margin::

    sigma = kappa / (2 P0_22 dt lambda_max(G)),   kappa = 0.5 (default), G at the start.

**The time scale** omega of P0 = P_omega (:func:`~clfadapt.taskspace.law_nd.paper_P`): its
sliding mode X2 = -omega X1 / 3 relaxes at omega / 3, and the slowest sampled velocity pole
is k_v,min = kappa lambda_min(G) / (dt lambda_max(G)); ``omega = 0.3 k_v,min`` puts the
sliding mode a decade below it (the paper's omega = 1 is a 3 s time constant).

**The feedback's metric** (``feedback_metric``). The rule above contracts the fastest mode
of G at kappa / dt and leaves the slowest at kappa / (dt cond(G)): a light wrist (cond(G)
of several hundred) cannot settle in 20 s. The acceleration metric
(:class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND` ``acceleration_gain``) gives the task
acceleration -p c v2 in every direction: with c = kappa_e / (2 P0_22 sigma dt)
(:func:`acceleration_gain`) every mode steps by 1 - kappa_e p, as if G were c I
(:func:`feedback_G`: the omega rule, Gamma's and Gamma_b's rules and :func:`check_run` take
c I, J_u^T J_u becoming c Lambda^2), and in regulation kappa_e <= kappa keeps the first
command within the motors (:func:`authority_kappa`). Default ``auto``
(:func:`feedback_metric`): the acceleration metric where cond(G) > 16 at the start, the input
metric (every earlier number, bit for bit) elsewhere.

**Units.** Scale every length by s with the masses kept: Lambda [kg] is unchanged, J_u (the
task force of a unit command) scales by s, G by s^2, so sigma scales by 1/s^2 and V = sigma
X^T P0 X (X scales by s) is unchanged; omega depends on a ratio of eigenvalues of G only.
The normalised input u does not see the gears: the same run in metres and millimetres and
with any gear (``tests/test_mjcf.py``).

**The adaptation gain** (scale-free as well): with the same first-order feedback a
parameter error Ctilde obeys ``Ctilde' = -Gamma (J_u^T J_u)^-1 Ctilde u u^T`` (sigma
cancels), so ``Gamma = g (J_u^T J_u) / v^2`` learns at the rate g [1/s] at the speed v:
g = 1 (``gamma_rate``), v the reference's top speed, or in regulation the sliding mode's
speed omega / 3 |X1(0)|.

**The paper's law** (``clf="paper"``). The dedicated planar path's law instead of the
scale-free one: the paper's P (:func:`~clfadapt.taskspace.law_nd.paper_P`, omega = 1, no CLF
scale), the command in the actuators' force units (J = B Jbar, not normalised: the law sees
the plant the paper writes, and Sontag's gain is the paper's), Proposition 1 in regulation
(the known terms in the drift) and the feedforward form on a reference, Gamma as given (else
the rule below). With a robot read with ``friction="model"`` the law compensates the joints'
damping and dry friction with :class:`~clfadapt.taskspace.friction.FrictionModel` (smooth
sign scale ``v_eps``) and covers its mismatch, as the planar path does (under either CLF).
On the planar manipulator, started where the dedicated run starts, this loop follows the
dedicated run to rounding (``tests/test_generic_oracle.py``); on an arm with gravity the
Proposition-1 form only dominates gravity, it does not cancel it (the issue's Panda: 114 mm
at 20 s).

**The composite adaptation** (``composite``, ``--composite [RATE]`` on an arm; Slotine and
Li's, the planar law's "Composite adaptation" in m axes). The Kalman filter predicts the
error's acceleration with the law's model, so ``Lambda d^`` holds Ctilde u and what the
model lacks, which on an arm is first the joints' dry friction ``Jbar^T tau_f`` (the law
covers it in its robust term, it does not model it): on arm7's circle through encoders and
the filter a composite term with ``Lambda d^`` as its error ends with Chat 198 % off C (the
gradient law 146 %). The arm's error removes the friction's nominal force first, at the
sensed joint velocities qd::

    e = Lambda d^ - Jbar^T tau_nom(qd),   tau_nom = -fl tanh(qd / v_eps)  (joint space)
    Chat' = -Gamma w u^T - g_c / (v^2 + |u|^2) e u^T

with v the reference's top speed and g_c [1/s] the rate (``"auto"``: the planar law's
COMPOSITE_RATE): the scale-free form of kappa Gamma, since with e = Ctilde u the term gives
``Ctilde' = -g_c Ctilde u u^T / (v^2 + |u|^2)``, the rate g_c at the speed v whatever
Gamma's units, and never faster than g_c however fast the start's transient (the
normalised gradient: a short run's v, or a transient faster than the path, would otherwise
make the sampled rate dt g_c |u|^2 / v^2 exceed 2). W = V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde)
gains ``-k (Ctilde u)^T Gamma^-1 e``, k = g_c / (v^2 + |u|^2) > 0, which is ``-k |Ctilde
u|^2_(Gamma^-1) <= 0`` where e = Ctilde u and is unsigned by the rest of e (the friction
model's mismatch, the filter's lag, a payload). Measured
(arm7, circle 3 cm at 0.5 Hz, encoders 2^16, 20 s; |Chat - C| / |C| on the excited columns,
x and y: a horizontal path never excites C's z column, 42 % of |C|_F): the gradient law
145 %, g_c = 1 30.2 % (the xy block 19.7 %), g_c = 3 21.1 % (16.0 %); RMS over 10-20 s
0.350 -> 0.292 and 0.286 mm; without dry friction 98.8 % -> 5.2 % and 2.7 %, 0.093 -> 0.019
and 0.018 mm. The issue's 20 % is met on the xy block, not quite on the excited columns:
what is left is the friction model's mismatch (MuJoCo's soft frictionloss against fl tanh,
at the encoders' filtered velocity). Needs the estimator and a reference; not with an
adaptation guard (its map acts inside the law, on the gradient's rate only); the Python
loop.

**What Theorem 1 gives here.** Every stage is the planar law's, so W' <= -sqrt(a^2 +
beta^2) holds along the continuous-time plant with the exact friction cover; sampled, W
never rises in regulation without dry friction (the tests run three arms for 20 s); MuJoCo's
soft dry friction and tracking (a reference that moves within a held sample) add rises of
1e-6 to 1e-2 of W's largest value (``docs/own-robot.md`` has the measured figures).
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple

import mujoco
import numpy as np

from clfadapt.errors import ConfigurationError, SingularConfigurationError
from clfadapt.io.arm_recording import body_ids
from clfadapt.io.result import SimulationResult
from clfadapt.paper.constants import PAPER_C
from clfadapt.robots.coriolis import christoffel_nd, coriolis_nd
from clfadapt.robots.mjcf import ARM_COND_MAX, MjcfRobot
from clfadapt.sim.faults import FaultKind, MotorFault
from clfadapt.taskspace.boundary_layer import _memo, layer_width, rest_width
from clfadapt.taskspace.law_nd import TaskSpaceLawND, paper_P
from clfadapt.taskspace.tracking_peers import least_norm_command

__all__ = [
    "CLF_FORMS",
    "DEFAULT_OFFSET",
    "FEEDBACK_METRICS",
    "ArmSettings",
    "RunCheck",
    "acceleration_gain",
    "arm_c_true",
    "arm_deadzone",
    "authority_kappa",
    "check_peer",
    "check_run",
    "clf_scale",
    "composite_error",
    "composite_gain",
    "feedback_G",
    "feedback_metric",
    "friction_gain_cap",
    "gamma_rule",
    "gravity_unheld",
    "offset_gain",
    "offset_path_ratio",
    "offset_rate_bound",
    "omega_rule",
    "simulate_arm",
]

DEFAULT_OFFSET = (0.05, -0.02, 0.0)
"""The target is the start plus this [m] (the paper's (5, -2), in metres/100)."""

CLF_FORMS = ("scale-free", "paper")
"""The law an arm runs (:class:`ArmSettings` ``clf``; module docstring)."""

P0_22 = 3.0  # the paper's P: [[2, 1], [1, 3]] per axis

DRIFT_SHARE = 0.003
"""The detector's bound on how much the smooth model mismatch changes over its lag, per
joint, as a share of the largest torque a motor can put on that joint."""

FRICTION_V_EPS = 0.01
"""[rad/s] the detector's model of a joint's dry friction, -fl tanh(qd / FRICTION_V_EPS):
the full frictionloss when the joint moves faster than this."""


_STEP1_BAD = (int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL))
_BAD = (*_STEP1_BAD, int(mujoco.mjtWarning.mjWARN_BADQACC))
"""MuJoCo's warnings of a bad state, which it answers by resetting the data (mj_step1 checks
qpos and qvel, mj_step2 qacc; a NaN applied force reaches qvel under MuJoCo 4.1)."""


def _bad_state(pd: mujoco.MjData, ids: tuple[int, ...]) -> int:
    """How often MuJoCo has warned of a bad state of ``ids`` in ``pd`` so far."""
    num = pd.warning.number
    return int(sum(int(num[w]) for w in ids))


def _reset_message(t: float, said: list[str]) -> str:
    return (f"MuJoCo found a bad state (NaN/Inf or huge qpos, qvel or qacc) in the step from "
            f"t = {t:.4f} s and reset it; stopped there" + (f" ({said[-1]})" if said else ""))


@contextlib.contextmanager
def _engine_warnings(said: list[str]) -> Iterator[None]:
    """MuJoCo's warnings go to ``said`` (the planar loop's way), not to the terminal."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(said.append)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def arm_c_true(m: int, case: str = "C1") -> np.ndarray:
    """The hidden C on an arm  # (m, m) [N s/m]: the paper's C1 or C2 in (x, y), and on z
    the mean of its diagonal."""
    if case not in PAPER_C:
        raise ConfigurationError(f"unknown case {case!r}: C1 or C2")
    C = np.zeros((m, m))
    C[:2, :2] = PAPER_C[case]
    if m == 3:
        C[2, 2] = 0.5 * float(PAPER_C[case][0, 0] + PAPER_C[case][1, 1])
    return C


def clf_scale(G: np.ndarray, dt: float, kappa: float = 0.5) -> float:
    """sigma = kappa / (2 P0_22 dt lambda_max(G)) (module docstring)."""
    lam = float(np.max(np.linalg.eigvalsh(0.5 * (G + G.T))))
    if not (lam > 0.0 and math.isfinite(lam)):
        raise SingularConfigurationError("the task cannot be driven at the start (G = 0)")
    return kappa / (2.0 * P0_22 * dt * lam)


FEEDBACK_METRICS = ("auto", "input", "acceleration")
"""The metric of the law's Sontag feedback (:class:`ArmSettings` ``feedback_metric``;
:class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND` ``acceleration_gain``); ``auto``:
:func:`feedback_metric`."""


def feedback_metric(G: np.ndarray, choice: str = "auto") -> str:
    """``"input"`` or ``"acceleration"``: the choice, or for ``auto`` the acceleration metric
    where cond(G) > COND_G_CAP at the start (G = Lambda^-1 J_u^T J_u Lambda^-1), else the
    input metric.

    The input metric's slowest mode relaxes cond(G) times slower than its fastest
    (:func:`check_run`, "Settling"); the acceleration metric moves every mode at the fastest
    one's rate (:func:`acceleration_gain`). ``auto`` is the default (:class:`ArmSettings`,
    ``--feedback-metric``): an arm at or below the cap keeps the input metric and its
    numbers bit for bit; the compiled arm step takes either metric (arm_kernel.py), and the
    run's summary says which one auto chose and cond(G) at the start."""
    if choice not in FEEDBACK_METRICS:
        raise ConfigurationError(f"the feedback metric must be one of "
                                 f"{', '.join(FEEDBACK_METRICS)}, got {choice!r}")
    if choice != "auto":
        return choice
    ev = np.linalg.eigvalsh(0.5 * (G + G.T))
    return "acceleration" if ev[0] > 0.0 and ev[-1] > COND_G_CAP * ev[0] else "input"


def _cond_G(G: np.ndarray) -> float:
    """cond(G) [-] of the symmetric part of G (m, m), as :func:`feedback_metric` reads it
    (inf where G is not positive definite)."""
    ev = np.linalg.eigvalsh(0.5 * (G + G.T))
    return float(ev[-1] / ev[0]) if ev[0] > 0.0 else math.inf


def acceleration_gain(sigma: float, dt: float, kappa: float = 0.5) -> float:
    """c = kappa / (2 P0_22 sigma dt): the acceleration metric's gain (the law's
    ``acceleration_gain``) [(m/s^2) per unit of v2].

    In the acceleration metric the feedback's task acceleration is ``-p c v2`` (law_nd,
    "The feedback's metric"), ``v2 = 2 sigma (P0_21 X1 + P0_22 X2)`` for P = sigma P0 (P0_21
    = omega I, P0_22 = 3 I), so held over a sample the velocity error steps by ``X2+ = (1 -
    2 c sigma P0_22 dt p) X2 + ...`` in every direction alike, where the input metric has
    ``I - 2 sigma P0_22 dt p G``. The same margin as :func:`clf_scale`'s fastest mode,
    ``2 c sigma P0_22 dt = kappa``, gives this c: every mode steps by 1 - kappa p (p -> 1 in
    the feedback regime), i.e. relaxes at kappa / dt, and the input metric's slowest rate
    kappa / (dt cond(G)) is gone. The metric acts as the input metric with G replaced by
    c I (:func:`feedback_G`); under the scale rule sigma = kappa / (2 P0_22 dt
    lambda_max(G)) it is c = lambda_max(G): the fastest mode of G for every direction. c
    sigma = kappa / (2 P0_22 dt) does not depend on sigma, and a and beta' = c |v2|^2 are
    both of first order in sigma, so the command does not depend on the CLF scale at all
    (only V's numbers do). Units: c sigma is 1/s (kappa / dt), so a model in millimetres
    (sigma / s^2, P0 unchanged) has c s^2 (the acceleration of a length), the same run.
    """
    if not (math.isfinite(sigma) and sigma > 0.0 and dt > 0.0):
        raise ConfigurationError(f"the acceleration metric needs a positive CLF scale and dt, "
                                 f"got sigma = {sigma!r}, dt = {dt!r}")
    return kappa / (2.0 * P0_22 * sigma * dt)


def feedback_G(G: np.ndarray, metric: str, sigma: float, dt: float,
               kappa: float = 0.5) -> np.ndarray:
    """The task accelerations of the sampled feedback per unit of v2, (m, m) (``metric`` as
    :func:`feedback_metric` resolves it): G itself in the input metric (G = Lambda^-1
    J_u^T J_u Lambda^-1), ``c I`` in the acceleration metric
    (:func:`acceleration_gain`). The omega rule, the gain rules and :func:`check_run`'s
    predictions take this matrix (J_u^T J_u becomes Lambda (c I) Lambda = c Lambda^2)."""
    if feedback_metric(G, metric) == "input":
        return G
    return acceleration_gain(sigma, dt, kappa) * np.eye(G.shape[0])


def authority_kappa(st: Any, X1_0: np.ndarray, dt: float, kappa: float, share: float,
                    lim: np.ndarray) -> float:
    """The acceleration metric's step margin kappa_e <= kappa [-] at which the first command
    of a regulation fits the actuators (kappa where none binds).

    With c = kappa_e / (2 P0_22 sigma dt) (:func:`acceleration_gain`) every velocity mode
    relaxes at k_v = kappa_e / dt, and the omega rule gives omega = 0.3 k_v; both grow as
    1 / dt. At the start (X2 = 0, Sontag's p = 1) the feedback then asks the task
    acceleration ``-2 c sigma omega X1(0) = -0.1 k_v^2 X1(0)`` (robosuite's Panda from
    5.4 cm at kappa_e = kappa: 337 m/s^2 at 2 ms, 5.4e3 m/s^2 at 0.5 ms), beyond what the
    motors give; clipped radially, the command loses part of its feedforward and W rises
    (the Panda at 0.5 ms: 5.8% of the samples saturated, W up by 0.33% of its largest
    value). The least-norm command of that acceleration and of the start's feedforward
    (gravity), ``u = A (bias + Lambda a)``, A = J_u (J_u^T J_u)^-1, is ``u_ff + k_v^2 h``
    with ``h = -0.1 A Lambda X1(0)``, so every limited motor j stays within |u_j| <= share
    for ``k_v^2 <= (share - sign(h_j) u_ff,j) / |h_j|``: kappa_e = min(kappa, dt sqrt(min_j
    of that)). A smaller kappa_e keeps every sampled step 1 - kappa_e p in (0, 1) (slower,
    never unstable), and k_v no longer depends on dt where the motors bind. After the start
    the velocity error reaches the sliding mode within a few samples and the demand falls
    (p grows above 1 only with the friction cover, which the gain cap bounds). A motor whose
    feedforward alone exceeds the share is left to :func:`check_run`'s warning.
    """
    A = st.J @ np.linalg.inv(st.J.T @ st.J)  # (k, m)
    u_ff = A @ st.bias
    h = -0.1 * (A @ (st.M @ np.asarray(X1_0, dtype=float)))
    best = math.inf
    for j in np.nonzero(lim)[0]:
        if abs(h[j]) > 0.0:
            room = share - math.copysign(1.0, h[j]) * u_ff[j]
            if room > 0.0:
                best = min(best, room / abs(h[j]))
    return min(kappa, dt * math.sqrt(best))


def omega_rule(G: np.ndarray, dt: float, kappa: float = 0.5) -> float:
    """omega = 3/10 k_v,min [1/s]: the sliding mode's pole omega/3 a decade below the
    slowest velocity pole k_v,min = kappa lambda_min(G) / (dt lambda_max(G)) (module
    docstring)."""
    ev = np.linalg.eigvalsh(0.5 * (G + G.T))
    return 0.3 * kappa * float(ev[0] / ev[-1]) / dt


SETTLE_LN = math.log(50.0)
"""ln(1 / 0.02): the sliding mode's 2% settling is SETTLE_LN time constants."""

HORIZON_S = 20.0
"""[s] the run length a refusal allows at least (the issue's targets: 2% within 20 s)."""

SETTLE_SHARE = 0.02
"""The share of the task's size within which dry friction may hold the arm (2%)."""


COND_G_CAP = 16.0
"""cond(G) [-] above which the friction cover's Sontag gain is capped
(:func:`friction_gain_cap`): above every arm this project measured before (gymnasium's
pusher 13.9, robosuite's Panda 8.6, arm7 2.8), below the light wrists that diverged
(robosuite's Jaco 790, xArm7 746)."""


def friction_gain_cap(G: np.ndarray, kappa: float = 0.5) -> float | None:
    """1 / kappa where cond(G) > COND_G_CAP, else None: the cap of
    :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND` ``gain_cap``.

    Near the target the cover makes Sontag's gain p grow like 1/|X|; its command
    ``-p J_u Lambda^-1 v2`` then has the task acceleration ``-p G S`` of the error, whose
    direction leaves that of the error by up to the anisotropy of G: a small error along a
    slow direction of G asks a large step along a fast one. Held over a sample, the fast
    mode steps by 1 - kappa p (the scale rule), and for p > 1 / kappa it flips sign every
    sample; on a light wrist (cond(G) of several hundred) that flip grew until the
    actuators saturated (Jaco at 0.8 s, xArm7 at 0.3 s, measured). Capped there; left
    alone where G is near isotropic, where the flip stays a bounded chatter (arm7: 0.027 mm
    at the target, every earlier number unchanged). The threshold is measured, not derived.
    """
    ev = np.linalg.eigvalsh(0.5 * (G + G.T))
    if ev[0] > 0.0 and ev[-1] > COND_G_CAP * ev[0]:
        return 1.0 / kappa
    return None


def _task_size(robot: MjcfRobot, s: ArmSettings, x_start: np.ndarray) -> float:
    """|offset|, or the reference's largest excursion from the start [model length]."""
    ref = _reference_nd(s.reference, robot.m)
    if ref is None:
        off = np.asarray(DEFAULT_OFFSET[:robot.m] if s.target_offset is None
                         else s.target_offset, dtype=float)
        return float(np.linalg.norm(off))
    tt = np.linspace(0.0, s.duration, 2001)
    return max(float(np.max([np.linalg.norm(ref(float(t))[0]) for t in tt])), 1e-12)


def _feedforward_need(robot: MjcfRobot, s: ArmSettings, st: Any,
                      C: np.ndarray) -> tuple[float, int, float]:
    """(max |u_j|, j, t): the law's least-norm feedforward J_u (J_u^T J_u)^-1 F, F =
    Lambda xdd_d + bias + C xdot_d, over the reference (or at rest), at the start pose."""
    ref = _reference_nd(s.reference, robot.m)
    tt = np.linspace(0.0, s.duration, 2001) if ref is not None else np.zeros(1)
    A = st.J @ np.linalg.inv(st.J.T @ st.J)  # (k, m)
    best, jb, tb = 0.0, 0, 0.0
    for t in tt:
        if ref is None:
            F = st.bias
        else:
            _, v, a = ref(float(t))
            F = st.M @ a + st.bias + C @ v
        u = np.abs(A @ F)
        j = int(np.argmax(u))
        if u[j] > best:
            best, jb, tb = float(u[j]), j, float(t)
    return best, jb, tb


class Fall(NamedTuple):
    """A declared fault after which the arm cannot hold its start pose (:func:`gravity_unheld`)."""

    fault: MotorFault
    residual: float  # [N m or N] |r|: the static joint load no healthy actuator can produce
    joint: str  # the joint that carries most of it
    torque: float  # r on that joint [N m or N]
    held: float  # what the joints' dry friction can hold of r at most, sum fl_i |r_i| / |r|
    limit: tuple[float, float] | None  # that joint's range, where it has one
    unit: str = "N m"  # that joint's load unit (N on a slide)

    def line(self, robot: MjcfRobot) -> str:
        """The one-line warning."""
        f = self.fault
        stop = (f"onto its limit in [{self.limit[0]:.3g}, {self.limit[1]:.3g}], which may then "
                f"hold it" if self.limit is not None else "no joint limit stops it")
        return (f"{robot.path.name}: motor{f.motor} ({robot.actuator_names()[f.index]}) "
                f"{f.kind.value} at {f.t:g} s leaves {self.residual:.3g} N m of the static "
                f"load at the start pose (gravity, springs: qfrc_bias at rest) that no "
                f"remaining actuator can produce (outside the range of their moment arms"
                f"{' and the loops' if robot.loops else ''}; joint {self.joint}: "
                f"{self.torque:.3g} {self.unit}), more than the joints' dry friction can hold "
                f"({self.held:.3g}): the arm will fall after the fault (joint {self.joint} "
                f"{stop})")


def gravity_unheld(robot: MjcfRobot, faults: tuple[MotorFault, ...] | list[MotorFault]
                   ) -> list[Fall]:
    """The declared faults after which the arm cannot stay at rest at its start pose.

    At rest (qd = 0) the mechanism needs the joint torque g = qfrc_bias - qfrc_passive
    (gravity, springs) on its dofs. After motor j's loss (``off``, or ``gain`` 0: with the
    ``off`` faults declared before it, all lost) the healthy actuators give B_h^T u, and a
    closed chain's loops add J_c^T lambda; whatever they give, the component r = (I - Pi) g
    of g outside the range R of [B_h^T, J_c^T] (Pi the orthogonal projector on R) is left.
    Static dry friction f (|f_i| <= fl_i) could still hold it only if g = B_h^T u + J_c^T
    lambda + f, so r = (I - Pi) f and ``|r|^2 = r . f <= sum_i fl_i |r_i|``: where
    ``|r|^2 > sum_i fl_i |r_i|`` (and |r| is above rounding) the pose cannot be held by any
    command, and the arm falls (a sufficient condition; the healthy actuators' limits are
    not counted). On a serial arm with one actuator per joint r = g_j e_j: the dead
    joint's own gravity torque, which nothing else can produce. A stuck motor (its last
    command, for ever) and a gain G > 0 are not predicted (the motor still gives a torque).
    """
    dead_kinds = [f for f in sorted(faults, key=lambda f: (f.t, f.motor))
                  if f.kind is FaultKind.OFF or (f.kind is FaultKind.GAIN and f.gain == 0.0)]
    if not dead_kinds:
        return []
    d = mujoco.MjData(robot.model)
    robot.set_start(d)
    d.qvel[:] = 0.0
    st = robot.state(d)
    dofs = np.asarray(robot.dofs)
    g = st.bq[dofs]
    fl = np.asarray(robot.fric, dtype=float)[dofs]
    Jc = robot._loop_rows(d)[0][:, dofs] if robot.loops else np.zeros((0, dofs.size))
    scale = max(float(np.linalg.norm(g)), 1e-300)
    out: list[Fall] = []
    dead: set[int] = set()
    for f in dead_kinds:
        dead.add(f.index)
        healthy = [j for j in range(robot.k) if j not in dead]
        A = np.vstack([st.B[healthy][:, dofs], Jc]).T  # (n, columns): what can act
        if A.size:
            U, S, _ = np.linalg.svd(A, full_matrices=False)
            Ur = U[:, S > max(A.shape) * np.finfo(float).eps * (S[0] if S.size else 0.0)]
            r = g - Ur @ (Ur.T @ g)
        else:
            r = g.copy()
        rn = float(np.linalg.norm(r))
        if rn <= 1e-9 * scale:
            continue
        held = float(fl @ np.abs(r)) / rn
        if rn * rn > float(fl @ np.abs(r)):
            i = int(np.argmax(np.abs(r)))
            jid = int(robot.model.dof_jntid[dofs[i]])
            lim = (tuple(float(v) for v in robot.model.jnt_range[jid])
                   if robot.model.jnt_limited[jid] else None)
            slide = int(robot.model.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_SLIDE)
            out.append(Fall(f, rn, robot.joint_name(jid), float(r[i]), held, lim,
                            "N" if slide else "N m"))
    return out


class RunCheck(NamedTuple):
    """What :func:`check_run` predicts of a run at its start."""

    t_settle: float  # [s] the sliding mode's 2% time (0: not predicted)
    r_stall: float  # [model length] how far dry friction can hold the arm (0: not predicted)
    warnings: tuple[str, ...]  # one line each: what the sampled law cannot do here


def check_run(robot: MjcfRobot, s: ArmSettings, strict: bool = False) -> RunCheck:
    """What the sampled law can do on this arm at the start (:class:`RunCheck`): a warning
    (one line) for each prediction that defeats it; ``strict``: a ConfigurationError with
    the first instead. The command line and the arm sweep warn and run: each prediction is
    a bound from a linearisation at the start, and one of them is conservative (the hidden
    C's, below); the summary says what was predicted. Both follow from the CLF scale rule
    (the module docstring) with G = Lambda^-1 J_u^T J_u Lambda^-1 at the start (the task
    accelerations of a unit command, squared):

    - **Settling.** Every velocity mode i steps by ``1 - kappa g_i / g_max`` per sample
      (g_i the eigenvalues of G), so the slowest contracts at kappa / (dt cond(G)) [1/s],
      and :func:`omega_rule` puts the sliding mode X2 = -omega X1 / 3 a decade below it:
      an error (the offset, or what the hidden C and the model's errors add on a path)
      falls along it to 2% in ``t_settle = 3 ln 50 / omega = 78.2 dt cond(G)`` (kappa
      cancels; measured: robosuite's Kinova3 settles in 0.998 t_settle, a synthetic light
      wrist in 0.85, where Sontag's gain exceeds 1 far from the target, a planar arm with
      passive fingers in 1.2-1.5). A light wrist (robosuite's Jaco: cond(G) = 790;
      Kinova3 403; its UR5e 330;
      xArm7 746) at dt = 2 ms needs 52-124 s; a faster omega or a larger sigma would break
      the sampled contraction. Warned when t_settle > max(duration, HORIZON_S).
    - **Dry friction.** At rest near the target the law's force beyond what it cancels is
      ``f = -K X1``, ``K = (2 sigma omega / kappa) J_u^T J_u Lambda^-1`` (v2 = 2 sigma omega
      X1, Sontag's gain p = 1 / kappa: the friction cover's cap, :func:`friction_gain_cap`,
      on an anisotropic G; without the cap p grows without bound there, and the cover
      dominates the friction: not checked), while
      the joints' frictionloss can hold any task force in the zonotope Z = {Jbar^T t :
      |t_i| <= fl_i}. Where K X1 lies in Z the law cannot be sure to move the arm: that set
      reaches r_stall = max over Z's vertices of |K^-1 z| from the target. Warned when
      r_stall > SETTLE_SHARE times the task's size (|offset|, or the reference's largest
      excursion): robosuite's UR5e 59 mm, Jaco 2.3 m, xArm7 44 m.

    - **The hidden C.** The engine applies -C xdot explicitly, and until Chat has learnt
      C the law does not cancel it. Linearised at the start (Chat = 0, p = 1 as in the scale
      rule, X1+ = X1 + dt X2), the error steps by ``Phi = [[I, dt I], [-2 dt sigma omega G,
      I - dt (2 P0_22 sigma G + Lambda^-1 C)]]``; a spectral radius above 1 grows the error
      every sample while the adaptation learns at about 1/s. dm_control's reacher (a task
      inertia of 24-88 g at its dt = 20 ms): rho = 1.39 with C1, the run saturated on 99% of
      the samples; 1.0006 at 5 ms (it still settled, in 16 s: the warning is conservative),
      0.9986 at 2 ms (settles in 6.07 s); C2 1.56 there. Every other arm tried: rho < 1.

    - **The actuators' range.** The law's feedforward ``Lambda xdd_d + bias + C xdot_d``
      (gravity, the reference's acceleration, the hidden C's force on the reference's
      velocity once learnt), allocated least-norm, J_u (J_u^T J_u)^-1 F, is evaluated along
      the reference at the start pose's plant; a command beyond the torque limit means the
      run would saturate to follow it (dm_control's reacher at 2 ms on the 3 cm circle at
      0.5 Hz: saturated on 25.7% of the samples, 4.1 mm RMS). Warned.

    - **A motor the arm cannot lose.** For each declared ``off`` fault, the static load at
      the start pose that the remaining actuators cannot produce (:func:`gravity_unheld`:
      the component of qfrc_bias at rest outside the range of their moment arms, beyond
      what dry friction can hold): warned, the arm will fall after the fault (motor 2, a
      shoulder, on most arms; the run then stops as a runaway and its message says so).
      Checked whatever omega and sigma are.

    In the acceleration metric (``feedback_metric``) G is replaced by c I throughout
    (:func:`feedback_G`): t_settle = 3 ln 50 / omega with omega = 0.3 kappa_e / dt (78.2 dt
    where the motors do not bind, :func:`authority_kappa`), Phi with c I, and the rest
    stiffness K = (2 sigma omega / kappa) c Lambda (the task force -p c Lambda v2 at the
    cap's p = 1 / kappa): robosuite's UR5e 0.092 mm, Jaco 0.088 mm, xArm7 4.7 mm.

    Only with the default omega and sigma (the rules); a user's omega or sigma is theirs.

    Raises:
        ConfigurationError: with ``strict``, the first warning.
    """
    warnings: list[str] = []

    def warn(text: str) -> None:
        if strict:
            raise ConfigurationError(text)
        warnings.append(text)

    for fall in gravity_unheld(robot, s.faults):  # a motor whose loss the arm cannot survive
        warn(fall.line(robot))
    d = robot.data
    robot.set_start(d)
    st = robot.state(d)
    Linv = np.linalg.inv(st.M)
    dt = float(robot.model.opt.timestep)
    if s.omega is not None or s.sigma is not None:
        return RunCheck(0.0, 0.0, tuple(warnings))
    G = Linv @ st.J.T @ st.J @ Linv
    m = robot.m
    sigma = clf_scale(G, dt, s.kappa)
    kappa_e = s.kappa
    if (feedback_metric(G, s.feedback_metric) == "acceleration" and s.reference is None
            and s.torque_limit):  # the first command within the actuators
        off = np.asarray(DEFAULT_OFFSET[:m] if s.target_offset is None else s.target_offset,
                         dtype=float)
        kappa_e = authority_kappa(st, -off, dt, s.kappa, float(s.torque_share),
                                  robot.limited)
    G_fb = feedback_G(G, s.feedback_metric, sigma, dt, kappa_e)  # G, or c I
    omega = omega_rule(G_fb, dt, kappa_e)
    t_settle = 3.0 * SETTLE_LN / omega
    ev = np.linalg.eigvalsh(0.5 * (G + G.T))
    name = robot.path.name
    accel = feedback_metric(G, s.feedback_metric) == "acceleration"
    t_acc = 3.0 * SETTLE_LN / omega_rule(np.eye(m), dt, s.kappa)  # 78.2 dt
    if t_settle > max(s.duration, HORIZON_S):
        warn(
            f"{name}: the sampled CLF cannot settle in {max(s.duration, HORIZON_S):g} s at dt "
            f"= {dt:g} s: the task accelerations of a unit command differ by cond(G) = "
            f"{ev[-1] / ev[0]:.3g} across directions at the start, so its slowest mode gives "
            f"omega = 0.3 kappa / (dt cond(G)) = {omega:.3g} 1/s and its sliding mode X2 = "
            f"-omega X1 / 3 falls to 2% in 3 ln 50 / omega = {t_settle:.3g} s; give "
            f"--duration {math.ceil(t_settle)} or more (or a "
            f"smaller --dt: omega grows as 1 / (dt cond(G)), cond(G) with the implicit "
            f"damping dt D), or --feedback-metric acceleration (every direction at the "
            f"fastest one's rate: 2% in 78.2 dt = {t_acc:.3g} s)")
    C = arm_c_true(m, s.case) if s.c_true is None else np.asarray(s.c_true, dtype=float)
    Phi = np.block([[np.eye(m), dt * np.eye(m)],
                    [-2.0 * dt * sigma * omega * G_fb,
                     np.eye(m) - dt * (2.0 * P0_22 * sigma * G_fb + Linv @ C)]])
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    if rho > 1.0:
        warn(
            f"{name}: the hidden C destabilises the sampled loop before the adaptation learns "
            f"it: linearised at the start (Chat = 0, Sontag's p = 1, the engine's explicit "
            f"-C xdot), the error's step [[I, dt I], [-2 dt sigma omega G, I - dt (2 P0_22 "
            f"sigma G + Lambda^-1 C)]] has spectral radius {rho:.6g} > 1 at dt = {dt:g} s "
            f"(task inertia {np.array2string(np.linalg.eigvalsh(st.M), precision=3)} "
            f"against C's {np.array2string(np.linalg.svd(C, compute_uv=False), precision=3)} "
            f"N s/m); give a smaller --dt (dt Lambda^-1 C shrinks with it)")
    u_need, j_need, t_need = _feedforward_need(robot, s, st, C)
    if s.torque_limit and robot.limited[j_need] and u_need > s.torque_share:
        warn(
            f"{name}: the actuators cannot give what the task needs: at the start pose the "
            f"law's feedforward Lambda xdd_d + bias + C xdot_d (the hidden C's force on the "
            f"reference's velocity) asks |u| = {u_need:.3g} of motor{j_need + 1} "
            f"({robot.actuator_names()[j_need]}) at t = {t_need:.3g} s, beyond its limit "
            f"{s.torque_share:g} (the least-norm command J_u (J_u^T J_u)^-1 F): a slower or "
            f"smaller --reference, or stronger actuators")
    fl = np.asarray(robot.fric, dtype=float)
    idx = np.nonzero(fl > 0.0)[0]
    if idx.size == 0 or not s.friction_cover or friction_gain_cap(G, s.kappa) is None:
        return RunCheck(t_settle, 0.0, tuple(warnings))  # uncapped: the cover dominates
    JtJ = st.J.T @ st.J if not accel else st.M @ G_fb @ st.M  # Lambda G_fb Lambda
    K = (2.0 * sigma * omega / s.kappa) * JtJ @ Linv
    Cz = np.linalg.solve(K, st.Jbar.T[:, idx] * fl[idx])  # (m, nf): Z's generators under K^-1
    if idx.size <= 16:
        signs = np.array(np.meshgrid(*([[-1.0, 1.0]] * idx.size))).reshape(idx.size, -1)
        r_stall = float(np.max(np.linalg.norm(Cz @ signs, axis=0)))
    else:  # the triangle inequality's bound
        r_stall = float(np.sum(np.linalg.norm(Cz, axis=0)))
    x_start = robot.ee_point(d)[list(robot.axes)]
    size = _task_size(robot, s, x_start)
    if r_stall > SETTLE_SHARE * size:
        warn(
            f"{name}: the joints' dry friction can hold the arm up to {r_stall:.3g} from the "
            f"target, more than {100 * SETTLE_SHARE:g}% of the task's size {size:.3g} "
            f"[model length]: at rest the sampled law's force -K X1, K = (2 sigma omega / "
            f"kappa) {'c Lambda' if accel else 'J_u^T J_u Lambda^-1'}, stays within the "
            f"frictionloss's task-force zonotope "
            f"Jbar^T [-fl, fl] there (omega = {omega:.3g} 1/s, cond(G) = {ev[-1] / ev[0]:.3g}); "
            f"run it with --no-friction, or a larger task")
    return RunCheck(t_settle, r_stall, tuple(warnings))


def offset_gain(Ju: np.ndarray, rate: float) -> np.ndarray:
    """Gamma_b = rate J_u^T J_u  # (m, m) (module docstring, "The offset's gain")."""
    G = Ju.T @ Ju
    return rate * 0.5 * (G + G.T)


OFFSET_PATH_STEP = 0.01
"""[s] the longest command hold of :func:`offset_path_ratio`'s ideal closed loop (its task PD
has omega_t = 0.2 / hold: a stable sampled step)."""

def offset_rate_bound(k: float, A: float, p: float = 1.0) -> float:
    """Q* [-]: the sampled offset loop of one direction is stable iff ``Q = g_b e dt < Q*``
    (module docstring, "The offset's gain": the Jury condition of its cubic), for the
    feedback's velocity step k = k_v dt [-] (0 < k <= 1), A = (omega / 3) dt [-] and
    Sontag's gain p [-] (1: the feedback regime)::

        u_- = ((A + k B p) - sqrt((A + k B p)^2 - 4 k p A)) / (2 k),  B = 1 + A
        Q*  = p - u_-   (about p - A / k: 0.9 under the omega rule's A / k = 0.1)

    k = 0.5, A = 0.05, p = 1 (the acceleration metric at kappa = 0.5): Q* = 0.9052."""
    if not (0.0 < k <= 1.0 and A >= 0.0 and p > 0.0 and math.isfinite(A + p)):
        raise ConfigurationError(f"the offset loop's bound needs 0 < k <= 1, A >= 0 and p > 0, "
                                 f"got k = {k!r}, A = {A!r}, p = {p!r}")
    sm = A + k * (1.0 + A) * p
    return p - (sm - math.sqrt(sm * sm - 4.0 * k * p * A)) / (2.0 * k)


def offset_path_ratio(ctl: MjcfRobot, ref: Callable[[float], tuple[np.ndarray, ...]] | None,
                      x_start: np.ndarray, target: np.ndarray, omega: float,
                      J_fb: np.ndarray, c_acc: float | None, posture: float,
                      duration: float) -> tuple[float, float]:
    """(e_max [-], t [s]): the largest ratio of the offset loop's gain to the feedback's on
    the law's path, and when (module docstring, "The offset's gain").

    The ratio at an instant is the largest generalised eigenvalue of
    ``(G_fb(t), Lambda(t)^-1 J_fb^T J_fb Lambda(t)^-1)``, G_fb(t) = c I (the acceleration
    metric; J_fb = sqrt(c) Lambda_0, so ``Lambda^-1 Lambda_0^2 Lambda^-1 / 1``) or
    ``Lambda^-1 J_u^T J_u Lambda^-1`` at t (the input metric; J_fb = J_u at the start): 1
    at the start in either. The path is the one the law aims at: the reference (or, in
    regulation, the sliding mode's approach ``target - (target - x_start) exp(-omega t /
    3)``), followed by the engine on the controller's model (its dry friction, damping,
    limits and contacts) under an ideal law: the joint torque of ``qdd = Jbar (xdd -
    Jdot qd) + N a_post`` (N = I - Jbar Jx, a_post the posture's PD of
    :func:`_null_space`; the least-norm command, no torque limit), xdd the reference's
    plus a PD on the task error, held over at most OFFSET_PATH_STEP and at most HORIZON_S
    s. Measured against the run's own path (robosuite, circle 3 cm 0.5 Hz, 4 s): UR5e 70.8
    predicted, 69.7 along the run; Jaco 21.4 and 20.1 (xArm7, whose 1 N m of frictionloss
    holds its wrist: 9.6 without the engine's friction, 2.9 along the run). A singular pose
    on the way ends the path there."""
    model = ctl.model
    d = mujoco.MjData(model)
    ctl.set_start(d)
    ax = list(ctl.axes)
    dt = float(model.opt.timestep)
    horizon = min(float(duration), HORIZON_S)
    sub = max(1, int(OFFSET_PATH_STEP / dt + 1e-9))  # engine steps per command
    h = sub * dt
    n = max(1, math.ceil(horizon / h))
    w_t = 0.2 / h
    kp, kd = w_t * w_t, 2.0 * w_t
    q_post = ctl.q_start.copy()
    nv = model.nv
    Jfb2 = J_fb.T @ J_fb
    lam = omega / 3.0
    best, t_best = 1.0, 0.0
    for j in range(n + 1):
        t = j * h
        try:
            st = ctl.state(d)
        except SingularConfigurationError:
            break
        Li = np.linalg.inv(st.M)
        H = Li @ Jfb2 @ Li
        if c_acc is None:
            Gf = Li @ st.J.T @ st.J @ Li
            e = float(np.max(np.linalg.eigvals(np.linalg.solve(Gf, H)).real))
        else:
            e = float(np.max(np.linalg.eigvalsh(0.5 * (H + H.T)))) / c_acc
        if not math.isfinite(e):
            break
        if e > best:
            best, t_best = e, t
        if j == n:
            break
        if ref is not None:
            xr, vr, ar = ref(t)
            xr = x_start + xr
        else:  # the sliding mode's approach to the target
            e0 = (target - x_start) * math.exp(-lam * t)
            xr, vr, ar = target - e0, lam * e0, -lam * lam * e0
        _, jdq3 = ctl.jacobians(d)
        acc = ar + kp * (xr - st.x) + kd * (vr - st.xd) - jdq3[ax]
        err = np.zeros(nv)
        err[ctl.dofs] = q_post - d.qpos[ctl.qpos_adr]
        a_post = posture * posture * err - 2.0 * posture * d.qvel
        Nn = np.eye(nv) - st.Jbar @ st.Jx
        tau = st.Mq @ (st.Jbar @ acc + Nn @ a_post) + st.bq  # (nv,) joint torque
        u = np.linalg.lstsq(st.B.T, tau, rcond=None)[0]
        d.ctrl[ctl.actuators] = ctl.ctrl_for(d, u)
        for _ in range(sub):
            mujoco.mj_step(model, d)
        if not np.all(np.isfinite(d.qpos)):
            break
    return best, t_best


def gamma_rule(Ju: np.ndarray, v: float, rate: float = 1.0) -> np.ndarray:
    """Gamma = rate (J_u^T J_u) / v^2  # (m, m) (module docstring)."""
    G = Ju.T @ Ju
    return rate * 0.5 * (G + G.T) / (v * v)


@dataclass
class ArmSettings:
    """One run on an arm.

    Attributes:
        duration: [s]. target_offset: (m,) [model length unit]; None: DEFAULT_OFFSET.
        reference: a :class:`~clfadapt.sim.references.Trajectory` (its (x, y) in the
            horizontal plane through the start), or an m-D one with ``full_nd(t)``; None:
            regulation to the target.
        case: the paper's C1 or C2 (:func:`arm_c_true`); c_true: a hidden C (m, m) instead.
        kappa: the CLF scale rule's margin; sigma: a fixed scale instead of the rule.
        gamma: Gamma (scalar or (m, m)); None: :func:`gamma_rule`.
        gamma_rate: g of :func:`gamma_rule` [1/s].
        robust: the law's robust term; friction_cover: cover the joints' frictionloss.
        torque_limit: the actuators' limit |u| <= 1 (only the actuators that have one).
        posture: null-space posture stiffness omega [rad/s] (0: none); its damping is
            critical.
        faults: :class:`~clfadapt.sim.faults.MotorFault` s (``motorK:off@T``, ``stuck@T``:
            the command of the step before T, for ever, ``gain=G@T``), K 1-based among the
            driven actuators; fault_mode ``none`` (the controller is not told) or ``known``
            (told at T).
        payload: (kg, t_on): a point mass at the end effector from t_on [s] on, unknown to
            the controller.
        model_error: relative error of every mass and inertia in the controller's model
            (drawn with ``seed``, uniform in +-model_error).
        noise: (P, V): std of a white noise on each joint position [rad or m] and velocity
            [rad/s or m/s] (drawn with ``seed``).
        encoder: (CPR, tau): every joint position quantised to CPR counts per turn
            (0: exact), and its velocity then the quantised positions' difference through a
            first-order filter of time constant tau [s] (None: the engine's velocity).
        torque_share: the actuators' limit |u_j| <= torque_share (1: their range).
        estimator: a Kalman filter (:class:`~clfadapt.taskspace.estimator_nd.KalmanND`)
            between the sensed task state and the law, whose disturbance estimate d^ the
            law's feedforward cancels (-Lambda d^); needs noise or an encoder.
        chat_bound: projection guard radius on ||Chat||_F.
        adapt_leak: the sigma-modification guard's rate sigma [1/s]: Chat' gains -sigma Chat
            (:class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND` ``leak``); None: none.
        deadzone: the dead zone guard's radius d0 on |(X1, X2)| [SI, mixed m and m/s]: Chat'
            = 0 where the law's |X| < d0; ``"auto"``: the rule of :func:`arm_deadzone` (3
            times the rms of the sensors' noise, seen in task space at the start); None: none.
        anti_windup: Chat' = 0 on every sample whose command (after the null-space step)
            asks a limited actuator beyond ``torque_share`` (the samples the limit scales, the
            ``saturated`` ones); the planar law's rule (:mod:`clfadapt.taskspace.law`,
            "Anti-windup"): the error those samples add comes from the missing torque, not
            from Chat - C. False: Chat adapts through the clipping (every earlier number).
        boundary_layer: width eps [model length] of the smooth friction cover on the sliding
            variable s = X1 + (3 / omega) X2 (:class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`);
            ``"auto"``: the width rule eps = LAYER_C K at the start pose
            (:func:`~clfadapt.taskspace.boundary_layer.layer_width`, the sampled loop's gain
            K / eps = 4/3; ``meta["boundary_layer"]`` the width, ``meta["boundary_layer_rule"]``
            its width, K, delta_s and c and ``"rule"`` the word; no layer, and
            ``boundary_layer_rule`` None, where the law covers no friction or a peer runs);
            ``"rest"``: the rest rule, REST_C times the widest layer whose stick-slip period-2
            cycle exists at the start pose
            (:func:`~clfadapt.taskspace.boundary_layer.rest_width`; ``boundary_layer_rule``
            its width, edge, K and c, and ``"rule"`` the word; width 0, the exact cover,
            where the joints' break-away absorbs the cover's relay); None: the exact cover
            (the theorem's law).
        fault_nan_at: from this sim time [s] on the hidden force is NaN (a fault injection
            that tries the clean stop: MuJoCo resets a bad state, the loop stops there with
            its time, the samples before kept); None: none.
        stop_error: a run whose |X1| exceeds this [model length] stops as diverged; None:
            5 times the task's size (|offset|, or the reference's largest excursion).
        reference_origin: (m,) where the reference's path starts, relative to the start
            [model length unit]; None: at the start (a run that starts off its path, as the
            planar path's ``x0`` does).
        clf: ``"scale-free"`` (default: normalised inputs, the CLF scale and omega rules,
            the feedforward form) or ``"paper"`` (the paper's law in the actuators' units:
            module docstring, "The paper's law").
        v_eps: [rad/s or m/s] the smooth sign scale of the friction model (a robot read with
            ``friction="model"``).
        adapt_offset: the rate g_b [1/s] of the adaptive constant task-space offset b_hat
            (:class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND` ``gamma_b`` = g_b J_u^T J_u at
            the start: :func:`offset_gain`), or ``"auto"``: g_b = min(omega, Q* / (dt
            e_max)), the sampled offset loop's bound on the law's path (module docstring,
            "The offset's gain"; ``meta["offset_bound"]``); None: off (every earlier number).
        b_true: a hidden constant task force b (m,) [N]: the plant gets -b at the end
            effector (the model's M xdd = ... - C xdot - b; a theory oracle for the offset);
            None: none.
        feedback_metric: ``"auto"`` (default; :func:`feedback_metric`: the acceleration
            metric where cond(G) > COND_G_CAP at the start, else the input metric, so every
            arm at or below it keeps its earlier numbers bit for bit; the input metric under
            the paper's law or a peer), ``"input"`` (tau_fb = -p L_g V) or
            ``"acceleration"``: tau_fb = -p c D J_u (J_u^T D^2 J_u)^-1
            Lambda v2, the same task acceleration in every direction, c from dt
            (:func:`acceleration_gain`; :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`
            ``acceleration_gain``); the omega rule and the gain rules then take c I for G
            (:func:`feedback_G`).
        peer: a peer controller instead of the law (``computed-torque``:
            :class:`~clfadapt.taskspace.tracking_peers.ComputedTorqueND` at the gain scale
            omega, the law's own omega rule; the same null-space posture and actuator limit
            after it; ``pd``, ``slotine-li``, ``slotine-li-x2``: PD+ and Slotine-Li where
            the mechanism's mobility equals m, :func:`check_peer`); None: the law. With
            ``estimator`` a peer reads the filter's (X1, X2), as the law does, and not its
            d^: the peers stay the textbook laws, and d^ (the error acceleration the peer's
            own model misses, C and Chat included) would cancel the error Slotine-Li learns
            from.
        composite: the composite adaptation's rate g_c [1/s] (module docstring, "The
            composite adaptation"), or ``"auto"`` (COMPOSITE_RATE); needs ``estimator`` and
            a reference; None: off (every earlier number).
        detect_probe: the detector's probe (amplitude a [-], a share of each actuator's
            range; frequency [Hz]): a square wave +-a along the null space of the task force
            J_u^T D, added after the null-space posture step within the limited actuators'
            headroom (:mod:`clfadapt.taskspace.preload_nd`: it moves the self-motion, not the
            end effector); needs ``fault_mode="detect"``, more motors than task axes, and
            no payload beyond ``detect_payload`` (with a model error or a payload bound the
            detector widens its test by the probe's leak bound,
            :class:`~clfadapt.taskspace.preload_nd.ProbeLeak`); None: off (every earlier
            number).
        detect_payload: the detector's stated bound m_bar [kg] on a payload at the end
            effector that the model lacks (``--detect-payload``; 0: none); with
            ``detect_probe`` only, >= the plant's ``payload`` mass (module docstring of
            :mod:`clfadapt.taskspace.preload_nd`, "A payload under a stated bound").
    """

    duration: float = 10.0
    case: str = "C1"
    target_offset: Any = None
    reference: Any = None
    c_true: Any = None
    kappa: float = 0.5
    sigma: float | None = None
    omega: float | None = None
    gamma: Any = None
    gamma_rate: float = 1.0
    robust: str = "worst-case"
    friction_cover: bool = True
    torque_limit: bool = True
    posture: float = 5.0
    faults: tuple[MotorFault, ...] = ()
    fault_mode: str = "known"
    payload: tuple[float, float] = (0.0, 0.0)
    model_error: float = 0.0
    seed: int = 0
    noise: tuple[float, float] = (0.0, 0.0)
    encoder: tuple[int, float | None] = (0, None)
    torque_share: float = 1.0
    estimator: bool = False
    chat_bound: float | None = None
    adapt_leak: float | None = None
    deadzone: float | str | None = None
    stop_error: float | None = None
    governor: bool = False
    anti_windup: bool = False
    fault_nan_at: float | None = None
    boundary_layer: float | str | None = None
    clf: str = "scale-free"
    v_eps: float = 1e-2
    reference_origin: Any = None
    adapt_offset: float | str | None = None
    b_true: Any = None
    peer: str | None = None
    composite: Any = None
    feedback_metric: str = "auto"
    detect_probe: tuple[float, float] | None = None
    detect_payload: float = 0.0


def _reference_nd(ref: Any, m: int) -> Callable[[float], tuple[np.ndarray, ...]] | None:
    if ref is None:
        return None
    if hasattr(ref, "full_nd"):
        return ref.full_nd  # type: ignore[no-any-return]

    def full(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, y, vx, vy, ax, ay = ref.full(t)
        z = (0.0,) if m == 3 else ()
        return (np.array((x, y, *z)), np.array((vx, vy, *z)), np.array((ax, ay, *z)))
    return full


def _controller_model(robot: MjcfRobot, s: ArmSettings) -> mujoco.MjModel:
    """The controller's copy of the model: masses and inertias off by +-model_error."""
    cm = copy.copy(robot.model)  # a deep copy (mj_copyModel)
    if s.model_error > 0.0:
        rng = np.random.default_rng(s.seed)
        f = 1.0 + rng.uniform(-s.model_error, s.model_error, cm.nbody)
        f[0] = 1.0
        cm.body_mass[:] *= f
        cm.body_inertia[:] *= f[:, None]
    return cm


def _joint_noise(s: ArmSettings) -> tuple[tuple[float, float], bool] | None:
    """The sensors' stated noise per joint, ((sigma_q, sigma_qd), velocity measured), or None
    for exact sensing: an encoder's rounding (uniform, std = resolution / sqrt 12) plus the
    position noise; the velocity is measured only by the Gaussian sensor without an encoder
    (an encoder's velocity is a difference of the same positions)."""
    cpr = int(s.encoder[0])
    nq, nv = (float(v) for v in s.noise)
    if not cpr and nq <= 0.0:
        return None
    sq = math.hypot((2.0 * math.pi / cpr) / math.sqrt(12.0) if cpr else 0.0, nq)
    vel = not cpr and nv > 0.0
    return (sq, nv if vel else 0.0), vel


def arm_deadzone(s: ArmSettings, st0: Any, robot: MjcfRobot, dt: float) -> float:
    """The dead zone's radius d0 of ``s.deadzone`` [SI, mixed m and m/s]: the number itself,
    or for ``"auto"`` the rule :func:`~clfadapt.taskspace.guard.deadzone_threshold` in m axes,
    d0 = 3 sqrt(m sigma_p^2 + m sigma_v^2), with the joints' noise seen in task space at the
    start through Jx (:func:`~clfadapt.taskspace.estimator_nd.task_noise`: the largest
    per-axis std, so every axis' noise is at most the one assumed):

    - per joint, sigma_q = hypot(CPR's rounding resolution / sqrt 12, the position noise P);
    - sigma_qd = hypot(the encoder's filtered difference, the velocity noise V), the
      difference of the rounded positions through the first-order filter of time constant
      tau: std (resolution / sqrt 12) sqrt(2 / (1 + alpha)) / (tau + dt), alpha =
      tau / (tau + dt) (the rounding taken as white, the planar encoder's rule,
      :meth:`clfadapt.sim.sensors.EncoderSensor.noise_level`).

    The rule uses the sensors' noise, also with the estimator (whose output is smoother: the
    zone is then wider than it needs to be, never narrower). ConfigurationError with exact
    sensing (the rule would give d0 = 0, a zone that never freezes anything)."""
    from clfadapt.taskspace.estimator_nd import task_noise
    from clfadapt.taskspace.guard import deadzone_threshold

    if s.deadzone != "auto":
        d0 = float(s.deadzone)  # type: ignore[arg-type]
        if not (math.isfinite(d0) and d0 > 0.0):
            raise ConfigurationError(f"the dead zone's radius must be positive, got {d0:g}")
        return d0
    cpr, tau = int(s.encoder[0]), s.encoder[1]
    nq, nv = (float(v) for v in s.noise)
    enc = (2.0 * math.pi / cpr) / math.sqrt(12.0) if cpr else 0.0
    sq = math.hypot(enc, nq)
    sv_enc = 0.0
    if cpr and tau is not None:
        alpha = tau / (tau + dt)
        sv_enc = enc * math.sqrt(2.0 / (1.0 + alpha)) / (tau + dt)
    sv = math.hypot(sv_enc, nv)
    if not (sq > 0.0 or sv > 0.0):
        raise ConfigurationError("the dead zone's rule (3 times the rms of the sensor noise) "
                                 "gives 0 with exact sensing: give --noise, --encoder or "
                                 "its width --deadzone D")
    Jx = st0.Jx[:, robot.dofs]
    return deadzone_threshold(task_noise(Jx, sq), task_noise(Jx, sv), m=robot.m)


def _make_estimator(s: ArmSettings, st0: Any, robot: MjcfRobot, dt: float) -> Any:
    """The filter for the sensors of ``s``, their joint noise seen in task space at the
    start (:func:`~clfadapt.taskspace.estimator_nd.task_noise`): an encoder's rounding
    (uniform, std = resolution / sqrt 12) plus the position noise; the velocity is measured
    only by the Gaussian sensor without an encoder."""
    from clfadapt.sim.estimator_stage import KALMAN_SETTLE_CONTROL
    from clfadapt.taskspace.estimator_nd import KalmanND, task_noise

    joint = _joint_noise(s)
    if joint is None:
        raise ConfigurationError("the estimator needs a sensor with stated noise (noise or "
                                 "encoder): with exact measurements run without it")
    (sq, nv), vel = joint
    Jx = st0.Jx[:, robot.dofs]
    sp = task_noise(Jx, sq)
    sv = task_noise(Jx, nv) if vel else 0.0
    return KalmanND(robot.m, dt, (sp, sv), velocity_measured=vel,
                    settle=KALMAN_SETTLE_CONTROL)


def _make_detector(s: ArmSettings, st0: Any, robot: MjcfRobot, dt: float) -> Any:
    """The detector's fast joint-space filter (d settling in 25 ms, on every joint of the
    mechanism) and the change test (:mod:`clfadapt.taskspace.fault_detect_nd`); with exact
    sensing the filter states a nominal noise of 1e-7 rad and 1e-4 rad/s."""
    from clfadapt.sim.estimator_stage import KALMAN_SETTLE_CONTROL
    from clfadapt.taskspace.estimator import KALMAN_SETTLE
    from clfadapt.taskspace.estimator_nd import KalmanND
    from clfadapt.taskspace.fault_detect_nd import ArmDetector

    joint = _joint_noise(s)
    # exact sensing: a nominal noise (the filter's gain needs one)
    noise, vel = joint if joint is not None else ((1e-7, 1e-4), True)
    # 25 ms, or 8 samples where the step is coarse (a filter cannot settle in 2 samples)
    kf = KalmanND(len(robot.dofs), dt, noise, velocity_measured=vel,
                  settle=max(KALMAN_SETTLE, 8.0 * dt))
    _, H = _motor_directions(st0, robot)
    Md = st0.Mq[np.ix_(robot.dofs, robot.dofs)]
    sig = np.linalg.norm(Md, axis=1) * kf.std()[2]  # per joint: the std of (M_q d^)_i
    drift = DRIFT_SHARE * np.max(np.abs(H), axis=0)  # a share of the largest motor torque there
    settle = max(KALMAN_SETTLE, 8.0 * dt)
    return kf, ArmDetector(dt, sig, drift, hold_s=settle, lag_s=0.6 * settle,
                           long_lag_s=KALMAN_SETTLE_CONTROL, confirm_s=settle,
                           limits=_limit_bands(robot, noise[0]))


def _closed_chain_refusal(robot: MjcfRobot) -> str:
    """Why ``--fault-mode detect`` is refused on a closed chain (``robot.loops``), in one
    line (docs/own-robot.md, "A closed chain"). The change test fits the residual M_q d^ with
    the motors' joint torques h_j = M_q Minv_c B_j^T, which lie in the range of M_q Minv_c:
    r dimensions (the mobility), spanned by the k >= r motors. The residual's other part is
    the loops' constraint acceleration (the centripetal Jdot_c qd term, the soft
    constraints' compliance), which the rigid model does not predict and which says nothing
    of a motor; and within the r dimensions the hidden force's smooth change, which the test
    bounds by a share of a motor's torque alone, is always some combination of the motors'
    directions and with r = 2 often within the fit's tolerance of one (measured on the
    planar manipulator, docs/own-robot.md: the free part of the healthy residual is the
    hidden force's torque to 1e-13, and its change reaches 2.5 thresholds on the circle)."""
    return (f"--fault-mode detect on a closed chain ({len(robot.loops)} connect loops): the "
            f"arm detector fits its residual M_q d^ with the motors' joint torques, which "
            f"span only the {robot.mobility}-dimensional free motions (the mobility, "
            f"{robot.k} motors); the rest is the loops' constraint acceleration, which its "
            f"rigid model does not predict, and within them the hidden force's change, which "
            f"no healthy set bounds, passes for a motor's loss; --fault-mode known works, and "
            f"the planar manipulator's dedicated detector bounds that force (sims/paper.py "
            f"--plant manipulator --fault-mode detect)")


def _limit_bands(robot: MjcfRobot, sigma_q: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The detector's joint limits (:class:`~clfadapt.taskspace.fault_detect_nd.ArmDetector`'s
    ``limits``, its module docstring "A joint at its limit"): per dof of the mechanism, the
    sensed q at or beyond (lo + mu + b, hi - mu - b) is at its limit, [lo, hi] the joint's
    range, mu its ``jnt_margin`` (MuJoCo's limit row exists while the distance to an end is
    below it) and b = K_SIGMA sigma_q the sensing band (sigma_q [rad or m] the joints'
    stated position noise, an encoder's rounding included); (-inf, inf) where the joint has
    no limit. None where no joint of the mechanism has one."""
    from clfadapt.taskspace.fault_detect_nd import K_SIGMA

    mdl = robot.model
    jid = mdl.dof_jntid[robot.dofs]
    lim = mdl.jnt_limited[jid].astype(bool)
    if not lim.any():
        return None
    inner = mdl.jnt_margin[jid] + K_SIGMA * float(sigma_q)
    lo = np.where(lim, mdl.jnt_range[jid, 0] + inner, -np.inf)
    hi = np.where(lim, mdl.jnt_range[jid, 1] - inner, np.inf)
    return lo, hi


def _detect(det_kf: Any, det: Any, q: np.ndarray, qd: np.ndarray, aq_prev: np.ndarray,
            st: Any, ctl: MjcfRobot, bel: tuple[np.ndarray, np.ndarray],
            faults: list[MotorFault], t: float, events: list[tuple[float, str, str]],
            allow: tuple[float, ...] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One sample of the detector and its supervisor: the fast filter on the sensed joints
    (q, qd) with the model's acceleration ``aq_prev`` (n,), the change test on the residual
    M_q d^, and a declared motor set off in the law's health ``bel`` (d, s: changed in
    place) with its ``detected`` event (or a ``not-isolated`` one); (the motors' joint
    torques h (k, n) of this sample, the residual M_q d^ (n,) tested). The Python loop's and
    the compiled step's (:func:`clfadapt.sim.arm_compiled._py_step`). ``allow``: the probe's
    leak allowance per lag (:meth:`~clfadapt.taskspace.preload_nd.ProbeLeak.allowance`), or
    None."""
    eff_bel, stuck_bel = bel
    dofs = ctl.dofs
    det_kf.step(q, qd, aq_prev)
    _, h_dir = _motor_directions(st, ctl)
    Mqd = st.Mq[np.ix_(dofs, dofs)]
    r = Mqd @ det_kf.d
    jd, _, note = det.check(r, h_dir, eff_bel == 0.0, allow, q=q)
    if jd is not None:
        eff_bel[jd], stuck_bel[jd] = 0.0, 0.0
        since = [f.t for f in faults if f.index == jd and f.t <= t + 1e-12]
        after = (f", {1e3 * (t - since[0]):.0f} ms after its fault" if since else
                 " (no fault was injected on it: a false alarm)")
        events.append((t, "detected", f"motor{jd + 1} "
                       f"({ctl.actuator_names()[jd]}) isolated, treated as off" + after))
    elif note is not None:
        events.append((t, "not-isolated", note))
    return h_dir, r


def _model_qdd(st: Any, ctl: MjcfRobot, cd: mujoco.MjData, u: np.ndarray,
               eff_bel: np.ndarray, stuck_bel: np.ndarray) -> np.ndarray:
    """The detector's model of the joint acceleration over the coming step  # (n,) [rad/s^2]:
    Minv_c (B^T (D u + s) - b_q + tf) on the mechanism's dofs, D, s the law's health, with
    dry friction as the moving joints feel it, tf = -fl tanh(qd / FRICTION_V_EPS) (a
    reversal is a step the change test would otherwise see on that joint's own motor
    direction)."""
    tf = -ctl.fric * np.tanh(cd.qvel / FRICTION_V_EPS)
    qdd: np.ndarray = st.Minv @ (st.B.T @ (eff_bel * u + stuck_bel) - st.bq + tf)
    return qdd[ctl.dofs]


def _not_found(events: list[tuple[float, str, str]], faults: list[MotorFault],
               eff_bel: np.ndarray, lost: dict[int, np.ndarray], det: Any, t: np.ndarray,
               names: list[str]) -> None:
    """An event at the end for every injected fault the detector did not find: what the
    change test could have seen of it. ``lost[j]`` (N, n) is the joint torque motor j took
    away, ``(u_j - delivered_j) h_j``, per sample (zero before its fault); its largest change
    over each of the test's lags, in that lag's thresholds, is what the test sees of it with
    everything else smooth: below 1 no lag can see it (a motor that carried little, or
    whose loss grows slower than the drift bound's rate)."""
    from clfadapt.taskspace.fault_detect_nd import ISOLATE_MARGIN

    for f in faults:
        j = f.index
        if eff_bel[j] == 0.0:
            continue
        S = lost[j][:t.size]
        seen, when = 0.0, f.t
        for lag, thr in zip(det.lags, det.thrs, strict=True):
            if S.shape[0] <= lag:
                continue
            n = np.linalg.norm((S[lag:] - S[:-lag]) / thr, axis=1)
            a = int(np.argmax(n))
            if n[a] > seen:
                seen, when = float(n[a]), float(t[a + lag])
        level = float(np.max(np.linalg.norm(S / det.thrs[-1], axis=1))) if S.size else 0.0
        events.append((float(t[-1]), "not-found", (
            f"motor{f.motor} ({names[j]}) {f.kind.value} at {f.t:g} s was not found: the "
            f"torque it took away changed by at most {seen:.2g} thresholds over a lag of the "
            f"change test (at {when:.3f} s; the test sees a change above 1, and isolates "
            f"it at once from {ISOLATE_MARGIN:g}), and reached {level:.2g} long-lag "
            f"thresholds")))


def _motor_directions(st: Any, robot: MjcfRobot) -> tuple[np.ndarray, np.ndarray]:
    """(g (k, n), h (k, n)) on the mechanism's dofs: g_j = (Minv_c B_u^T)_j, the joint
    acceleration of a unit of motor j's normalised command, and h_j = M_q g_j, the joint
    torque it gives the mechanism (for a serial arm B_j^T itself: one joint each)."""
    g = (st.Minv @ st.B.T).T  # (k, nv)
    h = g @ st.Mq  # (k, nv); M_q symmetric
    d = robot.dofs
    return g[:, d], h[:, d]


def _attach_payload(pm: mujoco.MjModel, robot: MjcfRobot, kg: float) -> None:
    """A point mass ``kg`` at the end-effector point, added to its body in ``pm``: the body's
    mass, centre of mass and (parallel-axis, on the principal diagonal: a conservative
    payload) inertia."""
    b = robot._ee_body_id()
    p_local = robot.ee_offset if robot.ee_site < 0 else pm.site_pos[robot.ee_site]
    m0 = float(pm.body_mass[b])
    c0 = pm.body_ipos[b].copy()
    mt = m0 + kg
    c = (m0 * c0 + kg * p_local) / mt
    d0, d1 = c0 - c, p_local - c
    pm.body_mass[b] = mt
    pm.body_ipos[b] = c
    pm.body_inertia[b] += m0 * (d0 @ d0) + kg * (d1 @ d1)


def simulate_arm(robot: MjcfRobot, s: ArmSettings | None = None,
                 progress: Callable[[float], None] | None = None,
                 compiled: bool | str = False) -> SimulationResult:
    """Run the loop of the module docstring; a :class:`SimulationResult` with x (N, 2m),
    tau = u (N, k) (normalised), c_hat (N, m, m) and extras ``ee`` (N, 3), ``x_ref`` (N, m),
    ``qpos`` (N, n), ``force`` (N, k) [actuator force units], ``cond`` (N,).

    ``compiled``: True runs the step compiled (:mod:`clfadapt.sim.arm_compiled`) where it
    takes the run and its kernel is built (else the Python loop, and a background build);
    ``"wait"`` builds the kernel now if need be; ``meta["loop"]`` then says which loop ran
    and why not compiled. False: this Python loop, the readable reference. MuJoCo's warnings
    are not printed: the one of a reset state ends the run's message."""
    said: list[str] = []
    with _engine_warnings(said):
        return _simulate_arm(robot, s or ArmSettings(), progress, compiled, said)


def _metric_gain(s: ArmSettings, G: np.ndarray, sigma: float, dt: float,
                 kappa: float | None = None) -> float | None:
    """The acceleration metric's c (:func:`acceleration_gain`), None in the input metric
    (``auto`` under the paper's law or a peer: the input metric); a ConfigurationError where
    the acceleration metric is asked for and means nothing."""
    if s.feedback_metric == "auto" and (s.clf == "paper" or s.peer is not None):
        return None
    if feedback_metric(G, s.feedback_metric) == "input":
        return None
    if s.clf == "paper":
        raise ConfigurationError("--feedback-metric acceleration needs the scale-free CLF: its "
                                 "c = kappa / (2 P0_22 sigma dt) is the sampled step rule, and "
                                 "the paper's law has no CLF scale from dt (sigma = 1)")
    if s.peer is not None:
        raise ConfigurationError("--feedback-metric acceleration is the law's Sontag feedback "
                                 "metric: a peer controller has no Sontag feedback to take it")
    return acceleration_gain(sigma, dt, s.kappa if kappa is None else kappa)


def _friction_rows(robot: MjcfRobot, s: ArmSettings, st: Any, fm: Any,
                   fdofs: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """The law's ``friction`` at the state st: the friction model's rows (the friction dofs'
    qd = Jbar xdot) and coefficients, else (Jbar, fl) where the cover is on and some joint
    has a frictionloss, else None."""
    if fm is not None:
        return (st.Jbar[fdofs], robot.fric[fdofs])
    return (st.Jbar, robot.fric) if (s.friction_cover and np.any(robot.fric > 0)) else None


def _simulate_arm(robot: MjcfRobot, s: ArmSettings, progress: Callable[[float], None] | None,
                  compiled: bool | str, said: list[str]) -> SimulationResult:
    """:func:`simulate_arm`; ``said`` gathers MuJoCo's warnings."""
    m, k = robot.m, robot.k
    pm = copy.copy(robot.model)  # the plant: the file's model (+ the payload at t_on)
    cm = _controller_model(robot, s)
    pd, cd = mujoco.MjData(pm), mujoco.MjData(cm)
    dt = float(pm.opt.timestep)
    if not (dt > 0.0):
        raise ConfigurationError(f"the model's timestep must be positive, got {dt}")
    robot.set_start(pd)
    # the controller's readout works on its own model
    ctl = MjcfRobot.__new__(MjcfRobot)
    ctl.__dict__.update(robot.__dict__)
    ctl.model = cm
    adr, dofs = robot.qpos_adr, robot.dofs
    x_start = robot.ee_point(pd)[list(robot.axes)]
    off = np.asarray(DEFAULT_OFFSET[:m] if s.target_offset is None else s.target_offset,
                     dtype=float)
    if off.shape != (m,):
        raise ConfigurationError(f"the target offset needs {m} numbers, got {off.size}")
    ref = _reference_nd(s.reference, m)
    target = x_start + (0.0 if ref is not None else off)
    if s.reference_origin is not None:
        org = np.asarray(s.reference_origin, dtype=float)
        if ref is None or org.shape != (m,) or not np.all(np.isfinite(org)):
            raise ConfigurationError(f"the reference origin needs a reference and {m} finite "
                                     f"numbers, got {s.reference_origin!r}")
        x_start = x_start + org  # the path's origin (xr = ref + x_start below)
        target = x_start
    cd.qpos[:] = pd.qpos
    st0 = ctl.state(cd)
    Linv = np.linalg.inv(st0.M)
    G = Linv @ st0.J.T @ st0.J @ Linv
    sigma = s.sigma if s.sigma is not None else clf_scale(G, dt, s.kappa)
    kappa_e = s.kappa  # the acceleration metric's margin (regulation: within the motors)
    if (s.omega is None and ref is None and s.torque_limit
            and _metric_gain(s, G, sigma, dt) is not None):
        kappa_e = authority_kappa(st0, -off, dt, s.kappa, float(s.torque_share),
                                  robot.limited)
    c_acc = _metric_gain(s, G, sigma, dt, kappa_e)  # None: the input metric
    G_fb = G if c_acc is None else c_acc * np.eye(m)  # feedback_G
    # the gain rules' J_u^T J_u = Lambda G_fb Lambda: J_u itself, or sqrt(c) Lambda
    J_fb = st0.J if c_acc is None else math.sqrt(c_acc) * st0.M
    omega = s.omega if s.omega is not None else omega_rule(G_fb, dt, kappa_e)
    tt = np.linspace(0.0, s.duration, 2001)
    path = [ref(float(t)) for t in tt] if ref is not None else []
    size = (max(float(np.max([np.linalg.norm(p[0]) for p in path])), 1e-12) if path
            else float(np.linalg.norm(off)))
    if size < 1e-6 * float(pm.stat.extent):  # a task of zero size: the robot's scale
        size = 0.05 * float(pm.stat.extent)
    stop_error = 5.0 * size if s.stop_error is None else float(s.stop_error)
    if s.gamma is None:
        if ref is not None:
            v = max(float(np.max([np.linalg.norm(p[1]) for p in path])), 1e-9)
        else:  # regulation: the sliding mode's speed omega/3 |X1(0)|
            v = omega / 3.0 * size
        v = max(v, 1e-6)
        gamma: Any = gamma_rule(J_fb, v, s.gamma_rate)
    else:
        gamma = s.gamma
    C = arm_c_true(m, s.case) if s.c_true is None else np.asarray(s.c_true, dtype=float)
    kf = _make_estimator(s, st0, robot, dt) if s.estimator else None
    if s.clf not in CLF_FORMS:
        raise ConfigurationError(f"the arm's CLF must be one of {', '.join(CLF_FORMS)}, got "
                                 f"{s.clf!r}")
    paper = s.clf == "paper"
    fm = robot.friction_model(s.v_eps) if robot.friction == "model" else None
    fdofs = robot.friction_dofs()
    gamma_b, g_b, off_bound = None, None, None
    if s.adapt_offset is not None:
        # auto: the law's own omega within the sampled loop's bound on the law's path (the
        # paper's law: its P, omega = 1)
        if s.adapt_offset == "auto" and s.clf != "paper":
            e_max, t_e = offset_path_ratio(ctl, ref, x_start, target, omega, J_fb, c_acc,
                                           float(s.posture), s.duration)
            ev_fb = np.linalg.eigvalsh(0.5 * (G_fb + G_fb.T))
            # the slowest mode's step (k <= 1: a smaller k gives a smaller, safe Q*)
            k_min = min(1.0, kappa_e * float(ev_fb[0] / ev_fb[-1]))
            q_star = offset_rate_bound(k_min, omega * dt / 3.0)
            off_bound = {"e_max": e_max, "t_e_max": t_e, "q_star": q_star,
                         "rate_bound": q_star / (dt * e_max)}
            g_b = min(omega, off_bound["rate_bound"])
        else:
            g_b = 1.0 if s.adapt_offset == "auto" else float(s.adapt_offset)
        if not (math.isfinite(g_b) and g_b > 0.0):
            raise ConfigurationError(f"the offset's adaptation rate must be positive [1/s], "
                                     f"got {s.adapt_offset!r}")
        # the law's own J: normalised, or (the paper's law) in the actuators' force units
        J_law = st0.J / robot.force_range[:, None] if s.clf == "paper" else J_fb
        gamma_b = offset_gain(J_law, g_b)
    b_true = np.zeros(m) if s.b_true is None else np.asarray(s.b_true, dtype=float)
    if b_true.shape != (m,) or not np.all(np.isfinite(b_true)):
        raise ConfigurationError(f"the hidden offset b needs {m} finite numbers [N], got "
                                 f"{s.b_true!r}")
    dis = None if kf is None else kf.disturbance
    d0 = None if s.deadzone is None else arm_deadzone(s, st0, robot, dt)
    def make_law(bl: float | None) -> TaskSpaceLawND:
        if paper:  # the dedicated path's law: the paper's P, J in force units, Prop. 1 / ff
            return TaskSpaceLawND(m=m, P=paper_P(m), gamma=gamma, robust=s.robust,
                                  feedforward=ref is not None, chat_bound=s.chat_bound,
                                  leak=s.adapt_leak, deadzone=d0,
                                  chat_step=dt if s.chat_bound is not None else None,
                                  boundary_layer=bl, disturbance=dis,
                                  friction_model=fm, gamma_b=gamma_b)
        return TaskSpaceLawND(m=m, scale=sigma, omega=omega, gamma=gamma, robust=s.robust,
                              chat_bound=s.chat_bound, leak=s.adapt_leak, deadzone=d0,
                              chat_step=dt if s.chat_bound is not None else None,
                              boundary_layer=bl,
                              gain_cap=(friction_gain_cap(G, s.kappa)
                                        if s.friction_cover and np.any(robot.fric > 0)
                                        else None),
                              disturbance=dis, friction_model=fm, gamma_b=gamma_b,
                              acceleration_gain=c_acc)

    bl_rule: Any = None  # the rule's numbers (boundary_layer="auto" or "rest")
    if s.boundary_layer in ("auto", "rest"):
        law = make_law(None)
        fr0 = _friction_rows(robot, s, st0, fm, fdofs)
        if fr0 is not None and s.peer is None:
            J0 = st0.J / robot.force_range[:, None] if paper else st0.J
            if s.boundary_layer == "auto":
                bl_rule = _memo(layer_width, law, st0.M, J0, fr0, dt)
            else:  # the friction rows' torque of the command: B^T u on their dofs
                Bu = st0.B / robot.force_range[:, None] if paper else st0.B
                rows = slice(None) if fm is None else fdofs
                bl_rule = _memo(rest_width, law, st0.M, J0, fr0, dt, Bu[:, rows].T)
            law = make_law(bl_rule.width if bl_rule.width > 0.0 else None)
    else:
        if s.boundary_layer is not None and not isinstance(s.boundary_layer,
                                                           (int, float, np.floating)):
            raise ConfigurationError(f"the boundary layer must be a positive width [model "
                                     f"length], 'auto', 'rest' or None, got "
                                     f"{s.boundary_layer!r}")
        law = make_law(s.boundary_layer)
    if paper:
        r_in = robot.force_range[:, None]
        sigma, omega = 1.0, 1.0
    k_comp = composite_gain(s, kf, path) if s.composite is not None else None
    ct = cp = None  # computed torque; PD+ or Slotine-Li (with C_cor from the engine)
    if s.peer is not None:
        ct, cp = _make_peer(robot, s, C, omega, st0, size if ref is None else None, path)
        shadow = mujoco.MjData(cm)  # christoffel_nd's private data
    a_prev = np.zeros(m)
    if s.fault_mode == "detect" and robot.loops:  # the residual test is unsound there
        raise ConfigurationError(_closed_chain_refusal(robot))
    det_kf, det = (_make_detector(s, st0, robot, dt) if s.fault_mode == "detect"
                   else (None, None))
    aq_prev = np.zeros(len(dofs))
    lim = robot.limited if s.torque_limit else np.zeros(k, dtype=bool)
    share = float(s.torque_share)
    if not (math.isfinite(share) and 0.0 < share <= 1.0):
        raise ConfigurationError(f"the torque share must be in (0, 1], got {share}")
    probe = _arm_probe(s, k, m, dt, share if np.any(lim) else None)
    # its allowance (a model error, a payload's bound)
    leak = _probe_leak(s, probe, det_kf, det, dt, cm, robot)
    allow = None
    clip = [False]  # the governor's flag: the last command asked an actuator beyond its limit
    gov = None
    if s.governor:
        if ref is None:
            raise ConfigurationError("--governor needs --reference: a fixed target has no "
                                     "speed to scale")
        if not np.any(lim):
            raise ConfigurationError("--governor needs actuators with a limit (a ctrlrange "
                                     "or forcerange, and the torque limit on): nothing clips")
        from clfadapt.sim.governor import TimeScaledND

        gov = TimeScaledND(ref, lambda: clip[0], dt)
        ref = gov
    n_steps = round(s.duration / dt)
    N = n_steps + 1
    nq = len(adr)
    T = np.zeros(N)
    X = np.zeros((N, 2 * m))
    U = np.zeros((N, k))
    F = np.zeros((N, k))
    CH = np.zeros((N, m, m))
    V = np.zeros(N)
    W = np.zeros(N)
    A = np.zeros(N)
    BE = np.zeros(N)
    SAT = np.zeros(N, dtype=bool)
    EE = np.zeros((N, 3))
    XR = np.zeros((N, m))
    QP = np.zeros((N, nq))
    CO = np.zeros(N)
    bids = body_ids(pm)
    BPOS = np.zeros((N, len(bids), 3))
    BQ = np.zeros((N, len(bids), 4))
    XR3 = np.zeros((N, 3))
    XM = np.zeros((N, 2 * m))  # the measured error (X1, X2)
    XE = np.zeros((N, 2 * m)) if kf is not None else None
    c_hat = np.zeros((m, m))
    BH = np.zeros((N, m)) if gamma_b is not None else None  # b_hat of every sample
    b_hat = np.zeros(m) if gamma_b is not None else None
    eff_true, stuck_true = np.ones(k), np.zeros(k)
    eff_bel = np.ones(k)
    stuck_bel = np.zeros(k)
    events: list[tuple[float, str, str]] = []
    faults = sorted(s.faults, key=lambda f: (f.t, f.motor))
    for f in faults:
        if not 1 <= f.motor <= k:
            raise ConfigurationError(f"fault {f.spec()}: no motor {f.motor} (the arm drives "
                                     f"motors 1..{k}: {', '.join(robot.actuator_names())})")
    if s.fault_mode not in ("none", "known", "detect"):
        raise ConfigurationError(f"fault mode {s.fault_mode!r} on an arm: none, known or "
                                 "detect")
    # with the detector: per faulted motor, the joint torque it takes away (N, n)
    # (one array, (N, faulted motors, n), that the compiled step fills as well)
    fidx = list(dict.fromkeys(f.index for f in faults)) if det is not None else []
    LOST = np.zeros((N, len(fidx), len(dofs)))
    lost = {j: LOST[:, a] for a, j in enumerate(fidx)}
    RES = np.zeros((N, len(dofs) if det is not None else 0))  # the residual M_q d^ tested
    fi = 0
    kg, t_pay = (float(s.payload[0]), float(s.payload[1]))
    pay_on = False
    rng = np.random.default_rng(s.seed)
    noise_q, noise_v = (float(v) for v in s.noise)
    cpr, tau_f = int(s.encoder[0]), s.encoder[1]
    q_prev: np.ndarray | None = None
    v_filt = np.zeros(len(adr))
    u_last = np.zeros(k)
    q_post = robot.q_start.copy()
    limit_seen: set[int] = set()
    jac3 = np.zeros((3, pm.nv))
    jr = np.zeros((3, pm.nv))
    ax = list(robot.axes)
    status, message = "completed", ""
    qres = (2.0 * math.pi / cpr) if cpr else 0.0
    i = 0
    nan_from = math.inf if s.fault_nan_at is None else float(s.fault_nan_at)
    bad, bad1, unwritten = _bad_state(pd, _BAD), _bad_state(pd, _STEP1_BAD), False
    t0 = time.perf_counter()
    loop_note, compiled_ran = None, False  # the compiled step's hook (arm_compiled.py)
    if compiled:
        from clfadapt.sim import arm_compiled

        why = arm_compiled.unsupported(robot, s)
        loop_note = (f"compiled step does not take {why} yet" if why is not None
                     else arm_compiled.ready(compiled == "wait"))
        if loop_note is None:
            rows = {"T": T, "X": X, "XM": XM, "U": U, "F": F, "CH": CH, "V": V, "W": W,
                    "A": A, "BE": BE, "SAT": SAT, "EE": EE, "XR": XR, "QP": QP, "CO": CO,
                    "BPOS": BPOS, "BQ": BQ, "XR3": XR3, **({} if XE is None else {"XE": XE}),
                    **({} if BH is None else {"BH": BH}),
                    **({} if det is None else {"RES": RES})}
            i, status, message = arm_compiled.run(arm_compiled.ArmRun(
                robot, s, pm, pd, cm, cd, ctl, law, C, ref, x_start, target, stop_error, lim,
                share, q_post, rows, bids, events, progress, kf,
                None if det is None else (det_kf, det, LOST, fidx, faults),
                (eff_bel, stuck_bel), b_true, ct, cp, shadow if cp is not None else None,
                k_comp, said=said, probe=probe, leak=leak))
            compiled_ran = True
    for i in range(0 if compiled_ran else N):  # none after a compiled run (i: its last)
        t = i * dt
        while fi < len(faults) and faults[fi].t <= t + 1e-12:
            _apply_fault(faults[fi], t, robot, s.fault_mode, u_last,
                         (eff_true, stuck_true, eff_bel, stuck_bel), events)
            fi += 1
        if kg > 0.0 and not pay_on and t >= t_pay - 1e-12:
            _attach_payload(pm, robot, kg)
            pay_on = True
            events.append((t, "payload", f"{kg:g} kg attached at the end effector"))
        if robot.rk4:  # no step1/step2 split: the command is held over the RK4 step
            mujoco.mj_forward(pm, pd)
        else:
            mujoco.mj_step1(pm, pd)
            if _bad_state(pd, _STEP1_BAD) != bad1:  # the previous step made it: this
                # sample is MuJoCo's reset state, not the run's
                status, message = "diverged", _reset_message(max(i - 1, 0) * dt, said)
                unwritten = True
                break
        # sensing: joint positions (encoders, noise) and velocities
        q = pd.qpos[adr].copy()
        qd = pd.qvel[dofs].copy()
        if qres:
            q = np.round(q / qres) * qres
            if tau_f is not None:  # the quantised positions' difference, filtered
                raw = np.zeros_like(q) if q_prev is None else (q - q_prev) / dt
                a_f = dt / (tau_f + dt)
                v_filt = v_filt + a_f * (raw - v_filt)
                qd = v_filt.copy()
            q_prev = q.copy()
        if noise_q:
            q = q + rng.normal(0.0, noise_q, nq)
        if noise_v:
            qd = qd + rng.normal(0.0, noise_v, len(dofs))
        cd.qpos[adr] = q
        cd.qvel[dofs] = qd
        try:
            st = ctl.state(cd)
        except SingularConfigurationError as exc:
            status, message = "diverged", f"stopped at t = {t:.4f} s: {exc}"
            break
        x_true = robot.ee_point(pd)
        if ref is not None:
            xr, vr, ar = ref(t)
            xr = xr + x_start
        else:
            xr, vr, ar = target, np.zeros(m), np.zeros(m)
        X1m, X2m = st.x - xr, st.xd - vr  # what the sensors say
        if kf is not None:
            X1, X2 = kf.step(X1m, X2m, a_prev)
        else:
            X1, X2 = X1m, X2m
        if leak is not None:  # the probe's leak: the detector's allowance at this sample
            leak.step()
            allow = _leak_allowance(leak, st, dofs, det, ctl, cd)
        if det is not None:  # the joint acceleration the model misses, its change test
            h_dir, RES[i] = _detect(det_kf, det, q, qd, aq_prev, st, ctl,
                                    (eff_bel, stuck_bel), faults, t, events, allow)
        law.set_health(eff_bel if np.any(eff_bel < 1.0) else None,
                       stuck_bel if np.any(stuck_bel != 0.0) else None)
        fr = _friction_rows(robot, s, st, fm, fdofs)
        if ct is not None:  # the peer instead of the law: u of minimum norm, W = X^T P X
            u = ct.command(ct.force(X1, X2, vr, ar, st.M, st.bias), st.J, eff_bel, stuck_bel)
            out = _PeerOut(ct.W(X1, X2), np.zeros((m, m)))
        elif cp is not None:  # PD+ / Slotine-Li: C_cor at the sensed q and xdot
            Fp, cdot, Vp = cp.step(X1, X2, vr, ar, st.M, st.bias,
                                   coriolis_nd(christoffel_nd(ctl, cd, shadow), st.xd), c_hat)
            u = least_norm_command(Fp, st.J, eff_bel, stuck_bel)
            out = _PeerOut(Vp, cdot)
        elif paper:  # the law in force units: tau = r u
            out = law(X1, X2, vr, ar, st.M, st.J / r_in, st.bias, c_hat, friction=fr,
                      b_hat=b_hat)
            u = out.tau / robot.force_range
        else:
            out = law(X1, X2, vr, ar, st.M, st.J, st.bias, c_hat, friction=fr, b_hat=b_hat)
            u = out.tau
        if k_comp is not None:  # Chat' -= (g_c / v^2) e u^T (module docstring)
            e_c = composite_error(st, kf.disturbance(), qd, ctl, s.v_eps)
            u_c = X2 + vr
            out = out._replace(c_hat_dot=out.c_hat_dot - k_comp[0] / (k_comp[1] + u_c @ u_c)
                               * np.outer(e_c, u_c))
        if s.posture > 0.0 and k > m:
            u = _null_space(ctl, cd, st, u, q_post, s.posture, eff_bel)
        if probe is not None:  # the detector's probe: +-a along null((D J_u)^T)
            u_law = u
            u = probe.apply(i, u, st.J, eff_bel, lim, share)
            if leak is not None:  # its joint torque (the limit below scales no probed u)
                leak.push(st.B.T @ (eff_bel * (u - u_law)))
        sat = out.saturated
        if np.any(lim):
            ratio = float(np.max(np.abs(u[lim]))) / share
            clip[0] = ratio > 1.0
            if ratio > 1.0:
                u = u / ratio
                sat = True
        frozen = s.anti_windup and clip[0]  # the command asked a motor beyond its limit
        cw = (out.V if ct is not None else cp.W(out.V, c_hat, C) if cp is not None
              else law.W(out.V, c_hat, C) if b_hat is None
              else law.W(out.V, c_hat, C, b_hat, b_true))
        if not np.all(np.isfinite(u)):  # before the engine sees it (it would reset itself)
            status, message = "diverged", f"NaN or Inf in the command at t = {t:.4f} s"
            break
        if kf is not None:  # the model's error acceleration over the coming step
            Fc = (st.J.T @ (eff_bel * u + stuck_bel) - st.bias
                  - (C if ct is not None else c_hat) @ (X2 + vr))  # the oracle knows C
            if b_hat is not None:  # the modelled offset too
                Fc = Fc - b_hat
            a_prev = np.linalg.solve(st.M, Fc) - ar
        if det is not None:  # the model's joint acceleration over the coming step
            aq_prev = _model_qdd(st, ctl, cd, u, eff_bel, stuck_bel)
        # actuation: what the motors really give
        u_act = eff_true * u + stuck_true
        for j, L_j in lost.items():  # the joint torque each faulted motor takes away
            L_j[i] = (u[j] - u_act[j]) * h_dir[j]
        u_last = u
        pd.ctrl[robot.actuators] = robot.ctrl_for(pd, u_act)
        # hidden force -C xdot at the end effector
        mujoco.mj_jac(pm, pd, jac3, jr, x_true, robot._ee_body_id())
        xdot_true = (jac3 @ pd.qvel)[ax]
        fh = np.zeros(3)
        fh[ax] = -C @ xdot_true
        if s.b_true is not None:  # the hidden constant offset
            fh[ax] = fh[ax] - b_true
        if t >= nan_from:  # the fault injection: the hidden force is NaN from then on
            fh[:] = math.nan
        pd.qfrc_applied[:] = jac3.T @ fh
        T[i], X[i, :m], X[i, m:] = t, x_true[ax] - xr, xdot_true - vr  # the true error
        XM[i, :m], XM[i, m:] = X1m, X2m
        if XE is not None:
            XE[i, :m], XE[i, m:] = X1, X2
        U[i], F[i], CH[i] = u, robot.force_range * u_act, c_hat
        if BH is not None:
            BH[i] = b_hat
        V[i], W[i], A[i], BE[i], SAT[i] = out.V, cw, out.a, out.beta, sat
        EE[i], XR[i], QP[i], CO[i] = x_true, xr, pd.qpos[adr], st.cond
        BPOS[i], BQ[i] = pd.xpos[bids], pd.xquat[bids]
        XR3[i] = x_true
        XR3[i, ax] = xr
        if not np.all(np.isfinite(u)) or not np.all(np.isfinite(X1)):
            status, message = "diverged", f"NaN in the state or command at t = {t:.4f} s"
            break
        if float(np.linalg.norm(X1)) > stop_error:
            status, message = ("diverged", f"runaway: |x - x_d| = {np.linalg.norm(X1):.4g} > "
                               f"{stop_error:.4g} at t = {t:.4f} s")
            break
        if st.cond > 10.0 * ARM_COND_MAX:
            status, message = ("diverged", f"near a singularity: cond(J) = {st.cond:.3g} at "
                               f"t = {t:.4f} s")
            break
        for j in robot.joint_limit_hits(pd):
            if j not in limit_seen:
                limit_seen.add(j)
                events.append((t, "joint-limit", f"joint {robot.joint_name(j)} reached its "
                               f"limit"))
        if i == N - 1:
            break
        if robot.rk4:
            mujoco.mj_step(pm, pd)
        else:
            mujoco.mj_step2(pm, pd)
        if _bad_state(pd, _BAD) != bad:  # MuJoCo reset the state in this step
            status, message = "diverged", _reset_message(t, said)
            break
        bad1 = _bad_state(pd, _STEP1_BAD)
        if not frozen:  # the anti-windup: Chat (and b_hat) held on a clipped sample
            c_hat = c_hat + dt * out.c_hat_dot
            if b_hat is not None:
                b_hat = b_hat + dt * out.b_hat_dot
        if progress is not None and i % 1000 == 0:
            progress(t)
    n = i + (0 if unwritten else 1)
    if status == "diverged" and faults:  # a fall the start pose predicted: named
        fell = [fa for fa in gravity_unheld(robot, faults) if fa.fault.t <= n * dt + 1e-12]
        if fell:
            fa = fell[0]
            message += (f" (predicted at the start: motor{fa.fault.motor} "
                        f"({robot.actuator_names()[fa.fault.index]}) {fa.fault.kind.value} at "
                        f"{fa.fault.t:g} s left {fa.torque:.3g} {fa.unit} of gravity on joint "
                        f"{fa.joint} that no other actuator can produce: the arm fell)")
    if det is not None:
        _not_found(events, faults, eff_bel, lost, det, T[:n], robot.actuator_names())
    if gov is not None:  # where the path slowed and caught up, in time order
        events = sorted([*events, *((t_, kind, msg) for t_, kind, _, msg in gov.events)],
                        key=lambda e: e[0])
    wall = time.perf_counter() - t0
    meta = {"plant": "arm", "model": str(robot.path), "ee": robot.ee, "m": m, "k": k,
            "axes": "".join("xyz"[a] for a in robot.axes), "dt": dt, "sigma": sigma,
            "gamma": np.asarray(law.gamma_matrix).tolist(), "kappa": s.kappa, "omega": omega,
            "actuators": robot.actuator_names(), "force_range": robot.force_range.tolist(),
            "clf": s.clf, "friction": robot.friction,
            **({} if c_acc is None else {"feedback_metric": "acceleration",
                                         "acceleration_gain": c_acc}),
            **({} if s.feedback_metric != "auto" or s.clf == "paper" or s.peer is not None
               else {"metric_auto": {"chose": "input" if c_acc is None else "acceleration",
                                     "cond_G": _cond_G(G), "cap": COND_G_CAP}}),
            "start": robot.start_source, "q_start": robot.q_start.tolist(),
            "x_start": x_start.tolist(), "target": target.tolist(),
            "reference": getattr(s.reference, "spec", None), "events": events,
            "governor": None if gov is None else gov.summary(),
            "payload": list(s.payload), "model_error": s.model_error,
            **({} if not s.detect_payload > 0.0 else {"detect_payload": s.detect_payload}),
            "noise": list(s.noise), "encoder": list(s.encoder),
            "faults": [f.spec() for f in faults], "torque_share": share,
            "fault_mode": s.fault_mode, "duration": s.duration, "case": s.case,
            "anti_windup": bool(s.anti_windup),
            "adapt_guard": "none" if s.peer is not None
            else _guard_words(law),
            "peer": s.peer,  # None: the law
            **({} if s.peer is None else {"peer_gains": {"kp": (ct or cp).kp,
                                                         "kd": (ct or cp).kd}}),
            "deadzone": d0,  # the dead zone's radius on |X| (None: none)
            # the friction cover's boundary layer [model length] (None: the exact cover) and,
            # from a rule (boundary_layer="auto" or "rest"), its numbers
            "boundary_layer": None if law._bl2 is None else law.boundary_layer,
            **({} if s.boundary_layer not in ("auto", "rest") else {"boundary_layer_rule": None
                if bl_rule is None else {"rule": s.boundary_layer, **bl_rule._asdict()}}),
            "adapt_offset": g_b,  # the offset's rate g_b [1/s] (None: off)
            # auto: the path's e_max [-], when [s], Q* [-] and the bound Q* / (dt e_max) [1/s]
            **({} if off_bound is None else {"offset_bound": off_bound}),
            "composite": None if k_comp is None else k_comp[0],  # g_c [1/s] (None: off)
            **({} if probe is None else {"detect_probe": probe.summary()}),
            **({} if k_comp is None else {"composite_v2": k_comp[1]}),  # v^2 [m^2/s^2]
            **({} if gamma_b is None else {"gamma_b": gamma_b.tolist(),
                                           "b_true": b_true.tolist()}),
            "estimator": None if kf is None else
            f"kalman (p{', v' if kf.velocity_measured else ''} measured, task noise "
            f"{kf.noise[0]:.3g}{f', {kf.noise[1]:.3g}' if kf.velocity_measured else ''})",
            "joint_names": [robot.joint_name(int(j)) for j in robot.joints],
            "wall_s": wall,
            **({} if not compiled else {"loop": "compiled" if loop_note is None
                                        else f"python ({loop_note})"})}
    cut = slice(0, n)
    return SimulationResult(
        t=T[cut], x=X[cut], tau=U[cut], c_hat=CH[cut], V=V[cut], W=W[cut], a=A[cut],
        beta=BE[cut], saturated=SAT[cut], c_true=C, status=status, message=message,
        extras={"ee": EE[cut], "x_ref": XR[cut], "qpos": QP[cut], "force": F[cut],
                "cond": CO[cut], "body_ids": bids, "body_pos": BPOS[cut],
                "body_quat": BQ[cut], "x_ref3": XR3[cut], "x_meas": XM[cut],
                **({} if XE is None else {"x_est": XE[cut]}),
                **({} if BH is None else {"b_hat": BH[cut]}),
                **({} if det is None else {"residual": RES[cut]})}, meta=meta)


class _PeerOut(NamedTuple):
    """What the loop reads of a peer's sample (the law's output's fields)."""

    V: float
    c_hat_dot: np.ndarray
    a: float = math.nan
    beta: float = math.nan
    saturated: bool = False
    b_hat_dot: None = None


def composite_gain(s: ArmSettings, kf: Any, path: list[Any]) -> tuple[float, float]:
    """(g_c [1/s], v^2 [m^2/s^2]) of the composite adaptation (module docstring, "The
    composite adaptation"): g_c = ``s.composite`` (``"auto"``: the planar law's
    COMPOSITE_RATE), v the reference's top speed over ``path``; ConfigurationError (one
    line, why) where it has no meaning."""
    from clfadapt.taskspace.law import COMPOSITE_RATE

    if kf is None:
        raise ConfigurationError("--composite drives Chat by the estimator's prediction "
                                 "error: it needs --estimator kalman")
    if not path:
        raise ConfigurationError("--composite sets its gain from the reference's speed "
                                 "(g_c / v^2): give a moving --reference")
    if s.chat_bound is not None or s.adapt_leak is not None or s.deadzone is not None:
        raise ConfigurationError("--composite on an arm is added after the law's guard, whose "
                                 "map (projection, leak, dead zone) acts on the gradient's "
                                 "rate only: its bound on Chat would not hold")
    g = COMPOSITE_RATE if s.composite == "auto" else float(s.composite)
    if not (math.isfinite(g) and g > 0.0):
        raise ConfigurationError(f"the composite adaptation's rate must be positive [1/s], "
                                 f"got {s.composite!r}")
    v = max(float(np.max([np.linalg.norm(p[1]) for p in path])), 1e-9)
    return g, v * v


def composite_error(st: Any, d_hat: np.ndarray, qd: np.ndarray, robot: MjcfRobot,
                    v_eps: float) -> np.ndarray:
    """e = Lambda d^ - Jbar^T tau_nom(qd)  # (m,) [N]: the filter's prediction error with
    the joints' nominal friction removed, tau_nom = -(fl tanh(qd / v_eps) [+ b qd where the
    robot's damping is left to the model]) at the sensed joint velocities ``qd`` (n,)
    [rad/s or m/s] of the mechanism's dofs; ``d_hat`` (m,) [m/s^2]."""
    dofs = robot.dofs
    tau = -robot.fric[dofs] * np.tanh(qd / v_eps)
    if robot.friction == "model":
        tau = tau - robot.model.dof_damping[dofs] * qd
    return st.M @ d_hat - st.Jbar[dofs].T @ tau


def check_peer(robot: MjcfRobot, s: ArmSettings) -> None:
    """ConfigurationError (one line, why) when ``s.peer`` cannot run on ``robot`` with ``s``
    (:func:`~clfadapt.taskspace.tracking_peers.arm_peer_refusal`, and what only the law
    has); the command line calls it before anything is written."""
    from clfadapt.taskspace.tracking_peers import arm_peer_refusal

    why = arm_peer_refusal(str(s.peer), robot.m, int(robot.mobility), bool(robot.loops))
    if why is not None:
        raise ConfigurationError(why)
    for on, what in ((s.clf != "scale-free", "the paper's CLF"),
                     (s.adapt_offset is not None, "the adaptive offset"),
                     (s.chat_bound is not None or s.adapt_leak is not None
                      or s.deadzone is not None, "an adaptation guard"),
                     (s.composite is not None, "the composite adaptation")):
        if on:
            raise ConfigurationError(f"--peer {s.peer} replaces the law, and with it "
                                     f"{what}: the oracle knows C and adapts nothing")


def _make_peer(robot: MjcfRobot, s: ArmSettings, C: np.ndarray, omega: float, st0: Any,
               size: float | None, path: list[Any]) -> tuple[Any, Any]:
    """(computed torque, None) or (None, PD+ or Slotine-Li) for ``s.peer`` at gain scale
    omega (:func:`check_peer` first). Slotine-Li's Gamma (``s.gamma`` when given) is
    ``g omega Lambda0 / v^2``: with Lambda s' ~ -K_D s + Ctilde r, K_D = omega Lambda0, s
    follows K_D^-1 Ctilde r and Ctilde' = -Gamma s r^T = -g Ctilde r r^T / v^2, the rate g =
    ``gamma_rate`` [1/s] at the speed v (the reference's top speed; in regulation omega
    ``size``)."""
    from clfadapt.taskspace.tracking_peers import ComputedTorqueND, PDPlusND, SlotineLiND

    check_peer(robot, s)
    if s.peer == "computed-torque":
        return ComputedTorqueND(C, omega), None
    if s.peer == "pd":
        return None, PDPlusND(st0.M, omega)
    if s.gamma is not None:
        g = np.asarray(s.gamma, dtype=float)
        gam = g * np.eye(robot.m) if g.ndim == 0 else g
    else:
        v = (max(float(np.max([np.linalg.norm(p[1]) for p in path])), 1e-9) if size is None
             else omega * size)
        gam = s.gamma_rate * omega * st0.M / max(v, 1e-6) ** 2
    return None, SlotineLiND(st0.M, omega, gam,
                             regressor="xdot" if s.peer == "slotine-li-x2" else "qr")


def _guard_words(law: TaskSpaceLawND) -> str:
    """The law's adapt guards in words (meta["adapt_guard"], the summary's row)."""
    words = []
    if law.chat_bound is not None:
        words.append(f"projection, ||Chat||_F <= {law.chat_bound:g}")
    if law.leak is not None:
        words.append(f"sigma-modification, sigma = {law.leak:g} /s")
    if law.deadzone is not None:
        words.append(f"dead zone, |X| < {law.deadzone:.3g}")
    return "; ".join(words) or "none"


def _apply_fault(f: MotorFault, t: float, robot: MjcfRobot, mode: str, u_last: np.ndarray,
                 health: tuple[np.ndarray, ...], events: list[tuple[float, str, str]]) -> None:
    """Fault f at t: the plant's health (eff_true, stuck_true: off = 0, stuck = the command
    of the step before, gain = G times) and, with ``known``, the controller's (eff_bel,
    stuck_bel), all four in ``health`` changed in place; its event."""
    eff_true, stuck_true, eff_bel, stuck_bel = health
    j = f.index
    nm = robot.actuator_names()[j]
    if f.kind is FaultKind.OFF:
        eff_true[j], stuck_true[j] = 0.0, 0.0
    elif f.kind is FaultKind.STUCK:
        eff_true[j], stuck_true[j] = 0.0, float(u_last[j])
    else:
        eff_true[j], stuck_true[j] = f.gain, 0.0
    events.append((t, "fault", f"motor{f.motor} ({nm}) {f.kind.value}"
                   + (f" at u = {stuck_true[j]:.4g}" if f.kind is FaultKind.STUCK
                      else f" G = {f.gain:g}" if f.kind is FaultKind.GAIN else "")))
    if mode == "known":
        eff_bel[j], stuck_bel[j] = eff_true[j], stuck_true[j]


def _arm_probe(s: ArmSettings, k: int, m: int, dt: float, share: float | None) -> Any:
    """The detector's probe of ``s.detect_probe`` (:class:`~clfadapt.taskspace.preload_nd.
    ArmProbe`), or None; ConfigurationError for a probe the run cannot take, with its reason
    (``share``: the limited actuators' share, None without a limit)."""
    pb = s.detect_payload
    if not (isinstance(pb, (int, float)) and math.isfinite(pb) and pb >= 0.0):
        raise ConfigurationError(f"--detect-payload must be a non-negative finite mass [kg], "
                                 f"got {pb}")
    if s.detect_probe is None:
        if pb > 0.0:
            raise ConfigurationError("--detect-payload on an arm is the bound on the payload's "
                                     "mass that the probe's leak allowance takes: it needs "
                                     "--detect-probe (the arm's detector is otherwise a "
                                     "change test only, with a payload's smooth force in its "
                                     "drift bound)")
        return None
    from clfadapt.taskspace.preload import parse_probe
    from clfadapt.taskspace.preload_nd import ArmProbe, probe_refusal

    a, f = parse_probe(tuple(s.detect_probe), dt)
    why = probe_refusal(s.fault_mode, float(s.payload[0]), k, m, a,
                        1.0 if share is None else share, float(s.detect_payload))
    if why is not None:
        raise ConfigurationError(why)
    return ArmProbe(a, f, dt)


def _null_space(ctl: MjcfRobot, cd: mujoco.MjData, st: Any, u: np.ndarray, q_post: np.ndarray,
                omega: float, eff: np.ndarray) -> np.ndarray:
    """The command with the law's task force and a chosen null-space motion  # (k,).

    The law fixes only the task force J_u^T D u (Theorem 1 sees nothing else). Of the
    commands that give it, u + Z y with Z a basis of null((D J_u)^T), this one makes the
    null-space acceleration ``N qdd`` (N = I - Jbar Jx, which changes no task acceleration)
    follow a joint-space PD to the start pose with gravity and the other joint forces
    cancelled, in least squares::

        N Minv_c (B_u^T D u - b_q) = N (omega^2 (q_0 - q) - 2 omega qd)

    (the operational-space controllers' null-space posture, here with the law's own
    allocation kept in the task). Without it, the null-space share of gravity and of the
    least-norm command drifts the joints of a redundant arm to their limits. Directions of
    null((D J_u)^T) that move nothing (a redundantly actuated closed chain's internal force)
    keep the law's least-norm command (the pseudo-inverse's cut-off)."""
    nv = ctl.model.nv
    DJ = eff[:, None] * st.J  # (k, m)
    q_full, _ = np.linalg.qr(DJ, mode="complete")
    rank = np.linalg.matrix_rank(DJ)
    Z = q_full[:, rank:]  # (k, k - rank): null((D J_u)^T)
    if Z.shape[1] == 0:
        return u
    Nn = np.eye(nv) - st.Jbar @ st.Jx  # (nv, nv)
    A = Nn @ st.Minv  # (nv, nv)
    e = np.zeros(nv)
    e[ctl.dofs] = q_post - cd.qpos[ctl.qpos_adr]
    a_post = omega * omega * e - 2.0 * omega * cd.qvel
    BD = st.B.T * eff  # (nv, k): joint torque of D u
    ABD = A @ BD  # (nv, k): the null-space acceleration of a command
    lhs = ABD @ Z  # (nv, k - rank)
    rhs = Nn @ a_post + A @ st.bq - ABD @ u
    # directions that move nothing are cut against the scale of Minv_c B^T D, not of lhs (a
    # closed chain's internal force, or a mechanism without redundancy: lhs is then rounding)
    U, S, Vt = np.linalg.svd(lhs, full_matrices=False)
    ref = float(np.linalg.norm(st.Minv @ BD, 2))
    keep = S > 1e-9 * ref
    if not np.any(keep):
        return u * np.where(eff > 0.0, 1.0, 0.0)
    y = Vt[keep].T @ ((U[:, keep].T @ rhs) / S[keep])
    return (u + Z @ y) * np.where(eff > 0.0, 1.0, 0.0)


def _probe_leak(s: ArmSettings, probe: Any, det_kf: Any, det: Any, dt: float,
                cm: mujoco.MjModel, robot: MjcfRobot) -> Any:
    """The detector's allowance for the probe's leak (:class:`~clfadapt.taskspace.
    preload_nd.ProbeLeak`) where the probe runs beside a model error (``s.model_error`` the
    detector's bound e on every mass and inertia) or a stated payload bound
    (``s.detect_payload`` [kg] at the end effector, on the body of the controller's model
    ``cm``), or None (no probe, or exact masses and no payload bound: every earlier number)."""
    if probe is None or det is None or not (s.model_error > 0.0 or s.detect_payload > 0.0):
        return None
    from clfadapt.taskspace.preload_nd import ProbeLeak

    return ProbeLeak(s.model_error, det_kf.K, dt, cm.nv, det.lags[-1] + 1,
                     payload_bound=s.detect_payload,
                     body_mass=float(cm.body_mass[robot._ee_body_id()]))


def _leak_allowance(leak: Any, st: Any, dofs: np.ndarray, det: Any, ctl: MjcfRobot,
                    cd: mujoco.MjData) -> tuple[float, ...]:
    """``leak``'s allowance per lag of the detector ``det`` at the readout ``st`` of the
    controller ``ctl`` (its model's body parts where e > 0, the payload's rows where it has
    a bound) at ``cd``'s state: the loop's, and the compiled step's on a sample Python
    steps."""
    return leak.allowance(st.Minv, st.Mq[np.ix_(dofs, dofs)], dofs, det.lags, det.thrs,
                          _body_parts(ctl.model, cd) if leak.eps > 0.0 else [],
                          _payload_rows(ctl, cd) if leak.payload_bound > 0.0 else None)


def _payload_rows(ctl: MjcfRobot, cd: mujoco.MjData) -> np.ndarray:
    """The payload's rows G (4, nv) at the end-effector point of the controller's model
    (:func:`clfadapt.taskspace.preload_nd.payload_rows`) at ``cd``'s state."""
    from clfadapt.taskspace.preload_nd import payload_rows

    return payload_rows(ctl.model, cd, ctl._ee_body_id(), ctl.ee_point(cd))


def _body_parts(cm: mujoco.MjModel, cd: mujoco.MjData) -> list[np.ndarray]:
    """The controller's model's body parts of M_q (:func:`clfadapt.taskspace.preload_nd.
    body_inertias`) at ``cd``'s state."""
    from clfadapt.taskspace.preload_nd import body_inertias as parts

    return parts(cm, cd)
