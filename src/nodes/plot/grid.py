"""plot.grid's figure: one small panel per result, laid out row-major (the paper's
Figure 7: rows = methods, columns = distribution types), readable at 100 %.

Each panel draws its input cloud light grey, its result red (dashed where inferred)
and its reference dashed black, in the panel's own view (2D: its plane; 3D: the
cloud's best-fit plane, :func:`~curveflow.nodes.plot.draw.view_of`), with a scale bar
instead of tick labels and a one-line title of its figures. Row and column headers
replace per-panel names when the panels form a table (given, or read from the metrics'
``method`` and ``case`` tags); one legend serves the whole figure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.plot.draw import (
    CLOUD,
    Drawable,
    View,
    _lift,
    common_dim,
    draw_reference,
    draw_result,
    drawable,
    emptiest_corner,
    fmt_length,
    legend_handles,
    new_figure,
    save,
    scale_bar,
    subsample,
    view_of,
)
from curveflow.nodes.plot.text import case_name, panel_metrics
from curveflow.nodes.types import Metrics, Points

__all__ = ["grid_figure", "save_grid"]

_MAX_CLOUD = 10_000
_PAD = 0.05
_HEAD_IN = 0.8  # inches above the panels: title, column headers
_FOOT_IN = 0.6  # below: the legend and its note
_ROW_HEAD_IN = 0.3  # left of the panels: row headers


@dataclass(frozen=True)
class _Panel:
    cloud: np.ndarray
    result: Drawable
    reference: Drawable | None
    view: View


def _broadcast(items: Sequence | None, n: int, what: str) -> list:
    if not items:
        return [None] * n
    if len(items) == 1:
        return list(items) * n
    if len(items) != n:
        raise InputError(f"{what}: plot.grid got {len(items)} {what} for {n} results "
                         f"(give one, or one per result)")
    return list(items)


def _panel(input: Points, result, reference) -> _Panel:
    dim = common_dim([input, result, reference])
    cloud = subsample(_lift(input.xyz, input.frame, dim), _MAX_CLOUD)
    return _Panel(cloud, drawable(result, dim),
                  drawable(reference, dim) if reference is not None else None,
                  view_of(cloud, input.frame if dim == 2 else None))


def _table_headers(mets: list[Metrics | None], n: int, cols: int
                   ) -> tuple[list[str], list[str]] | None:
    """Row headers (methods) and column headers (cases) when every panel's metrics
    carry ``method`` and ``case`` tags that are constant along rows and columns."""
    tags = [m.tags if m is not None else {} for m in mets]
    if not all("method" in t and "case" in t for t in tags):
        return None
    rows = math.ceil(n / cols)
    row_names, col_names = [], []
    for r in range(rows):
        names = {tags[k]["method"] for k in range(r * cols, min(n, (r + 1) * cols))}
        if len(names) != 1:
            return None
        row_names.append(names.pop())
    for c in range(min(cols, n)):
        names = {tags[k]["case"] for k in range(c, n, cols)}
        if len(names) != 1:
            return None
        col_names.append(case_name(names.pop()))
    return row_names, col_names


def save_grid(path: str, inputs: Sequence[Points], results: Sequence,
              references: Sequence | None = None, labels: Sequence[str] | None = None,
              metrics: Sequence[Metrics] | None = None, columns: int = 4, title: str = "",
              panel: int = 320, dpi: int = 100, units: str = "m",
              row_labels: Sequence[str] | None = None,
              column_labels: Sequence[str] | None = None) -> str:
    """Write :func:`grid_figure` as a PNG (atomically); returns its absolute path."""
    fig = grid_figure(inputs, results, references, labels, metrics, columns, title, panel,
                      dpi, units, row_labels, column_labels)
    return save(fig, path, dpi)


def grid_figure(inputs: Sequence[Points], results: Sequence,
                references: Sequence | None = None, labels: Sequence[str] | None = None,
                metrics: Sequence[Metrics] | None = None, columns: int = 4,
                title: str = "", panel: int = 320, dpi: int = 100, units: str = "m",
                row_labels: Sequence[str] | None = None,
                column_labels: Sequence[str] | None = None):
    """A grid of panels, one per result, row-major with ``columns`` columns.

    ``inputs`` / ``references`` / ``labels`` / ``metrics`` give one item per result (or
    one for all). Headers: ``row_labels`` / ``column_labels`` when given, else the
    metrics' ``method`` / ``case`` tags when the layout is a methods × cases table;
    otherwise each panel is titled with its label (or its metrics' label). Every panel
    is ``panel`` pixels square; the figure adds the title, the legend and the headers
    around them.
    """
    n = len(results)
    if n == 0:
        raise InputError("results: plot.grid needs at least one result (got none)")
    ins = _broadcast(inputs, n, "inputs")
    if any(i is None for i in ins):
        raise InputError("inputs: plot.grid needs at least one input cloud (got none)")
    refs = _broadcast(references, n, "references")
    labs = _broadcast(labels, n, "labels")
    mets = _broadcast(metrics, n, "metrics")
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    heads = _given_headers(row_labels, column_labels, rows, cols) or \
        _table_headers(mets, n, cols)
    panels = [_panel(i, r, f) for i, r, f in zip(ins, results, refs)]
    side = _ROW_HEAD_IN if heads and heads[0] else 0.0
    size = panel / dpi
    fig = new_figure(cols * size + side, rows * size + _HEAD_IN + _FOOT_IN, dpi)
    axs = fig.subplots(rows, cols, squeeze=False)
    for k, ax in enumerate(axs.flat):
        if k >= n:
            ax.set_axis_off()
            continue
        p = panels[k]
        _draw(ax, p, units, marker=_marker(len(p.cloud), size))
        ax.set_title(_panel_title(k, p, labs[k], mets[k], bool(heads), units),
                     fontsize=8 if heads else 7.5, pad=3)
        if heads and heads[0] and k % cols == 0:
            ax.set_ylabel(heads[0][k // cols], fontsize=9, fontweight="bold", labelpad=4)
        if heads and heads[1] and k < cols:
            ax.annotate(heads[1][k], (0.5, 1.0), xycoords="axes fraction", xytext=(0, 16),
                        textcoords="offset points", ha="center", va="bottom", fontsize=9,
                        fontweight="bold")
    if title:
        fig.suptitle(title, fontsize=12, fontweight="bold")
    _legend(fig, panels, _note(panels, any(m is not None for m in mets), units))
    return fig


def _given_headers(row_labels, column_labels, rows: int, cols: int):
    if not row_labels and not column_labels:
        return None
    for what, given, want in (("row_labels", row_labels, rows),
                              ("column_labels", column_labels, cols)):
        if given and len(given) != want:
            raise InputError(f"{what}: {len(given)} labels for {want} "
                             f"{'rows' if what == 'row_labels' else 'columns'}")
    return list(row_labels or []), list(column_labels or [])


def _marker(count: int, size_in: float) -> float:
    """Cloud marker area (points²): about a tenth of the panel's area per point."""
    area = (size_in * 72) ** 2
    return float(np.clip(0.1 * area / max(count, 1), 0.15, 4.0))


def _draw(ax, p: _Panel, units: str, marker: float) -> None:
    project = p.view.project
    parts = [p.cloud, p.result.vertices()]
    if p.reference is not None:
        parts.append(p.reference.vertices())
    xy = project(np.vstack([q for q in parts if len(q)]))
    if len(p.cloud):
        c = project(p.cloud)
        ax.scatter(c[:, 0], c[:, 1], s=marker, c=CLOUD, linewidths=0, rasterized=True,
                   zorder=1)
    draw_result(ax, p.result, project, width=1.3, marker=2 * marker + 1)
    if p.reference is not None:
        draw_reference(ax, p.reference, project, width=0.7)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = float(np.max(hi - lo)) or 1.0
    mid, half = (lo + hi) / 2, (0.5 + _PAD) * span  # square limits: a square panel
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_color("0.75")
    where = emptiest_corner(ax, xy)
    scale_bar(ax, span, units, where)
    if p.view.frame is not None:  # the tag goes in the other free corner at the top
        left = where != "upper left"
        ax.text(0.03 if left else 0.97, 0.97, "3D", transform=ax.transAxes,
                ha="left" if left else "right", va="top", fontsize=7, color="0.35")


def _panel_title(k: int, p: _Panel, label: str | None, met: Metrics | None, table: bool,
                 units: str) -> str:
    parts = [panel_metrics(met)]
    if p.result.has_inferred:
        parts.append(f"inferred {fmt_length(p.result.inferred_length(), units)}")
    line = " · ".join(q for q in parts if q)
    if table:
        return line
    head = label if label is not None else (met.label if met is not None and met.label
                                            else f"#{k + 1}")
    return f"{head}\n{line}" if line else head


def _legend(fig, panels: list[_Panel], note: str) -> None:
    """One legend for the figure, below the panels, with the note as its title."""
    handles = legend_handles(
        "input cloud", result=any(p.result.lines for p in panels),
        dots=any(len(p.result.dots) for p in panels),
        inferred=any(p.result.has_inferred for p in panels),
        reference=any(p.reference is not None for p in panels))
    leg = fig.legend(handles=handles, loc="outside lower center", ncols=len(handles),
                     fontsize=9, frameon=False, title=note, title_fontsize=8)
    leg.get_title().set_color("0.3")


def _note(panels: list[_Panel], metrics: bool, units: str) -> str:
    notes = []
    if any(p.view.frame is not None for p in panels):
        notes.append("3D panels are drawn in their cloud's best-fit plane")
    if metrics:
        notes.append("d% noise reduction (paper), cov coverage, H Hausdorff distance")
    notes.append(f"scale bars in {units or 'cloud units'}")
    return "; ".join(notes)
