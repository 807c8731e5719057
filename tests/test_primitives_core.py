"""The numeric core of fit.primitives: piece geometry, exact NURBS, single-piece fits and
chain fits, against ground truth."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from chain_checks import assert_jacobian_matches_differences
from scipy.interpolate import BSpline
from scipy.spatial import cKDTree

from curveflow.nodes.arch.shapes import ARCH_TYPES, arch_pieces, with_jambs
from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.primitives.chain import (
    ChainSpec,
    _Problem,
    _sizes,
    build_pieces,
    chain_distances,
    fit_chain,
    initial_beta,
    piece_stderr,
)
from curveflow.nodes.primitives.models import angular_range, fit_arc, fit_ellipse, fit_line
from curveflow.nodes.primitives.nurbs import chain_curve, chain_to_nurbs
from curveflow.nodes.primitives.pieces import (
    Arc,
    EllipseArc,
    Line,
    ellipse_foot,
    piece_from_json,
)
from curveflow.nodes.types import Curve, Frame

RNG = np.random.default_rng(7)


def _dense_distance(piece, pts: np.ndarray) -> np.ndarray:
    return cKDTree(piece.point(np.linspace(0.0, 1.0, 100_001))).query(pts)[0]


@pytest.mark.parametrize("piece", [
    Line([0.0, -1.0], [1.0, 2.0]),
    Arc([1.0, 0.5], 2.0, 2.5, -4.0),
    Arc([0.0, 0.0], 1.0, 0.0, 2 * np.pi),
    EllipseArc([1.0, 2.0], 3.0, 1.0, 0.3, 0.2, 2.0),
    EllipseArc([0.0, 0.0], 1.0, 2.5, -1.0, 3.0, -2.5),
], ids=["line", "arc", "circle", "ellipse", "ellipse-cw"])
def test_piece_foot_is_the_nearest_point(piece) -> None:
    # points within a band narrower than the smallest radius of curvature
    f = RNG.uniform(-0.2, 1.2, 3000)
    base = piece.point(np.clip(f, 0, 1))
    pts = base + RNG.normal(0.0, 0.15, (3000, 2))
    frac, d = piece.foot(pts)
    assert np.abs(d - _dense_distance(piece, pts)).max() < 1e-5
    assert np.abs(np.linalg.norm(pts - piece.point(frac), axis=1) - d).max() < 1e-9
    again = piece_from_json(piece.to_json())
    assert np.allclose(again.point(np.linspace(0, 1, 50)), piece.point(np.linspace(0, 1, 50)))


@pytest.mark.parametrize(("a", "b"), [(3.0, 1.0), (1.0, 2.5), (2.0, 2.0), (1.0, 0.05)])
def test_ellipse_foot_is_a_critical_point_and_the_minimum(a, b) -> None:
    p = RNG.normal(0.0, 3.0, (2000, 2))
    p[:5, 1] = 0.0  # on the axes
    p[5:10, 0] = 0.0
    p[10] = 0.0
    t, d = ellipse_foot(p, a, b)
    near = np.column_stack([a * np.cos(t), b * np.sin(t)])
    tan = np.column_stack([-a * np.sin(t), b * np.cos(t)])
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    assert np.abs(((p - near) * tan).sum(axis=1)).max() < 1e-9
    grid = np.linspace(-np.pi, np.pi, 100_001)
    dense = cKDTree(np.column_stack([a * np.cos(grid), b * np.sin(grid)])).query(p)[0]
    assert (d - dense).max() < 1e-12  # never farther than the best sampled point


def test_nurbs_traces_the_chain_exactly() -> None:
    pieces = with_jambs(arch_pieces("four_centred"), 0.4)
    pieces += [EllipseArc(pieces[-1].end + [1.0, 0.0], 1.0, 0.5, 0.0, np.pi, 1.5)]
    pieces.insert(-1, Line(pieces[-2].end, pieces[-1].start))
    knots, ctrl, w, at = chain_to_nurbs(pieces)
    hom = BSpline(knots, np.column_stack([ctrl * w[:, None], w]), 2)
    u = np.linspace(knots[0], knots[-1], 50_001)
    h = hom(u)
    pts = h[:, :2] / h[:, 2:]
    assert chain_distances(pieces, pts).max() < 1e-12
    assert np.allclose(pts[0], pieces[0].start) and np.allclose(pts[-1], pieces[-1].end)
    length = sum(p.length for p in pieces)
    assert knots[-1] == pytest.approx(length, rel=1e-4)  # the parameter ≈ arc length
    assert np.allclose(np.diff(at), [p.length for p in pieces], rtol=1e-3)
    curve = chain_curve(pieces)
    assert curve.rational and len(curve.pieces) == len(pieces)
    assert np.abs(curve.evaluate(u) - pts).max() < 1e-12
    for js, (lo, hi) in zip(curve.pieces, pairwise(at)):
        assert js["domain"] == pytest.approx([lo, hi])
        mid = curve.evaluate(np.array([0.5 * (lo + hi)]))
        assert piece_from_json(js).foot(mid)[1][0] < 1e-12


def test_rational_curve_derivatives_are_exact() -> None:
    arc = Arc([0.5, -0.2], 2.0, 0.3, 2.0)
    curve = chain_curve([arc])
    u = np.linspace(*curve.domain, 101)
    d1, d2, d3 = (curve.evaluate(u, k) for k in (1, 2, 3))
    h = 1e-5
    inner = np.min(np.abs(u[:, None] - np.unique(curve.knots)[None, :]), axis=1) > 1e-3
    num = (curve.evaluate(u + h, 2) - curve.evaluate(u - h, 2)) / (2 * h)
    assert np.abs(num - d3)[inner].max() < 1e-4 * np.abs(d3).max()
    speed = np.linalg.norm(d1, axis=1)
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
    assert np.allclose(kappa, 1 / 2.0, rtol=1e-9)  # curvature of the circle, exactly
    meta, arrays = curve.encode()
    again = Curve.decode(meta, arrays)
    assert again.pieces == curve.pieces and np.array_equal(again.weights, curve.weights)
    frame = Frame(np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0, 0.0]), np.array([0, 0, 1.0]))
    world = chain_curve([arc], frame=frame).to_3d()
    assert np.allclose(world.evaluate(u), frame.to_3d(curve.evaluate(u)))
    assert world.pieces[0]["centre"] == pytest.approx([1.0, 2.5, 2.8])
    assert world.pieces[0]["plane"]["v"] == [0.0, 0.0, 1.0]


def test_angular_range_of_a_tight_noisy_arc() -> None:
    # an arc of radius 3σ, the tightest one allowed: some points lie near its centre
    ang = np.linspace(0.3, 2.5, 2000)
    xy = np.column_stack([np.cos(ang), np.sin(ang)]) + RNG.normal(0.0, 1 / 3, (2000, 2))
    noisy = np.arctan2(xy[:, 1], xy[:, 0])
    start, sweep = angular_range(noisy)
    assert abs(start - 0.3) < 0.3 and abs(sweep - 2.2) < 0.3


@pytest.mark.parametrize("outliers", [0.0, 0.05])
def test_single_piece_fits_recover_truth_within_their_errors(outliers) -> None:
    n, sigma = 3000, 0.01
    t = np.sort(RNG.uniform(0.3, 2.6, n))
    clean = {"arc": np.column_stack([1 + 2 * np.cos(t), -1 + 2 * np.sin(t)]),
             "line": np.column_stack([t, 0.5 * t - 0.2]),
             "ellipse": np.column_stack([1 + 2 * np.cos(t) * np.cos(0.3) - np.sin(0.3)
                                         * np.sin(t), -1 + 2 * np.cos(t) * np.sin(0.3)
                                         + np.cos(0.3) * np.sin(t)])}
    for kind, xy in clean.items():
        pts = xy + RNG.normal(0.0, sigma, (n, 2))
        bad = RNG.random(n) < outliers
        pts[bad] += RNG.uniform(-1.0, 1.0, (int(bad.sum()), 2))
        if kind == "arc":
            f = fit_arc(pts, sigma)
            se = np.sqrt(np.diag(f.cov))
            assert np.all(np.abs([*f.piece.centre - [1, -1], f.piece.radius - 2]) < 4 * se)
            assert f.piece.sweep == pytest.approx(2.3, abs=0.02)
        elif kind == "line":
            f = fit_line(pts, sigma)
            d = f.piece.end - f.piece.start
            se = 4 * np.sqrt(f.cov[0, 0])
            assert np.arctan2(d[1], d[0]) == pytest.approx(np.arctan(0.5), abs=se)
        else:
            f = fit_ellipse(pts, sigma)
            se = np.sqrt(np.diag(f.cov))
            got = [*f.piece.centre, f.piece.a, f.piece.b]
            assert np.all(np.abs(np.array(got) - [1, -1, 2, 1]) < 5 * se[:4])
        assert f.inliers[~bad].mean() > 0.99  # inliers kept
        far = bad & (cKDTree(xy).query(pts)[0] > 6 * sigma)
        if far.any():
            assert f.inliers[far].mean() < 0.02  # outliers left out


def test_chain_jacobian_matches_finite_differences() -> None:
    s = arch_sample("three_centred", n=1500, sigma=0.01, seed=1)
    for closed, corners in ((False, (False, True, False, True)),
                            (True, (True, False, True, False))):
        spec = ChainSpec(tuple(p.kind for p in s.pieces), corners, closed=closed)
        beta = initial_beta(spec, s.pieces) + 0.01
        assert_jacobian_matches_differences(_Problem(s.xyz, spec, 2.0, _sizes(spec, 2.0)),
                                            beta)


@pytest.mark.parametrize("kind", ["semicircular", "three_centred", "elliptical", "ogee"])
def test_chain_fit_with_the_true_structure_recovers_it(kind) -> None:
    s = arch_sample(kind, n=3000, sigma=0.005, seed=3)
    tangent = [a.tangent([1])[0] @ b.tangent([0])[0] > 1 - 1e-9
               for a, b in pairwise(s.pieces)]
    spec = ChainSpec(tuple(p.kind for p in s.pieces), tuple(not t for t in tangent))
    start = initial_beta(spec, s.pieces)
    start[:3] += [0.01, -0.01, 0.02]  # a nudged start
    fit = fit_chain(s.xyz, spec, start, 0.005)
    assert fit.rms == pytest.approx(0.005, rel=0.05)
    errs = piece_stderr(fit)
    for got, true, se in zip(fit.pieces, s.pieces, errs):
        for end in ("start", "end"):
            assert np.all(np.abs(getattr(got, end) - getattr(true, end)) < 5 * np.array(se[end])
                          + 1e-3)
        if true.kind == "arc":
            assert abs(got.radius - true.radius) < 5 * se["radius"]
    rebuilt, _ = build_pieces(spec, fit.beta)
    for a, b in pairwise(rebuilt):
        assert np.allclose(a.end, b.start, atol=1e-12)  # C0 by construction


@pytest.mark.parametrize("kind", ARCH_TYPES)
def test_arch_shapes_are_connected_and_as_documented(kind) -> None:
    pieces = with_jambs(arch_pieces(kind, span=2.0), 0.8)
    for a, b in pairwise(pieces):
        assert np.allclose(a.end, b.start, atol=1e-12)
    assert np.allclose(pieces[1].start, [-1.0, 0.0]) and np.allclose(pieces[-2].end, [1.0, 0.0])
    turns = [np.degrees(np.arccos(np.clip(a.tangent([1])[0] @ b.tangent([0])[0], -1, 1)))
             for a, b in pairwise(pieces)]
    crown = max(p.point(np.linspace(0, 1, 2001))[:, 1].max() for p in pieces)
    corner_at_springing = kind in ("segmental", "horseshoe")
    pointed = kind.startswith("pointed") or kind in ("four_centred", "ogee")
    assert (turns[0] > 1) == corner_at_springing and (turns[-1] > 1) == corner_at_springing
    inner = turns[1:-1]
    assert (max(inner, default=0.0) > 1) == pointed  # only the crown can be a corner
    if kind == "semicircular":
        assert crown == pytest.approx(1.0)
    if kind == "pointed_equilateral":
        assert crown == pytest.approx(np.sqrt(3.0))
        assert turns[len(turns) // 2] == pytest.approx(60.0)


def test_a_piece_owns_read_only_copies_of_its_points() -> None:
    """A piece cached by the engine cannot change afterwards: it keeps copies of the
    arrays it was given (changing the caller's array leaves it alone) and they are
    read-only (writing to them raises)."""
    start, end, centre = np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.5, 0.2])
    pieces = [Line(start, end), Arc(centre, 0.3, 0.0, 1.0),
              EllipseArc(centre, 0.4, 0.2, 0.1, 0.0, 1.0)]
    start[:], end[:], centre[:] = 9.0, 9.0, 9.0
    line, arc, ell = pieces
    assert line.start.tolist() == [0.0, 0.0] and line.end.tolist() == [1.0, 0.0]
    assert arc.centre.tolist() == [0.5, 0.2] and ell.centre.tolist() == [0.5, 0.2]
    for a in (line.start, line.end, arc.centre, ell.centre):
        with pytest.raises(ValueError):
            a[0] = 1.0


@pytest.mark.parametrize("n", [200, 400, 800, 1500])
def test_sequence_length_is_the_sampled_curves_where_the_noise_is_wide(n) -> None:
    # a half ellipse (semi-axes 1 and 0.6, length 2.5527) sampled at random in order,
    # σ 0.3–3 % of its length: before b and L were found together the estimate ran up
    # to +72 % long at 400 points and σ 3 % (+118 % at 200), from a first pass of raw
    # chords; measured now −1.0 … +5.8 % on these seeds (the most at 200 points)
    from curveflow.nodes.primitives.segment import sequence_length

    true = 2.5526998863
    rng = np.random.default_rng(87310 + n)
    for rel in (0.003, 0.01, 0.03):
        for _ in range(3):
            t = np.sort(rng.uniform(0, np.pi, n))
            x = np.c_[np.cos(t), 0.6 * np.sin(t)] + rng.normal(0, rel * true, (n, 2))
            assert sequence_length(x, rel * true) == pytest.approx(true, rel=0.08), (n, rel)
