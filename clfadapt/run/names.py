"""Default output names of ``sims/paper.py``: one name per scenario, never shared by two.

``runs/paper_<case>_<plant>[_<token>...].rrd``: the plain run keeps its short name
(``runs/paper_C1_manipulator.rrd``); every option that changes the run and differs from its
default adds one token, in a fixed order, e.g. ``--reference circle:0.03,0.5 --fault
motor1:off@5`` gives ``paper_C1_manipulator_circle-0.03-0.5_m1off5.rrd``.

Why the names never collide: a token is a key (a fixed word, one per option) and the option's
value; numbers are written exactly (``repr`` of the float, so 0.1 and 0.1000001 differ), with
``m`` for a minus sign and ``-`` between the numbers of one option, so a token never holds
``_``, and no key followed by a value reads as another key's token. Names are lowercase apart
from the case (``C1``), the plant and ``paperB`` (so they differ on case-insensitive file
systems too), use only ``[A-Za-z0-9.-]`` and ``_``, and stay under 200 characters: a longer
one keeps its first 160 and ends with a 16-hex-digit hash of the whole (then only the hash
tells two names apart). An MJCF ``--model`` is named by its stem and a hash of its resolved
path. ``--npz``, ``--out``, ``--no-record`` and ``--spawn`` change no run and are not in the
name; ``--log-every`` changes the recording and is.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MAX_NAME", "default_recording", "scenario_tag"]

MAX_NAME = 200  # characters of a file name, the suffix included
_KEEP = 160  # characters kept before the hash of a name that would be longer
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


def scenario_tag(sc: Any, *, peer: str | None = None, model: str | Path | None = None,
                 log_every: int = 1) -> str:
    """``<case>_<plant>[_<token>...]`` of scenario ``sc`` (a
    :class:`~clfadapt.run.scenarios.Scenario`), a peer controller, an MJCF model path and
    the recording's ``--log-every``; the module docstring says how it is built."""
    from clfadapt.run.scenarios import Scenario

    default = Scenario()
    tokens = [_word(sc.case), _word(sc.plant)]
    # the reference first (what a tracking run does), then the fields in Scenario's order
    order = sorted(fields(Scenario), key=lambda f: f.name != "reference")
    for f in order:
        if f.name in ("case", "plant"):
            continue
        value, base = getattr(sc, f.name), getattr(default, f.name)
        if _same(value, base) or (f.name == "faults" and not value):
            continue
        if f.name not in _TOKENS:  # a field added later: still in the name, by its hash
            tokens.append(f"{_SAFE.sub('', f.name).lower()}{_hash(repr(value))}")
            continue
        tokens.extend(_TOKENS[f.name](value))
    if peer is not None:
        tokens.append("peer-" + _word(peer))
    if model is not None:
        tokens.append(f"model-{_word(Path(model).stem)}-{_hash(str(Path(model).resolve()))}")
    if log_every != 1:
        tokens.append(f"every{int(log_every)}")
    return "_".join(tokens)


def default_recording(sc: Any, *, peer: str | None = None, model: str | Path | None = None,
                      log_every: int = 1, directory: Path = Path("runs")) -> Path:
    """``directory/paper_<tag>.rrd``, at most :data:`MAX_NAME` characters long."""
    name = f"paper_{scenario_tag(sc, peer=peer, model=model, log_every=log_every)}.rrd"
    if len(name) > MAX_NAME:
        name = f"{name[:_KEEP]}_h{_hash(name, 16)}.rrd"
    return directory / name
