"""What several commands share: loading a graph with ``--set`` overrides, the cache
folder option, the record of a graph's last run, and the file an internal error's
traceback is written to."""

from __future__ import annotations

import argparse
import json
import os
import re
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from curveflow.graph.atomic import atomic_write_bytes
from curveflow.graph.errors import GraphError, Problem
from curveflow.graph.jsonload import parse_strict
from curveflow.graph.keys import digest
from curveflow.graph.model import Graph, load_graph_document
from curveflow.graph.paths import resolve_path
from curveflow.graph.registry import REGISTRY
from curveflow.graph.store import default_cache_dir
from curveflow.graph.validate import compile_graph

__all__ = ["add_cache_dir", "apply_overrides", "cache_dir", "last_run_file", "load",
           "positive_int", "write_traceback"]


def add_cache_dir(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache-dir", help=f"disk cache folder (default {default_cache_dir()})")


def cache_dir(args: argparse.Namespace) -> Path:
    return Path(args.cache_dir) if args.cache_dir else default_cache_dir()


def positive_int(text: str) -> int:
    """argparse type of counts such as ``--workers``."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer (got {text!r})")
    return value


def _parse_value(item: str, raw: str) -> tuple[Any, list[Problem]]:
    """A ``--set`` value: strict JSON where it parses, else the text itself."""
    try:
        return parse_strict(raw, f"--set {item}")
    except json.JSONDecodeError:
        return raw, []


def apply_overrides(doc: Any, sets: Sequence[str]) -> Any:
    """A copy of ``doc`` with ``NODE.PARAM=VALUE`` overrides; relative path params given
    on the command line resolve against the working directory. A document that is no
    graph at all is returned for validation to report."""
    if not sets:
        return doc
    if not isinstance(doc, Mapping) or not isinstance(doc.get("nodes"), Mapping):
        compile_graph(doc)  # raises GraphError naming what is wrong
    doc = json.loads(json.dumps(doc))
    problems: list[Problem] = []
    nodes = doc["nodes"]
    for item in sets:
        target, sep, raw = item.partition("=")
        node_id, dot, param = target.partition(".")
        if not sep or not dot or not param:
            problems.append(Problem(f"--set {item}", "must look like NODE.PARAM=VALUE"))
            continue
        if node_id not in nodes or not isinstance(nodes[node_id], dict):
            problems.append(Problem(f"--set {item}", f"there is no node {node_id!r}"))
            continue
        value, errs = _parse_value(item, raw)
        if errs:
            problems += errs
            continue
        spec = REGISTRY.get(nodes[node_id].get("type", "")) \
            if isinstance(nodes[node_id].get("type"), str) else None
        if spec is not None and isinstance(value, str) and (
                param in spec.path_params("read") or param in spec.path_params("write")):
            value = resolve_path(value, Path.cwd())
        params = nodes[node_id].setdefault("params", {})
        if not isinstance(params, dict):
            problems.append(Problem(f"nodes.{node_id}.params",
                                    "must be an object (--set cannot add to it)"))
            continue
        params[param] = value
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


def write_traceback(text: str, label: str, cache: Path | None = None) -> Path:
    """Write an internal error's traceback to a new file and return its path: under
    ``<cache>/crashes/`` when that folder can be written, else the system temp folder."""
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", label)
    name = f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}-{safe}.txt"
    for folder in ([cache / "crashes"] if cache is not None else []) + \
            [Path(tempfile.gettempdir()) / "curveflow-crashes"]:
        try:
            atomic_write_bytes(folder / name, text.encode("utf-8", "replace"))
            return folder / name
        except Exception:  # try the next folder
            continue
    raise OSError("no folder to write the traceback to")
