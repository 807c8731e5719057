"""Crawling method (paper §3.1.2): FitLine midpoints of random groups, two passes."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.geometry import spaced_subset
from curveflow.nodes.methods.crawling import crawling, group_scale
from curveflow.nodes.methods.nodes import crawling_node
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.types import Points


def _d_percent(result, ref, inp):
    return deviation(result, list(ref.branches), inp)["d_percent"]


def _run(pts, **params):
    return crawling_node.run(crawling_node.params(**params), points=pts)["points"]


def _ring(radius, n=3000, noise=0.01, seed=0):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 2 * np.pi, n)
    r = radius + rng.normal(0, noise, n)
    return np.column_stack([r * np.cos(t), r * np.sin(t)]), r


@pytest.mark.parametrize(("kind", "dim", "floor"), [
    ("open", 3, 75), ("closed", 3, 70), ("branching", 3, 70), ("open", 2, 60),
    ("closed", 2, 60),
])
def test_quality_on_unordered_clouds(kind, dim, floor):
    # measured (seed 1): 3D open 82, closed 77, branching 80; 2D open 70, closed 71
    pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=0.02, seed=1)
    out = _run(pts)
    assert out.ordered and out.dim == dim
    assert len(out) < len(pts) / 10  # the cloud is compressed to a sparse curve
    assert _d_percent(out.xyz, ref, pts.xyz) >= floor


def test_output_is_in_curve_order_and_closed_is_detected():
    x, _ = _ring(1.0)
    y, closed = crawling(x)
    assert closed
    ang = np.unwrap(np.arctan2(y[:, 1], y[:, 0]))
    steps = np.diff(ang)
    assert (np.sign(steps) == np.sign(np.median(steps))).mean() > 0.9
    assert abs(ang[-1] - ang[0]) > 1.9 * np.pi


def test_closed_high_curvature_contracts_as_the_paper_warns():
    # paper §4: "struggles with closed, high-curvature shapes". Measured (σ = 0.01):
    # radius 1: -0.0005 mean radial error; 0.3: -0.003; 0.15: -0.007; 0.08: -0.012
    errs = []
    for radius in (1.0, 0.15):
        x, _ = _ring(radius)
        y, _ = crawling(x)
        errs.append(np.linalg.norm(y, axis=1).mean() - radius)
    assert abs(errs[0]) < 0.002
    assert errs[1] < -0.004  # contraction, in the curve's inside direction
    assert errs[1] < 3 * errs[0] - 0.003


def test_seed_reproducible_and_stochastic():
    pts, _ = synth_cloud("open", dim=3, n=1500, seed=2)
    a, b = crawling(pts.xyz, seed=5)[0], crawling(pts.xyz, seed=5)[0]
    np.testing.assert_array_equal(a, b)
    c = crawling(pts.xyz, seed=6)[0]
    assert a.shape != c.shape or not np.allclose(a, c)


def test_second_iteration_compresses_further():
    pts, _ = synth_cloud("open", dim=3, n=2000, seed=2)
    one = crawling(pts.xyz, iterations=1)[0]
    two = crawling(pts.xyz, iterations=2)[0]
    assert len(two) < len(one)


def test_explicit_neighbours_and_centroid_midpoint():
    pts, ref = synth_cloud("open", dim=2, n=2000, seed=1)
    y, _ = crawling(pts.xyz, neighbours=40, midpoint="centroid")
    assert _d_percent(y, ref, pts.xyz) > 50


def test_group_scale_tracks_noise_width():
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 4, 20000)
    x = np.column_stack([t, rng.normal(0, 0.02, t.size)])
    rho = group_scale(x, rng=rng)
    assert 0.05 < rho < 0.3  # ≈ 5σ = 0.1


def test_spaced_subset_one_point_per_cell():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, (5000, 2))
    idx = spaced_subset(x, 0.1, rng)
    key = np.floor((x[idx] - x.min(axis=0)) / 0.1).astype(int)
    assert len(np.unique(key, axis=0)) == len(idx) <= 121


def test_duplicates_and_input_not_mutated():
    pts, _ = synth_cloud("closed", dim=3, n=800, seed=0)
    dup = Points(np.repeat(pts.xyz, 3, axis=0))
    before = dup.xyz.copy()
    out = _run(dup)
    assert np.isfinite(out.xyz).all() and len(out) > 10
    np.testing.assert_array_equal(dup.xyz, before)


def test_bad_input():
    with pytest.raises(ValueError, match="at least 8"):
        crawling(np.random.default_rng(0).normal(size=(5, 3)))
    with pytest.raises(ValueError, match="zero-extent"):
        crawling(np.ones((100, 3)))
    with pytest.raises(ValueError, match="neighbours"):
        crawling(np.random.default_rng(0).normal(size=(100, 3)), neighbours=2)
    with pytest.raises(ValueError, match="iterations"):
        crawling(np.random.default_rng(0).normal(size=(100, 3)), iterations=0)
    with pytest.raises(ValueError, match="NaN"):
        Points(np.array([[0.0, np.nan]]))
