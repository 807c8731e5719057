"""Shared geometry: one implementation of each numeric helper the methods need.

Plain numpy/scipy functions on ``(n, d)`` float64 coordinate arrays (d ∈ {2, 3}, cloud
units); no node declarations, nothing from the engine but its ``InputError``.

- :mod:`.checks` — coordinate checks on entry (:func:`as_coords`, :func:`check_coords`).
- :mod:`.polyline` — arc length, points at arc lengths, resampling, duplicate removal,
  self-crossing, doubling back.
- :mod:`.projection` — point-to-polyline foot points and distances.
- :mod:`.smoothing` — moving averages along a sequence.
- :mod:`.lines` — line fits, end lines, least-squares intersection of lines.
- :mod:`.corners` — corners of a polyline and its pieces between them.
- :mod:`.neighbourhood` — resolution, ball counts, well-spaced subsets.
- :mod:`.scale` — the curve scale (smallest elongated neighbourhood), batched PCA.
- :mod:`.noise` — robust estimates of the scatter across the curve.
"""

from curveflow.nodes.geometry.checks import as_coords, check_coords
from curveflow.nodes.geometry.corners import corner_indices, corner_pieces
from curveflow.nodes.geometry.lines import (
    end_line,
    end_stretch,
    fit_end_line,
    fit_line,
    line_coordinates,
    line_normal_equations,
    meet_lines,
)
from curveflow.nodes.geometry.neighbourhood import ball_count, resolution, spaced_subset
from curveflow.nodes.geometry.noise import (
    CHI_MEDIAN,
    median_chi2,
    quadratic_residuals,
    quadratic_scatter,
    scatter_sigma,
)
from curveflow.nodes.geometry.polyline import (
    arc_length,
    crosses_itself,
    doubles_back,
    length,
    points_at,
    remove_consecutive_duplicates,
    resample_polyline,
    tangents,
    total_turning,
)
from curveflow.nodes.geometry.projection import polyline_distance, project_to_polyline
from curveflow.nodes.geometry.scale import (
    CANDIDATES,
    CurveScale,
    ScaleTrial,
    curve_scale,
    elongation,
    pca,
    robust_spread,
)
from curveflow.nodes.geometry.smoothing import moving_average

__all__ = [
    "CANDIDATES",
    "CHI_MEDIAN",
    "CurveScale",
    "ScaleTrial",
    "arc_length",
    "as_coords",
    "ball_count",
    "check_coords",
    "corner_indices",
    "corner_pieces",
    "crosses_itself",
    "curve_scale",
    "doubles_back",
    "elongation",
    "end_line",
    "end_stretch",
    "fit_end_line",
    "fit_line",
    "length",
    "line_coordinates",
    "line_normal_equations",
    "median_chi2",
    "meet_lines",
    "moving_average",
    "pca",
    "points_at",
    "polyline_distance",
    "project_to_polyline",
    "quadratic_residuals",
    "quadratic_scatter",
    "remove_consecutive_duplicates",
    "resample_polyline",
    "resolution",
    "robust_spread",
    "scatter_sigma",
    "spaced_subset",
    "tangents",
    "total_turning",
]
