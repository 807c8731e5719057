"""Quality of a curve against a known ground truth (paper §4, plus what d% misses).

The paper measures noise reduction as d% = (1 − G/B)·100 with G the mean absolute
deviation of the processed points from the reference curve and B that of the noisy
input. d% alone rewards a result that shrinks (a single point on the curve scores
100 %), so we also measure the other direction — how well the result covers the
reference — and the worst case.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import as_coords, polyline_distance
from curveflow.nodes.geometry.neighbourhood import query_workers

__all__ = ["deviation"]


def _distance_to(pts: np.ndarray, lines: Sequence[np.ndarray] | None,
                 cloud: np.ndarray | None) -> np.ndarray:
    """Distance of ``pts`` to polylines (exact point-to-segment) or to a point set."""
    if lines:
        return polyline_distance(pts, lines)
    assert cloud is not None
    return cKDTree(cloud).query(pts, k=1, workers=query_workers(len(pts), 1))[0]


def deviation(
    result: np.ndarray,
    reference_lines: Sequence[np.ndarray],
    input_xyz: np.ndarray,
    result_lines: Sequence[np.ndarray] | None = None,
) -> dict[str, float]:
    """The paper's d% and the coverage, Hausdorff and Chamfer distances.

    Parameters
    ----------
    result : (m, d) float64 result points (curve samples, skeleton vertices, ...), m ≥ 1.
    reference_lines : ground-truth polylines, each (k_i, d) float64, densely sampled
        (spacing ≪ noise σ; a closed loop repeats its first vertex).
    input_xyz : (n, d) float64 the noisy input cloud the result was computed from.
    result_lines : the result as polylines (ordered points, sampled curves, skeleton
        branches); when given, distances *to the result* are point-to-segment, else
        point-to-point (an unordered result).

    Returns
    -------
    dict of floats, lengths in the cloud's units:

    - ``G`` = mean_i dist(result_i, reference), ``B`` = mean_j dist(input_j, reference);
    - ``d_percent`` = (1 − G/B)·100 (paper §4);
    - ``R`` = mean dist(reference vertex, result): the reference the result misses;
    - ``coverage_percent`` = (1 − R/B)·100: low when the result shrinks, stops short of
      the ends or loses a branch;
    - ``hausdorff`` = max(max_i dist(result_i, ref), max_k dist(ref_k, result));
    - ``chamfer`` = (G + R) / 2, the symmetric mean distance;
    - ``n_result``, ``n_input``.
    """
    res = as_coords(result, "result", 1)
    inp = as_coords(input_xyz, "input cloud", 1)
    ref = np.vstack([as_coords(r, "reference", 2) for r in reference_lines])
    if res.shape[1] != ref.shape[1] or inp.shape[1] != ref.shape[1]:
        raise InputError(f"result ({res.shape[1]}D), input ({inp.shape[1]}D) and reference "
                         f"({ref.shape[1]}D) must have the same dimension")
    to_ref = polyline_distance(res, reference_lines)
    b = float(polyline_distance(inp, reference_lines).mean())
    if b <= 0:
        raise InputError("the input lies exactly on the reference (B = 0): d% is undefined")
    from_ref = _distance_to(ref, result_lines, res)
    g, r = float(to_ref.mean()), float(from_ref.mean())
    return {
        "G": g, "B": b, "R": r,
        "d_percent": (1.0 - g / b) * 100.0,
        "coverage_percent": (1.0 - r / b) * 100.0,
        "hausdorff": float(max(to_ref.max(), from_ref.max())),
        "chamfer": 0.5 * (g + r),
        "n_result": float(len(res)), "n_input": float(len(inp)),
    }
