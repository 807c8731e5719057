"""Nodes over :mod:`curveflow.nodes.preprocess.scan`: sections, Open3D clean-up, split,
and the way back from 2D plane coordinates to the 3D scan."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from curveflow.graph.errors import InputError
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.preprocess import scan
from curveflow.nodes.types import Curve, Points, provenance

Vec3 = tuple[float, float, float]


class SectionParams(Params):
    origin: Vec3 = Field((0.0, 0.0, 0.0), description="A point of the first plane [x, y, z].")
    normal: Vec3 = Field((1.0, 0.0, 0.0),
                         description="Plane normal [x, y, z]; the family steps along it.")
    thickness: float = Field(0.02, gt=0, description=(
        "Slab width (cloud units, m): points within ±thickness/2 of a plane belong to its "
        "section. Practical: 2–5 × the point spacing."))
    spacing: float = Field(1.0, gt=0, description="Distance between consecutive planes.")
    count: int = Field(1, ge=1, le=100_000, description="Number of planes (1: one section).")
    empty: Literal["error", "skip"] = Field(
        "error", description="An empty slab raises ('error') or is left out ('skip').")


@node("preprocess.section", version="4",
      inputs={"points": Input(Points, "3D scan")},
      outputs={"sections": Output(Points, "2D points of each slab, with their plane frame",
                                  many=True),
               "offsets": Output(float, "signed offset of each plane from origin along the "
                                        "normal", many=True),
               "labels": Output(str, "a name per section, e.g. 'section_003_at_1.50m' (the "
                                "plane's signed distance from the world origin along the "
                                "normal); layer names for the exports", many=True)})
def section(params: SectionParams, points: Points) -> dict[str, Any]:
    """Cut a 3D scan with one plane or a family of parallel planes.

    Plane k passes through origin + k·spacing·n̂; its slab (|distance| ≤ thickness/2)
    is projected onto the plane and returned in 2D plane coordinates with the Frame
    that maps it back to 3D. 2D axes: v = world Z projected onto the plane (up stays
    up; for a vertical plane v = ẑ) and u = v × n̂; for a horizontal plane u = x̂
    projected, v = n̂ × u. Point attributes follow their points.
    """
    if points.dim != 3:
        raise InputError(f"preprocess.section needs a 3D cloud (got {points.summary()})")
    normal = np.asarray(params.normal, dtype=np.float64)
    base = float(np.dot(params.origin, normal) / np.linalg.norm(normal))  # plane 0 position
    slabs = scan.section_slabs(points.xyz, params.origin, params.normal, params.thickness,
                               params.spacing, params.count, params.empty)
    labels = [f"section_{round(s.offset / params.spacing):03d}_at_{base + s.offset:.2f}m"
              for s in slabs]
    sections = [
        Points(s.xy, attributes={k: v[s.index] for k, v in points.attributes.items()},
               frame=s.frame, meta=provenance(points.meta, section=label))
        for s, label in zip(slabs, labels)
    ]
    return {"sections": sections, "offsets": [s.offset for s in slabs], "labels": labels}


class DownsampleParams(Params):
    voxel: float = Field(0.01, gt=0, description="Voxel edge length (cloud units, m).")


@node("preprocess.downsample", version="2",
      inputs={"points": Input(Points)}, outputs={"points": Output(Points)})
def downsample(params: DownsampleParams, points: Points) -> dict[str, Any]:
    """Voxel-grid down-sampling (Open3D): one centroid per occupied voxel.

    Attributes are taken from the input point nearest to each centroid; the frame is
    kept; the result is unordered.
    """
    xyz, nearest = scan.voxel_downsample(points.xyz, params.voxel)
    attrs = {k: v[nearest] for k, v in points.attributes.items()}
    return {"points": Points(xyz, attributes=attrs, frame=points.frame, meta=points.meta)}


class DenoiseParams(Params):
    method: Literal["statistical", "radius"] = Field(
        "statistical", description="Open3D statistical or radius outlier removal.")
    nb_neighbors: int = Field(20, ge=1, description="statistical: neighbours averaged.")
    std_ratio: float = Field(2.0, gt=0, description=(
        "statistical: drop points whose mean neighbour distance exceeds mean + "
        "std_ratio·std (smaller removes more)."))
    nb_points: int = Field(16, ge=1, description="radius: neighbours required within radius.")
    radius: float = Field(0.05, gt=0, description="radius: search radius (cloud units, m).")


@node("preprocess.denoise", version="1",
      inputs={"points": Input(Points)}, outputs={"points": Output(Points)})
def denoise(params: DenoiseParams, points: Points) -> dict[str, Any]:
    """Remove outliers with Open3D (statistical or radius method); kept points keep
    their coordinates, order, attributes and frame."""
    if params.method == "statistical":
        rows = scan.statistical_outlier_indices(points.xyz, params.nb_neighbors,
                                                params.std_ratio)
    else:
        rows = scan.radius_outlier_indices(points.xyz, params.nb_points, params.radius)
    return {"points": points.take(rows)}


class CropParams(Params):
    min: list[float] = Field(description="Box minimum, one value per axis (2 or 3).")
    max: list[float] = Field(description="Box maximum, one value per axis (2 or 3).")


@node("preprocess.crop", version="1",
      inputs={"points": Input(Points)}, outputs={"points": Output(Points)})
def crop(params: CropParams, points: Points) -> dict[str, Any]:
    """Keep the points inside an axis-aligned box (bounds inclusive, Open3D)."""
    rows = scan.crop_indices(points.xyz, params.min, params.max)
    return {"points": points.take(rows)}


class SplitParams(Params):
    radius: float | None = Field(None, gt=0, description=(
        "Link distance of the radius graph; default factor × mean nearest-neighbour "
        "distance. Must be smaller than the gap between parts."))
    factor: float = Field(10.0, gt=0, description=(
        "Multiplier of the resolution (mean nearest-neighbour distance) for the radius; "
        "random sampling leaves gaps of ~ln(n) × spacing, so keep it ≥ 8 for such data."))
    min_points: int = Field(10, ge=1, description="Smaller components are dropped.")


@node("preprocess.split", version="1",
      inputs={"points": Input(Points, "a 2D or 3D section")},
      outputs={"parts": Output(Points, "connected components, largest first", many=True)})
def split(params: SplitParams, points: Points) -> dict[str, Any]:
    """Separate a section into its connected components (loops, profiles).

    Each part keeps the input's row order, attributes and frame, and is marked
    unordered (a part of an ordered sequence need not be one polyline).
    """
    rows = scan.split_components(points.xyz, params.radius, params.factor, params.min_points)
    return {"parts": [points.take(r, ordered=False, closed=False) for r in rows]}


def _world(value: Curve | Points, node_name: str) -> Curve | Points:
    if value.dim == 2 and value.frame is None:
        raise InputError(f"{node_name}: the 2D input has no frame, so its plane in 3D is "
                         "unknown; cut it with preprocess.section (which attaches one)")
    return value.to_3d()


@node("curve.to_3d", version="2",
      inputs={"curve": Input(Curve, "a 2D curve with a section frame (or already 3D)")},
      outputs={"curve": Output(Curve, "the curve in world coordinates")})
def curve_to_3d(params: Params, curve: Curve) -> dict[str, Any]:
    """Map a 2D section curve back into the 3D scan through its plane frame:
    P_j ↦ origin + x_j·u + y_j·v for every control point (exact: the map is affine, so
    the B-spline's shape is preserved). 3D curves pass unchanged."""
    return {"curve": _world(curve, "curve.to_3d")}


@node("points.to_3d", version="1",
      inputs={"points": Input(Points, "2D points with a section frame (or already 3D)")},
      outputs={"points": Output(Points, "the points in world coordinates")})
def points_to_3d(params: Params, points: Points) -> dict[str, Any]:
    """Map 2D section points back into the 3D scan through their plane frame
    (x, y) ↦ origin + x·u + y·v. 3D points pass unchanged."""
    return {"points": _world(points, "points.to_3d")}
