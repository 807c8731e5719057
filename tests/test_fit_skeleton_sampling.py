"""fit.bspline's skeleton output samples all its curves at one density.

eval.deviation reads a skeleton as its vertices, so the density must not depend on how
the result was split into curves: a short piece sampled as densely as a long one would
weigh its error as much as the whole curve's.
"""

from __future__ import annotations

import numpy as np

import curveflow  # noqa: F401
from curveflow.graph import REGISTRY
from curveflow.nodes.types import Skeleton


def _spacings(sk: Skeleton) -> list[float]:
    return [float(np.median(np.linalg.norm(np.diff(b, axis=0), axis=1))) for b in sk.branches]


def test_a_short_and_a_long_branch_are_sampled_at_one_density():
    # a skeleton of two disjoint branches, of lengths 0.05 and ≈ 1.1
    short = np.column_stack([np.linspace(0.0, 0.05, 12), np.zeros(12)])
    t = np.linspace(0.0, 1.0, 200)
    long = np.column_stack([t, 0.2 + 0.1 * np.sin(3 * t)])
    sk = Skeleton(np.array([short[0], short[-1], long[0], long[-1]]), (short, long),
                  np.array([[0, 1], [2, 3]]))
    spec = REGISTRY.get("fit.bspline")
    out = spec.run(spec.params(), points=sk)
    assert len(out["curves"]) == 2
    a, b = _spacings(out["skeleton"])
    assert abs(a / b - 1.0) < 0.2, (a, b)  # was 0.05 / 1.0 × 400 / 400: a/b ≈ 0.05
    # one curve keeps its count: max(400, 10 × control points)
    one = spec.run(spec.params(), points=Skeleton(long[[0, -1]], (long,), np.array([[0, 1]])))
    c = one["curves"][0]
    assert len(one["skeleton"].branches[0]) == max(400, 10 * len(c.control))
