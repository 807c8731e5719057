"""``curveflow fit``: with and without input, and the graph it writes."""

from __future__ import annotations

import json

import numpy as np

from curveflow.cli import main
from curveflow.graph import Graph
from curveflow.nodes.synth.clouds import synth_cloud


def test_fit_builtin_sample_writes_a_runnable_graph(tmp_path, capsys):
    g = tmp_path / "used.json"
    rc = main(["fit", "--graph", str(g), "--out", str(tmp_path / "c.json"),
               "--cache-dir", str(tmp_path / "cache")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "built-in sample" in text and "Chain:" in text
    doc = json.loads(g.read_text())
    assert doc["nodes"]["load"]["type"] == "synth.cloud"
    assert (tmp_path / "c.json").exists()
    res = Graph.from_json(doc, base_dir=tmp_path).run(cache_dir=tmp_path / "c2")
    assert res.value("export", "files")


def test_fit_input_file(tmp_path, capsys):
    pts, _ = synth_cloud("closed", dim=3, n=1200, noise=0.01, seed=2)
    f = tmp_path / "cloud.xyz"
    np.savetxt(f, pts.xyz)
    g = tmp_path / "used.json"
    rc = main(["fit", str(f), "--goal", "sketch", "--graph", str(g), "--out",
               str(tmp_path / "c.dxf"), "--cache-dir", str(tmp_path / "cache")])
    assert rc == 0
    assert "closed loop" in capsys.readouterr().out
    doc = json.loads(g.read_text())
    assert doc["nodes"]["load"]["type"] == "io.read_points"
    assert (tmp_path / "c.dxf").stat().st_size > 0
    Graph.from_json(doc, base_dir=tmp_path).run(cache_dir=tmp_path / "c2")


def test_fit_refuses_a_blob(tmp_path, capsys):
    f = tmp_path / "blob.xyz"
    np.savetxt(f, np.random.default_rng(0).uniform(0, 1, (2000, 3)))
    assert main(["fit", str(f), "--cache-dir", str(tmp_path / "cache")]) == 2
    assert "not a curve" in capsys.readouterr().err
