"""The task-space CLF robust adaptive law in m task axes (m = 2 or 3), for any robot.

This is :class:`clfadapt.taskspace.law.TaskSpaceLaw`'s law, stage for stage and in the same
order, written once in numpy for m axes (the 2-D class keeps its unrolled float kernel, which
is the planar manipulator's measured-faster path; ``tests/test_law_nd.py`` checks that both
give the same tau, Chat', V, a and beta to rounding, rtol 1e-10, on random 2-D inputs):

1. **feedforward** (``feedforward=True``, every generic arm): the known force and Chat u are
   cancelled by the least-norm command over the healthy motors,
   ``F_ff = M xdd_d + bias + Chat u - J^T s [- M d^]``, ``tau_ff = D J (J^T D^2 J)^-1 F_ff``,
   so ``J^T D tau_ff = F_ff``; or (Proposition 1, ``feedforward=False``) they stay in the drift,
   ``a = v1 . X2 + w . (-bias) - w . (Chat u)`` and a stuck torque is cancelled;
2. **health**: ``L_g V = (D J w)^T`` with ``w = M^-1 v2``, ``V_x = 2 P X = (v1, v2)``;
3. **robust term** (eq. (17)): ``sum_i N_i |w_i u_i|`` (worst case), ``N_i w_i u_i`` (paper);
   plus the dry-friction cover ``sum_i fl_i |(F w)_i|``, or with ``boundary_layer`` its
   smooth form against the chatter at rest (the planar law's);
   with ``friction_model`` (the planar law's :class:`~clfadapt.taskspace.friction.FrictionModel`
   on the rows F of the call's ``friction``, qd = F u): its nominal force
   ``F^T f_nom(qd)`` joins the known terms (the feedforward, or the drift's ``-bias``) and the
   cover becomes ``sum_i fc_i (1 - |tanh(qd_i / v_eps)|) |(F w)_i|``, the planar law's;
4. **Sontag** (eq. (10)-(11)): ``tau_fb = -p_s(a, beta) L_g V``, ``beta = |L_g V|^2``, or with
   ``bound`` Lin and Sontag's formula for the ball left after the feedforward; with
   ``acceleration_gain`` c the same formula in the acceleration metric (below, "The
   feedback's metric");
5. **disturbance feedforward** ``-M d^`` (an estimator's d^; feedforward form only);
6. **adaptation** ``Chat' = -Gamma w u^T`` (eq. (16)), then the guard (the projection
   ``chat_bound``, the sigma-modification ``leak`` or the dead zone ``deadzone``: the maps of
   :mod:`clfadapt.taskspace.guard`, whose derivations never use m = 2; below, "The guards");
   with ``gamma_b`` also the constant offset ``b_hat' = -Gamma_b w`` (below, "The adaptive
   offset");
7. **torque bound**: the command scaled radially so that every ``|tau_j| <= torque_bound_j``;
8. **anti-windup** (``anti_windup`` B_j, the planar law's): on a sample whose command asks some
   motor beyond its limit, ``|tau_j| > B_j``, Chat' = 0 (after the guard: zero is inside its
   map). The plant then delivers a clamped torque, and the error grows from the torque that
   is missing, not from Chat - C; W' = V' there (Ctilde is constant, so its share of W does
   not grow while the limit binds), every other sample keeps its Chat' bit for bit
   (:mod:`clfadapt.taskspace.law`, "Anti-windup"). An arm's loop applies the rule to its final
   command, after the null-space step (:func:`clfadapt.sim.arm_loop.simulate_arm`).

Shapes (m axes, k motors): X1, X2, xdot_d, xdd_d (m,); M (m, m) SPD; J (k, m) with
``qdot_active = J xdot`` (for an arm with normalised inputs: ``J^T u`` is the task force of the
normalised command u); bias (m,); Chat (m, m). Theorem 1's W' <= -sqrt(a^2 + beta^2) holds for
this law exactly as for the 2-D one (the derivation in :mod:`clfadapt.taskspace.law` never
uses m = 2): W = V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde).

**The adaptive offset** (``gamma_b``, ``--adapt-offset`` on an arm). A payload's weight at
the end effector is, in task space, a constant force (m g along the task axes that gravity
projects on; its m xdd is an error of M, not a constant), which the law without the
estimator does not model: the feedback has to hold it with a static error (robosuite's
Sawyer 85 mm, its IIWA 30 mm). The plant's unknown force is then modelled as C xdot + b,
b (m,) [the force's units] constant::

    M xdd = J^T (D tau + s) - bias - C xdot - b

and b_hat is adapted like Chat with the regressor 1 in place of xdot: the feedforward
cancels it too (F_ff gains ``+ b_hat``; Proposition 1's drift gains ``- w . b_hat``), and::

    b_hat' = -Gamma_b w,     Gamma_b SPD (m, m)

Theorem 1's W extended by the offset's error btilde = b_hat - b,
``W_b = W + 1/2 btilde^T Gamma_b^-1 btilde``, keeps W' <= -sqrt(a^2 + beta^2): along the
plant the error's acceleration gains ``M^-1 btilde`` (the feedforward cancels b_hat where the
plant has b), so V' gains ``v2 . M^-1 btilde = w . btilde``, and the new term's derivative is
``btilde^T Gamma_b^-1 b_hat' = -btilde . w`` (b' = 0): the two cancel exactly, as the cross
term ``w . Ctilde u`` cancels against Chat' (in Proposition 1's form the plant's ``- w . b``
against the drift's ``- w . b_hat`` leaves V' the same ``+ w . btilde``). Nothing else of (1)
changes: a, beta, L_g V and the robust term are those of the law without it. The guard's
projection acts on Chat only (the bound is on ||C||_F; b has none of its own, and b_hat is not
projected): its term tr(Ctilde^T Gamma^-1 D) <= 0 is unchanged, and b_hat's share
``-btilde . w`` is cancelled as above. The anti-windup holds b_hat with Chat (b_hat' = 0 on a
sample that asks a motor beyond its limit): btilde is then constant, its share of W does not
grow while the limit binds, and the cross term ``w . btilde`` is no longer cancelled on those
samples (the same loss as Chat's). Off (``gamma_b=None``) nothing of it is computed: every
number is unchanged bit for bit.

**The offset under the estimator** (``gamma_b`` with ``disturbance``, ``--adapt-offset
--estimator kalman``). The arm's filter predicts the error's acceleration with the law's own
model (Chat and b_hat: :func:`clfadapt.sim.arm_loop.simulate_arm`), so its d^ estimates
d = M^-1 (Ctilde u + btilde), the acceleration that model misses. Stage 5's ``- M d^`` then
enters the plant as ``M X2' = ... + Ctilde u + btilde - M d^`` and, with W_b as above::

    W_b' <= -sqrt(a^2 + beta^2) - w . M d^,     V' <= -sqrt(a^2 + beta^2) + w . M (d - d^)

Theorem 1's argument does not survive the d^ feedforward as it stands: the adaptation
cancels ``w . (Ctilde u + btilde)``, which ``- M d^`` has cancelled already, and leaves the
unsigned ``- w . M d^``; what holds is V's bound up to the filter's error d - d^ (W_b
decreases only where sqrt(a^2 + beta^2) > |w . M d^|). Once d^ has settled, w -> 0 and
b_hat' = -Gamma_b w -> 0: b_hat stops where the start's transient left it, and at rest d^
holds the rest of the constant force exactly, ``b_hat - M d^ = b`` whatever b_hat is (arm7
and robosuite's Panda, 0.5 kg at 1 s, encoders 2^16, means over 5-10 s: 4.918 N (arm7
frictionless), 4.943 N (arm7), 4.904 N (Panda) along z for m g = 4.905 N, with b_hat z at
-1.46, -2.64 and 7.39 N; ``tests/test_offset_estimator.py``). The split is the filter's
lag against Gamma_b's rate, not a property of b.

**The feedback's metric** (``acceleration_gain`` c; ``--feedback-metric acceleration`` on
an arm). Sontag's formula needs only a feedback direction tau_d whose product with L_g V is
a negative definite quadratic -beta' that vanishes only where L_g V does; the input metric
takes tau_d = L_g V (beta' = beta). Its task acceleration, ``M^-1 J^T D tau_fb = -p G v2``
with ``G = M^-1 J^T D^2 J M^-1``, is anisotropic where G is (a light wrist on a heavy
shoulder: cond(G) of several hundred), and the sampled loop's rule for the fastest mode
(:func:`clfadapt.sim.arm_loop.clf_scale`) leaves the slowest one slow. The acceleration
metric allocates the task force ``-p c M v2`` (the task acceleration ``-p c v2``, the same in
every direction) least-norm over the healthy motors::

    tau_fb = -p c D J (J^T D^2 J)^-1 M v2,     beta' = c |v2|^2,     p = p_s(a, beta')

and then ``L_g V . tau_fb = -p c w^T J^T D^2 J (J^T D^2 J)^-1 M v2 = -p c w^T M v2 = -p c
|v2|^2 = -p beta'`` (w = M^-1 v2, M symmetric); beta' = 0 iff v2 = 0 iff w = 0 iff L_g V =
0 (D J of full column rank: the same condition as the feedforward's). Everything else of
V' is unchanged, so ``W' <= a - p beta' = -sqrt(a^2 + beta'^2)`` along the plant exactly as
before, with beta' in place of beta:

- the robust term and the friction cover bound ``w . (delta terms)`` and ``w . F^T tau_f``,
  which depend on w, not on the feedback: a is the same number in either metric;
- the health d: the plant's task force of tau_fb is ``J^T D tau_fb = -p c M v2`` with the
  believed d (the input metric has the same dependence on d's belief), and a stuck torque
  is cancelled by the feedforward, which the metric does not touch;
- the gain cap: p = max(p_0, min(p, gain_cap)) with beta' in both, and p >= p_0 keeps
  ``a_0 - p beta' <= -sqrt(a_0^2 + beta'^2)`` for the law without the cover (the cover's
  share is then bounded, not dominated, as in the input metric);
- Lin and Sontag's ball (``bound`` B, |tau| <= B): with ``tau = T v'``, ``T = sqrt(c) D J
  (J^T D^2 J)^-1 M`` (k, m), the new input v' has the row ``L_g V T = sqrt(c) v2^T`` (whose
  square is beta') and ``|tau| <= ||T||_2 |v'|``: the formula on the ball |v'| <= B' =
  (B - |tau_ff|) / ||T||_2 keeps the bound and its own guarantee for v'. The ball in v' is
  an ellipsoid inside the ball in tau, so it saturates sooner (conservative, never unsafe).

Where J^T D^2 J is singular (the healthy motors cannot drive every task axis) the sample
takes the input metric (either one keeps W' <= -sqrt(a^2 + beta_used^2) on that sample).
The returned ``beta`` is beta'. How c is chosen from dt (the task acceleration -p c v2 steps
every velocity mode by 1 - 2 c sigma P0_22 dt p = 1 - kappa p):
:func:`clfadapt.sim.arm_loop.acceleration_gain`. Off (None) every number is unchanged bit for
bit.

**The guards** (:mod:`clfadapt.taskspace.guard`, in m axes). Each replaces the gradient rate
R by Chat' = R + D, and W' <= -S + tr(E^T Gamma^-1 D), E = Chat - C, S = sqrt(a^2 + beta^2);
nothing in that derivation or in the bounds below depends on m:

- ``chat_bound`` B (projection, :func:`project_chat`): on the boundary ||Chat||_F >= B
  while <Chat, R> > 0 (<A, B> = tr(A^T B), the Frobenius inner product)::

      D = -lambda Gamma Chat,   lambda = <Chat, R> / <Chat, Gamma Chat> > 0

  else D = 0: the guard module's Gamma-weighted direction, for the arms' matrix Gamma (SPD
  (m, m), acting on Chat's columns). Both properties hold for every SPD Gamma:

  * the ball is invariant: d/dt ||Chat||_F^2 / 2 = <Chat, R + D> = <Chat, R> - lambda
    <Chat, Gamma Chat> = 0 on the boundary, and where <Chat, R> <= 0 it does not grow;
  * the sign: Gamma^-1 D = -lambda Chat, so tr(E^T Gamma^-1 D) = -lambda <E, Chat> =
    -lambda (||Chat||_F^2 - <C, Chat>) <= -lambda ||Chat||_F (||Chat||_F - ||C||_F) <= 0
    wherever ||C||_F <= B <= ||Chat||_F (Cauchy-Schwarz): W' <= -S is kept.

  Why this form and not the radial one, D = -(<Chat, R> / ||Chat||_F^2) Chat (the arm law's
  before): that keeps the ball too, but its term is -mu <E, Gamma^-1 Chat>, whose sign a
  matrix Gamma does not fix (Gamma^-1 Chat may point away from E; the two agree only for a
  scalar Gamma, where Gamma Chat is parallel to Chat). And why the ball in the Frobenius
  norm, not in the Gamma^-1-weighted norm ||Chat||_{Gamma^-1} (whose projection, D =
  -(<Chat, R>_{Gamma^-1} / ||Chat||^2_{Gamma^-1}) Chat, gives the sign in that norm too): the
  prior bound on the unknown C is a physical one, ||C||_F <= B [N s/m], while Gamma comes
  from the arm's own J and the reference's speed (:func:`clfadapt.sim.arm_loop.gamma_rule`),
  so a bound in the Gamma^-1 norm would mean a different set of C on every arm and path.
  ``tests/test_arm_compiled_guards.py`` checks both properties on random Chat, R, C and SPD
  Gamma. The sampled loop steps Chat by explicit Euler, which leaves the ball on the tangent
  by ``(dt |R + D|_F)^2 / (2 B)``; with a matrix Gamma that step is no longer the smallest
  tangent one (R + D gains Gamma Chat's tangential part), and on arm7's circle (Gamma's
  eigenvalues 2e6-2e7, B = 0.05) ||Chat||_F reached 0.096 with the rate projected alone. The
  arm loop therefore passes its dt (``chat_step``): a step that would leave the ball is
  taken back radially onto it (guard.py's ``dt``), which is non-expansive in the Frobenius
  norm, so it does not increase ||Chat - C||_F for any C in the ball; in the Gamma^-1 metric
  of W it is the continuous claim up to O(dt^2).
- ``leak`` sigma [1/s] (sigma-modification): D = -sigma Chat, so tr(E^T Gamma^-1 D) =
  -sigma (||E||_G^2 + <E, C>_G) <= -sigma ||E||_G (||E||_G - ||C||_G) (Cauchy-Schwarz;
  ||A||_G^2 = tr(A^T Gamma^-1 A)): the extra term is <= 0 wherever ||E||_G >= ||C||_G, and
  <= sigma ||C||_G^2 / 2 - sigma ||E||_G^2 / 2 everywhere (Young). W is then ultimately
  bounded, and Chat decays towards 0 at rate sigma where R = 0 (at rest).
- ``deadzone`` d0 (dead zone): D = -R while |X| < d0, |X| the Euclidean norm of the
  2m-vector (X1, X2) the law sees [mixed m and m/s]: Chat is frozen there (W' = V'), and
  outside it the theorem holds as is. d0's rule from the sensors
  (:func:`~clfadapt.taskspace.guard.deadzone_threshold` with m): kappa sqrt(m sigma_p^2 +
  m sigma_v^2), 3 times the rms of the noise vector.

The guards compose in that order, each on the rate the one before left (the CLI gives one);
b_hat is not guarded (its share of W' cancels exactly, above); the anti-windup comes after
(zero is inside every guard's map). All off: every number unchanged bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from clfadapt.control.bounded import lin_sontag_ball
from clfadapt.control.clf import check_spd
from clfadapt.control.robust import RobustTerm
from clfadapt.control.saturation import TorqueBound
from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.paper.constants import PAPER_N
from clfadapt.taskspace.friction import FrictionModel

__all__ = ["LawOutputND", "TaskSpaceLawND", "paper_P", "project_chat"]


ON_BALL = 1.0 - 1e-12  # ||Chat||_F >= bound ON_BALL: on the projection's boundary


def project_chat(c_hat: np.ndarray, rate: np.ndarray, gamma: np.ndarray, bound: float,
                 dt: float | None = None) -> np.ndarray:
    """The projection guard's Chat' (m, m) from Chat (m, m), the gradient rate R (m, m) and
    Gamma (m, m) SPD, on the Frobenius ball ||Chat||_F <= ``bound`` (module docstring, "The
    guards"): ``R - (<Chat, R> / <Chat, Gamma Chat>) Gamma Chat`` where ``||Chat||_F >=
    bound`` and ``<Chat, R> > 0``, else R (<A, B> = tr(A^T B)). With ``dt`` [s] (the loop's
    explicit-Euler step Chat + dt Chat') the step is kept in the ball as well: where
    ``||Chat + dt Chat'||_F > bound`` the rate returned lands on ``bound (Chat + dt Chat') /
    ||Chat + dt Chat'||_F`` (:class:`~clfadapt.taskspace.guard.AdaptGuard`'s ``dt``).

    The boundary is ``||Chat||_F >= bound ON_BALL`` (ON_BALL = 1 - 1e-12): a retracted step
    leaves ||Chat||_F = bound to rounding, on either side of it, and the projection is the
    one discontinuous decision of the map (R + D differs from R there by the Gamma-weighted
    term), so a rounding difference (numpy's sums against the compiled step's) must not
    decide it. Where ||Chat||_F is in [bound ON_BALL, bound), the sign claim holds up to
    1e-12 relative (Cauchy-Schwarz with ||C||_F <= bound)."""
    nrm = float(np.linalg.norm(c_hat))
    if nrm >= bound * ON_BALL:  # on the boundary (to rounding: a retracted step lands there)
        radial = float(np.sum(c_hat * rate))  # <Chat, R>
        if radial > 0.0:
            Q = gamma @ c_hat  # Gamma Chat
            rate = rate - radial / float(np.sum(c_hat * Q)) * Q
    if dt is not None:  # the sampled step: radially back onto the ball
        nxt = c_hat + dt * rate
        nn = float(np.linalg.norm(nxt))
        if nn > bound:
            rate = ((bound / nn) * nxt - c_hat) / dt
    return rate


def paper_P(m: int, omega: float = 1.0) -> np.ndarray:
    """The paper's P = [[2 I, I], [I, 3 I]] in m axes, time-scaled by omega  # (2m, 2m).

    ``P_omega = [[2 omega^2 I, omega I], [omega I, 3 I]]`` is the paper's P for the error
    (omega X1, X2), i.e. in time units of 1/omega: omega = 1 is the paper's P. It is SPD for
    every omega > 0 (det per axis 5 omega^2) and keeps condition (8): where L_g V = 0,
    v2 = 0 gives X2 = -omega X1 / 3, and there a = v1 . X2 = -(10/9) omega^3 |X1|^2 < 0
    (times the CLF scale). Its sliding mode X2 = -omega X1 / 3 relaxes at omega / 3 [1/s]
    (the paper's: a 3 s time constant), which a robot's sample rate can make much faster.
    """
    if not (math.isfinite(omega) and omega > 0.0):
        raise ConfigurationError(f"the CLF time scale omega must be positive, got {omega!r}")
    return np.kron(np.array([[2.0 * omega * omega, omega], [omega, 3.0]]), np.eye(m))


class LawOutputND(NamedTuple):
    """One evaluation of the law."""

    tau: np.ndarray  # (k,) command [the input's units]
    c_hat_dot: np.ndarray  # (m, m) Chat'
    V: float
    a: float
    beta: float
    saturated: bool
    b_hat_dot: np.ndarray | None = None  # (m,) b_hat' (None: the offset is not adapted)


@dataclass
class TaskSpaceLawND:
    """The law of the module docstring in m axes.

    Args:
        m: task axes (2 or 3).
        P: SPD (2m, 2m) of V = X^T P X; default ``scale * paper_P(m, omega)``.
        scale: the CLF scale sigma (P = sigma P0); see :func:`clfadapt.sim.arm_loop.clf_scale`.
        omega: the time scale of :func:`paper_P` [1/s] (1: the paper's P).
        N: box bounds on delta  # (m,); default the paper's (0.5, 1) continued with 1.
        gamma: adaptation gain, scalar or SPD (m, m).
        robust: ``worst-case`` (default), ``paper`` or ``none``.
        feedforward: the known terms as a least-norm feedforward (default, and what gravity
            needs: the Proposition-1 form leaves it in the drift, which Sontag's formula can
            only dominate, not cancel).
        effectiveness: health d (k,) in [0, 1]; None: healthy.
        stuck: stuck torques s (k,); None: none.
        bound: radius of Lin and Sontag's ball; None: eq. (11).
        torque_bound: per-motor bound applied last (scalar or (k,)); None: none.
        chat_bound: radius of the projection guard on ||Chat||_F; None: no guard.
        chat_step: the loop's step dt [s] (Chat + dt Chat', explicit Euler): the projection
            then keeps the sampled step in the ball too (:func:`project_chat`); None: the rate
            only.
        leak: the sigma-modification's rate sigma [1/s] (Chat' gains -sigma Chat; module
            docstring, "The guards"); None: none.
        deadzone: the dead zone's radius d0 on |(X1, X2)| [SI, mixed m and m/s]: Chat' = 0
            where |X| < d0 (module docstring, "The guards"); None: none.
        disturbance: callable () -> (m,) estimated unmodelled acceleration d^; None: none.
        boundary_layer: width eps [model length] of the smooth friction cover (the planar
            law's, :mod:`clfadapt.taskspace.boundary_layer`): ``fl_i |g_i|`` becomes
            ``fl_i g_i tanh(g_i / e_i)``, g = F w, ``e_i = 2 |P21|_2 eps |row_i(F M^-1)|`` (the
            value of |g_i| where the sliding variable ``s = X1 + P21^-1 P22 X2`` has length
            eps, in its worst direction; the planar P: s = X1 + 3 X2, e_i = 2 eps |r_i|).
            Theorem 1 then holds up to ``KAPPA sum_i fl_i e_i`` (:meth:`layer_bound`); None:
            the exact cover. A width from the sampled loop: :func:`~clfadapt.taskspace.
            boundary_layer.layer_width` (eps = 3/4 K, the layered cover's gain K / eps on s
            per step = 4/3; an arm's ``boundary_layer="auto"``).
        anti_windup: the motors' limit B (scalar or (k,), inf: none) [the input's units]:
            Chat' = 0 where the command asks some |tau_j| > B_j (stage 8); None: off.
        friction_model: the nominal friction (:class:`~clfadapt.taskspace.friction.
            FrictionModel`, nf coefficients) on the rows F (nf, m) of the call's ``friction``
            (the robot's ``Jbar[friction_dofs]``, :meth:`~clfadapt.robots.mjcf.MjcfRobot.
            friction_model`): compensated and its mismatch covered, as the planar law does
            (module docstring, stage 3); None: the call's ``fl`` is an exact cover only.
        gain_cap: the largest Sontag gain p [-] the friction cover may ask for (None: no
            cap). The cover adds ``sum_i fl_i |(F w)_i|`` to a, a term of first order in
            |X| while beta is of second order, so p = (a + sqrt(a^2 + beta^2)) / beta grows
            like 1/|X| at the target: a discontinuous feedback. Held over a sample, the
            velocity error's fastest mode then steps by ``1 - 2 sigma P0_22 dt p
            lambda_max(G)`` = 1 - kappa p under the CLF scale rule
            (:func:`clfadapt.sim.arm_loop.clf_scale`), which stays in [0, 1) only for
            p <= 1 / kappa: beyond it the mode flips sign every sample and, where a light
            wrist makes G anisotropic, grows (robosuite's Jaco and xArm7 diverged at 0.8 s
            and 0.3 s). With the cap, p = max(p_0, min(p, gain_cap)), p_0 the gain without
            the cover: no run without dry friction changes, and inside the layer where the
            cap acts the friction is bounded, not dominated (the sampled stick-slip a zero-
            order hold cannot remove anyway).
        gamma_b: the adaptive offset's gain Gamma_b, scalar or SPD (m, m) (module docstring,
            "The adaptive offset"): the call's ``b_hat`` (m,) joins the feedforward and
            b_hat' = -Gamma_b w is returned (``b_hat_dot``); None: off.
        acceleration_gain: c [(m/s^2) per unit of v2] of the acceleration metric (module
            docstring, "The feedback's metric"): tau_fb = -p c D J (J^T D^2 J)^-1 M v2,
            beta' = c |v2|^2; None: the input metric tau_fb = -p L_g V (every earlier
            number).
    """

    m: int = 3
    P: np.ndarray | None = None
    scale: float = 1.0
    omega: float = 1.0
    N: np.ndarray | None = None
    gamma: float | np.ndarray = 1.0
    robust: str | RobustTerm = RobustTerm.WORST_CASE
    feedforward: bool = True
    effectiveness: Any = None
    stuck: Any = None
    bound: float | None = None
    torque_bound: float | np.ndarray | None = None
    chat_bound: float | None = None
    chat_step: float | None = None
    leak: float | None = None
    deadzone: float | None = None
    disturbance: Any = None
    anti_windup: float | np.ndarray | None = None
    boundary_layer: float | None = None
    friction_model: FrictionModel | None = None
    gain_cap: float | None = None
    gamma_b: float | np.ndarray | None = None
    acceleration_gain: float | None = None

    def __post_init__(self) -> None:
        m = int(self.m)
        if m not in (2, 3):
            raise ConfigurationError(f"the law takes 2 or 3 task axes, got {self.m!r}")
        self.m = m
        if not (math.isfinite(self.scale) and self.scale > 0.0):
            raise ConfigurationError(f"the CLF scale must be positive, got {self.scale!r}")
        P = (self.scale * paper_P(m, self.omega) if self.P is None
             else np.asarray(self.P, dtype=float))
        if P.shape != (2 * m, 2 * m):
            raise ShapeError(f"P has shape {P.shape}, expected ({2 * m}, {2 * m})")
        self.P = check_spd(P)
        N = (np.concatenate([PAPER_N, np.ones(max(0, m - 2))])[:m] if self.N is None
             else np.asarray(self.N, dtype=float))
        if N.shape != (m,) or not np.all(N >= 0) or not np.all(np.isfinite(N)):
            raise ConfigurationError(f"N must be {m} non-negative bounds, got {N}")
        self.N = N
        G = np.asarray(self.gamma, dtype=float)
        G = G * np.eye(m) if G.ndim == 0 else G
        if G.shape != (m, m):
            raise ShapeError(f"Gamma has shape {G.shape}, expected () or ({m}, {m})")
        self.gamma_matrix = check_spd(G, "Gamma")
        self.gamma_inv = np.linalg.inv(self.gamma_matrix)
        self.robust = RobustTerm.parse(self.robust)
        self._bound = TorqueBound.parse(self.torque_bound)
        if self.bound is not None and not (math.isfinite(self.bound) and self.bound > 0.0):
            raise ConfigurationError(f"bound must be positive, got {self.bound}")
        if self.chat_bound is not None and not (math.isfinite(self.chat_bound)
                                                and self.chat_bound > 0.0):
            raise ConfigurationError(f"chat_bound must be positive, got {self.chat_bound}")
        if self.chat_step is not None and not (math.isfinite(self.chat_step)
                                               and self.chat_step > 0.0):
            raise ConfigurationError(f"chat_step must be a positive step [s], got "
                                     f"{self.chat_step}")
        for name, what in (("leak", "the sigma-modification's rate [1/s]"),
                           ("deadzone", "the dead zone's radius on |X|")):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0.0):
                raise ConfigurationError(f"{what} must be positive and finite, got {v}")
        self._bl2 = None  # 2 |P21|_2 eps
        if self.boundary_layer is not None:
            eps = self.boundary_layer
            if not (math.isfinite(eps) and eps > 0.0):
                raise ConfigurationError(f"the boundary layer must be a positive width, got "
                                         f"{eps}")
            p21 = float(np.linalg.norm(self.P[m:, :m], 2))
            if not p21 > 0.0:
                raise ConfigurationError("the boundary layer needs P's off-diagonal block "
                                         "(the sliding variable s = X1 + P21^-1 P22 X2)")
            self._bl2 = 2.0 * p21 * float(eps)
        if self.anti_windup is not None:
            aw = np.asarray(self.anti_windup, dtype=float)
            if aw.ndim > 1 or np.any(np.isnan(aw)) or not np.all(aw > 0.0):
                raise ConfigurationError(f"anti-windup needs the motors' positive limits, got "
                                         f"{self.anti_windup}")
            self.anti_windup = aw
        c = self.acceleration_gain
        if c is not None and not (math.isfinite(c) and c > 0.0):
            raise ConfigurationError(f"the acceleration metric's gain c must be positive and "
                                     f"finite, got {c!r}")
        if self.gain_cap is not None and not (math.isfinite(self.gain_cap)
                                              and self.gain_cap > 0.0):
            raise ConfigurationError(f"gain_cap must be positive, got {self.gain_cap}")
        self.gamma_b_matrix: np.ndarray | None = None
        self.gamma_b_inv: np.ndarray | None = None
        if self.gamma_b is not None:
            Gb = np.asarray(self.gamma_b, dtype=float)
            Gb = Gb * np.eye(m) if Gb.ndim == 0 else Gb
            if Gb.shape != (m, m):
                raise ShapeError(f"Gamma_b has shape {Gb.shape}, expected () or ({m}, {m})")
            self.gamma_b_matrix = check_spd(Gb, "Gamma_b")
            self.gamma_b_inv = np.linalg.inv(self.gamma_b_matrix)
        self.set_health(self.effectiveness, self.stuck)

    def winds_up(self, tau: np.ndarray) -> bool:
        """Whether the command ``tau`` (k,) asks some motor beyond its anti-windup limit,
        ``|tau_j| > B_j`` (False with the anti-windup off)."""
        aw = self.anti_windup
        return aw is not None and bool(np.any(np.abs(tau) > aw))

    def set_health(self, effectiveness: Any, stuck: Any) -> None:
        """New d (k,) in [0, 1] and s (k,); None = healthy / no stuck torque."""
        eff = None if effectiveness is None else np.asarray(effectiveness, dtype=float)
        st = None if stuck is None else np.asarray(stuck, dtype=float)
        if eff is not None and not np.all((eff >= 0.0) & (eff <= 1.0)):
            raise ConfigurationError(f"effectiveness must be in [0, 1], got {eff}")
        if st is not None and not np.all(np.isfinite(st)):
            raise ConfigurationError(f"stuck torques must be finite, got {st}")
        self.effectiveness, self.stuck = eff, st

    def __call__(self, X1: np.ndarray, X2: np.ndarray, xdot_d: np.ndarray, xdd_d: np.ndarray,
                 M: np.ndarray, J: np.ndarray, bias: np.ndarray, c_hat: np.ndarray,
                 friction: tuple[np.ndarray, np.ndarray] | None = None,
                 b_hat: np.ndarray | None = None) -> LawOutputND:
        """One evaluation (shapes in the module docstring).

        ``b_hat``: the adaptive offset's estimate (m,) [the force's units] (with ``gamma_b``;
        None there: zero).

        ``friction``: (F (nf, m), fl (nf,)): a dry friction force ``F^T tau_f`` with
        |tau_f,i| <= fl_i acts on the task (an arm's joints: F = Jbar); the robust term then
        covers it exactly, ``sum_i fl_i |(F w)_i|`` (w . F^T tau_f is at most that).
        """
        m = self.m
        X = np.concatenate((X1, X2))  # (2m,)
        vx = 2.0 * (self.P @ X)
        V = 0.5 * float(vx @ X)
        v1, v2 = vx[:m], vx[m:]
        w = np.linalg.solve(M, v2)  # (L_e V)^T
        u = X2 + xdot_d  # the regressor of C
        k = J.shape[0]
        eff = self.effectiveness
        if eff is not None and eff.shape != (k,):
            raise ShapeError(f"effectiveness has {eff.shape[0]} entries, J has {k} rows")
        DJ = J if eff is None else eff[:, None] * J  # (k, m)
        lgv = DJ @ w  # L_g V (k,)
        beta = float(lgv @ lgv)
        s = self.stuck
        Fs = None if s is None or not np.any(s != 0.0) else J.T @ s  # (m,)
        ch_u = c_hat @ u
        off = self.gamma_b_matrix is not None
        if off:  # the adaptive offset: Chat u + b_hat is the modelled unknown force
            bh = np.zeros(m) if b_hat is None else np.asarray(b_hat, dtype=float)
            if bh.shape != (m,):
                raise ShapeError(f"b_hat has shape {bh.shape}, expected ({m},)")
            ch_u = ch_u + bh
        Nw = w * u
        if self.robust is RobustTerm.WORST_CASE:
            rob = float(self.N @ np.abs(Nw))
        elif self.robust is RobustTerm.PAPER:
            rob = float(self.N @ Nw)
        else:
            rob = 0.0
        f_nom = None  # F^T f_nom(F u): the nominal friction force (friction_model)
        fm = self.friction_model
        if friction is not None and fm is not None:
            F = friction[0]
            if F.shape[0] != fm.coulomb.shape[0]:
                raise ShapeError(f"the friction rows F have {F.shape[0]} rows, the friction "
                                 f"model {fm.coulomb.shape[0]} coefficients")
            qd = F @ u
            th = np.tanh(qd / fm.v_eps)
            f_nom = F.T @ (fm.coulomb * th + fm.viscous * qd)
            fl = fm.coulomb * (1.0 - np.abs(th))  # the mismatch's bound per row
        elif friction is not None:
            F, fl = friction
        rob_f = 0.0  # the friction cover's part of a (the gain cap's)
        if friction is not None:
            g = F @ w
            if self._bl2 is None:
                rob_f = float(fl @ np.abs(g))
            else:  # the smooth cover: g tanh(g / e), zero where e = 0 (g is 0 there too)
                e = self._layer_widths(F, M)
                safe = np.where(e > 0.0, e, 1.0)
                rob_f = float(fl @ np.where(e > 0.0, g * np.tanh(g / safe), 0.0))
            rob += rob_f
        tau_ff = None
        G = DJ.T @ DJ  # J^T D^2 J (m, m)
        if self.feedforward:
            F = M @ xdd_d + bias + ch_u
            if f_nom is not None:
                F = F + f_nom
            if Fs is not None:
                F = F - Fs
            if self.disturbance is not None:
                F = F - M @ np.asarray(self.disturbance(), dtype=float)
            try:
                tau_ff = DJ @ np.linalg.solve(G, F)
            except np.linalg.LinAlgError:
                tau_ff = None
            a = float(v1 @ X2) + rob
        else:
            if Fs is not None:  # a stuck torque is cancelled (its drift would not vanish)
                try:
                    tau_ff = -(DJ @ np.linalg.solve(G, Fs))
                except np.linalg.LinAlgError:
                    tau_ff = None
            known = -bias if (Fs is None or tau_ff is not None) else -bias + Fs
            if f_nom is not None:
                known = known - f_nom
            a = float(v1 @ X2 + w @ known - w @ ch_u) + rob
        saturated = False
        fb, T = lgv, None  # the feedback's direction: L_g V (the input metric)
        c = self.acceleration_gain
        if c is not None:  # the acceleration metric (module docstring, stage 4)
            try:
                T = DJ @ np.linalg.solve(G, M)  # (k, m): J^T D T = M
            except np.linalg.LinAlgError:
                T = None  # the healthy motors cannot drive every axis: the input metric
            if T is not None:
                rc = math.sqrt(c)
                T = rc * T
                fb = rc * (T @ v2)  # c D J (J^T D^2 J)^-1 M v2: L_g V . fb = c |v2|^2
                beta = c * float(v2 @ v2)
                if self.bound is not None:
                    t_norm = float(np.linalg.norm(T, 2))
        if self.bound is None:
            if beta <= 0.0:
                p = 0.0
            else:
                rr = math.hypot(a, beta)
                p = (a + rr) / beta if a >= 0.0 else beta / (rr - a)
                cap = self.gain_cap
                if cap is not None and rob_f > 0.0 and p > cap:
                    a0 = a - rob_f  # the gain without the friction cover
                    r0 = math.hypot(a0, beta)
                    p = max(cap, (a0 + r0) / beta if a0 >= 0.0 else beta / (r0 - a0))
            tau = -p * fb
        else:
            room = self.bound if tau_ff is None else self.bound - float(np.linalg.norm(tau_ff))
            if room > 0.0 and T is not None:  # the ball in v', tau = T v' (docstring, stage 4)
                t, saturated = lin_sontag_ball(a, (rc * v2).tolist(), room / t_norm)
                tau = T @ np.array(t)
            elif room > 0.0:
                t, saturated = lin_sontag_ball(a, lgv.tolist(), room)
                tau = np.array(t)
            else:
                tau, saturated = np.zeros(k), True
        if tau_ff is not None:
            tau = tau + tau_ff
        if self._bound is not None:
            tau, sat2 = self._bound.apply(tau)
            saturated = saturated or sat2
        c_dot = -np.outer(self.gamma_matrix @ w, u)  # Chat' = -Gamma w u^T
        cb = self.chat_bound
        if cb is not None:  # projection: no growth of ||Chat||_F past its bound
            c_dot = project_chat(c_hat, c_dot, self.gamma_matrix, cb, self.chat_step)
        if self.leak is not None:  # sigma-modification: a leak of Chat towards 0
            c_dot = c_dot - self.leak * c_hat
        dz = self.deadzone
        if dz is not None and float(np.sqrt(X @ X)) < dz:  # the dead zone: Chat frozen
            c_dot = np.zeros_like(c_dot)
        b_dot = None
        if off:  # b_hat' = -Gamma_b w (not projected: the guard's bound is on C)
            b_dot = -(self.gamma_b_matrix @ w)
        if self.winds_up(tau):  # no adaptation while a motor cannot deliver
            c_dot = np.zeros_like(c_dot)
            if b_dot is not None:
                b_dot = np.zeros_like(b_dot)
        return LawOutputND(tau, c_dot, V, a, beta, saturated, b_dot)

    def _layer_widths(self, F: np.ndarray, M: np.ndarray) -> np.ndarray:
        """e_i = 2 |P21|_2 eps |row_i(F M^-1)|  # (nf,)"""
        assert self._bl2 is not None
        return self._bl2 * np.linalg.norm(np.linalg.solve(M, F.T), axis=0)

    def layer_bound(self, F: np.ndarray, fl: np.ndarray, M: np.ndarray) -> float:
        """The boundary layer's violation bound ``KAPPA sum_i fl_i e_i`` [W's units per s]:
        the exact cover's rho minus the smooth one's lies in [0, this] (|x| - x tanh(x / e)
        <= KAPPA e), so W' <= -sqrt(a^2 + beta^2) + this along the plant (0 without a
        layer)."""
        if self._bl2 is None:
            return 0.0
        from clfadapt.taskspace.boundary_layer import KAPPA

        return KAPPA * float(np.asarray(fl, dtype=float) @ self._layer_widths(F, M))

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray,
          b_hat: np.ndarray | None = None, b_true: np.ndarray | None = None) -> float:
        """W = V + 1/2 tr((Chat - C)^T Gamma^-1 (Chat - C)) (eq. (13)); with ``gamma_b``
        also + 1/2 (b_hat - b)^T Gamma_b^-1 (b_hat - b) (None: zero) (module docstring)."""
        E = np.asarray(c_hat, dtype=float) - np.asarray(c_true, dtype=float)
        W = V + 0.5 * float(np.sum(E * (self.gamma_inv @ E)))
        if self.gamma_b_inv is not None:
            e = np.zeros(self.m) if b_hat is None else np.asarray(b_hat, dtype=float)
            if b_true is not None:
                e = e - np.asarray(b_true, dtype=float)
            W = W + 0.5 * float(e @ (self.gamma_b_inv @ e))
        return W
