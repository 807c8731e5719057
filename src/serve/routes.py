"""The HTTP API of ``curveflow serve`` (documented request by request in
docs/serve-api.md). Handlers are thin: they parse, call the session, runner, sandbox
or preview, and answer JSON."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import anyio
from starlette.requests import Request
from starlette.responses import Response, StreamingResponse
from starlette.routing import BaseRoute, Mount, Route

from curveflow.graph.errors import GraphError, Problem
from curveflow.graph.layout import STATUS_COLOURS, layered_layout, port_colour
from curveflow.graph.ports import type_name
from curveflow.graph.validate import compile_graph, param_problems
from curveflow.serve.app import JSON, ApiError, Context
from curveflow.serve.checking import problem_records
from curveflow.serve.preview import MAX_POINTS, encode_value
from curveflow.serve.sandbox import OutsideRoot
from curveflow.serve.session import Snapshot, document_text
from curveflow.serve.static import StaticBundle, index

__all__ = ["ROUTES"]

MAX_POINTS_LIMIT = 2_000_000
RUN_TIMEOUT = 3600.0


def _ctx(request: Request) -> Context:
    return request.app.state.ctx


async def _body(request: Request) -> Any:
    raw = await request.body()
    if not raw.strip():
        raise ApiError(400, "bad_request", "the request needs a JSON body")
    try:
        return json.loads(raw)
    except (ValueError, RecursionError) as exc:
        raise ApiError(400, "bad_json", f"the request body is not valid JSON: {exc}") from exc


async def _object(request: Request, *required: str) -> dict[str, Any]:
    body = await _body(request)
    if not isinstance(body, dict):
        raise ApiError(400, "bad_request", "the request body must be a JSON object "
                                           f"(got {type(body).__name__})")
    missing = [k for k in required if k not in body]
    if missing:
        raise ApiError(400, "bad_request", f"the request body needs {', '.join(missing)}")
    return body


async def _optional_object(request: Request) -> dict[str, Any]:
    return await _object(request) if (await request.body()).strip() else {}


def _graph_view(ctx: Context, snap: Snapshot) -> dict[str, Any]:
    return {"revision": snap.revision, "path": ctx.session.relpath(snap),
            "valid": snap.checked.valid, "problems": problem_records(snap.checked.problems),
            "graph": snap.doc}


def _client_path(ctx: Context, rel: Any, **kw: Any) -> Path:
    try:
        return ctx.root.resolve(rel, **kw)
    except OutsideRoot as exc:
        raise ApiError(403, "outside_root", str(exc)) from exc
    except FileNotFoundError as exc:
        raise ApiError(404, "not_found", str(exc)) from exc


# -- catalogue, session --------------------------------------------------------------------

async def nodes(request: Request) -> Response:
    ctx = _ctx(request)
    text = json.dumps([s.describe() for s in ctx.registry], default=str)  # as `nodes --json`
    return Response(text, media_type="application/json")


async def style(request: Request) -> Response:
    ctx = _ctx(request)
    types = sorted({type_name(c) for s in ctx.registry for p in s.inputs.values()
                    for c in p.classes} | {type_name(o.type) for s in ctx.registry
                                           for o in s.outputs.values()})
    return JSON({"ports": {t: port_colour(t) for t in types}, "status": STATUS_COLOURS})


async def session_info(request: Request) -> Response:
    ctx = _ctx(request)
    snap = ctx.session.snapshot
    return JSON({"revision": snap.revision, "path": ctx.session.relpath(snap),
                 "root": str(ctx.root.path), "name": snap.doc.get("name"),
                 "bundle": StaticBundle.present(), "max_body": ctx.max_body,
                 "max_points": MAX_POINTS})


# -- the graph -----------------------------------------------------------------------------

async def get_graph(request: Request) -> Response:
    ctx = _ctx(request)
    return JSON(_graph_view(ctx, ctx.session.snapshot))


def _accept(ctx: Context, snap: Snapshot) -> Response:
    ctx.hub.publish("graph", {"revision": snap.revision, "path": ctx.session.relpath(snap)})
    ctx.runner.edited(snap)
    return JSON(_graph_view(ctx, snap))


async def put_graph(request: Request) -> Response:
    ctx = _ctx(request)
    doc = await _body(request)
    draft = request.query_params.get("draft", "").lower() in ("1", "true", "yes")
    try:
        snap = ctx.session.replace(doc, strict=not draft)
    except GraphError as exc:
        raise ApiError(422, "invalid_graph", str(exc).splitlines()[0],
                       problems=problem_records(exc.problems),
                       revision=ctx.session.snapshot.revision) from exc
    return _accept(ctx, snap)


async def validate_graph(request: Request) -> Response:
    doc = await _body(request)
    try:
        compile_graph(doc, _ctx(request).registry)
    except GraphError as exc:
        return JSON({"valid": False, "problems": problem_records(exc.problems)})
    return JSON({"valid": True, "problems": []})


async def validate_params(request: Request) -> Response:
    ctx = _ctx(request)
    body = await _object(request, "type")
    node_id = body.get("node", "node")
    spec = ctx.registry.get(body["type"]) if isinstance(body["type"], str) else None
    if spec is None:
        hint = ctx.registry.suggest(body["type"]) if isinstance(body["type"], str) else []
        more = f" (did you mean {', '.join(hint)}?)" if hint else ""
        problems = [Problem(f"nodes.{node_id}.type", f"unknown node type "
                                                     f"{json.dumps(body['type'])}{more}")]
    else:
        problems, _ = param_problems(str(node_id), spec, body.get("params", {}))
    return JSON({"valid": not problems, "problems": problem_records(problems)})


def _parse_ref(text: Any, what: str) -> tuple[str, str]:
    if not isinstance(text, str) or "." not in text or not all(text.split(".", 1)):
        raise ApiError(400, "bad_request", f'"{what}" must name a port as "node.port" '
                                           f"(got {json.dumps(text)})")
    node, port = text.split(".", 1)
    return node, port


async def connect(request: Request) -> Response:
    """Would wiring ``from`` into ``to`` be accepted? The engine's own messages."""
    ctx = _ctx(request)
    body = await _object(request, "from", "to")
    src, src_port = _parse_ref(body["from"], "from")
    dst, dst_port = _parse_ref(body["to"], "to")
    doc = body.get("graph", ctx.session.snapshot.doc)
    nodes = doc.get("nodes") if isinstance(doc, Mapping) else None
    if not isinstance(nodes, Mapping) or dst not in nodes or src not in nodes:
        missing = [n for n in (src, dst) if not isinstance(nodes, Mapping) or n not in nodes]
        raise ApiError(404, "not_found", f"no node {missing[0]!r} in the graph")
    decl = dict(nodes[dst]) if isinstance(nodes[dst], Mapping) else {}
    spec = ctx.registry.get(decl.get("type", "")) if isinstance(decl.get("type"), str) else None
    inputs = dict(decl.get("inputs") or {}) if isinstance(decl.get("inputs"), Mapping) else {}
    many = bool(spec and dst_port in spec.inputs and spec.inputs[dst_port].many)
    mode = body.get("mode", "add" if many else "replace")
    if mode not in ("add", "replace"):
        raise ApiError(400, "bad_request", f'"mode" must be "add" or "replace" (got {mode!r})')
    old = inputs.get(dst_port)
    old_list = [] if old is None else old if isinstance(old, list) else [old]
    ref = f"{src}.{src_port}"
    new: Any = ref if mode == "replace" or not old_list else \
        [*(r for r in old_list if r != ref), ref]
    inputs[dst_port] = new
    trial = {**doc, "nodes": {**nodes, dst: {**decl, "inputs": inputs}}}
    where = f"nodes.{dst}.inputs.{dst_port}"
    try:
        compile_graph(trial, ctx.registry)
        problems: list[Problem] = []
    except GraphError as exc:
        problems = [p for p in exc.problems if (p.where == where and ref in p.message) or
                    (p.where == where and "unknown input port" in p.message) or
                    (p.where == "nodes" and "cycle" in p.message)]
        if any(p.where == where and "has no output" in p.message for p in exc.problems):
            problems += [p for p in exc.problems if p.where == where and
                         "has no output" in p.message and p not in problems]
    return JSON({"ok": not problems, "problems": problem_records(problems),
                 "message": "; ".join(str(p) for p in problems), "inputs": {dst_port: new}})


async def layout(request: Request) -> Response:
    ctx = _ctx(request)
    if request.method == "POST":
        doc = await _body(request)
        revision = None
    else:
        snap = ctx.session.snapshot
        doc, revision = snap.doc, snap.revision
    nodes = doc.get("nodes") if isinstance(doc, Mapping) else None
    if not isinstance(nodes, Mapping):
        raise ApiError(400, "bad_request", "the graph needs a nodes object")
    return JSON({"revision": revision, **layered_layout(nodes, ctx.registry).to_json()})


# -- running -------------------------------------------------------------------------------

async def run(request: Request) -> Response:
    ctx = _ctx(request)
    try:
        report = await anyio.to_thread.run_sync(ctx.runner.solve, RUN_TIMEOUT)
    except TimeoutError as exc:
        raise ApiError(504, "timeout", str(exc)) from exc
    return JSON(report)


async def state(request: Request) -> Response:
    return JSON(_ctx(request).runner.state())


async def events(request: Request) -> Response:
    ctx = _ctx(request)
    q = request.query_params
    limit = _int_param(q, "max_events", None, 1, 1_000_000)
    until = q.get("until") or None
    first = [("hello", {**ctx.runner.state(), "path": ctx.session.relpath(
        ctx.session.snapshot)})]
    return StreamingResponse(ctx.hub.stream(first, limit, until),
                             media_type="text/event-stream",
                             headers={"cache-control": "no-store", "x-accel-buffering": "no"})


def _int_param(q: Mapping[str, str], name: str, default: int | None, lo: int, hi: int
               ) -> int | None:
    if name not in q:
        return default
    try:
        v = int(q[name])
    except ValueError:
        raise ApiError(400, "bad_request", f"{name} must be an integer (got {q[name]!r})") \
            from None
    if not lo <= v <= hi:
        raise ApiError(400, "bad_request", f"{name} must be between {lo} and {hi} (got {v})")
    return v


async def value(request: Request) -> Response:
    ctx = _ctx(request)
    node_id, port = request.path_params["node"], request.path_params["port"]
    snap = ctx.session.snapshot
    decl = (snap.doc.get("nodes") or {}).get(node_id)
    if not isinstance(decl, Mapping):
        raise ApiError(404, "not_found", f"there is no node {node_id!r}")
    spec = ctx.registry.get(decl.get("type", "")) if isinstance(decl.get("type"), str) else None
    if spec is None or port not in spec.outputs:
        ports = ", ".join(spec.outputs) if spec else "none"
        raise ApiError(404, "not_found", f"nodes.{node_id} has no output {port!r} "
                                         f"(outputs: {ports})")
    q = request.query_params
    max_points = _int_param(q, "max_points", MAX_POINTS, 1, MAX_POINTS_LIMIT)
    samples = _int_param(q, "samples", 400, 2, 20_000)
    encoding = q.get("encoding", "json")
    if encoding not in ("json", "base64"):
        raise ApiError(400, "bad_request", f'encoding must be "json" or "base64" '
                                           f"(got {encoding!r})")
    # The query's form is checked before the solve state: a malformed request is a 400
    # whether or not the node has solved yet, and whether its value is a list or not.
    item = q.get("item", "0")
    if item != "all":
        _int_param(q, "item", 0, -(2**63), 2**63)
    result = ctx.runner.result_for(node_id)
    if result is None:
        st = ctx.runner.node_state(node_id)
        status = st.status if st else "stale"
        raise ApiError(409, "not_solved", f"nodes.{node_id} has no value for revision "
                                          f"{snap.revision} (it is {status})"
                       + (f": {st.error}" if st and st.error else ""),
                       status=status, revision=snap.revision)
    got = await anyio.to_thread.run_sync(result.value, node_id, port)
    is_list = isinstance(got, list)  # a list output (port values are never lists)
    out: dict[str, Any] = {"revision": snap.revision, "node": node_id, "port": port,
                           "type": type_name(spec.outputs[port].type), "list": is_list}

    def enc(v: Any) -> dict[str, Any]:
        return encode_value(v, max_points=max_points or MAX_POINTS, samples=samples or 400,
                            encoding=encoding)

    if not is_list:
        out["value"] = await anyio.to_thread.run_sync(enc, got)
        return JSON(out)
    out["items"] = len(got)
    if item == "all":
        share = max(1, (max_points or MAX_POINTS) // max(len(got), 1))
        out["item"] = "all"
        out["values"] = [encode_value(v, max_points=share, samples=samples or 400,
                                      encoding=encoding) for v in got]
        return JSON(out)
    index = _int_param(q, "item", 0, -len(got) if got else 0, max(len(got) - 1, 0))
    if not got:
        raise ApiError(404, "empty_list", f"nodes.{node_id}.{port} is an empty list")
    out["item"] = index
    out["value"] = await anyio.to_thread.run_sync(enc, got[index or 0])
    return JSON(out)


# -- files ---------------------------------------------------------------------------------

async def files(request: Request) -> Response:
    ctx = _ctx(request)
    rel = request.query_params.get("dir", "")
    exts = frozenset(e.strip().lower().lstrip(".") for e in
                     request.query_params.get("ext", "").split(",") if e.strip())
    folder = _client_path(ctx, rel, must_exist=True)
    if not folder.is_dir():
        raise ApiError(400, "not_a_folder", f"{rel}: not a folder")
    entries = ctx.root.listing(rel, exts)
    return JSON({"root": str(ctx.root.path), "dir": ctx.root.relative(folder),
                 "entries": entries})


async def open_file(request: Request) -> Response:
    ctx = _ctx(request)
    body = await _object(request, "path")
    path = _client_path(ctx, body["path"], must_exist=True)
    if not path.is_file():
        raise ApiError(400, "not_a_file", f"{body['path']}: not a file")
    try:
        snap = ctx.session.open(path)
    except GraphError as exc:
        raise ApiError(422, "invalid_graph", str(exc).splitlines()[0],
                       problems=problem_records(exc.problems)) from exc
    return _accept(ctx, snap)


async def new_graph(request: Request) -> Response:
    ctx = _ctx(request)
    body = await _optional_object(request)
    path = _client_path(ctx, body["path"]) if body.get("path") else None
    return _accept(ctx, ctx.session.new(path))


async def save(request: Request) -> Response:
    ctx = _ctx(request)
    body = await _optional_object(request)
    path = _client_path(ctx, body["path"]) if body.get("path") else None
    if path is not None and path.is_dir():
        raise ApiError(400, "is_a_folder", f"{body['path']}: is a folder")
    before = ctx.session.snapshot.revision
    try:
        snap = ctx.session.save(path, overwrite=bool(body.get("overwrite")))
    except FileExistsError as exc:
        raise ApiError(409, "exists", str(exc)) from exc
    except FileNotFoundError as exc:
        raise ApiError(400, "no_path", str(exc)) from exc
    if snap.revision != before:
        _accept(ctx, snap)
    return JSON({**_graph_view(ctx, snap), "saved": ctx.session.relpath(snap)})


async def download(request: Request) -> Response:
    ctx = _ctx(request)
    snap = ctx.session.snapshot
    name = (snap.path.name if snap.path else f"{snap.doc.get('name') or 'graph'}.json")
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in name)
    return Response(document_text(snap.doc), media_type="application/json",
                    headers={"content-disposition": f'attachment; filename="{safe}"',
                             "x-curveflow-revision": str(snap.revision)})


ROUTES: list[BaseRoute] = [
    Route("/", index, methods=["GET"]),
    Route("/api/nodes", nodes, methods=["GET"]),
    Route("/api/style", style, methods=["GET"]),
    Route("/api/session", session_info, methods=["GET"]),
    Route("/api/graph", get_graph, methods=["GET"]),
    Route("/api/graph", put_graph, methods=["PUT"]),
    Route("/api/validate", validate_graph, methods=["POST"]),
    Route("/api/validate/params", validate_params, methods=["POST"]),
    Route("/api/connect", connect, methods=["POST"]),
    Route("/api/layout", layout, methods=["GET", "POST"]),
    Route("/api/run", run, methods=["POST"]),
    Route("/api/state", state, methods=["GET"]),
    Route("/api/events", events, methods=["GET"]),
    Route("/api/value/{node}/{port}", value, methods=["GET"]),
    Route("/api/files", files, methods=["GET"]),
    Route("/api/open", open_file, methods=["POST"]),
    Route("/api/new", new_graph, methods=["POST"]),
    Route("/api/save", save, methods=["POST"]),
    Route("/api/download", download, methods=["GET"]),
    Mount("/", app=StaticBundle()),
]
