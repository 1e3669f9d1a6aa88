"""Default output names of ``sims/paper.py``: one name per scenario, never shared by two,
short enough to read (at most :data:`MAX_NAME` = 80 characters).

``runs/paper_<case>_<plant>[_<token>...].rrd``: the plain run keeps its short name
(``runs/paper_C1_manipulator.rrd``); every option that changes the run and differs from its
default adds one token, in a fixed order, e.g. ``--reference circle:0.03,0.5 --fault
motor1:off@5`` gives ``paper_C1_manipulator_circle-0.03-0.5_m1off5.rrd``. This exact name
(:func:`scenario_tag`) is the name whenever it fits in 80 characters.

Why the exact names never collide: a token is a key (a fixed word, one per option) and the
option's value; numbers are written exactly (``repr`` of the float, so 0.1 and 0.1000001
differ), with ``m`` for a minus sign and ``-`` between the numbers of one option, so a token
never holds ``_``, and no key followed by a value reads as another key's token. Names are
lowercase apart from the case (``C1``), the plant and ``paperB`` (so they differ on
case-insensitive file systems too) and use only ``[A-Za-z0-9.-]`` and ``_``. An MJCF
``--model`` is named by its stem and a hash of its resolved path and its content. ``--npz``,
``--out``, ``--no-record`` and ``--spawn`` change no run and are not in the name; ``--log-every``
changes the recording and is.

A longer exact name is written short: ``paper_<case>_<plant>``, then readable tokens of the
options a reader looks for first (the peer, the law, the reference's shape, the faults and
the fault mode, the estimator, the sensors, the guard, the torque limit, the payload, the
model error), then the other options' exact tokens that are short (up to 12 characters), as
many as fit, and last ``_h`` + :data:`DIGEST` hex digits of the SHA-256 of the whole exact
name: the digest is what tells two long names apart (every option is in it), the tokens are
what a reader sees. E.g. the whole robot of docs/real-robot.md:
``paper_C1_manipulator_circle_m1off5_detect_kalman_enc65536_gproj_h<10 hex>.rrd``. A
digest token never reads as an exact one (no option's key is ``h``), and the same options
give the same name on every machine and every run.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["DIGEST", "MAX_NAME", "default_recording", "scenario_tag"]

MAX_NAME = 80  # characters of a file name, the suffix included
DIGEST = 10  # hex digits of the digest that ends a shortened name
_SHORT_TOKEN = 12  # the longest exact token a shortened name keeps as it is
_SAFE = re.compile(r"[^A-Za-z0-9.-]+")
_LAWS = {"paper-B": "paperB", "prop1-bounded": "bounded"}
_GUARDS = {"projection": "gproj", "sigma": "gsigma", "deadzone": "gdeadzone"}
_DELTAS = {"adversarial": "dadv", "sin": "dsin"}


def _hash(text: str, n: int = 8) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:n]


def _num(v: Any) -> str:
    """A float written exactly and file-system-safe: repr, no ``.0``/``+``, ``m`` for minus."""
    r = repr(float(v))
    if r.endswith(".0"):
        r = r[:-2]
    return r.replace("+", "").replace("-", "m")


def _nums(values: Any) -> str:
    return "-".join(_num(v) for v in np.asarray(values, dtype=float).reshape(-1))


def _word(text: str) -> str:
    """A free-form name (a peer, a model stem): its safe characters, and a hash when any
    character had to go (so two names that differ only there stay apart)."""
    safe = _SAFE.sub("", text)[:24]
    return safe if safe == text else f"{safe}-{_hash(text, 6)}"


def _model_key(model: str | Path) -> str:
    """The model's resolved path and the digest of its content: an edited file gets a new
    name (its ``<include>`` files are not read; the path alone if it cannot be read)."""
    p = Path(model).resolve()
    try:
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError:
        digest = ""
    return f"{p}:{digest}"


def _reference(spec: Any) -> str:
    if not isinstance(spec, str):  # a Trajectory object
        return f"ref{type(spec).__name__.lower()}-{_hash(repr(spec))}"
    shape, _, args = spec.strip().partition(":")
    return "-".join([_word(shape), *(_num(a) for a in args.split(",") if args)])


def _delta(spec: Any) -> str:
    if not isinstance(spec, str):  # a DeltaProfile object
        return f"d{type(spec).__name__.lower()}-{_hash(repr(spec))}"
    if spec in _DELTAS:
        return _DELTAS[spec]
    return "d" + _nums([float(p) for p in spec.split(",")])


def _faults(specs: Any) -> list[str]:
    from clfadapt.sim.faults import FaultKind, MotorFault, parse_fault

    parsed = [f if isinstance(f, MotorFault) else parse_fault(str(f), 99) for f in specs]
    out = []
    for f in sorted(parsed, key=lambda f: (f.t, f.motor)):
        what = f"gain{_num(f.gain)}at" if f.kind is FaultKind.GAIN else f.kind.value
        out.append(f"m{f.motor}{what}{_num(f.t)}")
    return out


# Scenario field -> its tokens for a value other than the default (case and plant: always).
_TOKENS: dict[str, Any] = {
    "law": lambda v: [_LAWS.get(v, "law" + _word(v))],
    "robust": lambda v: ["rob" + _word(v)],
    "delta": lambda v: [_delta(v)],
    "duration": lambda v: ["dur" + _num(v)],
    "dt": lambda v: ["dt" + _num(v)],
    "gamma": lambda v: ["gamma" + _num(v)],
    "torque_bound": lambda v: ["tb" + _num(v)],
    "x0": lambda v: ["x" + _nums(v)],
    "fault_nan_at": lambda v: ["nan" + _num(v)],
    "friction": lambda v: ["nofric"],
    "compensate": lambda v: ["nocomp"],
    "v_eps": lambda v: ["veps" + _num(v)],
    "C": lambda v: ["c" + _nums(v)],
    "extra": lambda v: ["extra" + _hash(repr(sorted(v.items())))],
    "faults": _faults,
    "fault_mode": lambda v: [_word(str(getattr(v, "value", v)))],
    "torque_limit": lambda v: ["lim" + _num(v)],
    "reference": lambda v: [_reference(v)],
    "noise": lambda v: ["noise" + _nums(v)],
    "encoder": lambda v: [f"enc{int(v)}"],
    "encoder_tau": lambda v: ["enctau" + _num(v)],
    "seed": lambda v: ["seed" + str(int(v)).replace("-", "m")],
    "adapt_guard": lambda v: [_GUARDS.get(v, "guard" + _word(v))],
    "chat_bound": lambda v: ["cb" + _num(v)],
    "sigma": lambda v: ["sig" + _num(v)],
    "deadzone": lambda v: ["dz" + _num(v)],
    "payload": lambda v: ["pay" + _nums(v)],
    "model_error": lambda v: ["me" + _num(v)],
    "boundary_layer": lambda v: ["bl" + _num(v)],
    "detect_identify": lambda v: ["noident"],
    "quantized_friction": lambda v: ["smoothfric"],
    "anti_windup": lambda v: ["windup"],
    "governor": lambda v: ["gov"],
    "estimator": lambda v: ["est" + _word(v)],
    "rms_window": lambda v: ["rms" + _nums(v)],
}

# Scenario field -> its readable token in a shortened name (the digest holds the exact value),
# in the order a shortened name lists them; the peer and the model come from scenario_tag's
# keywords. A field not here shows its exact tokens when they are short.
_READABLE: dict[str, Any] = {
    "peer": lambda v: ["peer-" + _word(v)],
    "law": lambda v: [_LAWS.get(v, "law" + _word(v))],
    "reference": lambda v: [_word(v.strip().partition(":")[0]) if isinstance(v, str)
                            else "ref" + type(v).__name__.lower()],
    "faults": _faults,
    "fault_mode": lambda v: [_word(str(getattr(v, "value", v)))],
    "estimator": lambda v: [_word(v)],
    "noise": lambda v: ["noise"],
    "encoder": lambda v: [f"enc{int(v)}"],
    "adapt_guard": lambda v: [_GUARDS.get(v, "guard" + _word(v))],
    "torque_limit": lambda v: ["lim" + _num(v)],
    "payload": lambda v: ["pay" + _num(v[0])],
    "model_error": lambda v: ["me" + _num(v)],
    "model": lambda v: ["model-" + _word(Path(v).stem)],
}


def _same(a: Any, b: Any) -> bool:
    """Whether a field's value is its default (so it adds no token)."""
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and bool(np.array_equal(a, b))
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return False


def _options(sc: Any, peer: str | None, model: str | Path | None,
             log_every: int) -> list[tuple[str, Any, list[str]]]:
    """(field, value, exact tokens) of every option of the run that is not its default: the
    reference first (what a tracking run does), then Scenario's fields in order, then the
    peer, the model and --log-every."""
    from clfadapt.run.scenarios import Scenario

    default = Scenario()
    out: list[tuple[str, Any, list[str]]] = []
    order = sorted(fields(Scenario), key=lambda f: f.name != "reference")
    for f in order:
        if f.name in ("case", "plant"):
            continue
        value, base = getattr(sc, f.name), getattr(default, f.name)
        if _same(value, base) or (f.name == "faults" and not value):
            continue
        if f.name not in _TOKENS:  # a field added later: still in the name, by its hash
            out.append((f.name, value, [f"{_SAFE.sub('', f.name).lower()}{_hash(repr(value))}"]))
            continue
        out.append((f.name, value, _TOKENS[f.name](value)))
    if peer is not None:
        out.append(("peer", peer, ["peer-" + _word(peer)]))
    if model is not None:
        out.append(("model", model,
                    [f"model-{_word(Path(model).stem)}-{_hash(_model_key(model))}"]))
    if log_every != 1:
        out.append(("log_every", log_every, [f"every{int(log_every)}"]))
    return out


def scenario_tag(sc: Any, *, peer: str | None = None, model: str | Path | None = None,
                 log_every: int = 1) -> str:
    """``<case>_<plant>[_<token>...]`` of scenario ``sc`` (a
    :class:`~clfadapt.run.scenarios.Scenario`), a peer controller, an MJCF model path and
    the recording's ``--log-every``: the exact name of the module docstring (any length)."""
    tokens = [_word(sc.case), _word(sc.plant)]
    for _, _, exact in _options(sc, peer, model, log_every):
        tokens.extend(exact)
    return "_".join(tokens)


def _readable(sc: Any, peer: str | None, model: str | Path | None,
              log_every: int) -> list[str]:
    """The tokens a shortened name may show, first those of :data:`_READABLE` in its order,
    then the short exact tokens of the other options."""
    opts = _options(sc, peer, model, log_every)
    rank = {name: i for i, name in enumerate(_READABLE)}
    first = sorted((o for o in opts if o[0] in rank), key=lambda o: rank[o[0]])
    rest = [tok for name, _, exact in opts if name not in rank for tok in exact
            if len(tok) <= _SHORT_TOKEN]
    return [tok for name, value, _ in first for tok in _READABLE[name](value)] + rest


def default_recording(sc: Any, *, peer: str | None = None, model: str | Path | None = None,
                      log_every: int = 1, directory: Path = Path("runs")) -> Path:
    """``directory/paper_<tag>.rrd``, at most :data:`MAX_NAME` characters long: the exact
    name when it fits, else the shortened one of the module docstring."""
    name = f"paper_{scenario_tag(sc, peer=peer, model=model, log_every=log_every)}.rrd"
    if len(name) <= MAX_NAME:
        return directory / name
    tail = f"_h{_hash(name, DIGEST)}.rrd"
    head = "_".join(["paper", _word(sc.case), _word(sc.plant)])[:MAX_NAME - len(tail)]
    for tok in _readable(sc, peer, model, log_every):
        if len(head) + 1 + len(tok) + len(tail) <= MAX_NAME:
            head += "_" + tok
    return directory / (head + tail)
