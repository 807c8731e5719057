"""What every figure shares: geometry reduced to drawable polylines with their
measured / inferred flags, the view a 3D value is drawn in, the styles and legend, and
the figure's canvas and atomic save.

Matplotlib is used through its object-oriented API with the Agg canvas (no pyplot, no
global backend switch, safe in worker threads).

Styles (one place, shared by plot.overlay and plot.grid): the input cloud light grey
(or coloured by its distance to the result), the result red where it was measured and
dashed blue where it was inferred (bridged across a gap or extrapolated), the
reference (ground truth) dashed black: under the result in small panels (where the
result leaves it, its dashes show), thin over it in a single big picture.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.export.geometry import INFERRED_COLOUR as INFERRED
from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.preprocess.scan import plane_frame
from curveflow.nodes.types import Curve, Frame, Points, Skeleton

__all__ = ["CLOUD", "INFERRED", "REFERENCE", "RESULT", "Drawable", "View", "distance_to",
           "draw_result", "drawable", "emptiest_corner", "fmt_length", "legend_handles",
           "new_figure", "save", "scale_bar", "view_of", "with_units"]

Geometry = Points | Curve | Skeleton

CLOUD = "0.72"  # light grey
RESULT = "#d62728"  # red
REFERENCE = "black"
_DASH = (0, (2.5, 1.5))
_CURVE_SAMPLES = 2000
#: a cloud is drawn in its plane alone when its spread across the best-fit plane is at
#: most this fraction of its second-largest spread (rms distances)
FLAT = 0.05


@dataclass(frozen=True)
class Drawable:
    """A geometry reduced to what a plot needs.

    lines : list of (m_i, d) float64 polylines (closed ones repeat their first vertex).
    inferred : per line, (m_i − 1,) bool: segment j (vertex j → j + 1) was inferred.
    dots : (k, d) float64 isolated points (unordered Points, skeleton junctions).
    dim : d ∈ {2, 3}.
    """

    lines: list[np.ndarray]
    inferred: list[np.ndarray]
    dots: np.ndarray
    dim: int

    def vertices(self) -> np.ndarray:
        parts = [p for p in [*self.lines, self.dots] if len(p)]
        return np.vstack(parts) if parts else np.empty((0, self.dim))

    @property
    def has_inferred(self) -> bool:
        return any(f.any() for f in self.inferred)

    def inferred_length(self) -> float:
        """Total length of the inferred segments (units of the value)."""
        return float(sum(np.linalg.norm(np.diff(line, axis=0), axis=1)[f].sum()
                         for line, f in zip(self.lines, self.inferred)))


def _lift(xyz: np.ndarray, frame: Frame | None, dim: int) -> np.ndarray:
    """(n, 2|3) coordinates in ``dim`` dimensions: 2D with a frame → 3D through it,
    without one z = 0; ``dim`` 2 keeps the first two columns."""
    if dim == 2:
        return xyz[:, :2]
    if xyz.shape[1] == 3:
        return xyz
    if frame is None:
        return np.column_stack([xyz, np.zeros(len(xyz))])
    return frame.to_3d(xyz)


def _curve_line(curve: Curve) -> tuple[np.ndarray, np.ndarray]:
    """Curve samples (2,000, plus the ends of its inferred intervals so a dash starts
    exactly where the curve was cut) and the per-segment inferred flags."""
    a, b = curve.domain
    iv = np.clip(np.asarray(curve.inferred).reshape(-1, 2), a, b)
    u = np.unique(np.concatenate([np.linspace(a, b, _CURVE_SAMPLES), iv.ravel()]))
    pts = curve.evaluate(u)
    flags = curve.is_inferred((u[:-1] + u[1:]) / 2)
    if curve.closed:
        pts, flags = np.vstack([pts, pts[:1]]), np.append(flags, flags[-1:] & flags[:1])
    return pts, flags


def drawable(value: Geometry, dim: int | None = None) -> Drawable:
    """``value`` as polylines (with inferred flags) and dots in ``dim`` dimensions."""
    d = dim or value.dim
    if isinstance(value, Points):
        xyz = _lift(value.xyz, value.frame, d)
        if value.ordered and len(xyz) > 1:
            line = np.vstack([xyz, xyz[:1]]) if value.closed else xyz
            return Drawable([line], [np.zeros(len(line) - 1, bool)], np.empty((0, d)), d)
        return Drawable([], [], xyz, d)
    if isinstance(value, Curve):
        pts, flags = _curve_line(value)
        return Drawable([_lift(pts, value.frame, d)], [flags], np.empty((0, d)), d)
    if isinstance(value, Skeleton):
        flags = list(value.inferred) or [np.zeros(max(len(b) - 1, 0), bool)
                                         for b in value.branches]
        return Drawable([_lift(b, value.frame, d) for b in value.branches], flags,
                        _lift(value.junctions, value.frame, d), d)
    raise TypeError(f"cannot draw a {type(value).__name__} (expected Points, Curve or Skeleton)")


def distance_to(result: Drawable, xyz: np.ndarray) -> np.ndarray:
    """(n,) float64 Euclidean distance of every point to the result: to the nearest of
    its polylines' segments (exact) or of its dots, in the units of the data."""
    best = np.full(len(xyz), np.inf)
    lines = [line for line in result.lines if len(line) > 1]
    if lines and len(xyz):
        best = np.minimum(best, polyline_distance(xyz, lines))
    dots = [*result.dots, *(line[0] for line in result.lines if len(line) == 1)]
    if dots and len(xyz):
        near, _ = cKDTree(np.asarray(dots)).query(xyz, workers=query_workers(len(xyz), 1))
        best = np.minimum(best, near)
    return best


# ------------------------------------------------------------------------------- views

def _positive(axis: np.ndarray) -> np.ndarray:
    """``axis`` or −``axis``, whichever has its largest component positive."""
    return axis if axis[np.argmax(np.abs(axis))] > 0 else -axis


def _axis_name(axis: np.ndarray) -> str:
    """``x``/``−y``/… for a world axis, else ``along (0.97, 0.02, 0.24)``."""
    k = int(np.argmax(np.abs(axis)))
    if abs(axis[k]) > 1 - 1e-6:
        return ("" if axis[k] > 0 else "−") + "xyz"[k]
    return "along (" + ", ".join(f"{round(float(c), 2) + 0.0:.2f}" for c in axis) + ")"


@dataclass(frozen=True)
class View:
    """A drawing plane: 3D points x ↦ ((x − o)·u, (x − o)·v), and the direction across.

    For 2D data the identity (``frame`` None). ``flat``: the cloud lies in the plane
    (its rms spread across it ≤ :data:`FLAT` × its second spread), so one view shows
    all; else a side view (u against :meth:`across`) shows the rest. ``note`` says what the view is.
    """

    frame: Frame | None
    labels: tuple[str, str]
    flat: bool = True
    note: str = ""

    def project(self, xyz: np.ndarray) -> np.ndarray:
        return xyz[:, :2] if self.frame is None else self.frame.to_2d(xyz)

    def across(self, xyz: np.ndarray) -> np.ndarray:
        """(n,) signed distance from the view plane (3D views only)."""
        return (xyz - self.frame.origin) @ self.frame.normal


def _world_origin(c: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The plane's origin, moved within the plane (from the centroid ``c``) so that a
    drawing axis that is a world axis reads that world coordinate: o·u = 0 when u is
    ±x, ±y or ±z (an axis labelled ``z`` shows z, not z − z̄); an oblique axis keeps
    its distance from the centroid."""
    o = np.asarray(c, dtype=float).copy()
    for axis in (u, v):
        if np.abs(axis).max() > 1 - 1e-6:
            o -= (o @ axis) * axis
    return o


def view_of(xyz: np.ndarray, frame: Frame | None = None, units: str = "") -> View:
    """The view to draw (n, d) points in.

    2D points: their own plane (``u``/``v`` when they carry a section ``frame``, else
    ``x``/``y``). 3D points: their best-fit (PCA) plane; a plane within 6° of vertical
    or of horizontal gets :func:`~curveflow.nodes.preprocess.scan.plane_frame`'s axes
    (up stays up, as in an elevation; a plan keeps x and y), any other plane its two
    main directions of spread (the first horizontal in the picture), the normal
    pointing to its largest positive component so a view is never mirrored at random.
    """
    if xyz.shape[1] == 2:
        return View(None, ("u", "v") if frame is not None else ("x", "y"))
    c = xyz.mean(axis=0) if len(xyz) else np.zeros(3)
    if len(xyz) < 3:
        return View(Frame(c, [1, 0, 0], [0, 1, 0]), ("x", "y"), True)
    _, sv, vt = np.linalg.svd(xyz - c, full_matrices=False)
    n = _positive(vt[2])
    if abs(n[2]) < math.sin(math.radians(6)) or abs(n[2]) > math.cos(math.radians(6)):
        f = plane_frame(c, n)
    else:
        u = _positive(vt[0])
        f = Frame(c, u, np.cross(n, u))
    f = Frame(_world_origin(c, f.u, f.v), f.u, f.v)
    spread = sv / math.sqrt(len(xyz))
    flat = bool(spread[2] <= FLAT * max(spread[1], 1e-300))
    labels = (_axis_name(f.u), _axis_name(f.v))
    normal = _axis_name(f.normal).removeprefix("along ")
    note = (f"drawn in the cloud's best-fit plane (normal {normal}; rms distance from it "
            f"{fmt_length(spread[2], units)})")
    return View(f, labels, flat, note)


# ------------------------------------------------------------------------------ drawing

def _runs(flags: np.ndarray) -> list[tuple[int, int, bool]]:
    """Maximal runs of equal flags: (first segment, last segment + 1, flag)."""
    if not len(flags):
        return []
    cut = np.flatnonzero(np.diff(flags.astype(np.int8))) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [len(flags)]])
    return [(int(a), int(b), bool(flags[a])) for a, b in zip(starts, ends)]


def draw_result(ax, result: Drawable, project, width: float = 1.6, halo: bool = False,
                marker: float = 3.0) -> None:
    """The result on ``ax``: measured runs solid red, inferred runs dashed blue (a bit
    wider), dots as dots.

    project : (n, d) → (n, 2) drawing coordinates. halo : a white outline under the
    line (for a line drawn over coloured points).
    """
    from matplotlib import patheffects

    effects = [patheffects.Stroke(linewidth=width + 1.6, foreground="white"),
               patheffects.Normal()] if halo else None
    for line, flags in zip(result.lines, result.inferred):
        if len(line) < 2:
            continue
        xy = project(line)
        for a, b, inferred in _runs(flags):
            ax.plot(xy[a:b + 1, 0], xy[a:b + 1, 1], color=INFERRED if inferred else RESULT,
                    lw=width * 1.3 if inferred else width,
                    ls=_DASH if inferred else "-", solid_capstyle="round",
                    path_effects=effects, zorder=4)
    if len(result.dots):
        xy = project(result.dots)
        ax.scatter(xy[:, 0], xy[:, 1], s=marker, c=RESULT, linewidths=0, zorder=4)


def draw_reference(ax, ref: Drawable, project, width: float = 0.9,
                   on_top: bool = False) -> None:
    """The reference dashed black, under the result (``on_top``: over it, for a big
    picture where a thin dash over the result stays readable)."""
    z = 5 if on_top else 3
    for line in ref.lines:
        xy = project(line)
        ax.plot(xy[:, 0], xy[:, 1], color=REFERENCE, lw=width, ls=(0, (4, 3)), zorder=z)
    if len(ref.dots):
        xy = project(ref.dots)
        ax.scatter(xy[:, 0], xy[:, 1], s=1.0, c=REFERENCE, linewidths=0, zorder=z)


def legend_handles(cloud: str | None, result: bool = True, dots: bool = False,
                   inferred: bool = False, reference: bool = False,
                   cloud_colour=None) -> list:
    """Legend entries for what was drawn; ``cloud`` is the input's label (None: no
    input drawn), ``cloud_colour`` its marker's colour (default light grey)."""
    from matplotlib.lines import Line2D

    out = []
    if cloud:
        out.append(Line2D([], [], ls="", marker="o", ms=4, mec="none", label=cloud,
                          mfc=CLOUD if cloud_colour is None else cloud_colour))
    if result:
        out.append(Line2D([], [], color=RESULT, lw=2, label="result (measured)"))
    if dots:
        out.append(Line2D([], [], ls="", marker="o", ms=4, mfc=RESULT, mec="none",
                          label="result points"))
    if inferred:
        out.append(Line2D([], [], color=INFERRED, lw=2.6, ls=_DASH,
                          label="result, inferred (bridged or extrapolated, not measured)"))
    if reference:
        out.append(Line2D([], [], color=REFERENCE, lw=1, ls=(0, (4, 3)),
                          label="reference (ground truth)"))
    return out


def _nice(x: float) -> float:
    """The largest 1, 2 or 5 × 10^k not above x."""
    if not x > 0:
        return 0.0
    e = 10.0 ** math.floor(math.log10(x))
    return max(m * e for m in (1, 2, 5) if m * e <= x)


def fmt_length(x: float, units: str) -> str:
    """``0.0142 m`` (three significant digits and the units, when there are any)."""
    return f"{x:.3g} {units}".strip()


def with_units(label: str, units: str) -> str:
    """``x (m)``; just ``x`` without units."""
    return f"{label} ({units})" if units else label


_CORNERS = {"lower right": (1, 0), "lower left": (0, 0), "upper right": (1, 1),
            "upper left": (0, 1)}


def emptiest_corner(ax, xy: np.ndarray) -> str:
    """The corner of ``ax`` (a Matplotlib location name) whose box of 25 % × 12 % of
    the axes holds the fewest of the drawn points ``xy`` (data coordinates; the axes'
    limits must be set); the first free one of lower right, lower left, upper right,
    upper left, so neighbouring panels agree."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    fx = (xy[:, 0] - x0) / ((x1 - x0) or 1.0)
    fy = (xy[:, 1] - y0) / ((y1 - y0) or 1.0)

    def count(cx: int, cy: int) -> int:
        inx = fx >= 0.75 if cx else fx <= 0.25
        iny = fy >= 0.88 if cy else fy <= 0.12
        return int(np.sum(inx & iny))

    free = max(5, int(0.01 * len(xy)))  # a few stray points do not count
    return min(_CORNERS, key=lambda k: (count(*_CORNERS[k]) > free, count(*_CORNERS[k])))


def scale_bar(ax, span: float, units: str, where: str = "lower right",
              size: float = 7) -> None:
    """A scale bar (a round length near a quarter of ``span``) in corner ``where``."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    bar = _nice(span / 4)
    if bar <= 0:
        return
    ax.add_artist(AnchoredSizeBar(ax.transData, bar, fmt_length(bar, units), where,
                                  pad=0.3, borderpad=0.3, sep=2, frameon=False,
                                  size_vertical=0, fontproperties={"size": size}))


def check_cmap(name: str) -> None:
    """InputError unless ``name`` is a Matplotlib colour map."""
    import matplotlib

    if name not in matplotlib.colormaps:
        some = ", ".join(sorted(n for n in matplotlib.colormaps if not n.endswith("_r"))[:12])
        raise InputError(f"cmap: {name!r} is not a Matplotlib colour map (e.g. viridis, "
                         f"cividis, magma, plasma; all: {some}, …)")


def subsample(xyz: np.ndarray, limit: int) -> np.ndarray:
    """At most ``limit`` rows of ``xyz``, evenly chosen (seeded: the same picture every
    run)."""
    if len(xyz) <= limit:
        return xyz
    return xyz[np.sort(np.random.default_rng(0).choice(len(xyz), limit, replace=False))]


def new_figure(width_in: float, height_in: float, dpi: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig, path: str, dpi: int) -> str:
    """Write ``fig`` as a PNG atomically; returns the absolute path."""
    final = os.path.abspath(path)
    with atomic_output(final) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return final


def common_dim(values: Sequence[Geometry | None]) -> int:
    """3 when any value is 3D, else 2."""
    return 3 if any(v is not None and v.dim == 3 for v in values) else 2
