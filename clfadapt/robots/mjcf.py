"""Any MuJoCo robot as the paper's task-space plant: :func:`from_mjcf`.

**What is read from the engine, every step** (nv dofs, k driving actuators, m task axes; the
chain's loops, if any, closed by ``connect`` equalities with Jacobian J_c (3 rows each)):

- the joint-space dynamics ``M_q qdd = B^T f - b_q + J_c^T lambda + tau_fric`` with
  M_q = ``qM`` (armature included), B (k, nv) the actuators' moment (gear, tendon or joint
  transmission alike), f (k,) the actuators' forces, b_q = ``qfrc_bias - qfrc_passive`` minus
  the force of the actuators this controller does not drive (gravity, Coriolis, springs,
  damping), tau_fric the joints' dry friction (``frictionloss``, |tau_fric,i| <= fl_i);
- the end-effector point p (a site, or a body's origin plus an offset) and its Jacobian Jx
  (the task axes' rows of ``mj_jac``), with Jdot qd from ``mj_jacDot``.

**The reduction** (exact for rigid loops; MuJoCo's are soft, so closed chains agree to the
loop residual). Let Nc (nv, r) be an orthonormal basis of null(J_c) (Nc = I without loops),
``Minv_c = Nc (Nc^T M_q Nc)^-1 Nc^T`` the inverse inertia of the constrained mechanism, and
``qdd_c = -M_q^-1 J_c^T (J_c M_q^-1 J_c^T)^+ Jdot_c qd`` the loops' centripetal term. Then
xdd = Jx qdd + Jdot qd gives the paper's plant (eq. (30))::

    Lambda xdd = J^T f - bias + Jbar^T tau_fric,
    Lambda = (Jx Minv_c Jx^T)^-1          # (m, m), the task-space inertia
    Jbar   = Minv_c Jx^T Lambda           # (nv, m), the dynamically consistent inverse
    J      = B Jbar                        # (k, m): J^T f is the task force of f
    bias   = Jbar^T b_q - Lambda (Jx qdd_c + Jdot qd)

For a serial arm this is Khatib's operational-space form; for a non-redundant closed chain
(r = m) it equals the reduction ``qd = S xd``, S = Nc (Jx Nc)^-1, of ``ManipulatorView``:
Lambda = S^T M_q S and J = B S (``tests/test_mjcf.py`` checks the two to 1e-10 relative).

**Normalised inputs.** The law commands u = f / r with r_j the actuator's force range (its
``ctrlrange`` times its gain, within its ``forcerange``), so ``J_u = diag(r) J`` and |u_j| <= 1
is the actuator's limit: the law's numbers do not depend on the actuators' units or gears
(multiply every gear by 10 and divide every ctrlrange by 10: the same J_u, the same run).
The engine is then given ``ctrl = (r u - f_bias(q, qd)) / gain`` (a position servo's bias
-kp q - kv qd is undone this way: the servo becomes a force source).

**Sampled prediction.** The engine steps the velocity with ``(M_q + dt D)^-1`` where it
integrates a velocity force implicitly: D holds the joints' damping under every integrator
(Euler integrates it implicitly unless ``eulerdamp`` is disabled) and, under ``implicit``
and ``implicitfast``, the driven actuators' velocity gains (a servo's kv). The readout uses
M_q + dt D, so that the predicted velocity step is the engine's (``implicit`` also
differentiates the Coriolis force, which is quadratic in qd: left out, O(dt |qd|^2)).
Under RK4 nothing is implicit; the command is held over the step's four stages (the loop
calls mj_forward, then mj_step: RK4 has no step1/step2 split), so the prediction is
first order in dt.

**Friction** (``friction``). ``"engine"`` (default): the joints' damping is in b_q (through
``qfrc_passive``) and, where the engine integrates it implicitly, in M_q + dt D; their dry
friction is the law's exact cover (``fl |Jbar w|``). ``"model"``: the dedicated planar path's
treatment (:class:`~clfadapt.robots.planar_pm.ManipulatorView` with
:class:`~clfadapt.taskspace.friction.FrictionModel`): damping and dry friction are both left
to the law's nominal model ``fc tanh(qd / v_eps) + b qd`` on the dofs that have them
(:meth:`MjcfRobot.friction_model`, rows ``Jbar[friction_dofs]``: ``qd = Jbar xdot``), so b_q
leaves the damper force out (``qfrc_passive - qfrc_damper``) and M_q has no dt D. On the
planar manipulator this gives the dedicated view's M, J and bias to rounding
(``tests/test_mjcf.py``) and, with :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`, its
law's tau and Chat' (``tests/test_generic_oracle.py``; the paper's reduced plant too). A
model whose tendons have damping or dry friction is refused with ``"model"``: that friction
is in ``qfrc_damper`` but on no dof, so it would drop out of both the bias and the model.

Refused at load, with one line (:class:`~clfadapt.errors.ModelError`): a free or ball joint
on the chain, chain dofs that no actuator drives and no loop closes, activation dynamics,
an equality other than ``connect``, a task with more axes than the mechanism has freedoms, and
(:class:`~clfadapt.errors.SingularConfigurationError`) a start that is singular or that
presses a joint limit.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from clfadapt.errors import ConfigurationError, ModelError, SingularConfigurationError
from clfadapt.robots.base import MODELS_DIR, load_model
from clfadapt.taskspace.friction import FrictionModel

ARM7_XML: Path = MODELS_DIR / "arm7" / "scene.xml"
"""The project's 7-DOF arm (models/arm7): ``from_mjcf(ARM7_XML, ee="ee")``."""

__all__ = ["ARM7_XML", "ARM_COND_MAX", "FRICTIONS", "ArmState", "MjcfRobot", "from_mjcf",
           "parse_axes"]

FRICTIONS = ("engine", "model")
"""Where the joints' damping and dry friction go (module docstring, "Friction")."""

ARM_COND_MAX = 100.0
"""Largest cond(J_u) [-] of a start pose: beyond it the least-norm command of a small task
force is already large (a stretched or folded arm). A run stops at 10x this."""

_AXES = {"x": 0, "y": 1, "z": 2}


def parse_axes(axes: str | tuple[int, ...]) -> tuple[int, ...]:
    """``"xy"`` -> (0, 1), ``"xyz"`` -> (0, 1, 2); 2 or 3 distinct axes in x, y, z order."""
    if isinstance(axes, tuple):
        idx = axes
    else:
        s = str(axes).strip().lower()
        if not s or any(c not in _AXES for c in s):
            raise ConfigurationError(f"task axes must be letters of xyz, got {axes!r}")
        idx = tuple(_AXES[c] for c in s)
    if len(set(idx)) != len(idx) or len(idx) not in (2, 3) or list(idx) != sorted(idx):
        raise ConfigurationError(f"task axes must be xy, xz, yz or xyz, got {axes!r}")
    return idx


class ArmState(NamedTuple):
    """The task-space plant at one instant (shapes: m axes, k actuators, nv dofs)."""

    x: np.ndarray  # (m,) end-effector position [model length unit]
    xd: np.ndarray  # (m,) its velocity
    M: np.ndarray  # (m, m) task inertia Lambda (of M_q + dt D: module docstring)
    J: np.ndarray  # (k, m) normalised: J^T u is the task force of the command u
    bias: np.ndarray  # (m,) task bias force (gravity, Coriolis, damping, loops)
    Jbar: np.ndarray  # (nv, m) dynamically consistent inverse (friction cover, null space)
    Jx: np.ndarray  # (m, nv) end-effector Jacobian
    cond: float  # cond(J) [-]
    Minv: np.ndarray  # (nv, nv) Minv_c, the constrained mechanism's inverse inertia
    B: np.ndarray  # (k, nv) normalised moment diag(r) B: the joint torque of u is B^T u
    bq: np.ndarray  # (nv,) the joint-space bias b_q (gravity, Coriolis, springs, damping)
    Mq: np.ndarray  # (nv, nv) the joint-space inertia M_q (+ dt D where implicit)


@dataclass(frozen=True)
class _Loop:
    """One connect equality: two points (on bodies b1, b2) that the engine holds together."""

    b1: int
    b2: int
    site1: int  # -1: the point is body b1's anchor a1
    site2: int
    a1: np.ndarray  # (3,) anchor in body b1's frame (site1 == -1)
    a2: np.ndarray


class MjcfRobot:
    """A robot read from MJCF: the task-space plant of the module docstring.

    Built by :func:`from_mjcf`. Holds its own ``model`` and a scratch ``data``; the readout
    :meth:`state` works on any MjData of a model with the same structure (the plant's, or a
    controller's copy with model error).

    Attributes:
        path: the MJCF file.
        model: the compiled model.
        axes: task axes (indices into x, y, z); ``m = len(axes)``.
        ee: end-effector name; ``ee_site`` >= 0 for a site, else ``ee_body`` and ``ee_offset``.
        dofs: the mechanism's dofs (the EE's ancestors and the loops' chains)  # (n,)
        qpos_adr: their qpos addresses  # (n,) (hinge and slide joints: one each)
        actuators: the driving actuators  # (k,)
        force_range: r  # (k,) [actuator force units] (1 where the actuator is unlimited)
        limited: whether each actuator has a force limit  # (k,)
        q_start: the start pose  # (n,)
        friction: ``"engine"`` or ``"model"`` (module docstring, "Friction").
        mobility: the mechanism's freedoms: n for a serial chain, dim null(J_c) for a closed
            one (PD+ and Slotine-Li need it equal to m).
    """

    def __init__(self, path: Path, model: mujoco.MjModel, ee: str, axes: tuple[int, ...],
                 actuators: list[int], dofs: list[int], loops: list[_Loop], ee_site: int,
                 ee_body: int, ee_offset: np.ndarray) -> None:
        self.path, self.model, self.ee = path, model, ee
        self.axes = axes
        self.m = len(axes)
        self.actuators = np.array(actuators, dtype=int)
        self.k = len(actuators)
        self.dofs = np.array(dofs, dtype=int)
        self.joints = np.array(sorted({int(model.dof_jntid[i]) for i in dofs}), dtype=int)
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in self.joints], dtype=int)
        self.loops = loops
        self.ee_site, self.ee_body, self.ee_offset = ee_site, ee_body, ee_offset
        self.data = mujoco.MjData(model)
        self.friction = "engine"
        self.mobility = len(dofs)  # the mechanism's freedoms (from_mjcf: dim null(J_c))
        self.implicit = int(model.opt.integrator) in (
            int(mujoco.mjtIntegrator.mjINT_IMPLICIT), int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST))
        self.rk4 = int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4)
        self.implicit_damping = self.implicit or (not self.rk4 and not (
            int(model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)))
        nv = model.nv
        self._others = np.array([a for a in range(model.nu) if a not in set(actuators)],
                                dtype=int)
        gain = model.actuator_gainprm[self.actuators, 0].copy()
        if np.any(gain == 0.0):
            bad = self.actuators[gain == 0.0][0]
            raise ModelError(f"{path.name}: actuator {_name(model, 'actuator', bad)} has gain 0")
        self.gain = gain
        r, lim = np.ones(self.k), np.zeros(self.k, dtype=bool)
        for i, a in enumerate(self.actuators):
            r[i], lim[i] = _force_range(model, int(a), path.name)
        self.force_range, self.limited = r, lim
        self._jp = np.zeros((3, nv))
        self._jpd = np.zeros((3, nv))
        self._jr = np.zeros((3, nv))
        self._Bfull = np.zeros((model.nu, nv))
        self.q_start = np.zeros(len(self.qpos_adr))
        self.start_source = "qpos0"  # or the keyframe's name, or "q0"
        self.off_chain_equalities: list[int] = []  # joint/tendon equalities off the chain

    # read from the model at each use: a copy with edited values (model error) sees its own
    @property
    def fric(self) -> np.ndarray:
        """The dofs' dry friction bounds fl (nv,) [N m or N] (``frictionloss``)."""
        return self.model.dof_frictionloss

    @property
    def _kv(self) -> np.ndarray:
        """Velocity gains of the driven actuators (k,) (a servo's -kv): implicit too."""
        return self.model.actuator_biasprm[self.actuators, 2]

    @property
    def _damp(self) -> np.ndarray:
        return self.model.dof_damping

    def friction_dofs(self) -> np.ndarray:
        """The mechanism's dofs that have damping or dry friction  # (nf,) (dof ids)."""
        m, d = self.model, self.dofs
        return d[(m.dof_damping[d] > 0.0) | (m.dof_frictionloss[d] > 0.0)]

    def friction_model(self, v_eps: float = 1e-2) -> FrictionModel | None:
        """The nominal friction of :meth:`friction_dofs`: Coulomb ``frictionloss`` [N m or N]
        and viscous ``damping``, smooth sign scale ``v_eps`` [rad/s or m/s]; None where the
        mechanism has none. The law takes it with the rows ``Jbar[friction_dofs()]``."""
        f = self.friction_dofs()
        if f.size == 0:
            return None
        return FrictionModel(self.model.dof_frictionloss[f].copy(),
                             self.model.dof_damping[f].copy(), v_eps)

    # -- geometry -------------------------------------------------------------------------
    def ee_point(self, data: mujoco.MjData) -> np.ndarray:
        """The end-effector point in world coordinates  # (3,) (after kinematics)."""
        if self.ee_site >= 0:
            return data.site_xpos[self.ee_site].copy()
        b = self.ee_body
        return data.xpos[b] + data.xmat[b].reshape(3, 3) @ self.ee_offset

    def _ee_body_id(self) -> int:
        return int(self.model.site_bodyid[self.ee_site]) if self.ee_site >= 0 else self.ee_body

    def jacobians(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(Jx (3, nv), Jdot qd (3,)) of the EE point (after mj_fwdVelocity)."""
        m = self.model
        p = self.ee_point(data)
        b = self._ee_body_id()
        mujoco.mj_jac(m, data, self._jp, self._jr, p, b)
        Jx = self._jp.copy()
        mujoco.mj_jacDot(m, data, self._jpd, self._jr, p, b)
        return Jx, self._jpd @ data.qvel

    def _loop_rows(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(J_c (3L, nv), Jdot_c qd (3L,)) of the connect loops."""
        m, nv = self.model, self.model.nv
        Jc = np.zeros((3 * len(self.loops), nv))
        jd = np.zeros(3 * len(self.loops))
        for i, lp in enumerate(self.loops):
            for sgn, b, s, a in ((1.0, lp.b1, lp.site1, lp.a1), (-1.0, lp.b2, lp.site2, lp.a2)):
                if b == 0:
                    continue
                p = (data.site_xpos[s] if s >= 0
                     else data.xpos[b] + data.xmat[b].reshape(3, 3) @ a)
                mujoco.mj_jac(m, data, self._jp, self._jr, p, b)
                Jc[3 * i:3 * i + 3] += sgn * self._jp
                mujoco.mj_jacDot(m, data, self._jpd, self._jr, p, b)
                jd[3 * i:3 * i + 3] += sgn * (self._jpd @ data.qvel)
        return Jc, jd

    def moment(self, data: mujoco.MjData) -> np.ndarray:
        """B: the driven actuators' moment (k, nv), dense (after mj_fwdPosition)."""
        mujoco.mju_sparse2dense(self._Bfull, data.actuator_moment, data.moment_rownnz,
                                data.moment_rowadr, data.moment_colind)
        return self._Bfull[self.actuators]

    # -- the plant ------------------------------------------------------------------------
    def forward(self, data: mujoco.MjData) -> None:
        """Kinematics, inertia, transmission and velocity terms of ``data``'s (qpos, qvel),
        with the driven actuators' ctrl at 0 (their force is then their bias alone)."""
        m = self.model
        mujoco.mj_fwdPosition(m, data)
        mujoco.mj_fwdVelocity(m, data)

    def state(self, data: mujoco.MjData, forward: bool = True,
              others: bool = True) -> ArmState:
        """The task-space plant at ``data``'s state (module docstring). ``others``: b_q
        holds the force of the actuators this controller does not drive (at their ctrl in
        ``data``); False leaves it out, for readouts of the mechanism's own bias at another
        velocity (:func:`~clfadapt.robots.coriolis.christoffel_nd`).

        Raises:
            SingularConfigurationError: Lambda^-1 is singular (the EE cannot move along a
                task axis: a stretched arm, or a task axis the mechanism lacks).
        """
        m = self.model
        if forward:
            self.forward(data)
        nv = m.nv
        Mq = np.zeros((nv, nv))
        mujoco.mj_fullM(m, data, Mq)
        engine_friction = self.friction == "engine"
        if self.implicit_damping and engine_friction:
            Mq[np.diag_indices(nv)] += m.opt.timestep * self._damp
        B = self.moment(data)  # (k, nv)
        if self.implicit and np.any(self._kv != 0.0):
            Mq -= m.opt.timestep * (B.T * self._kv) @ B
        J3, jdq3 = self.jacobians(data)
        ax = list(self.axes)
        Jx, jdq = J3[ax], jdq3[ax]
        if engine_friction:
            bq = data.qfrc_bias - data.qfrc_passive
        else:  # damping to the law's friction model (springs, gravcomp, fluid stay)
            bq = data.qfrc_bias - (data.qfrc_passive - data.qfrc_damper)
        if others and self._others.size:  # actuators this controller does not command
            bq = bq - self._other_force(data)
        qv = data.qvel
        try:
            if self.loops:
                Jc, jdc = self._loop_rows(data)
                _, sv, vt = np.linalg.svd(Jc)
                tol = max(Jc.shape) * np.finfo(float).eps * (sv[0] if sv.size else 0.0)
                rank = int(np.sum(sv > max(tol, 1e-12)))
                Nc = vt[rank:].T  # (nv, r)
                Minv_c = Nc @ np.linalg.solve(Nc.T @ Mq @ Nc, Nc.T)
                MinvJc = np.linalg.solve(Mq, Jc.T)
                qdd_c = -MinvJc @ (np.linalg.pinv(Jc @ MinvJc, rcond=1e-12) @ jdc)
                acc0 = Jx @ qdd_c + jdq
            else:
                Minv_c = np.linalg.inv(Mq)
                acc0 = jdq
            JM = Jx @ Minv_c  # (m, nv)
            Lam = np.linalg.inv(JM @ Jx.T)
        except np.linalg.LinAlgError:
            raise SingularConfigurationError(
                f"{self.path.name}: singular task-space inertia at EE "
                f"{np.array2string(self.ee_point(data), precision=4)}") from None
        Lam = 0.5 * (Lam + Lam.T)
        Jbar = JM.T @ Lam  # (nv, m)
        J = (B @ Jbar) * self.force_range[:, None]  # (k, m), normalised
        bias = Jbar.T @ bq - Lam @ acc0
        sv = np.linalg.svd(J, compute_uv=False)
        cond = math.inf if sv[-1] <= 0.0 else float(sv[0] / sv[-1])
        return ArmState(self.ee_point(data)[ax], Jx @ qv, Lam, J, bias, Jbar, Jx, cond, Minv_c,
                        B * self.force_range[:, None], bq, Mq)

    def _other_force(self, data: mujoco.MjData) -> np.ndarray:
        """qfrc of the actuators not driven here, at their current ctrl  # (nv,)."""
        mujoco.mj_fwdActuation(self.model, data)
        mujoco.mju_sparse2dense(self._Bfull, data.actuator_moment, data.moment_rownnz,
                                data.moment_rowadr, data.moment_colind)
        o = self._others
        return self._Bfull[o].T @ data.actuator_force[o]

    def ctrl_for(self, data: mujoco.MjData, u: np.ndarray) -> np.ndarray:
        """The driven actuators' ctrl that gives the force r u at ``data``'s state  # (k,).

        ``ctrl = (r u - f_bias) / gain``, f_bias = b0 + b1 length + b2 velocity (zero for a
        motor; -kp q - kv qd for a position servo); needs the transmission (mj_fwdPosition
        and mj_fwdVelocity for the velocity)."""
        m, a = self.model, self.actuators
        bp = m.actuator_biasprm[a]
        fb = bp[:, 0] + bp[:, 1] * data.actuator_length[a] + bp[:, 2] * data.actuator_velocity[a]
        return (self.force_range * u - fb) / self.gain

    def set_start(self, data: mujoco.MjData) -> None:
        """Put ``data`` at the start pose, at rest, and run the kinematics."""
        mujoco.mj_resetData(self.model, data)
        data.qpos[self.qpos_adr] = self.q_start
        mujoco.mj_forward(self.model, data)

    def joint_limit_hits(self, data: mujoco.MjData) -> list[int]:
        """The chain's joints (ids) whose limit constraint is active (after mj_fwdPosition);
        a joint off the chain (robosuite's Baxter: the other arm, whose motors this law does
        not drive, hangs onto its limits) is not the controlled arm's event."""
        if data.nefc == 0:
            return []
        typ = data.efc_type[:data.nefc]
        idx = data.efc_id[:data.nefc]
        chain = {int(j) for j in self.joints}
        return sorted({int(j) for t, j in zip(typ, idx, strict=True)
                       if int(t) == int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
                       and int(j) in chain})

    def joint_name(self, j: int) -> str:
        return _name(self.model, "joint", j)

    def actuator_names(self) -> list[str]:
        return [_name(self.model, "actuator", int(a)) for a in self.actuators]


def _name(model: mujoco.MjModel, kind: str, i: int) -> str:
    obj = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
           "body": mujoco.mjtObj.mjOBJ_BODY, "site": mujoco.mjtObj.mjOBJ_SITE}[kind]
    return mujoco.mj_id2name(model, obj, i) or f"{kind} #{i}"


def _force_range(model: mujoco.MjModel, a: int, fname: str) -> tuple[float, bool]:
    """(r, limited): the largest |force| the actuator can give in both directions."""
    gain = float(model.actuator_gainprm[a, 0])
    cand = []
    name = _name(model, "actuator", a)
    if model.actuator_forcelimited[a]:
        lo, hi = model.actuator_forcerange[a]
        if not lo < 0.0 < hi:
            raise ModelError(f"{fname}: actuator {name}: forcerange [{lo:g}, {hi:g}] must "
                             f"contain 0 on both sides")
        cand.append(min(-lo, hi))
    is_servo = model.actuator_biasprm[a, 1] != 0.0
    if model.actuator_ctrllimited[a] and not is_servo:
        lo, hi = model.actuator_ctrlrange[a]
        if not lo < 0.0 < hi:
            raise ModelError(f"{fname}: actuator {name}: ctrlrange [{lo:g}, {hi:g}] must "
                             f"contain 0 on both sides (a torque command of either sign)")
        cand.append(abs(gain) * min(-lo, hi))
    elif model.actuator_ctrllimited[a] and not cand:  # servo without forcerange
        lo, hi = model.actuator_ctrlrange[a]
        cand.append(abs(gain) * 0.5 * (hi - lo))
    if not cand:
        return 1.0, False
    return float(min(cand)), True


def _ancestors(model: mujoco.MjModel, body: int) -> list[int]:
    out = []
    while body > 0:
        out.append(body)
        body = int(model.body_parentid[body])
    return out


def from_mjcf(path: str | os.PathLike[str], ee: str, axes: str | tuple[int, ...] = "xyz",
              actuators: list[str] | None = None, keyframe: str | None = "home",
              q0: list[float] | np.ndarray | None = None,
              ee_offset: tuple[float, float, float] | None = None,
              friction: str = "engine") -> MjcfRobot:
    """Read a robot from MJCF (module docstring).

    Args:
        path: the MJCF file (a ``scene.xml`` or the robot file).
        ee: the end effector: a site name, or a body name (its origin plus ``ee_offset``,
            in the body's frame [model length unit]).
        axes: the task axes, ``"xy"`` (a planar task) or ``"xyz"``.
        actuators: the actuators the law drives (names); default every actuator that moves
            a dof of the mechanism.
        keyframe: the start pose's keyframe if the model has it (and ``q0`` is None); else
            qpos0.
        q0: the start pose: the mechanism's joint positions in the model's joint order
            (n,) [rad or model length unit].
        ee_offset: (3,) offset of the EE point in the EE body's frame.
        friction: ``"engine"`` (default) or ``"model"`` (module docstring, "Friction").

    Raises:
        ModelError: the file, a name or a refused feature (module docstring).
        SingularConfigurationError: a singular start, or one that presses a joint limit.
        ConfigurationError: bad axes or q0.
    """
    if friction not in FRICTIONS:
        raise ConfigurationError(f"friction must be one of {', '.join(FRICTIONS)}, got "
                                 f"{friction!r}")
    p = Path(path)
    model = load_model(p)
    fname = p.name
    ax = parse_axes(axes)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, ee)
    body = -1
    if site >= 0:
        if ee_offset is not None:
            raise ConfigurationError(f"{fname}: an offset applies to an EE body; {ee!r} is a site")
        off = np.zeros(3)
        ee_body = int(model.site_bodyid[site])
    else:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ee)
        if body <= 0:
            sites = [_name(model, "site", i) for i in range(model.nsite)]
            raise ModelError(f"{fname}: no site or body named {ee!r} for the end effector "
                             f"(sites: {', '.join(sites) or 'none'})")
        off = np.zeros(3) if ee_offset is None else np.asarray(ee_offset, dtype=float)
        if off.shape != (3,) or not np.all(np.isfinite(off)):
            raise ConfigurationError(f"the EE offset must be 3 finite numbers, got {ee_offset}")
        ee_body = body
    # equalities: connect only (active at the start); a joint or tendon equality among dofs
    # off the chain (a gripper's coupled fingers) is left to the engine
    chain_dofs = {i for i in range(model.nv)
                  if int(model.dof_bodyid[i]) in set(_ancestors(model, ee_body))}
    loops: list[_Loop] = []
    off_chain: list[int] = []
    for e in range(model.neq):
        if not model.eq_active0[e]:
            continue
        eq_dofs = _equality_dofs(model, e)
        if eq_dofs is not None and not (eq_dofs & chain_dofs):
            off_chain.append(e)
            continue
        if int(model.eq_type[e]) != int(mujoco.mjtEq.mjEQ_CONNECT):
            typ = mujoco.mjtEq(model.eq_type[e]).name.removeprefix("mjEQ_").lower()
            raise ModelError(f"{fname}: equality {e} is a {typ} constraint; only connect "
                             f"equalities (closed loops) are supported")
        o1, o2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
        if int(model.eq_objtype[e]) == int(mujoco.mjtObj.mjOBJ_SITE):
            loops.append(_Loop(int(model.site_bodyid[o1]), int(model.site_bodyid[o2]), o1, o2,
                               np.zeros(3), np.zeros(3)))
        else:
            loops.append(_Loop(o1, o2, -1, -1, model.eq_data[e, 0:3].copy(),
                               model.eq_data[e, 3:6].copy()))
    bodies: set[int] = set(_ancestors(model, ee_body))
    for lp in loops:
        bodies |= set(_ancestors(model, lp.b1)) | set(_ancestors(model, lp.b2))
    dofs = sorted(i for i in range(model.nv) if int(model.dof_bodyid[i]) in bodies)
    for j in sorted({int(model.dof_jntid[i]) for i in dofs}):
        t = int(model.jnt_type[j])
        if t in (int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL)):
            kind = "free" if t == int(mujoco.mjtJoint.mjJNT_FREE) else "ball"
            raise ModelError(f"{fname}: joint {_name(model, 'joint', j)} on the chain to "
                             f"{ee!r} is a {kind} joint; only hinge and slide joints are "
                             f"supported")
    if not dofs:
        raise ModelError(f"{fname}: the end effector {ee!r} is fixed to the world (no joint "
                         f"on its chain)")
    # actuators
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    Bfull = np.zeros((model.nu, model.nv))
    if model.nu:
        mujoco.mju_sparse2dense(Bfull, data.actuator_moment, data.moment_rownnz,
                                data.moment_rowadr, data.moment_colind)
    if actuators is None:
        chain_joints = {int(model.dof_jntid[i]) for i in dofs}
        acts = [a for a in range(model.nu) if np.any(Bfull[a, dofs] != 0.0)
                or (int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
                    and int(model.actuator_trnid[a, 0]) in chain_joints)]
    else:
        acts = []
        for nm in actuators:
            a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, nm)
            if a < 0:
                raise ModelError(f"{fname}: no actuator named {nm!r}")
            acts.append(a)
    if not acts:
        raise ModelError(f"{fname}: no actuator drives the chain to {ee!r}")
    for a in acts:
        nm = _name(model, "actuator", a)
        if (int(model.actuator_dyntype[a]) != int(mujoco.mjtDyn.mjDYN_NONE)
                or model.actuator_actnum[a]):
            raise ModelError(f"{fname}: actuator {nm} has activation dynamics (dyntype "
                             f"{mujoco.mjtDyn(model.actuator_dyntype[a]).name}); only direct "
                             f"force actuators (motor, general or position without dyn) are "
                             f"supported")
        if int(model.actuator_gaintype[a]) != int(mujoco.mjtGain.mjGAIN_FIXED):
            gt = mujoco.mjtGain(model.actuator_gaintype[a]).name
            raise ModelError(f"{fname}: actuator {nm} has a {gt} gain; only fixed gains are "
                             f"supported")
        if int(model.actuator_biastype[a]) not in (int(mujoco.mjtBias.mjBIAS_NONE),
                                                   int(mujoco.mjtBias.mjBIAS_AFFINE)):
            raise ModelError(f"{fname}: actuator {nm} has a non-affine bias")
    # every freedom of the mechanism driven: rank(B Nc) = dim null(J_c)
    robot = MjcfRobot(p, model, ee, ax, acts, dofs, loops, site, body if site < 0 else -1, off)
    robot.friction = friction
    if friction == "model" and (np.any(model.tendon_damping > 0.0)
                                or np.any(model.tendon_frictionloss > 0.0)):
        raise ModelError(f"{fname}: friction='model' models the dofs' damping and dry "
                         f"friction; this model's tendons have their own, which would drop "
                         f"out of both the bias and the model: use friction='engine'")
    robot.off_chain_equalities = off_chain
    rob_nv_free = _check_driven(robot, data, Bfull[acts], fname)
    robot.mobility = rob_nv_free  # the mechanism's freedoms (n, or dim null(J_c))
    if rob_nv_free < len(ax):
        raise ModelError(f"{fname}: the mechanism has {rob_nv_free} freedom(s), fewer than "
                         f"the {len(ax)} task axes {axes!r}")
    # start pose
    n = len(robot.qpos_adr)
    if q0 is not None:
        q = np.asarray(q0, dtype=float).ravel()
        if q.shape != (n,) or not np.all(np.isfinite(q)):
            names = ", ".join(robot.joint_name(int(j)) for j in robot.joints)
            raise ConfigurationError(f"--q0 needs {n} finite joint positions ({names}), got "
                                     f"{q.size}")
        robot.q_start = q
    else:
        kid = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, keyframe)
               if keyframe else -1)
        qpos = model.key_qpos[kid] if kid >= 0 else model.qpos0
        robot.q_start = np.array(qpos[robot.qpos_adr], dtype=float)
        robot.start_source = keyframe if kid >= 0 else "qpos0"
    if q0 is not None:
        robot.start_source = "q0"
    _check_start(robot, fname)
    return robot


def _equality_dofs(model: mujoco.MjModel, e: int) -> set[int] | None:
    """The dofs a joint or fixed-tendon equality constrains; None for the other kinds (their
    bodies decide: a connect closes a loop, a weld is refused)."""
    t = int(model.eq_type[e])
    if t == int(mujoco.mjtEq.mjEQ_JOINT):
        js = [int(model.eq_obj1id[e]), int(model.eq_obj2id[e])]
        return {int(model.jnt_dofadr[j]) for j in js if j >= 0}
    if t == int(mujoco.mjtEq.mjEQ_TENDON):
        out: set[int] = set()
        for tid in (int(model.eq_obj1id[e]), int(model.eq_obj2id[e])):
            if tid < 0:
                continue
            adr, num = int(model.tendon_adr[tid]), int(model.tendon_num[tid])
            for w in range(adr, adr + num):
                if int(model.wrap_type[w]) != int(mujoco.mjtWrap.mjWRAP_JOINT):
                    return None  # a spatial tendon: its path may cross the chain
                out.add(int(model.jnt_dofadr[int(model.wrap_objid[w])]))
        return out
    return None


def _check_driven(robot: MjcfRobot, data: mujoco.MjData, B: np.ndarray, fname: str) -> int:
    """dim null(J_c) on the mechanism; refuses freedoms that no actuator drives."""
    model = robot.model
    dofs = robot.dofs
    if robot.loops:
        Jc, _ = robot._loop_rows(data)
        Jc = Jc[:, dofs]
        _, sv, vt = np.linalg.svd(Jc)
        rank = int(np.sum(sv > 1e-9 * max(1.0, sv[0] if sv.size else 1.0)))
        Nc = vt[rank:].T
    else:
        Nc = np.eye(len(dofs))
    r = Nc.shape[1]
    BN = B[:, dofs] @ Nc
    rk = np.linalg.matrix_rank(BN, tol=1e-9 * max(1.0, float(np.abs(BN).max(initial=0.0))))
    if rk < r:
        free = [i for i in dofs if not np.any(B[:, i] != 0.0)]
        names = sorted({robot.joint_name(int(model.dof_jntid[i])) for i in free})
        raise ModelError(f"{fname}: {r - rk} freedom(s) of the chain are not driven by any "
                         f"actuator nor closed by a loop (undriven joints: "
                         f"{', '.join(names) or 'coupled'}); give each joint an actuator")
    return r


def _check_start(robot: MjcfRobot, fname: str) -> None:
    model, data = robot.model, robot.data
    robot.set_start(data)
    for j, adr in zip(robot.joints, robot.qpos_adr, strict=True):
        if model.jnt_limited[j]:
            lo, hi = model.jnt_range[j]
            q = data.qpos[adr]
            marg = float(model.jnt_margin[j])
            if q - lo <= marg or hi - q <= marg:
                raise SingularConfigurationError(
                    f"{fname}: the start presses the limit of joint {robot.joint_name(int(j))} "
                    f"(q = {q:.4g}, range [{lo:.4g}, {hi:.4g}]); choose --q0 or a keyframe "
                    f"inside the range")
    st = robot.state(data)
    if not math.isfinite(st.cond) or st.cond > ARM_COND_MAX:
        raise SingularConfigurationError(
            f"{fname}: the start pose is singular for the task axes (cond(J) = {st.cond:.3g} "
            f"> {ARM_COND_MAX:g}; qpos0 is often a stretched pose): give --q0 or a 'home' "
            f"keyframe")
