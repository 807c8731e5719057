"""curveflow.nodes.geometry.scale and projection shortcuts: each against the plain
computation it stands for."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.geometry import curve_scale, pca, polyline_distance, robust_spread
from curveflow.nodes.geometry import scale as scale_module


def _robust_spread_everywhere(nb: np.ndarray) -> np.ndarray:
    """robust_spread's definition: the trimmed covariance recomputed in every group."""
    mu, _, v = pca(nb)
    c = nb - mu[:, None, :]
    along = np.einsum("qki,qi->qk", c, v[:, :, 0])
    rho = np.linalg.norm(c - along[:, :, None] * v[:, None, :, 0], axis=2)
    keep = (rho <= 5.0 * np.median(rho, axis=1, keepdims=True)).astype(float)
    cnt = keep.sum(axis=1)
    mu2 = np.einsum("qk,qki->qi", keep, nb) / cnt[:, None]
    c2 = (nb - mu2[:, None, :]) * np.sqrt(keep)[:, :, None]
    return np.linalg.eigvalsh(c2.swapaxes(1, 2) @ c2 / cnt[:, None, None])[:, ::-1]


@pytest.mark.parametrize("d", [2, 3])
def test_robust_spread_trims_only_the_groups_with_stragglers(d: int) -> None:
    rng = np.random.default_rng(3)
    t = rng.uniform(-1, 1, (200, 24))
    nb = np.zeros((200, 24, d))
    nb[:, :, 0] = t
    nb[:, :, 1:] = rng.uniform(-0.05, 0.05, (200, 24, d - 1))  # no point beyond 5× median
    nb[::4, 0, 1] = 1.2  # a straggler in every 4th group (the axis stays along t)
    lam = robust_spread(nb)
    np.testing.assert_allclose(lam, _robust_spread_everywhere(nb), rtol=1e-10, atol=1e-14)
    plain = pca(nb)[1]
    assert np.all(lam[::4, 1] < 0.1 * plain[::4, 1])  # the straggler no longer counts
    np.testing.assert_allclose(lam[1::4], plain[1::4], rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("noise", [0.003, 0.03])
def test_curve_scale_queries_in_stages_as_if_all_at_once(noise: float, monkeypatch) -> None:
    rng = np.random.default_rng(8)
    s = np.sort(rng.uniform(0, 2 * np.pi, 900))
    x = np.column_stack([np.cos(s), np.sin(s), 0.3 * np.sin(2 * s)])
    x += rng.normal(0, noise, x.shape)
    staged = curve_scale(x, np.random.default_rng(1), robust=True)
    first = scale_module._FIRST_QUERY
    monkeypatch.setattr(scale_module, "_FIRST_QUERY", 10_000)  # one query of all
    whole = curve_scale(x, np.random.default_rng(1), robust=True)
    assert staged.k == whole.k and staged.reached and whole.reached
    assert [t.k for t in staged.trials] == [t.k for t in whole.trials]
    np.testing.assert_allclose([t.elongation for t in staged.trials],
                               [t.elongation for t in whole.trials], rtol=1e-12)
    assert [t.radius for t in staged.trials] == [t.radius for t in whole.trials]
    if noise == 0.03:  # the search went past the first query
        assert staged.k > first


def test_polyline_distance_of_an_edge_array_is_that_of_its_edges() -> None:
    rng = np.random.default_rng(5)
    edges = rng.uniform(0, 1, (40, 2, 3))
    pts = rng.uniform(0, 1, (300, 3))
    np.testing.assert_array_equal(polyline_distance(pts, edges),
                                  polyline_distance(pts, list(edges)))
    # short edges along a smooth curve (a skeleton's): the nearest segment touches a
    # nearest vertex, so the distance is the exact one, the min over every edge
    s = np.linspace(0, 3, 81)
    chain = np.column_stack([np.cos(s), np.sin(s), 0.2 * s])
    short = np.stack([chain[:-1], chain[1:]], axis=1)
    q = chain[::4] + rng.normal(0, 0.01, (21, 3))
    a, ab = short[:, 0], short[:, 1] - short[:, 0]
    u = np.clip(np.einsum("qed,ed->qe", q[:, None] - a, ab) / (ab * ab).sum(axis=1), 0, 1)
    exact = np.linalg.norm(q[:, None] - (a + u[..., None] * ab), axis=2).min(axis=1)
    np.testing.assert_allclose(polyline_distance(q, short), exact, rtol=1e-12, atol=1e-15)
