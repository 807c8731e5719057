"""The two-layer result cache: per-process memory and a pickle-free disk store.

The cache is split, as in Hamilton, into *manifests* (task key → what the task
produced: value keys, port types, JSON metadata, blob references, files written) and
*blobs* (content-addressed ``.npz`` files of the values' arrays). A fully cached run reads
only manifests; blobs are read when a value is actually needed.

Disk layout under ``cache_dir``::

    v2/tasks/ab/<task key>.json   manifest, with a checksum of its own content
    v2/blobs/cd/<blake2b>.npz     arrays of one value, named by their content digest
    v2/files/<path digest>.json   stat stamp → content digest memo of input files

Every file is written through :func:`curveflow.graph.atomic.atomic_output` (a temporary
name in the same folder, renamed into place), so a reader never sees half a file and two
processes sharing a cache directory can only race to write identical content. A manifest
that fails to parse, has the wrong shape or whose checksum is wrong, and a blob whose size
or digest is wrong or that is missing, is reported with a warning and treated as a miss,
so the value is recomputed. Arrays of dtype ``object`` are refused: storing them would
need pickle, and nothing read from the cache is ever unpickled.

A manifest records the code fingerprint of the node that made it, so
:meth:`DiskStore.prune` can remove the entries made by code that no longer exists.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import shutil
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from curveflow.graph.atomic import atomic_write_bytes, remove_stale_temps
from curveflow.graph.keys import canonical_json, digest
from curveflow.graph.ports import decode_value, encode_value

__all__ = ["Cache", "CorruptEntry", "DiskStore", "Manifest", "MemoryStore", "PruneStats",
           "UnstorableValue", "default_cache_dir"]

FORMAT = 2
_log = logging.getLogger("curveflow.cache")


def default_cache_dir() -> Path:
    """``$CURVEFLOW_CACHE_DIR``, else ``$XDG_CACHE_HOME/curveflow``, else
    ``~/.cache/curveflow``."""
    env = os.environ.get("CURVEFLOW_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "curveflow"


class CorruptEntry(Exception):
    """A cache entry that exists but cannot be trusted."""


class UnstorableValue(TypeError):
    """A value whose encoding holds arrays that cannot be stored without pickle."""


@dataclass(frozen=True)
class Entry:
    """One stored output value."""

    key: str
    type: str
    meta: dict[str, Any]
    blob: dict[str, Any] | None  # {"digest", "size"} of the .npz, None if no arrays


@dataclass(frozen=True)
class Manifest:
    """What one task produced. ``outputs[port]`` lists its values (one unless the port
    is a list output); ``files`` maps written paths to content digests; ``seconds`` is
    how long the computation took; ``code`` the code fingerprint of the node type."""

    task: str
    node_type: str
    code: str
    outputs: dict[str, list[Entry]]
    files: dict[str, str]
    seconds: float
    summary: dict[str, str]

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "task": self.task,
            "node_type": self.node_type,
            "code": self.code,
            "outputs": {p: [e.__dict__ for e in es] for p, es in self.outputs.items()},
            "files": self.files,
            "seconds": self.seconds,
            "summary": self.summary,
        }

    @classmethod
    def from_json(cls, d: Any) -> Manifest:
        """The manifest of a parsed document; ``ValueError`` for any other shape."""
        try:
            outputs = {str(p): [_entry(e) for e in es] for p, es in d["outputs"].items()}
            m = cls(str(d["task"]), str(d["node_type"]), str(d["code"]), outputs,
                    {str(k): str(v) for k, v in d["files"].items()}, float(d["seconds"]),
                    {str(k): str(v) for k, v in d["summary"].items()})
        except (KeyError, TypeError, AttributeError, ValueError) as exc:
            raise ValueError(f"malformed manifest: {type(exc).__name__}: {exc}") from exc
        return m


def _entry(e: Any) -> Entry:
    blob = e["blob"]
    if blob is not None and not (isinstance(blob.get("digest"), str)
                                 and type(blob.get("size")) is int):
        raise ValueError("malformed blob reference")
    if not isinstance(e["meta"], dict):
        raise ValueError("malformed value metadata")
    return Entry(str(e["key"]), str(e["type"]), e["meta"], blob)


@dataclass
class PruneStats:
    """What :meth:`DiskStore.prune` removed."""

    tasks: int = 0
    blobs: int = 0
    temps: int = 0
    old_formats: int = 0
    bytes: int = 0


class MemoryStore:
    """Per-process layer: manifests and live values, evicted least-recently-used past
    ``max_bytes`` of array data."""

    def __init__(self, max_bytes: int = 2 << 30) -> None:
        self.max_bytes = max_bytes
        self._manifests: dict[str, Manifest] = {}
        self._values: OrderedDict[str, tuple[Any, int]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def manifest(self, task: str) -> Manifest | None:
        return self._manifests.get(task)

    def put_manifest(self, m: Manifest) -> None:
        self._manifests[m.task] = m

    def value(self, key: str) -> Any:
        with self._lock:
            hit = self._values.get(key)
            if hit is None:
                raise KeyError(key)
            self._values.move_to_end(key)
            return hit[0]

    def put_value(self, key: str, value: Any, nbytes: int) -> None:
        with self._lock:
            if key in self._values:
                return
            self._values[key] = (value, nbytes)
            self._bytes += nbytes
            while self._bytes > self.max_bytes and len(self._values) > 1:
                _, (_, n) = self._values.popitem(last=False)
                self._bytes -= n

    def drop(self, task: str) -> None:
        self._manifests.pop(task, None)

    def clear(self) -> None:
        with self._lock:
            self._manifests.clear()
            self._values.clear()
            self._bytes = 0


class DiskStore:
    """Pickle-free on-disk layer (see the module docstring for the layout)."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.base = self.root / f"v{FORMAT}"

    def _task_path(self, task: str) -> Path:
        return self.base / "tasks" / task[:2] / f"{task}.json"

    def _blob_path(self, dig: str) -> Path:
        return self.base / "blobs" / dig[:2] / f"{dig}.npz"

    @property
    def files_dir(self) -> Path:
        return self.base / "files"

    def manifest(self, task: str) -> Manifest | None:
        path = self._task_path(task)
        try:
            text = path.read_bytes()
        except (FileNotFoundError, NotADirectoryError):
            return None
        try:
            m = _parse_manifest(text)
            if m.task != task:
                raise ValueError("manifest of another task")
            return m
        except ValueError as exc:
            _log.warning("cache entry %s is corrupt (%s); recomputing", path, exc)
            self.drop(task)
            return None

    def put_manifest(self, m: Manifest) -> None:
        doc = m.to_json()
        doc["checksum"] = digest(canonical_json(doc))
        atomic_write_bytes(self._task_path(m.task), json.dumps(doc).encode())

    def put_arrays(self, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
        for name, a in arrays.items():
            if not isinstance(a, np.ndarray) or a.dtype.hasobject:
                kind = f"dtype {a.dtype}" if isinstance(a, np.ndarray) else type(a).__name__
                raise UnstorableValue(f"array {name!r} ({kind}) cannot be stored without "
                                      "pickle; the cache stores numeric and string arrays")
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        data = buf.getvalue()
        dig = digest(data)
        path = self._blob_path(dig)
        if not (path.exists() and path.stat().st_size == len(data)):
            atomic_write_bytes(path, data)
        return {"digest": dig, "size": len(data)}

    def arrays(self, blob: dict[str, Any]) -> dict[str, np.ndarray]:
        path = self._blob_path(blob["digest"])
        try:
            data = path.read_bytes()
        except (FileNotFoundError, NotADirectoryError) as exc:
            raise CorruptEntry(f"blob {path} is missing") from exc
        except OSError as exc:
            raise CorruptEntry(f"blob {path} cannot be read: {exc}") from exc
        if len(data) != blob["size"] or digest(data) != blob["digest"]:
            self._discard(path)
            raise CorruptEntry(f"blob {path} is truncated or corrupt")
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                return {k: npz[k] for k in npz.files}
        except (ValueError, OSError) as exc:
            self._discard(path)
            raise CorruptEntry(f"blob {path} cannot be read: {exc}") from exc

    @staticmethod
    def _discard(path: Path) -> None:
        """Remove a corrupt blob, so that the recomputed value is written afresh (a blob
        that exists with the right size is otherwise not rewritten)."""
        with contextlib.suppress(OSError):
            path.unlink()

    def drop(self, task: str) -> None:
        with contextlib.suppress(OSError):
            self._task_path(task).unlink()

    def _walk(self, sub: str) -> Iterator[Path]:
        d = self.base / sub
        return (p for p in d.rglob("*") if p.is_file()) if d.is_dir() else iter(())

    def manifests(self) -> Iterator[tuple[Path, Manifest | None]]:
        """Every manifest file with its content (None when it is corrupt)."""
        for path in self._walk("tasks"):
            if path.name.startswith("."):
                continue
            try:
                yield path, _parse_manifest(path.read_bytes())
            except (OSError, ValueError):
                yield path, None

    def info(self, current: Callable[[Manifest], bool] | None = None) -> dict[str, Any]:
        """Counts and size; with ``current`` (is this entry's code still the code of its
        node type?) also how many entries are stale (made by code that no longer
        exists, or corrupt) and how many bytes of older cache formats lie beside."""
        tasks = blobs = size = stale = 0
        for path, m in self.manifests():
            tasks += 1
            size += _size(path)
            if current is not None and (m is None or not current(m)):
                stale += 1
        for path in self._walk("blobs"):
            if not path.name.startswith("."):
                blobs += 1
                size += _size(path)
        return {"path": str(self.root), "tasks": tasks, "blobs": blobs, "bytes": size,
                "stale": stale, "old_format_bytes": sum(
                    _size(p) for d in self._old_formats() for p in d.rglob("*"))}

    def _old_formats(self) -> list[Path]:
        if not self.root.is_dir():
            return []
        return [d for d in self.root.iterdir()
                if d.is_dir() and d.name[:1] == "v" and d.name[1:].isdigit() and d != self.base]

    def prune(self, current: Callable[[Manifest], bool]) -> PruneStats:
        """Remove the stale entries (see :meth:`info`), then the blobs no remaining
        manifest refers to, the temporary files of killed writers, and older cache
        formats. A run writing into the cache meanwhile loses at worst a blob it just
        wrote, which its next run sees as missing and recomputes."""
        stats = PruneStats()
        keep: set[str] = set()
        for path, m in self.manifests():
            if m is not None and current(m):
                keep.update(e.blob["digest"] for es in m.outputs.values() for e in es
                            if e.blob is not None)
            else:
                stats.bytes += _size(path)
                with contextlib.suppress(OSError):
                    path.unlink()
                    stats.tasks += 1
        for path in self._walk("blobs"):
            if not path.name.startswith(".") and path.stem not in keep:
                stats.bytes += _size(path)
                with contextlib.suppress(OSError):
                    path.unlink()
                    stats.blobs += 1
        for sub in ("tasks", "blobs", "files"):
            d = self.base / sub
            for folder in [d, *(p for p in d.rglob("*") if p.is_dir())] if d.is_dir() else []:
                stats.temps += remove_stale_temps(folder)
        for d in self._old_formats():
            stats.bytes += sum(_size(p) for p in d.rglob("*"))
            shutil.rmtree(d, ignore_errors=True)
            stats.old_formats += 1
        return stats

    def clear(self) -> None:
        if self.base.exists():
            shutil.rmtree(self.base)


def _size(path: Path) -> int:
    try:
        return path.stat().st_size if path.is_file() else 0
    except OSError:
        return 0


def _parse_manifest(data: bytes) -> Manifest:
    """A manifest from its file's bytes; ``ValueError`` when it cannot be trusted."""
    doc = json.loads(data)  # bad UTF-8 and bad JSON are ValueErrors
    if not isinstance(doc, dict):
        raise ValueError("not a JSON object")
    check = doc.pop("checksum", None)
    if doc.get("format") != FORMAT:
        raise ValueError(f"format {doc.get('format')!r}, expected {FORMAT}")
    if not isinstance(check, str) or digest(canonical_json(doc)) != check:
        raise ValueError("checksum mismatch")
    return Manifest.from_json(doc)


def _nbytes(arrays: dict[str, np.ndarray]) -> int:
    return sum(int(a.nbytes) for a in arrays.values())


class Cache:
    """Memory in front of an optional disk store."""

    def __init__(self, memory: MemoryStore, disk: DiskStore | None) -> None:
        self.memory = memory
        self.disk = disk

    def manifest(self, task: str) -> Manifest | None:
        m = self.memory.manifest(task)
        if m is None and self.disk is not None:
            m = self.disk.manifest(task)
            if m is not None:
                self.memory.put_manifest(m)
        return m

    def put(self, task: str, node_type: str, code: str, outputs: dict[str, list[Any]],
            value_keys: dict[str, list[str]], files: dict[str, str], seconds: float,
            summary: dict[str, str]) -> Manifest:
        entries = {port: [self.put_entry(key, value)
                          for value, key in zip(values, value_keys[port], strict=True)]
                   for port, values in outputs.items()}
        m = Manifest(task, node_type, code, entries, files, seconds, summary)
        if self.disk is not None:
            self.disk.put_manifest(m)
        self.memory.put_manifest(m)
        return m

    def put_entry(self, key: str, value: Any) -> Entry:
        """Store one value (its arrays on disk, itself in memory) and return its entry."""
        name, meta, arrays = encode_value(value)
        blob = self.disk.put_arrays(arrays) if self.disk is not None and arrays else None
        self.memory.put_value(key, value, _nbytes(arrays))
        return Entry(key, name, meta, blob)

    def load(self, entry: Entry) -> Any:
        """The value of ``entry``; raises :class:`CorruptEntry` when it cannot be read."""
        try:
            return self.memory.value(entry.key)
        except KeyError:
            pass
        if entry.blob is None:
            arrays: dict[str, np.ndarray] = {}
        elif self.disk is None:
            raise CorruptEntry(f"value {entry.key} is not in memory and there is no disk cache")
        else:
            arrays = self.disk.arrays(entry.blob)
        try:
            value = decode_value(entry.type, entry.meta, arrays)
        except (KeyError, ValueError, TypeError) as exc:
            raise CorruptEntry(f"value {entry.key} cannot be decoded: {exc}") from exc
        self.memory.put_value(entry.key, value, _nbytes(arrays))
        return value

    def drop(self, task: str) -> None:
        self.memory.drop(task)
        if self.disk is not None:
            self.disk.drop(task)
