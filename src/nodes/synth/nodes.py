"""Synthetic test clouds around known curves (the paper's Table 2 distribution types)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from curveflow.graph.spec import Output, Params, node
from curveflow.nodes.synth.clouds import KINDS, synth_cloud
from curveflow.nodes.types import Points, Skeleton

Kind = Literal["open", "closed", "smooth_joints", "branching", "angular", "variable_density"]


class CloudParams(Params):
    kind: Kind = Field("open", description="Distribution type (paper Table 2).")
    dim: Literal[2, 3] = Field(2, description="2 (planar) or 3 (non-planar) curve.")
    n: int = Field(2000, ge=10, le=50_000_000, description="Number of points.")
    noise: float = Field(0.02, ge=0, description="Gaussian σ perpendicular to the curve, "
                         "in curve units (curves are about 1 unit in size).")
    outliers: float = Field(0.0, ge=0, le=0.5, description="Fraction of points replaced by "
                            "uniform points in the bounding box.")
    density_ratio: float | None = Field(None, ge=1, description="Max/min sampling density "
                                        "along the curve; default 10 for variable_density, "
                                        "else 1.")
    ordered: bool = Field(False, description="Sort points along the curve.")
    seed: int = Field(0, ge=0, description="Random seed: equal params give equal clouds.")
    shape_seed: int | None = Field(None, ge=0, description="Unset (auto): the type's one "
                                   "published shape. A number: a shape of the same type "
                                   "drawn with that seed (proportions, radii, angles, "
                                   "corners and orientation at random), to try a method "
                                   "on a curve it was not tuned on.")


@node("synth.cloud", version="1",
      outputs={"points": Output(Points, "noisy cloud"),
               "reference": Output(Skeleton, "the exact curve(s) it was sampled from")})
def cloud(params: CloudParams) -> dict[str, Any]:
    """A noisy cloud around a known curve of one of the paper's six distribution types:
    open, closed, smooth_joints, branching, angular, variable_density."""
    pts, ref = synth_cloud(**params.model_dump())
    return {"points": pts, "reference": ref}


class SuiteParams(Params):
    kinds: list[Kind] = Field(default_factory=lambda: list(KINDS), min_length=1,
                              description="Distribution types, in order.")
    dims: list[Literal[2, 3]] = Field(default_factory=lambda: [2, 3], min_length=1,
                                      description="Dimensions; every kind in every dim.")
    n: int = Field(2000, ge=10, le=50_000_000, description="Points per cloud.")
    noise: float = Field(0.02, ge=0, description="Gaussian σ, curve units.")
    outliers: float = Field(0.0, ge=0, le=0.5, description="Outlier fraction.")
    ordered: bool = Field(False, description="Sort points along the curve.")
    seed: int = Field(0, ge=0, description="Base seed; cloud i uses seed + i.")


@node("synth.suite", version="1",
      outputs={"points": Output(Points, "one cloud per case", many=True),
               "reference": Output(Skeleton, "the true curve of each case", many=True),
               "labels": Output(str, "case labels like 'open/2D'", many=True)})
def suite(params: SuiteParams) -> dict[str, Any]:
    """Every distribution type in every dimension, as lists (kind-major order), for the
    comparative study: a method node downstream is mapped over all cases."""
    points, refs, labels = [], [], []
    for i, (kind, dim) in enumerate((k, d) for k in params.kinds for d in params.dims):
        p, r = synth_cloud(kind, dim=dim, n=params.n, noise=params.noise,
                           outliers=params.outliers, ordered=params.ordered,
                           seed=params.seed + i)
        points.append(p)
        refs.append(r)
        labels.append(f"{kind}/{dim}D")
    return {"points": points, "reference": refs, "labels": labels}
