"""Cache keys follow the code: a node's key includes the fingerprint of the modules its
run function reaches and of the libraries they import (issue 9, item 1)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from curveflow.cli import main
from curveflow.graph import REGISTRY, Graph
from curveflow.graph import fingerprint as fp
from curveflow.graph.model import _MEMORY
from curveflow.graph.worker import RemoteTask, run_remote

REPO = Path(__file__).resolve().parents[1]
TREND = REGISTRY.get("method.trend").run.__module__
READER = REGISTRY.get("io.read_points").run.__module__


def _helper() -> str:
    """A helper module that Trend's node imports (transitively) and the reader does not:
    a shared geometry module where there is one."""
    only_trend = sorted(set(fp.module_closure(TREND)[0]) - set(fp.module_closure(READER)[0])
                        - {TREND, "curveflow.nodes.methods.trend"})
    assert only_trend, "Trend's node imports no helper of its own"
    shared = [m for m in only_trend if m.startswith("curveflow.nodes.geometry.")]
    return (shared or only_trend)[0]


HELPER = _helper()


@pytest.fixture(autouse=True)
def fresh():
    """Each test starts as a new process would: no memory cache, no fingerprints."""
    _MEMORY.clear()
    fp.clear()
    yield
    _MEMORY.clear()
    fp.clear()


def edited_source(monkeypatch, edits: dict[str, bytes]) -> None:
    """Make the fingerprints read ``edits[module]`` as the source of those modules."""
    real = fp._source
    origins = {fp._find(name).origin: text for name, text in edits.items()}

    def source(spec):
        return origins.get(spec.origin) or real(spec)

    monkeypatch.setattr(fp, "_source", source)
    fp.clear()


def ellipse_with_gap(path: Path) -> None:
    t = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    t = t[(t < 1.0) | (t > 1.3)]  # a 0.3 rad occlusion gap
    rng = np.random.default_rng(3)
    xy = np.c_[2 * np.cos(t), np.sin(t)] + rng.normal(0, 0.01, (len(t), 2))
    np.savetxt(path, xy)


def trend_graph(tmp_path: Path, bridge: float = 0.0) -> Graph:
    ellipse_with_gap(tmp_path / "ellipse.xyz")
    g = Graph("stale", base_dir=tmp_path)
    load = g.add("io.read_points", id="load", path="ellipse.xyz", dim=2)
    tr = g.add("method.trend", id="trend", points=load.points, bridge=bridge)
    g.add("fit.bspline", id="fit", points=tr.skeleton)
    return g


def test_closure_follows_imports_and_stops_at_the_engine() -> None:
    trend_modules, trend_libs = fp.module_closure(TREND)
    reader_modules, reader_libs = fp.module_closure(READER)
    assert HELPER in trend_modules and HELPER not in reader_modules
    assert "curveflow.nodes.types" in trend_modules
    assert not any(m.startswith("curveflow.graph") for m in [*trend_modules, *reader_modules])
    assert {"numpy", "scipy"} <= trend_libs
    # a library imported dynamically by name (Open3D for PLY/PCD) is still found
    assert "open3d" in reader_libs
    code = fp.code_fingerprint(READER)
    assert any(d.startswith("open3d") for d in code.libraries)


def test_helper_change_invalidates_trend_and_descendants_not_the_reader(
        tmp_path, monkeypatch) -> None:
    g = trend_graph(tmp_path)
    first = g.run(cache_dir=tmp_path / "c", executor="serial")
    assert sorted(first.executed) == ["fit", "load", "trend"]
    _MEMORY.clear()
    fp.clear()
    assert g.run(cache_dir=tmp_path / "c", executor="serial").executed == []
    source = fp._source(fp._find(HELPER))
    edited_source(monkeypatch, {HELPER: source + b"\n_EDITED = 1\n"})
    _MEMORY.clear()
    again = g.run(cache_dir=tmp_path / "c", executor="serial")
    assert sorted(again.executed) == ["fit", "trend"]
    assert again.cached == ["load"]


def _git_show(rev: str, path: str) -> bytes | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:{path}"],
                             capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


def test_the_stale_bridging_reproduction_gets_a_new_key(tmp_path, monkeypatch) -> None:
    """Issue 9: commits d7fda80 and a5a78eb changed Trend's bridging (a 0.793 gap
    bridged before, none after) but left ``method.trend`` at version 5, so both codes
    shared one key. With the code in the key, the code before d7fda80 gets another."""
    old = {m: _git_show("05a6bd2", f"src/nodes/{p}") for m, p in [
        ("curveflow.nodes.methods.trend", "methods/trend.py"),
        ("curveflow.nodes.preprocess.polyline", "preprocess/polyline.py")]}
    if any(v is None for v in old.values()):
        pytest.skip("needs the git history of the repository (commit 05a6bd2)")
    old = {m: v for m, v in old.items() if fp._find(m) is not None}  # modules that remain
    assert "curveflow.nodes.methods.trend" in old
    g = trend_graph(tmp_path, bridge=1.5)
    now = g.run(cache_dir=tmp_path / "c", executor="serial")
    assert now.records["trend"].status == "executed"
    _MEMORY.clear()
    edited_source(monkeypatch, old)  # the fingerprint now sees the code of 05a6bd2
    then = g.run(cache_dir=tmp_path / "c", executor="serial")
    assert then.records["trend"].keys != now.records["trend"].keys
    assert then.records["trend"].status == "executed"
    assert then.records["load"].keys == now.records["load"].keys
    assert then.records["load"].status == "cached"


PLUGIN_NODES = '''
from curveflow.graph import Output, Params, node
from cf_fp_plugin.helper import FACTOR


@node("fpdemo.scaled", version="1", outputs={"value": Output(float)})
def scaled(params: Params) -> dict:
    """A number that depends on a helper module."""
    return {"value": 2.0 * FACTOR}
'''
PLUGIN_OTHER = '''
from curveflow.graph import Output, Params, node


@node("fpdemo.plain", version="1", outputs={"value": Output(float)})
def plain(params: Params) -> dict:
    """A number that depends on nothing else."""
    return {"value": 1.0}
'''


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    pkg = tmp_path / "site" / "cf_fp_plugin"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("from . import nodes, other  # noqa: F401\n")
    (pkg / "nodes.py").write_text(textwrap.dedent(PLUGIN_NODES))
    (pkg / "other.py").write_text(textwrap.dedent(PLUGIN_OTHER))
    (pkg / "helper.py").write_text("FACTOR = 3.0\n")
    dist = tmp_path / "site" / "cf_fp_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cf-fp-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[curveflow.nodes]\nfp = cf_fp_plugin\n")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    monkeypatch.setattr(REGISTRY, "_plugins_loaded", False)
    yield pkg
    for name in ("fpdemo.scaled", "fpdemo.plain"):
        REGISTRY._specs.pop(name, None)
    for mod in [m for m in sys.modules if m.startswith("cf_fp_plugin")]:
        sys.modules.pop(mod)


def plugin_graph() -> Graph:
    g = Graph("plugin")
    g.add("fpdemo.scaled", id="scaled")
    g.add("fpdemo.plain", id="plain")
    g.add("value.add", id="after", value=g.add("value.number", id="n", value=1).value)
    return g


def test_a_plugin_module_change_invalidates_that_plugin_node(plugin, tmp_path,
                                                             capsys) -> None:
    cache = tmp_path / "c"
    assert sorted(plugin_graph().run(cache_dir=cache).executed) == [
        "after", "n", "plain", "scaled"]
    _MEMORY.clear()
    fp.clear()
    assert plugin_graph().run(cache_dir=cache).executed == []
    (plugin / "helper.py").write_text("FACTOR = 3.0  # same value, other code\n")
    _MEMORY.clear()
    fp.clear()
    r = plugin_graph().run(cache_dir=cache)
    assert r.executed == ["scaled"]
    assert sorted(r.cached) == ["after", "n", "plain"]
    # the entry made by the old helper is now stale: info counts it, prune removes it
    from curveflow.cli import cache as cache_cmd

    cache_cmd._code.cache_clear()
    assert main(["cache", "info", "--cache-dir", str(cache)]) == 0
    info = capsys.readouterr().out
    assert "5 task entries" in info and "1 entries made by code that no longer exists" in info
    assert main(["cache", "prune", "--cache-dir", str(cache)]) == 0
    assert "1 stale entries" in capsys.readouterr().out
    assert main(["cache", "info", "--cache-dir", str(cache)]) == 0
    info = capsys.readouterr().out
    assert "4 task entries" in info and " 0 entries made by code" in info
    _MEMORY.clear()
    assert plugin_graph().run(cache_dir=cache).executed == []


def test_prune_removes_entries_of_unknown_node_types_and_unused_blobs(tmp_path) -> None:
    from curveflow.graph.store import DiskStore

    np.savetxt(tmp_path / "cloud.xyz", np.random.default_rng(0).random((30, 3)))
    g = Graph("p", base_dir=tmp_path)
    g.add("io.read_points", id="load", path="cloud.xyz")
    g.run(cache_dir=tmp_path / "c")
    store = DiskStore(tmp_path / "c")
    before = store.info(lambda m: True)
    assert before["tasks"] == 1 and before["blobs"] == 1
    stats = store.prune(lambda m: False)  # as if io.read_points' code had changed
    assert (stats.tasks, stats.blobs) == (1, 1)
    assert store.info(lambda m: True)["tasks"] == 0


def test_workers_refuse_tasks_keyed_with_other_code(tmp_path) -> None:
    task = RemoteTask("value.number", "not-this-code", "k" * 40, {"value": 1.0}, {}, (),
                      str(tmp_path / "c"))
    outcome = run_remote(task)
    assert outcome.error and "other code for value.number" in outcome.error
    assert outcome.user_error


def test_a_package_copy_with_an_edited_module_gets_new_keys(tmp_path) -> None:
    """The same in a real copy of the package, in fresh processes: editing the module
    of the transform nodes re-executes them, not the reader upstream."""
    import json

    shutil.copytree(REPO / "src", tmp_path / "pkg" / "curveflow",
                    ignore=shutil.ignore_patterns("__pycache__"))
    np.savetxt(tmp_path / "cloud.xyz", np.random.default_rng(0).random((40, 3)))
    graph = tmp_path / "g.json"
    graph.write_text(json.dumps({"curveflow": 1, "name": "copy", "nodes": {
        "load": {"type": "io.read_points", "params": {"path": "cloud.xyz"}},
        "scale": {"type": "transform.scale", "params": {"factor": 2},
                  "inputs": {"points": "load.points"}},
        "move": {"type": "transform.translate", "params": {"offset": [1, 0, 0]},
                 "inputs": {"points": "scale.points"}}}}))
    env = {"PYTHONPATH": str(tmp_path / "pkg"), "PATH": "/usr/bin:/bin",
           "HOME": str(tmp_path)}

    def run() -> dict:
        report = tmp_path / "r.json"
        p = subprocess.run([sys.executable, "-m", "curveflow", "run", str(graph), "--quiet",
                            "--cache-dir", str(tmp_path / "c"), "--report", str(report)],
                           capture_output=True, text=True, timeout=180, env=env)
        assert p.returncode == 0, p.stderr
        return {n: r["status"] for n, r in json.loads(report.read_text())["nodes"].items()}

    probe = subprocess.run([sys.executable, "-c", "import curveflow; print(curveflow.__file__)"],
                           capture_output=True, text=True, env=env, timeout=120)
    assert probe.stdout.strip().startswith(str(tmp_path / "pkg")), probe.stdout + probe.stderr
    assert run() == {"load": "executed", "scale": "executed", "move": "executed"}
    assert run() == {"load": "cached", "scale": "cached", "move": "cached"}
    module = REGISTRY.get("transform.scale").run.__module__
    path = tmp_path / "pkg" / Path(*module.split(".")).with_suffix(".py")
    path.write_text(path.read_text() + "\n# edited: one more statement\n_EDITED = 1\n")
    assert run() == {"load": "cached", "scale": "executed", "move": "executed"}


def test_a_library_upgrade_invalidates_the_nodes_whose_code_imports_it(tmp_path,
                                                                       monkeypatch) -> None:
    """The versions of the third-party libraries a node's code imports are in its key:
    a new Open3D (which the reader imports, for PLY/PCD) re-runs the reader and its
    descendants, not a node whose code does not import Open3D."""
    g = trend_graph(tmp_path)
    g.add("value.number", id="n", value=1.0)
    assert "open3d" not in fp.module_closure(REGISTRY.get("value.number").run.__module__)[1]
    assert sorted(g.run(cache_dir=tmp_path / "c", executor="serial").executed) == [
        "fit", "load", "n", "trend"]
    real = fp._library_versions

    def upgraded(top: str) -> tuple[tuple[str, str], ...]:
        found = real(top)
        return tuple((name, f"{v}.post1") for name, v in found) if top == "open3d" else found

    fp.clear()
    monkeypatch.setattr(fp, "_library_versions", upgraded)
    _MEMORY.clear()
    again = g.run(cache_dir=tmp_path / "c", executor="serial")
    assert sorted(again.executed) == ["fit", "load", "trend"]
    assert again.cached == ["n"]


def test_a_module_without_top_level_txt_is_traced_as_packages_distributions_does() -> None:
    """The RECORD text search finds the same distributions as
    importlib.metadata.packages_distributions, for every top-level module that no
    top_level.txt declares (mpl_toolkits among them here) and for some that one does."""
    import importlib.metadata

    from curveflow.graph import fingerprint

    fingerprint.clear()
    reference = importlib.metadata.packages_distributions()
    declared = {t for d in importlib.metadata.distributions()
                for t in (d.read_text("top_level.txt") or "").split()}
    undeclared = sorted(set(reference) - declared)
    assert "mpl_toolkits" in undeclared
    for top in [*undeclared, *sorted(declared)[:20], "no_such_module_xyz"]:
        assert sorted(fingerprint._owners(top)) == sorted(reference.get(top, [])), top
