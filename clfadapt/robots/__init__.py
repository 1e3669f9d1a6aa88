"""Robots: a generic MuJoCo task-space view (:mod:`.base`), one module per robot, and a
registry that maps a plant name to everything a run needs to know about it.

Adding a robot means one module (its names, view class, drawing hook and constants) plus one
:func:`register` call below; the loop, the recorder and the command line look robots up here
and need no edits (the pattern of mujoco_playground's per-robot folders).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from clfadapt.errors import ConfigurationError, ModelError
from clfadapt.robots.base import (
    DEFAULT_COND_MAX,
    MODELS_DIR,
    TaskSpaceView,
    cond_2col,
    load_model,
    require_names,
)
from clfadapt.robots.mjcf import ARM7_XML, MjcfRobot, from_mjcf
from clfadapt.robots.paper_plant import PAPER_PLANT_NAMES, PAPER_PLANT_XML, PaperPlantView
from clfadapt.robots.planar_pm import (
    PLANAR_PM_NAMES,
    PLANAR_PM_XML,
    ManipulatorView,
    planar_pm_ik,
)
from clfadapt.taskspace.friction import FrictionParams

__all__ = [
    "ARM7_XML",
    "DEFAULT_COND_MAX",
    "MODELS_DIR",
    "PAPER_PLANT_NAMES",
    "PAPER_PLANT_XML",
    "PLANAR_PM_NAMES",
    "PLANAR_PM_XML",
    "FrictionParams",
    "ManipulatorView",
    "MjcfRobot",
    "PaperPlantView",
    "RobotSpec",
    "TaskSpaceView",
    "cond_2col",
    "from_mjcf",
    "get",
    "load_model",
    "names",
    "planar_pm_ik",
    "register",
    "require_names",
    "unregister",
]


@dataclass(frozen=True)
class RobotSpec:
    """What a run needs to know about one engine plant.

    Attributes:
        name: the plant name on the command line (``--plant``).
        xml: the shipped MJCF scene.
        view: the :class:`TaskSpaceView` subclass that reads it.
        x0: default initial (X1, X2) relative to the target  # (4,) [m], [m/s]
        gamma: default adaptation gain Gamma (Chat' scales with length^2: 1e4 in metres is the
            paper's 1 in centimetres).
        paper_b_bound: default torque bound of the ``paper-B`` law [N m] (it needs one).
        position_unit: unit of X1 for plots and legends ("" = the paper's units).
        mechanism: the recorder draws the chains (the view has ``chain_points``).
        friction: the model has active-joint friction that the controller compensates.
        sweep_radius: default radius of random initial errors in sweeps [m].
    """

    name: str
    xml: Path
    view: type[TaskSpaceView]
    x0: tuple[float, float, float, float]
    gamma: float = 1.0
    paper_b_bound: float = 50.0
    position_unit: str = ""
    mechanism: bool = False
    friction: bool = False
    sweep_radius: float = 10.0
    description: str = ""
    extra: dict[str, object] = field(default_factory=dict)

    def default_x0(self) -> np.ndarray:
        """A fresh copy of the default initial state  # (4,)."""
        return np.array(self.x0, dtype=float)

    def make_view(self, model_path: str | Path | None = None) -> TaskSpaceView:
        """A fresh model, data and view (``model_path`` replaces the shipped MJCF)."""
        import mujoco

        path = model_path or self.xml
        model = load_model(path)
        if int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
            # mj_step1/mj_step2 integrate an RK4 model by Euler: it ran as Euler, silently
            raise ModelError(f"{path}: integrator RK4: the {self.name} loop steps the model "
                             "with mj_step1/mj_step2, which integrate it by Euler; set "
                             "integrator=\"Euler\" (or run it as your own arm, --ee, whose "
                             "loop steps RK4)")
        return self.view(model, mujoco.MjData(model))


_REGISTRY: dict[str, RobotSpec] = {}


def register(spec: RobotSpec) -> RobotSpec:
    """Add a robot; its name must be new."""
    if spec.name in _REGISTRY or spec.name == "ode":
        raise ConfigurationError(f"robot {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> RobotSpec:
    """Remove a robot (for tests and plug-ins that replace one); returns its spec."""
    try:
        return _REGISTRY.pop(name)
    except KeyError:
        raise ConfigurationError(f"unknown robot {name!r}") from None


def get(name: str) -> RobotSpec:
    """The registered robot ``name``; a one-line ConfigurationError if unknown."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigurationError(
            f"unknown robot {name!r} (choose from {', '.join(_REGISTRY)})"
        ) from None


def names() -> tuple[str, ...]:
    """The registered robots, in registration order."""
    return tuple(_REGISTRY)


register(RobotSpec(
    name="mujoco", xml=PAPER_PLANT_XML, view=PaperPlantView, x0=(5.0, -2.0, 0.0, 0.0),
    description="the paper's reduced plant: a 1 kg point mass, J^T tau through two tendons",
))
register(RobotSpec(
    name="manipulator", xml=PLANAR_PM_XML, view=ManipulatorView, x0=(0.05, -0.02, 0.0, 0.0),
    gamma=1e4, paper_b_bound=1.0, position_unit="m", mechanism=True, friction=True,
    sweep_radius=0.08,
    description="the three-chain RRR planar parallel manipulator (2 DOF, 3 motors, friction)",
))
