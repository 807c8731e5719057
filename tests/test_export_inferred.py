"""Measured vs inferred, end to end: the stretch Trend's bridge inferred across an
occlusion gap stays flagged through fit.bspline, into the curve's inferred intervals,
the fit's stats, the exported layers and the plot."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curveflow.nodes.export.geometry import export_items
from curveflow.nodes.fit.bspline import inferred_intervals
from curveflow.nodes.fit.nodes import fit_bspline_node
from curveflow.nodes.methods.trend_nodes import trend_node
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.types import Curve, Points, Skeleton


def _holed(kind: str, seed: int, at: float, hole: float = 0.15):
    """A synthetic cloud with a hole of radius ``hole`` cut at a fraction ``at`` along
    its reference curve (an occlusion gap of ≈ 2 × hole)."""
    pts, ref = synth_cloud(kind, dim=2, n=3000, noise=0.005, seed=seed)
    line = ref.branches[0]
    c = line[int(at * (len(line) - 1))]
    return Points(pts.xyz[np.linalg.norm(pts.xyz - c, axis=1) > hole]), c


def _run(cloud: Points, bridge: float, label: str = "section_001_at_1.00m"):
    trend = trend_node.run(trend_node.params(bridge=bridge), points=cloud)
    fit = fit_bspline_node.run(fit_bspline_node.params(), points=trend["skeleton"],
                               label=label)
    return trend, fit


@pytest.mark.parametrize(("kind", "seed", "at"), [("closed", 0, 1 / 3), ("closed", 5, 0.9),
                                                  ("open", 3, 0.5)])
def test_bridged_gap_reaches_the_curves_as_an_inferred_interval(kind, seed, at):
    """The curve's inferred interval covers the gap and only the gap: its points have
    no cloud point near, the measured rest lies on the cloud; the inferred length is
    the bridge's, within the fit's smoothing (10 %)."""
    cloud, centre = _holed(kind, seed, at)
    trend, fit = _run(cloud, bridge=0.5)
    skel: Skeleton = trend["skeleton"]
    assert skel.inferred and sum(f.sum() for f in skel.inferred) > 0
    bridged = trend["stats"]["bridged_length"]
    assert 0.25 <= bridged <= 0.5
    curves: list[Curve] = fit["curves"]
    with_gap = [c for c in curves if len(c.inferred)]
    assert len(with_gap) == 1
    (curve,) = with_gap
    tree = cKDTree(cloud.xyz)
    a, b = curve.domain
    u = np.linspace(a, b, 4001)
    pts = curve.evaluate(u)
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    far = tree.query(pts)[0] > 0.03  # parameters where the cloud is missing
    inside = curve.is_inferred(u)
    assert far.any() and not (far & ~inside).any()  # every gap parameter is inferred
    # …and most of what is inferred is the gap (the bridge starts where Trend trimmed
    # the free ends, a little before the gap: measured ≤ 36 % on six clouds)
    assert step[(inside & ~far)[:-1]].sum() <= 0.5 * curve.inferred_length()
    assert curve.inferred_length() == pytest.approx(bridged, rel=0.1)
    stats = fit["stats"]
    assert stats["inferred_length"] == pytest.approx(curve.inferred_length())
    assert stats["measured_length"] == pytest.approx(
        sum(c.length() for c in curves) - stats["inferred_length"])
    # the curves carry the provenance: the chain and the section
    assert curve.meta["chain"] == ["method.trend", "fit.bspline"]
    assert curve.meta["section"] == "section_001_at_1.00m"
    # the fit's skeleton flags the same stretch, per segment
    sk = fit["skeleton"]
    assert sk.inferred
    seg = [np.linalg.norm(np.diff(br, axis=0), axis=1)[f].sum()
           for br, f in zip(sk.branches, sk.inferred)]
    assert sum(seg) == pytest.approx(stats["inferred_length"], rel=0.02)
    assert np.linalg.norm(curve.evaluate(curve.inferred.mean(axis=1)) - centre) < 0.1


def test_without_a_bridge_nothing_is_inferred():
    cloud, _ = _holed("closed", 0, 1 / 3)
    trend, fit = _run(cloud, bridge=0.0)
    assert trend["skeleton"].inferred == ()
    assert all(not len(c.inferred) for c in fit["curves"])
    assert fit["stats"]["inferred_length"] == 0.0
    assert fit["skeleton"].inferred == ()


def test_inferred_pieces_are_exported_on_their_own_layer(tmp_path):
    """The bridged curve is cut into measured and inferred pieces that meet end to
    end; the inferred piece is on '<section>_inferred'; a skeleton exported as is is
    cut the same way at its flagged segments."""
    cloud, _ = _holed("closed", 0, 1 / 3)
    trend, fit = _run(cloud, bridge=0.5)
    items = export_items(fit["curves"], fit["layers"], world=False)
    inferred = [it for it in items if it.inferred]
    assert len(inferred) == 1 and inferred[0].top == "section_001_at_1.00m_inferred"
    assert inferred[0].props["length"] == pytest.approx(fit["stats"]["inferred_length"],
                                                        rel=1e-3)
    assert all(it.props["section"] == "section_001_at_1.00m" for it in items)
    for it, nxt in itertools.pairwise(items):  # consecutive pieces share their end points
        if it.layer == nxt.layer:
            np.testing.assert_allclose(it.vertices()[-1], nxt.vertices()[0], atol=1e-9)
    sk_items = export_items([trend["skeleton"]], ["sec"], world=False)
    flagged = [it for it in sk_items if it.inferred]
    assert flagged and all(it.top == "sec_inferred" for it in flagged)
    total = sum(float(np.linalg.norm(np.diff(it.points, axis=0), axis=1).sum())
                for it in flagged)
    assert total == pytest.approx(trend["stats"]["bridged_length"], rel=1e-6)


def test_inferred_intervals_of_a_known_curve():
    """A straight cubic from x = 0 to 4 (parameter = x) fitted to vertices every 0.5
    with segments 2 → 4 inferred: the interval is [1, 2] exactly (to the grid)."""
    t = np.array([0, 0, 0, 0, 4, 4, 4, 4.0])
    ctrl = np.column_stack([np.linspace(0, 4, 4), np.zeros(4)])
    curve = Curve(t, ctrl, 3)
    verts = np.column_stack([np.arange(0, 4.01, 0.5), np.zeros(9)])
    flags = np.zeros(8, bool)
    flags[2:4] = True
    np.testing.assert_allclose(inferred_intervals(curve, verts, flags), [[1.0, 2.0]],
                               atol=4 / 2048)
    flags[6:] = True  # a second run, to the end
    np.testing.assert_allclose(inferred_intervals(curve, verts, flags),
                               [[1.0, 2.0], [3.0, 4.0]], atol=4 / 2048)
    assert inferred_intervals(curve, verts, np.zeros(8, bool)).shape == (0, 2)


def test_inferred_intervals_across_the_seam_of_a_closed_curve():
    """A periodic circle fitted to 40 vertices with the four segments around the
    vertex at the curve's seam (parameter 0) inferred: the run is split at the seam
    into one interval at each end of the domain, of the right total length."""
    from curveflow.nodes.fit.bspline import fit_bspline

    a = np.linspace(0, 2 * np.pi, 40, endpoint=False) + 0.3
    verts = np.column_stack([np.cos(a), np.sin(a)])
    curve = fit_bspline(verts, closed=True)
    lo, hi = curve.domain
    k = int(np.argmin(np.linalg.norm(verts - curve.evaluate(np.array([lo]))[0], axis=1)))
    k = k if 2 <= k <= 37 else pytest.skip("seam at the array end")
    loop = np.vstack([verts, verts[:1]])  # a loop repeats its first vertex
    flags = np.zeros(40, bool)
    flags[k - 2: k + 2] = True  # vertices k − 2 → k + 2, across the seam
    iv = inferred_intervals(curve, loop, flags)
    assert len(iv) == 2
    np.testing.assert_allclose([iv[0, 1], iv[1, 0]], [hi, lo])
    length = sum(np.linalg.norm(np.diff(curve.evaluate(np.linspace(x, y, 500)), axis=0),
                                axis=1).sum() for x, y in iv)
    assert length == pytest.approx(4 * 2 * np.sin(np.pi / 40), rel=0.02)


def test_export_lengths_table_and_summary(tmp_path):
    """export.lengths: one row per section (the first level of the layer paths), the
    measured and inferred length of its pieces; the report's first line (the run
    summary) names every section with an inferred stretch."""
    from curveflow.nodes.export.nodes import export_lengths

    cloud, _ = _holed("closed", 0, 1 / 3)
    _, gap = _run(cloud, 0.5, label="sec_a")
    _, whole = _run(_holed("closed", 0, 1 / 3, hole=0.0)[0], 0.5, label="sec_b")
    curves = gap["curves"] + whole["curves"]
    layers = gap["layers"] + whole["layers"]
    out = export_lengths.run(export_lengths.params(path=str(tmp_path / "l.md"),
                                                   csv_path=str(tmp_path / "l.csv")),
                             curves=curves, layers=layers)
    report = out["report"]
    a, b = report["sections"]["sec_a"], report["sections"]["sec_b"]
    assert a["inferred_length"] == pytest.approx(gap["stats"]["inferred_length"], rel=1e-3)
    assert a["measured_length"] == pytest.approx(gap["stats"]["measured_length"], rel=1e-3)
    assert a["inferred_pieces"] == 1 and b["inferred_length"] == 0.0
    head = report.summary()
    assert head.startswith(f"inferred {a['inferred_length']:.2f} m of ")
    assert "in 1 of 2 section(s): sec_a " in head and "sec_b" not in head
    md = (tmp_path / "l.md").read_text().splitlines()
    assert md[0] == ("| section | measured (m) | inferred (m) | inferred % | "
                     "inferred pieces |")
    assert md[2].startswith("| sec_a | ") and md[3].startswith("| sec_b | ")
    assert (tmp_path / "l.csv").read_text().startswith("section,measured (m),")


def test_run_report_json_gives_the_length_per_section(tmp_path, capsys):
    """``curveflow run --report``: a node's Report output (export.lengths' measured and
    inferred length per section) is in its entry of the JSON report, in full; the run
    table shows its first line."""
    import json

    from curveflow.cli import main

    graph = {"curveflow": 1, "name": "lengths", "nodes": {
        "cloud": {"type": "synth.cloud", "params": {"kind": "closed", "n": 1500,
                                                    "noise": 0.005}},
        "trend": {"type": "method.trend", "params": {"bridge": 0.5},
                  "inputs": {"points": "cloud.points"}},
        "curves": {"type": "fit.bspline", "inputs": {"points": "trend.skeleton"}},
        "lengths": {"type": "export.lengths", "params": {"path": "lengths.md"},
                    "inputs": {"curves": "curves.curves", "layers": "curves.layers"}}}}
    (tmp_path / "g.json").write_text(json.dumps(graph))
    rc = main(["run", str(tmp_path / "g.json"), "--no-cache", "--report",
               str(tmp_path / "r.json")])
    assert rc == 0
    assert "inferred 0.00 m of " in capsys.readouterr().out
    nodes = json.loads((tmp_path / "r.json").read_text())["nodes"]
    report = nodes["lengths"]["reports"]["report"]
    sections = report["data"]["sections"]
    assert list(sections) == ["curve"]
    assert sections["curve"]["measured_length"] == pytest.approx(
        report["data"]["measured_length"]) and sections["curve"]["inferred_length"] == 0
    assert report["text"].splitlines()[1].startswith("curve: measured ")
    assert "reports" not in nodes["trend"]
