"""Gravity guided by a known direction (paper §3.2.1, unordered sets with a known
movement direction, e.g. the Trend skeleton): each guide vertex moves across the
guide to the centroid of the points whose foot on the guide lies in its window.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import (
    CHI_MEDIAN,
    arc_length,
    as_coords,
    corner_pieces,
    end_line,
    end_stretch,
    fit_end_line,
    meet_lines,
    points_at,
    tangents,
)
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.methods.gravity.common import (
    BIG,
    Weights,
    auto_radius,
    is_gaussian,
    point_weights,
)

__all__ = ["gravity_guided"]

_GUIDED_MIN_COUNT = 30  # guided: a window widens (≤ 1.5 r) to hold this many points
_CORNER_ANGLE = 30.0  # guided "meet": corners cut like fit.bspline's default corner_angle
_JOINT_PULL = 0.05  # guided "meet": ε of the pull towards the old joint position


@dataclass(frozen=True)
class _Piece:
    """A stretch of one guide branch between joints: vertex indices into the branch."""

    branch: int
    idx: np.ndarray  # (k,) int64
    closed: bool  # a whole loop without corners


def _pieces(lines: list[np.ndarray], closed: list[bool], split: bool) -> list[_Piece]:
    """Guide branches cut at their corners (turn > ``_CORNER_ANGLE``, as fit.bspline
    cuts them) when ``split``; pieces share the corner vertex."""
    out = []
    for b, (y, cl) in enumerate(zip(lines, closed)):
        cut = corner_pieces(y, cl, _CORNER_ANGLE, min_vertices=7) if split else None
        if cut is None:
            out.append(_Piece(b, np.arange(len(y)), cl))
        else:
            out += [_Piece(b, idx, False) for idx in cut]
    return out


def _joints(pieces: list[_Piece], lines: list[np.ndarray], closed: list[bool],
            fixed_ends: list[tuple[bool, bool]]) -> list[list[tuple[int, int]]]:
    """Groups of (piece, side) that meet in one vertex: corners (two pieces of a branch)
    and junctions (the fixed ends of branches with identical coordinates there)."""
    first = {(p.branch, int(p.idx[0])): i for i, p in enumerate(pieces) if not p.closed}
    groups = [[(i, -1), (first[p.branch, int(p.idx[-1])], 0)] for i, p in enumerate(pieces)
              if not p.closed and (p.branch, int(p.idx[-1])) in first]
    ends: list[tuple[int, int]] = []
    for i, p in enumerate(pieces):
        if p.closed or closed[p.branch]:
            continue
        m = len(lines[p.branch])
        if p.idx[0] == 0 and fixed_ends[p.branch][0]:
            ends.append((i, 0))
        if p.idx[-1] == m - 1 and fixed_ends[p.branch][1]:
            ends.append((i, -1))
    if ends:
        at = np.array([lines[pieces[i].branch][pieces[i].idx[s]] for i, s in ends])
        _, grp = np.unique(at, axis=0, return_inverse=True)
        grp = np.asarray(grp).reshape(-1)
        groups += [[ends[k] for k in np.flatnonzero(grp == g)] for g in range(grp.max() + 1)]
    return groups


def _joint_stretches(pieces: list[np.ndarray], groups: list[list[tuple[int, int]]],
                     r: float) -> list[list[np.ndarray]]:
    """Per joint and incident (piece, side): the :func:`~curveflow.nodes.geometry.
    end_stretch` of arc distances [0.5 r, 2 r] from the joint on ``pieces`` (the guide),
    as indices counted from that end: the stretch the joint's end line is fitted to on
    every pass.

    Chosen once, on the guide, not on each pass's moved polyline: measured from the
    moved joint, the stretch followed the joint, and a joint that moved out past a
    rounded corner took in the rounded vertices next to it, whose tilted end lines
    moved it farther out on the next pass (angular 2D, σ = 0.02, n = 2000, the study's
    cloud: the guide's 65° corner, 9.5 mm from the true one, went to 5, 13 and 20 mm
    over the 3 passes, the chain's d% / coverage 88.8 / 90.4; chosen once 5, 7 and 6 mm,
    91.0 / 91.2; 12 fresh angular clouds 2D 88.6 → 89.6, 3D 90.6 → 91.2, none worse)."""
    return [[end_stretch(pieces[i] if s == 0 else pieces[i][::-1], 0.5 * r, 2.0 * r)
             for i, s in grp] for grp in groups]


def _feet(x: np.ndarray, pieces: list[np.ndarray], closed: list[bool], step: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Piece id, foot arc length and distance of every point on the nearest piece
    (nearest of samples every ``step`` along the pieces: arc error ≤ step/2)."""
    samples, pid, arc = [], [], []
    for i, (y, cl) in enumerate(zip(pieces, closed)):
        yy = np.vstack([y, y[:1]]) if cl else y
        s = arc_length(yy)
        a = np.linspace(0.0, s[-1], max(int(np.ceil(s[-1] / step)), 1) + 1)
        samples.append(points_at(yy, a, s))
        pid.append(np.full(len(a), i))
        arc.append(a)
    dist, j = cKDTree(np.vstack(samples)).query(x, workers=query_workers(len(x), 1))
    return np.concatenate(pid)[j], np.concatenate(arc)[j], dist


def _guide_radius(x: np.ndarray, pieces: list[np.ndarray], closed: list[bool],
                  rng: np.random.Generator) -> float:
    """3.5 σ̂, σ̂ the noise width measured as the median distance of (≤ 5000 random)
    points to the guide: median |N(0, σ²)| = 0.674σ across a 2D band, median of the
    Rayleigh distance 1.177σ across a 3D tube (``CHI_MEDIAN``). The same 3.5σ as the
    unordered auto radius (0.7 ρ, ρ ≈ 5σ), measured around the guide instead of by
    group elongation."""
    sub = x if len(x) <= 5000 else x[rng.choice(len(x), 5000, replace=False)]
    extent = float(np.ptp(np.vstack(pieces), axis=0).max())
    med = float(np.median(_feet(sub, pieces, closed, 0.005 * extent)[2]))
    return 3.5 * med / CHI_MEDIAN[x.shape[1] - 1]


def _foot_centroids(x: np.ndarray, pw: np.ndarray | None, pieces: list[np.ndarray],
                    closed: list[bool], r: float, gaussian: bool, min_count: int,
                    shrink: bool = False) -> np.ndarray:
    """(Σk, d) normal moves of all piece vertices (stacked) to their window centroids.

    The neighbours of vertex v (arc s_v on its piece) are the points whose foot lies on
    the same piece with |s − s_v| ≤ w and whose distance to the guide is ≤ r; w = r/2
    (the slab half width), widened to hold ``min_count`` points (≤ 1.5 r). With
    ``shrink`` each move m is cut to its part beyond the centroid's own sampling error
    (times :func:`_gain`).
    """
    pid, foot, dist = _feet(x, pieces, closed, 0.05 * r)
    near = dist <= r
    pid, foot, src = pid[near], foot[near], np.flatnonzero(near)
    arcs = [arc_length(y, cl) for y, cl in zip(pieces, closed)]
    span = max(a[-1] for a in arcs) + 4.0 * r + 1.0  # one sort key: piece·span + arc
    keys, ids = [pid * span + foot], [src]
    for i, cl in enumerate(closed):  # loops: the points near the seam once more, shifted
        if cl:
            length = arcs[i][-1]
            lo, hi = (pid == i) & (foot < 1.5 * r), (pid == i) & (foot > length - 1.5 * r)
            keys += [pid[lo] * span + foot[lo] + length, pid[hi] * span + foot[hi] - length]
            ids += [src[lo], src[hi]]
    key, ids = np.concatenate(keys), np.concatenate(ids)
    order = np.argsort(key, kind="stable")
    key, ids = key[order], ids[order]
    vkey = np.concatenate([i * span + a[:len(y)] for i, (a, y) in enumerate(zip(arcs, pieces))])
    w = np.full(len(vkey), 0.5 * r)
    if min_count > 0:
        cnt = np.searchsorted(key, vkey + w, "right") - np.searchsorted(key, vkey - w)
        w = np.where(cnt < min_count, np.minimum(1.5 * r, w * min_count / np.maximum(cnt, 1)), w)
    V = np.vstack(pieces)
    T = np.vstack([tangents(y, cl) for y, cl in zip(pieces, closed)])
    moments = _window_moments(w, key, ids, vkey, x, V, T, pw, gaussian)
    return moments[0] * _gain(*moments)[:, None] if shrink else moments[0]


def _window_moments(w: np.ndarray, key: np.ndarray, ids: np.ndarray, vkey: np.ndarray,
                    x: np.ndarray, V: np.ndarray, T: np.ndarray, pw: np.ndarray | None,
                    gaussian: bool) -> tuple[np.ndarray, ...]:
    """Per vertex v, over the points i with |key_i − vkey_v| ≤ w_v (sorted ``key``,
    point ids ``ids``): the weighted mean normal offset m_v = Σkᵢnᵢ / Σkᵢ (k, d), Σkᵢ‖nᵢ‖²,
    Σkᵢ and Σkᵢ² ((k,) each), nᵢ = (I − t tᵀ)(xᵢ − v) the normal part of point i's offset
    from the vertex (tangent t, ``T``)."""
    d = x.shape[1]
    lo, hi = np.searchsorted(key, vkey - w), np.searchsorted(key, vkey + w, "right")
    n = hi - lo
    cid = np.repeat(np.arange(len(vkey)), n)  # window of every gathered point
    pos = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + np.repeat(lo, n)
    pts = ids[pos]
    rel = x[pts] - V[cid]
    rel -= T[cid] * np.einsum("md,md->m", rel, T[cid])[:, None]  # normal part only
    k = np.ones(len(pts)) if pw is None else pw[pts]
    if gaussian:  # Gaussian of the foot offset, s = w/2
        k = k * np.exp(-0.5 * ((key[pos] - vkey[cid]) / (0.5 * w[cid])) ** 2)
    ksum = np.bincount(cid, k, len(V))
    mean = np.column_stack([np.bincount(cid, k * rel[:, j], len(V)) for j in range(d)])
    mean /= np.where(ksum > 0, ksum, 1.0)[:, None]
    mean[ksum <= 0] = 0.0
    second = np.bincount(cid, k * np.einsum("md,md->m", rel, rel), len(V))
    return mean, second, ksum, np.bincount(cid, k * k, len(V))


def _gain(m: np.ndarray, second: np.ndarray, ksum: np.ndarray,
          k2sum: np.ndarray) -> np.ndarray:
    """(k,) gain max(0, 1 − se²/‖m‖²) in [0, 1] of the moves ``m`` (k, d).

    m is the weighted mean of the points' normal offsets from the vertex; with
    ``second`` = Σkᵢ‖nᵢ‖², ``ksum`` = Σkᵢ and ``k2sum`` = Σkᵢ² of its window, the
    offsets' total variance is v = second/Σk − ‖m‖² and the mean's squared standard
    error se² = v·Σk²/(Σk)² (v/n for equal weights). Were the vertex on the curve,
    E‖m‖² = se²; otherwise E‖m‖² = ‖μ‖² + se² for a true offset μ, so ‖m‖² − se²
    estimates the signal's power and the gain is its share of ‖m‖² (the positive-part,
    Wiener-type shrinkage, no tuned constant). A guide already within the noise of its
    windows (a Trend skeleton, fitted by local regression on the same points) stays
    where it is instead of taking the centroids' sampling noise, and their slab bias on
    a bend, on every pass; a guide off the data by several standard errors moves
    almost the whole way (measured in docs/methods.md, Gravity)."""
    safe = np.where(ksum > 0, ksum, 1.0)
    m2 = np.einsum("md,md->m", m, m)
    se2 = np.maximum(second / safe - m2, 0.0) * k2sum / safe**2
    gain = np.where(m2 > 0, np.maximum(0.0, 1.0 - se2 / np.where(m2 > 0, m2, 1.0)), 0.0)
    return gain


def gravity_guided(
    xyz: np.ndarray, branches: list[np.ndarray], *, closed_branches: list[bool] | None = None,
    fixed_ends: list[tuple[bool, bool]] | None = None, iterations: int = 3,
    radius: float = 0.0, weights: Weights = "uniform", preset: str = "paper",
    joints: Literal["fixed", "meet"] | None = None, seed: int = 0,
) -> list[np.ndarray]:
    """Refine guide polylines: each vertex moves, across the guide, to the centroid of
    the cloud points whose foot on the guide lies in its window.

    With a known direction (the guide, e.g. a Trend skeleton) the unordered cloud is
    ordered by the foot of every point on the guide (paper §3.2.1, "unordered sets with
    known movement direction"): the neighbours of a vertex at arc s_v are the points of
    its piece with |s − s_v| ≤ w and distance ≤ r to the guide, and the vertex moves by
    the normal part (I − t tᵀ)(c₀ − v) of c₀ = Σ cᵢkᵢ / Σ kᵢ, so the curve cannot
    shrink along itself.

    Parameters
    ----------
    xyz : (n, d) float64 cloud (> 200 000 points: a random 200 000 are used).
    branches : guide polylines, each (m_i, d) float64, e.g. the branches of a Trend
        skeleton (a loop may repeat its first vertex at the end).
    closed_branches : per branch, it is a loop.
    fixed_ends : per branch, (start, end) is a junction (ends of several branches at
        identical coordinates form one junction).
    iterations : passes (paper: 3); every pass re-projects the cloud on the moved guide.
    radius : r in cloud units; 0 = automatic: ``"paper"`` 5 × resolution (density),
        ``"auto"`` 3.5 σ̂ with σ̂ the noise width measured around the guide (width).
    weights : ``"uniform"``, ``"distance"`` (Gaussian of the foot offset, s = w/2) or an
        (n,) array.
    preset : the automatic ``radius`` and ``joints``. Either way the window half width
        is w = r/2 (the slab of the earlier rule), widened to hold ≥ 30 points (≤ 1.5 r):
        with fewer, the centroids of a sparse stretch are so noisy that the next pass's
        feet on the jagged guide get fewer points still (measured: 2D variable density,
        paper radius, 3 passes: d% 1.8 without the floor, 51 with it).
    joints : ``"fixed"`` (paper default): junction vertices stay; ``"meet"`` (auto
        default): branches are also cut at their corners (turn > 30°, as fit.bspline
        cuts them) and every junction or corner vertex moves to the least-squares
        intersection of the incident pieces' end lines (each fitted to the guide
        vertices 0.5–2 r from the joint, chosen once on the guide:
        :func:`_joint_stretches`).

    seed : random seed of the subsampling.

    Returns
    -------
    list of refined (m_i, d) float64 polylines (same vertex counts, same orientation).

    Notes
    -----
    With ``preset="paper"`` a vertex moves to its window centroid (the paper's rule);
    with ``"auto"`` only by the part of the centroid's offset beyond the centroid's own
    sampling error (:func:`_gain`): a guide already within the noise of its windows
    stays on it instead of taking the centroids' noise on every pass. Foot windows
    (not a slab around each vertex), this gain and the end and joint rules are
    explained, with the measurements that chose them, in ``docs/methods.md`` (Gravity).
    """
    x = as_coords(xyz, "gravity (guided)", 5, spread=True)
    if not branches:
        raise InputError("gravity (guided): the guide skeleton has no branches; run "
                         "method.trend first or use mode='stochastic'")
    if joints not in (None, "fixed", "meet"):
        raise InputError(f"joints must be 'fixed', 'meet' or None (got {joints!r})")
    joints = joints or ("fixed" if preset == "paper" else "meet")
    rng = np.random.default_rng(seed)
    pw = point_weights(weights, len(x))
    if len(x) > BIG:
        keep = np.sort(rng.choice(len(x), BIG, replace=False))
        x, pw = x[keep], None if pw is None else pw[keep]
    closed = list(closed_branches or [False] * len(branches))
    fixed = list(fixed_ends or [(False, False)] * len(branches))
    lines, dups = [], []
    for line, cl in zip(branches, closed):
        y = np.array(line, dtype=np.float64)
        if y.ndim != 2 or y.shape[1] != x.shape[1]:
            raise InputError(f"guide is {y.shape[-1]}D but the cloud is {x.shape[1]}D")
        dup = cl and len(y) > 1 and np.allclose(y[0], y[-1])
        lines.append(y[:-1] if dup else y)
        dups.append(dup)
    pieces = _pieces(lines, closed, joints == "meet")
    groups = _joints(pieces, lines, closed, fixed) if joints == "meet" else []
    pclosed = [p.closed for p in pieces]

    def coords() -> list[np.ndarray]:
        return [lines[p.branch][p.idx] for p in pieces]

    if radius > 0:
        r = float(radius)
    elif preset == "paper":
        r = auto_radius(x, 0.0, "paper", rng)
    else:
        r = _guide_radius(x, coords(), pclosed, rng)
    free = [(i, s) for i, p in enumerate(pieces) if not closed[p.branch] and len(p.idx) >= 4
            for s, at in ((0, 0), (-1, len(lines[p.branch]) - 1))
            if p.idx[s] == at and not fixed[p.branch][s]]
    pinned = [] if joints == "meet" else \
        [(i, s) for i, p in enumerate(pieces) if not closed[p.branch]
         for s, at in ((0, 0), (-1, len(lines[p.branch]) - 1))
         if p.idx[s] == at and fixed[p.branch][s]]
    stretches = _joint_stretches(coords(), groups, r)
    for _ in range(iterations):
        old = coords()
        move = _foot_centroids(x, pw, old, pclosed, r, is_gaussian(weights),
                               _GUIDED_MIN_COUNT, shrink=preset != "paper")
        new = np.split(np.vstack(old) + move, np.cumsum([len(y) for y in old])[:-1])
        for i, s in free:  # re-insert the free ends on their end lines
            ln = end_line(new[i] if s == 0 else new[i][::-1], 0.0, 1.5 * r)
            if ln is not None:
                g, t = ln
                new[i][s] = g + ((old[i][s] - g) @ t) * t
        for i, s in pinned:
            new[i][s] = old[i][s]
        for grp, stretch in zip(groups, stretches):
            fits = []
            for (i, s), k in zip(grp, stretch):
                y = new[i] if s == 0 else new[i][::-1]
                if len(k) >= 2:
                    fits.append(fit_end_line(y, k))
            at = old[grp[0][0]][grp[0][1]]
            # where the end lines meet, held at the old joint (weight ε) along directions
            # they leave free (parallel lines); a jump of more than r is refused
            J = meet_lines([g for g, _ in fits], [t for _, t in fits], prior=at,
                           weight=_JOINT_PULL)
            J = J if np.linalg.norm(J - at) <= r else at
            for i, s in grp:
                new[i][s] = J
        lines = [y.copy() for y in lines]
        for p, y in zip(pieces, new):
            lines[p.branch][p.idx] = y
    return [np.vstack([y, y[:1]]) if dup else y for y, dup in zip(lines, dups)]
