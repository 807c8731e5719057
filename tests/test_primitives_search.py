"""The model search of fit.primitives out of the local minima of its single moves: a
haunch arc the segmentation cut as a line between corners, a half ellipse cut into
lines and arcs, and the start of a chain whose corners are made smooth."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.primitives.chain import ChainSpec, fit_chain, initial_beta, turn_index
from curveflow.nodes.primitives.nodes import fit_branch
from curveflow.nodes.primitives.select import KINDS


def _structure(pieces) -> tuple[tuple[str, ...], tuple[bool, ...]]:
    kinds = tuple(p.kind for p in pieces)
    corners = tuple(bool(a.tangent([1])[0] @ b.tangent([0])[0] < 1 - 1e-9)
                    for a, b in pairwise(pieces))
    return kinds, corners


# fresh sections (seeds of 2026-12-17) on which the single moves stopped short of the
# true chain while its BIC was lower: measured before, the chain and BIC − the true
# chain's BIC on the same points
@pytest.mark.parametrize(("kind", "rel", "seed"), [
    # line, line, arc, line, line, all corners: +8.6
    ("three_centred", 0.005, 83024),
    # line, arc, line, arc, arc, line, corners at 2 and 3: +4.1
    ("ogee", 0.01, 83038),
    # line, line, arc, arc, line, corners at 1 and 2: +12.4
    ("elliptical", 0.01, 83034),
])
def test_the_search_reaches_the_true_chain_where_its_bic_is_lower(kind, rel, seed) -> None:
    s = arch_sample(kind, n=500, sigma=rel, seed=seed)
    fit, _ = fit_branch(s.xyz, None, KINDS)
    assert _structure(fit.pieces) == _structure(s.pieces), fit.log
    for got, true in zip(fit.pieces, s.pieces):
        if true.kind == "arc":
            assert abs(got.radius - true.radius) < 4 * got.stderr["radius"]


def test_a_flattened_corner_is_smooth_and_starts_the_smooth_chain_well() -> None:
    """fit_chain's ``flatten`` holds a corner's turn at 0: the chain is then the smooth
    one, and the smooth chain started from it lands on the same fit."""
    s = arch_sample("three_centred", n=500, sigma=0.005, seed=83024)
    kinds = tuple(p.kind for p in s.pieces)
    cornered = ChainSpec(kinds, (False, True, True, False))
    # started with the haunch arcs 10 % too tight and turned by ±3° at the crown joints
    start = initial_beta(cornered, s.pieces)
    start[[4, 10]] *= 1.1  # the haunches' curvatures (beta: x, y, h, jamb, κ, L, …)
    start[[turn_index(cornered, 1), turn_index(cornered, 2)]] = np.radians([3.0, -3.0])
    flat = fit_chain(s.xyz, cornered, start, 0.005, flatten=[1, 2])
    for j in (1, 2):
        assert abs(flat.beta[turn_index(cornered, j)]) < 1e-6
    smooth = ChainSpec(kinds, (False,) * 4)
    again = fit_chain(s.xyz, smooth, initial_beta(smooth, flat.pieces), 0.005)
    truth = fit_chain(s.xyz, smooth, initial_beta(smooth, s.pieces), 0.005)
    assert again.rss == pytest.approx(truth.rss, rel=1e-6)
    assert abs(flat.rss - truth.rss) < 0.01 * 0.005**2 * len(s.xyz)
    with pytest.raises(ValueError, match="smooth"):
        turn_index(smooth, 0)


def test_corners_are_flattened_only_where_the_turn_would_swing_the_chain() -> None:
    """A smooth joint whose pieces already meet tangentially is fitted directly (the
    same fit, bit for bit, as without the flattening step)."""
    from curveflow.nodes.primitives import select

    s = arch_sample("pointed_equilateral", n=400, sigma=0.005, seed=83190)
    spec = ChainSpec(tuple(p.kind for p in s.pieces), (False, True, False))
    direct = fit_chain(s.xyz, spec, initial_beta(spec, s.pieces), 0.005,
                       ftol=select._search_ftol(len(s.xyz)))
    via = select._refit(s.xyz, spec.kinds, spec.corners, s.pieces, 0.005)
    assert np.array_equal(direct.beta, via.beta)
