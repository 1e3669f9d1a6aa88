"""Independent references for the tests: the task-space law written out again in numpy, and
the general controller of Theorem 1 (``CLFAdaptiveController``) behind the task-space call.

Nothing here calls ``TaskSpaceController.law_floats`` or ``__call__``: a reference that runs
the code under test cannot catch its bugs. The numpy law follows the formulas of the module
docstring of ``clfadapt/taskspace/controller.py`` and of ``/work/shared/paper-notes.md``:

    V = X^T P X,  V_x = 2 P X = (v1, v2),  w = M^-1 v2
    L_f V = v1 . X2 + w . (-bias - J^T f_nom(J X2))
    a = L_f V - w . (Chat X2) + rho  [+ 2 X^T P B X for paper-B]
    rho = sum_i |w_i| N_i |X2_i| + sum_j |(J w)_j| fc_j (1 - |tanh(qd_j / v_eps)|)  (worst-case)
        = w . (N X2)  (paper),  0  (none)
    beta = |J w|^2,  tau = -p_s(a, beta) J w  (then scaled as a whole to the bound)
    Chat' = -Gamma w X2^T
"""

from __future__ import annotations

import numpy as np

from clfadapt.control.clf import QuadraticCLF
from clfadapt.control.controller import CLFAdaptiveController
from clfadapt.paper.constants import PAPER_B
from clfadapt.paper.uncertain_system import paper_uncertain_system
from clfadapt.taskspace.controller import TaskSpaceController, TaskSpaceOutput
from clfadapt.taskspace.state import TaskSpaceState


def numpy_law(ctrl: TaskSpaceController, st: TaskSpaceState, c_hat: np.ndarray,
              ) -> TaskSpaceOutput:
    """The task-space law at ``st`` for the estimate ``c_hat``, in numpy, from the controller's
    configuration (P, N, Gamma, law, robust, B, torque bound, friction) only."""
    x = np.concatenate((st.x1, st.x2))
    x2 = st.x2
    P, N, G = np.asarray(ctrl.P), np.asarray(ctrl.N), np.asarray(ctrl.gamma_matrix)
    M, J, bias = np.asarray(st.M), np.asarray(st.J), np.asarray(st.bias)
    V = float(x @ P @ x)
    Vx = 2.0 * P @ x
    v1, v2 = Vx[:2], Vx[2:]
    w = np.linalg.solve(M, v2)
    lgv = J @ w
    beta = float(lgv @ lgv)
    known = -bias
    rho_f = 0.0
    fr = ctrl.friction
    if fr is not None:
        qd = J @ x2
        th = np.tanh(qd / fr.v_eps)
        known = known - J.T @ (fr.coulomb * th + fr.viscous * qd)
        rho_f = float(np.abs(lgv) @ (fr.coulomb * (1.0 - np.abs(th))))
    a = float(v1 @ x2 + w @ known - w @ (c_hat @ x2))
    robust = ctrl.robust.value
    if robust == "worst-case":
        a += float(np.abs(w) @ (N * np.abs(x2))) + rho_f
    elif robust == "paper":
        a += float(w @ (N * x2))
    if ctrl.law.value == "paper-B":
        B = PAPER_B if ctrl.B is None else np.asarray(ctrl.B)
        a += float(2.0 * x @ P @ B @ x)
    if beta > 0.0:
        r = float(np.hypot(a, beta))
        p = (a + r) / beta if a >= 0.0 else beta / (r - a)
    else:
        p = 0.0
    tau = -p * lgv
    saturated = False
    if ctrl.torque_bound is not None:
        b = np.broadcast_to(np.asarray(ctrl.torque_bound, dtype=float), tau.shape)
        ratio = float(np.max(np.abs(tau) / b))
        if ratio > 1.0:
            tau, saturated = tau / ratio, True
    c_dot = -np.outer(G @ w, x2)
    return TaskSpaceOutput(tau, c_dot, V, a, beta, saturated)


class NumpyLaw:
    """``numpy_law`` as a controller (a callable (TaskSpaceState, Chat) -> TaskSpaceOutput),
    with the W of the controller it copies; it has no float kernel, so the loops call it."""

    def __init__(self, ctrl: TaskSpaceController) -> None:
        self.ctrl = ctrl
        self.torque_bound = ctrl.torque_bound

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray) -> TaskSpaceOutput:
        return numpy_law(self.ctrl, st, c_hat)

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        E = np.asarray(c_hat) - np.asarray(c_true)
        return V + 0.5 * float(np.trace(E.T @ np.linalg.inv(self.ctrl.gamma_matrix) @ E))


class GeneralLaw:
    """Theorem 1 in its general form (``CLFAdaptiveController`` on
    ``paper_uncertain_system``) behind the task-space call, for constant M and J and no bias
    (the ode plant, the reduced MuJoCo plant), with M = I: then Thetahat_22 = -Chat and the
    general gradient law Thetahat' = Gamma (F V_x)^T is Chat' = -Gamma v2 X2^T (the two laws
    differ for M != I, see the paper notes).

    Raises AssertionError if the plant's M or J is not the one it was built for.
    """

    def __init__(self, ctrl: TaskSpaceController, J: np.ndarray) -> None:
        gamma = np.asarray(ctrl.gamma_matrix)
        assert np.allclose(gamma, gamma[0, 0] * np.eye(2)), "a scalar Gamma only"
        self.M, self.J = np.eye(2), np.asarray(J, dtype=float)
        sys_ = paper_uncertain_system(np.zeros((2, 2)), J=self.J, N=ctrl.N)
        B = None
        if ctrl.law.value == "paper-B":
            B = PAPER_B if ctrl.B is None else ctrl.B
        self.gen = CLFAdaptiveController(
            sys_, QuadraticCLF(np.asarray(ctrl.P)), robust=ctrl.robust.value,
            gamma=float(gamma[0, 0]), law=ctrl.law.value, B=B,
            torque_bound=ctrl.torque_bound)
        self.gamma = float(gamma[0, 0])
        self.torque_bound = ctrl.torque_bound

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray) -> TaskSpaceOutput:
        np.testing.assert_allclose(st.M, self.M, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(st.J, self.J, rtol=1e-12, atol=1e-12)
        assert not np.any(st.bias), "GeneralLaw has no bias term"
        theta_hat = np.zeros((4, 4))
        theta_hat[2:, 2:] = -c_hat
        out = self.gen(np.concatenate((st.x1, st.x2)), theta_hat)
        c_dot = -out.theta_hat_dot[2:, 2:]
        return TaskSpaceOutput(out.u, c_dot, out.V, out.a, out.beta, out.saturated)

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        E = np.asarray(c_hat) - np.asarray(c_true)
        return V + 0.5 * float(np.sum(E * E)) / self.gamma
