"""The dedicated planar paths as instances of the generic one: a one-step oracle.

The planar manipulator (and the paper's reduced plant, :class:`~clfadapt.robots.paper_plant.
PaperPlantView`, the same way) runs on its dedicated path (:class:`~clfadapt.robots.planar_pm.
ManipulatorView` + :class:`~clfadapt.taskspace.law.TaskSpaceLaw`'s float kernel). The generic
path is :func:`~clfadapt.robots.mjcf.from_mjcf` + :class:`~clfadapt.taskspace.law_nd.
TaskSpaceLawND`. :class:`GenericOracle` wraps the dedicated law of a real run and, at every
sample the run hands the law, evaluates the generic path on the same engine state (the view's
``data``) with the dedicated law's settings (:func:`generic_law`): the paper's P, N and Gamma,
its robust term, its friction treatment (the robot read with ``friction="model"``, the law
with the dedicated :class:`~clfadapt.taskspace.friction.FrictionModel` on the rows
``Jbar[friction_dofs]``) and its form (Proposition 1 in regulation, the feedforward form on a
reference). It keeps both outputs; ``tests/test_generic_oracle.py`` compares them.

**What "equal" means here.** The two paths compute the same formulas in different orders
(closed-form 2x2 inverses against LAPACK, S = [-J_dep^-1 J_ind; I] against an SVD null space
and an M-weighted reduction, the EE position as slide qpos + a constant offset against
``site_xpos``), so they agree to rounding, not bit for bit. The rounding of the plant (M, J,
bias: relative 1e-14 along the runs) reaches tau through the law's conditioning, which on the
manipulator is O(1) (cond(M), cond(J) <= 1.8 at the poses of ``tests/test_mjcf.py``; the
m-axis law's bound in ``tests/test_law_nd.py`` is eps cond(J^T J) times a small constant).
Measured over 20 s of C1 from (5, -2) cm and of ``circle:0.03,0.5``, every sample:
|tau_g - tau_d| / |tau_d| <= 5.0e-14 and 9.0e-14, |Chat'_g - Chat'_d| / |Chat'_d| <= 9.7e-15
and 8.4e-15 (the test asserts 1e-12 over 2 s of each).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from clfadapt.control.controller import Law
from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import MjcfRobot, from_mjcf
from clfadapt.robots.planar_pm import PLANAR_PM_XML
from clfadapt.taskspace.law import TaskSpaceLaw
from clfadapt.taskspace.law_nd import TaskSpaceLawND

__all__ = ["GenericOracle", "generic_law", "planar_robot"]


def planar_robot(path: Any = PLANAR_PM_XML) -> MjcfRobot:
    """The planar manipulator read by the generic path, with the dedicated friction
    treatment (``friction="model"``)."""
    return from_mjcf(path, ee="ee", axes="xy", friction="model")


def generic_law(law: TaskSpaceLaw, robot: MjcfRobot) -> TaskSpaceLawND:
    """The generic law with ``law``'s settings: P, N, Gamma, the robust term, the form
    (``feedforward``), the health (effectiveness, stuck), Lin-Sontag's ball, the torque bound,
    the boundary layer, the anti-windup, and the friction model (the dedicated one's
    coefficients per motor, put on the generic robot's friction dofs: the motors' joints).

    Raises:
        ConfigurationError: a setting of ``law`` that the generic law does not have (paper-B,
            an adaptation guard, the composite adaptation, a disturbance feedforward), or a
            friction model that does not fit the robot.
    """
    missing = [name for name, on in (
        ("law paper-B", law.law is not Law.PROP1),
        ("an adaptation guard", law.guard is not None and law.guard.kind != "none"),
        ("the composite adaptation", law.composite is not None),
        ("a disturbance feedforward", law.disturbance is not None)) if on]
    if missing:
        raise ConfigurationError(f"the generic law has no counterpart of {missing[0]} (the "
                                 f"oracle compares the laws the generic path has)")
    fm = law.friction
    if fm is not None and robot.friction_dofs().size != fm.coulomb.size:
        raise ConfigurationError(f"the dedicated friction model has {fm.coulomb.size} joints, "
                                 f"the generic robot {robot.friction_dofs().size} friction "
                                 f"dofs")
    return TaskSpaceLawND(m=2, P=np.array(law.P), N=np.array(law.N),
                          gamma=np.array(law.gamma_matrix), robust=law.robust,
                          feedforward=law.feedforward, effectiveness=law.effectiveness,
                          stuck=law.stuck, bound=law.bound, torque_bound=law.torque_bound,
                          friction_model=fm, boundary_layer=law.boundary_layer,
                          anti_windup=law.anti_windup)


@dataclass
class GenericOracle:
    """The dedicated law of a run (``inner``), evaluated by the run as usual, plus the generic
    path on the same engine state at every sample (module docstring).

    Args:
        inner: the dedicated law (its float kernels run the loop: the run is unchanged).
        view: the run's :class:`~clfadapt.robots.planar_pm.ManipulatorView`.
        robot: the generic robot (:func:`planar_robot`).
        reference: the run's :class:`~clfadapt.sim.references.Trajectory` (None: regulation).
        dt: the run's step [s] (the sample time of call n is n dt).
        every: evaluate the generic path at every this many samples.

    Attributes (one entry per evaluated sample):
        rows: dicts with ``t``, ``tau_d``, ``tau_g`` (k,), ``cdot_d``, ``cdot_g`` (2, 2),
        ``V_d``, ``V_g``, ``x`` (2,) the EE position [m], and the plants ``M_g``, ``J_g``,
        ``bias_g`` (generic) and ``M_d``, ``J_d``, ``bias_d`` (the view's).
    """

    inner: TaskSpaceLaw
    view: Any
    robot: MjcfRobot
    reference: Any = None
    dt: float = 1e-3
    every: int = 1
    rows: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.law = generic_law(self.inner, self.robot)
        self.feedforward = self.inner.feedforward
        self.data = mujoco.MjData(self.robot.model)
        self.target = np.array(self.view.target, dtype=float)
        self.fdofs = self.robot.friction_dofs()
        self._n = 0

    def __getattr__(self, name: str) -> Any:  # W, torque_bound, ... of the dedicated law
        return getattr(self.__dict__["inner"], name)

    def law_floats(self, x1x: float, x1y: float, x2x: float, x2y: float, M: Any, J: Any,
                   bias: Any, c11: float, c12: float, c21: float, c22: float) -> Any:
        out = self.inner.law_floats(x1x, x1y, x2x, x2y, M, J, bias, c11, c12, c21, c22)
        self._record(out, (x1x, x1y, x2x, x2y, 0.0, 0.0, 0.0, 0.0, M, J, bias,
                           c11, c12, c21, c22))
        return out

    def track_floats(self, x1x: float, x1y: float, x2x: float, x2y: float, vdx: float,
                     vdy: float, adx: float, ady: float, M: Any, J: Any, bias: Any,
                     c11: float, c12: float, c21: float, c22: float) -> Any:
        args = (x1x, x1y, x2x, x2y, vdx, vdy, adx, ady, M, J, bias, c11, c12, c21, c22)
        out = self.inner.track_floats(*args)
        self._record(out, args)
        return out

    def _record(self, out: Any, args: tuple[Any, ...]) -> None:
        n = self._n
        self._n += 1
        if n % self.every:
            return
        t = n * self.dt
        d, vd = self.data, self.view.data
        d.qpos[:] = vd.qpos
        d.qvel[:] = vd.qvel
        st = self.robot.state(d)
        if self.reference is None:
            xd, vdes, ades = self.target, np.zeros(2), np.zeros(2)
        else:
            rx, ry, rvx, rvy, rax, ray = self.reference.full(t)
            xd = self.target + np.array((rx, ry))
            vdes, ades = np.array((rvx, rvy)), np.array((rax, ray))
        c_hat = np.array(args[11:15]).reshape(2, 2)
        fr = (st.Jbar[self.fdofs], self.robot.fric[self.fdofs])
        og = self.law(st.x - xd, st.xd - vdes, vdes, ades, st.M, st.J, st.bias, c_hat,
                      friction=fr)
        self.rows.append({"t": t, "tau_d": np.array(out[0]), "tau_g": og.tau,
                          "cdot_d": np.array(out[1:5]).reshape(2, 2), "cdot_g": og.c_hat_dot,
                          "V_d": out[5], "V_g": og.V, "x": st.x.copy(),
                          "M_g": st.M, "J_g": st.J, "bias_g": st.bias,
                          "M_d": np.array(args[8]), "J_d": np.array(args[9]),
                          "bias_d": np.array(args[10])})
