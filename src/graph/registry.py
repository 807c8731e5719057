"""The registry of node types: built-ins plus plugins from the ``curveflow.nodes``
entry-point group.

A plugin package declares, in its own pyproject::

    [project.entry-points."curveflow.nodes"]
    mynodes = "mypackage.nodes"

Importing that module registers its nodes with :func:`curveflow.graph.spec.node`.
Plugins are loaded once, the first time a name is looked up that is not built in.
"""

from __future__ import annotations

import difflib
import importlib
import logging
from collections.abc import Iterator
from importlib.metadata import entry_points

from curveflow.graph.spec import NodeSpec

__all__ = ["REGISTRY", "Registry"]

ENTRY_POINT_GROUP = "curveflow.nodes"
_log = logging.getLogger(__name__)


class Registry:
    """Node types by dotted name. Registering a name twice is an error."""

    def __init__(self, builtins: str | None = None) -> None:
        self._specs: dict[str, NodeSpec] = {}
        self._builtins = builtins
        self._loaded = builtins is None
        self._plugins_loaded = False

    def register(self, spec: NodeSpec) -> None:
        old = self._specs.get(spec.type_name)
        if old is not None and old.run is not spec.run:
            raise ValueError(f"node type {spec.type_name!r} is already registered")
        self._specs[spec.type_name] = spec

    def _ensure_builtins(self) -> None:
        if not self._loaded:
            self._loaded = True
            importlib.import_module(self._builtins)  # type: ignore[arg-type]

    def load_plugins(self) -> None:
        """Import every module named in the ``curveflow.nodes`` entry-point group."""
        if self._plugins_loaded:
            return
        self._plugins_loaded = True
        for ep in entry_points(group=ENTRY_POINT_GROUP):
            try:
                ep.load()
            except Exception as exc:  # a broken plugin must not break the built-ins
                _log.warning("curveflow plugin %r failed to load: %s", ep.name, exc)

    def get(self, type_name: str) -> NodeSpec | None:
        self._ensure_builtins()
        if type_name not in self._specs:
            self.load_plugins()
        return self._specs.get(type_name)

    def suggest(self, type_name: str) -> list[str]:
        return difflib.get_close_matches(type_name, list(self.names()), n=3)

    def names(self) -> list[str]:
        self._ensure_builtins()
        self.load_plugins()
        return sorted(self._specs)

    def __iter__(self) -> Iterator[NodeSpec]:
        return (self._specs[n] for n in self.names())

    def __contains__(self, type_name: str) -> bool:
        return self.get(type_name) is not None


REGISTRY = Registry(builtins="curveflow.nodes")
