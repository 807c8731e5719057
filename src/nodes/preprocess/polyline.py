"""Compatibility re-exports: the polyline helpers now live in :mod:`curveflow.nodes.geometry`.

Kept only while modules of other owners still import these names from here
(``analyze/cloud.py``, ``tests/test_analyze.py``, ``benchmarks/sweep_outliers.py``);
remove this module once they import from ``curveflow.nodes.geometry``.
"""

from curveflow.nodes.geometry import (
    arc_length,
    as_coords,
    corner_indices,
    end_line,
    polyline_distance,
    project_to_polyline,
    remove_consecutive_duplicates,
)

__all__ = ["arc_length", "as_coords", "corner_indices", "end_line", "polyline_distance",
           "project_to_polyline", "remove_consecutive_duplicates"]
