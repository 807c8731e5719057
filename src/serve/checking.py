"""A graph document checked for the server: what can run, what cannot and why.

The canvas edits drafts: a node just added, not yet wired, must not stop the rest of
the graph from re-solving, as in Grasshopper. :func:`check` therefore splits a
document into

- ``problems``: every problem, exactly as ``curveflow validate`` reports them, plus
  file params that lead outside the served folder;
- ``runnable``: the sub-document of the nodes that have no problem and whose upstream
  nodes have none either (it compiles on its own);
- ``blocked``: the other nodes, ``"invalid"`` (a problem of their own) or
  ``"skipped"`` (an upstream node is invalid), with the reason;
- ``signatures``: per runnable node, a digest of its type, version, params, folder and
  the signatures of its sources. Two revisions give a node the same signature exactly
  when it would be given the same inputs and params, so an edit of the canvas layout
  (``ui``) or of an unrelated node leaves it unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx

from curveflow.graph.errors import GraphError, Problem
from curveflow.graph.keys import canonical_json, digest
from curveflow.graph.paths import resolve_path
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.validate import Plan, compile_graph
from curveflow.serve.sandbox import Root

__all__ = ["Checked", "check", "problem_records", "sources"]


@dataclass(frozen=True)
class Checked:
    problems: tuple[Problem, ...]
    runnable: dict[str, Any]
    blocked: Mapping[str, tuple[str, str]]  # node → ("invalid" | "skipped", reason)
    signatures: Mapping[str, str]
    plan: Plan | None

    @property
    def valid(self) -> bool:
        return not self.problems


def problem_records(problems: Any) -> list[dict[str, str]]:
    """Problems as JSON records ``{"where", "message"}``."""
    return [{"where": p.where, "message": p.message} for p in problems]


def sources(decl: Any) -> list[str]:
    """The node ids a node declaration reads from (malformed references left out)."""
    if not isinstance(decl, Mapping) or not isinstance(decl.get("inputs"), Mapping):
        return []
    out = []
    for ref in decl["inputs"].values():
        for r in ref if isinstance(ref, list) else [ref]:
            if isinstance(r, str) and "." in r:
                out.append(r.split(".", 1)[0])
    return out


def _problems(doc: Any, registry: Registry) -> list[Problem]:
    try:
        compile_graph(doc, registry)
    except GraphError as exc:
        return list(exc.problems)
    return []


def _owner(where: str, ids: list[str]) -> str | None:
    for node_id in ids:
        if where == f"nodes.{node_id}" or where.startswith(f"nodes.{node_id}."):
            return node_id
    return None


def _cycle_members(nodes: Mapping[str, Any]) -> set[str]:
    g = nx.DiGraph()
    g.add_edges_from((s, n) for n, d in nodes.items() for s in sources(d) if s in nodes)
    return {n for comp in nx.strongly_connected_components(g) if len(comp) > 1 for n in comp} \
        | {n for n in g if g.has_edge(n, n)}


def _outside_root(plan: Plan, base_dir: Path, root: Root) -> list[Problem]:
    out = []
    for node_id, node in plan.nodes.items():
        params = node.params.model_dump(mode="json")
        for name in (*node.spec.path_params("read"), *node.spec.path_params("write")):
            values = params.get(name)
            for v in values if isinstance(values, list) else [values]:
                if isinstance(v, str) and v and not root.contains(resolve_path(v, base_dir)):
                    out.append(Problem(f"nodes.{node_id}.params.{name}",
                                       f"{v!r} lies outside the served folder {root.path} "
                                       f"(start curveflow serve with a --root that contains "
                                       f"it)"))
    return out


def check(doc: Any, base_dir: Path, root: Root, registry: Registry = REGISTRY) -> Checked:
    """Check ``doc`` (a parsed graph document; relative paths resolve against
    ``base_dir``) for running inside ``root``."""
    problems = _problems(doc, registry)
    nodes = doc.get("nodes") if isinstance(doc, Mapping) else None
    if not isinstance(nodes, Mapping) or any(
            p.where != "nodes" and not p.where.startswith("nodes.") for p in problems):
        # a problem of the document itself: nothing runs
        reason = "; ".join(str(p) for p in problems)
        blocked = {n: ("invalid", reason) for n in (nodes or {})}
        return Checked(tuple(problems), {}, blocked, {}, None)
    ids = sorted(nodes, key=len, reverse=True)  # "a-b" before "a"
    own: dict[str, list[str]] = {}
    for p in problems:
        node_id = _owner(p.where, ids)
        if node_id is not None:
            own.setdefault(node_id, []).append(str(p))
    for node_id in _cycle_members(nodes) if any(p.where == "nodes" for p in problems) else ():
        own.setdefault(node_id, []).append("nodes: the node is part of a cycle")
    runnable, blocked = _split(nodes, own)
    plan = _compile(doc, runnable, registry)
    escaped = _outside_root(plan, base_dir, root) if plan is not None else []
    if escaped:
        problems += escaped
        for p in escaped:
            own.setdefault(_owner(p.where, ids) or "", []).append(str(p))
        runnable, blocked = _split(nodes, own)
        plan = _compile(doc, runnable, registry)
    if plan is None and runnable:  # not expected: the parts were valid on their own
        blocked = {**blocked, **{n: ("invalid", "the node could not be planned")
                                 for n in runnable}}
        runnable = {}
    return Checked(tuple(problems), runnable, blocked,
                   _signatures(plan, base_dir) if plan else {}, plan)


def _compile(doc: Mapping[str, Any], runnable: dict[str, Any], registry: Registry
             ) -> Plan | None:
    if not runnable:
        return None
    try:
        return compile_graph({**doc, "nodes": runnable}, registry)
    except GraphError:
        return None


def _split(nodes: Mapping[str, Any], own: Mapping[str, list[str]]
           ) -> tuple[dict[str, Any], dict[str, tuple[str, str]]]:
    blocked: dict[str, tuple[str, str]] = {n: ("invalid", "\n".join(r)) for n, r in own.items()
                                           if n in nodes}
    changed = True
    while changed:
        changed = False
        for node_id, decl in nodes.items():
            if node_id in blocked:
                continue
            bad = [s for s in sources(decl) if s in blocked]
            if bad:
                blocked[node_id] = ("skipped", f"upstream node {bad[0]} is "
                                               f"{blocked[bad[0]][0]}")
                changed = True
    runnable = {n: d for n, d in nodes.items() if n not in blocked}
    return runnable, blocked


def _signatures(plan: Plan, base_dir: Path) -> dict[str, str]:
    sigs: dict[str, str] = {}
    for node_id in plan.order:  # sources first
        node = plan.nodes[node_id]
        inputs = {port: [f"{sigs[w.node]}.{w.port}" for w in wires]
                  for port, wires in node.inputs.items()}
        sigs[node_id] = digest("serve-node", canonical_json({
            "type": node.spec.type_name, "version": node.spec.version,
            "params": node.params.model_dump(mode="json"), "inputs": inputs,
            "base": str(base_dir)}))
    return sigs
