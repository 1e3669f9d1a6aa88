"""Exception hierarchy. Every error raised on purpose by clfadapt derives from ClfadaptError.

Errors about bad values also subclass :class:`ValueError` (python-control style), so callers
that only know the standard library can still catch them.
"""

from __future__ import annotations


class ClfadaptError(Exception):
    """Root of every error that clfadapt raises on purpose."""


class ShapeError(ClfadaptError, ValueError):
    """A callable returned an array of the wrong shape (message names the function and shapes)."""


class NotPositiveDefiniteError(ClfadaptError, ValueError):
    """A matrix that must be symmetric positive definite is not."""


class SynthesisError(ClfadaptError, ValueError):
    """A condition of Proposition 2 failed (A1* not Hurwitz, det g~ = 0, P not > 0)."""


class ConfigurationError(ClfadaptError, ValueError):
    """Bad user input: unknown case or variant name, non-positive time step, delta out of bounds."""


class ModelError(ClfadaptError, ValueError):
    """An MJCF file is missing, malformed, or lacks an expected joint, actuator or site."""


class SingularConfigurationError(ClfadaptError, ValueError):
    """The mechanism is at or near a singularity (cond(J) too large, or target unreachable)."""


class DivergenceError(ClfadaptError, RuntimeError):
    """A simulation produced NaN/Inf or a runaway state; carries the sim time it happened."""

    def __init__(self, message: str, t: float) -> None:
        super().__init__(message)
        self.t = t
