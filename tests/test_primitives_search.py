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


@pytest.mark.parametrize("seed", [86429, 86433])
def test_a_straight_end_bent_into_its_arc_is_drawn_as_its_line(seed) -> None:
    # the ogee cornice of synth_cloud (line 0.15, arc r 0.3 +90°, arc r 0.18 −90°, line
    # 0.15, tangent joints) at σ = 0.02: the search ended with one end line bent into
    # its neighbouring arc (measured before: d% 84.7 and 85.5 through auto.fit; the
    # true chain's BIC lower), and no piece misfits enough for a split
    from curveflow.nodes.synth.clouds import synth_cloud

    pts, _ = synth_cloud("smooth_joints", dim=2, n=2000, noise=0.02, ordered=True,
                           seed=seed)
    fit, _ = fit_branch(pts.xyz, None, KINDS)
    kinds, corners = _structure(fit.pieces)
    assert kinds == ("line", "arc", "arc", "line"), fit.log
    assert not any(corners), fit.log
    for piece, radius in zip(fit.pieces[1:3], (0.3, 0.18)):
        assert piece.radius == pytest.approx(radius, rel=0.05)
    for piece in (fit.pieces[0], fit.pieces[-1]):
        assert piece.length == pytest.approx(0.15, abs=0.03)


def test_the_chain_the_points_decide_on_does_not_fold_back() -> None:
    # auto.fit's primitives search runs on 1,500 of the section's 2,000 points; a
    # move's chain refitted to all of them curled its end arc to radius 0.032 = 1.7σ̂,
    # sweeping 314°, where the search points' fit had not, and its BIC was lower: it
    # was kept (d% 68.1, the spline chain's 92.5)
    from curveflow.graph import REGISTRY
    from curveflow.nodes.synth.clouds import synth_cloud

    pts, _ = synth_cloud("smooth_joints", dim=2, n=2000, noise=0.02, ordered=True,
                         seed=86380)
    spec = REGISTRY.get("auto.fit")
    report = spec.run(spec.params(), points=pts)["report"].data
    chain = report["primitives"][0]
    arcs = [p for p in chain["pieces"] if p["kind"] == "arc"]
    assert arcs and all(p["radius"] >= 3 * chain["sigma"] and abs(p["sweep"]) < 180
                        for p in arcs), chain["log"]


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
