"""The cloud analysis' shortcuts against the plain computations they replace, bitwise:
the group means of every prefix size from one running sum (``np.mean`` of each prefix),
and of the whole groups from it (``np.mean``, in pca and the quadratic scatter),
medians from a sort (``np.median``), the centred PCA fed those means (``pca`` of the
prefix), a kept KD-tree query answering a later one (``cKDTree.query``), and the
skeleton's twig pruning that stops a walk once it is long enough (the full walk), and
the projection's segment vectors and lengths taken per segment (per candidate pair)."""

from __future__ import annotations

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


def _prune_walking_every_twig(adj: list[list[int]], c: np.ndarray, min_len: float
                              ) -> list[set[int]]:
    """The skeleton's twig pruning as it was: every walk goes on to the first junction
    (or the chain's end), however long it already is."""
    nbr = [set(a) for a in adj]
    for _ in range(4):
        changed = False
        for leaf in [i for i, a in enumerate(nbr) if len(a) == 1]:
            if len(nbr[leaf]) != 1:
                continue
            walk, prev, cur, length = [leaf], -1, leaf, 0.0
            while len(nbr[cur]) <= 2:
                nxt = [j for j in nbr[cur] if j != prev]
                if not nxt:
                    break
                step = c[nxt[0]] - c[cur]
                length += math.sqrt(step.dot(step))
                prev, cur = cur, nxt[0]
                if len(nbr[cur]) <= 2:
                    walk.append(cur)
            if len(nbr[cur]) >= 3 and length < min_len:
                for j in walk:
                    for o in list(nbr[j]):
                        nbr[o].discard(j)
                    nbr[j] = set()
                changed = True
        if not changed:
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


def _segment_candidates_per_pair(pts, verts, valid, k, extend):
    """The projection's candidate segments as they were: each pair's segment vector and
    squared length computed for that pair."""
    m = len(verts)
    k = min(k, m)
    _, nn = cKDTree(verts).query(pts, k=k)
    nn = nn.reshape(len(pts), k)
    cand = np.concatenate([nn - 1, nn], axis=1)
    ok = (cand >= 0) & (cand < m - 1)
    cand = np.clip(cand, 0, max(m - 2, 0))
    ok &= valid[cand]
    a = verts[cand]
    ab = verts[cand + 1] - a
    ap = pts[:, None, :] - a
    den = np.einsum("nkd,nkd->nk", ab, ab)
    t = np.einsum("nkd,nkd->nk", ap, ab) / np.where(den > 0, den, 1.0)
    if extend:
        t = np.clip(t, np.where(cand == 0, -np.inf, 0.0), np.where(cand == m - 2, np.inf, 1.0))
    else:
        t = np.clip(t, 0.0, 1.0)
    diff = ap - t[..., None] * ab
    dist = np.where(ok, np.sqrt(np.einsum("nkd,nkd->nk", diff, diff)), np.inf)
    lone = ~ok.any(axis=1)
    if lone.any():
        dist[lone] = np.linalg.norm(pts[lone, None, :] - a[lone], axis=2)
    t = np.where(ok, t, 0.0)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(pts))
    return cand[rows, best], t[rows, best], dist[rows, best]


@pytest.mark.parametrize("d", [2, 3])
def test_segment_candidates_from_segment_vectors_are_the_per_pair_ones(d: int) -> None:
    rng = np.random.default_rng(40 + d)
    for _ in range(60):
        m = int(rng.integers(2, 300))
        s = np.sort(rng.uniform(0, 5, m))
        verts = np.column_stack([s, np.sin(s), 0.1 * s][:d]) * 10.0 ** rng.uniform(-2, 3)
        verts += rng.normal(size=d) * 10.0 ** rng.uniform(0, 5)
        if rng.random() < 0.3:
            verts[rng.integers(0, m)] = verts[0]  # a zero-length or folded segment
        valid = rng.random(m) < 0.9
        valid[-1] = False
        pts = verts[rng.integers(0, m, 300)] + rng.normal(0, 0.05 * np.ptp(verts), (300, d))
        for k, extend in ((4, False), (4, True), (1, False), (9, True)):
            got = _segment_candidates(pts, verts, valid, k, extend)
            ref = _segment_candidates_per_pair(pts, verts, valid, k, extend)
            for a, b in zip(got, ref):
                assert np.array_equal(a, b)
