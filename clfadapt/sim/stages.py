"""The stages of one closed-loop step, each with a default that costs nothing.

The path of the data through one step of :func:`clfadapt.sim.engine_loop.simulate_engine`::

    engine state (true x, M, J, bias)
      -> sensors      what the controller sees                   (default: the true state)
      -> estimator    a model-based filter of what it sees        (default: none)
      -> reference    x_d(t): the error the controller regulates  (default: a fixed target)
      -> controller   tau and Chat' (the theorem, in task space)
      -> actuators    what the motors deliver                    (default: the command)
      -> plant        the hidden truth: -C X2 + delta X2 on the EE, faults, payload
      -> mj_step2     the physics
      -> log          buffers, npz, .rrd

Every stage works on Python floats, because it runs every physics step of a 2-DOF task space,
where a numpy call costs more than the arithmetic. A stage that is ``None`` is skipped by one
``if``: the default pipeline is the paper's ideal world and runs at the speed of the bare
loop. The plant stage is never ``None``: the paper's hidden C and delta are its default.

To add a sensor model, an actuator fault or a reference, subclass the stage here (or in a new
module) and pass it in :class:`Stages`; the loop needs no edits.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from clfadapt.paper.deltas import DeltaProfile
from clfadapt.taskspace.state import TaskSpaceState

__all__ = ["Actuator", "ControllerModel", "HiddenForce", "PlantStage", "Reference", "Sensor",
           "Stages"]

State4 = tuple[float, float, float, float]


class Sensor(ABC):
    """Sensors stage: the (X1, X2) the controller sees, from the true one.

    ``M``, ``J`` and ``bias`` still come from the engine at the true configuration.
    """

    @abstractmethod
    def measure(self, t: float, x1x: float, x1y: float, x2x: float, x2y: float) -> State4:
        """Measured (X1 (2), X2 (2)) at sim time t [s] from the true ones [m], [m/s]."""


class Reference(ABC):
    """Reference stage: the desired EE position and velocity x_d(t); X1 = x - x_d.

    The view's target is the origin of the reference (a fixed target is the default).
    """

    @abstractmethod
    def at(self, t: float) -> State4:
        """(x_d (2), xdot_d (2)) relative to the view's target at sim time t [s]."""


class Actuator(ABC):
    """Actuators stage: what the motors deliver for the commanded torques."""

    @abstractmethod
    def deliver(self, t: float, tau: list[float]) -> list[float]:
        """Delivered torques (k,) [N m] for the commanded ``tau`` (k,) at sim time t [s]."""


class PlantStage(ABC):
    """Plant stage: the hidden task-space force on the end effector [N] for the coming step.

    It sees the true state; the controller never sees it.
    """

    @abstractmethod
    def force(self, t: float, x1x: float, x1y: float, x2x: float, x2y: float,
              st: TaskSpaceState) -> tuple[float, float]:
        """(f_x, f_y) [N] at sim time t [s] and the true state."""

    def hot(self) -> Callable[[float, float, float, float, float, TaskSpaceState],
                              tuple[float, float]]:
        """The function the loop calls every step: :meth:`force` unless a stage has a faster
        closure that gives the same numbers."""
        return self.force


@dataclass(frozen=True)
class HiddenForce(PlantStage):
    """The paper's hidden truth: f = -C X2 + diag(d(t, X)) X2 (eq. (31)).

    Attributes:
        C: the true C  # (2, 2) [N s/m]
        delta: the delta profile inside the box of eq. (17).
        nan_from: from this sim time [s] on the force is NaN (fault injection, to try the
            clean stop); inf = never.
    """

    C: np.ndarray
    delta: DeltaProfile
    nan_from: float = math.inf

    def __post_init__(self) -> None:
        (C11, C12), (C21, C22) = np.asarray(self.C, dtype=float).reshape(2, 2).tolist()
        object.__setattr__(self, "_k", (C11, C12, C21, C22))
        object.__setattr__(self, "_d_of_t", self.delta.time_only())

    def force(self, t: float, x1x: float, x1y: float, x2x: float, x2y: float,
              st: TaskSpaceState) -> tuple[float, float]:
        if t >= self.nan_from:
            return math.nan, math.nan
        d_of_t = self._d_of_t  # type: ignore[attr-defined]
        if d_of_t is not None:
            d1, d2 = d_of_t(t)
        else:
            x = np.array((x1x, x1y, x2x, x2y))
            d1, d2 = self.delta(t, x, np.linalg.inv(st.M)).tolist()
        C11, C12, C21, C22 = self._k  # type: ignore[attr-defined]
        return (-(C11 * x2x + C12 * x2y) + d1 * x2x, -(C21 * x2x + C22 * x2y) + d2 * x2y)

    def hot(self) -> Callable[[float, float, float, float, float, TaskSpaceState],
                              tuple[float, float]]:
        """A closure over C and d(t) (same arithmetic as :meth:`force`)."""
        d_of_t = self._d_of_t  # type: ignore[attr-defined]
        if d_of_t is None:
            return self.force
        C11, C12, C21, C22 = self._k  # type: ignore[attr-defined]
        nan_from = self.nan_from
        nan = math.nan
        const = self.delta.constant()
        if const is not None:  # no call for d at all
            d1, d2 = const

            def force_const(t: float, x1x: float, x1y: float, x2x: float, x2y: float,
                            st: TaskSpaceState) -> tuple[float, float]:
                if t >= nan_from:
                    return nan, nan
                return (-(C11 * x2x + C12 * x2y) + d1 * x2x,
                        -(C21 * x2x + C22 * x2y) + d2 * x2y)

            return force_const

        def force(t: float, x1x: float, x1y: float, x2x: float, x2y: float,
                  st: TaskSpaceState) -> tuple[float, float]:
            if t >= nan_from:
                return nan, nan
            d1, d2 = d_of_t(t)
            return (-(C11 * x2x + C12 * x2y) + d1 * x2x, -(C21 * x2x + C22 * x2y) + d2 * x2y)

        return force


class ControllerModel(ABC):
    """Where the controller reads M, J and bias: a model of the robot of its own.

    The default (``None``) is the plant's own MjData: the controller knows the plant exactly
    but for C and delta. A controller model (e.g. :class:`clfadapt.sim.controller_model.
    NominalModel`, a perturbed copy of the MJCF) is kept at the plant's joint positions and
    velocities; the loop keeps the true state for the log, the divergence check and the plant
    stage.
    """

    @abstractmethod
    def hot(self) -> Callable[[], TaskSpaceState]:
        """The function the loop calls every step, after ``mj_step1`` and the true
        ``state()``: syncs the model to the plant and returns its TaskSpaceState."""


@dataclass(frozen=True)
class Stages:
    """The pipeline of one step. ``None`` = the default that costs nothing."""

    plant: PlantStage
    sensor: Sensor | None = None
    reference: Reference | None = None
    actuator: Actuator | None = None
    model: ControllerModel | None = None  # the controller's M, J, bias (None: the plant's)
    estimator: Any = None  # between sensor and controller (clfadapt.sim.estimator_stage)
