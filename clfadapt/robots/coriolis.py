"""The task-space Coriolis matrix C_cor(x, xdot) of an engine plant, from the engine itself.

A :class:`~clfadapt.taskspace.state.TaskSpaceState` carries only the product
bias = C_cor(x, xdot) xdot (+ gravity, off in both models). Slotine-Li and PD+ need the
matrix. For a mechanism reduced to its independent coordinates x (the closed chains through
the null space S of the loop constraints, qdot = S xdot) the task-space dynamics are
Lagrangian with kinetic energy 1/2 xdot^T M(x) xdot, so the bias is the Christoffel form of
M(x):

    bias_i(x, v) = sum_jk c_ijk(x) v_j v_k,
    c_ijk = 1/2 (dM_ij/dx_k + dM_ik/dx_j - dM_jk/dx_i)       (symmetric in j, k)

It is a quadratic form in v at fixed x, so three evaluations of the bias at the current
configuration recover every symbol (polarization):

    c_i11 = bias_i(e1),  c_i22 = bias_i(e2),  c_i12 = (bias_i(e1 + e2) - c_i11 - c_i22) / 2

and C_cor(x, xdot)_ij = sum_k c_ijk xdot_k is the Christoffel choice: C_cor xdot = bias, and
Mdot - 2 C_cor is skew-symmetric (tests/test_tracking_peers.py checks it against M(x)
differentiated along the motion). The bias at another velocity comes from a shadow MjData at
the same qpos: mj_fwdPosition once, then per velocity qvel = S v and mj_fwdVelocity (which
runs the recursive Newton-Euler for qfrc_bias), read through a second view of the same class.
The live data is never touched.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from clfadapt.robots.base import TaskSpaceView

__all__ = ["CoriolisProbe", "Symbols", "christoffel_nd", "coriolis_matrix", "coriolis_nd"]

Symbols = tuple[float, float, float, float, float, float]
"""(c_111, c_112, c_122, c_211, c_212, c_222): the Christoffel symbols of the first kind of
the task-space M at one configuration [kg/m]."""


def coriolis_matrix(c: Symbols, vx: float, vy: float) -> tuple[float, float, float, float]:
    """C_cor(x, v) = sum_k c_ijk v_k as (C11, C12, C21, C22) [N s/m] for symbols ``c``."""
    c111, c112, c122, c211, c212, c222 = c
    return (c111 * vx + c112 * vy, c112 * vx + c122 * vy,
            c211 * vx + c212 * vy, c212 * vx + c222 * vy)


class CoriolisProbe:
    """Christoffel symbols of the task-space M of ``view`` at its current configuration.

    Args:
        view: the live view; :meth:`symbols` reads ``view.data.qpos`` (valid after mj_step1,
            as in the loop).

    ``symbols()`` costs one mj_fwdPosition and three mj_fwdVelocity plus three reads of the
    view on a private MjData (about 6x a bare mj_step on the manipulator).
    """

    def __init__(self, view: TaskSpaceView) -> None:
        self.view = view
        self._data = mujoco.MjData(view.model)
        self._shadow = type(view)(view.model, self._data, target=view.target,
                                  cond_max=view.cond_max)
        nv = view.model.nv
        self._ee = np.zeros((nv, 2))
        self._ee[view.ee_dofs, [0, 1]] = 1.0
        self._vels = (np.array((1.0, 0.0)), np.array((0.0, 1.0)), np.array((1.0, 1.0)))

    def _null_space(self) -> np.ndarray:
        """S (nv, 2) at the shadow's configuration: the view's closed-form ``velocity_map``,
        else its ``null_space``, else the EE slides alone (a plant without closed loops)."""
        for name in ("velocity_map", "null_space"):
            fn = getattr(self._shadow, name, None)
            if fn is not None:
                return fn()
        return self._ee

    def symbols(self) -> Symbols:
        """The six symbols at the live data's qpos (see :data:`Symbols`)."""
        m, d = self.view.model, self._data
        d.qpos[:] = self.view.data.qpos
        d.qvel[:] = 0.0
        mujoco.mj_fwdPosition(m, d)
        S = self._null_space()
        b = []
        for v in self._vels:
            d.qvel[:] = S @ v
            mujoco.mj_fwdVelocity(m, d)
            b.append(self._shadow.state().bias.tolist())
        (c111, c211), (c122, c222), (sx, sy) = b
        return (c111, 0.5 * (sx - c111 - c122), c122, c211, 0.5 * (sy - c211 - c222), c222)


def christoffel_nd(robot: Any, data: mujoco.MjData,
                   shadow: mujoco.MjData | None = None) -> np.ndarray:
    """The Christoffel symbols c (m, m, m) [kg/m] of the task-space Lambda(x) of a mechanism
    with m freedoms at ``data``'s qpos: c[i, j, k] as in the module docstring, symmetric in
    j, k.

    ``robot`` is a :class:`~clfadapt.robots.mjcf.MjcfRobot` whose mechanism has as many
    freedoms as task axes: a serial arm with m chain dofs (qdot = Jx^-1 xdot), or a closed
    chain of mobility m (qdot = S xdot, S = Nc (Jx Nc)^-1 (nv, m) with Nc an orthonormal
    basis of null(J_c), the loops' velocity map at this configuration). Either way x is a set
    of independent coordinates and the task-space dynamics are Lagrangian in x, 1/2 xdot^T
    Lambda(x) xdot. The polarization of the module docstring in m axes reads the robot's own
    bias (for a closed chain the constrained one, with the loops' centripetal term), with its
    part linear in the velocity (the joints' damping) removed by evaluating it at +v and -v:
    Q(v) = (bias(v) + bias(-v)) / 2 - bias(0) = sum_jk c_ijk v_j v_k, then
    ``c_ijj = Q(e_j)_i`` and ``c_ijk = (Q(e_j + e_k) - Q(e_j) - Q(e_k))_i / 2``: 1 + m (m + 1)
    readouts of the arm at the current configuration, on ``shadow`` (a private MjData of
    ``robot.model``; None: a new one). The live data is never touched.

    The readouts leave out the force of the actuators the controller does not drive
    (``robot.state(..., others=False)``): the symbols are those of Lambda(x), the
    mechanism's inertia, and an actuator's force is no part of them. The law takes that force
    at the live state, in b_q. Read at the shadow's ctrl (0) it would cancel in the +-v pairs
    only where it is affine in qdot; a clamped (force-limited) servo, a muscle or a damping
    polynomial would leave a spurious (f(v) + f(-v)) / 2 - f(0) in the symbols.
    """
    m = int(robot.m)
    d = mujoco.MjData(robot.model) if shadow is None else shadow
    d.qpos[:] = data.qpos
    d.qvel[:] = 0.0
    dofs = list(robot.dofs)
    st0 = robot.state(d, others=False)
    b0 = st0.bias
    if robot.loops:  # qdot = S xdot over every dof: the loops' velocity map
        Jc, _ = robot._loop_rows(d)
        _, sv, vt = np.linalg.svd(Jc)
        rank = int(np.sum(sv > max(max(Jc.shape) * np.finfo(float).eps * sv[0], 1e-12)))
        Nc = vt[rank:].T  # (nv, r), r = m
        Smap = Nc @ np.linalg.inv(st0.Jx @ Nc)  # (nv, m)
        cols = slice(None)
    else:
        Smap = np.linalg.inv(st0.Jx[:, dofs])  # (m, m): qdot = Jx^-1 xdot
        cols = dofs

    def quad(v: np.ndarray) -> np.ndarray:
        out = -2.0 * b0
        for sgn in (1.0, -1.0):
            d.qvel[:] = 0.0
            d.qvel[cols] = Smap @ (sgn * v)
            out = out + robot.state(d, others=False).bias
        return 0.5 * out

    eye = np.eye(m)
    diag = [quad(eye[j]) for j in range(m)]
    c = np.zeros((m, m, m))
    for j in range(m):
        c[:, j, j] = diag[j]
        for k in range(j + 1, m):
            c[:, j, k] = c[:, k, j] = 0.5 * (quad(eye[j] + eye[k]) - diag[j] - diag[k])
    return c


def coriolis_nd(c: np.ndarray, v: np.ndarray) -> np.ndarray:
    """C_cor(x, v)_ij = sum_k c_ijk v_k  # (m, m) [N s/m], for symbols ``c`` (m, m, m)."""
    return np.einsum("ijk,k->ij", c, v)
