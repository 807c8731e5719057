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

Stretches inferred rather than measured (bridged across an occlusion, extrapolated)
are sent as ``inferred``: one flag per segment of each shown polyline (a sampled curve,
each skeleton branch), or one per shown point for points with a boolean ``inferred``
attribute, so the canvas can dash them. A decimated segment is inferred when any
segment it stands for is. Provenance (``meta``: source file, CRS, section, …) is sent
as it is.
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


def _span(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column min and max of an (n, d) array (column by column: numpy's axis-0
    reduction of a narrow array is about ten times slower)."""
    cols = [a[:, j] for j in range(a.shape[1])]
    return np.array([c.min() for c in cols]), np.array([c.max() for c in cols])


def _array(a: np.ndarray, encoding: str) -> Any:
    a = np.asarray(a, dtype=np.float64)
    if encoding == "base64":
        a2 = a.reshape(a.shape[0], int(np.prod(a.shape[1:]))) if a.ndim > 1 else \
            a.reshape(-1, 1)  # (0, d) stays (0, d): reshape(0, -1) is ambiguous
        offset = sum(_span(a2)) / 2 if len(a2) else np.zeros(a2.shape[1])
        packed = np.ascontiguousarray(a2 - offset, dtype="<f4")
        return {"dtype": "float32", "shape": list(a2.shape), "offset": offset.tolist(),
                "base64": base64.b64encode(packed.tobytes()).decode("ascii")}
    return a.tolist()


def _rows(n: int, keep: int, ordered: bool) -> np.ndarray:
    if n <= keep:
        return np.arange(n)
    if ordered:
        return np.unique(np.linspace(0, n - 1, keep).round().astype(np.int64))
    keys = np.random.default_rng(0).random(n)  # a uniform random subset, row order kept
    return np.sort(np.argpartition(keys, keep)[:keep])


def _bounds(xyz: np.ndarray) -> dict[str, list[float]] | None:
    if not len(xyz):
        return None
    lo, hi = _span(xyz)
    return {"min": lo.tolist(), "max": hi.tolist()}


def _frame(value: Any) -> Any:
    frame = getattr(value, "frame", None)
    return frame.to_json() if frame is not None else None


def _points(v: Any, max_points: int, encoding: str) -> dict[str, Any]:
    rows = _rows(len(v.xyz), max_points, bool(v.ordered))
    out = {"kind": "points", "dim": v.dim, "count": len(v.xyz), "shown": len(rows),
           "ordered": bool(v.ordered), "closed": bool(v.closed), "frame": _frame(v),
           "bounds": _bounds(v.xyz), "xyz": _array(v.xyz[rows], encoding), **_meta(v)}
    inferred = v.attributes.get("inferred")
    if inferred is not None and inferred.dtype == bool:
        out["inferred"] = np.asarray(inferred)[rows].tolist()
    return out


def _segments_kept(flags: np.ndarray, rows: np.ndarray) -> list[bool]:
    """Segment flags (m − 1,) of a polyline reduced to its vertices ``rows`` (sorted):
    kept segment k covers segments rows[k] … rows[k+1] − 1."""
    if len(rows) < 2:
        return []
    count = np.concatenate([[0], np.cumsum(np.asarray(flags, dtype=np.int64))])
    return (count[rows[1:]] - count[rows[:-1]] > 0).tolist()


def _meta(value: Any) -> dict[str, Any]:
    meta = getattr(value, "meta", None)
    return {"meta": dict(meta)} if meta else {}


def _curve(v: Any, samples: int, encoding: str) -> dict[str, Any]:
    n = max(2, min(int(samples), 20_000))
    a, b = v.domain
    u = np.linspace(a, b, n, endpoint=not v.closed)
    if v.closed:
        u = np.append(u, b)
    pts = v.evaluate(u)
    out = {"kind": "curve", "dim": v.dim, "degree": v.degree, "closed": bool(v.closed),
           "frame": _frame(v), "length": v.length(), "bounds": _bounds(pts),
           "points": _array(pts, encoding), "control": _array(v.control, encoding),
           **_meta(v)}
    intervals = np.asarray(getattr(v, "inferred", np.empty((0, 2)))).reshape(-1, 2)
    if len(intervals):
        mid = (u[1:] + u[:-1]) / 2
        inside = (mid[:, None] >= intervals[:, 0]) & (mid[:, None] <= intervals[:, 1])
        out["inferred"] = inside.any(axis=1).tolist()
    return out


def _skeleton(v: Any, max_points: int, encoding: str) -> dict[str, Any]:
    total = sum(len(b) for b in v.branches)
    share = 1.0 if total <= max_points else max_points / total
    flags = tuple(getattr(v, "inferred", ()) or ())
    branches, inferred, shown = [], [], 0
    for i, b in enumerate(v.branches):
        rows = _rows(len(b), max(2, math.floor(len(b) * share)), True)
        shown += len(rows)
        branches.append(_array(b[rows], encoding))
        if flags:
            inferred.append(_segments_kept(flags[i], rows))
    out = {"kind": "skeleton", "dim": v.dim, "frame": _frame(v), "count": total,
           "shown": shown, "bounds": _bounds(v.points()), "branches": branches,
           "junctions": _array(v.junctions, encoding), "ends": _array(v.ends, encoding),
           **_meta(v)}
    if flags:
        out["inferred"] = inferred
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
