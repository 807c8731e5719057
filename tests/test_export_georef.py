"""Georeferencing from real scans: LAS/LAZ and E57 readers set Points.meta (source,
survey offset, CRS), the nodes between pass it on, and the IFC drawing of the HBIM
from-file chain carries IfcMapConversion + IfcProjectedCRS that put it back on the
survey grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from curveflow.nodes.io.points_io import read_points, write_points
from curveflow.nodes.types import Points

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "formats"
CUBE_LAS = SHARED / "cube-las-1.2-creation_date_and_crs_modified-valid.las"
GRID = np.array([389000.0, 5819000.0, 30.0])  # ETRS89 / UTM 33N eastings, northings, height


def _geokeys():
    """The GeoKeyDirectory VLR of the shared LAS sample (EPSG:25833), as LAStools
    wrote it."""
    import laspy

    with laspy.open(CUBE_LAS) as r:
        return next(v for v in r.header.vlrs if hasattr(v, "geo_keys"))


def _survey_las(path: Path, xyz: np.ndarray) -> None:
    """A LAS 1.2 file as survey software writes it: survey-grid coordinates stored at
    1 mm from the grid offset, the CRS in GeoTIFF keys."""
    import laspy

    header = laspy.LasHeader(point_format=3, version="1.2")
    header.offsets = GRID
    header.scales = np.full(3, 0.001)
    header.vlrs.append(_geokeys())
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.write(str(path))


@pytest.mark.skipif(not CUBE_LAS.exists(), reason="needs ../shared/data/formats")
def test_las_reader_sets_source_offset_and_crs(tmp_path):
    pytest.importorskip("laspy")
    cube = read_points(CUBE_LAS)
    assert cube.meta == {"source": CUBE_LAS.name, "crs": "EPSG:25833"}  # offsets all 0
    rng = np.random.default_rng(0)
    xyz = GRID + rng.uniform(0, 10, (500, 3))
    _survey_las(tmp_path / "grid.las", xyz)
    p = read_points(tmp_path / "grid.las")
    assert p.meta == {"source": "grid.las", "offset": GRID.tolist(), "crs": "EPSG:25833"}
    np.testing.assert_allclose(p.xyz, xyz, atol=5e-4)
    # written again (LAZ), the cloud keeps its grid offset
    write_points(p, tmp_path / "again.laz")
    assert read_points(tmp_path / "again.laz").meta["offset"] == GRID.tolist()


def test_las_wkt_crs_is_read():
    laspy = pytest.importorskip("laspy")
    import tempfile

    wkt = ('PROJCS["ETRS89 / UTM zone 33N",GEOGCS["ETRS89",DATUM["European_Terrestrial_'
           'Reference_System_1989",SPHEROID["GRS 1980",6378137,298.257222101]],PRIMEM['
           '"Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_'
           'Mercator"],UNIT["metre",1],AUTHORITY["EPSG","25833"]]')
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.offsets = GRID
    header.global_encoding.wkt = True
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(wkt))
    las = laspy.LasData(header)
    las.x, las.y, las.z = GRID[:1] + 1, GRID[1:2] + 1, GRID[2:] + 1
    with tempfile.TemporaryDirectory() as d:
        las.write(f"{d}/w.las")
        assert read_points(f"{d}/w.las").meta["crs"] == wkt


def test_e57_round_trip_keeps_crs_and_offset(tmp_path):
    """E57 keeps the CRS in the root's coordinateMetadata and the grid offset as the
    scan pose; without a CRS a pose is a scanner station, not a grid origin."""
    pytest.importorskip("pye57")
    xyz = GRID + np.random.default_rng(1).uniform(0, 5, (300, 3))
    p = Points(xyz, meta={"crs": "EPSG:25833", "offset": GRID.tolist()})
    write_points(p, tmp_path / "s.e57")
    q = read_points(tmp_path / "s.e57")
    assert q.meta == {"source": "s.e57", "offset": GRID.tolist(), "crs": "EPSG:25833"}
    np.testing.assert_allclose(q.xyz, xyz, atol=1e-5)
    write_points(Points(xyz), tmp_path / "local.e57")
    assert read_points(tmp_path / "local.e57").meta == {"source": "local.e57"}


def test_moved_points_are_no_longer_georeferenced():
    from curveflow.nodes.transform.nodes import translate

    p = Points(GRID + np.zeros((3, 3)), meta={"source": "a.las", "crs": "EPSG:25833",
                                              "offset": GRID.tolist()})
    moved = translate.run(translate.params(offset=[-389000.0, -5819000.0, 0.0]),
                          points=p)["points"]
    assert moved.meta == {"source": "a.las"}


def test_survey_las_through_the_hbim_chain_to_a_georeferenced_ifc(tmp_path):
    """A vault scan on the ETRS89 / UTM 33N grid, as LAS with its CRS, through
    graphs/hbim/vault_from_file.json: the IFC's IfcMapConversion has the LAS offset as
    eastings / northings / height and IfcProjectedCRS EPSG:25833; its coordinates plus
    the conversion land back on the scan; the provenance names the file and chain."""
    ifcopenshell = pytest.importorskip("ifcopenshell")
    pytest.importorskip("laspy")
    import ifcopenshell.util.element as ue
    from test_graphs import ROOT, redirect

    from curveflow.graph import Graph
    from curveflow.graph.model import load_graph_document
    from curveflow.nodes.synth.scan import vault_scan

    scan = vault_scan(n=150_000).xyz + GRID
    _survey_las(tmp_path / "nave.las", scan)
    doc = redirect(load_graph_document(ROOT / "hbim" / "vault_from_file.json"), tmp_path,
                   load={"path": str(tmp_path / "nave.las")},
                   sections={"origin": (GRID + [6.0, 0, 0]).tolist(), "count": 1,
                             "thickness": 0.2})
    r = Graph.from_json(doc, base_dir=ROOT / "hbim").run(use_cache=False)
    curves = r["curves.curves"]
    assert curves and all(c.meta["offset"] == GRID.tolist() for c in curves)
    f = ifcopenshell.open(str(tmp_path / "vault_sections.ifc"))
    (conv,) = f.by_type("IfcMapConversion")
    assert (conv.Eastings, conv.Northings, conv.OrthogonalHeight) == tuple(GRID)
    assert conv.TargetCRS.is_a("IfcProjectedCRS") and conv.TargetCRS.Name == "EPSG:25833"
    # file coordinates are small; + the conversion they are the scan's grid coordinates
    ctrl = np.array([p.Coordinates for e in f.by_type("IfcBSplineCurveWithKnots")
                     for p in e.ControlPointsList])
    assert np.abs(ctrl).max() < 25
    grid = ctrl + GRID
    assert abs(np.mean(grid[:, 0]) - (GRID[0] + 6.0)) < 0.1  # the section plane
    from scipy.spatial import cKDTree

    near = cKDTree(scan).query(grid)[0]
    assert np.median(near) < 0.05  # the curves lie on the scan, on the grid
    pset = ue.get_psets(f.by_type("IfcAnnotation")[0])["CF_Provenance"]
    assert pset["SourceFile"] == "nave.las"
    assert pset["MethodChain"] == "method.trend → fit.bspline"
    assert pset["Section"].startswith("section_000_at_389006.00m")
