"""A payload picked up at sim time T: a plant stage that changes the true model, not the
controller's (``--payload KG@T``).

The payload is a point mass rigidly attached to the end effector. The EE body of the
manipulator (and the point mass of the reduced plant) only translates, on its x and y
slides, so a rigidly attached point mass anywhere on it adds exactly ``KG`` to the body's
mass and nothing else: no rotational inertia enters a body that cannot rotate, and the
centre of mass of a translating body does not enter its dynamics. In task space
M_true = M_nominal + KG I2 from then on (tested in ``tests/test_payload.py``).

Realisation: :class:`Payload` wraps the plant stage (the hidden C and delta) and, at the first
step with t >= T, adds ``KG`` to ``model.body_mass`` of the EE body and calls ``mj_setConst``
(on a scratch MjData). That call is needed: MuJoCo reads ``body_mass`` at every step only for
bodies that are not "simple"; the EE body of both models is simple (``body_simple = 2``: slide
joints only), and its mass matrix entries are the constants ``dof_M0`` that ``mj_setConst``
computes (without it the mass change has no effect at all: measured, and pinned in the tests).
It also recomputes what the compiler derives from the masses (subtree masses, the constraint
regularisation's inverse weights), as if the model had been compiled with the payload. That
step's ``mj_step2`` still uses the mass matrix factored in its ``mj_step1``, so the engine
feels the payload from the next step on (t = T + dt, one step late). The velocity is kept:
the payload is picked up moving with the end effector (no impact). The controller must not see
it: with a payload the scenario gives the controller a
:class:`~clfadapt.sim.controller_model.NominalModel`, a copy of the model taken before the
payload is added.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco

from clfadapt.errors import ConfigurationError
from clfadapt.sim.stages import PlantStage
from clfadapt.taskspace.state import TaskSpaceState

__all__ = ["Payload", "parse_payload"]


def parse_payload(spec: str) -> tuple[float, float]:
    """``KG@T`` -> (mass [kg] >= 0, time [s] >= 0); ConfigurationError if malformed."""
    kg, at, t = str(spec).partition("@")
    try:
        mass, t_on = float(kg), float(t)
    except ValueError:
        raise ConfigurationError(f"malformed payload {spec!r}: expected KG@T, e.g. 0.2@5") from None
    if not at or not (math.isfinite(mass) and math.isfinite(t_on)):
        raise ConfigurationError(f"malformed payload {spec!r}: expected KG@T, e.g. 0.2@5")
    if mass < 0.0:
        raise ConfigurationError(f"payload mass must be >= 0 kg, got {mass:g}")
    if t_on < 0.0:
        raise ConfigurationError(f"payload time must be >= 0 s, got {t_on:g}")
    return mass, t_on


@dataclass(frozen=True)
class Payload(PlantStage):
    """Adds ``mass`` [kg] to body ``body`` of ``model`` from sim time ``t_on`` [s] on.

    Attributes:
        inner: the plant stage whose force it passes on (the hidden C and delta).
        model: the simulated MjModel (written once, at t_on).
        body: id of the end effector's body.
        mass: the payload [kg] >= 0.
        t_on: pick-up time [s].
    """

    inner: PlantStage
    model: Any
    body: int
    mass: float
    t_on: float

    def __post_init__(self) -> None:
        if not (self.mass >= 0.0 and self.t_on >= 0.0):
            raise ConfigurationError("payload mass and time must be >= 0")
        object.__setattr__(self, "_m0", float(self.model.body_mass[self.body]))

    def force(self, t: float, x1x: float, x1y: float, x2x: float, x2y: float,
              st: TaskSpaceState) -> tuple[float, float]:
        """Sets the body's mass for time t (and mj_setConst when it changes), then the inner
        force."""
        m0 = self._m0  # type: ignore[attr-defined]
        mass = m0 + self.mass if t >= self.t_on else m0
        if self.model.body_mass[self.body] != mass:
            self.model.body_mass[self.body] = mass
            mujoco.mj_setConst(self.model, mujoco.MjData(self.model))
        return self.inner.force(t, x1x, x1y, x2x, x2y, st)

    def hot(self) -> Callable[[float, float, float, float, float, TaskSpaceState],
                              tuple[float, float]]:
        """The inner stage's hot closure behind one comparison until the pick-up."""
        inner = self.inner.hot()
        model = self.model
        scratch = mujoco.MjData(model)  # for mj_setConst at the pick-up
        set_const = mujoco.mj_setConst
        masses, body = model.body_mass, self.body
        loaded = self._m0 + self.mass  # type: ignore[attr-defined]
        t_on = self.t_on
        pending = [True]

        def force(t: float, x1x: float, x1y: float, x2x: float, x2y: float,
                  st: TaskSpaceState) -> tuple[float, float]:
            if pending[0] and t >= t_on:
                masses[body] = loaded
                set_const(model, scratch)
                pending[0] = False
            return inner(t, x1x, x1y, x2x, x2y, st)

        return force
