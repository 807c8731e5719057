"""Open the HBIM demo's drawings in independent readers and report what each saw.

    python benchmarks/interop.py [--scan-points N] [--sections N] [--png DIR]
                                 [--case all|demos|primitives] [FILE ...]

Without files, runs both HBIM demos (through the engine and its cache;
``--scan-points`` / ``--sections`` make a smaller run for a quick check) into a
temporary folder — graphs/hbim/vault_synthetic.json, then vault_from_file.json on the
scan the first saved — and checks every drawing and point cloud they write:

- DXF: ezdxf and dxfgrabber (entities per type), CloudCompare (``CloudCompare -SILENT
  -O FILE``: the polylines it loaded, from its log), LibreCAD (``librecad dxf2pdf
  FILE`` headless under ``xvfb-run``, the PDF rendered with ``pdftoppm``: the share of
  the page the drawing covers). A tool that is not installed is reported as such.
- IFC: ``ifcopenshell.validate`` and the annotations IfcOpenShell's geometry iterator
  draws.
- 3DM: rhino3dm (layers, objects, named objects).
- SVG: the dashed ``…_inferred`` groups (ElementTree) and a headless Chromium
  screenshot.
- Point clouds (the PLY scan demo (a) saves; any PLY/LAS/LAZ/E57/text file given):
  the point count by the format's own library, and the points CloudCompare loaded.

Then (``--case primitives`` alone) the primitives case (:func:`write_primitives`): arch
sections made of exact lines, arcs and ellipses, written as DXF LINE/ARC/CIRCLE/ELLIPSE,
IFC composite curves of trimmed conics, 3DM arc/line curves and SVG arc commands, in
3D section planes and in plan. CloudCompare loads DXF polylines, LINEs and ARCs (each
as a polyline; CIRCLE, ELLIPSE and SPLINE it does not read), which the check expects.

In each run's folder, every reader must see the same number of inferred pieces (the
stretches Trend's bridges inferred across occlusion gaps), each on a dashed
``…_inferred`` layer.

Prints one Markdown table (docs/interop.md records a run). Exit 1 when a reader that is
installed fails to load what the file holds.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _headless(cmd: list[str]) -> tuple[list[str], dict]:
    """Run a Qt tool without a display: under xvfb-run when present, else Qt's
    offscreen platform."""
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    if shutil.which("xvfb-run"):
        env.pop("QT_QPA_PLATFORM")
        return ["xvfb-run", "-a", *cmd], env
    return cmd, env


def _demo(name: str, out: Path, params: dict[str, dict]) -> None:
    """Run graphs/hbim/NAME.json with every file it writes moved into ``out`` and
    ``params`` (node → params) set."""
    from curveflow.graph import REGISTRY, Graph
    from curveflow.graph.model import load_graph_document

    path = ROOT / "graphs" / "hbim" / f"{name}.json"
    doc = load_graph_document(path)
    for decl in doc["nodes"].values():
        spec = REGISTRY.get(decl["type"])
        for key in spec.path_params("write"):
            if decl.get("params", {}).get(key):
                decl["params"][key] = str(out / Path(decl["params"][key]).name)
    for node, values in params.items():
        doc["nodes"][node].setdefault("params", {}).update(values)
    Graph.from_json(doc, base_dir=path.parent).run()


def run_demo(scan_points: int | None, sections: int | None, out: Path) -> list[Path]:
    """Both HBIM demos: (a) vault_synthetic into ``out`` (the drawings and the scan it
    saves, vault_scan.ply), then (b) vault_from_file on that scan into
    ``out/from_file``; the files to check."""
    cut = {"count": sections} if sections else {}
    _demo("vault_synthetic", out, {"scan": {"n": scan_points} if scan_points else {},
                                   "sections": cut})
    scan = out / "vault_scan.ply"
    _demo("vault_from_file", out / "from_file", {"load": {"path": str(scan)},
                                                 "sections": cut})
    drawings = [f"vault_sections.{ext}" for ext in ("dxf", "ifc", "3dm", "svg")]
    return [*(out / f for f in drawings), scan, *(out / "from_file" / f for f in drawings)]


def _shifted(piece, dx: float):
    """A primitive moved by dx along x (plane coordinates)."""
    from dataclasses import replace

    move = np.array([dx, 0.0])
    if piece.kind == "line":
        return replace(piece, start=piece.start + move, end=piece.end + move)
    return replace(piece, centre=piece.centre + move)


def write_primitives(out: Path) -> list[Path]:
    """The primitives case: five sections made of exact lines, arcs and elliptical arcs
    (curveflow.nodes.arch's semicircular, pointed, three-centred and elliptical arches
    with their jambs, and a full-circle column section), the pointed arch with an
    inferred stretch across its crown, written through the export nodes into
    ``out/primitives``:

    - ``arches.dxf`` (``both``), ``.ifc``, ``.3dm``: each section in its own vertical
      plane at 30° to the x axis, 6 apart, in world coordinates (so the DXF arcs need
      their OCS; LibreCAD, which is 2D, draws them in plan);
    - ``arches_plan.dxf`` and ``.svg``: the same sections side by side in one plane
      (2D), which LibreCAD and Chromium draw as arcs.
    """
    from curveflow.nodes.arch.shapes import arch_pieces, with_jambs
    from curveflow.nodes.export import nodes as ex
    from curveflow.nodes.primitives.nurbs import chain_curve
    from curveflow.nodes.primitives.pieces import Arc
    from curveflow.nodes.types import Curve, Frame

    out = out / "primitives"
    out.mkdir(parents=True, exist_ok=True)
    u = np.array([np.cos(np.pi / 6), np.sin(np.pi / 6), 0.0])
    chains = {"semicircular": with_jambs(arch_pieces("semicircular", 4.0), 1.5),
              "pointed": with_jambs(arch_pieces("pointed_equilateral", 4.0), 1.5),
              "three_centred": with_jambs(arch_pieces("three_centred", 4.0), 1.5),
              "elliptical": with_jambs(arch_pieces("elliptical", 4.0), 1.5),
              "column": [Arc([0.0, 1.0], 0.6, 0.0, 2 * np.pi)]}

    def curve(pieces, name, frame):
        c = chain_curve(pieces, closed=name == "column", frame=frame)
        if name != "pointed":
            return c
        a, b = c.domain
        return Curve(c.knots, c.control, 2, False, frame, weights=c.weights,
                     pieces=c.pieces, inferred=np.array([[a + 0.45 * (b - a),
                                                          a + 0.55 * (b - a)]]))

    layers = [f"section_{i:03d}_{name}" for i, name in enumerate(chains)]
    world = [curve(pieces, name, Frame(6.0 * i * np.array([-u[1], u[0], 0.0]), u,
                                       np.array([0.0, 0.0, 1.0])))
             for i, (name, pieces) in enumerate(chains.items())]
    plan = [curve([_shifted(p, 6.0 * i) for p in pieces], name, None)
            for i, (name, pieces) in enumerate(chains.items())]
    files = []
    for spec, name, curves in ((ex.export_dxf, "arches.dxf", world),
                               (ex.export_ifc, "arches.ifc", world),
                               (ex.export_3dm, "arches.3dm", world),
                               (ex.export_dxf, "arches_plan.dxf", plan),
                               (ex.export_svg, "arches_plan.svg", plan)):
        spec.run(spec.params(path=str(out / name)), curves=curves, layers=layers)
        files.append(out / name)
    return files


def _inferred_layer(name: str) -> bool:
    return name.endswith("_inferred")


def dxf_python(path: Path) -> dict:
    import dxfgrabber
    import ezdxf

    doc = ezdxf.readfile(str(path))
    msp = doc.modelspace()
    ez = Counter(e.dxftype() for e in msp)
    grab = Counter(e.dxftype for e in dxfgrabber.readfile(str(path)).entities)
    polylines = [e for e in msp if e.dxftype() in ("LWPOLYLINE", "POLYLINE")]
    vertices = sum(len(e) if e.dxftype() == "LWPOLYLINE" else len(e.vertices)
                   for e in polylines)
    layers = [ly.dxf.name for ly in doc.layers]
    dashed = {ly.dxf.name: ly.dxf.linetype for ly in doc.layers if _inferred_layer(ly.dxf.name)}
    grabbed = dxfgrabber.readfile(str(path))
    return {"ezdxf": dict(ez), "dxfgrabber": dict(grab), "polylines": len(polylines),
            "vertices": vertices, "layers": len(layers),
            "inferred_layers": len(dashed),
            "inferred_linetypes": sorted(set(dashed.values())),
            "inferred_splines": len(msp.query("SPLINE").filter(
                lambda e: _inferred_layer(e.dxf.layer))),
            "inferred_splines_dxfgrabber": sum(e.dxftype == "SPLINE" and
                                               _inferred_layer(e.layer)
                                               for e in grabbed.entities),
            "inferred_primitives": len(msp.query("LINE ARC CIRCLE ELLIPSE").filter(
                lambda e: _inferred_layer(e.dxf.layer))),
            "inferred_copies": sum(e.dxf.layer.endswith("_inferred_polyline")
                                   for e in polylines),
            "extmin": list(doc.header["$EXTMIN"]), "extmax": list(doc.header["$EXTMAX"])}


CLOUDS = (".ply", ".las", ".laz", ".xyz", ".pts", ".pcd", ".e57")


def cloud_check(path: Path, work: Path) -> dict:
    """A point cloud we wrote: its point count by the format's own library (plyfile,
    laspy, pye57; curveflow's reader for the text formats), and what CloudCompare
    loaded (Debian's CloudCompare 2.11 reads PLY, text, PCD and E57, not LAS/LAZ)."""
    ext = path.suffix.lower()
    if ext == ".ply":
        import plyfile

        reader, n = "plyfile", len(plyfile.PlyData.read(str(path))["vertex"])
    elif ext in (".las", ".laz"):
        import laspy

        reader, n = "laspy", int(laspy.read(str(path)).header.point_count)
    elif ext == ".e57":
        import pye57

        e57 = pye57.E57(str(path))
        reader, n = "pye57", sum(e57.get_header(i).point_count for i in range(e57.scan_count))
    else:
        from curveflow.nodes.io.points_io import read_points

        reader, n = "curveflow", len(read_points(str(path)))
    return {reader: {"points": n}, "cloudcompare": cloudcompare(path, work)}


def cloudcompare(path: Path, work: Path) -> dict:
    exe = shutil.which("CloudCompare") or shutil.which("cloudcompare")
    if not exe:
        return {"installed": False}
    log = work / "cc.log"
    cmd, env = _headless([exe, "-SILENT", "-LOG_FILE", str(log), "-O", str(path)])
    r = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)
    text = log.read_text(errors="replace") if log.exists() else r.stdout + r.stderr
    clouds = [int(n) for n in re.findall(r"Found one cloud with (\d+) points", text)]
    return {"installed": True, "returncode": r.returncode,
            "loaded": "loaded successfully" in text, "polylines": len(clouds),
            "vertices": sum(clouds),
            "unsupported": sorted(set(re.findall(r"\[DxfImporter\] (\w[\w ]*) not supported",
                                                 text)))}


def librecad(path: Path, work: Path, png_dir: Path | None) -> dict:
    exe = shutil.which("librecad")
    if not exe or not shutil.which("pdftoppm"):
        return {"installed": False}
    local = work / path.name
    shutil.copy(path, local)
    cmd, env = _headless([exe, "dxf2pdf", str(local)])
    r = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)
    pdf = local.with_suffix(".pdf")
    if not pdf.exists():
        return {"installed": True, "returncode": r.returncode, "pdf": False}
    subprocess.run(["pdftoppm", "-png", "-singlefile", "-scale-to", "1600", str(pdf),
                    str(work / "page")], check=True, capture_output=True, timeout=300)
    from matplotlib.image import imread

    img = imread(str(work / "page.png"))
    ink = img[..., :3].mean(axis=2) < 0.6
    ys, xs = np.nonzero(ink)
    h, w = ink.shape
    cover = [float(np.ptp(xs) + 1) / w, float(np.ptp(ys) + 1) / h] if len(xs) else [0.0, 0.0]
    if png_dir is not None:
        png_dir.mkdir(parents=True, exist_ok=True)
        shutil.copy(work / "page.png", png_dir / f"{path.stem}_librecad.png")
    return {"installed": True, "returncode": r.returncode, "pdf": True,
            "ink_pixels": int(ink.sum()), "covers_width": round(cover[0], 3),
            "covers_height": round(cover[1], 3)}


def ifc_check(path: Path) -> dict:
    import ifcopenshell
    import ifcopenshell.geom
    import ifcopenshell.util.element
    import ifcopenshell.validate

    f = ifcopenshell.open(str(path))
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(f, logger, express_rules=True)
    st = ifcopenshell.geom.settings()
    st.set("dimensionality", ifcopenshell.ifcopenshell_wrapper.CURVES)
    it = ifcopenshell.geom.iterator(st, f, 1)
    shown = 0
    if it.initialize():
        while True:
            shown += 1
            if not it.next():
                break
    return {"valid": not logger.statements, "problems": len(logger.statements),
            "annotations": len(f.by_type("IfcAnnotation")), "drawn": shown,
            "layers": len(f.by_type("IfcPresentationLayerAssignment")),
            "psets": len(f.by_type("IfcPropertySet")),
            "inferred": sum(bool(ifcopenshell.util.element.get_pset(a, "CF_Provenance",
                                                                    "Inferred"))
                            for a in f.by_type("IfcAnnotation")),
            "inferred_layers": sum(_inferred_layer(la.Name) for la in
                                   f.by_type("IfcPresentationLayerAssignment")),
            "map_conversion": len(f.by_type("IfcMapConversion"))}


def rhino_check(path: Path) -> dict:
    import rhino3dm

    m = rhino3dm.File3dm.Read(str(path))
    layers = [m.Layers[i] for i in range(len(m.Layers))]
    objs = list(m.Objects)
    dashed = [ly for ly in layers if _inferred_layer(ly.Name)]
    # rhino3dm 8 crashes when a linetype of a read model is inspected: the index of the
    # inferred layers' linetype, and its name found in the file's bytes, say it
    indices = sorted({ly.LinetypeIndex for ly in dashed})
    return {"layers": len(layers), "sublayers": sum("::" in ly.FullPath for ly in layers),
            "objects": len(objs), "named": sum(bool(o.Attributes.Name) for o in objs),
            "with_user_strings": sum(o.Attributes.UserStringCount > 0 for o in objs),
            "inferred": sum(o.Attributes.GetUserString("inferred") == "true" for o in objs),
            "inferred_layers": len(dashed),
            "inferred_linetype_index": indices, "linetypes": len(m.Linetypes),
            "dashed_in_file": "Dashed".encode("utf-16-le") in path.read_bytes()}


def svg_check(path: Path, work: Path, png_dir: Path | None) -> dict:
    """The SVG's dashed ``…_inferred`` groups and their paths (ElementTree), and what
    headless Chromium draws of it (a screenshot: the share of the page with ink)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    groups = [g for g in root.iter("{http://www.w3.org/2000/svg}g")
              if _inferred_layer(g.get("id", ""))]
    out = {"inferred_groups": len(groups),
           "dashed": sum(bool(g.get("stroke-dasharray")) for g in groups),
           "inferred_paths": sum(1 for g in groups
                                 for _ in g.iter("{http://www.w3.org/2000/svg}path"))}
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if not exe:
        return {**out, "chromium": False}
    shot = work / "svg.png"
    subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={work / 'chrome'}", "--window-size=1000,1100",
                    f"--screenshot={shot}", path.resolve().as_uri()],
                   capture_output=True, timeout=300)
    if not shot.exists():
        return {**out, "chromium": True, "screenshot": False}
    from matplotlib.image import imread

    ink = imread(str(shot))[..., :3].mean(axis=2) < 0.6
    if png_dir is not None:
        png_dir.mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, png_dir / f"{path.stem}_chromium.png")
    return {**out, "chromium": True, "screenshot": True, "ink_pixels": int(ink.sum())}


def _inferred_count(name: str, res: dict) -> int | None:
    """The number of inferred pieces a reader saw in one file (None: not counted)."""
    if name.endswith(".dxf"):
        # a primitive curve's inferred piece may be several entities (LINE, ARC, …):
        # count the polyline copies (one per piece) where the file has them
        py = res["python"]
        return py["inferred_copies"] or py["inferred_splines"]
    if name.endswith((".ifc", ".3dm")):
        return res["inferred"]
    if name.endswith(".svg"):
        return res["inferred_paths"]
    return None


def _shown(path: Path, files: list[Path]) -> str:
    """``path`` relative to the files' common folder (``from_file/vault_sections.dxf``)."""
    base = Path(os.path.commonpath([f.resolve().parent for f in files]))
    return path.resolve().relative_to(base).as_posix()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--scan-points", type=int, default=None)
    ap.add_argument("--sections", type=int, default=None)
    ap.add_argument("--png", type=Path, default=None, help="keep LibreCAD's page and "
                    "Chromium's picture of the SVG here")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--case", choices=("all", "demos", "primitives"), default="all",
                    help="without files: the HBIM demos, the primitives case, or both")
    args = ap.parse_args(argv)
    results: dict[str, dict] = {}
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = list(args.files)
        if not files:
            if args.case in ("all", "demos"):
                files += run_demo(args.scan_points, args.sections, tmp / "out")
            if args.case in ("all", "primitives"):
                files += write_primitives(tmp / "out")
        for i, path in enumerate(files):
            work = tmp / f"w{i}_{path.name}"
            work.mkdir()
            # one of each: demo (a)'s pictures, and the primitives case's
            png = args.png if path.parent in (files[0].parent, tmp / "out" / "primitives") \
                else None
            if path.suffix == ".dxf":
                res = {"python": dxf_python(path), "cloudcompare": cloudcompare(path, work),
                       "librecad": librecad(path, work, png)}
                cc, lc = res["cloudcompare"], res["librecad"]
                if cc["installed"]:  # it loads polylines, LINEs and ARCs, as polylines
                    ez = res["python"]["ezdxf"]
                    ok &= cc["loaded"] and cc["polylines"] == res["python"]["polylines"] + \
                        ez.get("LINE", 0) + ez.get("ARC", 0)
                if lc["installed"]:
                    ok &= lc.get("pdf", False) and lc["ink_pixels"] > 0 and \
                        max(lc["covers_width"], lc["covers_height"]) > 0.5
            elif path.suffix == ".ifc":
                res = ifc_check(path)
                ok &= res["valid"] and res["drawn"] == res["annotations"]
            elif path.suffix.lower() in CLOUDS:
                res = cloud_check(path, work)
                cc = res["cloudcompare"]
                (count,) = (v["points"] for k, v in res.items() if k != "cloudcompare")
                if cc["installed"] and path.suffix.lower() not in (".las", ".laz"):
                    ok &= cc["loaded"] and cc["vertices"] == count
            elif path.suffix == ".svg":
                res = svg_check(path, work, png)
                if res.get("screenshot") is not None:
                    ok &= res.get("screenshot", False) and res["ink_pixels"] > 0
                ok &= res["dashed"] == res["inferred_groups"]
            elif path.suffix == ".3dm":
                res = rhino_check(path)
                ok &= res["objects"] > 0
            else:
                sys.exit(f"{path}: not a drawing or point cloud this check reads")
            results[_shown(path, files)] = res
        # the drawings of one folder (one run) have the same inferred pieces
        for folder in {Path(name).parent for name in results}:
            inferred = {name: _inferred_count(name, res) for name, res in results.items()
                        if Path(name).parent == folder}
            if len(set(inferred.values()) - {None}) > 1:
                ok = False
                print(f"inferred pieces differ between the files: {inferred}",
                      file=sys.stderr)
    print("| file | reader | result |\n|---|---|---|")
    for name, res in results.items():
        for reader, value in res.items():
            print(f"| {name} | {reader} | `{json.dumps(value)}` |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    print("all readers loaded the drawings" if ok else "A READER FAILED", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
