"""Re-solving in ``curveflow serve``: only what changed executes, runs are debounced and
superseded, every answer and event names its revision, progress comes through."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from typing import Any

import pytest
from pydantic import Field
from serve_support import BASE, TOKEN, client, make_served, section_graph
from starlette.testclient import TestClient

from curveflow.graph import Graph, Input, Output, Params, node, report_progress
from curveflow.graph.registry import Registry
from curveflow.serve.app import create_app

SLOW = Registry()


class SlowParams(Params):
    value: float = Field(0.0, description="The number given back.")
    seconds: float = Field(0.0, ge=0, description="How long to take.")


@node("test.slow", version="1", outputs={"value": Output(float)}, registry=SLOW)
def _slow(params: SlowParams) -> dict[str, Any]:
    """Wait ``seconds`` in ten steps, reporting progress, then give ``value`` back."""
    for i in range(10):
        time.sleep(params.seconds / 10)
        report_progress((i + 1) / 10, "waiting")
    return {"value": params.value}


class AddParams(Params):
    amount: float = 1.0


@node("test.add", version="1", inputs={"value": Input(float)},
      outputs={"value": Output(float)}, registry=SLOW)
def _add(params: AddParams, value: float) -> dict[str, Any]:
    """value + amount."""
    return {"value": value + params.amount}


def slow_doc(value: float, seconds: float) -> dict[str, Any]:
    return {"curveflow": 1, "name": "slow", "nodes": {
        "slow": {"type": "test.slow", "params": {"value": value, "seconds": seconds}},
        "add": {"type": "test.add", "inputs": {"value": "slow.value"}}}}


def slow_client(tmp_path, debounce: float = 0.02) -> TestClient:
    app = create_app(root=tmp_path, token=TOKEN, cache_dir=tmp_path / "cache",
                     debounce=debounce, registry=SLOW)
    return TestClient(app, base_url=BASE, headers={"Authorization": f"Bearer {TOKEN}"})


def _statuses(report: dict[str, Any]) -> dict[str, str]:
    return {n: r["status"] for n, r in report["nodes"].items()}


def test_an_edit_executes_only_that_node_and_its_descendants(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served, debounce=30) as c:
        first = c.post("/api/run").json()
        assert set(_statuses(first).values()) <= {"executed", "cached"}
        doc = c.get("/api/graph").json()["graph"]
        for radius in (0.09, 0.1):
            doc["nodes"]["trend"]["params"]["radius"] = radius
            put = c.put("/api/graph", json=doc).json()
            state = c.get("/api/state").json()["nodes"]
            assert state["load"]["status"] in ("executed", "cached")
            assert state["trend"]["status"] == state["spline"]["status"] == "stale"
            report = c.post("/api/run").json()
            assert _statuses(report) == {"load": "cached", "trend": "executed",
                                         "spline": "executed"}
            assert report["revision"] == put["revision"]
            assert report["nodes"]["trend"]["seconds"] > 0


def test_the_canvas_and_the_command_line_share_one_disk_cache(tmp_path) -> None:
    """What the server solved, ``curveflow run`` on the same cache folder finds cached,
    and what the command line computed after an edit the server finds cached too."""
    served = make_served(tmp_path)
    graph, cache = served / "graphs" / "section.json", tmp_path / "cache"

    def cli(path: Any) -> dict[str, str]:
        out = tmp_path / "report.json"
        subprocess.run([sys.executable, "-m", "curveflow.cli", "run", "--quiet", "--report",
                        str(out), "--cache-dir", str(cache), str(path)], check=True)
        return {n: r["status"] for n, r in json.loads(out.read_text())["nodes"].items()}

    with client(served) as c:  # its cache folder: tmp_path / "cache"
        first = c.post("/api/run").json()["nodes"]
        assert {r["status"] for r in first.values()} == {"executed"}
        assert cli(graph) == dict.fromkeys(first, "cached")
        edited = c.get("/api/graph").json()["graph"]
        edited["nodes"]["spline"]["params"] = {"smoothing": "lsq"}
        other = graph.with_name("edited.json")
        other.write_text(json.dumps(edited))
        assert cli(other) == {"load": "cached", "trend": "cached", "spline": "executed"}
        c.put("/api/graph", json=edited)
        again = c.post("/api/run").json()["nodes"]
    assert {n: r["status"] for n, r in again.items()} == dict.fromkeys(first, "cached")


def test_a_layout_edit_changes_no_state_and_starts_no_run(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served, debounce=30) as c:
        c.post("/api/run")
        before = c.get("/api/state").json()
        doc = c.get("/api/graph").json()["graph"]
        doc["nodes"]["spline"]["ui"] = {"x": 500, "y": 80}
        put = c.put("/api/graph", json=doc).json()
        after = c.get("/api/state").json()
        value = c.get("/api/value/spline/curves")
    assert put["revision"] == before["revision"] + 1
    assert after["nodes"] == before["nodes"] and not after["running"]
    assert value.status_code == 200 and value.json()["revision"] == put["revision"]


def test_edits_are_debounced_into_one_run(tmp_path) -> None:
    with slow_client(tmp_path, debounce=1.0) as c, \
            c.stream("GET", "/api/events?until=run-end") as r:
        for v in range(5):
            c.put("/api/graph", json=slow_doc(v, 0.0))
        text = "".join(r.iter_text())
    starts = [b for b in text.split("\n\n") if b.startswith("event: run-start")]
    assert len(starts) == 1
    end = json.loads(text.split("event: run-end\ndata: ", 1)[1].split("\n", 1)[0])
    assert end["report"]["revision"] == end["revision"]
    with slow_client(tmp_path) as c2:  # same cache: the last edit's value was computed
        c2.put("/api/graph", json=slow_doc(4, 0.0))
        assert _statuses(c2.post("/api/run").json()) == {"slow": "cached", "add": "cached"}


def test_a_superseded_run_is_dropped_and_never_reported(tmp_path) -> None:
    with slow_client(tmp_path) as c:
        events: list[str] = []

        def listen() -> None:
            with c.stream("GET", "/api/events?max_events=400") as r:
                for chunk in r.iter_text():
                    events.append(chunk)
                    if "run-end" in "".join(events):
                        return

        t = threading.Thread(target=listen)
        t.start()
        time.sleep(0.2)
        first = c.put("/api/graph", json=slow_doc(1.0, 3.0)).json()
        deadline = time.monotonic() + 10
        while c.get("/api/state").json()["nodes"]["slow"]["status"] != "running":
            assert time.monotonic() < deadline
            time.sleep(0.02)
        early = c.get("/api/value/add/value")
        second = c.put("/api/graph", json=slow_doc(2.0, 0.0)).json()
        report = c.post("/api/run").json()
        value = c.get("/api/value/add/value").json()
        t.join(20)
    text = "".join(events)
    assert early.status_code == 409 and early.json()["status"] == "stale"
    assert report["revision"] == second["revision"] > first["revision"]
    assert value["value"]["value"] == 3.0 and value["revision"] == second["revision"]
    assert "event: run-cancelled" in text
    ends = [json.loads(b.split("data: ", 1)[1]) for b in text.split("\n\n")
            if b.startswith("event: run-end")]
    assert ends and all(e["revision"] == second["revision"] for e in ends)
    assert all(e["report"]["revision"] == second["revision"] for e in ends)


def test_a_superseded_run_leaves_no_node_solved_without_a_value(tmp_path) -> None:
    """A node that finished inside a run an edit then superseded has no value to
    show (the run's results are dropped): it is stale, never executed-but-409."""
    def doc(seconds: float) -> dict[str, Any]:
        return {"curveflow": 1, "name": "two", "nodes": {
            "fast": {"type": "test.slow", "params": {"value": 1.0}},
            "slow": {"type": "test.slow", "params": {"value": 2.0, "seconds": seconds}}}}

    with slow_client(tmp_path) as c:
        c.put("/api/graph", json=doc(3.0))
        deadline = time.monotonic() + 10
        while True:
            nodes = c.get("/api/state").json()["nodes"]
            if nodes["fast"]["status"] == "executed" and nodes["slow"]["status"] == "running":
                break
            assert time.monotonic() < deadline, nodes
            time.sleep(0.02)
        c.put("/api/graph", json=doc(0.0))
        fast = c.get("/api/state").json()["nodes"]["fast"]
        early = c.get("/api/value/fast/value")
        report = c.post("/api/run").json()
        value = c.get("/api/value/fast/value")
    assert fast["status"] == "stale" and early.status_code == 409
    assert report["nodes"]["fast"]["status"] == "cached"
    assert value.json()["value"]["value"] == 1.0


def test_progress_and_node_events_carry_the_revision(tmp_path) -> None:
    with slow_client(tmp_path) as c, c.stream("GET", "/api/events?until=run-end") as r:
        put = c.put("/api/graph", json=slow_doc(5.0, 0.3)).json()
        text = "".join(r.iter_text())
    blocks = [b for b in text.split("\n\n") if b.startswith("event:")]
    parsed = [(b.split("\n")[0][7:], json.loads(b.split("data: ", 1)[1])) for b in blocks]
    progress = [d for e, d in parsed if e == "progress" and d["task_fraction"] is not None]
    assert progress and progress[-1]["task_fraction"] == 1.0
    assert {d["message"] for d in progress} == {"waiting"}
    nodes = [(d["node"], d["status"]) for e, d in parsed if e == "node"]
    assert ("slow", "running") in nodes and ("slow", "executed") in nodes
    assert nodes.index(("slow", "running")) < nodes.index(("slow", "executed"))
    for e, d in parsed:
        if e in ("node", "progress", "run-start", "run-end"):
            assert d["revision"] == put["revision"], e


def test_a_graph_sent_to_an_empty_session_resolves_paths_against_the_root(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served, graph=None) as c:
        put = c.put("/api/graph", json=section_graph())  # "data/section.xyz"
        report = c.post("/api/run").json()
    assert put.status_code == 200
    assert report["nodes"]["load"]["status"] in ("executed", "cached")
    assert "400" in report["nodes"]["load"]["summary"]


def test_ui_is_kept_by_the_engine_and_ignored_by_runs(tmp_path) -> None:
    served = make_served(tmp_path)
    path = served / "graphs" / "section.json"
    g = Graph.load(path)
    assert g.nodes["load"]["ui"] == {"x": 10, "y": 20, "collapsed": False}
    g.save(path.parent / "again.json")  # beside it: relative paths stay as written
    assert json.loads((path.parent / "again.json").read_text()) == json.loads(path.read_text())
    first = g.run(cache_dir=tmp_path / "c")
    doc = json.loads(path.read_text())
    doc["nodes"]["trend"]["ui"] = {"x": 1, "y": 2}
    moved = Graph.from_json(doc, base_dir=path.parent).run(cache_dir=tmp_path / "c")
    assert set(first.executed) == {"load", "trend", "spline"}
    assert moved.executed == [] and set(moved.cached) == {"load", "trend", "spline"}


@pytest.mark.parametrize("executor", ["serial", "threads"])
def test_engine_progress_events_say_when_a_node_starts_and_ends(tmp_path, executor) -> None:
    g = Graph.from_json(slow_doc(1.0, 0.0), registry=SLOW)
    events = []
    g.run(use_cache=False, executor=executor, progress=events.append)
    slow = [(e.status, e.finished) for e in events if e.node_id == "slow"
            and e.task_fraction is None]
    assert slow[0] == ("executed", False) and slow[-1] == ("executed", True)
    assert [e.finished for e in events if e.node_id == "add"][-1]
