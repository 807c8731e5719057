"""What several commands share: loading a graph with ``--set`` overrides, the cache
folder option and the record of a graph's last run."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from curveflow.graph.errors import GraphError, Problem
from curveflow.graph.keys import digest
from curveflow.graph.model import Graph, load_graph_document
from curveflow.graph.registry import REGISTRY
from curveflow.graph.scheduler import resolve_path
from curveflow.graph.store import default_cache_dir

__all__ = ["add_cache_dir", "apply_overrides", "cache_dir", "last_run_file", "load"]


def add_cache_dir(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache-dir", help=f"disk cache folder (default {default_cache_dir()})")


def cache_dir(args: argparse.Namespace) -> Path:
    return Path(args.cache_dir) if args.cache_dir else default_cache_dir()


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(doc: dict[str, Any], sets: Sequence[str]) -> dict[str, Any]:
    """A copy of ``doc`` with ``NODE.PARAM=VALUE`` overrides; relative path params given
    on the command line resolve against the working directory."""
    doc = json.loads(json.dumps(doc))
    problems = []
    nodes = doc.get("nodes") if isinstance(doc.get("nodes"), dict) else {}
    for item in sets:
        target, sep, raw = item.partition("=")
        node_id, dot, param = target.partition(".")
        if not sep or not dot or not param:
            problems.append(Problem(f"--set {item}", "must look like NODE.PARAM=VALUE"))
            continue
        if node_id not in nodes or not isinstance(nodes[node_id], dict):
            problems.append(Problem(f"--set {item}", f"there is no node {node_id!r}"))
            continue
        value = _parse_value(raw)
        spec = REGISTRY.get(nodes[node_id].get("type", ""))
        if spec is not None and isinstance(value, str) and (
                param in spec.path_params("read") or param in spec.path_params("write")):
            value = resolve_path(value, Path.cwd())
        nodes[node_id].setdefault("params", {})[param] = value
    if problems:
        raise GraphError(problems)
    return doc


def load(path: str, sets: Sequence[str]) -> Graph:
    """The graph file at ``path`` with ``--set`` overrides, validated."""
    doc = apply_overrides(load_graph_document(path), sets)
    return Graph.from_json(doc, base_dir=Path(path).resolve().parent)


def last_run_file(cache: Path, graph_path: str) -> Path:
    """Where ``curveflow run`` records the last run of a graph (read by ``graph``)."""
    return cache / "runs" / f"{digest('run', str(Path(graph_path).resolve()))}.json"
