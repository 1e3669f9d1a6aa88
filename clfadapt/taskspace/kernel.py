"""What a task-space law returns and the float-kernel protocols the hot loops call.

A law is evaluated every physics step; on a 2-DOF task space every numpy call costs more than
the arithmetic, so the loops call a law's *float kernel*: Python floats and nested lists in,
a tuple of floats out. Two entries share one return convention:

- ``law_floats(x1x, x1y, x2x, x2y, M, J, bias, c11, c12, c21, c22)`` (:class:`FloatKernel`):
  regulation, x_d constant;
- ``track_floats(x1x, x1y, x2x, x2y, vdx, vdy, adx, ady, M, J, bias, c11, c12, c21, c22)``
  (:class:`~clfadapt.taskspace.tracking.TrackingKernel`): with the reference's velocity and
  acceleration.

Both return ``(tau (k,), d11, d12, d21, d22, V, a, beta, saturated)`` with
``Chat' = [[d11, d12], [d21, d22]]``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = ["FloatKernel", "LawFloats", "TaskSpaceOutput", "float_kernel"]


class TaskSpaceOutput(NamedTuple):
    """One evaluation of the task-space controller."""

    tau: np.ndarray  # (k,) actuator torques
    c_hat_dot: np.ndarray  # (2, 2) adaptation rate Chat'
    V: float  # CLF value
    a: float  # Sontag's a
    beta: float  # |L_g V|^2
    saturated: bool  # the torque bound scaled tau down


LawFloats = Callable[..., tuple[list[float], float, float, float, float, float, float, float,
                                bool]]
"""(x1x, x1y, x2x, x2y, M, J, bias, c11, c12, c21, c22)
-> (tau, d11, d12, d21, d22, V, a, beta, saturated), with Chat' = [[d11, d12], [d21, d22]]."""


@runtime_checkable
class FloatKernel(Protocol):
    """A controller whose law can also run on Python floats, for the hot loops.

    ``law_floats(x1x, x1y, x2x, x2y, M, J, bias, c11, c12, c21, c22)`` takes the state,
    ``M`` (2, 2), ``J`` (k, 2) and ``bias`` (2,) as nested lists and Chat's entries, and returns
    ``(tau (k,), d11, d12, d21, d22, V, a, beta, saturated)`` with
    ``Chat' = [[d11, d12], [d21, d22]]`` (for the paper's law ``Chat' = r X2^T``). A class
    that implements it promises that ``__call__`` gives the
    same numbers (``tests/test_hot_path.py`` checks it bit for bit for
    :class:`TaskSpaceController`). The loops choose it through :func:`float_kernel`, never by
    looking at which methods a class overrides: a subclass that changes ``__call__`` must
    change ``law_floats`` too, or set ``law_floats = None`` to opt out.
    """

    law_floats: LawFloats


def float_kernel(controller: object) -> LawFloats | None:
    """The controller's float kernel (:class:`FloatKernel`), or None if it offers none."""
    law = getattr(controller, "law_floats", None)
    return law if callable(law) else None


