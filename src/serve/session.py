"""The served graph: one document, its file inside ``--root`` and a revision number.

Every accepted change (a PUT, opening a file, a new graph) gets the next revision;
responses and events carry it, so a client can tell which graph a result belongs to.
The document is kept exactly as given, ``ui`` fields and all, and saved in the graph
file format (``json.dumps(indent=2)``, as :meth:`curveflow.graph.Graph.save` writes).
"""

from __future__ import annotations

import copy
import json
import os
import threading
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from curveflow.graph.atomic import atomic_write_bytes
from curveflow.graph.errors import GraphError, Problem
from curveflow.graph.model import load_graph_document
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.validate import FORMAT_VERSION
from curveflow.serve.checking import Checked, check
from curveflow.serve.sandbox import Root

__all__ = ["Session", "Snapshot", "document_text", "empty_document"]


def empty_document(name: str = "untitled") -> dict[str, Any]:
    return {"curveflow": FORMAT_VERSION, "name": name, "nodes": {}}


def document_text(doc: Any) -> str:
    """A graph document as a graph file's text."""
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


@dataclass(frozen=True)
class Snapshot:
    """One revision of the served graph, checked."""

    revision: int
    doc: dict[str, Any]
    path: Path | None  # the graph file, None for a graph never saved
    base_dir: Path  # where its relative paths resolve
    checked: Checked


class Session:
    """The current graph. Thread-safe; every method returns a :class:`Snapshot`."""

    def __init__(self, root: Root, registry: Registry = REGISTRY) -> None:
        self.root = root
        self.registry = registry
        self._lock = threading.Lock()
        self._snap = self._make(0, empty_document(), None)

    def _make(self, revision: int, doc: dict[str, Any], path: Path | None) -> Snapshot:
        base = path.parent if path is not None else self.root.path
        return Snapshot(revision, doc, path, base, check(doc, base, self.root, self.registry))

    @property
    def snapshot(self) -> Snapshot:
        with self._lock:
            return self._snap

    def relpath(self, snap: Snapshot) -> str | None:
        return self.root.relative(snap.path) if snap.path is not None else None

    def replace(self, doc: Any, *, strict: bool) -> Snapshot:
        """Make ``doc`` the current graph (same file). ``strict``: refuse a document
        with problems (:class:`GraphError`); otherwise keep it as a draft as long as it
        is a JSON object."""
        if not isinstance(doc, dict):
            raise GraphError([Problem("graph", "must be a JSON object (got "
                                               f"{type(doc).__name__})")])
        doc = copy.deepcopy(doc)
        with self._lock:
            snap = self._make(self._snap.revision + 1, doc, self._snap.path)
            if strict and snap.checked.problems:
                raise GraphError(list(snap.checked.problems))
            self._snap = snap
            return snap

    def new(self, path: Path | None = None) -> Snapshot:
        """An empty graph (to be saved at ``path`` when given)."""
        name = path.stem if path is not None else "untitled"
        with self._lock:
            self._snap = self._make(self._snap.revision + 1, empty_document(name), path)
            return self._snap

    def open(self, path: Path) -> Snapshot:
        """Load a graph file; a file with validation problems opens as a draft, a file
        that is not a JSON object raises :class:`GraphError`."""
        doc = load_graph_document(path)
        if not isinstance(doc, dict):
            raise GraphError([Problem(self.root.relative(path), "a graph file must hold a "
                                                                "JSON object")])
        with self._lock:
            self._snap = self._make(self._snap.revision + 1, doc, path.resolve())
            return self._snap

    def save(self, path: Path | None, *, overwrite: bool) -> Snapshot:
        """Write the graph to ``path`` (default: its own file), atomically.

        Saved into another folder, relative file params are rewritten to name the same
        files from there (their resolved paths, hence the cache keys, stay the same).
        Saving over another existing file needs ``overwrite``."""
        with self._lock:
            snap = self._snap
            target = (path or snap.path)
            if target is None:
                raise FileNotFoundError("the graph has no file yet: give a path to save as")
            target = Path(os.path.realpath(target))
            if target != snap.path and target.exists() and not overwrite:
                raise FileExistsError(f"{self.root.relative(target)} exists (save with "
                                      f"overwrite to replace it)")
            doc = _rebase(snap.doc, snap.base_dir, target.parent, self.registry)
            atomic_write_bytes(target, document_text(doc).encode("utf-8"))
            if target == snap.path and doc == snap.doc:
                return snap
            self._snap = self._make(snap.revision + 1, doc, target)
            return self._snap


def _rebase(doc: dict[str, Any], old: Path, new: Path, registry: Registry) -> dict[str, Any]:
    """``doc`` with relative path params made relative to ``new`` instead of ``old``."""
    if old == new or not isinstance(doc.get("nodes"), dict):
        return doc
    doc = copy.deepcopy(doc)
    for decl in doc["nodes"].values():
        spec = registry.get(decl.get("type")) if isinstance(decl, dict) and \
            isinstance(decl.get("type"), str) else None
        params = decl.get("params") if spec is not None else None
        if not isinstance(params, dict):
            continue
        for name in (*spec.path_params("read"), *spec.path_params("write")):
            value = params.get(name)
            if isinstance(value, str) and value and not os.path.isabs(value) \
                    and not value.startswith("~"):
                moved = os.path.relpath(os.path.normpath(old / value), new)
                params[name] = PurePosixPath(Path(moved)).as_posix()
    return doc
