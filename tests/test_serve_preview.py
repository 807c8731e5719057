"""Values encoded for the canvas preview (``GET /api/value``): decimation with the true
count, exact sampled curves, skeleton junctions and ends, packed float32 that keeps
survey coordinates exact to the millimetre."""

from __future__ import annotations

import base64
import json
import math

import numpy as np
import pytest

pytest.importorskip("starlette")

from curveflow.nodes.types import Curve, Metrics, Points, Report, Skeleton, Table
from curveflow.serve.app import JSON
from curveflow.serve.preview import MAX_POINTS, encode_value


def _unpack(arr: dict) -> np.ndarray:
    raw = np.frombuffer(base64.b64decode(arr["base64"]), dtype="<f4").reshape(arr["shape"])
    return raw.astype(np.float64) + np.asarray(arr["offset"])


def test_a_million_point_cloud_is_decimated_to_the_limit_with_its_true_count() -> None:
    xyz = np.random.default_rng(0).normal(size=(1_000_000, 3))
    v = encode_value(Points(xyz), encoding="base64")
    assert v["count"] == 1_000_000 and v["shown"] == MAX_POINTS
    rows = _unpack(v["xyz"])
    assert rows.shape == (MAX_POINTS, 3)
    np.testing.assert_allclose(rows.mean(axis=0), xyz.mean(axis=0), atol=0.01)
    assert v["bounds"]["min"] == xyz.min(axis=0).tolist()


def test_ordered_points_keep_their_ends_and_order() -> None:
    t = np.linspace(0, 1, 10_001)
    xy = np.column_stack([t, t ** 2])
    v = encode_value(Points(xy, ordered=True), max_points=101)
    rows = np.asarray(v["xyz"])
    assert v["shown"] == len(rows) == 101 and v["count"] == 10_001
    np.testing.assert_array_equal(rows[0], xy[0])
    np.testing.assert_array_equal(rows[-1], xy[-1])
    assert np.all(np.diff(rows[:, 0]) > 0)


def test_packed_float32_keeps_survey_coordinates_to_the_millimetre() -> None:
    xyz = np.array([[512_345.678, 4_987_654.321, 123.456],
                    [512_395.001, 4_987_604.999, 131.002]])
    v = encode_value(Points(xyz), encoding="base64")
    assert v["xyz"]["dtype"] == "float32"
    assert np.abs(_unpack(v["xyz"]) - xyz).max() < 1e-3


def test_a_curve_is_the_exact_spline_sampled() -> None:
    knots = np.array([0, 0, 0, 1, 2, 2, 2], float)
    ctrl = np.array([[0, 0], [1, 2], [3, 2], [4, 0]], float)
    c = Curve(knots, ctrl, 2)
    v = encode_value(c, samples=9)
    pts = np.asarray(v["points"])
    np.testing.assert_allclose(pts, c.sample(9))
    assert v["control"] == ctrl.tolist() and v["degree"] == 2 and not v["closed"]
    assert math.isclose(v["length"], c.length())


def test_a_closed_curve_repeats_its_first_point() -> None:
    th = np.linspace(0, 2 * np.pi, 9)[:-1]
    ctrl = np.column_stack([np.cos(th), np.sin(th)])
    p = 3
    ctrl = np.vstack([ctrl, ctrl[:p]])
    knots = np.arange(len(ctrl) + p + 1, dtype=float)
    v = encode_value(Curve(knots, ctrl, p, closed=True), samples=50)
    pts = v["points"]
    assert len(pts) == 51 and pts[0] == pts[-1]


def test_a_skeleton_marks_junctions_and_ends_and_inferred_branches() -> None:
    nodes = np.array([[0, 0], [1, 0], [2, 1], [2, -1]], float)
    branches = tuple(np.linspace(nodes[a], nodes[b], 50) for a, b in [(0, 1), (1, 2), (1, 3)])
    sk = Skeleton(nodes, branches, np.array([[0, 1], [1, 2], [1, 3]]))
    v = encode_value(sk, max_points=60)
    assert v["junctions"] == [[1.0, 0.0]]
    assert sorted(map(tuple, v["ends"])) == [(0.0, 0.0), (2.0, -1.0), (2.0, 1.0)]
    assert v["count"] == 150 and v["shown"] <= 60 and len(v["branches"]) == 3
    for b, full in zip(v["branches"], branches):
        assert b[0] == full[0].tolist() and b[-1] == full[-1].tolist()
    assert "inferred" not in v
    middle = np.zeros(49, bool)
    middle[20:30] = True  # segments 20..29 of the second branch were bridged
    bridged = Skeleton(nodes, branches, sk.edges,
                       inferred=(np.zeros(49, bool), middle, np.zeros(49, bool)))
    full = encode_value(bridged)["inferred"]
    assert full[1] == middle.tolist() and not any(full[0]) and not any(full[2])
    few = encode_value(bridged, max_points=30)
    kept = few["inferred"][1]
    assert len(kept) == len(few["branches"][1]) - 1 and any(kept) and not all(kept)


def test_a_curve_marks_its_inferred_parameter_stretch() -> None:
    knots = np.array([0, 0, 0, 0, 1, 1, 1, 1], float)
    ctrl = np.array([[0, 0], [1, 1], [2, 1], [3, 0]], float)
    c = Curve(knots, ctrl, 3, inferred=np.array([[0.5, 0.75]]))
    flags = encode_value(c, samples=101)["inferred"]
    assert len(flags) == 100 and sum(flags) == 25


def test_inferred_points_are_flagged() -> None:
    flags = np.array([False, True, True, False])
    v = encode_value(Points(np.zeros((4, 2)) + np.arange(4)[:, None], ordered=True,
                            attributes={"inferred": flags}))
    assert v["inferred"] == flags.tolist()


def test_records_numbers_and_nan_as_json() -> None:
    m = encode_value(Metrics({"d_percent": 42.0, "hausdorff": float("nan")}, "x"))
    assert m["kind"] == "metrics" and m["values"]["d_percent"] == 42.0
    sent = json.loads(JSON(m).body)  # NaN is not JSON: sent as null
    assert sent["values"]["hausdorff"] is None
    assert encode_value(Report({"a": 1}, "text"))["text"] == "text"
    assert encode_value(Table(("a",), ((1,),)))["rows"] == [[1]]
    assert encode_value(3.5) == {"type": "Number", "kind": "number", "value": 3.5}
    assert encode_value("s")["kind"] == "text" and encode_value(True)["kind"] == "flag"
