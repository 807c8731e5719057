"""The cloud analysis' shortcuts against the plain computations they replace, bitwise:
the group means of every prefix size from one running sum (``np.mean`` of each prefix),
and of the whole groups from it (``np.mean``, in pca and the quadratic scatter),
medians from a sort (``np.median``), the centred PCA fed those means (``pca`` of the
prefix), and a kept KD-tree query answering a later one (``cKDTree.query``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curveflow.nodes.geometry.neighbourhood import KnnQuery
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
