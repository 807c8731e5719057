"""plot.overlay and plot.grid: PNG written atomically, right size, not blank."""

from __future__ import annotations

import os

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")

from curveflow.graph.ports import Files  # noqa: E402
from curveflow.nodes.plot.nodes import grid, overlay  # noqa: E402
from curveflow.nodes.types import Curve, Frame, Metrics, Points, Skeleton  # noqa: E402


def _png(path):
    from matplotlib.image import imread

    assert os.path.isfile(path)
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    img = imread(path)
    return img


def _not_blank(img, min_colour=0.002):
    rgb = img[..., :3]
    assert rgb.std() > 0.02  # something drawn
    coloured = (rgb.max(axis=2) - rgb.min(axis=2)) > 0.15  # the deviation colours
    assert coloured.mean() > min_colour


def _arc(n=2000, noise=0.01, seed=0):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, np.pi, n)
    return np.column_stack([np.cos(t), np.sin(t)]) + rng.normal(0, noise, (n, 2))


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
    assert img.shape[:2] == (600, 800)
    _not_blank(img)
    assert [p.name for p in tmp_path.iterdir()] == ["o.png"]  # no temp file left


def test_overlay_3d_curve_without_reference_and_large_cloud(tmp_path):
    rng = np.random.default_rng(1)
    frame = Frame([5, 0, 0], [0, 1, 0], [0, 0, 1])
    cloud = Points(np.column_stack([rng.uniform(0, 10, 200_000), _arc(200_000, 0.02)]))
    knots = np.array([0, 0, 0, 0, 1, 1, 1, 1.0])
    curve = Curve(knots, np.array([[-1, 0], [-1, 1.33], [1, 1.33], [1, 0.0]]), 3, frame=frame)
    out = overlay.run(overlay.params(path=str(tmp_path / "sub" / "o3.png")), input=cloud,
                      result=curve)
    img = _png(out["files"].paths[0])
    assert img.shape[:2] == (900, 1200)
    _not_blank(img, 0.0005)


def test_grid_of_panels(tmp_path):
    t = np.linspace(0, np.pi, 100)
    ref = Points(np.column_stack([np.cos(t), np.sin(t)]), ordered=True)
    clouds = [Points(_arc(1000, s, seed=k)) for k, s in enumerate((0.01, 0.03))]
    results = []
    for c in clouds:
        results += [Points(ref.xyz + 0.005, ordered=True), Points(c.xyz[::10]),
                    Skeleton(np.array([[-1, 0.0], [1, 0]]), (ref.xyz,), np.array([[0, 1]]))]
    inputs = [clouds[0]] * 3 + [clouds[1]] * 3
    labels = [f"{d} / {m}" for d in ("open", "noisy") for m in ("normals", "gravity", "trend")]
    mets = [Metrics({"d_percent": 50.0 + k}) for k in range(6)]
    out = grid.run(grid.params(path=str(tmp_path / "g.png"), columns=3, panel=200,
                               title="comparison"),
                   inputs=inputs, results=results, references=[ref], labels=labels,
                   metrics=mets)
    img = _png(out["files"].paths[0])
    assert img.shape[:2] == (2 * 200 + 60, 3 * 200)
    _not_blank(img)
    with pytest.raises(ValueError, match="labels"):
        grid.run(grid.params(path=str(tmp_path / "x.png")), inputs=inputs, results=results,
                 labels=["a", "b"])
    assert not (tmp_path / "x.png").exists()
