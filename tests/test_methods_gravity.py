"""Gravity method (paper §3.2.1): weighted centroids, ordered / guided / stochastic,
paper claims (54 % default, 5 % on variable density) and quality floors."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.methods.gravity import (
    gravity_guided,
    gravity_ordered,
    gravity_stochastic,
)
from curveflow.nodes.methods.nodes import gravity_node
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.types import Points, Skeleton


def _d(result, ref, inp):
    return deviation(result, list(ref.branches), inp)["d_percent"]


def _run(pts, guide=None, **params):
    return gravity_node.run(gravity_node.params(**params), points=pts, guide=guide)


# --- the centroid itself -------------------------------------------------------------------


def test_weighted_centroid_formula_ordered():
    x = np.column_stack([np.arange(7.0), [0, 0, 0, 3, 0, 0, 0]])
    w = np.array([1, 1, 1, 2, 1, 1, 1.0])
    y = gravity_ordered(x, iterations=1, half_window=1, weights=w, reinsert_ends=False)
    # c0 = Σ c_i k_i / Σ k_i over i = 2, 3, 4
    np.testing.assert_allclose(y[3], [3.0, 6 / 4])
    np.testing.assert_allclose(y[0], x[0])  # truncated symmetric window at the end


def test_stochastic_uniform_centroid_on_a_straight_band_converges_to_the_axis():
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(0, 2, 5000), rng.normal(0, 0.02, 5000)])
    y = gravity_stochastic(x, radius=0.1, seed=0)
    assert np.abs(y[:, 1]).mean() < 0.004
    # anti-shrinkage: the ends stay where the data ends
    assert y[:, 0].min() < 0.05 and y[:, 0].max() > 1.95


# --- paper claims and quality floors ------------------------------------------------------

SMOOTH = ["open", "closed", "smooth_joints"]


@pytest.mark.parametrize("kind", SMOOTH)
def test_paper_defaults_reach_54_percent_3d_unordered(kind):
    # paper §4 / Fig. 7: 3D, unordered, 3 iterations → "54 % by default"
    pts, ref = synth_cloud(kind, dim=3, n=2000, noise=0.02, seed=1)
    d = _d(_run(pts)["points"].xyz, ref, pts.xyz)
    assert d >= 54, f"d%={d:.1f}"


@pytest.mark.parametrize("kind", ["open", "smooth_joints"])
@pytest.mark.xfail(reason="measured d%=20.3 (open), 10.2 (smooth_joints): 5 × resolution "
                   "is too small a neighbourhood in dense 2D bands", strict=False)
def test_paper_defaults_reach_54_percent_2d_unordered(kind):
    pts, ref = synth_cloud(kind, dim=2, n=2000, noise=0.02, seed=1)
    assert _d(_run(pts)["points"].xyz, ref, pts.xyz) >= 54


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kind", SMOOTH)
def test_auto_ordered_reaches_85(kind, dim):
    pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=0.02, seed=1, ordered=True)
    out = _run(pts, preset="auto")
    d = _d(out["points"].xyz, ref, pts.xyz)
    assert d >= 85, f"d%={d:.1f}"
    assert len(out["skeleton"].branches) == 1


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kind", SMOOTH)
def test_auto_unordered_reaches_85(kind, dim):
    # measured (seed 1; before the 160-point windows and the κσ² density correction):
    # 2D open 89.7 (84.7), closed 89.1 (84.3), smooth_joints 88.4 (79.7);
    # 3D open 88.2 (86.6), closed 87.8 (85.1), smooth_joints 87.0 (85.3)
    pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=0.02, seed=1)
    d = _d(_run(pts, preset="auto")["points"].xyz, ref, pts.xyz)
    assert d >= 85, f"d%={d:.1f}"


@pytest.mark.parametrize("kind", SMOOTH)
def test_auto_unordered_density_correction_removes_the_inward_offset(kind, monkeypatch):
    # the inner side of a bent band is denser, so window fits sit ≈ κσ² inside the
    # curve (measured, seed 1: 0.05–0.07σ); the correction leaves 0.01–0.03σ
    from scipy.spatial import cKDTree

    from curveflow.nodes.methods.gravity import stochastic as g

    pts, ref = synth_cloud(kind, dim=2, n=2000, noise=0.02, seed=1)
    line = ref.branches[0]

    def inward(y):  # mean offset from the reference along its inward normal
        j = np.clip(cKDTree(line).query(y)[1], 2, len(line) - 3)
        t = line[j + 2] - line[j - 2]
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        c = line[j + 2] - 2 * line[j] + line[j - 2]
        c -= t * np.einsum("md,md->m", c, t)[:, None]
        n = c / np.maximum(np.linalg.norm(c, axis=1, keepdims=True), 1e-30)
        return float(np.einsum("md,md->m", y - line[j], n).mean())

    y = gravity_stochastic(pts.xyz, preset="auto", quadratic=True)
    monkeypatch.setattr(g, "_density_shift", lambda y, cov, r: np.zeros_like(y))
    y0 = gravity_stochastic(pts.xyz, preset="auto", quadratic=True)
    assert inward(y0) > 0.03 * 0.02, f"uncorrected offset {inward(y0) / 0.02:.3f}σ"
    assert abs(inward(y)) < 0.5 * inward(y0), f"{inward(y) / 0.02:.3f}σ vs {inward(y0) / 0.02:.3f}σ"


def test_variable_density_paper_default_is_poor_and_a_guide_helps():
    # paper §4: "underperforms (5 %) for clouds with highly variable point density unless
    # paired with … Trend". Measured 2D: stochastic paper default ≈ 8 %; with a guide
    # (here the reference thinned and offset by noise, standing in for a Trend result)
    # the slab centroids reach ≥ 50 %.
    pts, ref = synth_cloud("variable_density", dim=2, n=2000, noise=0.02, seed=1)
    d_plain = _d(_run(pts)["points"].xyz, ref, pts.xyz)
    rng = np.random.default_rng(0)
    rough = ref.branches[0][::50] + rng.normal(0, 0.01, ref.branches[0][::50].shape)
    guide = Skeleton(np.vstack([rough[0], rough[-1]]), (rough,), np.array([[0, 1]]))
    out = _run(pts, guide)
    d_guided = _d(out["points"].xyz, ref, pts.xyz)
    assert d_plain < 30, f"d%={d_plain:.1f}"
    assert d_guided > d_plain + 20, f"guided d%={d_guided:.1f} vs {d_plain:.1f}"


def test_guided_branching_keeps_topology_and_improves_guide():
    pts, ref = synth_cloud("branching", dim=3, n=3000, noise=0.02, seed=1)
    rng = np.random.default_rng(0)
    rough = tuple(b[::100] + rng.normal(0, 0.02, b[::100].shape) for b in ref.branches)
    for r in rough:
        r[0] = ref.nodes[0]  # all branches start at the junction
    nodes = np.vstack([ref.nodes[0]] + [r[-1] for r in rough])
    guide = Skeleton(nodes, rough, ref.edges)
    out = _run(pts, guide, preset="auto")
    skel = out["skeleton"]
    assert len(skel.branches) == 3 and len(skel.junctions) == 1
    # the junction moves ("meet") but stays within 2σ of the truth, shared by all branches
    assert np.linalg.norm(skel.junctions[0] - ref.nodes[0]) <= 2 * 0.02
    for b in skel.branches:
        np.testing.assert_allclose(b[0], skel.junctions[0])
    d_guide = _d(np.vstack(rough), ref, pts.xyz)
    d_out = _d(out["points"].xyz, ref, pts.xyz)
    assert d_out > d_guide + 10


def _trend(pts):
    from curveflow.nodes.methods.trend_nodes import trend_node

    return trend_node.run(trend_node.params(), points=pts)["skeleton"]


def test_guided_junction_meets_the_branches_paper_keeps_it():
    # the Trend guide with its junction moved 2σ off the truth: "meet" (auto) moves it
    # to the intersection of the refined branches' end lines (measured 0.003 from the
    # truth), "fixed" (paper) leaves it where the guide had it
    pts, ref = synth_cloud("branching", dim=3, n=5000, noise=0.02, seed=1)
    sk = _trend(pts)
    j = int(np.flatnonzero(sk.degrees() >= 3)[0])
    moved = sk.nodes[j] + np.array([0.04, 0.0, 0.0])
    branches = tuple(np.vstack([moved, b[1:]]) if a == j else
                     np.vstack([b[:-1], moved]) if e == j else b
                     for b, (a, e) in zip(sk.branches, sk.edges))
    nodes = sk.nodes.copy()
    nodes[j] = moved
    guide = Skeleton(nodes, branches, sk.edges)
    auto = _run(pts, guide, preset="auto")["skeleton"]
    assert np.linalg.norm(auto.junctions[0] - ref.nodes[0]) < 0.01
    paper = _run(pts, guide, preset="auto", joints="fixed")["skeleton"]
    np.testing.assert_allclose(paper.junctions[0], moved)


@pytest.mark.parametrize("seed", [0, 1])
def test_trend_gravity_bspline_chain_covers_the_branching_cloud(seed):
    # the paper's chain (graphs/paper/trend_gravity_bspline.json's cloud is seed 0).
    # Measured coverage % (seed 0 / 1), 2026-12-17: Trend 91.1 / 90.8; guided Gravity
    # 91.3 / 90.9 (moving to the full centroids it ended below its guide, 89.7 / 89.1:
    # the centroids' sampling noise added to a skeleton already within it — now each
    # move is cut to its part beyond that noise, guided._gain); the chain
    # 92.6 / 92.5 (92.1 / 92.6 before).
    from curveflow.nodes.evaluate.nodes import as_polylines
    from curveflow.nodes.fit.nodes import fit_bspline_node

    pts, ref = synth_cloud("branching", dim=3, n=5000, noise=0.02, seed=seed)
    sk = _trend(pts)
    g = _run(pts, sk, mode="guided", preset="auto")["skeleton"]
    fit = fit_bspline_node.run(fit_bspline_node.params(), points=g)["skeleton"]

    def cov(s):
        res, lines = as_polylines(s)
        return deviation(res, list(ref.branches), pts.xyz, lines)["coverage_percent"]

    c_trend, c_grav, c_chain = cov(sk), cov(g), cov(fit)
    assert c_chain >= 91.0, f"chain coverage {c_chain:.1f}"
    assert c_grav >= c_trend - 1.5, f"gravity {c_grav:.1f} vs its Trend guide {c_trend:.1f}"
    assert len(g.junctions) == 1


def test_guided_auto_keeps_a_guide_within_the_noise_and_moves_one_off_it(monkeypatch):
    # a straight band (σ = 0.02) and two guides: on its axis, and 3σ off it. The full
    # centroids move the first by their sampling noise (measured 0.0016 mean |y|); cut to
    # their part beyond it (guided._gain) it stays (0.0004). The second moves
    # nearly all the way to the axis either way (0.0006).
    from curveflow.nodes.methods.gravity import guided

    rng = np.random.default_rng(5)
    x = np.column_stack([rng.uniform(0, 2, 4000), rng.normal(0, 0.02, 4000)])
    line = np.column_stack([np.linspace(0, 2, 41), np.zeros(41)])

    def off_axis(guide):
        return float(np.abs(gravity_guided(x, [guide], preset="auto")[0][1:-1, 1]).mean())

    on, moved = off_axis(line), off_axis(line + [0.0, 0.06])
    monkeypatch.setattr(guided, "_gain", lambda m, *_: np.ones(len(m)))
    plain = off_axis(line)
    assert on < 0.4 * plain, f"guide on the axis: {on:.5f} vs full centroids {plain:.5f}"
    assert moved < 0.05 * 0.06, f"guide 3σ off: still {moved:.5f} off the axis"


def test_end_points_within_2_sigma_with_reinsertion():
    noise = 0.02
    pts, ref = synth_cloud("open", dim=2, n=2000, noise=noise, seed=1, ordered=True)
    y = _run(pts, preset="auto")["points"].xyz
    y_off = _run(pts, preset="auto", reinsert_ends=False)["points"].xyz
    err = [min(np.linalg.norm(p - ref.ends, axis=1)) for p in (y[0], y[-1])]
    assert max(err) <= 2 * noise, f"end errors {err}"
    err_off = [min(np.linalg.norm(p - ref.ends, axis=1)) for p in (y_off[0], y_off[-1])]
    assert max(err_off) >= max(err)


def test_attribute_weights_suppress_outliers():
    pts, ref = synth_cloud("open", dim=2, n=2000, noise=0.01, outliers=0.1, seed=1,
                           ordered=True)
    keep = (~pts.attributes["outlier"]).astype(float)
    pts = Points(pts.xyz, ordered=True, attributes={"inlier": keep})
    clean = ~keep.astype(bool)
    plain = _run(pts, preset="auto", weights="uniform")["points"].xyz
    weighted = _run(pts, preset="auto", weights="inlier")["points"].xyz
    assert _d(weighted[~clean], ref, pts.xyz[~clean]) > _d(plain[~clean], ref, pts.xyz[~clean])


def test_stochastic_output_is_unordered_with_empty_skeleton():
    pts, _ = synth_cloud("open", dim=3, n=1000, seed=0)
    out = _run(pts)
    assert not out["points"].ordered
    assert out["skeleton"].branches == () and out["skeleton"].dim == 3


def test_closed_ordered_skeleton_is_a_loop():
    pts, _ = synth_cloud("closed", dim=2, n=800, seed=0, ordered=True)
    skel = _run(pts, preset="auto")["skeleton"]
    assert skel.edges.tolist() == [[0, 0]]


def test_input_not_mutated_and_duplicates_ok():
    pts, _ = synth_cloud("open", dim=3, n=600, seed=0)
    dup = Points(np.repeat(pts.xyz, 2, axis=0))
    before = dup.xyz.copy()
    for preset in ("paper", "auto"):
        y = _run(dup, preset=preset)["points"].xyz
        assert np.isfinite(y).all() and len(y) > 10
    np.testing.assert_array_equal(dup.xyz, before)


# --- bad input -------------------------------------------------------------------------------


def test_radius_without_neighbours_names_the_fix():
    pts, _ = synth_cloud("open", dim=3, n=500, seed=0)
    with pytest.raises(ValueError, match="increase radius"):
        _run(pts, radius=1e-6)


def test_bad_modes_and_weights():
    pts, _ = synth_cloud("open", dim=2, n=300, seed=0)
    with pytest.raises(ValueError, match=r"preprocess\.order"):
        _run(pts, mode="ordered")
    with pytest.raises(ValueError, match="guide"):
        _run(pts, mode="guided")
    with pytest.raises(ValueError, match="attributes: branch, outlier, t"):
        _run(pts, weights="nope")
    with pytest.raises(ValueError, match="weights"):
        gravity_stochastic(pts.xyz, weights=np.zeros(len(pts)))
    with pytest.raises(ValueError, match="no branches"):
        gravity_guided(pts.xyz, [])


def test_too_few_and_zero_extent():
    with pytest.raises(ValueError, match="at least 5"):
        gravity_stochastic(np.random.default_rng(0).normal(size=(3, 2)))
    with pytest.raises(ValueError, match="zero-extent"):
        gravity_stochastic(np.ones((50, 3)))
    with pytest.raises(ValueError, match="zero-extent"):
        gravity_ordered(np.ones((50, 3)))
