"""The controller's own model of the robot: M, J and bias from a nominal copy of the MJCF.

By default the controller reads M(q), J(q) and the bias from the very MjData that is
simulated, so it knows the plant exactly but for C and delta. :class:`NominalModel` is a
second MjModel/MjData of the same robot (``--model-error P``: its link masses and inertias
off by up to P percent; ``--payload``: it lacks the payload). Every step it is put at the
plant's joint positions and velocities and the engine's position and velocity stages run on
it (``mj_step1``: kinematics, the constraint Jacobian, the mass matrix, the bias); the
controller gets its TaskSpaceState. The simulated plant stays the true model.

How "unknown to the controller" is realised: the controller never reads the plant's MjModel;
what it knows of the robot is the nominal model, and what it knows of the motion is the
plant's qpos and qvel (or what a sensor stage makes of them).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.sim.stages import ControllerModel
from clfadapt.taskspace.state import TaskSpaceState

__all__ = ["NominalModel", "perturb_inertia"]


def perturb_inertia(model: mujoco.MjModel, percent: float, seed: int) -> np.ndarray:
    """Scale every body's mass and inertia by factors drawn uniformly in [1 - p, 1 + p].

    p = percent / 100 in [0, 1). Per body two independent factors, one for ``body_mass`` and
    one for all three principal moments of ``body_inertia`` (scaling them alike keeps the
    triangle inequalities of a physical inertia). The world body is left alone; the joints'
    armature (rotor inertia), friction, the geometry and the centres of mass are exact.
    Drawn from ``numpy.random.default_rng([seed, 1])`` (a stream apart from the noise's).
    Ends with ``mj_setConst`` (on a scratch MjData): MuJoCo rebuilds M from ``body_mass`` and
    ``body_inertia`` at every step only for bodies that are not "simple"; the EE body (slides
    only, ``body_simple = 2``) keeps its mass in the constant ``dof_M0``, which only
    ``mj_setConst`` updates (see :mod:`clfadapt.sim.payload`).

    Returns:
        (nbody - 1, 2) the factors (mass, inertia) per body, in body order.
    """
    p = float(percent) / 100.0
    if not (math.isfinite(p) and 0.0 <= p < 1.0):
        raise ConfigurationError(f"model error must be in [0, 100) percent, got {percent}")
    rng = np.random.default_rng([int(seed), 1])
    f = rng.uniform(1.0 - p, 1.0 + p, size=(model.nbody - 1, 2))
    model.body_mass[1:] *= f[:, 0]
    model.body_inertia[1:] *= f[:, 1:2]
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return f


class NominalModel(ControllerModel):
    """A view of a nominal model, kept at the plant's joint positions and velocities.

    Args:
        plant: the simulated robot's view (its ``data`` is read, never written).
        nominal: a view of the same robot on its own MjModel and MjData (same structure:
            same nq, nv, joints and constraints), with the plant's target.

    Cost per step (measured in ``scripts/bench_speed.py``'s terms, README): two copies of
    8 numbers, one ``mj_step1`` and one ``state()`` on the nominal model.
    """

    def __init__(self, plant: Any, nominal: Any) -> None:
        pm, nm = plant.model, nominal.model
        if (pm.nq, pm.nv, pm.njnt, pm.neq, pm.nu) != (nm.nq, nm.nv, nm.njnt, nm.neq, nm.nu):
            raise ConfigurationError("the nominal model must have the plant's structure")
        nominal.target = plant.target
        self.plant, self.nominal = plant, nominal

    @classmethod
    def copy_of(cls, plant: Any, percent: float = 0.0, seed: int = 0) -> NominalModel:
        """A nominal copy of the plant's model (``mujoco.MjModel`` copy, taken now: before a
        payload is added), masses and inertias perturbed by up to ``percent`` [%]."""
        import copy

        model = copy.copy(plant.model)  # MjModel's copy is deep
        if percent:
            perturb_inertia(model, percent, seed)
        nominal = type(plant)(model, mujoco.MjData(model), cond_max=plant.cond_max)
        return cls(plant, nominal)

    def hot(self) -> Callable[[], TaskSpaceState]:
        pd = self.plant.data
        nm, nd = self.nominal.model, self.nominal.data
        pq, pv, nq, nv = pd.qpos, pd.qvel, nd.qpos, nd.qvel
        step1, state = mujoco.mj_step1, self.nominal.state

        def sync() -> TaskSpaceState:
            nq[:] = pq
            nv[:] = pv
            step1(nm, nd)
            return state()

        return sync
