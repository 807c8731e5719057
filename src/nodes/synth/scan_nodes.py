"""Node over :mod:`curveflow.nodes.synth.scan`: a synthetic vaulted-corridor scan."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from curveflow.graph.spec import Output, Params, node
from curveflow.nodes.synth import scan
from curveflow.nodes.types import Points


class ScanParams(Params):
    n: int = Field(1_000_000, ge=1, le=50_000_000, description="Number of scan points.")
    length: float = Field(20.0, gt=0, description="Corridor length along x (m).")
    width: float = Field(4.0, gt=0, description="Clear span between the walls (m).")
    height: float = Field(3.0, gt=0, description="Springing height of the vault (m).")
    vault: Literal["semicircular", "pointed"] = Field("semicircular",
                                                      description="Vault profile.")
    pointed_ratio: float = Field(1.0, ge=0.5, description=(
        "Pointed vault: arc radius / span (1 = equilateral arch)."))
    rib_spacing: float = Field(4.0, gt=0, description="Distance between transverse arches (m).")
    rib_width: float = Field(0.4, gt=0, description="Width of a transverse arch along x (m).")
    rib_depth: float = Field(0.15, gt=0, description="Depth of a rib below the vault (m).")
    sigma: float = Field(0.003, ge=0, description="Range-noise standard deviation (m).")
    scanners: list[tuple[float, float, float]] | None = Field(None, description=(
        "Scanner positions [[x, y, z], ...]; default two tripods at x = L/4, 3L/4, z = 1.5."))
    falloff: float = Field(4.0, gt=0, description=(
        "Range (m) up to which density is constant; it falls as 1/d² beyond."))
    gaps: int = Field(20, ge=0, description="Number of occlusion holes.")
    gap_radius: float = Field(0.3, gt=0, description="Mean radius of an occlusion hole (m).")
    seed: int = Field(0, description="Random seed.")


@node("synth.scan", version="1",
      outputs={"points": Output(Points, "3D scan with an 'intensity' attribute"),
               "reference": Output(Points, "exact intrados of each transverse arch: ordered "
                                           "2D polyline (y, z) with its plane frame",
                                   many=True),
               "rib_x": Output(float, "x of each transverse arch's centre plane", many=True)})
def synth_scan(params: ScanParams) -> dict[str, Any]:
    """A synthetic laser scan of a barrel-vaulted corridor with transverse arches.

    Walls, floor, a semicircular or pointed barrel vault and ribs with pilasters,
    sampled with range noise σ, density fall-off from the scanner positions and random
    occlusion holes. ``reference`` holds the exact rib intrados in the frame that
    ``preprocess.section`` (normal [1, 0, 0], origin [rib_x, 0, 0]) produces, so a
    section at a rib can be compared with it directly.
    """
    s = scan.vault_scan(
        n=params.n, length=params.length, width=params.width, height=params.height,
        vault=params.vault, pointed_ratio=params.pointed_ratio,
        rib_spacing=params.rib_spacing, rib_width=params.rib_width,
        rib_depth=params.rib_depth, sigma=params.sigma, scanners=params.scanners,
        falloff=params.falloff, gaps=params.gaps, gap_radius=params.gap_radius,
        seed=params.seed)
    reference = [Points(a, ordered=True, frame=f) for a, f in zip(s.arches, s.frames)]
    return {"points": Points(s.xyz, attributes={"intensity": s.intensity}),
            "reference": reference, "rib_x": [float(x) for x in s.rib_x]}
