"""Robust terms rho(x) that bound L_e V delta over the admissible set of delta (property (7)).

Theorem 1 needs rho(x) >= L_e V delta(x) for every admissible delta. Three variants:

- ``worst-case`` (default): the supremum over the set, which satisfies (7) by construction.
  Box (eq. 17): sum_i |(L_e V)_i| |n_i(x)|. Ball (eq. 4): |L_e V| |n(x)|.
- ``paper``: L_e V n(x) as printed. It does NOT satisfy (7) for a sign-indefinite delta
  (delta = -N is a counter-example), so W can rise.
- ``none``: rho = 0.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import TypeVar

import numpy as np

from clfadapt.control.system import DeltaSet
from clfadapt.errors import ConfigurationError

E = TypeVar("E", bound=Enum)


def parse_enum(cls: type[E], name: str | E, what: str) -> E:
    """The member of ``cls`` whose value is ``name``; unknown names raise ConfigurationError."""
    if isinstance(name, cls):
        return name
    for member in cls:
        if member.value == name:
            return member
    choices = ", ".join(str(m.value) for m in cls)
    raise ConfigurationError(f"unknown {what} {name!r} (choose from {choices})")


class RobustTerm(Enum):
    """Name of a robust-term variant."""

    WORST_CASE = "worst-case"
    PAPER = "paper"
    NONE = "none"

    @classmethod
    def parse(cls, name: str | RobustTerm) -> RobustTerm:
        """Look a variant up by name; unknown names raise ConfigurationError."""
        return parse_enum(cls, name, "robust term")


def robust_term(kind: RobustTerm, LeV: np.ndarray, nx: np.ndarray, delta_set: DeltaSet) -> float:
    """rho(x) for L_e V  # (q,) and the bound n(x)  # (q,)."""
    if kind is RobustTerm.NONE:
        return 0.0
    if kind is RobustTerm.PAPER:
        return float(LeV @ nx)
    if delta_set is DeltaSet.BOX:
        return float(np.abs(LeV) @ np.abs(nx))
    return math.sqrt(float(LeV @ LeV) * float(nx @ nx))


def worst_case_delta(LeV: np.ndarray, nx: np.ndarray, delta_set: DeltaSet) -> np.ndarray:
    """The admissible delta that maximises L_e V delta (the adversary of the tests)  # (q,)."""
    if delta_set is DeltaSet.BOX:
        return np.sign(LeV) * np.abs(nx)
    norm = math.sqrt(float(LeV @ LeV))
    if norm == 0.0:
        return np.zeros_like(nx)
    return LeV * (math.sqrt(float(nx @ nx)) / norm)
