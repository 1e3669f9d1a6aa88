"""A smooth friction robust term against the chatter at rest (``--boundary-layer EPS``).

The exact robust term for the Coulomb-friction mismatch (:mod:`clfadapt.taskspace.friction`)
is rho_f = sum_j |g_j| fc_j m_j, with g = L_g V = J w (k,), m_j = 1 - |tanh(qd_j / v_eps)|.
At rest m_j = 1, so rho_f = sum_j fc_j |g_j|: of first order in X while beta = |g|^2 is of
second. Sontag's gain is then p ~ 2 a / beta ~ 2 sum fc_j |g_j| / |g|^2, and tau = -p g has a
size of the order of fc that does not vanish as X -> 0, with the direction of g: a switching
(sliding-mode) torque. Held for a 1 ms step it makes the limit cycle the issue measured: the
velocity flips between about 3e-4 and 2e-6 m/s from one step to the next.

Smooth term. With the paper's P, w = M^-1 v2, v2 = 2 s, s = P21 X1 + P22 X2 (= X1 + 3 X2)
[m], so g_j = 2 r_j . s with r_j the j-th row of J M^-1. For a width eps [m] on s, let
eps_j = 2 eps |r_j| (the value of |g_j| at |s| = eps in the worst direction) and::

    rho_f,eps = sum_j fc_j m_j g_j tanh(g_j / eps_j)

It is smooth, even, of second order in g at g = 0 (g_j^2 / eps_j), and tends to the exact term
as eps -> 0. It is what the controller puts in a (TaskSpaceController(boundary_layer=eps)).

Bound. For every x, |x| - x tanh(x / e) <= kappa e with kappa = max_u u (1 - tanh u) =
0.2785 (at u = 0.639). Theorem 1's chain, with the true friction mismatch d_j
(|d_j| <= fc_j m_j), gives W' <= a_exact + L_g V tau with a_exact = a - rho_f,eps + rho_f, so::

    W' <= -sqrt(a^2 + beta^2) + eps_b,    eps_b = kappa sum_j fc_j m_j eps_j
                                               <= 2 kappa eps sum_j fc_j |row_j(J M^-1)|

(:func:`violation_bound`). W decreases wherever sqrt(a^2 + beta^2) > eps_b: W can rise only
inside the set {sqrt(a^2 + beta^2) <= eps_b}, and there at most at the rate eps_b. That set
shrinks to the origin with eps: near it a and beta are quadratic forms of X, and a < 0 where
beta = 0 (condition (8)), so sqrt(a^2 + beta^2) >= c |X|^2 for some c > 0 and the set lies
within |X| <= sqrt(eps_b / c) ~ sqrt(eps). Integrating, the mean of c |X|^2 over [0, T] is at
most eps_b + W(0) / T: the ultimate bound (in the mean) is |X|_rms <= sqrt(eps_b / c).
On the manipulator at home (fc_j = 0.05 N m, |r_j| = 3.14 /kg): eps_b = 0.262 eps [1/s, W's
units per second, eps in m] at rest. The tests check the vector-field bound by finite
differences with the worst admissible friction (and that it is reached to within a factor 2,
so it is not loose), and that along a run W never rises by more than eps_b dt per step.

What it gives up: inside the layer the robust term no longer dominates the worst stiction, so
the mechanism may rest where the torque the law spends, about 2 fc |s| / eps per joint, is
below the break-away torque: a position error of the order of eps. MuJoCo's dry friction is
soft and creeps, so in simulation it keeps converging, slowly.

**The width rule** (:func:`layer_width`; an arm's ``boundary_layer="auto"``,
:func:`clfadapt.sim.arm_loop.simulate_arm`). With the exact cover, at rest (X2 = 0, so the
drift's v1 . X2 vanishes) a = rho_f is of first order in s and beta of second, so Sontag's
p -> 2 a / beta and the feedback -p L_g V tends to a torque of fixed size along +-d as
s = |s| d -> 0 from either side: a relay. Its jump tau+ - tau- (k,), held for one step dt,
moves the task velocity by dt M^-1 J^T (tau+ - tau-) and the sliding variable
s = X1 + P21^-1 P22 X2 (X1 moves by O(dt^2)) by::

    delta_s(d) = |P21^-1 P22 dt M^-1 J^T (tau+(d) - tau-(d))|     [model length]

and the sampled loop flips s by about delta_s / 2 every step (the period-2 chatter). Inside a
layer of width eps the cover is second order in g, so the feedback is linear in s with a slope
proportional to 1 / eps: one step maps s to (I - A(d) / eps) s with

    K = max_d |P21^-1 P22 dt M^-1 J^T d tau_eps / d s . d| eps     [model length]

the law's own derivative (independent of eps where the layer's term dominates). The scalar
sampled loop s+ = (1 - K / eps) s decays monotonically iff eps >= K (gain K / eps <= 1),
oscillates and converges for K / 2 < eps < K, and chatters below K / 2. K is smaller than
delta_s: the relay's torque is reached only at g_i / e_i >> 1, while the layer's slope is
tanh's at 0 over the cover's |g|; on arm7 K = 0.35 delta_s. Both are computed numerically
from the law (:func:`layer_width`: the exact law at s = +-h d, h = 1e-9, and the
layered law at h = 1e-3 eps, over LAYER_DIRECTIONS directions d and a pattern search around
the best one, at the start pose's M, J, F, fl, dt; X2 = 0, xdot_d = 0, Chat = 0, no
disturbance feedforward).

The rule: eps = LAYER_C K with LAYER_C = 3/4, a discrete gain of 4/3: convergent (the
oscillating mode shrinks by 1/3 a step) with a margin of 1.5 to the chatter's K / 2, at 3/4
of the width that monotone decay needs (the rest error grows about linearly with eps,
below). Measured on arm7 (MuJoCo 4.1.0, round 38's widths table and this round's runs):
K = 4.07e-4 m, delta_s = 1.16e-3 m (1.25e-3 along the 3 cm circle: the worst-case robust
term N |w u| is of first order in s too once xdot_d != 0; the layer does not smooth it), so
the rule gives 3.05e-4 m. Tracking chatters up to 2e-4 m (= 0.49 K, gain 2.04: the
predicted edge) and not from 3e-4 m on: the rule's linear sampled loop is tracking's. While
regulating the joints come to rest, and MuJoCo's near-rigid dry friction absorbs every
torque below break-away: a stick that the sliding loop of the rule does not have, which ends
the cycle at smaller widths (7e-5 m = 0.17 K measured); the rule does not model it, so it
is conservative there, and the regulating error, of the order of the width, grows with it
(the rest rule, below, models it).

**The rest rule** (:func:`rest_width`; an arm's ``boundary_layer="rest"``, the arm CLI's
default at a point). Where the joints come to rest the width rule's sliding loop is not the
one that chatters, and its width rests far off; this rule is derived for the stick.

*What did not hold up: the stuck joints' mobility.* MuJoCo's dry friction rows are soft: in
their quadratic (stick) zone d qacc / d tau = M^-1 - M^-1 F^T (F M^-1 F^T + R)^-1 F M^-1
(F the rows, R = efc_R; central differences of mj_forward's qacc with gravity held by
qfrc_applied agree to 2e-13), on arm7 at home 0.0009 to 0.012 of M^-1 in its eigenvalues
(R / A ~ (1 - d) / d, solimp's d = 0.999); and the rows' reference -b v with dt b = 2 dt /
(dmax tc) = 1.0001 (solref tc = 4 ms = 2 dt) takes the velocity out in one step, so the
stuck loop is s_{k+1} = X1 - (K_stick / eps) s_k, stable iff eps > K_stick. With that
mobility in place of M^-1 in K, K_stick = 1.46e-6 m = 0.0036 K: a rule near 1.5e-6 m. But
every width up to 5.8e-5 m chatters (below): there the layer's torque exceeds break-away
(the exact cover's relay torque is 2.3 to 6.4 times the worst joint's frictionloss, over
the directions of s), the joints slip, and the stuck loop is not the one that runs.

*What does: the stick-slip cycle.* A period-2 cycle s -> -s of amplitude y reverses the joint
velocity every step, v -> -v, so M (v+ - v) / dt = t + f with t the command's torque on the
rows and f opposing the new velocity, up to fl_i per row: the net torque is t - a(t),
a_i(t) = sign(t_i) min(|t_i|, fl_i), and it must move s by 2 y in one step::

    rho(eps) = max_{d, y} |P21^-1 P22 dt M^-1 (J^T u - F^T a(B u))| / (2 y),  u = tau(y d)

(:func:`cycle_gain`; B the rows' torque of the command, the law at rest as in
:func:`layer_width`, 96 directions x 40 amplitudes y / eps in [0.05, 20], then a pattern
search): a cycle exists iff rho >= 1. Without friction (a = 0) rho -> K / (2 eps) as y -> 0,
the width rule's chatter edge K / 2. With it the layer's linear part, below break-away, is
absorbed (no cycle there: the joints stick), and rho peaks at y ~ 1.5 eps, where the layer's
torque has saturated above break-away. The edge is rho(edge) = 1 (the iteration eps <- eps
rho: rho eps is nearly constant in eps). Below the edge the cycle coexists with rest (a
toy engine of tests/test_layer_rule.py, at 0.95 edge, chatters from the cycle's amplitude and
rests from 0.6 of it), so whether a run chatters there depends on how it arrives; above it no
cycle exists. On arm7 at home: **edge = 6.10e-5 m = 0.152 K**.

The rule: eps = REST_C edge with REST_C = 1.2 (rho <= 0.83): a choice between two measured
limits, not derived. The stuck joints hold s where the layer's torque is below break-away,
so the rest error grows about linearly with eps (below: 8e-5 m = 1.31 edge already rests
worse than the exact cover after the default step), and the prediction came out 2 to 6 %
below the measured edge (the model's one-step rigid stop; the start pose's numbers while the
arm rests at the target), which a factor must cover. arm7: **7.32e-5 m** (0.182 K).
Measured (MuJoCo 4.1.0, compiled 20-s runs regulating to the default 5.4 cm offset, rms of
|e| from 2 s, MuJoCo's Newton iterations a step from 2 s along the run's own inputs
replayed, the share of steps from 2 s where some command's change reverses, changes below
1e-9 left out; the bare fall from the start pose iterates 0.8 a step)::

    width m           / K    rms um  last 2 s  Newton  reversals
    exact                     38.0    27.4      6.65    1.000
    5e-5              0.124   17.4     6.6      7.02    1.000
    5.8e-5            0.144   16.3     3.4      4.38    0.579
    6.2e-5            0.154   14.2     3.0      1.69    0.159
    6.5e-5            0.162   25.6    18.6      0.80    0.000
    7e-5              0.174   29.9    22.1      0.80    0.000
    7.32e-5 (rest)    0.182   32.9    24.5      0.79    0.000
    8e-5              0.199   40.7    30.7      0.79    0.000
    1e-4              0.249   57.3    45.0      0.75    0.000
    3.01e-4 (auto)    0.750  182.8   161.9      0.73    0.001

The chatter ceases between 6.2e-5 and 6.5e-5 m (predicted 6.10e-5); the chattering widths
rest closer (their chatter is a dither that breaks the stick), at the exact cover's cost in
the solver. Over the bare step (``arm7_over_bare``, two processes of 5 rounds, load 1.8 and
3): the rest rule 1.43x and 1.46x, the exact cover 2.19x and 2.38x. After a minimum-jerk
move the exact cover's dither does better: ``minjerk:0.02,0,1`` rests at 1.0 um exact
against 33.0 um at the rest rule (4.70 against 0.73 Newton iterations),
``minjerk:0.05,-0.02,1`` at 36.8 against 35.3 um; so the arm CLI
takes the rest rule at ``point`` and keeps the exact cover along ``minjerk`` and
``minjerk3`` (:func:`clfadapt.run.arm_cli.arm_layer`).

The rule needs the worst case over the pose: M, J and F change along a path, which is in
task space (the joint path follows from the null-space posture), so it is evaluated at the
start pose; the reference's velocity does not enter K (the exact cover's fl is constant;
with a friction model fl = fc (1 - |tanh(qd / v_eps)|) <= fc, at rest the largest).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import pickle
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from clfadapt.taskspace.controller import TaskSpaceController

__all__ = ["CYCLE_SPAN", "KAPPA", "LAYER_C", "LAYER_DIRECTIONS", "REST_C", "LayerRule",
           "RestRule", "cycle_gain", "directions", "layer_width", "rest_width",
           "violation_bound"]

KAPPA = 0.27846454276107374  # max_u u (1 - tanh u)
LAYER_C = 0.75
"""The width rule's factor: eps = LAYER_C K, a sampled gain K / eps = 4/3 (module docstring)."""
LAYER_DIRECTIONS = 96
"""Directions d of s the rule searches (m = 3: a Fibonacci sphere; m = 2: a half circle)."""


def _kappa() -> float:
    """max_u u (1 - tanh u), by bisection on its derivative (the constant's check)."""
    lo, hi = 0.1, 2.0
    for _ in range(200):
        u = 0.5 * (lo + hi)
        d = 1.0 - math.tanh(u) - u / math.cosh(u) ** 2
        lo, hi = (u, hi) if d > 0.0 else (lo, u)
    u = 0.5 * (lo + hi)
    return u * (1.0 - math.tanh(u))


def violation_bound(ctrl: TaskSpaceController, M: np.ndarray, J: np.ndarray,
                    x2: np.ndarray) -> float:
    """eps_b = kappa sum_j fc_j m_j eps_j: how much W' may exceed -sqrt(a^2 + beta^2) with the
    smooth term at task-space mass M (2, 2), Jacobian J (k, 2) and velocity x2 (2,) [m/s].
    0 without a boundary layer or friction model."""
    fr, eps = ctrl.friction, ctrl.boundary_layer
    if fr is None or eps is None:
        return 0.0
    R = np.asarray(J, dtype=float) @ np.linalg.inv(np.asarray(M, dtype=float))  # rows r_j
    e = 2.0 * eps * np.hypot(R[:, 0], R[:, 1])
    m = 1.0 - np.abs(np.tanh((np.asarray(J) @ np.asarray(x2, dtype=float)) / fr.v_eps))
    return float(KAPPA * np.sum(fr.coulomb * m * e))


class LayerRule(NamedTuple):
    """The width rule's numbers (module docstring, "The width rule"), in model length."""

    width: float  # eps = c K
    K: float  # the layer's slope constant: the sampled gain is K / eps
    delta_s: float  # the exact cover's one-step jump of s (worst direction)
    c: float  # the factor


def directions(m: int, n: int = LAYER_DIRECTIONS) -> np.ndarray:
    """n unit vectors (n, m) spread over the sphere (m = 3) or a half circle (m = 2)."""
    if m == 2:
        t = np.pi * (np.arange(n) + 0.5) / n
        return np.stack([np.cos(t), np.sin(t)], axis=1)
    i = np.arange(n) + 0.5
    phi = np.arccos(1.0 - 2.0 * i / n)
    th = np.pi * (1.0 + math.sqrt(5.0)) * i
    return np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], axis=1)


def _s_one(law: Any, h: float, d: np.ndarray, M: np.ndarray, J: np.ndarray,
           friction: tuple[np.ndarray, np.ndarray], dt: float) -> float:
    """|P21^-1 P22 dt M^-1 J^T (tau(h d) - tau(-h d))| of ``law`` at rest (d unit, (m,))."""
    m = law.m
    S = np.linalg.solve(law.P[m:, :m], law.P[m:, m:])
    z, zm = np.zeros(m), np.zeros((m, m))
    tp = law(h * d, z, z, z, M, J, z, zm, friction=friction).tau
    tn = law(-h * d, z, z, z, M, J, z, zm, friction=friction).tau
    return float(np.linalg.norm(S @ (dt * np.linalg.solve(M, J.T @ (tp - tn)))))


def _s_step(law: Any, h: float, D: np.ndarray, M: np.ndarray, J: np.ndarray,
            friction: tuple[np.ndarray, np.ndarray], dt: float) -> tuple[float, np.ndarray]:
    """(max_d :func:`_s_one`, its d) over the directions D (n, m) and then a pattern search
    around the best one (the cover's |.| has kinks, where a grid's maximum can lie between
    its points)."""
    m = law.m

    def step(d: np.ndarray) -> float:
        return _s_one(law, h, d / np.linalg.norm(d), M, J, friction, dt)

    vals = [step(d) for d in D]
    j = int(np.argmax(vals))
    best, d = vals[j], D[j] / np.linalg.norm(D[j])
    r = 0.5 * math.sqrt(4.0 * math.pi / len(D)) if m == 3 else math.pi / len(D)
    while r > 1e-4:  # shrink the pattern where no neighbour is higher
        moved = False
        for e in np.eye(m):
            for sg in (1.0, -1.0):
                c = d + sg * r * e
                v = step(c)
                if v > best:
                    best, d, moved = v, c / np.linalg.norm(c), True
        if not moved:
            r *= 0.5
    return best, d


_MEMO: dict[bytes, Any] = {}
_MEMO_SIZE = 64


def _memo(fn: Callable[..., Any], *args: Any) -> Any:
    """fn(*args), kept by the digest of its pickled arguments: a run's set-up computes the
    same rule every time from the same start (the rules take 0.1-1 s of Python each, a
    benchmark's noise); uncached where they do not pickle."""
    try:
        key = hashlib.sha256(pickle.dumps((fn.__name__, args), protocol=4)).digest()
    except (pickle.PicklingError, TypeError, AttributeError):
        return fn(*args)
    if key not in _MEMO:
        if len(_MEMO) >= _MEMO_SIZE:
            _MEMO.pop(next(iter(_MEMO)))
        _MEMO[key] = fn(*args)
    return _MEMO[key]


def layer_width(law: Any, M: np.ndarray, J: np.ndarray,
                friction: tuple[np.ndarray, np.ndarray], dt: float, c: float = LAYER_C,
                n_dir: int = LAYER_DIRECTIONS) -> LayerRule:
    """The boundary layer's width eps = c K for the law ``law`` (a
    :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`, its boundary layer ignored) at the
    task inertia M (m, m), the law's J (k, m), the friction rows and bounds ``friction``
    (F (nf, m), fl (nf,)) and the step dt [s] (module docstring, "The width rule").
    ConfigurationError where the cover exerts nothing (fl = 0) or the numbers are not
    finite."""
    from clfadapt.errors import ConfigurationError

    if not (math.isfinite(c) and c > 0.0):
        raise ConfigurationError(f"the width rule's factor must be positive, got {c!r}")
    plain = dict(disturbance=None, effectiveness=None, stuck=None, chat_bound=None,
                 leak=None, deadzone=None, anti_windup=None)
    exact = dataclasses.replace(law, boundary_layer=None, **plain)
    D = directions(law.m, n_dir)
    delta, d = _s_step(exact, 1e-9, D, M, J, friction, dt)
    # a relay's jump does not shrink with h; a cover that exerts nothing leaves Sontag's
    # linear feedback, whose difference does
    if not (math.isfinite(delta) and delta > 0.0
            and _s_one(exact, 1e-11, d, M, J, friction, dt) > 0.5 * delta):
        raise ConfigurationError(f"the boundary layer's rule needs a friction cover that "
                                 f"switches (delta_s = {delta:g})")
    eps0 = 1e-3 * delta  # a width where the layer's term dominates the feedback
    thin = dataclasses.replace(law, boundary_layer=eps0, **plain)
    K = eps0 * _s_step(thin, 1e-3 * eps0, D, M, J, friction, dt)[0] / (2e-3 * eps0)
    if not (math.isfinite(K) and K > 0.0):
        raise ConfigurationError(f"the boundary layer's rule gave K = {K:g}")
    return LayerRule(c * K, K, delta, c)


class RestRule(NamedTuple):
    """The rest rule's numbers (module docstring, "The rest rule"), in model length."""

    width: float  # eps = c edge (0: no stick-slip cycle at any width, the exact cover)
    edge: float  # the widest layer whose stick-slip period-2 cycle exists (rho(edge) = 1)
    K: float  # the sliding rule's K (:func:`layer_width`): without friction the edge is K / 2
    c: float  # the factor


def _pattern_max(f: Any, d: np.ndarray, u: float, r: float, best: float
                 ) -> tuple[float, np.ndarray, float]:
    """Pattern search of f(d, u) over the unit direction d and log u from (d, u), step r."""
    m = d.size
    while r > 1e-4:
        moved = False
        for k in range(m + 1):
            for sg in (1.0, -1.0):
                if k < m:
                    c = d + sg * r * np.eye(m)[k]
                    c, cu = c / np.linalg.norm(c), u
                else:
                    c, cu = d, u * math.exp(sg * r)
                v = f(c, cu)
                if v > best:
                    best, d, u, moved = v, c, cu, True
        if not moved:
            r *= 0.5
    return best, d, u


CYCLE_SPAN = np.geomspace(0.05, 20.0, 40)
"""The cycle amplitudes y / eps :func:`cycle_gain` searches (then a pattern search)."""


def cycle_gain(law: Any, eps: float, M: np.ndarray, J: np.ndarray,
               friction: tuple[np.ndarray, np.ndarray], dt: float, moment: np.ndarray,
               n_dir: int = LAYER_DIRECTIONS, break_away: np.ndarray | None = None,
               start: tuple[np.ndarray, float] | None = None
               ) -> tuple[float, float, np.ndarray]:
    """(rho, y / eps, d): the stick-slip sampled loop's period-2 gain at the width eps [model
    length] (module docstring, "The rest rule")::

        rho = max_{d, y} |P21^-1 P22 dt M^-1 (J^T u - F^T a(B u))| / (2 y),  u = tau(y d)

    with a_i(t) = sign(t_i) min(|t_i|, fl_i) the torque the i-th friction row absorbs
    (break-away fl_i: ``break_away``, None: the cover's bounds; the rows F (nf, m)) and
    ``moment`` B (nf, k) the friction rows' torque of the law's command u (an arm's joint
    torque B^T u on those dofs). rho >= 1: a cycle
    s -> -s of amplitude y exists; rho < 1 at every y: none. The law at rest (X2 = 0,
    xdot_d = 0, Chat = 0), as :func:`layer_width`. ``start`` (d, y / eps): only the pattern
    search, from there (:func:`rest_width`'s iterations after the first)."""
    m = law.m
    F, fl = (np.asarray(a, dtype=float) for a in friction)
    B = np.asarray(moment, dtype=float)
    brk = fl if break_away is None else np.asarray(break_away, dtype=float)
    S = np.linalg.solve(law.P[m:, :m], law.P[m:, m:])
    plain = dict(disturbance=None, effectiveness=None, stuck=None, chat_bound=None,
                 leak=None, deadzone=None, anti_windup=None)
    lw = dataclasses.replace(law, boundary_layer=float(eps), **plain)
    z, zm = np.zeros(m), np.zeros((m, m))

    def rho(d: np.ndarray, u: float) -> float:
        y = u * eps
        tau = lw(y * d, z, z, z, M, J, z, zm, friction=(F, fl)).tau
        t = B @ tau
        a = np.sign(t) * np.minimum(np.abs(t), brk)
        return float(np.linalg.norm(S @ (dt * np.linalg.solve(M, J.T @ tau - F.T @ a)))
                     / (2.0 * y))

    r = 0.5 * math.sqrt(4.0 * math.pi / n_dir) if m == 3 else math.pi / n_dir
    if start is None:
        best, bd, bu = -1.0, None, None
        for d in directions(m, n_dir):
            for u in CYCLE_SPAN:
                v = rho(d, float(u))
                if v > best:
                    best, bd, bu = v, d, float(u)
    else:
        bd, bu = np.asarray(start[0], dtype=float), float(start[1])
        best, r = rho(bd, bu), 0.25 * r
    best, bd, bu = _pattern_max(rho, bd / np.linalg.norm(bd), bu, r, best)
    return best, bu, bd


REST_C = 1.2
"""The rest rule's factor: eps = REST_C edge, the period-2 gain rho <= 1 / 1.2 (module
docstring, "The rest rule")."""


def rest_width(law: Any, M: np.ndarray, J: np.ndarray,
               friction: tuple[np.ndarray, np.ndarray], dt: float, moment: np.ndarray,
               c: float = REST_C, n_dir: int = LAYER_DIRECTIONS,
               break_away: np.ndarray | None = None) -> RestRule:
    """The boundary layer's width where the joints come to rest: eps = c edge, edge the
    width where the stick-slip period-2 cycle ceases (:func:`cycle_gain`'s rho = 1), for
    the law ``law`` at M (m, m), J (k, m), the friction rows and break-away torques
    ``friction`` (F (nf, m), fl (nf,)), the step dt [s] and the rows' torque of the command
    ``moment`` (nf, k), the rows' break-away torques ``break_away`` (None: the cover's
    bounds) (module docstring, "The rest rule"). Width 0 where no width has a
    cycle (the friction absorbs the exact cover's relay: it rests as it is)."""
    from clfadapt.errors import ConfigurationError

    if not (math.isfinite(c) and c >= 1.0):
        raise ConfigurationError(f"the rest rule's factor must be at least 1, got {c!r}")
    K = layer_width(law, M, J, friction, dt, n_dir=n_dir).K
    eps = 0.5 * K  # the edge without friction; rho eps is nearly constant in eps
    at: tuple[np.ndarray, float] | None = None  # the last maximiser: a local search from it
    for _ in range(40):
        rho, u, d = cycle_gain(law, eps, M, J, friction, dt, moment, n_dir, break_away, at)
        if not (math.isfinite(rho) and rho >= 0.0):
            raise ConfigurationError(f"the rest rule gave rho = {rho:g} at {eps:g}")
        if rho < 1e-6 * 0.5 * K / eps:  # the friction absorbs the cover's torque
            return RestRule(0.0, 0.0, K, c)
        if abs(rho - 1.0) < 1e-3:
            if at is None:
                return RestRule(c * eps, eps, K, c)
            at = None  # the whole grid again, at the edge found: another maximum above?
            continue
        at = (d, u)
        eps *= rho
    raise ConfigurationError(f"the rest rule did not settle (rho = {rho:g} at {eps:g})")
