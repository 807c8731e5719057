"""B-spline fitting (src/nodes/fit): exactness on noise-free curves, periodic seams,
accuracy against the synthetic ground truth, ends, scale, robustness and the nodes."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from curveflow.nodes.fit import nodes as fit_nodes
from curveflow.nodes.fit.bspline import estimate_noise, fit_bspline, sample_curve
from curveflow.nodes.fit.bspline.knots import control_abscissae, filled_knots, uniform_knots
from curveflow.nodes.fit.bspline.system import Normal, design, penalty
from curveflow.nodes.geometry import median_chi2, polyline_distance
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.types import Curve, Frame, Points, Skeleton

SIGMA = 0.02


def _cubic(s: np.ndarray) -> np.ndarray:
    """A non-planar polynomial cubic space curve, s ∈ [0, 1]."""
    return np.column_stack([s, 0.5 * s**2 - s**3 + 0.2, 0.3 * s**3 - 0.1 * s])


def _dense(curve: Curve, n: int = 20_000) -> np.ndarray:
    """Densely sampled curve as a polyline (closed: first point repeated)."""
    pts = sample_curve(curve, count=n)
    return np.vstack([pts, pts[:1]]) if curve.closed else pts


# --- exactness and seams ------------------------------------------------------------


def test_exact_cubic_is_reproduced_by_least_squares() -> None:
    rng = np.random.default_rng(0)
    x = _cubic(np.sort(rng.random(1000)))
    truth = _cubic(np.linspace(0.0, 1.0, 400_001))  # chord error < 1e-11
    curve = fit_bspline(x, smoothing="lsq")
    assert curve.degree == 3 and not curve.closed
    a, b = curve.domain
    on_curve = curve.evaluate(np.linspace(a, b, 20_001))
    assert polyline_distance(on_curve, [truth]).max() < 1e-9
    np.testing.assert_allclose(on_curve[[0, -1]], x[[0, -1]], atol=1e-9)  # same ends


def test_noise_free_circle_is_fit_periodic() -> None:
    rng = np.random.default_rng(1)
    th = np.sort(rng.random(300)) * 2 * np.pi
    x = 0.7 * np.column_stack([np.cos(th), np.sin(th)]) + [0.1, -0.2]
    for smoothing in ("auto", "lsq"):
        curve = fit_bspline(x, closed=True, smoothing=smoothing)
        assert curve.closed
        p = curve.degree
        np.testing.assert_array_equal(curve.control[:p], curve.control[-p:])  # wrapped
        r = np.linalg.norm(curve.sample(20_000) - [0.1, -0.2], axis=1)
        assert np.abs(r - 0.7).max() < 1e-4


@pytest.mark.parametrize("degree", [2, 3, 5])
def test_closed_seam_is_continuous(degree: int) -> None:
    pts, _ = synth_cloud("closed", dim=3, n=2000, noise=SIGMA, ordered=True, seed=3)
    curve = fit_bspline(pts.xyz, closed=True, degree=degree)
    a, b = curve.domain
    ends = np.array([a, b])
    scale = np.abs(curve.control).max()
    for nu in range(degree):  # C(a) = C(b), C'(a) = C'(b), … up to degree − 1
        va, vb = curve.evaluate(ends, nu)
        assert np.abs(va - vb).max() <= 1e-9 * scale * (1 + np.abs(va).max())
    # and the seam is not a kink in the geometry either: the tangent turns smoothly
    u = np.array([b - 1e-6 * (b - a), a + 1e-6 * (b - a)])
    t0, t1 = curve.evaluate(u, 1)
    cos = t0 @ t1 / (np.linalg.norm(t0) * np.linalg.norm(t1))
    assert cos > 1 - 1e-8


# --- accuracy against the synthetic ground truth -------------------------------------


def _scores(kind: str, dim: int, seed: int = 0, **kw):
    pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=SIGMA, ordered=True, seed=seed)
    curve = fit_bspline(pts.xyz, closed=pts.closed, **kw)
    dense = _dense(curve)
    g = polyline_distance(dense, ref.branches).mean()  # curve → truth
    b = polyline_distance(pts.xyz, ref.branches).mean()  # input → truth
    cover = polyline_distance(np.vstack(ref.branches), [dense]).mean()  # truth → curve
    return curve, ref, (1.0 - g / b) * 100.0, g, b, cover


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kind", ["open", "closed", "smooth_joints"])
def test_noisy_synthetic_curves_beat_the_input(kind: str, dim: int) -> None:
    curve, ref, d_percent, g, _, cover = _scores(kind, dim)
    assert curve.closed == (kind == "closed")
    # measured 90.4–94.3 over seeds 0–2 (helper report); the input itself scores 0
    assert d_percent >= 85.0, (kind, dim, d_percent)
    assert cover <= 1.5 * g + 1e-4  # the curve covers the whole truth, not a part
    if not curve.closed:  # no end shrinkage: fitted ends within 2σ of the true ends
        a, b_ = curve.domain
        fitted_ends = curve.evaluate(np.array([a, b_]))
        for end in fitted_ends:
            assert np.linalg.norm(ref.ends - end, axis=1).min() < 2 * SIGMA


def test_known_noise_and_lsq_also_beat_the_input() -> None:
    for kw in ({"noise": SIGMA}, {"smoothing": "lsq"}):
        *_, d_percent, _, _, _ = _scores("smooth_joints", 2, seed=1, **kw)
        assert d_percent >= 80.0, (kw, d_percent)


def test_noise_estimate_matches_synthetic_sigma() -> None:
    pts, _ = synth_cloud("open", dim=3, n=2000, noise=SIGMA, ordered=True, seed=2)
    assert 0.7 * SIGMA < estimate_noise(pts.xyz) < 1.3 * SIGMA


def _spiked_ellipse(sigma: float, spikes: float, rng: np.random.Generator) -> np.ndarray:
    """800 ordered points round an ellipse (semi-axes 1, 0.6), Gaussian σ along the
    normal, a fraction ``spikes`` of them replaced by points uniform over the box."""
    t = np.sort(rng.uniform(0.0, 2 * np.pi, 800))
    xy = np.column_stack([np.cos(t), 0.6 * np.sin(t)])
    normal = np.column_stack([0.6 * np.cos(t), np.sin(t)])
    xy += (sigma * rng.standard_normal(len(t)) / np.linalg.norm(normal, axis=1)
           )[:, None] * normal
    m = round(spikes * len(t))
    xy[rng.choice(len(t), m, replace=False)] = rng.uniform([-1.1, -0.7], [1.1, 0.7], (m, 2))
    return xy


@pytest.mark.parametrize("spikes", [0.03, 0.06, 0.1])
def test_noise_estimate_of_an_ordered_section_with_spikes(spikes: float) -> None:
    # the median over 20-point blocks alone breaks down above 3.4 % of spikes,
    # (1 − p)²⁰ < 0.5: at 6 % it measured 2.7 and 26 × σ here (fit.bspline keeps that
    # plain estimate: see estimate_noise)
    rng = np.random.default_rng(82850)
    for sigma in (0.004, 0.008):
        xy = _spiked_ellipse(sigma, spikes, rng)
        assert 0.8 * sigma < estimate_noise(xy, drop_spikes=True) < 1.2 * sigma
    pts, _ = synth_cloud("closed", dim=3, n=1500, noise=SIGMA, ordered=True, seed=82851)
    xyz = pts.xyz.copy()
    m = round(spikes * len(xyz))
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    xyz[rng.choice(len(xyz), m, replace=False)] = rng.uniform(lo, hi, (m, 3))
    assert 0.8 * SIGMA < estimate_noise(xyz, drop_spikes=True) < 1.2 * SIGMA


def test_block_scatter_leaves_the_spikes_out_and_clean_blocks_alone() -> None:
    from curveflow.nodes.fit.bspline.noise import block_scatter
    from curveflow.nodes.geometry import quadratic_scatter

    rng = np.random.default_rng(82852)
    s = np.linspace(0.0, 0.4, 20)
    blocks = np.stack([np.column_stack([s, 0.5 * s * s + 0.01 * rng.standard_normal(20)])
                       for _ in range(6)])
    rss, t = quadratic_scatter(blocks)
    got, t_got, kept = block_scatter(blocks)  # clean: the plain fit, bitwise
    assert kept.all()
    np.testing.assert_array_equal(got, rss)
    np.testing.assert_array_equal(t_got, t)
    spiked = blocks.copy()
    spiked[1, 7, 1] += 0.3  # a spike across the curve, 30σ
    spiked[2, 12] = [3.0, -2.0]  # one far off, which would turn the PCA frame
    got, _, kept = block_scatter(spiked)
    assert kept.sum() == 6 * 20 - 2 and not kept[1, 7] and not kept[2, 12]
    np.testing.assert_array_equal(got[[0, 3, 4, 5]], rss[[0, 3, 4, 5]])
    # the spiky blocks: the RSS of the other 19 points, scaled to 20 (same χ² law)
    for b in (1, 2):
        clean = np.delete(blocks[b], 7 if b == 1 else 12, axis=0)[None]
        scale = median_chi2(17) / median_chi2(16)
        assert got[b] == pytest.approx(quadratic_scatter(clean)[0][0] * scale, rel=1e-9)


def test_tolerance_bounds_the_deviation_with_few_control_points() -> None:
    pts, _ = synth_cloud("open", dim=2, n=2000, noise=0.0, ordered=True, seed=0)
    default = fit_bspline(pts.xyz, smoothing="lsq")
    for tol in (1e-3, 1e-4):
        curve = fit_bspline(pts.xyz, smoothing="lsq", tolerance=tol)
        assert polyline_distance(pts.xyz, [_dense(curve, 50_000)]).max() <= tol
        assert len(curve.control) < len(default.control)
    coarse = fit_bspline(pts.xyz, smoothing="lsq", tolerance=1e-3)
    fine = fit_bspline(pts.xyz, smoothing="lsq", tolerance=1e-4)
    assert len(coarse.control) < len(fine.control)


def test_unreachable_tolerance_is_a_clear_error() -> None:
    pts, _ = synth_cloud("open", dim=2, n=2000, noise=SIGMA, ordered=True, seed=0)
    with pytest.raises(ValueError, match=r"tolerance 0\.01.*raise tolerance"):
        fit_bspline(pts.xyz, tolerance=0.01)


# --- scale and robustness ------------------------------------------------------------


@pytest.mark.parametrize("closed", [False, True])
def test_filled_knots_leave_no_span_short_and_keep_the_uniform_ones(closed: bool) -> None:
    rng = np.random.default_rng(3)
    length, m, p = 2.0, 60, 3
    u = np.sort(np.concatenate([rng.uniform(0.0, 0.8, 300), rng.uniform(0.8, 1.4, 6),
                                rng.uniform(1.4, 2.0, 200)]))  # a sparse stretch
    uniform = uniform_knots(m, p, length, closed)
    t = filled_knots(u, m, p, length, closed, 2)
    inner = t[p:len(t) - p]
    assert inner[0] == 0.0 and inner[-1] == length
    counts = np.histogram(u, bins=inner)[0]
    assert counts.min() >= 2, counts
    assert len(inner) < len(uniform) - 2 * p  # spans were merged in the sparse stretch
    assert np.isin(inner, uniform).all()  # whole uniform spans, never moved knots
    dense = np.linspace(0.0, length, 2000, endpoint=not closed)
    np.testing.assert_array_equal(filled_knots(dense, m, p, length, closed, 2), uniform)
    if closed:  # periodic: the extension repeats the spans one period away
        np.testing.assert_allclose(t[:p] + length, inner[-p - 1:-1])
        np.testing.assert_allclose(t[-p:] - length, inner[1:p + 1])


@pytest.mark.parametrize("closed", [False, True])
def test_penalty_on_control_abscissae_leaves_a_line_unpenalised(closed: bool) -> None:
    rng = np.random.default_rng(4)
    u = np.sort(np.concatenate([rng.uniform(0, 0.3, 100), rng.uniform(0.7, 1.0, 100)]))
    p, m = 3, 30
    t = filled_knots(u, m, p, 1.0, closed, 2)
    m = len(t) - p - 1 - (p if closed else 0)
    xi = control_abscissae(t, p, closed)
    assert np.all(np.diff(xi) > 0)
    pen = penalty(m, closed, abscissae=xi, period=1.0)
    if not closed:  # control points on a line, at their abscissae: no second differences
        line = np.column_stack([xi, 2.0 * xi + 1.0])
        assert np.abs(pen @ line).max() < 1e-9 * np.abs(pen).max()
    even = penalty(m, closed, abscissae=np.arange(m) * 0.1, period=m * 0.1)
    np.testing.assert_allclose(even / even.max(), penalty(m, closed) / penalty(m, closed).max(),
                               atol=1e-12)


def _dense_difference_penalty(m: int, closed: bool, order: int, xi: np.ndarray,
                              period: float) -> np.ndarray:
    """DᵀD from the divided differences written out as a dense D (the definition)."""
    size = m + order if closed else m
    x = np.append(xi, xi[:order] + period) if closed else xi
    d = np.eye(size)
    gap = np.ones(size)
    for k in range(1, order + 1):
        gap = (x[k:] - x[:-k]) / k
        d = (d[1:] - d[:-1]) / gap[:, None]
    d *= np.sqrt(gap)[:, None]
    if closed:
        d[:, :order] += d[:, m:]
        d = d[:, :m]
    return d.T @ d


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("m", [4, 7, 60])
def test_penalty_summed_by_bands_is_the_dense_product(closed: bool, order: int, m: int) -> None:
    xi = np.cumsum(np.random.default_rng(m + order).uniform(0.2, 1.0, m))
    period = float(xi[-1] - xi[0]) + 0.5
    ref = _dense_difference_penalty(m, closed, order, xi, period)
    pen = penalty(m, closed, order, abscissae=xi, period=period)
    np.testing.assert_allclose(pen, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_array_equal(pen, pen.T)


def test_a_sparse_stretch_of_nearly_noise_free_points_does_not_blow_up() -> None:
    # the normal-vector chain on a variable-density section (density ratio 8): its refined
    # points have σ̂ ≈ 0.0002, so GCV chose λ at the bottom of its range and the control
    # points over the knot spans without data (12 of 97) flew off to 6× the section's size
    # (measured before the fix: d% −3142, coverage −8.4, curve 2.4 from the truth; after:
    # 41.5 / 39.3, 0.006; SciPy's make_smoothing_spline ≈ 40)
    from scipy.spatial import cKDTree

    from curveflow.nodes.analyze.chains import run_chain
    from curveflow.nodes.analyze.cloud import analyze_cloud
    from curveflow.nodes.evaluate.deviation import deviation
    from curveflow.nodes.preprocess.order import order_points

    pts, ref = synth_cloud("variable_density", dim=2, n=400, noise=0.003, density_ratio=8.0,
                           seed=78900)
    idx, _ = order_points(pts.xyz)
    section = Points(pts.xyz[idx], ordered=True)
    (curve,), _ = run_chain(section, "normal_vector", analyze_cloud(section.xyz,
                                                                    stored_ordered=True))
    lo, hi = section.xyz.min(axis=0), section.xyz.max(axis=0)
    slack = 0.01 * float(np.linalg.norm(hi - lo))
    assert np.all(curve.control >= lo - slack) and np.all(curve.control <= hi + slack)
    line = curve.sample(4000)
    assert cKDTree(np.vstack(ref.branches)).query(line)[0].max() < 0.015
    d = deviation(line, list(ref.branches), section.xyz, [line])
    assert d["d_percent"] >= 35 and d["coverage_percent"] >= 35, d


def test_100k_points() -> None:
    pts, ref = synth_cloud("closed", dim=3, n=100_000, noise=SIGMA, ordered=True, seed=4)
    curve = fit_bspline(pts.xyz, closed=True)
    g = polyline_distance(_dense(curve), ref.branches).mean()
    assert g < 0.05 * polyline_distance(pts.xyz[::10], ref.branches).mean()


def test_duplicates_do_not_break_the_fit() -> None:
    pts, _ = synth_cloud("open", dim=2, n=1000, noise=SIGMA, ordered=True, seed=5)
    x = np.repeat(pts.xyz, 3, axis=0)  # every point three times
    base = fit_bspline(pts.xyz)
    dup = fit_bspline(x)
    np.testing.assert_allclose(dup.control, base.control)
    loop, _ = synth_cloud("closed", dim=2, n=1000, noise=SIGMA, ordered=True, seed=5)
    closed = fit_bspline(np.vstack([loop.xyz, loop.xyz[:1]]), closed=True)  # start repeated
    np.testing.assert_allclose(closed.control, fit_bspline(loop.xyz, closed=True).control)
    # distinct points that coincide later in the sequence are fine too
    x = np.vstack([pts.xyz, pts.xyz[::-1][1:]])  # there and back
    assert fit_bspline(x).dim == 2


@pytest.mark.parametrize("degree", [1, 2, 4, 5])
def test_other_degrees(degree: int) -> None:
    curve, _, d_percent, *_ = _scores("open", 3, degree=degree)
    assert curve.degree == degree and d_percent >= 80.0


def test_few_points() -> None:
    x = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.2], [3.0, 1.0]])
    curve = fit_bspline(x, smoothing="lsq")  # 4 points: one Bézier segment interpolates
    np.testing.assert_allclose(polyline_distance(x, [_dense(curve)]), 0.0, atol=1e-6)
    assert fit_bspline(x[:2], degree=1).degree == 1


def test_input_is_not_mutated() -> None:
    pts, _ = synth_cloud("open", dim=2, n=500, noise=SIGMA, ordered=True, seed=6)
    x = np.array(pts.xyz)
    before = x.copy()
    fit_bspline(x)
    np.testing.assert_array_equal(x, before)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"degree": 0}, "degree must be between 1 and 5"),
    ({"degree": 6}, "degree must be between 1 and 5"),
    ({"smoothing": "spline"}, "smoothing must be 'auto' or 'lsq'"),
    ({"tolerance": 0.0}, "tolerance must be > 0"),
    ({"noise": -1.0}, "noise must be ≥ 0"),
    ({"n_control": 3}, "n_control must be between 4"),
    ({"n_control": 400, "smoothing": "lsq"},
     r"n_control must be between 4 \(degree \+ 1\) and 300"),
])
def test_bad_arguments(kwargs: dict, message: str) -> None:
    pts, _ = synth_cloud("open", dim=2, n=300, noise=SIGMA, ordered=True, seed=0)
    with pytest.raises(ValueError, match=message):
        fit_bspline(pts.xyz, **kwargs)


def test_bad_points() -> None:
    with pytest.raises(ValueError, match="at least 4 distinct points"):
        fit_bspline(np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [2.0, 0.0]]))
    with pytest.raises(ValueError, match=r"\(n, 2\) or \(n, 3\)"):
        fit_bspline(np.zeros((10, 4)))
    with pytest.raises(ValueError, match="NaN"):
        fit_bspline(np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0], [3.0, 1.0]]))


# --- sampling ------------------------------------------------------------------------


def test_sample_curve_by_count_and_spacing() -> None:
    pts, _ = synth_cloud("smooth_joints", dim=3, n=2000, noise=SIGMA, ordered=True, seed=0)
    curve = fit_bspline(pts.xyz)
    length = curve.length(50_000)
    s = sample_curve(curve, count=101)
    steps = np.linalg.norm(np.diff(s, axis=0), axis=1)
    np.testing.assert_allclose(steps, length / 100, rtol=1e-3)
    a, b = curve.domain
    np.testing.assert_allclose(s[[0, -1]], curve.evaluate(np.array([a, b])))
    s = sample_curve(curve, spacing=0.01)
    assert len(s) == round(length / 0.01) + 1
    with pytest.raises(ValueError, match="exactly one of count"):
        sample_curve(curve)


# --- nodes ---------------------------------------------------------------------------


def _run(spec, inputs: dict, **params):
    return spec.run(spec.params(**params), **inputs)


def test_fit_node_on_points_keeps_frame_and_closed_flag() -> None:
    pts, ref = synth_cloud("closed", dim=2, n=2000, noise=SIGMA, ordered=True, seed=0)
    frame = Frame(np.array([1.0, 2.0, 3.0]), np.array([1.0, 0.0, 0.0]),
                  np.array([0.0, 0.0, 1.0]))
    pts = pts.with_xyz(pts.xyz, frame=frame)
    out = _run(fit_nodes.fit_bspline_node, {"points": pts})["curves"]
    assert isinstance(out, list) and len(out) == 1
    curve = out[0]
    assert curve.closed and curve.frame is frame
    assert polyline_distance(_dense(curve), ref.branches).mean() < 0.005
    opened = _run(fit_nodes.fit_bspline_node, {"points": pts}, closed=False)["curves"][0]
    assert not opened.closed
    sampled = _run(fit_nodes.curve_sample, {"curve": curve}, count=50)["points"]
    assert isinstance(sampled, Points) and len(sampled) == 50
    assert sampled.ordered and sampled.closed and sampled.frame is frame
    spaced = _run(fit_nodes.curve_sample, {"curve": curve}, spacing=0.05)["points"]
    assert len(spaced) == round(curve.length() / 0.05)


def test_fit_node_on_skeleton_fits_each_branch() -> None:
    _, ref = synth_cloud("branching", dim=3, n=2000, noise=SIGMA, seed=0)
    # a coarse copy of the true skeleton, plus a 2-vertex branch and a closed loop
    branches = [b[::200] for b in ref.branches]
    loop = 0.2 * np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 41)),
                                  np.sin(np.linspace(0, 2 * np.pi, 41)), np.zeros(41)])
    loop[-1] = loop[0]
    short = np.vstack([branches[0][0], branches[0][0] + [0.1, 0.0, 0.0]])
    nodes = np.vstack([ref.nodes, short[1], loop[0]])
    skel = Skeleton(nodes, (*branches, short, loop),
                    np.vstack([ref.edges, [[0, len(ref.nodes)], [len(ref.nodes) + 1] * 2]]))
    curves = _run(fit_nodes.fit_bspline_node, {"points": skel})["curves"]
    assert len(curves) == len(skel.branches)
    assert [c.closed for c in curves] == [False] * 4 + [True]
    assert curves[3].degree == 1  # two vertices: a line
    for curve, branch in zip(curves[:3], ref.branches):
        assert polyline_distance(_dense(curve), [branch]).max() < 0.01
    r = np.linalg.norm(curves[4].sample(2000), axis=1)
    assert np.abs(r - 0.2).max() < 0.01


def test_fit_node_errors() -> None:
    pts, _ = synth_cloud("open", dim=2, n=500, noise=SIGMA, ordered=False, seed=0)
    with pytest.raises(ValueError, match=r"ordered points.*preprocess\.order"):
        _run(fit_nodes.fit_bspline_node, {"points": pts})
    few = Points(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]]), ordered=True)
    with pytest.raises(ValueError, match=r"fit\.bspline: .*at least 4 distinct points"):
        _run(fit_nodes.fit_bspline_node, {"points": few})
    with pytest.raises(ValidationError, match="n_control must be ≥ degree"):
        fit_nodes.fit_bspline_node.params(degree=3, n_control=3)
    with pytest.raises(ValidationError):
        fit_nodes.fit_bspline_node.params(degree=6)
    with pytest.raises(ValidationError):
        fit_nodes.fit_bspline_node.params(tolerance=0.0)


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("kind", ["gcv", "sigma", "per_point"])
def test_the_trace_by_the_factor_of_its_matrix_is_the_trace_of_the_solve(
        closed: bool, kind: str) -> None:
    # tr((A + λP)⁻¹ M) as ‖U⁻ᵀL‖²_F (M = LLᵀ) against solving for (A + λP)⁻¹M; a
    # singular BᵀB (control points without points under them) falls back to the solve
    rng = np.random.default_rng(11)
    length, m = 3.0, 40
    u = np.sort(rng.uniform(0.0, length, 300))
    x = np.column_stack([u, 0.4 * np.sin(2.0 * u)]) + rng.normal(0.0, 0.02, (300, 2))
    sig2 = (0.02 * (0.5 + u / length)) ** 2
    t = np.arange(-3, m + 4) * (length / m) if closed else uniform_knots(m, 3, length, False)
    for gap in (False, True):
        keep = (u < 1.2) | (u > 1.8) if gap else np.ones(len(u), bool)
        variance = {"gcv": None, "sigma": 0.02**2, "per_point": sig2[keep]}[kind]
        system = Normal.build(design(u[keep], t, 3, m, closed), x[keep], penalty(m, closed),
                              closed, variance)
        assert (system.root is None) == gap
        mat = system.a_dense if variance is None else system.a_noise
        for lam in (1e-3, 1.0, 1e3):
            cb = system._factor(lam)
            exact = float(np.trace(system._solve(cb, mat)))
            assert system._trace(cb, mat) == pytest.approx(exact, rel=1e-11)


def test_total_turning_of_polylines() -> None:
    from curveflow.nodes.geometry import total_turning

    th = np.linspace(0.0, 2 * np.pi, 2001)
    circle = np.column_stack([np.cos(th), np.sin(th)])
    assert total_turning(circle) == pytest.approx(2 * np.pi, rel=1e-3)
    assert total_turning(circle[:-1], closed=True) == pytest.approx(2 * np.pi, rel=1e-3)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert total_turning(square) == pytest.approx(np.pi)
    assert total_turning(square, closed=True) == pytest.approx(2 * np.pi)
    line = np.column_stack([np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)])
    assert total_turning(line) == pytest.approx(0.0, abs=1e-7)
    assert total_turning(line[:1]) == 0.0


def test_an_ogees_curvature_jumps_get_their_own_knot_spans() -> None:
    # fresh ogee 94584 (σ = 0.03, n = 2000): Trend's skeleton scores 86.5; with a knot
    # span per 45° its spline had 8 control points for 30 vertices and waves 0.013 high
    # between the knots, where the arcs' curvature jumps (76.9); per 30°, 10: 84.5
    from curveflow.nodes.evaluate.deviation import deviation
    from curveflow.nodes.fit.bspline.skeleton import fit_skeleton
    from curveflow.nodes.methods.trend.skeleton import trend_skeleton

    pts, ref = synth_cloud("smooth_joints", n=2000, noise=0.03, ordered=True, seed=94584,
                           shape_seed=94584)
    sk = trend_skeleton(pts.xyz, ordered=True)
    (curve,) = fit_skeleton(sk.branches, sk.edges)
    line = curve.sample(4000)
    assert deviation(line, ref.branches, pts.xyz, [line])["d_percent"] >= 83


def test_a_coarse_skeleton_gets_a_knot_span_per_30_degrees_of_turning() -> None:
    # a Trend skeleton at σ = 0.04 holds 25 vertices for an ogee turning 190°: the
    # default m = n/4 = 6 left two knot spans of ~100° across its arcs and the spline
    # cut them (d% 60.5 against the skeleton's 84.5, fresh shape 89345); ⌈190°/30°⌉ = 7
    # spans, 10 control points: d% 83.7 (with 45° spans, 8: 78.0)
    from curveflow.nodes.evaluate.deviation import deviation
    from curveflow.nodes.fit.bspline.curve import SPAN_TURN, turning_control
    from curveflow.nodes.fit.bspline.skeleton import fit_skeleton
    from curveflow.nodes.geometry import total_turning
    from curveflow.nodes.methods.trend.skeleton import trend_skeleton

    pts, ref = synth_cloud("smooth_joints", n=2000, noise=0.04, ordered=True, seed=89345,
                           shape_seed=89345)
    sk = trend_skeleton(pts.xyz, ordered=True)
    (branch,) = sk.branches
    default = fit_bspline(branch, outliers=False)
    assert SPAN_TURN == 30.0
    assert len(default.control) == 6 and turning_control(default, len(branch)) == 10
    (curve,) = fit_skeleton(sk.branches, sk.edges)
    turn = np.degrees(total_turning(curve.sample(2048)))
    assert len(curve.control) - curve.degree >= np.ceil(turn / SPAN_TURN)
    line = curve.sample(2000)
    assert deviation(line, ref.branches, pts.xyz, [line])["d_percent"] >= 75
    # a fine skeleton has its spans already: fitted once, as before
    pts, _ = synth_cloud("smooth_joints", n=2000, noise=0.02, ordered=True, seed=0)
    (branch,) = trend_skeleton(pts.xyz, ordered=True).branches
    assert turning_control(fit_bspline(branch, outliers=False), len(branch)) is None
