"""File paths in params: resolution, the checks ``validate`` and ``run`` share, and
rebasing when a graph is saved elsewhere.

A param declared :data:`~curveflow.graph.spec.InputPath` names a file the node reads, one
declared :data:`~curveflow.graph.spec.OutputPath` a file it writes. A relative path
resolves against the graph file's folder (``base_dir``); ``~`` is expanded. Symbolic links
are *not* resolved: a path names what the user wrote, and a write to a link is refused
(see :mod:`curveflow.graph.atomic`).

Before anything runs, :func:`path_problems` checks, for every node:

- each file read exists, is a regular file (a directory, a FIFO or a device such as
  ``/dev/zero`` would hang or never end when hashed) and is readable;
- each file written can be created (not a link, not a directory, its first existing
  ancestor a folder), and no two writers share one file (it would alternate between
  runs, and each writer's cache entry would keep re-running the other), nor does a node
  that runs once per list item write one file for every item.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from curveflow.graph.atomic import check_writable_target
from curveflow.graph.errors import InputError, Problem
from curveflow.graph.keys import regular_file_stat
from curveflow.graph.registry import Registry
from curveflow.graph.validate import Plan, PlannedNode

__all__ = ["NodePaths", "node_paths", "path_problems", "rebase_paths", "resolve_path"]


def resolve_path(value: str, base_dir: Path | str) -> str:
    """The absolute, normalised form of ``value`` (relative to ``base_dir``); symbolic
    links are kept as written."""
    p = os.path.expanduser(value)
    return os.path.normpath(p if os.path.isabs(p) else os.path.join(base_dir, p))


@dataclass(frozen=True)
class NodePaths:
    """A node's JSON params with its path params resolved, and those paths by param."""

    params: dict[str, Any]
    reads: dict[str, str]
    writes: dict[str, str]


def node_paths(node: PlannedNode, base_dir: Path) -> NodePaths:
    params = node.params.model_dump(mode="json")
    found: dict[str, dict[str, str]] = {"read": {}, "write": {}}
    for role, paths in found.items():
        for name in node.spec.path_params(role):
            if isinstance(params.get(name), str) and params[name]:
                params[name] = paths[name] = resolve_path(params[name], base_dir)
    return NodePaths(params, found["read"], found["write"])


def _read_problem(path: str) -> str | None:
    try:
        regular_file_stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return f"file not found: {path}"
    except PermissionError:
        return f"cannot read {path}: permission denied"
    except InputError as exc:
        return str(exc)
    except OSError as exc:
        return f"cannot read {path}: {exc.strerror or exc}"
    if not os.access(path, os.R_OK):
        return f"cannot read {path}: permission denied"
    return None


def path_problems(plan: Plan, base_dir: Path) -> list[Problem]:
    """Every problem with the files the plan's nodes read and write (module docstring)."""
    problems: list[Problem] = []
    writers: dict[str, str] = {}
    for node_id in plan.order:
        node = plan.nodes[node_id]
        paths = node_paths(node, base_dir)
        for name, path in paths.reads.items():
            msg = _read_problem(path)
            if msg:
                problems.append(Problem(f"nodes.{node_id}.params.{name}", msg))
        for name, path in paths.writes.items():
            where = f"nodes.{node_id}.params.{name}"
            msg = check_writable_target(path)
            if msg:
                problems.append(Problem(where, msg))
            if path in writers:
                problems.append(Problem(where, f"{path} is also written by {writers[path]}: "
                                               "two writers on one file overwrite each other"))
            else:
                writers[path] = where
            if node.mapped:
                problems.append(Problem(where, "this node runs once per list item, and every "
                                               f"item would overwrite {path}"))
    return problems


def rebase_paths(nodes: Mapping[str, Any], registry: Registry, old_base: Path,
                 new_base: Path) -> dict[str, Any]:
    """A copy of graph ``nodes`` whose relative path params, written for ``old_base``,
    name the same files from ``new_base`` (relative still where the two share a root,
    absolute otherwise)."""
    if os.path.normpath(old_base) == os.path.normpath(new_base):
        return {k: v for k, v in nodes.items()}
    out: dict[str, Any] = {}
    for node_id, decl in nodes.items():
        spec = registry.get(decl.get("type", "")) if isinstance(decl, Mapping) else None
        params = decl.get("params") if spec is not None else None
        if not isinstance(params, Mapping):
            out[node_id] = decl
            continue
        names = {*spec.path_params("read"), *spec.path_params("write")}
        new_params = dict(params)
        for name in names:
            value = params.get(name)
            if isinstance(value, str) and value and not os.path.isabs(
                    os.path.expanduser(value)):
                target = resolve_path(value, old_base)
                try:
                    new_params[name] = os.path.relpath(target, new_base)
                except ValueError:  # another drive (Windows)
                    new_params[name] = target
        out[node_id] = {**decl, "params": new_params}
    return out
