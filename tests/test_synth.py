"""Synthetic clouds: the noise they claim, the structure they claim, reproducibly."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.synth.clouds import KINDS, synth_cloud


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dim", [2, 3])
def test_noise_level_matches_sigma(kind, dim) -> None:
    pts, ref = synth_cloud(kind, dim=dim, n=4000, noise=0.02, seed=1)
    assert pts.xyz.shape == (4000, dim)
    d = polyline_distance(pts.xyz, ref.branches).mean()
    # mean distance of Gaussian offsets: σ·sqrt(2/π) in 2D, σ·sqrt(π/2) in 3D
    expected = 0.02 * (np.sqrt(2 / np.pi) if dim == 2 else np.sqrt(np.pi / 2))
    if kind == "variable_density":  # most points sit in the narrow dense part
        assert 0.4 * expected < d < expected
    else:
        assert d == pytest.approx(expected, rel=0.08)


def test_structure_of_reference() -> None:
    _, y = synth_cloud("branching", dim=3)
    assert len(y.branches) == 3 and len(y.junctions) == 1 and len(y.ends) == 3
    _, loop = synth_cloud("closed")
    assert len(loop.ends) == 0 and loop.edges[0, 0] == loop.edges[0, 1]
    _, arc = synth_cloud("open")
    assert len(arc.ends) == 2


def test_reproducible_and_outliers() -> None:
    a, _ = synth_cloud("angular", n=500, seed=7, outliers=0.1)
    b, _ = synth_cloud("angular", n=500, seed=7, outliers=0.1)
    np.testing.assert_array_equal(a.xyz, b.xyz)
    assert a.attributes["outlier"].sum() == pytest.approx(50, abs=5)


def test_ordered_follows_the_curve() -> None:
    pts, _ = synth_cloud("open", n=1000, ordered=True)
    assert pts.ordered and np.all(np.diff(pts.attributes["t"]) >= 0)


def test_bad_params() -> None:
    with pytest.raises(ValueError, match="kind must be one of"):
        synth_cloud("spiral")
    with pytest.raises(ValueError, match="at least 10"):
        synth_cloud("open", n=3)


def test_a_suite_drawn_from_fresh_seeds_has_the_same_grid_and_new_clouds() -> None:
    # the published figures' seeds by default; seed0 draws the same sections afresh
    from itertools import islice

    from curveflow.nodes.synth.suites import comparison_suite, hard_suite

    for suite, first in ((hard_suite, 1000), (comparison_suite, 500)):
        published = list(islice(suite(), 3))
        fresh = list(islice(suite(seed0=88000), 3))
        assert [c.seed for c in published] == [first, first + 1, first + 2]
        assert [c.seed for c in fresh] == [88000, 88001, 88002]
        assert [c.label for c in fresh] == [c.label for c in published]
        assert all(not np.array_equal(a.points.xyz, b.points.xyz)
                   for a, b in zip(published, fresh))


def _turns(line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A polyline's turning angle at each inner vertex (rad) and the mean length of the
    two segments beside it."""
    seg = np.diff(line, axis=0)
    ds = np.linalg.norm(seg, axis=1)
    t = seg / ds[:, None]
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", t[:-1], t[1:]), -1.0, 1.0))
    return ang, 0.5 * (ds[:-1] + ds[1:])


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dim", [2, 3])
def test_a_drawn_shape_keeps_its_type(kind, dim) -> None:
    # shape_seed draws the curve from the type's family (proportions, radii, angles,
    # corners at random, a random orientation): five of them, each with its structure,
    # a size of about 1, every radius of curvature ≥ 0.1 away from the corners, and the
    # noise the cloud claims
    published = synth_cloud(kind, dim=dim, n=2000, noise=0.02, seed=3)[1].branches
    seen = []
    for shape in range(5):
        pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=0.02, seed=3, shape_seed=shape)
        again, _ = synth_cloud(kind, dim=dim, n=2000, noise=0.02, seed=3, shape_seed=shape)
        np.testing.assert_array_equal(pts.xyz, again.xyz)
        assert len(ref.branches) == (3 if kind == "branching" else 1)
        assert len(ref.junctions) == (1 if kind == "branching" else 0)
        assert len(ref.ends) == {"branching": 3, "closed": 0}.get(kind, 2)
        line = np.vstack(ref.branches)
        assert 0.5 < np.linalg.norm(np.ptp(line, axis=0)) < 2.0
        for b in ref.branches:
            ang, ds = _turns(b)
            sharp = ang > 0.5
            if kind == "angular":  # the corners: 2 or 3, each turning 70°–120°
                assert sharp.sum() in (2, 3)
                assert np.all((np.rad2deg(ang[sharp]) > 65) & (np.rad2deg(ang[sharp]) < 125))
            else:
                assert not sharp.any()
            assert np.min(ds[~sharp] / np.maximum(ang[~sharp], 1e-300)) >= 0.1
        d = polyline_distance(pts.xyz, ref.branches).mean()
        expected = 0.02 * (np.sqrt(2 / np.pi) if dim == 2 else np.sqrt(np.pi / 2))
        if kind == "variable_density":
            assert 0.4 * expected < d < expected
        else:
            assert d == pytest.approx(expected, rel=0.1)
        seen.append(line)
    for i, line in enumerate(seen):  # every shape its own, none the published one
        others = [*seen[:i], *seen[i + 1:], np.vstack(published)]
        assert all(a.shape != line.shape or not np.allclose(a, line, atol=0.01)
                   for a in others)


def test_a_shape_seed_must_be_a_non_negative_integer() -> None:
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="shape_seed"):
            synth_cloud("open", shape_seed=bad)


def test_a_suite_drawn_around_fresh_shapes_keeps_its_grid_and_seeds() -> None:
    from itertools import islice

    from curveflow.nodes.synth.suites import classification_suite, hard_suite

    for suite in (hard_suite, classification_suite):
        published = list(islice(suite(), 2))
        shaped = list(islice(suite(shapes=True), 2))
        assert [c.shape_seed for c in published] == [None, None]
        assert [c.shape_seed for c in shaped] == [c.seed for c in published]
        assert [c.label for c in shaped] == [c.label for c in published]
        assert all(not np.allclose(a.reference.branches[0][:50], b.reference.branches[0][:50])
                   for a, b in zip(published, shaped))
