"""``curveflow fit``: with and without input, and the graph it writes."""

from __future__ import annotations

import json

import numpy as np
import pytest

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
    from dxf_readback import read_dxf  # ezdxf and dxfgrabber see the same drawing

    assert read_dxf(tmp_path / "c.dxf").modelspace().query("SPLINE")
    Graph.from_json(doc, base_dir=tmp_path).run(cache_dir=tmp_path / "c2")


def test_fit_refuses_a_blob(tmp_path, capsys):
    f = tmp_path / "blob.xyz"
    np.savetxt(f, np.random.default_rng(0).uniform(0, 1, (2000, 3)))
    assert main(["fit", str(f), "--cache-dir", str(tmp_path / "cache")]) == 2
    assert "not a curve" in capsys.readouterr().err


def test_explicit_graph_of_a_dirty_cloud_equals_auto_fit(tmp_path, capsys):
    # auto.fit drops the outliers it detects; the graph `fit --graph` writes must do the
    # same (an analyze.inliers node), so re-running it gives the very same curves
    from curveflow.graph import REGISTRY

    pts, _ = synth_cloud("branching", dim=3, n=2500, noise=0.01, outliers=0.05, seed=4)
    f = tmp_path / "dirty.xyz"
    np.savetxt(f, pts.xyz, fmt="%.17g")
    g = tmp_path / "used.json"
    assert main(["fit", str(f), "--graph", str(g), "--cache-dir", str(tmp_path / "c")]) == 0
    doc = json.loads(g.read_text())
    assert doc["nodes"]["clean"]["type"] == "analyze.inliers"
    explicit = Graph.from_json(doc, base_dir=tmp_path).run(cache_dir=tmp_path / "c2")
    spec = REGISTRY.get("auto.fit")
    auto = spec.run(spec.params(), points=pts)["curves"]
    got = explicit.value("fit", "curves")
    assert len(got) == len(auto)
    for a, b in zip(sorted(auto, key=lambda c: tuple(c.control[0])),
                    sorted(got, key=lambda c: tuple(c.control[0]))):
        np.testing.assert_allclose(b.evaluate(np.linspace(*b.domain, 50)),
                                   a.evaluate(np.linspace(*a.domain, 50)), atol=1e-9)
    cleaned = explicit.value("clean", "points")
    assert len(pts) - len(cleaned) >= 0.7 * pts.attributes["outlier"].sum()


@pytest.mark.parametrize("chain", ["normal_vector", "crawling", "gravity", "trend",
                                   "trend_gravity", "spline"])
def test_every_chain_as_an_explicit_graph_equals_run_chain(tmp_path, chain):
    # what `fit --graph` writes must compute what auto.fit computed, chain by chain
    # (the gravity chain used to skip the auto preset's local quadratic fit)
    from curveflow.cli.fit import fit_graph
    from curveflow.nodes.analyze.chains import run_chain
    from curveflow.nodes.analyze.cloud import analyze_cloud
    from curveflow.nodes.io.points_io import read_points

    pts, _ = synth_cloud("closed", dim=2, n=1200, noise=0.01, outliers=0.03, seed=5)
    f = tmp_path / "c.xyz"
    np.savetxt(f, pts.xyz, fmt="%.17g")
    pts = read_points(f)
    a = analyze_cloud(pts.xyz)
    want, _ = run_chain(pts, chain, a)
    fixed = fit_graph(str(f))
    fixed["nodes"]["auto"]["params"]["chain"] = chain
    doc = Graph.from_json(fixed).run(use_cache=False).explicit_graph()
    got = Graph.from_json(doc, base_dir=tmp_path).run(use_cache=False).value("fit", "curves")
    assert len(got) == len(want)
    for x, y in zip(want, got):
        u = np.linspace(*x.domain, 30)
        np.testing.assert_allclose(y.evaluate(u), x.evaluate(u), atol=1e-9)


def test_fit_then_run_of_its_graph_executes_nothing(tmp_path, capsys):
    # auto.fit expands into the chain's nodes, run and cached step by step with the keys
    # of the explicit graph: `curveflow run used.json` on the same cache only looks up
    pts, _ = synth_cloud("angular", dim=2, n=1500, noise=0.01, outliers=0.02, seed=11)
    f = tmp_path / "cloud.xyz"
    np.savetxt(f, pts.xyz)
    g, cache = tmp_path / "used.json", str(tmp_path / "cache")
    assert main(["fit", str(f), "--graph", str(g), "--out", str(tmp_path / "c.json"),
                 "--cache-dir", cache]) == 0
    doc = json.loads(g.read_text())
    assert "auto" not in doc["nodes"] and doc["nodes"]["fit"]["type"] == "fit.bspline"
    report = tmp_path / "report.json"
    assert main(["run", str(g), "--cache-dir", cache, "--report", str(report),
                 "--quiet"]) == 0
    statuses = {n: r["status"] for n, r in json.loads(report.read_text())["nodes"].items()}
    assert set(statuses) == set(doc["nodes"]) and set(statuses.values()) == {"cached"}


def test_fit_of_an_empty_file_names_the_file(tmp_path, capsys):
    f = tmp_path / "empty.xyz"
    f.write_text("")
    assert main(["fit", str(f), "--cache-dir", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and "Traceback" not in err


def test_auto_fit_expands_under_the_process_executor(tmp_path):
    g = Graph("p")
    src = g.add("synth.cloud", id="load", kind="closed", n=800, noise=0.01, seed=12)
    g.add("auto.fit", id="auto", points=src.points)
    r = g.run(cache_dir=tmp_path / "c", executor="processes", workers=2)
    assert r.records["auto/fit"].status == "executed"
    assert len(r.value("auto", "curves")) == 1 and r.value("auto", "report")["chain"]


def test_fit_ordered_file_uses_its_order(tmp_path, capsys):
    # a noisy angular section the geometry alone refuses (fresh shape 94902, σ 0.04):
    # with --ordered the rows' order is tested and followed, without it the cloud is
    # refused as before
    pts, _ = synth_cloud("angular", dim=2, n=1000, noise=0.04, ordered=True, seed=94902,
                         shape_seed=94902)
    f = tmp_path / "section.xyz"
    np.savetxt(f, pts.xyz)
    assert main(["fit", str(f), "--cache-dir", str(tmp_path / "cache")]) == 2
    err = capsys.readouterr().err
    assert "not a curve" in err and "--ordered" in err  # the refusal says how
    g = tmp_path / "used.json"
    rc = main(["fit", str(f), "--ordered", "--out", str(tmp_path / "c.dxf"), "--graph",
               str(g), "--cache-dir", str(tmp_path / "cache")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "Chain: gravity_ordered" in out and "stored order follows one curve" in out
    doc = json.loads(g.read_text())
    assert doc["nodes"]["load"]["params"]["ordered"] is True
    assert "ordered cloud" in doc["description"]
    res = Graph.from_json(doc, base_dir=tmp_path).run(cache_dir=tmp_path / "cache")
    assert not res.executed  # the explicit graph is what ran: all cached
