"""CLFs, gradients and Lie derivatives against central finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.control.clf import FunctionCLF, QuadraticCLF, lie_derivatives
from clfadapt.control.system import UncertainSystem
from clfadapt.errors import NotPositiveDefiniteError, ShapeError
from clfadapt.paper.constants import PAPER_C, PAPER_P
from clfadapt.paper.uncertain_system import paper_uncertain_system


def _fd_grad(fun, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    g = np.zeros_like(x)
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = h
        g[i] = (fun(x + d) - fun(x - d)) / (2 * h)
    return g


def _fd_lie(V, field: np.ndarray, x: np.ndarray, h: float = 1e-6) -> float:
    return (V(x + h * field) - V(x - h * field)) / (2 * h)


def test_quadratic_gradient_matches_fd(rng: np.random.Generator) -> None:
    clf = QuadraticCLF(PAPER_P)
    for _ in range(20):
        x = rng.normal(size=4) * 3
        np.testing.assert_allclose(clf.gradient(x), _fd_grad(clf.value, x), rtol=1e-7, atol=1e-7)


def test_lie_derivatives_match_fd(rng: np.random.Generator) -> None:
    sys_ = paper_uncertain_system(PAPER_C["C1"], M=np.array([[1.5, 0.2], [0.2, 0.8]]))
    clf = QuadraticCLF(PAPER_P)
    for _ in range(20):
        x = rng.normal(size=4) * 2
        theta = sys_.theta + rng.normal(size=(4, 4)) * sys_.unknown
        L = lie_derivatives(clf, sys_, x, theta)
        assert L.LfV == pytest.approx(_fd_lie(clf.value, sys_.f(x), x), rel=1e-6, abs=1e-8)
        assert L.LthetaFV == pytest.approx(
            _fd_lie(clf.value, theta @ sys_.F(x), x), rel=1e-6, abs=1e-8
        )
        g, e = sys_.g(x), sys_.e(x)
        for j in range(g.shape[1]):
            assert L.LgV[j] == pytest.approx(_fd_lie(clf.value, g[:, j], x), rel=1e-6, abs=1e-8)
        for j in range(e.shape[1]):
            assert L.LeV[j] == pytest.approx(_fd_lie(clf.value, e[:, j], x), rel=1e-6, abs=1e-8)


def test_function_clf_gradient_against_fd(rng: np.random.Generator) -> None:
    value = lambda x: float(np.sum(x**2) + 0.25 * np.sum(x**4))  # noqa: E731
    grad = lambda x: 2 * x + x**3  # noqa: E731
    clf = FunctionCLF(value, grad)
    x = rng.normal(size=3)
    np.testing.assert_allclose(clf.gradient(x), _fd_grad(clf.value, x), rtol=1e-7)
    bad = FunctionCLF(value, lambda x: x[:2])
    with pytest.raises(ShapeError, match=r"gradient returned shape \(2,\), expected \(3,\)"):
        bad.gradient(x)


@pytest.mark.parametrize(
    ("P", "match"),
    [
        (np.array([[1.0, 2.0], [0.0, 1.0]]), "not symmetric"),
        (np.array([[1.0, 2.0], [2.0, 1.0]]), "not positive definite"),
        (np.zeros((2, 2)), "not positive definite"),
        (np.ones((2, 3)), "must be square"),
        (np.array([[np.nan, 0.0], [0.0, 1.0]]), "non-finite"),
    ],
)
def test_quadratic_rejects_bad_P(P: np.ndarray, match: str) -> None:
    with pytest.raises(NotPositiveDefiniteError, match=match):
        QuadraticCLF(P)


def test_system_shape_mismatch_names_function_and_shapes() -> None:
    ok = dict(
        f=lambda x: x, F=lambda x: x[:2], g=lambda x: np.ones((3, 1)), e=lambda x: np.eye(3),
        n=lambda x: x, theta=np.zeros((3, 2)), unknown=np.ones((3, 2), bool), n_states=3,
        n_inputs=1,
    )
    UncertainSystem(**ok)
    with pytest.raises(ShapeError, match=r"g returned shape \(3, 2\), expected \(3, 1\)"):
        UncertainSystem(**{**ok, "g": lambda x: np.ones((3, 2))})
    with pytest.raises(ShapeError, match=r"f returned shape \(2,\), expected \(3,\)"):
        UncertainSystem(**{**ok, "f": lambda x: x[:2]})
    with pytest.raises(ShapeError, match=r"F returned shape \(3,\), expected \(2,\)"):
        UncertainSystem(**{**ok, "F": lambda x: x})
    with pytest.raises(ShapeError, match=r"n returned shape \(2,\), expected \(3,\)"):
        UncertainSystem(**{**ok, "n": lambda x: x[:2]})
    with pytest.raises(ShapeError, match="unknown mask"):
        UncertainSystem(**{**ok, "unknown": np.ones((2, 2), bool)})
