"""The sensing and model side of a real robot, for a :class:`~clfadapt.run.scenarios.Scenario`:
parse the specs, check them, and assemble the stages and the controller wrapper they need.

What each scenario field turns into (all off by default: the paper's ideal world, bit for bit):

=====================  ===============================================================
``noise=(P, V)``       :class:`~clfadapt.sim.sensors.GaussianNoise` sensor, seeded by ``seed``
``encoder=CPR``        :class:`~clfadapt.sim.sensors.EncoderSensor` (manipulator only)
``adapt_guard``        :class:`~clfadapt.taskspace.guard.GuardedController` around the law
``payload=(KG, T)``    :class:`~clfadapt.sim.payload.Payload` plant stage, and a nominal
                       controller model taken before it (the controller does not see it)
``model_error=P``      :class:`~clfadapt.sim.controller_model.NominalModel`, masses and
                       inertias off by up to P % (seeded by ``seed``)
``boundary_layer``     the smooth friction robust term (:mod:`clfadapt.taskspace.boundary_layer`)
=====================  ===============================================================

Noise, encoders, payload and model error need an engine plant (``mujoco`` or
``manipulator``); the guards and the boundary layer work on every plant.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from clfadapt.errors import ConfigurationError

__all__ = ["active", "engine_stages", "guard_controller", "parse_encoder", "parse_noise",
           "validate"]

FLOAT_MIN = sys.float_info.min  # the smallest normal float
ENCODER_CPR_MAX = 2**53  # counts per revolution: a float64 holds every count up to there


def parse_noise(text: str) -> tuple[float, float]:
    """``P,V`` -> (P [m], V [m/s]), both finite and >= 0."""
    parts = str(text).split(",")
    try:
        p, v = (float(s) for s in parts)
    except ValueError:
        raise ConfigurationError(
            f"malformed --noise {text!r}: expected 'P,V' (std on X1 [m], on X2 [m/s])") from None
    return check_noise((p, v))


def check_noise(noise: Any) -> tuple[float, float]:
    try:
        p, v = (float(s) for s in noise)
    except (TypeError, ValueError):
        raise ConfigurationError(f"noise must be two stds (P, V), got {noise!r}") from None
    if not (math.isfinite(p) and math.isfinite(v)):
        raise ConfigurationError(f"noise stds must be finite, got {p:g},{v:g}")
    if p < 0.0 or v < 0.0:
        raise ConfigurationError(f"noise stds must be >= 0, got {p:g},{v:g}")
    return p, v


def parse_encoder(text: str) -> tuple[int, float | None]:
    """``CPR`` or ``CPR,TAU`` -> (counts per revolution >= 4, velocity filter [s] or None)."""
    parts = str(text).split(",")
    try:
        if len(parts) > 2:
            raise ValueError
        cpr = int(parts[0])  # (a float round trip called 2**63 - 1 "malformed")
        tau = float(parts[1]) if len(parts) == 2 else None
    except ValueError:
        raise ConfigurationError(
            f"malformed --encoder {text!r}: expected CPR (an integer) or CPR,TAU [s]") from None
    if cpr < 4:
        raise ConfigurationError(f"encoder counts per revolution must be >= 4, got {cpr}")
    if cpr > ENCODER_CPR_MAX:
        raise ConfigurationError(f"encoder counts per revolution must be at most 2**53 = "
                                 f"{ENCODER_CPR_MAX} (a float64 counts exactly up to there), "
                                 f"got {cpr}")
    if tau is not None and not (math.isfinite(tau) and tau >= 0.0):
        raise ConfigurationError(f"encoder velocity filter TAU must be >= 0 s, got {tau:g}")
    return cpr, tau


ESTIMATORS = ("none", "kalman")


def active(sc: Any) -> bool:
    """Whether the scenario asks for any of this module's imperfections or remedies."""
    return (sc.noise is not None or sc.encoder is not None or sc.adapt_guard != "none"
            or sc.payload is not None or bool(sc.model_error) or sc.boundary_layer is not None
            or getattr(sc, "estimator", "none") != "none")


def validate(sc: Any) -> None:
    """ConfigurationError (one line) for a bad or inapplicable spec."""
    from clfadapt.sim.payload import parse_payload
    from clfadapt.taskspace.guard import GUARDS

    if sc.noise is not None:
        check_noise(sc.noise)
    if sc.encoder is not None and (type(sc.encoder) is not int or sc.encoder < 4):
        raise ConfigurationError(f"encoder counts per revolution must be an integer >= 4, "
                                 f"got {sc.encoder!r}")
    if not (math.isfinite(sc.encoder_tau) and sc.encoder_tau >= 0.0):
        raise ConfigurationError(f"encoder velocity filter must be >= 0 s, got {sc.encoder_tau}")
    if sc.noise is not None and sc.encoder is not None:
        raise ConfigurationError("--noise and --encoder are two sensor models: give one")
    if sc.adapt_guard not in GUARDS:
        raise ConfigurationError(
            f"unknown --adapt-guard {sc.adapt_guard!r} (choose from {', '.join(GUARDS)})")
    for name in ("chat_bound", "sigma"):
        v = getattr(sc, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigurationError(f"--{name.replace('_', '-')} must be positive, got {v:g}")
    if isinstance(sc.seed, bool) or not hasattr(sc.seed, "__index__") or sc.seed < 0:
        raise ConfigurationError(f"--seed must be an integer >= 0, got {sc.seed!r}")
    if sc.adapt_guard == "projection" and not (  # <Chat, Gamma Chat> at the ball: > 0
            sc.chat_bound * sc.chat_bound * min(1.0, sc.adaptation_gain()) >= FLOAT_MIN):
        raise ConfigurationError(f"--chat-bound {sc.chat_bound:g} is too small for the "
                                 "projection: ||Chat||_F^2 Gamma underflows a float")
    if sc.deadzone is not None and not (math.isfinite(sc.deadzone) and sc.deadzone > 0.0):
        raise ConfigurationError(f"--deadzone must be positive, got {sc.deadzone:g}")
    if (sc.adapt_guard == "deadzone" and sc.deadzone is None and sc.noise is None
            and sc.encoder is None):
        raise ConfigurationError("--adapt-guard deadzone sets its threshold from the noise "
                                 "level: give --noise, --encoder or --deadzone D")
    if sc.payload is not None:
        kg, t = sc.payload
        parse_payload(f"{kg!r}@{t!r}")
    p = float(sc.model_error)
    if not (math.isfinite(p) and 0.0 <= p < 100.0):
        raise ConfigurationError(f"--model-error must be in [0, 100) percent, got {p:g}")
    if sc.boundary_layer is not None and not (math.isfinite(sc.boundary_layer)
                                              and sc.boundary_layer > 0.0):
        raise ConfigurationError(f"--boundary-layer must be positive [m], got "
                                 f"{sc.boundary_layer:g}")
    est = getattr(sc, "estimator", "none")
    if est not in ESTIMATORS:
        raise ConfigurationError(
            f"unknown --estimator {est!r} (choose from {', '.join(ESTIMATORS)})")
    if est != "none" and sc.noise is None and sc.encoder is None and sc.plant != "ode":
        raise ConfigurationError("--estimator filters a sensor: give --noise or --encoder (with "
                                 "exact measurements the filter's gain is the identity)")
    if est != "none" and sc.noise is not None and min(sc.noise) <= 0.0:
        raise ConfigurationError("--estimator kalman needs both noise stds > 0 (a zero std makes "
                                 "that measurement exact: its covariance is singular)")
    kappa = getattr(sc, "composite", None)
    if kappa is not None:
        if kappa != "auto" and not (isinstance(kappa, (int, float))
                                    and not isinstance(kappa, bool)
                                    and math.isfinite(kappa) and kappa > 0.0):
            raise ConfigurationError(f"--composite KAPPA must be positive, got {kappa!r}")
        if est != "kalman":
            raise ConfigurationError("--composite needs --estimator kalman: its prediction "
                                     "error is the estimator's residual M d^")
        sc.composite_kappa()  # "auto" needs a moving reference
    win = getattr(sc, "rms_window", None)
    if win is not None:
        t0, t1 = (float(v) for v in win)
        if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
            raise ConfigurationError(f"--rms-window T0,T1 needs 0 <= T0 < T1, got {t0:g},{t1:g}")
        if t0 >= sc.duration:
            raise ConfigurationError(f"--rms-window starts at {t0:g} s, after the run's end "
                                     f"({sc.duration:g} s): it would hold no sample")
        k0 = math.ceil(t0 / sc.dt - 1e-9)  # the first sample k dt >= T0 (0.0001,0.0002: nan)
        if k0 * sc.dt > min(t1, sc.duration) + 1e-9 * sc.dt:
            raise ConfigurationError(f"--rms-window {t0:g},{t1:g} holds no sample of the run "
                                     f"(one every dt = {sc.dt:g} s): its RMS would be nan")
    if sc.plant == "ode":
        for flag, on in (("--noise", sc.noise is not None), ("--encoder", sc.encoder is not None),
                         ("--estimator", est != "none"),
                         ("--payload", sc.payload is not None),
                         ("--model-error", bool(sc.model_error))):
            if on:
                raise ConfigurationError(f"{flag} needs an engine plant (mujoco, manipulator), "
                                         "not ode")
    elif sc.encoder is not None and sc.plant != "manipulator":
        raise ConfigurationError("--encoder needs revolute active joints: plant manipulator")


def guard_controller(sc: Any, ctrl: Any, sensor: Any = None, dt: float | None = None) -> Any:
    """``ctrl`` with the scenario's adapt guard on its Chat' (``ctrl`` itself for ``none``).

    The one law takes the guard as a stage of its kernel (:meth:`TaskSpaceLaw.set_guard`), so
    it acts in every configuration (tracking, faults, bounds); any other controller with a
    float kernel is wrapped (:class:`~clfadapt.taskspace.guard.GuardedController`). The runs
    guard the scenario's own CLF law only: sims/paper.py refuses a guard with ``--peer``."""
    from clfadapt.taskspace.guard import AdaptGuard, GuardedController, deadzone_threshold
    from clfadapt.taskspace.law import TaskSpaceLaw

    if sc.adapt_guard == "none":
        return ctrl
    d0 = sc.deadzone
    if sc.adapt_guard == "deadzone" and d0 is None:
        d0 = deadzone_threshold(*sensor.noise_level())
    guard = AdaptGuard(sc.adapt_guard, gamma=ctrl.gamma_matrix, bound=sc.chat_bound,
                       sigma=sc.sigma, deadzone=0.0 if d0 is None else d0, dt=dt)
    if isinstance(ctrl, TaskSpaceLaw):
        ctrl.set_guard(guard)
        return ctrl
    return GuardedController(ctrl, guard)


def sensor_for(sc: Any, view: Any) -> Any:
    """The scenario's sensor stage on ``view`` (None: the controller sees the true state)."""
    from clfadapt.sim.sensors import EncoderSensor, GaussianNoise

    if sc.noise is not None:
        return GaussianNoise(*check_noise(sc.noise), seed=sc.seed)
    if sc.encoder is not None:
        return EncoderSensor(view, sc.encoder, tau=sc.encoder_tau, dt=sc.dt)
    return None


def engine_stages(sc: Any, view: Any, plant_stage: Any) -> tuple[Any, Any, dict[str, Any]]:
    """(sensor, Stages or None, meta) for an engine run of ``sc`` on ``view``.

    ``plant_stage`` is the default hidden force (C, delta). None for Stages when nothing
    changes the default pipeline (the loop then builds its own, as today).
    """
    from clfadapt.sim.controller_model import NominalModel
    from clfadapt.sim.payload import Payload
    from clfadapt.sim.stages import Stages

    meta: dict[str, Any] = {}
    if sc.boundary_layer is not None:
        meta["boundary_layer"] = float(sc.boundary_layer)
    sensor = sensor_for(sc, view)
    model = None
    if sc.payload is not None or sc.model_error:
        model = NominalModel.copy_of(view, sc.model_error, sc.seed)  # before the payload
        if sc.model_error:
            meta["model_error"] = float(sc.model_error)
    plant = plant_stage
    if sc.payload is not None:
        kg, t_on = sc.payload
        body = int(view.model.dof_bodyid[view.ee_dofs[0]])
        plant = Payload(plant_stage, view.model, body, float(kg), float(t_on))
        meta["payload"] = f"{kg:g} kg at {t_on:g} s"
    if sensor is not None:
        meta["sensor"] = (f"noise P={sc.noise[0]:g} m, V={sc.noise[1]:g} m/s, seed {sc.seed}"
                          if sc.noise is not None else
                          f"encoders {sc.encoder} CPR, velocity filter {sc.encoder_tau:g} s")
        meta["noise_level"] = sensor.noise_level()
    estimator = None
    if getattr(sc, "estimator", "none") == "kalman":
        from clfadapt.sim.estimator_stage import make_estimator
        from clfadapt.sim.sensors import GaussianNoise

        estimator = make_estimator(sc.dt, sensor.noise_level(),
                                   isinstance(sensor, GaussianNoise), sc.torque_limit,
                                   detect=getattr(sc, "fault_mode", "none") == "detect"
                                   or getattr(sc, "reference", "point") != "point")
        meta["estimator"] = estimator.describe()
    if sensor is None and model is None and plant is plant_stage:
        return None, None, meta
    return sensor, Stages(plant=plant, sensor=sensor, model=model, estimator=estimator), meta


def attach_quantization(sc: Any, ctrl: Any, sensor: Any, seen: Any,
                        meta: dict[str, Any]) -> None:
    """With ``--encoder``, let the scenario's own law use the quantization
    (:mod:`clfadapt.taskspace.quantized`): the friction's sign only beyond sigma_v |J_j|,
    sigma_v the std of the velocity it sees (``seen``: the estimator stage, else the
    encoder itself, ``noise_level()[1]``), and in regulation no friction cover while the
    reading is the target's counts (the sensor's ``at_target_cell``). Nothing without an
    encoder, a friction model or the one law (a peer), so those runs stay bit for bit.

    Nor with ``--fault-mode detect``: the detector holds the residual against the law's
    friction mismatch bound fc (1 - |th|) plus a velocity-noise margin derived for the smooth
    sign, whose slope is fc / v_eps; the known sign's slope is fc / sigma_j (17 times steeper
    at 65536 CPR: v_eps 0.01, sigma_j 6.0e-4 rad/s), and a sign wrong beyond one std puts up
    to 2 fc |th| into the residual that neither covers (measured: the whole robot on a
    Lissajous figure then isolated motor 2 before motor 1)."""
    from clfadapt.sim.sensors import EncoderSensor
    from clfadapt.taskspace.law import TaskSpaceLaw

    if (not isinstance(sensor, EncoderSensor) or not isinstance(ctrl, TaskSpaceLaw)
            or ctrl.friction is None):
        return
    if getattr(sc, "fault_mode", "none") == "detect":
        meta["quantization"] = ("off: the detector's margins are the smooth friction sign's "
                                "(--fault-mode detect)")
        return
    sv = float(seen.noise_level()[1])
    regulation = getattr(sc, "reference", "point") == "point"
    ctrl.set_quantization(sv, sensor.at_target_cell if regulation else None)
    what = f"friction sign beyond {sv:.2g} m/s (the velocity estimate's std) x |J_j|"
    if regulation:
        what += (f"; no cover in the target's count cell (|X1| <= "
                 f"{1e6 * sensor.target_cell_radius():.1f} um there)")
    meta["quantization"] = what


def attach_estimator(ctrl: Any, stage: Any, own: bool, identify: bool = False) -> None:
    """Let the scenario's law feed the estimator its model (``predicted_force``), and let a
    detecting supervisor test the estimator's residual M d^ with thresholds from the
    estimator's noise (:func:`clfadapt.taskspace.fault_detect.noisy_detector`). ``own``:
    the scenario's own law (a peer keeps its rigid-body prediction J^T tau - bias).
    ``identify``: the detector identifies C (:mod:`clfadapt.taskspace.c_ident`)."""
    from clfadapt.taskspace.fault_detect import noisy_detector

    if not own or not hasattr(ctrl, "predicted_force"):
        return
    ctrl.keep_mismatch = True
    if getattr(ctrl, "composite", None) is not None:  # the composite adaptation's error
        ctrl.residual = stage.residual
    if ctrl.feedforward:  # tracking: cancel the force the model misses (law.py), seen by
        # the fast filter (25 ms): a payload or a dead motor is a step
        ctrl.disturbance = stage.residual_filter().disturbance
    det = getattr(ctrl, "detector", None)
    if det is not None:
        ctrl.detector = noisy_detector(stage.residual_filter(), det.N, det.coulomb,
                                       c_bound=det.c_bound, identify=identify,
                                       payload_bound=det.payload_bound, floor=det.floor)
        ctrl.residual_source = stage
