"""``sims/paper.py --model PATH --ee NAME``: the paper's example on any MJCF robot.

    python sims/paper.py --model ROBOT.xml --ee NAME [--axes xy|xyz] [--q0 Q1,...,Qn]
        [--target-offset DX,DY[,DZ]] [--reference SPEC] [--case C1|C2|all]
        [--fault motorK:off@T ...] [--fault-mode none|known|detect] [--noise P,V]
        [--encoder CPR[,TAU]]
        [--payload KG@T] [--model-error P] [--torque-limit SHARE] [--anti-windup on|off]
        [--boundary-layer auto|rest|exact|EPS] [--adapt-offset [RATE]] [--rms-window T0,T1]
        [--log-every N]
        [--fault-nan-at S] [--adapt-guard projection|sigma|deadzone [--chat-bound B]
        [--sigma S] [--deadzone D]]
        [--duration S] [--dt S]

The robot is read by :func:`clfadapt.robots.mjcf.from_mjcf`; the loop is
:func:`clfadapt.sim.arm_loop.simulate_arm`. The start is ``--q0`` (the chain's joint
positions in the model's joint order), else the keyframe ``home``, else qpos0; the target is
the start plus ``--target-offset`` (default (0.05, -0.02, 0) m, after the paper's (5, -2));
references start at the start and lie in the horizontal plane through it.

``--adapt-guard projection|sigma|deadzone`` guards Chat' as on the planar manipulator, in the
same place of the law (:class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`, "The guards"):
``--chat-bound B``, ``--sigma S`` [1/s], and ``--deadzone D`` (the width on |(X1, X2)|;
without it the rule 3 times the rms of the joints' noise seen in task space at the start,
:func:`clfadapt.sim.arm_loop.arm_deadzone`).

On an arm, the units follow the robot: ``--noise P,V`` is per joint [rad, rad/s],
``--encoder`` quantises every joint, ``--torque-limit S`` is a share in (0, 1] of each
actuator's own range (its ctrlrange or forcerange), and ``--gamma G`` is the adaptation rate
[1/s] of the scale-free gain rule. ``--dt`` replaces the model's timestep when given.
``--anti-windup`` (on) holds Chat on the samples the limit scales, with ``--torque-limit`` as
on the planar manipulator (without it: off, every earlier arm run); ``--boundary-layer EPS``
smooths the friction cover on s = X1 + (3 / omega) X2 (``auto``: the width rule
eps = 3/4 K at the start pose, :func:`clfadapt.taskspace.boundary_layer.layer_width`, against
the exact cover's period-2 chatter; ``rest``: the rest rule, 1.2 times the widest layer
whose stick-slip period-2 cycle exists at the start pose,
:func:`clfadapt.taskspace.boundary_layer.rest_width`; ``exact``: the exact cover, the
theorem's law; without the flag ``auto`` along a circle, a Lissajous figure or circle3,
``rest`` at a point, ``exact`` along minjerk and minjerk3: :func:`arm_layer`);
``--adapt-offset [RATE]`` adapts a constant task force b_hat (a payload's weight) at the rate
RATE [1/s] (without a value the CLF's omega within the sampled offset loop's bound on the law's
path; :func:`clfadapt.sim.arm_loop.offset_gain`, :func:`~clfadapt.sim.arm_loop.offset_rate_bound`);
``--rms-window`` and ``--log-every``
are the summary's window and the outputs' thinning; ``--fault-nan-at S`` makes the hidden
force NaN from S on (the run stops where MuJoCo resets the state). ``--peer
computed-torque`` runs the oracle that knows C on any arm, ``--peer pd``, ``--peer
slotine-li`` and ``--peer slotine-li-x2`` (the regressor xdot) where the mechanism has as many
freedoms as task axes, serial or closed (:func:`clfadapt.sim.arm_loop.check_peer` says why not
elsewhere), each in the Python arm loop; with ``--estimator`` a peer reads the estimated
error and no d^. ``--composite [RATE]`` (with ``--estimator kalman`` and a
reference) drives Chat by the filter's prediction error too, the joints' nominal dry friction
removed from it, at the rate RATE [1/s] (the planar law's rate without a value;
:func:`clfadapt.sim.arm_loop.composite_gain`), in the Python arm loop. What stays refused
(``_NOT_ON_ARMS``) says why.

Every refusal is one line and exit 2 before anything is written: the model's (a free or ball
joint on the chain, undriven dofs, activation dynamics, an equality other than connect, a
singular start or one on a joint limit), options that have no meaning on an arm, bad values,
and outputs that cannot be written or would not fit (memory and disk checked first).
A run that diverges stops, is recorded up to then, says what happened and when, and exits 1.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import shlex
import sys
from pathlib import Path
from typing import Any

import numpy as np

from clfadapt.errors import ClfadaptError, ConfigurationError
from clfadapt.io.outputs import view_command

__all__ = ["add_arm_arguments", "arm_recording_name", "arm_settings", "arm_summary",
           "estimate_bytes", "run_arm"]

PROG = "paper.py"


def add_arm_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("your own robot (with --model PATH --ee NAME)")
    g.add_argument("--ee", default=None, metavar="NAME",
                   help="the end effector: a site, or a body (its origin plus --ee-offset); "
                        "runs the robot of --model in task space")
    g.add_argument("--axes", default="xyz", metavar="xy|xyz",
                   help="the task axes (default xyz; xy: a planar task)")
    g.add_argument("--q0", default=None, metavar="Q1,...,Qn",
                   help="start pose: the chain's joint positions in the model's joint order "
                        "(default: keyframe 'home', else qpos0)")
    g.add_argument("--target-offset", default=None, metavar="DX,DY[,DZ]",
                   help="target = start + offset [model length unit] (default 0.05,-0.02,0)")
    g.add_argument("--ee-offset", default=None, metavar="DX,DY,DZ",
                   help="the EE point in the EE body's frame (an --ee body only)")
    g.add_argument("--posture", type=float, default=5.0, metavar="OMEGA",
                   help="null-space posture bandwidth [rad/s] of a redundant arm (default 5)")
    g.add_argument("--clf-kappa", type=float, default=0.5, metavar="K",
                   help="margin of the sampled CLF scale rule, in (0, 1) (default 0.5)")
    g.add_argument("--feedback-metric", choices=("input", "acceleration", "auto"),
                   default=None,
                   help="the Sontag feedback's metric: auto (default: acceleration where the "
                        "arm's cond(G) > 16 at the start, else input), input (-p L_gV) or "
                        "acceleration (the task acceleration -p c v2, the same rate in every "
                        "direction: a light wrist that cannot settle otherwise)")


_NOT_ON_ARMS = {
    "law": ("--law", "prop1", "the arm runs the feedforward form of the law (gravity must be "
            "cancelled, not dominated)"),
    "delta": ("--delta", "0,0", "delta is the paper's (x, y) perturbation"),
    "x0": ("--x0", None, "an arm starts at --q0 or its keyframe; use --target-offset"),
    "torque_bound": ("--torque-bound", None, "an arm's bound is --torque-limit SHARE of each "
                     "actuator's range"),
    "no_compensation": ("--no-compensation", False, "the arm has no nominal friction model"),
    "detect_identify": ("--detect-identify", "on", "the arm's detector tests a change of the "
                        "joint-space residual, which needs no bound on C: there is no C to "
                        "identify"),
    "quantized_friction": ("--quantized-friction", "on", "the arm's law (taskspace/law_nd.py) "
                           "has no nominal friction model to give a sign"),
}


def _floats(text: str | None, what: str, n: tuple[int, ...] | None = None) -> np.ndarray | None:
    if text is None:
        return None
    try:
        v = np.array([float(s) for s in str(text).split(",")])
    except ValueError:
        raise ConfigurationError(f"malformed {what} {text!r}: expected numbers separated by "
                                 f"commas") from None
    if not np.all(np.isfinite(v)):
        raise ConfigurationError(f"{what} {text!r}: the numbers must be finite")
    if n is not None and v.size not in n:
        raise ConfigurationError(f"{what} {text!r}: expected {' or '.join(map(str, n))} "
                                 f"numbers, got {v.size}")
    return v


def check_arm_args(args: argparse.Namespace) -> None:
    """ConfigurationError for an option that has no meaning on an arm (a table above)."""
    for attr, (flag, default, why) in _NOT_ON_ARMS.items():
        if getattr(args, attr, default) != default:
            raise ConfigurationError(f"{flag} does not apply to a --model arm: {why}")
    if args.plant != "ode":
        raise ConfigurationError("--plant does not apply to a --model arm (the robot is the "
                                 "model)")
    if args.fault_mode not in ("none", "known", "detect"):
        raise ConfigurationError(f"--fault-mode {args.fault_mode} on an arm: none, known or "
                                 "detect")
    if args.adapt_guard not in ("none", "projection", "sigma", "deadzone"):
        raise ConfigurationError(f"--adapt-guard {args.adapt_guard} on an arm: none, "
                                 "projection, sigma or deadzone")
    dz = getattr(args, "deadzone", None)
    if dz is not None and args.adapt_guard != "deadzone":
        raise ConfigurationError("--deadzone is the width of --adapt-guard deadzone: without "
                                 "that guard it would change nothing")
    if dz is not None and not (math.isfinite(dz) and dz > 0.0):
        raise ConfigurationError(f"--deadzone must be a positive width on |X|, got {dz}")
    sg = getattr(args, "sigma", None)
    if args.adapt_guard == "sigma" and not (sg is not None and math.isfinite(sg) and sg > 0.0):
        raise ConfigurationError(f"--sigma must be a positive leak rate [1/s], got {sg}")
    if args.duration is None or not (math.isfinite(args.duration) and args.duration > 0.0):
        raise ConfigurationError(f"--duration must be positive and finite, got {args.duration}")
    if args.duration > 3600.0:
        raise ConfigurationError(f"--duration {args.duration:g} s: at most 3600 s on an arm")
    if args.dt is not None and not (math.isfinite(args.dt) and args.dt > 0.0):
        raise ConfigurationError(f"--dt must be positive, got {args.dt}")
    if not 0.0 < args.clf_kappa < 1.0:
        raise ConfigurationError(f"--clf-kappa must be in (0, 1), got {args.clf_kappa}")
    if not (math.isfinite(args.posture) and args.posture >= 0.0):
        raise ConfigurationError(f"--posture must be >= 0, got {args.posture}")
    if args.fault_nan_at is not None and not math.isfinite(args.fault_nan_at):
        raise ConfigurationError(f"--fault-nan-at must be a finite time [s], got "
                                 f"{args.fault_nan_at}")
    bl = args.boundary_layer
    if bl not in (None, "auto", "rest", "exact") and not (math.isfinite(bl) and bl > 0.0):
        raise ConfigurationError(f"--boundary-layer must be auto, rest, exact or a positive "
                                 f"width [m], got {bl}")
    ao = getattr(args, "adapt_offset", None)
    if ao is not None and ao != "auto" and not (math.isfinite(ao) and ao > 0.0):
        raise ConfigurationError(f"--adapt-offset must be a positive rate [1/s], got {ao}")
    rms_window(args, 0.0)


MOVING_REFERENCES = ("circle", "lissajous", "circle3")
"""The references along which the arm never comes to rest (periodic): ``--boundary-layer``'s
default is the width rule there (:func:`arm_layer`)."""

REST_REFERENCES = ("point",)
"""The references whose ``--boundary-layer`` default is the rest rule (:func:`arm_layer`):
regulation to a point; ``minjerk`` and ``minjerk3`` keep the exact cover."""


def arm_layer(value: float | str | None, reference: str = "point") -> float | str | None:
    """An arm's --boundary-layer: None for ``exact``, ``auto`` (the width rule,
    :func:`clfadapt.taskspace.boundary_layer.layer_width`), ``rest`` (the rest rule,
    :func:`~clfadapt.taskspace.boundary_layer.rest_width`), else the width [m]. Without the
    flag (None): ``auto`` along a reference of :data:`MOVING_REFERENCES`, ``rest`` at a
    point (:data:`REST_REFERENCES`), the exact cover along ``minjerk`` and ``minjerk3``.

    The width rule is derived for sliding joints; at rest they stick and hold s where the
    layer's torque is below break-away, an error of the order of eps (boundary_layer's "What
    it gives up"): arm7 regulating rests at 183 um rms with its 3.0e-4 m. The rest rule's
    7.3e-5 m (1.2 times the widest layer with a stick-slip period-2 cycle, 6.1e-5 m) ends
    the exact cover's chatter (from 2 s of a 20-s run: a command reverses on 100 % -> 0 % of
    the steps, MuJoCo's Newton iterations 6.65 -> 0.79 a step) and rests at 32.9 um rms
    against the exact cover's 38.0 um after the default 5.4 cm step; after a 2 cm
    minimum-jerk move the exact cover's dither rests at 1.0 um and the rest rule's stick at
    33 um (minjerk3, 10-s runs: 6.4 against 30.3 um), so the minimum-jerk references keep
    the exact cover (boundary_layer's "The rest rule")."""
    if value is None:
        shape = str(reference).strip().partition(":")[0]
        return ("auto" if shape in MOVING_REFERENCES
                else "rest" if shape in REST_REFERENCES else None)
    return None if value == "exact" else value


def rms_window(args: argparse.Namespace, dt: float) -> tuple[float, float] | None:
    """``--rms-window T0,T1`` [s] (None: the second half), checked against the run (dt > 0:
    it must hold a sample)."""
    if args.rms_window is None:
        return None
    try:
        t0, t1 = (float(v) for v in str(args.rms_window).split(","))
    except ValueError:
        raise ConfigurationError(f"malformed --rms-window {args.rms_window!r}: expected T0,T1 "
                                 "in s") from None
    if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
        raise ConfigurationError(f"--rms-window T0,T1 needs 0 <= T0 < T1, got {t0:g},{t1:g}")
    if t0 >= args.duration:
        raise ConfigurationError(f"--rms-window starts at {t0:g} s, after the run's end "
                                 f"({args.duration:g} s): it would hold no sample")
    if dt > 0.0 and math.ceil(t0 / dt - 1e-9) * dt > min(t1, args.duration) + 1e-9 * dt:
        raise ConfigurationError(f"--rms-window {t0:g},{t1:g} holds no sample of the run (one "
                                 f"every dt = {dt:g} s): its RMS would be nan")
    return t0, t1


def arm_settings(args: argparse.Namespace, robot: Any, case: str) -> Any:
    """The :class:`~clfadapt.sim.arm_loop.ArmSettings` of the parsed command line."""
    from clfadapt.run.imperfections import parse_encoder, parse_noise
    from clfadapt.sim.arm_loop import ArmSettings
    from clfadapt.sim.faults import parse_faults
    from clfadapt.sim.payload import parse_payload
    from clfadapt.sim.references_3d import parse_reference_nd

    m = robot.m
    off = _floats(args.target_offset, "--target-offset", (m,) if m == 2 else (2, 3))
    if off is not None and off.size == 2 and m == 3:
        off = np.append(off, 0.0)
    ref = parse_reference_nd(args.reference, m)
    if ref is not None and not hasattr(ref, "full_nd") and m == 2 and robot.axes != (0, 1):
        raise ConfigurationError("--reference lies in the horizontal (x, y) plane: use "
                                 "--axes xy or xyz")
    if getattr(args, "governor", False) and ref is None:
        raise ConfigurationError("--governor needs --reference: a fixed target has no speed "
                                 "to scale")
    enc = (0, None)
    if args.encoder is not None:
        cpr, tau = parse_encoder(args.encoder)
        enc = (cpr, 0.005 if tau is None else tau)
    noise = (0.0, 0.0) if args.noise is None else parse_noise(args.noise)
    payload = (0.0, 0.0) if args.payload is None else parse_payload(args.payload)
    if not (math.isfinite(args.model_error) and 0.0 <= args.model_error < 100.0):
        raise ConfigurationError(f"--model-error must be in [0, 100) %, got {args.model_error}")
    share = 1.0 if args.torque_limit is None else float(args.torque_limit)
    if not (math.isfinite(share) and 0.0 < share <= 1.0):
        raise ConfigurationError(f"--torque-limit on an arm is a share of each actuator's "
                                 f"range, in (0, 1]; got {args.torque_limit}")
    if args.gamma is not None and not (math.isfinite(args.gamma) and args.gamma > 0.0):
        raise ConfigurationError(f"--gamma must be a positive rate [1/s], got {args.gamma}")
    chat_bound = args.chat_bound if args.adapt_guard == "projection" else None
    leak = float(args.sigma) if args.adapt_guard == "sigma" else None
    deadzone: float | str | None = None
    if args.adapt_guard == "deadzone":  # the width, or the rule from the sensors' noise
        deadzone = "auto" if args.deadzone is None else float(args.deadzone)
        if deadzone == "auto" and enc[0] == 0 and not (noise[0] > 0.0 or noise[1] > 0.0):
            raise ConfigurationError("--adapt-guard deadzone sets its width from the sensors' "
                                     "noise, which is 0 with exact sensing (a zone of radius "
                                     "0 freezes nothing): give --noise, --encoder or "
                                     "--deadzone D")
    pbound = _arm_payload_bound(args)
    estimator = args.estimator == "kalman"
    if estimator and enc[0] == 0 and not noise[0] > 0.0:
        raise ConfigurationError("--estimator kalman needs --noise P,V with P > 0 or "
                                 "--encoder: with exact measurements the filter has nothing "
                                 "to filter")
    return ArmSettings(
        duration=float(args.duration), case=case, target_offset=off, reference=ref,
        kappa=float(args.clf_kappa), gamma_rate=1.0 if args.gamma is None else args.gamma,
        robust=args.robust, posture=float(args.posture),
        faults=parse_faults(args.fault, robot.k), fault_mode=args.fault_mode,
        payload=payload, model_error=args.model_error / 100.0, seed=args.seed,
        noise=noise, encoder=enc, torque_share=share, chat_bound=chat_bound,
        adapt_leak=leak, deadzone=deadzone,
        estimator=estimator, governor=bool(getattr(args, "governor", False)),
        anti_windup=args.anti_windup == "on" and args.torque_limit is not None,
        fault_nan_at=args.fault_nan_at,
        boundary_layer=arm_layer(args.boundary_layer, args.reference),
        adapt_offset=getattr(args, "adapt_offset", None), peer=args.peer,
        composite=getattr(args, "composite", None),
        feedback_metric=getattr(args, "feedback_metric", None) or "auto",
        detect_probe=_arm_probe_arg(args, robot, share, payload[0], pbound),
        detect_payload=pbound)


def _arm_payload_bound(args: argparse.Namespace) -> float:
    """``--detect-payload KG`` on an arm: the stated bound on the payload's mass that the
    probe's leak allowance takes (taskspace/preload_nd.py, "A payload under a stated bound");
    refused negative or not finite, and without --detect-probe (the arm's detector is
    otherwise a change test only, with a payload's smooth force in its drift bound)."""
    pb = float(getattr(args, "detect_payload", 0.0))
    if not (math.isfinite(pb) and pb >= 0.0):
        raise ConfigurationError(f"--detect-payload must be a non-negative finite mass [kg], "
                                 f"got {pb:g}")
    if pb > 0.0 and getattr(args, "detect_probe", None) is None:
        raise ConfigurationError("--detect-payload on an arm is the bound on the payload's "
                                 "mass that the probe's leak allowance takes: it needs "
                                 "--detect-probe (the arm's detector is otherwise a change "
                                 "test only, with a payload's smooth force in its drift bound)")
    return pb


def _arm_probe_arg(args: argparse.Namespace, robot: Any, share: float, payload: float,
                   bound: float) -> tuple[float, float] | None:
    """``--detect-probe AMP[,FREQ]`` on an arm (taskspace/preload_nd.py): AMP a share of each
    actuator's range; refused without the detector, with a payload (``payload`` [kg]) and no
    ``--detect-payload`` ``bound`` [kg] at or above it (an unbounded leak, or a false bound),
    on an arm without more motors than task axes (no null space), or at or above the torque
    share (no headroom)."""
    spec = getattr(args, "detect_probe", None)
    if spec is None:
        return None
    from clfadapt.taskspace.preload import parse_probe
    from clfadapt.taskspace.preload_nd import probe_refusal

    a, f = parse_probe(spec, float(robot.model.opt.timestep))
    why = probe_refusal(args.fault_mode, payload, robot.k, robot.m, a, share, bound)
    if why is not None:
        raise ConfigurationError(why)
    return a, f


def estimate_bytes(robot: Any, duration: float, dt: float) -> float:
    """Memory [bytes] of the run's arrays (every sample is kept; the recording's share is
    about the same again)."""
    from clfadapt.io.arm_recording import body_ids

    m, k, n = robot.m, robot.k, len(robot.qpos_adr)
    nb = len(body_ids(robot.model))
    # t, x, x_meas, x_est, u, force, Chat, V, W, a, beta, saturated, ee, x_ref, x_ref3,
    # qpos, cond, the bodies' poses
    per = 1 + 6 * m + 2 * k + m * m + 5 + 3 + m + 3 + n + 1 + nb * 7
    return 8.0 * per * (duration / dt + 2)


def arm_recording_name(args: argparse.Namespace, robot: Any, case: str, many: bool) -> Path:
    """runs/arm_<model>_<ee>_<axes>_<case>_<digest>.rrd: the digest is of the model file's
    content and of every option that changes the run (an edited model gets a new name)."""
    h = hashlib.sha256()
    try:
        h.update(Path(robot.path).read_bytes())
    except OSError:
        h.update(str(robot.path).encode())
    skip = {"out", "npz", "no_record", "force", "log_every", "case"}
    for key in sorted(vars(args)):
        if key not in skip:
            v = getattr(args, key)
            v = (arm_layer(v, args.reference) if key == "boundary_layer"
                 else v)  # no flag: the default
            h.update(f"{key}={v!r};".encode())
    stem = Path(robot.path).stem
    if stem == "scene":
        stem = Path(robot.path).parent.name or stem
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in f"{stem}_{robot.ee}")
    axes = "".join("xyz"[a] for a in robot.axes)
    return Path("runs") / f"arm_{safe[:40]}_{axes}_{case}_{h.hexdigest()[:10]}.rrd"


def _fmt_mm(v: float, unit_mm: float) -> str:
    return f"{v * unit_mm:.4g} mm"


def arm_summary(res: Any, argv: list[str] | None = None) -> str:
    """The one-screen table of an arm run."""
    from clfadapt.io.summary import markdown_table

    meta = res.meta
    m = int(meta["m"])
    t = np.asarray(res.t)
    x = np.asarray(res.x)
    e = np.linalg.norm(x[:, :m], axis=1) if t.size else np.zeros(0)
    tracking = bool(meta.get("reference"))
    unit = 1000.0  # model length unit (m) -> mm
    rows: list[tuple[str, str]] = [
        ("model / end effector", f"{meta['model']} / {meta['ee']} ({meta['axes']})"),
        ("actuators", f"{meta['k']}: {', '.join(meta['actuators'])}"),
        ("start", f"{meta['start']}: q = "
                  f"{np.array2string(np.asarray(meta['q_start']), precision=3)}"),
        ("case / reference", f"{meta['case']} / {meta.get('reference') or 'point (regulation)'}"),
        ("dt / duration", f"{meta['dt']:g} s / {meta['duration']:g} s"),
        ("CLF scale sigma / omega", f"{meta['sigma']:.4g} / {meta['omega']:.4g} 1/s "
                                    f"(kappa {meta['kappa']:g})"),
        ("status", res.status + (f": {res.message}" if res.message else "")),
    ]
    if meta.get("peer") is not None:  # the peer instead of the law
        g = meta["peer_gains"]
        how = {"computed-torque": f"Kp = {g['kp']:.4g} 1/s^2, Kd = {g['kd']:.4g} 1/s; W = X^T "
                                  "P X",
               "pd": f"Kp = {g['kp']:.4g} Lambda0 1/s^2, Kd = {g['kd']:.4g} Lambda0 1/s; W = "
                     "its energy, not signed under the hidden C",
               "slotine-li": f"L = {g['kp']:.4g} 1/s, K_D = {g['kd']:.4g} Lambda0 1/s; W = 1/2 "
                             "s^T Lambda s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde)",
               "slotine-li-x2": f"L = {g['kp']:.4g} 1/s, K_D = {g['kd']:.4g} Lambda0 1/s, the "
                                "regressor xdot; W = 1/2 s^T Lambda s + 1/2 tr(Ctilde^T "
                                "Gamma^-1 Ctilde)"}
        rows.insert(-1, ("controller", f"peer {meta['peer']} ({how[meta['peer']]})"))
    auto = meta.get("metric_auto")  # --feedback-metric auto: which one and why
    why = "" if not auto else (f" (auto: cond(G) = {auto['cond_G']:.4g} "
                               f"{'>' if auto['chose'] == 'acceleration' else '<='} "
                               f"{auto['cap']:g} at the start)")
    if meta.get("feedback_metric"):  # the acceleration metric (absent: the input metric)
        rows.insert(-1, ("feedback metric", f"{meta['feedback_metric']}{why}: tau_fb = -p c "
                         f"D J_u (J_u^T D^2 J_u)^-1 Lambda v2, c = "
                         f"{meta['acceleration_gain']:.4g}"))
    elif auto:
        rows.insert(-1, ("feedback metric", f"input{why}: tau_fb = -p L_g V"))
    if meta.get("estimator"):
        rows.insert(-1, ("estimator", str(meta["estimator"])))
    if meta.get("composite") is not None:
        rows.insert(-1, ("adaptation", f"composite, g_c = {meta['composite']:.4g} 1/s, v = "
                         f"{math.sqrt(meta['composite_v2']):.4g} m/s: Chat' = -Gamma w u^T - "
                         "g_c / (v^2 + |u|^2) e u^T, e = Lambda d^ less the joints' nominal dry "
                         "friction"))
    if meta.get("adapt_guard", "none") != "none":
        rows.insert(-1, ("adapt guard", str(meta["adapt_guard"])))
    if meta.get("boundary_layer") is not None:  # the friction cover's layer (absent: exact)
        rule = meta.get("boundary_layer_rule")
        if not rule:
            why = ""
        elif rule.get("rule") == "rest":
            why = (f" (the rest rule {rule['c']:g} x {rule['edge']:.3g} m, the widest layer "
                   f"with a stick-slip cycle; K = {rule['K']:.3g} m)")
        else:
            why = (f" (the rule {rule['c']:g} K, K = {rule['K']:.3g} m; the exact cover's step "
                   f"delta_s = {rule['delta_s']:.3g} m)")
        rows.insert(-1, ("friction cover", f"boundary layer {meta['boundary_layer']:.3g} m on "
                         f"s = X1 + (3 / omega) X2{why}"))
    for w in meta.get("predicted") or ():  # arm_loop.check_run's warnings at the start
        rows.insert(-1, ("predicted at the start", w))
    win = meta.get("rms_window")
    if t.size:
        half = (t >= 0.5 * t[-1]) if win is None else (t >= win[0]) & (t <= win[1])
        over = "second half" if win is None else f"{win[0]:g}-{win[1]:g} s"
        if not tracking:
            band = 0.02 * e[0] if e[0] > 0 else 0.0
            out = np.nonzero(e > band)[0]
            if out.size == 0:
                settle = "0.000 s (inside the band from the start)"
            elif out[-1] + 1 < e.size and res.status == "completed":
                settle = f"{t[out[-1] + 1]:.3f} s"
            else:
                settle = "not reached"
            rows.append(("2% settling time", settle))
        rows += [
            ("final ‖X1‖", _fmt_mm(float(e[-1]), unit)),
        ]
        if half.any():
            rows += [
                (f"RMS ‖X1‖, {over}", _fmt_mm(float(np.sqrt(np.mean(e[half] ** 2))), unit)),
                (f"max ‖X1‖, {over}", _fmt_mm(float(e[half].max()), unit))]
        else:  # a run that stopped before its window
            rows.append((f"RMS ‖X1‖, {over}", f"no sample (the run ended at {t[-1]:.3f} s)"))
        W = np.asarray(res.W)
        dW = np.diff(W)
        if dW.size:
            top = float(np.max(dW))
            rows.append(("largest rise of W", "none (W fell or held on every step)"
                         if top <= 0 else f"{top:.2e} = {top / max(float(W.max()), 1e-300):.1e}"
                         f" of max W ({int((dW > 0).sum())} of {dW.size} steps)"))
        u = np.abs(np.asarray(res.tau))
        j = int(np.argmax(u.max(axis=0)))
        rows.append(("peak ‖u_j‖ (1 = limit)", f"{u.max():.3f} (motor{j + 1} "
                     f"{meta['actuators'][j]})"))
        rows.append(("saturated samples", f"{100.0 * float(np.mean(res.saturated)):.1f}%"
                     + ("; Chat held there (anti-windup)" if meta.get("anti_windup") else "")))
    bh = res.extras.get("b_hat")
    if bh is not None and t.size:  # the adaptive offset's estimate at the end
        rows.append(("offset b_hat at end", f"{np.array2string(np.asarray(bh[-1]), precision=4)}"
                     f" (rate {meta.get('adapt_offset'):g} 1/s)"))
    if meta.get("governor") is not None:
        from clfadapt.io.fault_summary import governor_row

        rows.append(("time scaling", governor_row(meta)))
        C = np.asarray(res.c_true)
        err = float(np.linalg.norm(res.c_hat[-1] - C) / max(np.linalg.norm(C), 1e-300))
        rows.append(("‖Chat - C‖ / ‖C‖ at end", f"{100 * err:.1f}%"))
    for te, kind, txt in meta.get("events", []):
        rows.append((f"event at {te:.3f} s", f"{kind}: {txt}"))
    if meta.get("loop"):  # the compiled step, or why the Python loop ran instead
        rows.append(("loop", str(meta["loop"])))
    if meta.get("wall_s") and t.size:
        rows.append(("wall time", f"{meta['wall_s']:.2f} s ({meta['wall_s'] / max(t[-1], 1e-9):.2f}"
                                  f" s per simulated s)"))
    text = markdown_table(["", ""], rows)
    if argv is not None:
        text = f"`{shlex.join(['sims/paper.py', *argv])}`\n\n{text}"
    return text


def run_arm(args: argparse.Namespace, argv: list[str]) -> int:
    """The arm mode of ``sims/paper.py`` (module docstring); the exit code."""
    from clfadapt.io import memory
    from clfadapt.io.outputs import check_cli, check_space, fmt_bytes
    from clfadapt.robots.mjcf import from_mjcf

    cases = ["C1", "C2"] if args.case == "all" else [args.case]
    try:
        check_arm_args(args)
        for c in cases:
            if c not in ("C1", "C2"):
                raise ConfigurationError(f"unknown case {c!r}: C1, C2 or all")
        q0 = _floats(args.q0, "--q0")
        ee_off = _floats(args.ee_offset, "--ee-offset", (3,))
        robot = from_mjcf(args.model, ee=args.ee, axes=args.axes, q0=q0,
                          ee_offset=None if ee_off is None else tuple(ee_off))
        if args.dt is not None:
            robot.model.opt.timestep = float(args.dt)
        if args.no_friction:
            robot.model.dof_frictionloss[:] = 0.0
        dt = float(robot.model.opt.timestep)
        win = rms_window(args, dt)
        settings = [arm_settings(args, robot, c) for c in cases]
        from clfadapt.sim.arm_loop import check_peer, check_run

        if settings[0].peer is not None:  # refused before anything is written
            check_peer(robot, settings[0])
        # warned, the run goes on (the law's predictions: none with a peer)
        predicted = [] if settings[0].peer is not None else check_run(robot,
                                                                      settings[0]).warnings
        for w in predicted:
            sys.stderr.write(f"{PROG}: warning: {w}\n")
        need = estimate_bytes(robot, args.duration, dt)
        avail = memory.available_bytes()
        if avail is not None and 2.0 * need > avail:
            raise ConfigurationError(f"the run needs about {fmt_bytes(2 * need)} of memory, "
                                     f"{fmt_bytes(avail)} is available: shorten --duration")
        outs = []
        for c in cases:
            rrd = None
            if not args.no_record:
                rrd = args.out if args.out is not None else arm_recording_name(
                    args, robot, c, len(cases) > 1)
                if args.out is not None and len(cases) > 1:
                    rrd = rrd.with_name(f"{rrd.stem}_{c}{rrd.suffix or '.rrd'}")
            npz = args.npz
            if npz is not None and len(cases) > 1:
                npz = npz.with_name(f"{npz.stem}_{c}{npz.suffix or '.npz'}")
            outs.append((rrd, npz))
    except ClfadaptError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    pairs = [(f"--out ({c})" if len(cases) > 1 else "--out", o[0])
             for c, o in zip(cases, outs, strict=True)]
    pairs += [(f"--npz ({c})" if len(cases) > 1 else "--npz", o[1])
              for c, o in zip(cases, outs, strict=True)]
    if not check_cli(PROG, pairs, force=args.force):
        return 2
    try:
        check_space([(lbl, p, need) for lbl, p in pairs if p is not None])
    except ClfadaptError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    from clfadapt.io.arm_recording import write_arm_recording
    from clfadapt.sim.arm_loop import simulate_arm

    code = 0
    for s, (rrd, npz) in zip(settings, outs, strict=True):
        try:
            # the compiled step where it takes the run (meta["loop"]); CLFADAPT_COMPILED=0: not
            res = simulate_arm(robot, s, compiled=os.environ.get("CLFADAPT_COMPILED", "1") != "0")
        except ClfadaptError as exc:
            sys.stderr.write(f"{PROG}: error: {exc}\n")
            return 2
        if win is not None:
            res.meta["rms_window"] = list(win)
        res.meta["predicted"] = list(predicted)
        text = arm_summary(res, argv)  # over every sample
        print(text)
        kept = every_nth(res, args.log_every)  # what the .rrd and the .npz keep
        if rrd is not None:
            write_arm_recording(rrd, robot.model, kept, text, spawn=args.spawn)
            print(f"\nrecording: {rrd}  (view: {view_command(rrd)})")
        if npz is not None:
            _write_npz(npz, kept)
            print(f"arrays: {npz}")
        if res.status != "completed":
            sys.stderr.write(f"{PROG}: {s.case}: {res.message}\n")
            code = 1
    return code


def every_nth(res: Any, n: int) -> Any:
    """``res`` with every n-th sample and the last one (``--log-every N``; n = 1: ``res``
    itself): the per-sample arrays and extras cut alike, the rest shared."""
    import dataclasses

    N = int(np.asarray(res.t).size)
    if n <= 1 or N == 0:
        return res
    keep = np.unique(np.append(np.arange(0, N, n), N - 1))
    extras = {k: (v[keep] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == N
                  and k != "body_ids" else v) for k, v in res.extras.items()}
    cut = {f: getattr(res, f)[keep] for f in ("t", "x", "tau", "c_hat", "V", "W", "a",
                                               "beta", "saturated")}
    return dataclasses.replace(res, **cut, extras=extras)


def _write_npz(path: Path, res: Any) -> None:
    from clfadapt.io.outputs import atomic_write

    arrays = {"t": res.t, "x": res.x, "u": res.tau, "c_hat": res.c_hat, "V": res.V,
              "W": res.W, "c_true": res.c_true}
    for k in ("ee", "x_ref", "qpos", "force", "cond"):
        arrays[k] = res.extras[k]
    if "b_hat" in res.extras:
        arrays["b_hat"] = res.extras["b_hat"]
    with atomic_write(path) as f:
        np.savez(f, **arrays)
