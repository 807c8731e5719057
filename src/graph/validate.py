"""Validation of graph documents: every problem at once, each naming node and field.

:func:`compile_graph` turns a parsed graph document into a :class:`Plan` (validated
params, typed wiring, execution order, which nodes map over lists) or raises
:class:`GraphError` listing all problems. Nothing is mutated and nothing runs.
"""

from __future__ import annotations

import importlib.util
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import networkx as nx
from pydantic import ValidationError

from curveflow.graph.errors import GraphError, Problem
from curveflow.graph.ports import type_name
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.spec import NodeSpec, Params

__all__ = ["FORMAT_VERSION", "Plan", "PlannedNode", "Wire", "compile_graph", "param_problems"]

FORMAT_VERSION = 1
NODE_ID = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*\Z")  # \Z: no trailing newline
TOP_KEYS = {"curveflow", "name", "description", "nodes"}
NODE_KEYS = {"type", "params", "inputs", "comment", "ui"}


@dataclass(frozen=True)
class Wire:
    """A connection from ``node.port``."""

    node: str
    port: str

    def __str__(self) -> str:
        return f"{self.node}.{self.port}"


@dataclass(frozen=True)
class PlannedNode:
    """A validated node. ``list_inputs[port]``: a list arrives there at run time;
    ``mapped``: the engine runs the node once per list item (a list arrives at a
    single-item port); ``list_outputs[port]``: the port carries a list at run time."""

    id: str
    spec: NodeSpec
    params: Params
    inputs: Mapping[str, tuple[Wire, ...]]
    list_inputs: Mapping[str, bool]
    mapped: bool
    list_outputs: Mapping[str, bool]


@dataclass(frozen=True)
class Plan:
    nodes: Mapping[str, PlannedNode]
    order: tuple[str, ...]
    dag: nx.DiGraph


def _show(value: Any) -> str:
    try:
        return json.dumps(value, ensure_ascii=False)
    except (TypeError, ValueError):
        return repr(value)


def _pydantic_message(err: Mapping[str, Any], model: type[Params]) -> str:
    kind, ctx, got = err["type"], err.get("ctx") or {}, err.get("input")
    bounds = {"greater_than_equal": ("≥", "ge"), "greater_than": (">", "gt"),
              "less_than_equal": ("≤", "le"), "less_than": ("<", "lt")}
    if kind in bounds:
        sym, key = bounds[kind]
        return f"must be {sym} {ctx[key]} (got {_show(got)})"
    if kind == "extra_forbidden":
        return f"unknown param (known params: {', '.join(model.model_fields) or 'none'})"
    if kind == "missing":
        return "required param is missing"
    if kind == "literal_error":
        return f"must be one of {ctx.get('expected')} (got {_show(got)})"
    msg = str(err.get("msg", "invalid value"))
    msg = msg[0].lower() + msg[1:] if msg else msg
    return f"{msg} (got {_show(got)})"


def param_problems(node_id: str, spec: NodeSpec, params: Any) -> tuple[list[Problem], Any]:
    """Validate ``params`` against the node's model; the problems and the model (or None)."""
    where = f"nodes.{node_id}.params"
    if not isinstance(params, Mapping):
        return [Problem(where, f"must be an object (got {_show(params)})")], None
    try:
        return [], spec.params.model_validate(dict(params))
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"])
            problems.append(Problem(f"{where}.{loc}" if loc else where,
                                    _pydantic_message(err, spec.params)))
        return problems, None


def _missing_libraries(node_id: str, spec: NodeSpec) -> list[Problem]:
    out = []
    for module, extra in spec.requires.items():
        if importlib.util.find_spec(module) is None:
            out.append(Problem(f"nodes.{node_id}.type",
                               f"{spec.type_name} needs the Python package {module!r}: "
                               f'pip install "curveflow[{extra}]"'))
    return out


def _parse_wires(where: str, ref: Any) -> tuple[list[Wire], list[Problem]]:
    refs = ref if isinstance(ref, list) else [ref]
    wires, problems = [], []
    for r in refs:
        if not isinstance(r, str) or r.count(".") < 1 or not all(r.split(".", 1)):
            problems.append(Problem(
                where, f'must name a source as "node_id.port" (got {_show(r)})'))
        else:
            node, port = r.split(".", 1)
            wires.append(Wire(node, port))
    if isinstance(ref, list) and not ref:
        problems.append(Problem(where, "an empty list of sources"))
    return wires, problems


def _check_top(doc: Any) -> list[Problem]:
    if not isinstance(doc, Mapping):
        return [Problem("graph", f"must be a JSON object (got {type(doc).__name__})")]
    problems = [Problem(k, "unknown top-level field (allowed: curveflow, name, description, "
                           "nodes)") for k in doc if k not in TOP_KEYS]
    if type(doc.get("curveflow")) is not int or doc["curveflow"] != FORMAT_VERSION:
        problems.append(Problem("curveflow", f"format version must be {FORMAT_VERSION} "
                                             f"(got {_show(doc.get('curveflow'))})"))
    for key in ("name", "description"):
        if key in doc and not isinstance(doc[key], str):
            problems.append(Problem(key, f"must be a string (got {_show(doc[key])})"))
    if not isinstance(doc.get("nodes"), Mapping):
        problems.append(Problem("nodes", "must be an object mapping node ids to nodes"))
    return problems


def _check_node(node_id: str, decl: Any, registry: Registry
                ) -> tuple[list[Problem], NodeSpec | None, Any, dict[str, list[Wire]]]:
    where = f"nodes.{node_id}"
    problems: list[Problem] = []
    if not NODE_ID.match(node_id):
        problems.append(Problem(where, "node id must be letters, digits, _ or - "
                                       "(no dots), starting with a letter or _"))
    if not isinstance(decl, Mapping):
        return [*problems, Problem(where, "must be an object with a type")], None, None, {}
    problems += [Problem(f"{where}.{k}", "unknown field (allowed: type, params, inputs, "
                                         "comment, ui)") for k in decl if k not in NODE_KEYS]
    spec = registry.get(decl.get("type")) if isinstance(decl.get("type"), str) else None
    if spec is None:
        hint = registry.suggest(decl["type"]) if isinstance(decl.get("type"), str) else []
        more = f" (did you mean {', '.join(hint)}?)" if hint else ""
        problems.append(Problem(f"{where}.type",
                                f"unknown node type {_show(decl.get('type'))}{more}"))
        return problems, None, None, {}
    problems += _missing_libraries(node_id, spec)
    perr, params = param_problems(node_id, spec, decl.get("params", {}))
    problems += perr
    inputs = decl.get("inputs", {})
    wires: dict[str, list[Wire]] = {}
    if not isinstance(inputs, Mapping):
        problems.append(Problem(f"{where}.inputs", "must be an object mapping ports to sources"))
        inputs = {}
    for port, ref in inputs.items():
        if port not in spec.inputs:
            known = ", ".join(spec.inputs) or "none"
            problems.append(Problem(f"{where}.inputs.{port}",
                                    f"unknown input port of {spec.type_name} (ports: {known})"))
            continue
        ws, errs = _parse_wires(f"{where}.inputs.{port}", ref)
        wires[port] = ws
        problems += errs
    for port, inp in spec.inputs.items():
        if not inp.optional and port not in inputs:
            problems.append(Problem(f"{where}.inputs.{port}",
                                    f"required input is not connected ({spec.type_name} "
                                    f"needs {'/'.join(type_name(c) for c in inp.classes)})"))
    return problems, spec, params, wires


def _check_wires(node_id: str, wires: dict[str, list[Wire]], specs: Mapping[str, NodeSpec],
                 known: set[str]) -> list[Problem]:
    problems = []
    spec = specs[node_id]
    for port, ws in wires.items():
        want = spec.inputs[port].classes
        for w in ws:
            where = f"nodes.{node_id}.inputs.{port}"
            if w.node not in known:
                problems.append(Problem(where, f"refers to a missing node {w.node!r}"))
            elif w.node in specs:
                out = specs[w.node].outputs.get(w.port)
                if out is None:
                    ports = ", ".join(specs[w.node].outputs)
                    problems.append(Problem(where, f"{w.node} has no output {w.port!r} "
                                                   f"(outputs: {ports})"))
                elif not issubclass(out.type, want):
                    problems.append(Problem(where, f"type mismatch: expects "
                                                   f"{' or '.join(type_name(c) for c in want)}, "
                                                   f"got {type_name(out.type)} from {w}"))
    return problems


def compile_graph(doc: Any, registry: Registry = REGISTRY) -> Plan:
    """Validate a parsed graph document and plan its execution."""
    problems = _check_top(doc)
    nodes_doc = doc.get("nodes") if isinstance(doc, Mapping) else None
    if not isinstance(nodes_doc, Mapping):
        raise GraphError(problems)
    specs: dict[str, NodeSpec] = {}
    params: dict[str, Any] = {}
    wiring: dict[str, dict[str, list[Wire]]] = {}
    for node_id, decl in nodes_doc.items():
        errs, spec, p, wires = _check_node(node_id, decl, registry)
        problems += errs
        if spec is not None:
            specs[node_id], params[node_id], wiring[node_id] = spec, p, wires
    known = set(nodes_doc)
    for node_id, wires in wiring.items():
        problems += _check_wires(node_id, wires, specs, known)
    dag = nx.DiGraph()
    dag.add_nodes_from(nodes_doc)
    for node_id, wires in wiring.items():
        dag.add_edges_from((w.node, node_id) for ws in wires.values() for w in ws
                           if w.node in known)
    if not nx.is_directed_acyclic_graph(dag):  # fast; find_cycle only to name the cycle
        cycle = nx.find_cycle(dag)
        path = " → ".join([*(a for a, _ in cycle), cycle[0][0]])
        problems.append(Problem("nodes", f"the graph has a cycle: {path}"))
    if problems:
        raise GraphError(problems)
    return _plan(dag, specs, params, wiring)


def _plan(dag: nx.DiGraph, specs: Mapping[str, NodeSpec], params: Mapping[str, Any],
          wiring: Mapping[str, dict[str, list[Wire]]]) -> Plan:
    order = tuple(nx.lexicographical_topological_sort(dag))
    planned: dict[str, PlannedNode] = {}
    for node_id in order:
        spec = specs[node_id]
        wires = wiring[node_id]

        list_inputs = {port: len(ws) > 1 or any(planned[w.node].list_outputs[w.port]
                                                for w in ws)
                       for port, ws in wires.items()}
        mapped = any(is_list for port, is_list in list_inputs.items()
                     if not spec.inputs[port].many)
        list_outputs = {port: out.many or mapped for port, out in spec.outputs.items()}
        planned[node_id] = PlannedNode(node_id, spec, params[node_id],
                                       {p: tuple(ws) for p, ws in wires.items()}, list_inputs,
                                       mapped, list_outputs)
    return Plan(planned, order, dag)
