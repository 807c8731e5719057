"""The arch fits' analytic Jacobian (nodes/arch/objective.py) against central
differences of the residuals, for every model at random parameters: point rows (arch
pieces and jamb rays) and the two springing rows."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curveflow.nodes.arch.models import ARCH_MODELS, placed
from curveflow.nodes.arch.objective import Objective, jamb_rays


def _params(model, rng: np.random.Generator) -> np.ndarray:
    """Random pose (tilt up to ±0.5 rad), half span and shape drawing a valid arch."""
    while True:
        shape = [rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
                 for lo, hi in zip(model.lower, model.upper)]
        p = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-0.5, 0.5), rng.uniform(0.5, 2.0), shape]
        if model.build(float(p[3]), p[4:]) is not None:
            return p


def _points(model, p: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Points scattered about the placed arch and its jambs, and some anywhere."""
    w = float(p[3])
    pieces = [placed(pc, p[:2], float(p[2]))
              for pc in [*model.build(w, p[4:]), *jamb_rays(w, 0.8 * w)]]
    near = np.vstack([pc.point(rng.uniform(-0.05, 1.05, 60)) for pc in pieces])
    near += rng.normal(0.0, 0.03 * w, near.shape)
    return np.vstack([near, p[:2] + rng.uniform(-2 * w, 2 * w, (40, 2))])


def _central(fun, p: np.ndarray, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central differences, and where forward and backward ones disagree (a kink:
    the nearest piece or point changes within the step)."""
    num, kink = np.empty((len(fun(p)), len(p))), np.zeros((len(fun(p)), len(p)), bool)
    r0 = fun(p)
    for j in range(len(p)):
        dp = np.zeros_like(p)
        dp[j] = h * max(1.0, abs(p[j]))
        up, down = fun(p + dp), fun(p - dp)
        num[:, j] = (up - down) / (2 * dp[j])
        kink[:, j] = np.abs((up - r0) - (r0 - down)) > 1e-3 * dp[j]
    return num, kink


@pytest.mark.parametrize("model", ARCH_MODELS, ids=lambda m: m.name)
def test_the_analytic_jacobian_is_the_derivative_of_the_residuals(model):
    rng = np.random.default_rng(4100 + len(model.name))
    for _ in range(4):
        p = _params(model, rng)
        x = _points(model, p, rng)
        fun = Objective(model, x, 10.0 * float(np.ptp(x, axis=0).max()), cKDTree(x[::2]))
        jac = fun.jac(p)
        fun(p)  # the Jacobian does not depend on what was evaluated before it
        assert np.array_equal(jac, fun.jac(p))
        num, kink = _central(fun, p)
        assert jac.shape == (len(x) + 2, model.k)
        assert kink.mean() < 0.01, "the test's points should rarely sit on a kink"
        err = np.abs(jac - num)
        bad = (err > 1e-5 * (1.0 + np.abs(num))) & ~kink
        assert not bad.any(), (model.name, p, np.flatnonzero(bad.any(axis=1))[:5],
                               err[~kink].max())
        # every parameter moves some residual: the test sees each column
        assert (np.abs(num[:-2]).max(axis=0) > 1e-3).all()


def test_where_no_arch_is_drawn_the_jacobian_is_that_of_the_penalty():
    model = next(m for m in ARCH_MODELS if m.name == "four_centred")
    p = np.array([0.0, 0.0, 0.1, 1.0, 0.1, 0.9, np.radians(20.0)])
    assert model.build(float(p[3]), p[4:]) is None
    x = np.random.default_rng(3).uniform(-1, 1, (50, 2))
    fun = Objective(model, x, 20.0)
    num, _ = _central(fun, p)
    assert np.allclose(fun.jac(p), num, atol=1e-6)
