"""The content-addressed cache: hits, invalidation, corruption, writers, concurrency."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from curveflow.graph import Graph, Input, Output, Params, Registry, node
from curveflow.graph.model import _MEMORY
from curveflow.graph.store import DiskStore


@pytest.fixture(autouse=True)
def fresh_memory():
    """Each test sees only its own disk cache, as a new process would."""
    _MEMORY.clear()
    yield
    _MEMORY.clear()


def chain(tmp_path: Path) -> Graph:
    rng = np.random.default_rng(0)
    np.savetxt(tmp_path / "cloud.xyz", rng.random((200, 3)))
    g = Graph("chain", base_dir=tmp_path)
    load = g.add("io.read_points", id="load", path="cloud.xyz")
    mv = g.add("transform.translate", id="move", points=load.points, offset=[1, 0, 0])
    sc = g.add("transform.scale", id="scale", points=mv.points, factor=2.0)
    g.add("io.write_points", id="save", points=sc.points, path="out/result.xyz")
    side = g.add("transform.scale", id="side", points=load.points, factor=3.0)
    del side
    return g


def statuses(r) -> dict[str, str]:
    return {n: rec.status for n, rec in r.records.items()}


def test_second_run_executes_nothing(tmp_path) -> None:
    g = chain(tmp_path)
    first = g.run(cache_dir=tmp_path / "c")
    assert set(statuses(first).values()) == {"executed"}
    _MEMORY.clear()
    second = g.run(cache_dir=tmp_path / "c")
    assert second.executed == []
    np.testing.assert_array_equal(second["scale.points"].xyz, first["scale.points"].xyz)


def test_fully_cached_run_loads_no_intermediate(tmp_path, monkeypatch) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    _MEMORY.clear()
    loads: list[str] = []
    real = DiskStore.arrays

    def spy(self, blob):
        loads.append(blob["digest"])
        return real(self, blob)

    monkeypatch.setattr(DiskStore, "arrays", spy)
    r = g.run(cache_dir=tmp_path / "c")
    assert r.executed == [] and loads == []
    r["scale.points"]  # reading a result loads exactly that value
    assert len(loads) == 1


def test_param_change_reexecutes_only_descendants(tmp_path) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    g.nodes["move"]["params"]["offset"] = [5, 0, 0]
    r = g.run(cache_dir=tmp_path / "c")
    assert sorted(r.executed) == ["move", "save", "scale"]
    assert sorted(r.cached) == ["load", "side"]
    np.testing.assert_allclose(r["scale.points"].xyz[:, 0],
                               2 * (r["load.points"].xyz[:, 0] + 5))


def test_input_file_change_is_detected(tmp_path) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    np.savetxt(tmp_path / "cloud.xyz", np.zeros((10, 3)))
    r = g.run(cache_dir=tmp_path / "c")
    assert set(r.executed) == {"load", "move", "scale", "save", "side"}
    assert len(r["load.points"]) == 10


def test_writer_reruns_when_its_file_is_deleted_or_changed(tmp_path) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    out = tmp_path / "out" / "result.xyz"
    assert g.run(cache_dir=tmp_path / "c").executed == []
    out.unlink()
    assert g.run(cache_dir=tmp_path / "c").executed == ["save"]
    assert out.exists()
    out.write_text("edited by hand\n")
    assert g.run(cache_dir=tmp_path / "c").executed == ["save"]
    assert "edited" not in out.read_text()


def test_version_bump_invalidates(tmp_path) -> None:
    def make(version: str) -> Registry:
        reg = Registry()

        class P(Params):
            k: float = 2.0

        @node("test.double", version=version, outputs={"value": Output(float)}, params=P,
              registry=reg)
        def double(params: P) -> dict:
            return {"value": params.k * (2 if version == "1" else 3)}

        @node("test.use", version="1", inputs={"value": Input(float)},
              outputs={"value": Output(float)}, registry=reg)
        def use(params: Params, value: float) -> dict:
            return {"value": value + 1}

        return reg

    def run(reg: Registry):
        g = Graph("v", registry=reg)
        d = g.add("test.double", id="d")
        g.add("test.use", id="u", value=d.value)
        return g.run(cache_dir=tmp_path / "c", executor="serial")

    assert run(make("1"))["u.value"] == 5.0
    _MEMORY.clear()
    assert run(make("1")).executed == []
    _MEMORY.clear()
    r = run(make("2"))
    assert sorted(r.executed) == ["d", "u"] and r["u.value"] == 7.0


def test_corrupted_blob_is_reported_and_recomputed(tmp_path, caplog) -> None:
    g = chain(tmp_path)
    expected = g.run(cache_dir=tmp_path / "c")["scale.points"].xyz.copy()
    _MEMORY.clear()
    for blob in (tmp_path / "c").rglob("*.npz"):
        blob.write_bytes(blob.read_bytes()[:50])  # truncate every stored array
    with caplog.at_level(logging.WARNING, logger="curveflow.cache"):
        r = g.run(cache_dir=tmp_path / "c")
        got = r["scale.points"].xyz
    np.testing.assert_array_equal(got, expected)
    assert "truncated or corrupt" in caplog.text and "recomputing nodes.scale" in caplog.text


def test_corrupted_manifest_is_a_miss(tmp_path, caplog) -> None:
    g = chain(tmp_path)
    g.run(cache_dir=tmp_path / "c")
    _MEMORY.clear()
    manifests = sorted((tmp_path / "c").rglob("tasks/*/*.json"))
    target = next(p for p in manifests
                  if json.loads(p.read_text())["node_type"] == "transform.scale")
    target.write_text(target.read_text()[:-20])
    with caplog.at_level(logging.WARNING, logger="curveflow.cache"):
        r = g.run(cache_dir=tmp_path / "c")
    assert len(r.executed) >= 1 and set(r.executed) <= {"scale", "side", "save"}
    assert "is corrupt" in caplog.text


def test_no_cache_recomputes_and_stores_nothing(tmp_path) -> None:
    g = chain(tmp_path)
    g.run(use_cache=False)
    assert not (tmp_path / "c").exists()
    assert len(g.run(use_cache=False).executed) == 5


def test_two_processes_share_one_cache_dir(tmp_path) -> None:
    g = chain(tmp_path)
    g.save(tmp_path / "g.json")
    cmd = [sys.executable, "-m", "curveflow.cli", "run", str(tmp_path / "g.json"),
           "--cache-dir", str(tmp_path / "shared"), "--quiet", "--executor", "serial"]
    procs = [subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        assert "corrupt" not in err
    r = g.run(cache_dir=tmp_path / "shared")
    assert r.executed == []
    load = r["load.points"].xyz
    np.testing.assert_allclose(r["scale.points"].xyz, 2 * (load + [1, 0, 0]))
    leftovers = [p for p in (tmp_path / "shared").rglob(".*.tmp-*")]
    assert leftovers == []


def test_seconds_are_this_runs_and_computed_seconds_the_computations(tmp_path) -> None:
    import time as _time

    reg = Registry()

    @node("test.slow", version="1", outputs={"value": Output(float)}, registry=reg)
    def slow(params: Params) -> dict:
        """Takes half a second."""
        _time.sleep(0.5)
        return {"value": 1.0}

    g = Graph("timing", registry=reg)
    g.add("test.slow", id="s")
    first = g.run(cache_dir=tmp_path / "c", executor="serial").records["s"]
    assert first.status == "executed"
    assert first.seconds >= 0.5 and first.computed_seconds >= 0.5
    _MEMORY.clear()
    again = g.run(cache_dir=tmp_path / "c", executor="serial")
    rec = again.records["s"]
    assert rec.status == "cached"
    assert rec.computed_seconds == pytest.approx(first.computed_seconds, abs=1e-6)
    assert rec.seconds < 0.5 <= rec.computed_seconds  # a lookup, not the old compute time
    report = again.report()["nodes"]["s"]
    assert report["seconds"] < report["computed_seconds"]


def test_the_canvas_state_carries_both_times() -> None:
    from curveflow.serve.runs import NodeState

    d = NodeState("cached", seconds=0.002, computed_seconds=86.2).to_json()
    assert d["seconds"] == 0.002 and d["computed_seconds"] == 86.2
