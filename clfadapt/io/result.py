"""Simulation results (python-control style: arrays t, x, u) and their metrics."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np


class Metrics(NamedTuple):
    """Scalar figures of one run."""

    settle_2pct_s: float  # first time after which |x| < 2% |x(0)| for good [s]; nan if never
    iae: float  # integral of |x| dt (Euclidean norm of the full state)
    effort: float  # integral of |tau|^2 dt
    peak_tau: float  # max over t of the Euclidean norm |tau(t)|
    final_norm: float  # |x(t_end)|
    max_w_rise: float  # largest W(t_{i+1}) - W(t_i); <= 0 means W never rose
    saturated_fraction: float  # share of samples where the torque bound scaled tau down


def settling_time(t: np.ndarray, norm: np.ndarray, fraction: float = 0.02) -> float:
    """First time after which ``norm`` stays below ``fraction * norm[0]``.

    nan if it never gets there, or only at the final sample (nothing shows that it stays).
    """
    if norm[0] == 0.0:
        return float(t[0])  # started at the origin
    above = np.flatnonzero(norm >= fraction * norm[0])
    if above.size == 0:
        return float(t[0])
    last = int(above[-1])
    # below the band only at the final sample (or never): no evidence that it stays there
    return float("nan") if last >= t.size - 2 else float(t[last + 1])


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.trapezoid(y, t)) if t.size > 1 else 0.0


@dataclass
class SimulationResult:
    """What happened in one run. Sample i holds the state at t[i] and the controller's output
    computed from it (the torque applied over [t[i], t[i+1]) on sample-and-hold plants).

    Attributes:
        t: sample times [s]  # (N,)
        x: state (X1, X2)  # (N, 4)
        tau: actuator torques  # (N, k)
        c_hat: estimate of C  # (N, 2, 2)
        V, W, a, beta: CLF, Lyapunov function of Theorem 1, Sontag's a and beta  # (N,)
        saturated: the torque bound was active  # (N,) bool
        c_true: the true C  # (2, 2)
        status: "completed", "diverged", "error" or "interrupted".
        message: what happened and when, for any status but "completed".
        extras: plant-specific per-sample arrays (e.g. loop-closure residual, chain points).
        meta: the run's settings.
        precomputed: the run's metrics, when the arrays hold only part of it (a streamed run:
            ``clfadapt.io.metrics.RunningMetrics``, over every sample); None: computed from
            the arrays.
        figures: the summary's other figures over every sample
            (:class:`clfadapt.io.metrics.Figures`); None: :func:`clfadapt.io.metrics.figures_of`
            computes them from the arrays.
    """

    t: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    c_hat: np.ndarray
    V: np.ndarray
    W: np.ndarray
    a: np.ndarray
    beta: np.ndarray
    saturated: np.ndarray
    c_true: np.ndarray
    status: str = "completed"
    message: str = ""
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    precomputed: Metrics | None = None
    figures: Any = None  # clfadapt.io.metrics.Figures the loop accumulated, or None

    @property
    def u(self) -> np.ndarray:
        """Alias of tau (python-control's name for the input)."""
        return self.tau

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def metrics(self) -> Metrics:
        if self.precomputed is not None:
            return self.precomputed
        if self.t.size == 0:
            nan = float("nan")
            return Metrics(nan, nan, nan, nan, nan, nan, nan)
        norm = np.linalg.norm(self.x, axis=1)
        tau_norm = np.linalg.norm(self.tau, axis=1)
        rise = float(np.max(np.diff(self.W))) if self.W.size > 1 else 0.0
        return Metrics(
            settle_2pct_s=settling_time(self.t, norm),
            iae=_trapezoid(norm, self.t),
            effort=_trapezoid(tau_norm**2, self.t),
            peak_tau=float(np.max(tau_norm)) if tau_norm.size else 0.0,
            final_norm=float(norm[-1]),
            max_w_rise=rise,
            saturated_fraction=float(np.mean(self.saturated)) if self.saturated.size else 0.0,
        )

    def save_npz(self, path: str | Path, *, exact: bool = False) -> None:
        """Write t (N,), x (N,4), c_hat (N,2,2), tau (N,k), V (N,), W (N,) and the rest.

        Besides the arrays (and ``extras`` under their own names) it stores ``status``,
        ``message`` and ``meta`` (as JSON text), so that :meth:`load_npz` gives the result back.

        Atomically: to a temporary file beside ``path``, renamed onto it once complete (an
        existing file stays as it was if the write fails). Like ``numpy.savez``, a name that
        does not end in ``.npz`` gets it appended (:func:`clfadapt.io.outputs.npz_path`),
        unless ``exact`` (the path a preflight resolved, e.g. the target of a link).
        """
        from clfadapt.io.outputs import atomic_write, npz_path

        clash = sorted(set(self.extras) & set(NPZ_KEYS))
        if clash:
            raise ValueError(f"extras may not be named {', '.join(clash)} (reserved npz keys)")
        with atomic_write(path if exact else npz_path(path)) as f:
            self._savez(f)

    def _savez(self, f: Any) -> None:
        np.savez(
            f,
            t=self.t,
            x=self.x,
            c_hat=self.c_hat,
            tau=self.tau,
            V=self.V,
            W=self.W,
            a=self.a,
            beta=self.beta,
            saturated=self.saturated,
            c_true=self.c_true,
            status=np.array(self.status),
            message=np.array(self.message),
            meta=np.array(json.dumps(self.meta, default=_json_default)),
            **self.extras,
        )

    @classmethod
    def load_npz(cls, path: str | Path) -> SimulationResult:
        """The result that :meth:`save_npz` wrote to ``path`` (see :func:`load_npz`)."""
        return load_npz(path)


ARRAY_KEYS = ("t", "x", "c_hat", "tau", "V", "W", "a", "beta", "saturated", "c_true")
NPZ_KEYS = (*ARRAY_KEYS, "status", "message", "meta")


def _json_default(v: Any) -> Any:
    """meta values JSON cannot hold: arrays as lists, NumPy scalars as numbers, else str."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return str(v)


def load_npz(path: str | Path) -> SimulationResult:
    """Read a :meth:`SimulationResult.save_npz` file back: the inverse of ``save_npz``.

    Every array comes back as it was saved (dtype and shape), the keys that are not
    SimulationResult fields as ``extras``. ``status``, ``message`` and ``meta`` come back when
    the file has them (files written before they were stored get "completed", "" and {});
    meta went through JSON, so arrays in it come back as lists and other objects as their str.
    Raises KeyError naming the missing arrays if the file lacks any of ``ARRAY_KEYS``.
    """
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in ARRAY_KEYS if k not in z.files]
        if missing:
            raise KeyError(f"{path}: missing key(s) {', '.join(missing)} (has: "
                           f"{', '.join(z.files)})")
        arrays = {k: z[k] for k in ARRAY_KEYS}
        extras = {k: z[k] for k in z.files if k not in NPZ_KEYS}
        status = str(z["status"]) if "status" in z.files else "completed"
        message = str(z["message"]) if "message" in z.files else ""
        meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
    return SimulationResult(**arrays, status=status, message=message, extras=extras, meta=meta)
