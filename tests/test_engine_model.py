"""Graph model: JSON ↔ API round trip, execution order, lists and their matching."""

from __future__ import annotations

import json

from curveflow.graph import Graph
from curveflow.graph.model import load_graph_document


def test_json_api_round_trip_exactly(tmp_path) -> None:
    g = Graph("demo", "a description")
    s = g.add("value.series", start=1.0, count=3)
    t = g.add("value.total", values=s.values)
    g.add("value.sum", id="both", a=t.value, b=s.values)
    path = tmp_path / "demo.json"
    g.save(path)
    doc = load_graph_document(path)
    assert doc == g.to_json()
    assert doc["nodes"]["both"] == {"type": "value.sum",
                                    "inputs": {"a": "total.value", "b": "series.values"}}
    g2 = Graph.load(path)
    assert g2.to_json() == g.to_json()
    g2.save(tmp_path / "again.json")
    assert (tmp_path / "again.json").read_text() == path.read_text()


def test_execution_order_follows_dependencies() -> None:
    order: list[str] = []
    g = Graph("order")
    a = g.add("value.number", id="a", value=1)
    b = g.add("value.add", id="b", value=a.value)
    c = g.add("value.add", id="c", value=a.value, amount=10)
    d = g.add("value.sum", id="d", a=b.value, b=c.value)

    def progress(ev) -> None:
        if ev.node_id not in order:
            order.append(ev.node_id)

    r = g.run(use_cache=False, executor="serial", progress=progress)
    assert r[d.value] == 2.0 + 11.0
    assert order.index("a") < order.index("b") < order.index("d")
    assert order.index("c") < order.index("d")


def test_list_is_mapped_and_keeps_order() -> None:
    g = Graph("map")
    s = g.add("value.series", start=0.0, step=1.0, count=5)
    plus = g.add("value.add", value=s.values, amount=0.5)
    tot = g.add("value.total", values=plus.value)
    r = g.run(use_cache=False)
    assert r[plus.value] == [0.5, 1.5, 2.5, 3.5, 4.5]
    assert r.records["add"].tasks == 5
    assert r[tot.value] == 12.5 and r[tot.count] == 5


def test_two_lists_match_longest_list() -> None:
    g = Graph("match")
    a = g.add("value.series", id="a", start=0.0, count=4)  # 0 1 2 3
    b = g.add("value.series", id="b", start=100.0, step=100.0, count=2)  # 100 200
    s = g.add("value.sum", a=a.values, b=b.values)
    one = g.add("value.number", id="one", value=1000.0)
    t = g.add("value.sum", id="bcast", a=a.values, b=one.value)
    r = g.run(use_cache=False)
    # the shorter list repeats its last item; a single item is used for every item
    assert r[s.value] == [100.0, 201.0, 202.0, 203.0]
    assert r[t.value] == [1000.0, 1001.0, 1002.0, 1003.0]


def test_empty_list_maps_to_empty_list() -> None:
    g = Graph("empty")
    s = g.add("value.series", count=0)
    plus = g.add("value.add", value=s.values)
    tot = g.add("value.total", values=plus.value)
    r = g.run(use_cache=False)
    assert r[plus.value] == [] and r[tot.count] == 0


def test_several_sources_concatenate_into_one_list() -> None:
    doc = {"curveflow": 1, "name": "cat", "nodes": {
        "x": {"type": "value.number", "params": {"value": 1}},
        "y": {"type": "value.series", "params": {"start": 5, "count": 2}},
        "t": {"type": "value.total", "inputs": {"values": ["x.value", "y.values"]}}}}
    r = Graph.from_json(json.loads(json.dumps(doc))).run(use_cache=False)
    assert r["t"]["value"] == 1 + 5 + 6 and r["t.count"] == 3


def test_failure_names_node_and_keeps_other_outputs(tmp_path) -> None:
    from curveflow.graph import RunError

    np_path = tmp_path / "bad.xyz"
    np_path.write_text("1 2 3\n4 5\n")
    g = Graph("fail", base_dir=tmp_path)
    ok = g.add("value.number", id="ok", value=3)
    load = g.add("io.read_points", id="load", path="bad.xyz")
    g.add("transform.scale", id="after", points=load.points)
    try:
        g.run(cache_dir=tmp_path / "c")
    except RunError as exc:
        (f,) = exc.failures
        assert f.node_id == "load" and f.type_name == "io.read_points" and f.user_error
        assert exc.result.records["after"].status == "skipped"
        assert exc.result.records["ok"].status == "executed"
    else:
        raise AssertionError("expected a RunError")
    r = g.run(cache_dir=tmp_path / "c", raise_on_error=False)
    assert r.records["ok"].status == "cached"
    assert r[ok.value] == 3.0


def test_save_rebases_relative_paths_onto_the_saved_file(tmp_path, monkeypatch) -> None:
    """Issue 9, item 4: a graph built with paths relative to the working directory and
    saved into a subfolder names the same files from there, keeps absolute paths as
    written, and runs from any other working directory."""
    import numpy as np

    np.savetxt(tmp_path / "cloud.xyz", np.random.default_rng(0).random((20, 3)))
    np.savetxt(tmp_path / "other.xyz", np.random.default_rng(1).random((20, 3)))
    monkeypatch.chdir(tmp_path)
    g = Graph("rebased")
    a = g.add("io.read_points", id="a", path="cloud.xyz")
    b = g.add("io.read_points", id="b", path=str(tmp_path / "other.xyz"))
    g.add("io.write_points", id="save", points=a.points, path="out/a.xyz")
    g.add("io.write_points", id="save_b", points=b.points, path="out/b.xyz")
    g.save(tmp_path / "graphs" / "demo.json")
    doc = json.loads((tmp_path / "graphs" / "demo.json").read_text())
    assert doc["nodes"]["a"]["params"]["path"] == "../cloud.xyz"
    assert doc["nodes"]["b"]["params"]["path"] == str(tmp_path / "other.xyz")
    assert doc["nodes"]["save"]["params"]["path"] == "../out/a.xyz"
    assert g.nodes["a"]["params"]["path"] == "cloud.xyz"  # the graph itself is unchanged
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    r = Graph.load(tmp_path / "graphs" / "demo.json").run(use_cache=False)
    np.testing.assert_allclose(r["a.points"].xyz, np.loadtxt(tmp_path / "cloud.xyz"))
    np.testing.assert_allclose(np.loadtxt(tmp_path / "out" / "b.xyz"),
                               np.loadtxt(tmp_path / "other.xyz"))
    assert not (elsewhere / "out").exists()
