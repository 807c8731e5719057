"""Synthetic noisy point clouds along known curves (paper §2, Table 2).

The paper validates its methods on "synthetic point clouds … generated based on
randomized samples along known target curves. These curves serve as structural
skeletons for the generated datasets." This module builds one such cloud for each of
the six distribution types of Table 2 and returns the exact target curve with it, so
every method can be scored against ground truth (paper §4, d%).

Generation (choices the paper leaves open):

1. The target curve is a set of branches, each a fine polyline (≥ 20 000 vertices per
   unit length before resampling; chord error < 1e-9) in units of "about 1". By default
   each type has one published shape (the suites', tests' and tables' clouds); with a
   ``shape_seed`` the curve is drawn from that type's family instead — its proportions,
   radii, angles and corner count at random within ranges that keep the type (see each
   shape's docstring) and every radius of curvature ≥ 0.1 — then turned to a random
   orientation: clouds of shapes no threshold was set on.
2. Sample positions along the branches are drawn at random (uniform in arc length,
   weighted by a density profile whose max/min ratio is ``density_ratio``).
3. Each sample is displaced perpendicular to the curve: 2D by σ·N(0, 1) along the
   normal, 3D by σ·(N(0, 1) e₁ + N(0, 1) e₂) in the normal plane (isotropic there).
   So the mean distance to the curve is σ·√(2/π) in 2D and σ·√(π/2) in 3D (for
   σ ≪ curvature radius).
4. A fraction ``outliers`` of the samples is replaced by points uniform in the bounding
   box of the clean cloud expanded by 10 % per side.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import arc_length, points_at
from curveflow.nodes.types import Points, Skeleton

__all__ = ["KINDS", "Kind", "synth_cloud"]

Kind = Literal["open", "closed", "smooth_joints", "branching", "angular", "variable_density"]
KINDS: tuple[str, ...] = get_args(Kind)

_FINE = 40_000  # vertices of the fine generating polyline per branch
_REF_SEGMENTS = 4_000  # reference spacing = branch length / 4000 (≤ 1/2000 required)


@dataclass(frozen=True)
class _Branch:
    xyz: np.ndarray  # (m, d) fine polyline
    keep: np.ndarray  # indices of vertices that must survive resampling (corners)
    closed: bool = False


# --- target curves ------------------------------------------------------------------


def _lift(xy: np.ndarray, z: np.ndarray, dim: int) -> np.ndarray:
    return xy if dim == 2 else np.column_stack([xy, z])


def _open(dim: int, rng: np.random.Generator | None = None) -> list[_Branch]:
    """Semi-elliptic arch (span 1, rise 0.45); 3D: helix-like rise z = 0.3·u.
    Drawn: rise ∈ [0.25, 0.75], the arc from u₀ ∈ [0, 0.1] to u₁ ∈ [0.9, 1] of the half
    ellipse, z = h·u with h ∈ [0.1, 0.4]."""
    rise, u0, u1, h = (0.45, 0.0, 1.0, 0.3) if rng is None else (
        rng.uniform(0.25, 0.75), rng.uniform(0.0, 0.1), rng.uniform(0.9, 1.0),
        rng.uniform(0.1, 0.4))
    u = np.linspace(u0, u1, _FINE)
    xy = np.column_stack([-0.5 * np.cos(np.pi * u), rise * np.sin(np.pi * u)])
    return [_Branch(_lift(xy, h * u, dim), np.array([], np.int64))]


def _closed(dim: int, rng: np.random.Generator | None = None) -> list[_Branch]:
    """Ellipse 1 × 0.7 (a column section); 3D: saddle z = 0.15·sin 2θ (non-planar).
    Drawn: semi-axes 0.5 and b ∈ [0.3, 0.5], its radius modulated by 1 + ε cos 3θ,
    ε ∈ [0, 0.06] (a trefoil-like pier), saddle height ∈ [0.05, 0.2]."""
    b, eps, h = (0.35, 0.0, 0.15) if rng is None else (
        rng.uniform(0.3, 0.5), rng.uniform(0.0, 0.06), rng.uniform(0.05, 0.2))
    th = np.linspace(0.0, 2 * np.pi, _FINE)
    xy = np.column_stack([0.5 * np.cos(th), b * np.sin(th)])
    if eps:
        xy *= (1.0 + eps * np.cos(3 * th))[:, None]
    xyz = _lift(xy, h * np.sin(2 * th), dim)
    xyz[-1] = xyz[0]
    return [_Branch(xyz, np.array([], np.int64), closed=True)]


def _smooth_joints(dim: int, rng: np.random.Generator | None = None) -> list[_Branch]:
    """Ogee (cyma) profile: line, arc r = 0.3 (+90°), reverse arc r = 0.18 (−90°), line.

    G1-continuous joints with curvature jumping 0 → 3.33 → −5.56 → 0; built by exact
    integration of the piecewise-constant curvature. 3D: z = 0.25·sin(π u).
    Drawn: lines 0.08–0.25 long, arcs r₁ ∈ [0.2, 0.4] and r₂ ∈ [0.12, 0.3] turning
    60°–120° each way, z height ∈ [0.1, 0.3].
    """
    if rng is None:
        l1, r1, t1, r2, t2, l2, h = 0.15, 0.3, np.pi / 2, 0.18, np.pi / 2, 0.15, 0.25
    else:
        l1, l2 = rng.uniform(0.08, 0.25, 2)
        r1, r2 = rng.uniform(0.2, 0.4), rng.uniform(0.12, 0.3)
        t1, t2 = np.deg2rad(rng.uniform(60.0, 120.0, 2))
        h = rng.uniform(0.1, 0.3)
    parts = [(l1, 0.0), (r1 * t1, 1 / r1), (r2 * t2, -1 / r2), (l2, 0.0)]
    lengths = np.array([p[0] for p in parts])
    s = np.linspace(0.0, lengths.sum(), _FINE)
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    seg = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(parts) - 1)
    kappa = np.array([p[1] for p in parts])
    theta0 = np.concatenate([[0.0], np.cumsum(kappa * lengths)])[:-1]
    ds = s - edges[seg]
    theta = theta0[seg] + kappa[seg] * ds
    # exact chord integral of (cos θ, sin θ) on each step (θ linear within a part)
    mid = 0.5 * (theta[1:] + theta[:-1])
    half = 0.5 * (theta[1:] - theta[:-1])
    sinc = np.where(np.abs(half) > 1e-12, np.sin(half) / np.where(half == 0, 1, half), 1.0)
    step = np.diff(s)[:, None] * sinc[:, None] * np.column_stack([np.cos(mid), np.sin(mid)])
    xy = np.vstack([[0.0, 0.0], np.cumsum(step, axis=0)])
    xy -= xy.mean(axis=0)
    u = s / s[-1]
    return [_Branch(_lift(xy, h * np.sin(np.pi * u), dim), np.array([], np.int64))]


def _branching(dim: int, rng: np.random.Generator | None = None) -> list[_Branch]:
    """A Y crack: three gently bent branches from one junction at the origin.

    3D: each branch rises or falls quadratically (z = h·(s/L)², h = 0.3, −0.15, 0.24).
    Drawn: the three directions ≥ 70° apart (the gaps 70° + 150°·Dirichlet(1, 1, 1)),
    lengths ∈ [0.35, 0.6], bends ∈ ±[0.02, 0.06], heights ∈ [−0.3, 0.3].
    """
    if rng is None:
        arms = [(90.0, 0.5, 0.05, 0.3), (210.0, 0.45, -0.04, -0.15), (330.0, 0.55, 0.04, 0.24)]
    else:
        angles = rng.uniform(0.0, 360.0) + np.cumsum(70.0 + 150.0 * rng.dirichlet(np.ones(3)))
        arms = [(a, rng.uniform(0.35, 0.6), rng.choice([-1, 1]) * rng.uniform(0.02, 0.06),
                 rng.uniform(-0.3, 0.3)) for a in angles]
    out = []
    for ang, length, bend, h in arms:
        a = np.deg2rad(ang)
        d = np.array([np.cos(a), np.sin(a)])
        nrm = np.array([-d[1], d[0]])
        u = np.linspace(0.0, 1.0, _FINE)
        xy = np.outer(u * length, d) + np.outer(bend * np.sin(np.pi * u), nrm)
        out.append(_Branch(_lift(xy, h * u**2, dim), np.array([], np.int64)))
    return out


def _angular(dim: int, rng: np.random.Generator | None = None) -> list[_Branch]:
    """Zig-zag profile with two sharp corners (≈ 90° and ≈ 95°).

    3D: z grows linearly with arc length (0 → 0.3), so the three segments stay straight
    and the corners stay sharp, but the four vertices are not coplanar.
    Drawn: two or three corners, each turning 70°–120° the other way from the last,
    segments 0.3–0.55 long, z rising to h ∈ [0.15, 0.4].
    """
    if rng is None:
        corners, h = np.array([[-0.5, -0.25], [-0.1, 0.25], [0.2, -0.25], [0.5, 0.2]]), 0.3
    else:
        m = int(rng.integers(2, 4))
        turns = np.deg2rad(rng.uniform(70.0, 120.0, m)) * (-1.0) ** np.arange(m)
        heading = np.concatenate([[0.0], np.cumsum(turns)]) - 0.5 * turns[0]
        seg = rng.uniform(0.3, 0.55, m + 1)[:, None] * np.column_stack(
            [np.cos(heading), np.sin(heading)])
        corners = np.vstack([[0.0, 0.0], np.cumsum(seg, axis=0)])
        corners -= corners.mean(axis=0)
        h = rng.uniform(0.15, 0.4)
    cum = arc_length(corners)
    s = np.union1d(np.linspace(0.0, cum[-1], _FINE), cum)
    xy = points_at(corners, s, cum)
    keep = np.searchsorted(s, cum[1:-1])
    return [_Branch(_lift(xy, h * s / s[-1], dim), keep)]


def _variable_density(dim: int, rng: np.random.Generator | None = None) -> list[_Branch]:
    """A worn cornice line: y = 0.12 sin(2π(x + 0.5)) + 0.1 x, x ∈ [−0.5, 0.5];
    3D: z = 0.2 cos(π x).
    Drawn: y = A sin(2π f (x + 0.5) + φ) + b x with f ∈ [0.7, 1.3], A ∈ [0.06, 0.15]
    but A (2π f)² ≤ 6 (every radius ≥ 1/6), φ ∈ ±0.3π, b ∈ [0, 0.2]; z height ∈
    [0.1, 0.3]."""
    a, f, phi, b, h = (0.12, 1.0, 0.0, 0.1, 0.2) if rng is None else (
        rng.uniform(0.06, 0.15), rng.uniform(0.7, 1.3), rng.uniform(-0.3, 0.3) * np.pi,
        rng.uniform(0.0, 0.2), rng.uniform(0.1, 0.3))
    a = min(a, 6.0 / (2 * np.pi * f) ** 2)
    x = np.linspace(-0.5, 0.5, _FINE)
    xy = np.column_stack([x, a * np.sin(2 * np.pi * f * (x + 0.5) + phi) + b * x])
    return [_Branch(_lift(xy, h * np.cos(np.pi * x), dim), np.array([], np.int64))]


def _turned(branches: list[_Branch], rng: np.random.Generator) -> list[_Branch]:
    """The branches turned by one random rotation about the origin (2D: a uniform angle;
    3D: a uniform random rotation, the QR of a Gaussian matrix with its signs fixed)."""
    d = branches[0].xyz.shape[1]
    q, r = np.linalg.qr(rng.standard_normal((d, d)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return [_Branch(b.xyz @ q.T, b.keep, b.closed) for b in branches]


_CURVES: dict[str, Callable[[int, np.random.Generator | None], list[_Branch]]] = {
    "open": _open, "closed": _closed, "smooth_joints": _smooth_joints,
    "branching": _branching, "angular": _angular, "variable_density": _variable_density,
}


# --- reference skeleton -------------------------------------------------------------


def _resample_keep(br: _Branch, n_seg: int) -> np.ndarray:
    """Uniform arc-length resampling of a fine branch, keeping its corner vertices."""
    s = arc_length(br.xyz)
    targets = np.union1d(np.linspace(0.0, s[-1], n_seg + 1), s[br.keep])
    out = points_at(br.xyz, targets, s)
    if br.closed:
        out[-1] = out[0]
    return out


def _reference(kind: str, branches: list[_Branch]) -> Skeleton:
    lines = tuple(_resample_keep(b, _REF_SEGMENTS) for b in branches)
    if kind == "branching":  # node 0 = junction, nodes 1..3 = ends
        nodes = np.vstack([lines[0][0]] + [ln[-1] for ln in lines])
        return Skeleton(nodes, lines, np.array([[0, 1], [0, 2], [0, 3]]))
    ln = lines[0]
    if branches[0].closed:
        return Skeleton(ln[:1], lines, np.array([[0, 0]]))
    return Skeleton(np.vstack([ln[0], ln[-1]]), lines, np.array([[0, 1]]))


# --- sampling -----------------------------------------------------------------------


def _normal_frame(tan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the normal plane of unit tangents (n, 3)."""
    helper = np.where(np.abs(tan[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(tan, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(tan, e1)


def _sample_branch(
    line: np.ndarray, n: int, t_glob: tuple[float, float], ratio: float, closed: bool,
    vary_width: bool, sigma: float, rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """n noisy samples on one reference polyline; returns (xyz, arc length of foot)."""
    s = arc_length(line)
    # density profile w ∈ [0, 1] over the (global) curve position; ρ = ratio**w
    g = t_glob[0] + (t_glob[1] - t_glob[0]) * s / s[-1]
    w = 0.5 * (1 - np.cos(2 * np.pi * g)) if closed else 0.5 * (1 - np.cos(np.pi * g))
    rho = ratio**w
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(s))])
    foot = np.interp(rng.random(n) * cdf[-1], cdf, s)
    j = np.clip(np.searchsorted(s, foot, side="right") - 1, 0, len(s) - 2)
    seg = line[j + 1] - line[j]
    seglen = np.linalg.norm(seg, axis=1, keepdims=True)
    base = line[j] + (foot - s[j])[:, None] / seglen * seg
    tan = seg / seglen
    # width profile: 1.5σ at the sparse end down to 0.5σ at the dense end
    sig = sigma * ((1.5 - np.interp(foot, s, w)) if vary_width else np.ones(n))
    if line.shape[1] == 2:
        offs = np.column_stack([-tan[:, 1], tan[:, 0]]) * rng.standard_normal((n, 1))
    else:
        e1, e2 = _normal_frame(tan)
        z = rng.standard_normal((n, 2))
        offs = e1 * z[:, :1] + e2 * z[:, 1:]
    return base + sig[:, None] * offs, foot


def synth_cloud(
    kind: str, dim: int = 2, n: int = 2000, noise: float = 0.02, outliers: float = 0.0,
    density_ratio: float | None = None, ordered: bool = False, seed: int = 0,
    shape_seed: int | None = None,
) -> tuple[Points, Skeleton]:
    """A noisy cloud sampled around a known curve of one of the Table 2 types.

    Parameters
    ----------
    kind : ``"open"`` (semi-elliptic arch), ``"closed"`` (ellipse), ``"smooth_joints"``
        (ogee profile, G1 joints), ``"branching"`` (Y, 3 branches, 1 junction),
        ``"angular"`` (zig-zag, 2 sharp corners) or ``"variable_density"`` (wave whose
        point density varies by ``density_ratio`` and noise width by 3× along it).
    dim : 2 or 3 (3D curves are non-planar).
    n : total number of points (≥ 10), outliers included.
    noise : σ (curve units, ≈ 1) of the Gaussian displacement perpendicular to the
        curve, per normal direction.
    outliers : fraction in [0, 0.5] of points replaced by uniform points in the
        bounding box expanded by 10 %.
    density_ratio : max/min sampling density along the curve (≥ 1). ``None`` means 10
        for ``variable_density`` and 1 (uniform) otherwise.
    ordered : sort points by their true curve parameter (branch, then arc length);
        closed loops start at a random position. Branching clouds are never flagged
        ``ordered`` (a tree is not one polyline), but are still sorted.
    seed : seed of ``numpy.random.default_rng``; equal arguments give equal clouds.
    shape_seed : ``None``: the type's published shape (the one named above). An int
        (≥ 0): a shape drawn from the type's family with that seed, in a random
        orientation (the module docstring; the ranges are in each shape's docstring), so
        the samples' seed and the shape's vary apart.

    Returns
    -------
    points : Points (n, dim) with attributes ``branch`` (int64), ``t`` (float64 true
        arc-length parameter of the foot point within its branch) and ``outlier`` (bool).
    reference : Skeleton of the exact target curve: branch polylines with spacing
        ≤ length/4000, end nodes and (branching) the junction node.
    """
    if kind not in _CURVES:
        raise InputError(f"kind must be one of {', '.join(KINDS)} (got {kind!r})")
    if dim not in (2, 3):
        raise InputError(f"dim must be 2 or 3 (got {dim!r})")
    if n < 10:
        raise InputError(f"n must be at least 10 points (got {n})")
    if not noise >= 0:
        raise InputError(f"noise must be ≥ 0 (got {noise})")
    if not 0 <= outliers <= 0.5:
        raise InputError(f"outliers must be a fraction in [0, 0.5] (got {outliers})")
    ratio = (10.0 if kind == "variable_density" else 1.0) if density_ratio is None \
        else float(density_ratio)
    if not ratio >= 1:
        raise InputError(f"density_ratio must be ≥ 1 (got {density_ratio})")
    if shape_seed is not None and (isinstance(shape_seed, bool) or not (
            isinstance(shape_seed, (int, np.integer)) and shape_seed >= 0)):
        raise InputError(f"shape_seed must be None or an integer ≥ 0 (got {shape_seed!r})")
    rng = np.random.default_rng(seed)
    if shape_seed is None:
        branches = _CURVES[kind](dim, None)
    else:
        shape_rng = np.random.default_rng([shape_seed, KINDS.index(kind), dim])
        branches = _turned(_CURVES[kind](dim, shape_rng), shape_rng)
    ref = _reference(kind, branches)
    closed = branches[0].closed
    lengths = np.array([arc_length(b)[-1] for b in ref.branches])
    counts = rng.multinomial(n, lengths / lengths.sum())
    bounds = np.concatenate([[0.0], np.cumsum(lengths)]) / lengths.sum()
    xyz, foot, bid = [], [], []
    for i, (line, m) in enumerate(zip(ref.branches, counts)):
        p, f = _sample_branch(line, int(m), (bounds[i], bounds[i + 1]), ratio, closed,
                              kind == "variable_density", noise, rng)
        xyz.append(p)
        foot.append(f)
        bid.append(np.full(int(m), i, np.int64))
    xyz, foot, bid = np.vstack(xyz), np.concatenate(foot), np.concatenate(bid)
    key = foot
    if closed:  # random seam for the cyclic order
        key = np.mod(foot - rng.random() * lengths[0], lengths[0])
    order = np.lexsort((key, bid)) if ordered else rng.permutation(n)
    xyz, foot, bid = xyz[order], foot[order], bid[order]
    is_out = np.zeros(n, dtype=bool)
    n_out = round(outliers * n)
    if n_out:
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
        pad = 0.1 * (hi - lo)
        pick = rng.choice(n, n_out, replace=False)
        xyz[pick] = rng.uniform(lo - pad, hi + pad, size=(n_out, dim))
        is_out[pick] = True
    pts = Points(xyz, ordered=ordered and kind != "branching", closed=ordered and closed,
                 attributes={"branch": bid, "t": foot, "outlier": is_out})
    return pts, ref
