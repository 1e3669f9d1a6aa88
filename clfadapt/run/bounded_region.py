"""Where the bounded law keeps its promise: the sublevel set on which condition (8) holds with
|tau_j| <= B (``--law prop1-bounded``), estimated numerically.

**What must hold.** With Lin and Sontag's formula (:mod:`clfadapt.control.bounded`),
W' <= a + L_g V tau < 0 wherever a < B |L_g V| (B_eff = B: the ball inscribed in the box
|tau_j| <= B), and where L_g V = 0 it needs a < 0, which holds off the origin for the
paper's P (a = -(10/9)|X1|^2 there). But a = L_f V - w . (Chat X2) + rho depends on the
estimate Chat, which is not part of V. Along a run W = V + tr(E^T E) / (2 Gamma)
(E = Chat - C, scalar Gamma) is what cannot grow, so the set to certify is {W <= c}: on it
|E|_F <= sqrt(2 Gamma (c - V(x))), and the largest a over the Chat it allows is

    a_c(x) = a(x, C) + sqrt(2 Gamma (c - V(x))) |w| |X2|        (sup of -w^T E X2)

with a(x, C) the law's own a evaluated at Chat = C. If a_c(x) < B |L_g V(x)| at every x with
V(x) <= c and L_g V(x) != 0, then W' < 0 on {W <= c} off x = 0, so {W <= c} is forward
invariant and every run that starts with W(0) <= c converges, with |tau_j| < B all the way
(the formula never saturates there). The state stays in {V <= c}: that is the printed set.

**The estimate.** c* is the largest c of a log-spaced grid, refined by bisection, such that
the condition holds on ``n`` points of {V <= c} (random directions of R^4 at random
fractions of the level, the same points scaled for every c). On the engine plants M, J and
bias are those of the model at each point (the view placed there); a point where the
mechanism is out of reach or cond(J) > its bound counts as a violation: the certified set
stays in the well-conditioned workspace. It is a sampled estimate, not a proof: a violation
between the samples would be missed. It is the set of the motors as they are at t = 0: a fault
removes rows of L_g V, so after one the certified set is smaller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from clfadapt.errors import ClfadaptError
from clfadapt.taskspace.controller import float_kernel

__all__ = ["BoundedRegion", "estimate_region"]


@dataclass(frozen=True)
class BoundedRegion:
    """The estimate of :func:`estimate_region`.

    Attributes:
        c_star: largest certified level of W (and of V) [m^2 on the manipulator].
        W0: W at the start of the scenario (Chat(0) = 0).
        B: the per-motor bound [N m].
        rest_radius: |X1| at the edge of {V <= c*} at rest (X2 = 0) [m].
        samples: points per level.
    """

    c_star: float
    W0: float
    B: float
    rest_radius: float
    samples: int

    @property
    def inside(self) -> bool:
        """The run starts inside the certified set (W(0) <= c*)."""
        return self.W0 <= self.c_star

    def describe(self) -> str:
        where = "inside" if self.inside else "OUTSIDE"
        return (f"(8) holds under |tau_j| <= {self.B:g} on {{W <= c*}}, c* = {self.c_star:.3g} "
                f"(|X1| <= {self.rest_radius:.3g} at rest); W(0) = {self.W0:.3g}: {where}")


def _points(P: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points y with V(y) = y^T P y <= 1: random directions at random levels  # (n, 4)."""
    z = rng.normal(size=(n, 4))
    z /= np.sqrt(np.einsum("ij,jk,ik->i", z, P, z))[:, None]
    level = rng.uniform(0.02, 1.0, n)
    level[: n // 4] = 1.0  # a quarter on the boundary, where violations start
    return z * np.sqrt(level)[:, None]


def estimate_region(sc: Any, view: Any = None, n: int = 400, levels: int = 40,
                    seed: int = 0) -> BoundedRegion:
    """c* for the scenario ``sc`` (law prop1-bounded, its torque limit, its true C).

    ``view``: the engine plant's view (a fresh one is made when None); unused on ``ode``.
    The view's state is changed (placed at each sample point) and reset to home afterwards.
    """
    from clfadapt.paper.constants import PAPER_J
    from clfadapt.run.scenarios import default_x0, friction_model, prepare_view

    ode = sc.plant == "ode"
    if not ode and view is None:
        view = prepare_view(sc)
    ctrl = sc.controller() if ode else sc.controller(friction=friction_model(sc, view))
    kernel = float_kernel(ctrl)
    B = float(sc.torque_limit)
    C = np.asarray(sc.c_true(), dtype=float)
    c11, c12, c21, c22 = C.reshape(-1).tolist()
    G = float(sc.adaptation_gain())
    P = ctrl.P
    x0 = default_x0(sc.plant) if sc.x0 is None else np.asarray(sc.x0, dtype=float)
    V0 = float(x0 @ P @ x0)
    W0 = V0 + float(np.sum(C * C)) / (2.0 * G)
    rng = np.random.default_rng(seed)
    Y = _points(P, n, rng)
    Vy = np.einsum("ij,jk,ik->i", Y, P, Y)

    def state_at(x: np.ndarray) -> tuple[Any, Any, Any] | None:
        if ode:
            return np.eye(2), PAPER_J, np.zeros(2)
        try:
            view.set_task_state(view.target + x[:2], x[2:])
            st = view.state()
        except ClfadaptError:
            return None
        return st.M.copy(), st.J.copy(), st.bias.copy()

    def holds(c: float) -> bool:
        for y, vy in zip(Y, Vy, strict=True):
            x = math.sqrt(c) * y
            got = state_at(x)
            if got is None:
                return False  # out of reach or near singular: not certified
            M, J, bias = got
            out = kernel(*x.tolist(), M.tolist(), J.tolist(), bias.tolist(), c11, c12, c21, c22)
            a, beta = out[6], out[7]
            if beta <= 0.0:
                if a >= 0.0 and np.any(x != 0.0):
                    return False
                continue
            w = np.linalg.solve(M, 2.0 * (P[2:] @ x))
            a_c = a + math.sqrt(max(2.0 * G * c * (1.0 - vy), 0.0)) * float(
                np.linalg.norm(w) * np.linalg.norm(x[2:]))
            if not a_c < B * math.sqrt(beta):
                return False
        return True

    scale = max(V0, 1e-12)
    grid = scale * np.logspace(-4, 3, levels)
    c_star = 0.0
    try:
        bad = math.inf
        for c in grid:
            if not holds(float(c)):
                bad = float(c)
                break
            c_star = float(c)
        if c_star > 0.0 and math.isfinite(bad):
            for _ in range(6):  # bisect (geometrically) between the last good and first bad
                mid = math.sqrt(c_star * bad)
                if holds(mid):
                    c_star = mid
                else:
                    bad = mid
    finally:
        if not ode:
            view.reset("home")
    return BoundedRegion(c_star=c_star, W0=W0, B=B, rest_radius=math.sqrt(c_star / P[0, 0]),
                         samples=n)
