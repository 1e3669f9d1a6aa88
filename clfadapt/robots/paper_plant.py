"""The paper's reduced plant (``models/paper_plant``): a point mass on two slides driven by two
tendons whose coefficients are the rows of the paper's J."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from clfadapt.errors import (
    ConfigurationError,
    ModelError,
    ShapeError,
)
from clfadapt.robots.base import (
    MODELS_DIR,
    TaskSpaceView,
    _check_actuator,
    _check_slides,
    _csr_index,
    cond_2col,
)

PAPER_PLANT_NAMES: dict[str, tuple[str, ...]] = {
    "joint": ("ee_x", "ee_y"),
    "tendon": ("tendon_1", "tendon_2"),
    "actuator": ("motor_1", "motor_2"),
    "site": ("ee",),
}
"""Names ``PaperPlantView`` requires, by MuJoCo object type."""

PAPER_PLANT_XML: Path = MODELS_DIR / "paper_plant" / "scene.xml"
"""The shipped scene (``scene.xml`` includes the robot file)."""


class PaperPlantView(TaskSpaceView):
    """The paper's point mass on x/y slides, driven through two fixed tendons (k = 2).

    ``M`` comes from the engine's mass matrix (I for the shipped model), ``J`` from
    ``data.ten_J`` (the tendon coefficient matrix, row i = tendon i), ``bias`` =
    ``qfrc_bias`` (zero: no gravity, no rotation). Friction: the tendons' frictionloss and
    damping (0 in the shipped model).
    """

    REQUIRED = PAPER_PLANT_NAMES
    k = 2

    def _bind(self) -> None:
        m = self.model
        jx, jy = (m.joint(n).id for n in ("ee_x", "ee_y"))
        self._ee_dofs = _check_slides(self, jx, jy)
        if m.nv != 2:
            raise ModelError(f"model '{self.name}': expected nv = 2 (ee_x, ee_y), got {m.nv}")
        self._ee_site = m.site("ee").id
        self._tendon_ids = [m.tendon(n).id for n in PAPER_PLANT_NAMES["tendon"]]
        self._actuator_ids = [m.actuator(n).id for n in PAPER_PLANT_NAMES["actuator"]]
        for aid, tid in zip(self._actuator_ids, self._tendon_ids, strict=True):
            _check_actuator(
                m, aid, int(mujoco.mjtTrn.mjTRN_TENDON), tid, f"tendon '{m.tendon(tid).name}'"
            )
        dx, dy = self._ee_dofs
        csr_m = (m.M_rowadr, m.M_rownnz, m.M_colind)
        csr_t = (m.ten_J_rowadr, m.ten_J_rownnz, m.ten_J_colind)
        qhome = self._home_qpos()
        self._eeqpos = [int(m.jnt_qposadr[j]) for j in (jx, jy)]
        self._home_ee = self._scratch_positions(qhome).site_xpos[self._ee_site, :2].copy()
        self._ee_off = self._home_ee - qhome[self._eeqpos]  # EE position = qpos + offset
        # Hot-path indices into the .tolist() of ten_J, data.M (CSR; -1 = structural zero,
        # served by a 0.0 appended to the list), qpos and qvel/qfrc_bias.
        self._idx = (
            *(_csr_index(*csr_t, t, c) for t in self._tendon_ids for c in (dx, dy)),
            _csr_index(*csr_m, dx, dx),
            _csr_index(*csr_m, max(dx, dy), min(dx, dy)),
            _csr_index(*csr_m, dy, dy),
            *self._eeqpos,
            dx,
            dy,
        )
        self._off = (float(self._ee_off[0]), float(self._ee_off[1]))

    def _update(self) -> float:
        d = self.data
        i00, i01, i10, i11, kxx, kxy, kyy, qx, qy, dx, dy = self._idx
        t = d.ten_J.tolist()
        t.append(0.0)
        mv = d.M.tolist()
        mv.append(0.0)
        qp = d.qpos.tolist()
        qv = d.qvel.tolist()
        qb = d.qfrc_bias.tolist()
        if mv[kxx] == 0.0:
            raise ConfigurationError(
                f"{self.name}: no mass matrix yet; call mj_step1 or mj_forward first"
            )
        j00 = t[i00]
        j01 = t[i01]
        j10 = t[i10]
        j11 = t[i11]
        mxy = mv[kxy]
        ox, oy = self._off
        self._buf[:] = (
            qp[qx] + ox - self._tx,
            qp[qy] + oy - self._ty,
            qv[dx],
            qv[dy],
            mv[kxx],
            mxy,
            mxy,
            mv[kyy],
            j00,
            j01,
            j10,
            j11,
            qb[dx],
            qb[dy],
        )
        return cond_2col(j00 * j00 + j10 * j10, j00 * j01 + j10 * j11, j01 * j01 + j11 * j11)

    def set_task_state(
        self, pos: Sequence[float] | np.ndarray, vel: Sequence[float] | np.ndarray = (0.0, 0.0)
    ) -> None:
        """Place the mass at ``pos`` (2,) [m] with velocity ``vel`` (2,) [m/s]; mj_forward."""
        p = np.asarray(pos, dtype=float)
        v = np.asarray(vel, dtype=float)
        if p.shape != (2,) or v.shape != (2,):
            raise ShapeError(f"pos and vel must have shape (2,), got {p.shape} and {v.shape}")
        m, d = self.model, self.data
        d.qpos[self._eeqpos] = p - self._ee_off
        d.qvel[self._ee_dofs] = v
        mujoco.mj_forward(m, d)

    def _friction_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        ids = self._tendon_ids
        return self.model.tendon_frictionloss[ids].copy(), self.model.tendon_damping[ids].copy()

    def _set_friction_arrays(self, coulomb: np.ndarray, viscous: np.ndarray) -> None:
        ids = self._tendon_ids
        self.model.tendon_frictionloss[ids] = coulomb
        self.model.tendon_damping[ids] = viscous

    def home_position(self) -> np.ndarray:
        return self._home_ee.copy()


