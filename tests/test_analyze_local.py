"""The analysis reads an ordered section locally: the outlier distance follows the band's
own width (``outlier_distances``), the density is counted along the stored order
(``sequence_positions``). Clouds: fresh seeds 80190–80199, put in curve order by
``order_points`` as the benchmarks do."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.analyze.profile import sequence_positions
from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.synth.clouds import synth_cloud


def _ordered(kind: str, **kw):
    pts, ref = synth_cloud(kind, **kw)
    idx, _ = order_points(pts.xyz)
    return pts.xyz[idx], pts.attributes["outlier"][idx], list(ref.branches)


@pytest.mark.parametrize("kind,seed", [("open", 80190), ("closed", 80191),
                                       ("smooth_joints", 80192), ("angular", 80193)])
def test_even_band_keeps_no_far_outlier(kind: str, seed: int) -> None:
    """An even band σ = 0.03 with 5 % outliers: T = max(6 σ̂ₗ, R), not 2 R ≈ 11–13 σ̂.
    Before, 14–19 of the 28–36 outliers farther than 8σ from the curve were kept, and
    the chain followed them; now 0–4 (T widens where the skeleton cuts a corner or
    ends, by up to 1.7× here)."""
    x, out, ref = _ordered(kind, dim=3, n=1500, noise=0.03, outliers=0.05, seed=seed)
    a = analyze_cloud(x, stored_ordered=True)
    truth = polyline_distance(x, ref)
    far = out & (truth > 8 * 0.03)
    assert far.sum() >= 25
    assert (far & a.inliers).sum() <= 0.15 * far.sum()
    assert (~out & ~a.inliers).sum() <= 0.005 * (~out).sum()
    assert a.outlier_distance == pytest.approx(max(6 * a.noise, a.scale.radius))
    assert a.spur_band == pytest.approx(max(6 * a.noise, 2 * a.scale.radius))


@pytest.mark.parametrize("dim", [2, 3])
def test_wide_end_of_a_variable_width_band_is_kept(dim: int) -> None:
    """The worn end of a cornice is 3× wider than its sharp end: its points lie up to
    ~12 σ̂ (2 R) from the skeleton, and the local T follows them."""
    x, out, _ = _ordered("variable_density", dim=dim, n=2000, noise=0.03, seed=80198)
    a = analyze_cloud(x, stored_ordered=True)
    assert (~out & ~a.inliers).sum() <= 0.005 * len(x)
    assert a.outlier_distance_max > 1.5 * a.outlier_distance


@pytest.mark.parametrize("seed", [80194, 80195, 80196, 80197])
def test_ordered_variable_density_section_is_read_as_such(seed: int) -> None:
    """Density ratio 8, σ = 0.003: the skeleton's main path misses the sparse stretch
    (its voxels lack support), so the density along it looked even (CV 0.19–0.39, 2 of
    these 4 read as open); along the stored order the sparse stretch counts."""
    x, _, _ = _ordered("variable_density", dim=2, n=400, noise=0.003, density_ratio=8,
                         seed=seed)
    a = analyze_cloud(x, stored_ordered=True)
    assert a.organised
    assert a.distribution == "variable_density"
    assert a.profile.density.density_cv >= 0.4


@pytest.mark.parametrize("kind", ["open", "closed", "smooth_joints"])
@pytest.mark.parametrize("dim", [2, 3])
def test_ordered_even_density_stays_even(kind: str, dim: int) -> None:
    x, _, _ = _ordered(kind, dim=dim, n=1500, noise=0.01, outliers=0.05, seed=80199)
    a = analyze_cloud(x, stored_ordered=True)
    assert a.organised
    assert "variable_density" not in a.features
    assert a.profile.density.density_cv < 0.25


def test_sequence_positions_measure_arc_length() -> None:
    """Feet on the block-mean polyline: a noisy ordered quarter circle of radius 1 with
    a density ratio of 8 spans π/2 (raw chords would give ~ n·σ), and each point's
    position is its true arc length within a few σ."""
    rng = np.random.default_rng(80199)
    u = np.sort(np.concatenate([rng.uniform(0, 0.8, 800), rng.uniform(0.8, 1.0, 25)]))
    theta = u * np.pi / 2
    sigma = 0.005
    x = np.c_[np.cos(theta), np.sin(theta)] * (1 + sigma * rng.standard_normal(len(u)))[:, None]
    s = sequence_positions(x, False, sigma, np.pi / 2)
    assert s.max() == pytest.approx(np.pi / 2, rel=0.02)
    assert np.abs(s - s.min() - theta).max() < 0.03


def test_band_edge_is_no_lost_stretch() -> None:
    """The lost-stretch exception asks whether the skeleton covers a stretch (its error
    is up to 2 R), not whether a point is past the noise band: with the local T in its
    place, outliers beside the band whose neighbours are the band's edge passed for a
    lost stretch. 2D open arcs, σ = 0.03, 5 % outliers, ten seeds: 25 outliers farther
    than 8σ from the curve were kept that way; 5 now."""
    kept = 0
    for seed in range(80190, 80200):
        x, out, ref = _ordered("open", dim=2, n=1500, noise=0.03, outliers=0.05, seed=seed)
        a = analyze_cloud(x, stored_ordered=True)
        kept += int((out & a.inliers & (polyline_distance(x, ref) > 8 * 0.03)).sum())
    assert kept <= 10


def test_distinct_rows_counts_exactly_below_enough_and_stops_at_it() -> None:
    from curveflow.nodes.analyze.cloud import _distinct_rows

    rng = np.random.default_rng(2)
    few = np.repeat(rng.normal(size=(7, 3)), 30, axis=0)[rng.permutation(210)]
    assert _distinct_rows(few, 10) == 7  # counted over every row
    many = np.vstack([np.zeros((60, 3)), rng.normal(size=(12, 3))])  # distinct ones late
    assert _distinct_rows(many, 10) == 10
    assert _distinct_rows(rng.normal(size=(500, 2)), 10) == 10


def test_voxel_labels_by_integer_key_follow_the_sorted_cells() -> None:
    # the skeleton's voxel centroids: one integer key per cell gives the labels np.unique
    # gives on the cell rows (same grouping, same order)
    from curveflow.nodes.analyze.skeleton import _thin

    rng = np.random.default_rng(4)
    for d in (2, 3):
        x = np.cumsum(rng.normal(0, 0.01, (800, d)), axis=0)
        h = 0.02
        cell = np.floor((x - x.min(axis=0)) / h).astype(np.int64)
        _, inv = np.unique(cell, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        c = np.zeros((inv.max() + 1, d))
        np.add.at(c, inv, x)
        c /= np.bincount(inv)[:, None]
        from scipy.spatial import cKDTree

        from curveflow.nodes.geometry import pca

        tree = cKDTree(x)
        for _ in range(2):  # the two projections _thin applies
            _, nn = tree.query(c, k=12)
            mu, _, v = pca(x[nn])
            t = v[:, :, 0]
            c = mu + np.einsum("qd,qd->q", c - mu, t)[:, None] * t
        np.testing.assert_array_equal(_thin(x, tree, h, 12), c)
