"""The point-format registry: one :class:`PointFormat` entry per file format.

A format family is one module of :mod:`curveflow.nodes.io.formats` that calls
:func:`register` for each format it implements; every module of that package is
imported on first use, so adding a format is adding one file there. Everything that
needs to know the formats (:func:`~curveflow.nodes.io.points_io.read_points`, the
``io.*`` nodes and their validation, the docs) reads this table.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import pkgutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import Progress, install_hint, require

__all__ = [
    "PointFormat",
    "RawCloud",
    "ReadRequest",
    "detect_format",
    "extensions",
    "format_names",
    "get",
    "load_libraries",
    "missing_libraries",
    "register",
]

#: what a reader returns: coordinates ``(n, 2|3)`` (any float dtype) and attributes.
RawCloud = tuple[np.ndarray, dict[str, np.ndarray]]


@dataclass(frozen=True)
class ReadRequest:
    """The format-specific read options; a format accepts those in its ``read_options``."""

    columns: Mapping[str, Any] | None = None
    delimiter: str | None = None
    skip_rows: int = 0
    scan: int | None = None
    progress: Progress | None = None

    def given(self) -> list[str]:
        """Names of the options set to something other than their default."""
        defaults = ReadRequest()
        return [k for k in ("columns", "delimiter", "skip_rows", "scan")
                if getattr(self, k) != getattr(defaults, k)]


@dataclass(frozen=True)
class PointFormat:
    """One file format.

    name : the ``format`` param value (``"las"``).
    extensions : lower-case file extensions with the dot (``(".las",)``).
    read : ``(path, request) -> (xyz, attributes)``; raises :class:`InputError` naming
        the file for a file it cannot read.
    write : ``(points, tmp_path, **options) -> None``; writes the complete file at
        ``tmp_path`` (the caller renames it into place).
    description : one line for docs and ``--help``.
    requires : importable module → the curveflow extra that installs it (``None``: a
        core dependency); checked when a graph is validated and before a read or write.
    attributes : the per-point attributes a round trip keeps: ``True`` every numeric
        one, else the names kept (``()`` none).
    exact : a write/read round trip returns the float64 coordinates bit for bit.
    offset : survey-grid coordinates (e.g. 5e5, 5.4e6 m) are stored relative to a
        float64 offset, so a non-exact format still keeps sub-mm precision there.
    needs_3d : the format stores x, y and z: 2D points are written with z = 0.
    read_options : the :class:`ReadRequest` options it accepts besides ``progress``.
    progress : reports progress inside a read (others report only its end).
    provenance : ``(path, request) -> dict`` reading the georeferencing a file carries
        (``offset`` [x, y, z], ``crs``: WKT or ``EPSG:<code>``; see
        :attr:`Points.meta <curveflow.nodes.types.Points>`) from its header; None: none.
    """

    name: str
    extensions: tuple[str, ...]
    read: Callable[[str, ReadRequest], RawCloud]
    write: Callable[..., None]
    description: str
    requires: Mapping[str, str | None] = field(default_factory=dict)
    attributes: bool | tuple[str, ...] = True
    exact: bool = True
    offset: bool = False
    needs_3d: bool = False
    read_options: frozenset[str] = frozenset()
    progress: bool = False
    provenance: Callable[[str, ReadRequest], dict[str, Any]] | None = None


_FORMATS: dict[str, PointFormat] = {}
_loaded = False


def register(fmt: PointFormat) -> PointFormat:
    """Add ``fmt`` to the table; a name or extension already taken is a ``ValueError``."""
    if fmt.name in _FORMATS:
        raise ValueError(f"point format {fmt.name!r} is already registered")
    taken = {e for f in _FORMATS.values() for e in f.extensions} & set(fmt.extensions)
    if taken:
        raise ValueError(f"point format {fmt.name!r}: extension(s) {sorted(taken)} are "
                         f"already registered")
    _FORMATS[fmt.name] = fmt
    return fmt


def _load() -> dict[str, PointFormat]:
    """Import every module of :mod:`curveflow.nodes.io.formats` once (each registers)."""
    global _loaded
    if not _loaded:
        _loaded = True
        from curveflow.nodes.io import formats

        for mod in sorted(pkgutil.iter_modules(formats.__path__), key=lambda m: m.name):
            importlib.import_module(f"{formats.__name__}.{mod.name}")
    return _FORMATS


def format_names() -> tuple[str, ...]:
    """Every format name, in registration order (text first, then binary)."""
    return tuple(_load())


def extensions() -> dict[str, str]:
    """File extension → format name."""
    return {e: f.name for f in _load().values() for e in f.extensions}


def get(name: str) -> PointFormat:
    """The entry of format ``name`` (``KeyError`` if unknown)."""
    return _load()[name]


def detect_format(path: str, fmt: str | None = None) -> PointFormat:
    """The format of ``path``: ``fmt`` when given, else from the file extension.

    Raises :class:`InputError` naming the file for an unknown format or extension."""
    table = _load()
    if fmt:
        f = fmt.lower().lstrip(".")
        if f not in table:
            raise InputError(f"{path}: unknown point format {fmt!r}; use one of "
                             f"{', '.join(table)}")
        return table[f]
    ext = os.path.splitext(path)[1].lower()
    by_ext = extensions()
    if ext not in by_ext:
        raise InputError(
            f"{path}: cannot tell the point format from the extension {ext or '(none)'!r}; "
            f"rename the file to one of {', '.join(sorted(by_ext))} or pass "
            f"format= (one of {', '.join(table)})")
    return table[by_ext[ext]]


def missing_libraries(fmt: PointFormat, verb: str) -> list[str]:
    """One message with the install line per library of ``fmt`` that is not installed
    (found without importing it: cheap enough for validation)."""
    out = []
    for module, extra in fmt.requires.items():
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            out.append(f"{verb} .{fmt.name} needs the Python package {module!r}, which is "
                       f"not installed: {install_hint(module, extra)}")
    return out


def load_libraries(fmt: PointFormat, verb: str) -> None:
    """Import the libraries of ``fmt``; ``ImportError`` with the install line if one is
    missing."""
    for module, extra in fmt.requires.items():
        require(module, f"{verb} .{fmt.name}", extra)

