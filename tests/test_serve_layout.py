"""The layered layout shared by the canvas and ``curveflow graph --format png|svg``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from curveflow.graph import Graph
from curveflow.graph.layout import _crossings, _isotonic, layered_layout

REPO = Path(__file__).resolve().parents[1]


def _doc(name: str) -> dict:
    return json.loads((REPO / "graphs" / name).read_text())


@pytest.mark.parametrize("name", ["paper/study.json", "hbim/vault_synthetic.json",
                                  "paper/trend_gravity_bspline.json"])
def test_wires_run_left_to_right_and_boxes_never_overlap(name) -> None:
    lay = layered_layout(_doc(name)["nodes"])
    for w in lay.wires:
        a, b = lay.boxes[w.source], lay.boxes[w.target]
        assert a.x + a.width < b.x, (w.source, w.target)
        xs = [p[0] for p in w.points]
        assert xs == sorted(xs)
        assert w.points[0] == a.port("out", w.source_port)
        assert w.points[-1] == b.port("in", w.target_port)
    boxes = list(lay.boxes.values())
    for i, p in enumerate(boxes):
        for q in boxes[i + 1:]:
            apart = (p.x + p.width <= q.x or q.x + q.width <= p.x or
                     p.y + p.height <= q.y or q.y + q.height <= p.y)
            assert apart, (p.id, q.id)
    assert all(b.y >= 0 and b.x >= 0 for b in boxes)


def test_every_port_has_a_row_and_ports_keep_their_spec_order() -> None:
    lay = layered_layout(_doc("hbim/vault_synthetic.json")["nodes"])
    fig = lay.boxes["figure"]
    assert list(fig.inputs) == ["inputs", "results", "references", "labels", "metrics"]
    ys = [dy for dy, _ in fig.inputs.values()]
    assert ys == sorted(ys) and ys[-1] < fig.height
    assert fig.inputs["inputs"][1] == "Points"


def test_crossings_are_reduced_to_none_where_possible() -> None:
    # a → (c, d) and b → (c, d) crossed in the document's order: (b0→c1, b1→c0)
    nodes = {
        "a": {"type": "value.number"}, "b": {"type": "value.number"},
        "y": {"type": "value.add", "inputs": {"value": "b.value"}},
        "x": {"type": "value.add", "inputs": {"value": "a.value"}},
    }
    lay = layered_layout(nodes)
    assert (lay.boxes["a"].y < lay.boxes["b"].y) == (lay.boxes["x"].y < lay.boxes["y"].y)


def test_fenwick_crossing_count_matches_brute_force() -> None:
    import itertools
    import random

    rnd = random.Random(3)
    for _ in range(50):
        edges = [(rnd.randint(0, 6), rnd.randint(0, 6)) for _ in range(rnd.randint(0, 12))]
        brute = sum(1 for (a, b), (c, d) in itertools.combinations(edges, 2)
                    if (a - c) * (b - d) < 0)
        assert _crossings(edges) == brute


def test_isotonic_regression_is_monotone_and_optimal_on_a_pair() -> None:
    assert _isotonic([3.0, 1.0], [1.0, 1.0]) == [2.0, 2.0]
    z = _isotonic([5, 1, 4, 2, 8], [1, 1, 1, 1, 1])
    assert z == sorted(z)


def test_saved_ui_positions_are_kept() -> None:
    doc = _doc("paper/trend_gravity_bspline.json")
    doc["nodes"]["trend"]["ui"] = {"x": 999, "y": 7, "colour": "red"}
    doc["nodes"]["spline"]["ui"] = {"x": "left"}  # not a position
    lay = layered_layout(doc["nodes"])
    assert (lay.boxes["trend"].x, lay.boxes["trend"].y, lay.boxes["trend"].saved) == (999, 7, True)
    assert not lay.boxes["spline"].saved


def test_a_draft_with_unknown_types_and_cycles_still_lays_out() -> None:
    nodes = {"a": {"type": "no.such", "inputs": {"x": "b.y"}},
             "b": {"type": "value.add", "inputs": {"value": "a.out"}}, "c": 3}
    lay = layered_layout(nodes)
    assert set(lay.boxes) == {"a", "b", "c"}
    assert "x" in lay.boxes["a"].inputs


@pytest.mark.parametrize("fmt", ["png", "svg"])
def test_curveflow_graph_draws_the_layout_with_port_names(tmp_path, fmt) -> None:
    out = tmp_path / f"vault.{fmt}"
    subprocess.run([sys.executable, "-m", "curveflow.cli", "graph", "--format", fmt, "--out",
                    str(out), "--cache-dir", str(tmp_path / "cache"),
                    str(REPO / "graphs" / "hbim" / "vault_synthetic.json")], check=True,
                   capture_output=True)
    assert out.stat().st_size > 10_000
    if fmt == "svg":
        text = out.read_text()
        for word in ("sections", "skeleton", "labels", "preprocess.section", "curves"):
            assert word in text
    else:
        import matplotlib.image as mpimg

        img = mpimg.imread(out)
        lay = layered_layout(Graph.load(REPO / "graphs/hbim/vault_synthetic.json").nodes)
        assert img.shape[1] >= lay.width and img.shape[0] >= lay.height


def test_curveflow_graph_colours_each_header_by_its_last_run(tmp_path) -> None:
    """After ``curveflow run``, the picture's headers have the run's status colours
    (a failed node red), as the canvas shows them; before any run, none."""
    import matplotlib.image as mpimg

    from curveflow.graph.layout import HEADER, STATUS_COLOURS

    (tmp_path / "bad.csv").write_text("x,y\n1,2\nfoo,bar\n")
    doc = {"curveflow": 1, "name": "g", "nodes": {
        "cloud": {"type": "synth.cloud", "params": {"n": 200}},
        "trend": {"type": "method.trend", "inputs": {"points": "cloud.points"}},
        "bad": {"type": "io.read_points", "params": {"path": "bad.csv"}}}}
    graph = tmp_path / "g.json"
    graph.write_text(json.dumps(doc))
    cache = ["--cache-dir", str(tmp_path / "cache")]

    def area(colour: str) -> int:
        out = tmp_path / "g.png"
        subprocess.run([sys.executable, "-m", "curveflow.cli", "graph", "--format", "png",
                        "--out", str(out), *cache, str(graph)], check=True, capture_output=True)
        img = (mpimg.imread(out)[..., :3] * 255).round()
        want = [int(colour[i:i + 2], 16) for i in (1, 3, 5)]
        return int((abs(img - want) <= 3).all(axis=2).sum())

    assert area(STATUS_COLOURS["executed"]) == area(STATUS_COLOURS["failed"]) == 0
    run = subprocess.run([sys.executable, "-m", "curveflow.cli", "run", *cache, str(graph)],
                         capture_output=True, text=True)
    assert run.returncode == 2, run.stderr
    boxes = layered_layout(Graph.load(graph).nodes).boxes
    header = {n: (b.width - 1.2) * (HEADER - 1.2) for n, b in boxes.items()}
    legend = 22 * 14
    # the header less its two lines of text, plus the legend's swatch
    executed = header["cloud"] + header["trend"] + legend
    assert 0.8 * executed < area(STATUS_COLOURS["executed"]) <= executed
    failed = header["bad"] + legend
    assert 0.8 * failed < area(STATUS_COLOURS["failed"]) <= failed
