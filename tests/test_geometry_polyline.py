"""curveflow.nodes.geometry on polylines: checks, arc length, resampling, projection,
moving averages, lines and corners, each against geometry known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curveflow.graph import InputError
from curveflow.nodes.geometry import (
    arc_length,
    as_coords,
    check_coords,
    corner_indices,
    corner_pieces,
    end_line,
    end_stretch,
    fit_end_line,
    fit_line,
    length,
    line_coordinates,
    meet_lines,
    moving_average,
    points_at,
    polyline_distance,
    project_to_polyline,
    remove_consecutive_duplicates,
    resample_polyline,
)

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _circle(m: int, r: float = 1.0) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
    return r * np.column_stack([np.cos(t), np.sin(t)])


# --- checks ---------------------------------------------------------------------------


@pytest.mark.parametrize("bad, message", [
    (np.zeros((5, 4)), r"\(n, 2\) or \(n, 3\)"),
    (np.zeros(6), "got shape"),
    (np.array([[0.0, np.nan], [1.0, 2.0], [np.inf, 0.0]]), "2 point"),
])
def test_check_coords_rejects_bad_arrays(bad, message):
    with pytest.raises(InputError, match=message):
        check_coords(np.asarray(bad), "cloud")


def test_as_coords_converts_counts_and_spread():
    out = as_coords([[0, 0], [1, 2]])
    assert out.dtype == np.float64 and out.shape == (2, 2)
    with pytest.raises(InputError, match="trend needs at least 10 points"):
        as_coords(np.zeros((3, 2)), "trend", 10)
    with pytest.raises(InputError, match="zero extent") as err:
        as_coords(np.ones((6, 3)), "crawling", spread=True)
    assert "zero-extent" in str(err.value)
    with pytest.raises(InputError, match=r"\(n, 3\) array"):
        as_coords(np.zeros((4, 2)), dim=3)
    assert issubclass(InputError, ValueError)  # callers catching ValueError keep working


# --- arc length and resampling ----------------------------------------------------------


def test_arc_length_and_length_of_a_square():
    np.testing.assert_allclose(arc_length(SQUARE), [0, 1, 2, 3])
    np.testing.assert_allclose(arc_length(SQUARE, closed=True), [0, 1, 2, 3, 4])
    assert length(SQUARE) == pytest.approx(3.0)
    assert length(SQUARE, closed=True) == pytest.approx(4.0)


def test_points_at_clips_or_wraps():
    loop = np.vstack([SQUARE, SQUARE[:1]])
    np.testing.assert_allclose(points_at(loop, [0.5, 2.5, 4.25], wrap=True),
                               [[0.5, 0], [0.5, 1], [0.25, 0]])
    np.testing.assert_allclose(points_at(SQUARE, [-1.0, 9.0]), [[0, 0], [0, 1]])


def test_resample_circle_gives_equal_steps():
    pts = _circle(400)
    out = resample_polyline(pts, count=50, closed=True)
    steps = np.linalg.norm(np.diff(np.vstack([out, out[:1]]), axis=0), axis=1)
    assert steps.std() < 1e-3 * steps.mean()
    assert len(resample_polyline(SQUARE, spacing=0.24)) == round(3 / 0.24) + 1
    at_most = resample_polyline(SQUARE, max_spacing=0.24)
    assert len(at_most) == math.ceil(3 / 0.24) + 1
    assert np.linalg.norm(np.diff(at_most, axis=0), axis=1).max() <= 0.24 + 1e-12


@pytest.mark.parametrize("kwargs, message", [
    ({}, "exactly one"), ({"count": 5, "spacing": 0.1}, "exactly one"),
    ({"count": 1}, "count must be ≥ 2"), ({"spacing": -1.0}, "spacing must be > 0"),
    ({"max_spacing": 0.0}, "max_spacing must be > 0"),
])
def test_resample_rejects_bad_params(kwargs, message):
    with pytest.raises(InputError, match=message):
        resample_polyline(SQUARE, **kwargs)
    with pytest.raises(InputError, match="zero length"):
        resample_polyline(np.ones((4, 2)), count=3)


def test_remove_consecutive_duplicates():
    x = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [2, 0], [0, 0]], dtype=float)
    np.testing.assert_array_equal(remove_consecutive_duplicates(x), [0, 2, 4, 5])
    np.testing.assert_array_equal(remove_consecutive_duplicates(x, closed=True), [0, 2, 4])


# --- projection --------------------------------------------------------------------------


def test_projection_on_a_square_and_a_circle():
    pts = np.array([[0.5, -0.2], [1.3, 0.5], [0.5, 0.5]])
    s, d = project_to_polyline(pts, SQUARE, closed=True)
    np.testing.assert_allclose(s, [0.5, 1.5, 0.5], atol=1e-12)  # the middle point: a tie
    np.testing.assert_allclose(d, [0.2, 0.3, 0.5])
    circle = _circle(2000)
    q = np.random.default_rng(0).normal(size=(200, 2))
    exact = np.abs(np.linalg.norm(q, axis=1) - 1.0)
    np.testing.assert_allclose(polyline_distance(q, [np.vstack([circle, circle[:1]])]), exact,
                               atol=2e-6)


def test_projection_extends_open_ends():
    line = np.array([[0.0, 0.0], [1.0, 0.0]])
    s, _ = project_to_polyline(np.array([[-0.5, 0.1], [1.5, 0.0]]), line, extend=True)
    np.testing.assert_allclose(s, [-0.5, 1.5])


# --- moving averages -----------------------------------------------------------------------


def test_moving_average_ends():
    x = np.column_stack([np.arange(10.0), np.zeros(10)])
    np.testing.assert_allclose(moving_average(x, 2, ends="shrink"), x)  # linear: exact
    clip = moving_average(x, 2, ends="clip")
    np.testing.assert_allclose(clip[2:-2], x[2:-2])
    assert clip[0, 0] == pytest.approx(1.0)  # mean of 0, 1, 2
    edge = moving_average(x, 2, ends="edge")
    assert edge[0, 0] == pytest.approx((0 + 0 + 0 + 1 + 2) / 5)
    np.testing.assert_allclose(moving_average(x, 2, weights=np.full(10, 3.0)), clip)
    assert moving_average(x, 0) is not x


def test_moving_average_of_a_polygon_shrinks_by_the_dirichlet_factor():
    m, h = 60, 3
    y = moving_average(_circle(m), h, closed=True)
    theta = 2 * np.pi / m
    factor = math.sin((2 * h + 1) * theta / 2) / ((2 * h + 1) * math.sin(theta / 2))
    np.testing.assert_allclose(np.linalg.norm(y, axis=1), factor, rtol=1e-12)
    huge = moving_average(_circle(7), 50, closed=True)  # window capped at the loop
    np.testing.assert_allclose(huge, 0.0, atol=1e-12)


# --- lines and corners -----------------------------------------------------------------------


def test_fit_line_and_meet_lines():
    t = np.linspace(-1, 1, 50)
    g, u = fit_line(np.column_stack([t, 2 * t, -t]) + [1.0, 2.0, 3.0])
    np.testing.assert_allclose(g, [1, 2, 3], atol=1e-12)
    assert abs(u @ np.array([1, 2, -1]) / math.sqrt(6)) == pytest.approx(1.0)
    x = meet_lines([np.array([0.0, 1.0]), np.array([2.0, 0.0])],
                   [np.array([1.0, 0.0]), np.array([0.0, 1.0])], min_angle=20.0)
    np.testing.assert_allclose(x, [2.0, 1.0])
    parallel = ([np.zeros(2), np.array([0.0, 1.0])], [np.array([1.0, 0.0])] * 2)
    assert meet_lines(*parallel, min_angle=20.0) is None
    held = meet_lines(*parallel, prior=np.array([5.0, 0.0]), weight=0.05)
    assert held[0] == pytest.approx(5.0) and held[1] == pytest.approx(1 / 2.05)


def test_line_coordinates_one_line_and_a_line_per_point():
    x = np.array([[3.0, 4.0, 0.0], [-1.0, 0.0, 2.0]])
    s, off = line_coordinates(x, np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(s, [2.0, -2.0])
    np.testing.assert_allclose(off, [[0.0, 4.0, 0.0], [0.0, 0.0, 2.0]])
    # a line per point: the second along the diagonal of the xy-plane, through 0
    g = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    t = np.array([[1.0, 0.0, 0.0], [math.sqrt(0.5), math.sqrt(0.5), 0.0]])
    s, off = line_coordinates(np.array([[3.0, 4.0, 0.0], [2.0, 0.0, 0.0]]), g, t)
    np.testing.assert_allclose(s, [2.0, math.sqrt(2.0)])
    np.testing.assert_allclose(np.linalg.norm(off, axis=1), [4.0, math.sqrt(2.0)])
    np.testing.assert_allclose(np.einsum("qd,qd->q", off, t), 0.0, atol=1e-15)


def test_end_line_points_outwards():
    line = np.column_stack([np.linspace(0, 1, 11), np.zeros(11)])
    g, u = end_line(line, 0.0, 0.5)
    np.testing.assert_allclose(u, [-1.0, 0.0])
    assert 0.0 < g[0] < 0.5
    assert end_line(line[:2], 0.0, 0.5) is None


def test_end_stretch_takes_the_arc_window_without_the_end_vertex_then_falls_back():
    line = np.column_stack([[0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6], np.zeros(7)])
    np.testing.assert_array_equal(end_stretch(line, 0.0, 0.35), [1, 2, 3])
    np.testing.assert_array_equal(end_stretch(line, 0.15, 0.45), [2, 3, 4])
    sparse = np.column_stack([[0.0, 0.1, 0.2, 0.6, 2.0], np.zeros(5)])
    # one vertex in [0.5, 1]: those within (0, 1] instead; none within (0, 0.05]: 1, 2
    np.testing.assert_array_equal(end_stretch(sparse, 0.5, 1.0), [1, 2, 3])
    np.testing.assert_array_equal(end_stretch(sparse, 0.01, 0.05), [1, 2])


def test_fit_end_line_points_towards_the_first_vertex_from_any_stretch():
    line = np.column_stack([np.linspace(1, 0, 11), np.zeros(11)])  # first vertex at x = 1
    g, u = fit_end_line(line, np.array([5, 6, 7]))
    np.testing.assert_allclose(u, [1.0, 0.0])
    np.testing.assert_allclose(g, [0.4, 0.0])


def test_corners_and_pieces():
    leg = np.linspace(0, 1, 11)[:, None]
    ell = np.vstack([np.hstack([leg, 0 * leg]), np.hstack([0 * leg[1:] + 1, leg[1:]])])
    np.testing.assert_array_equal(corner_indices(ell), [10])
    pieces = corner_pieces(ell)
    assert [(p[0], p[-1]) for p in pieces] == [(0, 10), (10, 20)]
    arc = np.column_stack([np.cos(np.linspace(0, 2, 40)), np.sin(np.linspace(0, 2, 40))])
    assert corner_pieces(arc) is None
    square = resample_polyline(SQUARE, count=40, closed=True)
    cut = corner_pieces(square, closed=True)
    assert len(cut) == 4 and all(len(p) == 11 for p in cut)
    assert cut[-1][-1] == cut[0][0]  # the last piece runs across the seam
    assert corner_pieces(square[:6], closed=False, min_vertices=7) is None


def test_doubles_back_sees_a_fold_and_no_bend_or_corner_the_bounds_allow() -> None:
    from curveflow.nodes.geometry import doubles_back

    within, apart = 0.02, 2 * np.pi * 0.03  # 2σ̂ and a full turn of radius 3σ̂, σ̂ = 0.01
    a = np.linspace(0.0, np.radians(263), 200)
    # two arcs of 263° round nearly one centre, one inside the other: a spiral that
    # covers a band twice (radii 0.5057 and 0.5159 as fit on an arch, seed 87502)
    spiral = np.vstack([0.5057 * np.c_[np.cos(a), np.sin(a)],
                        0.5159 * np.c_[np.cos(a[-1] + a[1:]), np.sin(a[-1] + a[1:])]])
    assert doubles_back(spiral, within, apart)
    # out and back along a line, 1σ̂ apart
    t = np.linspace(0.0, 1.0, 50)
    assert doubles_back(np.vstack([np.c_[t, 0 * t], np.c_[t[::-1], 0 * t + 0.01]]),
                        within, apart)
    # a hairpin of the tightest radius allowed (3σ̂): its legs are 6σ̂ apart
    u = np.linspace(0.0, np.pi, 40)
    hairpin = np.vstack([np.c_[t - 1, 0 * t - 0.03], 0.03 * np.c_[np.sin(u), -np.cos(u)][1:],
                         np.c_[-t, 0 * t + 0.03][1:]])
    assert not doubles_back(hairpin, within, apart)
    # a corner of 20° between two straight legs (2·asin(within/apart) ≈ 12°), and of 8°
    for deg, folded in ((20, False), (8, True)):
        leg = np.c_[np.cos(np.radians(deg)), np.sin(np.radians(deg))] * t[::-1, None]
        assert doubles_back(np.vstack([leg, np.c_[t, 0 * t][1:]]), within, apart) is folded
    circle = np.c_[np.cos(2 * np.pi * t), np.sin(2 * np.pi * t)]
    assert doubles_back(circle, within, apart)  # open: its ends meet
    assert not doubles_back(circle, within, apart, closed=True)  # a loop: the seam
    assert not doubles_back(circle[:3], within, 10.0)  # shorter than apart


def test_crosses_itself_sees_a_loop_and_only_a_loop() -> None:
    from curveflow.nodes.geometry import crosses_itself

    t = np.linspace(0.0, 1.0, 120)
    assert not crosses_itself(np.c_[t, np.sin(4 * t)])  # a wave
    assert not crosses_itself(np.c_[np.cos(6.2 * t), np.sin(6.2 * t)])  # 355°, no overlap
    assert crosses_itself(np.c_[np.cos(6.5 * t), np.sin(6.5 * t)])  # past a full turn
    # a line into a 345° arc and out along its end tangent: the tangents cross
    a = np.linspace(-np.pi / 2, -np.pi / 2 + np.radians(345), 80)
    arc = np.c_[np.cos(a), 1 + np.sin(a)]
    path = np.vstack([[[-2.0, 0.0]], arc, arc[-1] + 2 * (arc[-1] - arc[-2])
                      / np.linalg.norm(arc[-1] - arc[-2])])
    assert crosses_itself(path)
    assert not crosses_itself(np.array([[0, 0], [1, 0], [2, 0], [3, 0]]))  # collinear
    assert not crosses_itself(np.array([[0, 0], [1, 0], [1, 1]]))  # too short to cross
    # points sampled on one straight line: their orientations are rounding noise of
    # either sign, no crossing (the old all-pairs test read one in ≈ 200 lines)
    rng = np.random.default_rng(0)
    for _ in range(300):
        a, b = rng.uniform(-1.0, 1.0, (2, 2))
        s = np.linspace(0.0, 1.0, int(rng.integers(4, 300)))[:, None]
        assert not crosses_itself(a + s * (b - a))
