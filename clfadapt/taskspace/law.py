"""ONE task-space CLF robust adaptive law. Proposition 1, paper-B, the fault-tolerant law, the
bounded law and the tracking law are configurations of :class:`TaskSpaceLaw`, and
:meth:`TaskSpaceLaw.track_floats` is the one float kernel every loop calls.

**The plant** (eq. (30)-(31), EE position x, M, J, bias known; C, delta, the friction
mismatch unknown), with motor j delivering d_j tau_j + s_j (health D = diag(d), stuck
torques s; D = I, s = 0 when healthy)::

    M xdd = J^T (D tau + s) - bias - C xdot + delta xdot - J^T f_fric(J xdot),  |delta_i| <= N_i

Error coordinates for a reference x_d(t) (regulation: x_d = the target, xdot_d = xdd_d = 0):
X1 = x - x_d, X2 = xdot - xdot_d, so xdot = X2 + xdot_d (``u`` below, the regressor of C).

**The CLF.** V = X^T P X, V_x = 2 X^T P = (v1, v2), w = M^-1 v2^T (L_e V = w^T), the health-
weighted input direction L_g V = (D J w)^T (k,), beta = |D J w|^2, and the box robust term
(eq. (17), worst case) with the friction cover of every joint (the failed ones too)::

    rho = sum_i N_i |w_i u_i| + sum_j phi_j((J w)_j) fc_j (1 - |tanh(qd_j / v_eps)|),  qd = J u

with phi(g) = |g| (exact cover) or, with a boundary layer eps, phi(g) = g tanh(g / e_j),
e_j = 2 eps |row_j(J M^-1)| (:mod:`clfadapt.taskspace.boundary_layer`).

**Where the known terms go** (``feedforward``):

- ``False`` (Proposition 1, regulation): they stay in the drift, a = L_f V + L_{Chat} V + rho
  with L_f V = v1 . X2 + w . (-bias - J^T f_nom), L_{Chat} V = -w . (Chat X2); a stuck torque
  is cancelled by tau_ff = -D J (J^T D^2 J)^-1 J^T s (its drift would not vanish at X = 0).
- ``True`` (tracking): the drift of the error system does not vanish at X = 0 (it holds
  M xdd_d + bias + C xdot_d), which Sontag's formula needs; so the known force is cancelled
  by a minimum-norm feedforward over the healthy motors,
  F_ff = M xdd_d + bias + Chat u + J^T f_nom(J u) - J^T s [- M d^],
  tau_ff = D J (J^T D^2 J)^-1 F_ff (so J^T D tau_ff = F_ff), and a = v1 . X2 + rho.

Either way tau = tau_ff + tau_fb with the CLF feedback tau_fb = -p (L_g V)^T, p = p_s(a, beta)
(eq. (10)-(11)), or, with ``bound`` B, Lin and Sontag's formula for the ball of radius
B - |tau_ff| (:mod:`clfadapt.control.bounded`: the feedforward takes its share first); paper-B
adds V_x B X to a. The adaptation is Chat' = -Gamma w u^T (eq. (16) in C coordinates), then
the guard (:mod:`clfadapt.taskspace.guard`) maps it; the per-motor torque bound
(:class:`~clfadapt.control.saturation.TorqueBound`) is applied last.

**What Theorem 1 still gives.** With W = V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde), Ctilde = Chat - C,
along the true plant and for either form (the feedforward cancels exactly what it models,
J^T D tau_ff = F_ff; the cross term w . Ctilde u = tr(Ctilde^T w u^T) is cancelled by Chat')::

    W' = a + L_g V tau_fb + [w . delta u - rho_d] + [-(J w) . (f_fric - f_nom) - rho_f]
       <= a - p beta = -sqrt(a^2 + beta^2)                                          (1)

1. (1) holds, W' <= -sqrt(a^2 + beta^2), for: every P, Gamma, N, delta in the box; regulation
   and tracking; any known health (D, s) with two healthy motors whose rows of J are not
   parallel (then L_g V = 0 iff w = 0, where a = v1 . X2 = -(10/9)|X1|^2 < 0 for the paper's P:
   condition (8)); the exact friction cover; paper-B where it is a CLF; the projection guard
   with ||C||_F <= its bound (it only adds tr(Ctilde^T Gamma^-1 D) <= 0); and as long as no bound
   is active (a torque bound that scales tau, Lin-Sontag's ball outside a < B |L_g V|).
2. Only ultimate boundedness (W' <= -sqrt(a^2 + beta^2) + c, c >= 0, so W decreases outside a
   set whose size grows with c) under: measurement noise and the estimator (the law is
   evaluated at the estimate X^ = X + e, and a, w, u carry O(|e|) errors; c = O(|e|) times
   the Lipschitz constants of a, w); the controller's model error and an unmodelled payload
   (M, bias wrong: c = O(|M - M^| |xdd| + |bias - bias^|)), which the estimator's disturbance
  d^ cancels in the feedforward form (F_ff - M d^: c then shrinks to the estimation error of
  d, at the price of the exact cross-term cancellation, since d^ also holds part of
  (C - Chat) u; the composite adaptation below turns that part back into a term of W',
  (3)); the boundary layer (c is its
   violation bound, :mod:`~clfadapt.taskspace.boundary_layer`); an encoder's quantized
   friction (``velocity_std``: a sign wrong beyond one std; ``cover_gate``: no cover in the
   target's count cell, where |X1| <= R_cell; :mod:`~clfadapt.taskspace.quantized`); the
   sigma and dead-zone
   guards (their own bounds in :mod:`~clfadapt.taskspace.guard`); a fault not yet detected
   (the post-fault plant's L_g V differs from the believed one until the health is updated).
   The runs show this: the ``.rrd`` and the summary report the largest rise of W.

**Anti-windup** (``anti_windup``, the motors' limit B; on with ``--torque-limit`` unless
``--anti-windup off``). Where the command asks some motor beyond B, the plant delivers the
clamped torque, and the tracking error then grows from the torque that is missing, not from
Chat - C; the gradient law would still read it as Chat - C and run Chat to the guard's bound
(the windup). So Chat' = 0 on every such sample (after the guard: zero is inside every
guard's map). What still holds there: with Chat' = 0, W' = V' + tr(Ctilde^T Gamma^-1 Chat') =
V', and the cross term w . Ctilde u is no longer cancelled, so (1) is lost on those samples,
as it already is for the clamped torque itself; but Ctilde is constant there, so
tr(Ctilde^T Gamma^-1 Ctilde) does not grow while the limit binds, and every Chat' that
does act is the unsaturated law's, for which (1) holds. W is thus bounded by its value
before the saturation plus the rise of V during it (the bound on the tracking error that
the clamped torque allows), instead of the adaptation's state drifting to the guard's bound.
Samples where the limit does not bind are untouched, bit for bit.

**Composite adaptation** (``composite`` = kappa, ``--composite``; Slotine and Li 1989, with the
estimator of :mod:`clfadapt.sim.estimator_stage`). Through the estimator the law's disturbance
feedforward cancels what the model with Chat misses, (C - Chat) u among it, so the tracking
error that drives the gradient law is near zero and Chat learns nothing (issue 24: |Chat - C|
at 20 s 96% of |C| on the circle through encoders). The estimator's prediction error is the
second source of the classical composite law. The estimator predicts M xdd with
:meth:`predicted_force`, F_pred = J^T (D tau + s) - bias - J^T f_nom - Chat u, and the plant
gives M xdd = J^T (D tau + s) - bias - C u + r (r: delta u, the friction mismatch, a model
error, a payload, a fault not yet known), so the prediction error is::

    e_true = M xdd - F_pred = (Chat - C) u + r = Ctilde u + r                       [N]

and the estimator's residual e = M d^ (``residual``, the detector's filter's
:meth:`~clfadapt.sim.estimator_stage.EstimatorStage.residual`) is its filtered copy. The
gradient of |Ctilde u|^2 / 2 in Chat is (Ctilde u) u^T, so the descent is::

    Chat' = -Gamma (w + kappa e) u^T                                                (2)

(then the guard's map and the anti-windup act on the sum, as on the gradient law's: zero while
a motor is clipped; the dead zone, a bound on abs(X), freezes both terms). What Theorem 1
keeps: the extra rate adds tr(Ctilde^T Gamma^-1 (-kappa Gamma e u^T)) = -kappa (Ctilde u) . e
to W', so with e = Ctilde u (no lag, r = 0)::

    W' <= -sqrt(a^2 + beta^2) - kappa abs(Ctilde u)^2                                  (3)

(1) holds as before, and W now also decreases with the prediction error: Chat moves toward C
along every direction the path excites, even where the feedforward has cancelled the tracking
error. The estimator adds two things. Its lag: e = G * (Ctilde u + r) + noise, G the filter's
step response (90 % in 25 ms); by Young's inequality the extra term is <= -(kappa/2)
abs(Ctilde u)^2 + (kappa/2) abs(e - Ctilde u)^2, so (3) becomes ultimate boundedness with c
grown by (kappa/2) sup abs(e - Ctilde u)^2, and kappa Gamma abs(u)^2 (the rate at which Chat
moves the prediction) must stay well below the filter's bandwidth: the loop Chat -> F_pred ->
d^ -> Chat is then a slow one around the filter (C1's circle: 88 kappa 1/s against about
90 1/s). And r: Chat converges to the C that best explains e along the path, C + E[r u^T]
E[u u^T]^-1. On a constant-speed circle an unmodelled mass m gives r = -m xdd = -m omega
R u (R the rotation by +90 degrees): the path cannot tell it from a skew C, and Chat settles
at C + m omega R (the whole robot's 0.5 kg at omega = pi: 1.57 N s/m on the off-diagonal,
41% of abs(C1)_F). A path whose acceleration is uncorrelated with its velocity (a Lissajous
figure of two frequencies) separates them. Off (``composite=None``) nothing of (2) is computed:
every run is unchanged bit for bit.

With every feature off (D = I, s = 0, no guard, no bound, no layer) the arithmetic of
:meth:`track_floats` is that of the former kernels, operation for operation: Proposition 1's
(``feedforward=False``), the fault-tolerant law's (``effectiveness``/``stuck``/``bound``) and the
tracking law's (``feedforward=True``), so their numbers are kept (``tests/test_law.py`` checks
each against an independent numpy form of the formulas above).

Redundancy: tau_ff and tau_fb lie in range(D J): for its task force J^T D tau the command is
the one of least norm, zero on the failed motors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clfadapt.control.bounded import lin_sontag_ball
from clfadapt.control.clf import check_spd
from clfadapt.control.controller import Law
from clfadapt.control.floatsum import fsum_lr
from clfadapt.control.robust import RobustTerm
from clfadapt.control.saturation import TorqueBound
from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.paper.constants import PAPER_B, PAPER_N, PAPER_P
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.kernel import TaskSpaceOutput
from clfadapt.taskspace.quantized import check_velocity_std, known_sign
from clfadapt.taskspace.state import TaskSpaceState

__all__ = ["COMPOSITE_HORIZON", "COMPOSITE_RATE", "TaskSpaceLaw", "composite_kappa"]

COMPOSITE_RATE: float = 1.0
"""[1/s] the composite adaptation's rate by default (``--composite`` without a value): kappa =
this / (Gamma v^2), v the reference's top speed (:func:`composite_kappa`, :data:`
COMPOSITE_HORIZON`; module docstring, "Composite adaptation").

Why a rate. On a path with E[u u^T] = (v^2 / 2) I (a circle), (2) with e = Ctilde u averages
to Ctilde' = -kappa Gamma (v^2 / 2) Ctilde: the prediction error's part of Ctilde decays with
time constant 2 / (kappa Gamma v^2), whatever the plant's units, so one rate serves the
manipulator (Gamma = 1e4, SI) and the reduced plant (Gamma = 1, paper units) alike.

Picked from the measurement: C1 on ``circle:0.03,0.5`` on the manipulator, 20 s, encoders 65536
+ the Kalman filter, |Chat - C| at 20 s in % of |C|_F / RMS abs(X1) over 10-20 s (kappa Gamma
v^2 in brackets): gradient law alone 96% / 0.097 mm (exact sensing: 5.0% / 0.054 mm); kappa
0.001 [0.09 1/s] 42% / 0.051; 0.003 [0.27] 7.9% / 0.037; 0.01 [0.89] 1.0% / 0.047; 0.03 [2.7]
1.0% / 0.047; 0.1 [8.9] 1.1% / 0.047; 0.3 [27] 0.9% / 0.047 (0.003 against the time constant: 2
/ 0.27 = 7.5 s after the 2 s ramp-in, e^(-18/7.5) = 9%; 7.9% measured). Noise 1e-5, 1e-3
instead: gradient 94% / 0.097, 0.01 0.7% / 0.047; C2 through encoders: 88% / 0.57, 0.01 0.2% /
0.045. The whole robot (motor 1 off at 5 s, found at +44-46 ms for every kappa; RMS over 6-20
s): gradient 99.5% / 0.117 mm; 0.003 40% / 0.043; 0.01 44% / 0.046; 0.03 44% / 0.050; 0.1 45% /
0.053 (the 40-45% is the payload, which the circle cannot tell from a skew C; without it 4.6% at
0.01). On its Lissajous figure: gradient 107% / 0.144 mm with a wrong isolation; 0.003 140% /
40.5 mm (a wrong reversal at 6.1 s, the path infeasible under the 0.5 N m limit); 0.01 10.3% /
0.108; 0.03 30% / 0.108. The reduced plant (``--plant mujoco --noise 1e-4,1e-3 --estimator
kalman --reference circle:0.5,0.2``, Gamma = 1): gradient 99.98%; kappa 0.01 [0.004 1/s] 96.7%;
10 [3.9] 0.04%; 100 [39] 35%. So a rate of 1 1/s: it converges within the 20 s (time constant 2
s), on the whole robot's Lissajous figure the rule's kappa (0.0051 there) ends 4.4% off with the
right motor isolated first (0.106 mm), and it sits well below the rates where it stops working
(39 1/s on the reduced plant; 27 still works on the manipulator) and two decades below the
detector filter's bandwidth (about 90 1/s); beyond it the error does not fall and the RMS rises
slowly. On the manipulator's circle it gives kappa 0.0113."""


COMPOSITE_HORIZON: float = 20.0
"""[s] the rate rule takes the reference's top speed over the run or this long, whichever is
longer: the periodic paths ramp in over their first period, so this covers every frequency
down to 0.05 Hz (a 0.05 s run on the 0.5 Hz circle sees only the start of its ramp: its own
mean speed gave kappa 3e6 instead of 0.011)."""


def composite_kappa(gamma: float, speed2: float, rate: float = COMPOSITE_RATE) -> float:
    """kappa = ``rate`` / (``gamma`` ``speed2``): the composite term's rate (:data:`
    COMPOSITE_RATE`) for the scalar gain Gamma and the path's top abs(xdot_d)^2 [(m/s)^2];
    ConfigurationError for a path that does not move (regulation: give kappa)."""
    g, v2 = float(gamma), float(speed2)
    if not (math.isfinite(g) and g > 0.0):
        raise ConfigurationError(f"the composite rate rule needs a positive Gamma, got {g}")
    if not (math.isfinite(v2) and v2 > 0.0):
        raise ConfigurationError("--composite without KAPPA sets kappa from the reference's "
                                 "speed: give a moving --reference or --composite KAPPA")
    return float(rate) / (g * v2)

_WORST_CASE, _PAPER = RobustTerm.WORST_CASE, RobustTerm.PAPER


@dataclass
class TaskSpaceLaw:
    """The task-space CLF robust adaptive law of the module docstring.

    Args:
        P: SPD matrix of V = X^T P X  # (4, 4); default the paper's [[2I, I], [I, 3I]].
        N: box bounds on delta  # (2,).
        gamma: adaptation gain Gamma, scalar or SPD (2, 2).
        law: ``prop1`` (default) or ``paper-B`` (needs B and torque_bound).
        robust: ``worst-case`` (default), ``paper`` or ``none``.
        B: margin matrix of paper-B  # (4, 4); default the paper's.
        torque_bound: per-actuator bound [N m], scalar or (k,), applied last; None = none.
        friction: nominal friction model for compensation; None = none.
        boundary_layer: width eps [m] of the smooth friction cover; None = the exact cover.
        feedforward: the known terms as a minimum-norm feedforward (tracking) instead of in
            the drift (Proposition 1); see the module docstring.
        effectiveness: health d_j per motor (k,) in [0, 1]; None = all 1.
        stuck: known stuck torques s_j (k,) [N m]; None = all 0.
        bound: per-motor ball radius B [N m] of Lin and Sontag's formula; None = eq. (11).
        guard: an :class:`~clfadapt.taskspace.guard.AdaptGuard` on Chat'; None = none.
        disturbance: a callable () -> (dx, dy) [m/s^2], the estimated unmodelled acceleration
            (a state estimator's d^); in the feedforward form its force -M d^ joins F_ff (a
            disturbance observer; the Proposition-1 form dominates its known terms instead of
            cancelling them, and ignores it); None = none.
        anti_windup: the motors' per-motor limit [N m]: while the command asks some motor
            beyond it, Chat' = 0 (module docstring, "Anti-windup"); None = none.
        composite: kappa of the composite adaptation (module docstring, "Composite
            adaptation"): Chat' gains -kappa Gamma e u^T, e the estimator's prediction error
            read from ``residual``; None = the gradient law alone (bit for bit).
        velocity_std: sigma_v [m/s], the std per axis of the velocity the law sees (an
            encoder's quantization through its filter): the nominal friction's sign only
            where joint j's speed exceeds sigma_v |J_j|
            (:func:`~clfadapt.taskspace.quantized.known_sign`); None = tanh(qd / v_eps)
            (bit for bit). The attribute ``cover_gate`` (a callable () -> bool, None by
            default) drops the friction cover while it returns True (the encoder's "the
            target lies in the count's cell", :mod:`clfadapt.taskspace.quantized`).
    """

    P: np.ndarray = field(default_factory=lambda: PAPER_P.copy())
    N: np.ndarray = field(default_factory=lambda: PAPER_N.copy())
    gamma: float | np.ndarray = 1.0
    law: str | Law = Law.PROP1
    robust: str | RobustTerm = RobustTerm.WORST_CASE
    B: np.ndarray | None = None
    torque_bound: float | np.ndarray | None = None
    friction: FrictionModel | None = None
    boundary_layer: float | None = None
    feedforward: bool = False
    effectiveness: Any = None
    stuck: Any = None
    bound: float | None = None
    guard: Any = None
    disturbance: Any = None
    anti_windup: float | None = None
    composite: float | None = None
    velocity_std: float | None = None

    def __post_init__(self) -> None:
        self.P = check_spd(self.P)
        if self.P.shape != (4, 4):
            raise ShapeError(f"P has shape {self.P.shape}, expected (4, 4)")
        self.N = np.asarray(self.N, dtype=float)
        if self.N.shape != (2,) or np.any(self.N < 0):
            raise ConfigurationError(f"N must be two non-negative bounds, got {self.N}")
        self.law = Law.parse(self.law)
        self.robust = RobustTerm.parse(self.robust)
        G = np.asarray(self.gamma, dtype=float)
        G = G * np.eye(2) if G.ndim == 0 else G
        self.gamma_matrix = check_spd(G, "Gamma")
        if self.gamma_matrix.shape != (2, 2):
            raise ShapeError(f"Gamma has shape {G.shape}, expected () or (2, 2)")
        self.gamma_inv = np.linalg.inv(self.gamma_matrix)
        if self.law is Law.PAPER_B:
            self.B = PAPER_B.copy() if self.B is None else np.asarray(self.B, dtype=float)
            if self.B.shape != (4, 4):
                raise ShapeError(f"B has shape {self.B.shape}, expected (4, 4)")
            if self.torque_bound is None and self.bound is None:
                raise ConfigurationError(
                    "law paper-B needs an explicit torque bound: its a > 0 on {L_g V = 0} "
                    "commands unbounded torque near that set"
                )
        self._bound = TorqueBound.parse(self.torque_bound)
        self._bl2 = None  # 2 eps: e_j = 2 eps |row_j(J M^-1)|
        if self.boundary_layer is not None:
            if not (math.isfinite(self.boundary_layer) and self.boundary_layer > 0.0):
                raise ConfigurationError(
                    f"boundary layer must be a positive width [m], got {self.boundary_layer}")
            self._bl2 = 2.0 * float(self.boundary_layer)
        if self.bound is not None and not (math.isfinite(self.bound) and self.bound > 0.0):
            raise ConfigurationError(f"bound must be positive [N m], got {self.bound}")
        if self.anti_windup is not None and not (math.isfinite(self.anti_windup)
                                                 and self.anti_windup > 0.0):
            raise ConfigurationError(
                f"anti-windup needs the motors' positive limit [N m], got {self.anti_windup}")
        self._aw = None if self.anti_windup is None else float(self.anti_windup)
        if self.composite is not None and not (math.isfinite(self.composite)
                                               and self.composite > 0.0):
            raise ConfigurationError(
                f"the composite adaptation's kappa must be positive, got {self.composite}")
        self._kappa = None if self.composite is None else float(self.composite)
        self._qsv = (None if self.velocity_std is None
                     else check_velocity_std(self.velocity_std))
        self.cover_gate: Any = None  # () -> bool: True drops the friction cover (encoders)
        # the composite term's prediction error: a callable () -> (ex, ey) [N], M d^ of the
        # estimator (EstimatorStage.residual; set by imperfections.attach_estimator)
        self.residual: Any = None
        self.feedforward = bool(self.feedforward)
        # float copies for the hot path
        self._Pf = tuple(float(v) for v in self.P.reshape(-1))
        self._PB2f = (None if self.law is not Law.PAPER_B
                      else tuple(float(v) for v in (self.P @ self.B).reshape(-1)))
        self._N1, self._N2 = (float(v) for v in self.N)
        self._Gf = tuple(float(v) for v in self.gamma_matrix.reshape(-1))
        self._Gif = tuple(float(v) for v in self.gamma_inv.reshape(-1))
        self._rates = None if self.guard is None or self.guard.kind == "none" \
            else self.guard.rates
        self._eff: list[float] | None = None
        self._stuck: list[float] | None = None
        self.set_health(self.effectiveness, self.stuck)
        self.keep_mismatch = False  # a supervisor (the detector) asks for last_mismatch
        # filled by every call, for a supervisor: the known force -bias - J^T f_nom (+ J^T s
        # for the regulation form) [N], the regressor u = xdot [m/s], the mismatch bounds
        self.last_known = (0.0, 0.0)
        self.last_u = (0.0, 0.0)
        self.last_mismatch: list[float] = []
        self.last_J: list[list[float]] = []

    def set_quantization(self, velocity_std: float | None, cover_gate: Any = None) -> None:
        """The encoder's treatment (:mod:`clfadapt.taskspace.quantized`): the velocity
        estimate's std sigma_v [m/s] for the friction's sign (None: tanh(qd / v_eps)) and the
        cell gate, a callable () -> bool that drops the friction cover while True (None:
        none)."""
        self.velocity_std = velocity_std
        self._qsv = None if velocity_std is None else check_velocity_std(velocity_std)
        self.cover_gate = cover_gate

    def set_guard(self, guard: Any) -> None:
        """Put an :class:`~clfadapt.taskspace.guard.AdaptGuard` on Chat' (None: none)."""
        self.guard = guard
        self._rates = None if guard is None or guard.kind == "none" else guard.rates

    # -- health (the fault-aware supervisor changes it during a run) ------------------------
    def set_health(self, effectiveness: Any, stuck: Any) -> None:
        """New d (k,) in [0, 1] and s (k,) [N m]; None = healthy / no stuck torque."""
        eff = None if effectiveness is None else [float(v) for v in effectiveness]
        st = None if stuck is None else [float(v) for v in stuck]
        if eff is not None and not all(0.0 <= v <= 1.0 for v in eff):
            raise ConfigurationError(f"effectiveness must be in [0, 1], got {eff}")
        if st is not None and not all(math.isfinite(v) for v in st):
            raise ConfigurationError(f"stuck torques must be finite, got {st}")
        if eff is not None and st is not None and len(eff) != len(st):
            raise ShapeError(f"effectiveness has {len(eff)} entries, stuck {len(st)}")
        self.effectiveness = None if eff is None else tuple(eff)
        self.stuck = None if st is None else tuple(st)
        self._eff = eff
        self._stuck = st

    # -- the law ------------------------------------------------------------------------
    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray,
                 xdot_d: tuple[float, float] = (0.0, 0.0),
                 xdd_d: tuple[float, float] = (0.0, 0.0)) -> TaskSpaceOutput:
        """tau and Chat' for the (error) state ``st``, the estimate ``c_hat`` (2, 2) and the
        reference's velocity ``xdot_d`` and acceleration ``xdd_d`` (2,) (zero: regulation)."""
        x1x, x1y = st.x1.tolist()
        x2x, x2y = st.x2.tolist()
        (c11, c12), (c21, c22) = np.asarray(c_hat, dtype=float).tolist()
        vdx, vdy = (float(v) for v in xdot_d)
        adx, ady = (float(v) for v in xdd_d)
        tau, d11, d12, d21, d22, V, a, beta, saturated = self.track_floats(
            x1x, x1y, x2x, x2y, vdx, vdy, adx, ady, st.M.tolist(), st.J.tolist(),
            st.bias.tolist(), c11, c12, c21, c22,
        )
        c_dot = np.array([[d11, d12], [d21, d22]])
        return TaskSpaceOutput(np.array(tau), c_dot, V, a, beta, saturated)

    def law_floats(
        self, x1x: float, x1y: float, x2x: float, x2y: float, M: list[list[float]],
        J: list[list[float]], bias: list[float], c11: float, c12: float, c21: float, c22: float,
    ) -> tuple[list[float], float, float, float, float, float, float, float, bool]:
        """The regulation entry (:class:`~clfadapt.taskspace.kernel.FloatKernel`): the kernel
        with xdot_d = xdd_d = 0."""
        return self.track_floats(x1x, x1y, x2x, x2y, 0.0, 0.0, 0.0, 0.0, M, J, bias,
                                 c11, c12, c21, c22)

    def track_floats(
        self, x1x: float, x1y: float, x2x: float, x2y: float, vdx: float, vdy: float,
        adx: float, ady: float, M: list[list[float]], J: list[list[float]], bias: list[float],
        c11: float, c12: float, c21: float, c22: float,
    ) -> tuple[list[float], float, float, float, float, float, float, float, bool]:
        """The one float kernel: (tau (k,), Chat' (4 floats, row-major), V, a, beta, saturated)
        at the error state X, for the reference velocity (vdx, vdy) [m/s] and acceleration
        (adx, ady) [m/s^2]; ``M`` (2, 2), ``J`` (k, 2), ``bias`` (2,) as nested lists."""
        p00, p01, p02, p03, p10, p11, p12, p13, p20, p21, p22, p23, p30, p31, p32, p33 = self._Pf
        v0 = 2.0 * (p00 * x1x + p01 * x1y + p02 * x2x + p03 * x2y)  # V_x = 2 P X
        v1 = 2.0 * (p10 * x1x + p11 * x1y + p12 * x2x + p13 * x2y)
        v2 = 2.0 * (p20 * x1x + p21 * x1y + p22 * x2x + p23 * x2y)
        v3 = 2.0 * (p30 * x1x + p31 * x1y + p32 * x2x + p33 * x2y)
        V = 0.5 * (v0 * x1x + v1 * x1y + v2 * x2x + v3 * x2y)
        (m11, m12), (m21, m22) = M
        det = m11 * m22 - m12 * m12
        w1 = (m22 * v2 - m12 * v3) / det  # w = M^-1 v2 = (L_e V)^T
        w2 = (m11 * v3 - m12 * v2) / det
        ff = self.feedforward
        ux = x2x + vdx  # u = xdot, the regressor of C (X2 in regulation)
        uy = x2y + vdy
        bx, by = bias
        kx = -bx  # the known force -bias - J^T f_nom
        ky = -by
        k = len(J)
        eff = self._eff
        if eff is not None and len(eff) != k:
            raise ShapeError(f"effectiveness has {len(eff)} entries, J has {k} rows")
        lgv = []  # L_g V = (D J w)^T, (k,)
        beta = 0.0
        rho_f = 0.0  # the friction cover, over every joint
        keep = self.keep_mismatch
        mism: list[float] = []
        g11 = g12 = g22 = 0.0  # J^T D^2 J (the feedforward's allocation)
        if ff:  # F_ff = M xdd_d + bias + Chat u (+ J^T f_nom in the loop, - J^T s below)
            fx = m11 * adx + m12 * ady + bx + c11 * ux + c12 * uy
            fy = m21 * adx + m22 * ady + by + c21 * ux + c22 * uy
        fr = self.friction
        bl2 = self._bl2
        tanh = math.tanh
        qsv = self._qsv
        gate = self.cover_gate
        cover = gate is None or not gate()  # False: the target lies in the count's cell
        for j, (jx, jy) in enumerate(J):
            gj = jx * w1 + jy * w2  # (J w)_j, the full row
            if eff is None:
                g = gj
                g11 += jx * jx
                g12 += jx * jy
                g22 += jy * jy
            else:
                e = eff[j]
                g = e * gj
                e2 = e * e
                g11 += e2 * jx * jx
                g12 += e2 * jx * jy
                g22 += e2 * jy * jy
            lgv.append(g)
            beta += g * g
            if fr is None:
                if keep:
                    mism.append(0.0)
                continue
            fc, b = fr._coulomb[j], fr._viscous[j]
            qd = jx * ux + jy * uy
            if qsv is None:
                th = tanh(qd / fr.v_eps)
            else:  # the sign only beyond the speed estimate's std (taskspace/quantized.py)
                th = known_sign(qd, qsv * math.hypot(jx, jy))
            t = fc * th + b * qd
            kx -= jx * t
            ky -= jy * t
            if ff:
                fx += jx * t
                fy += jy * t
            ath = th if th >= 0.0 else -th
            if not cover:
                pass
            elif bl2 is not None:
                ej = bl2 * math.hypot((jx * m22 - jy * m12) / det, (jy * m11 - jx * m12) / det)
                if ej > 0.0:
                    rho_f += gj * tanh(gj / ej) * fc * (1.0 - ath)
            else:
                rho_f += (gj if gj >= 0.0 else -gj) * fc * (1.0 - ath)
            if keep:
                mism.append(fc * (1.0 - ath))
        if keep:
            self.last_mismatch = mism
            self.last_J = J
        stuck = self._stuck
        sx = sy = 0.0
        has_stuck = stuck is not None and any(sj != 0.0 for sj in stuck)
        if has_stuck:
            for (jx, jy), sj in zip(J, stuck, strict=True):  # type: ignore[arg-type]
                sx += jx * sj
                sy += jy * sj
        self.last_u = (ux, uy)
        robust = self.robust
        tau_ff: list[float] | None = None
        dob = self.disturbance if ff else None
        if dob is not None:  # the estimated unmodelled force, cancelled: F_d = -M d^
            dhx, dhy = dob()
            fdx = -(m11 * dhx + m12 * dhy)
            fdy = -(m21 * dhx + m22 * dhy)
        if ff:  # tracking: cancel the known force and Chat u by a feedforward
            if has_stuck:
                fx -= sx
                fy -= sy
            if dob is not None:
                fx += fdx
                fy += fdy
            gdet = g11 * g22 - g12 * g12
            if gdet > 0.0:
                y1 = (g22 * fx - g12 * fy) / gdet
                y2 = (g11 * fy - g12 * fx) / gdet
                if eff is None:
                    tau_ff = [jx * y1 + jy * y2 for jx, jy in J]
                else:
                    tau_ff = [e * (jx * y1 + jy * y2) for (jx, jy), e in zip(J, eff, strict=True)]
            self.last_known = (kx + sx, ky + sy)
            a = v0 * x2x + v1 * x2y  # L_f V, f = (X2 ; 0)
            if robust is _WORST_CASE:
                u1 = w1 * ux
                u2 = w2 * uy
                a += (self._N1 * (u1 if u1 >= 0.0 else -u1)
                      + self._N2 * (u2 if u2 >= 0.0 else -u2) + rho_f)
            elif robust is _PAPER:
                a += self._N1 * (w1 * ux) + self._N2 * (w2 * uy)
        else:  # Proposition 1: the known terms in the drift
            if has_stuck:
                tau_ff = _cancel_stuck(J, eff or [1.0] * k, sx, sy)
            self.last_known = (kx + sx, ky + sy) if has_stuck else (kx, ky)
            a = v0 * x2x + v1 * x2y + w1 * kx + w2 * ky  # L_f V
            a -= w1 * (c11 * ux + c12 * uy) + w2 * (c21 * ux + c22 * uy)  # L_{Chat} V
            if robust is _WORST_CASE:
                u1 = w1 * ux
                u2 = w2 * uy
                a += (self._N1 * (u1 if u1 >= 0.0 else -u1)
                      + self._N2 * (u2 if u2 >= 0.0 else -u2) + rho_f)
            elif robust is _PAPER:
                a += self._N1 * w1 * ux + self._N2 * w2 * uy
        q = self._PB2f
        if q is not None:  # paper-B margin V_x B X = 2 X^T P B X
            s0 = q[0] * x1x + q[1] * x1y + q[2] * x2x + q[3] * x2y
            s1 = q[4] * x1x + q[5] * x1y + q[6] * x2x + q[7] * x2y
            s2 = q[8] * x1x + q[9] * x1y + q[10] * x2x + q[11] * x2y
            s3 = q[12] * x1x + q[13] * x1y + q[14] * x2x + q[15] * x2y
            a += 2.0 * (x1x * s0 + x1y * s1 + x2x * s2 + x2y * s3)
        saturated = False
        if self.bound is None:
            if beta <= 0.0:  # Sontag's p_s (eq. (11)), without cancellation
                p = 0.0
            else:
                rr = math.hypot(a, beta)
                p = (a + rr) / beta if a >= 0.0 else beta / (rr - a)
            p = -p
            tau = [p * g for g in lgv]  # -p_s L_g V
        elif tau_ff is None:
            tau, saturated = lin_sontag_ball(a, lgv, self.bound)
        else:  # the feedforward takes its share of the ball first
            room = self.bound - math.sqrt(fsum_lr(v * v for v in tau_ff))
            if room > 0.0:
                tau, saturated = lin_sontag_ball(a, lgv, room)
            else:
                tau, saturated = [0.0] * k, True
        if tau_ff is not None:
            tau = [c + u for u, c in zip(tau, tau_ff, strict=True)]
        if self._bound is not None:
            tau, sat2 = self._bound.scale(tau)
            saturated = saturated or sat2
        h11, h12, h21, h22 = self._Gf
        r1 = -(h11 * w1 + h12 * w2)  # r = -Gamma w; Chat' = r u^T
        r2 = -(h21 * w1 + h22 * w2)
        d11, d12, d21, d22 = r1 * ux, r1 * uy, r2 * ux, r2 * uy
        kap = self._kappa
        if kap is not None:  # composite: Chat' -= kappa Gamma e u^T, e = M d^ ~ Ctilde u
            src = self.residual
            if src is None:
                raise ConfigurationError("the composite adaptation needs the estimator's "
                                         "residual (residual is None)")
            ex, ey = src()
            q1 = kap * (h11 * ex + h12 * ey)  # kappa Gamma e
            q2 = kap * (h21 * ex + h22 * ey)
            d11 -= q1 * ux
            d12 -= q1 * uy
            d21 -= q2 * ux
            d22 -= q2 * uy
        rates = self._rates
        if rates is not None:
            d11, d12, d21, d22 = rates(x1x, x1y, x2x, x2y, c11, c12, c21, c22,
                                       d11, d12, d21, d22)
        aw = self._aw
        if aw is not None:  # anti-windup: no adaptation while a motor cannot deliver
            for v in tau:
                if v > aw or v < -aw:
                    d11 = d12 = d21 = d22 = 0.0
                    break
        return (tau, d11, d12, d21, d22, V, a, beta, saturated)

    def predicted_force(self, tau: list[float], c11: float, c12: float, c21: float,
                        c22: float) -> tuple[float, float]:
        """What the law's model predicts for M xdd after its last call, for the command
        ``tau`` (k,): J^T (D tau + s) - bias - J^T f_nom(J u) - Chat u [N] (true coordinates;
        the detector's F_pred and the estimator's prediction). Needs ``keep_mismatch`` on
        (the call then keeps its ``J``)."""
        fx, fy = self.last_known
        eff = self._eff
        for j, ((jx, jy), u) in enumerate(zip(self.last_J, tau, strict=True)):
            d = u if eff is None else eff[j] * u
            fx += jx * d
            fy += jy * d
        ux, uy = self.last_u
        fx -= c11 * ux + c12 * uy
        fy -= c21 * ux + c22 * uy
        return fx, fy

    # -- what the theory says about it --------------------------------------------------
    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """W = V + 1/2 tr((Chat - C)^T Gamma^-1 (Chat - C)) (eq. (13) with the gain)."""
        if (type(c_hat) is not np.ndarray or c_hat.shape != (2, 2)
                or type(c_true) is not np.ndarray or c_true.shape != (2, 2)):
            E = c_hat - c_true
            return V + 0.5 * float(np.sum(E * (self.gamma_inv @ E)))
        (h11, h12), (h21, h22) = c_hat.tolist()
        (t11, t12), (t21, t22) = c_true.tolist()
        e11, e12, e21, e22 = h11 - t11, h12 - t12, h21 - t21, h22 - t22
        g11, g12, g21, g22 = self._Gif
        return V + 0.5 * (e11 * (g11 * e11 + g12 * e21) + e12 * (g11 * e12 + g12 * e22)
                          + e21 * (g21 * e11 + g22 * e21) + e22 * (g21 * e12 + g22 * e22))

    def terms(
        self, x: np.ndarray, M: np.ndarray, J: np.ndarray, c_hat: np.ndarray | None = None
    ) -> tuple[float, np.ndarray, float]:
        """(a, L_g V, V) at the (error) state x  # (4,) for fixed M, J, x_d = const."""
        st = TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2))
        out = self(st, np.zeros((2, 2)) if c_hat is None else c_hat)
        v2 = 2.0 * (self.P[2:] @ x)
        lgv = J @ np.linalg.solve(M, v2)
        return out.a, lgv, out.V


def _cancel_stuck(J: list[list[float]], eff: list[float], sx: float, sy: float,
                  ) -> list[float] | None:
    """tau_c (k,): the least-norm command with J^T D tau_c = -F_s, F_s = J^T s = (sx, sy).

    tau_c = -D J (J^T D^2 J)^-1 F_s; None (no cancellation) where J^T D^2 J is singular.
    """
    a00 = a01 = a11 = 0.0
    for (jx, jy), e in zip(J, eff, strict=True):
        e2 = e * e
        a00 += e2 * jx * jx
        a01 += e2 * jx * jy
        a11 += e2 * jy * jy
    det = a00 * a11 - a01 * a01
    if not det > 0.0:
        return None
    yx = -(a11 * sx - a01 * sy) / det  # y = -(J^T D^2 J)^-1 F_s
    yy = -(a00 * sy - a01 * sx) / det
    return [e * (jx * yx + jy * yy) for (jx, jy), e in zip(J, eff, strict=True)]
