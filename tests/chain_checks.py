"""Checks shared by the primitives tests."""

from __future__ import annotations

import numpy as np


def assert_jacobian_matches_differences(prob, beta: np.ndarray) -> None:
    """The chain problem's analytic Jacobian at ``beta`` agrees with forward differences
    (step 1e-6 of each parameter's size) to 1e-3 relative on 99.5 % of the entries: a
    few points change their nearest piece under a step."""
    jac, r0 = prob.jacobian(beta), prob.residuals(beta)
    assert jac.shape == (len(r0), len(beta))
    num = np.empty_like(jac)
    for j in range(len(beta)):
        h = 1e-6 * (abs(beta[j]) + prob.size[j])
        b = beta.copy()
        b[j] += h
        num[:, j] = (prob.residuals(b) - r0) / h
    rel = np.abs(jac - num) / (1.0 + np.abs(num).max(axis=0))
    assert np.percentile(rel, 99.5) < 1e-3
