"""The points a sparse loop's sampling leaves in its gap stay on the loop.

A loop's skeleton breaks where a sampling gap leaves its voxels without support; the few
points inside the gap are then farther than T from the skeleton's two ends, and the
outlier test dropped them. Left out, they widened the gap, so that order_points' loop
test on the cleaned points (what auto.fit's chain and fit.primitives after
analyze.inliers see) found no points bridging it, and on an unordered cloud the
analysis itself asked that test with them left out and called the loop open. Once the
main path is closed, the segment across its gap is skeleton, and those points are
inliers."""

from __future__ import annotations

import pytest

from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.preprocess.order import goes_round, order_points
from curveflow.nodes.synth.clouds import synth_cloud


@pytest.mark.parametrize("ordered", [True, False])
def test_a_sparse_loop_keeps_the_points_in_its_gap(ordered: bool) -> None:
    # uniform density, σ = 0.002, 300 points: the skeleton breaks at a sampling gap
    # (fresh seed 83250; the old code called the unordered loop open and left the
    # cleaned points open for order_points, ordered or not)
    pts, _ = synth_cloud("closed", dim=2, n=300, noise=0.002, ordered=ordered, seed=83250)
    a = analyze_cloud(pts.xyz, stored_ordered=ordered)
    assert a.closed
    assert not a.skeleton.n_junctions
    clean = pts.xyz[a.inliers]
    assert order_points(clean)[1]
    if ordered:
        assert goes_round(clean, clean)


@pytest.mark.parametrize("ordered", [True, False])
def test_an_open_curve_of_the_same_sampling_stays_open(ordered: bool) -> None:
    pts, _ = synth_cloud("open", dim=2, n=300, noise=0.002, ordered=ordered, seed=83250)
    a = analyze_cloud(pts.xyz, stored_ordered=ordered)
    assert not a.closed
    assert not order_points(pts.xyz[a.inliers])[1]
