"""auto.fit on noisy ordered sections that are curves: a known failure, kept as the
target. At σ = 0.04 the cloud analysis judges an angular section by its geometry alone
— no group size reaches elongation 2.5 (a group wide enough to cross the band spans a
corner), or its skeleton is short for the band — and refuses it as "not a curve",
while the points come in a stored order that the Gravity chain follows (fresh shapes,
2026-12-18)."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.graph.errors import InputError
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.fit.nodes import _as_skeleton
from curveflow.nodes.synth.clouds import synth_cloud

GRAVITY_D = {94900: 85.9, 94902: 89.1, 94903: 89.2}  # Gravity → fit.bspline's d% there


@pytest.mark.xfail(strict=True, raises=InputError, reason=(
    "measured 2026-12-18: auto.fit raises 'this cloud is not a curve' on 6 of 8 angular "
    "2D sections at σ 0.04 (n 1000/3000, fresh shapes 94900–94903; 'the skeleton is only "
    "0.85 long for a band 0.58 wide', 'the points fill an area'), where Gravity → "
    "fit.bspline on the stored order scores d% 83.3–90.5; the analysis needs an "
    "ordered-input path"))
@pytest.mark.parametrize("seed", sorted(GRAVITY_D))
def test_a_noisy_ordered_angular_section_is_fitted(seed: int) -> None:
    pts, ref = synth_cloud("angular", dim=2, n=1000, noise=0.04, ordered=True, seed=seed,
                           shape_seed=seed)
    auto = REGISTRY.get("auto.fit")
    out = auto.run(auto.params(), points=pts)
    sk = _as_skeleton(out["curves"])
    lines = list(sk.branches)
    d = deviation(np.vstack(lines), ref.branches, pts.xyz, lines)["d_percent"]
    assert d >= 80, (seed, d, GRAVITY_D[seed])
