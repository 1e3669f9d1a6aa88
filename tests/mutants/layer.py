"""Mutants of the boundary layer's width rule (issue 25, helper layer): the rule
(``taskspace/boundary_layer.py`` ``layer_width``), an arm's ``boundary_layer="auto"``
(``sim/arm_loop.py``) and the CLI's ``--boundary-layer auto|exact|EPS`` (``run/arm_cli.py``,
``run/cli.py``), each against ``tests/test_layer_rule.py``.

Plain tuples ``(name, file, original, replacement, tests, description)`` as in
tests/mutants/modules.py; a snippet must occur exactly once in its file.
"""

from __future__ import annotations

__all__ = ["LAYER_MUTANTS"]

_C = "clfadapt/"
_T = ("tests/test_layer_rule.py",)
_R = _C + "taskspace/boundary_layer.py"
_L = _C + "sim/arm_loop.py"
_A = _C + "run/arm_cli.py"

LAYER_MUTANTS: tuple[tuple[str, str, str, str, tuple[str, ...], str], ...] = (
    ("layer-rule-c-one", _R, "LAYER_C = 0.75\n", "LAYER_C = 1.0\n", _T,
     "the rule's factor 1 (monotone) instead of 3/4"),
    ("layer-rule-no-sliding-map", _R,
     "    S = np.linalg.solve(law.P[m:, :m], law.P[m:, m:])\n    z, zm",
     "    S = law.P[m:, m:]\n    z, zm", _T,
     "the step of X2 taken for that of s (P21^-1 P22 left out)"),
    ("layer-rule-no-dt", _R,
     "S @ (dt * np.linalg.solve(M, J.T @ (tp - tn)))",
     "S @ (np.linalg.solve(M, J.T @ (tp - tn)))", _T,
     "the jump's step without dt"),
    ("layer-rule-probe-outside-linear", _R,
     "_s_step(thin, 1e-3 * eps0, D,", "_s_step(thin, 0.5 * eps0, D,", _T,
     "the layer's slope probed at half its width (tanh's curvature)"),
    ("layer-rule-no-relay-check", _R,
     "            and _s_one(exact, 1e-11, d, M, J, friction, dt) > 0.5 * delta):",
     "            and _s_one(exact, 1e-11, d, M, J, friction, dt) > -1.0):", _T,
     "a cover that exerts nothing given a width"),
    ("layer-rule-no-pattern-search", _R,
     "    while r > 1e-4:  # shrink the pattern where no neighbour is higher",
     "    while False:", _T,
     "the grid's maximum only (the kinks between its points missed)"),
    ("layer-auto-not-applied", _L,
     "            law = make_law(bl_rule.width if bl_rule.width > 0.0 else None)",
     "            law = make_law(None)", _T,
     "auto's width computed but the exact cover run"),
    ("layer-auto-under-a-peer", _L, "        if fr0 is not None and s.peer is None:",
     "        if fr0 is not None:", _T,
     "a peer's run given the law's layer"),
    ("layer-auto-meta-setting", _L,
     '            "boundary_layer": None if law._bl2 is None else law.boundary_layer,',
     '            "boundary_layer": s.boundary_layer,', _T,
     "the metadata's width the setting ('auto'), not the width"),
    ("layer-cli-default-exact", _A,
     '        return ("auto" if shape in MOVING_REFERENCES\n',
     '        return (None if shape in MOVING_REFERENCES\n', _T,
     "the arm CLI's default the exact cover along a circle too"),
    ("layer-cli-default-rule-at-rest", _A,
     '                else "rest" if shape in REST_REFERENCES else None)',
     '                else "auto")', _T, "the arm CLI's default the width rule at rest too "
     "(183 um)"),
    ("layer-cli-default-exact-at-rest", _A,
     '                else "rest" if shape in REST_REFERENCES else None)',
     '                else None)', _T, "the arm CLI's default the exact cover at a point "
     "(its chatter, 6.3 Newton iterations a step)"),
    ("layer-cli-rest-along-minjerk", _A, 'REST_REFERENCES = ("point",)',
     'REST_REFERENCES = ("point", "minjerk", "minjerk3")', _T,
     "the rest rule after the minimum-jerk moves too (30 to 39 um against 1 to 6 um)"),
    ("layer-cli-minjerk-moving", _A, 'MOVING_REFERENCES = ("circle", "lissajous", "circle3")',
     'MOVING_REFERENCES = ("circle", "lissajous", "circle3", "minjerk")', _T,
     "a minimum-jerk move, which ends at rest, taken for a moving reference"),
    ("layer-cli-reference-not-passed", _A,
     "        boundary_layer=arm_layer(args.boundary_layer, args.reference),",
     "        boundary_layer=arm_layer(args.boundary_layer),", _T,
     "the CLI's default decided without the run's reference"),
    ("layer-cli-exact-passed-on", _A,
     '    return None if value == "exact" else value', "    return value", _T,
     "--boundary-layer exact handed to the loop as a word"),
    ("layer-cli-zero-width", _A,
     '    if bl not in (None, "auto", "rest", "exact") and not (math.isfinite(bl) and bl > 0.0):',
     '    if bl not in (None, "auto", "rest", "exact") and not (math.isfinite(bl) and bl >= 0.0):',
     _T, "--boundary-layer 0 passed to the law"),
    ("layer-cli-planar-auto", _C + "run/cli.py", '    if value in ("auto", "rest"):\n        raise',
     '    if False:\n        raise', _T,
     "--boundary-layer auto taken by the planar plants"),
    ("rest-rule-c-one", _R, "REST_C = 1.2\n", "REST_C = 1.0\n", _T,
     "the rest rule's factor 1 (the edge itself, no margin)"),
    ("rest-rule-no-break-away", _R,
     "        a = np.sign(t) * np.minimum(np.abs(t), brk)\n",
     "        a = 0.0 * t\n", _T,
     "the friction rows' break-away left out of the cycle (the sliding loop's K / 2)"),
    ("rest-rule-no-dt", _R,
     "float(np.linalg.norm(S @ (dt * np.linalg.solve(M, J.T @ tau - F.T @ a)))",
     "float(np.linalg.norm(S @ (np.linalg.solve(M, J.T @ tau - F.T @ a)))", _T,
     "the cycle's step without dt"),
    ("rest-rule-no-pattern-search", _R,
     "    best, bd, bu = _pattern_max(rho, bd / np.linalg.norm(bd), bu, r, best)\n", "", _T,
     "the cycle gain's grid maximum only"),
    ("rest-not-applied", _L,
     "                bl_rule = _memo(rest_width, law, st0.M, J0, fr0, dt, Bu[:, rows].T)",
     "                bl_rule = _memo(layer_width, law, st0.M, J0, fr0, dt)", _T,
     "boundary_layer='rest' given the width rule's width"),
)
