"""Read a DXF we wrote with two independent readers, ezdxf and dxfgrabber, and check
that they see the same entities on the same layers with the same coordinates."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np


def _grabber_xyz(e) -> np.ndarray:
    if e.dxftype == "SPLINE":
        pts = e.control_points
    elif e.dxftype == "LWPOLYLINE":
        pts = [(p[0], p[1], 0.0) for p in e.points]
    else:
        pts = e.points
    return np.array([tuple(p) + (0.0,) * (3 - len(p)) for p in pts], dtype=float)


def _ezdxf_xyz(e) -> np.ndarray:
    if e.dxftype() == "SPLINE":
        return np.array(e.control_points, dtype=float)
    if e.dxftype() == "LWPOLYLINE":
        return np.array([(x, y, 0.0) for x, y in e.get_points("xy")], dtype=float)
    return np.array([v.dxf.location for v in e.vertices], dtype=float)


def read_dxf(path: str | Path):
    """The ezdxf document of ``path`` after checking dxfgrabber reads the same file."""
    import dxfgrabber
    import ezdxf

    doc = ezdxf.readfile(str(path))
    grab = dxfgrabber.readfile(str(path))
    ours = [e for e in doc.modelspace() if e.dxftype() in ("SPLINE", "LWPOLYLINE", "POLYLINE")]
    theirs = [e for e in grab.entities if e.dxftype in ("SPLINE", "LWPOLYLINE", "POLYLINE")]
    assert Counter((e.dxftype(), e.dxf.layer) for e in doc.modelspace()) == \
        Counter((e.dxftype, e.layer) for e in grab.entities)
    for a, b in zip(ours, theirs):
        np.testing.assert_allclose(_ezdxf_xyz(a), _grabber_xyz(b), rtol=0, atol=1e-9)
        if a.dxftype() == "SPLINE":
            np.testing.assert_array_equal(np.array(a.knots), np.array(b.knots))
            assert a.dxf.degree == b.degree and bool(a.closed) == bool(b.is_closed)
    assert {ly.dxf.name for ly in doc.layers} == {ly.name for ly in grab.layers}
    assert grab.header.get("$INSUNITS") == doc.header.get("$INSUNITS")
    return doc
