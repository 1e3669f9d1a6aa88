"""The command line of ``sims/paper.py``: the paper's section-4 example, headless.

The same program runs as ``python -m clfadapt`` and as the installed ``clfadapt`` command
(pyproject's ``[project.scripts]``: :func:`run_as_script`); ``sims/paper.py`` is a thin
wrapper over it.

    python sims/paper.py --case {C1,C2,all} --plant {ode,mujoco,manipulator}
        --law {prop1,paper-B} --robust {worst-case,paper,none} --delta d1,d2
        --duration S --dt S --npz PATH --out PATH.rrd [--force]

Prints a one-screen summary and records the run to runs/paper_<case>_<plant>[_<options>].rrd,
named after every option that changes the run (clfadapt.run.names; open it with
``rerun FILE.rrd``). Bad arguments, bad output paths, a second writer and a run that cannot fit
in memory or on disk get a one-line message and exit code 2 before anything is written
(clfadapt.run.preflight); so does an existing --out or --npz that is not a recording (an npz)
unless --force. A run that stops early (divergence, NaN, a broken loop, a write
error, an exception) keeps everything recorded up to then, says what happened and when, and
exits 1; Ctrl-C, SIGTERM and SIGHUP stop it the same way and exit 130, 143 and 129.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

# Rerun's own log lines about a failed file write (ANSI, several per error) would repeat the
# one-line message the run prints; RUST_LOG set by the user wins.
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding=off,re_sdk::recording_stream=off")

from clfadapt.errors import ClfadaptError, ConfigurationError
from clfadapt.io import signals
from clfadapt.io.cli import join_negative_values
from clfadapt.io.outputs import claim
from clfadapt.run import preflight
from clfadapt.run.names import default_recording
from clfadapt.run.runner import EXIT_USAGE, Outputs, make_peer_for, parse_x0, run_case
from clfadapt.run.scenarios import Scenario, plants
from clfadapt.taskspace.law import COMPOSITE_RATE

PROG = "paper.py"
"""The program name of the usage line and of every message, whichever way it was started."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f"paper.py: error: {message}\n")
        raise SystemExit(2)


def _kappa(text: str) -> float | str:
    """--composite's value: a number, or ``auto`` (the rate rule, what no value means)."""
    return "auto" if text == "auto" else _float(text)


def _rate_or_auto(text: str) -> float | str:
    """--adapt-offset's value: a number, or ``auto`` (omega within the sampled loop's bound,
    what no value means)."""
    return "auto" if text == "auto" else _float(text)


def _layer(text: str) -> float | str:
    """--boundary-layer's value: ``auto`` (an arm's width rule), ``rest`` (an arm's rest
    rule), ``exact`` (the exact cover) or a width [m]."""
    return text if text in ("auto", "rest", "exact") else _float(text)


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"malformed number {text!r}") from None


def _int_at_least(lo: int) -> Callable[[str], int]:
    """An argparse type: an integer >= lo, else the one-line message."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}"
                                             ) from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {v}")
        return v
    return parse


_count = _int_at_least(1)
_seed = _int_at_least(0)  # --seed: numpy's seeds (-1 was a ValueError traceback)


def build_parser() -> argparse.ArgumentParser:
    # prog: the same usage and messages whether it runs as sims/paper.py, python -m clfadapt
    # or the installed clfadapt command (argparse would take each one's argv[0])
    p = _Parser(prog=PROG, description="The paper's section-4 example, headless.",
                allow_abbrev=False)
    p.add_argument("--case", default="C1", help="C1, C2 or all (default C1)")
    p.add_argument("--plant", default="ode",
                   help=f"one of {', '.join(plants())}, or several joined by commas "
                        "(default ode)")
    p.add_argument("--law", default="prop1", choices=["prop1", "paper-B", "prop1-bounded"],
                   help="prop1-bounded: Lin and Sontag's bounded formula, |tau_j| <= "
                        "--torque-limit")
    p.add_argument("--robust", default="worst-case", choices=["worst-case", "paper", "none"])
    p.add_argument("--delta", default="0,0", help="d1,d2 | adversarial | sin (default 0,0)")
    p.add_argument("--reference", default="point", metavar="SPEC",
                   help="x_d(t) to track: point (regulation, default), circle:R,F, "
                        "lissajous:AX,AY,FX,FY or minjerk:DX,DY,T (R, A, D in m on the "
                        "manipulator; --x0 is then the error at t = 0)")
    p.add_argument("--duration", type=_float, default=20.0, help="[s] (default 20)")
    p.add_argument("--dt", type=_float, default=None,
                   help="[s] (default 1e-3; a --model arm: the model's timestep)")
    p.add_argument("--gamma", type=_float, default=None,
                   help="adaptation gain (default 1; 1e4 on the manipulator, i.e. 1 in cm)")
    p.add_argument("--torque-bound", type=_float, default=None,
                   help="per-actuator bound [N m]; paper-B defaults to 50 (1 N m on the "
                        "manipulator)")
    p.add_argument("--npz", type=Path, default=None, help="write the arrays to this .npz")
    p.add_argument("--out", type=Path, default=None,
                   help="recording path (default runs/paper_<case>_<plant>[_<options>].rrd, "
                        "named after every option that changes the run)")
    p.add_argument("--no-record", action="store_true", help="write no .rrd recording")
    p.add_argument("--force", action="store_true",
                   help="replace an existing --out or --npz that is not a recording (npz)")
    p.add_argument("--log-every", type=_count, default=1, metavar="N",
                   help="record (and keep for --npz) every N-th sample and the last one; the "
                        "summary still uses every sample (default 1)")
    p.add_argument("--spawn", action="store_true", help="also stream to a live Rerun viewer")
    p.add_argument("--x0", default=None, metavar="X,Y,VX,VY",
                   help="initial error and velocity (default 5,-2,0,0; manipulator "
                        "0.05,-0.02,0,0 m)")
    p.add_argument("--model", default=None, metavar="MJCF",
                   help="use this MJCF file instead of the shipped model (engine plants)")
    p.add_argument("--no-compensation", action="store_true",
                   help="manipulator: no nominal friction compensation")
    p.add_argument("--no-friction", action="store_true",
                   help="manipulator: switch the joint friction off")
    p.add_argument("--peer", default=None, metavar="NAME",
                   help="run a peer controller instead of --law (slotine-li, pd, "
                        "computed-torque, ref10, ref10-raw, ...; see clfadapt.taskspace.baselines)")
    p.add_argument("--fault-nan-at", type=_float, default=None, metavar="S",
                   help="inject a NaN into the plant at sim time S (tests clean stops)")
    p.add_argument("--fault", action="append", default=None, metavar="SPEC",
                   help="motor fault (repeatable): motorK:off@T, motorK:stuck@T or "
                        "motorK:gain=G@T, T in s, G in [0, 1] (engine plants)")
    p.add_argument("--fault-mode", default="none", metavar="MODE",
                   help="what the controller knows: none (not told, default), known (told at "
                        "T) or detect (finds it from its residual)")
    p.add_argument("--torque-limit", type=_float, default=None, metavar="B",
                   help="per-motor limit |tau_j| <= B [N m], enforced by the plant (MuJoCo "
                        "ctrlrange/forcerange); the bound of --law prop1-bounded")
    _add_realism(p)
    from clfadapt.run.arm_cli import add_arm_arguments

    add_arm_arguments(p)
    return p


def _add_realism(p: argparse.ArgumentParser) -> None:
    """Sensing and model of a real robot (clfadapt.run.imperfections; README section
    "Noise, model error and payload")."""
    p.add_argument("--noise", default=None, metavar="P,V",
                   help="Gaussian noise, std P [m] on X1 and V [m/s] on X2, in what the "
                        "controller sees (engine plants)")
    p.add_argument("--seed", type=_seed, default=0, metavar="S",
                   help="seed of the noise and of the model error (default 0)")
    p.add_argument("--encoder", default=None, metavar="CPR[,TAU]",
                   help="encoders of CPR counts/rev on the active joints; velocity from "
                        "differences filtered with time constant TAU [s] (default 0.05); "
                        "manipulator")
    p.add_argument("--adapt-guard", default="none",
                   choices=["none", "projection", "sigma", "deadzone"],
                   help="guard of the adaptation against drift (default none)")
    p.add_argument("--chat-bound", type=_float, default=50.0, metavar="B",
                   help="the assumed bound on ||C||_F: the projection keeps ||Chat||_F <= B, "
                        "the fault detector's thresholds assume ||C||_F <= B (default 50, "
                        "contains C2)")
    p.add_argument("--sigma", type=_float, default=0.05, metavar="S",
                   help="sigma-modification leak rate [1/s] (default 0.05)")
    p.add_argument("--deadzone", type=_float, default=None, metavar="D",
                   help="dead zone on |X| (default: 3 x the rms noise of the sensor)")
    p.add_argument("--payload", default=None, metavar="KG@T",
                   help="point mass KG [kg] rigidly attached to the EE at sim time T [s], "
                        "unknown to the controller (engine plants)")
    p.add_argument("--model-error", type=_float, default=0.0, metavar="P",
                   help="the controller's model: link masses and inertias off by up to P %% "
                        "(seeded; engine plants; default 0)")
    p.add_argument("--estimator", default="none", choices=["none", "kalman"],
                   help="a model-based filter between the sensor and the controller (and the "
                        "detector); needs --noise or --encoder (default none)")
    p.add_argument("--detect-identify", default="on", choices=["on", "off"],
                   help="with --estimator kalman and --fault-mode detect: the detector "
                        "identifies C by set membership (on) or assumes only ||C||_F <= B "
                        "(off) (default on)")
    p.add_argument("--detect-payload", type=_float, default=0.0, metavar="KG",
                   help="with --fault-mode detect: the detector's bound on a payload at the "
                        "end effector that the model lacks (the robot's rated payload) "
                        "[kg]; on a --model arm the bound the --detect-probe's leak "
                        "allowance takes, >= the --payload mass (default 0: none)")
    p.add_argument("--detect-probe", default=None, metavar="AMP[,FREQ]",
                   help="with --fault-mode detect: a square wave of AMP [N m; on a --model "
                        "arm a share of each actuator's range] at FREQ [Hz] (default 10) "
                        "along the null space of the actuation map (on the manipulator an "
                        "internal preload that moves nothing while the motors are healthy; "
                        "on an arm with more motors than task axes its self-motion, not the "
                        "end effector), which shows a dead or stuck motor at once (default "
                        "off)")
    p.add_argument("--quantized-friction", default="on", choices=["on", "off"],
                   help="with --encoder: the friction's sign only where the speed estimate "
                        "exceeds its quantization-set std, and no friction cover while the "
                        "counts are the target's (regulation) (on), or the smooth nominal "
                        "friction and the full cover (off) (default on)")
    p.add_argument("--anti-windup", default="on", choices=["on", "off"],
                   help="with --torque-limit: freeze the adaptation while the command asks "
                        "a motor beyond the limit (on), or adapt through it (off) (default "
                        "on)")
    p.add_argument("--governor", action="store_true",
                   help="with --reference and --torque-limit: slow the path (the same path, "
                        "later) while the command is clipped, and catch up after")
    p.add_argument("--composite", type=_kappa, nargs="?", const="auto", default=None,
                   metavar="KAPPA",
                   help="composite adaptation (Slotine and Li): Chat' is driven by the "
                        "estimator's prediction error M d^ too, with gain KAPPA; without a "
                        f"value, KAPPA = {COMPOSITE_RATE:g}/s / (Gamma mean |xdot_d|^2) (a "
                        "rate; needs --reference); needs --estimator kalman (default off)")
    p.add_argument("--rms-window", default=None, metavar="T0,T1",
                   help="window [s] of the summary's RMS and max of |X1| (default: the second "
                        "half of the run)")
    p.add_argument("--adapt-offset", type=_rate_or_auto, nargs="?", const="auto",
                   default=None, metavar="RATE",
                   help="a --model arm: adapt a constant task-space force b_hat (a payload's "
                        "weight) beside Chat, b_hat' = -Gamma_b w, Gamma_b = RATE J_u^T J_u "
                        "(RATE [1/s]; without a value the CLF's time scale omega, within the "
                        "sampled offset loop's bound Q*/(dt e_max) on the law's path; default "
                        "off)")
    p.add_argument("--boundary-layer", type=_layer, default=None,
                   metavar="auto|rest|exact|EPS",
                   help="smooth friction robust term of width EPS [m] on s = X1 + 3 X2 (a "
                        "--model arm: X1 + 3/omega X2), against the chatter at rest; exact: "
                        "the exact term (the planar manipulator's default); auto (a --model "
                        "arm's default along circle, lissajous, circle3): the width rule 3/4 "
                        "K, K the sampled loop's gain constant at the start pose; rest (a "
                        "--model arm's default at a point; exact along minjerk, minjerk3): "
                        "1.2 times the widest layer with a stick-slip period-2 cycle at the "
                        "start pose")


def _planar_layer(value: float | str | None) -> float | None:
    """The planar plants' --boundary-layer: a width, or None for ``exact`` (their default);
    ConfigurationError for ``auto``, an arm's rule."""
    if value in ("auto", "rest"):
        raise ConfigurationError(f"--boundary-layer {value} is a --model arm's width rule; "
                                 "the paper's plants take a width EPS [m] or exact")
    return None if value == "exact" else value  # type: ignore[return-value]


def _realism(args: argparse.Namespace) -> dict[str, object]:
    """The Scenario fields of the flags above; ConfigurationError for a bad spec."""
    from clfadapt.run.imperfections import parse_encoder, parse_noise
    from clfadapt.sim.payload import parse_payload
    from clfadapt.taskspace.preload import parse_probe

    kw: dict[str, object] = {
        "seed": args.seed, "adapt_guard": args.adapt_guard, "chat_bound": args.chat_bound,
        "sigma": args.sigma, "deadzone": args.deadzone, "model_error": args.model_error,
        "boundary_layer": _planar_layer(args.boundary_layer), "estimator": args.estimator,
        "detect_identify": args.detect_identify == "on",
        "detect_payload": args.detect_payload,
        "detect_probe": (None if args.detect_probe is None
                         else parse_probe(args.detect_probe)),
        "quantized_friction": args.quantized_friction == "on",
        "anti_windup": args.anti_windup == "on", "governor": bool(args.governor),
        "composite": args.composite,
    }
    if args.rms_window is not None:
        try:
            t0, t1 = (float(v) for v in args.rms_window.split(","))
        except ValueError:
            raise ConfigurationError(f"malformed --rms-window {args.rms_window!r}: expected "
                                     "T0,T1 in s") from None
        kw["rms_window"] = (t0, t1)
    if args.noise is not None:
        kw["noise"] = parse_noise(args.noise)
    if args.encoder is not None:
        cpr, tau = parse_encoder(args.encoder)
        kw["encoder"] = cpr
        if tau is not None:
            kw["encoder_tau"] = tau
    if args.payload is not None:
        kw["payload"] = parse_payload(args.payload)
    return kw


def scenario_of(args: argparse.Namespace, case: str, plant: str) -> Scenario:
    """The Scenario of one run of the parsed command line (not validated yet);
    ConfigurationError for a malformed --x0, --noise, --encoder or --payload."""
    return Scenario(case=case, plant=plant, law=args.law, robust=args.robust,
                    delta=args.delta, duration=args.duration,
                    dt=1e-3 if args.dt is None else args.dt,
                    gamma=args.gamma, torque_bound=args.torque_bound,
                    fault_nan_at=args.fault_nan_at, x0=parse_x0(args.x0),
                    compensate=not args.no_compensation,
                    friction=not args.no_friction, faults=tuple(args.fault or ()),
                    fault_mode=args.fault_mode, torque_limit=args.torque_limit,
                    reference=args.reference, **_realism(args))


def default_paths(argv: list[str], parser: argparse.ArgumentParser | None = None,
                  ) -> list[Path | None]:
    """The recording path of each run of ``sims/paper.py ARGV`` (None: --no-record), without
    running or checking anything; what the tests of the default names call (``parser``: a
    :func:`build_parser` to reuse)."""
    parser = build_parser() if parser is None else parser
    args = parser.parse_args(join_negative_values(parser, argv))
    args.plants = [p.strip() for p in args.plant.split(",")]
    cases = ["C1", "C2"] if args.case == "all" else [args.case]
    scs = [scenario_of(args, case, plant) for plant in args.plants for case in cases]
    return [_paths(args, sc, len(scs) > 1).rrd for sc in scs]


def _paths(args: argparse.Namespace, sc: Scenario, many: bool) -> Outputs:
    """Where one of the runs writes: runs/paper_<case>_<plant>[_<options>].rrd unless --out
    (clfadapt.run.names: every option that changes the run is in the name); with several
    runs, --out and --npz get _<case>[_<plant>] before their suffix."""
    tag = f"_{sc.case}" + (f"_{sc.plant}" if len(args.plants) > 1 else "")

    def one(path: Path | None, suffix: str) -> Path | None:
        if path is None or not many:
            return path
        return path.with_name(f"{path.stem}{tag}{path.suffix or suffix}")

    rrd = None
    if not args.no_record:
        rrd = (default_recording(sc, peer=args.peer, model=args.model, log_every=args.log_every)
               if args.out is None else one(args.out, ".rrd"))
    return Outputs(rrd=rrd, npz=one(args.npz, ".npz"), spawn=args.spawn,
                   log_every=args.log_every, keep=args.npz is not None)


def _note_late_payload(args: argparse.Namespace) -> None:
    """A note when ``--payload KG@T`` comes at or after the end of the run: it never acts."""
    from clfadapt.sim.payload import parse_payload

    try:
        _, t_on = parse_payload(args.payload)
    except ClfadaptError:
        return  # the scenario's check says what is wrong with it
    if math.isfinite(args.duration) and t_on >= args.duration:
        sys.stderr.write(f"paper.py: note: --payload {args.payload}: the payload would be "
                         f"attached at t = {t_on:g} s, after the run's end "
                         f"({args.duration:g} s); it is never attached\n")


def _note_late_faults(args: argparse.Namespace) -> None:
    """A note for each ``--fault ...@T`` and ``--fault-nan-at T`` at or after the end of the
    run: it never acts (they did nothing, silently)."""
    from clfadapt.sim.faults import parse_fault

    if not math.isfinite(args.duration):
        return
    late = []
    for spec in args.fault or ():
        try:
            t = parse_fault(spec, k=sys.maxsize).t  # its time only: the motor is checked later
        except (ClfadaptError, ValueError):
            continue  # the scenario's check says what is wrong with it
        late.append((f"--fault {spec}", "the fault would start", t))
    if args.fault_nan_at is not None:
        late.append((f"--fault-nan-at {args.fault_nan_at:g}", "the NaN would be injected",
                     args.fault_nan_at))
    for what, happens, t in late:
        if t >= args.duration:
            sys.stderr.write(f"paper.py: note: {what}: {happens} at t = {t:g} s, after the "
                             f"run's end ({args.duration:g} s); it never acts\n")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(join_negative_values(parser, sys.argv[1:] if argv is None
                                                  else argv))
    if args.ee is not None:  # your own robot: --model PATH --ee NAME
        if args.model is None:
            sys.stderr.write("paper.py: error: --ee names the end effector of a --model "
                             "robot: give --model PATH\n")
            return EXIT_USAGE
        from clfadapt.run.arm_cli import run_arm

        return run_arm(args, list(sys.argv[1:] if argv is None else argv))
    cases = ["C1", "C2"] if args.case == "all" else [args.case]
    command = shlex.join([PROG, *(sys.argv[1:] if argv is None else argv)])  # for the .rrd
    args.plants = [p.strip() for p in args.plant.split(",")]
    if args.model is not None and all(p == "ode" for p in args.plants):
        sys.stderr.write("paper.py: error: --model is for the MuJoCo plants; the ode plant has "
                         "no model\n")
        return EXIT_USAGE
    if args.model is not None and "ode" in args.plants:
        sys.stderr.write("paper.py: note: --model is not used on the ode plant\n")
    if getattr(args, "feedback_metric", None) not in (None, "input"):  # None: not given
        sys.stderr.write(f"paper.py: error: --feedback-metric {args.feedback_metric} is for a "
                         "--model arm: "
                         "its gain c = kappa / (2 P0_22 sigma dt) comes from the arm's sampled "
                         "CLF scale rule, and the paper's plants run the paper's P (no scale "
                         "from dt)\n")
        return EXIT_USAGE
    if args.adapt_offset is not None:
        sys.stderr.write("paper.py: error: --adapt-offset is for a --model arm: the paper's "
                         "plants have no gravity in their plane and their hidden forces, -C xdot "
                         "+ delta xdot and a payload's m xdd, vanish at rest, so there is no "
                         "constant force for b_hat to learn (a constant delta is learnt by "
                         "Chat)\n")
        return EXIT_USAGE
    runs = []
    if args.payload is not None:
        _note_late_payload(args)
    if args.detect_identify == "off" and not (args.estimator == "kalman"
                                              and args.fault_mode == "detect"):
        sys.stderr.write("paper.py: note: --detect-identify off changes nothing here: only "
                         "the detector seen through the estimator identifies C (--estimator "
                         "kalman --fault-mode detect)\n")
    if args.quantized_friction == "off" and args.encoder is None:
        sys.stderr.write("paper.py: note: --quantized-friction off changes nothing here: only "
                         "runs through --encoder use the quantization\n")
    try:
        for plant in args.plants:
            for case in cases:
                sc = scenario_of(args, case, plant)
                sc.validate()  # also parses the delta and reference specs
                sc.check_reference(model_path=args.model)  # the whole path, before any file
                # an unknown peer or a bad model fails here, before any file is written
                peer = None if args.peer is None else make_peer_for(args.peer, sc, args.model)
                if peer is not None and args.adapt_guard != "none":
                    raise ConfigurationError("--adapt-guard guards the CLF law's adaptation, "
                                             "not a peer's")
                if peer is not None and args.composite is not None:
                    raise ConfigurationError("--composite is the CLF law's adaptation, not a "
                                             "peer's")
                if peer is not None and args.fault_mode == "detect":
                    raise ConfigurationError("--fault-mode detect is the CLF law's "
                                             "supervisor (its residual and its health); a "
                                             "peer has no detector: use --fault-mode none")
                runs.append((sc, peer))
        # every path, the disk and the memory of every run, before any run writes a byte
        outs = preflight.check_runs([(sc, _paths(args, sc, len(runs) > 1)) for sc, _ in runs],
                                    args.model, force=args.force)
    except ClfadaptError as exc:
        sys.stderr.write(f"paper.py: error: {exc}\n")
        return EXIT_USAGE
    _note_late_faults(args)
    code = 0
    with signals.handling(defer=True), contextlib.ExitStack() as locks:
        try:  # a second writer to any of these paths is refused
            claim([p for o in outs for p in (o.rrd, o.npz)], locks)
        except ClfadaptError as exc:
            sys.stderr.write(f"paper.py: error: {exc}\n")
            return EXIT_USAGE
        for (sc, peer), out in zip(runs, outs, strict=True):
            if signals.received() is not None:
                break
            try:
                _, rc = run_case(sc, out, peer=peer, peer_name=args.peer,
                                 model_path=args.model, command=command)
            except ClfadaptError as exc:
                sys.stderr.write(f"paper.py: error: {exc}\n")
                return EXIT_USAGE
            except MemoryError:
                sys.stderr.write(f"paper.py: error: {sc.case}: out of memory setting up the "
                                 "run; use --log-every N or a shorter --duration\n")
                return EXIT_USAGE
            code = max(code, rc)
        sig = signals.received()
    return code if sig is None else signals.exit_code(sig)


def run_as_script() -> NoReturn:
    """The entry point of ``sims/paper.py``, ``python -m clfadapt`` and ``clfadapt``: main(),
    a quiet broken pipe, Ctrl-C before the handlers were up, and an exit that cannot hang on
    a recording whose writer died."""
    try:
        exit_code = main()
    except BrokenPipeError:  # e.g. piped into `head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        exit_code = 1
    except BaseException as exc:  # Ctrl-C before the handlers were up (imports, model
        from clfadapt.io.cli import from_ctrl_c  # loading), or an error a Ctrl-C caused

        if not from_ctrl_c(exc):
            raise
        sys.stderr.write("paper.py: interrupted\n")
        exit_code = 130
    if "clfadapt.io.recording" in sys.modules and sys.modules["clfadapt.io.recording"].stuck():
        sys.stdout.flush()  # a recording's writer died and its close hung: Rerun's exit
        sys.stderr.flush()  # handling would hang the same way
        os._exit(exit_code)
    raise SystemExit(exit_code)
