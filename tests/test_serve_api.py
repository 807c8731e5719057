"""The HTTP API of ``curveflow serve`` through the ASGI test client: every endpoint
answers what docs/serve-api.md says."""

from __future__ import annotations

import json
import subprocess
import sys

from serve_support import client, make_served, section_graph

from curveflow.graph.validate import compile_graph


def test_nodes_is_the_catalogue_of_curveflow_nodes_json(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        got = c.get("/api/nodes").json()
    cli = subprocess.run([sys.executable, "-m", "curveflow.cli", "nodes", "--json"],
                         capture_output=True, text=True, check=True)
    assert got == json.loads(cli.stdout)
    assert {"method.trend", "fit.bspline", "io.read_points"} <= {n["type"] for n in got}


def test_get_graph_is_the_file_with_its_ui_fields(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        r = c.get("/api/graph").json()
    on_disk = json.loads((served / "graphs" / "section.json").read_text())
    assert r["graph"] == on_disk
    assert r["graph"]["nodes"]["load"]["ui"] == {"x": 10, "y": 20, "collapsed": False}
    assert r["path"] == "graphs/section.json" and r["valid"] and r["problems"] == []
    assert isinstance(r["revision"], int)


def test_put_refuses_an_invalid_graph_with_every_validate_problem(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        before = c.get("/api/graph").json()
        bad = json.loads(json.dumps(before["graph"]))
        bad["nodes"]["trend"]["params"]["radius"] = -1
        bad["nodes"]["spline"]["inputs"]["points"] = "nowhere.points"
        bad["nodes"]["extra"] = {"type": "method.tren"}
        r = c.put("/api/graph", json=bad)
        after = c.get("/api/graph").json()
    assert r.status_code == 422
    body = r.json()
    assert body["error"] == "invalid_graph" and body["revision"] == before["revision"]
    try:
        compile_graph(bad)
    except Exception as exc:  # the texts `curveflow validate` prints
        expected = [{"where": p.where, "message": p.message} for p in exc.problems]
    assert body["problems"] == expected and len(expected) >= 3
    wheres = {p["where"] for p in body["problems"]}
    assert {"nodes.trend.params.radius", "nodes.spline.inputs.points",
            "nodes.extra.type"} <= wheres
    assert after["revision"] == before["revision"] and after["graph"] == before["graph"]


def test_put_a_draft_keeps_it_and_runs_what_can_run(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        doc = c.get("/api/graph").json()["graph"]
        doc["nodes"]["gravity"] = {"type": "method.gravity"}  # required input not wired
        r = c.put("/api/graph?draft=true", json=doc)
        assert r.status_code == 200
        body = r.json()
        assert not body["valid"]
        assert body["problems"][0]["where"] == "nodes.gravity.inputs.points"
        report = c.post("/api/run").json()
    assert report["nodes"]["gravity"]["status"] == "invalid"
    assert "required input is not connected" in report["nodes"]["gravity"]["error"]
    assert report["nodes"]["spline"]["status"] in ("executed", "cached")
    assert report["revision"] == body["revision"]


def test_run_answers_the_report_as_run_report_writes_it(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        report = c.post("/api/run").json()
    assert set(report["nodes"]) == {"load", "trend", "spline"}
    for rec in report["nodes"].values():
        assert {"type", "status", "seconds", "tasks", "executed_tasks", "summary"} <= set(rec)
    out = tmp_path / "report.json"
    subprocess.run([sys.executable, "-m", "curveflow.cli", "run", "--quiet", "--report",
                    str(out), "--cache-dir", str(tmp_path / "cli-cache"),
                    str(served / "graphs" / "section.json")], check=True)
    cli = json.loads(out.read_text())
    assert set(report) >= set(cli)
    assert {n: set(r) for n, r in report["nodes"].items()} == \
        {n: set(r) for n, r in cli["nodes"].items()}


def test_value_previews_points_curves_and_lists(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        c.post("/api/run")
        pts = c.get("/api/value/load/points?max_points=100").json()
        curves = c.get("/api/value/spline/curves?item=all").json()
        one = c.get("/api/value/spline/curves?item=0&samples=50").json()
        sk = c.get("/api/value/trend/skeleton").json()
        stats = c.get("/api/value/spline/stats").json()
        b64 = c.get("/api/value/load/points?encoding=base64&max_points=10").json()
    v = pts["value"]
    assert v["kind"] == "points" and v["count"] == 400 and v["shown"] == 100
    assert len(v["xyz"]) == 100 and len(v["xyz"][0]) == 2
    assert curves["list"] and curves["items"] >= 1 and len(curves["values"]) == curves["items"]
    assert one["value"]["kind"] == "curve" and len(one["value"]["points"]) == 50
    assert sk["value"]["kind"] == "skeleton" and len(sk["value"]["ends"]) >= 2
    assert stats["value"]["kind"] == "metrics" and "seconds" in stats["value"]["values"]
    packed = b64["value"]["xyz"]
    assert packed["dtype"] == "float32" and packed["shape"] == [10, 2]


def test_value_before_a_run_and_of_unknown_ports(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served, debounce=30) as c:
        early = c.get("/api/value/spline/curves")
        c.post("/api/run")
        missing = c.get("/api/value/nobody/points")
        bad_port = c.get("/api/value/spline/nope")
        bad_q = c.get("/api/value/spline/curves?max_points=0")
        bad_item = c.get("/api/value/spline/curves?item=999")
    assert early.status_code == 409 and early.json()["status"] == "stale"
    assert missing.status_code == 404 and "nobody" in missing.json()["message"]
    assert bad_port.status_code == 404 and "outputs: curves" in bad_port.json()["message"]
    assert bad_q.status_code == 400 and "max_points" in bad_q.json()["message"]
    assert bad_item.status_code == 400


def test_validate_params_gives_the_validate_texts(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        bad = c.post("/api/validate/params", json={"node": "trend", "type": "method.trend",
                                                   "params": {"radius": -2, "nope": 1}})
        good = c.post("/api/validate/params", json={"node": "trend", "type": "method.trend",
                                                    "params": {"radius": 0.1}})
        unknown = c.post("/api/validate/params", json={"type": "method.tren"})
    probs = bad.json()["problems"]
    assert not bad.json()["valid"]
    doc = {"curveflow": 1, "nodes": {"trend": {"type": "method.trend",
                                               "params": {"radius": -2, "nope": 1}}}}
    try:
        compile_graph(doc)
    except Exception as exc:
        expected = [{"where": p.where, "message": p.message} for p in exc.problems
                    if ".params." in p.where]
    assert probs == expected
    assert {p["where"] for p in probs} == {"nodes.trend.params.radius", "nodes.trend.params.nope"}
    assert probs[0]["message"].startswith("must be > 0")
    assert good.json() == {"valid": True, "problems": []}
    assert "did you mean method.trend" in unknown.json()["problems"][0]["message"]


def test_connect_answers_with_the_engine_message(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        ok = c.post("/api/connect", json={"from": "trend.skeleton", "to": "spline.points"})
        bad = c.post("/api/connect", json={"from": "spline.curves", "to": "trend.points"})
        cycle = c.post("/api/connect", json={"from": "trend.points", "to": "load.points"})
    assert ok.json()["ok"] and ok.json()["inputs"] == {"points": "trend.skeleton"}
    b = bad.json()
    assert not b["ok"]
    assert b["problems"][0]["where"] == "nodes.trend.inputs.points"
    assert "type mismatch: expects Points, got Curve from spline.curves" in b["message"]
    assert not cycle.json()["ok"]
    assert "unknown input port" in cycle.json()["message"] or "cycle" in cycle.json()["message"]


def test_layout_gives_every_node_a_box(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        lay = c.get("/api/layout").json()
        posted = c.post("/api/layout", json=section_graph()).json()
    assert set(lay["nodes"]) == {"load", "trend", "spline"}
    assert lay["nodes"]["load"]["saved"] and lay["nodes"]["load"]["x"] == 10
    xs = [posted["nodes"][n]["x"] for n in ("trend", "spline")]
    assert xs[0] < xs[1]  # left to right
    assert posted["wires"][0]["type"] in ("Points", "Skeleton")


def test_files_open_save_and_save_as(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        listing = c.get("/api/files").json()
        graphs = c.get("/api/files?dir=graphs&ext=json").json()
        doc = c.get("/api/graph").json()["graph"]
        doc["nodes"]["trend"]["ui"] = {"x": 300, "y": 40}
        assert c.put("/api/graph", json=doc).status_code == 200
        saved = c.post("/api/save").json()
        as_new = c.post("/api/save", json={"path": "copy.json"}).json()
        again = c.post("/api/save", json={"path": "graphs/section.json"})
        opened = c.post("/api/open", json={"path": "graphs/section.json"}).json()
    assert [e["name"] for e in listing["entries"]] == ["data", "graphs"]
    assert graphs["entries"] == [e for e in graphs["entries"] if e["name"].endswith(".json")]
    on_disk = json.loads((served / "graphs" / "section.json").read_text())
    assert on_disk == doc and saved["saved"] == "graphs/section.json"
    copy = json.loads((served / "copy.json").read_text())
    assert copy["nodes"]["load"]["params"]["path"] == "data/section.xyz"  # same file
    assert as_new["path"] == "copy.json"
    assert again.status_code == 409  # exists and is not the current file
    assert opened["graph"] == on_disk and opened["path"] == "graphs/section.json"


def test_download_is_the_graph_file_text(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        r = c.get("/api/download")
    assert "attachment" in r.headers["content-disposition"]
    assert json.loads(r.text) == json.loads((served / "graphs" / "section.json").read_text())


def test_events_stream_node_states_and_the_run_end(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served, debounce=0.05) as c:
        c.post("/api/run")
        doc = c.get("/api/graph").json()["graph"]
        doc["nodes"]["trend"]["params"]["radius"] = 0.09
        with c.stream("GET", "/api/events?until=run-end") as r:
            assert r.headers["content-type"].startswith("text/event-stream")
            c.put("/api/graph", json=doc)
            text = "".join(r.iter_text())
    events = [block for block in text.split("\n\n") if block.startswith("event:")]
    names = [e.split("\n")[0].split(": ", 1)[1] for e in events]
    assert names[0] == "hello"
    assert "node" in names and "run-start" in names and names[-1] == "run-end"
    last = json.loads(events[-1].split("\ndata: ", 1)[1])
    assert last["report"]["nodes"]["load"]["status"] == "cached"
    assert last["report"]["nodes"]["trend"]["status"] == "executed"


def test_an_empty_canvas(tmp_path) -> None:
    with client(tmp_path, graph=None) as c:
        r = c.get("/api/graph").json()
        report = c.post("/api/run").json()
    assert r["graph"]["nodes"] == {} and r["path"] is None
    assert report["nodes"] == {}


def test_the_page_says_how_to_build_a_missing_bundle(tmp_path, monkeypatch) -> None:
    served = make_served(tmp_path)
    from curveflow.serve import static

    monkeypatch.setattr(static, "STATIC_DIR", tmp_path / "nothing")
    with client(served) as c:
        r = c.get("/", headers={"accept": "text/html"})
    assert r.status_code == 503 and "npm ci" in r.text and "API works" in r.text


def test_packed_preview_of_a_skeleton_without_junctions() -> None:
    """An open skeleton has no junction: its (0, 2) array packs as shape [0, 2]."""
    import base64

    import numpy as np

    from curveflow.nodes.types import Skeleton
    from curveflow.serve.preview import encode_value

    line = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]])
    out = encode_value(Skeleton(line[[0, 2]], (line,), [[0, 1]]), encoding="base64")
    assert out["junctions"]["shape"] == [0, 2] and out["junctions"]["base64"] == ""
    assert out["ends"]["shape"] == [2, 2]
    ends = np.frombuffer(base64.b64decode(out["ends"]["base64"]), "<f4").reshape(2, 2)
    assert np.allclose(ends + out["ends"]["offset"], line[[0, 2]])
