"""Synthetic noisy sections of arches with their exact geometry (the truth of the
arch benchmark and tests).

Generation follows :mod:`curveflow.nodes.synth.clouds` (paper §2): positions uniform
in arc length along the true chain (arch and jambs), each displaced along the curve's
normal by σ·N(0, 1); a fraction of the points replaced by outliers uniform in the
bounding box of the clean points grown by 10 % per side. Ordered clouds keep the
sampling order (outliers stay where the points they replace were: spikes in the
sequence, as a profile scanner gives them); unordered clouds are shuffled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.arch.shapes import arch_pieces, with_jambs
from curveflow.nodes.primitives.pieces import Piece

__all__ = ["ArchSample", "arch_sample", "sample_chain"]


@dataclass(frozen=True)
class ArchSample:
    """xyz: (n, 2) points; outlier: (n,) bool; pieces: the true chain (jambs first
    and last when present); arch: the true arch pieces alone; reference: (m, 2) dense
    polyline of the whole true chain (spacing ≤ length/20 000); ordered."""

    kind: str
    xyz: np.ndarray
    outlier: np.ndarray
    pieces: list[Piece]
    arch: list[Piece]
    reference: np.ndarray
    ordered: bool


def sample_chain(pieces: Sequence[Piece], n: int, sigma: float,
                 rng: np.random.Generator) -> np.ndarray:
    """(n, 2) points uniform in arc length along the chain, sorted along it, each moved
    by σ·N(0, 1) along the curve normal."""
    lengths = np.array([p.length for p in pieces])
    s = np.sort(rng.uniform(0.0, lengths.sum(), n))
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    which = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(pieces) - 1)
    out = np.empty((n, 2))
    for k, p in enumerate(pieces):
        sel = which == k
        f = (s[sel] - edges[k]) / max(lengths[k], 1e-300)
        if p.kind == "ellipse":
            f = _ellipse_fraction(p, f)
        tan = p.tangent(f)
        nrm = np.column_stack([-tan[:, 1], tan[:, 0]])
        out[sel] = p.point(f) + sigma * rng.standard_normal(sel.sum())[:, None] * nrm
    return out


def _ellipse_fraction(p: Piece, f: np.ndarray) -> np.ndarray:
    """Parameter fractions of an elliptical arc at arc-length fractions f (the
    parameter is not arc length on an ellipse)."""
    g = np.linspace(0.0, 1.0, 4097)
    pts = p.point(g)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return np.interp(f * s[-1], s, g)


def arch_sample(kind: str, n: int = 5000, sigma: float = 0.005, outliers: float = 0.0,
                jamb: float = 0.5, ordered: bool = True, seed: int = 0, span: float = 1.0,
                **shape: float) -> ArchSample:
    """A noisy section of an arch of type ``kind`` (see
    :func:`~curveflow.nodes.arch.shapes.arch_pieces`, whose shape parameters
    ``shape`` passes on).

    Parameters
    ----------
    n : number of points, outliers included.
    sigma : noise σ along the normal (units of ``span``).
    outliers : fraction in [0, 0.5] of points replaced by uniform outliers.
    jamb : jamb height below each springing as a fraction of the span (0: none).
    ordered : keep the points in their order along the section.
    """
    if not 0 <= outliers <= 0.5:
        raise InputError(f"outliers must be a fraction in [0, 0.5] (got {outliers})")
    rng = np.random.default_rng(seed)
    arch = arch_pieces(kind, span, **shape)
    pieces = with_jambs(arch, jamb * span) if jamb > 0 else list(arch)
    xyz = sample_chain(pieces, n, sigma, rng)
    out = np.zeros(n, dtype=bool)
    m = round(outliers * n)
    if m:
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
        pad = 0.1 * (hi - lo)
        idx = rng.choice(n, m, replace=False)
        xyz[idx] = rng.uniform(lo - pad, hi + pad, (m, 2))
        out[idx] = True
    if not ordered:
        perm = rng.permutation(n)
        xyz, out = xyz[perm], out[perm]
    total = sum(p.length for p in pieces)
    ref = np.vstack([p.point(np.linspace(0.0, 1.0, max(2, int(20_000 * p.length / total))))
                     for p in pieces])
    return ArchSample(kind, xyz, out, pieces, list(arch), ref, ordered)
