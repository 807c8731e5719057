"""Read scan 0 of an E57 file through pye57's own libE57 bindings, independently of
curveflow's reader: what the E57 round-trip tests compare our files against."""

from __future__ import annotations

import json

import numpy as np
import pye57
from pye57 import libe57


def _node(node: object) -> tuple:
    """(kind, minimum, maximum, precision or None) of a prototype node."""
    if isinstance(node, libe57.IntegerNode):
        return "int", node.minimum(), node.maximum(), None
    return "float", node.minimum(), node.maximum(), node.precision()


def read_scan0(path: str) -> tuple[dict[str, np.ndarray], dict[str, tuple], tuple, list]:
    """Scan 0 read by pye57's own libE57 bindings: {field: values} (Integer fields into
    int64 "q" buffers, others float64), {field: (kind, min, max, precision)}, (pose
    translation, the cf:attributes table) and the file's (prefix, URI) extensions."""
    e = pye57.E57(path)
    try:
        h = e.get_header(0)
        n = h.point_count
        proto = libe57.StructureNode(h.points.prototype())
        nodes = {proto.get(i).elementName(): _node(proto[i])
                 for i in range(proto.childCount())}
        data = {f: np.empty(n, np.longlong if node[0] == "int" else np.float64)
                for f, node in nodes.items()}
        bufs = libe57.VectorSourceDestBuffer()
        for f, a in data.items():
            bufs.append(libe57.SourceDestBuffer(e.image_file, f, a, n, True, True))
        reader = h.points.reader(bufs)
        assert reader.read() == n
        reader.close()
        imf = e.image_file
        ext = [(imf.extensionsPrefix(i), imf.extensionsUri(i))
               for i in range(imf.extensionsCount())]
        has_cf = any(prefix == "cf" for prefix, _ in ext)  # else isDefined throws
        table = json.loads(h["cf:attributes"].value()) \
            if has_cf and h.node.isDefined("cf:attributes") else None
        return data, nodes, (np.asarray(h.translation, float), table), ext
    finally:
        e.close()
