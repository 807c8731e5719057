"""Node declaration of the Trend method (paper §3.1.3); numerics in the ``trend`` package."""

from __future__ import annotations

import time
from typing import Any

from pydantic import Field

from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.evaluate.stats import run_stats
from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.types import Metrics, Points, Skeleton, provenance

__all__ = ["TrendParams"]


class TrendParams(Params):
    radius: float | None = Field(None, gt=0, description="Neighbourhood radius r in cloud "
                                 "units; empty = automatic from the resolution and the "
                                 "cloud's thickness.")
    radius_factor: float = Field(10.0, gt=0, description="Automatic r starts at (and is "
                                 "at least) radius_factor × resolution (mean "
                                 "nearest-neighbour distance).")
    thickness_factor: float = Field(5.0, ge=0, description="Automatic r grows to "
                                    "thickness_factor × the cloud's thickness across the "
                                    "curve (noise σ); 0 = r is radius_factor × resolution.")
    step_factor: float = Field(0.4, gt=0, le=1, description="Trace step as a fraction "
                               "of r.")
    min_cluster: int = Field(5, ge=1, description="N: least projected points of a trend "
                             "cluster on the sphere (smaller clusters are outliers).")
    min_cluster_fraction: float = Field(0.05, ge=0, lt=1, description="A trend cluster "
                                        "also needs this fraction of the group's "
                                        "projected points.")
    link_factor: float = Field(3.0, gt=0, description="Sphere clustering link angle = "
                               "link_factor × resolution / r radians (clipped to "
                               "0.2–0.6).")
    max_turn: float = Field(120.0, gt=0, lt=180, description="Largest heading change per "
                            "step in degrees; sharper turns end a branch.")
    prune_factor: float = Field(1.5, ge=0, description="End spurs shorter than "
                                "prune_factor × r hanging on a junction are removed.")
    max_points: int = Field(5000, ge=100, description="The trace runs on a random "
                            "subsample of at most this many points.")
    refine_iterations: int = Field(3, ge=0, description="Passes of the refinement of "
                                   "the trace on the cloud (local regression, ends, "
                                   "junctions, corners); 0 = raw trace.")
    refine_points: int = Field(200_000, ge=100, description="The refinement uses at "
                               "most this many input points (random subsample beyond).")
    bridge: float = Field(0.0, ge=0, description="Join facing free ends across gaps up "
                          "to this long (cloud units; occlusion gaps of a scan); 0 = off. "
                          "Bridges are listed in stats (n_bridges, bridged_length).")
    seed: int = Field(0, description="Random seed of the subsamples.")


@node("method.trend", version="7",
      inputs={"points": Input(Points, "unordered 2D/3D cloud")},
      outputs={"skeleton": Output(Skeleton, "branches, junctions and ends; segments a "
                                  "bridge inferred are flagged (Skeleton.inferred)"),
               "points": Output(Points, "skeleton vertices; ordered (and closed) when the "
                                "skeleton is a single branch (or loop)"),
               "stats": Output(Metrics, "run statistics: seconds, n_in, n_out")})
def trend_node(params: TrendParams, points: Points) -> dict[str, Any]:
    """Trend method (paper §3.1.3): trace the skeleton of an unordered, possibly
    branching or closed cloud along local trend directions, found as clusters of the
    neighbourhood projected onto a sphere around its mean."""
    t0 = time.perf_counter()
    # an ordered open section's first and last points are its ends, an ordered closed
    # one is one loop (see trend_skeleton)
    res = trend_skeleton(points.xyz, **params.model_dump(), ordered=bool(points.ordered),
                         closed=bool(points.ordered and points.closed))
    meta = provenance(points.meta, "method.trend")
    skel = Skeleton(res.nodes, res.branches, res.edges, points.frame, res.inferred_segments,
                    meta)
    single = len(res.branches) == 1
    out = Points(res.vertices(), ordered=single, closed=res.is_single_loop,
                 frame=points.frame, meta=meta)
    bridges = res.info["bridges"]
    stats = run_stats(t0, len(points), len(out), n_bridges=len(bridges),
                      bridged_length=sum(bridges))
    return {"skeleton": skel, "points": out, "stats": stats}
