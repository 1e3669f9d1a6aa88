"""clfadapt: control-Lyapunov-function direct robust adaptive control.

Implements Theorem 1 and Propositions 1-2 of "Nonlinear Direct Robust Adaptive Control Using
Control Lyapunov Method", with the paper's section-4 example on an exact ODE plant and on
MuJoCo models of a redundantly actuated planar parallel manipulator.
"""

from clfadapt.clf import CLF, FunctionCLF, LieDerivatives, QuadraticCLF, lie_derivatives
from clfadapt.controller import CLFAdaptiveController, ControlOutput, Law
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
from clfadapt.feedback import sontag_feedback, sontag_gain
from clfadapt.plant import TaskSpaceState
from clfadapt.result import Metrics, SimulationResult
from clfadapt.robust import RobustTerm
from clfadapt.synthesis import CLFCheck, check_clf_conditions, lyapunov_solve, synthesize_prop2
from clfadapt.system import DeltaSet, UncertainSystem
from clfadapt.taskspace import FrictionModel, TaskSpaceController, TaskSpaceOutput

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
