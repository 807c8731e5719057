"""Safety of ``curveflow serve``: local by default, the token on every request, Host
and Origin checked, files only inside --root, only registered nodes, clear 4xx answers,
a body limit, and a server that keeps serving through failures and 20 clients."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx2 as httpx
import pytest
import uvicorn
from serve_support import BASE, TOKEN, client, make_served, section_graph

from curveflow.serve.app import create_app


def test_serve_binds_localhost_by_default_and_prints_the_token_url(tmp_path) -> None:
    served = make_served(tmp_path)
    env = {**os.environ, "CURVEFLOW_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.Popen([sys.executable, "-m", "curveflow.cli", "serve",
                             "graphs/section.json", "--port", "0"], cwd=served, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline() for _ in range(3)]
        url = re.search(r"http://127\.0\.0\.1:(\d+)/\?token=(\S+)", lines[2])
        assert url, lines
        assert "127.0.0.1 only" in lines[1]
        port, token = url.groups()
        base = f"http://127.0.0.1:{port}"
        assert httpx.get(f"{base}/api/state").status_code == 401
        assert httpx.get(f"{base}/api/state?token=wrong").status_code == 401
        r = httpx.get(url.group(0), follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == "/"
        cookie = r.headers["set-cookie"]
        assert f"curveflow_token_{port}={token}" in cookie
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        with httpx.Client(base_url=base) as browser:
            browser.cookies.set(f"curveflow_token_{port}", token)
            assert browser.get("/api/state").status_code == 200
    finally:
        proc.terminate()
        proc.wait(10)


def test_every_request_needs_the_token(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        anonymous = httpx.Client(transport=c._transport, base_url=BASE)
        paths = ["/api/nodes", "/api/graph", "/api/state", "/api/files", "/api/events",
                 "/api/value/load/points", "/api/download", "/", "/app.js"]
        for path in paths:
            r = anonymous.get(path)
            assert r.status_code == 401, path
        assert anonymous.put("/api/graph", json=section_graph()).status_code == 401
        assert anonymous.post("/api/run").status_code == 401
        assert anonymous.get(f"/api/state?token={TOKEN}").status_code == 200
        page = anonymous.get("/", headers={"accept": "text/html"})
        assert "text/html" in page.headers["content-type"] and "token" in page.text


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8765", "127.0.0.1.nip.io",
                                  "localhost.evil.example"])
def test_dns_rebinding_hosts_are_refused(tmp_path, host) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        r = c.get("/api/graph", headers={"host": host})
    assert r.status_code == 403 and r.json()["error"] == "bad_host"


@pytest.mark.parametrize("host", ["127.0.0.1:8765", "localhost:8765", "[::1]:8765"])
def test_local_hosts_are_served(tmp_path, host) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        assert c.get("/api/graph", headers={"host": host}).status_code == 200


@pytest.mark.parametrize("headers", [
    {"origin": "http://evil.example"},
    {"origin": "null"},
    {"origin": "http://127.0.0.1:9999"},
    {"sec-fetch-site": "cross-site"},
    {"sec-fetch-site": "same-site"},
])
def test_requests_from_other_pages_are_refused(tmp_path, headers) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        before = c.get("/api/graph").json()
        put = c.put("/api/graph", json=section_graph(), headers=headers)
        get = c.get("/api/graph", headers=headers)
        after = c.get("/api/graph").json()
    assert put.status_code == get.status_code == 403
    assert put.json()["error"] == "cross_origin"
    assert after["revision"] == before["revision"]


def test_a_link_from_another_page_still_needs_the_token(tmp_path) -> None:
    served = make_served(tmp_path)
    nav = {"sec-fetch-site": "cross-site", "sec-fetch-mode": "navigate"}
    with client(served) as c:
        anonymous = httpx.Client(transport=c._transport, base_url=BASE)
        assert anonymous.get("/", headers=nav).status_code == 401
        assert anonymous.get(f"/?token={TOKEN}", headers=nav).status_code == 303
        assert c.put("/api/graph", json=section_graph(),
                     headers={**nav, "sec-fetch-mode": "cors"}).status_code == 403


def test_same_origin_requests_pass_and_no_cors_headers_are_sent(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served) as c:
        same = c.put("/api/graph", json=section_graph(),
                     headers={"origin": BASE, "sec-fetch-site": "same-origin"})
        pre = c.options("/api/graph", headers={"origin": "http://evil.example",
                                               "access-control-request-method": "PUT"})
        plain = c.get("/api/graph")
    assert same.status_code == 200
    assert pre.status_code == 403
    for r in (same, pre, plain):
        assert not any(k.lower().startswith("access-control-") for k in r.headers)


def test_an_allowed_dev_origin(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served, allowed_origins=["http://127.0.0.1:5173"]) as c:
        r = c.get("/api/graph", headers={"origin": "http://127.0.0.1:5173",
                                         "sec-fetch-site": "same-site"})
    assert r.status_code == 200


def test_file_access_stays_inside_the_root(tmp_path) -> None:
    served = make_served(tmp_path)
    outside = tmp_path / "secret.json"
    outside.write_text(json.dumps(section_graph()))
    (served / "link.json").symlink_to(outside)
    (served / "linkdir").symlink_to(tmp_path)
    with client(served) as c:
        checks = {
            "up": c.get("/api/files?dir=.."),
            "up2": c.get("/api/files?dir=graphs/../.."),
            "abs": c.get("/api/files", params={"dir": str(tmp_path)}),
            "linkdir": c.get("/api/files?dir=linkdir"),
            "open_up": c.post("/api/open", json={"path": "../secret.json"}),
            "open_abs": c.post("/api/open", json={"path": str(outside)}),
            "open_link": c.post("/api/open", json={"path": "link.json"}),
            "open_home": c.post("/api/open", json={"path": "~/x.json"}),
            "save_up": c.post("/api/save", json={"path": "../stolen.json"}),
            "save_link": c.post("/api/save", json={"path": "linkdir/stolen.json"}),
            "new_up": c.post("/api/new", json={"path": "../new.json"}),
        }
        listing = c.get("/api/files").json()
    for name, r in checks.items():
        assert r.status_code == 403, name
        assert r.json()["error"] == "outside_root", name
    assert {e["name"] for e in listing["entries"]} == {"data", "graphs"}  # links left out
    assert not (tmp_path / "stolen.json").exists()


def test_node_file_params_outside_the_root_do_not_run(tmp_path) -> None:
    served = make_served(tmp_path)
    (tmp_path / "outside.xyz").write_text("0 0\n1 1\n2 0\n")
    doc = section_graph()
    doc["nodes"]["load"]["params"]["path"] = "../../outside.xyz"
    doc["nodes"]["write"] = {"type": "io.write_points", "params": {"path": "/tmp/../"
                             + str(tmp_path.relative_to("/")) + "/written.ply"},
                             "inputs": {"points": "trend.points"}}
    with client(served) as c:
        r = c.put("/api/graph", json=doc)
        draft = c.put("/api/graph?draft=1", json=doc).json()
        report = c.post("/api/run").json()
    assert r.status_code == 422
    wheres = {p["where"] for p in r.json()["problems"]}
    assert wheres == {"nodes.load.params.path", "nodes.write.params.path"}
    assert "outside the served folder" in r.json()["problems"][0]["message"]
    assert not draft["valid"]
    assert {n: v["status"] for n, v in report["nodes"].items()} == {
        "load": "invalid", "trend": "skipped", "spline": "skipped", "write": "invalid"}
    assert not (tmp_path / "written.ply").exists()


def test_only_registered_node_types_are_instantiated(tmp_path) -> None:
    served = make_served(tmp_path)
    doc = section_graph()
    doc["nodes"]["evil"] = {"type": "os.system", "params": {"command": "touch pwned"}}
    doc["nodes"]["imp"] = {"type": "__import__", "params": {}}
    with client(served) as c:
        r = c.put("/api/graph", json=doc)
    assert r.status_code == 422
    msgs = {p["where"]: p["message"] for p in r.json()["problems"]}
    assert msgs["nodes.evil.type"].startswith('unknown node type "os.system"')
    assert "nodes.imp.type" in msgs
    assert not (served / "pwned").exists()


def test_malformed_requests_get_clear_json_4xx(tmp_path) -> None:
    served = make_served(tmp_path)
    deep = "[" * 100_000 + "]" * 100_000
    with client(served, raise_server_exceptions=False) as c:
        answers = {
            "not_json": c.put("/api/graph", content=b"{nope"),
            "deep": c.put("/api/graph", content=deep.encode()),
            "empty": c.put("/api/graph", content=b""),
            "array": c.put("/api/graph", json=[1, 2]),
            "null_top": c.put("/api/graph", content=b"null"),
            "nodes_list": c.put("/api/graph", json={"curveflow": 1, "nodes": []}),
            "open_int": c.post("/api/open", json={"path": 3}),
            "open_missing": c.post("/api/open", json={"path": "nope.json"}),
            "open_dir": c.post("/api/open", json={"path": "graphs"}),
            "open_no_path": c.post("/api/open", json={}),
            "connect_bad": c.post("/api/connect", json={"from": "x", "to": 3}),
            "params_list": c.post("/api/validate/params", json=["x"]),
            "bad_method": c.delete("/api/graph"),
            "no_route": c.get("/api/nothing"),
            "bad_item": c.get("/api/value/load/points?item=x"),
            "bad_encoding": c.get("/api/value/load/points?encoding=png"),
            "utf": c.put("/api/graph", content=b"\xff\xfe{"),
        }
        # the same malformed value queries once the node has solved: the answer may not
        # depend on the solve state (before, item=x on a solved non-list value was a 200)
        assert c.post("/api/run").json()["nodes"]["load"]["status"] in ("executed", "cached")
        for q in ("item=x", "item=1.5", "encoding=png", "max_points=0", "samples=a"):
            answers[f"solved {q}"] = c.get(f"/api/value/load/points?{q}")
        assert c.get("/api/value/load/points?item=0").status_code == 200
    for name, r in answers.items():
        assert 400 <= r.status_code < 500, (name, r.status_code, r.text)
        body = r.json()
        assert body["error"] and body["message"], name
        assert "Traceback" not in r.text, name


def test_an_internal_error_is_json_500_and_the_server_goes_on(tmp_path, monkeypatch) -> None:
    served = make_served(tmp_path)
    from curveflow.serve import routes

    def broken(*a, **k):
        raise ZeroDivisionError("a deliberate bug")

    monkeypatch.setattr(routes, "layered_layout", broken)
    with client(served, raise_server_exceptions=False) as c:
        r = c.get("/api/layout")
        after = c.get("/api/graph")
    assert r.status_code == 500 and r.json()["error"] == "internal_error"
    assert "ZeroDivisionError" in r.json()["message"] and "Traceback" not in r.text
    assert after.status_code == 200


def test_bodies_over_the_limit_are_refused_and_the_server_goes_on(tmp_path) -> None:
    served = make_served(tmp_path)
    doc = section_graph()
    doc["description"] = "x" * 5000
    with client(served, max_body=4096) as c:
        big = c.put("/api/graph", json=doc)

        def chunks():
            for _ in range(10):
                yield b" " * 1000

        streamed = c.put("/api/graph", content=chunks())
        small = c.put("/api/graph", json=section_graph())
    assert big.status_code == 413 and big.json()["error"] == "too_large"
    assert streamed.status_code == 413
    assert small.status_code == 200


def _failing_graph(root: Path) -> dict:
    (root / "data" / "broken.xyz").write_text("this is not\na point file\n")
    doc = section_graph()
    doc["nodes"]["load"]["params"]["path"] = "data/broken.xyz"
    return doc


def test_a_failing_node_is_reported_and_the_server_goes_on(tmp_path) -> None:
    served = make_served(tmp_path)
    with client(served, graph=None) as c:
        c.put("/api/graph", json=_failing_graph(served))
        report = c.post("/api/run").json()
        value = c.get("/api/value/spline/curves")
        c.put("/api/graph", json=section_graph())
        fixed = c.post("/api/run").json()
    assert report["nodes"]["load"]["status"] == "failed" and report["nodes"]["load"]["error"]
    assert report["nodes"]["trend"]["status"] == "skipped"
    assert value.status_code == 409 and value.json()["status"] == "skipped"
    assert fixed["nodes"]["spline"]["status"] in ("executed", "cached")


@pytest.fixture
def live_server(tmp_path):
    """A real uvicorn server on 127.0.0.1 (a free port), in a thread."""
    served = make_served(tmp_path)
    import socket

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)  # nodelay
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    app = create_app(root=served, graph=served / "graphs" / "section.json", token=TOKEN,
                     cache_dir=tmp_path / "cache", port=port, debounce=0.05, max_body=4096)
    server = uvicorn.Server(uvicorn.Config(app, log_level="error", lifespan="on"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}", served
    server.should_exit = True
    thread.join(10)


def test_twenty_concurrent_clients_and_an_oversized_request(live_server) -> None:
    base, _served = live_server
    headers = {"Authorization": f"Bearer {TOKEN}"}
    with httpx.Client(base_url=base, headers=headers, timeout=60) as c:
        doc = c.get("/api/graph").json()["graph"]
        assert c.post("/api/run").status_code == 200
    events_seen = []

    def listener() -> None:
        with httpx.Client(base_url=base, headers=headers, timeout=60) as c, \
                c.stream("GET", "/api/events?until=run-end") as r:
            events_seen.append("".join(r.iter_text()).count("event:"))

    def worker(i: int) -> list[int]:
        codes = []
        with httpx.Client(base_url=base, headers=headers, timeout=60) as c:
            for k in range(5):
                mine = json.loads(json.dumps(doc))
                mine["nodes"]["trend"]["ui"] = {"x": i, "y": k}
                if i % 5 == 0:
                    mine["nodes"]["trend"]["params"]["radius"] = 0.08 + 0.001 * (k + 1)
                codes.append(c.put("/api/graph", json=mine).status_code)
                codes.append(c.get("/api/state").status_code)
                codes.append(c.get("/api/value/load/points?max_points=50").status_code)
                codes.append(c.get("/api/nodes").status_code)
        return codes

    listeners = [threading.Thread(target=listener) for _ in range(3)]
    for t in listeners:
        t.start()
    with ThreadPoolExecutor(20) as pool:
        results = list(pool.map(worker, range(20)))
    big = httpx.put(f"{base}/api/graph", headers=headers, content=b" " * 10_000)
    with httpx.Client(base_url=base, headers=headers, timeout=60) as c:
        final = c.post("/api/run")
        still = c.get("/api/graph")
    for t in listeners:
        t.join(60)
    codes = [code for r in results for code in r]
    assert len(codes) == 400
    assert set(codes) <= {200, 409}, sorted(set(codes))
    assert codes.count(200) > 300
    assert big.status_code == 413
    assert final.status_code == 200 and still.status_code == 200
    assert len(events_seen) == 3 and all(n >= 2 for n in events_seen)
