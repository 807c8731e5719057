"""Figures: a result drawn over its input cloud, coloured by its deviation, and a grid
of such panels for the comparative study (the paper's Figure 7: rows = distribution
types, columns = methods).

Matplotlib is used through its object-oriented API with the Agg canvas (no pyplot, no
global backend switch, safe in worker threads). PNGs are written atomically.

Deviation of a result vertex = its distance to the reference (Curve: 4,000 samples;
ordered Points / Skeleton branches: the polyline densified to 1/2,000 of the bounding
box diagonal; unordered Points: the points), or, with no reference, to the nearest
input point. Units are those of the cloud.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import arc_length, points_at
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.types import Curve, Metrics, Points, Skeleton

__all__ = ["Drawable", "deviation", "drawable", "save_grid", "save_overlay"]

Geometry = Points | Curve | Skeleton
_MAX_CLOUD = 50_000
_VIEWS = ((0, 1, "x", "y"), (0, 2, "x", "z"), (1, 2, "y", "z"))


@dataclass(frozen=True)
class Drawable:
    """A geometry reduced to what a plot needs.

    lines : list of (m_i, d) float64 polylines (closed ones repeat their first vertex).
    dots : (k, d) float64 isolated points (unordered Points, skeleton junctions).
    dim : d ∈ {2, 3}.
    """

    lines: list[np.ndarray]
    dots: np.ndarray
    dim: int

    def vertices(self) -> np.ndarray:
        parts = [*self.lines, self.dots]
        return np.vstack([p for p in parts if len(p)]) if any(len(p) for p in parts) \
            else np.empty((0, self.dim))


def _lift(xyz: np.ndarray, frame, dim: int) -> np.ndarray:
    if xyz.shape[1] == dim:
        return xyz
    if frame is None:  # a 2D value drawn in a 3D figure without a frame: z = 0
        return np.column_stack([xyz, np.zeros(len(xyz))])
    return frame.to_3d(xyz)


def drawable(value: Geometry, dim: int | None = None) -> Drawable:
    """``value`` as polylines and dots in ``dim`` dimensions (2D with a frame → 3D)."""
    if isinstance(value, Points):
        d = dim or value.dim
        xyz = _lift(value.xyz, value.frame, d) if d == 3 else value.xyz[:, :2]
        if value.ordered and len(xyz) > 1:
            line = np.vstack([xyz, xyz[:1]]) if value.closed else xyz
            return Drawable([line], np.empty((0, d)), d)
        return Drawable([], xyz, d)
    if isinstance(value, Curve):
        d = dim or value.dim
        pts = value.sample(2000)
        if value.closed:
            pts = np.vstack([pts, pts[:1]])
        pts = _lift(pts, value.frame, d) if d == 3 else pts[:, :2]
        return Drawable([pts], np.empty((0, d)), d)
    if isinstance(value, Skeleton):
        d = dim or value.dim
        fix = (lambda a: _lift(a, None, d)) if d == 3 else (lambda a: a[:, :2])
        return Drawable([fix(b) for b in value.branches], fix(value.junctions), d)
    raise TypeError(f"cannot draw a {type(value).__name__} (expected Points, Curve or Skeleton)")


def _dense(draw: Drawable) -> np.ndarray:
    """Vertices of ``draw`` with its polylines densified (for nearest distances)."""
    v = draw.vertices()
    if not len(v):
        return v
    step = max(float(np.linalg.norm(np.ptp(v, axis=0))) / 2000, 1e-12)
    parts = [draw.dots]
    for line in draw.lines:
        s = arc_length(line)
        if s[-1] <= 0:
            parts.append(line[:1])
            continue
        t = np.linspace(0.0, s[-1], max(int(s[-1] / step) + 2, len(line)))
        parts.append(points_at(line, t, s))
    return np.vstack([p for p in parts if len(p)])


def deviation(result: Drawable, target: np.ndarray) -> list[np.ndarray]:
    """Distance of every vertex of ``result`` to the nearest of ``target`` (k, d) points.

    Returns one (m_i,) array per polyline of ``result`` followed by one for its dots.
    """
    tree = cKDTree(target)
    return [tree.query(p, k=1, workers=-1)[0] if len(p) else np.empty(0)
            for p in [*result.lines, result.dots]]


def _subsample(xyz: np.ndarray, limit: int) -> np.ndarray:
    if len(xyz) <= limit:
        return xyz
    return xyz[np.sort(np.random.default_rng(0).choice(len(xyz), limit, replace=False))]


_HEADLINE = {"d_percent": "d% {:.1f}", "coverage_percent": "coverage {:.1f}%",
             "hausdorff": "Hausdorff {:.3g}", "seconds": "{:.2f} s"}


def _metrics_text(metrics: Metrics | None, label: bool = True) -> str:
    """The headline figures (d%, coverage, Hausdorff, seconds) when present, else all."""
    if metrics is None:
        return ""
    vals = metrics.values
    shown = [fmt.format(vals[k]) for k, fmt in _HEADLINE.items() if k in vals]
    if not shown:
        shown = [f"{k} = {v:.4g}" for k, v in vals.items()]
    prefix = f"{metrics.label}: " if label and metrics.label else ""
    return prefix + ", ".join(shown)


def _draw_panel(ax, cloud: np.ndarray, res: Drawable, dev: list[np.ndarray],
                ref: Drawable | None, axes: tuple[int, int], norm, cmap,
                marker: float = 1.0) -> object:
    """One 2D view (projection on ``axes``) of cloud, reference and coloured result."""
    from matplotlib.collections import LineCollection

    i, j = axes
    if len(cloud):
        ax.scatter(cloud[:, i], cloud[:, j], s=marker, c="0.78", linewidths=0,
                   rasterized=True, zorder=1)
    if ref is not None:
        for line in ref.lines:
            ax.plot(line[:, i], line[:, j], "k--", lw=0.8, zorder=2)
        if len(ref.dots):
            ax.scatter(ref.dots[:, i], ref.dots[:, j], s=marker, c="k", linewidths=0, zorder=2)
    mappable = None
    for line, d in zip(res.lines, dev):
        if len(line) < 2:
            continue
        segs = np.stack([line[:-1][:, [i, j]], line[1:][:, [i, j]]], axis=1)
        lc = LineCollection(segs, cmap=cmap, norm=norm, linewidths=2.0, zorder=3)
        lc.set_array((d[:-1] + d[1:]) / 2)
        mappable = ax.add_collection(lc)
    if len(res.dots):
        mappable = ax.scatter(res.dots[:, i], res.dots[:, j], s=max(4 * marker, 3),
                              c=dev[-1], cmap=cmap, norm=norm, linewidths=0, zorder=3)
    ax.set_aspect("equal", adjustable="box")
    ax.autoscale_view()
    return mappable


def _prepare(input: Points, result: Geometry, reference: Geometry | None, limit: int):
    dim = 3 if 3 in (input.dim, _dim(result), _dim(reference)) else 2
    cloud = input.xyz if dim == input.dim else _lift(input.xyz, input.frame, dim)
    res = drawable(result, dim)
    ref = drawable(reference, dim) if reference is not None else None
    target = _dense(ref) if ref is not None and len(ref.vertices()) else cloud
    dev = deviation(res, target) if len(target) else [np.zeros(len(p)) for p in
                                                      [*res.lines, res.dots]]
    return dim, _subsample(cloud, limit), res, ref, dev


def _dim(value: Geometry | None) -> int:
    """Dimension of a value (0 for none); 2D-with-frame stays 2D unless another is 3D."""
    return 0 if value is None else value.dim


def _norm(devs: Sequence[np.ndarray]):
    from matplotlib.colors import Normalize

    allv = np.concatenate([d for d in devs if len(d)] or [np.zeros(1)])
    vmax = float(np.percentile(allv, 98)) if len(allv) else 1.0
    return Normalize(0.0, vmax if vmax > 0 else 1.0)


def _new_figure(width: int, height: int, dpi: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str, dpi: int) -> str:
    final = os.path.abspath(path)
    with atomic_output(final) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return final


def save_overlay(path: str, input: Points, result: Geometry, reference: Geometry | None = None,
                 metrics: Metrics | None = None, title: str = "", width: int = 1200,
                 height: int = 900, dpi: int = 100, cmap: str = "viridis") -> str:
    """Write a PNG of ``result`` over ``input`` (and ``reference``); returns its abs path.

    2D values: one view in plane coordinates. 3D (or 2D-with-frame mixed with 3D):
    three orthographic views (plan x–y, elevation x–z, section y–z). The input cloud is
    drawn light grey, subsampled to ≤ 50,000 points; the result coloured by deviation
    (colour bar in cloud units, clipped at the 98th percentile); the reference thin
    dashed; the metrics in the title. The image is exactly width × height pixels.
    """
    if not isinstance(input, Points):
        raise TypeError(f"input must be Points (got {type(input).__name__})")
    dim, cloud, res, ref, dev = _prepare(input, result, reference, _MAX_CLOUD)
    fig = _new_figure(width, height, dpi)
    norm = _norm(dev)
    views = [(0, 1, "u" if input.frame is not None else "x",
              "v" if input.frame is not None else "y")] if dim == 2 else list(_VIEWS)
    axs = fig.subplots(1, len(views), squeeze=False)[0]
    mappable = None
    for ax, (i, j, li, lj) in zip(axs, views):
        m = _draw_panel(ax, cloud, res, dev, ref, (i, j), norm, cmap,
                        marker=2.0 if dim == 2 else 0.5)
        mappable = mappable or m
        ax.set_xlabel(li)
        ax.set_ylabel(lj)
        ax.grid(True, lw=0.3, alpha=0.5)
    what = "reference" if ref is not None else "nearest input point"
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axs), label=f"deviation to {what}",
                     orientation="horizontal" if dim == 3 else "vertical",
                     fraction=0.05, pad=0.12 if dim == 3 else 0.04)
    head = title or "result over input"
    text = _metrics_text(metrics)
    fig.suptitle(f"{head}\n{text}" if text else head, fontsize=11)
    return _save(fig, path, dpi)


def _broadcast(items: Sequence | None, n: int, what: str) -> list:
    if not items:
        return [None] * n
    if len(items) == 1:
        return list(items) * n
    if len(items) != n:
        raise ValueError(f"plot.grid got {len(items)} {what} for {n} results "
                         f"(give one, or one per result)")
    return list(items)


def save_grid(path: str, inputs: Sequence[Points], results: Sequence[Geometry],
              references: Sequence[Geometry] | None = None,
              labels: Sequence[str] | None = None,
              metrics: Sequence[Metrics] | None = None, columns: int = 4, title: str = "",
              panel: int = 320, dpi: int = 100, cmap: str = "viridis") -> str:
    """Write a grid of small panels, one per result, row-major with ``columns`` columns.

    ``inputs`` / ``references`` / ``labels`` / ``metrics`` give one item per result
    (or one for all). Lay results out as rows = distribution types, columns = methods
    to get the paper's Figure 7. 3D panels use a single perspective (mplot3d) view. One
    colour scale (deviation, 98th percentile of all panels) is shared by all panels.
    Each panel is ``panel`` pixels square; returns the PNG's absolute path.
    """
    n = len(results)
    if n == 0:
        raise ValueError("plot.grid needs at least one result")
    if columns < 1:
        raise ValueError(f"columns must be ≥ 1 (got {columns})")
    ins = _broadcast(inputs, n, "inputs")
    if any(i is None for i in ins):
        raise ValueError("plot.grid needs at least one input cloud")
    refs = _broadcast(references, n, "references")
    labs = _broadcast(labels, n, "labels")
    mets = _broadcast(metrics, n, "metrics")
    preps = [_prepare(i, r, f, 10_000) for i, r, f in zip(ins, results, refs)]
    norm = _norm([d for p in preps for d in p[4]])
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    fig = _new_figure(cols * panel, rows * panel + 60, dpi)
    mappable = None
    for k, (dim, cloud, res, ref, dev) in enumerate(preps):
        if dim == 3:
            ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
            mappable = _draw_3d(ax, cloud, res, dev, ref, norm, cmap) or mappable
        else:
            ax = fig.add_subplot(rows, cols, k + 1)
            mappable = _draw_panel(ax, cloud, res, dev, ref, (0, 1), norm, cmap) or mappable
            ax.tick_params(labelsize=6)
        met = mets[k]
        text = _metrics_text(met, label=False)
        head = labs[k] if labs[k] is not None else (met.label if met and met.label
                                                    else f"#{k + 1}")
        ax.set_title(f"{head}\n{text}" if text else head, fontsize=7)
    if mappable is not None:
        fig.colorbar(mappable, ax=fig.axes, label="deviation", fraction=0.02, pad=0.02)
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, path, dpi)


def _draw_3d(ax, cloud, res: Drawable, dev, ref: Drawable | None, norm, cmap):
    if len(cloud):
        ax.scatter(cloud[:, 0], cloud[:, 1], cloud[:, 2], s=0.3, c="0.78", linewidths=0,
                   depthshade=False)
    if ref is not None:
        for line in ref.lines:
            ax.plot(line[:, 0], line[:, 1], line[:, 2], "k--", lw=0.6)
    mappable = None
    verts = [*res.lines, res.dots]
    for p, d in zip(verts, dev):
        if len(p):
            mappable = ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=2, c=d, cmap=cmap, norm=norm,
                                  linewidths=0, depthshade=False)
    ax.tick_params(labelsize=5)
    return mappable
