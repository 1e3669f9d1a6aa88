"""3-D references for a robot with a 3-D task (``--model ... --axes xyz``).

- ``circle3:R,F,TILT``: the circle of :class:`~clfadapt.sim.references.Circle` (radius R [m],
  F [Hz], the same ramped phase, through the start at rest), in the plane through the start
  tilted by TILT [deg] about the x axis: x_d = R (cos th - 1, sin th cos a, sin th sin a),
  a = TILT. TILT = 0 is the horizontal ``circle:R,F``; 90 a vertical circle in (x, z).
- ``minjerk3:DX,DY,DZ,T``: the minimum-jerk move by (DX, DY, DZ) [m] in T [s], then hold.

Each has ``full_nd(t) -> (x_d, xdot_d, xddot_d)`` (3,) each, relative to the start, with
x_d, xdot_d and xddot_d continuous and zero velocity and acceleration at t = 0, as the
planar ones. The 2-D specs (``circle:R,F`` and the others) are embedded in the horizontal
plane through the start by the arm loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.sim.references import REFERENCE_SPECS, _phase, _s, parse_reference

__all__ = ["REFERENCE_SPECS_3D", "Circle3", "MinJerk3", "parse_reference_nd"]

REFERENCE_SPECS_3D = "circle3:R,F,TILT or minjerk3:DX,DY,DZ,T"


@dataclass(frozen=True)
class Circle3:
    """The tilted circle of the module docstring."""

    R: float
    F: float
    TILT: float

    @property
    def spec(self) -> str:
        return f"circle3:{self.R:g},{self.F:g},{self.TILT:g}"

    def full_nd(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        th, w, al = _phase(t, self.F)
        c, s = math.cos(th), math.sin(th)
        R = self.R
        a = math.radians(self.TILT)
        e = np.array([0.0, math.cos(a), math.sin(a)])  # the circle's second axis
        ex = np.array([1.0, 0.0, 0.0])
        w2 = w * w
        x = R * (c - 1.0) * ex + R * s * e
        v = -R * s * w * ex + R * c * w * e
        acc = -R * (c * w2 + s * al) * ex + R * (c * al - s * w2) * e
        return x, v, acc


@dataclass(frozen=True)
class MinJerk3:
    """The 3-D minimum-jerk move of the module docstring."""

    DX: float
    DY: float
    DZ: float
    T: float

    @property
    def spec(self) -> str:
        return f"minjerk3:{self.DX:g},{self.DY:g},{self.DZ:g},{self.T:g}"

    def full_nd(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = self.T
        s0, s1, s2 = _s(t / T)
        D = np.array([self.DX, self.DY, self.DZ])
        return D * s0, D * (s1 / T), D * (s2 / (T * T))


_SHAPES = {"circle3": (Circle3, ("R", "F", "TILT"), {"R", "F"}),
           "minjerk3": (MinJerk3, ("DX", "DY", "DZ", "T"), {"T"})}


def parse_reference_nd(spec: str | None, m: int) -> object | None:
    """The reference of ``spec`` for an m-axis task: a 3-D one above (m = 3 only), else
    :func:`~clfadapt.sim.references.parse_reference`'s; None for ``point``.

    Raises:
        ConfigurationError: one line, for a malformed spec or a 3-D one on a 2-D task.
    """
    if spec is None:
        return None
    text = str(spec).strip()
    shape, sep, args = text.partition(":")
    if shape not in _SHAPES:
        try:
            return parse_reference(text)
        except ConfigurationError as exc:
            if "unknown reference" in str(exc):
                raise ConfigurationError(f"unknown reference {text!r} (choose from "
                                         f"{REFERENCE_SPECS}; on a 3-D task also "
                                         f"{REFERENCE_SPECS_3D})") from None
            raise
    cls, names, positive = _SHAPES[shape]
    if m != 3:
        raise ConfigurationError(f"reference {text!r} is 3-D: it needs --axes xyz")
    form = f"{shape}:{','.join(names)}"
    try:
        values = [float(p) for p in args.split(",")] if sep else []
    except ValueError:
        raise ConfigurationError(f"malformed reference {text!r}: expected {form} with "
                                 "numbers") from None
    if len(values) != len(names) or not all(math.isfinite(v) for v in values):
        raise ConfigurationError(f"malformed reference {text!r}: expected {form} with "
                                 f"{len(names)} finite numbers")
    for name, v in zip(names, values, strict=True):
        if name in positive and not v > 0.0:
            raise ConfigurationError(f"reference {text!r}: {name} must be positive, got {v:g}")
    if shape == "minjerk3" and values[3] < 1e-3:
        raise ConfigurationError(f"reference {text!r}: T must be at least 1 ms")
    return cls(*values)
