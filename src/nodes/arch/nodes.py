"""Node declaration of ``analyze.arch``: the arch report of each section."""

from __future__ import annotations

import json
from typing import Any, Literal

import numpy as np
from pydantic import Field

from curveflow.graph.ports import Files
from curveflow.graph.spec import Input, Output, OutputPath, Params, node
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
    path: OutputPath | None = Field(None, description="Also write the reports as JSON "
                                    "(one entry per section) here.")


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


def _report(values: list, params: ArchParams) -> Report:
    sections = section_of(values, params.seed)
    k = int(np.argmax([s.size for s in sections]))
    section = sections[k]
    up = _UP.get(params.up)
    how = f"given ({params.up})" if up is not None else None
    if params.up == "auto":
        up = frame_up(values[k].frame)
        how = "world +Z projected onto the section plane" if up is not None else None
    if isinstance(section, Chain):
        a = analyze_arch(section.pieces, section.sigma, up, None, params.z,
                         up_from=how or "given")
    else:
        a = arch_report(section.xy, section.sigma, up, how, params.z, params.seed)
    data = dict(a.data)
    if len(values) > 1:
        data["curves"] = len(values)
        data["arch_curve"] = k
    return Report(data, a.text)


def _drawn(name: str, values: list, report: Report) -> Curve | None:
    """The report's pieces (jambs and arch, in order) as one exact curve of lines and
    arcs in the section's plane (its frame, when the section has one); None when the
    report has no pieces (unknown)."""
    pieces = report.data.get("pieces") or []
    if not pieces:
        return None
    value = values[int(report.data.get("arch_curve", 0))]
    return chain_curve([piece_from_json(p) for p in pieces],
                       frame=getattr(value, "frame", None), meta={"section": name})


@node("analyze.arch", version="3",
      inputs={"curves": Input((Curve, Points), "Sections: 2D points (ordered or not) or "
                              "curves (with primitives, or free-form)", many=True),
              "layers": Input(str, "One layer path per curve: curves whose first level "
                                   "(the section) is equal form one report",
                              optional=True, many=True)},
      outputs={"reports": Output(Report, "one arch report per section", many=True),
               "report": Output(Report, "all sections: the run summary's line lists each "
                                        "section's type"),
               "files": Output(Files, "the JSON written (path), else nothing"),
               "curves": Output(Curve, "each classified section's jambs and arch as one "
                                "exact curve of lines and arcs (Curve.pieces), in the "
                                "section's frame: for export", many=True),
               "layers": Output(str, "a layer path per curve: '<section>::arch'",
                                many=True)})
def analyze_arch_node(params: ArchParams, curves: list, layers: list | None = None
                      ) -> dict[str, Any]:
    """Classify the arch of each section — semicircular, segmental, horseshoe, pointed
    (equilateral, lancet, drop), three-centred, four-centred, elliptical, ogee, or
    unknown with the reason — and report span, rise, springings, apex, every piece with
    its centre, radius and standard errors, the residual RMS and σ̂. Points (and
    samples of free-form curves) get every type's own constrained model fitted by
    orthogonal distance (outliers dropped, unordered points ordered, σ̂ measured) and
    the type of the best by BIC; curves with primitives are read as they are, by
    rules. Jambs (lines running down from a springing) are recognised and not counted
    in the arch (docs/arch.md)."""
    from curveflow.nodes.export.table import write_text

    groups: dict[str, list] = {}
    for i, v in enumerate(curves):
        groups.setdefault(_section(v, layers[i] if layers else None), []).append(v)
    reports = {name: _report(vals, params) for name, vals in groups.items()}
    head = "; ".join(f"{name}: {r['type'].replace('_', ' ')}"
                     + (f" r = {r['radii'][0]:.4g}" if len(r.data.get("radii", [])) == 1
                        else "") for name, r in reports.items())
    body = "\n".join(f"{name}: {r.text}" for name, r in reports.items())
    data = {"sections": {name: r.data for name, r in reports.items()}}
    files = ()
    if params.path:
        files = (write_text(params.path, json.dumps(data, indent=1) + "\n"),)
    drawn = {name: _drawn(name, groups[name], r) for name, r in reports.items()}
    drawn = {name: c for name, c in drawn.items() if c is not None}
    return {"reports": list(reports.values()), "report": Report(data, f"arches: {head}\n{body}"),
            "files": Files(files), "curves": list(drawn.values()),
            "layers": [f"{name}::arch" for name in drawn]}
