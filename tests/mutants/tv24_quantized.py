"""Issue 24's mutants for the encoder's quantization in the law (less chatter through
encoders): the known sign, its width, the cell gate and where it is attached, each killed by
tests/test_quantized.py.

Plain tuples ``(name, file, original, replacement, tests, description)`` like
tests/mutants/r28_identify.py; a snippet must occur exactly once in its file.
"""

from __future__ import annotations

__all__ = ["TV24_MUTANTS"]

_C = "clfadapt/"
_Q = _C + "taskspace/quantized.py"
_T = ("tests/test_quantized.py",)

Row = tuple[str, str, str, str, tuple[str, ...], str]

TV24_MUTANTS: tuple[Row, ...] = (
    # == taskspace/quantized.py ==============================================================
    ("tv24-sign-even", _Q,
     "    return th if qd > 0.0 else -th\n", "    return th\n", _T,
     "the known sign loses its sign: friction compensated forward whichever way the joint "
     "turns"),
    ("tv24-sign-slope", _Q,
     "    th = math.tanh(a / width)\n", "    th = math.tanh(a / (2.0 * width))\n", _T,
     "the compensation rises over two std beyond the band instead of one"),
    ("tv24-sign-no-band", _Q,
     "    a = (qd if qd >= 0.0 else -qd) - width\n", "    a = (qd if qd >= 0.0 else -qd)\n",
     _T, "no dead band: the sign trusted at any speed"),
    ("tv24-width-l1", _Q,
     "    return sigma_v * math.hypot(jx, jy)\n",
     "    return sigma_v * (abs(jx) + abs(jy))\n", _T,
     "the joint speed's std with the l1 norm of J_j instead of its Euclidean norm"),
    ("tv24-cell-double", _Q,
     "    lo, hi = (-0.5 - f) * dq, (0.5 - f) * dq\n",
     "    lo, hi = (-1.0 - f) * dq, (1.0 - f) * dq\n", _T,
     "the cell two counts wide: R_cell twice the cell's"),
    # == taskspace/law.py ====================================================================
    ("tv24-law-gate-ignored", _C + "taskspace/law.py",
     "        cover = gate is None or not gate()  #", "        cover = True  #", _T,
     "the cell gate never drops the cover"),
    ("tv24-law-width-task", _C + "taskspace/law.py",
     "th = known_sign(qd, qsv * math.hypot(jx, jy))", "th = known_sign(qd, qsv)", _T,
     "the band in m/s against a joint speed in rad/s (J_j left out)"),
    # == sim/sensors.py ======================================================================
    ("tv24-cell-inverted", _C + "sim/sensors.py",
     "for a in self._qadr] == self._nt\n", "for a in self._qadr] != self._nt\n", _T,
     "the gate fires everywhere but in the target's cell"),
    # == run/imperfections.py ================================================================
    ("tv24-gate-tracking", _C + "run/imperfections.py",
     '    regulation = getattr(sc, "reference", "point") == "point"\n',
     "    regulation = True\n", _T,
     "the gate on a moving reference, whose cells the sensor's target does not name"),
)
