"""Mutation testing by hand: a curated list of one-line bugs, and a runner that applies each to
a temporary copy of the repository and runs the tests that cover the mutated module.

A benchmark (``scripts/mutation.py``), not part of the test suite: it measures whether the
tests catch the bugs that matter here (signs, factors, transposes, dropped terms, off-by-one
steps, swapped indices, wrong thresholds, a log shifted by a sample).

Each :class:`Mutant` names a file, an exact snippet of it, its replacement, the test files to
run and what the bug means. The runner

- checks that the snippet occurs exactly once in the file: a mutant whose snippet is missing
  (the code moved on) is reported ``stale``, one that occurs several times ``ambiguous``; neither
  is skipped silently;
- copies the package, the tests, the scripts, the models and the project files to a temporary
  directory (the working tree is never edited, so an interrupted run cannot leave a mutant
  behind), applies the mutant there and runs ``pytest -x -q -p no:cacheprovider`` on the
  mutant's test files with ``PYTHONPATH`` and ``--rootdir`` on the copy;
- reports ``killed`` (with the first failing test, parsed from pytest's output),
  ``survived`` or ``timeout``.

:func:`self_check` shows that it is the copy that is tested: the unmutated copy passes, a
deliberately broken copy fails, and ``import clfadapt`` in the copy's environment resolves to
the copy.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from .armbreadth import ARMBREADTH_MUTANTS
from .armprobe import ARMPROBE_MUTANTS
from .arms import ARM_MUTANTS
from .compiled import COMPILED_MUTANTS
from .layer import LAYER_MUTANTS
from .modules import LAW_REG_WC, MODULE_MUTANTS
from .planar25 import P25_MUTANTS
from .probeleak_kernel import PROBELEAK_KERNEL_MUTANTS
from .r28_identify import R28_MUTANTS
from .round3 import ROUND3_MUTANTS
from .sweep25 import SWEEP25_MUTANTS
from .tv24_quantized import TV24_MUTANTS
from .whole39 import WHOLE39_MUTANTS

ROOT = Path(__file__).resolve().parents[2]
COPIED = ("clfadapt", "tests", "sims", "scripts", "models", "pyproject.toml", "README.md",
          "docs")
STATUSES = ("killed", "survived", "timeout", "stale", "ambiguous", "error")


@dataclass(frozen=True)
class Mutant:
    """One bug: replace ``original`` (exactly once in ``file``) by ``replacement``."""

    name: str
    file: str  # relative to the repository root
    original: str
    replacement: str
    tests: tuple[str, ...]  # test files (relative to the root), fastest killer first
    description: str
    origin: str = "new"  # "study": one of the mutants issue 13 names from its earlier study


@dataclass
class Outcome:
    """What happened to one mutant."""

    name: str
    file: str
    status: str
    killed_by: str | None = None
    seconds: float = 0.0
    description: str = ""
    origin: str = "new"
    detail: str = ""
    tests: list[str] = field(default_factory=list)


# -- the test files per module ----------------------------------------------------------------
_LAW = ("tests/test_controller.py", "tests/test_hot_path.py", "tests/test_paper_ode.py")
_LAWK = ("tests/test_law.py", *_LAW)  # the one law against its numpy reference first
_FEEDBACK = ("tests/test_feedback.py", "tests/test_controller.py")
_SAT = ("tests/test_saturation.py", "tests/test_controller.py")
_GENERAL = ("tests/test_controller.py", "tests/test_clf.py", "tests/test_synthesis.py")
_DELTAS = ("tests/test_controller.py", "tests/test_stages.py", "tests/test_hot_path.py",
           "tests/test_paper_ode.py")
_ODE = ("tests/test_paper_ode.py", "tests/test_hot_path.py", "tests/test_peers.py")
_ODE_PLANT = ("tests/test_peers.py", "tests/test_paper_ode.py", "tests/test_hot_path.py")
_ENGINE = ("tests/test_hot_path.py", "tests/test_engine_loop.py", "tests/test_stages.py")
_STAGES = ("tests/test_stages.py", "tests/test_hot_path.py", "tests/test_engine_loop.py")
_RESULT = ("tests/test_result.py", "tests/test_experiments_sweep.py")
_RECORDING = ("tests/test_recording.py", "tests/test_sim_recording.py")
_PM = ("tests/test_engine.py", "tests/test_independent.py", "tests/test_hot_path.py",
       "tests/test_engine_loop.py")
_SWEEP = ("tests/test_experiments_sweep.py", "tests/test_sweep.py")
_PEERS = ("tests/test_peers.py", "tests/test_cli.py")

_C = "clfadapt/"
_LAWF = _C + "taskspace/law.py"
FIRST_ROUND: tuple[Mutant, ...] = (
    # -- the task-space law (taskspace/law.py, track_floats; the regulation form unless named)
    Mutant("law-bias-dropped", _LAWF,
           "        kx = -bx  # the known force -bias - J^T f_nom\n        ky = -by\n",
           "        kx = 0.0  # the known force -bias - J^T f_nom\n        ky = 0.0\n", _LAWK,
           "the Coriolis bias dropped from L_f V (and from the detector's known force)",
           "study"),
    Mutant("law-bias-sign-x", _LAWF,
           "        kx = -bx  # the known force", "        kx = bx  # the known force", _LAWK,
           "the x component of the bias enters with the wrong sign"),
    Mutant("law-w-is-M-v2", _LAWF,
           "        w1 = (m22 * v2 - m12 * v3) / det  # w = M^-1 v2 = (L_e V)^T\n"
           "        w2 = (m11 * v3 - m12 * v2) / det\n",
           "        w1 = m11 * v2 + m12 * v3  # w = M^-1 v2 = (L_e V)^T\n"
           "        w2 = m12 * v2 + m22 * v3\n", _LAWK,
           "w = M v2 instead of M^-1 v2", "study"),
    Mutant("law-Minv-offdiag-sign", _LAWF,
           "        w1 = (m22 * v2 - m12 * v3) / det", "        w1 = (m22 * v2 + m12 * v3) / det",
           _LAWK, "the off-diagonal of M^-1 with the wrong sign in w1"),
    Mutant("law-LfV-swapped", _LAWF,
           "a = v0 * x2x + v1 * x2y + w1 * kx", "a = v0 * x2y + v1 * x2x + w1 * kx", _LAWK,
           "L_f V: v1 . X2 with the components of X2 swapped"),
    Mutant("law-LChatV-sign", _LAWF,
           "            a -= w1 * (c11 * ux", "            a += w1 * (c11 * ux", _LAWK,
           "L_{Chat} V with the wrong sign (+w . Chat u)"),
    Mutant("law-Chat-transposed", _LAWF,
           "(c11 * ux + c12 * uy) + w2 * (c21 * ux + c22 * uy)",
           "(c11 * ux + c21 * uy) + w2 * (c12 * ux + c22 * uy)", _LAWK,
           "Chat^T u instead of Chat u in L_{Chat} V"),
    Mutant("law-robust-N-swapped", _LAWF, LAW_REG_WC,
           LAW_REG_WC.replace("(self._N1 * (u1", "(self._N2 * (u1").replace(
               "+ self._N2 * (u2", "+ self._N1 * (u2"), _LAWK,
           "worst-case rho with N_1 and N_2 swapped"),
    Mutant("law-robust-abs-dropped", _LAWF, LAW_REG_WC,
           LAW_REG_WC.replace("self._N1 * (u1 if u1 >= 0.0 else -u1)", "self._N1 * u1"), _LAWK,
           "worst-case rho: |w_1 u_1| replaced by w_1 u_1 (not a supremum)"),
    Mutant("law-rho-friction-dropped", _LAWF, LAW_REG_WC,
           LAW_REG_WC.replace(" + rho_f)\n", ")\n"), _LAWK,
           "the robust cover rho_f of the friction mismatch dropped"),
    Mutant("law-rho-friction-th", _LAWF,
           "(gj if gj >= 0.0 else -gj) * fc * (1.0 - ath)", "(gj if gj >= 0.0 else -gj) * fc * ath",
           _LAWK, "rho_f uses |tanh| instead of 1 - |tanh| (covers the wrong velocities)"),
    Mutant("law-friction-comp-sign", _LAWF,
           "            kx -= jx * t\n", "            kx += jx * t\n", _LAWK,
           "the friction compensation's x component with the wrong sign"),
    Mutant("law-friction-qd", _LAWF,
           "qd = jx * ux + jy * uy", "qd = jx * ux - jy * uy", _LAWK,
           "joint velocity qd = J u with a wrong sign (both forms)"),
    Mutant("law-paper-rho-sign", _LAWF,
           "a += self._N1 * w1 * ux + self._N2 * w2 * uy",
           "a -= self._N1 * w1 * ux + self._N2 * w2 * uy", _LAWK,
           "the paper's robust term subtracted"),
    Mutant("law-paper-B-factor", _LAWF,
           "a += 2.0 * (x1x * s0 + x1y * s1 + x2x * s2 + x2y * s3)",
           "a += 1.0 * (x1x * s0 + x1y * s1 + x2x * s2 + x2y * s3)", _LAWK,
           "paper-B margin X^T P B X instead of 2 X^T P B X (both forms)"),
    Mutant("law-sontag-branch", _LAWF,
           "p = (a + rr) / beta if a >= 0.0 else beta / (rr - a)",
           "p = (a + rr) / beta if a >= 0.0 else beta / (rr + a)", _LAWK,
           "the inlined Sontag gain's a < 0 branch: beta / (r + a)"),
    Mutant("law-beta-threshold", _LAWF,
           "            if beta <= 0.0:  # Sontag's p_s",
           "            if beta <= 1e-3:  # Sontag's p_s",
           _LAWK, "no torque wherever beta < 1e-3 (a wrong threshold)"),
    Mutant("law-Chat-rate-sign", _LAWF,
           "r1 = -(h11 * w1 + h12 * w2)  # r = -Gamma w",
           "r1 = (h11 * w1 + h12 * w2)  # r = -Gamma w", _LAWK,
           "Chat' first row with the wrong sign"),
    Mutant("law-Chat-rate-transposed", _LAWF,
           "d11, d12, d21, d22 = r1 * ux, r1 * uy, r2 * ux, r2 * uy",
           "d11, d12, d21, d22 = r1 * ux, r2 * ux, r1 * uy, r2 * uy", _LAWK,
           "Chat' = (r u^T)^T: the outer product transposed"),
    Mutant("law-V-factor", _LAWF,
           "V = 0.5 * (v0 * x1x", "V = 0.25 * (v0 * x1x", (*_LAW, "tests/test_law.py"),
           "V = X^T P X / 2 (a factor)"),
    Mutant("law-W-factor", _LAWF,
           "return V + 0.5 * (e11 * (g11 * e11", "return V + 1.0 * (e11 * (g11 * e11",
           (*_LAW, "tests/test_law.py"),
           "W = V + tr(E^T Gamma^-1 E) without the 1/2"),
    # -- the general form (control/) ----------------------------------------------------------
    Mutant("sontag-negative-branch", _C + "control/feedback.py",
           "    return beta / (r - a)\n", "    return beta / (r + a)\n", _FEEDBACK,
           "sontag_gain for a < 0: beta / (r + a)"),
    Mutant("sontag-positive-branch", _C + "control/feedback.py",
           "        return (a + r) / beta\n", "        return (a - r) / beta\n", _FEEDBACK,
           "sontag_gain for a >= 0: (a - r) / beta"),
    Mutant("bound-max-to-min", _C + "control/saturation.py",
           "ratio = max(abs(t) for t in tau) / lim", "ratio = min(abs(t) for t in tau) / lim",
           _SAT, "the scalar torque bound scales by the smallest entry"),
    Mutant("bound-apply-clip", _C + "control/saturation.py",
           "            return u / ratio, True\n",
           "            return np.clip(u, -self.vector(u.shape[0]), "
           "self.vector(u.shape[0])), True\n",
           _SAT, "the numpy bound clips each entry instead of scaling the vector"),
    Mutant("robust-box-abs-dropped", _C + "control/robust.py",
           "return float(np.abs(LeV) @ np.abs(nx))", "return float(LeV @ np.abs(nx))",
           _GENERAL, "the general worst-case box term without |L_e V|"),
    Mutant("worst-delta-sign", _C + "control/robust.py",
           "return np.sign(LeV) * np.abs(nx)", "return -np.sign(LeV) * np.abs(nx)", _GENERAL,
           "worst_case_delta points the wrong way"),
    Mutant("adaptation-transposed", _C + "control/adaptation.py",
           "gamma * np.outer(Vx, Fx)", "gamma * np.outer(Fx, Vx)", _GENERAL,
           "Thetahat' = Gamma (V_x F^T)^T: transposed"),
    Mutant("clf-gradient-factor", _C + "control/clf.py",
           "        return 2.0 * (self.P @ x)\n", "        return self.P @ x\n", _GENERAL,
           "V_x = P x instead of 2 P x"),
    # -- the paper's example (paper/) ---------------------------------------------------------
    Mutant("adversary-d1-sign", _C + "paper/deltas.py",
           "return np.array((math.copysign(n1, w1 * xs[2])",
           "return np.array((-math.copysign(n1, w1 * xs[2])", _DELTAS,
           "AdversarialDelta's d1 with the wrong sign (it helps the controller)", "study"),
    Mutant("adversary-index-swapped", _C + "paper/deltas.py",
           "math.copysign(n2, w2 * xs[3])", "math.copysign(n2, w2 * xs[2])", _DELTAS,
           "AdversarialDelta's d2 from X2_1 instead of X2_2"),
    Mutant("adversary-Minv-dropped", _C + "paper/deltas.py",
           "w1, w2 = a11 * v1 + a12 * v2, a21 * v1 + a22 * v2", "w1, w2 = v1, v2", _DELTAS,
           "AdversarialDelta uses v2 instead of w = M^-1 v2"),
    Mutant("sinusoid-fast-phase", _C + "paper/deltas.py",
           "a2 * sin(o2 * t + p2))", "a2 * sin(o2 * t + p1))", _DELTAS,
           "SinusoidDelta's float fast path uses phase 1 for d2"),
    Mutant("ode-C-transposed", _C + "paper/ode_plant.py",
           "(c21, c22) = self._C\n        fx = d1 * v1 - c11 * v1 - c12 * v2\n"
           "        fy = d2 * v2 - c21 * v1 - c22 * v2\n        if self.friction is not None:\n"
           "            tau = tau - self.friction.torque(self.J @ x2)",
           "(c21, c22) = self._C\n        fx = d1 * v1 - c11 * v1 - c21 * v2\n"
           "        fy = d2 * v2 - c21 * v1 - c22 * v2\n        if self.friction is not None:\n"
           "            tau = tau - self.friction.torque(self.J @ x2)", _ODE_PLANT,
           "the ode plant's C X2 with C_21 in the x row"),
    Mutant("ode-JT-index", _C + "paper/ode_plant.py",
           "            fy += jy * tj\n        (a11, a12), (a21, a22) = self._Minv\n"
           "        return np.array((v1, v2,",
           "            fy += jx * tj\n        (a11, a12), (a21, a22) = self._Minv\n"
           "        return np.array((v1, v2,", _ODE_PLANT,
           "the ode plant's J^T tau with the wrong column of J"),
    Mutant("ode-delta-index", _C + "paper/ode_plant.py",
           "        fy = d2 * v2 - c21 * v1 - c22 * v2\n        if self.friction is not None:\n"
           "            tau = tau - self.friction.torque(self.J @ x2)",
           "        fy = d2 * v1 - c21 * v1 - c22 * v2\n        if self.friction is not None:\n"
           "            tau = tau - self.friction.torque(self.J @ x2)", _ODE_PLANT,
           "the ode plant's delta X2 with the wrong component"),
    # -- the loops (sim/) ---------------------------------------------------------------------
    Mutant("rk4-weight", _C + "sim/ode_loop.py",
           "return [a + h6 * (((p + 2.0 * q) + 2.0 * r) + s)",
           "return [a + h6 * (((p + 2.0 * q) + r) + s)", _ODE,
           "the float RK4 with the weight of k3 = 1 instead of 2"),
    Mutant("rk4-k4-time", _C + "sim/ode_loop.py",
           "k4 = field(t + h, [a + h * b for a, b in zip(z, k3, strict=True)])[0]",
           "k4 = field(t + hh, [a + h * b for a, b in zip(z, k3, strict=True)])[0]", _ODE,
           "the float RK4 evaluates k4 at t + h/2"),
    Mutant("ode-log-shifted", _C + "sim/ode_loop.py",
           "                tau, _, _, _, _, V, a, beta, sat = out\n"
           "                pack(table, i * row_bytes, t, *z,",
           "                tau, _, _, _, _, V, a, beta, sat = out\n"
           "                pack(table, i * row_bytes, t + dt, *z,", _ODE,
           "the ode log's time stamps shifted by one sample"),
    Mutant("engine-steps-off-by-one", _C + "sim/engine_loop.py",
           "    for i in range(steps + 1):\n", "    for i in range(steps):\n", _ENGINE,
           "the engine loop runs one step too few (last sample lost)"),
    Mutant("engine-adaptation-index", _C + "sim/engine_loop.py",
           "            h12 += dt * d12\n", "            h12 += dt * d21\n", _ENGINE,
           "the engine's Euler step of Chat with swapped entries"),
    Mutant("engine-force-swapped", _C + "sim/engine_loop.py",
           "        qfrc[dof_x] = fx\n        qfrc[dof_y] = fy\n",
           "        qfrc[dof_x] = fy\n        qfrc[dof_y] = fx\n", _ENGINE,
           "the hidden force's components written to the wrong dofs"),
    Mutant("engine-adaptation-step", _C + "sim/engine_loop.py",
           "            h11 += dt * d11\n", "            h11 += 2.0 * dt * d11\n", _ENGINE,
           "the engine's Euler step of Chat_11 with twice the step"),
    Mutant("hidden-force-fast-C", _C + "sim/stages.py",
           "            d1, d2 = d_of_t(t)\n"
           "            return (-(C11 * x2x + C12 * x2y) + d1 * x2x,",
           "            d1, d2 = d_of_t(t)\n"
           "            return (-(C11 * x2x + C21 * x2y) + d1 * x2x,",
           _STAGES, "HiddenForce's fast closure with C_21 for C_12"),
    Mutant("buffers-chunk-tail", _C + "sim/buffers.py",
           "and self.table.shape[0] - self.count >= (chunk + 1) // 2)",
           "and self.table.shape[0] - self.count >= chunk)", _ENGINE,
           "Buffers sends a tail of up to a whole chunk with the last one (chunking rule)"),
    # -- results and recordings (io/) ---------------------------------------------------------
    Mutant("settle-2pct-to-5pct", _C + "io/result.py",
           "fraction: float = 0.02", "fraction: float = 0.05", _RESULT,
           "the 2% settling band turned into 5%", "study"),
    Mutant("settle-band-strict", _C + "io/result.py",
           "above = np.flatnonzero(norm >= fraction * norm[0])",
           "above = np.flatnonzero(norm > fraction * norm[0])", _RESULT,
           "a sample exactly on the band counts as inside"),
    Mutant("settle-last-sample", _C + "io/result.py",
           "if last >= t.size - 2 else", "if last >= t.size - 1 else", _RESULT,
           "settling at the final sample alone counts as settled"),
    Mutant("settle-off-by-one", _C + "io/result.py",
           "else float(t[last + 1])", "else float(t[last])", _RESULT,
           "the settling time is the last sample outside the band (one sample early)"),
    Mutant("metrics-w-rise-min", _C + "io/result.py",
           "rise = float(np.max(np.diff(self.W)))", "rise = float(np.min(np.diff(self.W)))",
           (*_RESULT, "tests/test_paper_ode.py"), "max_w_rise reports the largest fall"),
    Mutant("recording-mechanism-shift", _C + "io/recording.py",
           "first = (-self._n_logged) % every", "first = (1 - self._n_logged) % every",
           _RECORDING, "the mechanism's decimated samples shifted by one sample"),
    Mutant("recording-c-hat-transposed", _C + "io/recording.py",
           "            i, j = divmod(k, 2)\n", "            j, i = divmod(k, 2)\n", _RECORDING,
           "the c_hat channels c12 and c21 swapped"),
    Mutant("recording-time-truncated", _C + "io/recording.py",
           "ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)",
           "ns = (np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)", _RECORDING,
           "sim_time truncated to ns instead of rounded"),
    Mutant("recording-velocity-shift", _C + "io/recording.py",
           'send("state/velocity/x", indexes=idx, columns=_scalar_column(x[:, 2]))',
           'send("state/velocity/x", indexes=idx, columns=_scalar_column(np.roll(x[:, 2], 1)))',
           _RECORDING, "the velocity channel logged one sample late within a chunk"),
    # -- the manipulator (robots/planar_pm.py) --------------------------------------------------
    Mutant("residual-max-to-min", _C + "robots/planar_pm.py",
           "return float(max(np.linalg.norm(x[s] - e) for s in self._tip_sites))",
           "return float(min(np.linalg.norm(x[s] - e) for s in self._tip_sites))", _PM,
           "the loop residual is the min over chains, not the max", "study"),
    Mutant("probe-residual-max-to-min", _C + "robots/planar_pm.py",
           "return np.sqrt(np.max((dd * dd).sum(axis=-1), axis=-1))",
           "return np.sqrt(np.min((dd * dd).sum(axis=-1), axis=-1))", _PM,
           "the fast probe's loop residual is the min over chains"),
    Mutant("chain-points-elbow", _C + "robots/planar_pm.py",
           "self._points[i, 1] = d.xanchor[m.dof_jntid[self._pdofs[i]], :2]",
           "self._points[i, 1] = d.xanchor[m.dof_jntid[self._adofs[i]], :2]", _PM,
           "the drawn elbow B_i is the base A_i"),
    Mutant("probe-chain-elbow", _C + "robots/planar_pm.py",
           "chains[idx, :, 1] = anchors[:, 3:, :2]", "chains[idx, :, 1] = anchors[:, :3, :2]",
           (*_PM, "tests/test_sim_recording.py"), "the fast probe draws B_i at A_i"),
    # -- sweeps and peers ------------------------------------------------------------------------
    Mutant("sweep-radius-sqrt", _C + "experiments/sweep.py",
           "r = cfg.x0_radius * math.sqrt(rng.uniform(RADIUS_MIN_FRACTION**2, 1.0))",
           "r = cfg.x0_radius * rng.uniform(RADIUS_MIN_FRACTION**2, 1.0)", _SWEEP,
           "x0 radius not uniform over the disc (and can fall below the minimum)"),
    Mutant("sweep-final-ratio", _C + "experiments/sweep.py",
           "final_ratio=_num(m.final_norm / x0_norm)", "final_ratio=_num(m.final_norm)",
           _SWEEP, "final_ratio not divided by |x0|"),
    Mutant("sweep-slowest-order", _C + "experiments/sweep.py",
           'slowest = sorted(by_cat["settled"], key=lambda r: (-r["settle_2pct_s"], r["index"]))',
           'slowest = sorted(by_cat["settled"], key=lambda r: (r["settle_2pct_s"], r["index"]))',
           _SWEEP, "the 'slowest' list sorted fastest first"),
    Mutant("min-norm-torque", _C + "taskspace/baselines.py",
           "    y2 = (g11 * fy - g12 * fx) / det\n", "    y2 = (g11 * fy + g12 * fx) / det\n",
           _PEERS, "min_norm_torque: (J^T J)^-1 with the wrong off-diagonal sign"),
    Mutant("computed-torque-C-sign", _C + "taskspace/baselines.py",
           "fx = m11 * ux + m12 * uy + bx + c11 * x2x + c12 * x2y",
           "fx = m11 * ux + m12 * uy + bx - c11 * x2x - c12 * x2y", _PEERS,
           "computed torque cancels C X2 with the wrong sign in x"),
    # -- subtler ones: boundaries, the rarely taken branches, the slow paths -------------------
    Mutant("bound-flag-on-the-bound", _C + "control/saturation.py",
           "            ratio = max(abs(t) for t in tau) / lim\n        if ratio > 1.0:",
           "            ratio = max(abs(t) for t in tau) / lim\n        if ratio >= 1.0:", _SAT,
           "a torque exactly on the bound is reported as saturated (tau is unchanged)"),
    Mutant("divergence-limit-inclusive", _C + "sim/buffers.py",
           "    if norm > limit:\n", "    if norm >= limit:\n", _ENGINE,
           "|x| == limit counts as diverged"),
    Mutant("engine-limit-margin", _C + "sim/engine_loop.py",
           "lim2 = limit * limit * (1.0 - 1e-9) if limit > 0.0 else -1.0",
           "lim2 = limit * limit * (1.0 + 1e-9) if limit > 0.0 else -1.0", _ENGINE,
           "the engine's quick divergence test lets |x| slightly above the limit through"),
    Mutant("timing-truncates", _C + "sim/buffers.py",
           "    steps = round(ratio)\n", "    steps = int(ratio)\n",
           ("tests/test_result.py", "tests/test_hot_path.py", "tests/test_paper_ode.py"),
           "the step count truncated (0.7 / 1e-3 = 699.99... -> 699 steps)"),
    Mutant("ode-generic-rk4-weight", _C + "sim/ode_loop.py",
           "return z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)",
           "return z + (h / 6.0) * (k1 + 2.0 * k2 + k3 + 2.0 * k4)", _ODE,
           "the numpy RK4 (generic controllers) with the weights of k3 and k4 swapped"),
    Mutant("ode-richardson-factor", _C + "sim/ode_loop.py",
           "w_err[i] = (16.0 / 15.0) * abs(W_next - W_half)",
           "w_err[i] = abs(W_next - W_half)", ("tests/test_hot_path.py",
                                               "tests/test_paper_ode.py"),
           "the fast path's error estimate of W without Richardson's 16/15"),
    Mutant("hidden-force-slow-delta-sign", _C + "sim/stages.py",
           "self._k  # type: ignore[attr-defined]\n"
           "        return (-(C11 * x2x + C12 * x2y) + d1 * x2x,",
           "self._k  # type: ignore[attr-defined]\n"
           "        return (-(C11 * x2x + C12 * x2y) - d1 * x2x,", _STAGES,
           "HiddenForce.force (state-dependent deltas) applies -d1 X2_1"),
    Mutant("hidden-force-nan-late", _C + "sim/stages.py",
           "        if t >= self.nan_from:\n", "        if t > self.nan_from:\n", _STAGES,
           "the NaN fault starts one sample late on the slow path"),
    Mutant("ik-elbow-branch", _C + "robots/planar_pm.py",
           "theta = np.arctan2(d[:, 1], d[:, 0]) + br * alpha",
           "theta = np.arctan2(d[:, 1], d[:, 0]) - br * alpha", _PM,
           "the analytic IK picks the other elbow branch"),
    Mutant("friction-smooth-sign", _C + "taskspace/friction.py",
           "np.tanh(qd / v_eps)", "np.tanh(qd * v_eps)", (*_LAW, "tests/test_engine.py"),
           "the nominal friction's smooth sign scaled the wrong way"),
    Mutant("recording-true-C-transposed", _C + "io/recording.py",
           "true = np.full(2, self.c_true[i, j])", "true = np.full(2, self.c_true[j, i])",
           _RECORDING, "the true-C reference lines transposed"),
    Mutant("sweep-seed-order", _C + "experiments/sweep.py",
           "SeedSequence([master, index])", "SeedSequence([index, master])", _SWEEP,
           "the case seeds drawn with master and index swapped"),
    Mutant("summary-fell-strict", _C + "io/summary.py",
           '(" (W fell on every step)" if m.max_w_rise < 0 else "")',
           '(" (W fell on every step)" if m.max_w_rise <= 0 else "")',
           ("tests/test_result.py", "tests/test_cli.py"),
           "'W fell on every step' also when W stayed constant on a step"),
)

# the file that killed each of these in the last full run (docs/mutation.md) goes first, so
# that -x stops there instead of after the slower files before it
_KILLER_FIRST: dict[str, str] = {
    "sinusoid-fast-phase": "tests/test_stages.py",
    "rk4-k4-time": "tests/test_hot_path.py",
    "engine-steps-off-by-one": "tests/test_engine_loop.py",
    "engine-force-swapped": "tests/test_engine_loop.py",
    "residual-max-to-min": "tests/test_independent.py",
    "probe-residual-max-to-min": "tests/test_independent.py",
    "probe-chain-elbow": "tests/test_hot_path.py",
    "ode-generic-rk4-weight": "tests/test_hot_path.py",
    "ik-elbow-branch": "tests/test_independent.py",
}


def _killer_first(m: Mutant) -> Mutant:
    first = _KILLER_FIRST.get(m.name)
    if first is None or first not in m.tests:
        return m
    return replace(m, tests=(first, *[t for t in m.tests if t != first]))


# the second round (issue 19): every module of taskspace/, sim/, control/, sweep*, io/; the
# third: the modules of the one law (law.py, io/metrics.py, the estimator, the run builder)
MUTANTS: tuple[Mutant, ...] = (tuple(_killer_first(m) for m in FIRST_ROUND)
                               + tuple(Mutant(*row) for row in MODULE_MUTANTS)
                               + tuple(Mutant(*row) for row in ROUND3_MUTANTS)
                               + tuple(Mutant(*row) for row in COMPILED_MUTANTS)
                               + tuple(Mutant(*row) for row in ARM_MUTANTS)
                               + tuple(Mutant(*row) for row in R28_MUTANTS)
                               + tuple(Mutant(*row) for row in TV24_MUTANTS)
                               + tuple(Mutant(*row) for row in SWEEP25_MUTANTS)
                               + tuple(Mutant(*row) for row in P25_MUTANTS)
                               + tuple(Mutant(*row) for row in ARMBREADTH_MUTANTS)
                               + tuple(Mutant(*row) for row in ARMPROBE_MUTANTS)
                               + tuple(Mutant(*row) for row in PROBELEAK_KERNEL_MUTANTS)
                               + tuple(Mutant(*row) for row in WHOLE39_MUTANTS)
                               + tuple(Mutant(*row) for row in LAYER_MUTANTS))


# -- running ------------------------------------------------------------------------------------
def count(mutant: Mutant, root: Path = ROOT) -> int:
    """How often the mutant's snippet occurs in its file (-1: the file is missing)."""
    path = root / mutant.file
    if not path.is_file():
        return -1
    return path.read_text().count(mutant.original)


def copy_tree(root: Path, dest: Path) -> None:
    """The parts of the repository the tests need, without caches and build outputs."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", "runs", "*.rrd",
                                    "*.npz", "*.egg-info")
    for name in COPIED:
        src = root / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=ignore, symlinks=True)
        elif src.is_file():
            shutil.copy2(src, dest / name)


def _env(copy: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env["CLFADAPT_MUTATION"] = "1"  # tests/conftest.py: Hypothesis without shrinking
    env.setdefault("MPLBACKEND", "Agg")
    return env


_FIRST_FAIL = re.compile(r"^(FAILED|ERROR) (\S+)", re.MULTILINE)


def _default_signals() -> None:
    """In the test process, before exec: SIGINT and SIGQUIT back to their defaults. A shell
    starts a background job (``scripts/mutation.py ... &``) with both ignored, the children
    inherit that, and the tests of :mod:`clfadapt.io.signals` (an ignored signal stays
    ignored) then fail on every copy: every mutant of their files would count as killed."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGQUIT, signal.SIG_DFL)


def first_failure(output: str) -> str | None:
    """The node id of the first FAILED / ERROR line of pytest's short summary."""
    m = _FIRST_FAIL.search(output)
    if m is None:
        return None
    node = m.group(2)
    return node[:-1] if node.endswith(" -") else node


def run_pytest(copy: Path, tests: Sequence[str], timeout_s: float,
               python: str = sys.executable, pytest_args: Sequence[str] = (),
               ) -> tuple[str, int | None, str, float]:
    """pytest -x on ``tests`` in ``copy``; (status, returncode, output, seconds).

    status is ``passed``, ``failed`` or ``timeout``. The run gets its own process group, so a
    timeout kills the subprocesses the tests started too.
    """
    cmd = [python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--rootdir",
           str(copy), "-c", str(copy / "pyproject.toml"), *pytest_args,
           *[str(copy / t) for t in tests]]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=copy, env=_env(copy), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            preexec_fn=_default_signals)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return "timeout", None, out, time.perf_counter() - t0
    status = "passed" if proc.returncode == 0 else "failed"
    return status, proc.returncode, out, time.perf_counter() - t0


def run_mutant(mutant: Mutant, root: Path = ROOT, timeout_s: float = 600.0,
               python: str = sys.executable, pytest_args: Sequence[str] = ()) -> Outcome:
    """Apply ``mutant`` to a temporary copy of ``root`` and run its tests there."""
    out = Outcome(mutant.name, mutant.file, "error", description=mutant.description,
                  origin=mutant.origin, tests=list(mutant.tests))
    n = count(mutant, root)
    if n <= 0:
        out.status, out.detail = "stale", ("file missing" if n < 0 else "snippet not found")
        return out
    if n > 1:
        out.status, out.detail = "ambiguous", f"snippet occurs {n} times"
        return out
    missing = [t for t in mutant.tests if not (root / t).is_file()]
    if missing:
        out.status, out.detail = "stale", f"test file(s) missing: {', '.join(missing)}"
        return out
    with tempfile.TemporaryDirectory(prefix=f"mutant-{mutant.name}-") as tmp:
        copy = Path(tmp)
        copy_tree(root, copy)
        path = copy / mutant.file
        text = path.read_text()
        path.write_text(text.replace(mutant.original, mutant.replacement, 1))
        status, rc, log, secs = run_pytest(copy, mutant.tests, timeout_s, python, pytest_args)
    out.seconds = round(secs, 1)
    if status == "timeout":
        out.status = "timeout"
    elif status == "passed":
        out.status = "survived"
    elif rc in (1, 2):  # tests failed / collection or import errors
        out.status = "killed"
        out.killed_by = first_failure(log)
        if out.killed_by is None:
            out.detail = log.strip().splitlines()[-1] if log.strip() else ""
    else:  # pytest itself broke (rc 3, 4, 5): not a kill the tests can claim
        out.status, out.detail = "error", f"pytest exit {rc}: " + "\n".join(
            log.strip().splitlines()[-5:])
    return out


def self_check(root: Path = ROOT, python: str = sys.executable,
               tests: Sequence[str] = ("tests/test_feedback.py",)) -> dict[str, Any]:
    """The copy is what gets tested: it imports its own clfadapt, passes unmutated, and fails
    when broken (a SyntaxError put into clfadapt/control/feedback.py)."""
    with tempfile.TemporaryDirectory(prefix="mutant-selfcheck-") as tmp:
        copy = Path(tmp)
        copy_tree(root, copy)
        where = subprocess.run([python, "-c", "import clfadapt; print(clfadapt.__file__)"],
                               cwd=copy, env=_env(copy), capture_output=True, text=True,
                               timeout=120).stdout.strip()
        clean = run_pytest(copy, tests, 600.0, python)
        path = copy / "clfadapt" / "control" / "feedback.py"
        path.write_text(path.read_text() + "\nthis is not python\n")
        broken = run_pytest(copy, tests, 600.0, python)
        return {"imports": where, "imports_the_copy": where.startswith(str(copy)),
                "clean": clean[0], "broken": broken[0],
                "ok": where.startswith(str(copy)) and clean[0] == "passed"
                and broken[0] == "failed"}


def control_run(mutants: Sequence[Mutant], root: Path = ROOT, timeout_s: float = 1800.0,
                python: str = sys.executable, pytest_args: Sequence[str] = (),
                ) -> tuple[str, str | None, float]:
    """Every test file the mutants use, once, on an unmutated copy: a kill only means
    something if these pass. (status, first failing test, seconds)."""
    files = sorted({t for m in mutants for t in m.tests if (root / t).is_file()})
    with tempfile.TemporaryDirectory(prefix="mutant-control-") as tmp:
        copy = Path(tmp)
        copy_tree(root, copy)
        status, _, log, secs = run_pytest(copy, files, timeout_s, python, pytest_args)
    return status, first_failure(log), secs


def select(names: Iterable[str] | None) -> list[Mutant]:
    """The mutants named (all for None); unknown names raise KeyError."""
    if not names:
        return list(MUTANTS)
    by_name = {m.name: m for m in MUTANTS}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise KeyError(", ".join(unknown))
    return [by_name[n] for n in names]


def run_all(mutants: Sequence[Mutant], root: Path = ROOT, timeout_s: float = 600.0,
            report: Callable[[Outcome], None] | None = None,
            pytest_args: Sequence[str] = (), jobs: int = 1) -> list[Outcome]:
    """Every mutant, ``jobs`` at a time (each in its own copy and pytest process; the tests
    are CPU-bound, so no more jobs than free cores). Outcomes in the order of ``mutants``;
    ``report`` sees each as it ends."""
    if jobs <= 1:
        outcomes = []
        for m in mutants:
            o = run_mutant(m, root, timeout_s, pytest_args=pytest_args)
            outcomes.append(o)
            if report is not None:
                report(o)
        return outcomes
    from concurrent.futures import ThreadPoolExecutor, as_completed

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(run_mutant, m, root, timeout_s, pytest_args=pytest_args): i
                   for i, m in enumerate(mutants)}
        done: dict[int, Outcome] = {}
        for fut in as_completed(futures):
            done[futures[fut]] = o = fut.result()
            if report is not None:
                report(o)
    return [done[i] for i in range(len(mutants))]


def score(outcomes: Sequence[Outcome]) -> dict[str, Any]:
    """Counts per status and the share killed among the mutants that ran."""
    counts = {s: sum(o.status == s for o in outcomes) for s in STATUSES}
    ran = counts["killed"] + counts["survived"] + counts["timeout"]
    return {"counts": counts, "ran": ran,
            "killed_pct": round(100.0 * counts["killed"] / ran, 1) if ran else None,
            "survivors": [o.name for o in outcomes if o.status == "survived"]}


def format_line(o: Outcome) -> str:
    what = o.killed_by or o.detail
    return f"{o.status:9s} {o.name:28s} {o.seconds:6.1f} s  {what}"


def format_table(outcomes: Sequence[Outcome]) -> str:
    """A Markdown table of every outcome and the score."""
    s = score(outcomes)
    c = s["counts"]
    lines = [f"{c['killed']} killed, {c['survived']} survived, {c['timeout']} timed out "
             f"of {s['ran']} run ({s['killed_pct']}% killed); {c['stale']} stale, "
             f"{c['ambiguous']} ambiguous, {c['error']} errors", "",
             "| mutant | file | status | killed by / detail |", "|---|---|---|---|"]
    for o in outcomes:
        lines.append(f"| {o.name} | {o.file.removeprefix('clfadapt/')} | {o.status} | "
                     f"{o.killed_by or o.detail} |")
    return "\n".join(lines)


def write_json(path: Path, outcomes: Sequence[Outcome], extra: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**extra, **score(outcomes),
                                "mutants": [asdict(o) for o in outcomes]}, indent=2) + "\n")
