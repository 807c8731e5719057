"""Every shipped graph validates, and the paper's graphs run (at reduced size) and
produce their tables and figures."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from curveflow.graph import REGISTRY, Graph
from curveflow.graph.model import load_graph_document

ROOT = Path(__file__).resolve().parent.parent / "graphs"
ALL = sorted(p for p in ROOT.rglob("*.json") if "out" not in p.relative_to(ROOT).parts)


@pytest.mark.parametrize("path", ALL, ids=[str(p.relative_to(ROOT)) for p in ALL])
def test_graph_validates_and_round_trips(path) -> None:
    g = Graph.load(path)
    assert g.description, "a shipped graph explains itself"
    assert g.to_json() == load_graph_document(path)


def redirect(doc: dict, tmp_path: Path, **params: dict) -> dict:
    """Point every written file into tmp_path and apply param overrides."""
    for node_id, decl in doc["nodes"].items():
        spec = REGISTRY.get(decl["type"])
        for name in spec.path_params("write"):
            if name in decl.get("params", {}) and decl["params"][name]:
                decl["params"][name] = str(tmp_path / Path(decl["params"][name]).name)
        decl.setdefault("params", {}).update(params.get(node_id, {}))
    return doc


@pytest.mark.parametrize("name", ["normals", "crawling", "gravity", "trends"])
def test_figure7_condition_graphs_run(name, tmp_path) -> None:
    doc = redirect(load_graph_document(ROOT / "paper" / f"{name}.json"), tmp_path,
                   suite={"n": 600})
    r = Graph.from_json(doc, base_dir=ROOT / "paper").run(use_cache=False)
    rows = r["table.table"].records()
    assert len(rows) == 6 and {row["method"] for row in rows} == {name}
    assert all(row["seconds"] is not None for row in rows)
    assert (tmp_path / f"{name}.md").exists() and (tmp_path / f"{name}.csv").exists()
    assert (tmp_path / f"{name}.png").read_bytes()[:4] == b"\x89PNG"


def test_study_graph_runs_every_method_on_every_type(tmp_path) -> None:
    doc = redirect(load_graph_document(ROOT / "paper" / "study.json"), tmp_path,
                   suite={"n": 400, "kinds": ["open", "branching"]},
                   figure={"columns": 4, "panel": 120})
    r = Graph.from_json(doc, base_dir=ROOT / "paper").run(use_cache=False)
    with open(tmp_path / "study.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    methods = {row["method"] for row in rows}
    assert len(rows) == 4 * len(methods) and len(methods) == 8
    assert {row["case"] for row in rows} == {"open/2D", "open/3D", "branching/2D",
                                             "branching/3D"}
    for row in rows:
        float(row["d_percent"]), float(row["coverage_percent"]), float(row["hausdorff"])
        assert float(row["seconds"]) >= 0
    assert r.records["figure"].status == "executed"
    assert "| case | method |" in (tmp_path / "study.md").read_text()


def test_recommended_chain_graph_runs(tmp_path) -> None:
    doc = redirect(load_graph_document(ROOT / "paper" / "trend_gravity_bspline.json"),
                   tmp_path, cloud={"n": 1500})
    r = Graph.from_json(doc, base_dir=ROOT / "paper").run(use_cache=False)
    assert len(r["spline.curves"]) >= 3
    saved = json.loads((tmp_path / "chain.json").read_text())
    assert saved


def test_hbim_vault_graph_exports_cad_bim_and_picture(tmp_path) -> None:
    import ifcopenshell
    import rhino3dm

    doc = redirect(load_graph_document(ROOT / "hbim" / "vault_synthetic.json"), tmp_path,
                   scan={"n": 300_000}, sections={"origin": [0.5, 0, 0], "spacing": 5.5,
                                                  "count": 3, "thickness": 0.2})
    r = Graph.from_json(doc, base_dir=ROOT / "hbim").run(use_cache=False)
    from dxf_readback import read_dxf

    layers = r["curves.layers"]
    assert len(layers) == len(r["curves.curves"]) >= 3
    sections = {lay.split("::")[0] for lay in layers}
    assert {s.split("_at_")[0] for s in sections} == {"section_000", "section_001",
                                                      "section_002"}
    dxf = read_dxf(tmp_path / "vault_sections.dxf")
    splines = dxf.modelspace().query("SPLINE")
    assert len(splines) >= len(layers)  # inferred stretches are pieces of their own
    assert {e.dxf.layer.removesuffix("_inferred") for e in splines} == sections
    # the section at x = 0.5 m maps back into the scan's 3D frame
    xs = [p[0] for e in splines if e.dxf.layer.startswith("section_000")
          for p in e.control_points]
    assert abs(np.mean(xs) - 0.5) < 0.1
    # each section's arch report drawn exactly: its jambs as LINEs, its barrel as an ARC
    # of radius 2 m (a rib's intrados: 1.85 m), in the section's 3D plane
    arch_layers = r["arches.layers"]
    assert {lay.split("::")[0] for lay in arch_layers} == sections
    arcs = dxf.modelspace().query("ARC")
    assert {e.dxf.layer for e in arcs} == sections
    assert all(e.dxf.radius == pytest.approx(2.0, rel=0.01)
               or e.dxf.radius == pytest.approx(1.85, rel=0.01) for e in arcs)
    assert len(dxf.modelspace().query("LINE")) == 2 * len(arcs)
    ifc = ifcopenshell.open(str(tmp_path / "vault_sections.ifc"))
    assert len(ifc.by_type("IfcAnnotation")) == len(splines) + len(arch_layers)
    assert len(ifc.by_type("IfcBSplineCurveWithKnots")) == len(splines)
    assert len(ifc.by_type("IfcCircle")) == len(arcs)
    model = rhino3dm.File3dm.Read(str(tmp_path / "vault_sections.3dm"))
    assert len(model.Objects) == len(splines) + len(arch_layers)
    assert (tmp_path / "vault_sections.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "vault_scan.ply").exists()
    # the occlusion gaps the bridges closed are inferred pieces in every drawing, and
    # their length is what Trend bridged
    bridged = sum(m["bridged_length"] for m in r["trend.stats"])
    assert bridged > 0
    inferred = [e for e in splines if e.dxf.layer.endswith("_inferred")]
    assert inferred
    import ifcopenshell.util.element as ue

    flagged = [a for a in ifc.by_type("IfcAnnotation")
               if ue.get_pset(a, "CF_Provenance").get("Inferred")]
    assert len(flagged) == len(inferred)
    assert len([o for o in model.Objects
                if o.Attributes.GetUserString("inferred") == "true"]) == len(inferred)
    assert 'stroke-dasharray' in (tmp_path / "vault_sections.svg").read_text()
    assert r["lengths.report"]["inferred_length"] == pytest.approx(bridged, rel=0.05)
    assert "inferred" in (tmp_path / "vault_lengths.md").read_text()
    # an arch report per section: the barrel is semicircular, of radius half the 4 m span;
    # a section through a transverse rib (0.4 m wide, 0.15 m deep) measures the rib's
    # intrados, of radius 1.85 m
    arches = json.loads((tmp_path / "vault_arches.json").read_text())["sections"]
    assert set(arches) == sections
    assert r.records["arches"].tasks == len(sections)  # one task per section
    ribs = np.asarray(r["scan.rib_x"], dtype=float)
    for name, rep in arches.items():
        x = float(name.split("_at_")[1].removesuffix("m"))
        radius = 2.0 - 0.15 * bool(np.any(np.abs(ribs - x) < 0.2))
        assert rep["type"] == "semicircular", (name, rep["explanation"])
        assert rep["radii"] == [pytest.approx(radius, rel=0.01)], name


@pytest.mark.parametrize("ext", ["laz", "e57"])
def test_hbim_from_file_graph_runs_on_a_user_file(tmp_path, ext) -> None:
    from curveflow.nodes.io.points_io import write_points
    from curveflow.nodes.synth.scan import vault_scan
    from curveflow.nodes.types import Points

    write_points(Points(vault_scan(n=200_000).xyz), str(tmp_path / f"scan.{ext}"))
    doc = redirect(load_graph_document(ROOT / "hbim" / "vault_from_file.json"), tmp_path,
                   load={"path": str(tmp_path / f"scan.{ext}")},
                   sections={"origin": [6.0, 0, 0], "count": 1, "thickness": 0.2})
    r = Graph.from_json(doc, base_dir=ROOT / "hbim").run(use_cache=False)
    assert len(r["curves.curves"]) >= 1
    from dxf_readback import read_dxf

    assert read_dxf(tmp_path / "vault_sections.dxf").modelspace().query("SPLINE")
