"""Port types: the values that flow along the edges of a curveflow graph.

Every type here is an immutable dataclass holding read-only numpy arrays (so a node can
never corrupt a cached upstream value by editing it in place) and knows how to turn
itself into plain JSON metadata plus named arrays and back (``encode``/``decode``) so
the disk cache stays pickle-free.

Coordinates are in the units of the input cloud (usually metres).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from math import comb
from typing import Any

import networkx as nx
import numpy as np
from scipy.interpolate import BSpline

from curveflow.graph.ports import plain_number, port_type
from curveflow.nodes.geometry.checks import check_coords
from curveflow.nodes.geometry.polyline import length as polyline_length

__all__ = ["Curve", "Frame", "Metrics", "Points", "Report", "Skeleton", "Table", "carry",
           "frozen_array", "provenance"]


def frozen_array(a: Any, dtype: Any = np.float64) -> np.ndarray:
    """``a`` as a read-only C-contiguous array; copies unless it already is one."""
    arr = np.asarray(a, dtype=dtype)
    if arr.flags.writeable or not arr.flags.c_contiguous:
        arr = np.array(arr, dtype=dtype, order="C", copy=True)
        arr.flags.writeable = False
    return arr


def _meta(meta: Mapping[str, Any] | None) -> dict[str, Any]:
    """A provenance mapping as a plain dict (keys str; values JSON: str, numbers, bools,
    lists). Documented keys: ``source`` (file read), ``crs`` (coordinate reference
    system of the file: WKT or ``EPSG:<code>``), ``offset`` ([x, y, z] survey-grid
    offset of the file), ``section`` (section label), ``chain`` (list of the node types
    the value went through), ``noise`` (σ̂ of the scatter, cloud units)."""
    return {str(k): v for k, v in dict(meta or {}).items()}


def provenance(meta: Mapping[str, Any] | None, step: str | None = None,
               **fields: Any) -> dict[str, Any]:
    """``meta`` passed on by a node: ``step`` (its type) appended to ``chain``, and
    ``fields`` set (None values skipped). What nodes between a reader and an exporter
    call so the source, CRS and offset of the scan reach the drawing."""
    out = _meta(meta)
    if step:
        out["chain"] = [*out.get("chain", []), step]
    out.update({k: v for k, v in fields.items() if v is not None})
    return out


def carry(outputs: dict[str, Any], meta: Mapping[str, Any] | None,
          step: str | None = None) -> dict[str, Any]:
    """A node's ``outputs`` with every Points / Curve / Skeleton value (or list of them)
    given :func:`provenance` (``meta``, ``step``): one line at the end of a node body
    passes the scan's source, CRS and offset on."""
    new = provenance(meta, step)

    def one(v: Any) -> Any:
        if isinstance(v, Points | Curve | Skeleton):
            return replace(v, meta=new)
        if isinstance(v, list):
            return [one(x) for x in v]
        return v

    return {k: one(v) for k, v in outputs.items()}


def _segment_flags(flags: Any, branches: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Per-branch (m_i − 1,) bool segment flags; () means none set."""
    flags = tuple(flags or ())
    if not flags:
        return ()
    if len(flags) != len(branches):
        raise ValueError(f"skeleton has {len(branches)} branches but {len(flags)} "
                         f"inferred-flag arrays")
    out = []
    for f, b in zip(flags, branches):
        arr = frozen_array(np.asarray(f, dtype=bool).reshape(-1), bool)
        if len(arr) != max(len(b) - 1, 0):
            raise ValueError(f"inferred flags: {len(arr)} for a branch of {len(b)} vertices "
                             f"(one per segment expected)")
        out.append(arr)
    return tuple(out)


@dataclass(frozen=True, eq=False)
class Frame:
    """An orthonormal plane frame: 2D plane coordinates (x, y) ↦ origin + x·u + y·v.

    ``origin``, ``u``, ``v`` are (3,) float64; ``u`` ⟂ ``v``, both unit length.
    ``normal`` = u × v is the plane normal.
    """

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray

    def __post_init__(self) -> None:
        for name in ("origin", "u", "v"):
            object.__setattr__(self, name, frozen_array(getattr(self, name)).reshape(3))

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.u, self.v)

    def to_3d(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) plane coordinates → (n, 3) world coordinates."""
        xy = np.asarray(xy, dtype=np.float64)
        return self.origin + xy[:, :1] * self.u + xy[:, 1:2] * self.v

    def to_2d(self, xyz: np.ndarray) -> np.ndarray:
        """(n, 3) world coordinates → (n, 2) plane coordinates (orthogonal projection)."""
        d = np.asarray(xyz, dtype=np.float64) - self.origin
        return np.column_stack([d @ self.u, d @ self.v])

    def to_json(self) -> dict[str, list[float]]:
        return {"origin": self.origin.tolist(), "u": self.u.tolist(), "v": self.v.tolist()}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Frame:
        return cls(np.array(d["origin"]), np.array(d["u"]), np.array(d["v"]))


@port_type("Points")
@dataclass(frozen=True, eq=False)
class Points:
    """A point cloud or point sequence.

    xyz : (n, d) float64, d ∈ {2, 3}, finite.
    ordered : the row order follows the curve (a polyline through the points).
    closed : for ordered points, the last point connects back to the first.
    attributes : per-point arrays, each of length n (e.g. ``weights``, ``rgb`` (n, 3),
        ``intensity``).
    frame : for 2D points cut from a 3D scan, the plane frame that maps them back.
    meta : provenance (source file, CRS, survey offset, …; see :func:`_meta`), kept by
        ``with_xyz``, ``take`` and ``to_3d``.
    """

    xyz: np.ndarray
    ordered: bool = False
    closed: bool = False
    attributes: Mapping[str, np.ndarray] = field(default_factory=dict)
    frame: Frame | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        xyz = frozen_array(self.xyz)
        if xyz.ndim == 2 and xyz.shape[0] == 0 and xyz.shape[1] == 0:
            xyz = xyz.reshape(0, 3)
        check_coords(xyz, "points")
        object.__setattr__(self, "xyz", xyz)
        attrs = {}
        for name, values in dict(self.attributes).items():
            arr = np.asarray(values)
            if arr.shape[:1] != (len(xyz),):
                raise ValueError(
                    f"point attribute {name!r} has {arr.shape[:1]} values for {len(xyz)} points"
                )
            attrs[str(name)] = frozen_array(arr, arr.dtype)
        object.__setattr__(self, "attributes", attrs)
        object.__setattr__(self, "meta", _meta(self.meta))

    def __len__(self) -> int:
        return len(self.xyz)

    def __repr__(self) -> str:
        return f"<Points: {self.summary()}>"

    @property
    def dim(self) -> int:
        return int(self.xyz.shape[1])

    def with_xyz(self, xyz: np.ndarray, **changes: Any) -> Points:
        """A new Points with new coordinates; keeps the frame, drops mismatched attributes."""
        xyz = np.asarray(xyz, dtype=np.float64)
        attrs = {k: v for k, v in self.attributes.items() if len(v) == len(xyz)}
        kw: dict[str, Any] = {
            "ordered": self.ordered,
            "closed": self.closed,
            "attributes": attrs,
            "frame": self.frame,
            "meta": self.meta,
        }
        kw.update(changes)
        return Points(xyz, **kw)

    def take(self, rows: Any, **changes: Any) -> Points:
        """The points at ``rows`` (an index array or a boolean mask), in that order; the
        attributes follow, the frame and flags are kept unless ``changes`` set them."""
        kw: dict[str, Any] = {"ordered": self.ordered, "closed": self.closed,
                              "attributes": {k: v[rows] for k, v in self.attributes.items()},
                              "frame": self.frame, "meta": self.meta}
        kw.update(changes)
        return Points(self.xyz[rows], **kw)

    def to_3d(self) -> Points:
        """World coordinates: 2D points with a frame are mapped through it."""
        if self.dim == 3 or self.frame is None:
            return self
        return Points(self.frame.to_3d(self.xyz), self.ordered, self.closed, self.attributes,
                      meta=self.meta)

    def encode(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        meta = {
            "ordered": self.ordered,
            "closed": self.closed,
            "frame": self.frame.to_json() if self.frame else None,
            "attributes": sorted(self.attributes),
            "meta": self.meta,
        }
        arrays = {"xyz": self.xyz, **{f"attr.{k}": v for k, v in self.attributes.items()}}
        return meta, arrays

    @classmethod
    def decode(cls, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Points:
        frame = Frame.from_json(meta["frame"]) if meta.get("frame") else None
        attrs = {k: arrays[f"attr.{k}"] for k in meta.get("attributes", [])}
        return cls(arrays["xyz"], bool(meta["ordered"]), bool(meta["closed"]), attrs, frame,
                   meta.get("meta", {}))

    def summary(self) -> str:
        kind = "closed" if self.closed else "ordered" if self.ordered else "unordered"
        return f"{len(self):,} {kind} {self.dim}D points"


@port_type("Curve")
@dataclass(frozen=True, eq=False)
class Curve:
    """A B-spline curve C(u) = Σ_j N_{j,p}(u) P_j, or with ``weights`` the rational
    (NURBS) curve C(u) = Σ_j N_{j,p}(u) w_j P_j / Σ_j N_{j,p}(u) w_j, evaluated exactly.

    knots : (m,) float64 non-decreasing knot vector t (scipy ``BSpline`` convention,
        m = len(control) + degree + 1).
    control : (len(t) - degree - 1, d) float64 control points P_j.
    degree : p ≥ 1.
    closed : periodic curve: the first ``degree`` control points are repeated at the end
        and the knot spacing wraps, so C and its first p−1 derivatives match at the seam.
    frame : plane frame of a 2D curve cut from a 3D scan.
    inferred : (k, 2) float64 parameter intervals [u0, u1] of the stretches that were
        inferred (bridged across a gap or extrapolated), not measured; the exporters cut
        the curve there exactly (knot insertion), so continuity is kept.
    meta : provenance (see :func:`_meta`).
    weights : (len(control),) float64 > 0 for a rational curve (circles and ellipses
        are exact only so); None for a plain B-spline. A closed rational curve is
        clamped, its last control point equal to its first.
    pieces : the exact primitives the curve is made of, in order, as JSON mappings
        (``kind`` line | arc | ellipse, their parameters, ``stderr`` and ``domain``
        [u0, u1], the parameter interval they occupy; written by
        :mod:`curveflow.nodes.primitives`, which documents the fields); () for a
        free-form curve. Exporters write them as CAD primitives. In 2D they are in the
        curve's plane coordinates; :meth:`to_3d` maps their points through the frame
        and adds the plane (``plane``: u, v, in which their angles are measured).

    The parameter domain is [t[p], t[m−p−1]].
    """

    knots: np.ndarray
    control: np.ndarray
    degree: int = 3
    closed: bool = False
    frame: Frame | None = None
    inferred: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    meta: Mapping[str, Any] = field(default_factory=dict)
    weights: np.ndarray | None = None
    pieces: tuple[Mapping[str, Any], ...] = ()

    def __post_init__(self) -> None:
        t = frozen_array(self.knots).reshape(-1)
        c = frozen_array(self.control)
        check_coords(c, "curve control points")
        p = int(self.degree)
        if p < 1 or len(t) != len(c) + p + 1:
            raise ValueError(
                f"curve needs len(knots) == len(control) + degree + 1 "
                f"(got {len(t)} knots, {len(c)} control points, degree {p})"
            )
        if np.any(np.diff(t) < 0):
            raise ValueError("curve knots must be non-decreasing")
        iv = frozen_array(np.asarray(self.inferred, dtype=np.float64).reshape(-1, 2))
        if iv.size and (not np.isfinite(iv).all() or np.any(iv[:, 1] < iv[:, 0])):
            raise ValueError("curve inferred intervals must be finite [u0, u1] with u0 ≤ u1")
        object.__setattr__(self, "knots", t)
        object.__setattr__(self, "control", c)
        object.__setattr__(self, "degree", p)
        object.__setattr__(self, "inferred", iv)
        object.__setattr__(self, "meta", _meta(self.meta))
        if self.weights is not None:
            w = frozen_array(self.weights).reshape(-1)
            if len(w) != len(c) or not (np.isfinite(w).all() and (w > 0).all()):
                raise ValueError(f"curve weights must be {len(c)} finite values > 0 (one "
                                 f"per control point; got {len(w)})")
            object.__setattr__(self, "weights", w)
        object.__setattr__(self, "pieces", tuple(json.loads(json.dumps(list(self.pieces)))))

    @property
    def rational(self) -> bool:
        return self.weights is not None

    @property
    def dim(self) -> int:
        return int(self.control.shape[1])

    def __repr__(self) -> str:
        return f"<Curve: {self.summary()}>"

    @property
    def domain(self) -> tuple[float, float]:
        p = self.degree
        return float(self.knots[p]), float(self.knots[len(self.knots) - p - 1])

    def _spline(self) -> BSpline:
        """The B-spline; for a rational curve the homogeneous one, (w P, w)."""
        c = self.control if self.weights is None else np.column_stack(
            [self.control * self.weights[:, None], self.weights])
        return BSpline(self.knots, c, self.degree, extrapolate=False)

    def evaluate(self, u: np.ndarray, nu: int = 0) -> np.ndarray:
        """Points (or the ``nu``-th derivative) at parameters u (clipped to the domain).

        Rational curves: with A(u) = Σ N w P and w(u) = Σ N w (the homogeneous spline),
        C = A / w and, by Leibniz, C⁽ᵏ⁾ = (A⁽ᵏ⁾ − Σ_{i=1..k} C(k, i) w⁽ⁱ⁾ C⁽ᵏ⁻ⁱ⁾) / w."""
        a, b = self.domain
        u = np.clip(np.asarray(u, dtype=np.float64), a, b)
        spl = self._spline()
        if self.weights is None:
            return spl(u, nu)
        d = self.dim
        hom = [spl(u, k) for k in range(nu + 1)]
        out: list[np.ndarray] = []
        for k in range(nu + 1):
            acc = hom[k][..., :d]
            for i in range(1, k + 1):
                acc = acc - comb(k, i) * hom[i][..., d:] * out[k - i]
            out.append(acc / hom[0][..., d:])
        return out[nu]

    def is_inferred(self, u: np.ndarray) -> np.ndarray:
        """(n,) bool: parameter u lies strictly inside an inferred interval."""
        u = np.asarray(u, dtype=np.float64)
        out = np.zeros(u.shape, dtype=bool)
        for lo, hi in self.inferred:
            out |= (u > lo) & (u < hi)
        return out

    def inferred_length(self, n: int = 2000) -> float:
        """Length of the curve over its inferred intervals (merged where they overlap;
        each sampled at n points)."""
        a, b = self.domain
        total, end = 0.0, -np.inf
        for lo, hi in sorted(np.clip(self.inferred, a, b).tolist()):
            lo = max(lo, end)
            if hi > lo:
                total += polyline_length(self.evaluate(np.linspace(lo, hi, n)))
            end = max(end, hi)
        return total

    def sample(self, n: int) -> np.ndarray:
        """(n, d) points at n parameters evenly spaced over the domain (seam not doubled)."""
        a, b = self.domain
        u = np.linspace(a, b, n, endpoint=not self.closed)
        return self.evaluate(u)

    def length(self, n: int = 2000) -> float:
        return polyline_length(self.sample(n), self.closed)

    def to_3d(self) -> Curve:
        """World coordinates through the frame (an affine map: exact for rational curves
        too, whose weights it keeps); the pieces' points are mapped and their plane
        recorded."""
        if self.dim == 3 or self.frame is None:
            return self
        f = self.frame
        return Curve(self.knots, f.to_3d(self.control), self.degree, self.closed,
                     inferred=self.inferred, meta=self.meta, weights=self.weights,
                     pieces=tuple(_piece_to_3d(p, f) for p in self.pieces))

    def encode(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        meta = {
            "degree": self.degree,
            "closed": self.closed,
            "frame": self.frame.to_json() if self.frame else None,
            "meta": self.meta,
            "pieces": list(self.pieces),
        }
        arrays = {"knots": self.knots, "control": self.control, "inferred": self.inferred}
        if self.weights is not None:
            arrays["weights"] = self.weights
        return meta, arrays

    @classmethod
    def decode(cls, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Curve:
        frame = Frame.from_json(meta["frame"]) if meta.get("frame") else None
        return cls(arrays["knots"], arrays["control"], int(meta["degree"]),
                   bool(meta["closed"]), frame, arrays.get("inferred", np.empty((0, 2))),
                   meta.get("meta", {}), arrays.get("weights"), tuple(meta.get("pieces", ())))

    def summary(self) -> str:
        kind = "closed" if self.closed else "open"
        if self.pieces:
            names = [p.get("kind", "?") for p in self.pieces]
            counts = ", ".join(f"{names.count(k)} {k}{'s' if names.count(k) > 1 else ''}"
                               for k in dict.fromkeys(names))
            return f"{kind} {self.dim}D curve of {len(names)} primitives ({counts})"
        what = "NURBS" if self.weights is not None else "B-spline"
        return f"{kind} {self.dim}D {what}, degree {self.degree}, {len(self.control)} control pts"


def _piece_to_3d(piece: Mapping[str, Any], frame: Frame) -> dict[str, Any]:
    """A 2D primitive (see ``Curve.pieces``) in world coordinates: its points
    (``centre``, ``start``, ``end``) mapped through the frame; angles keep their meaning
    in ``plane`` (the frame's u, v); standard errors stay in plane coordinates."""
    out = dict(piece)
    for key in ("centre", "start", "end"):
        if key in out:
            out[key] = frame.to_3d(np.asarray(out[key], dtype=np.float64)[None, :2])[0].tolist()
    out["plane"] = {"u": frame.u.tolist(), "v": frame.v.tolist()}
    return out


@port_type("Skeleton")
@dataclass(frozen=True, eq=False)
class Skeleton:
    """A curve skeleton: branch polylines meeting at nodes.

    nodes : (k, d) float64 positions of branch end points and junctions.
    branches : list of (m_i, d) float64 ordered polylines; branch i runs from
        ``nodes[edges[i, 0]]`` to ``nodes[edges[i, 1]]`` (its first and last rows).
    edges : (len(branches), 2) int64 node indices.
    A node of degree 1 is an end, of degree ≥ 3 a junction. A closed loop is a branch
    whose two edge ends are the same node.
    frame : for a 2D skeleton of a section cut from a 3D scan, the plane frame.
    inferred : per branch, (m_i − 1,) bool flags: segment j (vertex j → j + 1) was
        inferred (bridged across a gap), not measured; () = every segment measured.
    meta : provenance (see :func:`_meta`).
    """

    nodes: np.ndarray
    branches: tuple[np.ndarray, ...]
    edges: np.ndarray
    frame: Frame | None = None
    inferred: tuple[np.ndarray, ...] = ()
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        nodes = frozen_array(self.nodes)
        if nodes.size == 0:
            nodes = nodes.reshape(0, 3 if not self.branches else np.shape(self.branches[0])[1])
        check_coords(nodes, "skeleton nodes")
        branches = tuple(frozen_array(b) for b in self.branches)
        for b in branches:
            check_coords(b, "skeleton branch")
        edges = frozen_array(np.asarray(self.edges, dtype=np.int64).reshape(-1, 2), np.int64)
        if len(edges) != len(branches):
            raise ValueError(f"skeleton has {len(branches)} branches but {len(edges)} edges")
        if edges.size and (edges.min() < 0 or edges.max() >= len(nodes)):
            raise ValueError("skeleton edge refers to a missing node")
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "branches", branches)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "inferred", _segment_flags(self.inferred, branches))
        object.__setattr__(self, "meta", _meta(self.meta))

    @property
    def dim(self) -> int:
        return int(self.nodes.shape[1])

    def __repr__(self) -> str:
        return f"<Skeleton: {self.summary()}>"

    def graph(self) -> nx.MultiGraph:
        """Nodes with ``pos``; one edge per branch with its ``index``."""
        g = nx.MultiGraph()
        for i, p in enumerate(self.nodes):
            g.add_node(i, pos=p)
        for i, (a, b) in enumerate(self.edges):
            g.add_edge(int(a), int(b), index=i)
        return g

    def degrees(self) -> np.ndarray:
        """(k,) int64 degree of every node (a loop counts 2)."""
        return np.bincount(self.edges.reshape(-1), minlength=len(self.nodes))

    @property
    def junctions(self) -> np.ndarray:
        """(j, d) positions of nodes where three or more branches meet."""
        return self.nodes[self.degrees() >= 3]

    @property
    def ends(self) -> np.ndarray:
        """(e, d) positions of free branch ends."""
        return self.nodes[self.degrees() == 1]

    def points(self) -> np.ndarray:
        """(n, d) all branch vertices stacked."""
        if not self.branches:
            return np.empty((0, self.dim))
        return np.vstack(self.branches)

    def to_3d(self) -> Skeleton:
        """World coordinates: a 2D skeleton with a frame is mapped through it."""
        if self.dim == 3 or self.frame is None:
            return self
        f = self.frame
        return Skeleton(f.to_3d(self.nodes), tuple(f.to_3d(b) for b in self.branches),
                        self.edges, inferred=self.inferred, meta=self.meta)

    def encode(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        arrays = {"nodes": self.nodes, "edges": self.edges}
        arrays.update({f"branch.{i}": b for i, b in enumerate(self.branches)})
        arrays.update({f"inferred.{i}": f for i, f in enumerate(self.inferred)})
        meta = {"branches": len(self.branches),
                "frame": self.frame.to_json() if self.frame else None,
                "inferred": bool(self.inferred), "meta": self.meta}
        return meta, arrays

    @classmethod
    def decode(cls, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Skeleton:
        branches = tuple(arrays[f"branch.{i}"] for i in range(int(meta["branches"])))
        frame = Frame.from_json(meta["frame"]) if meta.get("frame") else None
        inferred = tuple(arrays[f"inferred.{i}"] for i in range(len(branches))) \
            if meta.get("inferred") else ()
        return cls(arrays["nodes"], branches, arrays["edges"], frame, inferred,
                   meta.get("meta", {}))

    def summary(self) -> str:
        return (f"skeleton: {len(self.branches)} branches, {len(self.junctions)} junctions, "
                f"{len(self.ends)} ends")


class _JsonRecord:
    """Mixin for port types that are plain JSON data."""

    def encode(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return {"data": self.to_json()}, {}  # type: ignore[attr-defined]

    @classmethod
    def decode(cls, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Any:
        return cls.from_json(meta["data"])  # type: ignore[attr-defined]


@port_type("Metrics")
@dataclass(frozen=True)
class Metrics(_JsonRecord):
    """Named quality figures, e.g. ``d_percent``, ``coverage_percent``, ``hausdorff``.

    ``values`` maps names to floats; ``label`` says what was measured; ``tags`` are
    free-form text facts (e.g. ``{"case": "open/2D", "method": "gravity"}``).
    """

    values: Mapping[str, float]
    label: str = ""
    tags: Mapping[str, str] = field(default_factory=dict)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def to_json(self) -> dict[str, Any]:
        return {"values": {k: float(v) for k, v in self.values.items()}, "label": self.label,
                "tags": dict(self.tags)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Metrics:
        return cls(dict(d["values"]), d.get("label", ""), dict(d.get("tags", {})))

    def summary(self) -> str:
        shown = ", ".join(f"{k}={plain_number(v)}" for k, v in list(self.values.items())[:4])
        return f"{self.label + ': ' if self.label else ''}{shown}"


@port_type("Table")
@dataclass(frozen=True)
class Table(_JsonRecord):
    """Rows of named columns (JSON scalars); the comparative study's output."""

    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "columns", tuple(self.columns))
        object.__setattr__(self, "rows", tuple(tuple(r) for r in self.rows))
        for r in self.rows:
            if len(r) != len(self.columns):
                raise ValueError(f"table row has {len(r)} cells for {len(self.columns)} columns")

    def to_json(self) -> dict[str, Any]:
        return {"columns": list(self.columns), "rows": [list(r) for r in self.rows]}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Table:
        return cls(tuple(d["columns"]), tuple(tuple(r) for r in d["rows"]))

    def records(self) -> list[dict[str, Any]]:
        return [dict(zip(self.columns, r)) for r in self.rows]

    def summary(self) -> str:
        return f"table: {len(self.rows)} rows × {len(self.columns)} columns"


@port_type("Report")
@dataclass(frozen=True)
class Report(_JsonRecord):
    """A structured analysis (JSON ``data``) with a plain-language ``text``."""

    data: Mapping[str, Any]
    text: str = ""

    def __getitem__(self, name: str) -> Any:
        return self.data[name]

    def to_json(self) -> dict[str, Any]:
        return {"data": dict(self.data), "text": self.text}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Report:
        return cls(dict(d["data"]), d.get("text", ""))

    def summary(self) -> str:
        return self.text.splitlines()[0] if self.text else f"report: {len(self.data)} fields"
