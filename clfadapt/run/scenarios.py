"""The paper's section-4 scenarios, assembled from names (shared by sims/, scripts/, tests/)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from clfadapt import robots
from clfadapt.control.saturation import TorqueBound
from clfadapt.errors import ConfigurationError
from clfadapt.io.result import SimulationResult
from clfadapt.paper.constants import PAPER_C, PAPER_N, PAPER_X0
from clfadapt.paper.deltas import AdversarialDelta, ConstantDelta, DeltaProfile, SinusoidDelta
from clfadapt.paper.ode_plant import PaperODEPlant
from clfadapt.run import fault_runs, imperfections
from clfadapt.sim.buffers import Sink, check_timing
from clfadapt.sim.ode_loop import simulate_ode
from clfadapt.sim.references import Trajectory, check_path, parse_reference
from clfadapt.sim.stages import HiddenForce, Stages
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.law import TaskSpaceLaw
from clfadapt.taskspace.state import TaskSpaceState

DEFAULT_PAPER_B_BOUND = 50.0  # torque bound for paper-B when none is given (paper's units)


def plants() -> tuple[str, ...]:
    """Every plant a scenario can run on: the exact ODE, then the registered robots."""
    return ("ode", *robots.names())


PLANTS = plants()  # at import time; robots registered later are found by plants()


def parse_case(name: str) -> np.ndarray:
    """The true C of case ``C1`` or ``C2``  # (2, 2)."""
    try:
        return PAPER_C[name].copy()
    except KeyError:
        raise ConfigurationError(
            f"unknown case {name!r} (choose from {', '.join(PAPER_C)})"
        ) from None


def parse_delta(spec: str, N: np.ndarray = PAPER_N) -> DeltaProfile:
    """``d1,d2`` (constant), ``adversarial`` or ``sin`` (time-varying at the full bounds)."""
    if spec == "adversarial":
        return AdversarialDelta(N)
    if spec == "sin":
        return SinusoidDelta(N.copy())
    parts = spec.split(",")
    try:
        d = np.array([float(p) for p in parts])
    except ValueError:
        raise ConfigurationError(
            f"malformed delta {spec!r}: expected 'd1,d2', 'adversarial' or 'sin'"
        ) from None
    if d.shape != (2,) or not np.all(np.isfinite(d)):
        raise ConfigurationError(f"malformed delta {spec!r}: expected two numbers 'd1,d2'")
    if np.any(np.abs(d) > N):
        raise ConfigurationError(
            f"delta {spec} is outside the bounds |d1| <= {N[0]}, |d2| <= {N[1]}"
        )
    return ConstantDelta(d)


MAX_STEPS = 2**53  # step indices and times stay exact in a float64 (and fit an int64)


def count_steps(duration: float, dt: float) -> int:
    """The run's number of steps (:func:`~clfadapt.sim.buffers.check_timing`);
    ConfigurationError beyond :data:`MAX_STEPS` (``--duration 1e308`` raised OverflowError,
    ``--duration 1e17`` overflowed numpy's integers)."""
    try:
        n = check_timing(duration, dt)
    except OverflowError:
        n = MAX_STEPS + 1
    if n > MAX_STEPS:
        raise ConfigurationError(f"--duration {duration:g} at --dt {dt:g} is "
                                 f"{duration / dt:.3g} steps, more than the {MAX_STEPS:.3g} "
                                 "a run can count")
    return n


@dataclass
class Scenario:
    """Everything that defines one run of the paper's example."""

    case: str = "C1"
    plant: str = "ode"
    law: str = "prop1"
    robust: str = "worst-case"
    delta: str | DeltaProfile = "0,0"  # a spec for parse_delta, or a profile object
    duration: float = 20.0  # [s]
    dt: float = 1e-3  # [s]
    gamma: float | None = None  # adaptation gain; None = default_gamma(plant)
    torque_bound: float | None = None  # [N m]
    x0: np.ndarray | None = None  # (4,); None = the paper's (5, -2, 0, 0)
    fault_nan_at: float | None = None  # [s] inject a NaN into the plant (tests recovery)
    friction: bool = True  # manipulator: keep the model's joint friction
    compensate: bool = True  # manipulator: nominal friction compensation in f(x)
    v_eps: float = 1e-2  # [rad/s] smooth-sign scale of the friction compensation
    C: np.ndarray | None = None  # (2, 2) true C overriding the case's (e.g. random plants)
    extra: dict[str, Any] = field(default_factory=dict)
    faults: tuple[Any, ...] = ()  # motor fault specs or MotorFaults (clfadapt.sim.faults)
    fault_mode: str = "none"  # none | known | detect (clfadapt.run.fault_runs)
    torque_limit: float | None = None  # [N m] per motor, enforced by the plant (ctrlrange)
    # x_d(t) to track: "point" (regulation), "circle:R,F", "lissajous:AX,AY,FX,FY",
    # "minjerk:DX,DY,T" (clfadapt.sim.references) or a Trajectory; x0 is then the error
    reference: str | Trajectory = "point"
    # sensing and model of a real robot (clfadapt.run.imperfections); defaults = ideal world
    noise: tuple[float, float] | None = None  # (P [m], V [m/s]) std on what the controller sees
    encoder: int | None = None  # counts per revolution on the active joints (manipulator)
    encoder_tau: float = 0.05  # [s] time constant of the encoder's velocity filter
    seed: int = 0  # seeds the noise and the model error
    adapt_guard: str = "none"  # none | projection | sigma | deadzone (clfadapt.taskspace.guard)
    chat_bound: float = 50.0  # assumed ||C||_F bound: the projection's ball, the detector's
    sigma: float = 0.05  # [1/s] sigma-modification
    deadzone: float | None = None  # dead zone on |X|; None = the rule from the noise level
    payload: tuple[float, float] | None = None  # (kg, pick-up time [s]), unknown to the controller
    model_error: float = 0.0  # [%] the controller's model: masses and inertias off by up to this
    boundary_layer: float | None = None  # [m] smooth friction robust term (against chatter)
    estimator: str = "none"  # none | kalman: a filter between sensor and controller
    # where the detector tests the estimator's residual (estimator kalman, fault_mode
    # detect): identify C by set membership instead of the ball |C|_F <= chat_bound
    # (clfadapt.taskspace.c_ident); no effect elsewhere
    detect_identify: bool = True
    # [kg] the detector's bound on a payload at the task point that the model lacks (the
    # robot's rated payload; clfadapt.taskspace.fault_detect, "A payload"); 0 = none
    detect_payload: float = 0.0
    # (amplitude [N m], frequency [Hz]) of the detector's probe: a square-wave internal
    # preload along the null space of the actuation map (clfadapt.taskspace.preload), so that
    # a dead or stuck motor shows at once; None = none (every number as without it)
    detect_probe: tuple[float, float] | None = None
    # with --encoder: the law uses the known quantization (clfadapt.taskspace.quantized): the
    # friction's sign only beyond the speed estimate's std, no cover in the target's count
    # cell (regulation); no effect without an encoder
    quantized_friction: bool = True
    rms_window: tuple[float, float] | None = None  # [s] of the RMS / max |X1| (None: 2nd half)
    # with a torque limit: Chat' = 0 while the command asks a motor beyond it
    # (clfadapt.taskspace.law, "Anti-windup"); no effect without a limit
    anti_windup: bool = True
    # with a reference and a torque limit: slow the path while the command is clipped and
    # catch up after (clfadapt.sim.governor); False = the path's own timing
    governor: bool = False
    # kappa of the composite adaptation (clfadapt.taskspace.law, "Composite adaptation"):
    # Chat' is driven by the estimator's prediction error too; needs estimator kalman;
    # "auto": kappa from the rate rule (law.COMPOSITE_RATE) and the reference's speed
    composite: float | str | None = None

    def adaptation_gain(self) -> float:
        """Gamma: the given one, else 1 (paper units) or 1e4 on the manipulator.

        Chat' = -2 Gamma M^-1 s X2^T scales with length^2. The manipulator runs the paper's
        (5, -2) in centimetres, but in metres, so Gamma = 1 in the paper's units is
        Gamma = 1e4 in SI units.
        """
        if self.gamma is not None:
            return float(self.gamma)
        spec = self.robot()
        return 1.0 if spec is None else spec.gamma

    def composite_kappa(self) -> float | None:
        """The composite adaptation's kappa: the given one, or for ``"auto"``
        :data:`~clfadapt.taskspace.law.COMPOSITE_RATE` / (Gamma v^2), v the reference's top
        speed over the run or :data:`~clfadapt.taskspace.law.COMPOSITE_HORIZON`, whichever is
        longer (:func:`~clfadapt.taskspace.law.composite_kappa`; a short run during a path's
        ramp-in gets the kappa of the whole path); None: off."""
        from clfadapt.taskspace.law import COMPOSITE_HORIZON, composite_kappa

        if self.composite is None or self.composite != "auto":
            return None if self.composite is None else float(self.composite)
        ref = self.reference_profile()
        v2 = 0.0
        if ref is not None:
            horizon = max(float(self.duration), COMPOSITE_HORIZON)
            t = np.arange(count_steps(horizon, self.dt) + 1) * self.dt
            v = ref.sample(t)[:, 2:4]
            v2 = float(np.max(v[:, 0] ** 2 + v[:, 1] ** 2))
        return composite_kappa(self.adaptation_gain(), v2)

    def robot(self) -> robots.RobotSpec | None:
        """The registered robot this scenario runs on; None for the exact ODE."""
        return None if self.plant == "ode" else robots.get(self.plant)

    def c_true(self) -> np.ndarray:
        """The true C of this case  # (2, 2), or the override ``C``."""
        if self.C is not None:
            return np.asarray(self.C, dtype=float)
        return parse_case(self.case)

    def delta_profile(self) -> DeltaProfile:
        return self.delta if isinstance(self.delta, DeltaProfile) else parse_delta(self.delta)

    def reference_profile(self) -> Trajectory | None:
        """The trajectory to track; None for ``point`` (regulation, today's runs)."""
        return parse_reference(self.reference)

    def check_reference(self, view: Any = None, model_path: str | None = None) -> None:
        """ConfigurationError unless the whole reference path stays in the workspace, away
        from singularities (:func:`~clfadapt.sim.references.check_path`), on ``view`` or on
        a fresh view of the plant (its shipped model, or ``model_path``)."""
        ref = self.reference_profile()
        if ref is None or self.plant == "ode":
            return
        check_path(ref, self.duration, self.dt,
                   prepare_view(self, model_path) if view is None else view)

    def validate(self) -> None:
        if self.C is None:
            parse_case(self.case)
        elif np.shape(self.C) != (2, 2) or not np.all(np.isfinite(self.C)):
            raise ConfigurationError(f"C must be a finite (2, 2) matrix, got {self.C!r}")
        self.delta_profile()
        if self.plant not in plants():
            raise ConfigurationError(
                f"unknown plant {self.plant!r} (choose from {', '.join(plants())})"
            )
        count_steps(self.duration, self.dt)
        if self.gamma is not None and not (np.isfinite(self.gamma) and self.gamma > 0):
            raise ConfigurationError(f"gamma must be positive and finite, got {self.gamma}")
        TorqueBound.parse(self.torque_bound)
        fault_runs.validate(self)
        self.reference_profile()
        imperfections.validate(self)
        pb = self.detect_payload
        if not (math.isfinite(pb) and pb >= 0.0):
            raise ConfigurationError(f"--detect-payload must be a non-negative mass [kg], "
                                     f"got {pb!r}")
        if pb > 0.0 and self.fault_mode != "detect":
            raise ConfigurationError("--detect-payload needs --fault-mode detect: it is the "
                                     "detector's assumption on what the model lacks")
        if self.detect_probe is not None:
            self._check_probe()
        if self.governor:
            self._check_governor()

    def _check_probe(self) -> None:
        """The probe's refusals (--detect-probe), each with its reason."""
        from clfadapt.taskspace.preload import parse_probe

        a, _ = parse_probe(self.detect_probe, self.dt)
        if self.fault_mode != "detect":
            raise ConfigurationError("--detect-probe needs --fault-mode detect: the probe is "
                                     "the detector's test signal")
        if self.plant != "manipulator":
            raise ConfigurationError("--detect-probe needs --plant manipulator: the probe "
                                     "lives in the null space of the actuation map, which "
                                     "needs more motors than task axes (3 for 2)")
        if self.torque_limit is not None and not a < self.torque_limit:
            raise ConfigurationError(f"--detect-probe: the amplitude {a:g} N m must be below "
                                     f"the torque limit {self.torque_limit:g} N m (the probe "
                                     "takes only the headroom the law leaves)")

    def _check_governor(self) -> None:
        """The governor's refusals: each for want of what it acts on or through."""
        if self.reference_profile() is None:
            raise ConfigurationError("--governor needs --reference: a fixed target has no "
                                     "speed to scale")
        if self.torque_limit is None:
            raise ConfigurationError("--governor needs --torque-limit: it slows the path "
                                     "while the command is clipped, and nothing clips "
                                     "without a limit")
        if self.plant == "ode":
            raise ConfigurationError("--governor needs an engine plant: it follows the "
                                     "sampled actuator stage's clipping, where the ODE "
                                     "integrates the continuous law")

    def controller(self, **kwargs: Any) -> TaskSpaceLaw:
        """The scenario's configuration of the one law (:mod:`clfadapt.taskspace.law`):
        the feedforward form for a reference, the ball of ``prop1-bounded``, the boundary
        layer, and the fault-aware supervisor for ``--fault-mode known|detect``. The adapt
        guard is set by the run once its sensor is known
        (:func:`clfadapt.run.imperfections.guard_controller`)."""
        bound = self.torque_bound
        if self.law == "paper-B" and bound is None:
            spec = self.robot()
            bound = DEFAULT_PAPER_B_BOUND if spec is None else spec.paper_b_bound
        if self.boundary_layer is not None:
            kwargs.setdefault("boundary_layer", self.boundary_layer)
        bounded = self.law == fault_runs.BOUNDED_LAW
        common = dict(gamma=self.adaptation_gain(), law="prop1" if bounded else self.law,
                      robust=self.robust, torque_bound=bound,
                      bound=self.torque_limit if bounded else None,
                      anti_windup=self.torque_limit if self.anti_windup else None,
                      composite=self.composite_kappa(),
                      feedforward=self.reference_profile() is not None, **kwargs)
        special = fault_runs.controller(self, common)
        return TaskSpaceLaw(**common) if special is None else special


@dataclass
class NaNFault:
    """Wraps an ODE plant so that its X' is NaN from ``t_fault`` [s] on (fault injection)."""

    plant: PaperODEPlant
    t_fault: float

    def state(self, x: np.ndarray) -> TaskSpaceState:
        return self.plant.state(x)

    def rhs(self, t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        xdot = self.plant.rhs(t, x, tau)
        return xdot * np.nan if t >= self.t_fault else xdot


def run_ode(
    sc: Scenario, sink: Sink | None = None, controller: Any = None, **kwargs: Any
) -> SimulationResult:
    """The paper's example on the exact ODE plant (eq. (31)).

    ``controller`` replaces the scenario's CLF controller (any callable
    (TaskSpaceState, (2, 2) estimate) -> TaskSpaceOutput); W is then computed only if it has a
    ``W(V, c_hat, c_true)`` method, else it is NaN.
    """
    sc.validate()
    C = sc.c_true()
    ref = sc.reference_profile()
    plant: PaperODEPlant | NaNFault = PaperODEPlant(C=C, delta=sc.delta_profile(),
                                                    reference=ref)
    if sc.fault_nan_at is not None:
        plant = NaNFault(plant, sc.fault_nan_at)
    if sc.torque_limit is not None:
        plant = fault_runs.TorqueLimitedODE(plant, sc.torque_limit)
    ctrl = sc.controller() if controller is None else controller
    if controller is None:
        ctrl = imperfections.guard_controller(sc, ctrl)  # the ODE's RK4: no Euler projection
    x0 = PAPER_X0 if sc.x0 is None else np.asarray(sc.x0, dtype=float)
    meta = {"case": sc.case, "plant": "ode", "law": sc.law, "robust": sc.robust,
            "delta": str(sc.delta),
            "torque_bound": getattr(ctrl, "torque_bound", None),
            "gamma": sc.adaptation_gain()}
    if sc.faults:  # the figures of the run follow the first fault (clfadapt.io.metrics)
        meta["faults"] = [f.spec() for f in fault_runs._faults(sc)]
    if sc.rms_window is not None:
        meta["rms_window"] = tuple(float(v) for v in sc.rms_window)
    if sc.adapt_guard != "none" and controller is None:
        meta["adapt_guard"] = ctrl.guard.describe()
    if ref is not None:
        meta["reference"] = ref.spec
        kwargs["reference"] = ref
    if "W_fn" not in kwargs:
        kwargs["W_fn"] = W_function(ctrl, C)
    res = simulate_ode(plant, ctrl, x0, C, duration=sc.duration, dt=sc.dt, sink=sink,
                       meta=meta, **kwargs)
    fault_runs.annotate(res, sc, None, ctrl)
    return res


def W_function(ctrl: Any, C: np.ndarray) -> Callable[[float, np.ndarray], float]:
    """(V, c_hat) -> W for controllers that have a W, else NaN (a
    :class:`~clfadapt.sim.compiled.ControllerW`: the compiled step computes it itself)."""
    from clfadapt.sim.compiled import ControllerW, NoW

    if hasattr(ctrl, "W"):
        return ControllerW(ctrl, C)
    return NoW()


def run(sc: Scenario, sink: Sink | None = None, controller: Any = None,
        **kwargs: Any) -> SimulationResult:
    """Run a scenario on its plant: the exact ODE or a registered robot."""
    sc.validate()
    if sc.plant == "ode":
        return run_ode(sc, sink=sink, controller=controller, **kwargs)
    return run_engine(sc, sink=sink, controller=controller, **kwargs)


def default_x0(plant: str) -> np.ndarray:
    """The paper's (5, -2, 0, 0), in the plant's units (centimetres on the manipulator)."""
    return PAPER_X0.copy() if plant == "ode" else robots.get(plant).default_x0()


def make_view(plant: str, model_path: str | None = None, model: Any = None) -> Any:
    """A fresh model, data and task-space view for a registered robot; ``model``: a parsed
    ``mujoco.MjModel`` of it (``make_view(plant).model``, left untouched) whose copy is the
    fresh model, instead of parsing the MJCF again (a sweep's 20 ms per case)."""
    if plant == "ode":
        raise ConfigurationError("plant 'ode' has no engine model")
    if model is not None:
        import copy

        import mujoco

        fresh = copy.copy(model)  # MjModel's copy is deep (mj_copyModel)
        return robots.get(plant).view(fresh, mujoco.MjData(fresh))
    return robots.get(plant).make_view(model_path)


def friction_model(sc: Scenario, view: Any) -> FrictionModel | None:
    """The nominal friction the controller compensates on ``view``: the model's own Coulomb
    and viscous coefficients (None when it has none, or with ``compensate`` off)."""
    if not sc.compensate:
        return None
    return FrictionModel.from_params(view.friction_params(), sc.v_eps)


def prepare_view(sc: Scenario, model_path: str | None = None, model: Any = None) -> Any:
    """The scenario's view: the robot's model (or ``model_path``; or a copy of ``model``, a
    parsed model of it: :func:`make_view`), friction off if asked."""
    view = make_view(sc.plant, model_path, model)
    if not sc.friction:
        view.remove_friction()
    if sc.torque_limit is not None:
        fault_runs.set_torque_limit(view, sc.torque_limit)
    return view


def _nan_from(t: float | None) -> float:
    return np.inf if t is None else float(t)


def run_engine(
    sc: Scenario, sink: Sink | None = None, controller: Any = None,
    model_path: str | None = None, view: Any = None, **kwargs: Any,
) -> SimulationResult:
    """The paper's example on a MuJoCo plant: the reduced plant or the manipulator."""
    from clfadapt.sim.engine_loop import simulate_engine

    sc.validate()
    C = sc.c_true()
    view = prepare_view(sc, model_path) if view is None else view
    ctrl = sc.controller(friction=friction_model(sc, view)) if controller is None else controller
    x0 = default_x0(sc.plant) if sc.x0 is None else np.asarray(sc.x0, dtype=float)
    meta = {"case": sc.case, "plant": sc.plant, "law": sc.law, "robust": sc.robust,
            "delta": str(sc.delta), "torque_bound": getattr(ctrl, "torque_bound", None),
            "gamma": sc.adaptation_gain(), "friction": sc.friction,
            "compensate": sc.compensate}
    if sc.faults:  # the figures of the run follow the first fault (clfadapt.io.metrics)
        meta["faults"] = [f.spec() for f in fault_runs._faults(sc)]
    if sc.rms_window is not None:
        meta["rms_window"] = tuple(float(v) for v in sc.rms_window)
    if sc.composite is not None:
        how = " (rate rule, law.COMPOSITE_RATE)" if sc.composite == "auto" else ""
        meta["adaptation"] = (f"composite, kappa {sc.composite_kappa():.3g}{how}: Chat' = "
                              "-Gamma (w + kappa M d^) xdot^T (the estimator's prediction "
                              "error)")
    motors = fault_runs.motor_stage(sc, view.k, kwargs.get("log_every", 1))
    if imperfections.active(sc) and "stages" not in kwargs:
        sensor, stages, more = imperfections.engine_stages(
            sc, view, HiddenForce(C, sc.delta_profile(), _nan_from(sc.fault_nan_at)))
        if stages is not None:
            kwargs["stages"] = stages if motors is None else replace(stages, actuator=motors)
        if stages is not None and stages.estimator is not None:
            imperfections.attach_estimator(ctrl, stages.estimator, controller is None,
                                           identify=sc.detect_identify)
        if controller is None and sc.quantized_friction:
            imperfections.attach_quantization(
                sc, ctrl, sensor, sensor if stages is None or stages.estimator is None
                else stages.estimator, meta)
        if controller is None:
            ctrl = imperfections.guard_controller(
                sc, ctrl, sensor if stages is None or stages.estimator is None
                else stages.estimator, sc.dt)
        meta.update(more, adapt_guard=getattr(getattr(ctrl, "guard", None), "describe",
                                               lambda: "none")())
    if "W_fn" not in kwargs:
        kwargs["W_fn"] = W_function(ctrl, C)
    if motors is not None and "stages" not in kwargs:
        nan_from = np.inf if sc.fault_nan_at is None else float(sc.fault_nan_at)
        kwargs["stages"] = Stages(plant=HiddenForce(C, sc.delta_profile(), nan_from),
                                  actuator=motors)
    ref = sc.reference_profile()
    if ref is not None and sc.governor and motors is not None:
        from clfadapt.sim.governor import TimeScaled

        ref = TimeScaled(ref, motors.last_over, sc.dt)
    if ref is not None:
        _track(sc, view, ctrl, ref, C, meta, kwargs)
    res = simulate_engine(view, ctrl, C, sc.delta_profile(), x0, duration=sc.duration,
                          dt=sc.dt, sink=sink, fault_nan_at=sc.fault_nan_at, meta=meta,
                          **kwargs)
    fault_runs.annotate(res, sc, motors, ctrl)
    if ref is not None and hasattr(ref, "summary"):  # the governor: its rows and events
        res.meta["governor"] = ref.summary()
        res.meta["fault_events"] = sorted([*res.meta.get("fault_events", []), *ref.events],
                                          key=lambda e: e[0])
    return res


def _track(sc: Scenario, view: Any, ctrl: Any, ref: Trajectory, C: np.ndarray,
           meta: dict[str, Any], kwargs: dict[str, Any]) -> None:
    """A tracking run on an engine plant: the path checked against the workspace, the
    trajectory as the reference stage, and the controller bound to the engine when it asks
    (``bind_engine(view)``: the peers that need the task-space Coriolis matrix)."""
    check_path(ref, sc.duration, sc.dt, view)
    stages = kwargs.get("stages")
    if stages is None:
        nan_from = np.inf if sc.fault_nan_at is None else float(sc.fault_nan_at)
        stages = Stages(plant=HiddenForce(C, sc.delta_profile(), nan_from))
    if stages.reference is None:
        kwargs["stages"] = replace(stages, reference=ref)
    bind = getattr(ctrl, "bind_engine", None)
    if bind is not None:
        bind(view)
    meta["reference"] = ref.spec
