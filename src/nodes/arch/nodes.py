"""Node declaration of ``analyze.arch``: the arch report of each section."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.arch.classify import analyze_arch
from curveflow.nodes.arch.measure import Chain, section_of
from curveflow.nodes.arch.report import arch_report
from curveflow.nodes.primitives.nurbs import chain_curve
from curveflow.nodes.primitives.pieces import piece_from_json
from curveflow.nodes.types import Curve, Frame, Points, Report

_UP = {"+y": (0.0, 1.0), "-y": (0.0, -1.0), "+x": (1.0, 0.0), "-x": (-1.0, 0.0)}


class ArchParams(Params):
    up: Literal["auto", "+y", "-y", "+x", "-x", "curvature"] = Field(
        "auto", description="Which way is up in the section plane. 'auto': world +Z "
        "projected onto the section's frame when the plane is within 60° of vertical "
        "(preprocess.section's frames: +y), else from the section itself (points: "
        "perpendicular to the chord between its ends, the tilt then fitted; a chain of "
        "pieces: from its curvature, as it bulges away from its centres); 'curvature': "
        "always the latter.")
    z: float = Field(3.0, gt=0, le=10, description="Significance of every test, in "
                     "standard errors (3: a difference beyond 3 se is real): the rules "
                     "on a chain of pieces, and equilateral against lancet/drop on points "
                     "(the type itself is chosen by BIC).")
    seed: int = Field(0, description="Seed of the outlier analysis and of the subsample "
                      "the models' starts are tried on.")


def frame_up(frame: Frame | None) -> np.ndarray | None:
    """World +Z in a section's plane coordinates, when the plane is within 60° of
    vertical (|projection| ≥ 0.5); None otherwise."""
    if frame is None:
        return None
    d = np.array([frame.u[2], frame.v[2]])
    n = float(np.linalg.norm(d))
    return d / n if n >= 0.5 else None


def _section(value: Any, layer: str | None) -> str:
    if layer:
        return str(layer).split("::")[0]
    return str(getattr(value, "meta", {}).get("section", "arch"))


def _report(value: Curve | Points, params: ArchParams) -> Report:
    section = section_of([value], params.seed)[0]
    up = _UP.get(params.up)
    how = f"given ({params.up})" if up is not None else None
    if params.up == "auto":
        up = frame_up(value.frame)
        how = "world +Z projected onto the section plane" if up is not None else None
    if isinstance(section, Chain):
        a = analyze_arch(section.pieces, section.sigma, up, None, params.z,
                         up_from=how or "given")
    else:
        a = arch_report(section.xy, section.sigma, up, how, params.z, params.seed)
    return Report(dict(a.data), a.text)


def _drawn(name: str, value: Curve | Points, report: Report) -> Curve | None:
    """The report's pieces (jambs and arch, in order) as one exact curve of lines and
    arcs in the section's plane (its frame, when the section has one); None when the
    report has no pieces (unknown)."""
    pieces = [p for p in report.data.get("pieces") or [] if p.get("role") != "floor"]
    if not pieces:
        return None
    return chain_curve([piece_from_json(p) for p in pieces],
                       frame=getattr(value, "frame", None), meta={"section": name})


@node("analyze.arch", version="4",
      inputs={"section": Input((Curve, Points), "One section: 2D points (ordered or not) "
                               "or a curve (with primitives, or free-form). A list of "
                               "sections maps: one task and one report each."),
              "layer": Input(str, "The section's layer path: its first level names the "
                                  "section", optional=True)},
      outputs={"report": Output(Report, "the section's arch report"),
               "curves": Output(Curve, "the classified section's jambs and arch as one "
                                "exact curve of lines and arcs (Curve.pieces), in the "
                                "section's frame, for export; none when the type is "
                                "unknown", many=True),
               "layers": Output(str, "the curve's layer path: '<section>::arch'",
                                many=True)})
def analyze_arch_node(params: ArchParams, section: Curve | Points,
                      layer: str | None = None) -> dict[str, Any]:
    """Classify the arch of a section — semicircular, segmental, horseshoe, pointed
    (equilateral, lancet, drop), three-centred, four-centred, elliptical, ogee, or
    unknown with the reason — and report span, rise, springings, apex, every piece with
    its centre, radius and standard errors, the residual RMS and σ̂. Points (and
    samples of free-form curves) get every type's own constrained model fitted by
    orthogonal distance (outliers dropped, unordered points ordered, σ̂ measured) and
    the type of the best by BIC; curves with primitives are read as they are, by
    rules. Jambs (lines running down from a springing) are recognised and not counted
    in the arch (docs/arch.md). One section per task, so that the sections of a scan
    run in parallel and are cached one by one; ``export.reports`` writes them all to
    one JSON file."""
    name = _section(section, layer)
    report = _report(section, params)
    drawn = _drawn(name, section, report)
    return {"report": report, "curves": [drawn] if drawn else [],
            "layers": [f"{name}::arch"] if drawn else []}
