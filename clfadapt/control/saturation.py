"""The torque bound: the only place it is validated and applied.

A bound scales the whole torque vector, ``u -> u / max_i(|u_i| / b_i)`` when that ratio
exceeds 1. Keeping the direction keeps ``u`` along ``-(L_g V)^T`` for Sontag's law, so
``L_g V u <= 0`` still holds (only its size shrinks); clipping each entry would change the
direction. Where the law's ``a > 0`` is possible on ``{L_g V = 0}`` (the paper-B variant), a
bound is what keeps the torque finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clfadapt.errors import ConfigurationError, ShapeError

__all__ = ["TorqueBound", "apply_torque_bound", "check_torque_bound"]


@dataclass(frozen=True)
class TorqueBound:
    """A per-actuator torque bound [N m]: one value for every actuator, or one each.

    Attributes:
        limits: the bound, a positive float or a tuple of k positive floats.
    """

    limits: float | tuple[float, ...]

    @classmethod
    def parse(cls, bound: float | np.ndarray | TorqueBound | None,
              k: int | None = None) -> TorqueBound | None:
        """Validate a bound: None (unbounded), a scalar, or (k,) values, all > 0 and finite.

        Raises:
            ConfigurationError: a value is not positive and finite.
            ShapeError: a vector bound does not have k entries.
        """
        if bound is None or isinstance(bound, TorqueBound):
            if isinstance(bound, TorqueBound) and k is not None:
                bound.check_size(k)
            return bound
        try:
            b = np.asarray(bound, dtype=float)
        except (TypeError, ValueError):
            raise ConfigurationError(f"torque bound must be a number, got {bound!r}") from None
        if not np.all(np.isfinite(b)) or not np.all(b > 0.0):
            raise ConfigurationError(f"torque bound must be positive, got {bound}")
        if b.ndim == 0 or b.size == 1:
            return cls(float(b.reshape(-1)[0]))
        if b.ndim != 1:
            raise ShapeError(f"torque bound must be a scalar or a vector, got shape {b.shape}")
        tb = cls(tuple(float(v) for v in b))
        if k is not None:
            tb.check_size(k)
        return tb

    @property
    def is_scalar(self) -> bool:
        return not isinstance(self.limits, tuple)

    def check_size(self, k: int) -> None:
        """ShapeError unless the bound fits k actuators."""
        if not self.is_scalar and len(self.limits) != k:  # type: ignore[arg-type]
            raise ShapeError(f"torque bound has {len(self.limits)} entries, "  # type: ignore[arg-type]
                             f"expected {k}")

    def max(self) -> float:
        """The largest bound [N m]."""
        return self.limits if self.is_scalar else max(self.limits)  # type: ignore[return-value,arg-type]

    def vector(self, k: int) -> np.ndarray:
        """The bound as (k,) [N m]."""
        self.check_size(k)
        return np.full(k, self.limits) if self.is_scalar else np.array(self.limits)

    def scale(self, tau: list[float]) -> tuple[list[float], bool]:
        """(bounded tau, saturated) on Python floats (the controllers' hot path)."""
        lim = self.limits
        if isinstance(lim, tuple):
            if len(lim) != len(tau):
                raise ShapeError(f"torque bound has {len(lim)} entries, tau has {len(tau)}")
            ratio = max(abs(t) / b for t, b in zip(tau, lim, strict=True))
        else:
            ratio = max(abs(t) for t in tau) / lim
        if ratio > 1.0:
            return [t / ratio for t in tau], True
        return tau, False

    def apply(self, u: np.ndarray) -> tuple[np.ndarray, bool]:
        """(bounded u, saturated) for a numpy vector u  # (k,)."""
        ratio = float(np.max(np.abs(u) / self.vector(u.shape[0])))
        if ratio > 1.0:
            return u / ratio, True
        return u, False


def check_torque_bound(bound: float | np.ndarray | None, k: int) -> TorqueBound | None:
    """:meth:`TorqueBound.parse` for k actuators."""
    return TorqueBound.parse(bound, k)


def apply_torque_bound(u: np.ndarray, bound: TorqueBound | None) -> tuple[np.ndarray, bool]:
    """Scale u uniformly so that |u_i| <= bound_i (no-op for None); returns (u, saturated)."""
    if bound is None:
        return u, False
    return bound.apply(u)
