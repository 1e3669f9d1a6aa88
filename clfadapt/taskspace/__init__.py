"""The example of eq. (30)-(31) in task space: the state every plant produces, the controller
with its float kernel, the friction model and the baseline controllers."""

from clfadapt.taskspace.controller import FloatKernel, TaskSpaceController, TaskSpaceOutput
from clfadapt.taskspace.friction import FrictionModel, FrictionParams
from clfadapt.taskspace.state import TaskSpaceState

__all__ = [
    "FloatKernel",
    "FrictionModel",
    "FrictionParams",
    "TaskSpaceController",
    "TaskSpaceOutput",
    "TaskSpaceState",
]
