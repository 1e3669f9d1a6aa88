"""Task-space views of the MuJoCo models: ``MjModel``/``MjData`` -> :class:`TaskSpaceState`.

In the spirit of mink's ``Configuration``: a view wraps a model and its data, validates once at
construction that every joint, actuator, tendon, site and equality it needs is there, and then
turns the engine's arrays into the task-space plant of the paper (eq. 30-31)::

    M(q) xdd = J^T tau - bias + f_ext  (+ friction and passive forces, NOT in bias)

with ``x`` the end-effector position in the plane [m], ``M`` the task-space mass [kg], ``J``
(k, 2) the active-joint Jacobian (``qdot_active = J xdot``) and ``bias`` the known
Coriolis/centrifugal (+ gravity, off in both models) force [N].

Intended use, once per control step::

    mujoco.mj_step1(model, data)      # positions, velocities, constraint Jacobian, M, bias
    s = view.state()                  # TaskSpaceState (internal buffers, see state())
    view.apply(controller(s))         # data.ctrl <- tau (k,)
    view.apply_task_force(f_hidden)   # data.qfrc_applied on the EE dofs <- f (2,) [N]
    mujoco.mj_step2(model, data)      # actuation, constraint solve, integration

``state()`` is equally valid after ``mujoco.mj_forward``.

The hot path (``state()``) is written in scalar Python on a handful of numbers gathered from
the engine with one ``take`` per array: for a 2-DOF mechanism every numpy call costs more
than the arithmetic it would do. ``ManipulatorView.null_space()`` is the plain numpy
reference (pseudo-inverse of the equality-constraint Jacobian) that the fast path is checked
against in the tests.

Measured (median, 2-core Xeon, Python 3.11): ``ManipulatorView.state()`` 5.8 us against a
bare ``mj_step`` of 4.7 us; ``mj_step1`` + ``state()`` + ``apply`` + ``apply_task_force`` +
``mj_step2`` 12.6 us (2.7x mj_step), 15.2 us with a numpy PD law (3.2x).
``PaperPlantView.state()`` 1.9 us (mj_step 1.5 us; loop 4.7 us).
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from clfadapt.errors import (
    ConfigurationError,
    ModelError,
    ShapeError,
    SingularConfigurationError,
)
from clfadapt.plant import TaskSpaceState

__all__ = [
    "DEFAULT_COND_MAX",
    "MODELS_DIR",
    "PAPER_PLANT_NAMES",
    "PAPER_PLANT_XML",
    "PLANAR_PM_NAMES",
    "PLANAR_PM_XML",
    "FrictionParams",
    "ManipulatorView",
    "PaperPlantView",
    "TaskSpaceView",
    "cond_2col",
    "load_model",
    "planar_pm_ik",
    "require_names",
]

MODELS_DIR: Path = Path(__file__).resolve().parent.parent / "models"
PAPER_PLANT_XML: Path = MODELS_DIR / "paper_plant" / "scene.xml"
PLANAR_PM_XML: Path = MODELS_DIR / "planar_pm" / "scene.xml"

DEFAULT_COND_MAX: float = 10.0
"""Default bound on cond(J) [-] above which ``state()`` raises SingularConfigurationError.

Measured on models/planar_pm (README there): cond(J) = 1 at home, <= 1.34 within 5 cm of it,
<= 2 within 11 cm and <= 5 on 97.5% of the reachable workspace. The workspace is bounded by
stretched chains (serial singularity), and there cond grows like 1/sqrt(distance): cond 10 is
0.4-0.7 mm from the singular boundary, cond 100 only 4-7 um and cond 1000 0.05 um. The
soft loop closure reaches 0.02-0.2 mm near that boundary, and random-torque runs that cross it
flip elbow branches (the mechanism changes assembly mode). cond 10 keeps a margin of at least
twice that residual while giving up only 0.5% of the workspace area. Pass ``cond_max=math.inf``
to disable the check (e.g. to study the boundary itself).
"""

PAPER_PLANT_NAMES: dict[str, tuple[str, ...]] = {
    "joint": ("ee_x", "ee_y"),
    "tendon": ("tendon_1", "tendon_2"),
    "actuator": ("motor_1", "motor_2"),
    "site": ("ee",),
}
"""Names ``PaperPlantView`` requires, by MuJoCo object type."""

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

_OBJ_TYPES: dict[str, mujoco.mjtObj] = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "joint": mujoco.mjtObj.mjOBJ_JOINT,
    "tendon": mujoco.mjtObj.mjOBJ_TENDON,
    "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
    "site": mujoco.mjtObj.mjOBJ_SITE,
    "equality": mujoco.mjtObj.mjOBJ_EQUALITY,
    "key": mujoco.mjtObj.mjOBJ_KEY,
}


def _one_line(text: str, limit: int = 300) -> str:
    """Collapse whitespace (MuJoCo's messages span several lines) and cap the length."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _model_name(model: mujoco.MjModel) -> str:
    """The ``<mujoco model=...>`` name (the first entry of the names buffer)."""
    return bytes(model.names[:64]).split(b"\0", 1)[0].decode(errors="replace") or "<unnamed>"


def require_names(model: mujoco.MjModel, required: Mapping[str, Iterable[str]]) -> None:
    """Raise ModelError (one line, naming every missing object) unless all names exist.

    ``required`` maps an object type ("body", "joint", "tendon", "actuator", "site",
    "equality", "key") to the names that must exist in ``model``.
    """
    missing: list[str] = []
    for kind, names in required.items():
        try:
            obj = _OBJ_TYPES[kind]
        except KeyError:
            raise ConfigurationError(
                f"unknown object type {kind!r}; expected one of {sorted(_OBJ_TYPES)}"
            ) from None
        missing += [f"{kind} '{n}'" for n in names if mujoco.mj_name2id(model, obj, n) < 0]
    if missing:
        raise ModelError(f"model '{_model_name(model)}' lacks {', '.join(missing)}")


def load_model(
    path: str | os.PathLike[str], required: Mapping[str, Iterable[str]] | None = None
) -> mujoco.MjModel:
    """Load an MJCF file; every failure is a one-line :class:`ModelError`.

    Args:
        path: MJCF file (``scene.xml`` or the robot file itself).
        required: optional object names that must exist (see :func:`require_names`), e.g.
            ``PLANAR_PM_NAMES``.

    Raises:
        ModelError: the file is missing, the XML is malformed or fails to compile (MuJoCo's
            message condensed to one line), or a required name is absent.
    """
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"MJCF file not found: {p}")
    try:
        model = mujoco.MjModel.from_xml_path(str(p))
    except ValueError as exc:
        raise ModelError(f"cannot load MJCF {p}: {_one_line(str(exc))}") from exc
    if required:
        require_names(model, required)
    return model


def cond_2col(a: float, b: float, c: float) -> float:
    """cond(J) [-] from the entries of the 2x2 Gram matrix ``J^T J = [[a, b], [b, c]]``.

    Closed form: eigenvalues ``t +- r`` with ``t = (a + c)/2``, ``r = hypot((a - c)/2, b)``;
    the small one is taken as ``det / lambda_max`` to avoid cancellation. ``inf`` when J is
    rank deficient.
    """
    lmax = 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)
    if lmax <= 0.0:
        return math.inf
    lmin = (a * c - b * b) / lmax
    if lmin <= 0.0:
        return math.inf
    return math.sqrt(lmax / lmin)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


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


class FrictionParams(NamedTuple):
    """Nominal friction of the active joints (or tendons), read from the model.

    The exposed friction law, per active coordinate with velocity ``qa = J xdot``::

        f_fric = coulomb * sign(qa) + viscous * qa          # (k,) [N m] or [N]
        F_fric = J^T f_fric                                 # (2,) task-space force [N]

    and the plant is ``M xdd = J^T tau - bias - F_fric + ...``. MuJoCo's dry friction is soft
    (a regularised constraint): below the break-away force it creeps instead of sticking.
    """

    coulomb: np.ndarray  # (k,) frictionloss [N m] (hinges) or [N] (tendons)
    viscous: np.ndarray  # (k,) damping [N m s/rad] (hinges) or [N s/m] (tendons)


def _csr_index(rowadr: np.ndarray, rownnz: np.ndarray, colind: np.ndarray, r: int, c: int) -> int:
    """Index of entry (r, c) in a MuJoCo CSR array, or -1 when it is structurally zero."""
    start = int(rowadr[r])
    for k in range(int(rownnz[r])):
        if int(colind[start + k]) == c:
            return start + k
    return -1


def _contiguous_index(ids: Sequence[int]) -> slice | np.ndarray:
    """A slice when ``ids`` are consecutive increasing (cheaper to assign), else an index array."""
    ids = [int(i) for i in ids]
    if ids == list(range(ids[0], ids[0] + len(ids))):
        return slice(ids[0], ids[0] + len(ids))
    return np.asarray(ids, dtype=np.intp)


class TaskSpaceView(ABC):
    """Base class: preallocated task-space buffers, the cond(J) check, actuation I/O.

    Subclasses implement the template methods ``_bind`` (validate the model, precompute
    indices), ``_update`` (fill the buffers, return cond(J)) and ``set_task_state``.

    Attributes:
        model, data: the wrapped MuJoCo objects (not copied).
        k: number of actuators (rows of J).
        cond_max: ``state()`` raises SingularConfigurationError when cond(J) exceeds it.
        last_cond: cond(J) [-] computed by the latest ``state()`` call (nan before any).
    """

    #: object names this view requires, by type (checked with require_names)
    REQUIRED: Mapping[str, tuple[str, ...]] = {}
    #: number of actuated coordinates
    k: int = 0

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        target: Sequence[float] | np.ndarray | None = None,
        cond_max: float = DEFAULT_COND_MAX,
    ) -> None:
        if not isinstance(model, mujoco.MjModel) or not isinstance(data, mujoco.MjData):
            raise ConfigurationError(
                f"{type(self).__name__} needs (mujoco.MjModel, mujoco.MjData), got "
                f"({type(model).__name__}, {type(data).__name__})"
            )
        cmax = float(cond_max)
        if not cmax > 1.0:
            raise ConfigurationError(f"cond_max must be > 1, got {cond_max!r}")
        require_names(model, self.REQUIRED)
        self.model = model
        self.data = data
        self.name = _model_name(model)
        self.cond_max = cmax
        self.last_cond = math.nan
        k = self.k
        # One contiguous buffer, filled by a single slice assignment per state() call.
        # Layout: x1 (2) | x2 (2) | M (4) | J (2k) | bias (2).
        self._buf = np.zeros(10 + 2 * k)
        b = self._buf
        views = (
            b[0:2], b[2:4], b[4:8].reshape(2, 2), b[8 : 8 + 2 * k].reshape(k, 2), b[8 + 2 * k :]
        )
        for v in views:
            v.flags.writeable = False  # controllers get read-only views; _buf stays writeable
        self._state = TaskSpaceState(*views)
        self._bind()
        # Actuation and the task-space force go to slices of data.ctrl / data.qfrc_applied.
        self._ctrl_idx = _contiguous_index(self._actuator_ids)
        self._ee_dof_idx = _contiguous_index(self._ee_dofs)
        self._tx = 0.0
        self._ty = 0.0
        self.target = self.home_position() if target is None else target

    # ----- template methods -------------------------------------------------------------
    @abstractmethod
    def _bind(self) -> None:
        """Validate the model structure and precompute indices.

        Must set ``self._actuator_ids`` (k actuator ids, in J's row order),
        ``self._ee_dofs`` (the x and y dof addresses of the end effector) and
        ``self._ee_site`` (site id of the end-effector point). Raise ModelError on mismatch.
        """

    @abstractmethod
    def _update(self) -> float:
        """Fill ``self._buf`` from ``self.data`` and return cond(J)."""

    @abstractmethod
    def set_task_state(
        self, pos: Sequence[float] | np.ndarray, vel: Sequence[float] | np.ndarray = (0.0, 0.0)
    ) -> None:
        """Place the mechanism with the EE at ``pos`` (2,) [m] moving at ``vel`` (2,) [m/s]."""

    @abstractmethod
    def _friction_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(coulomb (k,), viscous (k,)) read from the model."""

    @abstractmethod
    def home_position(self) -> np.ndarray:
        """(2,) EE position [m] at the ``home`` keyframe (qpos0 when there is none)."""

    # ----- the hot path -----------------------------------------------------------------
    def state(self) -> TaskSpaceState:
        """Task-space state at the current ``data`` (valid after mj_step1 or mj_forward).

        Returns:
            TaskSpaceState(x1 (2,) [m] = EE position - target, x2 (2,) [m/s] = EE velocity,
            M (2, 2) [kg], J (k, 2) [rad/m or m/m], bias (2,) [N]). The arrays are read-only
            views of one internal buffer, **overwritten by the next call**: copy what you keep.

        Raises:
            SingularConfigurationError: cond(J) > cond_max (message names the EE position and
                cond), or a chain is exactly stretched/folded.
        """
        c = self._update()
        self.last_cond = c
        if c > self.cond_max:
            raise self._singular(c)
        return self._state

    def _singular(self, c: float) -> SingularConfigurationError:
        p = self.data.site_xpos[self._ee_site]
        return SingularConfigurationError(
            f"{self.name}: near-singular configuration at EE ({p[0]:.6g}, {p[1]:.6g}) m: "
            f"cond(J) = {c:.4g} > cond_max = {self.cond_max:.4g}"
        )

    def apply(self, tau: Sequence[float] | np.ndarray) -> None:
        """Write the actuator torques/forces ``tau`` (k,) [N m] or [N] into ``data.ctrl``."""
        try:
            self.data.ctrl[self._ctrl_idx] = tau
        except ValueError as exc:
            raise ShapeError(
                f"{type(self).__name__}.apply: tau must have shape ({self.k},), got "
                f"{np.shape(tau)}"
            ) from exc

    def apply_task_force(self, f: Sequence[float] | np.ndarray) -> None:
        """Set a task-space force ``f`` (2,) [N] on the end effector for the coming step.

        Written to ``data.qfrc_applied`` on the EE's x/y slide dofs. It *replaces* (does not
        accumulate onto) what the previous call wrote there, because MuJoCo keeps
        ``qfrc_applied`` between steps: call it once per step with the sum of all task-space
        forces (e.g. the hidden ``-C X2 + delta X2``), or with zeros to clear it. Since the EE
        rows of the null-space map are the identity, it enters the task-space plant as
        ``M xdd = ... + f``.
        """
        try:
            self.data.qfrc_applied[self._ee_dof_idx] = f
        except ValueError as exc:
            raise ShapeError(
                f"{type(self).__name__}.apply_task_force: f must have shape (2,), got "
                f"{np.shape(f)}"
            ) from exc

    # ----- convenience ------------------------------------------------------------------
    @property
    def target(self) -> np.ndarray:
        """(2,) target EE position q_d [m]; x1 = EE position - target."""
        return np.array((self._tx, self._ty))

    @target.setter
    def target(self, value: Sequence[float] | np.ndarray) -> None:
        t = np.asarray(value, dtype=float)
        if t.shape != (2,):
            raise ShapeError(f"target must have shape (2,), got {t.shape}")
        self._tx, self._ty = float(t[0]), float(t[1])

    @property
    def ee_dofs(self) -> list[int]:
        """Dof addresses of the EE's x and y slides (where apply_task_force writes); a copy."""
        return list(self._ee_dofs)

    def ee_position(self) -> np.ndarray:
        """(2,) absolute EE position [m] (a copy; valid after kinematics)."""
        return self.data.site_xpos[self._ee_site, :2].copy()

    def friction_params(self) -> FrictionParams:
        """Nominal Coulomb and viscous coefficients of the actuated coordinates (live)."""
        fc, b = self._friction_arrays()
        return FrictionParams(coulomb=fc, viscous=b)

    def task_friction(
        self, xd: Sequence[float] | np.ndarray | None = None, v_eps: float = 0.0
    ) -> np.ndarray:
        """Nominal task-space friction force (2,) [N] with J from the latest ``state()``.

        ``F = J^T (coulomb * sgn(J xd) + viscous * J xd)`` where ``sgn`` is ``sign`` when
        ``v_eps == 0`` and ``tanh(. / v_eps)`` otherwise. ``xd`` defaults to the latest x2.
        The plant's friction is ``-F``: a compensating torque adds ``coulomb * sgn(qa) +
        viscous * qa`` to tau.
        """
        J = self._state.J
        v = self._state.x2 if xd is None else np.asarray(xd, dtype=float)
        qa = J @ v
        fc, b = self._friction_arrays()
        s = np.sign(qa) if v_eps <= 0.0 else np.tanh(qa / v_eps)
        return J.T @ (fc * s + b * qa)

    def loop_residual(self) -> float:
        """Loop-closure residual [m]; 0 for a mechanism without closed loops."""
        return 0.0

    def reset(self, key: str | None = "home") -> None:
        """Reset ``data`` to keyframe ``key`` (or to qpos0 when None / absent) and mj_forward."""
        kid = -1 if key is None else mujoco.mj_name2id(self.model, _OBJ_TYPES["key"], key)
        if kid >= 0:
            mujoco.mj_resetDataKeyframe(self.model, self.data, kid)
        else:
            mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)

    def _scratch_positions(self, qpos: np.ndarray) -> mujoco.MjData:
        """A fresh MjData at ``qpos`` with mj_forward done (construction-time checks only)."""
        d = mujoco.MjData(self.model)
        d.qpos[:] = qpos
        mujoco.mj_forward(self.model, d)
        return d

    def _home_qpos(self) -> np.ndarray:
        kid = mujoco.mj_name2id(self.model, _OBJ_TYPES["key"], "home")
        return (self.model.key_qpos[kid] if kid >= 0 else self.model.qpos0).copy()


def _check_actuator(model: mujoco.MjModel, aid: int, trntype: int, trnid: int, what: str) -> None:
    """ModelError unless actuator ``aid`` is a unit-gain, gear-1 force source on ``what``."""
    name = mujoco.mj_id2name(model, _OBJ_TYPES["actuator"], aid)
    ok = (
        int(model.actuator_trntype[aid]) == trntype
        and int(model.actuator_trnid[aid, 0]) == trnid
        and model.actuator_gear[aid, 0] == 1.0
        and model.actuator_gainprm[aid, 0] == 1.0
        and int(model.actuator_gaintype[aid]) == int(mujoco.mjtGain.mjGAIN_FIXED)
        and int(model.actuator_biastype[aid]) == int(mujoco.mjtBias.mjBIAS_NONE)
        and int(model.actuator_dyntype[aid]) == int(mujoco.mjtDyn.mjDYN_NONE)
    )
    if not ok:
        raise ModelError(
            f"model '{_model_name(model)}': actuator '{name}' must be a gear-1 motor on {what}"
        )


def _check_slides(view: TaskSpaceView, jx: int, jy: int) -> list[int]:
    """ModelError unless ee_x/ee_y are slides along world x and y on one body; dof addresses."""
    m = view.model
    for j in (jx, jy):
        if int(m.jnt_type[j]) != int(mujoco.mjtJoint.mjJNT_SLIDE):
            raise ModelError(f"model '{view.name}': joint '{m.joint(j).name}' must be a slide")
    bx, by = int(m.jnt_bodyid[jx]), int(m.jnt_bodyid[jy])
    if bx != by or int(m.body_parentid[bx]) != 0 or int(m.body_jntnum[bx]) != 2:
        raise ModelError(
            f"model '{view.name}': ee_x and ee_y must be the only joints of one child of the world"
        )
    d = view._scratch_positions(view._home_qpos())
    if not (np.allclose(d.xaxis[jx], (1, 0, 0)) and np.allclose(d.xaxis[jy], (0, 1, 0))):
        raise ModelError(f"model '{view.name}': ee_x/ee_y must slide along world x and y")
    return [int(m.jnt_dofadr[jx]), int(m.jnt_dofadr[jy])]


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

    def home_position(self) -> np.ndarray:
        return self._home_ee.copy()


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

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        target: Sequence[float] | np.ndarray | None = None,
        cond_max: float = DEFAULT_COND_MAX,
    ) -> None:
        super().__init__(model, data, target=target, cond_max=cond_max)
        self._points = np.zeros((3, 3, 2))

    def _bind(self) -> None:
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

    def _friction_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        ids = self._adofs
        return self.model.dof_frictionloss[ids].copy(), self.model.dof_damping[ids].copy()

    def home_position(self) -> np.ndarray:
        return self._home_ee.copy()
