"""Trend's shortcuts against the plain computations they replace, bitwise: the 2D
sphere clusters from sorted polar angles (the dense angle-matrix labelling), the label
counts and sums in one ``np.bincount`` (``np.add.at``), the trend merge without a close
pair (the general merge), the norms without ``np.linalg.norm``'s call overhead, and the
lateral fit's determinant rank test (never full rank where ``full_rank`` says not) and
full_rank's own shortcut (the eigenvalues of every matrix), and
the auto radius' balls as flat arrays (``query_ball_point``'s sorted lists, joined) and
their moments from the lower triangle of x·xᵀ (the full outer products), and the
refinement's points of one open window (the general runs of many windows), and the
end fits in one batch of local fits (each window's own fits), and the rows of a cloud
gathered by ``np.take`` / ``np.compress`` (fancy and boolean indexing)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curveflow.nodes.methods.trend import directions
from curveflow.nodes.methods.trend.directions import (
    _components,
    _core_labels,
    _core_labels_circle,
    _label_counts_sums,
    _merge_close,
    _small_core_labels_circle,
    _small_counts_sums,
)
from curveflow.nodes.methods.trend.refinement import _CAP, _Refiner, _take_runs, _window_runs
from curveflow.nodes.methods.trend.regression import (
    bend_corrected,
    clearly_full_rank,
    end_fit,
    full_rank,
    local_fits,
)
from curveflow.nodes.methods.trend.skeleton import ball_covariances, ball_rows, moment_features
from curveflow.nodes.methods.trend.tolerances import _CORE, _EXTRA_SEP_COS


def _projected_group(rng: np.random.Generator) -> np.ndarray:
    """2D unit vectors of a few noisy trends (one may straddle ±π) plus uniform strays,
    some rows repeated (ties of angles)."""
    k = int(rng.integers(1, 5))
    centres = rng.uniform(-math.pi, math.pi, k)
    if rng.random() < 0.4:
        centres[0] = math.pi - rng.uniform(0, 0.05)  # a trend across the ±π cut
    theta = np.concatenate([c + rng.normal(0, rng.uniform(0.02, 0.3), rng.integers(3, 60))
                            for c in centres] + [rng.uniform(-math.pi, math.pi,
                                                             rng.integers(0, 15))])
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    if rng.random() < 0.3:
        u = np.vstack([u, u[rng.integers(0, len(u), 5)]])
    return u[rng.permutation(len(u))]


@pytest.mark.parametrize("seed", range(4))
def test_circle_labels_match_the_angle_matrix(seed):
    rng = np.random.default_rng(seed)
    for _ in range(300):
        u = _projected_group(rng)
        link = float(rng.uniform(0.05, 0.6))
        frac = _CORE if rng.random() < 0.7 else float(rng.uniform(0.01, 1.0))
        S = u @ u.T
        ref = _core_labels(S, math.cos(link) <= S, frac)
        got = _core_labels_circle(u, link, frac)
        # the angle matrix and the polar angles may disagree on a pair exactly at the
        # link angle (cos vs arctan2 rounding): compare where no pair is that close
        theta = np.arctan2(u[:, 1], u[:, 0])
        gap = np.abs(np.angle(np.exp(1j * (theta[:, None] - theta[None, :]))))
        if np.any(np.abs(gap - link) < 1e-9):
            continue
        assert np.array_equal(got, ref)


@pytest.mark.parametrize("d", [2, 3])
def test_label_counts_and_sums_add_in_row_order(d):
    rng = np.random.default_rng(d)
    for _ in range(200):
        n, k = int(rng.integers(1, 300)), int(rng.integers(1, 8))
        labels = rng.integers(0, k, n)
        v = rng.normal(size=(n, d))
        ref = np.zeros((k, d))
        np.add.at(ref, labels, v)
        counts, sums = _label_counts_sums(labels, v, k)
        assert np.array_equal(sums, ref)
        assert np.array_equal(counts, np.bincount(labels, minlength=k))
        assert counts.dtype == np.int64


@pytest.mark.parametrize("d", [2, 3])
def test_small_counts_and_sums_are_the_array_ones(d):
    """The plain-Python counts and sums of a small group's labels (−1 left out) are
    _label_counts_sums' of the labels shifted by one, bin 0 dropped: the same floats."""
    rng = np.random.default_rng(86301 + d)
    for _ in range(500):
        n, k = int(rng.integers(1, 49)), int(rng.integers(1, 6))
        labels = rng.integers(-1, k, n)
        v = rng.normal(size=(n, d)) * rng.uniform(1e-3, 1e3)
        counts, sums = _small_counts_sums(labels.tolist(), v.tolist())
        kk = int(labels.max()) + 1
        ref_counts, ref_sums = _label_counts_sums(labels + 1, v, kk + 1)
        assert counts == ref_counts.tolist()[1:]
        assert sums == ref_sums.tolist()[1:]


@pytest.mark.parametrize("d", [2, 3])
def test_merge_without_a_close_pair_is_the_general_merge(d):
    rng = np.random.default_rng(10 + d)
    seen = 0
    for _ in range(500):
        c = int(rng.integers(2, 5))
        dirs = rng.normal(size=(c, d))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        sizes = np.sort(rng.integers(5, 200, c))[::-1].astype(np.int64)
        close = dirs @ dirs.T > _EXTRA_SEP_COS
        if close.sum() > c:
            continue
        seen += 1
        lab = _components(close)  # the general path: every trend its own component
        sums = dirs * sizes[:, None]
        sums /= np.linalg.norm(sums, axis=1, keepdims=True)
        order = np.argsort(-np.bincount(lab, weights=sizes), kind="stable")
        got_dirs, got_sizes = _merge_close(dirs, sizes)
        assert np.array_equal(got_dirs, sums[order])
        assert np.array_equal(got_sizes, sizes[order])
    assert seen > 100


@pytest.mark.parametrize("seed", range(2))
def test_small_circle_labels_are_the_array_labels(seed, monkeypatch):
    """The plain-Python labelling of small groups gives the array path's labels, ties of
    angles (repeated rows) and groups across ±π included."""
    rng = np.random.default_rng(60 + seed)
    monkeypatch.setattr(directions, "_SMALL_GROUP", 0)  # _core_labels_circle: arrays only
    for _ in range(3000):
        u = _projected_group(rng)[: int(rng.integers(1, 60))]
        link = float(rng.uniform(0.05, 0.6))
        frac = _CORE if rng.random() < 0.7 else float(rng.uniform(0.01, 1.0))
        theta = np.arctan2(u[:, 1], u[:, 0])
        order = np.argsort(theta, kind="stable")
        got = _small_core_labels_circle(theta[order].tolist(), order.tolist(), link, frac)
        assert np.array_equal(got, _core_labels_circle(u, link, frac))


@pytest.mark.parametrize("d", [2, 3])
def test_norms_without_linalg_norm(d):
    rng = np.random.default_rng(20 + d)
    D = rng.normal(size=(100_000, d)) * rng.uniform(1e-3, 1e3, (100_000, 1))
    assert np.array_equal(np.sqrt(np.add.reduce(D * D, axis=1)), np.linalg.norm(D, axis=1))
    D[::7] = 0.0
    D[1::7] *= 1e-160  # squares below the smallest double: zero without the root too
    assert np.array_equal(np.add.reduce(D * D, axis=1) != 0, np.linalg.norm(D, axis=1) != 0)
    for a in D[:2000]:
        assert math.sqrt(float(a @ a)) == np.linalg.norm(a)


@pytest.mark.parametrize("p", [2, 3])
def test_clearly_full_rank_implies_full_rank(p):
    """The plain-arithmetic sufficient test never claims a design full_rank rejects
    (degenerate designs: few distinct t, any scale, rounding-level spread), and decides
    the ordinary ones of the lateral fit (t/r spread over about [−1, 1]) by itself."""
    rng = np.random.default_rng(30 + p)
    ordinary = decided = 0
    for k in range(3000):
        n = int(rng.integers(p, 400))
        if k % 2:
            t = rng.choice(rng.uniform(-1.5, 1.5, int(rng.integers(1, 6))), n)
            t = t * 10.0 ** rng.uniform(-6, 2) + rng.normal(0, 10.0 ** rng.uniform(-16, -1), n)
        else:
            t = rng.uniform(-1.0, rng.uniform(-0.5, 1.0), n) * rng.uniform(0.3, 1.5)
            ordinary += n >= 8
        a = np.vstack([t ** i for i in range(3)])
        G = a @ a.T
        if clearly_full_rank(G.tolist(), p, n):
            decided += k % 2 == 0 and n >= 8
            assert full_rank(G[None, :p, :p], n)[0]
    assert decided > 0.9 * ordinary


def _eigen_full_rank(G: np.ndarray, rows: np.ndarray | int) -> np.ndarray:
    """The rank test by the eigenvalues of every matrix (full_rank before its shortcut)."""
    ev = np.linalg.eigvalsh(G)
    return ev[:, 0] > np.maximum(rows, G.shape[-1]) * np.finfo(float).eps * ev[:, -1]


@pytest.mark.parametrize("p", [2, 3])
def test_full_rank_decides_as_the_eigenvalues_do(p):
    """full_rank's determinant shortcut gives the eigenvalue test's answer on batches of
    ordinary, degenerate (few distinct u, rounding-level spread) and empty (G = 0, a
    window whose weights are all 0) designs, with per-window row counts."""
    rng = np.random.default_rng(50 + p)
    for _ in range(40):
        k = int(rng.integers(1, 200))
        n = rng.integers(0, 300, k)
        G = np.zeros((k, p, p))
        for j in range(k):
            if n[j] == 0 or rng.random() < 0.1:
                continue  # G = 0
            t = rng.uniform(-1, 1, n[j]) if rng.random() < 0.5 else \
                rng.choice(rng.uniform(-1, 1, int(rng.integers(1, 4))), n[j]) \
                + rng.normal(0, 10.0 ** rng.uniform(-16, -2), n[j])
            a = np.vstack([t ** i for i in range(p)]) * 10.0 ** rng.uniform(-3, 3)
            G[j] = a @ a.T
        assert np.array_equal(full_rank(G, n), _eigen_full_rank(G, n))
        assert np.array_equal(full_rank(G, 7), _eigen_full_rank(G, 7))


def _joined_lists(tree: cKDTree, probe: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    lists = tree.query_ball_point(probe, r)
    return (np.array([len(li) for li in lists], dtype=np.int64),
            np.array([i for li in lists for i in li], dtype=np.int64))


@pytest.mark.parametrize("d", [2, 3])
def test_ball_rows_are_the_sorted_ball_lists_joined(d):
    """Random clouds with duplicate rows, and lattices whose points lie exactly at the
    radius (the ≤ r boundary), on trees of several leaf sizes."""
    rng = np.random.default_rng(40 + d)
    side = 9 if d == 2 else 5
    lattice = np.stack(np.meshgrid(*[np.arange(side) * 0.1] * d), -1).reshape(-1, d)
    for k in range(60):
        if k % 2:
            x, radii = lattice, (0.1, 0.2, math.sqrt(0.02), 0.3)
        else:
            x = rng.normal(size=(int(rng.integers(5, 800)), d)) * rng.uniform(0.01, 10)
            radii = tuple(float(np.ptp(x)) * rng.uniform(0.01, 0.5, 3))
        x = np.vstack([x, x[rng.integers(0, len(x), 7)]])
        tree = cKDTree(x, leafsize=int(rng.choice([1, 4, 16, 64])))
        probe = x[rng.choice(len(x), min(len(x), 100), replace=False)]
        for r in radii:
            got = ball_rows(cKDTree(probe), tree, r)
            ref = _joined_lists(tree, probe, r)
            assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])
            assert got[1].dtype == np.int64


@pytest.mark.parametrize("d", [2, 3])
def test_ball_covariances_from_the_lower_triangle(d):
    """The covariances as the full outer products x·xᵀ summed by ball."""
    rng = np.random.default_rng(50 + d)
    for _ in range(200):
        lens = rng.integers(1, 300, int(rng.integers(1, 40)))
        x = rng.normal(size=(int(lens.sum()), d)) * rng.uniform(1e-3, 1e3) + rng.normal(0, 10, d)
        starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
        n = lens[:, None]
        mean = np.add.reduceat(x, starts, axis=0) / n
        s2 = np.add.reduceat(x[:, :, None] * x[:, None, :], starts, axis=0) / n[:, :, None]
        got = ball_covariances(moment_features(x), lens, d)
        assert np.array_equal(got, s2 - mean[:, :, None] * mean[:, None, :])


def test_points_of_one_open_window_are_the_general_runs():
    rng = np.random.default_rng(60)
    for k in range(300):
        n = int(rng.integers(0, 3 * _CAP)) if k % 3 == 0 else int(rng.integers(0, 200))
        L = float(rng.uniform(0.1, 10))
        s = np.sort(rng.uniform(0, L, n))
        if n and k % 4 == 0:
            s[: n // 3] = 0.0  # ties at the window edges
        x = rng.normal(size=(n + 5, 2))
        idx = rng.permutation(n + 5)[:n]
        ref = _Refiner.__new__(_Refiner)
        ref.x = x
        lo, hi = sorted(rng.uniform(-0.2 * L, 1.2 * L, 2))
        if k % 5 == 0:
            lo, hi = hi, lo  # an empty window
        got = ref.points(s, idx, lo, hi)
        rows, arcs, _ = _take_runs(s, *_window_runs(s, np.array([lo]), np.array([hi]), L,
                                                     False))
        assert np.array_equal(got[0], x[idx[rows]]) and np.array_equal(got[1], arcs)


def _end_windows(rng: np.random.Generator, d: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Noisy ends of arcs or lines (u ≥ 0 as the refinement's end windows), some with
    strays, some with too few points to fit."""
    out = []
    for _ in range(int(rng.integers(1, 6))):
        n = int(rng.integers(2, 400))
        s = np.sort(rng.uniform(0.0, rng.uniform(0.05, 1.0), n))
        k = rng.uniform(0.0, 3.0) * rng.choice([0, 1])
        p = np.column_stack([s, 0.5 * k * s ** 2] + ([rng.normal(0, 0.01, n)] if d == 3 else []))
        p += rng.normal(0.0, rng.uniform(0.001, 0.05), p.shape)
        if rng.random() < 0.3:
            p[rng.integers(0, n, 3)] += rng.normal(0, 0.5, (3, d))
        out.append((p, s / (1.5 * s[-1]) * rng.uniform(0.7, 1.3)))
    return out


@pytest.mark.parametrize("d", [2, 3])
def test_end_fits_in_one_batch_are_each_windows_own(d):
    """The end lines' batch (lines, and a bent window's line and one-sided quadratic)
    gives every window the fits it gets alone; end_fit is the bend correction of them."""
    rng = np.random.default_rng(80 + d)
    for _ in range(150):
        wins = _end_windows(rng, d)
        quad = rng.random(len(wins)) < 0.5
        starts = np.concatenate([[0], np.cumsum([len(u) for _, u in wins])])
        coef, ok = local_fits(np.vstack([r for r, _ in wins]),
                              np.concatenate([u for _, u in wins]), starts, quad,
                              two_sided=False)
        for j, ((rel, u), q) in enumerate(zip(wins, quad)):
            alone, fine = local_fits(rel, u, np.array([0, len(u)]), bool(q), two_sided=False)
            assert fine[0] == ok[j]
            if ok[j]:
                assert np.array_equal(alone[0], coef[j])
            one = np.array([0, len(u)])
            lin, lok = local_fits(rel, u, one, False)
            qd, qok = local_fits(rel, u, one, True, two_sided=False)
            ref = bend_corrected(rel, u, lin[0] if lok[0] else None, qd[0] if qok[0] else None)
            got = end_fit(rel, u)
            assert (got is None) == (ref is None)
            if ref is not None:
                assert np.array_equal(got, ref)


@pytest.mark.parametrize("d", [2, 3, 5])
def test_take_and_compress_are_fancy_and_boolean_indexing(d):
    rng = np.random.default_rng(90 + d)
    for n in (0, 1, 7, 400, 5000):
        x = rng.normal(size=(max(n, 1), d))
        idx = rng.integers(0, len(x), int(rng.integers(0, 3 * n + 1)))
        assert np.array_equal(np.take(x, idx, axis=0), x[idx])
        assert np.take(x, idx, axis=0).shape == x[idx].shape
        m = rng.random(len(x)) < 0.5
        assert np.array_equal(np.compress(m, x, axis=0), x[m])
        assert np.compress(m, x, axis=0).shape == x[m].shape


@pytest.mark.parametrize("cyclic", [False, True])
def test_foot_lines_are_the_averages_with_and_across_corners(cyclic):
    """_foot_lines gives in one call the piece averaged corner to corner (the feet's
    line) and across its corners (the turn rates' line), each the plain average of the
    whole piece when it has no corner: the same array then."""
    from curveflow.nodes.geometry import corner_pieces, moving_average
    from curveflow.nodes.methods.trend.refinement import _foot_lines

    rng = np.random.default_rng(int(cyclic))
    t = np.linspace(0, 2 * np.pi, 80, endpoint=not cyclic)
    for corner in (False, True):
        line = np.column_stack([np.cos(t), np.sin(t)]) + rng.normal(0, 0.002, (80, 2))
        if corner:
            line[40:] = line[40] + (line[40:] - line[40]) * [1.0, -1.0]  # a fold at 40
        P = np.vstack([line, line[:1]]) if cyclic else line
        feet, plain = _foot_lines(P, 3, cyclic)
        whole = moving_average(line, 3, closed=cyclic, ends="shrink")
        if cyclic:
            whole = np.vstack([whole, whole[:1]])
        assert np.array_equal(plain, whole)
        pieces = corner_pieces(line, cyclic)
        assert (pieces is not None) == corner
        if pieces is None:
            assert feet is plain
        else:
            sharp = line.copy()
            for idx in pieces:
                sharp[idx] = moving_average(line[idx], 3, ends="shrink")
            assert np.array_equal(feet, np.vstack([sharp, sharp[:1]]) if cyclic else sharp)


def test_an_end_node_moved_inwards_by_about_r_leaves_no_fold() -> None:
    # the refinement moved the end node 0.032 inwards (r = 0.0285): the polyline ran
    # from it out to the old end and back (a fold of ≈ 2r of arc, seed 88632 of
    # variable_density/2D σ = 0.003 with its sparse tip kept); the chord over 2r
    # ended on the way back, pointed inwards, and nothing was trimmed
    from curveflow.nodes.methods.trend.refinement import _trim_ends

    r = 0.0285
    out = np.linspace(-0.004, -0.032, 5)  # the old vertices beyond the moved end
    back = np.linspace(-0.025, 0.3, 40)   # and the piece running inwards again
    Q = np.c_[np.r_[0.0, out, back], 0.002 * np.sin(np.r_[0.0, out, back] * 20)]
    trimmed = _trim_ends(Q, 2.0 * r)
    assert trimmed[0, 0] == 0.0 and (trimmed[1:, 0] >= 0).all()  # none beyond the end
    assert len(trimmed) == 1 + (back >= 0).sum()  # only the fold goes
