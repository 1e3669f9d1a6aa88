"""The one law (clfadapt.taskspace.law) against an independent numpy form of its docstring's
formulas, in every configuration the scenarios build, and Theorem 1 along the true plant by
finite differences where the docstring says it holds.

The reference below is written from the formulas (matrices, not the kernel's scalar
arithmetic): V = X^T P X, w = M^-1 (2 P X)_2, L_g V = D J w, the box robust term with the
friction cover, the two forms (known terms in the drift, or the minimum-norm feedforward
D J (J^T D^2 J)^-1 F_ff), Sontag's formula or Lin-Sontag's ball of radius B - |tau_ff|, the
torque bound last, Chat' = -Gamma w u^T and the guard.
"""

from __future__ import annotations

import itertools
import math
import zlib

import numpy as np
import pytest

from clfadapt.control.bounded import lin_sontag_gain
from clfadapt.control.feedback import sontag_gain
from clfadapt.paper.constants import PAPER_B, PAPER_N, PAPER_P
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.guard import AdaptGuard
from clfadapt.taskspace.law import TaskSpaceLaw
from clfadapt.taskspace.state import TaskSpaceState

FRICTION = FrictionModel(coulomb=np.array([0.02, 0.03, 0.025]),
                         viscous=np.array([0.01, 0.005, 0.008]), v_eps=0.01)


def reference(law: TaskSpaceLaw, x: np.ndarray, vd: np.ndarray, ad: np.ndarray,
              M: np.ndarray, J: np.ndarray, bias: np.ndarray, C: np.ndarray,
              ) -> tuple[np.ndarray, np.ndarray, float]:
    """(tau (k,), Chat' (2, 2), a) from the formulas."""
    k = J.shape[0]
    d = np.ones(k) if law.effectiveness is None else np.array(law.effectiveness)
    s = np.zeros(k) if law.stuck is None else np.array(law.stuck)
    D = np.diag(d)
    P = law.P
    Vx = 2.0 * P @ x
    w = np.linalg.solve(M, Vx[2:])
    u = x[2:] + vd
    qd = J @ u
    fr = law.friction
    f_nom = np.zeros(k) if fr is None else fr.torque(qd)
    mis = np.zeros(k) if fr is None else fr.mismatch_bound(qd)
    Jw = J @ w
    if law.boundary_layer is None:
        phi = np.abs(Jw)
    else:
        e = 2.0 * law.boundary_layer * np.linalg.norm(J @ np.linalg.inv(M), axis=1)
        phi = Jw * np.tanh(Jw / e)
    robust = str(getattr(law.robust, "value", law.robust))
    rho = {"worst-case": float(np.asarray(law.N) @ np.abs(w * u) + phi @ mis),
           "paper": float(w @ (np.asarray(law.N) * u)), "none": 0.0}[robust]
    lgv = D @ Jw
    beta = float(lgv @ lgv)
    G = D @ J
    tau_ff = np.zeros(k)
    if law.feedforward:
        F = M @ ad + bias + C @ u + J.T @ f_nom - J.T @ s
        if law.disturbance is not None:
            F = F - M @ np.array(law.disturbance())
        tau_ff = G @ np.linalg.solve(G.T @ G, F)
        a = Vx[:2] @ x[2:] + rho
    else:
        if np.any(s != 0.0):
            tau_ff = -G @ np.linalg.solve(G.T @ G, J.T @ s)
        a = Vx[:2] @ x[2:] + w @ (-bias - J.T @ f_nom) - w @ (C @ u) + rho
    if law._PB2f is not None:
        a += Vx @ (PAPER_B @ x)
    if law.bound is None:
        fb = -sontag_gain(a, beta) * lgv
    else:
        room = law.bound - np.linalg.norm(tau_ff)  # the feedforward's share first
        if room <= 0.0:
            fb = np.zeros(k)
        else:
            fb = -lin_sontag_gain(a, beta, room) * lgv
            n = np.linalg.norm(fb)
            if n >= room:
                fb = fb * (room * (1 - 1e-12) / n)
    tau = tau_ff + fb
    if law.torque_bound is not None:
        m = np.max(np.abs(tau) / law.torque_bound)
        if m > 1.0:
            tau = tau / m
    rate = -(law.gamma_matrix @ w)[:, None] * u[None, :]
    if law.guard is not None:
        rate = law.guard.rates_numpy(x, C, rate)
    return tau, rate, float(a)


def _sample(rng: np.random.Generator) -> dict[str, np.ndarray]:
    A = rng.normal(size=(2, 2))
    return {"x": rng.normal(scale=[0.01, 0.01, 0.02, 0.02]),
            "vd": rng.normal(scale=0.05, size=2), "ad": rng.normal(scale=0.3, size=2),
            "M": A @ A.T + 1.2 * np.eye(2),
            "J": rng.normal(size=(3, 2)) * 4.0 + np.array([[5, 1], [-3, 4], [-2, -5]]),
            "bias": rng.normal(scale=0.1, size=2), "C": rng.normal(size=(2, 2))}


CONFIGS = {
    "prop1": {},
    "paper-B": {"law": "paper-B", "torque_bound": 5.0},
    "robust-paper": {"robust": "paper"},
    "robust-none": {"robust": "none"},
    "friction": {"friction": FRICTION},
    "boundary-layer": {"friction": FRICTION, "boundary_layer": 1e-3},
    "motor-off": {"friction": FRICTION, "effectiveness": (1.0, 0.0, 1.0)},
    "gain-fault": {"effectiveness": (0.5, 1.0, 1.0)},
    "stuck": {"friction": FRICTION, "effectiveness": (0.0, 1.0, 1.0),
              "stuck": (0.07, 0.0, 0.0)},
    "bounded": {"bound": 0.4},
    "bounded-stuck": {"bound": 0.4, "effectiveness": (1.0, 1.0, 0.0), "stuck": (0, 0, -0.05)},
    "guard-projection": {"guard": AdaptGuard("projection", bound=0.5, dt=1e-3)},
    "guard-sigma": {"guard": AdaptGuard("sigma", sigma=0.3)},
    "torque-bound": {"torque_bound": 0.2},
    "disturbance": {"friction": FRICTION, "disturbance": lambda: (0.3, -0.2),
                    "effectiveness": (1.0, 0.0, 1.0)},
}


@pytest.mark.parametrize(("name", "feedforward"),
                         list(itertools.product(sorted(CONFIGS), (False, True))))
def test_kernel_equals_the_formulas(name: str, feedforward: bool) -> None:
    # a seed of its own per case, the same in every process (hash() of a str is salted)
    rng = np.random.default_rng(zlib.crc32(f"{name}/{feedforward}".encode()))
    law = TaskSpaceLaw(gamma=np.array([[2.0, 0.3], [0.3, 1.0]]), feedforward=feedforward,
                       **CONFIGS[name])
    for _ in range(20):
        z = _sample(rng)
        if not feedforward:
            z["vd"] = np.zeros(2)
            z["ad"] = np.zeros(2)
        st = TaskSpaceState(z["x"][:2], z["x"][2:], z["M"], z["J"], z["bias"])
        out = law(st, z["C"], z["vd"], z["ad"])
        tau, rate, a = reference(law, z["x"], z["vd"], z["ad"], z["M"], z["J"], z["bias"],
                                 z["C"])
        scale = max(1.0, float(np.max(np.abs(tau))))
        # tau ~ cond(J^T D^2 J) |F|: a draw with one motor off loses ~1e-10 of it
        np.testing.assert_allclose(out.tau, tau, rtol=1e-8, atol=1e-12 * scale)
        np.testing.assert_allclose(out.c_hat_dot, rate, rtol=1e-10, atol=1e-14)
        assert out.a == pytest.approx(a, rel=1e-10, abs=1e-14)


def test_regulation_entry_is_the_kernel_at_rest_reference() -> None:
    """law_floats (regulation) is track_floats with xdot_d = xdd_d = 0, bit for bit."""
    rng = np.random.default_rng(1)
    law = TaskSpaceLaw(friction=FRICTION)
    for _ in range(10):
        z = _sample(rng)
        args = (*z["x"].tolist(), z["M"].tolist(), z["J"].tolist(), z["bias"].tolist(),
                *z["C"].reshape(-1).tolist())
        a = law.law_floats(*args)
        b = law.track_floats(*z["x"].tolist(), 0.0, 0.0, 0.0, 0.0, z["M"].tolist(),
                             z["J"].tolist(), z["bias"].tolist(), *z["C"].reshape(-1).tolist())
        assert a == b


def test_a_guard_set_later_reaches_the_kernel() -> None:
    """The run sets the guard once its sensor is known (set_guard); the kernel then maps
    Chat' through it, and set_guard(None) takes it off again."""
    rng = np.random.default_rng(2)
    for guard in (AdaptGuard("projection", bound=0.5, dt=1e-3), AdaptGuard("sigma", sigma=0.3),
                  None):
        law = TaskSpaceLaw(friction=FRICTION, guard=AdaptGuard("sigma", sigma=5.0))
        law.set_guard(guard)
        for _ in range(5):
            z = _sample(rng)
            st = TaskSpaceState(z["x"][:2], z["x"][2:], z["M"], z["J"], z["bias"])
            out = law(st, z["C"])
            _, rate, _ = reference(law, z["x"], np.zeros(2), np.zeros(2), z["M"], z["J"],
                                   z["bias"], z["C"])
            np.testing.assert_allclose(out.c_hat_dot, rate, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("name", ["prop1", "motor-off", "stuck", "friction"])
def test_theorem_1_along_the_true_plant_tracking(name: str) -> None:
    """W' <= -sqrt(a^2 + beta^2) for the tracking form with faults and friction: W' by a
    central finite difference of W along the true plant (the fault's delivered torque, the
    true friction the cover bounds, delta in the box, the reference moving), at frozen M, J."""
    rng = np.random.default_rng(5)
    cfg = dict(CONFIGS[name])
    law = TaskSpaceLaw(gamma=1.5, feedforward=True, **cfg)
    for _ in range(30):
        z = _sample(rng)
        M, J, bias, C_true = z["M"], z["J"], z["bias"], z["C"]
        Chat = C_true + rng.normal(scale=0.5, size=(2, 2))
        delta = rng.uniform(-PAPER_N, PAPER_N)
        k = J.shape[0]
        d = np.ones(k) if law.effectiveness is None else np.array(law.effectiveness)
        s = np.zeros(k) if law.stuck is None else np.array(law.stuck)
        x, vd, ad = z["x"], z["vd"], z["ad"]
        st = TaskSpaceState(x[:2], x[2:], M, J, bias)
        out = law(st, Chat, vd, ad)
        u = x[2:] + vd
        qd = J @ u
        # the true friction: Coulomb with the sign of qd, inside the cover (fc sgn + b qd)
        f_true = (np.zeros(k) if law.friction is None else
                  law.friction.coulomb * np.sign(qd) + law.friction.viscous * qd)
        xdd = np.linalg.solve(M, J.T @ (d * out.tau + s) - bias - C_true @ u
                              + delta * u - J.T @ f_true)
        X2dot = xdd - ad
        Gi = np.linalg.inv(law.gamma_matrix)

        def W(h: float, x=x, X2dot=X2dot, Chat=Chat, rate=out.c_hat_dot, C=C_true,
              Gi=Gi) -> float:
            xx = np.concatenate((x[:2] + h * x[2:], x[2:] + h * X2dot))
            E = Chat + h * rate - C
            return float(xx @ PAPER_P @ xx) + 0.5 * float(np.sum(E * (Gi @ E)))

        h = 1e-6
        Wdot = (W(h) - W(-h)) / (2 * h)
        bound = -math.hypot(out.a, out.beta)
        assert Wdot <= bound + 1e-6 * (1.0 + abs(bound)), (Wdot, bound)
