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
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from clfadapt.errors import (
    ConfigurationError,
    ModelError,
    ShapeError,
    SingularConfigurationError,
)
from clfadapt.taskspace.friction import FrictionParams, friction_torque
from clfadapt.taskspace.state import TaskSpaceState


def _models_dir() -> Path:
    """The shipped MJCF models: package data ``clfadapt.models`` (the top-level ``models/``
    folder, mapped into the package by ``pyproject.toml``), or ``models/`` beside a source
    checkout that is not installed."""
    try:
        from importlib.resources import files

        d = Path(str(files("clfadapt.models")))
        if d.is_dir():
            return d
    except (ModuleNotFoundError, TypeError):
        pass
    return Path(__file__).resolve().parents[2] / "models"


MODELS_DIR: Path = _models_dir()
"""Folder of the shipped models, one sub-folder per robot (``scene.xml`` + ``<robot>.xml``)."""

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
        path: MJCF file (``scene.xml`` or the robot file itself), or a compiled ``.mjb``.
        required: optional object names that must exist (see :func:`require_names`), e.g.
            ``PLANAR_PM_NAMES``.

    Raises:
        ModelError: the file is missing, the XML is malformed or fails to compile (MuJoCo's
            message condensed to one line), or a required name is absent.
    """
    p = Path(path)
    if not p.is_file():
        shipped = (MODELS_DIR.joinpath(*p.parts[1:]) if not p.is_absolute() and len(p.parts) > 1
                   and p.parts[0] == "models" else None)
        hint = (f" (from this folder; the shipped model is {shipped})"
                if shipped is not None and shipped.is_file() else "")
        raise ModelError(f"MJCF file not found: {p}{hint}")
    if p.suffix.lower() != ".mjb":
        _check_included_files(p)
    try:
        if p.suffix.lower() == ".mjb":  # a compiled model (mj_saveModel)
            model = mujoco.MjModel.from_binary_path(str(p))
        else:
            model = mujoco.MjModel.from_xml_path(str(p))
    except ValueError as exc:
        raise ModelError(f"cannot load MJCF {p}: {_one_line(str(exc))}") from exc
    if required:
        require_names(model, required)
    return model


_FILE_ELEMENTS = ("include", "mesh", "texture", "hfield", "skin", "model")


def _check_included_files(path: Path, depth: int = 0) -> None:
    """ModelError for a file the MJCF names (``<include>``, a mesh, a texture, ...) that
    exists and is not a regular file: MuJoCo would block reading a FIFO, for ever. Missing
    files are left to MuJoCo's own message; a file that is not XML, too."""
    import stat
    import xml.etree.ElementTree as ET

    if depth > 16:
        return
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return
    base = path.parent
    comp = root.find("compiler")
    dirs = {k: base / comp.get(k, "") if comp is not None else base
            for k in ("meshdir", "texturedir", "assetdir")}
    for el in root.iter():
        if el.tag not in _FILE_ELEMENTS or not el.get("file"):
            continue
        name = el.get("file", "")
        where = (base if el.tag in ("include", "model")
                 else dirs["meshdir"] if el.tag in ("mesh", "skin", "hfield")
                 else dirs["texturedir"])
        for cand in dict.fromkeys((where / name, dirs["assetdir"] / name, base / name)):
            try:
                st = os.stat(cand)
            except OSError:
                continue
            if not stat.S_ISREG(st.st_mode):
                raise ModelError(f"cannot load MJCF {path}: <{el.tag} file={name!r}> is not "
                                 f"a regular file ({cand})")
            if el.tag == "include":
                _check_included_files(cand, depth + 1)
            break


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
    #: the mechanism has closed kinematic loops (loop_residual is worth measuring)
    closed_loops: bool = False
    #: [m] a loop-closure residual above this means the loop constraint broke: the run stops
    #: there as diverged and the samples from there on are not data (normal runs of the
    #: manipulator stay below 1.6e-8 m; a broken loop shows 0.2 m and more)
    loop_tolerance: float = 1e-3
    #: number of kinematic chains drawn by chain_points (0: nothing to draw)
    n_chains: int = 0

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
    def _set_friction_arrays(self, coulomb: np.ndarray, viscous: np.ndarray) -> None:
        """Write (coulomb (k,), viscous (k,)) into the model."""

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
        self._write(self.data.ctrl, self._ctrl_idx, tau, "apply: tau", self.k)

    def apply_task_force(self, f: Sequence[float] | np.ndarray) -> None:
        """Set a task-space force ``f`` (2,) [N] on the end effector for the coming step.

        Written to ``data.qfrc_applied`` on the EE's x/y slide dofs. It *replaces* (does not
        accumulate onto) what the previous call wrote there, because MuJoCo keeps
        ``qfrc_applied`` between steps: call it once per step with the sum of all task-space
        forces (e.g. the hidden ``-C X2 + delta X2``), or with zeros to clear it. Since the EE
        rows of the null-space map are the identity, it enters the task-space plant as
        ``M xdd = ... + f``. The engine loop writes the same slots through
        :meth:`force_slots`.
        """
        self._write(self.data.qfrc_applied, self._ee_dof_idx, f, "apply_task_force: f", 2)

    def _write(self, dst: np.ndarray, idx: slice | np.ndarray, value: object, what: str,
               n: int) -> None:
        try:
            dst[idx] = value
        except ValueError as exc:
            raise ShapeError(f"{type(self).__name__}.{what} must have shape ({n},), got "
                             f"{np.shape(value)}") from exc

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
        return J.T @ friction_torque(fc, b, qa, v_eps)

    def remove_friction(self) -> None:
        """Switch the actuated coordinates' friction off in the model (Coulomb and viscous)."""
        fc, b = self._friction_arrays()
        self._set_friction_arrays(np.zeros_like(fc), np.zeros_like(b))

    def loop_residual(self) -> float:
        """Loop-closure residual [m]; 0 for a mechanism without closed loops."""
        return 0.0

    def chain_points(self) -> np.ndarray:
        """(n_chains, 3, 2) [m]: per chain its base, elbow and tip, for 2-D drawing."""
        return np.zeros((self.n_chains, 3, 2))

    def geometry_probe(self, n: int, every: int, draw: bool) -> GeometryProbe:
        """What a run of n samples keeps of the geometry (drawing every ``every`` samples).

        A view that overrides ``loop_residual``, ``chain_points`` or ``ee_position`` gets them
        called by the generic probe; a robot with a cheaper way overrides this method.
        """
        return GeometryProbe(self, n, every, draw)

    def force_slots(self) -> tuple[memoryview, int, int]:
        """(memory, i_x, i_y): where the EE's task force goes in ``data.qfrc_applied``.

        ``memory[i_x] = f_x`` is what :meth:`apply_task_force` does, without a call; the
        engine loop writes the plant stage's force there every step. Keep the view alive while
        the memory is used.
        """
        ix, iy = self._ee_dofs
        return memoryview(self.data.qfrc_applied), int(ix), int(iy)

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



class GeometryProbe:
    """The per-step geometry a run keeps, beside the task-space log: the loop-closure residual
    [m] and, when the run draws the mechanism, the chain points and the EE position.

    This generic probe asks the view each step (``loop_residual``, ``chain_points``,
    ``ee_position``). A robot whose view can do it cheaper returns a subclass from
    :meth:`TaskSpaceView.geometry_probe` (see :mod:`clfadapt.robots.planar_pm`). The loop
    calls ``step(i)`` after the state of sample i is read (``step`` is None when there is
    nothing to keep), ``sync(n)`` before it hands samples below n to a sink, and ``finish(n)``
    at the end. A probe that only needs an engine array copied every step sets ``snapshot =
    (rows, src)`` instead: the loop then does ``rows[i] = src`` itself, without a call.

    The loop-closure check: ``sync(n)`` also looks at the residuals of the new samples; the
    first one above the view's ``loop_tolerance`` (or not finite) sets ``broken``, and
    :meth:`cut` ends the run there (the samples from it on are dropped).

    Attributes:
        shapes: per-sample arrays this probe fills, name -> shape of one sample; the loop
            allocates them (``loop_residual`` always, ``chains`` and ``ee`` when drawing).
        broken: the first sample whose loop-closure residual is above the tolerance, or None.
    """

    def __init__(self, view: TaskSpaceView, n: int, every: int, draw: bool) -> None:
        self.view = view
        self.n = n
        self.every = every
        self.draw = draw
        self.shapes: dict[str, tuple[int, ...]] = {"loop_residual": ()}
        if draw:
            self.shapes.update(chains=(view.n_chains, 3, 2), ee=(2,))
        self.arrays: dict[str, np.ndarray] = {}
        self.step: Callable[[int], None] | None = (
            self._step if (view.closed_loops or draw) else None)
        self.snapshot: tuple[np.ndarray, np.ndarray] | None = None
        self.tolerance = float(getattr(view, "loop_tolerance", 1e-3))
        self.broken: int | None = None
        self._checked = 0

    def bind(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Receive the arrays named in ``shapes`` (n samples each)."""
        self.arrays = {k: arrays[k] for k in self.shapes}

    def _step(self, i: int) -> None:
        a, view = self.arrays, self.view
        if view.closed_loops:
            a["loop_residual"][i] = view.loop_residual()
        if self.draw and i % self.every == 0:
            a["chains"][i] = view.chain_points()
            a["ee"][i] = view.ee_position()

    def sync(self, n: int) -> None:
        """Samples below n are complete (the generic probe writes them as it goes)."""
        self._check(n)

    def private(self) -> list[tuple[np.ndarray, int]]:
        """Per-sample arrays of its own, as (array, samples per row), for a streamed run to give
        back once they are used."""
        return []

    def _check(self, n: int) -> None:
        """Look for the first broken loop among the samples ``_checked``..n-1."""
        lo = self._checked
        if n <= lo or self.broken is not None:
            return
        self._checked = n
        if not self.view.closed_loops:
            return
        r = self.arrays["loop_residual"][lo:n]
        bad = np.flatnonzero(~(r <= self.tolerance))
        if bad.size:
            self.broken = lo + int(bad[0])

    def cut(self, end: Any, dt: float) -> bool:
        """If a loop broke, end the run at its first broken sample (``end.samples``), as
        diverged; True if it did."""
        b = self.broken
        if b is None or b >= end.samples:
            return False
        r = float(self.arrays["loop_residual"][b])
        end.samples = b
        end.stop("diverged", f"the loop constraint broke: loop-closure residual {r:.3g} m > "
                 f"{self.tolerance:g} m at t = {b * dt:.4f} s; the samples from there on are "
                 "dropped")
        return True

    def finish(self, n: int) -> None:
        """The run ended after n samples."""
        self.sync(n)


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


