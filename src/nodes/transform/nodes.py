"""Rigid/affine transforms of point clouds and arithmetic on numbers.

Small, but real nodes: they are what graphs use to move a scan into a local frame
(survey coordinates are large) and what the engine benchmarks chain together.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from curveflow.graph.errors import InputError
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.types import Points


class TranslateParams(Params):
    offset: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0], min_length=2,
                                max_length=3, description="Vector added to every point "
                                "(same units as the cloud); 2 or 3 components.")


def _moved(points: Points) -> dict[str, Any]:
    """Provenance of moved points: no longer in the scan's CRS, so without ``crs`` and
    ``offset`` (an export must not georeference them as if they were)."""
    return {k: v for k, v in points.meta.items() if k not in ("crs", "offset")}


@node("transform.translate", version="2", inputs={"points": Input(Points, "cloud to move")},
      outputs={"points": Output(Points, "moved cloud")})
def translate(params: TranslateParams, points: Points) -> dict[str, Any]:
    """Translate every point by ``offset``: p' = p + t. A 3-component offset applied to
    a 2D cloud uses its first two components."""
    t = np.asarray(params.offset, dtype=np.float64)
    if len(t) < points.dim:
        raise InputError(f"offset has {len(t)} components for {points.dim}D points")
    return {"points": points.with_xyz(points.xyz + t[: points.dim], meta=_moved(points))}


class ScaleParams(Params):
    factor: float = Field(1.0, gt=0, description="Uniform scale factor about `center`.")
    center: list[float] | None = Field(None, min_length=2, max_length=3,
                                       description="Fixed point of the scaling; the "
                                       "origin when omitted.")


@node("transform.scale", version="2", inputs={"points": Input(Points, "cloud to scale")},
      outputs={"points": Output(Points, "scaled cloud")})
def scale(params: ScaleParams, points: Points) -> dict[str, Any]:
    """Uniform scaling about a centre c: p' = c + s·(p − c). Use it to convert units
    (e.g. millimetres → metres with s = 0.001)."""
    c = np.zeros(points.dim) if params.center is None else np.asarray(params.center)[: points.dim]
    return {"points": points.with_xyz(c + params.factor * (points.xyz - c),
                                      meta=_moved(points))}


class NumberParams(Params):
    value: float = Field(0.0, description="The number.")


@node("value.number", version="1", outputs={"value": Output(float, "the number")})
def number(params: NumberParams) -> dict[str, Any]:
    """A constant number (a Grasshopper number slider)."""
    return {"value": float(params.value)}


class AddParams(Params):
    amount: float = Field(1.0, description="Added to the input.")


@node("value.add", version="1", inputs={"value": Input(float, "a number")},
      outputs={"value": Output(float, "value + amount")})
def add(params: AddParams, value: float) -> dict[str, Any]:
    """value + amount."""
    return {"value": float(value) + params.amount}


class SeriesParams(Params):
    start: float = Field(0.0, description="First number.")
    step: float = Field(1.0, description="Difference between consecutive numbers.")
    count: int = Field(10, ge=0, le=1_000_000, description="How many numbers.")


@node("value.series", version="1", outputs={"values": Output(float, "the numbers", many=True)})
def series(params: SeriesParams) -> dict[str, Any]:
    """An arithmetic series start, start + step, … (``count`` numbers), as a list: e.g.
    the offsets of a family of section planes."""
    return {"values": [params.start + i * params.step for i in range(params.count)]}


@node("value.sum", version="1",
      inputs={"a": Input(float, "first number"), "b": Input(float, "second number")},
      outputs={"value": Output(float, "a + b")})
def sum_two(params: Params, a: float, b: float) -> dict[str, Any]:
    """a + b. Given two lists it is mapped over them, matched longest-list."""
    return {"value": float(a) + float(b)}


@node("value.total", version="1", inputs={"values": Input(float, "numbers", many=True)},
      outputs={"value": Output(float, "their sum"), "count": Output(int, "how many")})
def total(params: Params, values: list[float]) -> dict[str, Any]:
    """The sum and count of a whole list of numbers."""
    return {"value": float(sum(values)), "count": len(values)}
