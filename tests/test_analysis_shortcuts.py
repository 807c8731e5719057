"""The cloud analysis' shortcuts against the plain computations they replace, bitwise:
the group means of every prefix size from one running sum (``np.mean`` of each prefix),
and of the whole groups from it (``np.mean``, in pca and the quadratic scatter),
medians from a sort (``np.median``), the centred PCA fed those means (``pca`` of the
prefix), a kept KD-tree query answering a later one (``cKDTree.query``), and the
skeleton's twig pruning that stops a walk once it is long enough (the full walk), and
the projection's segment vectors and lengths taken per segment (per candidate pair)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curveflow.nodes.analyze.skeleton import _mst, _prune
from curveflow.nodes.geometry.neighbourhood import KnnQuery
from curveflow.nodes.geometry.projection import _segment_candidates
from curveflow.nodes.geometry.scale import (
    elongation,
    group_means,
    pca,
    robust_spread,
    running_sums,
    sorted_median,
)


def _groups(rng: np.random.Generator, d: int) -> np.ndarray:
    """(q, k, d) neighbourhoods of a noisy curve far from the origin (large offsets
    make any other summation order show in the last bits)."""
    q, k = int(rng.integers(1, 500)), int(rng.integers(2, 260))
    t = rng.uniform(-1, 1, (q, k, 1)) * 10.0 ** rng.uniform(-3, 1)
    g = t * rng.normal(size=d) + rng.normal(0, 10.0 ** rng.uniform(-4, -1), (q, k, d))
    return g + rng.normal(size=d) * 10.0 ** rng.uniform(0, 6)


@pytest.mark.parametrize("d", [2, 3])
def test_running_sums_give_every_prefix_mean(d: int) -> None:
    rng = np.random.default_rng(d)
    for _ in range(60):
        g = _groups(rng, d)
        sums = running_sums(g)
        for j in {0, 1, g.shape[1] // 3, g.shape[1] - 1}:
            plain = np.ascontiguousarray(g[:, : j + 1]).mean(axis=1)  # a fresh gather's
            assert np.array_equal(sums[:, j] / (j + 1), plain)
            assert np.array_equal(sums[:, j] / (j + 1), g[:, : j + 1].mean(axis=1))
        assert np.array_equal(group_means(g), g.mean(axis=1))


def test_sorted_median_is_numpys() -> None:
    rng = np.random.default_rng(4)
    for m in (1, 2, 3, 8, 9, 33, 128, 129, 400):
        a = rng.normal(size=(50, m)) * 10.0 ** rng.uniform(-3, 3)
        a[::7, : m // 2] = a[::7, :1]  # ties
        assert np.array_equal(sorted_median(a), np.median(a, axis=1))
        assert sorted_median(a[0]) == np.median(a[0])
        assert np.array_equal(sorted_median(np.abs(a)), np.median(np.abs(a), axis=1))


def test_planar_spreads_in_closed_form_are_the_eigen_ones() -> None:
    """Planar groups' robust spreads come in closed form (the 2 × 2 eigenvalues, the
    principal axis by atan2): the same, to rounding, as the batched eigen path they
    take embedded in 3D (z = 0), stragglers trimmed or not."""
    rng = np.random.default_rng(7)
    for _ in range(40):
        g = _groups(rng, 2)
        g[::5, 0] += 50 * g[::5, 1] - 49 * g[::5, 0]  # stragglers: the trimmed branch
        flat = robust_spread(g)
        eigen = robust_spread(np.concatenate([g, np.zeros(g.shape[:2] + (1,))], axis=2))
        assert np.all(np.abs(eigen[:, 2]) <= 1e-300)
        np.testing.assert_allclose(flat, eigen[:, :2], rtol=1e-9,
                                   atol=1e-12 * float(eigen[:, 0].max()))


@pytest.mark.parametrize("d", [2, 3])
def test_spreads_from_given_means_are_the_plain_ones(d: int) -> None:
    rng = np.random.default_rng(10 + d)
    for _ in range(40):
        g = _groups(rng, d)
        g[::5, 0] += 50 * g[::5, 1] - 49 * g[::5, 0]  # stragglers: the trimmed branch
        k = int(rng.integers(1, g.shape[1]))
        nb, mean = g[:, : k + 1], running_sums(g)[:, k] / (k + 1)
        fresh = np.ascontiguousarray(nb)  # what the search gathered before
        for a, b in zip(pca(nb, mean), pca(fresh)):
            assert np.array_equal(a, b)
        assert np.array_equal(robust_spread(nb, mean), robust_spread(fresh))
        for robust in (False, True):
            for a, b in zip(elongation(nb, robust, mean), elongation(fresh, robust)):
                assert np.array_equal(a, b)


@pytest.mark.parametrize("d", [2, 3])
def test_kept_query_answers_as_a_new_one(d: int) -> None:
    rng = np.random.default_rng(20 + d)
    s = rng.uniform(0, 6, 700)
    x = np.column_stack([s, np.sin(s), 0.2 * s][:d]) + rng.normal(0, 0.02, (700, d))
    tree = cKDTree(x)
    centres = rng.choice(len(x), 300, replace=False)
    dist, idx = tree.query(x[centres], k=40)
    kept = KnnQuery(tree, centres, dist, idx)
    for points, k in ((centres[::-1], 40), (centres[rng.permutation(300)], 17),
                      (rng.choice(len(x), 200, replace=False), 25),  # some not kept
                      (centres[:50], 60)):  # more neighbours than kept
        got = kept.of(points, k)
        plain = tree.query(x[points], k=k)
        assert np.array_equal(got[0], plain[0]) and np.array_equal(got[1], plain[1])


def _twig(nbr: list[set[int]], leaf: int) -> tuple[list[int], int]:
    """The vertices from ``leaf`` up to (not including) the first vertex of degree ≥ 3,
    and the vertex the walk ends at (that junction, or the chain's other end)."""
    path = [leaf]
    while True:
        ahead = [j for j in nbr[path[-1]] if len(path) < 2 or j != path[-2]]
        if len(nbr[path[-1]]) > 2 or not ahead:
            return path, path[-1]
        path.append(ahead[0])


def _prune_walking_every_twig(adj: list[list[int]], c: np.ndarray, min_len: float
                              ) -> list[set[int]]:
    """The skeleton's twig pruning by its definition: every twig walked to its end and
    measured (the same step arithmetic), dropped when it ends at a junction short."""
    nbr = [set(a) for a in adj]
    for _ in range(4):  # passes while twigs drop (each drop removes edges)
        edges = sum(map(len, nbr))
        for leaf in [i for i, a in enumerate(nbr) if len(a) == 1]:
            if len(nbr[leaf]) == 1:  # still a leaf after this pass's drops
                path, end = _twig(nbr, leaf)
                length = 0.0
                for a, b in itertools.pairwise(path):
                    length += math.sqrt((c[b] - c[a]).dot(c[b] - c[a]))
                if len(nbr[end]) >= 3 and length < min_len:  # the twig, not its junction
                    gone = set(path[:-1])
                    nbr = [set() if v in gone else a - gone for v, a in enumerate(nbr)]
        if sum(map(len, nbr)) == edges:
            break
    return nbr


@pytest.mark.parametrize("d", [2, 3])
def test_prune_stops_long_walks_with_the_same_tree(d: int) -> None:
    rng = np.random.default_rng(30 + d)
    pruned = 0
    for _ in range(40):
        # a noisy curve with spurs and a branch: twigs of every length, junctions
        s = np.linspace(0, rng.uniform(2, 6), int(rng.integers(30, 300)))
        c = np.column_stack([s, np.sin(s), 0.1 * s][:d])
        c += rng.normal(0, rng.uniform(0.005, 0.05), c.shape)
        arm = c[len(c) // 2] + np.outer(np.linspace(0, 1, 20), rng.normal(size=d))
        c = np.vstack([c, arm, c[rng.integers(0, len(c), 15)] + rng.normal(0, 0.1, (15, d))])
        adj = _mst(c, np.inf)
        for min_len in (0.02, 0.1, 0.3, 1.0, 3.0):
            got, ref = _prune(adj, c, min_len), _prune_walking_every_twig(adj, c, min_len)
            assert got == ref
            pruned += sum(map(len, adj)) > sum(map(len, got))
    assert pruned > 50  # the twigs were there to prune


def _pair_vectors(verts: np.ndarray, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each candidate pair's segment vector and squared length, computed per pair."""
    ab = verts[cand + 1] - verts[cand]
    return ab, np.einsum("nkd,nkd->nk", ab, ab)


@pytest.mark.parametrize("d", [2, 3])
def test_segment_candidates_from_segment_vectors_are_the_per_pair_ones(d: int) -> None:
    """The projection takes each segment's vector and squared length once and gathers
    them per candidate pair: bitwise the per-pair arithmetic; and its result is the
    exact nearest segment among the candidates (checked against every segment where
    the nearest vertex touches it)."""
    rng = np.random.default_rng(40 + d)
    for _ in range(60):
        m = int(rng.integers(2, 300))
        s = np.sort(rng.uniform(0, 5, m))
        verts = np.column_stack([s, np.sin(s), 0.1 * s][:d]) * 10.0 ** rng.uniform(-2, 3)
        verts += rng.normal(size=d) * 10.0 ** rng.uniform(0, 5)
        if rng.random() < 0.3:
            verts[rng.integers(0, m)] = verts[0]  # a zero-length or folded segment
        cand = rng.integers(0, m - 1, (300, 8))
        seg = verts[1:] - verts[:-1]
        ab, den = _pair_vectors(verts, cand)
        assert np.array_equal(seg[cand], ab)
        assert np.array_equal(np.einsum("sd,sd->s", seg, seg)[cand], den)
        valid = np.ones(m, bool)
        valid[-1] = False
        pts = verts[rng.integers(0, m, 300)] + rng.normal(0, 0.05 * np.ptp(verts), (300, d))
        j, t, dist = _segment_candidates(pts, verts, valid, 4, False)
        a = verts[j]
        foot = a + t[:, None] * (verts[j + 1] - a)
        np.testing.assert_allclose(np.linalg.norm(pts - foot, axis=1), dist, rtol=1e-9,
                                   atol=1e-12 * np.ptp(verts))


@pytest.mark.parametrize("d", [2, 3])
def test_quadratic_scatter_from_the_search_frames_is_the_plain_one(d: int) -> None:
    """The curve-scale search's last trial keeps its groups' PCA frames; the quadratic
    scatter from them is bitwise the one computed from the groups (in the centres'
    order, and gathered in another order, as the noise estimate asks for them)."""
    from curveflow.nodes.analyze.scale import GROUPS
    from curveflow.nodes.geometry import curve_scale, quadratic_scatter
    from curveflow.nodes.synth.clouds import synth_cloud

    for seed, kind in enumerate(("open", "closed", "variable_density", "angular")):
        pts, _ = synth_cloud(kind, dim=d, n=300 + 60 * seed,
                             noise=(0.003, 0.01, 0.02, 0.03)[seed],
                             outliers=0.02 * (seed % 2), seed=seed)
        found = curve_scale(pts.xyz, np.random.default_rng(seed), samples=400,
                            candidates=tuple(g - 1 for g in GROUPS), robust=True)
        assert found.reached and found.frames is not None
        q = found.neighbours.centres
        groups = pts.xyz[found.pool][found.neighbours.idx[:, : found.k + 1]]
        fast, plain = quadratic_scatter(found.frames), quadratic_scatter(groups)
        for a, b in zip(fast, plain):
            assert np.array_equal(a, b)
        perm = np.random.default_rng(seed).permutation(len(q))
        _, nn = found.neighbours.of(q[perm], found.k + 1)
        again = quadratic_scatter(pts.xyz[found.pool][nn])[0]
        assert np.array_equal(np.sort(again), np.sort(fast[0]))


def test_closed_by_order_from_the_organisation_feet_is_the_plain_one() -> None:
    """The organisation's feet of the inliers on the open main path stand in for
    _closed_by_order's own projection (a loop whose order crosses the path's gap, an
    open arch that does not)."""
    from curveflow.nodes.analyze.cloud import _closed_by_order, analyze_cloud
    from curveflow.nodes.analyze.profile import order_feet
    from curveflow.nodes.synth.clouds import synth_cloud

    asked = 0
    for seed in range(8):
        kind = ("closed", "open")[seed % 2]
        pts, _ = synth_cloud(kind, dim=2 + seed % 3 // 2, n=300, noise=0.01,
                             ordered=True, seed=seed)
        a = analyze_cloud(pts.xyz, stored_ordered=True)
        sk = replace_open(a.skeleton)
        seq = pts.xyz[a.inliers]
        far = float(a.outlier_distance)
        feet = order_feet(seq, sk.paths[0], False)
        assert _closed_by_order(seq, sk, far, feet) == _closed_by_order(seq, sk, far)
        asked += 1
    assert asked == 8


def replace_open(sk):
    """The skeleton with its loop flag cleared (the test asks the open case)."""
    from dataclasses import replace

    return replace(sk, closed=False)


@pytest.mark.parametrize("closed", [False, True])
def test_grown_feet_are_the_feet_of_all_the_points(closed: bool) -> None:
    """grown_feet projects only the added points: the same feet, bitwise, as
    order_feet of them all (on an open path and round a loop)."""
    from curveflow.nodes.analyze.profile import grown_feet, order_feet

    rng = np.random.default_rng(86300)
    t = np.linspace(0.0, 2.0 * np.pi * (0.9 if not closed else 1.0), 500, endpoint=not closed)
    x = np.column_stack([np.cos(t), np.sin(t)]) + rng.normal(0.0, 0.02, (500, 2))
    main = np.column_stack([np.cos(t[::10]), np.sin(t[::10])])
    before = rng.random(500) < 0.8
    after = before | (rng.random(500) < 0.5)
    feet = order_feet(x[before], main, closed)
    grown = grown_feet(x, before, after, feet, main, closed)
    assert after.sum() > before.sum()
    assert np.array_equal(grown, order_feet(x[after], main, closed))
