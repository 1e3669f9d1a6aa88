"""The three-chain RRR planar parallel manipulator (``models/planar_pm``): names, analytic IK,
the task-space view and its per-step geometry probe."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from clfadapt.errors import (
    ConfigurationError,
    ModelError,
    ShapeError,
    SingularConfigurationError,
)
from clfadapt.io.memory import lazy_zeros
from clfadapt.robots.base import (
    MODELS_DIR,
    GeometryProbe,
    TaskSpaceView,
    _check_actuator,
    _check_slides,
    _csr_index,
    _wrap,
    cond_2col,
)

PLANAR_PM_NAMES: dict[str, tuple[str, ...]] = {
    "joint": (
        "active_1", "active_2", "active_3",
        "passive_1", "passive_2", "passive_3",
        "ee_x", "ee_y",
    ),
    "actuator": ("motor_1", "motor_2", "motor_3"),
    "site": ("tip_1", "tip_2", "tip_3", "ee"),
    "equality": ("loop_1", "loop_2", "loop_3"),
}
"""Names ``ManipulatorView`` requires, by MuJoCo object type."""

PLANAR_PM_XML: Path = MODELS_DIR / "planar_pm" / "scene.xml"
"""The shipped scene (``scene.xml`` includes the robot file)."""


def planar_pm_ik(
    c: Sequence[float] | np.ndarray,
    bases: np.ndarray,
    l1: float | np.ndarray,
    l2: float | np.ndarray,
    branch: Sequence[int] | np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic inverse kinematics of the 3-chain RRR planar manipulator.

    Chain i: base hinge A_i, proximal link of length l1 to the elbow B_i, distal link of
    length l2 to the end effector C. For each chain the elbow is one of the two
    intersections of the circles |B - A_i| = l1 and |C - B| = l2.

    Args:
        c: (2,) end-effector position C [m] (world frame).
        bases: (n, 2) base-hinge positions A_i [m].
        l1: proximal link length(s) [m], scalar or (n,).
        l2: distal link length(s) [m], scalar or (n,).
        branch: (n,) elbow branch of each chain: +1 puts B_i to the left of the directed line
            A_i -> C (elbow angle phi in (-pi, 0)), -1 to its right.

    Returns:
        ``(theta, phi)``, each (n,) [rad] in (-pi, pi]: theta_i = world angle of B_i - A_i
        (the active-joint angle), phi_i = angle of C - B_i relative to the proximal link (the
        passive elbow angle).

    Raises:
        SingularConfigurationError: C is out of reach of a chain or on its boundary
            (|C - A_i| >= l1 + l2: stretched; |C - A_i| <= |l1 - l2|: folded).
    """
    cc = np.asarray(c, dtype=float).reshape(2)
    a = np.asarray(bases, dtype=float).reshape(-1, 2)
    n = a.shape[0]
    l1v = np.broadcast_to(np.asarray(l1, dtype=float), (n,))
    l2v = np.broadcast_to(np.asarray(l2, dtype=float), (n,))
    br = np.broadcast_to(np.asarray(branch, dtype=float), (n,))
    d = cc - a  # (n, 2)
    dist = np.hypot(d[:, 0], d[:, 1])  # (n,)
    tol = 1e-12
    for i in range(n):
        if dist[i] >= l1v[i] + l2v[i] - tol or dist[i] <= abs(l1v[i] - l2v[i]) + tol:
            kind = "stretched" if dist[i] >= l1v[i] + l2v[i] - tol else "folded"
            raise SingularConfigurationError(
                f"end effector at ({cc[0]:.6g}, {cc[1]:.6g}) m is unreachable or singular for "
                f"chain {i + 1} ({kind}: |C - A_{i + 1}| = {dist[i]:.6g} m, "
                f"l1 = {l1v[i]:.6g} m, l2 = {l2v[i]:.6g} m)"
            )
    cos_alpha = (l1v**2 + dist**2 - l2v**2) / (2.0 * l1v * dist)
    alpha = np.arccos(np.clip(cos_alpha, -1.0, 1.0))  # angle at A_i between A->C and A->B
    theta = np.arctan2(d[:, 1], d[:, 0]) + br * alpha
    b = a + l1v[:, None] * np.column_stack((np.cos(theta), np.sin(theta)))
    e = cc - b
    phi = np.arctan2(e[:, 1], e[:, 0]) - theta
    return _wrap(theta), _wrap(phi)


def planar_pm_fk(
    theta: Sequence[float],
    bases: Sequence[tuple[float, float]],
    l1: Sequence[float],
    l2: Sequence[float],
    guess: tuple[float, float],
    tol: float = 1e-13,
    max_iter: int = 30,
) -> tuple[float, float]:
    """Forward kinematics of the 3-chain RRR manipulator from its active angles alone.

    Three chains over-determine the two EE coordinates; with exact angles the three circles
    |C - B_i| = l2_i meet in one point, with quantized (or noisy) angles they do not, and the
    EE is taken as the least-squares point::

        C = argmin sum_i r_i(C)^2,   r_i = |C - B_i| - l2_i,   B_i = A_i + l1_i (cos, sin)(theta_i)

    (distances in metres: to first order r_i = (J_i dC - dq_i) / |J_i|, the joint-angle
    residuals weighted by l1_i sin(phi_i) = 1 / |J_i|), by Gauss-Newton: with
    u_i = (C - B_i) / |C - B_i| (the Jacobian of r_i),
    (sum u_i u_i^T) dC = -sum u_i r_i, from ``guess`` (the previous estimate in a loop: a warm
    start converges in one or two steps), until |dC| <= tol [m] or ``max_iter`` steps. Pure
    Python floats (it runs every step of a sensor stage).

    Args:
        theta: (3,) world angles of the proximal links [rad].
        bases: (3, 2) base hinges A_i [m]; l1, l2: (3,) link lengths [m].
        guess: (2,) start [m], near the answer (it picks the assembly mode of the guess).

    Returns:
        (x, y) [m].

    Raises:
        SingularConfigurationError: the normal matrix is singular (all distal links parallel)
            or a distal link has zero length at the iterate.
    """
    bx = [ax + a * math.cos(t) for (ax, _), a, t in zip(bases, l1, theta, strict=True)]
    by = [ay + a * math.sin(t) for (_, ay), a, t in zip(bases, l1, theta, strict=True)]
    cx, cy = guess
    for _ in range(max_iter):
        s00 = s01 = s11 = g0 = g1 = 0.0
        for ex, ey, b in zip(bx, by, l2, strict=True):
            ux = cx - ex
            uy = cy - ey
            d = math.hypot(ux, uy)
            if d == 0.0:
                raise SingularConfigurationError("forward kinematics: an elbow is on the EE")
            ux /= d
            uy /= d
            r = d - b
            s00 += ux * ux
            s01 += ux * uy
            s11 += uy * uy
            g0 += ux * r
            g1 += uy * r
        det = s00 * s11 - s01 * s01
        if not det > 1e-12:
            raise SingularConfigurationError("forward kinematics: the distal links are parallel")
        dx = -(s11 * g0 - s01 * g1) / det
        dy = -(s00 * g1 - s01 * g0) / det
        cx += dx
        cy += dy
        if dx * dx + dy * dy <= tol * tol:
            break
    return cx, cy



class ManipulatorView(TaskSpaceView):
    """The 3-chain RRR planar parallel manipulator (2 DOF, k = 3 motors).

    Generalized coordinates: per chain an active hinge (theta_i) and a passive elbow (phi_i),
    plus the EE slides (x, y). The equality (connect) constraints ``g(q) = 0`` have the
    Jacobian ``G = [J_dep, J_ind]`` (6 x 8 after dropping the identically zero z rows); its
    null space is spanned by ``S = [-J_dep^-1 J_ind ; I]`` (nv, 2), which maps the EE velocity
    to all joint velocities. Then::

        M_task = S^T M S,   J = S[active rows],   bias = S^T (qfrc_bias + M Sdot xd)

    ``J_dep`` is block diagonal (each chain's 2x2 block ``G_i`` on its (theta_i, phi_i)),
    so ``S`` is three closed-form 2x2 inverses; ``M`` is block diagonal too (independent
    subtrees), both checked at construction.

    ``Sdot xd`` (the term that is ~50% of the task acceleration if dropped) comes from
    differentiating the constraint: ``G_i (Sdot xd)_i = -Gdot_i qdot_i``, and for planar
    z-hinges ``Gdot_i qdot_i`` is the centripetal acceleration of the chain tip,
    ``-theta_i'^2 (B_i - A_i) - (theta_i' + phi_i')^2 (C_i - B_i)``. The lever arms are read
    off the columns of ``G_i`` themselves (``column = z x (tip - anchor)``), so the whole
    update needs only efc_J, M, qvel, qfrc_bias and qpos (EE position = slide qpos + a constant
    offset): exact (no time differencing) and cheap. A test checks it against ``mj_jacDot``.
    """

    REQUIRED = PLANAR_PM_NAMES
    k = 3
    closed_loops = True
    n_chains = 3

    def _bind(self) -> None:
        self._points = np.zeros((3, 3, 2))  # chain_points' buffer
        m = self.model
        name = self.name
        if mujoco.mj_isSparse(m):
            raise ModelError(
                f"model '{name}': ManipulatorView needs a dense constraint Jacobian "
                "(<option jacobian=\"dense\"/>)"
            )
        dis = int(m.opt.disableflags)
        for flag in (mujoco.mjtDisableBit.mjDSBL_CONSTRAINT, mujoco.mjtDisableBit.mjDSBL_EQUALITY):
            if dis & int(flag):
                raise ModelError(f"model '{name}': {flag.name} is set; the loops would be open")
        hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
        ja = [m.joint(f"active_{i}").id for i in (1, 2, 3)]
        jp = [m.joint(f"passive_{i}").id for i in (1, 2, 3)]
        for j in ja + jp:
            if int(m.jnt_type[j]) != hinge:
                raise ModelError(f"model '{name}': joint '{m.joint(j).name}' must be a hinge")
        jx, jy = m.joint("ee_x").id, m.joint("ee_y").id
        self._ee_dofs = _check_slides(self, jx, jy)
        if m.nv != 8:
            raise ModelError(
                f"model '{name}': expected nv = 8 (3 active, 3 passive, 2 EE), got {m.nv}"
            )
        self._adofs = [int(m.jnt_dofadr[j]) for j in ja]
        self._pdofs = [int(m.jnt_dofadr[j]) for j in jp]
        self._aqpos = [int(m.jnt_qposadr[j]) for j in ja]
        self._pqpos = [int(m.jnt_qposadr[j]) for j in jp]
        self._eeqpos = [int(m.jnt_qposadr[j]) for j in (jx, jy)]
        self._ee_site = m.site("ee").id
        self._tip_sites = [m.site(f"tip_{i}").id for i in (1, 2, 3)]
        self._actuator_ids = [m.actuator(f"motor_{i}").id for i in (1, 2, 3)]
        for aid, j in zip(self._actuator_ids, ja, strict=True):
            _check_actuator(m, aid, int(mujoco.mjtTrn.mjTRN_JOINT), j, f"joint '{m.joint(j).name}'")
        # Kinematic tree: chain i = proximal body (parent: world) -> distal body -> tip site.
        for i, (a, p) in enumerate(zip(ja, jp, strict=True)):
            ba, bp = int(m.jnt_bodyid[a]), int(m.jnt_bodyid[p])
            if int(m.body_parentid[ba]) != 0 or int(m.body_parentid[bp]) != ba:
                raise ModelError(
                    f"model '{name}': joint '{m.joint(p).name}' must sit on a child of the "
                    f"body of '{m.joint(a).name}', itself a child of the world"
                )
            if int(m.site_bodyid[self._tip_sites[i]]) != bp:
                raise ModelError(f"model '{name}': site 'tip_{i + 1}' must be on the distal body")
        # Loop closures: connect between tip_i and ee (either order), active in the model.
        self._eq_ids = [m.equality(f"loop_{i}").id for i in (1, 2, 3)]
        site = int(mujoco.mjtObj.mjOBJ_SITE)
        for i, e in enumerate(self._eq_ids):
            objs = {int(m.eq_obj1id[e]), int(m.eq_obj2id[e])}
            if (
                int(m.eq_type[e]) != int(mujoco.mjtEq.mjEQ_CONNECT)
                or int(m.eq_objtype[e]) != site
                or objs != {self._tip_sites[i], self._ee_site}
                or not m.eq_active0[e]
            ):
                raise ModelError(
                    f"model '{name}': equality 'loop_{i + 1}' must be an active "
                    f"<connect site1=\"tip_{i + 1}\" site2=\"ee\"/>"
                )
        qhome = self._home_qpos()
        d = self._scratch_positions(qhome)
        for j in ja + jp:
            if not np.allclose(d.xaxis[j], (0.0, 0.0, 1.0)):
                raise ModelError(f"model '{name}': joint '{m.joint(j).name}' axis must be world +z")
        # Rows of the connects in efc_J (equality rows come first; 3 rows per connect, the z
        # row of a planar connect is identically zero and is dropped).
        eq = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        rows: list[int] = []
        for e in self._eq_ids:
            r = np.flatnonzero((d.efc_type[: d.nefc] == eq) & (d.efc_id[: d.nefc] == e))
            if r.size != 3 or not np.all(np.diff(r) == 1):
                raise ModelError(f"model '{name}': cannot find the 3 efc rows of connect {e}")
            rows.append(int(r[0]))
        nv = m.nv
        jc = d.efc_J[: d.nefc * nv].reshape(d.nefc, nv)
        if np.any(np.abs(jc[[r + 2 for r in rows]]) > 1e-12):
            raise ModelError(f"model '{name}': the loop-closure z rows are not zero (not planar)")
        self._rows_xy = [r + o for r in rows for o in (0, 1)]
        # efc_J gather for G_i (rows x, y of connect i; cols theta_i, phi_i), in the order
        # [gxa, gxp, gya, gyp] per chain. If site1 is the EE the sign of every G flips.
        self._gidx = np.array(
            [
                (r + o) * nv + c
                for r, a, p in zip(rows, self._adofs, self._pdofs, strict=True)
                for o in (0, 1)
                for c in (a, p)
            ],
            dtype=np.intp,
        )
        gsign = [1.0 if int(m.eq_obj1id[e]) in self._tip_sites else -1.0 for e in self._eq_ids]
        # Mass matrix: the chains must be independent subtrees (block-diagonal M).
        for a, p in zip(self._adofs, self._pdofs, strict=True):
            cols_a = set(m.M_colind[m.M_rowadr[a] : m.M_rowadr[a] + m.M_rownnz[a]].tolist())
            cols_p = set(m.M_colind[m.M_rowadr[p] : m.M_rowadr[p] + m.M_rownnz[p]].tolist())
            if cols_a != {a} or not cols_p <= {a, p}:
                raise ModelError(f"model '{name}': mass matrix of the chains is not block diagonal")
        csr = (m.M_rowadr, m.M_rownnz, m.M_colind)
        dx, dy = self._ee_dofs
        # Hot-path indices: per chain (offset in the G gather, theta dof, phi dof, M_aa, M_pa,
        # M_pp positions in data.M, sign); then the EE (M_xx, M_yx, M_yy, qpos x, qpos y, dof
        # x, dof y). -1 = structural zero, served by a 0.0 appended to the M list.
        self._chains = tuple(
            (
                4 * i,
                a,
                p,
                _csr_index(*csr, a, a),
                _csr_index(*csr, p, a),
                _csr_index(*csr, p, p),
                gsign[i],
            )
            for i, (a, p) in enumerate(zip(self._adofs, self._pdofs, strict=True))
        )
        self._ee_idx = (
            _csr_index(*csr, dx, dx),
            _csr_index(*csr, max(dx, dy), min(dx, dy)),
            _csr_index(*csr, dy, dy),
            *self._eeqpos,
            dx,
            dy,
        )
        # Geometry at home: bases A_i, link lengths, elbow branches, joint-angle offsets.
        anchors_a = d.xanchor[ja, :2]
        anchors_p = d.xanchor[jp, :2]
        tips = d.site_xpos[self._tip_sites, :2]
        self.bases: np.ndarray = anchors_a.copy()  # (3, 2) [m]
        self.l1: np.ndarray = np.hypot(*(anchors_p - anchors_a).T)  # (3,) [m]
        self.l2: np.ndarray = np.hypot(*(tips - anchors_p).T)  # (3,) [m]
        th_w = np.arctan2(*(anchors_p - anchors_a).T[::-1])
        ps_w = np.arctan2(*(tips - anchors_p).T[::-1])
        phi_rel = _wrap(ps_w - th_w)
        self.branch: np.ndarray = np.where(np.sin(phi_rel) < 0.0, 1, -1)  # (3,)
        self._qa_home = qhome[self._aqpos].copy()
        self._qp_home = qhome[self._pqpos].copy()
        self._off_a = self._qa_home - th_w  # qpos_active = world angle + offset
        self._off_p = self._qp_home - phi_rel
        self._home_ee = d.site_xpos[self._ee_site, :2].copy()
        self._ee_off = self._home_ee - qhome[self._eeqpos]  # EE position = qpos + offset
        self._off = (float(self._ee_off[0]), float(self._ee_off[1]))

    def _update(self) -> float:
        d = self.data
        kxx, kxy, kyy, qx, qy, dx, dy = self._ee_idx
        try:
            g = d.efc_J.take(self._gidx).tolist()
        except IndexError:
            raise ConfigurationError(
                f"{self.name}: no constraint Jacobian yet; call mj_step1 or mj_forward first"
            ) from None
        mv = d.M.tolist()
        mv.append(0.0)
        qv = d.qvel.tolist()
        qb = d.qfrc_bias.tolist()
        qp = d.qpos.tolist()
        mxy = mv[kxy]
        m00 = mv[kxx]  # task-space mass, starting from the EE's own
        m01 = mxy
        m11 = mv[kyy]
        bx = qb[dx]
        by = qb[dy]
        a00 = a01 = a11 = 0.0  # J^T J
        jrows = []
        try:
            for o, ia, ip, ka, kb, kc, sg in self._chains:
                # G_i of the tip (site1 = tip): rows x, y; cols theta_i, phi_i.
                ga = g[o] * sg
                gb = g[o + 1] * sg
                gc = g[o + 2] * sg
                gd = g[o + 3] * sg
                det = ga * gd - gb * gc
                # S_i = G_i^-1 (J_ind = -I for the EE site): (theta', phi') = S_i xd.
                s00 = gd / det
                s01 = -gb / det
                s10 = -gc / det
                s11 = ga / det
                # Centripetal tip acceleration; the G columns are z x (tip - anchor), so
                # r = (g_y, -g_x): c = theta'^2 (B - A) + (theta' + phi')^2 (C - B).
                w1 = qv[ia]
                w2 = w1 + qv[ip]
                w1 *= w1
                w2 *= w2
                cx = w1 * (gc - gd) + w2 * gd
                cy = -(w1 * (ga - gb) + w2 * gb)
                v0 = s00 * cx + s01 * cy  # (Sdot xd)_i = S_i c_i
                v1 = s10 * cx + s11 * cy
                maa = mv[ka]
                mpa = mv[kb]
                mpp = mv[kc]
                u00 = maa * s00 + mpa * s10  # M_i S_i
                u01 = maa * s01 + mpa * s11
                u10 = mpa * s00 + mpp * s10
                u11 = mpa * s01 + mpp * s11
                m00 += s00 * u00 + s10 * u10  # + S_i^T M_i S_i
                m01 += s00 * u01 + s10 * u11
                m11 += s01 * u01 + s11 * u11
                h0 = qb[ia] + maa * v0 + mpa * v1  # qfrc_bias + M Sdot xd
                h1 = qb[ip] + mpa * v0 + mpp * v1
                bx += s00 * h0 + s10 * h1
                by += s01 * h0 + s11 * h1
                a00 += s00 * s00
                a01 += s00 * s01
                a11 += s01 * s01
                jrows.append(s00)
                jrows.append(s01)
        except ZeroDivisionError:
            ox, oy = self._off
            raise SingularConfigurationError(
                f"{self.name}: singular configuration at EE ({qp[qx] + ox:.6g}, "
                f"{qp[qy] + oy:.6g}) m: chain {o // 4 + 1} is exactly stretched or folded"
            ) from None
        ox, oy = self._off
        self._buf[:] = (
            qp[qx] + ox - self._tx, qp[qy] + oy - self._ty, qv[dx], qv[dy],
            m00, m01, m01, m11, *jrows, bx, by,
        )
        return cond_2col(a00, a01, a11)

    def active_angle_offsets(self) -> np.ndarray:
        """(3,) o_i [rad] with qpos(active_i) = world angle of proximal link i + o_i; a copy."""
        return self._off_a.copy()

    @property
    def active_dofs(self) -> list[int]:
        """Dof addresses of active_1..3 (rows of J; where the motors act); a copy."""
        return list(self._adofs)

    @property
    def passive_dofs(self) -> list[int]:
        """Dof addresses of passive_1..3; a copy."""
        return list(self._pdofs)

    # ----- kinematics helpers -----------------------------------------------------------
    def inverse_kinematics(
        self, pos: Sequence[float] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """qpos values (active (3,), passive (3,)) [rad] that put the EE at ``pos`` (2,) [m].

        Uses :func:`planar_pm_ik` with the model's geometry and the home elbow branches, and
        returns joint values wrapped to within pi of the home angles.

        Raises:
            SingularConfigurationError: ``pos`` is out of reach (or exactly singular).
        """
        th, ph = planar_pm_ik(pos, self.bases, self.l1, self.l2, self.branch)
        qa = self._qa_home + _wrap(th + self._off_a - self._qa_home)
        qp = self._qp_home + _wrap(ph + self._off_p - self._qp_home)
        return qa, qp

    def set_task_state(
        self, pos: Sequence[float] | np.ndarray, vel: Sequence[float] | np.ndarray = (0.0, 0.0)
    ) -> None:
        """Place the mechanism with the EE at ``pos`` (2,) [m] (absolute), loop closed.

        Joint positions from the analytic IK (home elbow branches), joint velocities
        ``S vel`` so the loop constraints hold to first order too; ends with mj_forward, so
        ``state()`` is valid right after. ``data`` is left unchanged on error.

        Raises:
            SingularConfigurationError: ``pos`` is unreachable, or cond(J) > cond_max there.
        """
        p = np.asarray(pos, dtype=float)
        v = np.asarray(vel, dtype=float)
        if p.shape != (2,) or v.shape != (2,):
            raise ShapeError(f"pos and vel must have shape (2,), got {p.shape} and {v.shape}")
        qa, qp = self.inverse_kinematics(p)
        m, d = self.model, self.data
        saved = (d.qpos.copy(), d.qvel.copy())
        d.qpos[self._aqpos] = qa
        d.qpos[self._pqpos] = qp
        d.qpos[self._eeqpos] = p - self._ee_off
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        c = self._update()
        if c > self.cond_max:
            err = self._singular(c)
            d.qpos[:], d.qvel[:] = saved
            mujoco.mj_forward(m, d)
            raise err
        d.qvel[:] = self.null_space() @ v
        mujoco.mj_forward(m, d)

    def null_space(self) -> np.ndarray:
        """(nv, 2) S = [-J_dep^+ J_ind ; I] from the dense efc_J (reference path, allocates).

        Rows follow the dof order; ``S @ xd`` are the joint velocities for EE velocity xd.
        """
        d, m = self.data, self.model
        jc = d.efc_J[: d.nefc * m.nv].reshape(d.nefc, m.nv)[self._rows_xy]  # (6, nv)
        ind = list(self._ee_dofs)
        dep = [q for q in range(m.nv) if q not in ind]
        S = np.zeros((m.nv, 2))
        S[ind] = np.eye(2)
        S[dep] = -np.linalg.pinv(jc[:, dep]) @ jc[:, ind]
        return S

    def velocity_map(self) -> np.ndarray:
        """(nv, 2) S from the closed-form 2x2 blocks G_i^-1 (as ``state()`` forms them): the
        same matrix as :meth:`null_space` without its pseudo-inverse (valid after kinematics
        and the constraint Jacobian, e.g. mj_fwdPosition)."""
        g = self.data.efc_J.take(self._gidx).tolist()
        S = np.zeros((self.model.nv, 2))
        S[self._ee_dofs, [0, 1]] = 1.0
        for o, ia, ip, _, _, _, sg in self._chains:
            ga, gb, gc, gd = (sg * v for v in g[o:o + 4])
            det = ga * gd - gb * gc
            S[ia] = (gd / det, -gb / det)
            S[ip] = (-gc / det, ga / det)
        return S

    def loop_residual(self) -> float:
        """Max distance [m] between each chain tip site and the EE site (after kinematics)."""
        x = self.data.site_xpos
        e = x[self._ee_site]
        return float(max(np.linalg.norm(x[s] - e) for s in self._tip_sites))

    def chain_points(self) -> np.ndarray:
        """(3, 3, 2) [m]: per chain the points A_i, B_i, tip_i (xy, for 2-D drawing).

        An internal buffer, overwritten at the next call.
        """
        d, m = self.data, self.model
        for i in range(3):
            self._points[i, 0] = d.xanchor[m.dof_jntid[self._adofs[i]], :2]
            self._points[i, 1] = d.xanchor[m.dof_jntid[self._pdofs[i]], :2]
            self._points[i, 2] = d.site_xpos[self._tip_sites[i], :2]
        return self._points

    def geometry_probe(self, n: int, every: int, draw: bool) -> GeometryProbe:
        """The fast probe (:class:`PlanarPMProbe`): raw site copies per step, results in bulk.

        Its results equal ``loop_residual``, ``chain_points`` and ``ee_position`` (tested); a
        subclass that overrides one of those gets the generic probe instead.
        """
        cls = type(self)
        if (cls.loop_residual is not ManipulatorView.loop_residual
                or cls.chain_points is not ManipulatorView.chain_points
                or cls.ee_position is not TaskSpaceView.ee_position):
            return super().geometry_probe(n, every, draw)
        return PlanarPMProbe(self, n, every, draw)

    def cond_at(self, pos: Sequence[float] | np.ndarray) -> float:
        """cond(J) [-] at EE position ``pos`` (2,) [m], from the analytic IK (no engine call).

        inf where the IK fails. Row i of J is ``u_i^T / (l1_i * (e_i x u_i))`` with e_i, u_i
        the unit proximal and distal directions.
        """
        try:
            th, ph = planar_pm_ik(pos, self.bases, self.l1, self.l2, self.branch)
        except SingularConfigurationError:
            return math.inf
        u = np.column_stack((np.cos(th + ph), np.sin(th + ph)))  # (3, 2)
        den = self.l1 * np.sin(ph)  # e x u = sin(phi)
        J = u / den[:, None]
        G = J.T @ J
        return cond_2col(G[0, 0], G[0, 1], G[1, 1])

    def cond_path(self, points: np.ndarray) -> np.ndarray:
        """cond(J) [-] at each EE position of ``points`` (n, 2) [m]  # -> (n,).

        :meth:`cond_at` on arrays (the same IK and formula, home elbow branches), for
        checking a whole reference path before a run; inf where a chain cannot reach or is
        stretched or folded.
        """
        p = np.asarray(points, dtype=float).reshape(-1, 1, 2)
        d = p - self.bases[None]  # (n, 3, 2)
        dist = np.hypot(d[..., 0], d[..., 1])  # (n, 3)
        l1, l2 = self.l1[None], self.l2[None]
        tol = 1e-12
        ok = np.all((dist < l1 + l2 - tol) & (dist > np.abs(l1 - l2) + tol), axis=1)
        dist = np.where(dist > 0.0, dist, 1.0)
        cos_alpha = (l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist)
        theta = np.arctan2(d[..., 1], d[..., 0]) + self.branch[None] * np.arccos(
            np.clip(cos_alpha, -1.0, 1.0))
        e = p - (self.bases[None] + l1[..., None] * np.stack((np.cos(theta), np.sin(theta)),
                                                              axis=-1))
        phi = np.arctan2(e[..., 1], e[..., 0]) - theta
        u = np.stack((np.cos(theta + phi), np.sin(theta + phi)), axis=-1)  # (n, 3, 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            J = u / (l1 * np.sin(phi))[..., None]
            a = np.sum(J[..., 0] ** 2, axis=1)
            b = np.sum(J[..., 0] * J[..., 1], axis=1)
            c = np.sum(J[..., 1] ** 2, axis=1)
            lmax = 0.5 * (a + c) + np.hypot(0.5 * (a - c), b)
            lmin = (a * c - b * b) / lmax
            cond = np.sqrt(lmax / lmin)
        return np.where(ok & (lmin > 0.0) & np.isfinite(cond), cond, np.inf)

    def cond_screen(self, points: np.ndarray) -> np.ndarray:
        """:meth:`cond_path` without trigonometry, for screening a long path  # (n, 2) -> (n,).

        The same IK and the same reach test, by algebra: the proximal direction is d / |d|
        turned by the elbow angle alpha (cos alpha by the law of cosines, sin alpha = sqrt(1 -
        cos^2), signed by the branch), the distal e = d - l1 (cos th, sin th), and row i of J is
        e / (l1 (e x (cos th, sin th))) (= u / (l1 sin phi) with u = e / |e|). The values agree
        with :meth:`cond_path` to rounding (1e-15 relative on the shipped paths, 6e-12 on
        200,000 random points of the workspace, measured; inf at the same points), not bit for
        bit: :func:`clfadapt.sim.references.check_path` uses it to find the samples that need
        the exact value and evaluates :meth:`cond_path` only there (6x faster on a 50-s
        circle: 3.5 against 22 ms, measured)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        n = p.shape[0]
        a = np.zeros(n)
        b = np.zeros(n)
        c = np.zeros(n)
        ok = np.ones(n, dtype=bool)
        tol = 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            for i in range(3):
                l1, l2 = float(self.l1[i]), float(self.l2[i])
                dx = p[:, 0] - self.bases[i, 0]
                dy = p[:, 1] - self.bases[i, 1]
                dist = np.hypot(dx, dy)
                ok &= (dist < l1 + l2 - tol) & (dist > abs(l1 - l2) + tol)
                ca = (l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist)
                sa = float(self.branch[i]) * np.sqrt(np.maximum(1.0 - ca * ca, 0.0))
                ux = dx / dist
                uy = dy / dist
                ct = ux * ca - uy * sa  # (cos th, sin th): d / |d| turned by +-alpha
                st = uy * ca + ux * sa
                ex = dx - l1 * ct
                ey = dy - l1 * st
                den = l1 * (ey * ct - ex * st)
                jx = ex / den
                jy = ey / den
                a += jx * jx
                b += jx * jy
                c += jy * jy
            lmax = 0.5 * (a + c) + np.hypot(0.5 * (a - c), b)
            lmin = (a * c - b * b) / lmax
            cond = np.sqrt(lmax / lmin)
        return np.where(ok & (lmin > 0.0) & np.isfinite(cond), cond, np.inf)

    def _friction_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        ids = self._adofs
        return self.model.dof_frictionloss[ids].copy(), self.model.dof_damping[ids].copy()

    def _set_friction_arrays(self, coulomb: np.ndarray, viscous: np.ndarray) -> None:
        ids = self._adofs
        self.model.dof_frictionloss[ids] = coulomb
        self.model.dof_damping[ids] = viscous

    def home_position(self) -> np.ndarray:
        return self._home_ee.copy()


class PlanarPMProbe(GeometryProbe):
    """The manipulator's per-step geometry, kept raw and turned into results in bulk.

    Per step one slice copy of the site positions that cover tips 1-3 and the EE; per drawn
    step one of the joint anchors. From them, the loop-closure residual (max over chains of
    |tip_i - EE|, as ``ManipulatorView.loop_residual``) and the chain points and EE position
    (as ``chain_points`` / ``ee_position``) of many samples at once.
    """

    def __init__(self, view: ManipulatorView, n: int, every: int, draw: bool) -> None:
        super().__init__(view, n, every, draw)
        m, d = view.model, view.data
        ids = [m.site(f"tip_{i}").id for i in (1, 2, 3)] + [m.site("ee").id]
        lo, hi = min(ids), max(ids) + 1
        self.tip_src = d.site_xpos[lo:hi].reshape(-1)  # live views of the engine's arrays
        self.tip_rows = lazy_zeros((n, 3 * (hi - lo)))
        self._tips = [s - lo for s in ids]
        jnt = [int(m.dof_jntid[q]) for q in (*view.active_dofs, *view.passive_dofs)]
        lo, hi = min(jnt), max(jnt) + 1
        self.anchor_src = d.xanchor[lo:hi].reshape(-1)
        self.anchor_rows = lazy_zeros((n // every + 1 if draw else 0, 3 * (hi - lo)))
        self._anchors = [j - lo for j in jnt]  # A_1..3 (active), B_1..3 (passive)
        self._filled = 0
        self.snapshot = (self.tip_rows, self.tip_src)  # the loop copies these every step
        anchor_rows, anchor_src = self.anchor_rows, self.anchor_src

        def step_draw(i: int) -> None:
            if i % every == 0:
                anchor_rows[i // every] = anchor_src

        self.step = step_draw if draw else None

    def _tip_points(self, rows: slice | np.ndarray) -> np.ndarray:
        r = self.tip_rows[rows]
        return r.reshape(len(r), r.shape[1] // 3, 3)[:, self._tips]  # (n, 4, 3): tips, EE

    def residual(self, n: int, lo: int = 0) -> np.ndarray:
        """(n - lo,) loop-closure residual [m] of the samples lo..n-1."""
        p = self._tip_points(slice(lo, n))
        dd = p[:, :3] - p[:, 3:]
        return np.sqrt(np.max((dd * dd).sum(axis=-1), axis=-1))

    def private(self) -> list[tuple[np.ndarray, int]]:
        return [(self.tip_rows, 1), (self.anchor_rows, self.every)]

    def sync(self, n: int) -> None:
        """loop_residual[i] for the samples below n, chains[i] and ee[i] for the drawn ones;
        then the loop-closure check."""
        lo = self._filled
        if n <= lo:
            return
        self.arrays["loop_residual"][lo:n] = self.residual(n, lo)
        if self.draw:
            self._draw(lo, n)
        self._filled = n
        self._check(n)

    def _draw(self, lo: int, n: int) -> None:
        every = self.every
        idx = np.arange(lo + (-lo) % every, n, every)
        if idx.size == 0:
            return
        chains, ee = self.arrays["chains"], self.arrays["ee"]
        tips = self._tip_points(idx)
        a = self.anchor_rows[idx // every]
        anchors = a.reshape(idx.size, a.shape[1] // 3, 3)[:, self._anchors]  # A_1..3, B_1..3
        chains[idx, :, 0] = anchors[:, :3, :2]
        chains[idx, :, 1] = anchors[:, 3:, :2]
        chains[idx, :, 2] = tips[:, :3, :2]
        ee[idx] = tips[:, 3, :2]

    def finish(self, n: int) -> None:
        self.sync(n)
