"""DXF export through ezdxf: SPLINE entities with our exact knots, control points and
degree; LWPOLYLINE (2D) / POLYLINE (3D) for point sequences; one layer per item."""

from __future__ import annotations

import os

from curveflow.nodes.export.geometry import Item, clamp, with_z
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.common import require

__all__ = ["write_dxf"]


def write_dxf(items: list[Item], path: str) -> str:
    """Write ``items`` to a DXF R2018 file atomically; returns the absolute path.

    Splines are written clamped (:func:`~curveflow.nodes.export.geometry.clamp`):
    ezdxf and most viewers draw unclamped periodic splines wrongly, so periodic curves
    are converted by knot insertion, geometry unchanged. A 2D curve keeps z = 0.
    """
    ezdxf = require("ezdxf", "export.dxf")
    doc = ezdxf.new("R2018", setup=False)
    msp = doc.modelspace()
    for it in items:
        if it.layer not in doc.layers:
            doc.layers.add(it.layer)
        attribs = {"layer": it.layer}
        if it.curve is not None:
            knots, ctrl, p = clamp(it.curve)
            spline = msp.add_spline(dxfattribs=attribs)
            spline.dxf.degree = p
            spline.control_points = with_z(ctrl)
            spline.knots = knots
            if it.curve.dim == 2:
                spline.dxf.flags = spline.PLANAR
        elif it.points.shape[1] == 2:
            msp.add_lwpolyline(it.points, format="xy", close=it.closed, dxfattribs=attribs)
        else:
            msp.add_polyline3d(it.points, close=it.closed, dxfattribs=attribs)
    final = os.path.abspath(path)
    with atomic_output(final) as tmp:
        doc.saveas(tmp)
    return final
