"""The graph model: JSON graph files and the equivalent Python API.

A graph file::

    {"curveflow": 1, "name": "gravity-refine", "description": "...",
     "nodes": {
       "load":    {"type": "io.read_points", "params": {"path": "cloud.xyz"}},
       "gravity": {"type": "method.gravity", "params": {"iterations": 3},
                   "inputs": {"points": "load.points"}}}}

An input names its source as ``"node_id.port"``, or a list of them (their values are
concatenated into one list). The same graph in Python::

    g = Graph("gravity-refine")
    load = g.add("io.read_points", path="cloud.xyz")
    grav = g.add("method.gravity", points=load.points, iterations=3)
    result = g.run()
    result[grav.points]

Keyword arguments of :meth:`Graph.add` that are output references become inputs, the
rest params; both are validated at once with the file loader's messages. JSON ↔ API
round-trips exactly: params are stored as given, defaults are not filled in.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx

from curveflow.graph.atomic import atomic_write_bytes
from curveflow.graph.errors import GraphError, Problem, RunError, UserError
from curveflow.graph.executors import Executor, make_executor
from curveflow.graph.jsonload import parse_strict
from curveflow.graph.paths import path_problems, rebase_paths
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.scheduler import Handle, NodeRecord, ProgressEvent, Scheduler
from curveflow.graph.store import Cache, DiskStore, MemoryStore, default_cache_dir
from curveflow.graph.validate import FORMAT_VERSION, NODE_ID, Plan, compile_graph

__all__ = ["Graph", "NodeHandle", "OutputRef", "RunResult", "load_graph_document"]

_MEMORY = MemoryStore()


@dataclass(frozen=True)
class OutputRef:
    """A reference to ``node.port``, as written in graph files."""

    node: str
    port: str

    def __str__(self) -> str:
        return f"{self.node}.{self.port}"


class NodeHandle:
    """Returned by :meth:`Graph.add`; its attributes are the node's output ports."""

    def __init__(self, graph: Graph, node_id: str) -> None:
        self._graph = graph
        self.id = node_id

    def __getattr__(self, port: str) -> OutputRef:
        if port.startswith("_"):
            raise AttributeError(port)
        spec = self._graph.registry.get(self._graph.nodes[self.id]["type"])
        if spec is None or port not in spec.outputs:
            ports = ", ".join(spec.outputs) if spec else ""
            raise AttributeError(f"nodes.{self.id} has no output {port!r} (outputs: {ports})")
        return OutputRef(self.id, port)

    def __repr__(self) -> str:
        return f"<node {self.id}: {self._graph.nodes[self.id]['type']}>"


def _ref_text(v: Any) -> str | list[str] | None:
    if isinstance(v, OutputRef):
        return str(v)
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, OutputRef) for x in v):
        return [str(x) for x in v]
    return None


def load_graph_document(path: str | Path) -> Any:
    """Parse a graph file strictly (:mod:`curveflow.graph.jsonload`): malformed JSON,
    repeated keys, huge or non-finite numbers and deep nesting become a
    :class:`GraphError`. The document is not validated here (see :func:`compile_graph`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise GraphError([Problem(str(path), "graph file not found")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GraphError([Problem(str(path), f"cannot read graph file: {exc}")]) from None
    try:
        doc, problems = parse_strict(text)
    except json.JSONDecodeError as exc:
        raise GraphError([Problem(f"{path}:{exc.lineno}:{exc.colno}",
                                  f"invalid JSON: {exc.msg}")]) from None
    if problems:
        raise GraphError(problems)
    return doc


class Graph:
    """A curveflow graph: node declarations as JSON-able data plus a run method."""

    def __init__(self, name: str = "graph", description: str = "", *,
                 base_dir: str | Path | None = None, registry: Registry = REGISTRY) -> None:
        self.name = name
        self.description = description
        self.nodes: dict[str, dict[str, Any]] = {}
        self.base_dir = Path(base_dir) if base_dir is not None else None
        self.registry = registry
        self._planned: tuple[str, Plan] | None = None

    # -- building -----------------------------------------------------------------------

    def add(self, type_name: str, *, id: str | None = None, **kwargs: Any) -> NodeHandle:
        """Add a node; kwargs that are :class:`OutputRef` s are inputs, others params."""
        node_id = id or self._fresh_id(type_name)
        if node_id in self.nodes:
            raise GraphError([Problem(f"nodes.{node_id}", "a node with this id exists")])
        decl: dict[str, Any] = {"type": type_name}
        params = {k: v for k, v in kwargs.items() if _ref_text(v) is None}
        inputs = {k: _ref_text(v) for k, v in kwargs.items() if _ref_text(v) is not None}
        if params:
            decl["params"] = params
        if inputs:
            decl["inputs"] = inputs
        trial = {**self.nodes, node_id: decl}
        problems = self._problems(trial, only=node_id)
        if problems:
            raise GraphError(problems)
        self.nodes[node_id] = decl
        return NodeHandle(self, node_id)

    def _fresh_id(self, type_name: str) -> str:
        base = type_name.rsplit(".", 1)[-1]
        if not NODE_ID.match(base):
            base = type_name.replace(".", "_")
        node_id, n = base, 2
        while node_id in self.nodes:
            node_id, n = f"{base}_{n}", n + 1
        return node_id

    def _problems(self, nodes: dict[str, Any], only: str) -> list[Problem]:
        """Problems of node ``only`` within ``nodes`` (the others are already valid)."""
        sub = {only: nodes[only]}
        for ref in _sources(nodes[only]):
            src = ref.split(".", 1)[0]
            if src in nodes:
                sub[src] = {"type": nodes[src]["type"], "params": nodes[src].get("params", {})}
        try:
            compile_graph(self._document(sub), self.registry)
        except GraphError as exc:
            return [p for p in exc.problems
                    if p.where == f"nodes.{only}" or p.where.startswith(f"nodes.{only}.")]
        return []

    # -- JSON -----------------------------------------------------------------------------

    def _document(self, nodes: dict[str, Any]) -> dict[str, Any]:
        doc: dict[str, Any] = {"curveflow": FORMAT_VERSION, "name": self.name}
        if self.description:
            doc["description"] = self.description
        doc["nodes"] = nodes
        return doc

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(self._document(self.nodes)))

    @classmethod
    def from_json(cls, doc: dict[str, Any], *, base_dir: str | Path | None = None,
                  registry: Registry = REGISTRY) -> Graph:
        """A graph from a parsed document; raises :class:`GraphError` listing every
        problem."""
        plan = compile_graph(doc, registry)
        g = cls(doc.get("name", "graph"), doc.get("description", ""), base_dir=base_dir,
                registry=registry)
        g.nodes = json.loads(json.dumps(doc["nodes"]))
        g._planned = (g._signature(), plan)
        return g

    @classmethod
    def load(cls, path: str | Path, *, registry: Registry = REGISTRY) -> Graph:
        path = Path(path)
        return cls.from_json(load_graph_document(path), base_dir=path.resolve().parent,
                             registry=registry)

    def save(self, path: str | Path) -> None:
        """Write the graph as JSON. Relative file paths in params are rewritten to be
        relative to the saved file's folder (they resolve against ``base_dir``, or the
        working directory, here), so the saved graph runs from anywhere."""
        target = Path(os.path.abspath(path))
        doc = self._document(rebase_paths(self.nodes, self.registry, self._base(),
                                          target.parent))
        text = json.dumps(doc, indent=2, ensure_ascii=False) + "\n"
        atomic_write_bytes(target, text.encode("utf-8"))

    def _base(self) -> Path:
        return Path(os.path.abspath(self.base_dir if self.base_dir is not None else Path.cwd()))

    # -- views ----------------------------------------------------------------------------

    def plan(self) -> Plan:
        """The validated execution plan (compiled again only when the nodes changed)."""
        signature = self._signature()
        if self._planned is None or self._planned[0] != signature:
            self._planned = (signature, compile_graph(self._document(self.nodes),
                                                      self.registry))
        return self._planned[1]

    def _signature(self) -> str:
        return json.dumps(self.nodes, sort_keys=True, default=repr)

    def to_networkx(self) -> nx.DiGraph:
        return self.plan().dag

    # -- running --------------------------------------------------------------------------

    def check(self) -> Plan:
        """Validate the graph and the files it reads and writes, as :meth:`run` does
        before running anything; raises :class:`GraphError` listing every problem."""
        plan = self.plan()
        problems = path_problems(plan, self._base())
        if problems:
            raise GraphError(problems)
        return plan

    def run(self, *, cache_dir: str | Path | None = None, use_cache: bool = True,
            executor: str = "threads", workers: int | None = None,
            dask_address: str | None = None,
            progress: Callable[[ProgressEvent], None] | None = None,
            raise_on_error: bool = True, verify_inputs: bool = False) -> RunResult:
        """Run the graph; returns a :class:`RunResult` (values load lazily).

        cache_dir : disk cache folder (default :func:`default_cache_dir`); ignored when
            ``use_cache`` is False, which also bypasses the per-process memory cache.
        executor : a registered executor: ``serial``, ``threads``, ``processes``, ``dask``.
        verify_inputs : hash every file read and written instead of trusting the stat
            fast path (see :class:`~curveflow.graph.keys.FileFingerprints`).
        """
        plan = self.check()
        with make_executor(executor, workers, dask_address) as ex:
            cache, transport = _cache(use_cache, cache_dir, ex)
            sched = Scheduler(plan, cache, ex, self._base(), progress, self.registry,
                              verify_inputs=verify_inputs)
            try:
                sched.run()
            except RunError as exc:
                exc.result = RunResult(self, sched, transport)
                if raise_on_error:
                    raise
                return exc.result
        return RunResult(self, sched, transport)


def _cache(use_cache: bool, cache_dir: str | Path | None, ex: Executor
           ) -> tuple[Cache, tempfile.TemporaryDirectory[str] | None]:
    """The run's cache, and the temporary folder that carries values between processes
    when there is no disk cache (kept as long as the result that may load from it)."""
    if use_cache:
        return Cache(_MEMORY, usable_store(cache_dir or default_cache_dir())), None
    if ex.in_process:
        return Cache(MemoryStore(), None), None
    if not ex.local:
        raise UserError(f"the {ex.name} executor on a remote cluster passes values through "
                        "a cache folder every worker sees: give --cache-dir on a shared "
                        "file system instead of --no-cache")
    transport = tempfile.TemporaryDirectory(prefix="curveflow-run-")
    return Cache(MemoryStore(), DiskStore(transport.name)), transport


def usable_store(cache_dir: str | Path) -> DiskStore:
    """The disk store at ``cache_dir``, after checking that it can be written (a
    :class:`UserError` blaming the folder, not the graph's files, when it cannot)."""
    store = DiskStore(cache_dir)
    try:
        atomic_write_bytes(store.base / "probe", b"curveflow\n")
    except OSError as exc:
        raise UserError(f"the cache folder {cache_dir} is not usable: "
                        f"{exc.strerror or exc} (give another with --cache-dir, or "
                        "--no-cache)") from exc
    except UserError as exc:
        raise UserError(f"the cache folder {cache_dir} is not usable: {exc}") from exc
    return store


def _sources(decl: dict[str, Any]) -> Iterator[str]:
    for ref in (decl.get("inputs") or {}).values():
        yield from ref if isinstance(ref, list) else [ref]


class RunResult:
    """Outputs of a run, loaded on first access; ``records`` says what ran."""

    def __init__(self, graph: Graph, scheduler: Scheduler, transport: Any = None) -> None:
        self.graph = graph
        self._sched = scheduler
        self._transport = transport  # keeps a temporary value folder alive
        self.records: dict[str, NodeRecord] = scheduler.records

    def __getitem__(self, key: OutputRef | str) -> Any:
        if isinstance(key, OutputRef):
            return self.value(key.node, key.port)
        if isinstance(key, str) and "." in key:
            node, port = key.split(".", 1)
            return self.value(node, port)
        return _NodeOutputs(self, key)

    def value(self, node_id: str, port: str) -> Any:
        if node_id not in self._sched.outputs:
            raise KeyError(f"nodes.{node_id} produced no outputs in this run")
        handles: list[Handle] = self._sched.outputs[node_id][port]
        values = [self._sched.value(h) for h in handles]
        return values if self._sched.plan.nodes[node_id].list_outputs[port] else values[0]

    def explicit_graph(self) -> dict[str, Any]:
        """The graph document with every node that expanded at run time replaced by the
        nodes it ran (:func:`~curveflow.graph.expansion.inline`): running it after this
        run executes nothing."""
        from curveflow.graph.expansion import inline

        return inline(self.graph.to_json(), self._sched.expansions)

    @property
    def executed(self) -> list[str]:
        return [n for n, r in self.records.items() if r.status == "executed"]

    @property
    def cached(self) -> list[str]:
        return [n for n, r in self.records.items() if r.status == "cached"]

    def report(self) -> dict[str, Any]:
        return {"graph": self.graph.name,
                "nodes": {n: r.to_json() for n, r in self.records.items()}}


class _NodeOutputs:
    def __init__(self, result: RunResult, node_id: str) -> None:
        self._r, self._id = result, node_id

    def __getitem__(self, port: str) -> Any:
        return self._r.value(self._id, port)
