"""plot.overlay and plot.grid: PNGs written atomically, and pictures a person can read:
legends, units, titles that fit their panels, no blank bands, flat clouds in their
plane, inferred stretches dashed."""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")

from curveflow.graph.errors import InputError  # noqa: E402
from curveflow.graph.ports import Files  # noqa: E402
from curveflow.nodes.plot.draw import distance_to, drawable, view_of  # noqa: E402
from curveflow.nodes.plot.grid import grid_figure  # noqa: E402
from curveflow.nodes.plot.nodes import grid, overlay  # noqa: E402
from curveflow.nodes.plot.overlay import overlay_figure  # noqa: E402
from curveflow.nodes.types import Curve, Frame, Metrics, Points, Skeleton  # noqa: E402


def _png(path):
    from matplotlib.image import imread

    assert os.path.isfile(path)
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    return imread(path)


def _not_blank(img, min_colour=0.002):
    rgb = img[..., :3]
    assert rgb.std() > 0.02  # something drawn
    coloured = (rgb.max(axis=2) - rgb.min(axis=2)) > 0.15  # the result / distance colours
    assert coloured.mean() > min_colour


def _blank_rows(img) -> float:
    """Share of image rows that are white from edge to edge."""
    return float(np.mean((img[..., :3] > 0.99).all(axis=(1, 2))))


def _arc(n=2000, noise=0.01, seed=0):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, np.pi, n)
    return np.column_stack([np.cos(t), np.sin(t)]) + rng.normal(0, noise, (n, 2))


def _arc_curve(frame=None, inferred=()) -> Curve:
    """A cubic Bézier close to the unit half circle (from (1, 0) to (−1, 0))."""
    knots = np.array([0, 0, 0, 0, 1, 1, 1, 1.0])
    ctrl = np.array([[1, 0], [1, 1.33], [-1, 1.33], [-1, 0.0]])
    return Curve(knots, ctrl, 3, frame=frame, inferred=np.reshape(inferred, (-1, 2)))


def _texts(fig) -> list[str]:
    return [t.get_text() for t in fig.findobj(matplotlib.text.Text)]


def _legend_labels(fig) -> list[str]:
    return [t.get_text() for leg in fig.legends for t in leg.get_texts()]


def _dashed_lines(fig) -> list:
    """The dashed lines drawn in the plots (not the legend's)."""
    return [ln for ax in fig.axes for ln in ax.get_lines()
            if ln.get_linestyle() not in ("-", "None", "")]


def test_overlay_2d_with_reference_and_metrics(tmp_path):
    cloud = Points(_arc())
    t = np.linspace(0, np.pi, 200)
    ref = Points(np.column_stack([np.cos(t), np.sin(t)]), ordered=True)
    res = Points(ref.xyz * 1.003, ordered=True)
    out = overlay.run(overlay.params(path=str(tmp_path / "o.png"), title="arc", width=800,
                                     height=600),
                      input=cloud, result=res, reference=ref,
                      metrics=Metrics({"d_percent": 80.0}, "normals"))
    assert isinstance(out["files"], Files)
    (path,) = out["files"].paths
    assert os.path.isabs(path) and path == str(tmp_path / "o.png")
    img = _png(path)
    assert img.shape[:2] == (600, 800)  # a given height is kept
    _not_blank(img)
    assert [p.name for p in tmp_path.iterdir()] == ["o.png"]  # no temp file left


def test_overlay_legend_units_and_no_blank_bands(tmp_path):
    """A legend naming input, result and reference; the colour bar is the input's
    distance to the fitted curve with its unit; the height follows the drawing, so no
    band of the image is blank."""
    cloud = Points(_arc(noise=0.02))
    ref = Points(np.column_stack([np.cos(np.linspace(0, np.pi, 300)),
                                  np.sin(np.linspace(0, np.pi, 300))]), ordered=True)
    fig = overlay_figure(cloud, _arc_curve(), ref, units="m")
    labels = _legend_labels(fig)
    assert any(s.startswith("input cloud (2,000 points)") for s in labels)
    assert "result (measured)" in labels and "reference (ground truth)" in labels
    bar = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(bar) == 1
    assert bar[0].get_ylabel() == "distance of each input point to the fitted curve (mm)"
    # the colours are the distances: the scale ends near the 98th percentile of |r|
    d = distance_to(drawable(_arc_curve()), cloud.xyz) * 1000
    assert bar[0].get_ylim()[1] == pytest.approx(np.percentile(d, 98), rel=1e-6)
    out = overlay.run(overlay.params(path=str(tmp_path / "o.png"), width=1000),
                      input=cloud, result=_arc_curve(), reference=ref)
    img = _png(out["files"].paths[0])
    assert img.shape[1] == 1000 and 350 < img.shape[0] < 900  # a half circle: wide
    assert _blank_rows(img) < 0.08
    # units="" drops the parentheses; other units are kept as given
    fig = overlay_figure(cloud, _arc_curve(), units="ft")
    assert "distance of each input point to the fitted curve (ft)" in _texts(fig)
    assert "x (ft)" in _texts(fig)


def test_overlay_of_a_section_in_utm_coordinates_reads_in_full():
    """A section at eastings ≈ 5·10⁵, northings ≈ 4·10⁶ m: the ticks are the
    coordinates a surveyor reads (512345.3), with no offset or exponent text to add
    (matplotlib's default drew "+5.1234e5" and ticks 5.3)."""
    off = np.array([512345.0, 4123456.0])
    cloud = Points(_arc(noise=0.02) * 0.4 + off)
    curve = _arc_curve()
    curve = Curve(curve.knots, curve.control * 0.4 + off, curve.degree)
    fig = overlay_figure(cloud, curve, units="m")
    fig.canvas.draw()
    ax = fig.axes[0]
    for axis, lo in ((ax.xaxis, off[0] - 1), (ax.yaxis, off[1] - 1)):
        assert axis.get_major_formatter().get_offset() == ""
        ticks = [t.get_text() for t in axis.get_ticklabels() if t.get_text()]
        assert ticks and all(float(t.replace("−", "-")) > lo for t in ticks), ticks


def test_flat_3d_cloud_is_drawn_in_its_plane_only():
    """A vertical section 5 m along x, as 3D points: one panel in its plane (u along y,
    v = z), not three squashed projections."""
    rng = np.random.default_rng(2)
    xy = _arc(3000, 0.01)
    xyz = np.column_stack([5 + rng.normal(0, 0.01, len(xy)), xy])
    view = view_of(xyz)
    assert view.flat
    np.testing.assert_allclose(np.abs(view.frame.normal), [1, 0, 0], atol=1e-3)
    np.testing.assert_allclose(view.frame.v, [0, 0, 1], atol=1e-3)  # up stays up
    assert view.labels == ("y", "z")
    # axes named y and z read the world's y and z, not distances from the centroid
    # (to within the plane's tilt from x = const: 1e-3 rad at x = 5)
    np.testing.assert_allclose(view.project(xyz + [0, 0, 2.0]), xy + [0, 2.0], atol=0.01)
    fig = overlay_figure(Points(xyz), _arc_curve(Frame([5, 0, 0], [0, 1, 0], [0, 0, 1])))
    plots = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(plots) == 1
    assert plots[0].get_xlabel() == "y (m)" and plots[0].get_ylabel() == "z (m)"
    assert "best-fit plane" in plots[0].get_title(loc="left")


def test_3d_cloud_gets_its_plane_and_a_side_view(tmp_path):
    """A helix-like 3D cloud that is not flat: plane view plus a side view across it;
    a big cloud is subsampled and says so."""
    rng = np.random.default_rng(1)
    t = rng.uniform(0, np.pi, 200_000)
    xyz = np.column_stack([np.cos(t), np.sin(t), 0.4 * t]) + rng.normal(0, 0.02, (len(t), 3))
    s = np.linspace(0, np.pi, 400)
    res = Points(np.column_stack([np.cos(s), np.sin(s), 0.4 * s]), ordered=True)
    assert not view_of(xyz).flat
    fig = overlay_figure(Points(xyz), res)
    plots = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(plots) == 2 and plots[1].get_ylabel() == "across the plane (m)"
    assert any("200,000 points, 50,000 drawn" in s for s in _legend_labels(fig))
    out = overlay.run(overlay.params(path=str(tmp_path / "sub" / "o3.png")),
                      input=Points(xyz), result=res)
    img = _png(out["files"].paths[0])
    assert img.shape[1] == 1200
    _not_blank(img, 0.0005)
    assert _blank_rows(img) < 0.08


def test_inferred_stretches_are_dashed_with_a_legend():
    """Curve.inferred intervals and Skeleton.inferred flags are drawn dashed, with a
    legend entry, and the inferred length is in the title."""
    cloud = Points(_arc())
    bridged = _arc_curve(inferred=[[0.4, 0.6]])
    draw = drawable(bridged)
    assert draw.has_inferred
    truth = np.linalg.norm(np.diff(bridged.evaluate(np.linspace(0.4, 0.6, 2001)), axis=0),
                           axis=1).sum()
    assert draw.inferred_length() == pytest.approx(truth, rel=1e-4)
    fig = overlay_figure(cloud, bridged)
    assert len(_dashed_lines(fig)) == 1
    assert "result, inferred (bridged or extrapolated, not measured)" in _legend_labels(fig)
    assert f"inferred {truth:.3g} m" in fig.get_suptitle()
    branch = np.column_stack([np.linspace(-1, 1, 11), np.zeros(11)])
    flags = np.zeros(10, bool)
    flags[3:5] = True
    skel = Skeleton(np.array([[-1, 0.0], [1, 0]]), (branch,), np.array([[0, 1]]),
                    inferred=(flags,))
    fig = overlay_figure(cloud, skel)
    (dash,) = _dashed_lines(fig)
    np.testing.assert_allclose(dash.get_xdata(), [-0.4, -0.2, 0.0])
    plain = overlay_figure(cloud, _arc_curve())
    assert not _dashed_lines(plain)
    assert not any("inferred" in s for s in _legend_labels(plain))


def _study_like(n_methods=3):
    """A methods × cases grid like the paper study: rows = methods, columns = cases,
    with 2D and 3D cases and metrics tagged with both."""
    rng = np.random.default_rng(4)
    t = np.linspace(0, np.pi, 100)
    cases = []
    for dim in (2, 3):
        ref_xyz = np.column_stack([np.cos(t), np.sin(t)] + ([0.3 * t] if dim == 3 else []))
        cloud = Points(ref_xyz[rng.integers(0, 100, 1500)] + rng.normal(0, 0.02, (1500, dim)))
        cases.append((f"smooth_joints/{dim}D", cloud, Points(ref_xyz, ordered=True)))
    methods = ["normals (improved)", "trend→gravity→spline", "gravity (paper)"][:n_methods]
    inputs, results, refs, mets = [], [], [], []
    for m in methods:
        for case, cloud, ref in cases:
            inputs.append(cloud)
            refs.append(ref)
            results.append(Points(ref.xyz + 0.01, ordered=True) if m != "gravity (paper)"
                           else Points(cloud.xyz[::5]))
            mets.append(Metrics({"d_percent": 91.234, "coverage_percent": 90.0,
                                 "hausdorff": 0.0123, "seconds": 1.5}, f"{case} {m}",
                                {"case": case, "method": m}))
    return inputs, results, refs, mets, methods


def test_grid_reads_like_a_table(tmp_path):
    """Row headers (methods) and column headers (cases) from the metrics' tags, one
    legend for the figure, short titles that fit inside their panels, 3D panels in
    their best-fit plane with a scale bar."""
    inputs, results, refs, mets, methods = _study_like()
    fig = grid_figure(inputs, results, refs, metrics=mets, columns=2, panel=220,
                      title="study")
    fig.canvas.draw()
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_ylabel() for ax in panels[::2]] == methods
    texts = _texts(fig)
    assert "smooth joints, 2D" in texts and "smooth joints, 3D" in texts
    assert panels[0].get_title() == "d% 91.2 · cov 90% · H 0.012"
    assert len(fig.legends) == 1
    labels = _legend_labels(fig)
    assert {"input cloud", "result (measured)", "result points",
            "reference (ground truth)"} <= set(labels)
    assert "3D panels are drawn in their cloud's best-fit plane" in \
        fig.legends[0].get_title().get_text()
    renderer = fig.canvas.get_renderer()
    for ax in panels:
        box, title = ax.get_window_extent(renderer), ax.title.get_window_extent(renderer)
        assert title.width <= box.width + 1  # the title fits its panel
    for a, b in itertools.pairwise(panels):  # no two titles overlap
        ta, tb = a.title.get_window_extent(renderer), b.title.get_window_extent(renderer)
        assert not ta.overlaps(tb)
    assert "0.5 m" in texts  # the scale bars: a quarter of the 2 m wide arc, rounded
    assert any(t == "3D" for t in texts)


def test_grid_of_panels_with_labels(tmp_path):
    """Without method/case tags each panel is titled with its label and metrics; the
    inferred length of a bridged result is in its title; the PNG is written."""
    t = np.linspace(0, np.pi, 100)
    ref = Points(np.column_stack([np.cos(t), np.sin(t)]), ordered=True)
    clouds = [Points(_arc(1000, s, seed=k)) for k, s in enumerate((0.01, 0.03))]
    results = []
    for c in clouds:
        results += [Points(ref.xyz + 0.005, ordered=True), Points(c.xyz[::10]),
                    Skeleton(np.array([[-1, 0.0], [1, 0]]), (ref.xyz,), np.array([[0, 1]]))]
    results[0] = _arc_curve(inferred=[[0.2, 0.3]])
    inputs = [clouds[0]] * 3 + [clouds[1]] * 3
    labels = [f"{d} / {m}" for d in ("open", "noisy") for m in ("normals", "gravity", "trend")]
    mets = [Metrics({"d_percent": 50.0 + k}) for k in range(6)]
    out = grid.run(grid.params(path=str(tmp_path / "g.png"), columns=3, panel=200,
                               title="comparison"),
                   inputs=inputs, results=results, references=[ref], labels=labels,
                   metrics=mets)
    img = _png(out["files"].paths[0])
    assert 3 * 200 <= img.shape[1] <= 3 * 200 + 40 and img.shape[0] >= 2 * 200
    _not_blank(img)
    fig = grid_figure(inputs, results, [ref], labels, mets, columns=3, panel=200)
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible()]
    assert titles[0].startswith("open / normals\nd% 50.0 · inferred 0.")
    assert titles[4] == "noisy / gravity\nd% 54.0"
    assert "result, inferred (bridged or extrapolated, not measured)" in _legend_labels(fig)


def test_plot_input_errors_name_the_field(tmp_path):
    inputs, results, refs, mets, _ = _study_like(1)
    with pytest.raises(InputError, match=r"labels: plot\.grid got 3 labels for 2") as err:
        grid.run(grid.params(path=str(tmp_path / "x.png")), inputs=inputs,
                 results=results, labels=["a", "b", "c"])
    assert "give one, or one per result" in str(err.value)
    with pytest.raises(InputError, match="row_labels: 3 labels for 1 rows"):
        grid.run(grid.params(path=str(tmp_path / "x.png"), columns=2,
                             row_labels=["a", "b", "c"]), inputs=inputs, results=results)
    with pytest.raises(InputError, match="cmap: 'nope' is not a Matplotlib colour map"):
        overlay.run(overlay.params(path=str(tmp_path / "x.png"), cmap="nope"),
                    input=inputs[0], result=results[0])
    assert not list(tmp_path.iterdir())
    # given headers replace the tags
    fig = grid_figure(inputs, results, refs, metrics=mets, columns=2,
                      row_labels=["mine"], column_labels=["left", "right"])
    assert fig.axes[0].get_ylabel() == "mine"
    assert {"left", "right"} <= set(_texts(fig))
