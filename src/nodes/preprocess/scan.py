"""Scan preprocessing: plane sections, voxel down-sampling, outlier removal, cropping and
connected-component splitting of (large) scanned point clouds.

The paper (Ivanova, "Fitting Curves to Point Clouds", Sect. 2 and 3) works on planar
sections of 3D scans ("flat sections, architectural plans", the 2D Normal Vector method)
but leaves open how the section is cut. Here a section is a *slab*: every point whose
signed distance to the plane lies within half the slab thickness, projected
orthogonally onto the plane and expressed in 2D plane coordinates with a
:class:`~curveflow.nodes.types.Frame` that maps results back to the 3D scan.

Open3D does the down-sampling, outlier removal and cropping; 2D clouds are handled by
padding z = 0 and dropping it again. Nothing here mutates its inputs: every function
returns new arrays (or index arrays into the input).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import as_coords, resolution
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.types import Frame

__all__ = [
    "Slab",
    "crop_indices",
    "plane_frame",
    "radius_outlier_indices",
    "section_slabs",
    "split_components",
    "statistical_outlier_indices",
    "voxel_downsample",
]

#: A plane whose normal is closer than this (|n·ẑ| ≥ _HORIZONTAL) to world Z counts as
#: horizontal: its frame then takes u from world X instead of v from world Z.
_HORIZONTAL = 0.9999


def _vec3(a: object, name: str) -> np.ndarray:
    v = np.asarray(a, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise InputError(f"{name} must be three finite numbers [x, y, z] (got {a!r})")
    return v


def plane_frame(origin: np.ndarray, normal: np.ndarray) -> Frame:
    """The deterministic 2D frame of the plane through ``origin`` with ``normal``.

    Parameters
    ----------
    origin : (3,) float64
        A point of the plane; it becomes the 2D origin (0, 0).
    normal : (3,) float64
        Plane normal (any length > 0; normalised here). Its sign is kept: the frame
        satisfies u × v = n̂.

    Returns
    -------
    Frame
        For a non-horizontal plane (|n̂·ẑ| < 0.9999, i.e. tilted more than ≈0.8° from
        horizontal) v is world Z projected onto the plane ("up" stays up; for a vertical
        plane v = ẑ exactly) and u = v × n̂. For a (nearly) horizontal plane u is world
        X projected onto the plane and v = n̂ × u (a plan view: u = x̂, v = ŷ for
        n̂ = +ẑ). E.g. n̂ = +x̂ gives u = +ŷ, v = +ẑ.
    """
    origin = _vec3(origin, "origin")
    n = _vec3(normal, "normal")
    norm = np.linalg.norm(n)
    if norm < 1e-12:
        raise InputError(f"normal must be a non-zero vector (got {normal!r})")
    n = n / norm
    if abs(n[2]) < _HORIZONTAL:
        v = np.array([0.0, 0.0, 1.0]) - n[2] * n
        v /= np.linalg.norm(v)
        u = np.cross(v, n)
    else:
        u = np.array([1.0, 0.0, 0.0]) - n[0] * n
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
    u /= np.linalg.norm(u)
    v /= np.linalg.norm(v)
    return Frame(origin, u, v)


@dataclass(frozen=True)
class Slab:
    """One plane section: ``index`` rows of the input (ascending) and their 2D coords.

    xy : (m, 2) float64 plane coordinates in ``frame``.
    index : (m,) int64 rows of the input cloud inside the slab.
    offset : signed distance of the plane from the family origin along n̂.
    frame : maps ``xy`` back to 3D (the points projected onto the plane).
    """

    xy: np.ndarray
    index: np.ndarray
    offset: float
    frame: Frame


def section_slabs(
    xyz: np.ndarray,
    origin: np.ndarray,
    normal: np.ndarray,
    thickness: float,
    spacing: float = 0.0,
    count: int = 1,
    empty: str = "error",
) -> list[Slab]:
    """Cut a 3D cloud with a family of parallel planes (slabs).

    Plane k (k = 0 … count−1) passes through ``origin + o_k n̂`` with offset
    o_k = k · spacing; its slab holds the points p with |(p − origin)·n̂ − o_k| ≤ t/2.
    Slabs may overlap (spacing < thickness): a point then belongs to several sections.

    Parameters
    ----------
    xyz : (n, 3) float64
        The scan, in its units (usually metres).
    origin, normal : (3,) float64
        First plane and the common normal (normalised here; see :func:`plane_frame`
        for the 2D axes).
    thickness : float
        Slab width t > 0 (same units). Practical: 2–5 × the scan's point spacing, so
        a section holds a dense line of points without blurring the profile.
    spacing : float
        Distance between consecutive planes (> 0 when count > 1).
    count : int
        Number of planes; 1 gives a single section.
    empty : {"error", "skip"}
        What to do with a slab holding no point: raise, or leave it out.

    Returns
    -------
    list of Slab
        One per plane in order of increasing offset (empty ones left out with
        ``empty="skip"``).

    Notes
    -----
    One pass computes all signed distances d = (p − origin)·n̂, one ``argsort`` orders
    them and each slab is the slice ``searchsorted(d_sorted, o_k ± t/2)``: O(n log n +
    count · (log n + m_k)), no per-plane scan of the full cloud (1M points × 100 planes
    take well under a second).
    """
    xyz = as_coords(xyz, min_points=0, dim=3)
    if not thickness > 0 or not np.isfinite(thickness):
        raise InputError(f"thickness must be a positive slab width (got {thickness!r})")
    if int(count) < 1:
        raise InputError(f"count must be at least 1 (got {count!r})")
    count = int(count)
    if count > 1 and not spacing > 0:
        raise InputError(f"spacing must be > 0 for a family of {count} planes (got {spacing!r})")
    if empty not in ("error", "skip"):
        raise InputError(f"empty must be 'error' or 'skip' (got {empty!r})")
    base = plane_frame(origin, normal)
    n = base.normal
    d = (xyz - base.origin) @ n  # signed distances, one pass
    order = np.argsort(d, kind="stable")
    ds = d[order]
    offsets = np.arange(count, dtype=np.float64) * (float(spacing) if count > 1 else 0.0)
    lo = np.searchsorted(ds, offsets - thickness / 2, side="left")
    hi = np.searchsorted(ds, offsets + thickness / 2, side="right")
    slabs = []
    for o, a, b in zip(offsets, lo, hi):
        if a == b:
            if empty == "skip":
                continue
            near = float(np.min(np.abs(d - o))) if len(d) else float("inf")
            raise InputError(
                f"section plane at offset {o:g} (origin {(base.origin + o * n).tolist()}, "
                f"normal {n.tolist()}) has no point within thickness {thickness:g}; the "
                f"nearest point is {near:.4g} away: use a thicker slab (thickness > "
                f"{2 * near:.4g}), move the plane, or set empty='skip'"
            )
        idx = np.sort(order[a:b])
        frame = Frame(base.origin + o * n, base.u, base.v)
        slabs.append(Slab(frame.to_2d(xyz[idx]), idx, float(o), frame))
    return slabs


def split_components(
    xyz: np.ndarray,
    radius: float | None = None,
    factor: float = 10.0,
    min_points: int = 10,
) -> list[np.ndarray]:
    """Connected components of the radius graph of a 2D or 3D cloud.

    Two points are linked when they are at most ``radius`` apart; a component is a
    connected set of the graph (a loop or a profile of a section).

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}
    radius : float, optional
        Link distance; default ``factor`` × the resolution
        (:func:`curveflow.nodes.geometry.resolution`).
        Must stay below the smallest gap between separate parts.
    factor : float
        Multiplier of the mean spacing for the automatic radius. Scans sampled at random
        (Poisson-like) along a profile leave gaps of about ln(n) × the mean spacing, so
        factors below ≈ 8 break one profile into pieces; regular scans work from ≈ 3.
    min_points : int
        Components with fewer points are dropped (noise specks, stray outliers).

    Returns
    -------
    list of (m_i,) int64
        Rows of each kept component, ascending; components largest first (ties by
        their smallest row).
    """
    xyz = as_coords(xyz, min_points=0)
    n = len(xyz)
    if n == 0:
        return []
    if radius is None:
        if not factor > 0:
            raise InputError(f"factor must be > 0 (got {factor!r})")
        radius = factor * resolution(xyz) if n > 1 else 1.0
    if not radius > 0:
        raise InputError(f"radius must be > 0 (got {radius!r})")
    pairs = cKDTree(xyz).query_pairs(float(radius), output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])),
                       shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    first = np.full(len(sizes), n, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(n))
    keep = np.flatnonzero(sizes >= max(int(min_points), 1))
    keep = keep[np.lexsort((first[keep], -sizes[keep]))]
    order = np.argsort(labels, kind="stable")  # rows grouped by label, ascending inside
    starts = np.concatenate([[0], np.cumsum(sizes)])
    return [order[starts[c]:starts[c + 1]] for c in keep]


# --- Open3D wrappers --------------------------------------------------------------------

def _o3d_cloud(xyz: np.ndarray):  # -> open3d.geometry.PointCloud
    import open3d as o3d

    # a fresh writeable copy: Open3D rejects read-only arrays (and must never see ours)
    pad = np.zeros((len(xyz), 3))
    pad[:, : xyz.shape[1]] = xyz
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pad))


_MAX_VOXELS = 2**31 - 1


def voxel_downsample(xyz: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Open3D voxel-grid down-sampling: one point (the centroid) per occupied voxel.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}
    voxel : float
        Voxel edge length (> 0, cloud units), at least the cloud's extent / (2**31 − 2):
        Open3D numbers the voxels along each axis with an int32.

    Returns
    -------
    out : (m, d) float64
        Voxel centroids (m ≤ n), in Open3D's order.
    nearest : (m,) int64
        For each centroid, the row of the nearest input point: attributes are carried
        over from it (works for every dtype; averaging would blur class labels).
    """
    xyz = as_coords(xyz, min_points=0)
    if not voxel > 0:
        raise InputError(f"voxel size must be > 0 (got {voxel!r})")
    if len(xyz) == 0:
        return xyz.copy(), np.empty(0, dtype=np.int64)
    extent = float(np.ptp(xyz, axis=0).max())
    if extent / voxel >= _MAX_VOXELS:  # Open3D indexes voxels with int32 per axis
        raise InputError(f"voxel must be ≥ {extent / (_MAX_VOXELS - 1):.3g} for this cloud "
                         f"(extent {extent:.6g}: at most {_MAX_VOXELS - 1} voxels per axis; "
                         f"got {voxel!r})")
    out = np.asarray(_o3d_cloud(xyz).voxel_down_sample(float(voxel)).points)
    out = np.ascontiguousarray(out[:, : xyz.shape[1]])
    _, nearest = cKDTree(xyz).query(out, k=1, workers=query_workers(len(out), 1))
    return out, np.asarray(nearest, dtype=np.int64)


def statistical_outlier_indices(xyz: np.ndarray, nb_neighbors: int = 20,
                                std_ratio: float = 2.0) -> np.ndarray:
    """Rows kept by Open3D's statistical outlier removal.

    A point is an outlier when its mean distance to its ``nb_neighbors`` nearest
    neighbours exceeds μ + std_ratio·σ of that mean over the cloud. Practical:
    nb_neighbors 10–50, std_ratio 1–3 (smaller removes more).

    Returns (k,) int64 ascending rows of the inliers.
    """
    xyz = as_coords(xyz, min_points=0)
    if int(nb_neighbors) < 1 or not std_ratio > 0:
        raise InputError(f"need nb_neighbors ≥ 1 and std_ratio > 0 "
                         f"(got {nb_neighbors!r}, {std_ratio!r})")
    if len(xyz) == 0:
        return np.empty(0, dtype=np.int64)
    _, ind = _o3d_cloud(xyz).remove_statistical_outlier(int(nb_neighbors), float(std_ratio))
    return np.sort(np.asarray(ind, dtype=np.int64))


def radius_outlier_indices(xyz: np.ndarray, nb_points: int = 16,
                           radius: float = 0.05) -> np.ndarray:
    """Rows kept by Open3D's radius outlier removal: points with at least ``nb_points``
    other points within ``radius`` (cloud units). Returns (k,) int64 ascending rows."""
    xyz = as_coords(xyz, min_points=0)
    if int(nb_points) < 1 or not radius > 0:
        raise InputError(f"need nb_points ≥ 1 and radius > 0 (got {nb_points!r}, {radius!r})")
    if len(xyz) == 0:
        return np.empty(0, dtype=np.int64)
    _, ind = _o3d_cloud(xyz).remove_radius_outlier(int(nb_points), float(radius))
    return np.sort(np.asarray(ind, dtype=np.int64))


def crop_indices(xyz: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Rows inside the axis-aligned box lower ≤ p ≤ upper (Open3D bounding box).

    lower, upper : (d,) float64 with d the cloud's dimension (±inf allowed: unbounded).
    Returns (k,) int64 ascending rows.
    """
    xyz = as_coords(xyz, min_points=0)
    d = xyz.shape[1]
    lo = np.asarray(lower, dtype=np.float64).reshape(-1)
    hi = np.asarray(upper, dtype=np.float64).reshape(-1)
    if lo.shape != (d,) or hi.shape != (d,):
        raise InputError(f"box min and max need {d} values each for a {d}D cloud "
                         f"(got {lo.tolist()} and {hi.tolist()})")
    if np.any(lo > hi) or np.isnan(lo).any() or np.isnan(hi).any():
        raise InputError(f"box min must be ≤ max on every axis (got {lo.tolist()}, {hi.tolist()})")
    if len(xyz) == 0:
        return np.empty(0, dtype=np.int64)
    import open3d as o3d

    # Open3D needs finite bounds: replace ±inf by the cloud's extent (plus a margin).
    span = np.abs(xyz).max() + 1.0
    lo3 = np.zeros(3) - 1.0
    hi3 = np.zeros(3) + 1.0
    lo3[:d] = np.clip(lo, -span, span)
    hi3[:d] = np.clip(hi, -span, span)
    box = o3d.geometry.AxisAlignedBoundingBox(lo3, hi3)
    ind = box.get_point_indices_within_bounding_box(_o3d_cloud(xyz).points)
    return np.sort(np.asarray(ind, dtype=np.int64))
