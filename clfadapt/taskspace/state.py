"""The read-only view of a task-space plant that every controller consumes.

The controller never imports MuJoCo: the exact ODE plant and the engine views both produce a
:class:`TaskSpaceState`, so every controller runs on every plant.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class TaskSpaceState(NamedTuple):
    """Task-space quantities at one instant (the paper's eq. (30)-(31)).

    The plant is ``M(q) xdd = J^T tau - bias - C xd + delta xd - J^T f_fric``, where only
    ``M``, ``J`` and ``bias`` are known to the controller.
    """

    x1: np.ndarray  # (2,) position error X1 = q - q_d [m]
    x2: np.ndarray  # (2,) velocity X2 = qdot [m/s]
    M: np.ndarray  # (2, 2) task-space mass matrix [kg], symmetric positive definite
    J: np.ndarray  # (k, 2) active-joint Jacobian, qdot_active = J qdot [rad/m]
    bias: np.ndarray  # (2,) known task-space bias force (Coriolis, gravity) [N]
