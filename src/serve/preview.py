"""Values encoded for display: what ``GET /api/value/{node}/{port}`` answers.

Each port type becomes a JSON object with a ``kind``; coordinates are arrays of rows
(``encoding="json"``: nested lists) or packed ``float32`` (``encoding="base64"``:
``{"dtype": "float32", "shape": [n, d], "offset": [...], "base64": ...}``, the rows being
``offset + decoded``, so survey coordinates keep millimetres in ``float32``).

- Points: at most ``max_points`` rows, chosen evenly along the rows for ordered points
  (the polyline keeps its order) and at random (seed 0, row order kept) for a cloud;
  ``count`` is the true number of points.
- Curve: the exact B-spline sampled at ``samples`` parameters plus its control
  polygon.
- Skeleton: branch polylines (decimated together to ``max_points`` vertices), the
  junctions (degree ≥ 3) and the free ends (degree 1).
- Metrics, Report, Table: their JSON; numbers, text and flags: the value; Files: the
  paths.

Where a value marks stretches as inferred rather than measured (a boolean point
attribute ``inferred``, or an ``inferred`` flag per skeleton branch), the flags are
sent along (``inferred``), so the canvas can dash them.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from curveflow.graph.ports import Files, codec_for

__all__ = ["MAX_POINTS", "encode_value"]

MAX_POINTS = 200_000
CURVE_SAMPLES = 400


def _array(a: np.ndarray, encoding: str) -> Any:
    a = np.asarray(a, dtype=np.float64)
    if encoding == "base64":
        a2 = a.reshape(len(a), -1) if a.ndim > 1 else a.reshape(-1, 1)
        offset = ((a2.min(axis=0) + a2.max(axis=0)) / 2 if len(a2) else
                  np.zeros(a2.shape[1]))
        packed = np.ascontiguousarray(a2 - offset, dtype="<f4")
        return {"dtype": "float32", "shape": list(a2.shape), "offset": offset.tolist(),
                "base64": base64.b64encode(packed.tobytes()).decode("ascii")}
    return a.tolist()


def _rows(n: int, keep: int, ordered: bool) -> np.ndarray:
    if n <= keep:
        return np.arange(n)
    if ordered:
        return np.unique(np.linspace(0, n - 1, keep).round().astype(np.int64))
    return np.sort(np.random.default_rng(0).choice(n, size=keep, replace=False))


def _bounds(xyz: np.ndarray) -> dict[str, list[float]] | None:
    if not len(xyz):
        return None
    return {"min": xyz.min(axis=0).tolist(), "max": xyz.max(axis=0).tolist()}


def _frame(value: Any) -> Any:
    frame = getattr(value, "frame", None)
    return frame.to_json() if frame is not None else None


def _points(v: Any, max_points: int, encoding: str) -> dict[str, Any]:
    rows = _rows(len(v.xyz), max_points, bool(v.ordered))
    out = {"kind": "points", "dim": v.dim, "count": len(v.xyz), "shown": len(rows),
           "ordered": bool(v.ordered), "closed": bool(v.closed), "frame": _frame(v),
           "bounds": _bounds(v.xyz), "xyz": _array(v.xyz[rows], encoding)}
    inferred = v.attributes.get("inferred")
    if inferred is not None and inferred.dtype == bool:
        out["inferred"] = np.asarray(inferred)[rows].tolist()
    return out


def _curve(v: Any, samples: int, encoding: str) -> dict[str, Any]:
    n = max(2, min(int(samples), 20_000))
    pts = v.sample(n)
    if v.closed:
        pts = np.vstack([pts, pts[:1]])
    return {"kind": "curve", "dim": v.dim, "degree": v.degree, "closed": bool(v.closed),
            "frame": _frame(v), "length": v.length(), "bounds": _bounds(pts),
            "points": _array(pts, encoding), "control": _array(v.control, encoding)}


def _skeleton(v: Any, max_points: int, encoding: str) -> dict[str, Any]:
    total = sum(len(b) for b in v.branches)
    share = 1.0 if total <= max_points else max_points / total
    branches = []
    for b in v.branches:
        keep = max(2, math.floor(len(b) * share))
        branches.append(_array(b[_rows(len(b), keep, True)], encoding))
    out = {"kind": "skeleton", "dim": v.dim, "frame": _frame(v),
           "count": total, "shown": sum(min(len(b), max(2, math.floor(len(b) * share)))
                                        for b in v.branches),
           "bounds": _bounds(v.points()), "branches": branches,
           "junctions": _array(v.junctions, encoding), "ends": _array(v.ends, encoding)}
    inferred = getattr(v, "inferred", None)
    if inferred is not None:
        out["inferred"] = [bool(x) for x in inferred]
    return out


def _json_record(kind: str) -> Callable[[Any, int, str], dict[str, Any]]:
    return lambda v, _n, _e: {"kind": kind, **v.to_json()}


def _files(v: Files, _n: int, _e: str) -> dict[str, Any]:
    return {"kind": "files", "paths": list(v.paths)}


_ENCODERS: dict[str, Callable[[Any, int, str], dict[str, Any]]] = {
    "Points": _points,
    "Skeleton": _skeleton,
    "Metrics": _json_record("metrics"),
    "Report": _json_record("report"),
    "Table": _json_record("table"),
    "Files": _files,
}


def encode_value(value: Any, *, max_points: int = MAX_POINTS, samples: int = CURVE_SAMPLES,
                 encoding: str = "json") -> dict[str, Any]:
    """``value`` (any registered port type) as a JSON-able preview object."""
    try:
        name = codec_for(value).name
    except TypeError:
        name = type(value).__name__
    if name == "Curve":
        out = _curve(value, samples, encoding)
    elif name in _ENCODERS:
        out = _ENCODERS[name](value, max_points, encoding)
    elif isinstance(value, (bool, int, float, str)):
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        shown = value if not (isinstance(value, float) and not math.isfinite(value)) \
            else str(value)
        out = {"kind": "number" if number else "text" if isinstance(value, str) else "flag",
               "value": shown}
    else:
        summary = getattr(value, "summary", None)
        out = {"kind": "other", "summary": summary() if callable(summary) else repr(value)}
    return {"type": name, **out}
