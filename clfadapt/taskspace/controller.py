"""The paper's section-4 controller in task space, for any plant that yields a TaskSpaceState.

The plant (eq. (30)-(31)) with X1 = q - q_d, X2 = qdot:

    X1' = X2
    X2' = M^-1 ( -bias - C X2 - J^T f_fric + J^T tau + delta X2 ),  delta = diag(d), |d_i| <= N_i

In the form of eq. (3): f = (X2 ; M^-1 (-bias - J^T f_nom)), Theta F = (0 ; -M^-1 C X2),
e delta = (0 ; M^-1 delta X2) with n(X) = N X2 (box of eq. (17)), g = (0 ; M^-1 J^T).
``bias`` is the known task-space Coriolis/centrifugal force (0 for the paper's reduced plant)
and ``f_nom`` the nominal friction model of the active joints (0 unless given).

For V = X^T P X with V_x = (v1, v2) and w = M^-1 v2 (so L_e V = w^T):

    L_f V = v1 . X2 + w . (-bias - J^T f_nom)
    L_{Chat} V = -w . (Chat X2)                   (L_{Thetahat F} V in C coordinates)
    L_g V = (J w)^T                               # (k,)
    rho   = sum_i |w_i| N_i |X2_i|  (worst-case)   or   w . (N X2)  (paper)
    a     = L_f V + L_{Chat} V + rho  [+ V_x B X  for paper-B]
    tau   = -p_s(a, beta) J w,   beta = |J w|^2   (eq. (10)-(11))
    Chat' = -Gamma w X2^T                          (= -2 Gamma M^-1 s X2^T for the paper's P)

Redundancy: tau lies along (L_g V)^T = J w, i.e. in the range of J. Among all tau giving the
same task-space force J^T tau it is the minimum-norm one (the minimum-norm solution of
J^T tau = F is J (J^T J)^-1 F, also in range(J)); Sontag's formula needs no extra allocation.

The arithmetic is written out on Python floats: for 2x2 blocks that is several times faster
than numpy calls, and this runs every physics step. It lives in
:mod:`clfadapt.taskspace.law`, the one law every configuration shares.
"""

from __future__ import annotations

from clfadapt.taskspace.kernel import FloatKernel, LawFloats, TaskSpaceOutput, float_kernel
from clfadapt.taskspace.law import TaskSpaceLaw

__all__ = ["FloatKernel", "LawFloats", "TaskSpaceController", "TaskSpaceOutput", "float_kernel"]

TaskSpaceController = TaskSpaceLaw
"""Proposition 1 (and paper-B): :class:`~clfadapt.taskspace.law.TaskSpaceLaw` at its defaults
(``feedforward=False``, healthy, no guard). The formulas above are its regulation form."""
