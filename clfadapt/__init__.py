"""clfadapt: control-Lyapunov-function direct robust adaptive control.

Implements Theorem 1 and Propositions 1-2 of "Nonlinear Direct Robust Adaptive Control Using
Control Lyapunov Method", with the paper's section-4 example on an exact ODE plant and on
MuJoCo models of a redundantly actuated planar parallel manipulator.
"""

from clfadapt.control.clf import CLF, FunctionCLF, LieDerivatives, QuadraticCLF, lie_derivatives
from clfadapt.control.controller import CLFAdaptiveController, ControlOutput, Law
from clfadapt.control.feedback import sontag_feedback, sontag_gain
from clfadapt.control.robust import RobustTerm
from clfadapt.control.synthesis import (
    CLFCheck,
    check_clf_conditions,
    lyapunov_solve,
    synthesize_prop2,
)
from clfadapt.control.system import DeltaSet, UncertainSystem
from clfadapt.errors import (
    ClfadaptError,
    ConfigurationError,
    DivergenceError,
    ModelError,
    NotPositiveDefiniteError,
    ShapeError,
    SingularConfigurationError,
    SynthesisError,
)
from clfadapt.io.result import Metrics, SimulationResult
from clfadapt.taskspace.controller import TaskSpaceController, TaskSpaceOutput
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState

__all__ = [
    "CLF",
    "CLFAdaptiveController",
    "CLFCheck",
    "ClfadaptError",
    "ConfigurationError",
    "ControlOutput",
    "DeltaSet",
    "DivergenceError",
    "FrictionModel",
    "FunctionCLF",
    "Law",
    "LieDerivatives",
    "Metrics",
    "ModelError",
    "NotPositiveDefiniteError",
    "QuadraticCLF",
    "RobustTerm",
    "ShapeError",
    "SimulationResult",
    "SingularConfigurationError",
    "SynthesisError",
    "TaskSpaceController",
    "TaskSpaceOutput",
    "TaskSpaceState",
    "UncertainSystem",
    "check_clf_conditions",
    "lie_derivatives",
    "lyapunov_solve",
    "sontag_feedback",
    "sontag_gain",
    "synthesize_prop2",
]
