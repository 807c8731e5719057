"""plot.overlay's figure: a result drawn over its input cloud, the cloud coloured by
each point's distance to the result (the residual a modeller checks: where does the
curve leave the points, and by how much, in the data's units).

Deviation used for the colour: the Euclidean distance of an input point to the nearest
segment of the result's polylines (a Curve sampled at 2,000 parameters, an ordered
sequence or a skeleton's branches as they are) or to the nearest result point
(unordered Points), in 3D for 3D data. The scale runs from 0 to the 98th percentile
(the colour bar says when farther points are clipped).
"""

from __future__ import annotations

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.plot.comb import COMB, Comb, comb_scale, curvature_comb
from curveflow.nodes.plot.draw import (
    CLOUD,
    Drawable,
    View,
    _lift,
    check_cmap,
    common_dim,
    distance_to,
    draw_reference,
    draw_result,
    drawable,
    fmt_length,
    legend_handles,
    new_figure,
    save,
    subsample,
    view_of,
    with_units,
)
from curveflow.nodes.plot.text import metrics_text
from curveflow.nodes.types import Curve, Metrics, Points

__all__ = ["overlay_figure", "save_overlay"]

_MAX_CLOUD = 50_000
_PAD = 0.04  # data margin around the drawing, fraction of its extent
# figure margins (inches) around the axes, measured on the layout Matplotlib makes
_LEFT, _RIGHT, _TOP, _BOTTOM, _GAP = 0.85, 1.5, 0.95, 0.95, 0.25


def _extent(view: View, parts: list[np.ndarray], side: bool) -> tuple[np.ndarray, np.ndarray]:
    pts = np.vstack([p for p in parts if len(p)])
    xy = view.project(pts)
    if side:
        xy = np.column_stack([xy[:, 0], view.across(pts)])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = _PAD * max(float(np.max(hi - lo)), 1e-12)
    return lo - pad, hi + pad


def _layout(width_in: float, height_in: float | None, boxes: list) -> tuple[float, list]:
    """Figure height (from the drawing's aspect when not given, so the axes fill it)
    and the panels' height ratios."""
    axes_w = max(width_in - _LEFT - _RIGHT, 1.0)
    aspects = [max((hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-12), 0.02) for lo, hi in boxes]
    if len(aspects) > 1:  # a side view is at least a fifth of the main view
        aspects[1:] = [max(a, 0.2 * aspects[0]) for a in aspects[1:]]
    total = float(np.clip(sum(aspects), 0.3, 1.6))
    if height_in is None:
        height_in = axes_w * total + _TOP + _BOTTOM + _GAP * (len(aspects) - 1)
    return height_in, aspects


def save_overlay(path: str, input: Points, result, reference=None,
                 metrics: Metrics | None = None, title: str = "", width: int = 1200,
                 height: int | None = None, dpi: int = 100, cmap: str = "viridis",
                 units: str = "m", comb: bool = False) -> str:
    """Write :func:`overlay_figure` as a PNG (atomically); returns its absolute path."""
    fig = overlay_figure(input, result, reference, metrics, title, width, height, dpi, cmap,
                         units, comb)
    return save(fig, path, dpi)


def overlay_figure(input: Points, result, reference=None, metrics: Metrics | None = None,
                   title: str = "", width: int = 1200, height: int | None = None,
                   dpi: int = 100, cmap: str = "viridis", units: str = "m",
                   comb: bool = False):
    """The figure of ``result`` over ``input`` (and ``reference``).

    The view: 2D data in its plane; 3D data in the cloud's best-fit plane
    (:func:`~curveflow.nodes.plot.draw.view_of`), alone when the cloud is flat in it (a
    section, a plan), else with a side view below (same horizontal axis, the distance
    across the plane upwards). The input cloud (≤ 50,000 points shown) is coloured by
    its distance to the result in ``units``; the result is drawn red, dashed where it
    was inferred; the reference dashed black; the metrics go in the title.
    ``width`` × ``height`` pixels; ``height`` None: from the drawing's aspect (no blank
    bands). ``result`` may be a list (drawn together). ``comb``: the curvature comb of
    each result curve (:mod:`~curveflow.nodes.plot.comb`; Curve results only), scaled
    together so the longest tooth is
    :data:`~curveflow.nodes.plot.comb.TOOTH` of the drawing's larger side; the legend
    gives the scale and the largest curvature.
    """
    check_cmap(cmap)
    results = list(result) if isinstance(result, list | tuple) else [result]
    if not results:
        raise InputError("plot.overlay: result: the list is empty, nothing to draw")
    dim = common_dim([input, *results, reference])
    cloud = subsample(_lift(input.xyz, input.frame, dim), _MAX_CLOUD)
    res = _merged([drawable(r, dim) for r in results], dim)
    ref = drawable(reference, dim) if reference is not None else None
    view = view_of(cloud, input.frame if dim == 2 else None, units)
    views = [(view, False)] if dim == 2 or view.flat else [(view, False), (view, True)]
    parts = [cloud, res.vertices(), ref.vertices() if ref is not None else np.empty((0, dim))]
    teeth = _combs(results, dim, view, parts) if comb else []
    parts += [t.tips for t in teeth]
    boxes = [_extent(view, parts, side) for _, side in views]
    fig_h, ratios = _layout(width / dpi, None if height is None else height / dpi, boxes)
    fig = new_figure(width / dpi, fig_h, dpi)
    axs = fig.subplots(len(views), 1, squeeze=False, sharex=True,
                       gridspec_kw={"height_ratios": ratios})[:, 0]
    dist, dist_units = _readable(distance_to(res, cloud), units)
    order = np.argsort(dist)  # far points last, on top
    scale = _colour_scale(dist)
    mappable = None
    for ax, (v, side) in zip(axs, views):
        def project(xyz: np.ndarray, v: View = v, side: bool = side) -> np.ndarray:
            xy = v.project(xyz)
            return np.column_stack([xy[:, 0], v.across(xyz)]) if side else xy

        mappable = _draw_cloud(ax, project(cloud[order]), dist[order], scale, cmap) \
            or mappable
        if ref is not None:
            draw_reference(ax, ref, project, width=0.8, on_top=True)
        draw_result(ax, res, project, halo=True)
        for t in teeth:
            _draw_comb(ax, t, project)
        ax.margins(_PAD)
        ax.set_aspect("equal", adjustable="datalim")  # the limits grow to fill the axes
        ax.set_ylabel(with_units("across the plane" if side else v.labels[1], units))
        ax.grid(True, lw=0.3, alpha=0.4)
        # the coordinates in full: in UTM-like ones matplotlib's offset notation showed
        # "+5.1234e5" and ticks "5.3" where a surveyor reads 512345.3
        ax.ticklabel_format(useOffset=False, style="plain")
    axs[-1].set_xlabel(with_units(view.labels[0], units))
    if mappable is not None:
        target = "the fitted curve" if res.lines else "the nearest result point"
        cb = fig.colorbar(mappable, ax=list(axs), fraction=0.04, pad=0.02,
                          extend="max" if scale[2] else "neither")
        cb.set_label(with_units(f"distance of each input point to {target}",
                                dist_units or "cloud units"))
    _titles(fig, axs[0], title, metrics, view, res, units, dim)
    shown = f", {len(cloud):,} drawn" if len(cloud) < len(input) else ""
    handles = legend_handles(f"input cloud ({len(input):,} points{shown}), coloured by "
                             f"distance", cloud_colour=_mid(cmap) if mappable else None,
                             result=bool(res.lines), dots=bool(len(res.dots)),
                             inferred=res.has_inferred, reference=ref is not None)
    if teeth:
        handles.append(_comb_handle(teeth, units))
    ncols = 2 if teeth else len(handles)  # the comb's label is long
    fig.legend(handles=handles, loc="outside lower center", ncols=ncols,
               fontsize=9, frameon=False)
    return fig


def _merged(parts: list[Drawable], dim: int) -> Drawable:
    """Several results drawn as one."""
    dots = [d.dots for d in parts if len(d.dots)]
    return Drawable([x for d in parts for x in d.lines], [f for d in parts for f in d.inferred],
                    np.vstack(dots) if dots else np.empty((0, dim)), dim)


def _combs(results: list, dim: int, view: View, parts: list[np.ndarray]) -> list[Comb]:
    """The combs of the result curves in ``dim`` dimensions, teeth scaled together to
    the drawing (:func:`~curveflow.nodes.plot.comb.comb_scale`; none for straight
    curves)."""
    for r in results:
        if not isinstance(r, Curve):
            raise InputError(f"plot.overlay: comb draws a Curve's curvature; the result is "
                             f"{type(r).__name__} (fit.bspline gives curves)")
    units = [curvature_comb(r) for r in results]
    lo, hi = _extent(view, parts, False)
    size = float(np.max(hi - lo)) / (1 + 2 * _PAD)  # the data's larger side, unpadded
    scale, clip = comb_scale(np.concatenate([u.curvature for u in units]), size)
    if scale == 0.0:
        return []
    out = []
    for r, unit in zip(results, units):
        base, tips = (_lift(a, r.frame, dim) for a in (unit.base, unit.tips))
        length = unit.curvature * scale
        clipped = length > clip * (1 + 1e-12)
        shrink = np.where(clipped, clip / np.maximum(length, 1e-300), 1.0)
        out.append(Comb(base, base + (scale * shrink)[:, None] * (tips - base),
                        unit.curvature, clipped, unit.closed))
    return out


def _draw_comb(ax, teeth: Comb, project) -> None:
    """Teeth as thin lines, their tips joined by the envelope."""
    from matplotlib.collections import LineCollection

    base, tips = project(teeth.base), project(teeth.tips)
    ax.add_collection(LineCollection(np.stack([base, tips], axis=1), colors=COMB,
                                     linewidths=0.6, zorder=4.5, gid="curvature-comb"))
    if teeth.closed:
        tips = np.vstack([tips, tips[:1]])
    ax.plot(tips[:, 0], tips[:, 1], color=COMB, lw=1.0, zorder=4.5)


def _comb_handle(teeth: list[Comb], units: str):
    """Legend entry: the largest curvature (and its radius); clipped spikes counted."""
    from matplotlib.lines import Line2D

    k = max(float(t.curvature.max()) for t in teeth)
    per = f"1/{units}" if units else "1/unit"
    n = sum(int(np.sum(t.clipped)) for t in teeth if t.clipped is not None)
    spikes = f", {n} spike{'s' if n > 1 else ''} clipped" if n else ""
    label = (f"curvature comb, teeth ∝ κ (max κ {k:.3g} {per}, radius "
             f"{fmt_length(1 / k, units)}{spikes})")
    return Line2D([], [], color=COMB, lw=1.0, label=label)


def _readable(dist: np.ndarray, units: str) -> tuple[np.ndarray, str]:
    """Distances in metres shown in millimetres when they are all below 10 cm (a
    colour bar reading 0–25 mm, not 0–0.025 m)."""
    finite = dist[np.isfinite(dist)]
    if units == "m" and len(finite) and float(np.percentile(finite, 98)) < 0.1:
        return dist * 1000.0, "mm"
    return dist, units


def _mid(cmap: str):
    import matplotlib

    return matplotlib.colormaps[cmap](0.5)


def _colour_scale(dist: np.ndarray) -> tuple[float, float, bool]:
    """(vmin, vmax, clipped): 0 to the 98th percentile of the finite distances."""
    d = dist[np.isfinite(dist)]
    if not len(d):
        return 0.0, 1.0, False
    vmax = float(np.percentile(d, 98))
    vmax = vmax if vmax > 0 else max(float(d.max()), 1.0)
    return 0.0, vmax, bool(d.max() > vmax)


def _draw_cloud(ax, xy: np.ndarray, dist: np.ndarray, scale, cmap: str):
    if not len(xy):
        return None
    if not np.isfinite(dist).any():  # nothing to measure against: plain grey
        ax.scatter(xy[:, 0], xy[:, 1], s=1.5, c=CLOUD, linewidths=0, rasterized=True)
        return None
    size = float(np.clip(6e4 / len(xy), 0.4, 9.0))
    return ax.scatter(xy[:, 0], xy[:, 1], s=size, c=dist, cmap=cmap, vmin=scale[0],
                      vmax=scale[1], linewidths=0, rasterized=True, zorder=2)


def _titles(fig, ax, title: str, metrics: Metrics | None, view: View, res: Drawable,
            units: str, dim: int) -> None:
    lines = [title or "result over input"]
    text = metrics_text(metrics)
    inferred = res.inferred_length()
    if inferred > 0:
        text = ", ".join(t for t in (text, f"inferred {fmt_length(inferred, units)}") if t)
    if text:
        lines.append(text)
    fig.suptitle("\n".join(lines), fontsize=12)
    if dim == 3:
        ax.set_title(view.note + ("" if view.flat else "; below: across it"), fontsize=8,
                     loc="left", color="0.3")
